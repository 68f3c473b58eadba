cmake_minimum_required(VERSION 3.8)
project(drgmm_bringup NONE)

find_package(ament_cmake REQUIRED)

# share/drgmm_bringup/launch/*.launch.py and share/drgmm_bringup/config/*.yaml
install(DIRECTORY launch config DESTINATION share/${PROJECT_NAME})

ament_package()
