"""A third task written as configuration only (issue 20 item 7): a task file in tmp_path — reach above a tagged box
whose place and height vary, the context [box_x, box_y, box_z] from its one tag, its scene, its simulated teacher
and the generic reach reward declared in the file, no line of code for it — taught in simulation through the nodes
(``drgmm teach-sim --task FILE``: camera_sim_node drawing the file's scene, perception_node reading its context,
teach_node recording), fitted (``drgmm fit``) and acted on by ``policy_node`` through the simulated controller
(``executor_sim_node task:=FILE``, scoring with ``drgmm_core.sim.scoring:reach_reward``); on held-out scenes the
acted motion ends near the declared target, and the executor's reward is minus that miss; ``drgmm demo --task
FILE`` learns on it."""

from __future__ import annotations

import json
import os
import subprocess

import rosutil  # noqa: F401,I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, DEADLINE, Participant, drgmm_cmd, popen, ros_env, start_node, stop_node

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from drgmm_core.model import DemoSet, DrGmmModel
from drgmm_core.sim.task_scene import random_scene, scene_from_context, target_point
from drgmm_core.tasks.feeding import feeding_robot
from drgmm_core.tasks.task_file import load_task
from drgmm_ros.conversions import context as context_conv, learning as learning_conv
from taskutil import REACH_BOX as TASK

