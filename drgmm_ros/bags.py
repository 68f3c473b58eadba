"""rosbag2 bags (metadata.yaml + mcap or sqlite3, CDR messages), written with the ``rosbags`` library and read as
rosbag2 reads them.

What ``ros2 bag`` writes and reads, without rosbag2 itself:

* message types are named as ROS names them (``drgmm_interfaces/msg/Context``); their definitions are taken
  from the ``.msg`` files of the installed ROS packages (``share/<pkg>/msg/<Type>.msg`` under every prefix of
  ``AMENT_PREFIX_PATH``, the venv, or the prefix the Python package was imported from), registered in a rosbags
  type store, so the project's own ``drgmm_interfaces`` types work like the standard ones. The store gives the
  bag's message definitions (mcap schemas, the sqlite3 ``message_definitions`` table) and the
  ``type_description_hash`` (RIHS01, equal to the one rosidl generates);
* the data are the CDR bytes ``rclpy.serialization.serialize_message`` produces (or that a raw subscription
  receives), stored as they are;
* reading (:class:`Bag`) takes every bag rosbag2 wrote: metadata.yaml of versions 1 to 9 (the QoS profiles as the
  YAML string of versions 4-8 or the structured list of 9, Foxy's "infinite" durations), sqlite3 files of every
  schema and mcap files, one or several, compressed or not, and matches the storage's messages to the topics by
  name only (as rosbag2 does; rosbags' reader also compares the QoS strings and drops a topic's messages when
  metadata.yaml and the storage disagree on them).

Helpers for tests and tools: :func:`write_bag` / :func:`read_bag` take and give rclpy message objects;
:class:`BagWriter` writes raw CDR; :func:`bag_info` summarises a bag. rclpy is imported only where messages are
(de)serialized; the type lookup needs only the installed ``.msg`` files.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import shutil
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

from drgmm_core.errors import DrgmmError, error_line

STORAGES = ("mcap", "sqlite3")
BAG_VERSION = 9  # the rosbag2 metadata version Jazzy writes


class BagError(DrgmmError):
    """A bag that cannot be written or read, or a message type that is not installed."""


# ------------------------------------------------------------------ type names and definitions
def type_name(msg_or_cls: Any) -> str:
    """``pkg/msg/Type`` of an rclpy message instance or class."""
    cls = msg_or_cls if isinstance(msg_or_cls, type) else type(msg_or_cls)
    parts = cls.__module__.split(".")
    if len(parts) < 2 or parts[1] not in ("msg", "srv", "action"):
        raise BagError(f"{cls!r} is not a ROS message class")
    return f"{parts[0]}/{parts[1]}/{cls.__name__}"


def normalize_type(name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``."""
    parts = [p for p in name.strip().split("/") if p]
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(p.replace("_", "").isalnum() for p in parts):
        raise BagError(f"{name!r} is not a message type name (pkg/msg/Type)")
    return "/".join(parts)


