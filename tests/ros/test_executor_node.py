"""executor_sim_node over DDS (its own process, loopback, the run's domain): the simulated ros2_control arm — a
FollowJointTrajectory action client's goals executed with feedback and the controller's result (SUCCESSFUL,
PATH_TOLERANCE_VIOLATED, canceled), each rejection reason of the controller core (nothing executed, node alive),
joint_states also when idle; the reward of a rollout on its executed motion (equal to the motion the controller core
makes offline, in the scene the rollout was planned for); rollouts that never reached the arm scored on their plan
(rewards equal to drgmm_core.tasks.feeding's; reaching food and mouth beats missing; scene matching); bad rollouts
and bad ground truth refused with the node alive; a rollout's topic trajectory executed once and a bare one only
scored on the status; the FollowJointTrajectory and JointState conversions round trip."""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import rosutil  # noqa: I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, DEADLINE, Participant, start_node, stop_node, subscribe_statuses, wait_for

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Empty
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from drgmm_core.errors import DrgmmInputError
from drgmm_core.tasks import feeding as W
from drgmm_core.robot.learner import Rollout
from drgmm_core.robot.trajectory import JointState, Trajectory
from drgmm_core.robot.joint_trajectory import (ErrorCode, Feedback, JointSample, JointTolerance, Result,
                                              TrajectoryGoal)
from drgmm_core.sim.jtc.controller import SimulatedJointTrajectoryController
from drgmm_core.sim.jtc.parameters import ControllerSettings
from drgmm_core.sim.recording import RecordingArm
from drgmm_core.tasks.feeding import FeedingExecutor
from drgmm_ros.action_call import ActionCall
from drgmm_ros.conversions import (context as context_conv, learning as learning_conv, std as std_conv,
                                   time as time_conv, trajectory as trajectory_conv)
from feedingutil import feasible_joint_paths

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

YAML = CONFIG / "executor_sim.yaml"
ROBOT_YAML = CONFIG / "robot.yaml"
RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=100,
                      durability=DurabilityPolicy.VOLATILE)
DURATION = 10.0
JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
ACTION = "/panda_arm_controller/follow_joint_trajectory"
RATE = 100.0


@pytest.fixture(scope="module")
def core() -> FeedingExecutor:
    return FeedingExecutor()


@pytest.fixture(scope="module")
def scenes(core):
    """Two scenes with IK-feasible demonstrations (joint paths, 100 waypoints) of both foods."""
    return feasible_joint_paths(core.robot, 21, n_steps=100)


