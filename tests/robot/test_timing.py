"""drgmm_core.robot.timing: the controller's interpolant, the rest-to-rest profile, timing within velocity and
acceleration limits, the approach from the current state. ROS-free."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.timing import (QUINTIC_PEAK_ACCELERATION, QUINTIC_PEAK_VELOCITY, RampProfile, TimedPath,
                                     TimingFailure, approach, interpolant_peaks, join, sample_interpolant, time_path)

TOL = 1e-3  # relative slack of the dense limit checks (the timing samples 16 points per segment)


def dense(tp: TimedPath, per_segment: int = 40) -> tuple[np.ndarray, ...]:
    """The controller's curve through the points, ``per_segment`` samples in each segment."""
    t = np.unique(np.concatenate([np.linspace(a, b, per_segment + 1) for a, b in zip(tp.times[:-1], tp.times[1:])]))
    return (t, *sample_interpolant(tp.times, tp.positions, tp.velocities, tp.accelerations, t))


def within(tp: TimedPath, vmax, amax) -> tuple[float, float]:
    """Largest |qdot| / vmax and |qddot| / amax on the dense curve."""
    _, _, qd, qdd = dense(tp)
    return float(np.max(np.abs(qd) / vmax)), float(np.max(np.abs(qdd) / amax))


def wavy_path(T: int = 60, n: int = 3, scale: float = 1.0) -> np.ndarray:
    s = np.linspace(0.0, 1.0, T)[:, None]
    return scale * np.hstack([np.sin(3.0 * s + k) * (k + 1) * 0.4 for k in range(n)])


# ------------------------------------------------------------------ the controller's interpolant
def _reference_quintic(h, p0, v0, a0, p1, v1, a1, tau):
    """An independent quintic Hermite: solve the 6x6 system of the end conditions in time t (not normalised)."""
    rows = lambda t: [[t ** k for k in range(6)], [k * t ** (k - 1) if k else 0.0 for k in range(6)],
                      [k * (k - 1) * t ** (k - 2) if k > 1 else 0.0 for k in range(6)]]
    c = np.linalg.solve(np.array(rows(0.0) + rows(h)), np.array([p0, v0, a0, p1, v1, a1]))
    return (np.polyval(c[::-1], tau), np.polyval(np.polyder(c[::-1]), tau), np.polyval(np.polyder(c[::-1], 2), tau))


def test_interpolant_is_the_quintic_hermite_of_each_segment():
    rng = np.random.default_rng(0)
    times = np.array([0.0, 0.4, 1.5, 1.6, 3.0])
    P, V, A = rng.normal(size=(3, 5, 2))
    t = np.linspace(0.0, 3.0, 301)
    q, qd, qdd = sample_interpolant(times, P, V, A, t)
    for m, tm in enumerate(t[:-1]):
        i = min(np.searchsorted(times, tm, side="right") - 1, 3)
        for j in range(2):
            ref = _reference_quintic(times[i + 1] - times[i], P[i, j], V[i, j], A[i, j], P[i + 1, j], V[i + 1, j],
                                     A[i + 1, j], tm - times[i])
            np.testing.assert_allclose([q[m, j], qd[m, j], qdd[m, j]], ref, rtol=1e-9, atol=1e-9)
    # at the points the curve has the points' values (end of the trajectory: the last point as given)
    q, qd, qdd = sample_interpolant(times, P, V, A, times)
    np.testing.assert_allclose(q, P, atol=1e-12)
    np.testing.assert_allclose(qd, V, atol=1e-12)
    np.testing.assert_allclose(qdd, A, atol=1e-12)
    # continuity: just before a point equals the point
    q, qd, qdd = sample_interpolant(times, P, V, A, times[1:] - 1e-9)
    np.testing.assert_allclose(q, P[1:], atol=1e-6)
    np.testing.assert_allclose(qd, V[1:], atol=1e-5)


def test_interpolant_reproduces_a_quintic_polynomial_exactly():
    c = np.array([0.3, -1.0, 0.5, 2.0, -1.5, 0.25])  # q(t) = sum c_k t^k
    poly = np.polynomial.Polynomial(c)
    times = np.array([0.0, 0.3, 0.9, 2.0])
    P = poly(times)[:, None]
    V = poly.deriv()(times)[:, None]
    A = poly.deriv(2)(times)[:, None]
    t = np.linspace(0.0, 2.0, 97)
    q, qd, qdd = sample_interpolant(times, P, V, A, t)
    np.testing.assert_allclose(q[:, 0], poly(t), atol=1e-10)
    np.testing.assert_allclose(qd[:, 0], poly.deriv()(t), atol=1e-9)
    np.testing.assert_allclose(qdd[:, 0], poly.deriv(2)(t), atol=1e-8)


