"""executor_sim_node's ``task`` (issue 20 item 5): started with ``task:=peg`` it reads the peg ground truth [s1, s2]
and scores a rollout with the peg task file's reward function (the reward equal to the function's offline, its
terms on the Reward topic); a task file whose reward does not resolve stops it with one line naming the key."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import rosutil  # noqa: F401,I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, Participant, popen, ros_env, start_node, stop_node

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from drgmm_core.robot.learner import Rollout
from drgmm_core.robot.trajectory import Trajectory
from drgmm_core.sim.executor import ExecutorSettings
from drgmm_core.sim.scoring import TrueScene, reward_function, score
from drgmm_core.tasks.feeding import FeedingExecutor
from drgmm_core.tasks.peg import scene as PS
from drgmm_core.tasks.task_file import load_task
from drgmm_ros.conversions import context as context_conv, learning as learning_conv, trajectory as trajectory_conv

RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=100,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=5,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def peg_trajectory(ex: FeedingExecutor, peg: PS.PegScene, n: int = 60) -> Trajectory:
    """The tool from the board's centre to the hole in the peg's plane, rest to rest, by IK."""
    from drgmm_core.robot.ik import Clik
    from drgmm_core.robot.kinematics import PANDA_HOME, BatchForwardKinematics

    z = np.linspace(0.0, 1.0, n)
    P = peg.start + (3 * z ** 2 - 2 * z ** 3)[:, None] * (peg.goal - peg.start)
    R = BatchForwardKinematics(ex.robot)(np.asarray(PANDA_HOME, float)[None])[1][0, :3, :3]
    path = Clik(ex.robot).solve_path(P, np.tile(R, (n, 1, 1)), np.asarray(PANDA_HOME, float))
    assert path.failed_at is None
    return Trajectory.uniform([f"panda_joint{i}" for i in range(1, 8)], path.q, 6.0)


def reward_through_the_node(tmp_path, task, peg: PS.PegScene, plan: Trajectory, *ros_args: str, **env: str):
    """executor_sim_node on ``task`` (a name or file, with ``ros_args``): the true scene of ``peg`` on
    sim/context_truth, a rollout planned for it (its trajectory never sent to the arm: scored on its plan) until its
    reward comes; that Reward (reward_from_msg) and the node's log."""
    log = tmp_path / "executor.log"
    proc = start_node("executor_sim_node", "--params-file", str(CONFIG / "robot.yaml"), "--params-file",
                      str(CONFIG / "executor_sim.yaml"), "-p", f"task:={task}", "-p", "pair_timeout:=0.3",
                      *ros_args, log=log, **env)
    names = load_task("peg").context_names
    peer = Participant(f"executor_task_test_{os.getpid()}")
    rewards: dict[str, object] = {}
    try:
        n = peer.node
        truth = n.create_publisher(context_conv.Context, "sim/context_truth", LATCHED)
        rollouts = n.create_publisher(learning_conv.Rollout, "drgmm/rollout", RELIABLE)
        n.create_subscription(learning_conv.Reward, "drgmm/reward",
                              lambda m: rewards.setdefault(m.rollout_id, learning_conv.reward_from_msg(m)), RELIABLE)
        peer.wait(lambda: proc.poll() is not None or (rollouts.get_subscription_count() >= 1 and
                                                      truth.get_subscription_count() >= 1),
                  "the executor's endpoints")
        assert proc.poll() is None, log.read_text()
        truth.publish(context_conv.context_to_msg(peg.context, names))
        k, sent = 0, -1.0

        def scored() -> bool:
            nonlocal k, sent
            if any(r.startswith("peg-") for r in rewards):
                return True
            if time.monotonic() - sent < 1.0:  # one rollout a second until the reward's reader has matched
                return False
            k, sent = k + 1, time.monotonic()
            msg = learning_conv.rollout_to_msg(Rollout(f"peg-{k}", peg.context, np.zeros(3), 0, 0,
                                                       names, np.array([1.0, 0.0])),
                                               trajectory_msg=trajectory_conv.trajectory_to_msg(plan))
            rollouts.publish(msg)
            return False

        peer.wait(scored, "a peg reward")
        got = rewards[next(r for r in rewards if r.startswith("peg-"))]
        assert proc.poll() is None
    finally:
        peer.close()
        stop_node(proc)
    return got, log.read_text()


def test_the_peg_task_is_scored_with_the_peg_reward(tmp_path):
    task = load_task("peg")
    ex = FeedingExecutor()
    peg = PS.PegScene(0.9, 1.2)
    plan = peg_trajectory(ex, peg)
    expected = score(reward_function(task), TrueScene(task, peg.context, ex.robot, ExecutorSettings()), plan)
    got, log = reward_through_the_node(tmp_path, "peg", peg, plan)
    assert got[1] == pytest.approx(expected.reward, abs=1e-9)
    terms = {t.name: t.value for t in got[2]}
    assert terms == pytest.approx({t.name: t.value for t in expected.terms}, abs=1e-9)
    assert set(terms) == {"goal", "angle", "acceleration"}
    assert "rollout peg-" in log


