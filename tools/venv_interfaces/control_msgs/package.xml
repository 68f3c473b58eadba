<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>control_msgs</name>
  <!-- the control_msgs release (Jazzy) whose definitions these are -->
  <version>5.8.0</version>
  <description>The part of control_msgs that drgmm uses (the FollowJointTrajectory action and its two tolerance messages, the GripperCommand action and message), for the Python venv only, where no control_msgs wheel exists. A full ROS 2 Jazzy install uses ros-jazzy-control-msgs instead.</description>
  <maintainer email="drgmm@example.com">drgmm</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
