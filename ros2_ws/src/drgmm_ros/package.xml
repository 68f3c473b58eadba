<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>drgmm_ros</name>
  <version>0.1.0</version>
  <description>
    DR-GMM node suite for contextual action selection (Colome and Torras, RA-L 2018): perception_node,
    policy_node, learner_node, camera_sim_node, executor_sim_node, teach_node and the drgmm command line. Installs the
    repository's Python packages drgmm_ros (the nodes) and drgmm_core (the ROS-free model).
  </description>
  <maintainer email="drgmm@example.com">drgmm</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>unique_identifier_msgs</exec_depend>
  <!-- FollowJointTrajectory, the action of ros2_control's joint_trajectory_controller -->
  <exec_depend>control_msgs</exec_depend>
  <!-- TF: tf2_msgs (/tf, /tf_static), and tf2_ros_py (the Python module tf2_ros: its Buffer and listener where
       installed; the nodes read /tf_static themselves without it) -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>tf2_ros_py</exec_depend>
  <exec_depend>drgmm_interfaces</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <!-- the robot model: Pinocchio (the Panda's URDF comes from example-robot-data, a pip package: no Jazzy
       package and no rosdep key has it) -->
  <exec_depend>pinocchio</exec_depend>
  <!-- Python libraries with rosdep keys. From pip instead (no rosdep key on noble, or Ubuntu's is too old):
       opencv-python-headless >= 4.8 (QRCodeDetectorAruco), zxing-cpp >= 2.3, rosbags, ruamel.yaml, threadpoolctl,
       example-robot-data; see ros2_ws/README.md and the Dockerfile (tests/install/test_install_names.py) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
