"""policy_node as its own process over DDS (loopback, this run's domain): bag replay against the core, the bad-input
matrix, model reloads, start-up failures; the Act action (plan only, executing through a strict fake
FollowJointTrajectory controller, busy, cancel, every controller refusal, bad goals), the lifecycle sequence through
the lifecycle_msgs services, the joint-state and context rules, ~/reload_model.

The contexts come from a rosbag2 bag (sqlite3) written here with ``rosbags`` and replayed by publishing its raw CDR
records as they are (what ``ros2 bag play`` does). The expected trajectories are drgmm_core.robot.policy's for the same
contexts, model, robot and settings (and, in sample mode, the same request index, which the node reports in its
status). Conditions are waited on with deadlines (rosutil.wait_for), never fixed sleeps.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rosutil import (CONFIG, DEADLINE, Participant, SilentActionServer, ros_env, start_node, stop_node,  # noqa: I001
                     subscribe_statuses, wait_for)  # (before rclpy)
import rosutil  # noqa: E402,I001

import rclpy  # noqa: E402
from action_msgs.msg import GoalStatus  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from drgmm_core.model import DrGmmModel  # noqa: E402
from drgmm_core.robot.acting import ActGoal  # noqa: E402
from drgmm_core.robot.context import Context  # noqa: E402
from drgmm_core.robot.kinematics import PANDA_ARM_JOINTS, PANDA_HOME  # noqa: E402
from drgmm_core.robot.learner import UpdateResult  # noqa: E402
from drgmm_core.robot.policy import JointState, Policy, PolicySettings  # noqa: E402
from drgmm_core.tasks import feeding as W  # noqa: E402
from drgmm_core.tasks.feeding import feeding_robot  # noqa: E402
from drgmm_ros.action_call import ActionCall  # noqa: E402
from drgmm_ros.conversions import (act as act_conv, context as context_conv, learning as learning_conv,  # noqa: E402
                                   time as time_conv, trajectory as trajectory_conv)
from drgmm_ros.policy_node import default_model_path  # noqa: E402
from drgmm_ros.teardown import run_bounded  # noqa: E402
from test_policy_core import feeding_model_file  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

NAMES = list(W.CONTEXT_NAMES)
FIRST_FEEDBACK_S = 5.0  # s an Act goal's feedback is waited for before any came (ActPeer.act)
RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1000,
                      durability=DurabilityPolicy.VOLATILE)
# announcements as the learner sends them (latched): both of the node's /drgmm/model subscriptions get each one
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


# ============================================================================ fixtures
@pytest.fixture(scope="session")
def model_file(tmp_path_factory) -> str:
    return feeding_model_file(tmp_path_factory)


@pytest.fixture(scope="module")
def contexts() -> np.ndarray:
    rng = np.random.default_rng(77)
    return np.array([W.random_scene(rng).context(("soup", "apple")[i % 2]) for i in range(8)])


@pytest.fixture(scope="module")
def core(model_file) -> Policy:
    """The core the node must agree with: same model file, robot parameters and settings."""
    return Policy(DrGmmModel.load(model_file), feeding_robot(), PolicySettings())


class Probe:
    """This test's ROS side for one policy node (topics under ``prefix``, statuses named ``name`` on /diagnostics):
    publishers of contexts and model announcements, and every trajectory (sent to the arm), plan and planned path
    (``<name>/planned_trajectory``, ``<name>/planned_path``), rollout and status it receives. Each context it sends
    carries a stamp of its own: the request's status (``context_stamp``), plan and path carry it back."""

    def __init__(self, node, prefix: str = "/drgmm", name: str = "/policy_node") -> None:
        from nav_msgs.msg import Path as PathMsg

        self.node = node
        self.traj: list[JointTrajectory] = []
        self.plans: list[JointTrajectory] = []
        self.paths: list = []
        self.rollouts: list = []
        self.status: list[tuple[str, str, str, dict]] = []
        self._stamps = itertools.count(10_000)  # whole seconds: exact through a message's sec / nanosec
        self.ctx_pub = node.create_publisher(context_conv.Context, f"{prefix}/context", RELIABLE)
        self.model_pub = node.create_publisher(learning_conv.ModelUpdate, f"{prefix}/model", LATCHED)
        self.subs = [
            node.create_subscription(JointTrajectory, f"{name}/planned_trajectory", self.plans.append, RELIABLE),
            node.create_subscription(PathMsg, f"{name}/planned_path", self.paths.append, RELIABLE),
            node.create_subscription(JointTrajectory, f"{prefix}/joint_trajectory", self.traj.append, RELIABLE),
            node.create_subscription(learning_conv.Rollout, f"{prefix}/rollout", self.rollouts.append, RELIABLE),
            subscribe_statuses(node, self.status, name),
        ]

    def spin(self) -> None:
        rclpy.spin_once(self.node, timeout_sec=0.02)

    def connected(self) -> bool:
        return self.ctx_pub.get_subscription_count() > 0 and self.model_pub.get_subscription_count() > 0 and all(
            s.get_publisher_count() > 0 for s in self.subs)

    def next_stamp(self) -> float:
        """A context stamp (s) no other message of this probe carries."""
        return float(next(self._stamps))

    def answer(self, stamp: float) -> tuple[str, dict] | None:
        """(level, values) of the request status for the context stamped ``stamp``, None before it came."""
        return next(((level, v) for _, level, _, v in self.status if v.get("event") in ("action", "no_action")
                     and v.get("context_stamp") and float(v["context_stamp"]) == stamp), None)

    def stamped(self, msgs: list, stamp: float) -> list:
        """The messages of ``msgs`` (plans, paths) whose header stamp is ``stamp``."""
        return [m for m in msgs if time_conv.time_from_msg(m.header.stamp) == stamp]

    def events(self, event: str) -> list[tuple[str, str, dict]]:
        return [(lv, msg, v) for _, lv, msg, v in self.status if v.get("event") == event]

    def send(self, values, names=NAMES, stamp: float | None = None) -> float:
        """Publish a context stamped ``stamp`` (default :meth:`next_stamp`); returns its stamp."""
        stamp = self.next_stamp() if stamp is None else float(stamp)
        self.ctx_pub.publish(context_conv.context_to_msg(Context(np.asarray(values, float), tuple(names), stamp)))
        return stamp

    def wait_answers(self, stamps, what: str = "request statuses") -> dict[float, tuple[str, dict]]:
        """stamp -> (level, values) of the requests of the contexts stamped ``stamps``, each waited for by its
        stamp."""
        wait_for(lambda: all(self.answer(s) is not None for s in stamps), spin=self.spin, what=what)
        return {s: self.answer(s) for s in stamps}

    def wait_plans(self, stamps, what: str = "the plans and their paths") -> dict[float, tuple]:
        """stamp -> (plan, planned path) of the requests of the contexts stamped ``stamps``, each waited for by its
        stamp."""
        wait_for(lambda: all(self.stamped(self.plans, s) and self.stamped(self.paths, s) for s in stamps),
                 spin=self.spin, what=what)
        return {s: (self.stamped(self.plans, s)[0], self.stamped(self.paths, s)[0]) for s in stamps}

    def handshake(self, context, acts: bool = True, last=None) -> None:
        """Make sure the node's writers know our readers: its first messages can be lost while only our side has
        matched (a VOLATILE writer sends to the readers it knows). Resend ``context`` (a new stamp each time) until
        the answer to one arrives (status, and plan and planned path when it ``acts``: the node plans contexts),
        then send ``last`` and wait for all of its messages: what was published before it has then arrived, or
        never will."""
        sent: list[float] = []

        def answered() -> bool:
            return any(self.answer(s) is not None and (not acts or (self.stamped(self.plans, s)
                                                                     and self.stamped(self.paths, s)))
                       for s in sent)

        end = time.monotonic() + DEADLINE
        while not answered():
            assert time.monotonic() < end, "the policy node does not answer"
            sent.append(self.send(context))  # our writer has matched the node's reader: this is delivered
            try:
                wait_for(answered, timeout=1.0, spin=self.spin)
            except AssertionError:
                pass
        final = self.send(context if last is None else last)
        self.wait_answers([final], "the handshake's last answer")
        if acts:
            self.wait_plans([final], "its plan and path")


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    node = rclpy.create_node(f"policy_node_test_{os.getpid()}")
    yield node
    run_bounded(lambda: (node.destroy_node(), rclpy.try_shutdown()), "policy_node test node")


@pytest.fixture(scope="module")
def nodes(model_file, tmp_path_factory, ros):
    """The policy node (default settings, the tmp feeding model) and, in namespace /unreach, one whose arm cannot
    follow the spoon (elbow and wrist locked): both started at once."""
    logs = tmp_path_factory.mktemp("policy_node_logs")
    main = start_node("policy_node", "-p", f"model_path:={model_file}", log=logs / "policy_node.log")
    arm3 = start_node("policy_node", "-r", "__ns:=/unreach", "-p", f"model_path:={model_file}", "-p",
                      f"joint_names:={list(PANDA_ARM_JOINTS[:3])!r}".replace("'", '"'),
                      log=logs / "policy_unreach.log")
    probes = {"main": Probe(ros), "arm3": Probe(ros, "/unreach/drgmm", "/unreach/policy_node")}
    try:
        wait_for(lambda: all(p.connected() for p in probes.values()) or main.poll() is not None
                 or arm3.poll() is not None, spin=probes["main"].spin, what="the policy nodes")
        assert main.poll() is None, (logs / "policy_node.log").read_text()
        assert arm3.poll() is None, (logs / "policy_unreach.log").read_text()
        scene = W.Scene((0.5, -0.15), (0.45, 0.15), (0.8, 0.0))
        context = scene.context("soup")
        probes["main"].handshake(context, last=scene.context("apple"))
        probes["arm3"].handshake(context, acts=False)
        yield {"main": main, "arm3": arm3, "probes": probes, "logs": logs}
    finally:
        codes = [stop_node(main), stop_node(arm3)]
    assert codes == [0, 0], codes  # clean shutdown on SIGINT


@pytest.fixture(scope="module")
def probe(nodes) -> Probe:
    return nodes["probes"]["main"]


