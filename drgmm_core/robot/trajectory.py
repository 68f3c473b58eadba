"""A joint trajectory: what the policy sends to the arm and the executor runs (ROS-free).

The nodes convert it to and from ``trajectory_msgs/JointTrajectory`` (:mod:`drgmm_ros.conversions.trajectory`); the
policy's :class:`drgmm_core.robot.policy.Action` carries the same four fields, so it converts the same way.
:class:`JointState` is where the arm is (``sensor_msgs/JointState``): what the policy starts a trajectory from and the
simulated arm publishes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import DrgmmInputError


@dataclass(frozen=True)
class Trajectory:
    """Joint positions and velocities at given times.

    Parameters
    ----------
    joint_names : sequence of str, length n
        The joints, in the column order of ``positions`` and ``velocities``.
    times : array (T,)
        Seconds from the start of the movement.
    positions : array (T, n)
        Joint positions (rad or m).
    velocities : array (T, n)
        Joint velocities.

    Raises
    ------
    DrgmmInputError
        When the shapes disagree or a value is NaN or infinite.
    """

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.joint_names)
        t = np.asarray(self.times, float).reshape(-1)
        Q = np.asarray(self.positions, float)
        V = np.asarray(self.velocities, float)
        if Q.ndim != 2 or Q.shape != (len(t), len(names)) or V.shape != Q.shape:
            raise DrgmmInputError(f"trajectory of {len(names)} joints and {len(t)} times needs positions and "
                                  f"velocities ({len(t)}, {len(names)}), got {Q.shape} and {V.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(Q)) and np.all(np.isfinite(V))):
            raise DrgmmInputError("trajectory contains NaN or infinite values")
        object.__setattr__(self, "joint_names", names)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", Q)
        object.__setattr__(self, "velocities", V)

    @classmethod
    def uniform(cls, joint_names: Sequence[str], positions: np.ndarray, duration: float,
                velocities: np.ndarray | None = None) -> "Trajectory":
        """Positions sampled uniformly over ``duration`` seconds.

        Parameters
        ----------
        joint_names : sequence of str, length n
        positions : array (T, n), T >= 2
        duration : float
            Seconds from the first to the last point.
        velocities : array (T, n), optional
            Default: finite differences of ``positions`` over the uniform times.

        Returns
        -------
        Trajectory
        """
        Q = np.asarray(positions, float)
        if Q.ndim != 2 or Q.shape[1] != len(joint_names) or len(Q) < 2:
            raise DrgmmInputError(f"trajectory must be (T >= 2, {len(joint_names)}), got {Q.shape}")
        t = np.linspace(0.0, float(duration), len(Q))
        V = np.gradient(Q, t, axis=0) if velocities is None else np.asarray(velocities, float)
        return cls(tuple(joint_names), t, Q, V)

    @property
    def duration(self) -> float:
        """Seconds from the start to the last point."""
        return float(self.times[-1]) if len(self.times) else 0.0


@dataclass(frozen=True)
class JointState:
    """The arm's current state, as a ``sensor_msgs/JointState`` carries it.

    Parameters
    ----------
    names : sequence of str, length m
        Any order; joints the robot does not have are ignored.
    positions : sequence of float, length m
    velocities : sequence of float, length m, optional
        None or empty: at rest.
    stamp : float
        When the state was measured, seconds on the arm's (ROS) clock; 0 = not stamped.

    Notes
    -----
    Not validated here: :meth:`drgmm_core.robot.policy.Policy.act` answers a state that lacks a joint of the robot,
    has the wrong lengths or values that are not finite with the no-action reason ``no_joint_state``;
    ``drgmm_ros.conversions.trajectory.joint_state_from_msg`` checks a message's lengths and values.
    """

    names: Sequence[str]
    positions: Sequence[float]
    velocities: Sequence[float] | None = None
    stamp: float = 0.0
