"""Bags as rosbag2 writes them, read by :class:`drgmm_ros.bags.Bag` and played by ``drgmm bag play``.

The bags are written here as each rosbag2 version writes them (ros2/rosbag2's rosbag2_storage yaml and qos code,
the sqlite3 and mcap storage plugins): metadata.yaml of versions 4 (Foxy) to 9 (Jazzy) as yaml-cpp emits it, the
QoS profiles as a YAML string with integer enums (4-8) or a structured list with enum names (9), the storage's own
QoS string (integers before Jazzy, names from Jazzy), sqlite3 files of the Foxy, Humble and Iron-on schemas written
with sqlite3 directly, mcap files written with rosbags' mcap writer. Every message carries its own id; the tests
assert the exact sequence of ids that arrives.
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from rosutil import DEADLINE, ThreadedParticipant, drgmm_cmd, ros_env, wait_for  # noqa: I001

from drgmm_ros import bags  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

STRING = "std_msgs/msg/String"
CONTEXT = "drgmm_interfaces/msg/Context"
INFINITE = (9223372036, 854775807)
FOXY_FASTDDS_INFINITE = (2147483647, 4294967295)  # what Foxy's rmw_fastrtps reported for "infinite"
T0 = 1_700_000_000_000_000_000
DISTRO = {4: "foxy", 5: "humble", 6: "rolling", 7: "iron", 8: "rolling", 9: "jazzy"}
TOPIC_PREFIX = f"/drgmm_test_bags_{os.getpid()}"

#: rmw's enum values (rmw/types.h), as metadata versions < 9 and the storage before Jazzy write them
ENUMS = {"history": {"system_default": 0, "keep_last": 1, "keep_all": 2, "unknown": 3},
         "reliability": {"system_default": 0, "reliable": 1, "best_effort": 2, "unknown": 3},
         "durability": {"system_default": 0, "transient_local": 1, "volatile": 2, "unknown": 3},
         "liveliness": {"system_default": 0, "automatic": 1, "manual_by_topic": 3, "unknown": 4}}


def profile(reliability="reliable", durability="volatile", history="unknown", depth=0, infinite=INFINITE) -> dict:
    """One offered QoS profile as ``ros2 bag record`` stores a discovered publisher's (history unknown, depth 0)."""
    return {"history": history, "depth": depth, "reliability": reliability, "durability": durability,
            "infinite": infinite}


def qos_items(profiles: list[dict], names: bool) -> list[list[tuple[str, object]]]:
    """The profiles as rosbag2 encodes them: (key, value) pairs in its order, enums as names or integers."""
    def enum(kind: str, value: str) -> object:
        return value if names else ENUMS[kind][value]

    out = []
    for p in profiles:
        t = {"sec": p["infinite"][0], "nsec": p["infinite"][1]}
        out.append([("history", enum("history", p["history"])), ("depth", p["depth"]),
                    ("reliability", enum("reliability", p["reliability"])),
                    ("durability", enum("durability", p["durability"])), ("deadline", t), ("lifespan", t),
                    ("liveliness", enum("liveliness", "automatic")), ("liveliness_lease_duration", t),
                    ("avoid_ros_namespace_conventions", False)])
    return out


def _scalar(v: object) -> str:
    return "false" if v is False else "true" if v is True else str(v)


def qos_block(profiles: list[dict], names: bool, indent: int = 0) -> list[str]:
    """yaml-cpp's block output of the profile sequence, each line indented by ``indent``."""
    pad = " " * indent
    lines = []
    for items in qos_items(profiles, names):
        for k, (key, value) in enumerate(items):
            head = "- " if k == 0 else "  "
            if isinstance(value, dict):
                lines.append(f"{pad}{head}{key}:")
                lines += [f"{pad}    {sk}: {sv}" for sk, sv in value.items()]
            else:
                lines.append(f"{pad}{head}{key}: {_scalar(value)}")
    return lines


def qos_string(profiles: list[dict], names: bool) -> str:
    """The offered_qos_profiles string of the storage (and of metadata versions 4-8): YAML::Dump of the sequence."""
    return "\n".join(qos_block(profiles, names))


