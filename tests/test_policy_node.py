"""policy_node as its own process over DDS (loopback, this run's domain): bag replay against the core, the bad-input
matrix, model reloads, start-up failures.

The contexts come from a rosbag2 bag (sqlite3) written here with ``rosbags`` and replayed by publishing its raw CDR
records as they are (what ``ros2 bag play`` does). The expected trajectories are drgmm_core.robot.policy's for the same
contexts, model, robot and settings (and, in sample mode, the same request index, which the node reports in its
status). Conditions are waited on with deadlines (rosutil.wait_for), never fixed sleeps.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rosutil import DEADLINE, ros_env, start_node, stop_node, subscribe_statuses, wait_for  # noqa: I001  (before rclpy)

import rclpy  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from drgmm_core.experiments import feeding as F  # noqa: E402

from drgmm_core.tasks import feeding as W  # noqa: E402
from drgmm_core.model import DrGmmModel  # noqa: E402
from drgmm_core.robot.kinematics import PANDA_ARM_JOINTS, build_robot  # noqa: E402
from drgmm_core.robot.policy import Policy, PolicySettings  # noqa: E402
from drgmm_core.tasks.feeding import feeding_robot  # noqa: E402
from drgmm_core.robot.learner import UpdateResult  # noqa: E402
from drgmm_ros import conversions as conv  # noqa: E402
from drgmm_ros.policy_node import default_model_path  # noqa: E402
from test_policy_core import feeding_model_file  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

NAMES = list(W.CONTEXT_NAMES)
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
    publishers of contexts and model announcements, and every trajectory, rollout and status it receives."""

    def __init__(self, node, prefix: str = "/drgmm", name: str = "/policy_node") -> None:
        self.node = node
        self.traj: list[JointTrajectory] = []
        self.rollouts: list = []
        self.status: list[tuple[str, str, str, dict]] = []
        self.ctx_pub = node.create_publisher(conv.Context, f"{prefix}/context", RELIABLE)
        self.model_pub = node.create_publisher(conv.ModelUpdate, f"{prefix}/model", LATCHED)
        self.subs = [
            node.create_subscription(JointTrajectory, f"{prefix}/joint_trajectory", self.traj.append, RELIABLE),
            node.create_subscription(conv.Rollout, f"{prefix}/rollout", self.rollouts.append, RELIABLE),
            subscribe_statuses(node, self.status, name),
        ]

    def spin(self) -> None:
        rclpy.spin_once(self.node, timeout_sec=0.02)

    def connected(self) -> bool:
        return self.ctx_pub.get_subscription_count() > 0 and self.model_pub.get_subscription_count() > 0 and all(
            s.get_publisher_count() > 0 for s in self.subs)

    def requests(self, first: int = 0) -> dict[int, tuple[str, dict]]:
        """index -> (level, values) of the request statuses with index >= first."""
        out = {}
        for _, level, _, v in self.status:
            if v.get("event") in ("action", "no_action") and int(v["index"]) >= first:
                out[int(v["index"])] = (level, v)
        return out

    def events(self, event: str) -> list[tuple[str, str, dict]]:
        return [(lv, msg, v) for _, lv, msg, v in self.status if v.get("event") == event]

    def next_index(self) -> int:
        """The index the node gives the next context (it counts every context message it received)."""
        r = self.requests()
        return max(r) + 1 if r else 0

    def send(self, values, names=NAMES) -> None:
        self.ctx_pub.publish(conv.context_to_msg(np.asarray(values, float), names))

    def wait_requests(self, first: int, n: int, what: str = "request statuses") -> dict[int, tuple[str, dict]]:
        wait_for(lambda: len(self.requests(first)) >= n, spin=self.spin, what=what)
        return self.requests(first)

    def handshake(self, context, acts: bool = True) -> None:
        """Make sure the node's writers know our readers: its first messages can be lost while only our side has
        matched (a VOLATILE writer sends to the readers it knows). Resend ``context`` until its answer (status, and
        trajectory and rollout when it ``acts``) arrives, then send one more and wait for all of its messages:
        what was published before it has then arrived, or never will."""
        sent = 0

        def answered() -> bool:
            return bool(self.requests()) and (not acts or (bool(self.traj) and bool(self.rollouts)))

        while not answered():
            self.send(context)  # our writer has matched the node's reader: this is delivered, in order
            sent += 1
            try:
                wait_for(answered, timeout=1.0, spin=self.spin)
            except AssertionError:
                assert sent < DEADLINE, "the policy node does not answer"
        self.send(context)
        wait_for(lambda: sent in self.requests(), spin=self.spin, what="the handshake's last answer")
        if acts:
            rid = self.requests()[sent][1]["rollout_id"]
            wait_for(lambda: any(r.id == rid for r in self.rollouts) and self.traj[-1] == next(
                r for r in self.rollouts if r.id == rid).trajectory, spin=self.spin, what="its trajectory")


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    node = rclpy.create_node(f"policy_node_test_{os.getpid()}")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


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
        context = W.Scene((0.5, -0.15), (0.45, 0.15), (0.8, 0.0)).context("soup")
        probes["main"].handshake(context)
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
    return bags.write_bag(path, [("/drgmm/context", conv.context_to_msg(values, names), t0 + i * 100_000_000)
                                 for i, (values, names) in enumerate(items)], storage="sqlite3")


