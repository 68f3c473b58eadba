"""learner_node over DDS (separate processes, loopback, a domain of the run's own): rollouts + rewards replayed
from a rosbag2 fixture -> a new versioned model equal to drgmm_core's update; the bad-input matrix; bad parameters
and model files; SIGKILL with a complete, acknowledged batch and during an update, restart, nothing lost.

Acknowledgement (what the fault test relies on): the learner publishes "rollout <id>" / "reward <id>" on
/learner_node/ack only after that record is fsync'ed in its journal.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import rosutil  # noqa: I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, DEADLINE, Participant, start_node, stop_node, subscribe_statuses

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from drgmm_core.experiments.feeding import make_feeding_demos
from drgmm_core.tasks.feeding import CONTEXT_NAMES, random_scene
from drgmm_core.robot.learner import Journal, Reward, Rollout
from drgmm_core.robot.trajectory import Trajectory
from drgmm_core.model import DrGmmModel
from drgmm_ros.conversions import learning as learning_conv

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

IFACES = rosutil.REPO / "ros2_ws" / "src" / "drgmm_interfaces" / "msg"
YAML = CONFIG / "learner.yaml"
RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1000,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1000,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
JOINTS = [f"panda_joint{i}" for i in range(1, 8)]


# ------------------------------------------------------------------------------------ fixtures and helpers
@pytest.fixture(scope="session")
def start_model(tmp_path_factory) -> Path:
    """The feeding model (20 demonstrations per food, N_f = 15, rho = 0.998), saved in tmp."""
    path = tmp_path_factory.mktemp("learner_model") / "feeding_model.npz"
    DrGmmModel(n_basis=15, rho=0.998).fit(make_feeding_demos(20, seed=0)).save(path)
    return path


def make_rollouts(model: DrGmmModel, n: int, seed: int, prefix: str):
    """n (Rollout msg, Reward msg) pairs sampled from the model in random scenes; rewards from the latent."""
    rng = np.random.default_rng(seed)
    traj = Trajectory.uniform(JOINTS, np.zeros((4, 7)) + np.linspace(0, 0.1, 4)[:, None], 1.0)
    out = []
    while len(out) < n:
        ctx = random_scene(rng).context(("soup", "apple")[len(out) % 2])
        c = model.condition(ctx)
        smp = model.sample(ctx, 1, seed=int(rng.integers(1 << 30)))
        if not smp:
            continue
        rid = f"{prefix}-{len(out)}"
        r = learning_conv.rollout_to_msg(Rollout(rid, ctx, smp[0].latent, smp[0].component, model.version_,
                                                 tuple(CONTEXT_NAMES), c.responsibilities, traj))
        reward = float(-np.sum((smp[0].latent - c.latent_mean) ** 2)) if c.latent_mean is not None else -1.0
        out.append((r, learning_conv.reward_to_msg(Reward(rid, reward))))
    return out


def core_update(model: DrGmmModel, pairs, forgetting: float, epsilon: float, reps: str = "global") -> DrGmmModel:
    S = np.stack([np.asarray(r.context) for r, _ in pairs])
    V = np.stack([np.asarray(r.latent) for r, _ in pairs])
    R = np.array([w.reward for _, w in pairs])
    comp = np.array([r.component for r, _ in pairs])
    return model.update(S, V, R, forgetting=forgetting, epsilon=epsilon, reps=reps, components=comp)


def assert_same_model(path: str | Path, expected: DrGmmModel) -> None:
    got = DrGmmModel.load(path)
    assert got.version_ == expected.version_
    for a, b in ((got.gmm_.weights, expected.gmm_.weights), (got.gmm_.means, expected.gmm_.means),
                 (got.gmm_.covariances, expected.gmm_.covariances), (got.counts_, expected.counts_),
                 (got.context_min_, expected.context_min_), (got.context_max_, expected.context_max_)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)


class Peer(Participant):
    """The test's own ROS participant (a private context): publishers to the learner, recorders of its outputs."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.rollout_pub = self.node.create_publisher(learning_conv.Rollout, "/drgmm/rollout", RELIABLE)
        self.reward_pub = self.node.create_publisher(learning_conv.Reward, "/drgmm/reward", RELIABLE)
        self.acks: list[tuple[str, str]] = []
        self.models: list = []
        self.status: list[tuple[str, str, str, dict]] = []
        self.ack_sub = self.node.create_subscription(String, "/learner_node/ack",
                                                     lambda m: self.acks.append(learning_conv.learner_ack_from_msg(m)),
                                                     LATCHED)
        self.model_sub = self.node.create_subscription(learning_conv.ModelUpdate, "/drgmm/model", self.models.append,
                                                       LATCHED)
        self.status_sub = subscribe_statuses(self.node, self.status, "/learner_node")
        self.clients: dict = {}

    def wait_connected(self) -> None:
        self.wait(lambda: self.rollout_pub.get_subscription_count() >= 1 and
                  self.reward_pub.get_subscription_count() >= 1 and self.ack_sub.get_publisher_count() >= 1 and
                  self.model_sub.get_publisher_count() >= 1 and self.status_sub.get_publisher_count() >= 1,
                  "the learner's endpoints")

    def acked(self, kind: str) -> set[str]:
        return {i for k, i in self.acks if k == kind}

    def call(self, srv_type, name: str, request):
        """Call a learner service (waiting for it) and return the response."""
        client = self.clients.get(name) or self.clients.setdefault(name, self.node.create_client(srv_type, name))
        self.wait(client.service_is_ready, f"the service {name}")
        future = client.call_async(request)
        self.wait(future.done, f"the answer of {name}")
        return future.result()

    def submit(self, rollout_id: str, reward: float):
        from drgmm_interfaces.srv import SubmitReward

        return self.call(SubmitReward, "/learner_node/submit_reward",
                         SubmitReward.Request(rollout_id=rollout_id, reward=reward))

    def save(self):
        from std_srvs.srv import Trigger

        return self.call(Trigger, "/learner_node/save", Trigger.Request())



