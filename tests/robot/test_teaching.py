"""Kinesthetic teaching core (drgmm_core.robot.teaching): the joint recorder's checks, trimming the still ends,
resampling, splitting a long stream into motions, forward kinematics to the policy's pose vectors, the min_duration
refusal, and saving / appending demo sets atomically."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drgmm_core.errors import DrgmmError, DrgmmInputError
from drgmm_core.experiments.feeding import demonstration as feeding_demonstration
from drgmm_core.model.demos import DemoSet
from drgmm_core.model.drgmm import DrGmmModel
from drgmm_core.robot.kinematics import (PANDA_ARM_JOINTS, PANDA_HOME, build_robot, poses_to_vectors,
                                         split_pose_vectors)
from drgmm_core.robot.policy import Policy
from drgmm_core.robot.teaching import (NO_LABEL, POSE_DOF_NAMES, Demonstration, JointRecorder, TeachSettings,
                                       demo_set, demonstration, joint_speeds, pose_vectors, resample, save_demos,
                                       split_motions, trim_rests)
from drgmm_core.robot.trajectory import JointState
from drgmm_core.tasks.feeding import (CONTEXT_NAMES, DOF_NAMES, SPOON_FRAME, SPOON_TOOL_OFFSET, feeding_robot,
                                      random_scene)

J = PANDA_ARM_JOINTS


@pytest.fixture(scope="module")
def robot():
    """The robot as the nodes build it from robot.yaml's parameters (the Panda with the spoon)."""
    return build_robot(tool_offset=SPOON_TOOL_OFFSET, tool_frame=SPOON_FRAME)


@pytest.fixture(scope="module")
def feeding_paths():
    """Two feeding demonstrations' joint paths (the IK of the generated pose paths) with their contexts."""
    rng = np.random.default_rng(3)
    frobot = feeding_robot()
    out = []
    for food in (1, 2):
        scene = random_scene(rng)
        _, ik = feeding_demonstration(scene, food, rng, 200, frobot, return_ik=True)
        out.append((ik.q, scene.context(food), food))
    return out


def state(q, stamp=0.0, names=J):
    return JointState(tuple(names), list(q), None, stamp)


def rest_move_rest(rest0=1.0, move=3.0, rest1=1.5, rate=100.0, n=7, pause=None):
    """A joint path: still for rest0 s, a smooth move of 0.8 rad per joint over ``move`` s (optionally with a still
    pause (t0, t1) inside), still for rest1 s."""
    t = np.arange(0.0, rest0 + move + rest1, 1.0 / rate)
    z = np.clip((t - rest0) / move, 0.0, 1.0)
    if pause is not None:  # the phase holds still between pause[0] and pause[1] (s from the move's start)
        a, b = pause
        tm = t - rest0
        held = np.where(tm < a, tm, np.where(tm < b, a, tm - (b - a)))
        z = np.clip(held / (move - (b - a)), 0.0, 1.0)
    s = z * z * (3 - 2 * z)
    return t, PANDA_HOME + 0.8 * s[:, None] * np.ones(n)


# ------------------------------------------------------------------------------------------ settings
def test_settings_ranges():
    assert TeachSettings() == TeachSettings(0.05, 1.0, 0, 1.0)
    for bad in ({"rest_velocity": 0.0}, {"rest_velocity": float("nan")}, {"min_duration": -1.0},
                {"n_steps": 1}, {"n_steps": -3}, {"n_steps": 2.5}, {"max_context_age": -1.0}):
        with pytest.raises(DrgmmInputError):
            TeachSettings(**bad)
    assert TeachSettings(max_context_age=0.0).max_context_age == 0.0  # 0 = any age, as teach_node's parameter


