"""A joint motion checked against the robot that runs it (ROS-free): its joints exactly the robot's, in any order,
finite positions, at least :data:`MIN_WAYPOINTS` strictly increasing times; the positions put in the robot model's
joint order. The simulated arm's scorer checks every rollout and motion with it, and a task's executor (feeding's)
runs the same check before it scores.

Each refusal is one :class:`~drgmm_core.errors.DrgmmInputError` line.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import DrgmmInputError
from .kinematics import RobotModel

#: the fewest waypoints a scored motion has (its smoothness terms need four)
MIN_WAYPOINTS = 4


class MotionCheck:
    """The check of joint motions run by ``robot``.

    Parameters
    ----------
    robot : RobotModel
        The robot that runs the motions.

    Attributes
    ----------
    robot : RobotModel
    q_index : dict of str to int
        Joint name -> its column in the model's configuration (whatever order ``robot.joint_names`` lists them in).
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        m = robot.model
        self.q_index = {name: int(m.joints[m.getJointId(name)].idx_q) for name in robot.joint_names}

    @property
    def joint_names(self) -> list[str]:
        """The robot's joints, in the model's order."""
        return list(self.robot.joint_names)

    def joint_matrix(self, joint_names: Sequence[str], positions: np.ndarray) -> np.ndarray:
        """positions (T, len(joint_names)) in any joint order -> (T, nq) in the model's order (validated).

        Parameters
        ----------
        joint_names : sequence of str
            The columns' joints.
        positions : (T, n) array
            Joint positions.

        Returns
        -------
        (T, nq) array
        """
        names = list(joint_names)
        P = np.asarray(positions, float)
        if len(set(names)) != len(names):
            raise DrgmmInputError(f"repeated joint names in {names}")
        unknown = [n for n in names if n not in self.q_index]
        missing = [n for n in self.q_index if n not in names]
        if unknown or missing:
            raise DrgmmInputError(f"trajectory joints do not match the robot: unknown {unknown}, missing {missing} "
                                  f"(expected {self.joint_names})")
        if P.ndim != 2 or P.shape[1] != len(names):
            raise DrgmmInputError(f"positions must be (T, {len(names)}), got {P.shape}")
        if not np.all(np.isfinite(P)):
            raise DrgmmInputError("trajectory positions contain NaN or infinite values")
        Q = np.empty((len(P), self.robot.nq))
        for j, n in enumerate(names):
            Q[:, self.q_index[n]] = P[:, j]
        return Q

    def checked(self, joint_names: Sequence[str], times: np.ndarray, positions: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """A motion validated for scoring.

        Parameters
        ----------
        joint_names : sequence of str, length n
        times : ndarray, shape (T,)
        positions : ndarray, shape (T, n)

        Returns
        -------
        Q : ndarray, shape (T, nq)
            The positions in the robot model's joint order.
        t : ndarray, shape (T,)

        Raises
        ------
        DrgmmInputError
            Unless the joints are exactly the robot's, the values finite, T >= ``MIN_WAYPOINTS`` and the times
            strictly increasing.
        """
        Q = self.joint_matrix(joint_names, positions)
        return Q, checked_times(times, len(Q))


def checked_times(times: np.ndarray, n_waypoints: int) -> np.ndarray:
    """A motion's times as floats, checked.

    Parameters
    ----------
    times : array_like, shape (T,)
    n_waypoints : int
        The motion's waypoints.

    Returns
    -------
    ndarray, shape (T,)

    Raises
    ------
    DrgmmInputError
        Unless there are ``n_waypoints`` >= :data:`MIN_WAYPOINTS` finite, strictly increasing times.
    """
    t = np.asarray(times, float).reshape(-1)
    if n_waypoints < MIN_WAYPOINTS:
        raise DrgmmInputError(f"a trajectory needs at least {MIN_WAYPOINTS} waypoints, got {n_waypoints}")
    if len(t) != n_waypoints:
        raise DrgmmInputError(f"{len(t)} times for {n_waypoints} waypoints")
    if not np.all(np.isfinite(t)):
        raise DrgmmInputError("trajectory times contain NaN or infinite values")
    if not np.all(np.diff(t) > 0):
        raise DrgmmInputError("trajectory times (time_from_start) must be strictly increasing")
    return t