@pytest.fixture
def peer():
    p = Peer(f"learner_test_{os.getpid()}")
    yield p
    p.close()


def start_learner(model: Path, out: Path, log: Path, *params: str) -> subprocess.Popen:
    args = ["--params-file", str(YAML), "-p", f"model_path:={model}", "-p", f"out_dir:={out}",
            "-p", "status_period:=0.2"]
    for p in params:
        args += ["-p", p]
    return start_node("learner_node", *args, log=log)


def journal_ids(out: Path) -> tuple[set[str], set[str]]:
    j = Journal(out / "journal.jsonl")
    j.close()
    return ({r["id"] for r in j.records if r.get("type") == "rollout"},
            {r["rollout_id"] for r in j.records if r.get("type") == "reward"})


def to_cdr(ts, msg, typename: str) -> bytes:
    """The CDR bytes of an rclpy message, serialised by rosbags.

    rclpy's ``serialize_message`` (rmw_fastrtps, Jazzy) returns a buffer with trailing bytes past the end of the
    CDR data for messages with nested sequences (its size estimate); rosbags refuses such records ("CDR message
    size mismatch"). So the rclpy bytes are decoded by rosbags' generated reader and written again by rosbags."""
    from rclpy.serialization import deserialize_message

    raw = serialize_message(msg)
    md = ts.get_msgdef(typename)
    decoded, _ = (md.deserialize_cdr_le if raw[1] else md.deserialize_cdr_be)(raw[4:], 0, md.cls, ts)
    out = bytes(ts.serialize_cdr(decoded, typename))
    assert deserialize_message(out, type(msg)) == msg  # the same message for ROS
    return out


def write_bag(path: Path, pairs) -> None:
    """A rosbag2 (mcap) of rollouts and rewards written with the `rosbags` library; the drgmm_interfaces
    definitions are registered from the package's .msg files."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in ("Rollout", "Reward", "RewardTerm", "ModelUpdate"):
        types.update(get_types_from_msg((IFACES / f"{name}.msg").read_text(), f"drgmm_interfaces/msg/{name}"))
    ts.register(types)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_roll = w.add_connection("/drgmm/rollout", "drgmm_interfaces/msg/Rollout", typestore=ts)
        c_rew = w.add_connection("/drgmm/reward", "drgmm_interfaces/msg/Reward", typestore=ts)
        t = 1_700_000_000_000_000_000
        # rewards of the first three before their rollouts: pairing must not depend on the arrival order
        order = [("w", i) for i in range(3)] + [("r", i) for i in range(len(pairs))] + \
                [("w", i) for i in range(3, len(pairs))]
        for kind, i in order:
            t += 10_000_000
            r, w_ = pairs[i]
            if kind == "r":
                w.write(c_roll, t, to_cdr(ts, r, "drgmm_interfaces/msg/Rollout"))
            else:
                w.write(c_rew, t, to_cdr(ts, w_, "drgmm_interfaces/msg/Reward"))


def read_bag(path: Path):
    """[(topic, raw CDR bytes, decoded by rosbags)] in recording order."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(path) as reader:
        types = {}
        for c in reader.connections:
            types.update(get_types_from_msg(c.msgdef.data, c.msgtype))
        ts.register(types)
        return [(c.topic, bytes(raw), ts.deserialize_cdr(raw, c.msgtype)) for c, _, raw in reader.messages()]