class Peer(Participant):
    def __init__(self, name: str, ns: str = "") -> None:
        """A peer of the executor running in namespace ``ns`` ("" = the root)."""
        super().__init__(name)
        n = self.node
        # like camera_sim_node: reliable, transient local (depth 20: the refusal test sends a quick burst)
        self.truth_pub = n.create_publisher(context_conv.Context, f"{ns}/sim/context_truth", QoSProfile(
            reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=20,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.rollout_pub = n.create_publisher(learning_conv.Rollout, f"{ns}/drgmm/rollout", RELIABLE)
        self.traj_pub = n.create_publisher(JointTrajectory, f"{ns}/drgmm/joint_trajectory", 10)
        self.rewards: list[tuple[str, float]] = []
        self.status: list[tuple[str, str, str, dict]] = []
        self.episodes = 0
        self.subs = [
            n.create_subscription(learning_conv.Reward, f"{ns}/drgmm/reward",
                                  lambda m: self.rewards.append(learning_conv.reward_from_msg(m)[:2]), RELIABLE),
            n.create_subscription(Empty, f"{ns}/sim/next_episode", self._on_episode, 10),
            subscribe_statuses(n, self.status, f"{ns}/executor_sim_node"),
            n.create_subscription(trajectory_conv.JointStateMsg, f"{ns}/joint_states", self._on_joint_state, 10),
        ]
        self.joint_states: list[JointState] = []
        self.arm = ActionCall(n, trajectory_conv.FollowJointTrajectory, f"{ns}{ACTION}", log=False)
        self.owned.append(self.arm)

    def _on_joint_state(self, msg) -> None:
        self.joint_states.append(trajectory_conv.joint_state_from_msg(msg))

    def here(self) -> np.ndarray:
        """The arm's position: the first joint state stamped after now (not one queued before)."""
        now = self.node.get_clock().now().nanoseconds * 1e-9
        self.wait(lambda: self.joint_states and self.joint_states[-1].stamp > now, "a fresh joint state")
        return np.asarray(self.joint_states[-1].positions)

    def send(self, goal: TrajectoryGoal, feedback: list | None = None):
        """Send a FollowJointTrajectory goal; (accepted, goal handle)."""
        handle = rosutil.send_goal(self, self.arm, trajectory_conv.fjt_goal_to_msg(goal), on_feedback=(
            (lambda f: feedback.append(trajectory_conv.fjt_feedback_from_msg(f))) if feedback is not None else None))
        return handle.accepted, handle

    def result(self, handle) -> Result:
        r = rosutil.goal_result(self, self.arm, handle)
        return trajectory_conv.fjt_result_from_msg(r.result, r.status)

    def _on_episode(self, msg) -> None:
        std_conv.empty_from_msg(msg)
        self.episodes += 1

    def reward(self, rid: str) -> float:
        self.wait(lambda: any(i == rid for i, _ in self.rewards), f"the reward of {rid}")
        return [r for i, r in self.rewards if i == rid][0]



def traj_msg(Q: np.ndarray, names=None) -> JointTrajectory:
    names = names or [f"panda_joint{i}" for i in range(1, 8)]
    return trajectory_conv.trajectory_to_msg(Trajectory.uniform(names, Q, DURATION))


def rollout_msg(rid: str, context: np.ndarray, traj: JointTrajectory):
    rollout = Rollout(rid, context, np.zeros(3), 0, 0, tuple(W.CONTEXT_NAMES), np.array([1.0, 0.0]))
    return learning_conv.rollout_to_msg(rollout, trajectory_msg=traj)


def expected(core: FeedingExecutor, scene, food, traj: JointTrajectory) -> float:
    tr = trajectory_conv.trajectory_from_msg(traj)  # the times exactly as the node reads them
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
                  and all(s.get_publisher_count() >= 1 for s in peer.subs) and peer.arm.server_is_ready(),
                  "the executor's endpoints")
        # warm-up: until a first reward comes back (the reward writer has matched this reader)
        scene, q = scenes[0]
        k = 0

        def warm() -> bool:
            nonlocal k
            if peer.rewards:
                return True
            peer.truth_pub.publish(context_conv.context_to_msg(scene.context("soup"), W.CONTEXT_NAMES))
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
    peer.truth_pub.publish(context_conv.context_to_msg(ctx, W.CONTEXT_NAMES))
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
    peer.truth_pub.publish(context_conv.context_to_msg(scene.context("apple"), W.CONTEXT_NAMES))
    peer.truth_pub.publish(context_conv.context_to_msg(scene2.context("apple"), W.CONTEXT_NAMES))  # the sim moved on
    tr = traj_msg(q["apple"])
    noisy = scene.context("apple") + np.r_[0.004, -0.003, 0.002, 0.0, -0.004, 0.001, 0.0]  # perception error
    peer.rollout_pub.publish(rollout_msg("planned-in-1", noisy, tr))
    assert peer.reward("planned-in-1") == pytest.approx(expected(core, scene, "apple", tr), abs=1e-12)
    # a rollout that arrives before its scene's ground truth waits for it
    later = dataclasses.replace(scene, apple_xy=(scene.apple_xy[0], scene.apple_xy[1] + 0.05))  # > tolerance
    peer.rollout_pub.publish(rollout_msg("before-truth", later.context("apple"), tr))
    peer.truth_pub.publish(context_conv.context_to_msg(later.context("apple"), W.CONTEXT_NAMES))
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
        p.time_from_start = time_conv.duration_to_msg(0.0)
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
    peer.truth_pub.publish(context_conv.context_to_msg(ctx, W.CONTEXT_NAMES))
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
        peer.truth_pub.publish(context_conv.context_to_msg(values, names))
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


def executed_offline(start: np.ndarray, goal: TrajectoryGoal, action: bool = True) -> Trajectory:
    """The motion the controller core makes of ``goal`` from ``start`` at the node's rate (what the node records)."""
    arm = RecordingArm(SimulatedJointTrajectoryController(JOINTS, start, ControllerSettings(update_rate=RATE)))
    assert arm.start(goal, 0.0, action)[0].verdict.ok
    for k in range(1, 100_000):
        step = arm.step(k / RATE)
        if step.ended:
            return step.ended[0].motion
    raise AssertionError("the offline motion did not end")


def move_from(q0: np.ndarray, dq: np.ndarray, duration: float, n: int = 21) -> TrajectoryGoal:
    """A rest-to-rest quintic move q0 -> q0 + dq (positions, velocities, accelerations; zero at both ends)."""
    s = np.linspace(0.0, 1.0, n)
    shape = np.stack([10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
                      (60 * s - 180 * s**2 + 120 * s**3) / duration**2])
    Q, V, A = (q0 + c[:, None] * dq if i == 0 else c[:, None] * dq for i, c in enumerate(shape))
    return TrajectoryGoal.from_arrays(JOINTS, s * duration, Q, V, A)


def as_received(goal: TrajectoryGoal) -> TrajectoryGoal:
    return trajectory_conv.fjt_goal_from_msg(trajectory_conv.fjt_goal_to_msg(goal))


def test_a_good_goal_executes_with_feedback_and_its_rollout_gets_the_reward_of_the_executed_motion(node, core,
                                                                                                  scenes):
    proc, peer, _ = node
    scene, _ = scenes[0]
    ctx = scene.context("soup")
    peer.truth_pub.publish(context_conv.context_to_msg(ctx, W.CONTEXT_NAMES))
    q0 = peer.here()
    goal = move_from(q0, np.array([0.3, 0.2, -0.2, 0.3, 0.1, -0.2, 0.3]), 1.5)
    feedback: list[Feedback] = []
    accepted, handle = peer.send(goal, feedback)
    assert accepted
    rx = as_received(goal)
    plan = Trajectory(JOINTS, [p.time_from_start for p in rx.points], [p.positions for p in rx.points],
                      [p.velocities for p in rx.points])
    # once accepted, as the policy
    peer.rollout_pub.publish(rollout_msg("by-goal", ctx, trajectory_conv.trajectory_to_msg(plan)))
    result = peer.result(handle)
    assert (result.status, result.error_code) == ("succeeded", ErrorCode.SUCCESSFUL)
    assert len(feedback) > 10 and feedback[-1].joint_names == tuple(JOINTS)
    assert all(np.all(np.abs(f.error.positions) < 1e-9) for f in feedback)  # lag 0: the arm is where commanded
    np.testing.assert_allclose(peer.here(), goal.points[-1].positions, atol=1e-12)  # joint_states end there
    motion = executed_offline(q0, rx)
    reward = peer.reward("by-goal")
    expected = core.execute(scene, "soup", JOINTS, motion.times, motion.positions)
    st = [x for x in peer.status if x[3].get("rollout_id") == "by-goal"][-1][3]
    assert st["execution"] == "succeeded" and int(st["samples"]) == len(motion.times) > 100
    for term in ("mouth_distance", "smoothness", "rms_jerk", "other_plate_distance"):
        assert float(st[term]) == pytest.approx(getattr(expected, term), abs=1e-6), term
    # the food term takes its minimum over the samples inside the food phase (t / t[-1]): a sample at the phase's
    # border may fall on either side with the last bit of its time, hence the looser comparison of the total
    assert reward == pytest.approx(expected.reward, abs=2e-3)
    plan = core.execute(scene, "soup", JOINTS, plan.times, plan.positions)
    assert abs(plan.smoothness - expected.smoothness) > 1e-3  # the executed motion (100 Hz) was scored, not the plan
    assert proc.poll() is None


def _rejected_goals(q0: np.ndarray) -> dict[str, TrajectoryGoal]:
    good = move_from(q0, np.full(7, 0.05), 1.0, n=5)
    pts = list(good.points)
    bump = dataclasses.replace(pts[-1], velocities=np.full(7, 0.1))
    same_t = dataclasses.replace(pts[2], time_from_start=pts[1].time_from_start)
    return {
        "is not one of the controller's": dataclasses.replace(good, joint_names=(*JOINTS[:6], "elbow")),
        "not strictly increasing": dataclasses.replace(good, points=(*pts[:2], same_t, *pts[3:])),
        "allow_nonzero_velocity_at_trajectory_end": dataclasses.replace(good, points=(*pts[:-1], bump)),
        "effort": dataclasses.replace(good, points=(dataclasses.replace(pts[0], effort=np.ones(7)), *pts[1:])),
        "partial goals are not allowed": dataclasses.replace(good, joint_names=tuple(JOINTS[:6]), points=tuple(
            dataclasses.replace(p, positions=p.positions[:6], velocities=p.velocities[:6],
                                accelerations=p.accelerations[:6]) for p in pts)),
    }


def test_each_rejection_reason_of_the_controller_rejects_the_goal_and_nothing_moves(node):
    proc, peer, log = node
    q0 = peer.here()
    n0 = len(peer.status)  # the statuses from here on (none of them is waited for by position)
    goals = _rejected_goals(q0)
    for why, goal in goals.items():
        accepted, _ = peer.send(goal)
        assert not accepted, why
        # this goal's rejection status, by its reason (each goal's differs)
        peer.wait(lambda: any("goal rejected" in x[2] and why in x[2] for x in peer.status[n0:]),
                  f"the status of the goal rejected for {why!r}")
    rejected = [x[2] for x in peer.status[n0:] if "goal rejected" in x[2]]
    assert any("INVALID_JOINTS" in r for r in rejected) and any("INVALID_GOAL" in r for r in rejected)
    np.testing.assert_array_equal(peer.here(), q0)  # nothing executed
    assert proc.poll() is None


def test_a_first_point_beyond_the_path_tolerance_aborts_with_path_tolerance_violated_and_the_arm_holds(node):
    proc, peer, _ = node
    q0 = peer.here()
    far = move_from(q0 + 0.1, np.full(7, 0.05), 1.0)  # its first point, at t = 0, is 0.1 rad away
    goal = dataclasses.replace(far, path_tolerance=tuple(JointTolerance(j, 0.01) for j in JOINTS))
    accepted, handle = peer.send(goal)
    assert accepted
    result = peer.result(handle)
    assert (result.status, result.error_code) == ("aborted", ErrorCode.PATH_TOLERANCE_VIOLATED)
    assert "path tolerance" in result.error_string
    np.testing.assert_array_equal(peer.here(), q0)
    assert proc.poll() is None


def test_cancel_during_execution_answers_canceled_and_the_arm_holds_and_a_new_goal_preempts(node):
    proc, peer, _ = node
    q0 = peer.here()
    dq = np.full(7, 0.2)
    feedback: list[Feedback] = []
    accepted, handle = peer.send(move_from(q0, dq, 3.0), feedback)
    assert accepted
    peer.wait(lambda: any(f.time_from_start >= 0.5 for f in feedback), "the feedback of the motion's 0.5 s")
    cancel = handle.cancel_goal_async()
    result = peer.result(handle)
    assert cancel.done() and result.status == "canceled"
    held = peer.here()
    assert 0.0 < held[0] - q0[0] < 0.2  # stopped on the way
    since = peer.joint_states[-1].stamp  # the joint state here() read
    peer.wait(lambda: peer.joint_states[-1].stamp > since + 20 / RATE, "0.2 s of joint states after the cancel")
    after = [s for s in peer.joint_states if s.stamp >= since]
    assert len(after) > 1 and all(np.array_equal(s.positions, held) for s in after)  # and holds
    # a goal while another executes preempts it: the first is aborted (INVALID_GOAL), the second runs
    _, first = peer.send(move_from(held, -dq, 3.0))
    peer.spin()
    _, second = peer.send(move_from(held, -dq / 2, 0.5))
    r1, r2 = peer.result(first), peer.result(second)
    assert (r1.status, r1.error_code) == ("aborted", ErrorCode.INVALID_GOAL) and r2.status == "succeeded"
    assert proc.poll() is None


def test_joint_states_are_published_at_the_update_rate_when_idle(node):
    proc, peer, _ = node
    peer.here()
    t0 = peer.joint_states[-1].stamp  # the joint state here() read
    window = 30 / RATE * 3  # 30 states at the update rate take 0.3 s: at least 30 in three times that
    peer.wait(lambda: peer.joint_states[-1].stamp >= t0 + window, f"the joint states of {window:g} s")
    last = [s for s in peer.joint_states if t0 <= s.stamp <= t0 + window]
    stamps = [s.stamp for s in last]
    assert all(b > a for a, b in zip(stamps, stamps[1:])) and len(last) >= 30, (len(last), stamps)
    assert all(s.names == tuple(JOINTS) and s.velocities is not None for s in last)
    assert all(np.array_equal(s.positions, last[0].positions) for s in last)  # idle: it holds


def test_a_rollouts_topic_trajectory_runs_once_and_a_bare_one_is_only_scored(node, core, scenes):
    proc, peer, _ = node
    scene, q = scenes[1]
    ctx = scene.context("apple")
    peer.truth_pub.publish(context_conv.context_to_msg(ctx, W.CONTEXT_NAMES))
    q0 = peer.here()
    tr = trajectory_conv.trajectory_to_msg(Trajectory.uniform(JOINTS, q["apple"], 2.0))
    n0 = len(peer.status)
    peer.traj_pub.publish(tr)  # the policy sends the trajectory to the arm and the rollout to the learners
    peer.rollout_pub.publish(rollout_msg("paired", ctx, tr))
    motion = executed_offline(q0, trajectory_conv.trajectory_goal_from_msg(tr), action=False)
    assert peer.reward("paired") == pytest.approx(
        core.execute(scene, "apple", JOINTS, motion.times, motion.positions).reward, abs=2e-3)
    peer.rollout_pub.publish(rollout_msg("paired", ctx, tr))  # a repeated rollout id is not executed again
    q1 = peer.here()
    bare = trajectory_conv.trajectory_to_msg(Trajectory.uniform(JOINTS, q["soup"] + 1e-3, 2.0))  # no rollout carried it
    peer.traj_pub.publish(bare)
    def bare_scores():
        return [x for x in peer.status[n0:] if "topic trajectory" in x[2] and "without a rollout" in x[2]]
    peer.wait(lambda: bare_scores(), "the bare trajectory's score")
    scored = bare_scores()
    assert len(scored) == 1  # the paired trajectory was not scored as a bare one
    m = executed_offline(q1, trajectory_conv.trajectory_goal_from_msg(bare), action=False)
    assert float(scored[0][3]["reward"]) == pytest.approx(
        core.execute(scene, "apple", JOINTS, m.times, m.positions).reward, abs=2e-3)
    assert [i for i, _ in peer.rewards].count("paired") == 1
    assert proc.poll() is None


def test_the_arm_conversions_round_trip():
    goal = TrajectoryGoal.from_arrays(JOINTS[:2], [0.5, 1.25], [[1.0, 2.0], [3.0, 4.0]], [[0.1, 0.2], [0.0, 0.0]],
                                      [[0.3, 0.4], [0.0, 0.0]], stamp=12.5, goal_time_tolerance=-1.0,
                                      path_tolerance=[JointTolerance(JOINTS[0], 0.1, -1.0, 0.0)],
                                      goal_tolerance=[JointTolerance(JOINTS[1], 0.02)])
    back = trajectory_conv.fjt_goal_from_msg(trajectory_conv.fjt_goal_to_msg(goal))
    assert (back.joint_names, back.stamp, back.goal_time_tolerance) == (goal.joint_names, 12.5, -1.0)
    assert back.path_tolerance == goal.path_tolerance and back.goal_tolerance == goal.goal_tolerance
    for a, b in zip(goal.points, back.points):
        assert a.time_from_start == b.time_from_start
        for f in ("positions", "velocities", "accelerations", "effort"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    ragged = trajectory_conv.trajectory_goal_from_msg(JointTrajectory(joint_names=["a"], points=[JointTrajectoryPoint(
        positions=[1.0, float("nan")])]))
    assert ragged.points[0].positions.size == 2  # kept as sent: the controller judges it
    z = np.zeros(2)
    fb = Feedback(3.5, ("a", "b"), JointSample(np.ones(2), z, z), JointSample(z, z, z), JointSample(np.ones(2), z, z),
                  0.75)
    fb2 = trajectory_conv.fjt_feedback_from_msg(trajectory_conv.fjt_feedback_to_msg(fb))
    assert (fb2.time, fb2.joint_names, fb2.time_from_start) == (3.5, ("a", "b"), 0.75)
    np.testing.assert_array_equal(fb2.error.positions, np.ones(2))
    res = Result("aborted", ErrorCode.PATH_TOLERANCE_VIOLATED, "path", 0.0)
    assert trajectory_conv.fjt_result_from_msg(trajectory_conv.fjt_result_to_msg(res), GoalStatus.STATUS_ABORTED) == res
    with pytest.raises(DrgmmInputError, match="terminal"):
        trajectory_conv.fjt_result_from_msg(trajectory_conv.fjt_result_to_msg(res), GoalStatus.STATUS_EXECUTING)
    js = JointState(("a", "b"), np.array([0.5, -1.0]), np.array([0.0, 0.25]), 7.25)
    js2 = trajectory_conv.joint_state_from_msg(trajectory_conv.joint_state_to_msg(js))
    assert js2.names == ("a", "b") and js2.stamp == 7.25
    np.testing.assert_array_equal(js2.positions, js.positions)
    np.testing.assert_array_equal(js2.velocities, js.velocities)
    no_velocities = trajectory_conv.joint_state_to_msg(JointState(["a"], [1.0]))
    assert trajectory_conv.joint_state_from_msg(no_velocities).velocities is None
    for bad, why in ((JointState(["a", "a"], [1.0, 2.0]), "twice"), (JointState(["a", "b"], [1.0]), "positions"),
                     (JointState(["a"], [float("nan")]), "NaN"), (JointState([], []), "no joints")):
        with pytest.raises(DrgmmInputError, match=why):
            trajectory_conv.joint_state_from_msg(trajectory_conv.joint_state_to_msg(bad))


def test_yaml_declares_every_parameter_with_a_description_and_range():
    params, desc = rosutil.describe_parameters("executor_sim_node", "ExecutorSimNode", YAML, "/**/executor_sim_node")
    assert {"controller_action", "update_rate", "initial_positions", "constraints.goal_time",
            "constraints.panda_joint4.trajectory", "constraints.panda_joint4.goal"} <= set(params)
    robot, robot_desc = rosutil.describe_parameters("executor_sim_node", "ExecutorSimNode", ROBOT_YAML, "/**/*")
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
             "joints not in": ["-p", "joint_names:=[a,b]"],
             "initial positions": ["-p", "initial_positions:=[0.0,1.0]"], "update_rate": ["-p", "update_rate:=0.0"]}
    procs = {k: (start_node("executor_sim_node", "--params-file", str(YAML), *a, log=tmp_path / f"{i}.log"),
                 tmp_path / f"{i}.log") for i, (k, a) in enumerate(cases.items())}
    for key, (p, log) in procs.items():
        rc = p.wait(timeout=DEADLINE)
        text = log.read_text()
        assert rc == 2 and key in text and "Traceback" not in text, (key, rc, text)


def test_the_real_time_factor_runs_the_arm_faster_than_the_wall_clock(tmp_path):
    """real_time_factor 10: a 3 s goal ends in less than its 3 s of wall time (at real time it cannot), exactly at
    its last point."""
    proc = start_node("executor_sim_node", "--params-file", str(ROBOT_YAML), "--params-file", str(YAML),
                      "-r", "__ns:=/fast", "-p", "real_time_factor:=10.0",
                      "-p", "controller_action:=panda_arm_controller/follow_joint_trajectory",
                      log=tmp_path / "fast.log")
    peer = Peer(f"executor_fast_test_{os.getpid()}", ns="/fast")
    try:
        peer.wait(peer.arm.server_is_ready, "the fast arm's action server")
        q0 = peer.here()
        goal = move_from(q0, np.array([0.2, -0.1, 0.1, 0.2, -0.1, 0.1, 0.2]), 3.0)
        t0 = time.monotonic()
        accepted, handle = peer.send(goal)
        assert accepted
        result = peer.result(handle)
        wall = time.monotonic() - t0
        assert (result.status, result.error_code) == ("succeeded", ErrorCode.SUCCESSFUL)
        # 0.3 s on an idle machine; the bound is the claim itself (a loaded machine took 1.5 s and more: a bound
        # near 0.3 s tests the scheduler, not the factor)
        assert wall < 3.0, f"a 3 s motion took {wall:.2f} s of wall time at real_time_factor 10"
        np.testing.assert_allclose(peer.here(), goal.points[-1].positions, atol=1e-12)
    finally:
        peer.close()
        assert stop_node(proc) == 0, (tmp_path / "fast.log").read_text()
