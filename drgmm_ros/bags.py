"""rosbag2 bags (metadata.yaml + mcap or sqlite3, CDR messages) through the ``rosbags`` library.

What ``ros2 bag`` writes and reads, without rosbag2 itself:

* message types are named as ROS names them (``drgmm_interfaces/msg/Context``); their definitions are taken
  from the ``.msg`` files of the installed ROS packages (``share/<pkg>/msg/<Type>.msg`` under every prefix of
  ``AMENT_PREFIX_PATH``, the venv, or the prefix the Python package was imported from), registered in a rosbags
  type store, so the project's own ``drgmm_interfaces`` types work like the standard ones. The store gives the
  bag's message definitions (mcap schemas, the sqlite3 ``message_definitions`` table) and the
  ``type_description_hash`` (RIHS01, equal to the one rosidl generates);
* the data are the CDR bytes ``rclpy.serialization.serialize_message`` produces (or that a raw subscription
  receives), stored as they are.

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

from drgmm_core.errors import DrgmmError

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
    """The rclpy QoSProfile a player offers for a topic recorded with ``profiles`` (reliability and durability
    kept when every recorded publisher agreed; keep-last ``depth`` unless they kept all)."""
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability

    from .node_utils import matching_qos

    best_effort = any(p.reliability == QosReliability.BEST_EFFORT for p in profiles)
    latched = bool(profiles) and all(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles)
    keep_all = bool(profiles) and all(p.history == QosHistory.KEEP_ALL for p in profiles)
    return matching_qos(best_effort, latched, max(depth, max((int(p.depth) for p in profiles), default=0)), keep_all)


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
@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    t_ns: int
    data: bytes


def _open_reader(path: str | Path) -> Any:
    from rosbags.rosbag2 import Reader, ReaderError

    p = Path(path)
    if not p.exists():
        raise BagError(f"no bag at {p}")
    if not (p / "metadata.yaml").is_file():
        raise BagError(f"{p} is not a rosbag2 bag (no metadata.yaml)")
    try:
        reader = Reader(p)
        reader.open()
    except (ReaderError, OSError, KeyError, ValueError) as exc:
        raise BagError(f"cannot read bag {p}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") \
            from None
    return reader


def iter_raw(path: str | Path, topics: Sequence[str] | None = None) -> Iterator[BagMessage]:
    """The bag's messages in time order as raw CDR (only ``topics`` when given)."""
    from rosbags.rosbag2 import ReaderError

    reader = _open_reader(path)
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        try:
            for conn, t_ns, data in reader.messages(connections=conns):
                yield BagMessage(conn.topic, conn.msgtype, int(t_ns), bytes(data))
        except ReaderError as exc:
            raise BagError(f"cannot read bag {path}: {str(exc).splitlines()[0]}") from None
    finally:
        reader.close()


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
    """Storage, duration, start, message count and the topics (type, count, QoS) of a bag."""
    reader = _open_reader(path)
    try:
        topics = {}
        for c in reader.connections:
            t = topics.setdefault(c.topic, {"type": c.msgtype, "count": 0, "qos": []})
            t["count"] += c.msgcount
            t["qos"] += list(getattr(c.ext, "offered_qos_profiles", []) or [])
        from ruamel.yaml import YAML

        meta = YAML(typ="safe").load((Path(path) / "metadata.yaml").read_text())
        return {"path": str(path), "storage": meta["rosbag2_bagfile_information"].get("storage_identifier"),
                "start_ns": int(reader.start_time) if reader.message_count else 0,
                "duration_ns": int(reader.duration) if reader.message_count else 0,
                "message_count": int(reader.message_count), "topics": topics}
    finally:
        reader.close()