def read_bag(path: Path) -> list[tuple[bytes, np.ndarray, list[str]]]:
    from drgmm_ros import bags

    out = []
    for m in bags.iter_raw(path):
        c = conv.context_from_msg(bags.deserialize(m.data, m.msgtype), check=False)
        out.append((m.data, c.values, list(c.names)))
    return out


# ============================================================================ helpers
def assert_trajectory_equals(msg: JointTrajectory, a) -> None:
    tr = conv.trajectory_from_msg(msg)
    assert list(tr.joint_names) == list(a.joint_names)
    np.testing.assert_allclose(tr.positions, a.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.velocities, a.velocities, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.times, a.times, rtol=0, atol=1e-9)


def assert_rollout_equals(r, a, rollout_id: str) -> None:
    d = conv.rollout_from_msg(r)
    assert d.id == rollout_id
    np.testing.assert_array_equal(d.context, a.context)
    assert list(d.context_names) == list(NAMES)
    assert d.component == a.component and d.model_version == a.model_version
    np.testing.assert_allclose(d.responsibilities, a.responsibilities, rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.latent, a.latent, rtol=0, atol=1e-12)
    assert_trajectory_equals(r.trajectory, a)


def check_actions(probe: Probe, first: int, expected: dict[int, object], n_traj: int) -> None:
    """The node's answers to requests first.. equal ``expected`` (index -> core result): actions published with
    equal trajectories and rollouts, in order, after the ``n_traj`` trajectories received before; no actions with
    the same reason and nothing published."""
    got = probe.requests(first)
    assert sorted(got) == sorted(expected)
    acts = [i for i in sorted(expected) if expected[i].ok]
    ids = [got[i][1].get("rollout_id") for i in acts]
    assert len(set(ids)) == len(acts)  # unique ids
    wait_for(lambda: len(probe.traj) >= n_traj + len(acts) and set(ids) <= {r.id for r in probe.rollouts},
             spin=probe.spin, what="the trajectories and rollouts")
    assert len(probe.traj) == n_traj + len(acts)  # nothing for the no-action requests
    by_id = {r.id: r for r in probe.rollouts}
    order = [probe.rollouts.index(by_id[r]) for r in ids]
    assert order == sorted(order)
    for k, i in enumerate(acts):
        assert got[i][0] == "ok"
        assert_rollout_equals(by_id[ids[k]], expected[i], ids[k])
        assert_trajectory_equals(probe.traj[n_traj + k], expected[i])
    for i in sorted(expected):
        if not expected[i].ok:
            assert got[i][0] == "warn" and got[i][1]["reason"] == expected[i].reason, (i, got[i])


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
    first = probe.next_index()
    n_traj = len(probe.traj)
    pub = probe.ctx_pub
    for raw, _, _ in records:  # the bag's CDR bytes as recorded, back to back
        pub.publish(raw)
    probe.wait_requests(first, len(records), "an answer to every bag record")
    expected = {first + i: core.act(v, names, first + i) for i, (_, v, names) in enumerate(records)}
    reasons = [expected[i].reason for i in sorted(expected) if not expected[i].ok]
    assert reasons == ["nan_context", "wrong_length", "out_of_support"]
    check_actions(probe, first, expected, n_traj)
    assert nodes["main"].poll() is None


