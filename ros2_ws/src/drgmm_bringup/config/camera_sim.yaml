# camera_sim_node parameters (drgmm_ros/camera_sim_node.py; rendering in drgmm_core/robot/vision/render.py, the scene's look in drgmm_core/tasks/feeding/tags.py).
# The simulated camera of the feeding scene: table, soup plate and apple plate (a QR tag at each centre), the head
# on its stand with the "head" tag on the forehead. The look (noise, blur, generator ... jpeg_quality below) and
# food can be changed at run time (ros2 param set /camera_sim_node noise 4.0); everything else is read-only: edit
# and restart. Every look default is the original look (drgmm_core.sim.camera.SceneLook).
# Override on the command line, e.g.
#   ros2 run drgmm_ros camera_sim_node --ros-args --params-file camera_sim.yaml -p seed:=3
/**/camera_sim_node:
  ros__parameters:
    # frames per second on camera/image_raw + camera/camera_info (reliable, as drivers publish) (+ sim/context_truth),
    # [0.1, 120]
    rate: 15.0
    # seed of the scene sequence (scene k = k-th drgmm_core.tasks.feeding.random_scene draw) and of the noise, [0, 2^31-1]
    seed: 0
    # image size (px), [64, 4096] x [48, 4096]
    width: 1280
    height: 720
    # horizontal field of view (deg), [10, 150]: fx = fy = width / 2 / tan(fov / 2), principal point at the centre
    fov_x_deg: 70.0
    # camera position and the point it looks at, in base_frame (the robot base), m; published on /tf_static, where
    # the perception node finds it.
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
    # TF (published on /tf_static, latched, with publish_tf): the camera's body frame camera_frame (x forward, y left,
    # z up) in base_frame (the robot base the scene is laid out in: the simulated Panda's root link; also the
    # frame_id of sim/context_truth), and its optical frame frame_id (z forward, x right, y down) in camera_frame.
    # frame_id is the frame of the image and camera_info headers.
    publish_tf: true
    base_frame: "panda_link0"
    camera_frame: "camera_link"
    frame_id: "camera_color_optical_frame"
    # lens distortion (read-only), published on camera_info: plumb_bob (D = k1 k2 p1 p2 [k3]), rational_polynomial
    # (k1 k2 p1 p2 k3 k4 k5 k6) or equidistant (k1 k2 k3 k4); all zeros = none
    distortion_model: "plumb_bob"
    distortion_coefficients: [0.0, 0.0, 0.0, 0.0, 0.0]
    # --- the look (run-time changeable; the scene is rendered again)
    # QR code generator, with its own defaults: opencv | segno | qrcode (segno, qrcode: Python packages of the
    # test extra); white quiet zone around each code (modules), [0, 16], outside tag_size
    generator: "opencv"
    quiet_zone: 2
    # plates under the tags: grey | white | colour | pattern; colour (RGB 0-255, drawn as its grey level) of colour
    # plates and of the pattern plates' bands; pattern: stripes | checks, period (m) [0.001, 0.1]
    plate: "grey"
    plate_colour: [200, 40, 40]
    plate_pattern: "stripes"
    pattern_period: 0.012
    # table texture: sinusoid | wood | cloth | plain, and the seed of its random features, [0, 2^31-1]
    texture: "sinusoid"
    texture_seed: 0
    # linear light gradient: strength [0, 0.9] (0.4 = +-40 % across the image), direction (rad, image x toward y)
    light_gradient: 0.0
    light_angle: 0.0
    # JPEG quality of every frame, [0, 100] (0 = raw frames)
    jpeg_quality: 0
