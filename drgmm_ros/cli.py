"""The ``drgmm`` command: the ROS-free commands of :mod:`drgmm_core.cli` plus the ROS tools.

ROS tools (the venv stand-ins for ``ros2 topic pub|echo``, ``ros2 action send_goal`` and ``ros2 bag record|play``;
bags are rosbag2 bags that ``ros2 bag play`` reads):

    drgmm context pub V1 V2 ... [--once [--plan] | --rate HZ [--times N]] [--names a,b,...] [--frame-id F]
                      [--topic drgmm/context] [--node NAME] [-n NS]
    drgmm context echo [--topic drgmm/context] [--count N] [--timeout S] [--json] [-n NS]
    drgmm act [--context V,...] [--names N,...] [--mode mean|sample] [--dry-run] [--node NAME] [--json] [-n NS]
              [--wait S] [--timeout S]
    drgmm reward ROLLOUT_ID [VALUE] [--term NAME=VALUE[@START[:END]][/FEATURE]]... [--node NAME] [--wait S]
                 [--json] [-n NS]
    drgmm bag record TOPIC... -o BAG [--duration S | --count N] [--storage mcap|sqlite3] [--type [TOPIC=]TYPE]
                     [-n NS]
    drgmm bag play BAG [--rate R] [--topics T...] [--remap FROM:=TO] [--wait S] [--wait-for-subscribers]
                   [--clock [HZ]] [--ack-timeout S] [-n NS]
    drgmm bag info BAG [--json]
    drgmm demo [--episodes 30] [--out build/demo] [--batch-size 10] [--seed S] [--model NAME|FILE]
    drgmm demos from-bag BAG -o DEMOS.npz [--joint-states TOPIC] [--context TOPIC] [--rest-velocity V]
                         [--min-duration S] [--min-rest S] [--skip-returns [RAD]] [--n-steps N] [--label L]
                         [--append] [--urdf PATH]
                         [--tip-frame F] [--tool-offset X Y Z R P YAW] [--joint-names J,...] [--json]
    drgmm teach-sim [--demos 40] [--out build/teach/demos.npz] [--seed S] [--json]

``demos from-bag`` turns a bag recorded while teaching (``sensor_msgs/JointState`` and ``drgmm_interfaces/Context``)
into a demo set (:mod:`drgmm_core.robot.teaching`): one demonstration per motion between rests, each with the latest
context (in the bag's time) before it starts, its poses the forward kinematics of the robot of ``robot.yaml`` (the
policy's: ``--urdf``, ``--tip-frame``, ``--tool-offset``, ``--joint-names`` override it); a bad message is skipped
with a warning. Bringing the arm back to the start between demonstrations is a motion too: pause the recording
meanwhile (a gap in the joint states ends a motion), or ``--skip-returns`` drops the motions that end where the first
one started. ``teach-sim`` is :func:`drgmm_ros.teach_sim.cmd_teach_sim`.

Topic names resolve as a node's do: a relative name (``drgmm/context``, the default) in the tool's namespace
(``--namespace``/``-n``, or ``--ros-args -r __ns:=/arm1``), so ``drgmm context pub ... -n /arm1`` reaches the
policy started with ``__ns:=/arm1`` on ``/arm1/drgmm/context``; an absolute name (``/drgmm/context``) as it is;
``--ros-args -r FROM:=TO`` remaps apply. Bags store the resolved (absolute) names; ``bag play`` publishes them as
recorded (``--remap FROM:=TO`` with TO resolved in the namespace moves a topic elsewhere); before its first message
it waits (up to ``--wait`` s) until its publishers have matched every subscriber the graph shows
(:func:`_wait_matched`), so that the nodes already running get every message, and ``--clock [HZ]`` publishes
``/clock`` with the bag's time (for nodes run with ``use_sim_time``). It plays every message of the selected
topics (:class:`drgmm_ros.bags.Bag`: any rosbag2 bag, Foxy to Jazzy), reliable topics keep-all until each matched
reader has acknowledged; fewer, or unacknowledged, is exit 2 naming how many of how many. ``drgmm act`` sends one
``drgmm_interfaces/action/Act`` goal to ``<node>/act`` (``policy_node/act``, so ``/arm1/policy_node/act`` with
``-n /arm1``): no ``--context`` = the policy's latest context; ``--dry-run`` = plan only; it prints the feedback and
the result and exits 0 when the policy acted, 1 when it answered with no action (or refused the goal, e.g. busy).
``drgmm context pub --once --plan`` prints the policy's answer to the context it published (a policy with
``act_on_context`` plan, the default, plans it and sends nothing to the arm): the plan (points, duration,
component, where the tool's planned path ends) or the no-action reason, found by the context's stamp in the
``<node>`` status (:func:`_answer_to`); it exits 0 when the policy planned (or executed) it, 1 on no action.
``drgmm reward`` gives ``<node>/submit_reward`` (``learner_node/submit_reward``) one rollout's reward, with its
terms for a learner that credits by terms (:func:`reward_term_from_spec`); it exits 0 when the learner journaled
it, 1 when the learner refused it (its reason printed).
Anything after ``--ros-args`` goes to ROS (remaps, ``__ns:=``, log levels). Every error: one line on stderr, exit
status 2. rclpy is imported only by the ROS tools, so the model commands run where ROS is not installed. The ROS
tools take the DDS environment as given (the venv's ``drgmm`` fills in loopback first, :mod:`drgmm_ros.venv_entry`);
``drgmm demo`` and ``drgmm teach-sim`` keep the simulated world they start on loopback, on every install
(:func:`drgmm_ros.env.configure` for their own process and its children, where the user set nothing).
:func:`main` sets one BLAS thread for the process (:func:`drgmm_core.threads.configure_blas`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from drgmm_core import cli as core
from drgmm_core.errors import DrgmmError, DrgmmInputError

ROS_COMMANDS = ("context", "act", "reward", "bag")
DEFAULT_CONTEXT_TOPIC = "drgmm/context"
DEFAULT_POLICY_NODE = "policy_node"
DEFAULT_LEARNER_NODE = "learner_node"
DEFAULT_JOINT_STATES_TOPIC = "joint_states"
#: exit statuses of ``drgmm act``: the policy acted; it answered with no action (or refused the goal); errors are 2
ACTED, NO_ACTION = 0, 1
#: exit statuses of ``drgmm reward``: the learner journaled the reward; it refused it (the reason printed); errors 2
ACCEPTED, REFUSED = 0, 1


class CliError(DrgmmError):
    """An error of a ROS tool (a bad argument, nothing received within a deadline): one line, exit status 2."""


# ----------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The parser of the whole ``drgmm`` command: the model commands of :mod:`drgmm_core.cli` and the ROS tools.

    Returns
    -------
    argparse.ArgumentParser
        ``drgmm`` with the subcommands :data:`drgmm_core.cli.COMMANDS` and ``context``, ``bag``, ``demo``.
    """
    p = core.OneLineParser(prog="drgmm", description="DR-GMM of ProMPs: fit, condition, sample, update, inspect; "
                                                     "ROS 2 tools: context pub/echo, bag record/play/info; demo.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=core.OneLineParser)
    core.add_commands(sub)
    _add_context(sub.add_parser("context", help="publish or print contexts (drgmm_interfaces/Context) over ROS 2"))
    _add_act(sub.add_parser("act", help="send one Act goal to a policy node and print its feedback and result"))
    _add_reward(sub.add_parser("reward", help="give a learner node the reward of one rollout (and its terms) "
                                              "through its ~/submit_reward service"))
    _add_bag(sub.add_parser("bag", help="record, play and inspect rosbag2 bags (mcap or sqlite3, CDR)"))
    d = sub.add_parser("demo", help="the feeding loop with learning: every node its own process over DDS")
    d.add_argument("--episodes", type=int, default=30, help="feeding episodes (one context each)")
    d.add_argument("--out", default="build/demo", help="folder of the learning curve, summary and node logs")
    d.add_argument("--batch-size", type=int, default=10, help="rewarded rollouts per model update")
    d.add_argument("--seed", type=int, default=0, help="seed of the scenes and of the policy's samples")
    d.add_argument("--model", default=None, help="start model: a shipped model's name or a model file (default: "
                   "drgmm_ros.demo.START_MODEL, feeding_mistaught, taught with a 4 cm error that the learner "
                   "removes)")
    d.set_defaults(func=cmd_demo)
    _add_demos(sub.add_parser("demos", help="demo sets from teaching: a bag recorded while teaching -> a demo set"))
    _add_teach_sim(sub.add_parser("teach-sim", help="simulated kinesthetic teaching: camera_sim, perception, "
                                                    "teach_node and a simulated teacher -> a demo set"))
    return p


def _add_namespace(p: argparse.ArgumentParser) -> None:
    p.add_argument("-n", "--namespace", default="",
                   help="namespace the relative topic names resolve in (default: the root, or --ros-args -r "
                        "__ns:=NS)")


def _add_context(c: argparse.ArgumentParser) -> None:
    csub = c.add_subparsers(dest="action", required=True, parser_class=core.OneLineParser)
    pub = csub.add_parser("pub", help="publish a context (the stand-in for `ros2 topic pub`)")
    pub.add_argument("values", nargs="+", help="the context values, in the model's order (negative values work)")
    mode = pub.add_mutually_exclusive_group()
    mode.add_argument("--once", action="store_true",
                      help="wait for a subscriber (up to --wait S), publish once, wait for delivery, exit")
    mode.add_argument("--rate", type=float, default=None, help="publish repeatedly at HZ (default 1 Hz)")
    pub.add_argument("--times", type=int, default=None, help="with --rate: stop after N messages")
    pub.add_argument("--names", default="", help="comma-separated names of the values (default none: the "
                     "model's order)")
    pub.add_argument("--frame-id", default="", help="header frame_id (the frame of the positions)")
    pub.add_argument("--topic", default=DEFAULT_CONTEXT_TOPIC)
    pub.add_argument("--wait", type=float, default=10.0,
                     help="deadline in seconds for a subscriber to appear (--once, --times), and for the policy's "
                          "answer (--plan)")
    pub.add_argument("--plan", action="store_true",
                     help="with --once: wait for the policy's answer to this context and print it (its plan, or "
                          "why it did not act); exit 1 when it did not act")
    pub.add_argument("--node", default=DEFAULT_POLICY_NODE,
                     help=f"with --plan: the policy node that answers (default {DEFAULT_POLICY_NODE}, in the "
                          "namespace)")
    _add_namespace(pub)
    pub.set_defaults(func=cmd_context_pub)

    echo = csub.add_parser("echo", help="print the contexts published on a topic")
    echo.add_argument("--topic", default=DEFAULT_CONTEXT_TOPIC)
    echo.add_argument("--count", type=int, default=None, help="exit after N messages")
    echo.add_argument("--timeout", type=float, default=None,
                      help="give up after S seconds (an error if fewer than --count messages, or none, arrived)")
    echo.add_argument("--json", action="store_true",
                      help="one JSON object per message: values, names, stamp (s), frame_id")
    _add_namespace(echo)
    echo.set_defaults(func=cmd_context_echo)


def _add_act(p: argparse.ArgumentParser) -> None:
    p.add_argument("--context", default="", metavar="V,...",
                   help="the context values, comma-separated (default none: the policy's latest context)")
    p.add_argument("--names", default="", metavar="N,...", help="comma-separated names of the values (default "
                   "none: the model's order)")
    p.add_argument("--mode", choices=("mean", "sample"), default="", help="default: the node's mode parameter")
    p.add_argument("--dry-run", action="store_true", help="plan only: nothing is sent to the arm")
    p.add_argument("--node", default=DEFAULT_POLICY_NODE,
                   help="the policy node; its action is <node>/act, resolved in the namespace (default "
                        f"{DEFAULT_POLICY_NODE})")
    p.add_argument("--wait", type=float, default=10.0, help="deadline in seconds for the action server to appear, "
                   "and then for it to accept or reject the goal (unanswered: the goal is canceled by its id)")
    p.add_argument("--timeout", type=float, default=None,
                   help="give up (and cancel the goal) after S seconds without a result (default: wait)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object: the result, its trajectory and the feedback received")
    _add_namespace(p)
    p.set_defaults(func=cmd_act)


def _add_reward(p: argparse.ArgumentParser) -> None:
    p.add_argument("rollout_id", help="the rollout's id, as the policy announced it (drgmm act prints it)")
    p.add_argument("value", nargs="?", type=float, default=None,
                   help="the reward (higher is better); default: the sum of the --term values")
    p.add_argument("--term", action="append", default=[], metavar="NAME=VALUE[@START[:END]][/FEATURE]",
                   help="one term of the reward (repeat it; the terms sum to the reward), measured at START s "
                        "from the trajectory's first point (START:END an interval, START: to the end; no @: the "
                        "whole motion), depending on FEATURE position|pose (default pose); e.g. "
                        "mouth=-0.03@9.8/position, smooth=-0.01")
    p.add_argument("--node", default=DEFAULT_LEARNER_NODE,
                   help="the learner node; its service is <node>/submit_reward, resolved in the namespace "
                        f"(default {DEFAULT_LEARNER_NODE})")
    p.add_argument("--wait", type=float, default=10.0,
                   help="deadline in seconds for the service to appear, and then for its answer")
    p.add_argument("--json", action="store_true", help="print one JSON object: accepted, message, the reward")
    _add_namespace(p)
    p.set_defaults(func=cmd_reward)


def _add_bag(b: argparse.ArgumentParser) -> None:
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
    _add_namespace(rec)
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
    _add_namespace(play)
    play.set_defaults(func=cmd_bag_play)

    info = bsub.add_parser("info", help="topics, types, counts and duration of a bag")
    info.add_argument("bag")
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=cmd_bag_info)


