"""Transitional: the ``FollowJointTrajectory`` vocabulary under its former home, for :mod:`drgmm_ros.conversions`
until it imports :mod:`drgmm_core.robot.joint_trajectory` itself; then this module goes. The simulated controller
is :mod:`drgmm_core.sim.jtc`."""

from ..robot.joint_trajectory import (ErrorCode, Feedback, JointSample, JointTolerance, Result,  # noqa: F401
                                      TrajectoryGoal, TrajectoryPoint)
