# The controlled robot and its tool, ONE definition for every node that plans or scores the tool: policy_node
# plans the tool path with it, executor_sim_node scores the same tool, teach_node records it
# (drgmm_ros/node_utils.py, declare_robot_params).
# feeding.launch.py and `drgmm demo` load this file for both nodes before their own params file; all read-only.
# Change the tool here and both follow, e.g.
#   ros2 run drgmm_ros policy_node --ros-args --params-file robot.yaml --params-file policy.yaml
# Keyed /**/* (every node, any namespace), not /**: rcl files a `-p name:=value` override under /**, and rclpy
# applies the node keys in the order they first appeared, so a robot.yaml keyed /** loaded first would make every
# later `-p` override of a value in the node's own file silently lose to that file (tests/ros/test_node_utils.py).
/**/*:
  ros__parameters:
    # the robot's URDF. Both empty (the default): the latched robot_description topic, as robot_state_publisher
    # (ros2_control, MoveIt) publishes it -- nothing to pass on a real arm; in the simulated set-ups
    # executor_sim_node (the simulated arm) and the teach-sim teacher publish it. robot_description (the URDF's
    # text), else urdf_path (a file), override the topic. Nothing within robot_description_timeout s: the Panda
    # of example-robot-data, with a WARN status.
    robot_description: ""
    urdf_path: ""
    robot_description_timeout: 5.0
    # the URDF frame the tool is attached to
    tip_frame: "panda_hand_tcp"
    # the tool: its frame's name and its placement in tip_frame, [x, y, z, roll, pitch, yaw] (m, rad); all zeros =
    # control tip_frame itself. This is the feeding spoon (drgmm_core.tasks.feeding.SPOON_TOOL_OFFSET): its bowl
    # 0.12 m along the TCP's x axis, turned half a turn about it
    tool_frame: "spoon"
    tool_offset: [0.12, 0.0, 0.0, 3.141592653589793, 0.0, 0.0]
    # the controlled joints (the URDF's other joints are locked at neutral); trajectories name exactly these
    joint_names: ["panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4", "panda_joint5",
                  "panda_joint6", "panda_joint7"]