def test_sample_mode_and_runtime_parameters(nodes, probe, ros, model_file, contexts):
    assert set_params(ros, "policy_node", mode="sample", seed=5) == [True, True]
    try:
        # a bad run-time value is refused and changes nothing
        assert set_params(ros, "policy_node", mode="banana") == [False]
        assert set_params(ros, "policy_node", n_waypoints=1) == [False]
        assert set_params(ros, "policy_node", urdf_path="/other.urdf") == [False]  # read-only
        first, n_traj = probe.next_index(), len(probe.traj)
        for c in contexts[:4]:
            probe.send(c)
        probe.wait_requests(first, 4)
        sampler = Policy(DrGmmModel.load(model_file), feeding_robot(), PolicySettings(mode="sample", seed=5))
        expected = {first + i: sampler.act(c, NAMES, first + i) for i, c in enumerate(contexts[:4])}
        assert all(a.ok for a in expected.values())
        check_actions(probe, first, expected, n_traj)
    finally:
        assert set_params(ros, "policy_node", mode="mean", seed=0) == [True, True]
    assert nodes["main"].poll() is None


def test_published_times_strictly_increase_for_95_waypoints_over_12_s(nodes, probe, ros, contexts):
    """np.linspace(0, 12, 95) holds values a hair below a whole second (0.9999999999999999 s...): the message
    must carry them into the next second, or time_from_start goes back and a controller rejects the trajectory."""
    assert set_params(ros, "policy_node", duration=12.0, n_waypoints=95) == [True, True]
    try:
        n_traj = len(probe.traj)
        probe.send(contexts[0])
        wait_for(lambda: len(probe.traj) > n_traj, spin=probe.spin, what="the 95-point trajectory")
        msg = probe.traj[n_traj]
        t = [p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec for p in msg.points]
        assert len(t) == 95 and all(b > a for a, b in zip(t, t[1:]))
        assert t[-1] == 12_000_000_000
    finally:
        assert set_params(ros, "policy_node", duration=10.0, n_waypoints=100) == [True, True]


def test_bad_input_matrix(nodes, probe, core, contexts):
    """Every bad message: a warn status with its reason, nothing on the trajectory or rollout topics, a log
    line; the node then serves a good context."""
    s = contexts[0]
    n_traj, n_roll = len(probe.traj), len(probe.rollouts)
    first = probe.next_index()
    bad = {
        "nan_context": ([np.nan] * 7, NAMES),
        "wrong_length": (s[:3], NAMES[:3]),
        "empty_context": ([], []),
        "wrong_names": (s, NAMES[::-1]),
        "out_of_support": (np.r_[s[:4], 2.0, 1.5, s[6]], NAMES),  # the head 1 m behind its range
    }
    for values, names in bad.values():
        probe.send(values, names)
    probe.ctx_pub.publish(conv.Context(values=[float("inf")] * 7))
    probe.ctx_pub.publish(conv.Context(names=["a", "b"], values=[float(v) for v in s]))  # 2 names for 7 values
    probe.model_pub.publish(conv.ModelUpdate(version=3, path=""))  # an announcement without a path
    probe.send(s)  # and a good one after all that
    got = probe.wait_requests(first, len(bad) + 3)
    assert [got[first + i][1]["reason"] for i in range(len(bad) + 2)] == [*bad, "nan_context", "wrong_names"]
    assert all(got[first + i][0] == "warn" for i in range(len(bad) + 2))
    wait_for(lambda: probe.events("model_refused"), spin=probe.spin, what="the refused model announcement")
    i_good = first + len(bad) + 2
    assert got[i_good][0] == "ok"
    wait_for(lambda: len(probe.traj) > n_traj, spin=probe.spin, what="the good trajectory")
    assert len(probe.traj) == n_traj + 1 and len(probe.rollouts) == n_roll + 1  # only the good one
    assert_trajectory_equals(probe.traj[-1], core.act(s, NAMES, i_good))
    assert nodes["main"].poll() is None
    log = (nodes["logs"] / "policy_node.log").read_text()
    for reason in bad:
        assert f"({reason})" in log