@pytest.fixture(scope="module")
def context_bag(tmp_path_factory, contexts) -> Path:
    """A rosbag2 bag (sqlite3) of /drgmm/context: the feeding contexts with their names, one without names (what
    ``ros2 topic pub ... "{values: [...]}"`` sends), and three bad ones in between."""
    from drgmm_ros import bags

    items = [(c, NAMES) for c in contexts]
    items.insert(2, (np.r_[contexts[0][:3], np.nan, contexts[0][4:]], NAMES))
    items.insert(4, (contexts[1][:5], NAMES[:5]))
    items.insert(6, (np.r_[1.6, contexts[2][1:]], NAMES))  # soup plate 1 m out of the demonstrated range
    items.append((contexts[3], []))
    path = tmp_path_factory.mktemp("policy_bag") / "contexts"
    t0 = 1_700_000_000_000_000_000
    return bags.write_bag(path, [("/drgmm/context", context_conv.context_to_msg(
        values, names, stamp=time_conv.time_to_msg(BAG_STAMP + i)), t0 + i * 100_000_000)
        for i, (values, names) in enumerate(items)], storage="sqlite3")


#: the bag's context stamps (s): BAG_STAMP + record number, apart from the probes' own
BAG_STAMP = 5000.0


def read_bag(path: Path) -> list[tuple[bytes, np.ndarray, list[str], float]]:
    """(CDR bytes, values, names, header stamp (s)) of each record."""
    from drgmm_ros import bags

    out = []
    for m in bags.iter_raw(path):
        c = context_conv.context_from_msg(bags.deserialize(m.data, m.msgtype), check=False)
        out.append((m.data, c.values, list(c.names), c.stamp))
    return out


# ============================================================================ helpers
def assert_trajectory_equals(msg: JointTrajectory, a) -> None:
    tr = trajectory_conv.trajectory_from_msg(msg)
    assert list(tr.joint_names) == list(a.joint_names)
    np.testing.assert_allclose(tr.positions, a.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.velocities, a.velocities, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.times, a.times, rtol=0, atol=1e-9)


def assert_rollout_equals(r, a, rollout_id: str) -> None:
    d = learning_conv.rollout_from_msg(r)
    assert d.id == rollout_id
    np.testing.assert_array_equal(d.context, a.context)
    assert list(d.context_names) == list(NAMES)
    assert d.component == a.component and d.model_version == a.model_version
    np.testing.assert_allclose(d.responsibilities, a.responsibilities, rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.latent, a.latent, rtol=0, atol=1e-12)
    assert_trajectory_equals(r.trajectory, a)


def check_actions(probe: Probe, expected: dict[float, object]) -> None:
    """The node's answers to the contexts stamped as ``expected``'s keys (act_on_context plan, the default) equal
    ``expected`` (stamp -> core result): each acted one a plan on ~/planned_trajectory with an equal trajectory and
    its planned path, both stamped with its context's stamp, exactly once; no actions with the same reason and no
    plan stamped as theirs; nothing sent to the arm, no rollout."""
    got = probe.wait_answers(list(expected))
    acts = [s for s in expected if expected[s].ok]
    plans = probe.wait_plans(acts)
    for s in acts:
        assert got[s][0] == "ok" and got[s][1]["rollout_id"] == "" and got[s][1]["executed"] == "False"
        assert_trajectory_equals(plans[s][0], expected[s])
        assert len(plans[s][1].poses) == len(expected[s].times)
        assert len(probe.stamped(probe.plans, s)) == len(probe.stamped(probe.paths, s)) == 1  # one plan each
    for s in expected:
        if not expected[s].ok:
            assert got[s][0] == "warn" and got[s][1]["reason"] == expected[s].reason, (s, got[s])
            assert not probe.stamped(probe.plans, s) and not probe.stamped(probe.paths, s)  # nothing published
    assert not probe.traj and not probe.rollouts  # planned, never sent


def index_of(answer: tuple[str, dict]) -> int:
    """The request index the node gave a request (sample mode draws by it)."""
    return int(answer[1]["index"])


def set_params(ros, name: str, **values):
    client = AsyncParameterClient(ros, name)
    assert client.wait_for_services(timeout_sec=DEADLINE)
    fut = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
    rclpy.spin_until_future_complete(ros, fut, timeout_sec=DEADLINE)
    return [r.successful for r in fut.result().results]


# ============================================================================ tests
def test_default_model_path_is_the_shipped_model():
    p = default_model_path()
    assert p.is_absolute() and p.parts[-2:] == ("models", "feeding.npz")


def test_bag_replay_gives_the_core_trajectories(nodes, probe, core, context_bag):
    records = read_bag(context_bag)
    pub = probe.ctx_pub
    for raw, _, _, _ in records:  # the bag's CDR bytes as recorded, back to back
        pub.publish(raw)
    got = probe.wait_answers([s for *_, s in records], "an answer to every bag record")
    expected = {s: core.act(v, names, index_of(got[s])) for _, v, names, s in records}
    reasons = [expected[s].reason for _, _, _, s in records if not expected[s].ok]
    assert reasons == ["nan_context", "wrong_length", "out_of_support"]
    check_actions(probe, expected)
    assert nodes["main"].poll() is None


def test_sample_mode_and_runtime_parameters(nodes, probe, ros, model_file, contexts):
    assert set_params(ros, "policy_node", mode="sample", seed=5) == [True, True]
    try:
        # a bad run-time value is refused and changes nothing
        assert set_params(ros, "policy_node", mode="banana") == [False]
        assert set_params(ros, "policy_node", n_waypoints=1) == [False]
        assert set_params(ros, "policy_node", urdf_path="/other.urdf") == [False]  # read-only
        stamps = [probe.send(c) for c in contexts[:4]]
        got = probe.wait_answers(stamps)
        sampler = Policy(DrGmmModel.load(model_file), feeding_robot(), PolicySettings(mode="sample", seed=5))
        expected = {s: sampler.act(c, NAMES, index_of(got[s])) for s, c in zip(stamps, contexts[:4])}
        assert all(a.ok for a in expected.values())
        check_actions(probe, expected)
    finally:
        assert set_params(ros, "policy_node", mode="mean", seed=0) == [True, True]
    assert nodes["main"].poll() is None


def test_published_times_strictly_increase_for_95_waypoints_over_12_s(nodes, probe, ros, contexts):
    """np.linspace(0, 12, 95) holds values a hair below a whole second (0.9999999999999999 s...): the message
    must carry them into the next second, or time_from_start goes back and a controller rejects the trajectory."""
    assert set_params(ros, "policy_node", duration=12.0, n_waypoints=95) == [True, True]
    try:
        s = probe.send(contexts[0])
        msg = probe.wait_plans([s], "the 95-point trajectory")[s][0]
        t = [p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec for p in msg.points]
        assert len(t) == 95 and all(b > a for a, b in zip(t, t[1:]))
        assert t[-1] == 12_000_000_000
    finally:
        assert set_params(ros, "policy_node", duration=10.0, n_waypoints=100) == [True, True]


def test_bad_input_matrix(nodes, probe, core, contexts):
    """Every bad message: a warn status with its reason, nothing on the trajectory or rollout topics, a log
    line; the node then serves a good context."""
    s = contexts[0]
    n_roll = len(probe.rollouts)
    bad = {
        "nan_context": ([np.nan] * 7, NAMES),
        "wrong_length": (s[:3], NAMES[:3]),
        "empty_context": ([], []),
        "wrong_names": (s, ["spoon_x", *NAMES[1:]]),  # not the model's names (a permutation is reordered)
        "out_of_support": (np.r_[s[:4], 2.0, 1.5, s[6]], NAMES),  # the head 1 m behind its range
    }
    stamps = [probe.send(values, names) for values, names in bad.values()]
    for raw in (context_conv.Context(values=[float("inf")] * 7),
                context_conv.Context(names=["a", "b"], values=[float(v) for v in s])):  # 2 names for 7 values
        stamps.append(probe.next_stamp())
        raw.header.stamp = time_conv.time_to_msg(stamps[-1])
        probe.ctx_pub.publish(raw)
    probe.model_pub.publish(learning_conv.ModelUpdate(version=3, path=""))  # an announcement without a path
    good = probe.send(s)  # and a good one after all that
    got = probe.wait_answers([*stamps, good])
    assert [got[t][1]["reason"] for t in stamps] == [*bad, "nan_context", "wrong_names"]
    assert all(got[t][0] == "warn" for t in stamps)
    wait_for(lambda: any(lv == "warn" and "path" not in v for lv, _, v in probe.events("model_refused")),
             spin=probe.spin, what="the refused model announcement")
    assert got[good][0] == "ok"
    assert not any(probe.stamped(probe.plans, t) or probe.stamped(probe.paths, t) for t in stamps)
    check_actions(probe, {good: core.act(s, NAMES, index_of(got[good])),
                          **{t: core.act(*bad[r], index_of(got[t])) for t, r in zip(stamps, bad)}})
    assert len(probe.rollouts) == n_roll == 0  # only the good one, planned
    assert nodes["main"].poll() is None
    log = (nodes["logs"] / "policy_node.log").read_text()
    for reason in bad:
        assert f"({reason})" in log


def test_permuted_context_names_are_put_in_the_model_order(nodes, probe, core, contexts):
    """A context whose names are a permutation of the model's acts as the same context in the model's order."""
    order = np.arange(len(NAMES))[::-1]
    s = probe.send(contexts[1][order], [NAMES[i] for i in order])
    check_actions(probe, {s: core.act(contexts[1], NAMES, index_of(probe.wait_answers([s])[s]))})


def test_ik_unreachable_robot(nodes, contexts):
    p = nodes["probes"]["arm3"]
    got = p.wait_answers([p.send(contexts[0]), p.send(contexts[1])])
    assert all(level == "warn" and v["reason"] == "ik_unreachable" for level, v in got.values()), got
    assert not p.traj and not p.rollouts
    assert nodes["arm3"].poll() is None
    log = (nodes["logs"] / "policy_unreach.log").read_text()
    assert "IK unreachable: waypoint" in log