def message_class(name: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (the package must be installed)."""
    pkg, kind, typ = normalize_type(name).split("/")
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
        return getattr(module, typ)
    except (ImportError, AttributeError):
        raise BagError(f"message type {pkg}/{kind}/{typ} is not installed (no Python module {pkg}.{kind}.{typ})") \
            from None


def _prefixes(pkg: str) -> list[Path]:
    """Install prefixes that may hold ``share/<pkg>``: the ament index, the interpreter, the module's prefix."""
    out: list[Path] = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    out += [Path(sys.prefix), Path(sys.base_prefix)]
    try:  # the prefix of <prefix>/lib/pythonX.Y/site-packages/<pkg> (venv wheels, /opt/ros/jazzy, colcon install)
        spec = importlib.util.find_spec(pkg)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.submodule_search_locations:
        for loc in spec.submodule_search_locations:
            out += list(Path(loc).resolve().parents)[:5]
    return out


def definition_file(name: str) -> Path:
    """The installed ``.msg`` file of ``pkg/msg/Type``."""
    pkg, kind, typ = normalize_type(name).split("/")
    for prefix in _prefixes(pkg):
        f = prefix / "share" / pkg / kind / f"{typ}.msg"
        if f.is_file():
            return f
    raise BagError(f"no definition of {pkg}/{kind}/{typ} found (looked for share/{pkg}/{kind}/{typ}.msg in "
                   f"AMENT_PREFIX_PATH and {sys.prefix})")


def _referenced(fields: list) -> Iterator[str]:
    from rosbags.typesys.base import Nodetype

    for _, desc in fields:
        if desc[0] == Nodetype.NAME:
            yield desc[1]
        elif desc[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE) and desc[1][0][0] == Nodetype.NAME:
            yield desc[1][0][1]


def typestore(type_names: Iterable[str] = (), store: Any = None) -> Any:
    """A rosbags type store holding ``type_names`` and everything they reference, from the installed
    definitions (a new store with only the builtin Time/Duration when ``store`` is None)."""
    from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY) if store is None else store
    new: dict[str, Any] = {}
    todo = [normalize_type(t) for t in type_names]
    while todo:
        name = todo.pop()
        if name in new or name in store.fielddefs:
            continue
        text = definition_file(name).read_text()
        try:
            parsed = get_types_from_msg(text, name)
        except TypesysError as exc:
            raise BagError(f"cannot parse the definition of {name}: {str(exc).splitlines()[0]}") from None
        new.update(parsed)
        for _, (_, fields) in parsed.items():
            todo.extend(_referenced(fields))
    if new:
        try:
            store.register(new)
        except TypesysError as exc:
            raise BagError(str(exc).splitlines()[0]) from None
    return store


