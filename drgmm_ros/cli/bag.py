"""``drgmm bag record|play|info``: the stand-ins for ``ros2 bag`` (rosbag2 bags, mcap or sqlite3, CDR)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from drgmm_core import cli as core
from drgmm_core.errors import DrgmmError

from .common import CliError, Ros, add_namespace, error_line, sub_qos


def add_parser(b: argparse.ArgumentParser) -> None:
    bsub = b.add_subparsers(dest="action", required=True, parser_class=core.OneLineParser)
    rec = bsub.add_parser("record", help="record topics into a new bag")
    rec.add_argument("topics", nargs="+")
    rec.add_argument("-o", "--output", required=True, help="the bag directory (must not exist)")
    stop = rec.add_mutually_exclusive_group()
    stop.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    stop.add_argument("--count", type=int, default=None, help="stop after N messages (all topics together)")
    rec.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    rec.add_argument("--type", action="append", default=[], metavar="[TOPIC=]TYPE",
                     help="message type (pkg/msg/Type) of TOPIC, or of every topic; default: from the ROS graph")
    rec.add_argument("--discovery-timeout", type=float, default=10.0,
                     help="seconds to wait for a topic's type to appear in the graph")
    add_namespace(rec)
    rec.set_defaults(func=cmd_bag_record)

    play = bsub.add_parser("play", help="publish a bag's messages with their original timing")
    play.add_argument("bag")
    play.add_argument("--rate", type=float, default=1.0, help="speed factor (2 = twice as fast)")
    play.add_argument("--topics", nargs="+", default=None, help="play only these topics")
    play.add_argument("--remap", action="append", default=[], metavar="FROM:=TO", help="publish FROM on TO")
    play.add_argument("--wait", type=float, default=5.0,
                      help="seconds to wait, before playing, until every publisher has matched the subscribers the "
                           "ROS graph shows on its topic (so that nodes already running get every message); 0 = "
                           "play at once")
    play.add_argument("--wait-for-subscribers", action="store_true",
                      help="also require at least one subscriber on every played topic (an error after --wait S)")
    play.add_argument("--clock", type=float, nargs="?", const=40.0, default=None, metavar="HZ",
                      help="publish /clock (rosgraph_msgs/Clock) with the bag's time, at HZ (default 40) and with "
                           "each message, for nodes run with use_sim_time")
    play.add_argument("--ack-timeout", type=float, default=30.0, metavar="S",
                      help="seconds to wait, after the last message (or while a burst fills a publisher's "
                           "history), until every matched reliable subscriber has acknowledged every message; "
                           "an error after S (default 30)")
    add_namespace(play)
    play.set_defaults(func=cmd_bag_play)

    info = bsub.add_parser("info", help="topics, types, counts and duration of a bag")
    info.add_argument("bag")
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=cmd_bag_info)


def _record_types(specs: Sequence[str], topics: Sequence[str], resolve: Callable[[str], str]) -> dict[str, str]:
    from ..bags import normalize_type

    out: dict[str, str] = {}
    for spec in specs:
        if "=" in spec:
            topic, typ = spec.split("=", 1)
            topic = resolve(topic)
            if topic not in topics:
                raise CliError(f"--type {spec}: {topic} is not one of the recorded topics")
            out[topic] = normalize_type(typ)
        else:
            typ = normalize_type(spec)
            for t in topics:
                out.setdefault(t, typ)
    return out


def cmd_bag_record(a: argparse.Namespace) -> None:
    from ..bags import BagWriter, message_class

    if a.duration is not None and not a.duration > 0:
        raise CliError("--duration must be > 0")
    if a.count is not None and a.count < 1:
        raise CliError("--count must be >= 1")
    out = Path(a.output)
    with Ros(a.ros_args, "bag_record", a.namespace) as ros:
        topics = list(dict.fromkeys(ros.resolve(t) for t in a.topics))
        given = _record_types(a.type, topics, ros.resolve)
        for typ in set(given.values()):
            message_class(typ)  # installed?
        rec = _Recorder(ros, BagWriter(out, a.storage), given, a.count)
        t0 = time.monotonic()
        try:
            while not ros.stopped:
                if len(rec.subs) < len(topics):
                    rec.subscribe([t for t in topics if t not in rec.subs])
                    still = [t for t in topics if t not in rec.subs]
                    if not still:
                        print(f"recording {', '.join(topics)} -> {out}", flush=True)
                    elif time.monotonic() - t0 > a.discovery_timeout:
                        raise CliError(f"unknown type of topic {', '.join(still)}: nothing published within "
                                       f"{a.discovery_timeout:g} s (pass --type TOPIC=pkg/msg/Type)")
                if a.duration is not None and time.monotonic() - t0 >= a.duration:
                    break
                if a.count is not None and rec.total >= a.count:
                    break
                ros.spin(0.05 if a.duration is None else min(0.05, t0 + a.duration - time.monotonic()))
        except BaseException:
            if rec.total:
                rec.writer.close()
            else:
                rec.writer.abort()  # nothing recorded: no bag
            raise
        rec.writer.close()
        counts = ", ".join(f"{t}: {n}" for t, n in rec.writer.counts.items())
        print(f"recorded {rec.total} messages ({counts}) -> {out}", flush=True)


class _Recorder:
    """The subscriptions of ``drgmm bag record``: each topic subscribed (raw CDR) once its type is known."""

    def __init__(self, ros: Ros, writer: Any, given: dict[str, str], count: int | None) -> None:
        self.ros, self.writer, self.given, self.count = ros, writer, given, count
        self.total = 0
        self.subs: dict[str, Any] = {}

    def subscribe(self, pending: Sequence[str]) -> None:
        """Subscribe every topic of ``pending`` whose type is given or seen in the ROS graph."""
        from ..bags import message_class, qos_to_rosbags

        graph = dict(self.ros.node.get_topic_names_and_types())
        for t in pending:
            typ = self.given.get(t)
            if typ is None:
                seen = graph.get(t, [])
                if len(seen) > 1:
                    raise CliError(f"topic {t} has several types ({', '.join(seen)}): pass --type {t}=TYPE")
                typ = seen[0] if seen else None
            if typ is None:
                continue
            cls = message_class(typ)
            infos = self.ros.node.get_publishers_info_by_topic(t)
            self.writer.add_topic(t, typ, [qos_to_rosbags(i.qos_profile) for i in infos])
            self.subs[t] = self.ros.node.create_subscription(cls, t, self._callback(t),
                                                             sub_qos(self.ros.node, t, 100), raw=True)

    def _callback(self, topic: str) -> Callable[[bytes, dict], None]:
        def on_msg(data: bytes, info: dict) -> None:
            if self.count is not None and self.total >= self.count:
                return
            self.writer.write(topic, data, info.get("received_timestamp") or time.time_ns())
            self.total += 1
        return on_msg


def _remaps(specs: Sequence[str], resolve: Callable[[str], str]) -> dict[str, str]:
    out = {}
    for spec in specs:
        if ":=" not in spec:
            raise CliError(f"--remap {spec!r}: expected FROM:=TO")
        src, dst = spec.split(":=", 1)
        out[resolve(src)] = resolve(dst)
    return out


#: seconds the ROS graph must stay unchanged, every subscriber matched, before ``bag play`` starts: discovery brings
#: the peers in over time (a graph seen at once can still lack them), and a subscriber matches the player some time
#: after the player matched it (a message published in between is lost to a volatile subscriber); no DDS interface
#: tells the player when the subscriber's side has matched, so the settle time is the guard (README, "bag play")
SETTLE_S = 3.0
CLOCK_TOPIC = "/clock"


def cmd_bag_play(a: argparse.Namespace) -> None:
    """Publish the bag's messages (:class:`drgmm_ros.bags.Bag`: every message its storage files hold) with their
    timing; fewer published than the selected topics hold, or reliable messages some matched subscriber did not
    acknowledge within ``--ack-timeout``, is an error naming how many were played of how many."""
    from ..bags import Bag, message_class, qos_from_rosbags

    if not (math.isfinite(a.rate) and a.rate > 0):
        raise CliError(f"--rate must be > 0, got {a.rate}")
    if not (math.isfinite(a.wait) and a.wait >= 0):
        raise CliError(f"--wait must be >= 0 s, got {a.wait}")
    if a.clock is not None and not (math.isfinite(a.clock) and a.clock > 0):
        raise CliError(f"--clock must be a positive rate in Hz, got {a.clock}")
    if not (math.isfinite(a.ack_timeout) and a.ack_timeout > 0):
        raise CliError(f"--ack-timeout must be > 0 s, got {a.ack_timeout}")
    with Bag(a.bag) as bag, Ros(a.ros_args, "bag_play", a.namespace) as ros:
        selected = list(bag.topics) if a.topics is None else list(dict.fromkeys(ros.resolve(t) for t in a.topics))
        missing = [t for t in selected if t not in bag.topics]
        if missing:
            raise CliError(f"topic {', '.join(missing)} is not in bag {a.bag} (it has {', '.join(bag.topics)})")
        remap = _remaps(a.remap, ros.resolve)
        expected = sum(bag.topics[t].count for t in selected)
        if bag.metadata_message_count is None:
            print(f"drgmm: warning: {a.bag}: no metadata.yaml; playing what its {len(bag.files)} storage "
                  f"file{'s' if len(bag.files) != 1 else ''} hold", file=sys.stderr, flush=True)
        elif bag.metadata_message_count != bag.message_count:
            print(f"drgmm: warning: {a.bag}: metadata.yaml counts {bag.metadata_message_count} messages, its "
                  f"storage files hold {bag.message_count}; playing the storage's", file=sys.stderr, flush=True)
        if expected == 0:
            print(f"bag {a.bag} holds no messages{' of ' + ', '.join(selected) if a.topics else ''}: "
                  "nothing to play", flush=True)
            return
        classes = {}
        for t in selected:
            try:
                classes[t] = message_class(bag.topics[t].type)
            except DrgmmError as exc:
                raise CliError(f"cannot play topic {t} ({bag.topics[t].count} of the {expected} messages): "
                               f"{exc}") from None
        pubs = {t: ros.node.create_publisher(classes[t], remap.get(t, t), qos_from_rosbags(bag.topics[t].qos))
                for t in selected}
        clock = _clock_publisher(ros) if a.clock is not None else None
        waited = [*pubs.values(), *([clock] if clock is not None else [])]
        short = _wait_matched(ros, waited, a.wait, a.wait_for_subscribers)
        if short and a.wait_for_subscribers:
            raise CliError(f"no subscriber on {', '.join(short)} within {a.wait:g} s")
        if short:
            print(f"drgmm: warning: {', '.join(short)}: not every subscriber matched within {a.wait:g} s; "
                  "playing anyway", file=sys.stderr, flush=True)

        def played(k: int) -> str:
            return f"{k} of {expected} messages of {a.bag}"

        n = _play(ros, pubs, bag.messages(selected), a.rate, clock, a.clock, a.ack_timeout, played)
        if ros.stopped:
            print(f"drgmm: stopped: played {played(n)}", file=sys.stderr, flush=True)
            raise KeyboardInterrupt
        unacked = _unacked(list(pubs.values()), a.ack_timeout)
        if clock is not None:
            _unacked([clock], 1.0)
        if n < expected:
            raise CliError(f"played {played(n)}")
        if unacked:
            raise CliError(f"played {played(n)}, but the subscribers of {', '.join(unacked)} did not "
                           f"acknowledge them all within {a.ack_timeout:g} s")
        held = bag.message_count
        print(f"played {n} messages from {a.bag}" + (f" ({n} of its {held}: --topics)" if n < held else ""),
              flush=True)


def _wait_matched(ros: Ros, publishers: Sequence[Any], wait: float, need_one: bool) -> list[str]:
    """Wait (spinning, at most ``wait`` s) until the graph shows another node (discovery has run: before, an empty
    graph says nothing), every publisher has matched every subscription the graph shows on its topic with a
    compatible QoS (and, with ``need_one``, at least one), and that has held for :data:`SETTLE_S`. Returns the
    topics still short when the time is up ([] when all matched)."""
    def state() -> dict[str, tuple[int, int]]:
        out = {}
        for p in publishers:
            infos = ros.node.get_subscriptions_info_by_topic(p.topic_name)
            present = sum(1 for i in infos if _can_match(p.qos_profile, i.qos_profile))
            out[p.topic_name] = (p.get_subscription_count(), present)
        return out

    me = ros.node.get_fully_qualified_name()
    t0 = time.monotonic()
    last, since = None, t0
    while True:
        now, seen = time.monotonic(), state()
        if seen != last:
            last, since = seen, now
        short = [t for t, (matched, present) in seen.items() if matched < present or (need_one and present == 0)]
        discovered = any(f"{ns.rstrip('/')}/{n}" != me for n, ns in ros.node.get_node_names_and_namespaces())
        if not short and now - since >= min(SETTLE_S, wait) and (discovered or now - t0 >= wait):
            return []
        if now - t0 >= wait:
            return short
        if ros.stopped:
            raise KeyboardInterrupt
        ros.spin(0.02)


def _can_match(pub: Any, sub: Any) -> bool:
    """Whether a subscription of QoS ``sub`` (as the graph reports it) can match a publisher of QoS ``pub``: by the
    two policies a player's publisher sets (rclpy's qos_check_compatible reads the graph's infinite deadline and
    lease duration as set, the publisher's defaults as not, and calls every pair incompatible)."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    if sub.reliability == ReliabilityPolicy.RELIABLE and pub.reliability == ReliabilityPolicy.BEST_EFFORT:
        return False
    return not (sub.durability == DurabilityPolicy.TRANSIENT_LOCAL and pub.durability == DurabilityPolicy.VOLATILE)


