cmake_minimum_required(VERSION 3.8)
project(drgmm_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
# an action's goal/result/feedback services use these (rosidl adds them to every action package)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Rollout.msg"
  "msg/Reward.msg"
  "msg/RewardTerm.msg"
  "msg/ModelUpdate.msg"
  "msg/Context.msg"
  "srv/SubmitReward.srv"
  "action/Act.action"
  DEPENDENCIES builtin_interfaces std_msgs trajectory_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
