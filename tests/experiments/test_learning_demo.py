"""The demo's learning study, ROS-free: a teacher's systematic error (the mannequin's mouth off where the head tag
puts it), the held-out evaluation of every model version, the in-process learning loop."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.experiments.feeding import RHO, make_feeding_demos, mannequin_scene
from drgmm_core.experiments.learning_demo import (LearningSettings, heldout_contexts, heldout_evaluation,
                                                  heldout_line, learning_runs, simulate_learning)
from drgmm_core.model import DrGmmModel
from drgmm_core.tasks.feeding import Scene, scene_from_context

OFFSET = 0.04


def test_the_mannequin_mouth_is_moved_in_the_faces_frame():
    s = Scene((0.45, -0.2), (0.45, 0.2), (0.8, 0.0))
    assert np.allclose(mannequin_scene(s).mouth, s.mouth)
    # the face looks at the robot (along -x here): its left is -y; toward the robot is -x; up is +z
    assert np.allclose(mannequin_scene(s, (OFFSET, 0, 0)).mouth - s.mouth, [0, -OFFSET, 0])
    assert np.allclose(mannequin_scene(s, (0, OFFSET, 0)).mouth - s.mouth, [-OFFSET, 0, 0])
    assert np.allclose(mannequin_scene(s, (0, 0, OFFSET)).mouth - s.mouth, [0, 0, OFFSET])
    tilted = Scene((0.45, -0.2), (0.45, 0.2), (0.75, 0.25))
    d = mannequin_scene(tilted, (OFFSET, 0, 0)).mouth - tilted.mouth
    assert np.isclose(np.linalg.norm(d), OFFSET) and abs(d[:2] @ tilted.face_normal[:2]) < 1e-12
    assert mannequin_scene(tilted, (OFFSET, 0, 0)).soup_xy == tilted.soup_xy


@pytest.fixture(scope="module")
def taught():
    """The accurate and the mis-taught demonstrations of the same seed and their models."""
    good, bad = (make_feeding_demos(20, seed=0, mouth_offset=(off, 0, 0)) for off in (0.0, OFFSET))
    return good, bad, DrGmmModel(n_basis=15, rho=RHO, seed=0).fit(bad)


def test_the_mistaught_demonstrations_feed_a_mouth_off_by_the_offset_and_record_the_true_context(taught):
    good, bad, _ = taught
    for demos, expected in ((good, 0.0), (bad, OFFSET)):
        miss = [np.linalg.norm(y[-1, :3] - scene_from_context(c)[0].mouth)
                for y, c in zip(demos.trajectories, demos.contexts)]
        assert abs(np.median(miss) - expected) < 0.005, (expected, np.median(miss))
    # the default draws the same demonstrations as before the option
    assert np.array_equal(make_feeding_demos(1, seed=3).trajectories[0],
                          make_feeding_demos(1, seed=3, mouth_offset=(0, 0, 0)).trajectories[0])


def test_heldout_evaluation_measures_the_mistaught_models_mouth_error(taught):
    from drgmm_core.experiments.shipped import path_of

    _, _, bad = taught
    h = heldout_evaluation([path_of("feeding"), bad], heldout_contexts(8))
    assert h["n_scenes"] == 8 and len(h["versions"]) == 2 and max(h["no_action_rate"]) < 0.3
    assert h["mouth_error_mm"][0] < 10.0 and abs(h["mouth_error_mm"][1] - 1000 * OFFSET) < 8.0, h
    assert h["reward_mean"][1] < h["reward_mean"][0] - 0.2  # 4 cm cost 0.4 of the reward's mouth term
    assert all(c > 0 for c in h["reward_ci95"]) and "mouth" in heldout_line(h)


def test_simulate_learning_updates_every_batch_and_is_deterministic(taught):
    _, _, bad = taught
    st = LearningSettings(exploration=1.0, batch_size=4, forgetting=0.9, epsilon=1.0)
    a, b = (simulate_learning(bad, 12, st, seed=2) for _ in range(2))
    assert [m.version_ for m in a] == list(range(len(a))) and len(a) >= 3  # 12 episodes, batches of 4
    assert np.array_equal(a[-1].gmm_.means, b[-1].gmm_.means)
    assert not np.allclose(a[-1].gmm_.means, bad.gmm_.means)
    pc = simulate_learning(bad, 12, LearningSettings(1.0, 4, 0.9, 1.0, "per_component"), seed=2)
    assert len(pc) == len(a) and not np.allclose(pc[-1].gmm_.means, a[-1].gmm_.means)  # the components' REPS


def _improved(h: dict) -> bool:
    """The last version's held-out reward is above the first's with separate 95 % intervals."""
    return h["reward_mean"][1] - h["reward_ci95"][1] > h["reward_mean"][0] + h["reward_ci95"][0]


def test_the_demos_settings_remove_part_of_the_shipped_mistaught_models_error():
    """The demo's start model and learning settings (LearningSettings' defaults), in one process, seeds 0-3: within
    50 episodes (5 updates) the held-out mouth error falls on every seed and by more than 5 mm on average, and the
    mean reward over the seeds rises above the first version's 95 % interval (measured: 40.3 -> 34.3, 24.2, 35.2,
    30.3 mm; rewards -0.470 +- 0.017 -> -0.405 on average)."""
    from drgmm_core.experiments.shipped import path_of

    start = DrGmmModel.load(path_of("feeding_mistaught"))
    runs = learning_runs(start, 50, LearningSettings(), range(4))
    first = runs[0]["mouth_error_mm"][0]
    assert first > 35.0 and all(h["versions"][1] >= 4 for h in runs), runs
    assert all(h["mouth_error_mm"][1] < first for h in runs), runs
    assert np.mean([h["mouth_error_mm"][1] for h in runs]) < first - 5.0, runs
    assert np.mean([h["reward_mean"][1] for h in runs]) > runs[0]["reward_mean"][0] + runs[0]["reward_ci95"][0]


@pytest.mark.slow
def test_credit_by_terms_halves_the_error_within_100_episodes_on_average_and_beats_credit_by_episode():
    """Seeds 0-15 of the demo's loop in one process (docs/learning.md; one seed's final error varies by ~4 mm from
    seed to seed, so a mean over 16 is known to ~1 mm): with credit by terms (the demo's settings) every seed's
    final held-out reward beats the first version's with separate 95 % intervals and the mean mouth error over the
    seeds is at least halved within 100 episodes; crediting whole rewards to whole rollouts (the paper's), the same
    loop ends with a larger mean error and a lower mean reward."""
    from dataclasses import replace

    from drgmm_core.experiments.shipped import path_of

    start = DrGmmModel.load(path_of("feeding_mistaught"))
    out = {}
    for credit in ("terms", "episode"):
        runs = learning_runs(start, 100, replace(LearningSettings(), credit=credit), range(16))
        out[credit] = (np.mean([h["mouth_error_mm"][1] for h in runs]), np.mean([h["reward_mean"][1] for h in runs]),
                       runs)
    mouth, reward, runs = out["terms"]
    first = runs[0]["mouth_error_mm"][0]
    assert mouth <= 0.5 * first, out["terms"][:2]
    assert all(_improved(h) for h in runs), [h["reward_mean"] for h in runs]
    assert out["episode"][0] > mouth and out["episode"][1] < reward, (out["episode"][:2], out["terms"][:2])


def test_learning_runs_give_the_same_evaluations_in_worker_processes_as_in_this_one(taught):
    _, _, bad = taught
    st = LearningSettings(batch_size=4)
    ctx = heldout_contexts(4)
    here = learning_runs(bad, 12, st, (0, 1), ctx, n_workers=1)
    there = learning_runs(bad, 12, st, (0, 1), ctx, n_workers=2)
    assert [h["versions"] for h in here] == [[0, 3], [0, 3]] == [h["versions"] for h in there]
    for a, b in zip(here, there):  # the same runs, up to the last bits of the floating point
        for k in ("reward_mean", "reward_ci95", "mouth_error_mm", "no_action_rate"):
            np.testing.assert_allclose(a[k], b[k], rtol=1e-6)


def test_the_summary_of_a_task_files_demo_says_what_happened(tmp_path):
    """A task file's demo (rows with each entry's ``context_errors``): the printed summary reports each entry's
    perception error in its unit (metres and radians never in one number), the held-out evaluation's rewards
    without a mm error it does not have, and, when the learner announced versions, no claim of no model update."""
    from drgmm_core.experiments.learning_demo import summarize, summary_text

    units = {"box_x": "m", "box_yaw": "rad"}
    rows = [{"episode": i, "context_errors": {"box_x": 0.002 * (i + 1), "box_yaw": 0.01 * (4 - i)}, "status": "ok",
             "reward": -0.01, "model_version": i // 2, "rollout_id": str(i), "controller_error_code": 0}
            for i in range(4)]
    paths = (tmp_path / "curve.png", tmp_path / "summary.json")
    s = summarize(rows, [1], {}, 1.0, 2, None, units)
    assert s["context_errors"]["box_x"] == {"unit": "m", "median": pytest.approx(0.005), "max": pytest.approx(0.008)}
    updated = summary_text(s, 2, paths)
    assert ("perception error (|context - truth| per entry): median box_x 0.0050 m, box_yaw 0.0250 rad; max "
            "box_x 0.0080 m, box_yaw 0.0400 rad") in updated
    assert "no context perceived" not in updated and "no model update" not in updated
    assert "model versions announced by the learner: [1]" in updated and "no held-out evaluation" in updated
    assert "no model update: no held-out evaluation" in summary_text(summarize(rows, [], {}, 1.0, 2, None, units),
                                                                       2, paths)
    held = {"n_scenes": 50, "versions": [0, 1], "reward_mean": [-0.05, -0.01], "reward_ci95": [0.002, 0.001],
            "no_action_rate": [0.0, 0.0], "terms": {"miss": [-0.05, -0.01]}, "details": {"miss_m": [0.05, 0.01]}}
    text = summary_text(summarize(rows, [1], {}, 1.0, 2, held, units), 2, paths)
    assert "mean policy on 50 held-out scenes: reward -0.050 +- 0.002 (v0) -> -0.010 +- 0.001 (v1)" in text
    from drgmm_core.experiments.learning_demo import plot_learning_curve

    assert plot_learning_curve(rows, 2, tmp_path / "file.png", held).stat().st_size > 0  # no error axis, no error