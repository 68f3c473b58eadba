# camera_sim_node parameters (drgmm_ros/camera_sim_node.py; rendering in drgmm_core/robot/vision.py, the scene's look in drgmm_core/tasks/feeding/tags.py).
# The simulated camera of the feeding scene: table, soup plate and apple plate (a QR tag at each centre), the head
# on its stand with the "head" tag on the forehead. Only noise, blur and food can be changed at run time
# (ros2 param set /camera_sim_node noise 4.0); everything else is read-only: edit and restart.
# Override on the command line, e.g.
#   ros2 run drgmm_ros camera_sim_node --ros-args --params-file camera_sim.yaml -p seed:=3
/**/camera_sim_node:
  ros__parameters:
    # frames per second on camera/image_raw + camera/camera_info (+ sim/context_truth), [0.1, 120]
    rate: 15.0
    # seed of the scene sequence (scene k = k-th drgmm_core.tasks.feeding.random_scene draw) and of the noise, [0, 2^31-1]
    seed: 0
    # image size (px), [64, 4096] x [48, 4096]
    width: 1280
    height: 720
    # horizontal field of view (deg), [10, 150]: fx = fy = width / 2 / tan(fov / 2), principal point at the centre
    fov_x_deg: 70.0
    # camera position and the point it looks at, table (= robot base) frame, m. The perception node's
    # T_table_cam must be this pose (perception.yaml holds the one of these defaults).
    camera_eye: [0.0, 0.0, 1.1]
    camera_target: [0.6, 0.0, 0.1]
    # printed side of each QR code without its quiet zone (m), [0.01, 0.5]; = perception tag_size
    tag_size: 0.08
    # height of the plate tags above the table (m), [0, 0.2]
    plate_height: 0.015
    # the head tag's centre above the mouth (m), [0, 0.3]; perception head_offset = [0, -this, 0]
    head_tag_above_mouth: 0.1
    # table top in the robot base frame (m), [-1, 1]
    table_z: 0.0
    # sensor noise std (grey levels), [0, 50], and optical blur sigma (px), [0, 10] (run-time changeable)
    noise: 2.0
    blur: 0.6
    # mono8 (grey) or bgr8 (the grey image in 3 channels)
    encoding: "mono8"
    # rotate the plate tags at random in each episode
    random_yaw: true
    # scene changes: on sim/next_episode (std_msgs/Empty; executor_sim_node sends one per executed
    # trajectory), on each drgmm/reward when advance_on_reward is true, every episode_period s when > 0
    episode_period: 0.0
    advance_on_reward: false
    # food the user asks for (soup | apple, the truth's choice); follows drgmm/food. random_food: the
    # simulator draws the food of each episode itself and publishes it on drgmm/food
    food: "soup"
    random_food: false
    # frame_id of the image and camera_info headers
    frame_id: "camera"
