"""Any serial arm from its URDF (issue 20 item 3, the core): continuous joints (the UR5 of example-robot-data with
two of its joints made continuous), a 6-DoF arm without redundancy and an 8-joint arm with two redundant degrees
(the Panda on a prismatic rail) in the self-motion smoothing; the orientation reference of the pose vectors (the
UR5's tool pointing down), the model's DoF names against what the policy executes, and joint-space models."""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.ik import POS_TOL, ROT_TOL, Clik, IKResult, IKSettings
from drgmm_core.robot.kinematics import (PANDA_ARM_JOINTS, PANDA_HOME, PANDA_TCP_FRAME, REFERENCE_KEY,
                                         BatchForwardKinematics, PoseReference, RobotModel, example_robot_data_dir,
                                         mean_orientation, panda_urdf_path, pose_to_vector, rotation_angle,
                                         split_pose_vectors, store_orientation_reference,
                                         stored_orientation_reference)
from drgmm_core.robot.timing import time_path

UR5_URDF = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint")
CONTINUOUS = ("shoulder_pan_joint", "wrist_3_joint")
#: a UR5 posture with the tool pointing down in front of the robot
UR5_HOME = np.array([0.0, -1.2, 1.6, -1.97, -1.5708, 0.0])


def ur5_continuous_xml() -> str:
    """The UR5's URDF with ``CONTINUOUS`` made continuous (their +-2 pi limits dropped)."""
    xml = UR5_URDF.read_text()
    for name in CONTINUOUS:
        xml, n = re.subn(rf'(<joint name="{name}" type=")revolute(")', r"\1continuous\2", xml)
        assert n == 1
    return xml


@pytest.fixture(scope="module")
def ur5() -> RobotModel:
    return RobotModel.from_urdf(UR5_URDF, "tool0", UR5_JOINTS, q_home=UR5_HOME)


@pytest.fixture(scope="module")
def ur5c() -> RobotModel:
    return RobotModel.from_urdf("ur5_continuous", "tool0", UR5_JOINTS, q_home=UR5_HOME,
                                urdf_xml=ur5_continuous_xml())


# ------------------------------------------------------------------------------------------ continuous joints
def test_the_ur5_of_example_robot_data_has_revolute_joints_with_two_pi_limits(ur5):
    assert ur5.nq == 6 and not ur5.unbounded.any()
    np.testing.assert_allclose(ur5.upper[[0, 1, 3, 4, 5]], 2 * np.pi)
    assert pin.buildModelFromXML(ur5_continuous_xml()).nq == 8  # pinocchio: (cos, sin) per continuous joint


def test_a_continuous_joint_is_one_unbounded_angle(ur5, ur5c):
    assert ur5c.nq == 6 and ur5c.model.nv == 6 and ur5c.joint_names == list(UR5_JOINTS)
    assert ur5c.unbounded.tolist() == [j in CONTINUOUS for j in UR5_JOINTS]
    assert np.all(np.isneginf(ur5c.lower[ur5c.unbounded])) and np.all(np.isposinf(ur5c.upper[ur5c.unbounded]))
    np.testing.assert_array_equal(ur5c.lower[~ur5c.unbounded], ur5.lower[~ur5c.unbounded])
    np.testing.assert_array_equal(ur5c.velocity_limit, ur5.velocity_limit)
    np.testing.assert_array_equal(ur5c.q_home, UR5_HOME)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = ur5.random_configuration(rng, 0.1)
        np.testing.assert_allclose(ur5c.fk_matrix(q), ur5.fk_matrix(q), atol=1e-12)
        far = q.copy()
        far[ur5c.unbounded] += np.array([6 * np.pi, -10 * np.pi])  # beyond the revolute joints' +-2 pi
        np.testing.assert_allclose(ur5c.fk_matrix(far), ur5.fk_matrix(q), atol=1e-9)
        assert ur5c.within_limits(far) and not ur5.within_limits(far)
    # random configurations are finite, the unbounded angles in [-pi, pi]
    Q = np.stack([ur5c.random_configuration(rng, 0.2) for _ in range(50)])
    assert np.all(np.isfinite(Q)) and np.all(np.abs(Q[:, ur5c.unbounded]) <= np.pi)
    assert ur5c.within_limits(Q[0])


