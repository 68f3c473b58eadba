# policy_node parameters (drgmm_ros/policy_node.py, logic in drgmm_core/robot/policy.py and acting.py). The robot
# and its tool (robot_description, urdf_path, tip_frame, tool_frame, tool_offset, joint_names) are robot.yaml's,
# shared with executor_sim_node. policy_node is a managed (lifecycle) node; with autostart it configures and
# activates itself. Changeable at run time (ros2 param set /policy_node NAME VALUE): model_path,
# follow_model_updates, mode, seed, duration, n_waypoints, the ik_* settings, max_speed_ratio, max_acceleration,
# max_duration, ramp, exploration, max_draws, act_on_context, max_context_age, max_joint_state_age, controller_timeout,
# controller_wait, the path_tolerance.* / goal_tolerance.* / goal_time_tolerance of the controller goals,
# rest_velocity, rest_position_tolerance. Read-only: autostart, controller_action, trajectory_topic, q_home,
# qos_depth, model_cache_dir and the robot.
# Safe by default: a context message only plans (act_on_context plan); the arm moves for an ~/act goal with
# execute true, or for every context with act_on_context execute. A real arm driven by ros2_control, through its
# controller's action:
#   ros2 run drgmm_ros policy_node --ros-args --params-file robot.yaml --params-file policy.yaml \
#     -p controller_action:=/panda_arm_controller/follow_joint_trajectory -p act_on_context:=off
/**/policy_node:
  ros__parameters:
    # model file (.npz of DrGmmModel.save); "" = the shipped feeding model (models/feeding.npz of the source
    # tree, or share/drgmm_ros/models/feeding.npz of an installed package). Setting it at run time reloads.
    model_path: ""
    # reload the model the learner announces on drgmm/model
    follow_model_updates: true
    # action selection: mean (conditional mean of the selected component) or sample (one draw from it)
    mode: "mean"
    # sample-mode seed (request i draws from default_rng([seed, i])) and IK restart seed, [0, 2147483647]
    seed: 0
    # seconds from the first to the last trajectory point, [0.01, 3600]
    duration: 10.0
    # points of the trajectory, [2, 10000]
    n_waypoints: 100
    # IK acceptance per waypoint: position (m) [1e-6, 0.1] and orientation (rad) [1e-6, 0.5] errors
    pos_tol: 0.001
    rot_tol: 0.017453292519943295
    # IK iterations per warm-started waypoint [1, 1000], for the first / a retried waypoint [1, 10000]
    max_iter: 20
    max_iter_first: 200
    # random restarts of the first waypoint [0, 100]
    n_restarts: 8
    # Levenberg-Marquardt damping lambda^2 [0, 1], largest joint step (rad) [0.001, 3.2],
    # joint-limit avoidance gain in the task's null space [0, 1]
    damping: 0.000001
    max_step: 0.25
    null_gain: 0.05
    # a joint path the limits would stretch past `duration` is first smoothed in the arm's self-motion (each
    # waypoint moved along the null space, its pose kept): linearisations at most, 0 = never, [0, 100]
    smooth_iterations: 8
    # largest joint speed as a fraction of the URDF velocity limits, 0 = no check, [0, 100]
    max_speed_ratio: 1.0
    # largest joint acceleration (rad/s^2) on the curve the controller interpolates, 0 = no limit, [0, 1000]
    max_acceleration: 5.0
    # longest duration (s) a motion is stretched to when the limits need more than `duration`; beyond it the
    # request is refused (velocity_limits / acceleration_limits), [0, 3600]
    max_duration: 30.0
    # fraction of the motion spent accelerating, and again decelerating, [0.01, 0.5]
    ramp: 0.1
    # sample mode: scale of the conditional standard deviation of the draws, 1 = the model's own distribution,
    # [0, 10]
    exploration: 1.0
    # sample mode: draws tried per request; a draw the robot cannot run (IK, joint, velocity or acceleration
    # limits) is followed by the next one, 1 = answer the first draw, [1, 100]
    max_draws: 1
    # configure and activate at start-up (false: wait for the lifecycle transitions, e.g. from a lifecycle manager)
    # (read-only)
    autostart: true
    # what a drgmm/context message does beside becoming the latest context (the one an ~/act goal without values
    # uses): plan = one plan-only request, its plan published on ~/planned_trajectory and ~/planned_path, nothing
    # sent to the arm; execute = one executing request, sent to the arm (a `ros2 topic pub` or a bag replay then
    # moves it: ask for it explicitly); off = nothing more (a camera-rate perception_node beside a real arm; an
    # unquoted off or false, which ROS reads as the boolean false, is off)
    act_on_context: "plan"
    # FollowJointTrajectory action of the arm's controller, e.g. /panda_arm_controller/follow_joint_trajectory;
    # "" = publish the trajectories on trajectory_topic (the simulated arm's topic interface) (read-only)
    controller_action: ""
    # JointTrajectory topic used when controller_action is "" (read-only)
    trajectory_topic: "drgmm/joint_trajectory"
    # largest age (s) of the latest context an ~/act goal without values uses (from its header stamp, else its
    # arrival), 0 = any age, [0, 1e6]
    max_context_age: 1.0
    # largest age (s) of the joint state an executing request starts from, 0 = any age, [0, 1e6]
    max_joint_state_age: 0.5
    # seconds the controller has to accept or reject a goal, and beyond the motion's duration to send its result
    # (then its goal is canceled: controller_failed), [0.01, 3600]
    controller_timeout: 5.0
    # seconds to wait for the controller's action server when a goal is sent (then controller_unavailable), and
    # for the arm's joint state of an executing request (then no_joint_state), [0, 3600]
    controller_wait: 2.0
    # the tolerances every FollowJointTrajectory goal carries for each joint (control_msgs/JointTolerance): > 0 a
    # bound, 0 the controller's own default (constraints.*), -1 no bound; [-1, 100]. path_tolerance: |desired -
    # actual| while the motion runs (the controller aborts with PATH_TOLERANCE_VIOLATED); goal_tolerance: at the
    # end, within goal_time_tolerance s of the last point's time (else GOAL_TOLERANCE_VIOLATED), [-1, 3600].
    # Velocity and acceleration errors count only where the controller measures them (its interfaces).
    path_tolerance:
      position: 0.05
      velocity: 0.5
      acceleration: 0.0
    goal_tolerance:
      position: 0.01
      velocity: 0.05
      acceleration: 0.0
    goal_time_tolerance: 1.0
    # controller_action "": after its duration a motion on trajectory_topic has ended once a joint state shows
    # every joint velocity at most rest_velocity (rad/s), or every joint within rest_position_tolerance (rad) of
    # the last point; at rest farther than rest_position_tolerance -> controller_failed; [0, 100]
    rest_velocity: 0.02
    rest_position_tolerance: 0.01
    # home configuration (IK seed) of robot.yaml's joint_names (read-only)
    q_home: [0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398]
    # keep-last depth of the RELIABLE context subscription and the publishers (read-only), [1, 100000]
    qos_depth: 100
    # where the model versions received over ROS are written (read-only): a learner on another computer announces
    # each version with its file's bytes and sha256; the policy uses the announced path when it can read that file
    # there, else writes the checked bytes into this directory (its own: older received files are removed).
    # "" = $ROS_HOME/drgmm_model_cache/<namespace>/<node name> ($ROS_HOME: ~/.ros)
    model_cache_dir: ""
