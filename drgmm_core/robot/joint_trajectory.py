"""The vocabulary of ``control_msgs/action/FollowJointTrajectory``, ROS-free: the goal (:class:`TrajectoryGoal`
of :class:`TrajectoryPoint` and :class:`JointTolerance`), the feedback (:class:`Feedback` of :class:`JointSample`)
and the result (:class:`Result`, :class:`ErrorCode`).

Both ends of the action speak it: the policy's controller client on any arm, and the simulated controller
(:mod:`drgmm_core.sim.jtc`); :mod:`drgmm_ros.conversions` converts it to and from the messages. Times are seconds;
numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Sequence

import numpy as np


class ErrorCode(IntEnum):
    """``control_msgs/action/FollowJointTrajectory`` result codes (control_msgs 5.x)."""

    SUCCESSFUL = 0
    INVALID_GOAL = -1
    INVALID_JOINTS = -2
    OLD_HEADER_TIMESTAMP = -3
    PATH_TOLERANCE_VIOLATED = -4
    GOAL_TOLERANCE_VIOLATED = -5


def _vector(values) -> np.ndarray:
    return np.asarray(values if values is not None else (), float).reshape(-1)


@dataclass(frozen=True)
class TrajectoryPoint:
    """One ``trajectory_msgs/JointTrajectoryPoint``: each field empty or one value per goal joint (goal order).

    Parameters
    ----------
    time_from_start : float
        Seconds after the trajectory's start.
    positions, velocities, accelerations, effort : array (n,) or (0,)
    """

    time_from_start: float
    positions: np.ndarray = field(default_factory=lambda: np.zeros(0))
    velocities: np.ndarray = field(default_factory=lambda: np.zeros(0))
    accelerations: np.ndarray = field(default_factory=lambda: np.zeros(0))
    effort: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_from_start", float(self.time_from_start))
        for name in ("positions", "velocities", "accelerations", "effort"):
            object.__setattr__(self, name, _vector(getattr(self, name)))


@dataclass(frozen=True)
class JointTolerance:
    """``control_msgs/JointTolerance``: > 0 a bound, 0 the controller's default, -1 no bound.

    Attributes
    ----------
    name : str
        The joint.
    position, velocity, acceleration : float
        The bounds.
    """

    name: str
    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


@dataclass(frozen=True)
class TrajectoryGoal:
    """A ``FollowJointTrajectory`` goal (or a ``JointTrajectory`` message, without the tolerances).

    Parameters
    ----------
    joint_names : sequence of str, length n
        The joints of every point's columns, in any order.
    points : sequence of TrajectoryPoint
    stamp : float
        The header stamp: 0 = start at the controller's next cycle, else the start time on the controller's clock.
    path_tolerance, goal_tolerance : sequence of JointTolerance
        Per-joint overrides of the controller's path / goal tolerances.
    goal_time_tolerance : float
        Seconds after the last point allowed to reach the goal tolerances (0 = the controller's default,
        -1 = wait without limit).
    """

    joint_names: tuple[str, ...]
    points: tuple[TrajectoryPoint, ...]
    stamp: float = 0.0
    path_tolerance: tuple[JointTolerance, ...] = ()
    goal_tolerance: tuple[JointTolerance, ...] = ()
    goal_time_tolerance: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(str(n) for n in self.joint_names))
        object.__setattr__(self, "points", tuple(self.points))
        object.__setattr__(self, "path_tolerance", tuple(self.path_tolerance))
        object.__setattr__(self, "goal_tolerance", tuple(self.goal_tolerance))

    @classmethod
    def from_arrays(cls, joint_names: Sequence[str], times, positions, velocities=None, accelerations=None,
                    **kwargs) -> "TrajectoryGoal":
        """A goal whose points all carry the same fields.

        Parameters
        ----------
        joint_names : sequence of str, length n
        times : array (m,)
        positions : array (m, n)
        velocities, accelerations : array (m, n), optional
            Omitted: the points have no velocities / accelerations.
        **kwargs
            ``stamp``, ``path_tolerance``, ``goal_tolerance``, ``goal_time_tolerance``.

        Returns
        -------
        TrajectoryGoal
        """
        t = _vector(times)
        columns = [np.asarray(a, float).reshape(len(t), -1) if a is not None else None
                   for a in (positions, velocities, accelerations)]
        points = [TrajectoryPoint(t[k], *[c[k] if c is not None else () for c in columns]) for k in range(len(t))]
        return cls(tuple(joint_names), tuple(points), **kwargs)

    @property
    def duration(self) -> float:
        """``time_from_start`` of the last point (0 without points)."""
        return self.points[-1].time_from_start if self.points else 0.0


@dataclass(frozen=True)
class JointSample:
    """Positions, velocities, accelerations (n,) of the controller's joints, in its joint order.

    Attributes
    ----------
    positions, velocities, accelerations : (n,) array
    """

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


@dataclass(frozen=True)
class Feedback:
    """One cycle's ``FollowJointTrajectory`` feedback: ``error`` = desired - actual.

    Attributes
    ----------
    time : float
        The cycle's time (s).
    joint_names : tuple of str
    desired, actual, error : JointSample
    time_from_start : float
        Seconds since the trajectory started.
    """

    time: float
    joint_names: tuple[str, ...]
    desired: JointSample
    actual: JointSample
    error: JointSample
    time_from_start: float


@dataclass(frozen=True)
class Result:
    """How a goal ended: ``status`` "succeeded", "aborted" or "canceled", with the action's error code/string.

    Attributes
    ----------
    status : {"succeeded", "aborted", "canceled"}
    error_code : int
    error_string : str
    time : float
        When the goal ended (s).
    """

    status: str
    error_code: int
    error_string: str
    time: float