def test_corrupt_model_announced_keeps_the_old_model(nodes, probe, core, contexts, tmp_path):
    bad = tmp_path / "model_v9.npz"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    paths = [str(bad), str(tmp_path / "missing.npz")]  # this test's own: the refusals' identity

    def refused() -> list[tuple[str, str, dict]]:
        return [e for e in probe.events("model_refused") if e[2].get("path") in paths]
    for version, path in ((9, bad), (10, tmp_path / "missing.npz")):  # one at a time: a newer one would win
        probe.model_pub.publish(learning_conv.model_update_to_msg(UpdateResult(version, path, 10, -1.0)))
        wait_for(lambda p=str(path): any(v["path"] == p for _, _, v in refused()),
                 spin=probe.spin, what=f"the refusal of {path.name}")
    # a request after both: still answered by the old model, and each announcement was refused once although
    # both of the node's subscriptions got it
    s = probe.send(contexts[2])
    got = probe.wait_answers([s])
    check_actions(probe, {s: core.act(contexts[2], NAMES, index_of(got[s]))})
    assert sorted(v["path"] for _, _, v in refused()) == sorted(paths)
    for level, text, _ in refused():
        assert level == "error" and "keeping model v0" in text
    assert got[s][1]["model_version"] == "0"
    assert nodes["main"].poll() is None


def test_reload_without_dropping_a_request(nodes, probe, core, model_file, contexts, tmp_path):
    """A learner-style update (v1) announced in the middle of a burst of requests: every request is answered, by
    v0 before the swap and v1 after it, each exactly as the core with that model answers it."""
    m0 = DrGmmModel.load(model_file)
    S = np.repeat(contexts[:5], 2, axis=0)
    V = np.stack([m0.sample(s, 1, seed=i)[0].latent for i, s in enumerate(S)])
    R = -np.abs(V[:, 0] - V[:, 0].mean())
    m1 = m0.update(S, V, R)
    assert m1.version_ == 1
    path = tmp_path / "model_v1.npz"  # this test's own: the reload's identity
    m1.save(path)
    cores = {0: core, 1: Policy(DrGmmModel.load(path), feeding_robot(), PolicySettings())}

    def loaded() -> list[dict]:
        return [v for _, _, v in probe.events("model_loaded") if v.get("path") == str(path)]
    burst = np.vstack([contexts] * 3)  # 24 requests
    stamps = []
    for i, c in enumerate(burst):
        stamps.append(probe.send(c))
        if i == 5:
            probe.model_pub.publish(learning_conv.model_update_to_msg(UpdateResult(1, path, len(S), float(R.mean()))))
    got = probe.wait_answers(stamps, "an answer to every request of the burst")
    wait_for(loaded, spin=probe.spin, what="the reload")
    assert [v["model_version"] for v in loaded()] == ["1"]
    assert all(level == "ok" for level, _ in got.values())  # nothing dropped, nothing refused
    order = sorted(stamps, key=lambda s: index_of(got[s]))
    assert order == stamps  # answered in the order sent
    versions = [int(got[s][1]["model_version"]) for s in stamps]
    assert versions == sorted(versions) and versions[0] == 0
    check_actions(probe, {s: cores[v].act(c, NAMES, index_of(got[s])) for s, c, v in zip(stamps, burst, versions)})
    # after the swap every request is served by v1
    s = probe.send(contexts[0])
    got = probe.wait_answers([s])
    check_actions(probe, {s: cores[1].act(contexts[0], NAMES, index_of(got[s]))})
    assert got[s][1]["model_version"] == "1"
    # the same announcement again (e.g. a latched repeat) is ignored: a request answered after it, no second load
    probe.model_pub.publish(learning_conv.model_update_to_msg(UpdateResult(1, path, len(S), float(R.mean()))))
    probe.wait_answers([probe.send(contexts[1])])
    assert len(loaded()) == 1
    assert nodes["main"].poll() is None


def test_startup_failures_exit_with_one_line(model_file, tmp_path):
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(os.urandom(256))
    cases = {
        "corrupt model": (["-p", f"model_path:={corrupt}"], "truncated or corrupt"),
        "missing model": (["-p", f"model_path:={tmp_path / 'none.npz'}"], "no such file"),
        "bad mode": (["-p", f"model_path:={model_file}", "-p", "mode:=banana"], "mode"),
        "out of range": (["-p", f"model_path:={model_file}", "-p", "n_waypoints:=1"], "n_waypoints"),
        "wrong type": (["-p", f"model_path:={model_file}", "-p", "duration:=fast"], "duration"),
        "missing urdf": (["-p", f"model_path:={model_file}", "-p", "urdf_path:=/no/robot.urdf"], "no such file"),
        "old boolean": (["-p", f"model_path:={model_file}", "-p", "act_on_context:=true"], "write execute"),
        "bad choice": (["-p", f"model_path:={model_file}", "-p", "act_on_context:=always"], "act_on_context must"),
        "bad tolerance": (["-p", f"model_path:={model_file}", "-p", "goal_tolerance.position:=-0.5"],
                          "goal_tolerance.position must be > 0"),
    }
    exe = Path(sys.executable).parent / "policy_node"
    outputs = run_at_most(STARTUP_BATCH, {k: [str(exe), "--ros-args", *args] for k, (args, _) in cases.items()})
    for k, (code, out) in outputs.items():
        lines = [ln for ln in out.splitlines() if ln.strip()]
        assert code != 0, (k, out)
        assert len(lines) == 1 and cases[k][1].lower() in lines[0].lower(), (k, out)


#: how many failing policy nodes test_startup_failures_exit_with_one_line runs at once (two cores)
STARTUP_BATCH = 3


