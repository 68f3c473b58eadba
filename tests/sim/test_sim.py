"""The simulators' logic without ROS (drgmm_core.sim): the recording arm, scene matching, deadlines, pairing of
rollouts with executed motions by content, what is scored, counters; the camera's episode sequence and its noise
bank."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.learner import Rollout
from drgmm_core.robot.trajectory import Trajectory
from drgmm_core.sim import CameraSimulator, ExecutorSettings, NoiseBank, SceneHistory, SimExecutor, Truth
from drgmm_core.robot.joint_trajectory import ErrorCode, TrajectoryGoal, TrajectoryPoint
from drgmm_core.sim.jtc.controller import SimulatedJointTrajectoryController
from drgmm_core.sim.executor import trajectory_key
from drgmm_core.sim.recording import Execution, RecordingArm, goal_key
from drgmm_core.tasks import feeding as W
from drgmm_core.tasks.feeding import FeedingExecutor
from drgmm_core.tasks.feeding.tags import feeding_camera
from drgmm_core.tasks.task_file import load_task

JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
FEEDING = load_task("feeding")


@pytest.fixture(scope="module")
def feeding() -> FeedingExecutor:
    return FeedingExecutor()


@pytest.fixture(scope="module")
def scenes():
    rng = np.random.default_rng(3)
    return [W.random_scene(rng) for _ in range(3)]


def traj(offset: float = 0.0, n: int = 20) -> Trajectory:
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    Q = q0 + offset + np.linspace(0.0, 0.2, n)[:, None] * np.ones(7)
    return Trajectory.uniform(JOINTS, Q, 5.0)


def rollout(rid: str, context: np.ndarray, t: Trajectory | None) -> Rollout:
    return Rollout(rid, np.asarray(context, float), np.zeros(3), 0, 0, tuple(W.CONTEXT_NAMES), np.ones(2) / 2, t)


def test_scene_history_matches_the_scene_and_the_food_a_rollout_was_planned_for(scenes):
    h = SceneHistory(FEEDING, maxlen=2)
    a, b, c = scenes
    for i, s in enumerate((a, b)):
        assert h.add(Truth(s.context("soup"), {"food": "soup"}, float(i)))
    assert not h.add(Truth(b.context("soup"), {"food": "soup"}, 2.0))  # a repeat of the newest is merged
    noisy = a.context("soup") + 0.004
    noisy[6] = 1.0
    assert np.array_equal(h.match(noisy, 0.03).values, a.context("soup"))
    assert h.match(a.context("apple"), 0.03) is None  # the same table asked for the other food: another episode
    assert h.match(c.context("soup"), 0.03) is None
    assert np.array_equal(h.match(c.context("soup"), 0.0).values, b.context("soup"))  # tolerance 0: the newest
    h.add(Truth(c.context("soup"), {"food": "soup"}, 3.0))
    assert h.match(a.context("soup"), 0.03) is None  # history of 2: the oldest is gone
    assert h.nearest_distance(a.context("soup")) > 0.03



def test_the_scoring_has_no_default_task():
    """SceneHistory and SimExecutor score the task they are given (peg: its two measured entries), none by default."""
    peg = load_task("peg")
    assert SceneHistory(peg).measured == (0, 1) and SimExecutor(W.feeding_robot(), peg).history.task is peg
    with pytest.raises(TypeError):
        SceneHistory()
    with pytest.raises(TypeError):
        SimExecutor(W.feeding_robot())

def executed(t: Trajectory, status: str = "succeeded", source: str = "action", code: int = 0) -> Execution:
    """An execution of ``t`` whose executed motion is ``t`` shifted by 1 mrad (not the plan: the arm's own)."""
    motion = dataclasses.replace(t, positions=t.positions + 1e-3)
    return Execution(goal_key(TrajectoryGoal.from_arrays(t.joint_names, t.times, t.positions)), source, status,
                     motion, 0.0, 1.0, code)


def test_a_rollout_is_scored_on_its_executed_motion_once_in_its_scene(feeding, scenes):
    sim = SimExecutor(feeding.robot, FEEDING, ExecutorSettings(scene_timeout=1.0))
    a, b, _ = scenes
    assert sim.add_truth(a.context("soup"), 0.0) == []
    sim.add_truth(b.context("soup"), 0.1)  # the simulator moved on
    t = traj()
    sim.started(executed(t).key, 0.1)
    assert sim.add_rollout(rollout("r1", a.context("soup"), t), 0.2) == []  # waits while its trajectory executes
    assert sim.tick(5.0) == []  # ... however long it takes
    (out,) = sim.add_execution(executed(t), 5.1)
    assert out.kind == "executed" and out.episode and out.rollout_id == "r1" and out.execution.status == "succeeded"
    m = executed(t).motion
    assert out.result.reward == feeding.execute(a, "soup", m.joint_names, m.times, m.positions).reward
    assert out.result.reward != feeding.execute(a, "soup", t.joint_names, t.times, t.positions).reward
    assert np.array_equal(out.truth.values, a.context("soup")) and out.truth.choices == {"food": "soup"}
    assert out.context_error == 0.0 and out.planned == {"food": "soup"}
    assert [o.kind for o in sim.add_rollout(rollout("r1", a.context("soup"), traj()), 5.2)] == ["repeated"]
    assert [o.kind for o in sim.add_execution(executed(t), 5.3)] == ["repeated"]  # its trajectory again
    assert (sim.n_executed, sim.n_refused) == (1, 0)


def test_an_execution_that_ended_waits_for_its_rollout_and_a_canceled_one_gets_no_reward(feeding, scenes):
    sim = SimExecutor(feeding.robot, FEEDING, ExecutorSettings(pair_timeout=0.5))
    a = scenes[0]
    sim.add_truth(a.context("soup"), 0.0)
    t, t2, t3 = traj(), traj(offset=0.01), traj(offset=0.02)
    assert sim.add_execution(executed(t), 1.0) == []
    (out,) = sim.add_rollout(rollout("late", a.context("soup"), t), 1.3)
    assert out.kind == "executed" and out.execution is not None
    for status, code, rid, tr in (("canceled", 0, "c", t2), ("aborted", int(ErrorCode.INVALID_GOAL), "p", t3)):
        sim.add_rollout(rollout(rid, a.context("soup"), tr), 2.0)
        (drop,) = sim.add_execution(executed(tr, status, code=code), 2.1)
        assert drop.kind == "dropped" and drop.episode and "no reward" in drop.message
    assert "preempted" in drop.message
    sim.add_rollout(rollout("tol", a.context("soup"), traj(offset=0.03)), 3.0)  # a tolerance abort is scored
    (out,) = sim.add_execution(executed(traj(offset=0.03), "aborted", code=int(ErrorCode.PATH_TOLERANCE_VIOLATED)),
                               3.1)
    assert out.kind == "executed" and "error -4" in out.message


def test_a_rollout_that_never_reached_the_arm_is_scored_on_its_plan_after_pair_timeout(feeding, scenes):
    a = scenes[0]
    sim = SimExecutor(feeding.robot, FEEDING, ExecutorSettings(pair_timeout=0.5))
    sim.add_truth(a.context("soup"), 0.0)
    t = traj()
    assert sim.add_rollout(rollout("plan", a.context("soup"), t), 0.0) == []
    assert sim.tick(0.4) == []
    (out,) = sim.tick(0.5)
    assert out.kind == "executed" and out.execution is None and "did not reach the arm" in out.message
    assert out.result.reward == feeding.execute(a, "soup", t.joint_names, t.times, t.positions).reward
    strict = SimExecutor(feeding.robot, FEEDING, ExecutorSettings(pair_timeout=0.5, score_unexecuted_rollouts=False))
    strict.add_truth(a.context("soup"), 0.0)
    strict.add_rollout(rollout("plan", a.context("soup"), t), 0.0)
    (out,) = strict.tick(0.6)
    assert out.kind == "dropped" and "did not reach the arm" in out.message


def test_rollout_waits_for_its_scene_then_is_dropped_at_its_deadline(feeding, scenes):
    sim = SimExecutor(feeding.robot, FEEDING, ExecutorSettings(scene_timeout=1.0, pair_timeout=0.0))
    a, b, c = scenes
    assert sim.add_rollout(rollout("early", a.context("soup"), traj()), 0.0) == []  # no ground truth yet
    out = sim.add_truth(a.context("soup"), 0.5)
    assert [(o.kind, o.rollout_id) for o in out] == [("executed", "early")]
    assert sim.add_rollout(rollout("lost", c.context("soup"), traj()), 1.0) == []
    assert sim.tick(1.9) == []
    (drop,) = sim.tick(2.0)
    assert drop.kind == "dropped" and drop.failed and drop.episode and "nearest" in drop.message
    assert sim.n_refused == 1 and not sim.waiting


def test_bad_rollouts_and_ground_truth_are_refused_and_counted(feeding, scenes):
    sim = SimExecutor(feeding.robot, FEEDING)
    a = scenes[0]
    few = traj(n=3)
    same_t = dataclasses.replace(traj(), times=np.zeros(20))
    wrong = Trajectory.uniform([f"j{i}" for i in range(7)], traj().positions, 5.0)
    for t, why in ((None, "no points"), (few, "at least 4"), (same_t, "strictly increasing"),
                   (wrong, "do not match the robot")):
        (o,) = sim.add_rollout(rollout("bad", a.context("soup"), t), 0.0)
        assert o.kind == "refused" and o.episode and why in o.message
    (o,) = sim.add_truth(np.r_[a.context("soup")[:6], 3.0], 0.0)
    assert o.kind == "refused" and "ground truth refused" in o.message and not o.episode
    assert sim.n_refused == 5 and sim.n_executed == 0


def test_an_execution_without_a_rollout_is_scored_bare_after_pair_timeout(feeding, scenes):
    sim = SimExecutor(feeding.robot, FEEDING, ExecutorSettings(pair_timeout=0.5))
    a = scenes[0]
    bare = traj(offset=1e-3)
    assert sim.add_execution(executed(bare, "completed", "topic"), 0.3) == []  # no ground truth yet
    (unscored,) = sim.tick(0.9)
    assert unscored.kind == "unscored" and "no ground truth" in unscored.message
    sim.add_truth(a.context("soup"), 1.0)
    assert sim.add_execution(executed(bare, "completed", "topic"), 1.0) == []
    assert sim.tick(1.4) == []
    (scored,) = sim.tick(1.5)
    assert scored.kind == "scored" and scored.rollout_id is None and "without a rollout" in scored.message
    m = executed(bare).motion
    assert scored.result.reward == feeding.execute(a, "soup", m.joint_names, m.times, m.positions).reward
    assert sim.tick(5.0) == []
    off = SimExecutor(feeding.robot, FEEDING, ExecutorSettings(pair_timeout=0.0, score_bare_trajectories=False))
    off.add_execution(executed(bare), 0.0)
    assert off.tick(1.0) == []
    paired = traj()
    assert trajectory_key(paired.joint_names, paired.times, paired.positions) != \
        trajectory_key(bare.joint_names, bare.times, bare.positions)


def test_settings_change_the_reward_weights_at_run_time(feeding, scenes):
    a = scenes[0]
    sim = SimExecutor(feeding.robot, FEEDING, ExecutorSettings(pair_timeout=0.0))
    sim.add_truth(a.context("soup"), 0.0)
    (r1,) = sim.add_rollout(rollout("w1", a.context("soup"), traj()), 0.0)
    sim.settings = dataclasses.replace(sim.settings, reward=W.RewardWeights(w_food=0.0, w_mouth=0.0, w_smooth=0.0,
                                                                            w_collision=0.0, w_limits=0.0))
    (r2,) = sim.add_rollout(rollout("w2", a.context("soup"), traj()), 0.0)
    assert r1.result.reward < 0.0 and r2.result.reward == 0.0


def test_a_reward_declares_its_settings_and_the_executor_hands_them_over(feeding, scenes):
    """reward_settings builds the settings class a reward function names (feeding's RewardWeights from the
    node's w_* values), None for one that names none (peg's); the scene a reward is given carries them."""
    from drgmm_core.sim.executor import reward_settings
    from drgmm_core.tasks.feeding.reward import feeding_reward
    from drgmm_core.tasks.peg.reward import peg_reward

    values = {name: 1.5 for name in W.RewardWeights.TABLE.names}
    assert reward_settings(feeding_reward, values) == W.RewardWeights(**values)
    assert reward_settings(feeding_reward, values.__getitem__) == W.RewardWeights(**values)
    assert reward_settings(peg_reward, values) is None
    sim = SimExecutor(feeding.robot, FEEDING, ExecutorSettings(reward=W.RewardWeights(**values)))
    truth = Truth(scenes[0].context("soup"), {"food": "soup"}, 0.0)
    scene = sim.true_scene(truth)
    assert scene.robot is feeding.robot and scene.settings.reward == W.RewardWeights(**values)
    m = traj()
    weighted = W.FeedingExecutor(feeding.robot, W.RewardWeights(**values)).execute(
        scenes[0], "soup", m.joint_names, m.times, m.positions).reward
    assert feeding_reward(scene, m)[0] == weighted != feeding.execute(scenes[0], "soup", m.joint_names, m.times,
                                                                       m.positions).reward


def test_the_recording_arm_records_the_motion_the_arm_made_and_how_it_ended():
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    arm = RecordingArm(SimulatedJointTrajectoryController(JOINTS, q0))
    t = np.linspace(0.0, 1.0, 11)
    Q = q0 + np.linspace(0.0, 0.1, 11)[:, None]
    goal = TrajectoryGoal.from_arrays(JOINTS, t, Q, np.zeros_like(Q))
    outcome, ended = arm.start(goal, 0.0)
    assert outcome.verdict.ok and ended == ()
    steps = [arm.step(0.01 * k) for k in range(1, 120)]
    (exe,) = [e for s in steps for e in s.ended]
    assert exe.source == "action" and exe.status == "succeeded" and exe.key == goal_key(goal)
    assert exe.key == trajectory_key(JOINTS, t, Q)
    m = exe.motion
    np.testing.assert_allclose(m.times, 0.01 * np.arange(len(m.times)), atol=1e-12)
    np.testing.assert_array_equal(m.positions[0], q0)  # the first cycle reads the arm before it moves
    np.testing.assert_allclose(m.positions[-1], Q[-1], atol=1e-12)
    assert abs(m.times[-1] - 1.0) < 0.011 and np.all(np.diff(m.positions[:, 0]) >= -1e-12)
    np.testing.assert_allclose(arm.joint_state(2.0).positions, Q[-1], atol=1e-12)
    # a topic trajectory that replaces it midway: the first ends "replaced", the second "completed"
    back = TrajectoryGoal.from_arrays(JOINTS, t, Q[::-1], np.zeros_like(Q))
    arm.start(back, 2.0, action=False)
    [arm.step(2.0 + 0.01 * k) for k in range(1, 30)]
    _, (replaced,) = arm.start(goal, 2.3, action=False)
    assert replaced.status == "replaced" and replaced.source == "topic" and len(replaced.motion.times) == 29
    (done,) = [e for k in range(1, 150) for e in arm.step(2.3 + 0.01 * k).ended]
    assert done.status == "completed" and done.key == goal_key(goal)
    # cancel: the goal's execution ends canceled where the arm was
    arm.start(back, 4.0)
    [arm.step(4.0 + 0.01 * k) for k in range(1, 30)]
    result, (canceled,) = arm.cancel(4.3)
    assert result.status == "canceled" and canceled.status == "canceled" and not arm.controller.moving
    assert goal_key(TrajectoryGoal(JOINTS, (goal.points[0], TrajectoryPoint(1.0, np.zeros(3))))) is None


def test_camera_episodes_replay_with_the_seed_and_frames_get_fresh_noise():
    cam = feeding_camera(width=320, height=180)
    one, two = CameraSimulator(cam, seed=4), CameraSimulator(cam, seed=4)
    eps = [(one.new_episode(draw_food=True), two.new_episode(draw_food=True)) for _ in range(3)]
    assert all(x == y for x, y in eps) and [x.index for x, _ in eps] == [0, 1, 2]
    assert eps[0][0].scene != eps[1][0].scene and eps[0][0].food in ("soup", "apple")
    rng = np.random.default_rng(4)
    assert eps[0][0].scene == W.random_scene(rng)  # scene k = the k-th random_scene draw of the seed
    f1, f2 = one.frame(), one.frame()
    assert f1.shape == (180, 320) and f1.dtype == np.uint8 and not np.array_equal(f1, f2)
    one.noise = 0.0
    np.testing.assert_array_equal(one.frame(), one.clean().astype(np.uint8))
    np.testing.assert_array_equal(one.truth("apple"), eps[2][0].scene.context("apple"))
    fixed = CameraSimulator(cam, seed=4, random_yaw=False)
    assert fixed.new_episode().yaws == (0.0, 0.0)


def test_noise_bank_windows_have_the_noise_level():
    bank = NoiseBank(100, 120, np.random.default_rng(0), margin=16)
    clean = np.full((100, 120), 128.0, np.float32)
    img = bank.apply(clean, 5.0).astype(float)
    assert img.shape == (100, 120) and abs(img.std() - 5.0) < 0.5 and abs(img.mean() - 128.0) < 1.0
    np.testing.assert_array_equal(bank.apply(clean, 0.0), clean.astype(np.uint8))


# ------------------------------------------------------------------------------------------- looks
#: sha256 (first 16 hex digits) of the original renderer's images (computed before the looks were added), with
#: the pinned numpy / OpenCV: a feeding scene with an extra tag (1280 x 720, noise seed 7) and a simulator's clean
#: rendering (640 x 360, seed 2)
ORIGINAL_RENDERS = {"feeding": "8b30f70e4d3cce3f", "simulator_clean": "7548c06467653903"}


def _digest(img: np.ndarray) -> str:
    import hashlib

    return hashlib.sha256(np.ascontiguousarray(img).tobytes()).hexdigest()[:16]


def test_the_default_look_renders_the_original_images():
    from drgmm_core.robot.vision import flat_tag
    from drgmm_core.sim import SceneLook
    from drgmm_core.tasks.feeding import tags as FT

    scene = W.random_scene(np.random.default_rng(3))
    cup = flat_tag("cup", np.array([0.5, 0.25]), 0.0, 0.05, 0.3)
    img = FT.render_feeding_scene(feeding_camera(), scene, np.random.default_rng(7), yaws=(0.4, -1.2),
                                  extra_tags=[cup])
    assert _digest(img) == ORIGINAL_RENDERS["feeding"]
    sim = CameraSimulator(feeding_camera(width=640, height=360), seed=2)
    sim.new_episode()
    assert _digest(sim.clean()) == ORIGINAL_RENDERS["simulator_clean"]
    explicit = CameraSimulator(feeding_camera(width=640, height=360), seed=2, look=SceneLook(
        generator="opencv", quiet_zone=2, plate="grey", texture="sinusoid", light_gradient=0.0, jpeg_quality=0))
    explicit.new_episode()
    np.testing.assert_array_equal(explicit.clean(), sim.clean())
    other = CameraSimulator(feeding_camera(width=640, height=360), seed=2, look=SceneLook(generator="qrcode"))
    other.new_episode()
    assert _digest(other.clean()) != ORIGINAL_RENDERS["simulator_clean"]


def test_varied_look_replays_from_its_seed_and_covers_the_ranges():
    from drgmm_core.robot.vision.rendering import GENERATORS
    from drgmm_core.sim import SceneLook, varied_look

    assert varied_look(11) == varied_look(np.random.default_rng(11)) and varied_look(11) != varied_look(12)
    looks = [varied_look(np.random.default_rng([5, k])) for k in range(300)]
    assert {lk.generator for lk in looks} == set(GENERATORS)
    assert {lk.quiet_zone for lk in looks} == set(range(2, 9))
    plates = [lk.plate for lk in looks]
    assert set(plates) == {"grey", "white", "colour", "pattern"} and plates.count("white") >= 100  # >= 1/3
    assert {lk.plate_pattern for lk in looks} == {"stripes", "checks"}
    assert {lk.texture for lk in looks} == {"sinusoid", "wood", "cloth"}
    blur, noise = np.array([lk.blur for lk in looks]), np.array([lk.noise for lk in looks])
    assert 0.4 <= blur.min() < 0.5 and 1.4 < blur.max() <= 1.5 and 1.0 <= noise.min() < 1.2 and 4.8 < noise.max() <= 5
    light = np.array([lk.light_gradient for lk in looks])
    assert 0.0 <= light.min() < 0.05 and 0.35 < light.max() <= 0.4
    q = np.array([lk.jpeg_quality for lk in looks])
    assert 50 < np.mean(q == 0) * 300 < 130 and q[q > 0].min() == 50 and q[q > 0].max() == 95
    assert all(len(lk.plate_colour) == 3 and max(lk.plate_colour) >= 150 and min(lk.plate_colour) <= 5
               for lk in looks)  # saturated colours
    base = SceneLook(tag_size=0.05)
    assert varied_look(3, base).tag_size == 0.05  # the geometry is the base's


def test_varied_camera_draws_resolutions_and_mild_lenses_at_the_feeding_pose():
    from drgmm_core.sim import varied_camera

    cams = [varied_camera(np.random.default_rng([9, k])) for k in range(120)]
    assert {(c.width, c.height) for c in cams} == {(640, 480), (1280, 720)}
    assert {c.model for c in cams if c.distorted} == {"plumb_bob", "rational_polynomial", "equidistant"}
    assert 10 < sum(not c.distorted for c in cams) < 50
    ref = feeding_camera()
    for c in cams:
        np.testing.assert_allclose(c.T_table_cam, ref.T_table_cam)
        assert c.K[0, 0] == pytest.approx(c.width / 1280 * ref.K[0, 0]) and c.K[0, 2] == c.width / 2
        W_, H_ = c.width, c.height
        edge = np.array([[0, 0], [W_ - 1, 0], [0, H_ - 1], [W_ - 1, H_ - 1]], float)
        moved = np.linalg.norm(c.undistort(edge) - edge, axis=1).max()
        assert moved < 0.08 * np.hypot(W_, H_)  # mild: at most a few % of the diagonal at the corners
    assert max(np.linalg.norm(c.undistort(np.array([[0.0, 0.0]])) - [0, 0]) for c in cams if c.distorted) > 5
    assert varied_camera(4).dist.tolist() == varied_camera(4).dist.tolist()


def test_a_varied_look_renders_and_frames_get_jpeg_after_the_noise():
    """(What a render costs: benchmarks/bench_sim.py.)"""
    from drgmm_core.sim import SceneLook

    cam = feeding_camera()
    look = SceneLook(generator="segno", quiet_zone=6, plate="pattern", texture="wood", texture_seed=4, blur=1.0,
                     light_gradient=0.3, jpeg_quality=60, noise=3.0)
    sim = CameraSimulator(cam, seed=1, look=look)
    sim.new_episode()
    clean = sim.clean()
    f1, f2 = sim.frame(), sim.frame()
    assert f1.shape == (720, 1280) and not np.array_equal(f1, f2)
    raw = sim.noise_bank.apply(clean, 0.0)
    assert 0.3 < np.abs(f1.astype(float) - raw).mean() < 8.0
    sim.set_look(noise=0.0)
    assert sim.clean() is clean  # noise and JPEG do not render the scene again
    comp = sim.frame()
    assert not np.array_equal(comp, raw) and np.abs(comp.astype(float) - raw).mean() < 3.0  # JPEG only
    sim.set_look(jpeg_quality=0)
    np.testing.assert_array_equal(sim.frame(), raw)
    sim.set_look(plate="white")
    assert sim.clean() is not clean and not np.array_equal(sim.clean(), clean)
    with pytest.raises(DrgmmInputError, match="no setting"):
        sim.set_look(sparkle=1.0)
    for bad in (dict(quiet_zone=17), dict(generator="zint"), dict(plate_colour=(300, 0, 0)),
                dict(jpeg_quality=101), dict(light_gradient=-0.1)):
        with pytest.raises(DrgmmInputError):
            SceneLook(**bad)


def test_an_arranged_scene_is_shown_and_the_sequence_does_not_advance():
    """new_episode(scene=...): someone arranged the plates and the head (teach-sim's teacher, sim/arrange): that
    layout is the episode's (at the simulator's table height); the seeded sequence goes on where it was."""
    cam = W.tags.feeding_camera(width=640, height=480)
    a, b = CameraSimulator(cam, seed=5), CameraSimulator(cam, seed=5)
    first = a.new_episode().scene
    assert first == b.new_episode().scene
    layout = W.random_scene(np.random.default_rng(99), table_z=0.3)
    ep = a.new_episode(scene=layout)
    assert ep.index == 1 and ep.scene.soup_xy == layout.soup_xy and ep.scene.head_xy == layout.head_xy
    assert ep.scene.table_z == a.table_z
    np.testing.assert_allclose(a.truth("soup"), W.Scene(layout.soup_xy, layout.apple_xy, layout.head_xy,
                                                         a.table_z).context("soup"))
    assert a.new_episode().scene == b.new_episode().scene  # the sequence's second scene, for both
    assert W.layout_ok(layout.soup_xy, layout.apple_xy, layout.head_xy)
    assert not W.layout_ok((0.4, 0.0), (0.41, 0.0), (0.8, 0.0))  # plates on top of each other