# ------------------------------------------------------------------------------------------ recorder
def test_recorder_records_in_joint_order():
    rec = JointRecorder(J)
    rng = np.random.default_rng(0)
    qs = rng.normal(size=(5, 7))
    perm = rng.permutation(7)
    for k, q in enumerate(qs):
        # any name order, an extra joint (the fingers) ignored
        rec.add(JointState(tuple(J[i] for i in perm) + ("panda_finger_joint1",), [*q[perm], 0.04], None,
                           10.0 + k * 0.01), received=99.0)
    assert len(rec) == 5
    np.testing.assert_array_equal(rec.positions, qs)
    np.testing.assert_allclose(rec.times, 10.0 + 0.01 * np.arange(5))
    assert rec.missing == ()


def test_recorder_uses_received_time_without_stamp():
    rec = JointRecorder(J)
    rec.add(state(np.zeros(7)), received=5.0)
    rec.add(state(np.ones(7)), received=5.5)
    np.testing.assert_array_equal(rec.times, [5.0, 5.5])


def test_recorder_refuses_nan_and_inf():
    rec = JointRecorder(J)
    rec.add(state(np.zeros(7), 1.0), 1.0)
    for bad in (np.nan, np.inf):
        q = np.zeros(7)
        q[3] = bad
        with pytest.raises(DrgmmInputError, match="NaN or infinite.*panda_joint4"):
            rec.add(state(q, 2.0), 2.0)
    assert len(rec) == 1  # nothing kept from a refused state


def test_recorder_refuses_stamps_going_backwards():
    rec = JointRecorder(J)
    rec.add(state(np.zeros(7), 2.0), 0.0)
    with pytest.raises(DrgmmInputError, match="backwards"):
        rec.add(state(np.ones(7), 1.999), 0.0)
    assert len(rec) == 1
    rec.add(state(np.ones(7), 2.5), 0.0)  # forward again: recorded
    assert len(rec) == 2


def test_recorder_refuses_missing_joints():
    rec = JointRecorder(J)
    rec.add(state(np.zeros(6), 1.0, J[:6]), 1.0)  # panda_joint7 never named
    assert len(rec) == 0 and rec.missing == ("panda_joint7",)
    with pytest.raises(DrgmmInputError, match="lacks joints panda_joint7"):
        rec.add(state(np.zeros(6), 1.01, J[:6]), 1.01)
    with pytest.raises(DrgmmInputError, match="lacks joints panda_joint7"):
        rec.check_complete()


def test_recorder_merges_partial_messages_by_name():
    rec = JointRecorder(J)
    q = np.arange(7.0)
    # one instant in two messages (e.g. two hardware interfaces), then a message naming only some joints
    rec.add(state(q[:4], 1.0, J[:4]), 1.0)
    assert len(rec) == 0
    rec.add(state(q[4:], 1.0, J[4:]), 1.0)
    assert len(rec) == 1
    np.testing.assert_array_equal(rec.positions[0], q)
    rec.add(state([10.0, 11.0], 1.1, (J[6], J[0])), 1.1)  # a new instant: the other joints keep their values
    assert len(rec) == 2
    np.testing.assert_array_equal(rec.positions[1], [11.0, 1, 2, 3, 4, 5, 10.0])
    rec.add(state([20.0], 1.1, (J[2],)), 1.1)  # the same instant again: merged into its sample
    assert len(rec) == 2
    np.testing.assert_array_equal(rec.positions[1], [11.0, 1, 20.0, 3, 4, 5, 10.0])
    rec.add(JointState(("gripper",), [0.3], None, 0.5), 0.5)  # another device's joints: ignored, time not checked
    assert len(rec) == 2
    rec.check_complete()


def test_recorder_refuses_malformed_states():
    rec = JointRecorder(J)
    with pytest.raises(DrgmmInputError, match="positions for"):
        rec.add(JointState(J, [0.0] * 6), 1.0)
    with pytest.raises(DrgmmInputError, match="twice"):
        rec.add(JointState((J[0], J[0]), [0.0, 1.0]), 1.0)
    with pytest.raises(DrgmmInputError):
        JointRecorder(())