def test_ik_unreachable_robot(nodes, contexts):
    p = nodes["probes"]["arm3"]
    first = p.next_index()
    p.send(contexts[0])
    p.send(contexts[1])
    got = p.wait_requests(first, 2)
    assert all(level == "warn" and v["reason"] == "ik_unreachable" for level, v in got.values()), got
    assert not p.traj and not p.rollouts
    assert nodes["arm3"].poll() is None
    log = (nodes["logs"] / "policy_unreach.log").read_text()
    assert "IK unreachable: waypoint" in log


def test_corrupt_model_announced_keeps_the_old_model(nodes, probe, core, contexts, tmp_path):
    bad = tmp_path / "model_v9.npz"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    n_refused = len(probe.events("model_refused"))
    for version, path in ((9, bad), (10, tmp_path / "missing.npz")):  # one at a time: a newer one would win
        probe.model_pub.publish(conv.model_update_to_msg(UpdateResult(version, path, 10, -1.0)))
        wait_for(lambda p=str(path): any(v["path"] == p for _, _, v in probe.events("model_refused")[n_refused:]),
                 spin=probe.spin, what=f"the refusal of {path.name}")
    # a request after both: still answered by the old model, and each announcement was refused once although
    # both of the node's subscriptions got it
    first, n_traj = probe.next_index(), len(probe.traj)
    probe.send(contexts[2])
    probe.wait_requests(first, 1)
    check_actions(probe, first, {first: core.act(contexts[2], NAMES, first)}, n_traj)
    refused = probe.events("model_refused")[n_refused:]
    assert sorted(v["path"] for _, _, v in refused) == sorted([str(bad), str(tmp_path / "missing.npz")])
    for level, text, _ in refused:
        assert level == "error" and "keeping model v0" in text
    assert int(probe.rollouts[-1].model_version) == 0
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
    path = tmp_path / "model_v1.npz"
    m1.save(path)
    cores = {0: core, 1: Policy(DrGmmModel.load(path), feeding_robot(), PolicySettings())}
    burst = np.vstack([contexts] * 3)  # 24 requests
    first, n_traj = probe.next_index(), len(probe.traj)
    n_loaded = len(probe.events("model_loaded"))
    for i, c in enumerate(burst):
        probe.send(c)
        if i == 5:
            probe.model_pub.publish(conv.model_update_to_msg(UpdateResult(1, path, len(S), float(R.mean()))))
    got = probe.wait_requests(first, len(burst), "an answer to every request of the burst")
    wait_for(lambda: len(probe.events("model_loaded")) > n_loaded, spin=probe.spin, what="the reload")
    assert probe.events("model_loaded")[-1][2]["model_version"] == "1"
    versions = [int(got[first + i][1]["model_version"]) for i in range(len(burst))]
    assert all(level == "ok" for level, _ in got.values())  # nothing dropped, nothing refused
    assert versions == sorted(versions) and versions[0] == 0
    expected = {first + i: cores[v].act(c, NAMES, first + i) for i, (c, v) in enumerate(zip(burst, versions))}
    check_actions(probe, first, expected, n_traj)
    # after the swap every request is served by v1
    first, n_traj = probe.next_index(), len(probe.traj)
    probe.send(contexts[0])
    probe.wait_requests(first, 1)
    check_actions(probe, first, {first: cores[1].act(contexts[0], NAMES, first)}, n_traj)
    assert int(probe.rollouts[-1].model_version) == 1
    # the same announcement again (e.g. a latched repeat) is ignored
    n_loaded = len(probe.events("model_loaded"))
    probe.model_pub.publish(conv.model_update_to_msg(UpdateResult(1, path, len(S), float(R.mean()))))
    first = probe.next_index()
    probe.send(contexts[1])
    probe.wait_requests(first, 1)
    assert len(probe.events("model_loaded")) == n_loaded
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
    }
    exe = Path(sys.executable).parent / "policy_node"
    procs = {k: subprocess.Popen([str(exe), "--ros-args", *args], env=ros_env(), stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL)
             for k, (args, _) in cases.items()}
    for k, p in procs.items():
        try:
            out, _ = p.communicate(timeout=DEADLINE)
        except subprocess.TimeoutExpired:
            p.kill()
            raise AssertionError(f"{k}: policy_node did not exit")
        lines = [ln for ln in out.splitlines() if ln.strip()]
        assert p.returncode != 0, (k, out)
        assert len(lines) == 1 and cases[k][1] in lines[0], (k, out)