def metadata_yaml(version: int, storage: str, files: list[tuple[str, list[int]]], topics: list[dict],
                  compression: tuple[str, str] = ("", "")) -> str:
    """metadata.yaml as rosbag2 of metadata ``version`` writes it. ``files``: (name, timestamps of its messages);
    ``topics``: name, type, count, profiles (metadata's), hash."""
    stamps = [t for _, ts in files for t in ts]
    start, end = (min(stamps), max(stamps)) if stamps else (0, 0)
    out = ["rosbag2_bagfile_information:", f"  version: {version}", f"  storage_identifier: {storage}"]
    if version <= 4:
        out += ["  relative_file_paths:", *[f"    - {n}" for n, _ in files]]
    out += ["  duration:", f"    nanoseconds: {end - start}", "  starting_time:",
            f"    nanoseconds_since_epoch: {start}", f"  message_count: {len(stamps)}",
            "  topics_with_message_count:" + ("" if topics else " []")]
    for t in topics:
        out += ["    - topic_metadata:", f"        name: {t['name']}", f"        type: {t['type']}",
                "        serialization_format: cdr"]
        if version >= 9:
            out += ["        offered_qos_profiles:" + ("" if t["qos"] else " []"),
                    *qos_block(t["qos"], True, 10)]
        else:
            out.append(f"        offered_qos_profiles: {json.dumps(qos_string(t['qos'], False))}")
        if version >= 7:
            out.append(f"        type_description_hash: {t.get('hash') or json.dumps('')}")
        out.append(f"      message_count: {t['count']}")
    out += [f"  compression_format: {json.dumps(compression[0])}", f"  compression_mode: {json.dumps(compression[1])}"]
    if version >= 5:
        out += ["  relative_file_paths:", *[f"    - {n}" for n, _ in files], "  files:"]
        for n, ts in files:
            s, e = (min(ts), max(ts)) if ts else (0, 0)
            out += [f"    - path: {n}", "      starting_time:", f"        nanoseconds_since_epoch: {s}",
                    "      duration:", f"        nanoseconds: {e - s}", f"      message_count: {len(ts)}"]
    if version >= 6:
        out.append("  custom_data: ~")
    if version >= 8:
        out.append(f"  ros_distro: {DISTRO[version]}")
    return "\n".join(out) + "\n"


def store() -> object:
    return bags.typestore([STRING, CONTEXT])


def encode(st: object, msgtype: str, ident: int) -> bytes:
    """A message carrying ``ident``: String data ``"<ident>"``, Context values ``[ident]``."""
    import numpy as np

    cls = st.types[msgtype]
    msg = cls(data=str(ident)) if msgtype == STRING else cls(
        header=st.types["std_msgs/msg/Header"](stamp=st.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                               frame_id="table"),
        values=np.array([float(ident)]), names=["id"])
    return bytes(st.serialize_cdr(msg, msgtype))


def ident_of(msg: object) -> int:
    return int(msg.data) if hasattr(msg, "data") else int(msg.values[0])


def write_db3(path: Path, version: int, topics: list[dict], msgs: list[tuple[int, int, bytes]],
              storage_names: bool, compress=None) -> None:
    """One sqlite3 file of the schema the rosbag2 of metadata ``version`` creates: Foxy (topics, messages),
    Humble (+ schema, metadata; schema 3), Iron on (+ message_definitions, type hashes; schema 4). ``msgs``:
    (topic index, t_ns, CDR)."""
    db = sqlite3.connect(path)
    hashed = version >= 7
    if version >= 5:
        db.execute("CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL)")
        db.execute("INSERT INTO schema VALUES (?, ?)", (4 if hashed else 3, DISTRO[version]))
        db.execute("CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, "
                   "metadata TEXT NOT NULL)")
    db.execute("CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
               "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL"
               + (", type_description_hash TEXT NOT NULL)" if hashed else ")"))
    if hashed:
        db.execute("CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, "
                   "encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL, "
                   "type_description_hash TEXT NOT NULL)")
    db.execute("CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, "
               "timestamp INTEGER NOT NULL, data BLOB NOT NULL)")
    db.execute("CREATE INDEX timestamp_idx ON messages (timestamp ASC)")
    for k, t in enumerate(topics):
        row = [k + 1, t["name"], t["type"], "cdr", qos_string(t.get("storage_qos", t["qos"]), storage_names)]
        db.execute(f"INSERT INTO topics VALUES ({','.join('?' * (len(row) + hashed))})",
                   row + ([t.get("hash", "")] if hashed else []))
    db.executemany("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)",
                   [(k + 1, t_ns, compress(data) if compress else data) for k, t_ns, data in msgs])
    db.commit()
    db.close()


