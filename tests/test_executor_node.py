"""executor_sim_node over DDS (its own process, loopback, the run's domain): rollouts executed by forward
kinematics in the ground-truth scene -> rewards equal to drgmm_core.tasks.feeding's; reaching food and mouth beats
missing; scene matching; bad trajectories and bad ground truth refused with the node alive; a rollout's trajectory
on /drgmm/joint_trajectory is not executed twice and a bare one is only scored on the status."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import rosutil  # noqa: I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, DEADLINE, Participant, start_node, stop_node, subscribe_statuses, wait_for

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Empty
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from drgmm_core.tasks import feeding as W
from drgmm_core.robot.learner import Rollout
from drgmm_core.robot.trajectory import Trajectory
from drgmm_core.tasks.feeding import FeedingExecutor
from drgmm_ros import conversions as conv
from feedingutil import feasible_joint_paths

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

YAML = CONFIG / "executor_sim.yaml"
ROBOT_YAML = CONFIG / "robot.yaml"
RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=100,
                      durability=DurabilityPolicy.VOLATILE)
DURATION = 10.0


@pytest.fixture(scope="module")
def core() -> FeedingExecutor:
    return FeedingExecutor()


@pytest.fixture(scope="module")
def scenes(core):
    """Two scenes with IK-feasible demonstrations (joint paths, 100 waypoints) of both foods."""
    return feasible_joint_paths(core.robot, 21, n_steps=100)


class Peer(Participant):
    def __init__(self, name: str) -> None:
        super().__init__(name)
        n = self.node
        # like camera_sim_node: reliable, transient local (depth 20: the refusal test sends a quick burst)
        self.truth_pub = n.create_publisher(conv.Context, "/sim/context_truth", QoSProfile(
            reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=20,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.rollout_pub = n.create_publisher(conv.Rollout, "/drgmm/rollout", RELIABLE)
        self.traj_pub = n.create_publisher(JointTrajectory, "/drgmm/joint_trajectory", 10)
        self.rewards: list[tuple[str, float]] = []
        self.status: list[tuple[str, str, str, dict]] = []
        self.episodes = 0
        self.subs = [
            n.create_subscription(conv.Reward, "/drgmm/reward",
                                  lambda m: self.rewards.append(conv.reward_from_msg(m)), RELIABLE),
            n.create_subscription(Empty, "/sim/next_episode", self._on_episode, 10),
            subscribe_statuses(n, self.status, "/executor_sim_node"),
        ]

    def _on_episode(self, msg) -> None:
        conv.empty_from_msg(msg)
        self.episodes += 1

    def reward(self, rid: str) -> float:
        self.wait(lambda: any(i == rid for i, _ in self.rewards), f"the reward of {rid}")
        return [r for i, r in self.rewards if i == rid][0]



def traj_msg(Q: np.ndarray, names=None) -> JointTrajectory:
    return conv.trajectory_to_msg(Trajectory.uniform(names or [f"panda_joint{i}" for i in range(1, 8)], Q, DURATION))


def rollout_msg(rid: str, context: np.ndarray, traj: JointTrajectory):
    rollout = Rollout(rid, context, np.zeros(3), 0, 0, tuple(W.CONTEXT_NAMES), np.array([1.0, 0.0]))
    return conv.rollout_to_msg(rollout, trajectory_msg=traj)


def expected(core: FeedingExecutor, scene, food, traj: JointTrajectory) -> float:
    tr = conv.trajectory_from_msg(traj)  # the times exactly as the node reads them
    return core.execute(scene, food, tr.joint_names, tr.times, tr.positions).reward


@pytest.fixture(scope="module")
def node(tmp_path_factory, scenes):
    log = tmp_path_factory.mktemp("executor") / "executor.log"
    proc = start_node("executor_sim_node", "--params-file", str(ROBOT_YAML), "--params-file", str(YAML),
                      "-p", "pair_timeout:=0.5",
                      "-p", "scene_timeout:=1.0", log=log)
    peer = Peer(f"executor_test_{os.getpid()}")
    try:
        peer.wait(lambda: peer.rollout_pub.get_subscription_count() >= 1
                  and peer.truth_pub.get_subscription_count() >= 1 and peer.traj_pub.get_subscription_count() >= 1
                  and all(s.get_publisher_count() >= 1 for s in peer.subs), "the executor's endpoints")
        # warm-up: until a first reward comes back (the reward writer has matched this reader)
        scene, q = scenes[0]
        k = 0

        def warm() -> bool:
            nonlocal k
            if peer.rewards:
                return True
            peer.truth_pub.publish(conv.context_to_msg(scene.context("soup"), W.CONTEXT_NAMES))
            peer.rollout_pub.publish(rollout_msg(f"warmup-{k}", scene.context("soup"), traj_msg(q["soup"])))
            k += 1
            for _ in range(25):
                peer.spin()
                if peer.rewards:
                    return True
            return False

        wait_for(warm, DEADLINE, what="a first reward")
        yield proc, peer, log
    finally:
        peer.close()
        rc = stop_node(proc)
        assert rc == 0, log.read_text()


def test_reaching_food_and_mouth_beats_missing(node, core, scenes):
    proc, peer, _ = node
    (scene, q), (other_scene, q2) = scenes
    ctx = scene.context("soup")
    peer.truth_pub.publish(conv.context_to_msg(ctx, W.CONTEXT_NAMES))
    good, other_food, other_scene_traj = traj_msg(q["soup"]), traj_msg(q["apple"]), traj_msg(q2["soup"])
    episodes = peer.episodes
    for rid, tr in (("hit", good), ("wrong-food", other_food), ("wrong-scene", other_scene_traj)):
        peer.rollout_pub.publish(rollout_msg(rid, ctx, tr))
    r_hit, r_food, r_scene = peer.reward("hit"), peer.reward("wrong-food"), peer.reward("wrong-scene")
    assert all(np.isfinite([r_hit, r_food, r_scene]))
    assert r_hit > r_food and r_hit > r_scene and r_hit > -0.3
    assert r_hit == pytest.approx(expected(core, scene, "soup", good), abs=1e-12)
    assert r_food == pytest.approx(expected(core, scene, "soup", other_food), abs=1e-12)
    peer.wait(lambda: peer.episodes >= episodes + 3, "three /sim/next_episode")
    peer.wait(lambda: any(s[3].get("rollout_id") == "hit" for s in peer.status), "the status of 'hit'")
    st = [s for s in peer.status if s[3].get("rollout_id") == "hit"][-1]
    assert st[1] == "ok" and st[3]["plate_hit"] == "True" and st[3]["mouth_hit"] == "True"
    assert float(st[3]["context_error"]) == 0.0 and st[3]["food"] == "soup"
    assert proc.poll() is None


def test_rollouts_run_in_the_scene_they_were_planned_for(node, core, scenes):
    proc, peer, _ = node
    (scene, q), (scene2, q2) = scenes
    peer.truth_pub.publish(conv.context_to_msg(scene.context("apple"), W.CONTEXT_NAMES))
    peer.truth_pub.publish(conv.context_to_msg(scene2.context("apple"), W.CONTEXT_NAMES))  # the sim moved on
    tr = traj_msg(q["apple"])
    noisy = scene.context("apple") + np.r_[0.004, -0.003, 0.002, 0.0, -0.004, 0.001, 0.0]  # perception error
    peer.rollout_pub.publish(rollout_msg("planned-in-1", noisy, tr))
    assert peer.reward("planned-in-1") == pytest.approx(expected(core, scene, "apple", tr), abs=1e-12)
    # a rollout that arrives before its scene's ground truth waits for it
    later = dataclasses.replace(scene, apple_xy=(scene.apple_xy[0], scene.apple_xy[1] + 0.05))  # > tolerance
    peer.rollout_pub.publish(rollout_msg("before-truth", later.context("apple"), tr))
    peer.truth_pub.publish(conv.context_to_msg(later.context("apple"), W.CONTEXT_NAMES))
    assert peer.reward("before-truth") == pytest.approx(expected(core, later, "apple", tr), abs=1e-12)
    # a context that matches no scene waits scene_timeout, then is dropped without a reward
    far = dataclasses.replace(scene, soup_xy=(scene.soup_xy[0] + 0.2, scene.soup_xy[1]))
    peer.rollout_pub.publish(rollout_msg("no-scene", far.context("apple"), tr))
    peer.wait(lambda: any("no-scene" in s[2] and "dropped" in s[2] for s in peer.status), "the drop of no-scene")
    assert not any(i == "no-scene" for i, _ in peer.rewards)
    assert proc.poll() is None


def _bad_trajectories(q: np.ndarray) -> dict[str, JointTrajectory]:
    out = {}
    out["wrong joint names"] = traj_msg(q, [f"joint{i}" for i in range(1, 8)])
    nan = traj_msg(q)
    nan.points[10].positions[3] = float("nan")
    out["NaN position"] = nan
    ragged = traj_msg(q)
    ragged.points[5].positions = list(q[5, :6])
    out["ragged points"] = ragged
    out["too few points"] = traj_msg(q[:3])
    same_t = traj_msg(q)
    for p in same_t.points:
        p.time_from_start = conv.duration_to_msg(0.0)
    out["times not increasing"] = same_t
    empty = JointTrajectory(joint_names=[f"panda_joint{i}" for i in range(1, 8)])
    out["no points"] = empty
    velo = traj_msg(q)
    velo.points[0] = JointTrajectoryPoint(positions=list(q[0]), velocities=[0.0] * 3,
                                          time_from_start=velo.points[0].time_from_start)
    out["velocities of the wrong size"] = velo
    return out


def test_bad_trajectories_and_ground_truth_are_refused_and_the_node_lives(node, core, scenes):
    proc, peer, log = node
    scene, q = scenes[0]
    ctx = scene.context("soup")
    peer.truth_pub.publish(conv.context_to_msg(ctx, W.CONTEXT_NAMES))
    n0 = len(peer.status)
    bad = _bad_trajectories(q["soup"])
    for label, tr in bad.items():
        peer.rollout_pub.publish(rollout_msg(f"bad-{label}", ctx, tr))
    nan_ctx = rollout_msg("bad-NaN context", ctx, traj_msg(q["soup"]))
    nan_ctx.context[0] = float("nan")
    peer.rollout_pub.publish(nan_ctx)
    peer.rollout_pub.publish(rollout_msg("", ctx, traj_msg(q["soup"])))
    n_bad = len(bad) + 2
    peer.wait(lambda: sum(1 for s in peer.status[n0:] if s[1] == "warn" and "refused" in s[2]) >= n_bad,
              f"{n_bad} refusals")
    # bad ground truth: wrong size, NaN, a choice that is no food, wrong layout names
    for values, names in ((ctx[:6], W.CONTEXT_NAMES[:6]), (np.r_[np.nan, ctx[1:]], W.CONTEXT_NAMES),
                          (np.r_[ctx[:6], 3.0], W.CONTEXT_NAMES), (ctx, [*W.CONTEXT_NAMES[:6], "food"])):
        peer.truth_pub.publish(conv.context_to_msg(values, names))
    peer.wait(lambda: sum(1 for s in peer.status[n0:] if "ground truth refused" in s[2]) >= 4,
              "4 ground-truth refusals")
    # alive, and the last good scene still holds
    good = traj_msg(q["soup"])
    peer.rollout_pub.publish(rollout_msg("after-bad", ctx, good))
    assert peer.reward("after-bad") == pytest.approx(expected(core, scene, "soup", good), abs=1e-12)
    assert not any(i.startswith("bad-") or i == "" for i, _ in peer.rewards)
    assert proc.poll() is None
    text = Path(log).read_text()
    for needle in ("do not match the robot", "NaN or infinite", "positions / ", "at least 4", "strictly increasing",
                   "no points", "rollout without an id", "food choice", "differ from the expected"):
        assert needle in text, needle


def test_a_rollouts_trajectory_runs_once_and_a_bare_one_is_only_scored(node, core, scenes):
    proc, peer, _ = node
    scene, q = scenes[1]
    ctx = scene.context("apple")
    peer.truth_pub.publish(conv.context_to_msg(ctx, W.CONTEXT_NAMES))
    tr = traj_msg(q["apple"])
    n0 = len(peer.status)
    peer.traj_pub.publish(tr)  # the policy sends the trajectory to the arm and the rollout to the learners
    peer.rollout_pub.publish(rollout_msg("paired", ctx, tr))
    assert peer.reward("paired") == pytest.approx(expected(core, scene, "apple", tr), abs=1e-12)
    peer.rollout_pub.publish(rollout_msg("paired", ctx, tr))  # a repeated rollout id is not executed again
    bare = traj_msg(q["soup"] + 1e-3)  # a trajectory no rollout carried
    peer.traj_pub.publish(bare)
    peer.wait(lambda: any("without a rollout" in s[2] for s in peer.status[n0:]), "the bare trajectory's score")
    scored = [s for s in peer.status[n0:] if "without a rollout" in s[2]]
    assert len(scored) == 1  # the paired trajectory was not scored as a bare one
    assert float(scored[0][3]["reward"]) == pytest.approx(expected(core, scene, "apple", bare), abs=1e-5)
    assert [i for i, _ in peer.rewards].count("paired") == 1
    assert proc.poll() is None


def test_yaml_declares_every_parameter_with_a_description_and_range():
    params, desc = rosutil.describe_parameters("executor_sim_node", "ExecutorSimNode", YAML, "/**/executor_sim_node")
    robot, robot_desc = rosutil.describe_parameters("executor_sim_node", "ExecutorSimNode", ROBOT_YAML, "/**")
    params.update(robot)
    desc.update(robot_desc)
    assert "spoon_length" not in params  # the tool is robot.yaml's tool_offset, shared with the policy
    for name, value in params.items():
        d = desc[name]
        assert d["description"], name
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            assert d["n_ranges"] == 1, name
        assert d["value"] == value, name


def test_bad_parameter_values_stop_the_node_with_one_line(tmp_path):
    cases = {"w_food": ["-p", "w_food:=-1.0"], "scene_timeout": ["-p", "scene_timeout:=-2.0"],
             "joints not in": ["-p", "joint_names:=[a,b]"]}
    procs = {k: (start_node("executor_sim_node", "--params-file", str(YAML), *a, log=tmp_path / f"{i}.log"),
                 tmp_path / f"{i}.log") for i, (k, a) in enumerate(cases.items())}
    for key, (p, log) in procs.items():
        rc = p.wait(timeout=DEADLINE)
        text = log.read_text()
        assert rc == 2 and key in text and "Traceback" not in text, (key, rc, text)