SCALED_REWARD = """
from drgmm_core.settings import setting, settings_class
from drgmm_core.tasks.peg.reward import peg_reward


@settings_class
class Gain:
    \"\"\"The scaled peg reward's gain.\"\"\"

    gain: float = setting(1.0, "Factor of the peg reward.", range=(0.0, 100.0))


def scaled(scene, motion):
    reward, terms, details = peg_reward(scene, motion)
    return reward * scene.settings.reward.gain, {"scaled": reward * scene.settings.reward.gain}, details


scaled.settings = Gain
"""


def test_a_reward_s_own_settings_are_parameters_of_the_node(tmp_path):
    """A user's reward that declares settings (reward.settings = a settings class): the node declares their
    parameters at start (gain, set here by -p) and the function gets their values (scene.settings.reward)."""
    (tmp_path / "scaled_peg.py").write_text(SCALED_REWARD)
    mine = tmp_path / "scaled.task.yaml"
    mine.write_text(Path(load_task("peg").source).read_text().replace("drgmm_core.tasks.peg.reward:peg_reward",
                                                                      "scaled_peg:scaled"))
    task = load_task("peg")
    ex = FeedingExecutor()
    peg = PS.PegScene(0.9, 1.2)
    plan = peg_trajectory(ex, peg)
    expected = score(reward_function(task), TrueScene(task, peg.context, ex.robot, ExecutorSettings()), plan)
    path = os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    got, _ = reward_through_the_node(tmp_path, mine, peg, plan, "-p", "gain:=2.5", PYTHONPATH=path)
    assert got[1] == pytest.approx(2.5 * expected.reward, abs=1e-9) and expected.reward < 0.0
    assert {t.name for t in got[2]} == {"scaled"}


def test_a_task_whose_reward_does_not_resolve_stops_the_node_in_one_line(tmp_path):
    bad = tmp_path / "bad.task.yaml"
    bad.write_text(Path(load_task("peg").source).read_text().replace("peg.reward:peg_reward", "peg.reward:no_such"))
    cmd = [sys.executable, "-m", "drgmm_ros.executor_sim_node", "--ros-args", "-p", f"task:={bad}"]
    p = popen(cmd, env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2, err
    assert err.strip().splitlines()[-1].endswith(
        f"error: {bad}: reward: 'drgmm_core.tasks.peg.reward:no_such': drgmm_core.tasks.peg.reward has no 'no_such'"), err


@pytest.mark.parametrize("task", ["feeding", "peg"])
def test_the_node_declares_the_weights_of_its_task_s_reward_only(task):
    """The w_* weights are the feeding reward's settings: declared with task:=feeding, absent with task:=peg (whose
    reward declares none), executor_sim.yaml loaded in both."""
    from drgmm_core.tasks.feeding import RewardWeights

    _, desc = rosutil.describe_parameters("executor_sim_node", "ExecutorSimNode", CONFIG / "robot.yaml", "/**/*",
                                          "--params-file", str(CONFIG / "executor_sim.yaml"), "-p", f"task:={task}")
    weights = {name for name in desc if name.startswith("w_")}
    assert weights == (set(RewardWeights.TABLE.names) if task == "feeding" else set())
    assert "table_z" in desc and "controller_action" in desc


COLLIDING_REWARD = """
from drgmm_core.settings import setting, settings_class
from drgmm_core.tasks.peg.reward import peg_reward


@settings_class
class Clash:
    \"\"\"Settings named as two of executor_sim_node's parameters.\"\"\"

    table_z: float = setting(0.5, "Not the node's table height.", range=(-2.0, 2.0))
    update_rate: float = setting(10.0, "Not the controller's rate.", range=(1.0, 1000.0))


def clash(scene, motion):
    return peg_reward(scene, motion)


clash.settings = Clash
"""


def test_a_reward_setting_named_as_a_node_parameter_stops_the_node_in_one_line(tmp_path):
    (tmp_path / "clash_peg.py").write_text(COLLIDING_REWARD)
    mine = tmp_path / "clash.task.yaml"
    mine.write_text(Path(load_task("peg").source).read_text().replace("drgmm_core.tasks.peg.reward:peg_reward",
                                                                      "clash_peg:clash"))
    path = os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    cmd = [sys.executable, "-m", "drgmm_ros.executor_sim_node", "--ros-args", "-p", f"task:={mine}"]
    p = popen(cmd, env=ros_env(PYTHONPATH=path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2, err
    assert err.strip().splitlines()[-1].endswith(
        f"error: {mine}: the reward's setting(s) table_z, update_rate are executor_sim_node parameters: rename them "
        "in its settings class"), err