def write_mcap(path: Path, topics: list[dict], msgs: list[tuple[int, int, bytes]], storage_names: bool,
               st: object, compress=None) -> None:
    """One mcap file with a channel per topic (its ``offered_qos_profiles`` metadata as the storage writes it),
    through rosbags' mcap writer (which names the file after its directory)."""
    from rosbags.interfaces import Connection, ConnectionExtRosbag2, MessageDefinition, MessageDefinitionFormat
    from rosbags.rosbag2.enums import CompressionMode
    from rosbags.rosbag2.storage_mcap import McapWriter

    tmp = path.parent / f".{path.stem}"
    tmp.mkdir()
    w = McapWriter(tmp, CompressionMode.NONE)
    conns, seen = [], set()
    for k, t in enumerate(topics):
        text, digest = st.generate_msgdef(t["type"], ros_version=2) if t["type"] in st.fielddefs else ("int32 x\n", "")
        c = Connection(k + 1, t["name"], t["type"], MessageDefinition(MessageDefinitionFormat.MSG, text), digest, 0,
                       ConnectionExtRosbag2("cdr", []), None)
        if t["type"] not in seen:
            w.add_msgtype(c)
            seen.add(t["type"])
        w.add_connection(c, qos_string(t.get("storage_qos", t["qos"]), storage_names))
        conns.append(c)
    for k, t_ns, data in msgs:
        w.write(conns[k], t_ns, compress(data) if compress else data)
    w.close(9, "")
    (tmp / f"{tmp.name}.mcap").rename(path)
    tmp.rmdir()


def write_rosbag2_bag(path: Path, version: int, storage: str, topics: list[dict], files: list[list[tuple]],
                      compression: str = "") -> Path:
    """A bag as rosbag2 of metadata ``version`` records it: ``files`` holds each file's messages as (topic index,
    t_ns, ident); every file declares every topic (rosbag2 creates the known topics in each new file after a
    split); ``compression`` '' | 'file' | 'message' (zstd). Returns ``path``."""
    from backports import zstd

    st = store()
    for t in topics:
        t.setdefault("hash", st.hash_rihs01(t["type"]) if version >= 7 and t["type"] in st.fielddefs else "")
    path.mkdir()
    suffix = ".db3" if storage == "sqlite3" else ".mcap"
    listed = []
    for i, fmsgs in enumerate(files):
        name = f"{path.name}_{i}{suffix}"
        enc = [(k, t_ns, encode(st, topics[k]["type"], ident) if isinstance(ident, int) else ident)
               for k, t_ns, ident in fmsgs]
        squeeze = zstd.compress if compression == "message" else None
        if storage == "sqlite3":
            write_db3(path / name, version, topics, enc, version >= 9, squeeze)
        else:
            write_mcap(path / name, topics, enc, version >= 9, st, squeeze)
        if compression == "file":
            (path / f"{name}.zstd").write_bytes(zstd.compress((path / name).read_bytes()))
            (path / name).unlink()
            name += ".zstd"
        listed.append((name, [t for _, t, _ in fmsgs]))
    for k, t in enumerate(topics):
        t["count"] = sum(1 for f in files for m in f if m[0] == k)
    comp = ("zstd", compression.upper()) if compression else ("", "")
    (path / "metadata.yaml").write_text(metadata_yaml(version, storage, listed, topics, comp))
    return path