def test_batch_fk_jacobian_and_ik_with_continuous_joints(ur5, ur5c):
    rng = np.random.default_rng(4)
    Q = np.stack([ur5.random_configuration(rng, 0.1) for _ in range(6)])
    Q[:, 5] += 8 * np.pi
    fk = BatchForwardKinematics(ur5c)
    assert fk.vectorised
    _, F = fk(Q)
    for q, M in zip(Q, F):
        np.testing.assert_allclose(M, ur5c.fk_matrix(q), atol=1e-9)
        np.testing.assert_allclose(Clik(ur5c).jacobian(q), Clik(ur5).jacobian(q - [0, 0, 0, 0, 0, 8 * np.pi]),
                                   atol=1e-9)
    ik = Clik(ur5c)
    for q in Q:
        p, R = ur5c.fk(q)
        res = ik.solve_path(p[None], R[None])
        assert res.success and np.all(np.isfinite(res.q))
        M = ur5c.fk_se3(res.q[0])
        assert np.linalg.norm(M.translation - p) <= POS_TOL and rotation_angle(M.rotation.T @ R) <= ROT_TOL


def test_a_path_of_a_continuous_joint_runs_past_two_pi_and_its_speed_is_checked(ur5c):
    """A tool turning 3 full turns about its axis: the continuous wrist's angle runs through 6 pi (a revolute joint
    with +-2 pi limits could not), the path is continuous, and its speed is checked against the URDF's limit."""
    p0, R0 = ur5c.fk(UR5_HOME)
    T = 200
    turn = np.linspace(0.0, 6 * np.pi, T)
    R = np.stack([R0 @ pin.exp3(np.array([0.0, 0.0, a])) for a in turn])
    P = np.tile(p0, (T, 1))
    path = Clik(ur5c).solve_path(P, R, UR5_HOME)
    assert path.success
    assert path.max_joint_step < 0.2  # one branch, no wrap
    assert abs(path.q[-1, 5] - path.q[0, 5]) == pytest.approx(6 * np.pi, abs=1e-2)
    assert ur5c.speed_ratio(path.q, 1.0) > 1.0 > ur5c.speed_ratio(path.q, 10.0)  # 6 pi in 1 s is too fast
    timed = time_path(path.q, ur5c.velocity_limit, 5.0, 10.0, 100.0)
    assert np.all(timed.peak_velocity <= ur5c.velocity_limit * (1 + 1e-6))


def test_a_joint_pinocchio_cannot_treat_as_one_angle_is_refused():
    xml = ('<robot name="s"><link name="a"/><link name="b"/><joint name="j" type="floating"><parent link="a"/>'
           '<child link="b"/></joint></robot>')
    with pytest.raises(Exception, match="revolute, continuous and prismatic joints only"):
        RobotModel(pin.buildModelFromXML(xml), "b")


# ------------------------------------------------------------------------------------------ smoothing, any redundancy
def _path(robot: RobotModel, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray, IKResult]:
    P, R = split_pose_vectors(Y)
    path = Clik(robot).solve_path(P, R)
    assert path.success
    return P, R, path


def test_a_six_joint_arm_is_not_smoothed(ur5c):
    p0, _ = ur5c.fk(UR5_HOME)
    z = np.linspace(0, 1, 50)
    Y = np.column_stack([p0[0] + 0.1 * z, p0[1] + 0.1 * z, p0[2] + 0 * z, np.pi + 0 * z, 0 * z, 0.3 * z])
    P, R, path = _path(ur5c, Y)
    assert Clik(ur5c).smooth_path(path, P, R, 1e-3, 1e-2) is path


def panda_on_a_rail() -> RobotModel:
    """The Panda on a prismatic rail along x (+-0.5 m) under its base: 8 joints, two redundant degrees."""
    xml = panda_urdf_path().read_text()
    rail = ('<link name="rail"/><joint name="rail_joint" type="prismatic"><parent link="rail"/>'
            '<child link="panda_link0"/><axis xyz="1 0 0"/>'
            '<limit lower="-0.5" upper="0.5" velocity="0.5" effort="100"/></joint>')
    xml = re.sub(r"(<robot [^>]*>)", r"\1" + rail, xml, count=1)
    return RobotModel.from_urdf("panda_rail", PANDA_TCP_FRAME, ("rail_joint",) + PANDA_ARM_JOINTS,
                                q_home=np.concatenate([[0.0], PANDA_HOME]), urdf_xml=xml)


