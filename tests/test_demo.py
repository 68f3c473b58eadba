"""`drgmm demo`: every node its own process over loopback DDS, a few episodes with learning, clean stop."""

from __future__ import annotations

import json
import subprocess
import sys

from rosutil import ros_env


def test_demo_runs_the_loop_learns_and_stops_cleanly(tmp_path):
    out = tmp_path / "demo"
    p = subprocess.run([sys.executable, "-m", "drgmm_ros.cli", "demo", "--episodes", "8", "--batch-size", "3",
                        "--out", str(out)], capture_output=True, text=True, env=ros_env(), timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    s = json.loads((out / "demo_summary.json").read_text())
    assert s["episodes"] == 8 and s["acted"] >= 6, s["episodes_detail"]
    assert s["food_correct_rate"] == 1.0
    assert s["context_error_mm"]["max"] < 5.0  # perception within 5 mm of the simulator's ground truth
    assert max(s["model_versions"]) >= 2  # the learner updated (batches of 3) and announced new versions
    assert set(s["exit_codes"].values()) == {0}, s["exit_codes"]  # every node stopped cleanly on SIGINT
    assert s["greedy_evaluation"] is not None and s["greedy_evaluation"]["final"]["no_action_rate"] < 0.5
    assert (out / "learning_curve.png").stat().st_size > 10_000
    assert "drgmm demo: 8 episodes" in p.stdout


def test_the_demo_alternates_the_foods_of_the_feeding_world():
    from drgmm_core.experiments.learning_demo import alternating_food
    from drgmm_core.tasks.feeding import FOOD_CODES, FOODS

    foods = [alternating_food(i) for i in range(5)]
    assert foods == ["soup", "apple", "soup", "apple", "soup"]
    assert set(foods) == set(FOODS.values()) and [FOOD_CODES[f] for f in foods[:2]] == sorted(FOODS)