# ------------------------------------------------------------------ serialization
def cdr_length(data: bytes, msgtype: str, store: Any = None) -> int:
    """Length of the CDR message at the start of ``data`` (header + payload, padded to 4 bytes).

    ``store``: a rosbags type store to reuse and extend (a :class:`BagWriter` passes its own); a new one when None.
    """
    from rosbags.serde import SerdeError

    msgtype = normalize_type(msgtype)
    store = typestore([msgtype], store)
    if len(data) < 4 or bytes(data[:2]) not in (b"\x00\x00", b"\x00\x01"):
        raise BagError(f"not a CDR message of {msgtype} (bad encapsulation header)")
    msgdef = store.get_msgdef(msgtype)
    func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
    try:
        _, pos = func(memoryview(data)[4:], 0, msgdef.cls, store)
    except (SerdeError, ValueError, IndexError, UnicodeDecodeError, struct.error) as exc:
        raise BagError(f"not a CDR message of {msgtype}: {exc}") from None
    return min(len(data), 4 + (pos + 3) // 4 * 4)


def serialize(msg: Any, store: Any = None) -> bytes:
    """The CDR bytes of an rclpy message, exactly as they travel over DDS.

    ``rclpy.serialization.serialize_message`` returns the RMW's buffer, whose length is the type support's size
    estimate: it can end with bytes that are no part of the message (a reader ignores them, strict readers such
    as rosbags' deserializer do not); they are cut off here.
    """
    from rclpy.serialization import serialize_message

    data = serialize_message(msg)
    return data[:cdr_length(data, type_name(msg), store)]


def deserialize(data: bytes, msgtype: str) -> Any:
    """An rclpy message from CDR bytes of type ``pkg/msg/Type``."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(bytes(data), message_class(msgtype))


# ------------------------------------------------------------------ QoS (rosbags <-> rclpy)
def qos_to_rosbags(profile: Any) -> Any:
    """An rclpy QoSProfile (e.g. of a discovered publisher) as the rosbags Qos stored in the metadata."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def t(d: Any) -> QosTime:
        ns = int(d.nanoseconds)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    def enum(cls: Any, value: Any) -> Any:
        try:
            return cls(int(value))
        except ValueError:
            return cls.UNKNOWN

    return Qos(enum(QosHistory, profile.history), int(profile.depth), enum(QosReliability, profile.reliability),
               enum(QosDurability, profile.durability), t(profile.deadline), t(profile.lifespan),
               enum(QosLiveliness, profile.liveliness), t(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def qos_from_rosbags(profiles: Sequence[Any], depth: int = 100) -> Any:
    """The rclpy QoSProfile a player offers for a topic recorded with ``profiles``: best effort when any recorded
    publisher was (keep-last, at least ``depth``), else reliable with a keep-all history, so that every message
    stays in the writer until each matched reader has acknowledged it (a keep-last history drops the oldest
    unacknowledged message of a burst larger than its depth, which Fast DDS caps at 400); transient local when
    every recorded publisher was (a late subscriber then gets every message played so far)."""
    from rosbags.interfaces import QosDurability, QosReliability

    from .node_utils import matching_qos

    best_effort = any(p.reliability == QosReliability.BEST_EFFORT for p in profiles)
    latched = bool(profiles) and all(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles)
    return matching_qos(best_effort, latched, max(depth, max((int(p.depth) for p in profiles), default=0)),
                        keep_all=not best_effort)


# ------------------------------------------------------------------ writing
def _storage_plugin(storage: str) -> Any:
    from rosbags.rosbag2 import StoragePlugin

    if storage not in STORAGES:
        raise BagError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    return StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3


@dataclass
class BagWriter:
    """A rosbag2 bag being written: ``add_topic`` then ``write`` CDR bytes; ``close`` writes metadata.yaml.

    The bag directory must not exist. Use as a context manager; on an exception the partial bag is removed.
    """

    path: Path
    storage: str = "mcap"
    _writer: Any = None
    _store: Any = None
    _conns: dict[str, Any] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from rosbags.rosbag2 import Writer, WriterError

        self.path = Path(self.path)
        if self.path.exists():
            raise BagError(f"{self.path} exists already (a bag is a new directory)")
        if not self.path.parent.is_dir():
            raise BagError(f"cannot create bag {self.path}: directory {self.path.parent} does not exist")
        try:
            self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=_storage_plugin(self.storage))
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"cannot create bag {self.path}: {str(exc).splitlines()[0]}") from None
        self._store = typestore()

    @property
    def topics(self) -> dict[str, str]:
        return {t: c.msgtype for t, c in self._conns.items()}

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Any] = ()) -> None:
        """Declare ``topic`` of type ``msgtype`` (``pkg/msg/Type``); ``qos``: rosbags Qos of its publishers."""
        msgtype = normalize_type(msgtype)
        if topic in self._conns:
            if self._conns[topic].msgtype != msgtype:
                raise BagError(f"topic {topic} has type {self._conns[topic].msgtype}, not {msgtype}")
            return
        typestore([msgtype], self._store)
        self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=self._store,
                                                         offered_qos_profiles=list(qos))
        self.counts[topic] = 0

    def write(self, topic: str, data: bytes, t_ns: int) -> None:
        """Store one CDR-serialized message received (or sent) at ``t_ns`` (ns since the epoch)."""
        self._writer.write(self._conns[topic], int(t_ns), bytes(data))
        self.counts[topic] += 1

    def write_msg(self, topic: str, msg: Any, t_ns: int) -> None:
        """Serialize an rclpy message (declaring its topic on first use) and store it."""
        if topic not in self._conns:
            self.add_topic(topic, type_name(msg))
        self.write(topic, serialize(msg, self._store), t_ns)

    def close(self) -> None:
        if self._writer is not None:
            w, self._writer = self._writer, None
            w.close()

    def abort(self) -> None:
        if self._writer is not None:
            w, self._writer = self._writer, None
            w.abort()
        shutil.rmtree(self.path, ignore_errors=True)

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, exc_type: Any, *_: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_bag(path: str | Path, messages: Iterable[tuple[str, Any, int]], storage: str = "mcap",
              types: dict[str, str] | None = None) -> Path:
    """Write ``(topic, rclpy message, t_ns)`` triples to a new bag at ``path``; ``types`` optionally declares
    topics (topic -> ``pkg/msg/Type``) up front, e.g. topics with no message. Returns the bag path."""
    with BagWriter(Path(path), storage) as w:
        for topic, msgtype in (types or {}).items():
            w.add_topic(topic, msgtype)
        for topic, msg, t_ns in messages:
            w.write_msg(topic, msg, t_ns)
    return Path(path)


