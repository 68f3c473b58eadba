"""Two namespaced arms, one learner (issue 8): /arm1 and /arm2 each run a simulated camera, perception, a policy and a
simulated arm (its FollowJointTrajectory action in the arm's namespace); one learner in the root namespace learns
from both arms' rollouts and rewards (``rollout_topics`` / ``reward_topics``), and both policies, their
``drgmm/model`` remapped to the learner's ``/drgmm/model``, load every model version it announces. Nothing of one
arm reaches the other: each arm's goals, joint states, rollouts and rewards stay in its namespace."""

from __future__ import annotations

import json
import time
from pathlib import Path

import rosutil  # noqa: I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, DEADLINE, Participant, start_node, stop_node, subscribe_statuses

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from drgmm_ros.action_call import ActionCall
from drgmm_ros.conversions import act as act_conv, learning as learning_conv
from drgmm_ros.policy_node import default_model_path

ARMS = ("/arm1", "/arm2")
BATCH = 3
VERSIONS = 2  # updates to see (v1, v2): each arm's rollouts in both batches
RUN_DEADLINE = 6 * DEADLINE
# the oldest context a goal acts on (s): on a loaded machine perception lags the camera by seconds, and goals on
# contexts older than the policy's default (1 s) are answered stale_context (freshness: test_acting,
# test_policy_node)
CONTEXT_AGE = 5.0


def params(*names: str) -> list[str]:
    return [a for n in names for a in ("--params-file", str(CONFIG / f"{n}.yaml"))]


def arm_action(ns: str) -> str:
    return f"{ns}/panda_arm_controller/follow_joint_trajectory"


class Watcher(Participant):
    """The test's participant: an Act client per arm; every arm's rollouts and rewards, the learner's model
    announcements and acks, the policies' statuses."""

    def __init__(self) -> None:
        super().__init__("two_arms_watcher")
        from std_msgs.msg import String

        n = self.node
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.act = {ns: ActionCall(n, act_conv.Act, f"{ns}/policy_node/act", log=False) for ns in ARMS}
        self.owned.extend(self.act.values())
        self.rollouts: dict[str, dict] = {ns: {} for ns in ARMS}
        self.rewards: dict[str, dict] = {ns: {} for ns in ARMS}
        for ns in ARMS:
            n.create_subscription(learning_conv.Rollout, f"{ns}/drgmm/rollout",
                                  lambda m, ns=ns: self._rollout(ns, m), reliable)
            n.create_subscription(learning_conv.Reward, f"{ns}/drgmm/reward", lambda m, ns=ns: self._reward(ns, m),
                                  reliable)
        self.versions: list[int] = []
        n.create_subscription(learning_conv.ModelUpdate, "/drgmm/model",
                              lambda m: self.versions.append(int(learning_conv.model_update_from_msg(m).version)),
                              latched)
        self.acks: list[str] = []
        n.create_subscription(String, "/learner_node/ack", lambda m: self.acks.append(m.data), latched)
        self.status: list = []
        subscribe_statuses(n, self.status)

    def _rollout(self, ns: str, msg) -> None:
        r = learning_conv.rollout_from_msg(msg)
        self.rollouts[ns][r.id] = r

    def _reward(self, ns: str, msg) -> None:
        r = learning_conv.reward_from_msg(msg)
        self.rewards[ns][r.rollout_id] = r

    def loaded(self, ns: str) -> list[int]:
        """The model versions the policy of arm ``ns`` said it loaded (its statuses on /diagnostics)."""
        return [int(v["model_version"]) for name, _, _, v in self.status
                if name == f"{ns}/policy_node" and v.get("event") == "model_loaded"]


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    logs = tmp_path_factory.mktemp("two_arms")
    model = default_model_path()
    procs = {}

    def start(name: str, executable: str, *args: str) -> None:
        procs[name] = start_node(executable, *args, log=logs / f"{name.replace('/', '_')}.log")

    topics = lambda kind: "[" + ",".join(f"'{ns}/drgmm/{kind}'" for ns in ARMS) + "]"  # noqa: E731
    start("learner", "learner_node", *params("learner"), "-p", f"model_path:={model}", "-p", f"out_dir:={logs}/learn",
          "-p", f"batch_size:={BATCH}", "-p", f"rollout_topics:={topics('rollout')}",
          "-p", f"reward_topics:={topics('reward')}")
    for k, ns in enumerate(ARMS, start=1):
        start(f"{ns}/camera", "camera_sim_node", "-r", f"__ns:={ns}", *params("camera_sim"), "-p", f"seed:={k}")
        start(f"{ns}/perception", "perception_node", "-r", f"__ns:={ns}", *params("perception"))
        start(f"{ns}/policy", "policy_node", "-r", f"__ns:={ns}", *params("robot", "policy"),
              "-r", "drgmm/model:=/drgmm/model", "-p", f"model_path:={model}", "-p", "act_on_context:=off",
              "-p", f"controller_action:={arm_action(ns)}", "-p", "mode:=sample", "-p", "exploration:=0.3",
              "-p", f"seed:={k}", "-p", f"max_context_age:={CONTEXT_AGE}")
        start(f"{ns}/arm", "executor_sim_node", "-r", f"__ns:={ns}", *params("robot", "executor_sim"),
              "-p", f"controller_action:={arm_action(ns)}", "-p", "real_time_factor:=20.0")
    watcher = Watcher()
    try:
        for ns in ARMS:
            watcher.wait(lambda: watcher.act[ns].server_is_ready() or _dead(procs), f"{ns}'s Act server",
                         timeout=3 * DEADLINE)  # ten nodes starting on a loaded machine
        assert not _dead(procs), _logs(procs, logs)
        yield {"procs": procs, "watcher": watcher, "logs": logs}
    finally:
        codes = {name: stop_node(p) for name, p in procs.items()}
        watcher.close()
    assert all(c == 0 for c in codes.values()), (codes, _logs(procs, logs))