def two_topic_bag(path: Path, version: int, storage: str, prefix: str = "", compression: str = "",
                  infinite=INFINITE, context_qos=("best_effort", "transient_local")) -> tuple[Path, dict]:
    """Two topics (String reliable volatile; Context ``context_qos``) over two files, interleaved in time; returns
    the bag and each topic's ids in time order."""
    topics = [{"name": f"{prefix}/chatter", "type": STRING, "qos": [profile(infinite=infinite)]},
              {"name": f"{prefix}/drgmm/context", "type": CONTEXT, "qos": [profile(*context_qos, infinite=infinite)]}]
    msgs = [(i % 2, T0 + 10_000_000 * i, i) for i in range(12)]
    bag = write_rosbag2_bag(path, version, storage, topics, [msgs[:7], msgs[7:]], compression)
    return bag, {topics[0]["name"]: [i for i in range(12) if i % 2 == 0],
                 topics[1]["name"]: [i for i in range(12) if i % 2 == 1]}


def read_ids(bag: Path, topics=None) -> list[tuple[str, int]]:
    st = store()
    return [(m.topic, ident_of(st.deserialize_cdr(m.data, m.msgtype))) for m in bags.iter_raw(bag, topics)]


# ----------------------------------------------------------------------------------------------- reading
@pytest.mark.parametrize("storage", bags.STORAGES)
@pytest.mark.parametrize("version", [4, 5, 6, 7, 8, 9])
def test_reads_every_message_of_each_metadata_version(tmp_path, version, storage):
    infinite = FOXY_FASTDDS_INFINITE if version == 4 else INFINITE
    bag, ids = two_topic_bag(tmp_path / f"v{version}", version, storage, infinite=infinite)
    expected = sorted((i, t) for t, v in ids.items() for i in v)
    assert read_ids(bag) == [(t, i) for i, t in expected]  # time order across the two files
    with bags.Bag(bag) as b:
        assert (b.version, b.storage, len(b.files), b.message_count, b.metadata_message_count) == (
            version, storage, 2, 12, 12)
        chatter, context = b.topics["/chatter"], b.topics["/drgmm/context"]
        assert (chatter.type, chatter.count, context.type, context.count) == (STRING, 6, CONTEXT, 6)
        (q1,), (q2,) = chatter.qos, context.qos
        assert (q1.reliability.name, q1.durability.name, q1.history.name) == ("RELIABLE", "VOLATILE", "UNKNOWN")
        assert (q2.reliability.name, q2.durability.name) == ("BEST_EFFORT", "TRANSIENT_LOCAL")
        assert tuple(q1.deadline) == tuple(q2.liveliness_lease_duration) == INFINITE  # Foxy's read as infinite
        played = {t: bags.qos_from_rosbags(b.topics[t].qos) for t in b.topics}
    # a reliable topic is played keep-all (every message of a burst kept until acknowledged)
    assert (played["/chatter"].reliability.name, played["/chatter"].history.name) == ("RELIABLE", "KEEP_ALL")
    assert (played["/drgmm/context"].reliability.name, played["/drgmm/context"].durability.name,
            played["/drgmm/context"].history.name) == ("BEST_EFFORT", "TRANSIENT_LOCAL", "KEEP_LAST")
    info = bags.bag_info(bag)
    assert (info["message_count"], info["files"], info["duration_ns"]) == (12, 2, 110_000_000)
    assert bags.bag_info(bag / "metadata.yaml") == {**info, "path": str(bag / "metadata.yaml")}
    assert read_ids(bag, ["/drgmm/context"]) == [("/drgmm/context", i) for i in ids["/drgmm/context"]]