@pytest.fixture(scope="module")
def rail() -> RobotModel:
    return panda_on_a_rail()


def test_the_null_basis_of_two_redundant_degrees(rail):
    clik = Clik(rail)
    rng = np.random.default_rng(5)
    Q = np.stack([rail.random_configuration(rng, 0.3) for _ in range(4)])
    N = clik.null_basis(Q)
    assert N.shape == (4, 8, 2)
    for q, B in zip(Q, N):
        np.testing.assert_allclose(B.T @ B, np.eye(2), atol=1e-10)
        assert np.abs(clik.jacobian(q) @ B).max() < 1e-10


def test_smoothing_over_a_two_dimensional_null_space_keeps_every_pose_and_lowers_the_cost(rail):
    """A burst of self-motion (the rail and the arm jerking together, every pose still reached) on an 8-joint
    path: the smoothing spreads it, every pose is kept to tolerance, the joints stay in their limits and the
    weighted cost of the accelerations and velocities is lower."""
    z = np.linspace(0, 1, 80)
    Y = np.stack([0.45 + 0.1 * z, 0.2 * z, 0.3 + 0.0 * z, np.pi + 0 * z, 0.3 * z, 0.4 * z], axis=1)
    P, R, path = _path(rail, Y)
    clik = Clik(rail)
    Q = path.q.copy()
    ramp = np.clip((np.arange(80) - 40) / 3, 0.0, 1.0)
    N = clik.null_basis(Q)
    s = IKSettings(null_gain=0.0)
    B = N[0]
    for t in range(80):
        U, _, Vt = np.linalg.svd(N[t].T @ B)
        B = N[t] @ U @ Vt  # the basis at t nearest the previous one (bases are arbitrary up to a rotation)
        q, ep, er, _ = clik.solve_point(pin.SE3(R[t], P[t]), Q[t] + 0.4 * ramp[t] * B @ [1.0, 1.0], 200, s)
        assert ep < POS_TOL and er < ROT_TOL
        Q[t] = np.clip(q, rail.lower, rail.upper)
    burst = IKResult(Q, path.position_error, path.orientation_error, path.iterations, path.reached, None)
    vmax, amax, tau = rail.velocity_limit, 5.0, 10.0
    wa, wv = 1.0 / (amax * tau**2), 1.0 / (vmax * tau)
    out = clik.smooth_path(burst, P, R, wa, wv)
    assert out is not burst and out.success and out.reached.all()
    for t in range(80):
        M = rail.fk_se3(out.q[t])
        assert np.linalg.norm(M.translation - P[t]) <= POS_TOL
        assert rotation_angle(M.rotation.T @ R[t]) <= ROT_TOL
    assert np.all(out.q >= rail.lower) and np.all(out.q <= rail.upper)
    assert clik.path_cost(out.q, wa, wv) < 0.5 * clik.path_cost(burst.q, wa, wv)
    # never higher: a path already smooth is returned as it is or with a cost no higher
    again = clik.smooth_path(out, P, R, wa, wv)
    assert clik.path_cost(again.q, wa, wv) <= clik.path_cost(out.q, wa, wv)


# ------------------------------------------------------------------------------------------ the orientation reference
def test_demonstrations_of_one_pose_pointing_down_get_one_vector_with_the_home_reference(ur5):
    """The UR5's tool pointing down is at pi from the identity: the same pose taught a few times (a little noise)
    gets rotation vectors of opposite signs about the identity, one vector about the home reference; each decodes
    back to its pose."""
    p0, R0 = ur5.fk(UR5_HOME)
    assert rotation_angle(R0) == pytest.approx(np.pi, abs=1e-3)
    rng = np.random.default_rng(6)
    poses = [(p0, R0 @ pin.exp3(rng.normal(scale=0.01, size=3))) for _ in range(12)]
    about_identity = np.stack([pose_to_vector(P) for P in poses])
    assert np.max(np.linalg.norm(about_identity[:, None, 3:] - about_identity[None, :, 3:], axis=2)) > 5.0
    ref = PoseReference().matrix(ur5)
    assert PoseReference().orientation_reference == "home"
    np.testing.assert_allclose(ref, R0)
    about_home = np.stack([pose_to_vector(P, ref) for P in poses])
    assert np.max(np.linalg.norm(about_home[:, 3:], axis=1)) < 0.1  # all near 0, far from the wrap
    assert np.max(np.linalg.norm(about_home[:, None, 3:] - about_home[None, :, 3:], axis=2)) < 0.2
    P, R = split_pose_vectors(about_home, ref)
    for (p, Rt), pb, Rb in zip(poses, P, R):
        np.testing.assert_allclose(pb, p)
        assert rotation_angle(Rt.T @ Rb) < 1e-9
    # the identity choice is the base frame's (the shipped feeding models'); the mean of a set is offered too
    np.testing.assert_array_equal(PoseReference(orientation_reference="identity").matrix(ur5), np.eye(3))
    assert rotation_angle(mean_orientation(np.stack([Rt for _, Rt in poses])).T @ R0) < 0.01
    with pytest.raises(DrgmmInputError, match="orientation_reference"):
        PoseReference(orientation_reference="mean")


