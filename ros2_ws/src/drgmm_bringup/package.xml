<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>drgmm_bringup</name>
  <version>0.1.0</version>
  <description>
    Launch file and parameter files of the DR-GMM node suite: drgmm.launch.py task:=NAME|FILE starts the
    context's maker (perception_node or context_node), policy_node and learner_node, plus camera_sim_node and
    executor_sim_node when use_sim is true.
  </description>
  <maintainer email="drgmm@example.com">drgmm</maintainer>
  <license>MIT</license>

  <buildtool_depend>ament_cmake</buildtool_depend>

  <exec_depend>drgmm_ros</exec_depend>
  <exec_depend>drgmm_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- the launch file finds the params files with ament_index_python; ros2launch is the `ros2 launch` command -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <!-- rviz:=true opens rviz2 with rviz/drgmm.rviz -->
  <exec_depend>rviz2</exec_depend>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
