# perception_node parameters (drgmm_ros/perception_node.py; detection in drgmm_core/robot/vision.py, the feeding tags in drgmm_core/tasks/feeding/tags.py).
# Run-time changeable (ros2 param set /perception_node NAME VALUE, validated): food, tag_size, T_table_cam,
# head_offset, full_search_every, warn_period, table_frame, stale_after. status_period is read-only.
# Override on the command line, e.g.
#   ros2 run drgmm_ros perception_node --ros-args --params-file perception.yaml -p food:=apple
/**/perception_node:
  ros__parameters:
    # printed side of each QR code without its quiet zone (the white border) in m, [0.005, 1.0]
    tag_size: 0.08
    # camera pose in the table (= robot base) frame: the 4 x 4 homogeneous matrix, 16 floats, ROW MAJOR, mapping
    # camera coordinates (OpenCV: x right, y down, z forward) to the table frame. Must be rigid (orthonormal
    # rotation, det +1, last row 0 0 0 1). Write floats (1.0, not 1). These values are the simulated camera
    # (camera_sim.yaml: eye [0, 0, 1.1] looking at [0.6, 0, 0.1]); for a real camera put its calibrated pose here.
    T_table_cam: [0.0, -0.857492925713, 0.514495755428, 0.0,
                  -1.0, 0.0, 0.0, 0.0,
                  0.0, -0.514495755428, -0.857492925713, 1.1,
                  0.0, 0.0, 0.0, 1.0]
    # mouth position relative to the head tag, in the tag frame (x right, y up along the printed code, z out of
    # its face), m, |offset| <= 1. The simulator puts the tag 0.1 m above the mouth.
    head_offset: [0.0, -0.1, 0.0]
    # food to bring: soup (choice 1) or apple (choice 2); also set by drgmm/food (std_msgs/String)
    food: "soup"
    # a full-frame search every N frames even when all tags are tracked (moved/swapped tags), [0, 100000]; 0 never
    full_search_every: 30
    # minimum seconds between two warnings of one kind (missing tags, bad messages), [0, 3600]
    warn_period: 2.0
    # seconds between two status messages on /diagnostics, [0.05, 3600]
    status_period: 1.0
    # frame_id of the contexts on drgmm/context (drgmm_interfaces/Context, stamped with the image's stamp), of
    # ~/detections and ~/markers (/perception_node/detections, .../markers): the robot base frame
    table_frame: "table"
    # seconds without an image after which the status turns STALE, [0.05, 3600]
    stale_after: 5.0
    # the images are rectified (an image_rect topic): camera_info's P is the camera, no distortion; false: K, D and
    # distortion_model (plumb_bob, rational_polynomial or equidistant; another model is an error status)
    rectified: false