# ------------------------------------------------------------------------------------------ trimming, resampling
def test_speeds_and_trim_remove_the_still_ends():
    t, Q = rest_move_rest(rest0=1.0, move=3.0, rest1=1.5)
    v = joint_speeds(t, Q)
    assert v.shape == t.shape and v[:50].max() == 0.0 and v.max() > 0.5
    tt, QQ = trim_rests(t, Q, 0.05)
    assert 0.9 < tt[0] < 1.1 and 3.9 < tt[-1] < 4.1  # the motion, within the speed window of its ends
    np.testing.assert_array_equal(QQ, Q[(t >= tt[0]) & (t <= tt[-1])])
    # the kept ends are where the speed crosses rest_velocity: a higher threshold keeps less
    t2, _ = trim_rests(t, Q, 0.3)
    assert t2[0] > tt[0] and t2[-1] < tt[-1]


def test_trim_keeps_a_pause_inside_the_motion():
    t, Q = rest_move_rest(rest0=1.0, move=4.0, rest1=1.0, pause=(1.5, 2.5))
    tt, QQ = trim_rests(t, Q, 0.05)
    inside = (t > 2.6) & (t < 3.4)
    assert np.all(joint_speeds(t, Q)[inside] == 0.0)  # the pause is still
    assert tt[0] < 1.1 and tt[-1] > 4.9  # ... and kept: one motion from 1 s to 5 s
    assert len(tt) == len(QQ) and np.all(np.diff(tt) > 0)


def test_trim_noise_at_rest_is_not_motion():
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 3.0, 0.001)  # 1 kHz
    Q = PANDA_HOME + 2e-5 * rng.standard_normal((len(t), 7))  # encoder noise
    tt, _ = trim_rests(t, Q, 0.05)
    assert len(tt) == 0


def test_resample_uniform_and_exact_on_a_line():
    t = np.array([0.0, 0.5, 0.7, 2.0, 3.0])
    Q = np.stack([2 * t, -t + 1], axis=1)
    tn, Qn = resample(t, Q, 7)
    np.testing.assert_allclose(tn, np.linspace(0, 3, 7))
    np.testing.assert_allclose(Qn, np.stack([2 * tn, -tn + 1], axis=1), atol=1e-12)
    t0, Q0 = resample(t, Q, 0)
    np.testing.assert_array_equal(t0, t)
    np.testing.assert_array_equal(Q0, Q)
    # repeated times do not divide by zero
    tr, Qr = resample([0.0, 1.0, 1.0, 2.0], [[0.0], [1.0], [1.0], [2.0]], 5)
    np.testing.assert_allclose(Qr[:, 0], tr)
    with pytest.raises(DrgmmInputError):
        resample(t, Q, 1)
    with pytest.raises(DrgmmInputError):
        resample([1.0], [[0.0]], 5)


def test_path_checks():
    with pytest.raises(DrgmmInputError, match="backwards"):
        trim_rests([0.0, 1.0, 0.5], np.zeros((3, 2)), 0.05)
    with pytest.raises(DrgmmInputError, match="NaN"):
        trim_rests([0.0, 1.0], [[0.0], [np.nan]], 0.05)
    with pytest.raises(DrgmmInputError, match="must be"):
        resample([0.0, 1.0], np.zeros((3, 2)), 4)