# ------------------------------------------------------------------------------------ tests
@pytest.mark.parametrize("reps", ["global", "per_component"])
def test_bag_replay_gives_the_core_update(start_model, peer, tmp_path, reps):
    model = DrGmmModel.load(start_model)
    pairs = make_rollouts(model, 10, seed=1, prefix="bag")
    bag = tmp_path / "rollouts_bag"
    write_bag(bag, pairs)
    records = read_bag(bag)
    assert [t for t, _, _ in records].count("/drgmm/rollout") == 10
    assert [m.id for t, _, m in records if t == "/drgmm/rollout"] == [r.id for r, _ in pairs]

    out = tmp_path / "learner"
    proc = start_learner(start_model, out, tmp_path / "learner.log", "batch_size:=10", "forgetting:=0.7",
                         "epsilon:=0.4", f"reps:={reps}")
    try:
        peer.wait_connected()
        peer.wait(lambda: any(m.version == 0 for m in peer.models), "the start model's announcement")
        assert Path(peer.models[0].path) == start_model.resolve() and peer.models[0].n_rollouts == 0
        pubs = {"/drgmm/rollout": peer.rollout_pub, "/drgmm/reward": peer.reward_pub}
        for topic, raw, _ in records:
            pubs[topic].publish(raw)  # the recorded bytes, as `ros2 bag play` sends them
        peer.wait(lambda: any(m.version == 1 for m in peer.models), "model v1")
        ids = {r.id for r, _ in pairs}
        peer.wait(lambda: ids <= peer.acked("rollout") and ids <= peer.acked("reward"), "the acks of the 10 pairs")
        assert peer.acked("rollout") == peer.acked("reward") == ids
        ann = [m for m in peer.models if m.version == 1][0]
        expected = core_update(model, pairs, 0.7, 0.4, reps)
        if reps == "per_component":  # the two REPS give different models: the parameter reached the update
            assert not np.allclose(expected.gmm_.means, core_update(model, pairs, 0.7, 0.4).gmm_.means)
        assert Path(ann.path) == (out / "model_v1.npz").resolve()
        assert ann.n_rollouts == 10 and ann.mean_reward == pytest.approx(np.mean([w.reward for _, w in pairs]))
        assert_same_model(ann.path, expected)
        # the model travels with its announcement (a policy on another computer): the file's bytes, sha256, size
        data = (out / "model_v1.npz").read_bytes()
        assert bytes(ann.data) == data and ann.size == len(data) and ann.sha256 == hashlib.sha256(data).hexdigest()
        assert ann.header.stamp.sec > 0 and ann.header.frame_id == ""
        assert bytes(peer.models[0].data) == start_model.read_bytes()
        peer.wait(lambda: peer.status and peer.status[-1][3]["version"] == "1"
                  and peer.status[-1][3]["pending"] == "0", "status v1, 0 pending")
        last = peer.status[-1][3]
        assert (last["announced_version"], last["model_sha256"], last["model_bytes"]) == ("1", ann.sha256,
                                                                                         str(len(data)))
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0, (tmp_path / "learner.log").read_text()