def test_interpolant_peaks_are_the_dense_maxima():
    rng = np.random.default_rng(1)
    times = np.cumsum(rng.uniform(0.1, 0.5, 12)) - 0.1
    P, V, A = rng.normal(size=(3, 12, 4))
    pv, pa = interpolant_peaks(times, P, V, A)
    t = np.linspace(times[0], times[-1], 20001)
    _, qd, qdd = sample_interpolant(times, P, V, A, t)
    np.testing.assert_allclose(pv, np.abs(qd).max(0), rtol=1e-2)  # random, wild segments: 16 samples within 1 %
    np.testing.assert_allclose(pa, np.abs(qdd).max(0), rtol=1e-2)
    assert np.all(pv <= np.abs(qd).max(0) * (1 + 1e-9)) and np.all(pa <= np.abs(qdd).max(0) * (1 + 1e-9))


def test_interpolant_refuses_bad_points():
    with pytest.raises(DrgmmInputError, match="strictly increasing"):
        sample_interpolant([0.0, 1.0, 1.0], np.zeros((3, 1)), np.zeros((3, 1)), np.zeros((3, 1)), [0.5])
    with pytest.raises(DrgmmInputError, match="needs positions"):
        interpolant_peaks([0.0, 1.0], np.zeros((2, 2)), np.zeros((2, 1)), np.zeros((2, 2)))


# ------------------------------------------------------------------ the profile
@pytest.mark.parametrize("ramp", [0.05, 0.1, 0.25, 0.5])
def test_ramp_profile_starts_and_ends_at_rest(ramp):
    prof = RampProfile(ramp)
    u = np.linspace(0.0, 1.0, 200001)
    s, ds, dds = prof(u)
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) > 0)
    assert ds[0] == ds[-1] == 0.0 and dds[0] == dds[-1] == 0.0
    np.testing.assert_allclose(np.gradient(s, u), ds, atol=1e-6)
    np.testing.assert_allclose(np.gradient(ds, u), dds, atol=5e-3 / ramp)  # sigma'' has kinks (jerk steps)
    assert ds.max() == pytest.approx(prof.rate) and prof.rate == pytest.approx(1.0 / (1.0 - ramp))
    assert np.abs(dds).max() == pytest.approx(1.5 * prof.rate / ramp, rel=1e-6)
    np.testing.assert_allclose(prof.inverse(s), u, atol=1e-12)


def test_ramp_profile_refuses_a_bad_ramp():
    for bad in (0.0, 0.6, -0.1):
        with pytest.raises(DrgmmInputError):
            RampProfile(bad)


# ------------------------------------------------------------------ time_path
def test_timed_path_ends_at_rest_and_keeps_the_points():
    Q = wavy_path()
    tp = time_path(Q, 10.0, 10.0, 4.0)
    assert isinstance(tp, TimedPath)
    np.testing.assert_array_equal(tp.positions, Q)
    assert tp.times[0] == 0.0 and tp.duration == pytest.approx(4.0) and np.all(np.diff(tp.times) > 0)
    for k in (0, -1):
        np.testing.assert_array_equal(tp.velocities[k], 0.0)
        np.testing.assert_array_equal(tp.accelerations[k], 0.0)


def test_timed_path_follows_the_path_at_the_profile_rate():
    """For an analytic path q(s) the points carry (nearly) the exact derivatives of q(sigma(t / tau))."""
    s = np.linspace(0.0, 1.0, 201)
    Q = np.c_[np.sin(2.0 * s), s ** 2]
    tau, prof = 5.0, RampProfile(0.2)
    tp = time_path(Q, np.inf, np.inf, tau, ramp=0.2)
    u = tp.times / tau
    sig, ds, dds = prof(u)
    np.testing.assert_allclose(sig, s, atol=1e-12)
    dq = np.c_[2.0 * np.cos(2.0 * s), 2.0 * s]
    ddq = np.c_[-4.0 * np.sin(2.0 * s), np.full_like(s, 2.0)]
    np.testing.assert_allclose(tp.velocities, dq * ds[:, None] / tau, atol=1e-4)
    np.testing.assert_allclose(tp.accelerations, (ddq * ds[:, None] ** 2 + dq * dds[:, None]) / tau ** 2, atol=2e-3)


def test_timed_path_velocities_are_the_derivatives_of_the_controller_curve():
    tp = time_path(wavy_path(), 2.0, 3.0, 6.0)
    t, q, qd, qdd = dense(tp, 60)
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[1:-1], qd[1:-1], atol=2e-3)
    np.testing.assert_allclose(np.gradient(qd, t, axis=0)[1:-1], qdd[1:-1], atol=2e-2)