# ------------------------------------------------------------------ reading
#: rmw's infinite duration (sec, nsec), and what the Foxy RMW implementations reported for it (Fast DDS, Connext):
#: rosbag2 reads the latter as infinite, so they are read so here too
INFINITE = (9223372036, 854775807)
_FOXY_INFINITE = ((0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF))


def _qos_enum(cls: Any, value: Any) -> Any:
    """A rosbags QoS enum from a metadata value: the rmw integer (versions < 9) or its lower-case name (9); UNKNOWN
    for anything else."""
    if isinstance(value, str) and value.strip().lstrip("-").isdigit():
        value = int(value)
    if isinstance(value, int) and not isinstance(value, bool):
        try:
            return cls(value)
        except ValueError:
            return cls.UNKNOWN
    if isinstance(value, str):
        return cls.__members__.get(value.strip().upper(), cls.UNKNOWN)
    return cls.UNKNOWN


def _qos_time(value: Any) -> Any:
    from rosbags.interfaces import QosTime

    try:
        t = (int(value["sec"]), int(value["nsec"]))
    except (TypeError, KeyError, ValueError):
        t = (0, 0)
    return QosTime(*(INFINITE if t in _FOXY_INFINITE else t))


def parse_offered_qos(value: Any) -> list[Any]:
    """The rosbags Qos profiles of an ``offered_qos_profiles`` field as any rosbag2 version wrote it: a YAML string
    holding a sequence with integer enums (metadata versions 4-8, the sqlite3 ``topics`` table, the mcap channel
    metadata), the same with enum names (Jazzy's storage), or the structured sequence of metadata version 9.
    Lenient: what cannot be read gives no profile (the player then offers the default), never an error."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    if isinstance(value, str):
        if not value.strip():
            return []
        try:
            value = YAML(typ="safe").load(value)
        except YAMLError:
            return []
    out = []
    for item in value if isinstance(value, list) else []:
        if not isinstance(item, dict):
            continue
        try:
            depth = max(0, int(item.get("depth", 0)))
        except (TypeError, ValueError):
            depth = 0
        out.append(Qos(_qos_enum(QosHistory, item.get("history")), depth,
                       _qos_enum(QosReliability, item.get("reliability")),
                       _qos_enum(QosDurability, item.get("durability")), _qos_time(item.get("deadline")),
                       _qos_time(item.get("lifespan")), _qos_enum(QosLiveliness, item.get("liveliness")),
                       _qos_time(item.get("liveliness_lease_duration")),
                       bool(item.get("avoid_ros_namespace_conventions", False))))
    return out


def _normalized_qos(profiles: Sequence[Any]) -> list[Any]:
    """rosbags' parsed profiles with the Foxy infinities read as infinite."""
    from rosbags.interfaces import QosTime

    def t(q: Any) -> Any:
        return QosTime(*INFINITE) if tuple(q) in _FOXY_INFINITE else q

    return [p._replace(deadline=t(p.deadline), lifespan=t(p.lifespan),
                       liveliness_lease_duration=t(p.liveliness_lease_duration)) for p in profiles]


def _lenient_type(name: str) -> str:
    try:
        return normalize_type(name)
    except BagError:
        return name


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    t_ns: int
    data: bytes