def _add_demos(d: argparse.ArgumentParser) -> None:
    dsub = d.add_subparsers(dest="action", required=True, parser_class=core.OneLineParser)
    fb = dsub.add_parser("from-bag", help="one demonstration per motion between rests of a bag's joint states, "
                                          "each with the latest context before it starts")
    fb.add_argument("bag")
    fb.add_argument("-o", "--output", required=True, metavar="DEMOS.npz", help="the demo set to write (atomically)")
    fb.add_argument("--joint-states", default=DEFAULT_JOINT_STATES_TOPIC, metavar="TOPIC",
                    help=f"sensor_msgs/JointState topic (default {DEFAULT_JOINT_STATES_TOPIC}; relative = under /)")
    fb.add_argument("--context", default=DEFAULT_CONTEXT_TOPIC, metavar="TOPIC",
                    help=f"drgmm_interfaces/Context topic (default {DEFAULT_CONTEXT_TOPIC})")
    fb.add_argument("--rest-velocity", type=float, default=None, metavar="V",
                    help="joint speed norm (rad/s) below which the arm is at rest (default 0.05)")
    fb.add_argument("--min-duration", type=float, default=None, metavar="S",
                    help="shortest motion kept, s (default 1.0)")
    fb.add_argument("--min-rest", type=float, default=0.5, metavar="S",
                    help="a rest shorter than S s inside a motion does not end it (default 0.5)")
    fb.add_argument("--n-steps", type=int, default=None, metavar="N",
                    help="resample every demonstration to N points uniform in time (default 0: keep the samples)")
    fb.add_argument("--skip-returns", type=float, nargs="?", const=0.1, default=None, metavar="RAD",
                    help="skip the motions that end within RAD (joint-space norm, default 0.1) of where the first "
                         "motion started: the teacher bringing the arm back between demonstrations")
    fb.add_argument("--label", type=int, default=-1, help="label of every demonstration (default -1: none)")
    fb.add_argument("--append", action="store_true", help="append to the demo set when it exists")
    fb.add_argument("--urdf", default=None, metavar="PATH",
                    help="the robot's URDF (default robot.yaml's urdf_path: the Panda of example-robot-data)")
    fb.add_argument("--tip-frame", default=None, metavar="F", help="frame the tool is attached to (default "
                                                                   "robot.yaml's)")
    fb.add_argument("--tool-offset", type=float, nargs=6, default=None, metavar=("X", "Y", "Z", "R", "P", "YAW"),
                    help="the tool in the tip frame, m and rad (default robot.yaml's: the feeding spoon); all "
                         "zeros = the tip frame itself")
    fb.add_argument("--joint-names", default=None, metavar="J,...", help="the controlled joints, comma-separated "
                                                                         "(default robot.yaml's)")
    fb.add_argument("--json", action="store_true",
                    help="print one JSON object: n_demos, demos (duration, samples, context, start), skipped")
    fb.set_defaults(func=cmd_demos_from_bag)