BAD_ROLLOUTS = {
    "empty id": dict(rid=""),
    "NaN context": dict(ctx=lambda c: np.r_[np.nan, c[1:]]),
    "inf latent": dict(lat=lambda v: np.r_[v[:-1], np.inf]),
    "short context": dict(ctx=lambda c: c[:6], names=CONTEXT_NAMES[:6]),
    "long latent": dict(lat=lambda v: np.r_[v, 0.0]),
    "unknown context names": dict(names=["a", "b", "c", "d", "e", "f", "g"]),
    "swapped context names": dict(names=[CONTEXT_NAMES[1], CONTEXT_NAMES[0], *CONTEXT_NAMES[2:]]),
    "unknown component": dict(comp=17),
    "weights size": dict(w=lambda w: np.r_[w, 0.5]),
    "NaN weights": dict(w=lambda w: np.full_like(w, np.nan)),
}
BAD_REWARDS = {"empty id": ("", 1.0), "NaN": ("bad-nan", float("nan")), "inf": ("bad-inf", float("-inf"))}


def test_bad_input_matrix_is_refused_and_the_node_lives(start_model, peer, tmp_path):
    model = DrGmmModel.load(start_model)
    (good, good_reward), = make_rollouts(model, 1, seed=2, prefix="good")
    out = tmp_path / "learner"
    proc = start_learner(start_model, out, tmp_path / "learner.log", "batch_size:=3")
    try:
        peer.wait_connected()
        peer.wait(lambda: any(s[3].get("bad_inputs") == "0" for s in peer.status), "a status before any bad input")
        n_bad = 0
        for label, spec in BAD_ROLLOUTS.items():
            ctx = np.asarray(good.context)
            ctx = spec.get("ctx", lambda c: c)(ctx)
            lat = spec.get("lat", lambda v: v)(np.asarray(good.latent))
            w = spec.get("w", lambda v: v)(np.asarray(good.weights))
            msg = learning_conv.rollout_to_msg(Rollout(spec.get("rid", f"bad-{label}"), ctx, lat,
                                                       spec.get("comp", good.component), 0,
                                                       tuple(spec.get("names", CONTEXT_NAMES)), w),
                                               trajectory_msg=good.trajectory)
            peer.rollout_pub.publish(msg)
            n_bad += 1
            peer.wait(lambda: any(s[3].get("bad_inputs") == str(n_bad) for s in peer.status),
                      f"the refusal of a rollout with {label}")
            st = [s for s in peer.status if s[3].get("bad_inputs") == str(n_bad)][0]
            assert st[1] == "warn" and st[2].startswith("rollout refused:"), (label, st)
        for label, (rid, value) in BAD_REWARDS.items():
            peer.reward_pub.publish(learning_conv.reward_to_msg(Reward(rid, value)))
            n_bad += 1
            peer.wait(lambda: any(s[3].get("bad_inputs") == str(n_bad) for s in peer.status),
                      f"the refusal of a reward with {label}")
            st = [s for s in peer.status if s[3].get("bad_inputs") == str(n_bad)][0]
            assert st[1] == "warn" and st[2].startswith("reward refused:"), (label, st)
        # alive: a good pair is journaled and acknowledged, and counts
        peer.rollout_pub.publish(good)
        peer.reward_pub.publish(good_reward)
        peer.wait(lambda: ("rollout", good.id) in peer.acks and ("reward", good.id) in peer.acks, "the good acks")
        assert peer.acks == [("rollout", good.id), ("reward", good.id)] or \
            sorted(peer.acks) == sorted([("rollout", good.id), ("reward", good.id)])
        peer.wait(lambda: peer.status[-1][3]["pending"] == "1", "pending = 1")
        # a repeated id is acknowledged again but counted once
        peer.reward_pub.publish(learning_conv.reward_to_msg(Reward(good.id, 123.0)))
        peer.wait(lambda: peer.acks.count(("reward", good.id)) == 2, "the repeated reward's ack")
        roll_ids, rew_ids = journal_ids(out)
        assert roll_ids == {good.id} and rew_ids == {good.id}  # nothing bad was journaled
        assert sum(1 for line in (out / "journal.jsonl").read_text().splitlines() if line) == 2
        assert proc.poll() is None
        # a run-time change of a read-only parameter is refused
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(peer.node, "learner_node")
        peer.wait(lambda: client.services_are_ready(), "the parameter services")
        result = rosutil.call(lambda: client.set_parameters([Parameter("batch_size", Parameter.Type.INTEGER, 5)]),
                              spin=peer.spin, what="the set_parameters answer")  # a refused set is idempotent
        assert not result.results[0].successful
    finally:
        assert stop_node(proc) == 0
    log = (tmp_path / "learner.log").read_text()
    for text in ("rollout without an id", "NaN or infinite", "do not match the model", "differ from the model's",
                 "component 17", "responsibilities for", "reward without a rollout id", "is not finite"):
        assert text in log, text