def _clock_publisher(ros: Ros) -> Any:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    # reliable: matches the best-effort /clock subscription of use_sim_time (rclpy's and rclcpp's) and reliable ones
    return ros.node.create_publisher(Clock, CLOCK_TOPIC, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))


def _publish_clock(pub: Any, t_ns: int) -> None:
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    pub.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))


def _play(ros: Ros, pubs: dict[str, Any], messages: Any, rate: float, clock: Any, clock_hz: float | None,
          stall_s: float, played: Callable[[int], str]) -> int:
    """Publish the bag's messages with their timing (scaled by ``rate``); with ``clock``, /clock carries the bag's
    time: every 1 / ``clock_hz`` s between messages, and each message's own time just before it. Returns the
    number of messages published; a bag that cannot be read further, or a publisher stalled for ``stall_s``, is a
    CliError saying ``played(n)`` (``"n of N messages of BAG"``)."""
    t_wall0 = t_bag0 = None
    n = 0
    try:
        for m in messages:
            if t_bag0 is None:
                t_bag0 = m.t_ns
                t_wall0 = time.monotonic() + (1.0 / clock_hz if clock is not None else 0.0)  # a first tick first
            due = t_wall0 + (m.t_ns - t_bag0) * 1e-9 / rate
            while clock is not None and not ros.stopped and time.monotonic() < due:
                _publish_clock(clock, min(m.t_ns, t_bag0 + int(max(0.0, time.monotonic() - t_wall0) * rate * 1e9)))
                ros.sleep_until(min(due, time.monotonic() + 1.0 / clock_hz))
            ros.sleep_until(due)
            if ros.stopped:
                break
            if clock is not None:
                _publish_clock(clock, m.t_ns)
            _publish(ros, pubs[m.topic], m.data, stall_s)
            n += 1
    except DrgmmError as exc:
        raise CliError(f"played {played(n)}: {exc}") from None
    return n


