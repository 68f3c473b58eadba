"""The simulated ros2_control arm: a ROS-free model of Jazzy's ``joint_trajectory_controller`` driving a perfect
(or first-order lagging) position-controlled arm, the core of the simulated arm's ``FollowJointTrajectory`` server.

Laid out as the real controller's source is (``docs/controller.md`` names the function each rule comes from):
:mod:`.parameters` (its parameters, ``joint_trajectory_controller_parameters.yaml``), :mod:`.validation` (the goal
rules, ``validate_trajectory_msg``), :mod:`.tolerances` (``tolerances.hpp``), :mod:`.trajectory` (the spline and
the trajectory it samples, ``trajectory.cpp``) and :mod:`.controller` (the control cycle,
``joint_trajectory_controller.cpp``). The goal, feedback and result it speaks are
:mod:`drgmm_core.robot.joint_trajectory`'s. This package imports nothing: import its modules.
"""
