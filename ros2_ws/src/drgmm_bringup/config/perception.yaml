# perception_node parameters (drgmm_ros/perception_node.py; detection in drgmm_core/robot/vision.py, the task file in drgmm_core/tasks/task_file.py).
# Run-time changeable (ros2 param set /perception_node NAME VALUE, validated): the task's choices (feeding: food),
# tag_size, T_table_cam, full_search_every, warn_period, base_frame, publish_tag_frames, tag_frame_prefix,
# stale_after. task and status_period are read-only.
# Override on the command line, e.g.
#   ros2 run drgmm_ros perception_node --ros-args --params-file perception.yaml -p food:=apple
/**/perception_node:
  ros__parameters:
    # the task whose context is published on drgmm/context: a shipped task's name (feeding, peg) or a task file's
    # path (docs/tasks.md: its tags and their printed sizes, the context entries, the choices); read-only
    task: "feeding"
    # printed side of every QR code without its quiet zone (the white border) in m, [0, 1.0]; 0 = each tag's size
    # in the task file
    tag_size: 0.0
    # the camera's pose comes from TF: the transform from the image's header.frame_id to base_frame (/tf_static,
    # /tf), e.g. a camera driver's frames plus `ros2 run tf2_ros static_transform_publisher` for the calibrated
    # camera_link. T_table_cam is the fallback used only when TF has none: [] (none) or the pose of the image's frame
    # in base_frame, a 4 x 4 homogeneous matrix, 16 floats, ROW MAJOR, mapping camera coordinates (OpenCV: x right,
    # y down, z forward) to base_frame; rigid (orthonormal rotation, det +1, last row 0 0 0 1); write floats (1.0).
    # With neither, no context: the status says which frames were looked up.
    T_table_cam: []
    # the feeding task's choice: food to bring, soup (choice 1) or apple (choice 2); also set by drgmm/food
    # (std_msgs/String). (The mouth's offset from the head tag is the task file's.)
    food: "soup"
    # a full-frame search every N frames even when all tags are tracked (moved/swapped tags), [0, 100000]; 0 never
    full_search_every: 30
    # minimum seconds between two warnings of one kind (missing tags, bad messages), [0, 3600]
    warn_period: 2.0
    # seconds between two status messages on /diagnostics, [0.05, 3600]
    status_period: 1.0
    # the robot base frame: frame_id of the contexts on drgmm/context (drgmm_interfaces/Context, stamped with the
    # image's stamp), of ~/detections and ~/markers (/perception_node/detections, .../markers), and the frame the
    # camera's pose is looked up in. "" = the root link of the URDF on robot_description (latched, as
    # robot_state_publisher publishes it; the simulated arm publishes the Panda's, root panda_link0); with no URDF
    # within robot_description_timeout s (read-only, [0, 3600]), the Panda's root link panda_link0, with a warning
    base_frame: ""
    robot_description_timeout: 5.0
    # each tag seen as a TF frame on /tf (child of the image's frame, at its stamp): tag_frame_prefix + payload
    publish_tag_frames: true
    tag_frame_prefix: "tag_"
    # seconds without an image after which the status turns STALE, [0.05, 3600]
    stale_after: 5.0
    # the images are rectified (an image_rect topic): camera_info's P is the camera, no distortion; false: K, D and
    # distortion_model (plumb_bob, rational_polynomial or equidistant; another model is an error status)
    rectified: false
