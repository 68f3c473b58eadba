"""The trajectory the controller follows and the spline it samples it with (the real controller's
``trajectory.cpp``): linear, cubic or quintic segments by the fields the points carry, points without positions
deduced from their derivatives, the state the trajectory leaves from.

Inside, times are integer nanoseconds, as the real one's ``rclcpp::Time``: a motion then samples the same instants
relative to its start whatever the clock's value when it starts (in float seconds, the 2 s of a motion that starts
at cycle 77 of a 100 Hz clock come out one cycle longer than the same motion's at cycle 0).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from ...robot.joint_trajectory import JointSample, TrajectoryPoint
from ...robot.timing import quintic_at, quintic_coefficients, quintic_segment


@dataclass
class Point:
    """A mutable trajectory point in the controller's joint order (fields may be empty, as in the message).

    Attributes
    ----------
    time : float
        Seconds from the trajectory's start.
    positions, velocities, accelerations : array (n,) or (0,)
    """

    time: float
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    def copy(self) -> "Point":
        """A copy that shares no array with this point.

        Returns
        -------
        Point
        """
        return Point(self.time, self.positions.copy(), self.velocities.copy(), self.accelerations.copy())


def interpolate(duration: float, a: Point | TrajectoryPoint, b: Point | TrajectoryPoint,
                elapsed: float) -> JointSample:
    """The real controller's variable-degree spline between two points, ``elapsed`` s after ``a``.

    Linear in position when either point lacks velocities; cubic (positions and velocities matched at both
    ends) when both have velocities but not both accelerations; quintic (positions, velocities, accelerations
    matched) when both have all three. Outside [0, duration] the time is clamped and the segment is treated as
    linear (the real controller does so). Both points with accelerations but not velocities is refused by
    :func:`~.validation.validate_goal`.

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


def _quintic(a: Point | TrajectoryPoint, b: Point | TrajectoryPoint) -> bool:
    """Whether :func:`interpolate` joins ``a`` and ``b`` by the quintic: both carry velocities and accelerations."""
    return bool(a.velocities.size and b.velocities.size and a.accelerations.size and b.accelerations.size)


def _deduce(first: Point, second: Point, dt: float) -> None:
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


def _full(point: Point) -> JointSample:
    n = point.positions.size
    def pad(v):
        return v.copy() if v.size else np.zeros(n)
    return JointSample(point.positions.copy(), pad(point.velocities), pad(point.accelerations))


def to_ns(seconds: float) -> int:
    """``seconds`` as integer nanoseconds (the real controller's ``rclcpp::Time`` / ``Duration``).

    Parameters
    ----------
    seconds : float

    Returns
    -------
    int
    """
    return int(round(float(seconds) * 1e9))


def to_seconds(ns: int) -> float:
    """Integer nanoseconds as seconds (the inverse of :func:`to_ns`).

    Parameters
    ----------
    ns : int

    Returns
    -------
    float
    """
    return ns / 1e9


class Motion:
    """A trajectory being followed (the real controller's ``Trajectory``): its points in the controller's joint
    order, the state it starts from (set at its first sample) and its start time (the header stamp, or the first
    sample's time). Times in integer nanoseconds: ``start``, ``before_time``, ``times`` (the points'
    time_from_start).

    Parameters
    ----------
    points : list of Point
        In the controller's joint order; points without positions are filled when sampled.
    stamp : float
        The header stamp (s); 0 = start at the first sample.
    holding : bool
        Whether this motion only holds a position (no tolerance is checked on it).
    """

    def __init__(self, points: list[Point], stamp: float, holding: bool) -> None:
        self.points = points
        self.times = [to_ns(p.time) for p in points]
        self.start = to_ns(stamp)
        self.holding = holding
        self.before: Point | None = None
        self.before_time = 0
        self._quintics: dict[int, np.ndarray] = {}  # segment (-1: from the state before) -> its coefficients

    @property
    def sampled(self) -> bool:
        """Whether the state the motion leaves from is set (it has been sampled)."""
        return self.before is not None

    def set_before(self, time: int, state: Point, now: int) -> None:
        """The state the motion leaves from (at ``time``, ns), set at its first sample (at ``now``, ns: its start
        when it has no stamp); a derivative the first point has and the state lacks starts at 0.

        Parameters
        ----------
        time : int
            When the motion leaves ``state`` (ns).
        state : Point
            The state it leaves from (copied).
        now : int
            The first sample's time (ns).
        """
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
        point), and whether ``t`` is past the last point.

        Parameters
        ----------
        t : int
            The time to sample (ns).
        splines : bool
            Interpolate (the ``splines`` method); False: each segment commands its end point.

        Returns
        -------
        tuple (JointSample, int, bool) or None
            None before the state the motion leaves from, or at the end when the last point cannot be filled.
        """
        if t < self.before_time:
            return None
        pts, first_time = self.points, self.start + self.times[0]
        if t < first_time:
            if not splines:
                return _full(self.before), 0, False
            span = to_seconds(first_time - self.before_time)
            _deduce(self.before, pts[0], span)
            return self._interpolate(-1, span, self.before, pts[0], to_seconds(t - self.before_time)), 0, False
        k = bisect.bisect_right(self.times, t - self.start) - 1  # the segment [times[k], times[k + 1]) holding t
        if k < len(pts) - 1:  # (the times increase strictly: validate_goal)
            t0, t1 = self.start + self.times[k], self.start + self.times[k + 1]
            if not splines:
                return _full(pts[k + 1]), k, False
            _deduce(pts[k], pts[k + 1], to_seconds(t1 - t0))
            return self._interpolate(k, to_seconds(t1 - t0), pts[k], pts[k + 1], to_seconds(t - t0)), k, False
        last = len(pts) - 1
        if not pts[last].positions.size and last > 0 and pts[last - 1].positions.size:
            _deduce(pts[last - 1], pts[last], pts[last].time - pts[last - 1].time)
        if not pts[last].positions.size:
            return None
        return _full(pts[last]), last, True

    def _interpolate(self, segment: int, duration: float, a: Point, b: Point, elapsed: float) -> JointSample:
        """:func:`interpolate` on one of this motion's segments; a quintic segment's coefficients are computed at
        its first sample and kept (its points no longer change once sampled: they are filled by then)."""
        if not _quintic(a, b) or duration <= 0.0 or not 0.0 <= elapsed <= duration:
            return interpolate(duration, a, b, elapsed)
        c = self._quintics.get(segment)
        if c is None:
            c = self._quintics[segment] = quintic_coefficients(
                duration, (a.positions, a.velocities, a.accelerations), (b.positions, b.velocities, b.accelerations))
        return JointSample(*quintic_at(c, duration, elapsed))