@dataclass
class BagTopic:
    """One topic of a bag: ``type`` (``pkg/msg/Type``), ``count`` (the messages its storage files hold, which is
    what a player publishes), ``qos`` (rosbags Qos of the recorded publishers: metadata.yaml's, else the storage's),
    ``serialization_format``."""

    name: str
    type: str
    count: int = 0
    qos: list = field(default_factory=list)
    serialization_format: str = "cdr"


class _Sqlite3File:
    """One sqlite3 storage file of any rosbag2 schema (1: no QoS column; 2: Foxy/Galactic; 3: + schema and
    metadata tables, Humble; 4: + type hashes and message definitions, Iron on), opened read-only."""

    def __init__(self, path: Path) -> None:
        import sqlite3

        self.path = path
        # immutable: no lock, no journal, nothing written; a leftover write-ahead log is only read in "ro" mode
        mode = "mode=ro" if Path(f"{path}-wal").exists() else "immutable=1"
        try:
            self.db = sqlite3.connect(f"{path.resolve().as_uri()}?{mode}", uri=True)
            tables = {r[0] for r in self.db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if not {"topics", "messages"} <= tables:
                raise BagError(f"{path.name} is not a rosbag2 sqlite3 file (no topics and messages tables)")
            cols = {r[1] for r in self.db.execute("PRAGMA table_info(topics)")}
            qos = "topics.offered_qos_profiles" if "offered_qos_profiles" in cols else "''"
            rows = self.db.execute(
                f"SELECT topics.id, topics.name, topics.type, topics.serialization_format, {qos}, COUNT(messages.id)"
                " FROM topics LEFT JOIN messages ON messages.topic_id = topics.id GROUP BY topics.id ORDER BY topics.id"
            ).fetchall()
        except sqlite3.Error as exc:
            self.close()
            raise BagError(f"cannot read {path}: {exc}") from None
        self.topics = {int(i): (str(n), str(t), str(f), parse_offered_qos(q)) for i, n, t, f, q, _ in rows}
        self.counts = {int(r[0]): int(r[5]) for r in rows}

    def span(self, ids: Sequence[int]) -> tuple[int, int] | None:
        marks = ",".join("?" * len(ids))
        row = self.db.execute(f"SELECT MIN(timestamp), MAX(timestamp) FROM messages WHERE topic_id IN ({marks})",
                              list(ids)).fetchone() if ids else None
        return None if row is None or row[0] is None else (int(row[0]), int(row[1]))

    def messages(self, ids: Sequence[int]) -> Iterator[tuple[int, int, bytes]]:
        marks = ",".join("?" * len(ids))
        cur = self.db.execute(f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({marks}) "
                              "ORDER BY timestamp, id", list(ids))
        for cid, t_ns, data in cur:
            yield int(cid), int(t_ns), bytes(data)

    def close(self) -> None:
        db, self.db = getattr(self, "db", None), None
        if db is not None:
            db.close()


class _McapFile:
    """One mcap storage file (rosbags' reader: chunked or not, lz4/zstd chunks, with or without a summary)."""

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2 import ReaderError
        from rosbags.rosbag2.storage_mcap import McapReader

        self.path = path
        self.reader = McapReader(path)
        try:
            self.reader.open()
        except (ReaderError, OSError, ValueError, KeyError, IndexError, struct.error) as exc:
            raise BagError(f"cannot read {path}: {error_line(exc)}") from None
        self.conns = {c.id: c for c in self.reader.connections}
        self.topics = {c.id: (c.topic, c.msgtype, c.ext.serialization_format,
                              _normalized_qos(c.ext.offered_qos_profiles)) for c in self.conns.values()}
        self.counts = {c.id: int(c.msgcount) for c in self.conns.values()}

    def span(self, ids: Sequence[int]) -> tuple[int, int] | None:
        stats = self.reader.statistics
        if not ids or stats is None or not any(self.counts.get(i) for i in ids):
            return None
        return int(stats.start_time), int(stats.end_time)

    def messages(self, ids: Sequence[int]) -> Iterator[tuple[int, int, bytes]]:
        for conn, t_ns, data in self.reader.messages([self.conns[i] for i in ids]):
            yield conn.id, int(t_ns), bytes(data)

    def close(self) -> None:
        reader, self.reader = self.reader, None
        if reader is not None:
            reader.close()


_STORAGE_FILES = {"sqlite3": _Sqlite3File, "mcap": _McapFile}
_SUFFIXES = {".db3": "sqlite3", ".mcap": "mcap"}


def _zstd() -> Any:
    if sys.version_info >= (3, 14):
        from compression import zstd
    else:
        from backports import zstd
    return zstd


class Bag:
    """A rosbag2 bag opened for reading, as rosbag2 reads it: the topics and their QoS from ``metadata.yaml`` (any
    version, 1 to 9), the messages from every storage file it lists, in time order across the files, each matched
    to its topic by name (rosbags' own reader also matches the QoS strings and the type hash, which metadata.yaml and
    the storage of bags that rosbag2 recorded do not always agree on, and then reads none of that topic's messages).
    A topic only the storage has is read too. Nothing in the bag is changed.

    ``path`` may also be one storage file, or a directory of storage files without metadata.yaml (a recording
    that ended before rosbag2 wrote it): the topics and QoS are then the storage's, in the order of the files' split
    indexes.

    Attributes: ``path``, ``version`` (0: no metadata.yaml), ``storage``, ``compression`` (``''``, ``'file'``,
    ``'message'``), ``topics`` (name -> :class:`BagTopic`), ``message_count`` (what the storage holds),
    ``metadata_message_count`` (what metadata.yaml says; None without one). Use as a context manager.
    """

    def __init__(self, path: str | Path) -> None:
        from pathlib import PurePath

        self.path = p = Path(path)
        if not p.exists():
            raise BagError(f"no bag at {p}")
        if p.is_file() and p.name == "metadata.yaml":
            p = p.parent
        if p.is_file():  # one storage file, as ros2 bag play takes an mcap file
            meta, p = _storage_only(p.parent, [p]), p.parent
        elif (p / "metadata.yaml").is_file():
            meta = _read_metadata(p)
        else:  # a recording that ended before rosbag2 wrote its metadata.yaml: its storage files
            files = sorted((f for f in p.iterdir() if f.suffix in _SUFFIXES and f.is_file()), key=_split_index)
            if not files:
                raise BagError(f"{p} is not a rosbag2 bag (no metadata.yaml and no .mcap or .db3 file)")
            meta = _storage_only(p, files)
        self.version = meta["version"]
        names = [PurePath(str(f)).name for f in meta["relative_file_paths"]]
        self.storage = meta["storage"] or next((_SUFFIXES[s] for n in names for s in _SUFFIXES if s in n), "")
        if self.storage not in _STORAGE_FILES:
            raise BagError(f"bag {p}: storage {self.storage!r} is not supported (mcap or sqlite3)")
        self.compression = meta["compression_mode"]
        if self.compression and meta["compression_format"] != "zstd":
            raise BagError(f"bag {p}: compression {meta['compression_format']!r} is not supported (zstd)")
        missing = [n for n in names if not (p / n).is_file()]
        if missing:
            raise BagError(f"bag {p}: file {', '.join(missing)} of metadata.yaml is missing")
        self.metadata_message_count = meta["message_count"]
        self.topics: dict[str, BagTopic] = {}
        for name, typ, fmt, qos in meta["topics"]:
            t = self.topics.setdefault(name, BagTopic(name, _lenient_type(typ), 0, [], fmt))
            t.qos += qos
        self._tmp: Any = None
        self.files: list[Any] = []
        try:
            for n in names:
                self.files.append(_STORAGE_FILES[self.storage](self._storage_file(p / n)))
            self._merge_topics()
        except BaseException:
            self.close()
            raise

    def _storage_file(self, path: Path) -> Path:
        """``path``, or its decompressed copy in a temporary directory (compression mode "file")."""
        if self.compression != "file":
            return path
        import tempfile

        if self._tmp is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="drgmm_bag_")
        out = Path(self._tmp.name) / (path.stem if path.suffix == ".zstd" else path.name)
        try:
            with path.open("rb") as src, _zstd().open(src, "rb") as z, out.open("wb") as dst:
                shutil.copyfileobj(z, dst)
        except Exception as exc:  # noqa: BLE001 - zstd's errors: one line
            raise BagError(f"cannot decompress {path}: {error_line(exc)}") from None
        return out

    def _merge_topics(self) -> None:
        for f in self.files:
            for cid, (name, typ, fmt, qos) in f.topics.items():
                t = self.topics.get(name)
                if t is None:
                    t = self.topics[name] = BagTopic(name, _lenient_type(typ), 0, list(qos), fmt)
                elif _lenient_type(typ) != t.type:
                    raise BagError(f"bag {self.path}: topic {name} is {t.type} in metadata.yaml but {typ} in "
                                   f"{f.path.name}")
                elif not t.qos:
                    t.qos = list(qos)
                t.count += f.counts.get(cid, 0)
        bad = sorted({f"{t.name} ({t.serialization_format})" for t in self.topics.values()
                      if t.serialization_format != "cdr"})
        if bad:
            raise BagError(f"bag {self.path}: serialization format of {', '.join(bad)} is not supported (cdr)")

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def _ids(self, f: Any, topics: Iterable[str] | None) -> list[int]:
        wanted = None if topics is None else set(topics)
        return [cid for cid, (name, *_) in f.topics.items() if wanted is None or name in wanted]

    def span(self) -> tuple[int, int] | None:
        """(first, last) time in ns of the bag's messages; None when it has none."""
        spans = [s for f in self.files if (s := f.span(list(f.topics))) is not None]
        return (min(s[0] for s in spans), max(s[1] for s in spans)) if spans else None

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """The messages of ``topics`` (all when None) as raw CDR, in time order; equal times in the order of the
        files, and within a file in the order stored."""
        import heapq

        from rosbags.rosbag2 import ReaderError

        topics = None if topics is None else list(topics)

        def stream(i: int, f: Any, ids: list[int]) -> Iterator[tuple[int, int, int, str, bytes]]:
            names = {cid: v[0] for cid, v in f.topics.items()}
            for k, (cid, t_ns, data) in enumerate(f.messages(ids)):
                yield t_ns, i, k, names[cid], data

        streams = [stream(i, f, ids) for i, f in enumerate(self.files) if (ids := self._ids(f, topics))]
        unzip = _zstd().decompress if self.compression == "message" else None
        try:
            for t_ns, _, _, name, data in heapq.merge(*streams):
                yield BagMessage(name, self.topics[name].type, t_ns, unzip(data) if unzip else data)
        except (ReaderError, OSError, ValueError, KeyError, IndexError, struct.error) as exc:
            raise BagError(f"cannot read bag {self.path}: {error_line(exc)}") from None
        except Exception as exc:  # sqlite3.Error, zstd's errors
            if isinstance(exc, BagError):
                raise
            raise BagError(f"cannot read bag {self.path}: {error_line(exc)}") from None

    def close(self) -> None:
        for f in self.files:
            f.close()
        self.files = []
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> "Bag":
        return self

    def __exit__(self, *_: Any) -> None:
        self.close()


