"""The simulated ros2_control arm: a ROS-free model of Jazzy's ``joint_trajectory_controller`` driving a perfect
(or first-order lagging) position-controlled arm — the core of the simulated arm's ``FollowJointTrajectory``
action server.

The rules are those of ros2_controllers' ``jazzy`` branch as read in its source (``docs/controller.md`` lists
which function each comes from); the node only converts messages to and from the dataclasses here.

* **Goals** (:class:`TrajectoryGoal`): :meth:`SimulatedJointTrajectoryController.validate` accepts or rejects a
  goal as the real controller's goal callback does and says why in words (:class:`Verdict`); the real controller
  rejects the goal outright (no result), the error code only classifies the reason.
* **Execution**: :meth:`~SimulatedJointTrajectoryController.step` is one control cycle (``update``): read the arm,
  sample the trajectory (the variable-degree spline: :func:`interpolate`), check the path tolerances while moving
  and the goal tolerances after the last point, write the command sampled one period ahead. The arm's position
  is the last command (``lag`` = 0) or follows it with a first-order lag of time constant ``lag`` s.
* **Results** (:class:`Result`): the ``FollowJointTrajectory`` error codes (:class:`ErrorCode`) and the real
  controller's error strings (:data:`REACHED`, :data:`PATH_VIOLATED`, :data:`GOAL_TIME_EXCEEDED`); cancel and every
  abort hold the position the arm was read at; success holds the last point.

Times are seconds on the caller's clock (the node's ROS clock); a header stamp of 0 means "start now". Inside, the
controller keeps its times in integer nanoseconds, as the real one's ``rclcpp::Time`` does: a motion then samples
the same instants relative to its start whatever the clock's value when it starts (in float seconds, the 2 s of a
motion that starts at cycle 77 of a 100 Hz clock come out one cycle longer than the same motion's at cycle 0).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field, replace
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from ..errors import DrgmmInputError
from ..robot.joint_trajectory import (ErrorCode, Feedback, JointSample, JointTolerance, Result,  # noqa: F401
                                      TrajectoryGoal, TrajectoryPoint, _vector)
from ..robot.timing import quintic_at, quintic_coefficients, quintic_segment

FLOAT32_EPS = float(np.finfo(np.float32).eps)  # the real controller's "zero" for velocities and the -1 tolerance
COMMAND_INTERFACES = ("position", "velocity", "acceleration")  # effort (a PID on effort) is not simulated
STATE_INTERFACES = ("position", "velocity", "acceleration")


# the error strings of Jazzy's controller results (a client may show or match them; docs/controller.md)
REACHED = "Goal successfully reached!"
PATH_VIOLATED = "Aborted due to path tolerance violation"
GOAL_TIME_EXCEEDED = "Aborted due to goal_time_tolerance exceeding by {:.6f} seconds"  # C++ std::to_string: %f
PREEMPTED = "Current goal preempted by new incoming action."


@dataclass(frozen=True)
class ControllerSettings:
    """The joint_trajectory_controller parameters the simulation honours (defaults: Jazzy's).

    Parameters
    ----------
    update_rate : float
        Controller manager rate (Hz): the command is sampled one period ahead.
    command_interfaces, state_interfaces : tuple of str
        Subsets of position / velocity / acceleration, position first. Velocity errors are measured only with a
        velocity state and command interface, acceleration errors likewise (as the real controller does).
    allow_partial_joints_goal, allow_nonzero_velocity_at_trajectory_end, allow_integration_in_goal_trajectories,
    interpolate_from_desired_state : bool
    interpolation_method : {"splines", "none"}
    stopped_velocity_tolerance : float
        The default goal velocity tolerance of every joint.
    goal_time : float
        Default goal time tolerance (s); 0 = wait without limit for the goal tolerances.
    trajectory, goal : mapping joint name -> float
        ``constraints.<joint>.trajectory`` / ``.goal`` position tolerances (missing or 0 = not enforced).
    lag : float
        The simulated arm's first-order time constant (s); 0 = the arm is exactly at its last command.
    max_velocity : mapping joint name -> float
        The fastest the simulated arm moves each joint (rad/s; missing or 0 = no bound): a slower joint falls
        behind its command (a disturbance for the tolerance checks).
    """

    update_rate: float = 100.0
    command_interfaces: tuple[str, ...] = ("position",)
    state_interfaces: tuple[str, ...] = ("position", "velocity")
    allow_partial_joints_goal: bool = False
    allow_nonzero_velocity_at_trajectory_end: bool = False
    allow_integration_in_goal_trajectories: bool = False
    interpolate_from_desired_state: bool = False
    interpolation_method: str = "splines"
    stopped_velocity_tolerance: float = 0.01
    goal_time: float = 0.0
    trajectory: Mapping[str, float] = field(default_factory=dict)
    goal: Mapping[str, float] = field(default_factory=dict)
    lag: float = 0.0
    max_velocity: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, allowed in (("command_interfaces", COMMAND_INTERFACES), ("state_interfaces", STATE_INTERFACES)):
            value = tuple(getattr(self, name))
            if not value or value[0] != "position" or not set(value) <= set(allowed) or len(set(value)) != len(value):
                raise DrgmmInputError(f"{name} must start with 'position' and use only {allowed}, got {value}")
            object.__setattr__(self, name, value)
        if not self.update_rate > 0.0:
            raise DrgmmInputError(f"update_rate must be > 0 Hz, got {self.update_rate}")
        if self.interpolation_method not in ("splines", "none"):
            raise DrgmmInputError(f"interpolation_method must be 'splines' or 'none', "
                                  f"got {self.interpolation_method!r}")
        if self.goal_time < 0.0 or self.lag < 0.0:
            raise DrgmmInputError("goal_time and lag must be >= 0")
        object.__setattr__(self, "trajectory", dict(self.trajectory))
        object.__setattr__(self, "goal", dict(self.goal))
        object.__setattr__(self, "max_velocity", {str(k): float(v) for k, v in dict(self.max_velocity).items()})
        if not all(math.isfinite(v) and v >= 0.0 for v in self.max_velocity.values()):
            raise DrgmmInputError(f"max_velocity must be >= 0 rad/s (0 = no bound), got {self.max_velocity}")

    def measures(self, interface: str) -> bool:
        """Whether errors of ``interface`` (velocity, acceleration) are measured, hence their tolerances checked.

        Parameters
        ----------
        interface : {"velocity", "acceleration"}
            The interface.

        Returns
        -------
        bool
        """
        if interface == "velocity":
            return "velocity" in self.state_interfaces and "velocity" in self.command_interfaces
        return ("acceleration" in self.state_interfaces and "velocity" in self.state_interfaces
                and "acceleration" in self.command_interfaces)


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


class StartOutcome(NamedTuple):
    """What :meth:`SimulatedJointTrajectoryController.start` did: the verdict, the goal it preempted (aborted),
    and a warning when the goal's tolerances were unusable and the defaults apply.

    Attributes
    ----------
    verdict : Verdict
    preempted : Result or None
    tolerance_warning : str
        "" when the goal's tolerances apply.
    """

    verdict: Verdict
    preempted: Result | None
    tolerance_warning: str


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


# ---------------------------------------------------------------------------------------------- goal validation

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


# ---------------------------------------------------------------------------------------------- tolerances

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


# ---------------------------------------------------------------------------------------------- the spline

@dataclass
class _Point:
    """A mutable trajectory point in the controller's joint order (fields may be empty, as in the message)."""

    time: float
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    def copy(self) -> "_Point":
        return _Point(self.time, self.positions.copy(), self.velocities.copy(), self.accelerations.copy())


def interpolate(duration: float, a: _Point | TrajectoryPoint, b: _Point | TrajectoryPoint,
                elapsed: float) -> JointSample:
    """The real controller's variable-degree spline between two points, ``elapsed`` s after ``a``.

    Linear in position when either point lacks velocities; cubic (positions and velocities matched at both
    ends) when both have velocities but not both accelerations; quintic (positions, velocities, accelerations
    matched) when both have all three. Outside [0, duration] the time is clamped and the segment is treated as
    linear (the real controller does so). Both points with accelerations but not velocities is refused by
    :func:`validate_goal`.

    Parameters
    ----------
    duration : float
        Seconds from ``a`` to ``b`` (0: ``a``'s position, zero velocity).
    a, b : point with ``positions`` (n,) and optional ``velocities`` / ``accelerations`` (n,) or (0,)
    elapsed : float

    Returns
    -------
    JointSample
    """
    T = float(duration)
    pa, pb = np.asarray(a.positions, float), np.asarray(b.positions, float)
    has_v = a.velocities.size > 0 and b.velocities.size > 0
    has_a = _quintic(a, b)
    tau = float(elapsed)
    if tau < 0.0 or tau > T:
        tau, has_v, has_a = min(max(tau, 0.0), T), False, False
    zero = np.zeros_like(pa)
    if T <= 0.0:
        return JointSample(pa.copy(), zero, zero.copy())
    if not has_v:
        slope = (pb - pa) / T
        return JointSample(pa + slope * tau, slope, zero)
    va, vb = np.asarray(a.velocities, float), np.asarray(b.velocities, float)
    if has_a:  # the quintic: the one the policy's timing plans with (drgmm_core.robot.timing)
        q, qd, qdd = quintic_segment(T, (pa, va, a.accelerations), (pb, vb, b.accelerations), tau)
        return JointSample(q, qd, qdd)
    # the cubic: positions and velocities matched at both ends (residuals of a's part, closed at b)
    D, E = pb - pa - va * T, vb - va
    c2, c3 = (3 * D - E * T) / T ** 2, (E * T - 2 * D) / T ** 3
    p = pa + tau * (va + tau * (c2 + tau * c3))
    v = va + tau * (2 * c2 + tau * 3 * c3)
    acc = 2 * c2 + tau * 6 * c3
    return JointSample(p, v, acc)


def _quintic(a: _Point | TrajectoryPoint, b: _Point | TrajectoryPoint) -> bool:
    """Whether :func:`interpolate` joins ``a`` and ``b`` by the quintic: both carry velocities and accelerations."""
    return bool(a.velocities.size and b.velocities.size and a.accelerations.size and b.accelerations.size)


def _deduce(first: _Point, second: _Point, dt: float) -> None:
    """Fill a point without positions from its derivatives (``allow_integration_in_goal_trajectories``): the
    velocity by the mean acceleration over the segment, the position by the mean velocity."""
    if second.positions.size:
        return
    n = first.positions.size
    if not first.velocities.size:
        first.velocities = np.zeros(n)
    if not second.velocities.size:
        if not first.accelerations.size:
            first.accelerations = np.zeros(n)
        second.velocities = first.velocities + 0.5 * (first.accelerations + second.accelerations) * dt
    second.positions = first.positions + 0.5 * (first.velocities + second.velocities) * dt


def _full(point: _Point) -> JointSample:
    n = point.positions.size
    def pad(v):
        return v.copy() if v.size else np.zeros(n)
    return JointSample(point.positions.copy(), pad(point.velocities), pad(point.accelerations))


def _ns(seconds: float) -> int:
    """``seconds`` as integer nanoseconds (the real controller's ``rclcpp::Time`` / ``Duration``)."""
    return int(round(float(seconds) * 1e9))


def _seconds(ns: int) -> float:
    return ns / 1e9


class _Motion:
    """A trajectory being followed: its points in the controller's joint order, the state it starts from (set at
    its first sample) and its start time (the header stamp, or the first sample's time). Times in integer
    nanoseconds: ``start``, ``before_time``, ``times`` (the points' time_from_start)."""

    def __init__(self, points: list[_Point], stamp: float, holding: bool) -> None:
        self.points = points
        self.times = [_ns(p.time) for p in points]
        self.start = _ns(stamp)
        self.holding = holding
        self.before: _Point | None = None
        self.before_time = 0
        self._quintics: dict[int, np.ndarray] = {}  # segment (-1: from the state before) -> its coefficients

    @property
    def sampled(self) -> bool:
        return self.before is not None

    def set_before(self, time: int, state: _Point, now: int) -> None:
        """The state the motion leaves from (at ``time``, ns), set at its first sample (at ``now``, ns: its start
        when it has no stamp); a derivative the first point has and the state lacks starts at 0."""
        before, first, n = state.copy(), self.points[0], state.positions.size
        if not before.velocities.size and first.velocities.size:
            before.velocities = np.zeros(n)
        if not before.accelerations.size and first.accelerations.size:
            before.accelerations = np.zeros(n)
        self.before, self.before_time = before, int(time)
        if self.start == 0:
            self.start = int(now)

    def sample(self, t: int, splines: bool) -> tuple[JointSample, int, bool] | None:
        """The desired state at ``t`` (ns), the index of the point that starts its segment (0 before the first
        point), and whether ``t`` is past the last point; None before the state the motion leaves from."""
        if t < self.before_time:
            return None
        pts, first_time = self.points, self.start + self.times[0]
        if t < first_time:
            if not splines:
                return _full(self.before), 0, False
            span = _seconds(first_time - self.before_time)
            _deduce(self.before, pts[0], span)
            return self._interpolate(-1, span, self.before, pts[0], _seconds(t - self.before_time)), 0, False
        k = bisect.bisect_right(self.times, t - self.start) - 1  # the segment [times[k], times[k + 1]) holding t
        if k < len(pts) - 1:  # (the times increase strictly: validate_goal)
            t0, t1 = self.start + self.times[k], self.start + self.times[k + 1]
            if not splines:
                return _full(pts[k + 1]), k, False
            _deduce(pts[k], pts[k + 1], _seconds(t1 - t0))
            return self._interpolate(k, _seconds(t1 - t0), pts[k], pts[k + 1], _seconds(t - t0)), k, False
        last = len(pts) - 1
        if not pts[last].positions.size and last > 0 and pts[last - 1].positions.size:
            _deduce(pts[last - 1], pts[last], pts[last].time - pts[last - 1].time)
        if not pts[last].positions.size:
            return None
        return _full(pts[last]), last, True

    def _interpolate(self, segment: int, duration: float, a: _Point, b: _Point, elapsed: float) -> JointSample:
        """:func:`interpolate` on one of this motion's segments; a quintic segment's coefficients are computed at
        its first sample and kept (its points no longer change once sampled: they are filled by then)."""
        if not _quintic(a, b) or duration <= 0.0 or not 0.0 <= elapsed <= duration:
            return interpolate(duration, a, b, elapsed)
        c = self._quintics.get(segment)
        if c is None:
            c = self._quintics[segment] = quintic_coefficients(
                duration, (a.positions, a.velocities, a.accelerations), (b.positions, b.velocities, b.accelerations))
        return JointSample(*quintic_at(c, duration, elapsed))


# ---------------------------------------------------------------------------------------------- the controller

class SimulatedJointTrajectoryController:
    """Jazzy's joint_trajectory_controller on a simulated position-controlled arm (module docstring).

    Parameters
    ----------
    joint_names : sequence of str, length n
        The controller's ``joints``.
    initial_positions : array (n,)
        Where the arm is; the controller starts by holding it.
    settings : ControllerSettings, optional
    """

    def __init__(self, joint_names: Sequence[str], initial_positions, settings: ControllerSettings | None = None):
        self.joint_names = tuple(str(j) for j in joint_names)
        self.settings = settings or ControllerSettings()
        q = _vector(initial_positions)
        if q.size != len(self.joint_names) or not np.all(np.isfinite(q)) or len(set(self.joint_names)) != q.size:
            raise DrgmmInputError(f"{len(self.joint_names)} distinct joints need as many finite initial positions, "
                                  f"got {q.size}")
        zero = np.zeros_like(q)
        self.period = 1.0 / self.settings.update_rate
        self._period_ns = _ns(self.period)
        vmax = np.array([self.settings.max_velocity.get(j, 0.0) for j in self.joint_names])
        self._bounded = vmax > 0.0  # the joints that move at most self._vmax rad/s
        self._vmax = np.where(self._bounded, vmax, np.inf)
        self._defaults = default_tolerances(self.joint_names, self.settings)
        self.tolerances = self._defaults
        self._command = JointSample(q.copy(), zero, zero.copy())  # last written command
        self._arm = JointSample(q.copy(), zero.copy(), zero.copy())  # the arm at the last write
        self._write_time: float | None = None
        self._last_cycle: int | None = None  # ns, as every time of the control cycle
        self._traj_time = 0
        self._pending: _Motion | None = None
        self._motion = self._hold(q)
        self._last_read = self._read(0.0)
        self._goal_active = False

    # -- the arm ------------------------------------------------------------------------------------------------
    def joint_state(self, now: float) -> JointSample:
        """The simulated arm at ``now`` (the last command, or on its way there with the first-order lag; a joint
        bounded by ``max_velocity`` moves at most that fast from where the last command found it).

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        JointSample
            Positions and velocities (n,) (accelerations: the command's).
        """
        tau, cmd, arm = self.settings.lag, self._command, self._arm
        if self._write_time is None:
            return JointSample(cmd.positions.copy(), cmd.velocities.copy(), cmd.accelerations.copy())
        dt = max(now - self._write_time, 0.0)
        if tau <= 0.0:
            pos, vel = cmd.positions.copy(), cmd.velocities.copy()
        else:
            decay = math.exp(-dt / tau)
            pos = cmd.positions + (arm.positions - cmd.positions) * decay
            vel = cmd.velocities + (arm.velocities - cmd.velocities) * decay
        if self._bounded.any():
            moved = pos - arm.positions
            reach = np.where(self._bounded, self._vmax, 0.0) * dt
            slow = self._bounded & (np.abs(moved) > reach)
            pos = np.where(slow, arm.positions + np.sign(moved) * reach, pos)
            vel = np.where(slow, np.sign(moved) * np.where(slow, self._vmax, 0.0), vel)
        return JointSample(pos, vel, cmd.accelerations.copy())

    def _read(self, now: float) -> _Point:
        """The state interfaces: positions always, velocities and accelerations as configured."""
        s, state = self.settings.state_interfaces, self.joint_state(now)
        empty = np.zeros(0)
        vel = state.velocities if "velocity" in s else empty
        acc = state.accelerations if "velocity" in s and "acceleration" in s else empty
        return _Point(0.0, state.positions, vel, acc)

    def _write(self, command: JointSample, now: float) -> None:
        self._arm = self.joint_state(now)
        self._command, self._write_time = command, now

    # -- goals --------------------------------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        """Whether an action goal is being executed."""
        return self._goal_active

    @property
    def moving(self) -> bool:
        """Whether the arm follows a trajectory (an action goal's or a topic message's, also one accepted and not yet
        picked up by :meth:`step`) rather than holding a position."""
        upcoming = self._pending if self._pending is not None else self._motion
        return not upcoming.holding

    def validate(self, goal: TrajectoryGoal, now: float) -> Verdict:
        """:func:`validate_goal` with this controller's joints and settings.

        Parameters
        ----------
        goal : TrajectoryGoal
            The goal.
        now : float
            The clock's time (s).

        Returns
        -------
        Verdict
        """
        return validate_goal(goal, self.joint_names, self.settings, now)

    def start(self, goal: TrajectoryGoal, now: float, action: bool = True) -> StartOutcome:
        """Accept ``goal`` if valid; it is picked up at the next :meth:`step`.

        Parameters
        ----------
        goal : TrajectoryGoal
        now : float
        action : bool
            True: an action goal (preempts the active one, which is aborted, and brings its tolerances);
            False: a ``joint_trajectory`` topic message (replaces the trajectory only, as the real one does).

        Returns
        -------
        StartOutcome
        """
        verdict = self.validate(goal, now)
        if not verdict.ok:
            return StartOutcome(verdict, None, "")
        self._pending = _Motion(self._local_points(goal), goal.stamp, holding=False)
        if not action:
            return StartOutcome(verdict, None, "")
        preempted = None
        if self._goal_active:
            preempted = Result("aborted", ErrorCode.INVALID_GOAL, PREEMPTED, now)
        self.tolerances, warning = merge_tolerances(self._defaults, goal, self.joint_names)
        self._goal_active = True
        return StartOutcome(verdict, preempted, warning)

    def _local_points(self, goal: TrajectoryGoal) -> list[_Point]:
        """The goal's points in the controller's joint order; joints a partial goal leaves out hold their last
        commanded position (zero velocity and acceleration where the point has those fields)."""
        index = [self.joint_names.index(j) for j in goal.joint_names]
        n, hold = len(self.joint_names), self._command.positions

        def local(values: np.ndarray, fill: np.ndarray) -> np.ndarray:
            if not values.size:
                return values.copy()
            out = fill.copy()
            out[index] = values
            return out
        return [_Point(p.time_from_start, local(p.positions, hold), local(p.velocities, np.zeros(n)),
                       local(p.accelerations, np.zeros(n))) for p in goal.points]

    def _hold(self, positions: np.ndarray, point: _Point | None = None) -> _Motion:
        """A one-point motion holding ``positions`` (or holding ``point``), with no tolerance checks."""
        empty = np.zeros(0)
        p = point.copy() if point is not None else _Point(0.0, positions.copy(), empty, empty)
        p.time = 0.0
        return _Motion([p], 0.0, holding=True)

    def cancel(self, now: float) -> Result | None:
        """Cancel the active goal: it ends "canceled" (code 0) and the arm holds the position it was last read at.

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        Result or None
            None when no goal was active.
        """
        if not self._goal_active:
            return None
        self._goal_active = False
        self._pending = self._hold(self._last_read.positions)
        return Result("canceled", ErrorCode.SUCCESSFUL, "", now)

    # -- the control cycle --------------------------------------------------------------------------------------
    def step(self, now: float) -> Feedback | Result | None:
        """One control cycle at ``now`` (the real ``update``; call it at ``update_rate``).

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        Feedback, Result or None
            The goal's result when it ended this cycle, else its feedback while a goal is active, else None.
        """
        now_ns = _ns(now)
        period = self._period_ns if self._last_cycle is None else now_ns - self._last_cycle
        if period <= 0:
            return None
        self._last_cycle = now_ns
        if self._pending is not None:
            self._motion, self._pending = self._pending, None
        current = self._last_read = self._read(now)
        motion = self._motion
        if not motion.sampled:
            if self.settings.interpolate_from_desired_state and self._write_time is not None:
                c = self._command
                motion.set_before(_ns(self._write_time), _Point(0.0, c.positions, c.velocities, c.accelerations),
                                  now_ns)
            else:
                motion.set_before(now_ns, current, now_ns)
            self._traj_time, first_sample = now_ns, True
        else:
            self._traj_time, first_sample = self._traj_time + period, False
        return self._cycle(motion, current, now, first_sample)

    def _error(self, desired: JointSample, current: _Point) -> JointSample:
        zero = np.zeros_like(desired.positions)
        ev = desired.velocities - current.velocities if self.settings.measures("velocity") else zero
        ea = desired.accelerations - current.accelerations if self.settings.measures("acceleration") else zero
        return JointSample(desired.positions - current.positions, ev, ea)

    def _cycle(self, motion: _Motion, current: _Point, now: float, first_sample: bool) -> Feedback | Result | None:
        splines = self.settings.interpolation_method == "splines"
        sampled = motion.sample(self._traj_time, splines)
        ahead = motion.sample(self._traj_time + self._period_ns, splines)
        if sampled is None or ahead is None:
            return None
        desired, segment, past_end = sampled
        since = _seconds(self._traj_time - (motion.start + motion.times[segment]))
        error = self._error(desired, current)
        checking = not motion.holding  # a hold (after a result, a cancel, at start) checks nothing
        path_checked = checking and (not past_end or first_sample)  # the first sample even if it is past the end
        path_ok = not path_checked or bool(np.all(within(error, self.tolerances.path)))
        goal_ok = not (checking and past_end) or bool(np.all(within(error, self.tolerances.goal)))
        goal_time = self.tolerances.goal_time
        late = checking and past_end and not goal_ok and goal_time != 0.0 and since > goal_time
        if path_ok and not late:
            self._write(ahead[0], now)
        actual = JointSample(current.positions, _pad(current.velocities, desired), _pad(current.accelerations, desired))
        feedback = Feedback(now, self.joint_names, desired, actual, error, _seconds(self._traj_time - motion.start))
        if not path_ok or late:
            self._motion = self._hold(current.positions)
        elif past_end and goal_ok and checking:
            self._motion = self._hold(current.positions, motion.points[-1])
        if not self._goal_active:
            return None
        return self._finish(path_ok, goal_ok, late, past_end, since, now) or feedback

    def _finish(self, path_ok: bool, goal_ok: bool, late: bool, past_end: bool, since: float,
                now: float) -> Result | None:
        if not path_ok:
            self._goal_active = False
            return Result("aborted", ErrorCode.PATH_TOLERANCE_VIOLATED, PATH_VIOLATED, now)
        if not past_end:
            return None
        if goal_ok:
            self._goal_active = False
            return Result("succeeded", ErrorCode.SUCCESSFUL, REACHED, now)
        if late:
            self._goal_active = False
            return Result("aborted", ErrorCode.GOAL_TOLERANCE_VIOLATED, GOAL_TIME_EXCEEDED.format(since), now)
        return None


def _pad(values: np.ndarray, like: JointSample) -> np.ndarray:
    return values.copy() if values.size else np.zeros_like(like.positions)