def test_timed_path_is_stretched_to_the_limits():
    Q = wavy_path(scale=3.0)
    vmax, amax = np.array([1.0, 2.0, 3.0]), np.array([2.0, 1.0, 5.0])
    tp = time_path(Q, vmax, amax, 1.0, max_duration=100.0)
    assert isinstance(tp, TimedPath) and tp.duration > 1.0
    rv, ra = within(tp, vmax, amax)
    assert rv <= 1 + TOL and ra <= 1 + TOL
    assert max(rv, ra) == pytest.approx(1.0, abs=TOL)  # the binding limit is reached: no slower than needed
    # velocity-bound or acceleration-bound: the duration scales as 1/v and 1/sqrt(a)
    only_v = time_path(Q, vmax, np.inf, 1.0, 100.0)
    only_a = time_path(Q, np.inf, amax, 1.0, 100.0)
    assert tp.duration == pytest.approx(max(only_v.duration, only_a.duration))
    assert time_path(Q, vmax / 2, np.inf, 1.0, 100.0).duration == pytest.approx(2 * only_v.duration)
    assert time_path(Q, np.inf, amax / 4, 1.0, 100.0).duration == pytest.approx(2 * only_a.duration)


def test_timed_path_within_the_limits_keeps_its_duration():
    Q = wavy_path(scale=0.1)
    tp = time_path(Q, 2.0, 2.0, 10.0, max_duration=30.0)
    assert tp.duration == 10.0
    rv, ra = within(tp, 2.0, 2.0)
    assert rv < 0.5 and ra < 0.5


def test_timed_path_refuses_beyond_the_allowed_duration():
    Q = wavy_path(scale=3.0)
    need = time_path(Q, 1.0, np.inf, 1.0, 1e6).duration
    f = time_path(Q, 1.0, np.inf, 1.0, max_duration=0.5 * need)
    assert isinstance(f, TimingFailure) and f.reason == "velocity_limits"
    assert f.needed == pytest.approx(need) and f.allowed == 0.5 * need and f.joint == 2  # the largest swing
    f = time_path(Q, np.inf, 0.5, 1.0)  # max_duration default: the duration itself, no stretching
    assert isinstance(f, TimingFailure) and f.reason == "acceleration_limits" and f.allowed == 1.0


def test_timed_path_without_limits_and_degenerate_paths():
    tp = time_path(np.zeros((5, 2)), 1.0, 1.0, 3.0)  # not moving: any duration is fine
    assert tp.duration == 3.0 and not np.any(tp.velocities) and not np.any(tp.accelerations)
    two = time_path(np.array([[0.0], [1.0]]), np.inf, 0.0, 2.0)  # 0: no limit
    assert two.duration == 2.0 and np.all(two.velocities == 0.0)
    for bad in (np.zeros((1, 2)), np.array([[0.0], [np.nan]]), np.zeros(3)):
        with pytest.raises(DrgmmInputError):
            time_path(bad, 1.0, 1.0, 1.0)
    with pytest.raises(DrgmmInputError):
        time_path(wavy_path(), [1.0, 2.0], 1.0, 1.0)  # 2 limits for 3 joints
    with pytest.raises(DrgmmInputError):
        time_path(wavy_path(), 1.0, 1.0, 0.0)


# ------------------------------------------------------------------ approach and join
def test_approach_from_rest_is_the_minimum_jerk_quintic():
    q0, q1 = np.array([0.0, 1.0, -0.5]), np.array([0.6, 0.8, 0.5])
    vmax, amax = np.array([2.0, 2.0, 2.0]), np.array([1.0, 1.0, 1.0])
    a = approach(q0, q1, vmax, amax, spacing=0.1)
    d = np.abs(q1 - q0)
    expect = max(np.max(QUINTIC_PEAK_VELOCITY * d / vmax), math.sqrt(np.max(QUINTIC_PEAK_ACCELERATION * d / amax)))
    assert a.duration == pytest.approx(expect)
    np.testing.assert_array_equal(a.positions[0], q0)
    np.testing.assert_allclose(a.positions[-1], q1, atol=1e-12)
    assert not np.any(a.velocities[[0, -1]]) and not np.any(a.accelerations[[0, -1]])
    assert np.all(np.diff(a.times) <= 0.1 + 1e-12) and len(a.times) == math.ceil(expect / 0.1) + 1
    u = a.times / a.duration  # every point on 10 u^3 - 15 u^4 + 6 u^5
    np.testing.assert_allclose(a.positions, q0 + np.outer(10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5, q1 - q0), atol=1e-12)
    rv, ra = within(a, vmax, amax)
    assert ra == pytest.approx(1.0, abs=TOL) and rv <= 1 + TOL


