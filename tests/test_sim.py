"""The simulators' logic without ROS (drgmm_core.sim): scene matching, deadlines, pairing by content, counters;
the camera's episode sequence and its noise bank."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drgmm_core.robot.learner import Rollout
from drgmm_core.robot.trajectory import Trajectory
from drgmm_core.sim import CameraSimulator, ExecutorSettings, NoiseBank, SceneHistory, SimExecutor, Truth
from drgmm_core.sim.executor import trajectory_key
from drgmm_core.tasks import feeding as W
from drgmm_core.tasks.feeding import FeedingExecutor
from drgmm_core.tasks.feeding.tags import feeding_camera

JOINTS = [f"panda_joint{i}" for i in range(1, 8)]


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
    h = SceneHistory(maxlen=2)
    a, b, c = scenes
    for i, s in enumerate((a, b)):
        assert h.add(Truth(s.context("soup"), s, "soup", float(i)))
    assert not h.add(Truth(b.context("soup"), b, "soup", 2.0))  # a repeat of the newest is merged
    noisy = a.context("soup") + 0.004
    noisy[6] = 1.0
    assert h.match(noisy, 0.03).scene == a
    assert h.match(a.context("apple"), 0.03) is None  # the same table asked for the other food: another episode
    assert h.match(c.context("soup"), 0.03) is None
    assert h.match(c.context("soup"), 0.0).scene == b  # tolerance 0: the newest scene
    h.add(Truth(c.context("soup"), c, "soup", 3.0))
    assert h.match(a.context("soup"), 0.03) is None  # history of 2: the oldest is gone
    assert h.nearest_distance(a.context("soup")) > 0.03


def test_rollout_is_executed_once_in_its_scene_with_the_reward_of_the_feeding_executor(feeding, scenes):
    sim = SimExecutor(feeding, ExecutorSettings(scene_timeout=1.0))
    a, b, _ = scenes
    assert sim.add_truth(a.context("soup"), 0.0) == []
    sim.add_truth(b.context("soup"), 0.1)  # the simulator moved on
    out = sim.add_rollout(rollout("r1", a.context("soup"), traj()), 0.2)
    assert [o.kind for o in out] == ["executed"] and out[0].episode and out[0].rollout_id == "r1"
    t = traj()
    assert out[0].result.reward == feeding.execute(a, "soup", t.joint_names, t.times, t.positions).reward
    assert out[0].truth.scene == a and out[0].context_error == 0.0 and out[0].planned_food == "soup"
    assert [o.kind for o in sim.add_rollout(rollout("r1", a.context("soup"), traj()), 0.3)] == ["repeated"]
    assert (sim.n_executed, sim.n_refused) == (1, 0)


def test_rollout_waits_for_its_scene_then_is_dropped_at_its_deadline(feeding, scenes):
    sim = SimExecutor(feeding, ExecutorSettings(scene_timeout=1.0))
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
    sim = SimExecutor(feeding)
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


def test_a_rollouts_trajectory_is_not_scored_twice_and_a_bare_one_is_scored_after_pair_timeout(feeding, scenes):
    sim = SimExecutor(feeding, ExecutorSettings(pair_timeout=0.5))
    a = scenes[0]
    sim.add_truth(a.context("soup"), 0.0)
    paired, bare = traj(), traj(offset=1e-3)
    assert sim.add_trajectory(paired, 0.1) == []  # the arm's copy may come before the rollout
    assert [o.kind for o in sim.add_rollout(rollout("r", a.context("soup"), paired), 0.2)] == ["executed"]
    assert sim.add_trajectory(paired, 0.3) == []  # ... or after it
    assert sim.add_trajectory(bare, 0.3) == []
    assert sim.tick(0.7) == []
    (scored,) = sim.tick(0.8)
    assert scored.kind == "scored" and scored.rollout_id is None and "without a rollout" in scored.message
    assert scored.result.reward == feeding.execute(a, "soup", bare.joint_names, bare.times, bare.positions).reward
    assert sim.tick(5.0) == []
    off = SimExecutor(feeding, ExecutorSettings(pair_timeout=0.0, score_bare_trajectories=False))
    off.add_trajectory(bare, 0.0)
    assert off.tick(1.0) == []
    assert trajectory_key(paired.joint_names, paired.times, paired.positions) != \
        trajectory_key(bare.joint_names, bare.times, bare.positions)


def test_settings_change_the_reward_weights_at_run_time(feeding, scenes):
    a = scenes[0]
    sim = SimExecutor(feeding)
    sim.add_truth(a.context("soup"), 0.0)
    (r1,) = sim.add_rollout(rollout("w1", a.context("soup"), traj()), 0.0)
    sim.settings = dataclasses.replace(sim.settings, weights=W.RewardWeights(food=0.0, mouth=0.0, smooth=0.0,
                                                                            collision=0.0, limits=0.0))
    (r2,) = sim.add_rollout(rollout("w2", a.context("soup"), traj()), 0.0)
    assert r1.result.reward < 0.0 and r2.result.reward == 0.0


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