def _add_teach_sim(t: argparse.ArgumentParser) -> None:
    t.add_argument("--demos", type=int, default=40, help="demonstrations to teach (default 40)")
    t.add_argument("--out", default="build/teach/demos.npz", help="the demo set (default build/teach/demos.npz)")
    t.add_argument("--seed", type=int, default=0, help="seed of the scenes and of the teacher")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=cmd_teach_sim)


# ----------------------------------------------------------------- ROS session
#: set when a command's DDS teardown did not finish in time (see :mod:`drgmm_ros.teardown`)
_TEARDOWN_HUNG = threading.Event()


class _Ros:
    """rclpy initialised in the DDS environment as given, one node, and SIGINT/SIGTERM turned into ``stopped``."""

    def __init__(self, ros_args: Sequence[str], name: str, namespace: str = "") -> None:
        try:
            import rclpy
            from rclpy.signals import SignalHandlerOptions
        except ImportError as exc:
            raise CliError(f"ROS 2 (rclpy) is not available ({exc}): run `make venv`, or source a ROS 2 Jazzy "
                           "install") from None
        self.rclpy = rclpy
        self.stopped = False
        self._old = {s: signal.signal(s, self._stop) for s in (signal.SIGINT, signal.SIGTERM)}
        rclpy.init(args=["drgmm", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node = rclpy.create_node(f"drgmm_{name}_{os.getpid()}", namespace=namespace.strip() or None)
        except Exception:
            rclpy.try_shutdown()
            raise

    def _stop(self, *_: Any) -> None:
        self.stopped = True

    def resolve(self, name: str) -> str:
        """The fully qualified name of topic ``name`` as this tool's node resolves it (its namespace, the
        ``--ros-args`` remaps); a CliError for an empty or invalid name."""
        if not name.strip():
            raise CliError("empty topic name")
        try:
            return self.node.resolve_topic_name(name.strip())
        except Exception as exc:  # rclpy's InvalidTopicNameException and friends: one line
            why = str(exc).splitlines()[0].split(", at /")[0]  # rcl appends its source file
            raise CliError(f"invalid topic name {name!r}: {why}") from None

    def spin(self, timeout: float = 0.05) -> None:
        self.rclpy.spin_once(self.node, timeout_sec=max(0.0, timeout))

    def sleep_until(self, t: float, spin: bool = False) -> None:
        """Sleep (or spin) until monotonic time ``t``, waking for a stop request."""
        while not self.stopped:
            left = t - time.monotonic()
            if left <= 0:
                return
            if spin:
                self.spin(min(left, 0.1))
            else:
                time.sleep(min(left, 0.1))

    def wait_for(self, cond: Callable[[], bool], timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not cond():
            if self.stopped:
                raise KeyboardInterrupt
            if time.monotonic() >= end:
                raise CliError(f"{what} within {timeout:g} s")
            self.spin(0.05)

    def close(self) -> None:
        """Destroy the node and shut rclpy down, within :data:`drgmm_ros.teardown.TEARDOWN_TIMEOUT_S`: when the DDS
        teardown deadlocks, :func:`main` leaves with the command's exit status without it."""
        from .teardown import run_bounded

        def steps() -> None:
            try:
                self.node.destroy_node()
            finally:
                self.rclpy.try_shutdown()

        try:
            if not run_bounded(steps, "drgmm"):
                _TEARDOWN_HUNG.set()
        finally:
            for s, h in self._old.items():
                signal.signal(s, h)

    def __enter__(self) -> "_Ros":
        return self

    def __exit__(self, *_: Any) -> None:
        self.close()


def _sub_qos(node: Any, topic: str, depth: int = 10) -> Any:
    """A subscription QoS that matches every current publisher of ``topic`` (best effort if any of them is,
    transient local if all of them are), reliable and volatile when there is none yet."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from .node_utils import matching_qos

    infos = node.get_publishers_info_by_topic(topic)
    best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
    latched = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return matching_qos(best_effort, latched, depth)


def _wait_acked(publishers: Sequence[Any], timeout: float) -> None:
    from rclpy.duration import Duration
    from rclpy.qos import ReliabilityPolicy

    end = time.monotonic() + timeout
    for p in publishers:
        if p.qos_profile.reliability == ReliabilityPolicy.RELIABLE and p.get_subscription_count() > 0:
            p.wait_for_all_acked(Duration(seconds=max(0.0, end - time.monotonic())))


# ----------------------------------------------------------------- context
def _context_values(tokens: Sequence[str]) -> list[float]:
    values = []
    for tok in tokens:
        for part in (x for x in tok.strip().split(",") if x != ""):
            try:
                v = float(part)
            except ValueError:
                raise CliError(f"context value {part!r} is not a number") from None
            if not math.isfinite(v):
                raise CliError(f"context value {part!r} is not finite")
            values.append(v)
    if not values:
        raise CliError("no context values given")
    return values


def _fmt(values: Sequence[float], names: Sequence[str]) -> str:
    if names and len(names) == len(values):
        return " ".join(f"{n}={v:.6g}" for n, v in zip(names, values))
    return "[" + ", ".join(f"{v:.6g}" for v in values) + "]"


def cmd_context_pub(a: argparse.Namespace) -> int:
    values = _context_values(a.values)
    names = [n.strip() for n in a.names.split(",")] if a.names else []
    if names and len(names) != len(values):
        raise CliError(f"--names has {len(names)} names for {len(values)} values")
    rate = 1.0 if a.rate is None else a.rate
    if not (math.isfinite(rate) and rate > 0):
        raise CliError(f"--rate must be a positive number of Hz, got {a.rate}")
    if a.times is not None and (a.once or a.times < 1):
        raise CliError("--times must be >= 1 and goes with --rate, not --once")
    if a.plan and not a.once:
        raise CliError("--plan goes with --once (one context, one answer)")
    with _Ros(a.ros_args, "context_pub", a.namespace) as ros:
        from . import conversions as conv

        conv.require_interfaces()
        topic = ros.resolve(a.topic)
        pub = ros.node.create_publisher(conv.Context, topic, 10)
        answers = _PlanListener(ros, a.node) if a.plan else None
        if a.once or a.times:
            ros.wait_for(lambda: pub.get_subscription_count() > 0, a.wait, f"no subscriber on {topic}")
        if answers is not None:
            ros.wait_for(answers.matched, a.wait, f"no status or planned path of {answers.node} (is the policy "
                         "node running and active?)")
        n_max = 1 if a.once else a.times
        t0, n, stamp = time.monotonic(), 0, None
        while not ros.stopped and (n_max is None or n < n_max):
            ros.sleep_until(t0 + n / rate)
            if ros.stopped:
                break
            stamp = ros.node.get_clock().now().to_msg()
            pub.publish(conv.context_to_msg(values, names, stamp, a.frame_id))
            n += 1
            print(f"published on {topic}: {_fmt(values, names)}" if a.once else
                  f"publishing #{n} on {topic}: {_fmt(values, names)}", flush=True)
        _wait_acked([pub], a.wait if a.once else 2.0)
        if answers is None or stamp is None:
            return ACTED
        return answers.report(conv.time_from_msg(stamp), a.wait)


class _PlanListener:
    """``context pub --plan``: the statuses of policy node ``node`` on ``/diagnostics`` and its
    ``~/planned_path``, to find its answer to one published context by that context's stamp."""

    def __init__(self, ros: _Ros, node: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Path as PathMsg

        from . import conversions as conv
        from .node_utils import STATUS_TOPIC, reliable_qos

        self.ros = ros
        self.node = ros.resolve(node.strip().rstrip("/") or DEFAULT_POLICY_NODE)
        self.statuses: list[dict] = []
        self.paths: list = []
        self.subs = [
            ros.node.create_subscription(DiagnosticArray, STATUS_TOPIC, lambda m: self.statuses.extend(
                {**v, "message": text} for name, _, text, v in conv.statuses_from_msg(m) if name == self.node),
                reliable_qos(100)),
            ros.node.create_subscription(PathMsg, f"{self.node}/planned_path", self.paths.append, reliable_qos(100))]

    def matched(self) -> bool:
        """Whether the policy's planned path publisher and a status publisher are matched (the policy's are
        discovered as ours are: its answer then reaches this tool)."""
        return all(s.get_publisher_count() > 0 for s in self.subs)

    def report(self, stamp: float, wait: float) -> int:
        """Wait up to ``wait`` s for the answer to the context stamped ``stamp`` (s); print it. Returns ACTED or
        NO_ACTION; a CliError when none came."""
        from . import conversions as conv

        def answer() -> dict | None:
            return next((v for v in self.statuses if v.get("event") in ("action", "no_action")
                         and v.get("context_stamp") and float(v["context_stamp"]) == stamp), None)

        self.ros.wait_for(lambda: answer() is not None, wait, f"no answer of {self.node} to the context (is "
                          "act_on_context off?)")
        v = answer()
        if v["event"] == "no_action":
            print(f"{self.node}: {v['message']}", flush=True)
            return NO_ACTION
        executed = v.get("executed") == "True"
        path = next((m for m in self.paths if abs(conv.time_from_msg(m.header.stamp) - stamp) < 1e-6), None)
        if path is None:  # published before the status: it may still be in this tool's queue
            self.ros.sleep_until(time.monotonic() + 0.5, spin=True)
            path = next((m for m in self.paths if abs(conv.time_from_msg(m.header.stamp) - stamp) < 1e-6), None)
        end = ""
        if path is not None and path.poses:
            q = path.poses[-1].pose.position
            end = f", the tool's path ends at ({q.x:.3f}, {q.y:.3f}, {q.z:.3f}) m in {path.header.frame_id}"
        what = (f"executed by {self.node}, rollout {v.get('rollout_id', '')}" if executed else
                f"planned by {self.node} (not sent to the arm)")
        print(f"{what}: {v.get('points', '?')} points over {v.get('duration', '?')} s, component "
              f"{v.get('component', '?')}{end}; on {self.node}/planned_trajectory", flush=True)
        return ACTED


def cmd_context_echo(a: argparse.Namespace) -> None:
    if a.count is not None and a.count < 1:
        raise CliError("--count must be >= 1")
    if a.timeout is not None and not a.timeout > 0:
        raise CliError("--timeout must be > 0")
    with _Ros(a.ros_args, "context_echo", a.namespace) as ros:
        from . import conversions as conv

        conv.require_interfaces()
        topic = ros.resolve(a.topic)
        got = [0]

        def on_msg(msg: Any) -> None:
            if a.count is not None and got[0] >= a.count:
                return
            got[0] += 1
            c = conv.context_from_msg(msg, check=False)  # print what came, NaN and all
            values = [float(v) for v in c.values]
            if a.json:
                print(json.dumps({"values": [v if math.isfinite(v) else None for v in values],
                                  "names": list(c.names), "stamp": c.stamp, "frame_id": c.frame_id}), flush=True)
            else:
                print(_fmt(values, c.names), flush=True)

        ros.node.create_subscription(conv.Context, topic, on_msg, _sub_qos(ros.node, topic))
        end = None if a.timeout is None else time.monotonic() + a.timeout
        while not ros.stopped and (a.count is None or got[0] < a.count):
            if end is not None and time.monotonic() >= end:
                break
            ros.spin(0.1 if end is None else min(0.1, end - time.monotonic()))
        if ros.stopped:
            return
        if a.count is not None and got[0] < a.count:
            raise CliError(f"received {got[0]} of {a.count} messages on {topic} within {a.timeout:g} s")
        if a.count is None and got[0] == 0:
            raise CliError(f"no message on {topic} within {a.timeout:g} s")


# ----------------------------------------------------------------- act
def _act_context(a: argparse.Namespace) -> tuple[list[float], list[str]]:
    """The goal's context values and names from ``--context`` / ``--names`` (both empty: the latest context)."""
    values = _context_values([a.context]) if a.context.strip() else []
    names = [n.strip() for n in a.names.split(",")] if a.names.strip() else []
    if names and len(names) != len(values):
        raise CliError(f"--names has {len(names)} names for {len(values)} values" if values else
                       "--names needs --context (the values they name)")
    if not (math.isfinite(a.wait) and a.wait > 0):
        raise CliError(f"--wait must be > 0 s, got {a.wait}")
    if a.timeout is not None and not (math.isfinite(a.timeout) and a.timeout > 0):
        raise CliError(f"--timeout must be > 0 s, got {a.timeout}")
    return values, names


def _act_interface() -> Any:
    try:
        from drgmm_interfaces.action import Act
    except ImportError:
        from .conversions import INTERFACES_MISSING

        raise CliError(INTERFACES_MISSING) from None
    return Act


def cmd_act(a: argparse.Namespace) -> int:
    """``drgmm act``: one Act goal to ``<node>/act``; prints the feedback and the result.

    Returns
    -------
    int
        :data:`ACTED` (0) when the policy acted, :data:`NO_ACTION` (1) when it answered with no action or refused
        the goal; a CliError (exit 2) when no server answers in time.
    """
    values, names = _act_context(a)
    Act = _act_interface()
    with _Ros(a.ros_args, "act", a.namespace) as ros:
        from rclpy.action import ActionClient

        from drgmm_core.robot.acting import ActGoal
        from drgmm_core.robot.context import Context

        from . import conversions as conv
        from . import goal_ids

        name = ros.resolve(f"{a.node.strip().rstrip('/') or DEFAULT_POLICY_NODE}/act")
        client = ActionClient(ros.node, Act, name)
        canceller = goal_ids.cancel_client(ros.node, name)
        ros.wait_for(client.server_is_ready, a.wait, f"no Act server at {name} (is the policy node running and "
                     "active?)")
        now = ros.node.get_clock().now().nanoseconds * 1e-9 if values else 0.0  # given now, on the command line
        goal = conv.act_goal_to_msg(ActGoal(Context(values, tuple(names), now), a.mode, not a.dry_run))
        feedback: list[tuple[str, float]] = []

        def on_feedback(msg: Any) -> None:
            try:
                fb = conv.act_feedback_from_msg(msg.feedback)
            except DrgmmError as exc:  # a server that is not ours: say it, keep waiting for the result
                print(f"drgmm: warning: {exc}", file=sys.stderr, flush=True)
                return
            feedback.append((fb.stage, fb.progress))
            if not a.json:
                print(f"feedback: {fb.stage} {100 * fb.progress:.0f} %", flush=True)

        goal_id = goal_ids.new_goal_id()
        sent = client.send_goal_async(goal, feedback_callback=on_feedback, goal_uuid=goal_id)
        end = time.monotonic() + a.wait
        while not sent.done():  # even after a Ctrl-C: an accepted goal must be known, to be canceled
            if time.monotonic() >= end:  # its acceptance may have been lost: cancel it by its id
                answer = goal_ids.cancel_by_id(canceller, goal_id)
                stop = time.monotonic() + 2.0
                while not answer.done() and time.monotonic() < stop:
                    ros.spin(0.05)
                raise CliError(f"no answer to the goal from {name} within {a.wait:g} s; asked it to cancel that "
                               f"goal ({goal_ids.goal_id_hex(goal_id)}) in case it was accepted")
            ros.spin(0.05)
        handle = sent.result()
        if not handle.accepted:
            _print_act(None, "rejected", feedback, a.json, f"goal rejected by {name} (another goal is running, or "
                       "the node is not active)")
            return NO_ACTION
        if not a.json:
            print(f"goal accepted by {name}" + (" (plan only)" if a.dry_run else ""), flush=True)
        wrapped = _act_result(ros, handle, a.timeout, name)
        result = conv.act_result_from_msg(wrapped.result)
        _print_act(result, _GOAL_STATUS.get(wrapped.status, str(wrapped.status)), feedback, a.json)
        return ACTED if result.acted else NO_ACTION


#: seconds ``drgmm act`` keeps taking feedback after the result arrived (the feedback sent before it)
FEEDBACK_DRAIN = 0.2
#: action_msgs/GoalStatus codes of a finished goal
_GOAL_STATUS = {4: "succeeded", 5: "canceled", 6: "aborted"}


def _act_result(ros: _Ros, handle: Any, timeout: float | None, name: str) -> Any:
    """Wait for the goal's result; on Ctrl-C or after ``timeout`` s cancel the goal first (bounded wait)."""
    future = handle.get_result_async()
    end = None if timeout is None else time.monotonic() + timeout
    while not future.done():
        if ros.stopped or (end is not None and time.monotonic() >= end):
            cancel = handle.cancel_goal_async()
            stop = time.monotonic() + 5.0
            while not (cancel.done() and future.done()) and time.monotonic() < stop:
                ros.spin(0.05)
            if ros.stopped:
                raise KeyboardInterrupt
            raise CliError(f"no result from {name} within {timeout:g} s: the goal was canceled")
        ros.spin(0.05)
    # the result comes by a service response, the feedback on a topic: feedback the server sent before its result
    # may still be in flight (or unprocessed) when the result is taken; it is taken too before the goal is printed
    ros.sleep_until(time.monotonic() + FEEDBACK_DRAIN, spin=True)
    return future.result()


def _trajectory_json(traj: Any) -> dict[str, Any] | None:
    """A :class:`drgmm_core.robot.trajectory.Trajectory` as JSON lists (None for none)."""
    if traj is None:
        return None
    return {"joint_names": list(traj.joint_names), "times": [float(t) for t in traj.times],
            "positions": traj.positions.tolist(), "velocities": traj.velocities.tolist()}


def _print_act(result: Any, status: str, feedback: Sequence[tuple[str, float]], as_json: bool,
               text: str = "") -> None:
    """The outcome of a goal (a :class:`drgmm_core.robot.acting.ActResult`, None when the goal was rejected): one
    JSON object, or lines for a person."""
    if as_json:
        out: dict[str, Any] = {"accepted": result is not None, "status": status, "acted": False,
                               "reason": "rejected" if result is None else result.reason, "message": text}
        if result is not None:
            out.update({k: getattr(result, k) for k in ("acted", "message", "rollout_id", "component",
                                                        "controller_error_code", "controller_error_string")})
            out["trajectory"] = _trajectory_json(result.trajectory)
        out["feedback"] = [{"stage": s, "progress": p} for s, p in feedback]
        print(json.dumps(out), flush=True)
        return
    if result is None:
        print(text, flush=True)
        return
    traj = result.trajectory
    if result.acted:
        points, span = (0, 0.0) if traj is None else (len(traj.times), float(traj.times[-1]))
        print(f"acted: rollout {result.rollout_id}, component {result.component}, {points} points over "
              f"{span:.3g} s" + (f"; {result.message}" if result.message else ""), flush=True)
    else:
        print(f"no action ({result.reason or status}): {result.message}", flush=True)
    if result.controller_error_code or result.controller_error_string:
        print(f"controller: {result.controller_error_code} {result.controller_error_string}".rstrip(), flush=True)
    if status != "succeeded":
        print(f"goal {status}", flush=True)


# ----------------------------------------------------------------- reward
def reward_term_from_spec(spec: str) -> "RewardTerm":
    """A reward term from its command-line form ``NAME=VALUE[@START[:END]][/FEATURE]``.

    No ``@``: the whole motion ([0, inf)); ``@T``: the instant T; ``@A:B``: the interval [A, B] s; ``@A:`` (or
    ``@A:inf``): from A to the end. FEATURE is ``position`` or ``pose`` (the default, as
    :class:`drgmm_core.model.credit.RewardTerm`'s).

    Raises
    ------
    CliError
        A spec that does not parse, or a term the core refuses (a non-finite value, an interval that is not
        0 <= start <= end, an unknown feature).
    """
    from drgmm_core.errors import DrgmmInputError
    from drgmm_core.model.credit import RewardTerm

    form = "expected NAME=VALUE[@START[:END]][/FEATURE]"
    text = spec.strip()
    rest, slash, feature = text.rpartition("/") if "/" in text else (text, "", "pose")
    name, eq, tail = rest.partition("=")
    if not eq or not name.strip():
        raise CliError(f"--term {spec!r}: {form}")
    value_text, at, interval = tail.partition("@")
    try:
        value = float(value_text)
        if not at:
            start, end = 0.0, math.inf
        elif ":" in interval:
            a, b = interval.split(":", 1)
            start, end = float(a), (math.inf if b.strip() == "" else float(b))
        else:
            start = end = float(interval)
    except ValueError:
        raise CliError(f"--term {spec!r}: {form} (numbers for VALUE, START and END)") from None
    try:
        return RewardTerm(name.strip(), value, start, end, feature.strip())
    except DrgmmInputError as exc:
        raise CliError(f"--term {spec!r}: {exc}") from None


def cmd_reward(a: argparse.Namespace) -> int:
    """``drgmm reward``: one ``drgmm_interfaces/srv/SubmitReward`` request to ``<node>/submit_reward``.

    Returns
    -------
    int
        :data:`ACCEPTED` (0) when the learner journaled the reward, :data:`REFUSED` (1) when it refused it (an
        unknown rollout, a second reward, terms that do not sum to it: its message says which); a CliError (exit 2)
        for a bad argument or no answer in time.
    """
    terms = [reward_term_from_spec(t) for t in a.term]
    if a.value is None and not terms:
        raise CliError("give the reward VALUE, or its terms (--term)")
    value = math.fsum(t.value for t in terms) if a.value is None else float(a.value)
    if not math.isfinite(value):
        raise CliError(f"the reward {value} is not finite")
    if not a.rollout_id.strip():
        raise CliError("empty rollout id")
    if not (math.isfinite(a.wait) and a.wait > 0):
        raise CliError(f"--wait must be > 0 s, got {a.wait}")
    try:
        from drgmm_interfaces.srv import SubmitReward
    except ImportError as exc:
        raise CliError(f"drgmm_interfaces is not available ({exc}): run `make venv`, or source the workspace") \
            from None
    from drgmm_core.robot.learner import Reward

    from . import conversions as conv

    with _Ros(a.ros_args, "reward", a.namespace) as ros:
        name = ros.resolve(f"{a.node.strip().rstrip('/') or DEFAULT_LEARNER_NODE}/submit_reward")
        client = ros.node.create_client(SubmitReward, name)
        ros.wait_for(client.service_is_ready, a.wait, f"no SubmitReward service at {name} (is the learner node "
                     "running?)")
        msg = conv.reward_to_msg(Reward(a.rollout_id.strip(), value, tuple(terms)))
        request = SubmitReward.Request(rollout_id=msg.rollout_id, reward=msg.reward, terms=msg.terms)
        future = client.call_async(request)
        ros.wait_for(future.done, a.wait, f"no answer from {name}")
        response = future.result()
    if a.json:
        print(json.dumps({"accepted": bool(response.accepted), "message": response.message,
                          "rollout_id": request.rollout_id, "reward": value,
                          "terms": [t.as_list() for t in terms]}), flush=True)
    else:
        print(("accepted: " if response.accepted else "refused: ") + response.message, flush=True)
    return ACCEPTED if response.accepted else REFUSED


# ----------------------------------------------------------------- bags
def _record_types(specs: Sequence[str], topics: Sequence[str], resolve: Callable[[str], str]) -> dict[str, str]:
    from .bags import normalize_type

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
    from .bags import BagWriter, message_class

    if a.duration is not None and not a.duration > 0:
        raise CliError("--duration must be > 0")
    if a.count is not None and a.count < 1:
        raise CliError("--count must be >= 1")
    out = Path(a.output)
    with _Ros(a.ros_args, "bag_record", a.namespace) as ros:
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

    def __init__(self, ros: _Ros, writer: Any, given: dict[str, str], count: int | None) -> None:
        self.ros, self.writer, self.given, self.count = ros, writer, given, count
        self.total = 0
        self.subs: dict[str, Any] = {}

    def subscribe(self, pending: Sequence[str]) -> None:
        """Subscribe every topic of ``pending`` whose type is given or seen in the ROS graph."""
        from .bags import message_class, qos_to_rosbags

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
                                                             _sub_qos(self.ros.node, t, 100), raw=True)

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
#: the peers in over time (a graph seen at once can still lack them), and a subscriber matches the player a moment
#: after the player matched it (a message published in between is lost to a volatile subscriber). 0.5 s lost the
#: first message to a subscriber in 1 of about 10 plays during the full test suite on a 2-core machine (the
#: subscriber's process matched the player's writer that much later); no DDS interface tells the player when the
#: subscriber's side has matched, so the settle time is the guard
SETTLE_S = 1.5
CLOCK_TOPIC = "/clock"


def cmd_bag_play(a: argparse.Namespace) -> None:
    """Publish the bag's messages (:class:`drgmm_ros.bags.Bag`: every message its storage files hold) with their
    timing; fewer published than the selected topics hold, or reliable messages some matched subscriber did not
    acknowledge within ``--ack-timeout``, is an error naming how many were played of how many."""
    from .bags import Bag, message_class, qos_from_rosbags

    if not (math.isfinite(a.rate) and a.rate > 0):
        raise CliError(f"--rate must be > 0, got {a.rate}")
    if not (math.isfinite(a.wait) and a.wait >= 0):
        raise CliError(f"--wait must be >= 0 s, got {a.wait}")
    if a.clock is not None and not (math.isfinite(a.clock) and a.clock > 0):
        raise CliError(f"--clock must be a positive rate in Hz, got {a.clock}")
    if not (math.isfinite(a.ack_timeout) and a.ack_timeout > 0):
        raise CliError(f"--ack-timeout must be > 0 s, got {a.ack_timeout}")
    with Bag(a.bag) as bag, _Ros(a.ros_args, "bag_play", a.namespace) as ros:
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


def _wait_matched(ros: _Ros, publishers: Sequence[Any], wait: float, need_one: bool) -> list[str]:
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


def _clock_publisher(ros: _Ros) -> Any:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    # reliable: matches the best-effort /clock subscription of use_sim_time (rclpy's and rclcpp's) and reliable ones
    return ros.node.create_publisher(Clock, CLOCK_TOPIC, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))


def _publish_clock(pub: Any, t_ns: int) -> None:
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    pub.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))


