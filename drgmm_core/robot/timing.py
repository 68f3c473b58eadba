"""Timing of joint paths for a joint_trajectory_controller: times, velocities and accelerations that start and end
at rest and keep every joint within its velocity and acceleration limits (ROS-free).

The controller's interpolant
----------------------------
ros2_control's ``joint_trajectory_controller`` (Jazzy, ros2_controllers 4.x; ``Trajectory::interpolate_between_points``
in ``joint_trajectory_controller/src/trajectory.cpp``) joins consecutive points with one polynomial per joint and
segment whose degree depends on what the points carry: a straight line for positions only, the cubic matching
positions and velocities at both ends when both points have velocities, the quintic matching positions, velocities
and accelerations when both have accelerations too. Every trajectory of this module carries all three, so the arm
follows the quintic Hermite segments :func:`sample_interpolant` evaluates: the velocities and accelerations written
at the points are exactly the derivatives of the curve the controller runs, and the limits are checked on that curve
(:func:`interpolant_peaks`, sampled densely between the points), not only at the points.

The timing (docs/derivations.md, section 7)
-------------------------------------------
A joint path Q (T, n) sampled at uniform phase s_i = i / (T - 1) (the policy's IK waypoints), with its phase
derivatives q'(s_i), q''(s_i) from central differences, is run as q(sigma(t / tau)): ``sigma`` (:class:`RampProfile`) a smooth
trapezoid of the phase rate (rest, a ramp up over a fraction ``ramp`` of the time, constant rate, a ramp down,
rest), so velocity and acceleration are zero at both ends. Scaling tau scales every velocity by 1 / tau and every
acceleration by 1 / tau^2, on the points and on the controller's quintics alike, so the shortest duration within the
limits comes from one evaluation at tau = 1 (:func:`time_path`); a motion is stretched past its nominal duration when
the limits need it, up to a largest allowed duration, beyond which it is refused (:class:`TimingFailure`).

The approach from the arm's current state to the start of a path (:func:`approach`) is one quintic segment in joint
space from (q, qdot, 0) to (q_start, 0, 0), as short as the limits allow; its intermediate points are samples of the
same quintic, which the controller reproduces exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import DrgmmInputError

#: samples per segment (inside it, beside its two points) where the limits are checked on the controller's curve
CHECK_SAMPLES = 16
#: relative slack of the limit checks (rounding of the exact time scaling)
LIMIT_SLACK = 1e-9
#: peak |sigma'| and |sigma''| of the rest-to-rest quintic (minimum jerk) 10 u^3 - 15 u^4 + 6 u^5
QUINTIC_PEAK_VELOCITY = 1.875
QUINTIC_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)


# ============================================================================ the controller's interpolant
#: the quintic of a segment in its normalised time x = (t - t0) / h: coefficients c_0..c_5 (rows) from the data
#: w = [p0, p1 - p0, h v0, h v1, h^2 a0, h^2 a1] (columns) that it matches at x = 0 and x = 1 (derivations section 7)
_HERMITE = np.array([
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.5, 0.0],
    [0.0, 10.0, -6.0, -4.0, -1.5, 0.5],
    [0.0, -15.0, 8.0, 7.0, 1.5, -1.0],
    [0.0, 6.0, -3.0, -3.0, -0.5, 0.5],
])


def _segment_data(h: np.ndarray, P0, V0, A0, P1, V1, A1) -> np.ndarray:
    """The data w (6, S, n) of :data:`_HERMITE` for segments of durations ``h`` (S, 1) and end states (S, n)."""
    return np.stack([P0, P1 - P0, h * V0, h * V1, h * h * A0, h * h * A1])


def _basis(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """p, p', p'' of the segment quintic at normalised times x (K,) as linear maps (K, 6) of its data w."""
    x = np.asarray(x, float).reshape(-1, 1)
    k = np.arange(6)
    powers = x ** k  # (K, 6): x^k
    d1 = k * x ** np.maximum(k - 1, 0)
    d2 = k * (k - 1) * x ** np.maximum(k - 2, 0)
    return powers @ _HERMITE, d1 @ _HERMITE, d2 @ _HERMITE