def run_at_most(n: int, commands: dict[str, list[str]], timeout: float = DEADLINE) -> dict[str, tuple[int, str]]:
    """Run ``commands`` (name -> command line, ROS environment) with at most ``n`` at a time, each given ``timeout``
    s from its own start to exit (a test failure when it does not): name -> (exit code, its output)."""
    waiting, running, done = list(commands.items()), {}, {}
    try:
        while waiting or running:
            while waiting and len(running) < n:
                k, cmd = waiting.pop(0)
                running[k] = (rosutil.popen(cmd, env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                            text=True, stdin=subprocess.DEVNULL), time.monotonic() + timeout)
            k = next(iter(running))  # the oldest: a node failing at start-up prints one line, so the pipe never fills
            p, end = running.pop(k)
            try:
                out, _ = p.communicate(timeout=max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                raise AssertionError(f"{k}: policy_node did not exit within {timeout:.0f} s of its start") from None
            done[k] = (p.returncode, out)
    finally:
        for p, _ in running.values():
            p.kill()
            p.wait()
    return done


# ============================================================================ the Act action, the lifecycle, the arm
class ActPeer(Participant):
    """This test's side of one namespaced policy node (``node``, default policy_node): an Act client on
    ``<ns>/<node>/act``, a context publisher, the trajectory and rollout topics, the node's statuses, and the
    lifecycle and reload services."""

    def __init__(self, ns: str, node: str = "policy_node", watch_trajectory: bool = True) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState
        from sensor_msgs.msg import JointState as JointStateMsg
        from std_srvs.srv import Trigger

        super().__init__(f"act_peer_{ns.strip('/')}_{node}_{os.getpid()}")
        n, self.ns, self.fqn = self.node, ns, f"{ns}/{node}"
        self.client = ActionCall(n, act_conv.Act, f"{self.fqn}/act", log=False)
        self.owned.append(self.client)
        self.feedback_seen = False  # a feedback message of the node came: its feedback writer matched our reader
        self.ctx_pub = n.create_publisher(context_conv.Context, f"{ns}/drgmm/context", RELIABLE)
        self.js_pub = n.create_publisher(JointStateMsg, f"{ns}/joint_states", RELIABLE)
        self.traj: list[JointTrajectory] = []
        self.rollouts: list = []
        self.status: list[tuple[str, str, str, dict]] = []
        self.subs = [n.create_subscription(learning_conv.Rollout, f"{ns}/drgmm/rollout", self.rollouts.append,
                                           RELIABLE),
                     subscribe_statuses(n, self.status, self.fqn)]
        if watch_trajectory:  # (a subscriber of the trajectory topic: the policy's topic mode counts it)
            self.subs.insert(0, n.create_subscription(JointTrajectory, f"{ns}/drgmm/joint_trajectory",
                                                      self.traj.append, RELIABLE))
        self.change = n.create_client(ChangeState, f"{self.fqn}/change_state")
        self.get = n.create_client(GetState, f"{self.fqn}/get_state")
        self.reload = n.create_client(Trigger, f"{self.fqn}/reload_model")
        self._stamps = itertools.count(20_000)  # whole seconds: exact through a message's sec / nanosec

    def next_stamp(self) -> float:
        """A goal context stamp (s) no other goal of this peer carries: the request's status says it
        (``context_stamp``, :func:`answer_to`)."""
        return float(next(self._stamps))

    def rollout(self, rollout_id: str):
        """The rollout of id ``rollout_id`` received, None before it came."""
        return next((r for r in self.rollouts if r.id == rollout_id), None)

    def call(self, client, request, resend_every: float | None = None):
        """The service's answer; ``resend_every`` (idempotent requests only): send again after that many seconds
        without an answer (on a loaded machine a server can answer before its response writer has matched this
        client, and DDS drops that answer)."""
        return rosutil.call(client, request, spin=self.spin, resend_every=resend_every)

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState

        return self.call(self.get, GetState.Request(), resend_every=5.0).current_state.label

    def transition(self, label: str) -> bool:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        return self.call(self.change, ChangeState.Request(transition=Transition(label=label))).success

    def send(self, values=(), names=NAMES, mode: str = "", execute: bool = False, stamp: float = 0.0):
        """Send one goal: (its goal handle, the feedback list it fills); a copy whose reply is lost is canceled by
        its id and the goal sent again (ActionCall.send)."""
        feedback = FeedbackLog()

        def on_feedback(msg) -> None:
            self.feedback_seen = True
            feedback.on_msg(msg)

        goal = act_conv.act_goal_to_msg(ActGoal(Context(values, tuple(names) if len(values) else (), stamp), mode,
                                                execute))
        return rosutil.send_goal(self, self.client, goal, what="the goal response", on_feedback=on_feedback), feedback

    def result(self, handle, timeout: float = DEADLINE):
        """(goal status, ActResult, the result message) of an accepted goal (rosutil.goal_result: asked again
        without an answer)."""
        r = rosutil.goal_result(self, self.client, handle, what="the Act result", timeout=timeout)
        return r.status, act_conv.act_result_from_msg(r.result), r.result

    def handshake(self, values=None, names=NAMES) -> None:
        """A plan-only goal without values (sent again while its reply is lost, see ``send``) and its result: once
        they have come, the node's goal and result replies reach this client, so an executing goal's are not
        lost (a goal sent the moment the server shows ready can lose its reply on a loaded machine). With
        ``values`` (a context the node plans), then plan-only goals of that context until their feedback reaches
        this peer (:meth:`act`): every later goal's feedback does."""
        handle, _ = self.send()
        if handle.accepted:
            self.result(handle)
        if values is not None:
            self.wait(lambda: self.act(values, names)[1] is not None and self.feedback_seen,
                      "the policy's feedback reaching this peer")

    def act(self, values=(), names=NAMES, **kw):
        """Send a goal and wait for its result and for every feedback message published before it (the result
        says how many: they are numbered). DDS delivers the feedback only once the node's feedback writer has
        matched this peer's reader, which this side cannot see (the result, a service reply, can come without
        it): before a first feedback message came (``feedback_seen``) the feedback is waited for
        FIRST_FEEDBACK_S s and may be missing; once one came, all of every goal's feedback is due."""
        handle, feedback = self.send(values, names, **kw)
        assert handle.accepted
        status, res, raw = self.result(handle)
        grace = time.monotonic() + FIRST_FEEDBACK_S
        self.wait(lambda: feedback.has(raw.feedback_count) or (not self.feedback_seen and time.monotonic() > grace),
                  "the goal's feedback up to its result")
        return status, res, feedback, raw

    def set_params(self, **values) -> list[bool]:
        client = AsyncParameterClient(self.node, self.fqn)
        self.wait(lambda: client.services_are_ready(), "the parameter services")
        result = rosutil.call(lambda: client.set_parameters([Parameter(k, value=v) for k, v in values.items()]),
                              spin=self.spin, what="the parameter change")  # a set is idempotent
        return [r.successful for r in result.results]

    def publish_joint_state(self, names, positions, velocities=()) -> None:
        from sensor_msgs.msg import JointState as JointStateMsg

        self.js_pub.publish(JointStateMsg(name=list(names), position=[float(v) for v in positions],
                                          velocity=[float(v) for v in velocities]))


class FeedbackLog(list):
    """One goal's feedback: ActFeedback in the order received; ``sequences``: their numbers (1, 2, ...)."""

    def __init__(self) -> None:
        super().__init__()
        self.sequences: list[int] = []

    def on_msg(self, feedback) -> None:
        """Take one Act feedback message (the action's Feedback)."""
        self.sequences.append(int(feedback.sequence))
        self.append(act_conv.act_feedback_from_msg(feedback))

    def has(self, n: int) -> bool:
        """Whether feedback number ``n`` arrived (the numbers before it came before it: one writer, in order)."""
        return n == 0 or n in self.sequences


class FakeController:
    """A strict FollowJointTrajectory server in the test process, on the peer's node: goals are judged by the
    simulated controller's goal rules (drgmm_core.sim.jtc.validation.validate_goal: joint names, point sizes, increasing
    times, zero final velocity) and their first point must be the arm's state; the arm's state goes out on
    ``joint_states`` at 20 Hz. ``mode``: succeed (the arm then is at the last point), abort (error
    code -4 at once), reject, hold (never finishes; a cancel ends it). Succeeding takes at most 1 s, not the
    trajectory's duration (the policy needs no more)."""

    def __init__(self, peer: ActPeer, name: str, joints, q0) -> None:
        from control_msgs.action import FollowJointTrajectory
        from rclpy.action import ActionServer, CancelResponse, GoalResponse

        self.peer, self.joints, self.q = peer, list(joints), np.array(q0, float)
        self.mode = "succeed"
        self.goals: list = []
        self.canceled = 0
        self.publishing = True
        self.FJT = FollowJointTrajectory
        self.server = ActionServer(
            peer.node, FollowJointTrajectory, name, self._execute,
            goal_callback=lambda g: GoalResponse.REJECT if self.mode == "reject" else GoalResponse.ACCEPT,
            cancel_callback=lambda h: CancelResponse.ACCEPT)
        self.timer = peer.node.create_timer(0.05, self._publish)

    def _publish(self) -> None:
        if self.publishing:
            self.peer.publish_joint_state(self.joints, self.q, np.zeros(len(self.q)))

    async def _sleep(self, seconds: float) -> None:
        from rclpy.task import Future

        done = Future()
        timer = self.peer.node.create_timer(seconds, lambda: done.done() or done.set_result(None))
        await done
        self.peer.node.destroy_timer(timer)

    async def _execute(self, handle):
        from drgmm_core.sim.jtc.parameters import ControllerSettings
        from drgmm_core.sim.jtc.validation import validate_goal

        goal = trajectory_conv.fjt_goal_from_msg(handle.request)
        self.goals.append(goal)
        verdict = validate_goal(goal, self.joints, ControllerSettings(), 0.0)
        start = np.array([goal.points[0].positions[goal.joint_names.index(j)] for j in self.joints])
        if not verdict.ok or not np.allclose(start, self.q, atol=1e-9) or goal.points[0].time_from_start != 0:
            handle.abort()
            return self.FJT.Result(error_code=-1, error_string=f"strict fake: {verdict.reason or 'start'}")
        if self.mode == "abort":
            handle.abort()
            return self.FJT.Result(error_code=-4, error_string="panda_joint2 left its path tolerance")
        end = time.monotonic() + (min(goal.duration, 1.0) if self.mode == "succeed" else 1e9)
        while time.monotonic() < end:
            if handle.is_cancel_requested:
                self.canceled += 1
                handle.canceled()
                return self.FJT.Result(error_code=0, error_string="canceled, holding")
            await self._sleep(0.02)
        self.q = np.array([goal.points[-1].positions[goal.joint_names.index(j)] for j in self.joints])
        handle.succeed()
        return self.FJT.Result(error_code=0, error_string="")


def statuses_since(peer: ActPeer, n: int, event: str) -> list[dict]:
    return [v for _, _, _, v in peer.status[n:] if v.get("event") == event]


@pytest.fixture(scope="module")
def arm(model_file, tmp_path_factory):
    """A policy node in /arm executing through the FakeController at /arm/fake_controller/follow_joint_trajectory
    (act_on_context off, a short motion, a 1.5 s controller timeout), and its peer."""
    log = tmp_path_factory.mktemp("policy_arm") / "policy_node.log"
    proc = start_node("policy_node", "-r", "__ns:=/arm", "-p", f"model_path:={model_file}",
                      "-p", "controller_action:=/arm/fake_controller/follow_joint_trajectory",
                      "-p", "act_on_context:=off", "-p", "duration:=1.0", "-p", "max_duration:=20.0",
                      "-p", "controller_timeout:=1.5", "-p", "n_waypoints:=30", log=log)
    peer = ActPeer("/arm")
    fake = FakeController(peer, "/arm/fake_controller/follow_joint_trajectory", PANDA_ARM_JOINTS, PANDA_HOME)
    try:
        rosutil.wait_up(peer, peer.client.server_is_ready, "the arm's policy node", {log: proc})
        peer.wait(lambda: all(s.get_publisher_count() > 0 for s in peer.subs[:2]), "the node's publishers")
        peer.handshake(SOUP)
        # the arm's joint states reach the node (discovery of that pair can lag the others on a crowded domain):
        # until they do an executing goal is answered no_joint_state; the fake refuses these probes meanwhile
        fake.mode = "reject"
        peer.wait(lambda: peer.act(SOUP, execute=True)[1].reason != "no_joint_state", "the arm's joint states")
        fake.mode = "succeed"
        yield {"proc": proc, "peer": peer, "fake": fake, "log": log}
    finally:
        code = stop_node(proc)
        peer.close()
    assert code == 0, rosutil.node_report({log: proc})


@pytest.fixture(scope="module")
def arm_core(model_file) -> Policy:
    return Policy(DrGmmModel.load(model_file), feeding_robot(),
                  PolicySettings(duration=1.0, max_duration=20.0, n_waypoints=30))


SOUP = W.Scene((0.5, -0.15), (0.45, 0.15), (0.8, 0.0)).context("soup")


def test_act_executes_through_the_controller(arm, arm_core):
    """An executing goal: the trajectory starts at the arm's state and is the core's for that state; the
    controller gets it once, the rollout (same trajectory, the result's id) is published once it is accepted;
    feedback planning, then executing with a progress that grows to 1; the result reports the controller's code."""
    peer, fake = arm["peer"], arm["fake"]
    fake.mode = "succeed"
    n_goals, n_roll, stamp = len(fake.goals), len(peer.rollouts), peer.next_stamp()
    status, res, feedback, raw = peer.act(SOUP, execute=True, stamp=stamp)
    assert res.acted and res.reason == "" and status == GoalStatus.STATUS_SUCCEEDED, res
    assert res.controller_error_code == 0 and "executed by /arm/fake_controller" in res.message
    expected = arm_core.act(SOUP, NAMES, current=JointState(PANDA_ARM_JOINTS, PANDA_HOME))
    assert expected.ok and expected.motion_start > 0
    assert_trajectory_equals(raw.trajectory, expected)
    np.testing.assert_allclose(res.trajectory.positions[0], PANDA_HOME, atol=1e-12)
    (sent,) = fake.goals[n_goals:]  # the controller got it once (its result came after it)
    np.testing.assert_allclose([p.accelerations for p in sent.points], expected.accelerations, atol=1e-12)
    np.testing.assert_array_equal(sent.points[-1].velocities, 0.0)
    peer.wait(lambda: peer.rollout(res.rollout_id) is not None, "the rollout")
    assert [r.id for r in peer.rollouts[n_roll:]] == [res.rollout_id]  # once
    rollout = peer.rollout(res.rollout_id)
    assert res.component == expected.component == rollout.component
    assert_trajectory_equals(rollout.trajectory, expected)
    stages = [f.stage for f in feedback]
    assert stages[0] == "planning" and "executing" in stages
    done = [f.progress for f in feedback if f.stage == "executing"]
    assert done == sorted(done) and done[-1] == 1.0 and any(0 < p < 1 for p in done)
    assert not peer.traj  # with a controller nothing goes to the trajectory topic
    peer.wait(lambda: answer_to(peer, stamp) is not None, "the action status")
    level, _, v = answer_to(peer, stamp)
    assert level == "ok" and v["event"] == "action" and v["rollout_id"] == res.rollout_id
    assert "request" in arm["log"].read_text() and res.rollout_id in arm["log"].read_text()


def test_goals_carry_the_tolerance_parameters(arm):
    """Every FollowJointTrajectory goal carries path_tolerance and goal_tolerance for every joint and
    goal_time_tolerance, from the parameters (changeable at run time); values outside the message's conventions
    (> 0, 0 or -1) are refused."""
    peer, fake = arm["peer"], arm["fake"]
    fake.mode = "succeed"
    n_goals = len(fake.goals)
    assert peer.act(SOUP, execute=True)[1].acted
    (g,) = fake.goals[n_goals:]  # this goal's (its result came after it)
    assert [t.name for t in g.path_tolerance] == list(PANDA_ARM_JOINTS) == [t.name for t in g.goal_tolerance]
    assert {(t.position, t.velocity, t.acceleration) for t in g.path_tolerance} == {(0.05, 0.5, 0.0)}
    assert {(t.position, t.velocity, t.acceleration) for t in g.goal_tolerance} == {(0.01, 0.05, 0.0)}
    assert g.goal_time_tolerance == 1.0
    changed = {"path_tolerance.position": 0.02, "goal_tolerance.velocity": -1.0, "goal_time_tolerance": 2.5}
    assert peer.set_params(**changed) == [True] * 3
    try:
        for bad in (-0.5, -2.0, float("nan"), float("inf")):
            assert peer.set_params(**{"goal_tolerance.position": bad}) == [False], bad
        assert peer.set_params(goal_time_tolerance=-0.5) == [False]
        n_goals = len(fake.goals)
        assert peer.act(SOUP, execute=True)[1].acted
        (g,) = fake.goals[n_goals:]
        assert {t.position for t in g.path_tolerance} == {0.02} and {t.velocity for t in g.goal_tolerance} == {-1.0}
        assert {t.position for t in g.goal_tolerance} == {0.01} and g.goal_time_tolerance == 2.5
    finally:
        assert peer.set_params(**{"path_tolerance.position": 0.05, "goal_tolerance.velocity": 0.05,
                                  "goal_time_tolerance": 1.0}) == [True] * 3


def test_back_to_back_goals_each_start_where_the_last_motion_left_the_arm(arm):
    """Goals sent as soon as the last one's result came: each starts at the last one's end (the strict fake aborts
    a goal that does not start at its state), not at a joint state received before that motion ended."""
    peer, fake = arm["peer"], arm["fake"]
    fake.mode = "succeed"
    n_goals = len(fake.goals)
    for _ in range(3):
        status, res, _, _ = peer.act(SOUP, execute=True)
        assert res.acted and status == GoalStatus.STATUS_SUCCEEDED, res
    sent = fake.goals[n_goals:]
    assert len(sent) == 3
    for before, after in zip(sent, sent[1:]):
        np.testing.assert_allclose(after.points[0].positions, before.points[-1].positions, atol=1e-9)


def test_an_executing_goal_waits_briefly_for_the_arms_state(arm):
    """The arm's joint states stop (stale after max_joint_state_age 0.5 s), a goal comes, the states resume 0.4 s
    later: the goal waits for them (up to controller_wait) and executes from the new state instead of answering
    no_joint_state."""
    peer, fake = arm["peer"], arm["fake"]
    fake.mode = "succeed"
    fake.publishing = False
    try:
        t0 = time.monotonic()
        peer.wait(lambda: time.monotonic() - t0 > 0.8, "the arm's state to age")
        handle, _ = peer.send(SOUP, execute=True)
        assert handle.accepted
        t1 = time.monotonic()
        peer.wait(lambda: time.monotonic() - t1 > 0.4, "a pause before the states resume")
    finally:
        fake.publishing = True
    status, res, _ = peer.result(handle)
    assert res.acted and status == GoalStatus.STATUS_SUCCEEDED, res


def test_busy_then_cancel_during_execution(arm):
    """While one goal executes, another is answered busy at once (nothing sent, nothing published); canceling the
    executing goal cancels the controller's goal and answers canceled."""
    peer, fake = arm["peer"], arm["fake"]
    fake.mode = "hold"
    assert peer.set_params(controller_timeout=60.0) == [True]  # the held goal must not time out meanwhile
    n_goals, canceled, n_roll = len(fake.goals), fake.canceled, len(peer.rollouts)
    first, feedback = peer.send(SOUP, execute=True)
    assert first.accepted
    peer.wait(lambda: len(fake.goals) > n_goals and any(f.stage == "executing" for f in feedback),
              "the first goal executing")
    for execute in (True, False):  # plan-only goals too: one request at a time
        status, res, _, _ = peer.act(SOUP, execute=execute)
        assert not res.acted and res.reason == "busy" and status == GoalStatus.STATUS_ABORTED, res
        assert res.rollout_id == "" and not res.trajectory
    assert len(fake.goals) == n_goals + 1
    f = first.cancel_goal_async()
    peer.wait(f.done, "the cancel response")
    status, res, _ = peer.result(first)
    assert status == GoalStatus.STATUS_CANCELED and not res.acted and res.reason == "canceled", res
    assert "canceled by its client" in res.message and res.rollout_id
    assert fake.canceled == canceled + 1
    peer.wait(lambda: peer.rollout(res.rollout_id) is not None, "the held goal's rollout")
    assert [r.id for r in peer.rollouts[n_roll:]] == [res.rollout_id]  # it was accepted; none for the busy goals
    assert peer.set_params(controller_timeout=1.5) == [True]


@pytest.mark.parametrize("mode, reason, code", [("reject", "controller_rejected", 0),
                                                ("abort", "controller_failed", -4),
                                                ("hold", "controller_failed", 0)])
def test_controller_refusals(arm, mode, reason, code):
    """A controller that rejects, aborts (path tolerance) or never answers (its goal is canceled after the
    motion's duration + controller_timeout): a clear result; a rejected goal publishes no rollout."""
    peer, fake = arm["peer"], arm["fake"]
    fake.mode = mode
    n_roll, canceled, stamp = len(peer.rollouts), fake.canceled, peer.next_stamp()
    try:
        status, res, _, _ = peer.act(SOUP, execute=True, stamp=stamp)
    finally:
        fake.mode = "succeed"
    assert not res.acted and res.reason == reason and status == GoalStatus.STATUS_ABORTED, res
    assert res.controller_error_code == code
    if mode == "abort":
        assert "path tolerance" in res.controller_error_string and "error code -4" in res.message
    if mode == "hold":
        assert "controller_timeout" in res.message and fake.canceled == canceled + 1
    if mode == "reject":
        assert res.rollout_id == ""
        peer.wait(lambda: answer_to(peer, stamp) is not None, "the request's status")
        assert answer_to(peer, stamp)[2]["reason"] == reason
        assert len(peer.rollouts) == n_roll  # the status goes out after where a rollout would have
    else:
        peer.wait(lambda: peer.rollout(res.rollout_id) is not None, "the rollout of the accepted goal")
    assert arm["proc"].poll() is None


def test_a_goal_the_controller_never_answers_is_canceled_by_its_id(model_file, tmp_path):
    """A controller whose reply to the goal is lost may be moving the arm: after controller_timeout the request
    answers controller_failed and the node cancels that goal by the id it sent it with."""
    from control_msgs.action import FollowJointTrajectory

    log = tmp_path / "policy_node.log"
    proc = start_node("policy_node", "-r", "__ns:=/mute", "-p", f"model_path:={model_file}",
                      "-p", "controller_action:=/mute/arm/follow_joint_trajectory",
                      "-p", "act_on_context:=off", "-p", "duration:=1.0", "-p", "max_duration:=20.0",
                      "-p", "controller_timeout:=1.0", "-p", "n_waypoints:=30", log=log)
    peer = ActPeer("/mute")
    silent = SilentActionServer(FollowJointTrajectory, "/mute/arm/follow_joint_trajectory")
    timer = peer.node.create_timer(0.05, lambda: peer.publish_joint_state(PANDA_ARM_JOINTS, PANDA_HOME,
                                                                          np.zeros(len(PANDA_HOME))))
    try:
        rosutil.wait_up(peer, peer.client.server_is_ready, "the policy node", {log: proc})
        peer.handshake(SOUP)
        peer.wait(lambda: peer.act(SOUP, execute=True)[1].reason != "no_joint_state", "the arm's joint states")
        status, res, _, _ = peer.act(SOUP, execute=True)
        assert not res.acted and res.reason == "controller_failed" and "controller_timeout" in res.message, res
        assert status == GoalStatus.STATUS_ABORTED and silent.goal_ids
        sent = list(silent.goal_ids)  # every goal the node sent, each unanswered: each is canceled by its id
        peer.wait(lambda: set(sent) <= set(silent.cancel_ids), "the cancel of every unanswered goal")
        assert len(set(sent)) == len(sent)  # every goal has its own id
        assert proc.poll() is None
    finally:
        peer.node.destroy_timer(timer)
        code = stop_node(proc)
        silent.close()
        peer.close()
    assert code == 0, log.read_text()


def test_bad_goal_contexts_and_modes(arm, arm_core):
    """NaN, short and wrongly named contexts, an unknown mode: each a clear reason, nothing sent or published; a
    sample-mode goal is the core's sample for its request index."""
    peer, fake = arm["peer"], arm["fake"]
    n_goals, n_roll = len(fake.goals), len(peer.rollouts)
    cases = {"nan_context": dict(values=np.r_[SOUP[:2], np.nan, SOUP[3:]]),
             "wrong_length": dict(values=SOUP[:5], names=NAMES[:5]),
             "wrong_names": dict(values=SOUP, names=["a", *NAMES[1:]]),
             "bad_goal": dict(values=SOUP, mode="banana")}
    for reason, kw in cases.items():
        status, res, _, _ = peer.act(execute=True, **kw)
        assert not res.acted and res.reason == reason and status == GoalStatus.STATUS_ABORTED, (reason, res)
    stamp = peer.next_stamp()
    status, res, _, raw = peer.act(SOUP, mode="sample", stamp=stamp)  # plan only
    assert res.acted and res.rollout_id == ""
    peer.wait(lambda: answer_to(peer, stamp) is not None, "the plan's status")
    index = int(answer_to(peer, stamp)[2]["index"])
    sampler = Policy(arm_core.model, arm_core.robot, arm_core.settings.replace(mode="sample"))
    expected = sampler.act(SOUP, NAMES, index, current=JointState(PANDA_ARM_JOINTS, fake.q))
    assert_trajectory_equals(raw.trajectory, expected)
    assert len(fake.goals) == n_goals and len(peer.rollouts) == n_roll and not peer.traj


def test_deactivate_cancels_the_executing_goal(arm):
    """Deactivating the node ends the executing goal (canceled, its controller goal canceled), refuses goals until
    it is active again."""
    peer, fake = arm["peer"], arm["fake"]
    fake.mode = "hold"
    assert peer.set_params(controller_timeout=60.0) == [True]
    n_goals, canceled = len(fake.goals), fake.canceled
    try:
        handle, feedback = peer.send(SOUP, execute=True)
        peer.wait(lambda: len(fake.goals) > n_goals and any(f.stage == "executing" for f in feedback),
                  "the goal executing")
        assert peer.transition("deactivate") and peer.state() == "inactive"
        status, res, _ = peer.result(handle)
        assert status == GoalStatus.STATUS_ABORTED and res.reason == "canceled", res
        assert "deactivated" in res.message and fake.canceled == canceled + 1
        refused, _ = peer.send(SOUP)
        assert not refused.accepted
    finally:
        fake.mode = "succeed"
        assert peer.transition("activate") and peer.state() == "active"
        assert peer.set_params(controller_timeout=1.5) == [True]
    _, res, _, _ = peer.act(SOUP, execute=True)
    assert res.acted, res


def test_act_on_the_simulated_arm(model_file, tmp_path):
    """The real executor_sim_node as the controller (both in /sim, the action at its default absolute name): an
    executing goal is carried out, the trajectory starts where joint_states says the arm is, and the arm's reward
    for the rollout id arrives."""

    sim = start_node("executor_sim_node", "-r", "__ns:=/sim", "--params-file", str(CONFIG / "robot.yaml"),
                     "--params-file", str(CONFIG / "executor_sim.yaml"), log=tmp_path / "executor.log")
    pol = start_node("policy_node", "-r", "__ns:=/sim", "--params-file", str(CONFIG / "robot.yaml"),
                     "-p", f"model_path:={model_file}", "-p", "act_on_context:=off",
                     "-p", "controller_action:=/panda_arm_controller/follow_joint_trajectory",
                     "-p", "duration:=1.0", "-p", "max_duration:=20.0", "-p", "n_waypoints:=30",
                     log=tmp_path / "policy.log")
    peer = ActPeer("/sim")
    rewards: list = []
    truth = peer.node.create_publisher(context_conv.Context, "/sim/sim/context_truth", LATCHED)
    peer.node.create_subscription(learning_conv.Reward, "/sim/drgmm/reward", rewards.append, RELIABLE)
    states: list = []
    from sensor_msgs.msg import JointState as JointStateMsg

    peer.node.create_subscription(JointStateMsg, "/sim/joint_states", states.append, 10)
    from rclpy.action import ActionClient

    arm_client = ActionClient(peer.node, trajectory_conv.FollowJointTrajectory,
                              "/panda_arm_controller/follow_joint_trajectory")
    try:
        truth.publish(context_conv.context_to_msg(Context(SOUP, tuple(NAMES))))
        peer.wait(lambda: peer.client.server_is_ready() and arm_client.server_is_ready() and states
                  or sim.poll() is not None or pol.poll() is not None, "the simulated arm and the policy")
        assert sim.poll() is None and pol.poll() is None, (tmp_path / "executor.log").read_text()

        def plans_from_the_arm() -> bool:  # a plan-only goal starts at the arm's state once the policy has it
            res = peer.act(SOUP)[1]
            return res.acted and np.allclose(res.trajectory.positions[0], PANDA_HOME, atol=1e-9)
        peer.wait(plans_from_the_arm, "the policy planning from the arm's joint_states")
        for _ in range(2):  # the second starts where the first ended
            now = time.time()
            peer.wait(lambda: rosutil.stamped_after(states, now) is not None, "a joint state of the arm from now")
            state = rosutil.stamped_after(states, now)
            q = np.array([state.position[state.name.index(j)] for j in PANDA_ARM_JOINTS])
            status, res, feedback, raw = peer.act(SOUP, execute=True)
            assert res.acted and status == GoalStatus.STATUS_SUCCEEDED and res.controller_error_code == 0, res
            np.testing.assert_allclose(res.trajectory.positions[0], q, atol=1e-9)
            assert feedback[-1].stage == "executing" and feedback[-1].progress == 1.0
            peer.wait(lambda: any(r.rollout_id == res.rollout_id for r in rewards), "the arm's reward")
    finally:
        codes = [stop_node(pol), stop_node(sim)]
        peer.close()
    assert codes == [0, 0]


# ============================================================================ safe motion: tolerances, the topic's gate
def send_context(peer: ActPeer, values, stamp: float) -> float:
    """Publish a context stamped ``stamp`` (s); returns the stamp as the node reads it (the message's)."""
    msg = context_conv.context_to_msg(Context(np.asarray(values, float), tuple(NAMES), stamp))
    peer.ctx_pub.publish(msg)
    return time_conv.time_from_msg(msg.header.stamp)


def answer_to(peer: ActPeer, stamp: float) -> tuple[str, str, dict] | None:
    """(level, message, values) of the node's request status for the context message stamped ``stamp``."""
    return next(((level, text, v) for _, level, text, v in peer.status if v.get("event") in ("action", "no_action")
                 and v.get("context_stamp") and float(v["context_stamp"]) == stamp), None)


def sent_trajectory(peer: ActPeer, rollout_id: str, n_before: int | None = None) -> JointTrajectory:
    """The trajectory a request sent on the trajectory topic, found by its rollout (id ``rollout_id``, from the
    request's status; a rollout carries the trajectory sent): the one received equal to the rollout's; with
    ``n_before`` (the trajectories received before the request), the only one received after those."""
    assert rollout_id, "the request sent nothing"
    peer.wait(lambda: peer.rollout(rollout_id) is not None, f"rollout {rollout_id}")
    points = [list(p.positions) for p in peer.rollout(rollout_id).trajectory.points]
    peer.wait(lambda: any([list(p.positions) for p in t.points] == points for t in peer.traj[n_before or 0:]),
              "the trajectory of the rollout")
    if n_before is None:
        return next(t for t in peer.traj if [list(p.positions) for p in t.points] == points)
    (sent,) = peer.traj[n_before:]  # once, and nothing else
    return sent


def sim_nodes(ns: str, logs: Path, model_file: str, policy_args=(), executor_args=()):
    """executor_sim_node and policy_node in ``ns`` (robot.yaml, the simulated arm's action in ``ns``)."""
    action = f"{ns}/panda_arm_controller/follow_joint_trajectory"
    sim = start_node("executor_sim_node", "-r", f"__ns:={ns}", "--params-file", str(CONFIG / "robot.yaml"),
                     "--params-file", str(CONFIG / "executor_sim.yaml"), "-p", f"controller_action:={action}",
                     *executor_args, log=logs / "executor.log")
    pol = start_node("policy_node", "-r", f"__ns:={ns}", "--params-file", str(CONFIG / "robot.yaml"),
                     "-p", f"model_path:={model_file}", "-p", "duration:=1.0", "-p", "max_duration:=20.0",
                     "-p", "n_waypoints:=30", *policy_args, log=logs / "policy.log")
    return sim, pol, action


def wait_planning_from_the_arm(peer: ActPeer, procs, logs: Path) -> None:
    """Until a plan-only goal starts at the simulated arm's home: the policy has the arm's joint states."""
    def ready() -> bool:
        if not peer.client.server_is_ready():
            return False
        res = peer.act(SOUP)[1]  # and its feedback came: every later goal's will (ActPeer.act)
        return res.acted and np.allclose(res.trajectory.positions[0], PANDA_HOME, atol=1e-9) and peer.feedback_seen
    sim, pol = procs
    rosutil.wait_up(peer, ready, "the policy planning from the arm's joint_states",
                    {logs / "executor.log": sim, logs / "policy.log": pol})


@pytest.fixture(scope="module")
def slow_arm(model_file, tmp_path_factory):
    """The simulated arm in /slow with every joint bounded to 0.15 rad/s (slower than the policy's motions: its
    joints fall behind), and a policy executing through its action (act_on_context off)."""
    logs = tmp_path_factory.mktemp("slow_arm")
    sim, pol, action = sim_nodes("/slow", logs, model_file,
                                 ("-p", "act_on_context:=off", "-p", "controller_action:=/slow/panda_arm_controller/"
                                  "follow_joint_trajectory"),
                                 ("-p", f"max_joint_velocity:={[0.15] * len(PANDA_ARM_JOINTS)}",))
    peer = ActPeer("/slow")
    try:
        wait_planning_from_the_arm(peer, (sim, pol), logs)
        yield {"peer": peer, "procs": (sim, pol), "logs": logs}
    finally:
        codes = [stop_node(pol), stop_node(sim)]
        peer.close()
    assert codes == [0, 0], rosutil.node_report({logs / "policy.log": pol, logs / "executor.log": sim})


def test_a_path_tolerance_violated_on_the_simulated_arm_is_controller_failed_with_its_code(slow_arm):
    """path_tolerance.position 0.01 rad: the slow joints leave it while moving; the simulated controller aborts
    with PATH_TOLERANCE_VIOLATED and Jazzy's string, and the policy answers controller_failed with both."""
    peer = slow_arm["peer"]
    assert peer.set_params(**{"path_tolerance.position": 0.01}) == [True]
    try:
        status, res, _, _ = peer.act(SOUP, execute=True)
    finally:
        assert peer.set_params(**{"path_tolerance.position": 0.05}) == [True]
    assert status == GoalStatus.STATUS_ABORTED and not res.acted and res.reason == "controller_failed", res
    assert res.controller_error_code == -4 and res.controller_error_string == "Aborted due to path tolerance " \
        "violation", res
    assert "aborted the motion with error code -4" in res.message and res.rollout_id
    assert all(p.poll() is None for p in slow_arm["procs"])


def test_goal_tolerances_on_the_simulated_arm_abort_late_arrivals_unless_unbounded(slow_arm):
    """No path bound (-1): the slow joints end their motion behind the last point; with goal_time_tolerance 0.05 s
    the controller aborts GOAL_TOLERANCE_VIOLATED (controller_failed); with -1 (no bound) it waits until they
    arrive and the goal succeeds (acted), the arm within goal_tolerance.position of the last point."""
    peer = slow_arm["peer"]
    from sensor_msgs.msg import JointState as JointStateMsg

    states: list = []
    peer.node.create_subscription(JointStateMsg, "/slow/joint_states", states.append, 10)
    assert peer.set_params(**{"path_tolerance.position": -1.0, "goal_time_tolerance": 0.05}) == [True, True]
    try:
        status, res, _, _ = peer.act(SOUP, execute=True)
        assert status == GoalStatus.STATUS_ABORTED and res.reason == "controller_failed", res
        assert res.controller_error_code == -5, res
        assert res.controller_error_string.startswith("Aborted due to goal_time_tolerance exceeding by "), res
        assert peer.set_params(goal_time_tolerance=-1.0) == [True]
        status, res, _, _ = peer.act(SOUP, execute=True)
        assert status == GoalStatus.STATUS_SUCCEEDED and res.acted and res.controller_error_code == 0, res
        assert res.controller_error_string == "Goal successfully reached!"
        done = time.time()
        peer.wait(lambda: rosutil.stamped_after(states, done) is not None, "a joint state after the success")
        state = rosutil.stamped_after(states, done)
        q = [state.position[state.name.index(j)] for j in PANDA_ARM_JOINTS]
        np.testing.assert_allclose(q, res.trajectory.positions[-1], atol=0.01)
    finally:
        assert peer.set_params(**{"path_tolerance.position": 0.05, "goal_time_tolerance": 1.0}) == [True, True]


@pytest.fixture(scope="module")
def topic_arm(model_file, tmp_path_factory):
    """The simulated arm in /topic and a policy publishing on its trajectory topic (controller_action "") with
    act_on_context execute: each context message moves the arm."""
    from sensor_msgs.msg import JointState as JointStateMsg

    logs = tmp_path_factory.mktemp("topic_arm")
    peer = ActPeer("/topic")  # first: its latched statuses get the nodes' matched events whenever they come
    states: list = []
    peer.node.create_subscription(JointStateMsg, "/topic/joint_states", states.append, 10)
    matched: list = []
    rosutil.subscribe_statuses(peer.node, matched, latched=True)
    sim, pol, _ = sim_nodes("/topic", logs, model_file, ("-p", "act_on_context:=execute"))

    def delivered() -> bool:  # a trajectory the policy publishes now reaches the arm (and this peer)
        # both sides of DDS matching: the policy's writer has the arm's and this peer's readers, the arm's reader
        # has the policy's writer (a reader that matches its writer later drops what was sent before)
        return (int(rosutil.last_status_value(matched, "/topic/policy_node", "trajectory_topic_matched",
                                              "subscribers") or 0) >= 2
                and int(rosutil.last_status_value(matched, "/topic/executor_sim_node", "trajectory_topic_matched",
                                                 "publishers") or 0) >= 1)
    try:
        wait_planning_from_the_arm(peer, (sim, pol), logs)
        peer.wait(lambda: all(s.get_publisher_count() > 0 for s in peer.subs), "the policy's publishers")
        rosutil.wait_up(peer, delivered, "the trajectory topic matched on both sides",
                        {logs / "executor.log": sim, logs / "policy.log": pol})
        yield {"peer": peer, "procs": (sim, pol), "states": states, "logs": logs}
    finally:
        codes = [stop_node(pol), stop_node(sim)]
        peer.close()
    assert codes == [0, 0], rosutil.node_report({logs / "policy.log": pol, logs / "executor.log": sim})


def test_on_the_trajectory_topic_a_context_holds_the_gate_until_the_arm_is_at_rest_at_the_end(topic_arm):
    """Two contexts back to back: the first moves the arm; the second, during that motion, is answered busy and
    sends nothing. The first is answered only after its duration, the arm at rest at the trajectory's last point;
    a third context then moves the arm again, from there."""
    peer, states, logs = topic_arm["peer"], topic_arm["states"], topic_arm["logs"]
    sim, pol = topic_arm["procs"]
    with rosutil.reporting({logs / "executor.log": sim, logs / "policy.log": pol}, peer.node):
        gate_held_until_rest(peer, states)
    assert all(p.poll() is None for p in topic_arm["procs"])


def gate_held_until_rest(peer: ActPeer, states: list) -> None:
    """The body of the test above, its failures carrying the nodes' log tails."""
    n_traj = len(peer.traj)
    t0 = time.monotonic()
    s1 = send_context(peer, SOUP, time.time())
    s2 = send_context(peer, SOUP, time.time() + 1.0)
    peer.wait(lambda: answer_to(peer, s2) is not None, "the answer to the context sent during the motion")
    level, text, v = answer_to(peer, s2)
    assert (level, v["reason"]) == ("warn", "busy") and answer_to(peer, s1) is None, (text, answer_to(peer, s1))
    peer.wait(lambda: answer_to(peer, s1) is not None, "the end of the first motion")
    ended, answered = time.monotonic(), time.time()  # (joint states are stamped by the wall clock)
    level, text, v = answer_to(peer, s1)
    assert level == "ok" and v["executed"] == "True" and v["rollout_id"], text
    assert "the arm at rest at its end" in text, text
    assert ended - t0 >= float(v["duration"])  # not before the motion's duration
    first = sent_trajectory(peer, v["rollout_id"], n_traj)
    assert len(peer.traj) == n_traj + 1  # nothing for the busy one (answered before the first motion ended)
    end = [p.positions for p in first.points][-1]
    peer.wait(lambda: rosutil.stamped_after(states, answered) is not None, "a joint state after the answer")
    state = rosutil.stamped_after(states, answered)
    q = [state.position[state.name.index(j)] for j in PANDA_ARM_JOINTS]
    np.testing.assert_allclose(q, end, atol=0.01)  # rest_position_tolerance
    s3 = send_context(peer, SOUP, time.time() + 2.0)
    peer.wait(lambda: answer_to(peer, s3) is not None, "the third context's motion")
    level, text, v = answer_to(peer, s3)
    assert level == "ok" and v["executed"] == "True", text
    third = sent_trajectory(peer, v["rollout_id"], n_traj + 1)
    np.testing.assert_allclose(third.points[0].positions, end, atol=0.01)  # from where the arm was


def test_on_the_trajectory_topic_with_no_subscriber_nothing_is_sent_and_the_status_says_who_listens(model_file,
                                                                                                    tmp_path):
    """A policy on the trajectory topic: an executing goal while nobody subscribes to the topic is answered
    controller_unavailable and publishes nothing (a trajectory sent to nobody would not move the arm); each change in
    the topic's subscribers is a status (WARN at none); with a subscriber the goal executes."""
    ns = "/nobody"
    log = tmp_path / "policy_node.log"
    peer = ActPeer(ns, watch_trajectory=False)
    matched: list = []
    subscribe_statuses(peer.node, matched, f"{ns}/policy_node", latched=True)
    proc = start_node("policy_node", "-r", f"__ns:={ns}", "-p", f"model_path:={model_file}",
                      "-p", "act_on_context:=off", "-p", "duration:=0.3", "-p", "n_waypoints:=10", log=log)

    def subscribers() -> int | None:
        n = rosutil.last_status_value(matched, f"{ns}/policy_node", "trajectory_topic_matched", "subscribers")
        return None if n is None else int(n)
    arm = {"q": list(PANDA_HOME)}  # the fake arm: at home, at a trajectory's last point once it got one
    peer.node.create_timer(0.05, lambda: peer.publish_joint_state(PANDA_ARM_JOINTS, arm["q"],
                                                                  np.zeros(len(PANDA_ARM_JOINTS))))
    got: list = []

    def on_trajectory(msg) -> None:
        got.append(msg)
        arm["q"] = list(msg.points[-1].positions)
    try:
        with rosutil.reporting({log: proc}, peer.node):
            rosutil.wait_up(peer, peer.client.server_is_ready, "the policy node", {log: proc})
            # (nothing is sent while nobody listens: asking again until the arm's states came is harmless)
            peer.wait(lambda: peer.act(SOUP, execute=True)[1].reason != "no_joint_state", "the arm's joint states")
            _, res, _, _ = peer.act(SOUP, execute=True)
            assert (res.acted, res.reason) == (False, "controller_unavailable"), res
            assert f"no subscriber on {ns}/drgmm/joint_trajectory" in res.message and res.rollout_id == "", res
            assert not peer.rollouts
            sub = peer.node.create_subscription(JointTrajectory, f"{ns}/drgmm/joint_trajectory", on_trajectory,
                                                RELIABLE)
            peer.wait(lambda: subscribers() == 1 and sub.get_publisher_count() == 1, "the policy's writer matched")
            _, res, _, _ = peer.act(SOUP, execute=True)
            assert res.acted and res.rollout_id, res
            peer.wait(lambda: len(got) == 1 and peer.rollout(res.rollout_id) is not None, "the trajectory sent")
            assert [list(p.positions) for p in got[0].points] == [
                list(p.positions) for p in peer.rollout(res.rollout_id).trajectory.points]
            peer.node.destroy_subscription(sub)
            peer.wait(lambda: subscribers() == 0, "the status that nobody listens any more")
            level = next(lv for n, lv, _, v in reversed(matched) if v.get("event") == "trajectory_topic_matched")
            assert level == "warn"
        assert proc.poll() is None
    finally:
        stop_node(proc)
        peer.close()


def test_on_the_trajectory_topic_executing_needs_a_fresh_joint_state_once_the_arm_published_them(model_file,
                                                                                                 tmp_path):
    """A policy on the trajectory topic with act_on_context execute and no arm: a context executes without joint
    states while it has seen none (it ends after its duration); once a state of every joint came, a stale one
    answers no_joint_state; fresh ones are the start of the trajectory, and the motion ends when the arm rests at
    its last point (at rest elsewhere: controller_failed)."""
    from sensor_msgs.msg import JointState as JointStateMsg

    ns = "/fresh"
    log = tmp_path / "policy_node.log"
    proc = start_node("policy_node", "-r", f"__ns:={ns}", "-p", f"model_path:={model_file}",
                      "-p", "act_on_context:=execute", "-p", "duration:=0.3", "-p", "max_duration:=20.0",
                      "-p", "n_waypoints:=10", "-p", "controller_wait:=0.2", "-p", "controller_timeout:=1.0", log=log)
    peer = ActPeer(ns)
    arm = {"q": None}  # the fake arm: where it is (None: it publishes nothing)

    def on_trajectory(msg) -> None:  # once asked to follow, it is at the last point at once
        if arm.get("follow"):
            arm["q"] = list(msg.points[-1].positions)
    peer.node.create_subscription(JointTrajectory, f"{ns}/drgmm/joint_trajectory", on_trajectory, RELIABLE)
    timer = peer.node.create_timer(0.05, lambda: arm["q"] is not None and peer.publish_joint_state(
        PANDA_ARM_JOINTS, arm["q"], np.zeros(len(PANDA_ARM_JOINTS))))
    stamp = [time.time()]

    def answer(values=SOUP) -> tuple[str, str, dict]:
        stamp[0] += 1.0
        s = send_context(peer, values, stamp[0])
        peer.wait(lambda: answer_to(peer, s) is not None or proc.poll() is not None, "the context's answer")
        assert proc.poll() is None, log.read_text()
        return answer_to(peer, s)
    try:
        peer.wait(lambda: peer.ctx_pub.get_subscription_count() > 0 and peer.subs[2].get_publisher_count() > 0
                  and proc.poll() is None, "the policy node")
        peer.handshake()  # a plan-only goal without a context: answered no_context, on the status topic too
        peer.wait(lambda: statuses_since(peer, 0, "no_action"), "the node's status reaching this peer")
        level, text, v = answer()
        assert level == "ok" and v["executed"] == "True" and "no joint states of the arm" in text, text
        old = JointStateMsg(name=list(PANDA_ARM_JOINTS), position=[float(q) for q in PANDA_HOME])
        old.header.stamp = time_conv.time_to_msg(time.time() - 30.0)

        def stale_refused() -> bool:
            peer.js_pub.publish(old)
            level, text, v = answer()
            return v.get("reason") == "no_joint_state"
        peer.wait(stale_refused, "the stale joint state's refusal")
        assert "s old (max_joint_state_age 0.5 s)" in answer()[1]
        arm["q"] = [float(q) for q in PANDA_HOME]  # fresh states, the arm does not move
        seen: list[dict] = []

        def fresh_state_used() -> bool:
            seen.append(answer()[2])
            return seen[-1].get("reason") != "no_joint_state"
        peer.wait(fresh_state_used, "a fresh joint state")
        sent_trajectory(peer, seen[-1]["rollout_id"])  # that request's trajectory has come: none is on its way
        n_traj = len(peer.traj)
        level, text, v = answer()
        assert v.get("reason") == "controller_failed" and "came to rest" in text, text
        sent = sent_trajectory(peer, v["rollout_id"], n_traj)  # once
        np.testing.assert_allclose(sent.points[0].positions, PANDA_HOME, atol=1e-9)  # from the arm
        arm["follow"] = True  # now the arm goes where it is sent
        level, text, v = answer()
        assert level == "ok" and "the arm at rest at its end" in text, text
    finally:
        peer.node.destroy_timer(timer)
        code = stop_node(proc)
        peer.close()
    assert code == 0, log.read_text()


@pytest.fixture(scope="module")
def managed(model_file, tmp_path_factory):
    """A policy node in /lc with autostart false (driven through the lifecycle services), act_on_context off, a
    controller action nobody serves, the robot from a robot_description parameter (urdf_path names no file), and
    its peer."""
    import yaml

    from drgmm_core.robot.kinematics import panda_urdf_path

    tmp = tmp_path_factory.mktemp("policy_lc")
    log = tmp / "policy_node.log"
    params = tmp / "robot_description.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "robot_description": panda_urdf_path().read_text(), "urdf_path": "/no/such/robot.urdf"}}}))
    proc = start_node("policy_node", "-r", "__ns:=/lc", "--params-file", str(params),
                      "-p", f"model_path:={model_file}", "-p", "autostart:=false",
                      "-p", "act_on_context:=off", "-p", "controller_action:=/lc/nobody/follow_joint_trajectory",
                      "-p", "controller_wait:=0.3", "-p", "max_context_age:=30.0", log=log)
    peer = ActPeer("/lc")
    try:
        yield {"proc": proc, "peer": peer, "log": log}
    finally:
        code = stop_node(proc)
        peer.close()
    assert code == 0


def test_lifecycle_sequence_and_requests_without_an_arm(managed, core):
    """unconfigured -> configure -> inactive (goals rejected) -> activate -> active: no_context, a context from
    the topic acts for a goal without values, a stale one does not, no_joint_state (none, missing joints, NaN),
    controller_unavailable, reload_model; deactivate (goals rejected), cleanup, shutdown; the process stays up."""
    peer, proc = managed["peer"], managed["proc"]
    assert peer.state() == "unconfigured"
    assert peer.transition("configure") and peer.state() == "inactive"
    handle, _ = peer.send(SOUP)
    assert not handle.accepted  # inactive: goals are refused
    assert peer.transition("activate") and peer.state() == "active"
    _, res, _, _ = peer.act()
    assert res.reason == "no_context"
    peer.wait(lambda: peer.ctx_pub.get_subscription_count() > 0, "the context subscription")
    n_status = len(peer.status)
    peer.ctx_pub.publish(context_conv.context_to_msg(Context(SOUP, tuple(NAMES))))  # act_on_context off: stored only

    peer.wait(lambda: peer.act()[1].acted, "a goal acting on the latest context")  # once it has arrived
    _, res, _, raw = peer.act()
    assert res.acted and res.rollout_id == ""
    assert_trajectory_equals(raw.trajectory, core.act(SOUP, NAMES))
    assert not statuses_since(peer, n_status, "no_action") or all(
        v["reason"] == "no_context" for v in statuses_since(peer, n_status, "no_action"))
    old = context_conv.context_to_msg(Context(SOUP, tuple(NAMES), stamp=time.time() - 300.0))
    peer.ctx_pub.publish(old)
    peer.wait(lambda: peer.act()[1].reason == "stale_context", "the stale context's answer")
    _, res, _, _ = peer.act(SOUP, stamp=time.time() - 300.0)  # a goal's own context is used as given
    assert res.acted
    # executing needs the arm's state
    _, res, _, _ = peer.act(SOUP, execute=True)
    assert res.reason == "no_joint_state" and "panda_joint1" in res.message
    peer.wait(lambda: peer.js_pub.get_subscription_count() > 0, "the joint_states subscription")

    def after_state(names, positions):  # a state just sent, then an executing goal (states age in 0.5 s)
        peer.publish_joint_state(names, positions)
        return peer.act(SOUP, execute=True)[1]
    partial = (PANDA_ARM_JOINTS[:3], PANDA_HOME[:3])
    peer.wait(lambda: "panda_joint1" not in after_state(*partial).message, "the partial joint state")
    res = after_state(*partial)
    assert res.reason == "no_joint_state" and "panda_joint4" in res.message
    nan = (PANDA_ARM_JOINTS, [np.nan, *PANDA_HOME[1:]])
    peer.wait(lambda: "NaN" in after_state(*nan).message, "the refused NaN state's reason")
    assert after_state(*nan).reason == "no_joint_state"
    peer.wait(lambda: after_state(PANDA_ARM_JOINTS, PANDA_HOME).reason == "controller_unavailable", "no controller")
    assert not peer.rollouts and not peer.traj  # nothing published for any refused goal
    from std_srvs.srv import Trigger

    answer = peer.call(peer.reload, Trigger.Request(), resend_every=5.0)  # reloading the same file is idempotent
    assert answer.success and "model v0 loaded" in answer.message, answer.message
    assert peer.transition("deactivate") and peer.state() == "inactive"
    handle, _ = peer.send(SOUP)
    assert not handle.accepted
    assert peer.transition("cleanup") and peer.state() == "unconfigured"
    assert peer.transition("shutdown") and peer.state() == "finalized"
    assert proc.poll() is None


def test_sigint_cancels_the_goal_the_arm_executes_and_the_node_exits_cleanly(model_file, tmp_path):
    """Ctrl-C on a policy whose goal the controller is executing: the controller's goal is canceled (the arm
    stops: it does not run on after its commander left), the Act goal ends with reason canceled, exit code 0."""
    ns = "/arm_sigint"
    log = tmp_path / "policy_node.log"
    proc = start_node("policy_node", "-r", f"__ns:={ns}", "-p", f"model_path:={model_file}",
                      "-p", f"controller_action:={ns}/fake_controller/follow_joint_trajectory",
                      "-p", "act_on_context:=off", "-p", "duration:=1.0", "-p", "max_duration:=20.0",
                      "-p", "controller_timeout:=5.0", "-p", "n_waypoints:=30", log=log)
    peer = ActPeer(ns)
    fake = FakeController(peer, f"{ns}/fake_controller/follow_joint_trajectory", PANDA_ARM_JOINTS, PANDA_HOME)
    try:
        rosutil.wait_up(peer, peer.client.server_is_ready, "the policy node", {log: proc})
        peer.handshake(SOUP)  # a fresh clone's run once lost the reply to the first executing goal
        fake.mode = "reject"
        peer.wait(lambda: peer.act(SOUP, execute=True)[1].reason != "no_joint_state", "the arm's joint states")
        fake.mode = "hold"
        handle, feedback = peer.send(SOUP, execute=True)
        assert handle.accepted
        peer.wait(lambda: fake.goals and any(f.stage == "executing" for f in feedback), "the goal executing")
        proc.send_signal(signal.SIGINT)
        status, res, _ = peer.result(handle)
        assert not res.acted and res.reason == "canceled" and "shutting down" in res.message, (res, log.read_text())
        assert "may still be executing" not in res.controller_error_string, res  # the controller ended it
        assert status == GoalStatus.STATUS_ABORTED  # the client did not cancel it: the node ended it
        assert fake.canceled == 1, log.read_text()
        peer.wait(lambda: proc.poll() is not None, "the node's exit")
        assert proc.returncode == 0, log.read_text()
        assert "canceling the controller goal being executed" in log.read_text()
    finally:
        stop_node(proc)
        peer.close()