def _play(ros: _Ros, pubs: dict[str, Any], messages: Any, rate: float, clock: Any, clock_hz: float | None,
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


def _publish(ros: _Ros, pub: Any, data: bytes, stall_s: float) -> None:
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
                raise CliError(f"{pub.topic_name}: cannot publish for {stall_s:g} s ({_error_line(exc)})") from None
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
    from .bags import bag_info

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


# ----------------------------------------------------------------- teaching
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
CONTEXT_TYPE = "drgmm_interfaces/msg/Context"


def robot_defaults() -> dict[str, Any]:
    """The robot parameters of the shipped ``robot.yaml`` (urdf_path, tip_frame, tool_frame, tool_offset,
    joint_names, robot_description)."""
    from ruamel.yaml import YAML

    from .resources import params_file

    path = params_file("robot")
    data = YAML(typ="safe").load(path.read_text()) or {}
    out: dict[str, Any] = {}
    for key in data.values():
        out.update((key or {}).get("ros__parameters", {}) or {})
    return out


def _bag_topic(name: str) -> str:
    name = name.strip()
    if not name:
        raise CliError("empty topic name")
    return name if name.startswith("/") else "/" + name


def _teach_settings(a: argparse.Namespace):
    """The trimming / resampling settings of ``demos from-bag`` (TeachSettings' defaults where not given)."""
    from drgmm_core.robot.teaching import TeachSettings

    base = TeachSettings()
    settings = TeachSettings(base.rest_velocity if a.rest_velocity is None else a.rest_velocity,
                             base.min_duration if a.min_duration is None else a.min_duration,
                             base.n_steps if a.n_steps is None else a.n_steps)
    if not (math.isfinite(a.min_rest) and a.min_rest >= 0):
        raise CliError(f"--min-rest must be >= 0 s, got {a.min_rest}")
    if a.skip_returns is not None and not (math.isfinite(a.skip_returns) and a.skip_returns > 0):
        raise CliError(f"--skip-returns must be > 0 rad, got {a.skip_returns}")
    return settings


def _check_bag_topics(bag: str, info: dict, wanted: tuple[tuple[str, str], ...]) -> None:
    """Each (topic, type) of ``wanted`` is in the bag with that type, else a one-line error."""
    for topic, typ in wanted:
        if topic not in info["topics"]:
            has = ", ".join(info["topics"]) or "no topics"
            raise CliError(f"topic {topic} is not in bag {bag} (it has {has})")
        if info["topics"][topic]["type"] != typ:
            raise CliError(f"topic {topic} of bag {bag} is {info['topics'][topic]['type']}, not {typ}")


def _bag_robot(a: argparse.Namespace):
    """The robot of ``demos from-bag``: the options, else robot.yaml's defaults (the policy's convention)."""
    from drgmm_core.robot.kinematics import build_robot

    d = robot_defaults()
    joints = [j.strip() for j in a.joint_names.split(",") if j.strip()] if a.joint_names else d["joint_names"]
    return build_robot(a.urdf if a.urdf is not None else d.get("urdf_path", ""), a.tip_frame or d["tip_frame"],
                       joints, a.tool_offset if a.tool_offset is not None else d["tool_offset"],
                       d.get("tool_frame", "tool"), None)


def _read_teaching_bag(a: argparse.Namespace, robot, js_topic: str, ctx_topic: str, info: dict):
    """The bag's joint states (a JointRecorder, with each kept sample's bag time) and contexts; a bad message is
    skipped and noted (``bad``: one line per message, by kind), never fatal."""
    from drgmm_core.robot.teaching import JointRecorder

    from .bags import deserialize, iter_raw
    from .conversions import context_from_msg, joint_state_from_msg

    rec = JointRecorder(robot.joint_names)
    order: list[float] = []  # the bag's time of every recorded sample
    contexts: list = []  # (bag time, Context)
    bad: dict[str, list[str]] = {"joint state": [], "context": []}
    n_js = 0
    for m in iter_raw(a.bag, [js_topic, ctx_topic]):
        t_bag = m.t_ns * 1e-9
        try:
            msg = deserialize(m.data, m.msgtype)
            if m.topic == ctx_topic:
                contexts.append((t_bag, context_from_msg(msg)))
                continue
            n_js += 1
            before = len(rec)
            rec.add(joint_state_from_msg(msg), t_bag)
            if len(rec) > before:
                order.append(t_bag)
        except Exception as exc:  # noqa: BLE001 - a bad message is skipped and reported, never fatal
            kind = "context" if m.topic == ctx_topic else "joint state"
            bad[kind].append(f"{kind} at {t_bag - info['start_ns'] * 1e-9:.3f} s: {_error_line(exc)}")
    if n_js == 0:
        raise CliError(f"bag {a.bag} has no joint states on {js_topic}")
    if len(rec) < 2:
        why = bad["joint state"][0] if bad["joint state"] else f"missing joints {', '.join(rec.missing)}"
        raise CliError(f"bag {a.bag}: no usable joint states on {js_topic} ({why})")
    if not contexts:
        why = f" ({bad['context'][0]})" if bad["context"] else ""
        raise CliError(f"bag {a.bag} has no usable context on {ctx_topic}{why}")
    return rec, order, contexts, bad


def _print_demos(a: argparse.Namespace, demos: list, out, t0: float, skipped: list[str],
                 bad: dict[str, list[str]]) -> None:
    """The warnings (at most 10 lines) and the result of ``demos from-bag``, as lines or as JSON."""
    notes = bad["joint state"] + bad["context"] + skipped
    for note in notes[:10]:
        print(f"drgmm: warning: {note}", file=sys.stderr)
    if len(notes) > 10:
        print(f"drgmm: warning: ... and {len(notes) - 10} more", file=sys.stderr)
    if a.json:
        print(json.dumps({
            "n_demos": len(demos), "output": str(a.output), "n_demos_in_file": out.n_demos,
            "demos": [{"duration": dm.duration, "samples": dm.n_samples, "context": dm.context.tolist(),
                       "context_names": list(dm.context_names), "label": dm.label, "start": dm.start - t0}
                      for dm in demos],
            "skipped": skipped, "bad_messages": {k: len(v) for k, v in bad.items()}}))
        return
    for i, dm in enumerate(demos):
        print(f"demo {i}: {dm.summary()}, from {dm.start - t0:.2f} s")
    total = f" ({out.n_demos} in the file)" if out.n_demos != len(demos) else ""
    print(f"{len(demos)} demonstrations{total} -> {a.output}", flush=True)


def cmd_demos_from_bag(a: argparse.Namespace) -> None:
    import numpy as np

    from drgmm_core.robot.teaching import demonstrations_from_stream, save_demos

    from .bags import bag_info

    settings = _teach_settings(a)
    try:
        import rclpy.serialization  # noqa: F401  (the messages are deserialized by rclpy)
    except ImportError as exc:
        raise CliError(f"ROS 2 (rclpy) is not available ({exc}): run `make venv`, or source a ROS 2 Jazzy "
                       "install") from None
    js_topic, ctx_topic = _bag_topic(a.joint_states), _bag_topic(a.context)
    info = bag_info(a.bag)
    _check_bag_topics(a.bag, info, ((js_topic, JOINT_STATE_TYPE), (ctx_topic, CONTEXT_TYPE)))
    robot = _bag_robot(a)
    rec, order, contexts, bad = _read_teaching_bag(a, robot, js_topic, ctx_topic, info)
    demos, skipped = demonstrations_from_stream(robot, rec.times, rec.positions, contexts, settings,
                                                np.array(order), a.label, a.min_rest,
                                                return_tolerance=a.skip_returns)
    if not demos:
        why = f": {skipped[0]}" if skipped else ""
        raise CliError(f"bag {a.bag}: no motion between rests of at least {settings.min_duration:g} s{why}")
    out = save_demos(a.output, demos, append=a.append)
    _print_demos(a, demos, out, rec.times[0], skipped, bad)


def cmd_teach_sim(a: argparse.Namespace) -> int:
    if a.demos < 1:
        raise CliError("--demos must be >= 1")
    try:
        from .teach_sim import cmd_teach_sim as run
    except ImportError as exc:
        raise CliError(f"drgmm teach-sim is not available: drgmm_ros.teach_sim cannot be imported ({exc})") from None
    return run(a)


# ----------------------------------------------------------------- main
def cmd_demo(a: argparse.Namespace) -> None:
    from . import env
    from .demo import START_MODEL, run_demo

    if a.episodes < 1:
        raise CliError("--episodes must be >= 1")
    env.configure()  # the demo's own simulated world: loopback where the user set nothing, on every install
    try:
        res = run_demo(a.episodes, Path(a.out), a.batch_size, a.seed, model=a.model or START_MODEL)
    except DrgmmInputError as exc:
        raise CliError(str(exc)) from None
    print(res["text"])


def main(argv: Sequence[str] | None = None) -> int:
    """The ``drgmm`` console script: the model commands go to :func:`drgmm_core.cli.main` (which sets one BLAS
    thread for the process), the ROS tools run here with one BLAS thread too
    (:func:`drgmm_core.threads.configure_blas`), in the DDS environment as given (``.venv/bin/drgmm`` is
    :func:`drgmm_ros.venv_entry.drgmm`: loopback where unset, then this).

    Parameters
    ----------
    argv : sequence of str, optional
        The command line without the program name (default ``sys.argv[1:]``); anything from ``--ros-args`` on goes
        to ROS.

    Returns
    -------
    int
        The exit status: 0 (``drgmm act``: 0 acted, 1 no action), 2 for every error (one line on stderr;
        ``DRGMM_DEBUG=1`` shows the traceback of an unexpected one), 130 on Ctrl-C.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    first = next((t for t in argv if not t.startswith("-")), None)
    if first in core.COMMANDS:
        return core.main(argv)  # exactly as drgmm_core.cli runs them, without importing rclpy
    ros_args: list[str] = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    args = build_parser().parse_args(core.protect_negative_numbers(argv, ("--context",)))
    args.ros_args = ros_args
    code = _run_command(args)
    if _TEARDOWN_HUNG.is_set():  # the command is done and its output written; the stuck teardown is not waited for
        from .teardown import exit_now

        exit_now(code)
    return code


def _run_command(args: argparse.Namespace) -> int:
    from drgmm_core.threads import configure_blas

    try:
        configure_blas(1)
        status = args.func(args)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        sys.stderr.close()
        return 0
    except Exception as exc:  # noqa: BLE001 - every error of a ROS tool is reported, as one line
        if os.environ.get("DRGMM_DEBUG"):
            raise
        print(f"drgmm: error: {_error_line(exc)}", file=sys.stderr)
        return 2
    return int(status or 0)


def _error_line(exc: Exception) -> str:
    """One line for ``exc``: its message; prefixed with its type when it is not one of ours (e.g. rclpy's
    ``UnknownROSArgsError: ['--bogus']``)."""
    text = str(exc).strip().splitlines()
    line = text[0] if text else type(exc).__name__
    if text and not isinstance(exc, (DrgmmError, OSError)):
        line = f"{type(exc).__name__}: {line}"
    return line


if __name__ == "__main__":
    sys.exit(main())
