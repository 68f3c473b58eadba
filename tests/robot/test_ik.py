"""The one CLIK of drgmm_core (drgmm_core.robot.ik): damped least squares with joint limits through waypoints, its
settings and result, the frame Jacobian, and that the policy and the feeding experiment run this solver."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import drgmm_core
from drgmm_core.errors import DrgmmInputError
from drgmm_core.experiments import feeding as F
from drgmm_core.robot.ik import POS_TOL, RESTART_MARGIN, ROT_TOL, Clik, IKResult, IKSettings
from drgmm_core.robot.kinematics import (PANDA_HOME, build_robot, rotation_angle, split_pose_vectors,
                                         vectors_to_poses)
from drgmm_core.robot.policy import PolicySettings
from drgmm_core.tasks import feeding as W


@pytest.fixture(scope="module")
def panda():
    return W.feeding_robot()


@pytest.fixture(scope="module")
def clik(panda) -> Clik:
    return Clik(panda)


def _targets(poses) -> tuple[np.ndarray, np.ndarray]:
    return np.stack([M.translation for M in poses]), np.stack([M.rotation for M in poses])


# ------------------------------------------------------------------------------------------ one module
def test_only_the_ik_module_calls_the_frame_jacobian():
    root = Path(drgmm_core.__file__).parent
    callers = sorted(str(p.relative_to(root)) for p in root.rglob("*.py")
                     if re.search(r"computeFrameJacobian", p.read_text()))
    assert callers == ["robot/ik.py"]


def test_local_frame_jacobian_matches_finite_differences(panda, clik):
    rng = np.random.default_rng(3)
    q = panda.random_configuration(rng, 0.3)
    J = clik.jacobian(q, "local")
    M0 = panda.fk_se3(q)
    eps = 1e-7
    Jn = np.empty((6, 7))
    for k in range(7):
        dq = np.zeros(7)
        dq[k] = eps
        Jn[:, k] = pin.log6(M0.actInv(panda.fk_se3(q + dq))).vector / eps
    np.testing.assert_allclose(J, Jn, atol=1e-5)
    # world-aligned: the same twist with the linear and angular parts rotated into the base frame
    R = M0.rotation
    np.testing.assert_allclose(clik.jacobian(q, "aligned"), np.vstack([R @ J[:3], R @ J[3:]]), atol=1e-12)


# ------------------------------------------------------------------------------------------ solving
def test_fk_ik_round_trip_on_random_reachable_poses(panda, clik):
    rng = np.random.default_rng(0)
    s = IKSettings(seed=1)
    for _ in range(30):
        q = panda.random_configuration(rng, 0.1)
        target = panda.fk_se3(q)
        res = clik.solve_path(*_targets([target]), q0=PANDA_HOME, settings=s)
        assert res.success, (res.position_error, res.orientation_error)
        assert res.reached.tolist() == [True]
        assert res.position_error[0] < POS_TOL and res.orientation_error[0] < ROT_TOL
        assert panda.within_limits(res.q[0])
        # the reported errors are the true ones
        p, R = panda.fk(res.q[0])
        assert np.linalg.norm(p - target.translation) == pytest.approx(res.position_error[0], abs=1e-12)
        assert rotation_angle(target.rotation.T @ R) == pytest.approx(res.orientation_error[0], abs=1e-9)


def test_path_follows_a_trajectory_with_small_joint_steps(panda, clik):
    z = np.linspace(0, 1, 80)
    Y = np.stack([0.45 + 0.1 * z, 0.2 * np.sin(2 * np.pi * z), 0.25 + 0.1 * z,
                  np.zeros_like(z), 0.5 * z, 0.6 * np.sin(np.pi * z)], axis=1)
    res = clik.solve_path(*split_pose_vectors(Y))
    assert res.success and res.failed_at is None
    assert res.q.shape == (80, 7) and res.reached.all()
    assert res.max_position_error < POS_TOL and res.max_orientation_error_deg < 1.0
    assert res.max_joint_step < 0.15  # continuous joint path, no branch flips
    assert panda.speed_ratio(res.q, 10.0) < 1.0
    # SE3 targets give the same path
    np.testing.assert_allclose(clik.solve_path(*_targets(vectors_to_poses(Y))).q, res.q, atol=1e-9)


def test_unreachable_waypoint_is_reported_without_raising(panda, clik):
    far = pin.SE3(np.eye(3), np.array([1.5, 0.0, 0.4]))  # beyond the Panda's 0.855 m reach
    res = clik.solve_path(*_targets([far]), settings=IKSettings(n_restarts=2))
    assert not res.success and res.failed_at == 0 and not res.limited
    assert res.position_error[0] > 0.3
    assert panda.within_limits(res.q[0])
    ok = panda.fk_se3(PANDA_HOME)
    stopped = clik.solve_path(*_targets([ok, far, ok]), settings=IKSettings(n_restarts=0))
    assert stopped.failed_at == 1 and len(stopped.q) == 2 and stopped.reached.tolist() == [True, False]
    whole = clik.solve_path(*_targets([ok, far, ok]), settings=IKSettings(n_restarts=0), stop_on_failure=False)
    assert whole.failed_at == 1 and whole.reached.tolist() == [True, False, True] and not whole.success


def test_joint_limits_are_respected_and_reported(panda, clik):
    # a pose reached by a configuration with joint 4 beyond its upper limit (-0.0698): the IK must stay inside
    q = PANDA_HOME.copy()
    q[3] = 0.3
    target = panda.fk_se3(q)
    q0 = PANDA_HOME.copy()
    q0[3] = -0.2
    res = clik.solve_path(*_targets([target]), q0=q0, settings=IKSettings(n_restarts=3))
    assert np.all(res.q >= panda.lower) and np.all(res.q <= panda.upper)
    # and a warm start outside the limits is brought inside
    res2 = clik.solve_path(*_targets([panda.fk_se3(PANDA_HOME)]), q0=PANDA_HOME + np.array([0, 0, 0, 5.0, 0, 0, 0]))
    assert res2.success and panda.within_limits(res2.q[0])
    # a pose reachable only outside narrowed limits: not reached, and reported as limited
    narrow = build_robot(tool_offset=W.SPOON_TOOL_OFFSET, tool_frame=W.SPOON_FRAME)
    narrow.lower, narrow.upper = narrow.lower.copy(), narrow.upper.copy()
    narrow.lower[3], narrow.upper[3] = -2.37, -2.34
    q = PANDA_HOME.copy()
    q[3] = -1.8
    res3 = Clik(narrow).solve_path(*_targets([narrow.fk_se3(q)]), settings=IKSettings(n_restarts=2))
    assert res3.failed_at == 0 and res3.limited
    assert np.all(res3.q[0] >= narrow.lower) and np.all(res3.q[0] <= narrow.upper)


def test_the_solver_leaves_the_robot_data_alone(panda, clik):
    target = panda.fk_se3(PANDA_HOME + 0.2)
    before = panda.fk_se3(PANDA_HOME)
    d = panda.data
    M = pin.SE3(d.oMf[panda.frame_id])
    clik.solve_path(*_targets([target]))
    assert np.array_equal(pin.SE3(d.oMf[panda.frame_id]).homogeneous, M.homogeneous)
    np.testing.assert_array_equal(before.homogeneous, M.homogeneous)


def test_bad_input_raises(clik):
    P, R = np.zeros((3, 3)), np.tile(np.eye(3), (3, 1, 1))
    for bad in ((np.zeros((0, 3)), np.zeros((0, 3, 3))), (np.full((3, 3), np.nan), R), (P, R[:2]),
                (np.zeros((3, 2)), R)):
        with pytest.raises(DrgmmInputError):
            clik.solve_path(*bad)
    with pytest.raises(DrgmmInputError):
        clik.solve_path(P, R, q0=np.zeros(6))


# ------------------------------------------------------------------------------------------ settings, result
def test_settings_are_validated():
    for bad in ({"pos_tol": -1.0}, {"max_iter": 2.5}, {"seed": -1}, {"damping": float("nan")},
                {"null_gain": "big"}, {"n_restarts": True}, {"extrapolate": "yes"}):
        with pytest.raises(DrgmmInputError):
            IKSettings(**bad)
    s = IKSettings(max_iter=np.int64(5), damping=np.float32(1e-4))
    assert type(s.max_iter) is int and type(s.damping) is float
    assert s.replace(seed=3).seed == 3 and s.seed == 0


def test_policy_settings_carry_the_ik_settings():
    assert PolicySettings().ik == IKSettings()  # one set of defaults
    st = PolicySettings(pos_tol=2e-3, max_iter=7, seed=9, null_gain=0.0, mode="sample")
    assert st.ik == IKSettings(pos_tol=2e-3, max_iter=7, seed=9, null_gain=0.0)
    assert st.replace(max_step=0.1).ik.max_step == 0.1


def test_result_summaries():
    q = np.array([[0.0, 0.0], [0.1, -0.3], [0.2, -0.2]])
    r = IKResult(q, np.array([1e-4, 2e-4, 5e-5]), np.array([0.0, 0.01, 0.0]), np.array([3, 1, 1]),
                 np.array([True, True, True]), None)
    assert r.success and r.max_position_error == 2e-4
    assert r.max_orientation_error_deg == pytest.approx(np.rad2deg(0.01))
    assert r.max_joint_step == pytest.approx(0.3)


def test_random_configuration_margin_never_leaves_the_limits(panda):
    rng = np.random.default_rng(4)
    narrow = build_robot()
    narrow.lower, narrow.upper = narrow.lower.copy(), narrow.upper.copy()
    narrow.lower[3], narrow.upper[3] = -2.37, -2.34  # narrower than twice the restart margin
    for _ in range(20):
        q = narrow.random_configuration(rng, RESTART_MARGIN)
        assert narrow.within_limits(q, tol=0.0)
        qp = panda.random_configuration(rng, RESTART_MARGIN)
        assert np.all(qp >= panda.lower + RESTART_MARGIN) and np.all(qp <= panda.upper - RESTART_MARGIN)


# ------------------------------------------------------------------------------------------ one solver for all
def test_the_feeding_experiment_runs_the_one_solver(panda):
    rng = np.random.default_rng(5)
    scene = W.random_scene(rng)
    y, ik = F.demonstration(scene, "soup", rng, n_steps=60, robot=panda, return_ik=True)
    assert isinstance(ik, IKResult) and ik.success
    # the demonstrations' feasibility: the solver warm-started from the previous solutions
    np.testing.assert_array_equal(ik.q, Clik(panda, IKSettings(extrapolate=False)).solve_path(
        *split_pose_vectors(y)).q)
    # the evaluation's IK success: the solver with the policy's settings
    policy_ik = Clik(panda, PolicySettings().ik).solve_path(*split_pose_vectors(y))
    m = F.trial_metrics(scene, "soup", y, panda)
    assert m["ik_success"] and m["ik_max_joint_step"] == policy_ik.max_joint_step
    assert m["ik_speed_ratio"] == panda.speed_ratio(policy_ik.q, W.DEMO_DURATION)


def test_the_warm_start_is_extrapolated_or_the_previous_solution(clik):
    z = np.linspace(0, 1, 100)
    Y = np.stack([0.45 + 0.1 * z, 0.2 * z, 0.3 + 0.0 * z, 0.0 * z, 0.3 * z, 0.4 * z], axis=1)
    P, R = split_pose_vectors(Y)
    ext = clik.solve_path(P, R)
    prev = clik.solve_path(P, R, settings=IKSettings(extrapolate=False))
    assert ext.success and prev.success
    # the extrapolated start is second-order accurate: about one step per waypoint, about two from the previous
    assert ext.iterations[2:].sum() < 0.7 * prev.iterations[2:].sum()
    assert ext.max_joint_step < 0.05 and prev.max_joint_step < 0.05  # both follow one branch


# ------------------------------------------------------------------------------------------ self-motion smoothing
def _burst_path(panda, clik, amount: float = 0.6, at: int = 45, width: int = 3):
    """A solved path of a smooth trajectory with a burst of self-motion injected: waypoints from ``at`` on moved
    ``amount`` rad along the null space (ramping over ``width`` waypoints), back on their poses: the path a joint
    running into its limit leaves, every pose still reached."""
    z = np.linspace(0, 1, 100)
    Y = np.stack([0.45 + 0.1 * z, 0.2 * z, 0.3 + 0.0 * z, 0.0 * z, 0.3 * z, 0.4 * z], axis=1)
    P, R = split_pose_vectors(Y)
    path = clik.solve_path(P, R)
    assert path.success
    Q = path.q.copy()
    ramp = np.clip((np.arange(100) - at) / width, 0.0, 1.0)
    N = clik.null_directions(Q)
    N *= np.sign(N @ N[0])[:, None]  # one orientation along the path
    s = IKSettings(null_gain=0.0)
    for t in range(100):
        q, ep, er, _ = clik.solve_point(pin.SE3(R[t], P[t]), Q[t] + amount * ramp[t] * N[t], 200, s)
        assert ep < POS_TOL and er < ROT_TOL
        Q[t] = q
    burst = IKResult(Q, path.position_error, path.orientation_error, path.iterations, path.reached, None)
    return P, R, path, burst


def test_null_directions_do_not_move_the_frame(panda, clik):
    rng = np.random.default_rng(11)
    Q = np.stack([panda.random_configuration(rng, 0.3) for _ in range(5)])
    N = clik.null_directions(Q)
    np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0)
    for q, n in zip(Q, N):
        assert np.abs(clik.jacobian(q) @ n).max() < 1e-10


def test_smoothing_removes_a_self_motion_burst_and_keeps_every_pose(panda, clik):
    from drgmm_core.robot.timing import time_path

    P, R, smooth, burst = _burst_path(panda, clik)
    vmax, amax, tau = panda.velocity_limit, 5.0, 10.0
    wa, wv = 1.0 / (amax * tau**2), 1.0 / (vmax * tau)
    before = time_path(burst.q, vmax, amax, tau, 1e6).duration
    assert before > 2 * tau  # the burst would stretch the motion
    out = clik.smooth_path(burst, P, R, wa, wv)
    assert out is not burst and out.success and out.reached.all()
    assert out.position_error.max() <= POS_TOL and out.orientation_error.max() <= ROT_TOL
    for t in range(0, 100, 9):  # the poses are the targets, recomputed
        M = panda.fk_se3(out.q[t])
        assert np.linalg.norm(M.translation - P[t]) <= POS_TOL
        assert rotation_angle(M.rotation.T @ R[t]) <= ROT_TOL
    assert np.all(out.q >= panda.lower) and np.all(out.q <= panda.upper)
    assert clik.path_cost(out.q, wa, wv) < 0.2 * clik.path_cost(burst.q, wa, wv)
    assert time_path(out.q, vmax, amax, tau, 1e6).duration <= tau  # fits the nominal duration again
    assert np.all(out.iterations >= burst.iterations)  # the CLIK passes are counted


def test_smoothing_stops_when_good_enough_and_leaves_what_it_cannot_smooth(panda, clik):
    P, R, smooth, burst = _burst_path(panda, clik)
    calls = []
    out = clik.smooth_path(burst, P, R, 1e-3, 1e-2, good_enough=lambda Q: calls.append(1) or True)
    assert len(calls) == 1 and out is not burst  # one kept step, then done
    # a path not fully reached, or too short: returned as it is
    failed = IKResult(burst.q, burst.position_error, burst.orientation_error, burst.iterations, burst.reached, 50)
    assert clik.smooth_path(failed, P, R, 1e-3, 1e-2) is failed
    assert clik.smooth_path(failed, P, R, 1e-3, 1e-2, iterations=0) is failed
    short = IKResult(burst.q[:2], burst.position_error[:2], burst.orientation_error[:2], burst.iterations[:2],
                     burst.reached[:2], None)
    assert clik.smooth_path(short, P[:2], R[:2], 1e-3, 1e-2) is short
    # zero iterations: nothing changes
    assert clik.smooth_path(burst, P, R, 1e-3, 1e-2, iterations=0) is burst


@pytest.mark.parametrize("T", [3, 4, 7, 50])
def test_the_move_problem_is_the_cost_of_the_moved_path_exactly(T):
    """cost(Q + diag(x) N) = x^T H x + 2 g^T x + cost(Q) for any x (a quadratic in x: derivations 8), with H kept
    in bands (O(T)): checked against the dense matrices of the differences and the cost evaluated directly."""
    from drgmm_core.robot.ik import _difference_bands, _move_problem

    m = T - 1
    dense = [(np.eye(T - 2, T) - 2 * np.eye(T - 2, T, 1) + np.eye(T - 2, T, 2)) * m**2,
             (np.eye(T - 1, T, 1) - np.eye(T - 1, T)) * m]
    B = _difference_bands(T)
    for j, D in enumerate(dense):
        for k in range(3):
            np.testing.assert_allclose(B[j, 2 - k, k:], np.diagonal(D.T @ D, k), rtol=0, atol=1e-9 * m**4)
    rng = np.random.default_rng(T)
    Q, N = rng.normal(size=(T, 7)), rng.normal(size=(T, 7))
    wa, wv = rng.uniform(size=7), rng.uniform(size=7)
    H, g = _move_problem(Q, N, wa, wv, B)
    Hd = sum(np.diag(H[2 - k, k:], k) + (np.diag(H[2 - k, k:], -k) if k else 0) for k in range(3))
    for _ in range(3):
        x = rng.normal(size=T)
        direct = Clik.path_cost(Q + x[:, None] * N, wa, wv)
        assert x @ Hd @ x + 2 * g @ x + Clik.path_cost(Q, wa, wv) == pytest.approx(direct, rel=1e-8)


def test_a_long_path_solves_its_bounded_steps_sparse_with_the_same_moves(monkeypatch):
    """The bounded step of a path longer than DENSE_MAX_WAYPOINTS goes through sparse matrices (memory O(T)):
    the same minimiser as the dense solve, on a problem where the bounds bind."""
    from drgmm_core.robot import ik

    rng = np.random.default_rng(3)
    T = 60
    Q, N = rng.normal(size=(T, 7)), rng.normal(size=(T, 7))
    H, g = ik._move_problem(Q, N, rng.uniform(size=7), rng.uniform(size=7), ik._difference_bands(T))
    lo, hi = -0.05 * np.ones(T), 0.05 * np.ones(T)
    free = ik.solveh_banded(H, -g)
    assert np.any(free < lo) or np.any(free > hi)  # the bounds bind
    dense = ik._bounded_move(H, g, lo, hi)
    monkeypatch.setattr(ik, "DENSE_MAX_WAYPOINTS", 10)
    sparse = ik._bounded_move(H, g, lo, hi)
    assert np.all(sparse >= lo - 1e-12) and np.all(sparse <= hi + 1e-12)
    np.testing.assert_allclose(sparse, dense, atol=1e-4)
