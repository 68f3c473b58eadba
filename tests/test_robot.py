"""Panda kinematics with Pinocchio (drgmm_core.robot.kinematics): FK, frame Jacobian, damped-least-squares CLIK with joint
limits, and the 6-DoF pose vector (position + rotation vector about a reference, unwrapped along a path)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.tasks.feeding import SPOON_LENGTH, feeding_robot
from drgmm_core.robot.kinematics import (PANDA_ARM_JOINTS, PANDA_HOME, PANDA_TCP_FRAME, POS_TOL, ROT_TOL,
                              RobotModel, load_panda, panda_urdf_path, pose_to_vector, poses_to_vectors,
                              rotation_angle, unwrap_rotation_vectors, vector_to_pose, vectors_to_poses)


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return feeding_robot()


def random_rotation(rng) -> np.ndarray:
    return pin.exp3(rng.normal(size=3))


# ------------------------------------------------------------------------------------------ model and FK
def test_panda_model_joints_and_limits(panda):
    assert panda.nq == 7
    assert panda.joint_names == list(PANDA_ARM_JOINTS)
    assert panda.frame == "spoon"
    # the URDF's limits (panda_joint4 and panda_joint6 are asymmetric)
    np.testing.assert_allclose(panda.lower[[0, 3, 5]], [-2.8973, -3.0718, -0.0175])
    np.testing.assert_allclose(panda.upper[[0, 3, 5]], [2.8973, -0.0698, 3.7525])
    assert panda.within_limits(PANDA_HOME)


def test_spoon_frame_is_level_and_forward_at_home(panda):
    p, R = panda.fk(PANDA_HOME)
    tcp = RobotModel.from_urdf(panda_urdf_path(), PANDA_TCP_FRAME, PANDA_ARM_JOINTS)
    pt, Rt = tcp.fk(PANDA_HOME)
    # documented offset: bowl SPOON_LENGTH along TCP x; at home the spoon frame is aligned with the base
    np.testing.assert_allclose(p, pt + SPOON_LENGTH * Rt[:, 0], atol=1e-12)
    assert rotation_angle(R) < np.deg2rad(0.1)
    assert p[2] > 0.3 and p[0] > 0.3
    M = panda.fk_matrix(PANDA_HOME)
    np.testing.assert_allclose(M[:3, :3], R)
    np.testing.assert_allclose(M[:3, 3], p)
    np.testing.assert_allclose(M[3], [0, 0, 0, 1])


def test_fk_returns_copies_not_views(panda):
    M1 = panda.fk_se3(PANDA_HOME)
    panda.fk_se3(PANDA_HOME + 0.3)
    np.testing.assert_allclose(M1.translation, panda.fk(PANDA_HOME)[0])


def test_local_frame_jacobian_matches_finite_differences(panda):
    rng = np.random.default_rng(3)
    q = panda.random_configuration(rng, 0.3)
    J = panda.jacobian(q, "local")
    M0 = panda.fk_se3(q)
    eps = 1e-7
    Jn = np.empty((6, 7))
    for k in range(7):
        dq = np.zeros(7)
        dq[k] = eps
        Jn[:, k] = pin.log6(M0.actInv(panda.fk_se3(q + dq))).vector / eps
    np.testing.assert_allclose(J, Jn, atol=1e-5)


def test_generic_constructor_rejects_unknown_names():
    with pytest.raises(DrgmmInputError):
        RobotModel.from_urdf(panda_urdf_path(), "no_such_frame", PANDA_ARM_JOINTS)
    with pytest.raises(DrgmmInputError):
        RobotModel.from_urdf(panda_urdf_path(), PANDA_TCP_FRAME, ["panda_joint1", "no_such_joint"])


def test_generic_constructor_keeps_all_joints_when_not_told():
    full = RobotModel.from_urdf(panda_urdf_path(), PANDA_TCP_FRAME)
    assert full.nq == 9  # 7 arm joints + 2 fingers


# ------------------------------------------------------------------------------------------ IK
def test_fk_ik_round_trip_on_random_reachable_poses(panda):
    rng = np.random.default_rng(0)
    for _ in range(30):
        q = panda.random_configuration(rng, 0.1)
        target = panda.fk_se3(q)
        res = panda.solve_ik([target], q0=PANDA_HOME, seed=1)
        assert res.success, (res.position_error, res.orientation_error)
        assert res.position_error[0] < POS_TOL and res.orientation_error[0] < ROT_TOL
        assert panda.within_limits(res.q[0])
        # the reported errors are the true ones
        p, R = panda.fk(res.q[0])
        assert np.linalg.norm(p - target.translation) == pytest.approx(res.position_error[0], abs=1e-12)
        assert rotation_angle(target.rotation.T @ R) == pytest.approx(res.orientation_error[0], abs=1e-9)


def test_ik_follows_a_trajectory_with_warm_starts_and_small_joint_steps(panda):
    z = np.linspace(0, 1, 80)
    Y = np.stack([0.45 + 0.1 * z, 0.2 * np.sin(2 * np.pi * z), 0.25 + 0.1 * z,
                  np.zeros_like(z), 0.5 * z, 0.6 * np.sin(np.pi * z)], axis=1)
    res = panda.solve_ik(Y)
    assert res.success
    assert res.q.shape == (80, 7)
    assert res.max_position_error < POS_TOL and res.max_orientation_error_deg < 1.0
    assert res.max_joint_step < 0.15  # continuous joint path, no branch flips
    # every kind of pose input gives the same answer
    poses = vectors_to_poses(Y)
    for alt in (poses, np.stack([M.homogeneous for M in poses]),
                [(M.translation, M.rotation) for M in poses]):
        np.testing.assert_allclose(panda.solve_ik(alt).q, res.q, atol=1e-9)


def test_unreachable_pose_reports_failure_without_raising(panda):
    far = pin.SE3(np.eye(3), np.array([1.5, 0.0, 0.4]))  # beyond the Panda's 0.855 m reach
    res = panda.solve_ik([far], n_restarts=2)
    assert not res.success
    assert not res.reached[0]
    assert res.position_error[0] > 0.3
    assert panda.within_limits(res.q[0])
    # a trajectory with one unreachable waypoint fails as a whole but solves the others
    ok = panda.fk_se3(PANDA_HOME)
    res = panda.solve_ik([ok, far, ok], n_restarts=0)
    assert not res.success
    assert res.reached.tolist() == [True, False, True]


def test_joint_limits_are_respected_when_the_target_needs_them_violated(panda):
    # a pose reached by a configuration with joint 4 beyond its upper limit (-0.0698): the IK must stay inside
    q = PANDA_HOME.copy()
    q[3] = 0.3
    target = panda.fk_se3(q)
    q0 = PANDA_HOME.copy()
    q0[3] = -0.2
    res = panda.solve_ik([target], q0=q0, n_restarts=3)
    assert np.all(res.q >= panda.lower - 1e-12) and np.all(res.q <= panda.upper + 1e-12)
    assert res.within_limits.all()
    # and a warm start outside the limits is brought inside
    res2 = panda.solve_ik([panda.fk_se3(PANDA_HOME)], q0=PANDA_HOME + np.array([0, 0, 0, 5.0, 0, 0, 0]))
    assert res2.within_limits.all()


def test_ik_rejects_bad_input(panda):
    with pytest.raises(DrgmmInputError):
        panda.solve_ik([])
    with pytest.raises(DrgmmInputError):
        panda.solve_ik(np.full((3, 6), np.nan))
    with pytest.raises(DrgmmInputError):
        panda.fk(np.zeros(6))


# ------------------------------------------------------------------------------------------ pose vectors
def test_pose_vector_round_trip():
    rng = np.random.default_rng(1)
    Rref = random_rotation(rng)
    for _ in range(50):
        p, R = rng.normal(size=3), random_rotation(rng)
        for ref in (None, Rref):
            y = pose_to_vector((p, R), ref)
            assert y.shape == (6,) and np.linalg.norm(y[3:]) <= np.pi + 1e-12
            p2, R2 = vector_to_pose(y, ref)
            np.testing.assert_allclose(p2, p)
            np.testing.assert_allclose(R2, R, atol=1e-10)
            M = vector_to_pose(y, ref, as_se3=True)
            np.testing.assert_allclose(pose_to_vector(M, ref), y, atol=1e-10)
            np.testing.assert_allclose(pose_to_vector(M.homogeneous, ref), y, atol=1e-10)


def test_rotation_is_relative_to_the_reference():
    Rref = pin.exp3(np.array([0.0, 0.0, 0.7]))
    y = pose_to_vector((np.zeros(3), Rref @ pin.exp3(np.array([0.0, 0.3, 0.0]))), Rref)
    np.testing.assert_allclose(y[3:], [0.0, 0.3, 0.0], atol=1e-12)


@pytest.mark.parametrize("axis", [np.array([0.0, 0.0, 1.0]), np.array([1.0, -2.0, 0.5])])
def test_pose_vectors_are_continuous_across_the_pi_wrap(axis):
    axis = axis / np.linalg.norm(axis)
    angles = np.linspace(np.deg2rad(150), np.deg2rad(230), 81)  # crosses pi
    poses = [(np.array([0.1 * a, 0.0, 0.0]), pin.exp3(a * axis)) for a in angles]
    raw = np.stack([pose_to_vector(p) for p in poses])
    assert np.max(np.linalg.norm(np.diff(raw[:, 3:], axis=0), axis=1)) > 5.0  # log3 alone jumps by ~2 pi
    Y = poses_to_vectors(poses)
    steps = np.linalg.norm(np.diff(Y[:, 3:], axis=0), axis=1)
    assert steps.max() < 2 * (angles[1] - angles[0])
    np.testing.assert_allclose(Y[:, 3:], angles[:, None] * axis[None, :], atol=1e-9)
    for y, (p, R) in zip(Y, poses):  # unwrapped vectors still map to the same poses
        np.testing.assert_allclose(vector_to_pose(y)[1], R, atol=1e-9)


def test_unwrap_handles_identity_and_leaves_continuous_paths_alone():
    r = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.0], [0.0, 0.0, -0.1]])
    np.testing.assert_allclose(unwrap_rotation_vectors(r), r)


def test_speed_ratio_flags_jumps(panda):
    Q = np.tile(PANDA_HOME, (11, 1))
    Q[:, 0] = np.linspace(0.0, 1.0, 11)  # 1 rad in 10 s: well below 2.175 rad/s
    assert panda.speed_ratio(Q, 10.0) == pytest.approx(0.1 / 2.175)
    Q[6:, 6] += 0.5  # a 0.5 rad jump in one 1 s sample
    assert panda.speed_ratio(Q, 10.0) == pytest.approx(0.5 / 2.61)
    assert panda.speed_ratio(Q[:1], 10.0) == 0.0
