"""`drgmm demo`: every node its own process over loopback DDS, a few episodes with learning through the policy's
Act action and the simulated arm's FollowJointTrajectory action, clean stop."""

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
    h = s["heldout"]  # the mean policy of every version on the same held-out scenes
    assert h["versions"][0] == 0 and h["versions"][1:] == s["model_versions"][-len(h["versions"]) + 1:]
    assert len(h["reward_mean"]) == len(h["reward_ci95"]) == len(h["mouth_error_mm"]) == len(h["versions"])
    assert max(h["no_action_rate"]) < 0.5 and all(c > 0 for c in h["reward_ci95"])
    assert (out / "learning_curve.png").stat().st_size > 10_000
    assert "drgmm demo: 8 episodes" in p.stdout and "0 controller error(s)" in p.stdout
    # the action path: every reward is of an Act result's rollout, the arm's controller answered SUCCESSFUL (0),
    # and the policy acted on goals only, executing through the arm's action (not on the context stream)
    ok = [r for r in s["episodes_detail"] if r["status"] == "ok"]
    assert all(len(r["rollout_id"]) == 36 and r["controller_error_code"] == 0 for r in ok), ok
    assert len({r["rollout_id"] for r in ok}) == len(ok) and s["controller_errors"] == 0
    log = (out / "logs" / "policy.log").read_text()
    assert "active: answering goals on ~/act\n" in log  # not "... and contexts": act_on_context off
    assert "executed by /panda_arm_controller/follow_joint_trajectory" in log


def test_controller_errors_are_counted_in_the_summary():
    from drgmm_core.experiments.learning_demo import controller_error, summarize

    ok = {"episode": 0, "food": "soup", "context_error_m": 1e-4, "component": 0, "chosen_food": "soup",
          "reward": -0.1, "model_version": 0, "status": "ok", "rollout_id": "a", "controller_error_code": 0,
          "controller_error_string": "goal reached"}
    aborted = {**ok, "episode": 1, "status": "no action (controller_failed)", "controller_error_code": -4,
               "controller_error_string": "path tolerance violated"}
    unavailable = {"episode": 2, "food": "soup", "context_error_m": 1e-4, "status": "no action "
                   "(controller_unavailable)", "rollout_id": "", "controller_error_code": 0,
                   "controller_error_string": ""}
    refused = {**unavailable, "episode": 3, "status": "no action (out_of_support)"}
    assert [controller_error(r) for r in (ok, aborted, unavailable, refused)] == [False, True, True, False]
    assert controller_error({"episode": 4, "food": "soup", "status": "no context"}) is False
    s = summarize([ok, aborted, unavailable, refused], [0], {}, 1.0, 10)
    assert s["controller_errors"] == 2 and s["acted"] == 1


def test_the_demo_alternates_the_foods_of_the_feeding_world():
    from drgmm_core.experiments.learning_demo import alternating_food
    from drgmm_core.tasks.feeding import FOOD_CODES, FOODS

    foods = [alternating_food(i) for i in range(5)]
    assert foods == ["soup", "apple", "soup", "apple", "soup"]
    assert set(foods) == set(FOODS.values()) and [FOOD_CODES[f] for f in foods[:2]] == sorted(FOODS)


def test_the_peg_demo_runs_the_peg_loop_through_the_nodes(tmp_path):
    """``drgmm demo --task peg``: the peg scene's camera and perception, the policy acting on the Panda through the
    simulated arm, the peg reward on its executed motion, the learner's versions, the peg held-out evaluation."""
    out = tmp_path / "peg"
    p = subprocess.run([sys.executable, "-m", "drgmm_ros.cli", "demo", "--task", "peg", "--episodes", "8",
                        "--batch-size", "3", "--out", str(out)], capture_output=True, text=True, env=ros_env(),
                       timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    s = json.loads((out / "demo_summary.json").read_text())
    assert s["episodes"] == 8 and s["acted"] >= 6, s["episodes_detail"]
    errs = s["context_errors"]  # s1 and s2 perceived within 0.03 rad of the simulator's truth, each
    assert list(errs) == ["s1", "s2"] and all(e["unit"] == "rad" and e["max"] < 0.03 for e in errs.values()), errs
    assert max(s["model_versions"]) >= 2 and set(s["exit_codes"].values()) == {0}, s["exit_codes"]
    ok = [r for r in s["episodes_detail"] if r["status"] == "ok"]
    assert all(r["controller_error_code"] == 0 and -20.0 < r["reward"] < 0.0 for r in ok), ok
    log = (out / "logs" / "executor_sim.log").read_text()
    assert log.count("(peg: goal ") >= len(ok)  # scored by the peg task file's reward function
    h = s["heldout"]
    assert h["versions"][0] == 0 and len(h["goal_error_mm"]) == len(h["versions"]) >= 2
    assert "food" not in p.stdout.split("\n")[0] and "held-out scenes" in p.stdout
