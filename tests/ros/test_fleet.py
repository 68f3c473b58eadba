"""A fleet across computers (issue 18, deliverable 7): a model version reaches a policy that does not share the
learner's filesystem.

Core: :mod:`drgmm_core.robot.model_transfer` checks an announcement's bytes against its sha256 and size, uses the
announced file where it is readable with that checksum, else writes the bytes atomically into the receiver's cache;
the cache keeps the current file only.

ROS: a learner_node whose ``out_dir`` the policy_node's process cannot see (the policy runs in a mount namespace of
its own in which the learner's directory is an empty tmpfs: the announced paths do not exist there), and the
policy loads every version the learner announces, in order, from the bytes of the announcement written into its
``model_cache_dir`` (each checked by version and sha256); a tampered announcement is refused and the model kept.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import rosutil  # noqa: I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, DEADLINE, Participant, ros_env, stop_node, subscribe_statuses

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.model import DrGmmModel
from drgmm_core.robot.learner import UpdateResult, file_sha256, sha256_hex
from drgmm_core.robot.model_transfer import CACHE_PATTERN, cache_path, place_model, prune_cache

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")


def _update(version: int, content: bytes, path: Path | None = None, **kw) -> UpdateResult:
    """An announcement of the file ``content`` as version ``version`` at ``path`` (``kw``: fields to change)."""
    fields = {"sha256": sha256_hex(content), "size": len(content), "data": content, **kw}
    return UpdateResult(version, path, 4, -1.0, None, **fields)


@pytest.fixture(scope="module")
def model_bytes() -> bytes:
    from drgmm_ros.policy_node import default_model_path

    return default_model_path().read_bytes()


# ------------------------------------------------------------------------------------------------ core
def test_a_readable_announced_file_with_the_checksum_is_used_where_it_is(tmp_path, model_bytes):
    shared = tmp_path / "learner" / "model_v3.npz"
    shared.parent.mkdir()
    shared.write_bytes(model_bytes)
    cache = tmp_path / "cache"
    placed = place_model(_update(3, model_bytes, shared), cache)
    assert (placed.path, placed.source, placed.checked) == (shared, "path", True)
    assert not cache.exists()  # nothing written
    # the path only, no bytes: the file is checked against the announced sha256
    placed = place_model(_update(3, model_bytes, shared, data=b""), cache)
    assert (placed.path, placed.source, placed.checked) == (shared, "path", True)
    # an announcement without a checksum (a learner that sends none) names a path only: used unchecked
    bare = UpdateResult(3, shared, 4, -1.0)
    assert place_model(bare, cache) == type(placed)(shared, "path", False)


def test_an_unreadable_or_other_announced_file_is_replaced_by_the_bytes_in_the_cache(tmp_path, model_bytes):
    cache = tmp_path / "cache"
    missing = tmp_path / "elsewhere" / "model_v5.npz"  # the learner's path: no such file here
    placed = place_model(_update(5, model_bytes, missing), cache)
    digest = sha256_hex(model_bytes)
    assert (placed.path, placed.source, placed.checked) == (cache_path(cache, 5, digest), "message", True)
    assert placed.path.read_bytes() == model_bytes and CACHE_PATTERN.match(placed.path.name)
    assert sorted(p.name for p in cache.iterdir()) == [placed.path.name]  # written atomically: no temp file left
    DrGmmModel.load(placed.path)
    # a file at the announced path with other contents (another learner's, an older version) is not used
    other = tmp_path / "other.npz"
    other.write_bytes(model_bytes[:-1] + bytes([model_bytes[-1] ^ 1]))
    assert place_model(_update(5, model_bytes, other), cache).path == placed.path
    # no path at all: the bytes alone
    assert place_model(_update(5, model_bytes, None), cache).source == "message"
    # the same version again: the cached file is kept as it is (same inode, not rewritten)
    inode = placed.path.stat().st_ino
    assert place_model(_update(5, model_bytes, missing), cache).path.stat().st_ino == inode


def test_bytes_that_do_not_match_the_announcement_are_refused(tmp_path, model_bytes):
    cache = tmp_path / "cache"
    flipped = bytearray(model_bytes)
    flipped[len(flipped) // 2] ^= 0xFF
    cases = {
        "do not have the announced sha256": _update(2, bytes(flipped), sha256=sha256_hex(model_bytes)),
        f"{len(model_bytes)} bytes received, the announcement says {len(model_bytes) + 1}":
            _update(2, model_bytes, size=len(model_bytes) + 1),
        "come without a sha256": _update(2, model_bytes, sha256=""),
        "is not 64 lowercase hex digits": _update(2, model_bytes, sha256=sha256_hex(model_bytes).upper()),
        "neither a path nor the model's bytes": _update(2, b"", None),
        "the announcement carries no model bytes": _update(2, model_bytes, tmp_path / "no.npz", data=b""),
    }
    for needle, update in cases.items():
        with pytest.raises(DrgmmInputError, match=needle):
            place_model(update, cache)
    assert not cache.exists()  # nothing refused was written


def test_the_cache_keeps_the_current_file_and_touches_nothing_else(tmp_path, model_bytes):
    cache = tmp_path / "cache"
    files = [place_model(_update(v, model_bytes + bytes([v]), None), cache).path for v in (1, 2, 3)]
    (cache / "notes.txt").write_text("not a received model")
    (cache / "model_v9.npz").write_bytes(model_bytes)  # not named as the cache names its files
    removed = prune_cache(cache, files[-1])
    assert sorted(removed) == sorted(files[:2])
    assert sorted(p.name for p in cache.iterdir()) == sorted([files[-1].name, "notes.txt", "model_v9.npz"])
    assert prune_cache(tmp_path / "no_such_dir", None) == []
    assert file_sha256(tmp_path / "no_such_file") is None and file_sha256(cache) is None


# ------------------------------------------------------------------------------------------------ ROS
def _hidden_prefix(hidden: Path) -> list[str]:
    """The command prefix of a process that cannot see ``hidden``: a mount namespace of its own in which an empty
    tmpfs is mounted over it (root: ``unshare -m``; another user: in a user namespace of its own, ``unshare -rm``)."""
    opts = ["-m"] if os.geteuid() == 0 else ["-r", "-m"]
    script = 'mount -t tmpfs -o size=64k drgmm_hidden "$1" && shift && exec "$@"'
    return ["unshare", *opts, "--propagation", "private", "sh", "-c", script, "sh", str(hidden)]


def _probe(prefix: list[str], path: Path) -> subprocess.CompletedProcess:
    """Whether a process started with ``prefix`` can read ``path`` (prints 'readable' or 'hidden')."""
    code = "import sys, os; print('readable' if os.access(sys.argv[1], os.R_OK) else 'hidden')"
    return subprocess.run([*prefix, sys.executable, "-c", code, str(path)], capture_output=True, text=True,
                          timeout=DEADLINE)


def _start(executable: str, *ros_args: str, log: Path, prefix: list[str] = ()) -> subprocess.Popen:
    """A venv console-script node, started with ``prefix`` (as rosutil.start_node, with a prefix)."""
    exe = Path(sys.executable).parent / executable
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", f"drgmm_ros.{executable}"]
    out = open(log, "w")
    return rosutil.popen([*prefix, *cmd, "--ros-args", *ros_args], env=ros_env(), stdout=out,
                            stderr=subprocess.STDOUT)


class Robot(Participant):
    """The test: the robot side's rollouts and rewards to the learner, its model announcements, the policy's
    statuses, and Act goals to the policy."""

    def __init__(self) -> None:
        from drgmm_ros.action_call import ActionCall
        from drgmm_ros.conversions import act as act_conv, learning as learning_conv
        from drgmm_ros.node_utils import latched_qos, reliable_qos

        super().__init__(f"fleet_test_{os.getpid()}")
        n = self.node
        self.act_conv, self.learning_conv = act_conv, learning_conv
        self.rollout_pub = n.create_publisher(learning_conv.Rollout, "/drgmm/rollout", reliable_qos(1000))
        self.reward_pub = n.create_publisher(learning_conv.Reward, "/drgmm/reward", reliable_qos(1000))
        self.model_pub = n.create_publisher(learning_conv.ModelUpdate, "/drgmm/model", reliable_qos(10))
        self.announced: list = []  # the learner's ModelUpdate messages as received
        self.model_sub = n.create_subscription(learning_conv.ModelUpdate, "/drgmm/model", self.announced.append,
                                               latched_qos(100))
        self.status: list = []
        self.status_sub = subscribe_statuses(n, self.status, "/policy_node")
        self.act = ActionCall(n, act_conv.Act, "/policy_node/act", log=False)
        self.owned.append(self.act)

    def events(self, event: str) -> list[dict]:
        return [v for _, _, _, v in self.status if v.get("event") == event]

    def learner_versions(self) -> dict[int, object]:
        """The learner's announcements by version (the test's own publisher's aside)."""
        return {int(m.version): m for m in self.announced if m.path}

    def plan(self, context, stamp: float = 0.0) -> object:
        """One plan-only Act goal with ``context`` (stamped ``stamp``: its status's ``context_stamp``); its
        result."""
        from drgmm_core.robot.acting import ActGoal
        from drgmm_core.robot.context import Context
        from drgmm_core.tasks.feeding.world import CONTEXT_NAMES

        goal = self.act_conv.act_goal_to_msg(ActGoal(Context(context, tuple(CONTEXT_NAMES), stamp), "", False))
        handle = rosutil.send_goal(self, self.act, goal, what="the plan goal's acceptance")
        assert handle.accepted
        got = rosutil.goal_result(self, self.act, handle, what="the plan goal's result")
        return self.act_conv.act_result_from_msg(got.result)


