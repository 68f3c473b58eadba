<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <!-- the tf2_msgs release (Jazzy) whose TFMessage this is -->
  <version>0.36.4</version>
  <description>The part of tf2_msgs that drgmm uses (TFMessage, the type of /tf and /tf_static), for the Python venv only, where no tf2_msgs wheel exists. A full ROS 2 Jazzy install uses ros-jazzy-tf2-msgs instead.</description>
  <maintainer email="drgmm@example.com">drgmm</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