def _check_points(times, positions, velocities, accelerations) -> tuple[np.ndarray, ...]:
    t = np.asarray(times, float).reshape(-1)
    P, V, A = (np.asarray(x, float) for x in (positions, velocities, accelerations))
    if P.ndim != 2 or P.shape[0] != len(t) or V.shape != P.shape or A.shape != P.shape or len(t) < 1:
        raise DrgmmInputError(f"a trajectory of {len(t)} times needs positions, velocities and accelerations "
                              f"(T, n), got {P.shape}, {V.shape}, {A.shape}")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise DrgmmInputError("trajectory times must be strictly increasing")
    return t, P, V, A


def sample_interpolant(times, positions, velocities, accelerations, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The curve a joint_trajectory_controller runs through these points (quintic Hermite segments), at times ``t``.

    Parameters
    ----------
    times : array-like, shape (T,)
        Strictly increasing ``time_from_start`` of the points (s).
    positions, velocities, accelerations : array-like, shape (T, n)
    t : array-like, shape (M,)
        Sample times (s); before the first point the first point, after the last one the last point (as given).

    Returns
    -------
    q, qdot, qddot : ndarray, shape (M, n)
    """
    tp, P, V, A = _check_points(times, positions, velocities, accelerations)
    t = np.asarray(t, float).reshape(-1)
    if len(tp) == 1:
        return (np.repeat(P, len(t), 0), np.repeat(V, len(t), 0), np.repeat(A, len(t), 0))
    i = np.clip(np.searchsorted(tp, t, side="right") - 1, 0, len(tp) - 2)
    h = (tp[i + 1] - tp[i])[:, None]
    w = _segment_data(h, P[i], V[i], A[i], P[i + 1], V[i + 1], A[i + 1])  # (6, M, n)
    b0, b1, b2 = _basis(np.clip((t - tp[i]) / h[:, 0], 0.0, 1.0))  # (M, 6) each
    q = np.einsum("mk,kmn->mn", b0, w)
    qd = np.einsum("mk,kmn->mn", b1, w) / h
    qdd = np.einsum("mk,kmn->mn", b2, w) / (h * h)
    after = t >= tp[-1]
    q[after], qd[after], qdd[after] = P[-1], V[-1], A[-1]
    return q, qd, qdd


def quintic_segment(duration: float, start, end, elapsed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`sample_interpolant` on one segment at one time, for a control loop: the same quintic (the same
    Hermite data and basis), without the general path's checks and batching (cheaper: docs/core_figures.md):
    :func:`quintic_at` of :func:`quintic_coefficients` (their parameters), ``elapsed`` s after ``start``
    (clamped to [0, duration]).

    Parameters
    ----------
    duration : float
        The segment's duration (s).
    start, end : tuple of (n,) arrays
        Position, velocity and acceleration at its ends.
    elapsed : float
        Seconds after ``start``.

    Returns
    -------
    q, qdot, qddot : ndarray, shape (n,)
    """
    return quintic_at(quintic_coefficients(duration, start, end), duration, elapsed)


def quintic_coefficients(duration: float, start, end) -> np.ndarray:
    """The power-basis coefficients of one segment's quintic in its normalised time x = elapsed / duration (the
    :data:`_HERMITE` map of its data), to evaluate it at many times with :func:`quintic_at`.

    Parameters
    ----------
    duration : float
        Seconds from ``start`` to ``end``, > 0.
    start, end : tuple of three array-like, shape (n,)
        (positions, velocities, accelerations) of the segment's points.

    Returns
    -------
    ndarray, shape (6, n)
        Row k multiplies x^k.
    """
    h = float(duration)
    (p0, v0, a0), (p1, v1, a1) = ((np.asarray(x, float) for x in pt) for pt in (start, end))
    return _HERMITE @ _segment_data(h, p0, v0, a0, p1, v1, a1)


def quintic_at(coefficients: np.ndarray, duration: float, elapsed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration of a segment's quintic (:func:`quintic_coefficients`, shape (6, n))
    ``elapsed`` s after its start (clamped to [0, duration]); each of shape (n,).

    Parameters
    ----------
    coefficients : (6, n) array
        The segment's quintic.
    duration : float
        Its duration (s).
    elapsed : float
        Seconds after its start.

    Returns
    -------
    q, qdot, qddot : (n,) array
    """
    h = float(duration)
    x = min(max(float(elapsed) / h, 0.0), 1.0)
    x2, x3 = x * x, x * x * x
    basis = np.array([[1.0, x, x2, x3, x3 * x, x3 * x2],  # x^k, its first and second derivatives
                      [0.0, 1.0, 2 * x, 3 * x2, 4 * x3, 5 * x3 * x],
                      [0.0, 0.0, 2.0, 6 * x, 12 * x2, 20 * x3]])
    q, qd, qdd = basis @ coefficients
    return q, qd / h, qdd / (h * h)


def interpolant_peaks(times, positions, velocities, accelerations, samples: int = CHECK_SAMPLES
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Largest |velocity| and |acceleration| of each joint on the controller's curve through the points.

    Parameters
    ----------
    times : array-like, shape (T,)
    positions, velocities, accelerations : array-like, shape (T, n)
    samples : int
        Evaluations inside each segment, equally spaced, beside the points themselves.

    Returns
    -------
    peak_velocity, peak_acceleration : ndarray, shape (n,)
    """
    tp, P, V, A = _check_points(times, positions, velocities, accelerations)
    peak_v, peak_a = np.max(np.abs(V), axis=0), np.max(np.abs(A), axis=0)
    if len(tp) < 2:
        return peak_v, peak_a
    n = P.shape[1]
    h = np.diff(tp)[:, None]
    w = _segment_data(h, P[:-1], V[:-1], A[:-1], P[1:], V[1:], A[1:]).reshape(6, -1)  # (6, S n)
    hf = np.repeat(h[:, 0], n)  # (S n,): the duration of each column's segment
    _, b1, b2 = _basis(np.arange(1, samples + 1) / (samples + 1))  # (K, 6)
    qd = (b1 @ w) / hf  # (K, S n): velocities at the samples
    qdd = (b2 @ w) / (hf * hf)
    peak_v = np.maximum(peak_v, np.abs(qd).max(axis=0).reshape(-1, n).max(axis=0))
    peak_a = np.maximum(peak_a, np.abs(qdd).max(axis=0).reshape(-1, n).max(axis=0))
    return peak_v, peak_a


# ============================================================================ the phase profile
@dataclass(frozen=True)
class RampProfile:
    """A rest-to-rest phase profile sigma: [0, 1] -> [0, 1] with a smooth trapezoid of the rate sigma'.

    sigma'(u) = c g(u), c = 1 / (1 - ramp), g rising as the smoothstep 3x^2 - 2x^3 (x = u / ramp) over the first
    ``ramp`` of the time, 1 in the middle, falling symmetrically at the end: sigma' and sigma'' vanish at both
    ends, sigma'' is continuous (its largest value 1.5 c / ramp).

    Parameters
    ----------
    ramp : float
        Fraction of the time of each ramp, in (0, 0.5] (0.5: no constant part, a bell of peak rate 2).
    """

    ramp: float = 0.2

    def __post_init__(self) -> None:
        if not (0.0 < float(self.ramp) <= 0.5):
            raise DrgmmInputError(f"ramp must be in (0, 0.5], got {self.ramp!r}")
        object.__setattr__(self, "ramp", float(self.ramp))

    @property
    def rate(self) -> float:
        """c, the constant phase rate of the middle part (the peak of sigma')."""
        return 1.0 / (1.0 - self.ramp)

    def __call__(self, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """sigma(u), sigma'(u), sigma''(u) for u (M,) in [0, 1]."""
        r, c = self.ramp, self.rate
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        end = u > 0.5  # the second half mirrors the first: sigma(1 - u) = 1 - sigma(u)
        w = np.where(end, 1.0 - u, u)
        x = np.minimum(w / r, 1.0)
        on_ramp = w < r
        s = np.where(on_ramp, c * r * (x ** 3 - 0.5 * x ** 4), c * (w - 0.5 * r))
        ds = np.where(on_ramp, c * x * x * (3.0 - 2.0 * x), c)
        dds = np.where(on_ramp, 6.0 * c * x * (1.0 - x) / r, 0.0)
        return np.where(end, 1.0 - s, s), ds, np.where(end, -dds, dds)

    def inverse(self, s) -> np.ndarray:
        """u with sigma(u) = s, for s (M,) in [0, 1] (closed form in the middle, Newton on the ramps).

        Parameters
        ----------
        s : (M,) array
            Values of sigma.

        Returns
        -------
        (M,) array
        """
        r, c = self.ramp, self.rate
        s = np.clip(np.asarray(s, float), 0.0, 1.0)
        end = s > 0.5
        y = np.where(end, 1.0 - s, s)
        on_ramp = y < 0.5 * c * r  # sigma(ramp) = c r / 2
        # ramp: c r (x^3 - x^4 / 2) = y; G(x) = x^3 - x^4/2 is convex on [0, 1] and x^3/2 <= G(x) <= x^3, so Newton
        # from cbrt(2 y') (at or right of the root) decreases monotonically to it
        w = y / c + 0.5 * r
        g = y[on_ramp] / (c * r)
        x = np.minimum(np.cbrt(2.0 * g), 1.0)
        for _ in range(6):
            dg = x * x * (3.0 - 2.0 * x)
            x = np.where(dg > 0, x - (x ** 3 - 0.5 * x ** 4 - g) / np.where(dg > 0, dg, 1.0), x)
        w[on_ramp] = r * np.clip(x, 0.0, 1.0)
        return np.where(end, 1.0 - w, w)


# ============================================================================ timed paths
@dataclass(frozen=True)
class TimedPath:
    """A joint trajectory for the controller: positions, velocities and accelerations at strictly increasing times.

    Attributes
    ----------
    times : ndarray, shape (T,)
        Seconds from the start (times[0] = 0).
    positions, velocities, accelerations : ndarray, shape (T, n)
    peak_velocity, peak_acceleration : ndarray, shape (n,)
        Largest |qdot| and |qddot| of each joint on the controller's curve through the points
        (:func:`interpolant_peaks`).
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    peak_velocity: np.ndarray
    peak_acceleration: np.ndarray

    @property
    def duration(self) -> float:
        """Seconds from the first point to the last."""
        return float(self.times[-1])


@dataclass(frozen=True)
class TimingFailure:
    """A path that cannot be timed within the limits and the allowed duration.

    Attributes
    ----------
    reason : {"velocity_limits", "acceleration_limits"}
        The limit that needs the longer duration.
    needed : float
        Shortest duration within the limits (s; inf when none is, e.g. an arm already faster than its limits).
    allowed : float
        Longest duration allowed (s).
    joint : int
        The joint whose limit binds.
    """

    reason: str
    needed: float
    allowed: float
    joint: int


def _limits(limit, n: int, what: str) -> np.ndarray:
    """A per-joint limit (n,) from a scalar or n values; inf where unlimited (inf, 0 or negative)."""
    a = np.broadcast_to(np.asarray(limit, float), (n,)) if np.ndim(limit) == 0 else np.asarray(limit, float)
    if a.shape != (n,) or np.any(np.isnan(a)):
        raise DrgmmInputError(f"{what} must be one value or {n} values, got {np.shape(limit)}")
    return np.where(a > 0, a, np.inf)


def _binding(peak_v: np.ndarray, peak_a: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> tuple[float, float,
                                                                                                    int, int]:
    """The shortest durations (s) meeting the velocity and the acceleration limits of a path timed over 1 s whose
    peaks are ``peak_v``, ``peak_a``, and the joints that bind them."""
    rv, ra = peak_v / vmax, peak_a / amax
    jv, ja = int(np.argmax(rv)), int(np.argmax(ra))
    return float(rv[jv]), float(math.sqrt(ra[ja])), jv, ja


def _phase_derivatives(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dq/ds and d2q/ds2 (T, n) of a path Q (T, n) at uniform phase s_i = i / (T - 1): second-order central
    differences (one-sided at the ends, where the rest-to-rest profile multiplies them by zero)."""
    T = len(Q)
    d1 = np.gradient(Q, 1.0 / (T - 1), axis=0, edge_order=2 if T > 2 else 1)
    d2 = np.zeros_like(Q)
    if T > 2:
        d2[1:-1] = (Q[2:] - 2.0 * Q[1:-1] + Q[:-2]) * (T - 1) ** 2
        d2[0], d2[-1] = d2[1], d2[-2]
    return d1, d2


def time_path(positions, vmax, amax, duration: float, max_duration: float | None = None, ramp: float = 0.2
              ) -> TimedPath | TimingFailure:
    """Time a joint path to start and end at rest within the limits (module docstring; derivations section 7).

    Parameters
    ----------
    positions : array-like, shape (T, n), T >= 2
        The path at uniform phase (its points become the trajectory's points, in order).
    vmax, amax : float or array-like, shape (n,)
        Velocity (rad/s) and acceleration (rad/s^2) limits per joint (inf, 0 or negative: no limit).
    duration : float
        Nominal duration (s): used when the limits allow it.
    max_duration : float, optional
        Longest duration the motion may be stretched to, to meet the limits (default ``duration``: no stretching;
        a value below ``duration`` counts as ``duration``).
    ramp : float
        Ramp fraction of the :class:`RampProfile`.

    Returns
    -------
    TimedPath or TimingFailure
        The trajectory over max(duration, the shortest duration within the limits); a failure when that exceeds
        max(duration, max_duration).
    """
    Q = np.asarray(positions, float)
    if Q.ndim != 2 or len(Q) < 2 or not np.all(np.isfinite(Q)):
        raise DrgmmInputError(f"a path to time must be finite (T >= 2, n), got {Q.shape}")
    if not (duration > 0 and math.isfinite(duration)):
        raise DrgmmInputError(f"duration must be positive and finite, got {duration!r}")
    n = Q.shape[1]
    vmax, amax = _limits(vmax, n, "vmax"), _limits(amax, n, "amax")
    profile = RampProfile(ramp)
    s = np.linspace(0.0, 1.0, len(Q))
    d1, d2 = _phase_derivatives(Q)
    u = profile.inverse(s)
    _, ds, dds = profile(u)
    V1 = d1 * ds[:, None]  # at tau = 1: qdot = q'(s) sigma', qddot = q''(s) sigma'^2 + q'(s) sigma''
    A1 = d2 * (ds * ds)[:, None] + d1 * dds[:, None]
    peak_v, peak_a = interpolant_peaks(u, Q, V1, A1)
    tau_v, tau_a, jv, ja = _binding(peak_v, peak_a, vmax, amax)
    allowed = max(float(duration), float(max_duration) if max_duration is not None else 0.0)
    needed = max(tau_v, tau_a)
    if needed > allowed * (1.0 + LIMIT_SLACK):
        return TimingFailure("velocity_limits" if tau_v >= tau_a else "acceleration_limits", needed, allowed,
                             jv if tau_v >= tau_a else ja)
    tau = max(float(duration), needed)
    return TimedPath(tau * u, Q, V1 / tau, A1 / (tau * tau), peak_v / tau, peak_a / (tau * tau))


def _segment_peaks(q0, v0, q1, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Peaks of the one quintic from (q0, v0, 0) to (q1, 0, 0) over ``tau`` s, sampled finely."""
    z = np.zeros_like(q0)
    return interpolant_peaks([0.0, tau], np.stack([q0, q1]), np.stack([v0, z]), np.stack([z, z]), 64)


def _approach_duration(q0, v0, q1, vmax, amax, min_duration: float) -> tuple[float, int, str]:
    """Shortest duration (s) of the approach quintic within the limits (inf when none), its binding joint and
    limit. At rest: closed form; moving: from that duration, grown by 25 % until the sampled peaks fit."""
    delta = np.abs(q1 - q0)
    tau_v, tau_a, jv, ja = _binding(QUINTIC_PEAK_VELOCITY * delta, QUINTIC_PEAK_ACCELERATION * delta, vmax, amax)
    tau = max(tau_v, tau_a, float(min_duration), 1e-3)
    joint, limit = (jv, "velocity_limits") if tau_v >= tau_a else (ja, "acceleration_limits")
    if not np.any(v0):
        return tau, joint, limit
    if np.any(np.abs(v0) > vmax * (1.0 + LIMIT_SLACK)):
        return math.inf, int(np.argmax(np.abs(v0) / vmax)), "velocity_limits"
    for _ in range(80):
        pv, pa = _segment_peaks(q0, v0, q1, tau)
        rv, ra = pv / vmax, pa / amax
        if rv.max() <= 1.0 + LIMIT_SLACK and ra.max() <= 1.0 + LIMIT_SLACK:
            return tau, joint, limit
        joint, limit = (int(np.argmax(rv)), "velocity_limits") if rv.max() > ra.max() else \
            (int(np.argmax(ra)), "acceleration_limits")
        tau *= 1.25
    return math.inf, joint, limit


def approach(q_from, q_to, vmax, amax, v_from=None, min_duration: float = 0.0, spacing: float | None = None,
             max_duration: float = math.inf) -> TimedPath | TimingFailure:
    """The joint-space move from the arm's current state to the start of a path, at rest at the end.

    One quintic per joint from (q_from, v_from, 0) to (q_to, 0, 0) (from rest: the minimum-jerk profile), over the
    shortest duration within the limits (at least ``min_duration``), sampled at points about ``spacing`` s apart
    (samples of the same quintic, which the controller reproduces exactly).

    Parameters
    ----------
    q_from, q_to : array-like, shape (n,)
        Current and target positions.
    vmax, amax : float or array-like, shape (n,)
        Limits as in :func:`time_path`.
    v_from : array-like, shape (n,), optional
        Current velocities (default zero): the first point's velocities.
    min_duration : float
        Shortest approach (s).
    spacing : float, optional
        Time between points (default: only the two ends).
    max_duration : float
        Longest approach allowed (s).

    Returns
    -------
    TimedPath or TimingFailure
        From q_from at t = 0 to q_to at rest; a failure when no duration up to ``max_duration`` meets the limits.
    """
    q0, q1 = np.asarray(q_from, float).reshape(-1), np.asarray(q_to, float).reshape(-1)
    n = len(q0)
    v0 = np.zeros(n) if v_from is None else np.asarray(v_from, float).reshape(-1)
    if q1.shape != (n,) or v0.shape != (n,) or not np.all(np.isfinite(np.r_[q0, q1, v0])):
        raise DrgmmInputError(f"approach needs finite q_from, q_to, v_from of {n} values")
    vmax, amax = _limits(vmax, n, "vmax"), _limits(amax, n, "amax")
    tau, joint, limit = _approach_duration(q0, v0, q1, vmax, amax, min_duration)
    if math.isinf(tau) or tau > max_duration:
        return TimingFailure(limit, tau, float(max_duration), joint)
    m = 2 if not spacing or spacing <= 0 else max(2, int(math.ceil(tau / spacing - 1e-9)) + 1)
    t = np.linspace(0.0, tau, m)
    z = np.zeros(n)
    q, qd, qdd = sample_interpolant([0.0, tau], np.stack([q0, q1]), np.stack([v0, z]), np.stack([z, z]), t)
    qd[-1], qdd[-1] = 0.0, 0.0
    return TimedPath(t, q, qd, qdd, *_segment_peaks(q0, v0, q1, tau))


def join(first: TimedPath, second: TimedPath) -> TimedPath:
    """``first`` then ``second`` (which starts where and as ``first`` ends: its first point is dropped).

    Parameters
    ----------
    first, second : TimedPath
        second.positions[0] equals first.positions[-1] (within 1e-9).

    Returns
    -------
    TimedPath
        times (T1 + T2 - 1,); the peaks are the larger of the two.
    """
    if not np.allclose(first.positions[-1], second.positions[0], rtol=0, atol=1e-9):
        raise DrgmmInputError("join: the second path does not start where the first ends")
    t0 = first.times[-1]
    return TimedPath(np.r_[first.times, t0 + second.times[1:]], np.vstack([first.positions, second.positions[1:]]),
                     np.vstack([first.velocities, second.velocities[1:]]),
                     np.vstack([first.accelerations, second.accelerations[1:]]),
                     np.maximum(first.peak_velocity, second.peak_velocity),
                     np.maximum(first.peak_acceleration, second.peak_acceleration))