N_DEMOS = 20
SEED = 3  # the camera's scene sequence and the teacher's draws
HELD_OUT = 5  # scenes of another seed, acted on
HELD_OUT_SEED = 100
# m: how far a taught demonstration's end may be from its scene's target: the teacher's miss (3 mm per axis, 9 mm
# at 3 sigma of its norm) and the perceived context's error (the recorded contexts are perceived, the target the
# truth's; teach-sim's perception is within 5 mm, tests/ros/test_teach_sim.py)
TAUGHT_TOL = 0.015
# m: how far the acted motion's end may be from the held-out scene's target. Measured through the nodes (20
# demonstrations, 5 held-out scenes): the worst miss 10.0 mm with the teaching seed 3, 2.0 mm with seed 4; the same
# pipeline without ROS (the teacher's IK paths, 20 held-out scenes) 7-11 mm. Twice the worst; a motion that ignored
# the context misses the held-out targets by several centimetres (their spread is checked to be 3 times this)
ACTED_TOL = 0.02
RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=100,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=5,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def run(*args, timeout: float) -> dict:
    """A ``drgmm`` command with --json: its output, or the test fails with its stderr."""
    p = popen(drgmm_cmd(*args, "--json"), env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        pytest.fail(f"drgmm {args[0]} did not finish in {timeout:.0f} s; stderr: {err[-3000:]}")
    if p.returncode != 0:
        pytest.fail(f"drgmm {args[0]} exited {p.returncode}; stdout: {out[-3000:]}; stderr: {err[-3000:]}")
    return json.loads(out)


@pytest.fixture(scope="module")
def taught(tmp_path_factory):
    """The task file, its demonstrations taught through the nodes and the model fitted to them."""
    tmp = tmp_path_factory.mktemp("config_task")
    path = tmp / "reach_box.task.yaml"
    path.write_text(TASK)
    demos, model = tmp / "demos.npz", tmp / "model.npz"
    teach = run("teach-sim", "--task", path, "--demos", str(N_DEMOS), "--seed", str(SEED), "--out", demos,
                timeout=40 * DEADLINE)
    # one component (one way of reaching); rho 0.999 keeps the latent dimensions of the target's three coordinates
    fit = run("fit", demos, "-o", model, "--n-components", "1", "--rho", "0.999", timeout=10 * DEADLINE)
    return {"tmp": tmp, "path": path, "task": load_task(str(path)), "teach": teach, "fit": fit, "model": model,
            "demos": demos}


def test_the_file_task_is_taught_in_its_camera_scenes(taught):
    task, res = taught["task"], taught["teach"]
    assert res["n_demos"] == N_DEMOS and res["saved"] and all(r["ok"] for r in res["rows"]), res["rows"]
    assert set(res["exit_codes"].values()) == {0}, res["exit_codes"]
    # the camera drew the file's scenes from its seed, one per demonstration, in order
    rng = np.random.default_rng(SEED)
    for r in res["rows"]:
        np.testing.assert_allclose(r["truth"], random_scene(task, rng).context(), atol=1e-9)
    errs = res["context_errors"]  # the perception read the box within a centimetre, on each axis
    assert {n: e["unit"] for n, e in errs.items()} == dict.fromkeys(task.context_names, "m")
    assert all(e["max"] < 0.01 for e in errs.values()), errs
    assert all(4.0 <= r["duration_s"] <= 6.0 for r in res["rows"])  # the file's teach.duration
    demos = DemoSet.load(taught["demos"])
    assert demos.context_names == list(task.context_names) and demos.dof_names[:3] == ["x", "y", "z"]
    for traj, r in zip(demos.trajectories, res["rows"]):  # each ends where the teacher took the tool
        target = target_point(task, scene_from_context(task, np.asarray(r["truth"])).poses)
        assert np.linalg.norm(traj[-1, :3] - target) < TAUGHT_TOL
    assert taught["fit"]["n_demos"] == N_DEMOS and taught["fit"]["n_components"] == 1
    assert list(DrGmmModel.load(taught["model"]).context_names_) == list(task.context_names)


def test_the_demo_learns_on_the_file_task(taught):
    """``drgmm demo --task FILE --model MODEL``: the five nodes on the file's scenes and reward, the learner updating
    the fitted model from the executor's rewards (before the acting fixture: the demo starts nodes of the same
    names)."""
    out = taught["tmp"] / "demo"
    p = popen(drgmm_cmd("demo", "--task", taught["path"], "--model", taught["model"], "--episodes", "4",
                        "--batch-size", "2", "--out", out), env=ros_env(), stdout=subprocess.PIPE,
              stderr=subprocess.PIPE, text=True)
    printed, err = p.communicate(timeout=20 * DEADLINE)
    assert p.returncode == 0, err[-3000:]
    summary = json.loads((out / "demo_summary.json").read_text())
    rows = summary["episodes_detail"]
    assert [r["status"] for r in rows] == ["ok"] * 4 and summary["controller_errors"] == 0, rows
    assert max(summary["model_versions"]) >= 1  # the learner updated the model from this task's rewards
    errs = summary["context_errors"]  # each coordinate of the box perceived within a centimetre
    assert list(errs) == list(taught["task"].context_names) and all(e["max"] < 0.01 for e in errs.values()), errs
    # the held-out evaluation: the mean policy of the start model and of each version on the file's 50 scenes of
    # their own seed, scored by the file's reach reward (minus the miss of the end to the target, a few mm taught)
    h = summary["heldout"]
    assert h["n_scenes"] == 50 and h["versions"][0] == 0 and len(h["versions"]) >= 2, h
    # no action: a scene in a corner of the box's ranges, outside the support of the 20 demonstrations (measured: 1
    # of the 50, out_of_support, at the teaching seed 3)
    assert max(h["no_action_rate"]) <= 0.1 and list(h["terms"]) == ["miss"], h
    assert all(-ACTED_TOL < r < 0.0 for r in h["reward_mean"]), h
    assert "mean policy on 50 held-out scenes" in printed, printed
    # the policy samples around its mean in the demo (exploration): measured rewards -4 to -11 mm at seed 3
    assert min(r["reward"] for r in rows) > -1.5 * ACTED_TOL, rows


@pytest.fixture(scope="module")
def acting(taught):
    """The simulated arm scoring the file's task and a policy node acting the fitted model through it."""
    tmp = taught["tmp"]
    action = "/panda_arm_controller/follow_joint_trajectory"
    logs = {"sim": tmp / "executor.log", "policy": tmp / "policy.log"}
    sim = start_node("executor_sim_node", "--params-file", str(CONFIG / "robot.yaml"), "--params-file",
                     str(CONFIG / "executor_sim.yaml"), "-p", f"task:={taught['path']}", "-p",
                     f"controller_action:={action}", "-p", "real_time_factor:=10.0", "-p", "pair_timeout:=2.0",
                     "-p", f"scene_timeout:={DEADLINE!r}", log=logs["sim"])
    policy = start_node("policy_node", "--params-file", str(CONFIG / "robot.yaml"), "--params-file",
                        str(CONFIG / "policy.yaml"), "-p", f"model_path:={taught['model']}", "-p",
                        f"controller_action:={action}", "-p", "act_on_context:=off", "-p", "mode:=mean",
                        "-p", "follow_model_updates:=false", "-p", f"controller_wait:={DEADLINE!r}",
                        log=logs["policy"])
    peer = Participant(f"config_task_test_{os.getpid()}")
    rewards: dict[str, tuple] = {}
    truth = peer.node.create_publisher(context_conv.Context, "sim/context_truth", LATCHED)
    reward_sub = peer.node.create_subscription(
        learning_conv.Reward, "drgmm/reward",
        lambda m: rewards.setdefault(m.rollout_id, learning_conv.reward_from_msg(m)), RELIABLE)
    try:
        # matched, not only in the graph: this reader has the arm's reward writer, the arm has the truth reader
        peer.wait(lambda: truth.get_subscription_count() >= 1 and reward_sub.get_publisher_count() >= 1,
                  "the simulated arm's endpoints")
        yield {**taught, "truth": truth, "rewards": rewards, "peer": peer, "logs": logs}
    finally:
        peer.close()
        codes = [stop_node(p) for p in (policy, sim)]
    assert codes == [0, 0], [log.read_text()[-2000:] for log in logs.values()]


def test_the_acted_motion_ends_at_the_declared_target_on_held_out_scenes(acting):
    task, peer, rewards = acting["task"], acting["peer"], acting["rewards"]
    robot = feeding_robot()  # the Panda and the spoon of robot.yaml: the tool the policy and the executor control
    rng = np.random.default_rng(HELD_OUT_SEED)
    scenes = [random_scene(task, rng) for _ in range(HELD_OUT)]
    targets = np.array([target_point(task, s.poses) for s in scenes])
    assert np.linalg.norm(targets - targets.mean(axis=0), axis=1).max() > 3 * ACTED_TOL  # no one end fits them all
    misses = []
    for k, scene in enumerate(scenes):
        ctx = scene.context()
        # the ground truth the executor scores in, as camera_sim_node publishes it
        acting["truth"].publish(context_conv.context_to_msg(ctx, task.context_names))
        out = run("act", "--context", ",".join(repr(float(v)) for v in ctx), "--names", ",".join(task.context_names),
                  "--wait", repr(DEADLINE), "--timeout", repr(3 * DEADLINE), timeout=5 * DEADLINE)
        assert out["acted"] and out["controller_error_code"] == 0, out
        names = out["trajectory"]["joint_names"]
        last = np.asarray(out["trajectory"]["positions"][-1])
        end = robot.fk(np.array([last[names.index(j)] for j in robot.joint_names]))[0]
        miss = float(np.linalg.norm(end - targets[k]))
        misses.append(miss)
        rid = out["rollout_id"]
        peer.wait(lambda: rid in rewards, f"the reward of rollout {rid} (held-out scene {k})")
        reward, terms = rewards[rid][1], {t.name: t.value for t in rewards[rid][2]}
        # the executor's reach reward: minus the miss of the executed motion's end (the arm's, tracking the plan)
        assert set(terms) == {"miss"} and terms["miss"] == pytest.approx(reward)
        assert reward == pytest.approx(-miss, abs=0.002), (reward, miss)
    assert max(misses) < ACTED_TOL, misses


def test_a_file_the_simulators_cannot_run_is_one_line(tmp_path):
    """teach-sim needs scene and teach sections, demo a start model: each refusal one line, before any node."""
    no_teach = tmp_path / "no_teach.task.yaml"
    no_teach.write_text(TASK.split("teach:\n")[0])
    mine = tmp_path / "reach_box.task.yaml"
    mine.write_text(TASK)
    for args, expect in [(("teach-sim", "--task", no_teach, "--demos", "1", "--out", tmp_path / "d.npz"),
                          f"drgmm: error: teach-sim --task: task reach_box ({no_teach}) has no scene and teach "
                          "sections"),
                         (("demo", "--task", mine, "--episodes", "1", "--out", tmp_path / "demo"),
                          f"drgmm: error: demo --task {mine}: no start model (--model, or the task file's model)")]:
        p = popen(drgmm_cmd(*args), env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _, err = p.communicate(timeout=5 * DEADLINE)
        assert p.returncode == 2 and len(err.strip().splitlines()) == 1 and err.startswith(expect), err