def _publish(ros: Ros, pub: Any, data: bytes, stall_s: float) -> None:
    """Publish ``data`` on ``pub``. A reliable player's writer keeps every message until each matched reader has
    acknowledged it (:func:`drgmm_ros.bags.qos_from_rosbags`); when that history is full (a burst larger than the
    DDS resource limits, 5000 samples in Fast DDS), ``publish`` fails after the writer's blocking time: wait for the
    acknowledgements and publish again, for at most ``stall_s`` seconds."""
    from rclpy.duration import Duration

    try:
        from rclpy._rclpy_pybind11 import RCLError
    except ImportError:  # pragma: no cover - another rclpy layout
        RCLError = RuntimeError  # noqa: N806
    end = None
    while True:
        try:
            pub.publish(data)
            return
        except RCLError as exc:
            now = time.monotonic()
            end = now + stall_s if end is None else end
            if ros.stopped:
                raise KeyboardInterrupt from None
            if now >= end:
                raise CliError(f"{pub.topic_name}: cannot publish for {stall_s:g} s ({error_line(exc)})") from None
            pub.wait_for_all_acked(Duration(seconds=min(0.5, end - now)))


def _unacked(publishers: Sequence[Any], timeout: float) -> list[str]:
    """Wait (at most ``timeout`` s in all) until every reliable publisher's messages are acknowledged by each of
    its matched reliable subscribers; the topics still waiting."""
    from rclpy.duration import Duration
    from rclpy.qos import ReliabilityPolicy

    end = time.monotonic() + timeout
    out = []
    for p in publishers:
        if p.qos_profile.reliability == ReliabilityPolicy.RELIABLE and p.get_subscription_count() > 0:
            if not p.wait_for_all_acked(Duration(seconds=max(0.0, end - time.monotonic()))):
                out.append(p.topic_name)
    return out


def cmd_bag_info(a: argparse.Namespace) -> None:
    from ..bags import bag_info

    info = bag_info(a.bag)
    if a.json:
        out = {k: v for k, v in info.items() if k != "topics"}
        out["topics"] = {t: {"type": d["type"], "count": d["count"]} for t, d in info["topics"].items()}
        print(json.dumps(out))
        return
    meta = f"metadata version {info['version']}" if info["version"] else "no metadata.yaml"
    print(f"bag: {info['path']} ({info['storage']}, {meta}, {info['files']} "
          f"file{'s' if info['files'] != 1 else ''})\nduration: {info['duration_ns'] * 1e-9:.3f} s\n"
          f"messages: {info['message_count']}")
    for t, d in info["topics"].items():
        print(f"  {t}  {d['type']}  {d['count']}")
