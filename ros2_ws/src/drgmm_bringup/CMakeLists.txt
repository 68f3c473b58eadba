cmake_minimum_required(VERSION 3.8)
project(drgmm_bringup NONE)

find_package(ament_cmake REQUIRED)

# share/drgmm_bringup/launch/*.launch.py, share/drgmm_bringup/config/*.yaml and share/drgmm_bringup/rviz/*.rviz
install(DIRECTORY launch config rviz DESTINATION share/${PROJECT_NAME})

ament_package()