# ------------------------------------------------------------------------------------------ motions of a stream
def test_split_motions_of_a_stream():
    rate = 50.0
    parts_t, parts_q, t_end, q = [], [], 0.0, PANDA_HOME.copy()
    expected = []

    def add(duration, target=None, pause=None):
        nonlocal t_end, q
        t = t_end + np.arange(1, int(round(duration * rate)) + 1) / rate
        if target is None:
            Q = np.tile(q, (len(t), 1))
        else:
            z = (t - t_end) / duration
            if pause is not None:  # a still stretch inside the motion
                a, b = pause
                z = np.where(z < a, z, np.where(z < b, a, z))
                z = np.clip((z - 0) / 1.0, 0, 1)
            s = z * z * (3 - 2 * z)
            Q = q + s[:, None] * (target - q)
            expected.append((t_end, t_end + duration))
        parts_t.append(t)
        parts_q.append(Q)
        t_end, q = float(t[-1]), Q[-1].copy()

    add(1.0)
    add(3.0, PANDA_HOME + 0.5)  # motion 1
    add(2.0)
    add(4.0, PANDA_HOME - 0.3, pause=(0.4, 0.45))  # motion 2 with a 0.2 s hesitation inside
    add(1.5)
    add(0.4, PANDA_HOME - 0.25)  # a bump shorter than min_duration: dropped
    expected.pop()
    add(2.0)
    add(2.5, PANDA_HOME)  # motion 3
    add(1.0)
    t, Q = np.concatenate(parts_t), np.concatenate(parts_q)
    motions = split_motions(t, Q, 0.05, 1.0)
    assert len(motions) == 3
    for (s, e), (t0, t1) in zip(motions, expected):
        assert abs(t[s] - t0) < 0.15 and abs(t[e - 1] - t1) < 0.15
    # a rest longer than min_rest splits: the hesitation of motion 2 (0.2 s) splits with min_rest 0.1
    assert len(split_motions(t, Q, 0.05, 0.5, min_rest=0.1)) == 4
    # a gap in the stream (joint states stopped) ends a motion
    keep = ~((t > expected[0][0] + 1.0) & (t < expected[0][0] + 1.6))
    assert len(split_motions(t[keep], Q[keep], 0.05, 0.5)) == 4
    assert split_motions(t[:10], Q[:10], 0.05, 1.0) == []


# ------------------------------------------------------------------------------------------ demonstrations
def test_pose_vectors_are_the_policy_frames(robot, feeding_paths):
    """The taught poses are the FK of the joint path (1e-9), the feeding demonstrations' own DoFs, and the frames
    the policy decodes from them (split_pose_vectors with policy.reference) are the FK frames."""
    assert POSE_DOF_NAMES == tuple(DOF_NAMES)
    Q, context, food = feeding_paths[0]
    t = np.linspace(0.0, 10.0, len(Q))
    d = demonstration(robot, t, Q, context, CONTEXT_NAMES, food)
    assert isinstance(d, Demonstration) and d.label == food and d.context_names == tuple(CONTEXT_NAMES)
    np.testing.assert_array_equal(d.context, context)
    assert d.times[0] == 0.0 and d.joint_names == J
    fk = np.stack([robot.fk_matrix(q) for q in d.joint_positions])
    np.testing.assert_allclose(d.poses[:, :3], fk[:, :3, 3], atol=1e-9)
    ref = poses_to_vectors(list(fk))  # the kinematics module's pose vectors (what the feeding demos are)
    np.testing.assert_allclose(d.poses, ref, atol=1e-9)
    # decode as the policy does
    model = DrGmmModel(n_basis=8, n_components=1, seed=0).fit(
        demo_set([demonstration(robot, np.linspace(0, 10, len(q)), q, c, CONTEXT_NAMES, f)
                  for q, c, f in feeding_paths for _ in range(1)] * 4))
    policy = Policy(model, robot)
    P, R = split_pose_vectors(d.poses, policy.reference)
    np.testing.assert_allclose(P, fk[:, :3, 3], atol=1e-9)
    np.testing.assert_allclose(R, fk[:, :3, :3], atol=1e-9)
    # a non-identity reference: the vectors change, the decoded frames do not
    ref_R = Rotation.from_rotvec([0.3, -0.5, 1.1]).as_matrix()
    Y = pose_vectors(robot, d.joint_positions, ref_R)
    assert not np.allclose(Y[:, 3:], d.poses[:, 3:])
    np.testing.assert_allclose(split_pose_vectors(Y, ref_R)[1], fk[:, :3, :3], atol=1e-9)


