# executor_sim_node parameters (drgmm_ros/executor_sim_node.py): the simulated ros2_control arm (its controller:
# drgmm_core/sim/jtc/, docs/controller.md) and the scoring of what it executed (drgmm_core/sim/executor.py, reward
# of drgmm_core/tasks/feeding). The robot, its joints and tool are robot.yaml's (the same as policy_node's): load it
# first,
#   ros2 run drgmm_ros executor_sim_node --ros-args --params-file robot.yaml --params-file executor_sim.yaml
# The controller's parameters are read-only (as a configured controller's); the reward weights, table_z, the
# timeouts and the scoring switches can be changed at run time (ros2 param set).
/**/executor_sim_node:
  ros__parameters:
    # table top in the robot base frame (m), [-2, 2]
    table_z: 0.0
    # reward = -(w_food * food distance (m) + w_mouth * mouth distance (m) + w_smooth * smoothness
    #            + w_collision * penetration depth (m) + w_limits * joint limit excess), each in [0, 1e6]
    w_food: 10.0
    w_mouth: 10.0
    w_smooth: 0.02
    w_collision: 50.0
    w_limits: 10.0
    # a rollout runs in the newest ground-truth scene within this distance (m) of its context; 0 = newest scene
    scene_match_tolerance: 0.03
    # seconds a rollout waits for a matching scene before it is dropped, [0, 3600]
    scene_timeout: 5.0
    # seconds an execution that ended waits for its rollout, and a rollout for its trajectory to reach the arm,
    # [0, 3600]
    pair_timeout: 1.0
    # score executions that come without a rollout (status and log only, no reward)
    score_bare_trajectories: true
    # score a rollout whose trajectory never reached the arm on its planned trajectory (false: drop it)
    score_unexecuted_rollouts: true
    # publish sim/next_episode also after a refused or dropped rollout
    next_episode_on_failure: true
    # ground-truth scenes kept for matching, [1, 100000] (read-only)
    scene_history: 50
    # keep-last depth of the RELIABLE rollout subscription and reward publisher, [1, 1000000] (read-only)
    qos_depth: 100
    # stand for robot_state_publisher (read-only): publish_robot_description true = the arm's URDF (robot.yaml's
    # robot_description / urdf_path, both empty: the Panda) on robot_description, latched; false = take it as the
    # other nodes do. publish_tf true = every link of that URDF on TF: the moving joints' child links on /tf with
    # each joint state (its stamp), the fixed joints' and the tool frame (tool_frame in tip_frame) on /tf_static;
    # set it false when a real robot_state_publisher publishes them
    publish_robot_description: true
    publish_tf: true
    # ---- the simulated arm: a joint_trajectory_controller (Jazzy's rules) on a position-controlled arm
    # the FollowJointTrajectory action server (a relative name resolves in the node's namespace)
    controller_action: /panda_arm_controller/follow_joint_trajectory
    # control cycles per second (Hz), [1, 2000]; joint_states are published every 1 / update_rate wall seconds
    update_rate: 100.0
    # simulated seconds per wall-clock second, [0.1, 100]: 1 = real time, as a real arm (drgmm demo runs 30); the
    # arm runs the cycles the wall clock owes (a late timer call catches up on up to 0.1 s of them)
    real_time_factor: 1.0
    # where the arm starts, one position per joint of joint_names (the Panda home)
    initial_positions: [0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398]
    allow_partial_joints_goal: false
    # false: a goal whose last point has a non-zero velocity is rejected (Jazzy's default)
    allow_nonzero_velocity_at_trajectory_end: false
    allow_integration_in_goal_trajectories: false
    interpolate_from_desired_state: false
    # splines | none
    interpolation_method: splines
    # the simulated arm's first-order time constant (s), [0, 10]; 0 = it is exactly where it was commanded
    lag: 0.0
    # the fastest the simulated arm moves each joint of joint_names (rad/s, one per joint), 0 = no bound: a slower
    # joint falls behind its command (PATH_TOLERANCE_VIOLATED / GOAL_TOLERANCE_VIOLATED with tight tolerances)
    max_joint_velocity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    constraints:
      # default goal velocity tolerance (rad/s, checked only with a velocity command interface), [0, 100]
      stopped_velocity_tolerance: 0.01
      # seconds after the last point allowed to reach the goal tolerances, [0, 3600]; 0 = no limit
      goal_time: 0.0
      # per joint: path (trajectory) and goal position tolerances (rad), [0, 100]; 0 = not enforced
      panda_joint1: {trajectory: 0.0, goal: 0.0}
      panda_joint2: {trajectory: 0.0, goal: 0.0}
      panda_joint3: {trajectory: 0.0, goal: 0.0}
      panda_joint4: {trajectory: 0.0, goal: 0.0}
      panda_joint5: {trajectory: 0.0, goal: 0.0}
      panda_joint6: {trajectory: 0.0, goal: 0.0}
      panda_joint7: {trajectory: 0.0, goal: 0.0}
