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
  <exec_depend>drgmm_interfaces</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <!-- robot model: Pinocchio and the Panda of example-robot-data -->
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>example-robot-data</exec_depend>
  <!-- Python libraries with rosdep keys; gudhi, rosbags and OpenCV >= 4.8 (QRCodeDetectorAruco) come from pip,
       see ros2_ws/README.md and the Dockerfile -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