def _dead(procs) -> dict:
    return {n: p.returncode for n, p in procs.items() if p.poll() is not None}


def _logs(procs, logs: Path) -> str:
    return "\n".join(f"--- {n}\n{(logs / (n.replace('/', '_') + '.log')).read_text()[-1500:]}" for n in procs)


def test_one_learner_learns_from_both_arms_and_both_policies_follow_every_version(system):
    w, procs = system["watcher"], system["procs"]
    results: dict[str, list] = {ns: [] for ns in ARMS}
    pending: dict[str, tuple] = {}
    end = time.monotonic() + RUN_DEADLINE

    wanted = set(range(1, VERSIONS + 1))  # the versions by number: v1, v2

    def updates_seen() -> bool:
        return wanted <= set(w.versions) and all(wanted <= set(w.loaded(ns)) for ns in ARMS)

    while not updates_seen():
        assert time.monotonic() < end, (w.versions, {ns: w.loaded(ns) for ns in ARMS}, _logs(procs, system["logs"]))
        assert not _dead(procs), _logs(procs, system["logs"])
        for ns in ARMS:  # both arms at once: one executing goal each
            if ns not in pending:
                goal = act_conv.Act.Goal(execute=True)  # the context: the latest the arm's perception published
                handle = rosutil.send_goal(w, w.act[ns], goal, what=f"{ns}'s goal acceptance")
                assert handle.accepted
                # a task of the watcher's executor: the result, asked again without an answer (None after DEADLINE)
                pending[ns] = ("accepted", w.executor.create_task(w.act[ns].result(handle, DEADLINE)))
            stage, fut = pending[ns]
            if fut.done():
                assert fut.result() is not None, f"no result of {ns}'s goal within {DEADLINE:.0f} s"
                results[ns].append(act_conv.act_result_from_msg(fut.result().result))
                del pending[ns]
        w.spin()
    for ns in ARMS:
        w.wait(lambda: ns not in pending or pending[ns][1].done(), f"{ns}'s last goal")

    other = {ARMS[0]: ARMS[1], ARMS[1]: ARMS[0]}
    for ns in ARMS:
        acted = [r for r in results[ns] if r.acted]
        assert acted, (ns, results[ns])
        ids = {r.rollout_id for r in acted}
        # each arm's rollouts and rewards are on its own topics only (a rollout goes out before its result, on
        # another topic: waited for by its id)
        w.wait(lambda: ids <= set(w.rollouts[ns]), f"{ns}'s rollouts")
        assert not ids & set(w.rollouts[other[ns]])
        w.wait(lambda: ids <= set(w.rewards[ns]), f"{ns}'s rewards")
        assert not ids & set(w.rewards[other[ns]])
        # stamped by their publishers (the policy when it sent the motion, the arm when it scored it)
        assert all(0 < w.rollouts[ns][i].stamp <= w.rewards[ns][i].stamp for i in ids), ns
        # the learner journaled both arms' rollouts and rewards
        w.wait(lambda: all(f"rollout {i}" in w.acks and f"reward {i}" in w.acks for i in ids),
               f"the learner's acks of {ns}'s rollouts and rewards")
        # every announced version was loaded by this arm's policy, in order, and its later rollouts use it
        new = sorted(set(v for v in w.versions if v > 0))
        loaded = [v for v in w.loaded(ns) if v > 0]
        assert loaded == sorted(loaded) and set(new) <= set(loaded), (ns, new, loaded)
    journal = [json.loads(line) for line in (system["logs"] / "learn" / "journal.jsonl").read_text().splitlines()]
    journaled = {rec["id"] for rec in journal if rec["type"] == "rollout"}
    rewarded = {rec["rollout_id"] for rec in journal if rec["type"] == "reward"}
    stamps = {(rec["type"], rec.get("id") or rec["rollout_id"]): rec.get("stamp") for rec in journal
              if rec["type"] in ("rollout", "reward")}
    for ns in ARMS:
        ids = {r.rollout_id for r in results[ns] if r.acted}
        assert ids <= journaled and ids <= rewarded
        for i in ids:  # the learner journals the stamps
            assert stamps["rollout", i] == pytest.approx(w.rollouts[ns][i].stamp, abs=1e-6)
            assert stamps["reward", i] == pytest.approx(w.rewards[ns][i].stamp, abs=1e-6)
    assert all(p.poll() is None for p in procs.values())