@pytest.mark.parametrize("storage", bags.STORAGES)
def test_reads_a_bag_whose_metadata_and_storage_disagree_on_qos(tmp_path, storage):
    """Metadata version 9 lists two publishers (names, structured) where the storage, written when the topic was
    created, holds one (integers, another depth): the messages are read all the same, with the metadata's QoS."""
    topics = [{"name": "/chatter", "type": STRING, "qos": [profile(), profile("best_effort")],
               "storage_qos": [profile(history="keep_last", depth=7)]}]
    bag = write_rosbag2_bag(tmp_path / "mismatch", 9, storage, topics, [[(0, T0 + i, i) for i in range(5)]])
    assert read_ids(bag) == [("/chatter", i) for i in range(5)]
    with bags.Bag(bag) as b:
        ((name, _, _, stored),) = b.files[0].topics.values()  # what the storage file holds: one keep-last 7
        assert (name, [(q.history.name, q.depth) for q in stored]) == ("/chatter", [("KEEP_LAST", 7)])
        assert [q.reliability.name for q in b.topics["/chatter"].qos] == ["RELIABLE", "BEST_EFFORT"]
        assert bags.qos_from_rosbags(b.topics["/chatter"].qos).reliability.name == "BEST_EFFORT"


@pytest.mark.parametrize("storage", bags.STORAGES)
def test_reads_storage_files_without_metadata(tmp_path, storage):
    """A recording that ended before metadata.yaml was written (its split files), and one storage file given as
    the bag: the storage's topics, QoS and messages."""
    bag, ids = two_topic_bag(tmp_path / "crashed", 9, storage)
    (bag / "metadata.yaml").unlink()
    expected = [(t, i) for i, t in sorted((i, t) for t, v in ids.items() for i in v)]
    assert read_ids(bag) == expected
    with bags.Bag(bag) as b:
        assert (b.version, b.metadata_message_count, len(b.files), b.message_count) == (0, None, 2, 12)
        assert [q.reliability.name for q in b.topics["/drgmm/context"].qos] == ["BEST_EFFORT"]
    suffix = ".db3" if storage == "sqlite3" else ".mcap"
    assert read_ids(bag / f"crashed_1{suffix}") == expected[7:]
    assert bags.bag_info(bag / f"crashed_0{suffix}")["message_count"] == 7
    (bag / "notes.txt").write_text("x")
    with pytest.raises(bags.BagError, match="all .mcap or all .db3"):
        bags.Bag(bag / "notes.txt")


@pytest.mark.parametrize("compression", ["file", "message"])
def test_reads_zstd_compressed_bags(tmp_path, compression):
    bag, ids = two_topic_bag(tmp_path / f"zstd_{compression}", 5, "sqlite3", compression=compression)
    assert [i for _, i in read_ids(bag)] == list(range(12))
    assert bags.bag_info(bag)["message_count"] == 12


def test_empty_bag_and_bad_bags(tmp_path):
    topics = [{"name": "/chatter", "type": STRING, "qos": [profile()]}]
    for storage in bags.STORAGES:
        empty = write_rosbag2_bag(tmp_path / f"empty_{storage}", 9, storage, topics, [[]])
        assert read_ids(empty) == [] and bags.bag_info(empty)["message_count"] == 0
        assert bags.bag_info(empty)["topics"]["/chatter"]["count"] == 0
    missing = write_rosbag2_bag(tmp_path / "missing", 8, "mcap", topics, [[(0, T0, 0)], [(0, T0 + 1, 1)]])
    (missing / "missing_1.mcap").unlink()
    with pytest.raises(bags.BagError, match="missing_1.mcap of metadata.yaml is missing"):
        bags.Bag(missing)
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2]\n")
    with pytest.raises(bags.BagError, match="no rosbag2_bagfile_information"):
        bags.Bag(tmp_path / "junk")


def test_parse_offered_qos_takes_every_form():
    p = profile("best_effort", "transient_local", "keep_last", 5, FOXY_FASTDDS_INFINITE)
    for value in (qos_string([p], False), qos_string([p], True), [dict(i) for i in qos_items([p], True)]):
        (q,) = bags.parse_offered_qos(value)
        assert (q.history.name, q.depth, q.reliability.name, q.durability.name) == (
            "KEEP_LAST", 5, "BEST_EFFORT", "TRANSIENT_LOCAL")
        assert tuple(q.deadline) == INFINITE
    assert bags.parse_offered_qos("") == [] and bags.parse_offered_qos(None) == []
    assert bags.parse_offered_qos("- {history: [") == []  # unreadable: no profile, the player's default