def test_a_model_stores_its_reference_in_its_provenance(ur5):
    assert np.array_equal(stored_orientation_reference({}), np.eye(3))
    R0 = ur5.fk(UR5_HOME)[1]
    prov = store_orientation_reference({"source": "fit"}, R0)
    np.testing.assert_allclose(stored_orientation_reference(prov), R0)
    with pytest.raises(DrgmmInputError, match="not a rotation matrix"):
        stored_orientation_reference({REFERENCE_KEY: [1.0] * 9})
    with pytest.raises(DrgmmInputError, match="not 9 numbers"):
        stored_orientation_reference({REFERENCE_KEY: [1.0, 2.0]})


def test_the_shipped_feeding_models_keep_the_identity_reference():
    from drgmm_core.model import DrGmmModel
    from drgmm_core.robot.policy import Policy
    from drgmm_core.tasks.feeding import feeding_robot

    from pathlib import Path

    import drgmm_core.experiments

    model = DrGmmModel.load(Path(drgmm_core.experiments.__file__).parent / "models" / "feeding.npz")
    assert REFERENCE_KEY not in model.provenance_
    assert Policy(model, feeding_robot()).reference is None  # identity: decoded as before


# ------------------------------------------------------------------------------------------ UR5 models
def _ur5_joint_demos(n: int = 12, T: int = 120, duration: float = 3.0):
    """Joint paths of the UR5 from UR5_HOME (tool down) to a goal set by a 1-D context s: the pan and the wrist
    turn by s, the arm reaches out and down (minimum jerk), each goal with a little noise (a teacher's)."""
    t = np.linspace(0.0, duration, T)
    z = t / duration
    mj = 10 * z**3 - 15 * z**4 + 6 * z**5
    S = np.linspace(-0.3, 0.3, n)
    rng = np.random.default_rng(7)
    paths = [UR5_HOME + mj[:, None] * (_ur5_goal(s) - UR5_HOME + rng.normal(scale=0.01, size=6)) for s in S]
    return t, S, paths


def _ur5_goal(s: float) -> np.ndarray:
    return UR5_HOME + np.array([s, -0.2, 0.3, -0.1, 0.1 * s, 0.5 * s])


def test_a_joint_space_model_runs_without_ik_and_its_limits_are_checked(ur5c):
    from drgmm_core.model import DemoSet, DrGmmModel
    from drgmm_core.robot.policy import Policy

    t, S, paths = _ur5_joint_demos()
    model = DrGmmModel(n_basis=8, rho=0.999, seed=0).fit(DemoSet(paths, S[:, None], list(UR5_JOINTS), ["s"]))
    policy = Policy(model, ur5c)
    assert policy.joint_space
    for s in (-0.2, 0.1):
        a = policy.act([s])
        assert a.ok, a.message
        np.testing.assert_allclose(a.positions[-1], _ur5_goal(s), atol=0.03)
        np.testing.assert_allclose(a.positions[0], UR5_HOME, atol=0.02)
        assert a.ik_iterations == 0 and a.joint_names == list(UR5_JOINTS)
        assert np.all(np.abs(a.velocities[[0, -1]]) < 1e-9)  # rest to rest, as a pose model's
        assert a.speed_ratio <= policy.settings.max_speed_ratio + 1e-9
    # the same model on a UR5 whose elbow cannot bend as far: refused with the joint named
    xml = re.sub(r'(<joint name="elbow_joint" type="revolute">.*?<limit[^>]*?)upper="[^"]*"',
                 r'\1upper="1.7"', UR5_URDF.read_text(), flags=re.S)
    tight = RobotModel.from_urdf("ur5_tight", "tool0", UR5_JOINTS, q_home=UR5_HOME, urdf_xml=xml)
    assert tight.upper[2] == pytest.approx(1.7)
    out = Policy(model, tight).act([0.2])
    assert not out.ok and out.reason == "joint_limits" and "elbow_joint" in out.message