def _split_index(f: Path) -> tuple[int, str]:
    """The split index of ``<bag>_<index>.<ext>`` (rosbag2's file names) for ordering a bag's files."""
    tail = f.stem.rsplit("_", 1)[-1]
    return (int(tail) if tail.isdigit() else -1, f.name)


def _storage_only(root: Path, files: Sequence[Path]) -> dict[str, Any]:
    """What :func:`_read_metadata` gives, for storage files without metadata.yaml."""
    kinds = {_SUFFIXES.get(f.suffix, "") for f in files}
    if len(kinds) != 1 or "" in kinds:
        raise BagError(f"{root}: the storage files must be all .mcap or all .db3 ({', '.join(f.name for f in files)})")
    return {"version": 0, "storage": kinds.pop(), "relative_file_paths": [f.name for f in files],
            "compression_mode": "", "compression_format": "", "message_count": None, "topics": []}


def _read_metadata(p: Path) -> dict[str, Any]:
    """metadata.yaml of any version, normalised: version, storage, relative_file_paths, compression_mode
    (lower case, '' for none), compression_format, message_count, topics as (name, type, serialization_format,
    [Qos])."""
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    f = p / "metadata.yaml"
    try:
        doc = YAML(typ="safe").load(f.read_text(encoding="utf-8"))
    except (YAMLError, OSError, UnicodeDecodeError) as exc:
        raise BagError(f"cannot read {f}: {error_line(exc)}") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{f} has no rosbag2_bagfile_information")
    try:
        version = int(info.get("version", 0))
        files = info.get("relative_file_paths") or []
        if not isinstance(files, list):
            raise ValueError("relative_file_paths is not a list")
        topics = []
        for entry in info.get("topics_with_message_count") or []:
            tm = entry["topic_metadata"]
            topics.append((str(tm["name"]), str(tm["type"]), str(tm.get("serialization_format") or "cdr"),
                           parse_offered_qos(tm.get("offered_qos_profiles"))))
        mode = str(info.get("compression_mode") or "").strip().lower()
        return {"version": version, "storage": str(info.get("storage_identifier") or ""),
                "relative_file_paths": [str(x) for x in files],
                "compression_mode": "" if mode == "none" else mode,
                "compression_format": str(info.get("compression_format") or "").strip().lower(),
                "message_count": int(info.get("message_count") or 0), "topics": topics}
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise BagError(f"{f} is not rosbag2 metadata: {error_line(exc)}") from None


