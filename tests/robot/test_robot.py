"""Robot kinematics with Pinocchio (drgmm_core.robot.kinematics): building the robot, FK (one configuration and
batched), the one rotation-vector -> matrix map, and the 6-DoF pose vector (position + rotation vector about a
reference, unwrapped along a path). The IK is tested in test_ik.py."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from drgmm_core.errors import DrgmmInputError
from drgmm_core.tasks.feeding import SPOON_LENGTH, feeding_robot
from drgmm_core.robot.kinematics import (PANDA_ARM_JOINTS, PANDA_HOME, PANDA_TCP_FRAME, BatchForwardKinematics,
                                         RobotModel, build_robot, load_panda, panda_urdf_path, pose_to_vector,
                                         poses_to_vectors, rotation_angle, rotation_vectors_to_matrices,
                                         split_pose_vectors, tool_offset_se3, unwrap_rotation_vectors,
                                         vector_to_pose, vectors_to_poses)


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


def test_generic_constructor_rejects_unknown_names():
    with pytest.raises(DrgmmInputError):
        RobotModel.from_urdf(panda_urdf_path(), "no_such_frame", PANDA_ARM_JOINTS)
    with pytest.raises(DrgmmInputError):
        RobotModel.from_urdf(panda_urdf_path(), PANDA_TCP_FRAME, ["panda_joint1", "no_such_joint"])


def test_generic_constructor_keeps_all_joints_when_not_told():
    full = RobotModel.from_urdf(panda_urdf_path(), PANDA_TCP_FRAME)
    assert full.nq == 9  # 7 arm joints + 2 fingers


def test_fk_refuses_a_wrong_length(panda):
    with pytest.raises(DrgmmInputError):
        panda.fk(np.zeros(6))


def test_batch_forward_kinematics_of_the_tcp_robot_equals_pinocchio():
    tcp = load_panda()
    fk = BatchForwardKinematics(tcp)
    rng = np.random.default_rng(8)
    Q = np.stack([tcp.random_configuration(rng) for _ in range(10)])
    joints, frame = fk(Q)
    assert joints.shape == (10, tcp.model.njoints, 4, 4) and frame.shape == (10, 4, 4)
    for q, M in zip(Q, frame):
        np.testing.assert_allclose(M, tcp.fk_matrix(q), atol=1e-12)


def test_build_robot_and_tool_offset():
    np.testing.assert_allclose(tool_offset_se3([0.1, 0.2, 0.3, 0.4, -0.5, 0.6]).rotation,
                               Rotation.from_euler("ZYX", [0.6, -0.5, 0.4]).as_matrix(), atol=1e-12)
    with pytest.raises(DrgmmInputError, match="no such file"):
        build_robot("/nonexistent/robot.urdf")
    with pytest.raises(DrgmmInputError, match="frame 'nope'"):
        build_robot(tip_frame="nope")
    with pytest.raises(DrgmmInputError, match="q_home has 2 values"):
        build_robot(q_home=[0.0, 1.0])
    with pytest.raises(DrgmmInputError, match="tool offset"):
        build_robot(tool_offset=[0.0, 0.1])
    three = build_robot(joint_names=PANDA_ARM_JOINTS[:3])  # the Panda default q_home does not apply
    assert three.nq == 3
    np.testing.assert_array_equal(three.q_home, np.zeros(3))
    tcp = build_robot(tool_offset=[0.0] * 6)
    assert tcp.frame == "panda_hand_tcp"


# ------------------------------------------------------------------------------------------ rotations
def test_rotation_vectors_to_matrices_match_pinocchio_and_scipy():
    rng = np.random.default_rng(0)
    r = np.vstack([rng.normal(size=(50, 3)), 1e-6 * rng.normal(size=(5, 3)), 9e-5 * rng.normal(size=(5, 3)),
                   np.zeros((1, 3)), [[np.pi, 0, 0], [0, 2.5 * np.pi, 0], [1e-4, 0, 0]]])
    R = rotation_vectors_to_matrices(r)
    assert R.shape == (len(r), 3, 3)
    np.testing.assert_allclose(R, Rotation.from_rotvec(r).as_matrix(), atol=1e-14)
    for v, M in zip(r, R):
        np.testing.assert_allclose(M, pin.exp3(v), atol=1e-14)
    np.testing.assert_allclose(rotation_vectors_to_matrices(r[0]), R[:1])  # one vector (3,)


def test_split_pose_vectors_with_a_reference():
    rng = np.random.default_rng(2)
    Y = rng.normal(size=(7, 6))
    Rref = random_rotation(rng)
    P, R = split_pose_vectors(Y, Rref)
    np.testing.assert_array_equal(P, Y[:, :3])
    for y, p, Rt in zip(Y, P, R):
        M = vector_to_pose(y, Rref, as_se3=True)
        np.testing.assert_allclose(Rt, Rref @ pin.exp3(y[3:]), atol=1e-14)
        np.testing.assert_allclose(M.rotation, Rt, atol=1e-15)
        np.testing.assert_allclose(M.translation, p)
    for M, Rt in zip(vectors_to_poses(Y, Rref), R):
        np.testing.assert_array_equal(M.rotation, Rt)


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