def _batch(model: DrGmmModel, n: int, seed: int, version: int) -> list[tuple]:
    """n (Rollout msg, Reward msg) of ``model`` in random feeding scenes, rewards from the latent."""
    from drgmm_core.robot.learner import Reward, Rollout
    from drgmm_core.tasks.feeding.world import CONTEXT_NAMES, random_scene
    from drgmm_ros.conversions import learning as learning_conv

    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        ctx = random_scene(rng).context(("soup", "apple")[len(out) % 2])
        smp = model.sample(ctx, 1, seed=int(rng.integers(1 << 30)))
        if not smp:
            continue
        rid = f"fleet-{seed}-{len(out)}"
        out.append((learning_conv.rollout_to_msg(Rollout(rid, ctx, smp[0].latent, smp[0].component, version,
                                                         tuple(CONTEXT_NAMES))),
                    learning_conv.reward_to_msg(Reward(rid, float(-np.sum(smp[0].latent ** 2))))))
    return out


VERSIONS = 3
BATCH = 3


def test_a_policy_that_cannot_read_the_learners_out_dir_loads_every_version_from_its_cache(tmp_path, model_bytes):
    from drgmm_core.tasks.feeding.world import random_scene
    from drgmm_ros.policy_node import default_model_path

    server, robot_dir, logs = tmp_path / "server", tmp_path / "robot", tmp_path / "logs"
    for d in (server, robot_dir, logs):
        d.mkdir()
    start_model = server / "start.npz"
    shutil.copyfile(default_model_path(), start_model)
    cache = robot_dir / "cache"
    prefix = _hidden_prefix(server)
    probe = _probe(prefix, start_model)
    if probe.returncode != 0:
        pytest.skip(f"no mount namespace here to hide the learner's directory from the policy: {probe.stderr[-300:]}")
    assert probe.stdout.split() == ["hidden"] and os.access(start_model, os.R_OK)

    procs = {
        "learner": _start("learner_node", "--params-file", str(CONFIG / "learner.yaml"), "-p",
                          f"model_path:={start_model}", "-p", f"out_dir:={server / 'learn'}", "-p",
                          f"batch_size:={BATCH}", log=logs / "learner.log"),
        "policy": _start("policy_node", "--params-file", str(CONFIG / "robot.yaml"), "--params-file",
                         str(CONFIG / "policy.yaml"), "-p", f"model_path:={default_model_path()}", "-p",
                         "act_on_context:=off", "-p", f"model_cache_dir:={cache}", "-p", "duration:=1.0",
                         log=logs / "policy.log", prefix=prefix),
    }

    def logs_text() -> str:
        return "\n".join(f"--- {k}\n{(logs / f'{k}.log').read_text()[-3000:]}" for k in procs)

    w = Robot()
    try:
        def alive() -> None:
            dead = {k: p.returncode for k, p in procs.items() if p.poll() is not None}
            assert not dead, (dead, logs_text())

        w.wait(lambda: alive() or (w.act.server_is_ready() and w.rollout_pub.get_subscription_count() >= 1
                                   and w.reward_pub.get_subscription_count() >= 1 and 0 in w.learner_versions()),
               "the policy's Act server and the learner's endpoints and first announcement", timeout=3 * DEADLINE)
        v0 = w.learner_versions()[0]
        assert v0.path == str(start_model) and v0.sha256 == sha256_hex(model_bytes) and bytes(v0.data) == model_bytes
        model = DrGmmModel.load(start_model)
        for v in range(1, VERSIONS + 1):
            for rollout, reward in _batch(model, BATCH, seed=v, version=v - 1):
                w.rollout_pub.publish(rollout)
                w.reward_pub.publish(reward)
            # the next batch only once this version is loaded: every version is then loaded, none coalesced away
            w.wait(lambda: alive() or any(int(e["model_version"]) == v for e in w.events("model_loaded"))
                   or w.events("model_refused"), f"the policy's load of v{v}", timeout=3 * DEADLINE)
            assert not w.events("model_refused"), (w.events("model_refused"), logs_text())
        announced = w.learner_versions()
        assert sorted(announced) == list(range(VERSIONS + 1))
        journal = [json.loads(line) for line in (server / "learn" / "journal.jsonl").read_text().splitlines()]
        journaled = {r["version"]: r["sha256"] for r in journal if r["type"] == "update"}
        loaded = w.events("model_loaded")
        assert [int(e["model_version"]) for e in loaded] == list(range(1, VERSIONS + 1)), loaded
        for e in loaded:
            v, m = int(e["model_version"]), announced[int(e["model_version"])]
            learner_file = Path(m.path)
            assert learner_file.parent == server / "learn"  # where the policy cannot look
            digest = hashlib.sha256(learner_file.read_bytes()).hexdigest()
            assert m.sha256 == digest == journaled[v] and m.size == learner_file.stat().st_size
            assert bytes(m.data) == learner_file.read_bytes()
            assert (e["source"], e["sha256"], e["announced_path"]) == ("message", digest, m.path), e
            assert e["path"] == str(cache_path(cache, v, digest))
        # the cache holds the current version only, byte for byte the learner's file
        (current,) = list(cache.iterdir())
        assert current == cache_path(cache, VERSIONS, journaled[VERSIONS])
        assert file_sha256(current) == journaled[VERSIONS]
        # the policy acts with the version it loaded
        stamp = time.time()  # the plan's identity in its status (a plan has no rollout id)
        result = w.plan(random_scene(np.random.default_rng(7)).context("soup"), stamp)
        assert result.acted, result

        def mine() -> list[dict]:
            return [e for e in w.events("action") if e.get("context_stamp") and float(e["context_stamp"]) == stamp]

        w.wait(mine, "the plan's status")
        (action,) = mine()
        assert int(action["model_version"]) == VERSIONS

        # a tampered announcement (the bytes of the last version with one byte changed, its sha256) is refused
        tampered = w.learning_conv.model_update_to_msg(UpdateResult(
            VERSIONS + 1, None, 1, 0.0, None, journaled[VERSIONS], current.stat().st_size,
            bytes(b ^ 1 if i == 100 else b for i, b in enumerate(current.read_bytes()))))
        w.wait(lambda: w.model_pub.get_subscription_count() >= 1, "the policy's model subscription")
        w.model_pub.publish(tampered)
        w.wait(lambda: alive() or w.events("model_refused"), "the refusal of the tampered model")
        (refused,) = w.events("model_refused")
        assert int(refused["model_version"]) == VERSIONS
        assert [s for s in w.status if s[3].get("event") == "model_refused"][0][1] == "error"
        assert list(cache.iterdir()) == [current]
    finally:
        codes = {k: stop_node(p) for k, p in procs.items()}
        w.close()
    assert codes == {"learner": 0, "policy": 0}, (codes, logs_text())
