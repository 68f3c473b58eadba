# policy_node parameters (drgmm_ros/policy_node.py, logic in drgmm_core/robot/policy.py). The robot and its tool
# (urdf_path, tip_frame, tool_frame, tool_offset, joint_names) are robot.yaml's, shared with executor_sim_node.
# Changeable at run time (ros2 param set /policy_node NAME VALUE): model_path, follow_model_updates, mode, seed,
# duration, n_waypoints, the ik_* settings and max_speed_ratio. The robot parameters and qos_depth are read-only.
# Override on the command line, e.g.
#   ros2 run drgmm_ros policy_node --ros-args --params-file robot.yaml --params-file policy.yaml -p mode:=sample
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
    ik_pos_tol: 0.001
    ik_rot_tol: 0.017453292519943295
    # IK iterations per warm-started waypoint [1, 1000], for the first / a retried waypoint [1, 10000]
    ik_max_iter: 20
    ik_max_iter_first: 200
    # random restarts of the first waypoint [0, 100]
    ik_restarts: 8
    # Levenberg-Marquardt damping lambda^2 [0, 1], largest joint step (rad) [0.001, 3.2],
    # joint-limit avoidance gain in the task's null space [0, 1]
    ik_damping: 0.000001
    ik_max_step: 0.25
    ik_null_gain: 0.05
    # largest joint speed as a fraction of the URDF velocity limits over `duration`, 0 = no check, [0, 100]
    max_speed_ratio: 1.0
    # sample mode: scale of the conditional standard deviation of the draws, 1 = the model's own distribution,
    # [0, 10]
    exploration: 1.0
    # home configuration (IK seed) of robot.yaml's joint_names (read-only)
    q_home: [0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398]
    # keep-last depth of the RELIABLE context subscription and the publishers (read-only), [1, 100000]
    qos_depth: 100