def test_a_pose_model_taught_on_the_ur5_with_the_home_reference_reaches_the_taught_poses(tmp_path, ur5c):
    """Teach (joint paths -> pose vectors about the home reference), fit, store the reference, save and load,
    act: the policy decodes with the stored reference and the IK reaches the taught end pose."""
    from drgmm_core.model import DemoSet, DrGmmModel
    from drgmm_core.robot.policy import Policy
    from drgmm_core.robot.teaching import demo_set, demonstration

    ref = PoseReference().matrix(ur5c)
    t, S, paths = _ur5_joint_demos()
    demos = [demonstration(ur5c, t, Q, [s], ("s",), reference=ref) for s, Q in zip(S, paths)]
    assert max(np.abs(d.poses[:, 3:]).max() for d in demos) < 1.0  # far from the wrap at pi
    ds = demo_set(demos)
    np.testing.assert_allclose(ds.orientation_reference, ref)  # the demo set records it, the fit stores it
    from drgmm_core.model.alignment import align_demos

    np.testing.assert_allclose(align_demos(ds)[0].orientation_reference, ref)  # drgmm fit's alignment keeps it
    ds.save(tmp_path / "ur5_demos.npz")
    model = DrGmmModel(n_basis=8, rho=0.999, seed=0).fit(DemoSet.load(tmp_path / "ur5_demos.npz"))
    np.testing.assert_allclose(stored_orientation_reference(model.provenance_), ref)
    model.save(tmp_path / "ur5.npz")
    policy = Policy(DrGmmModel.load(tmp_path / "ur5.npz"), ur5c, reference=PoseReference().matrix(ur5c))
    assert not policy.joint_space
    np.testing.assert_allclose(policy.reference, ref)
    for s in (-0.25, 0.15):
        a = policy.act([s])
        assert a.ok, a.message
        p_goal, R_goal = ur5c.fk(_ur5_goal(s))
        p, R = ur5c.fk(a.positions[-1])  # within the teacher's noise (0.01 rad per joint at the goal)
        assert np.linalg.norm(p - p_goal) < 0.025 and rotation_angle(R.T @ R_goal) < np.deg2rad(3.0)
    # a policy whose orientation_reference is another refuses the model, in one line
    with pytest.raises(DrgmmInputError, match=r"^the model was taught with another orientation reference, 180.0 deg"
                                              r" from the policy's: teach and act with the same orientation_referen"):
        Policy(policy.model, ur5c, reference=PoseReference(orientation_reference="identity").matrix(ur5c))
    # decoded about the identity instead (a model that stores no reference), the tool points elsewhere (or cannot)
    legacy = DrGmmModel.load(tmp_path / "ur5.npz")
    legacy.provenance_ = {k: v for k, v in legacy.provenance_.items() if k != REFERENCE_KEY}
    wrong = Policy(legacy, ur5c, reference=ref).act([0.15])
    if wrong.ok:
        R = ur5c.fk(wrong.positions[-1])[1]
        assert rotation_angle(R.T @ ur5c.fk(_ur5_goal(0.15))[1]) > np.deg2rad(90.0)