def test_bad_parameters_and_model_files_stop_the_node_with_one_line(start_model, tmp_path):
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04" + os.urandom(200))
    lost = tmp_path / "lost"  # a journal whose current model file was deleted
    lost.mkdir()
    (lost / "journal.jsonl").write_text(json.dumps({"type": "update", "version": 1, "path": str(lost / "gone.npz"),
                                                    "consumed": []}) + "\n")
    cases = {
        "is missing; restore it": ["-p", f"model_path:={start_model}", "-p", f"out_dir:={lost}"],
        "batch_size": ["-p", f"model_path:={start_model}", "-p", "batch_size:=0"],
        "forgetting": ["-p", f"model_path:={start_model}", "-p", "forgetting:=1.5"],
        "epsilon": ["-p", f"model_path:={start_model}", "-p", "epsilon:=0.0"],
        "reps must be one of: global, per_component": ["-p", f"model_path:={start_model}", "-p",
                                                      "reps:=componentwise"],
        "model_path is required": [],
        "truncated or corrupt": ["-p", f"model_path:={corrupt}"],
        "no such file": ["-p", f"model_path:={tmp_path / 'missing.npz'}"],
    }
    procs = {}
    for key, args in cases.items():
        log = tmp_path / f"{len(procs)}.log"
        if not any(a.startswith("out_dir:=") for a in args):
            args = ["-p", f"out_dir:={tmp_path / 'o'}", *args]
        procs[key] = (start_node("learner_node", "--params-file", str(YAML), *args, log=log), log)
    for key, (p, log) in procs.items():
        rc = p.wait(timeout=DEADLINE)
        text = log.read_text()
        assert rc == 2 and key in text, (key, rc, text)
        assert "Traceback" not in text


def test_sigkill_loses_no_acknowledged_reward_and_leaves_a_loadable_model(start_model, peer, tmp_path):
    model = DrGmmModel.load(start_model)
    out = tmp_path / "learner"
    log = tmp_path / "learner.log"
    batch1 = make_rollouts(model, 5, seed=3, prefix="k1")

    # 1. a complete, acknowledged batch whose update is pending (update_delay): SIGKILL
    proc = start_learner(start_model, out, log, "batch_size:=5", "update_delay:=30.0")
    peer.wait_connected()
    for r, w in batch1:
        peer.rollout_pub.publish(r)
        peer.reward_pub.publish(w)
    ids1 = {r.id for r, _ in batch1}
    peer.wait(lambda: ids1 <= peer.acked("reward") and ids1 <= peer.acked("rollout"), "the acks of batch 1")
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=DEADLINE)
    roll_ids, rew_ids = journal_ids(out)
    assert peer.acked("rollout") <= roll_ids and peer.acked("reward") <= rew_ids
    assert not (out / "model_v1.npz").exists()

    # 2. restart: the replay finds the complete batch and updates at once
    peer.models.clear()
    proc = start_learner(start_model, out, log, "batch_size:=5")
    peer.wait(lambda: any(m.version == 1 for m in peer.models), "model v1 after the restart")
    v1 = core_update(model, batch1, 0.8, 0.5)
    assert_same_model(out / "model_v1.npz", v1)

    # 3. the next batch, SIGKILL right after its last reward is acknowledged (inside or just after the update)
    peer.wait_connected()
    batch2 = make_rollouts(model, 5, seed=4, prefix="k2")
    for r, w in batch2:
        peer.rollout_pub.publish(r)
    peer.wait(lambda: {r.id for r, _ in batch2} <= peer.acked("rollout"), "the rollout acks of batch 2")
    for _, w in batch2:
        peer.reward_pub.publish(w)

    def last_acked() -> bool:
        return {r.id for r, _ in batch2} <= peer.acked("reward")

    end = time.monotonic() + DEADLINE
    while not last_acked() and time.monotonic() < end:
        peer.executor.spin_once(timeout_sec=0.001)
    assert last_acked(), "the reward acks of batch 2"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=DEADLINE)
    roll_ids, rew_ids = journal_ids(out)
    assert peer.acked("rollout") <= roll_ids and peer.acked("reward") <= rew_ids
    for f in out.glob("model_v*.npz"):  # whatever the kill interrupted, every model file loads
        DrGmmModel.load(f)

    # 4. restart: v2 (computed before the kill or again now) equals the core's update chain
    peer.models.clear()
    proc = start_learner(start_model, out, log, "batch_size:=5")
    try:
        peer.wait(lambda: any(m.version == 2 for m in peer.models), "model v2 after the second restart")
        assert_same_model(out / "model_v2.npz", core_update(v1, batch2, 0.8, 0.5))
        peer.wait(lambda: peer.status and peer.status[-1][3]["version"] == "2"
                  and peer.status[-1][3]["pending"] == "0" and peer.status[-1][3]["consumed"] == "10",
                  "status v2, 10 consumed")
        leftovers = [p.name for p in out.iterdir() if p.suffix == ".tmp"]
        assert all(p.startswith(".model_v") for p in leftovers)  # at most an interrupted temp file
    finally:
        assert stop_node(proc) == 0, log.read_text()
    records = [json.loads(line) for line in (out / "journal.jsonl").read_text().splitlines() if line]
    assert [r["version"] for r in records if r["type"] == "update"] == [1, 2]


