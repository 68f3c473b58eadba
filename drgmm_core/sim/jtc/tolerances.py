"""Path and goal tolerances (the real controller's ``tolerances.hpp``): the controller's defaults, a goal's
overrides merged over them, and the check of an error against them.

A tolerance > 0 is a bound, 0 means none, -1 in a goal erases the controller's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ...errors import DrgmmInputError
from ...robot.joint_trajectory import JointSample, TrajectoryGoal
from .parameters import ControllerSettings

FLOAT32_EPS = float(np.finfo(np.float32).eps)  # the real controller's "zero" for velocities and the -1 tolerance


@dataclass(frozen=True)
class SegmentTolerances:
    """Per-joint bounds (n, 3) on |error| of position, velocity, acceleration (0 = none), and the goal time.

    Attributes
    ----------
    path, goal : (n, 3) array
        Bounds along the path and at its end.
    goal_time : float
        Seconds allowed after the end time to reach the goal tolerances (0: no limit).
    """

    path: np.ndarray
    goal: np.ndarray
    goal_time: float


def resolve_tolerance(default: float, requested: float) -> float:
    """A goal's tolerance over the controller's: > 0 wins, -1 erases (0 = no bound), 0 keeps the default.

    Parameters
    ----------
    default : float
        The controller's tolerance.
    requested : float
        The goal's.

    Returns
    -------
    float

    Raises
    ------
    DrgmmInputError
        For any other negative value (the real controller then ignores all the goal's tolerances).
    """
    if requested > 0.0:
        return float(requested)
    if abs(requested + 1.0) < FLOAT32_EPS:
        return 0.0
    if requested < 0.0 or not math.isfinite(requested):
        raise DrgmmInputError(f"illegal tolerance {requested}")
    return float(default)


def default_tolerances(joints: Sequence[str], settings: ControllerSettings) -> SegmentTolerances:
    """The controller's own tolerances: ``constraints.<joint>.trajectory`` / ``.goal`` on position, the
    ``stopped_velocity_tolerance`` on the goal velocity, ``goal_time``.

    Parameters
    ----------
    joints : sequence of str
        The controller's joints.
    settings : ControllerSettings
        Its settings.

    Returns
    -------
    SegmentTolerances
        ``path`` and ``goal`` (n, 3).
    """
    n = len(joints)
    path, goal = np.zeros((n, 3)), np.zeros((n, 3))
    path[:, 0] = [settings.trajectory.get(j, 0.0) for j in joints]
    goal[:, 0] = [settings.goal.get(j, 0.0) for j in joints]
    goal[:, 1] = settings.stopped_velocity_tolerance
    return SegmentTolerances(path, goal, float(settings.goal_time))


def merge_tolerances(defaults: SegmentTolerances, goal: TrajectoryGoal,
                     joints: Sequence[str]) -> tuple[SegmentTolerances, str]:
    """The tolerances a goal runs with: its ``path_tolerance`` / ``goal_tolerance`` / ``goal_time_tolerance``
    resolved over ``defaults`` (:func:`resolve_tolerance`); an unknown joint or an illegal value anywhere makes
    the whole goal's tolerances ignored, as the real controller does.

    Parameters
    ----------
    defaults : SegmentTolerances
        The controller's tolerances.
    goal : TrajectoryGoal
        The goal.
    joints : sequence of str
        The controller's joints.

    Returns
    -------
    tolerances : SegmentTolerances
    warning : str
        Why the goal's tolerances were ignored ("" when they were used).
    """
    joints = list(joints)
    try:
        goal_time = resolve_tolerance(defaults.goal_time, goal.goal_time_tolerance)
    except DrgmmInputError:
        return defaults, f"illegal goal_time_tolerance {goal.goal_time_tolerance}: using the default tolerances"
    merged = {"path_tolerance": defaults.path.copy(), "goal_tolerance": defaults.goal.copy()}
    for label, table in merged.items():
        base = defaults.path if label == "path_tolerance" else defaults.goal
        for tol in getattr(goal, label):
            if tol.name not in joints:
                return defaults, (f"joint {tol.name!r} of the goal's {label} does not exist: "
                                  "using the default tolerances")
            i = joints.index(tol.name)
            try:
                table[i] = [resolve_tolerance(base[i, c], v)
                            for c, v in enumerate((tol.position, tol.velocity, tol.acceleration))]
            except DrgmmInputError as err:
                return defaults, f"joint {tol.name!r} of the goal's {label}: {err}: using the default tolerances"
    return SegmentTolerances(merged["path_tolerance"], merged["goal_tolerance"], goal_time), ""


def within(error: JointSample, bounds: np.ndarray) -> np.ndarray:
    """Per joint (n,) bool: every |error| component is within its bound (bound 0 = unchecked).

    Parameters
    ----------
    error : JointSample
        Desired - actual.
    bounds : (n, 3) array
        Bounds on position, velocity, acceleration.

    Returns
    -------
    (n,) bool array
    """
    E = np.abs(np.stack([error.positions, error.velocities, error.accelerations], axis=1))
    return ~np.any((bounds > 0.0) & (E > bounds), axis=1)