def test_pose_vectors_continuous_through_half_a_turn(robot):
    """A spoon turned by more than pi about the vertical: the rotation vectors are unwrapped (continuous, |r| > pi)
    and still decode to the FK frames."""
    z = np.linspace(0.0, 1.0, 400)
    turned = []
    for sign in (1.0, -1.0):
        Q = np.tile(PANDA_HOME, (len(z), 1))
        Q[:, 0] += 2.5 * z
        Q[:, 6] = PANDA_HOME[6] + sign * 2.5 * z - (1.2 if sign > 0 else -1.2) * z
        Y = pose_vectors(robot, Q)
        assert np.abs(np.diff(Y[:, 3:], axis=0)).max() < 0.05
        fk = np.stack([robot.fk_matrix(q) for q in Q])
        np.testing.assert_allclose(split_pose_vectors(Y)[1], fk[:, :3, :3], atol=1e-9)
        turned.append(np.linalg.norm(Y[:, 3:], axis=1).max())
    assert max(turned) > np.pi + 0.5


def test_demonstration_trims_and_resamples(robot):
    t, Q = rest_move_rest(rest0=1.0, move=3.0, rest1=2.0, rate=200.0)
    d = demonstration(robot, t, Q, [0.1, 0.2], ("a", "b"), settings=TeachSettings(n_steps=50))
    assert d.n_samples == 50 and d.poses.shape == (50, 6) and d.joint_positions.shape == (50, 7)
    assert 2.8 < d.duration < 3.2 and d.times[0] == 0.0
    np.testing.assert_allclose(np.diff(d.times), d.duration / 49)
    np.testing.assert_allclose(d.poses, pose_vectors(robot, d.joint_positions), atol=1e-12)
    # the trimmed ends are (nearly) the rest poses
    np.testing.assert_allclose(d.joint_positions[0], Q[0], atol=0.01)
    np.testing.assert_allclose(d.joint_positions[-1], Q[-1], atol=0.01)
    assert d.label == NO_LABEL
    kept = demonstration(robot, t, Q, [0.1, 0.2])  # n_steps 0: the trimmed samples themselves
    tt, QQ = trim_rests(t, Q, 0.05)
    np.testing.assert_array_equal(kept.joint_positions, QQ)
    np.testing.assert_allclose(kept.times, tt - tt[0])
    assert "samples" in d.summary() and "context [0.1, 0.2]" in d.summary()


def test_demonstration_refusals(robot):
    t, Q = rest_move_rest(rest0=0.5, move=0.6, rest1=0.5)
    with pytest.raises(DrgmmInputError, match=r"shorter than min_duration 1 s"):
        demonstration(robot, t, Q, [0.0])
    assert demonstration(robot, t, Q, [0.0], settings=TeachSettings(min_duration=0.5)).duration > 0.5
    with pytest.raises(DrgmmInputError, match="did not move"):
        demonstration(robot, t, np.tile(PANDA_HOME, (len(t), 1)), [0.0])
    with pytest.raises(DrgmmInputError, match="joint state"):
        demonstration(robot, t[:1], Q[:1], [0.0])
    with pytest.raises(DrgmmInputError, match="columns"):
        demonstration(robot, t, Q[:, :6], [0.0])
    with pytest.raises(DrgmmInputError, match="NaN"):
        demonstration(robot, t, Q, [np.nan])
    with pytest.raises(DrgmmInputError, match="context names"):
        demonstration(robot, t, Q, [0.0, 1.0], ("a",))


# ------------------------------------------------------------------------------------------ demo sets
def _demos(robot, n, context_names=("a", "b"), label=1):
    out = []
    for k in range(n):
        t, Q = rest_move_rest(rest0=0.5, move=2.0 + 0.5 * k, rest1=0.5, rate=50.0)
        out.append(demonstration(robot, t, Q, [0.1 * k, 1.0], context_names, label))
    return out