def test_submit_reward_service_and_save(start_model, peer, tmp_path):
    """~/submit_reward: the reward topic's checks and journaling with an answer (and the ack), refusing an unknown
    or already rewarded rollout; the batch it completes updates as from the topic. ~/save: the current model and the
    state summary, atomically."""
    model = DrGmmModel.load(start_model)
    out, log = tmp_path / "learner", tmp_path / "learner.log"
    pairs = make_rollouts(model, 3, seed=5, prefix="s")
    proc = start_learner(start_model, out, log, "batch_size:=3")
    try:
        peer.wait_connected()
        for r, _ in pairs:
            peer.rollout_pub.publish(r)
        peer.wait(lambda: {r.id for r, _ in pairs} <= peer.acked("rollout"), "the rollout acks")
        first = pairs[0][1]
        res = peer.submit(first.rollout_id, first.reward)
        assert res.accepted and "journaled; 1 of 3 rewarded rollouts pending" in res.message, res.message
        assert journal_ids(out)[1] == {first.rollout_id}  # on disk when answered
        peer.wait(lambda: first.rollout_id in peer.acked("reward"), "the reward's ack")
        refused = {"has a reward already": (first.rollout_id, 0.0), "unknown rollout id": ("nobody", 1.0),
                   "not finite": (pairs[1][0].id, float("nan")), "reward without a rollout id": ("", 1.0)}
        for needle, (rid, value) in refused.items():
            res = peer.submit(rid, value)
            assert not res.accepted and needle in res.message, (needle, res.message)
        assert journal_ids(out)[1] == {first.rollout_id}  # nothing journaled for a refused one
        assert all(peer.submit(w.rollout_id, w.reward).accepted for _, w in pairs[1:])
        peer.wait(lambda: any(m.version == 1 for m in peer.models), "model v1 from the service's rewards")
        v1 = core_update(model, pairs, 0.8, 0.5)
        assert_same_model(out / "model_v1.npz", v1)

        res = peer.save()
        assert res.success and str(out / "model_current.npz") in res.message, res.message
        assert_same_model(out / "model_current.npz", v1)
        state = json.loads((out / "learner_state.json").read_text())
        assert (state["version"], state["pending"], state["consumed"], state["rollouts"], state["rewards"]) == (
            1, 0, 3, 3, 3)
        assert state["model_path"] == str((out / "model_v1.npz").resolve()) and state["pending_ids"] == []
        assert not [p for p in out.iterdir() if p.suffix == ".tmp"]  # renamed into place
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0, log.read_text()
    text = log.read_text()
    assert "unknown rollout id 'nobody'" in text and "saved model v1" in text