def test_taught_demonstrations_of_nearby_poses_pointing_down_get_nearby_vectors(ur5):
    """Teaching (joint paths -> demonstrations) with the default reference, home: short motions about the UR5's
    tool-down home posture get rotation vectors near each other and near 0; about the identity the same motions
    wrap (vectors of opposite signs, |r| near pi)."""
    from drgmm_core.robot.teaching import TeachSettings, demo_set, demonstration

    t = np.linspace(0.0, 2.0, 60)
    rng = np.random.default_rng(3)
    paths = [UR5_HOME + np.outer(np.sin(np.pi * t / 2.0), rng.normal(scale=0.02, size=6)) + rng.normal(
        scale=0.005, size=6) for _ in range(10)]
    settings = TeachSettings(rest_velocity=0.001, min_duration=0.5)
    assert settings.dof_space == "pose"
    home = [demonstration(ur5, t, Q, [0.0], ("s",), settings=settings, reference=PoseReference().matrix(ur5))
            for Q in paths]
    identity = [demonstration(ur5, t, Q, [0.0], ("s",), settings=settings) for Q in paths]
    r_home = np.concatenate([d.poses[:, 3:] for d in home])
    r_id = np.concatenate([d.poses[:, 3:] for d in identity])
    assert np.max(np.linalg.norm(r_home, axis=1)) < 0.2
    assert np.max(np.linalg.norm(r_home[:, None] - r_home[None], axis=2)) < 0.3  # nearby poses, nearby vectors
    assert np.max(np.linalg.norm(r_id[:, None] - r_id[None], axis=2)) > 5.0  # the wrap the reference avoids
    np.testing.assert_allclose(demo_set(home).orientation_reference, ur5.fk(UR5_HOME)[1])
    np.testing.assert_array_equal(demo_set(identity).orientation_reference, np.eye(3))


def test_a_demo_set_keeps_its_reference_and_appends_only_to_a_set_of_the_same(tmp_path, ur5):
    from drgmm_core.model import DemoSet
    from drgmm_core.robot.teaching import demonstration, save_demos

    t, S, paths = _ur5_joint_demos(n=3)
    ref = PoseReference().matrix(ur5)
    demos = [demonstration(ur5, t, Q, [s], ("s",), reference=ref) for s, Q in zip(S, paths)]
    out = tmp_path / "demos.npz"
    save_demos(out, demos[:2])
    np.testing.assert_allclose(DemoSet.load(out).orientation_reference, ref)
    assert save_demos(out, demos[2:], append=True).n_demos == 3
    other = [demonstration(ur5, t, paths[0], [0.0], ("s",))]  # about the identity
    with pytest.raises(DrgmmInputError, match="another orientation reference"):
        save_demos(out, other, append=True)
    assert DemoSet.load(out).n_demos == 3
    with pytest.raises(DrgmmInputError, match="different orientation references"):
        save_demos(out, demos[:1] + other)
    with pytest.raises(DrgmmInputError, match="orientation_reference is not a rotation matrix"):
        DemoSet([paths[0]], [[0.0]], list(UR5_JOINTS), ["s"], orientation_reference=2 * np.eye(3))


def test_joint_space_teaching_records_the_joints_and_the_policy_acts_it_without_ik(tmp_path, ur5c):
    """dof_space joints: the demonstrations' DoFs are the joint positions named by the joints, no reference; the
    model fitted on them is a joint-space model the policy runs without IK, whatever its orientation_reference."""
    from drgmm_core.model import DemoSet, DrGmmModel
    from drgmm_core.robot.policy import Policy
    from drgmm_core.robot.teaching import TeachSettings, demonstration, save_demos

    t, S, paths = _ur5_joint_demos()
    settings = TeachSettings(dof_space="joints", n_steps=60)
    demos = [demonstration(ur5c, t, Q, [s], ("s",), settings=settings, reference=PoseReference().matrix(ur5c))
             for s, Q in zip(S, paths)]
    assert demos[0].dofs.shape == (60, 6) and demos[0].dof_names == UR5_JOINTS
    ds = save_demos(tmp_path / "joints.npz", demos)
    ds = DemoSet.load(tmp_path / "joints.npz")
    assert ds.dof_names == list(UR5_JOINTS) and ds.orientation_reference is None
    np.testing.assert_allclose(ds.trajectories[0], demos[0].joint_positions)
    model = DrGmmModel(n_basis=8, rho=0.999, seed=0).fit(ds)
    assert REFERENCE_KEY not in model.provenance_
    policy = Policy(model, ur5c, reference=np.eye(3))
    assert policy.joint_space
    a = policy.act([0.1])
    assert a.ok and a.ik_iterations == 0, getattr(a, "message", "")
    np.testing.assert_allclose(a.positions[-1], _ur5_goal(0.1), atol=0.03)
    with pytest.raises(DrgmmInputError, match="dof_space"):
        TeachSettings(dof_space="cartesian")


