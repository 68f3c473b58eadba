# teach_node parameters (drgmm_ros/teach_node.py, logic in drgmm_core/robot/teaching.py): kinesthetic teaching,
# joint_states + drgmm/context recorded into demonstrations, saved as a demo set for `drgmm fit`. The robot and its
# tool (robot_description, urdf_path, tip_frame, tool_frame, tool_offset, joint_names) are robot.yaml's, the same
# as the policy's: a model taught here drives the policy without conversion. Load robot.yaml first:
#   ros2 run drgmm_ros teach_node --ros-args --params-file robot.yaml --params-file teach.yaml \
#     -p out_path:=$HOME/feeding_demos.npz
# Per demonstration: ros2 service call /teach_node/start std_srvs/srv/Trigger, guide the arm, .../stop; then
# .../save (.../discard drops the last one). Changeable at run time (ros2 param set /teach_node NAME VALUE):
# max_context_age, max_joint_state_age, rest_velocity, min_duration, n_steps, label, out_path, append.
# Read-only: base_frame, qos_depth, status_period, max_samples.
/**/teach_node:
  ros__parameters:
    # largest age (s) of the latest context ~/start snapshots (from its header stamp, else its arrival),
    # 0 = any age, [0, 1e6]
    max_context_age: 1.0
    # ~/start needs a joint state of every robot joint received within this many seconds, 0 = any age, [0, 1e6]
    max_joint_state_age: 0.5
    # joint speed (norm over the joints, rad/s) below which the arm is at rest: the still ends of a demonstration
    # are trimmed, [0, 100]
    rest_velocity: 0.05
    # shortest demonstration kept (s of motion after the trimming), [0, 3600]
    min_duration: 1.0
    # points each demonstration is resampled to (uniform in time), 0 = the samples as recorded, [0, 1000000]
    n_steps: 0
    # label of the next demonstrations (the demo set's labels, e.g. the food code 1 soup / 2 apple), -1 = none
    label: -1
    # demo set file ~/save writes (.npz, atomically; ~ expanded)
    out_path: "~/.ros/drgmm_teach/demos.npz"
    # true: ~/save appends the demonstrations not saved yet to an existing out_path; false: replaces the file with
    # every demonstration kept since the node started
    append: false
    # frame_id of the ~/demonstration paths (nav_msgs/Path for RViz): the robot base frame the poses are in;
    # "" = the root link of the robot's URDF (robot_state_publisher's TF root, e.g. panda_link0) (read-only)
    base_frame: ""
    # keep-last depth of the RELIABLE context subscription (read-only), [1, 100000]
    qos_depth: 100
    # seconds between periodic status messages on /diagnostics (read-only), [0.05, 3600]
    status_period: 1.0
    # largest number of joint states one recording holds (read-only), [10, 1e8]
    max_samples: 1000000