def test_a_reward_the_service_accepted_survives_sigkill(start_model, peer, tmp_path):
    """accepted = journaled and fsync'ed: SIGKILL right after the answer (update pending), restart -> the update."""
    model = DrGmmModel.load(start_model)
    out, log = tmp_path / "learner", tmp_path / "learner.log"
    pairs = make_rollouts(model, 2, seed=6, prefix="kill")
    proc = start_learner(start_model, out, log, "batch_size:=2", "update_delay:=30.0")
    peer.wait_connected()
    for r, _ in pairs:
        peer.rollout_pub.publish(r)
    peer.wait(lambda: {r.id for r, _ in pairs} <= peer.acked("rollout"), "the rollout acks")
    assert all(peer.submit(w.rollout_id, w.reward).accepted for _, w in pairs)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=DEADLINE)
    assert journal_ids(out) == ({r.id for r, _ in pairs}, {w.rollout_id for _, w in pairs})
    assert not (out / "model_v1.npz").exists()
    peer.models.clear()
    proc = start_learner(start_model, out, log, "batch_size:=2")
    try:
        peer.wait(lambda: any(m.version == 1 for m in peer.models), "model v1 after the restart")
        assert_same_model(out / "model_v1.npz", core_update(model, pairs, 0.8, 0.5))
    finally:
        assert stop_node(proc) == 0, log.read_text()


def test_yaml_declares_every_parameter_with_a_description_and_range(start_model, tmp_path):
    params, desc = rosutil.describe_parameters("learner_node", "LearnerNode", YAML, "/**/learner_node",
                                               "-p", f"model_path:={start_model}", "-p", f"out_dir:={tmp_path / 'o'}")
    for name, value in params.items():
        d = desc[name]
        assert d["description"] and d["read_only"], name
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            assert d["n_ranges"] == 1, name
        if name not in ("model_path", "out_dir"):
            assert d["value"] == value, name
    assert params["reps"] == "global"
    assert "One of: global, per_component." in desc["reps"]["description"]

def test_sigkill_after_a_long_run_loses_no_acknowledged_reward(start_model, peer, tmp_path):
    """A journal of 100 000 acknowledged rewards (9 999 updates, 10 pending; the records a run leaves, written by
    benchmarks/bench_growth.py:write_run, which also times the replay): the node replays it, journals and
    acknowledges a few more, is SIGKILLed with its update pending, and a restart has every reward, consumed or
    pending, and updates from the oldest pending batch."""
    import sys

    sys.path.insert(0, str(rosutil.REPO / "benchmarks"))
    from bench_growth import write_run

    model = DrGmmModel.load(start_model)
    out, log = tmp_path / "learner", tmp_path / "learner.log"
    n = 100_000
    ids = write_run(out, start_model, n, batch_size=10)
    extra = make_rollouts(model, 4, seed=8, prefix="late")
    proc = start_learner(start_model, out, log, "batch_size:=10", "update_delay:=60.0")
    peer.wait_connected()
    peer.wait(lambda: peer.status and peer.status[-1][3]["rewards"] == str(n), "the replayed status")
    for r, w in extra:
        peer.rollout_pub.publish(r)
        peer.reward_pub.publish(w)
    peer.wait(lambda: {r.id for r, _ in extra} <= peer.acked("reward") & peer.acked("rollout"), "the late acks")
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=DEADLINE)

    peer.models.clear()
    peer.status.clear()
    proc = start_learner(start_model, out, log, "batch_size:=10")
    try:
        v = n // 10
        peer.wait(lambda: any(m.version == v for m in peer.models), f"model v{v} after the restart")
        peer.wait(lambda: peer.status and peer.status[-1][3]["version"] == str(v)
                  and peer.status[-1][3]["rewards"] == str(n + 4) and peer.status[-1][3]["consumed"] == str(n)
                  and peer.status[-1][3]["pending"] == "4", f"status v{v}: every reward, 4 pending")
    finally:
        assert stop_node(proc) == 0, log.read_text()
    records = [json.loads(line) for line in (out / "journal.jsonl").read_text().splitlines() if line]
    rewarded = {r["rollout_id"] for r in records if r["type"] == "reward"}
    assert set(ids) | {r.id for r, _ in extra} == rewarded
    consumed = {i for r in records if r["type"] == "update" for i in r["consumed"]}
    assert set(ids) <= consumed  # the 10 pending of the run went into the first update after the restart


# ------------------------------------------------------------------------------------ drgmm reward (the CLI)
def drgmm(*args: str, timeout: float = DEADLINE) -> tuple[int, str, str]:
    p = subprocess.run(rosutil.drgmm_cmd(*args), env=rosutil.ros_env(), capture_output=True, text=True,
                       timeout=timeout, stdin=subprocess.DEVNULL)
    return p.returncode, p.stdout, p.stderr