def iter_raw(path: str | Path, topics: Sequence[str] | None = None) -> Iterator[BagMessage]:
    """The bag's messages in time order as raw CDR (only ``topics`` when given)."""
    with Bag(path) as bag:
        yield from bag.messages(topics)


def read_bag(path: str | Path, topics: Sequence[str] | None = None) -> list[tuple[str, Any, int]]:
    """``(topic, rclpy message, t_ns)`` triples in time order (the inverse of :func:`write_bag`)."""
    from rclpy.serialization import deserialize_message

    classes: dict[str, type] = {}
    out = []
    for m in iter_raw(path, topics):
        if m.msgtype not in classes:
            classes[m.msgtype] = message_class(m.msgtype)
        out.append((m.topic, deserialize_message(m.data, classes[m.msgtype]), m.t_ns))
    return out


def bag_info(path: str | Path) -> dict[str, Any]:
    """Storage, metadata version, start and duration of the messages, ``message_count`` (what the storage holds:
    what ``drgmm bag play`` publishes), ``metadata_message_count`` (what metadata.yaml says) and the topics
    (type, count, QoS) of a bag."""
    with Bag(path) as bag:
        span = bag.span()
        return {"path": str(path), "storage": bag.storage, "version": bag.version,
                "start_ns": span[0] if span else 0, "duration_ns": span[1] - span[0] if span else 0,
                "message_count": bag.message_count, "metadata_message_count": bag.metadata_message_count,
                "files": len(bag.files),
                "topics": {t.name: {"type": t.type, "count": t.count, "qos": list(t.qos)}
                           for t in bag.topics.values()}}