def test_approach_farther_is_longer_and_has_a_floor():
    q0 = np.zeros(2)
    near = approach(q0, [0.05, 0.0], 2.0, 2.0, min_duration=0.1, spacing=0.1)
    far = approach(q0, [1.5, -1.0], 2.0, 2.0, min_duration=0.1, spacing=0.1)
    assert far.duration > near.duration >= 0.1
    assert approach(q0, q0, 2.0, 2.0, min_duration=0.25).duration == 0.25  # already there: the floor


def test_approach_from_a_moving_arm_starts_with_its_velocity():
    q0, q1, v0 = np.array([0.0, 0.0]), np.array([0.4, -0.2]), np.array([-0.8, 0.3])
    vmax, amax = 1.0, 2.0
    a = approach(q0, q1, vmax, amax, v_from=v0, spacing=0.05)
    np.testing.assert_array_equal(a.velocities[0], v0)
    np.testing.assert_allclose(a.positions[-1], q1, atol=1e-12)
    assert not np.any(a.velocities[-1]) and not np.any(a.accelerations[-1])
    rv, ra = within(a, vmax, amax)
    assert rv <= 1 + TOL and ra <= 1 + TOL
    f = approach(q0, q1, vmax, amax, v_from=[1.5, 0.0])  # already faster than its limit
    assert isinstance(f, TimingFailure) and f.reason == "velocity_limits" and math.isinf(f.needed) and f.joint == 0
    f = approach(q0, [3.0, 0.0], vmax, amax, max_duration=1.0)
    assert isinstance(f, TimingFailure) and f.needed > 1.0


def test_join_runs_one_after_the_other():
    Q = wavy_path(T=30, n=2)
    motion = time_path(Q, 2.0, 2.0, 3.0, 100.0)
    a = approach(Q[0] + 0.3, Q[0], 2.0, 2.0, spacing=0.1)
    both = join(a, motion)
    assert len(both.times) == len(a.times) + len(Q) - 1 and np.all(np.diff(both.times) > 0)
    np.testing.assert_allclose(both.times[len(a.times) - 1:], a.duration + motion.times)
    np.testing.assert_array_equal(both.positions[len(a.times) - 1:], Q)
    np.testing.assert_array_equal(both.peak_velocity, np.maximum(a.peak_velocity, motion.peak_velocity))
    rv, ra = within(both, 2.0, 2.0)
    assert rv <= 1 + TOL and ra <= 1 + TOL
    with pytest.raises(DrgmmInputError, match="does not start"):
        join(motion, a)


def test_the_policy_checks_the_curve_the_simulated_arm_runs():
    """The timing's interpolant (which the limits are checked on) equals the simulated controller's spline
    (drgmm_core.sim.jtc.trajectory.interpolate) on every segment of a timed trajectory with an approach."""
    from drgmm_core.robot.joint_trajectory import TrajectoryPoint
    from drgmm_core.sim.jtc.trajectory import interpolate

    Q = wavy_path(T=25, n=3)
    tp = join(approach(Q[0] + 0.4, Q[0], 1.0, 2.0, spacing=0.2), time_path(Q, 1.0, 2.0, 4.0, 100.0))
    pts = [TrajectoryPoint(t, p, v, a) for t, p, v, a in zip(tp.times, tp.positions, tp.velocities,
                                                              tp.accelerations)]
    for k in range(len(pts) - 1):
        h = pts[k + 1].time_from_start - pts[k].time_from_start
        for x in (0.1, 0.37, 0.5, 0.83):
            ours = sample_interpolant(tp.times, tp.positions, tp.velocities, tp.accelerations,
                                      [pts[k].time_from_start + x * h])
            arm = interpolate(h, pts[k], pts[k + 1], x * h)
            for mine, theirs in zip(ours, (arm.positions, arm.velocities, arm.accelerations)):
                np.testing.assert_allclose(mine[0], theirs, rtol=1e-9, atol=1e-9)


def test_the_control_loops_quintic_is_the_interpolants_on_one_segment():
    from drgmm_core.robot.timing import quintic_segment, sample_interpolant

    rng = np.random.default_rng(11)
    for _ in range(100):
        h = rng.uniform(0.01, 3.0)
        P, V, A = rng.normal(size=(3, 2, 7))
        tau = rng.uniform(-0.5, h + 0.5)
        fast = quintic_segment(h, (P[0], V[0], A[0]), (P[1], V[1], A[1]), tau)
        ref = sample_interpolant([0.0, h], P, V, A, [min(max(tau, 0.0), h)])
        for x, y in zip(fast, ref):
            np.testing.assert_allclose(x, y[0], rtol=1e-9, atol=1e-9)
