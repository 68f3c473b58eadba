"""Whether the controller accepts a goal (the real controller's ``validate_trajectory_msg``), and why not in words.

The real controller rejects a goal outright (no result); the error code of a :class:`Verdict` only classifies the
reason.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from ...robot.joint_trajectory import ErrorCode, TrajectoryGoal, TrajectoryPoint
from .parameters import ControllerSettings
from .tolerances import FLOAT32_EPS


class Verdict(NamedTuple):
    """Whether a goal is accepted; ``error_code`` classifies a rejection, ``reason`` says it in words.

    Attributes
    ----------
    ok : bool
    error_code : int
        ``FollowJointTrajectory`` error code (0 when accepted).
    reason : str
    """

    ok: bool
    error_code: int
    reason: str


def _check_names(names: tuple[str, ...], joints: tuple[str, ...], partial: bool) -> Verdict | None:
    bad = ErrorCode.INVALID_JOINTS
    if not partial and len(names) != len(joints):
        return Verdict(False, bad, f"the goal has {len(names)} joints, the controller {len(joints)} "
                                   f"({', '.join(joints)}) and partial goals are not allowed")
    if not names:
        return Verdict(False, bad, "the goal names no joints")
    unknown = [n for n in names if n not in joints]
    if unknown:
        return Verdict(False, bad, f"joint {unknown[0]!r} is not one of the controller's ({', '.join(joints)})")
    if len(set(names)) != len(names):
        return Verdict(False, bad, "the goal names a joint twice")
    return None


def _field_error(values: np.ndarray, n: int, label: str, k: int, allow_empty: bool) -> str | None:
    if allow_empty and values.size == 0:
        return None
    if values.size != n:
        return f"point {k} has {values.size} {label} for {n} joints"
    if not np.all(np.isfinite(values)):
        return f"point {k} has a NaN or infinite value in its {label}"
    return None


def _check_point(p: TrajectoryPoint, n: int, k: int, settings: ControllerSettings) -> str | None:
    fields = (("positions", p.positions), ("velocities", p.velocities), ("accelerations", p.accelerations))
    if settings.allow_integration_in_goal_trajectories:
        if all(v.size == 0 for _, v in fields):
            return f"point {k} has no positions, velocities or accelerations"
        errors = [_field_error(v, n, label, k, True) for label, v in fields]
    else:
        errors = [_field_error(v, n, label, k, label != "positions") for label, v in fields]
    errors = [e for e in errors if e]
    if errors:
        return errors[0]
    if p.effort.size:
        return f"point {k} has effort values; this controller commands positions (no effort interface)"
    if p.accelerations.size and not p.velocities.size:
        return (f"point {k} has accelerations but no velocities (Jazzy's spline has no case for it and would "
                "command zero positions)")
    return None


def validate_goal(goal: TrajectoryGoal, joints: Sequence[str], settings: ControllerSettings,
                  now: float) -> Verdict:
    """Accept or reject ``goal`` by the real controller's goal rules (``docs/controller.md``).

    Parameters
    ----------
    goal : TrajectoryGoal
    joints : sequence of str, length n
        The controller's ``joints``.
    settings : ControllerSettings
    now : float
        The controller's clock (s), for a goal with a header stamp that already ended.

    Returns
    -------
    Verdict
        ``(True, SUCCESSFUL, "")`` or ``(False, code, reason)``.
    """
    bad = _check_names(goal.joint_names, tuple(joints), settings.allow_partial_joints_goal)
    if bad:
        return bad
    if not goal.points:
        return Verdict(False, ErrorCode.INVALID_GOAL, "the trajectory has no points")
    last_v = goal.points[-1].velocities
    if not settings.allow_nonzero_velocity_at_trajectory_end and last_v.size and np.any(np.abs(last_v) > FLOAT32_EPS):
        j = int(np.argmax(np.abs(last_v) > FLOAT32_EPS))
        name = goal.joint_names[j] if j < len(goal.joint_names) else f"#{j}"
        return Verdict(False, ErrorCode.INVALID_GOAL, f"the last point's velocity of {name} is {last_v[j]:.6g}, "
                       "not 0 (allow_nonzero_velocity_at_trajectory_end is false)")
    if not math.isfinite(goal.stamp):
        return Verdict(False, ErrorCode.INVALID_GOAL, "the header stamp is NaN or infinite")
    if goal.stamp != 0.0 and goal.stamp + goal.duration < now:
        return Verdict(False, ErrorCode.OLD_HEADER_TIMESTAMP, f"the trajectory stamped {goal.stamp:.3f} ended at "
                       f"{goal.stamp + goal.duration:.3f}, before now ({now:.3f})")
    times = [p.time_from_start for p in goal.points]
    if not all(math.isfinite(t) for t in times):
        return Verdict(False, ErrorCode.INVALID_GOAL, "a time_from_start is NaN or infinite")
    for k, p in enumerate(goal.points):
        if k > 0 and times[k] <= times[k - 1]:
            return Verdict(False, ErrorCode.INVALID_GOAL, f"time_from_start is not strictly increasing: point "
                           f"{k - 1} at {times[k - 1]:.6g} s, point {k} at {times[k]:.6g} s")
        error = _check_point(p, len(goal.joint_names), k, settings)
        if error:
            return Verdict(False, ErrorCode.INVALID_GOAL, error)
    return Verdict(True, ErrorCode.SUCCESSFUL, "")
