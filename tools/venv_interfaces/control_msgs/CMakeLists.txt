# control_msgs for the drgmm venv (tools/build_interfaces.sh): only the
# interfaces the policy and the simulated arm use (FollowJointTrajectory and its
# tolerances, GripperCommand), with the definitions of control_msgs 5.x for ROS 2 Jazzy.
cmake_minimum_required(VERSION 3.8)
project(control_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/FollowJointTrajectory.action"
  "action/GripperCommand.action"
  "msg/GripperCommand.msg"
  "msg/JointTolerance.msg"
  "msg/JointComponentTolerance.msg"
  DEPENDENCIES action_msgs builtin_interfaces geometry_msgs std_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