# ----------------------------------------------------------------------------------------------- playing
def run(*args, timeout: float = DEADLINE) -> tuple[int, str, str]:
    p = subprocess.run(drgmm_cmd(*args), env=ros_env(), capture_output=True, text=True, timeout=timeout,
                       stdin=subprocess.DEVNULL)
    return p.returncode, p.stdout, p.stderr


class Listener(ThreadedParticipant):
    """Reliable keep-all subscriptions in a participant of their own, collecting each message's id per topic."""

    def __init__(self, name: str, topics: dict[str, str]) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from drgmm_ros.bags import message_class

        super().__init__(name, threads=1)
        self.got: dict[str, list[int]] = {t: [] for t in topics}
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        for topic, msgtype in topics.items():
            self.node.create_subscription(message_class(msgtype), topic,
                                          lambda m, t=topic: self.got[t].append(ident_of(m)), qos)
        self.start()


def test_play_delivers_every_message_of_a_bag_whose_qos_strings_disagree(tmp_path):
    """A Foxy bag (metadata version 4, sqlite3, Fast DDS's infinities) whose storage QoS strings differ from its
    metadata's: every message of both topics arrives (rosbags' own reader gave none of them); --topics plays one
    topic, exit 0."""
    prefix = f"{TOPIC_PREFIX}/foxy"
    bag, ids = two_topic_bag(tmp_path / "foxy", 4, "sqlite3", prefix, infinite=FOXY_FASTDDS_INFINITE,
                             context_qos=("reliable", "transient_local"))
    db = sqlite3.connect(bag / "foxy_0.db3")
    db.execute("UPDATE topics SET offered_qos_profiles = ?", (qos_string([profile(history="keep_last", depth=3)],
                                                                          False),))
    db.commit()
    db.close()
    listener = Listener("bags_foxy", {f"{prefix}/chatter": STRING, f"{prefix}/drgmm/context": CONTEXT})
    try:
        rc, out, err = run("bag", "play", bag, "--wait-for-subscribers", "--rate", "4")
        assert rc == 0, err
        assert f"played 12 messages from {bag}\n" == out, out
        wait_for(lambda: listener.got == ids, what="every message of both topics")
        rc, out, err = run("bag", "play", bag, "--topics", f"{prefix}/chatter", "--rate", "4")
        assert rc == 0, err
        assert f"played 6 messages from {bag} (6 of its 12: --topics)" in out, out
        want = ids[f"{prefix}/chatter"] * 2
        wait_for(lambda: listener.got[f"{prefix}/chatter"] == want, what="the chatter messages played again")
        assert listener.got[f"{prefix}/drgmm/context"] == ids[f"{prefix}/drgmm/context"]
    finally:
        listener.close()


@pytest.mark.parametrize("storage", bags.STORAGES)
def test_play_burst_of_a_split_bag_reaches_every_reliable_subscriber(tmp_path, storage):
    """3000 messages recorded at one instant over three files: both reliable subscribers (each in a participant
    of its own) get every id, in order."""
    topic = f"{TOPIC_PREFIX}/burst_{storage}"
    n = 3000
    topics = [{"name": topic, "type": STRING, "qos": [profile(history="keep_last", depth=10)]}]
    files = [[(0, T0, i) for i in range(k * 1000, (k + 1) * 1000)] for k in range(3)]
    bag = write_rosbag2_bag(tmp_path / "burst", 9, storage, topics, files)
    listeners = [Listener(f"bags_burst_{storage}_{k}", {topic: STRING}) for k in range(2)]
    try:
        rc, out, err = run("bag", "play", bag, "--wait-for-subscribers")
        assert rc == 0, err
        assert f"played {n} messages" in out, out
        for ls in listeners:  # the player exits after every matched reader acknowledged every message
            # the last id, by its id (one reliable writer, in order: every id before it has come by then)
            wait_for(lambda ls=ls: n - 1 in ls.got[topic], what="the burst's last message")
            assert ls.got[topic] == list(range(n))
    finally:
        for ls in listeners:
            ls.close()