@pytest.mark.parametrize("spec, expected", [
    ("mouth=-0.03@9.8/position", ("mouth", -0.03, 9.8, 9.8, "position")),
    ("food=-0.1@2:3.5", ("food", -0.1, 2.0, 3.5, "pose")),
    ("late = 1e-3 @4:/pose", ("late", 1e-3, 4.0, float("inf"), "pose")),
    ("smooth=-0.01", ("smooth", -0.01, 0.0, float("inf"), "pose")),
])
def test_reward_term_specs_parse(spec, expected):
    from drgmm_ros.cli import reward_term_from_spec

    t = reward_term_from_spec(spec)
    assert (t.name, t.value, t.start, t.end, t.feature) == expected


@pytest.mark.parametrize("spec, needle", [
    ("mouth", "expected NAME=VALUE"), ("=1", "expected NAME=VALUE"), ("m=abc", "numbers for VALUE"),
    ("m=1@x", "numbers for VALUE"), ("m=1@3:2", "0 <= start <= end"), ("m=1@-1", "0 <= start <= end"),
    ("m=nan", "not finite"), ("m=1/elbow", "feature must be one of"),
])
def test_bad_reward_term_specs_are_one_clear_error(spec, needle):
    from drgmm_ros.cli import CliError, reward_term_from_spec

    with pytest.raises(CliError, match=needle.replace("<", ".").replace("=", ".")):
        reward_term_from_spec(spec)


def test_drgmm_reward_submits_terms_the_learner_journals(start_model, peer, tmp_path):
    """``drgmm reward ID --term ...``: the learner journals the reward with its terms (VALUE defaults to their sum)
    and the command exits 0; a second reward, an unknown id or terms that do not sum to VALUE: refused, exit 1,
    nothing journaled; a bad spec or no learner: one line, exit 2."""
    model = DrGmmModel.load(start_model)
    out, log = tmp_path / "learner", tmp_path / "learner.log"
    pairs = make_rollouts(model, 3, seed=7, prefix="cli")
    proc = start_learner(start_model, out, log, "batch_size:=10", "credit:=terms",
                         "scope:=conditional_mean")
    try:
        peer.wait_connected()
        for r, _ in pairs:
            peer.rollout_pub.publish(r)
        peer.wait(lambda: {r.id for r, _ in pairs} <= peer.acked("rollout"), "the rollout acks")
        a, b = pairs[0][0].id, pairs[1][0].id
        rc, so, se = drgmm("reward", a, "--term", "mouth=-0.03@0.9/position", "--term", "smooth=-0.01", "--json")
        assert rc == 0, (so, se)
        res = json.loads(so)
        assert res["accepted"] and res["rollout_id"] == a and res["reward"] == pytest.approx(-0.04), res
        rc, so, se = drgmm("reward", b, "-0.5")
        assert (rc, so.startswith("accepted: ")) == (0, True), (so, se)

        for args, needle in ((("reward", a, "-0.2"), "has a reward already"),
                             (("reward", "nobody", "1"), "unknown rollout id"),
                             (("reward", pairs[2][0].id, "-1", "--term", "m=-0.5@0.2"), "sum")):
            rc, so, se = drgmm(*args)
            assert (rc, so.startswith("refused: "), needle in so) == (1, True, True), (args, so, se)
        rewards = [r for r in Journal(out / "journal.jsonl").records if r.get("type") == "reward"]
        assert [(r["rollout_id"], r["reward"]) for r in rewards] == [(a, pytest.approx(-0.04)), (b, -0.5)]
        assert rewards[0]["terms"] == [["mouth", -0.03, 0.9, 0.9, "position"], ["smooth", -0.01, 0.0, None, "pose"]]
        assert "terms" not in rewards[1]
        peer.wait(lambda: {a, b} <= peer.acked("reward"), "the rewards' acks")

        for args, needle in ((("reward", a, "--term", "m=1@3:2"), "0 <= start <= end"),
                             (("reward", a), "give the reward VALUE"),
                             (("reward", a, "1", "-n", "/elsewhere", "--wait", "1"),
                              "no SubmitReward service at /elsewhere/learner_node/submit_reward")):
            rc, so, se = drgmm(*args)
            assert rc == 2 and se.strip().startswith("drgmm: error: ") and needle in se, (args, so, se)
            assert len(se.strip().splitlines()) == 1, se
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0, log.read_text()
