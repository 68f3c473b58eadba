# executor_sim_node parameters (drgmm_ros/executor_sim_node.py; logic in drgmm_core/sim/executor.py, reward of
# drgmm_core/tasks/feeding). The robot and its tool are robot.yaml's (the same as policy_node's): load it first,
#   ros2 run drgmm_ros executor_sim_node --ros-args --params-file robot.yaml --params-file executor_sim.yaml
# The reward weights, table_z, the timeouts and the switches can be changed at run time (ros2 param set).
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
    # seconds a drgmm/joint_trajectory message waits for the rollout carrying it, [0, 3600]
    pair_timeout: 1.0
    # score trajectories that come without a rollout (status and log only, no reward)
    score_bare_trajectories: true
    # publish sim/next_episode also after a refused or dropped rollout
    next_episode_on_failure: true
    # ground-truth scenes kept for matching, [1, 100000] (read-only)
    scene_history: 50
    # keep-last depth of the RELIABLE rollout subscription and reward publisher, [1, 1000000] (read-only)
    qos_depth: 100