def test_demo_set_fields(robot):
    demos = _demos(robot, 3)
    ds = demo_set(demos)
    assert ds.n_demos == 3 and ds.n_dofs == 6 and ds.dof_names == list(POSE_DOF_NAMES)
    assert ds.context_names == ["a", "b"]
    np.testing.assert_array_equal(ds.labels, [1, 1, 1])
    np.testing.assert_array_equal(ds.contexts[:, 0], [0.0, 0.1, 0.2])
    for tr, d in zip(ds.trajectories, demos):
        np.testing.assert_array_equal(tr, d.poses)
    with pytest.raises(DrgmmInputError, match="nothing to save"):
        demo_set([])
    with pytest.raises(DrgmmInputError, match="context names"):
        demo_set([demos[0], _demos(robot, 1, ("a", "c"))[0]])
    # unnamed contexts get the demo set's default names
    assert demo_set(_demos(robot, 1, ())).context_names == ["s0", "s1"]


def test_save_and_append(robot, tmp_path):
    path = tmp_path / "demos.npz"
    first, second = _demos(robot, 2), _demos(robot, 3)
    save_demos(path, first, append=True)  # no file yet: written
    assert DemoSet.load(path).n_demos == 2
    out = save_demos(path, second, append=True)
    back = DemoSet.load(path)
    assert out.n_demos == back.n_demos == 5
    for tr, d in zip(back.trajectories, first + second):  # in order, different lengths kept
        np.testing.assert_allclose(tr, d.poses)
    assert back.context_names == ["a", "b"] and back.dof_names == list(POSE_DOF_NAMES)
    np.testing.assert_array_equal(back.labels, [1] * 5)
    save_demos(path, first[:1], append=False)  # replaced
    assert DemoSet.load(path).n_demos == 1


def test_append_to_incompatible_or_unlabelled_set(robot, tmp_path):
    path = tmp_path / "demos.npz"
    save_demos(path, _demos(robot, 2, ("a", "b")))
    before = path.read_bytes()
    with pytest.raises(DrgmmInputError, match="cannot append.*contexts"):
        d = _demos(robot, 1)[0]
        save_demos(path, [replace(d, context=np.array([1.0, 2.0, 3.0]), context_names=("a", "b", "c"))],
                   append=True)
    assert path.read_bytes() == before
    other = tmp_path / "other.npz"
    rng = np.random.default_rng(0)
    DemoSet([rng.normal(size=(20, 3)) for _ in range(2)], np.zeros((2, 2)), context_names=["a", "b"]).save(other)
    with pytest.raises(DrgmmInputError, match="DoFs"):
        save_demos(other, _demos(robot, 1), append=True)
    # a set without labels: its demonstrations get NO_LABEL
    unl = tmp_path / "unlabelled.npz"
    d0 = _demos(robot, 1)[0]
    DemoSet([d0.poses], d0.context[None], list(POSE_DOF_NAMES), ["a", "b"]).save(unl)
    np.testing.assert_array_equal(save_demos(unl, _demos(robot, 1), append=True).labels, [NO_LABEL, 1])


def test_failed_save_leaves_the_old_file(robot, tmp_path, monkeypatch):
    path = tmp_path / "demos.npz"
    save_demos(path, _demos(robot, 2))
    before = path.read_bytes()
    import numpy

    def broken(*_a, **_k):
        raise OSError("disk full")

    monkeypatch.setattr(numpy, "savez", broken)
    with pytest.raises(OSError, match="disk full"):
        save_demos(path, _demos(robot, 3), append=True)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos.npz"]  # no temporary file left
    # a corrupt existing file is not overwritten by an append
    path.write_bytes(b"not a zip")
    with pytest.raises(DrgmmError, match="corrupt"):
        save_demos(path, _demos(robot, 1), append=True)
    assert path.read_bytes() == b"not a zip"
    assert os.path.exists(path)