def test_the_model_dof_names_must_be_the_pose_vector_or_the_robot_joints(ur5c):
    from drgmm_core.model import DemoSet, DrGmmModel
    from drgmm_core.robot.policy import Policy, check_dof_names

    assert check_dof_names(("x", "y", "z", "rx", "ry", "rz"), UR5_JOINTS) is False
    assert check_dof_names(UR5_JOINTS, UR5_JOINTS) is True
    with pytest.raises(DrgmmInputError, match=r"^the model's DoFs \(y0, y1.*neither the 6-DoF pose vector .* nor the "
                                              r"robot's joints \(shoulder_pan_joint"):
        check_dof_names([f"y{i}" for i in range(6)], UR5_JOINTS)
    swapped = list(UR5_JOINTS)
    swapped[0], swapped[1] = swapped[1], swapped[0]
    with pytest.raises(DrgmmInputError, match="shoulder_lift_joint, shoulder_pan_joint"):
        check_dof_names(swapped, UR5_JOINTS)
    # a joint-space model of the UR5 on the Panda: refused when the policy is built
    t, S, paths = _ur5_joint_demos(n=6)
    model = DrGmmModel(n_basis=6, rho=0.999, seed=0).fit(DemoSet(paths, S[:, None], list(UR5_JOINTS), ["s"]))
    from drgmm_core.robot.kinematics import load_panda

    with pytest.raises(DrgmmInputError, match="neither the 6-DoF pose vector"):
        Policy(model, load_panda())


def test_a_continuous_joint_about_an_unaligned_axis():
    """A two-link chain whose continuous joint turns about (0, 0.6, 0.8): the same FK as the revolute joint of
    that axis, at any angle, batched and one by one."""
    def chain(kind: str, limit: str = "") -> str:
        return ('<robot name="c"><link name="a"/><link name="b"/><link name="tip"/>'
                f'<joint name="j1" type="{kind}"><parent link="a"/><child link="b"/><axis xyz="0 0.6 0.8"/>{limit}'
                '<origin xyz="0.1 0 0.2" rpy="0.1 0.2 0.3"/></joint>'
                '<joint name="j2" type="fixed"><parent link="b"/><child link="tip"/><origin xyz="0.3 0.1 0"/>'
                '</joint></robot>')
    cont = RobotModel(pin.buildModelFromXML(chain("continuous")), "tip")
    rev = RobotModel(pin.buildModelFromXML(chain("revolute", '<limit lower="-100" upper="100" effort="1" '
                                                            'velocity="1"/>')), "tip")
    assert cont.nq == 1 and cont.unbounded.tolist() == [True]
    Q = np.array([[-7.0], [0.0], [0.4], [12.0]])
    _, F = BatchForwardKinematics(cont)(Q)
    for q, M in zip(Q, F):
        np.testing.assert_allclose(cont.fk_matrix(q), rev.fk_matrix(q), atol=1e-12)
        np.testing.assert_allclose(M, rev.fk_matrix(q), atol=1e-12)


def test_a_joint_space_path_of_a_continuous_joint_starts_at_the_current_turn(ur5c):
    """The arm's continuous pan joint one full turn away from the demonstrations (same poses): the decoded path is
    shifted by that turn, so the approach is short and the motion ends at the goal plus the turn."""
    from drgmm_core.model import DemoSet, DrGmmModel
    from drgmm_core.robot.policy import JointState, Policy

    t, S, paths = _ur5_joint_demos()
    policy = Policy(DrGmmModel(n_basis=8, rho=0.999, seed=0).fit(DemoSet(paths, S[:, None], list(UR5_JOINTS),
                                                                          ["s"])), ur5c)
    here = UR5_HOME + np.array([2 * np.pi, 0, 0, 0, 0, -4 * np.pi])
    a = policy.act([0.1], current=JointState(list(UR5_JOINTS), here, np.zeros(6)))
    assert a.ok, a.message
    shift = np.array([2 * np.pi, 0, 0, 0, 0, -4 * np.pi])
    np.testing.assert_allclose(a.positions[-1], _ur5_goal(0.1) + shift, atol=0.03)
    assert a.approach_duration < 2.0  # no full turn to approach
    np.testing.assert_allclose(ur5c.fk_matrix(a.positions[-1]), ur5c.fk_matrix(a.positions[-1] - shift),
                               atol=1e-9)