def test_play_errors_and_empty_bags(tmp_path):
    """An empty bag plays nothing and says so (exit 0); a bag that cannot be read to its end, a topic whose type
    is not installed, a listed file that is missing: exit 2 with one line (how many of how many were played)."""
    from backports import zstd

    topics = [{"name": f"{TOPIC_PREFIX}/err/chatter", "type": STRING, "qos": [profile()]}]
    empty = write_rosbag2_bag(tmp_path / "empty", 9, "mcap", topics, [[]])
    no_topics = write_rosbag2_bag(tmp_path / "no_topics", 6, "sqlite3", [], [[]])
    corrupt = write_rosbag2_bag(tmp_path / "corrupt", 8, "sqlite3", topics, [[(0, T0 + i, i) for i in range(6)]],
                                compression="message")
    db = sqlite3.connect(corrupt / "corrupt_0.db3")
    db.execute("UPDATE messages SET data = ? WHERE id = 4", (b"not zstd",))
    db.commit()
    db.close()
    assert zstd.decompress(sqlite3.connect(corrupt / "corrupt_0.db3").execute(
        "SELECT data FROM messages WHERE id = 3").fetchone()[0])  # the others are intact
    unknown = write_rosbag2_bag(tmp_path / "unknown", 9, "sqlite3",
                                [*topics, {"name": "/odd", "type": "nope_msgs/msg/Nothing", "qos": []}],
                                [[(0, T0, 0), (1, T0 + 1, b"\x00\x01\x00\x00\x01\x00\x00\x00")]])
    missing = write_rosbag2_bag(tmp_path / "missing", 7, "mcap", topics, [[(0, T0, 0)], [(0, T0 + 1, 1)]])
    (missing / "missing_0.mcap").unlink()
    overcount = write_rosbag2_bag(tmp_path / "overcount", 5, "sqlite3", topics, [[(0, T0, 0)], [(0, T0 + 1, 1)]])
    meta = overcount / "metadata.yaml"
    meta.write_text(meta.read_text().replace("  message_count: 2\n", "  message_count: 5\n"))
    crashed = write_rosbag2_bag(tmp_path / "crashed", 9, "mcap", topics, [[(0, T0, 0)], [(0, T0 + 1, 1)]])
    (crashed / "metadata.yaml").unlink()
    cases = [
        (("play", empty, "--wait", "0"), 0, "no messages", ""),
        (("play", crashed, "--wait", "0"), 0, "played 2 messages",
         f"warning: {crashed}: no metadata.yaml; playing what its 2 storage files hold"),
        (("play", no_topics, "--wait", "0"), 0, "no messages", ""),
        (("play", overcount, "--wait", "0"), 0, "played 2 messages",
         "warning: " + f"{overcount}: metadata.yaml counts 5 messages, its storage files hold 2"),
        (("info", overcount), 0, "(sqlite3, metadata version 5, 2 files)", ""),
        (("play", corrupt, "--wait", "0"), 2, "played 3 of 6 messages", None),
        (("play", unknown, "--wait", "0"), 2, "nope_msgs/msg/Nothing", None),
        (("play", missing, "--wait", "0"), 2, "missing_0.mcap of metadata.yaml is missing", None),
    ]
    with ThreadPoolExecutor(3) as pool:
        results = list(pool.map(lambda c: run("bag", *c[0]), cases))
    for (args, code, needle, warning), (rc, out, err) in zip(cases, results):
        assert rc == code, (args, rc, out, err)
        assert "Traceback" not in err, err
        if code == 0:
            assert needle in out, (args, out)
            assert (warning in err) if warning else not err.strip(), (args, err)
        else:
            lines = err.strip("\n").split("\n")
            assert len(lines) == 1 and lines[0].startswith("drgmm: error: ") and needle in lines[0], (args, err)
    assert "/odd" in results[6][2]  # the error names the topic
