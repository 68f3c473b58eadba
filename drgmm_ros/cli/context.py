"""``drgmm context pub`` and ``drgmm context echo``: the stand-ins for ``ros2 topic pub|echo`` on
``drgmm_interfaces/Context``; ``pub --once --plan`` prints the policy's answer to the context it published."""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

from drgmm_core import cli as core

from .common import (ACTED, DEFAULT_CONTEXT_TOPIC, DEFAULT_POLICY_NODE, NO_ACTION, CliError, Ros, add_namespace,
                     context_values, fmt_values, sub_qos, wait_acked)


def add_parser(c: argparse.ArgumentParser) -> None:
    csub = c.add_subparsers(dest="action", required=True, parser_class=core.OneLineParser)
    pub = csub.add_parser("pub", help="publish a context (the stand-in for `ros2 topic pub`)")
    pub.add_argument("values", nargs="+", help="the context values, in the model's order (negative values work)")
    mode = pub.add_mutually_exclusive_group()
    mode.add_argument("--once", action="store_true",
                      help="wait for a subscriber (up to --wait S), publish once, wait for delivery, exit")
    mode.add_argument("--rate", type=float, default=None, help="publish repeatedly at HZ (default 1 Hz)")
    pub.add_argument("--times", type=int, default=None, help="with --rate: stop after N messages")
    pub.add_argument("--names", default="", help="comma-separated names of the values (default none: the "
                     "model's order; with --task the task's)")
    pub.add_argument("--task", default="", metavar="NAME|FILE", help="the task (a shipped name or a task file, "
                     "docs/tasks.md): names the values as its context entries, refused when their count or "
                     "--names are not the task's")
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
    add_namespace(pub)
    pub.set_defaults(func=cmd_context_pub)

    echo = csub.add_parser("echo", help="print the contexts published on a topic")
    echo.add_argument("--topic", default=DEFAULT_CONTEXT_TOPIC)
    echo.add_argument("--count", type=int, default=None, help="exit after N messages")
    echo.add_argument("--timeout", type=float, default=None,
                      help="give up after S seconds (an error if fewer than --count messages, or none, arrived)")
    echo.add_argument("--json", action="store_true",
                      help="one JSON object per message: values, names, stamp (s), frame_id")
    add_namespace(echo)
    echo.set_defaults(func=cmd_context_echo)


def task_context_names(task: str, values: list[float], names: list[str]) -> tuple[str, ...]:
    """The names of context values given with ``--task`` (:meth:`drgmm_core.tasks.resolve.TaskDefaults.
    name_context`); CliError with the one line when the task cannot be read or disagrees."""
    from drgmm_core.errors import DrgmmInputError
    from drgmm_core.tasks.resolve import resolve_task

    try:
        return resolve_task(task).name_context(values, names)
    except DrgmmInputError as exc:
        raise CliError(str(exc)) from None


def cmd_context_pub(a: argparse.Namespace) -> int:
    values = context_values(a.values)
    names = [n.strip() for n in a.names.split(",")] if a.names else []
    if names and len(names) != len(values):
        raise CliError(f"--names has {len(names)} names for {len(values)} values")
    if a.task.strip():
        names = list(task_context_names(a.task, values, names))
    rate = 1.0 if a.rate is None else a.rate
    if not (math.isfinite(rate) and rate > 0):
        raise CliError(f"--rate must be a positive number of Hz, got {a.rate}")
    if a.times is not None and (a.once or a.times < 1):
        raise CliError("--times must be >= 1 and goes with --rate, not --once")
    if a.plan and not a.once:
        raise CliError("--plan goes with --once (one context, one answer)")
    with Ros(a.ros_args, "context_pub", a.namespace) as ros:
        from ..conversions import context as context_conv, interfaces as interfaces_conv, time as time_conv

        interfaces_conv.require_interfaces()
        topic = ros.resolve(a.topic)
        pub = ros.node.create_publisher(context_conv.Context, topic, 10)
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
            pub.publish(context_conv.context_to_msg(values, names, stamp, a.frame_id))
            n += 1
            print(f"published on {topic}: {fmt_values(values, names)}" if a.once else
                  f"publishing #{n} on {topic}: {fmt_values(values, names)}", flush=True)
        wait_acked([pub], a.wait if a.once else 2.0)
        if answers is None or stamp is None:
            return ACTED
        return answers.report(time_conv.time_from_msg(stamp), a.wait)


class _PlanListener:
    """``context pub --plan``: the statuses of policy node ``node`` on ``/diagnostics`` and its
    ``~/planned_path``, to find its answer to one published context by that context's stamp."""

    def __init__(self, ros: Ros, node: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Path as PathMsg

        from ..conversions import diagnostics as diagnostics_conv
        from ..node_utils import STATUS_TOPIC, reliable_qos

        self.ros = ros
        self.node = ros.resolve(node.strip().rstrip("/") or DEFAULT_POLICY_NODE)
        self.statuses: list[dict] = []
        self.paths: list = []
        self.subs = [
            ros.node.create_subscription(DiagnosticArray, STATUS_TOPIC, lambda m: self.statuses.extend(
                {**v, "message": text} for name, _, text, v in diagnostics_conv.statuses_from_msg(m)
                if name == self.node),
                reliable_qos(100)),
            ros.node.create_subscription(PathMsg, f"{self.node}/planned_path", self.paths.append, reliable_qos(100))]

    def matched(self) -> bool:
        """Whether the policy's planned path publisher and a status publisher are matched (the policy's are
        discovered as ours are: its answer then reaches this tool)."""
        return all(s.get_publisher_count() > 0 for s in self.subs)

    def report(self, stamp: float, wait: float) -> int:
        """Wait up to ``wait`` s for the answer to the context stamped ``stamp`` (s); print it. Returns ACTED or
        NO_ACTION; a CliError when none came."""
        from ..conversions import time as time_conv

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
        path = next((m for m in self.paths if abs(time_conv.time_from_msg(m.header.stamp) - stamp) < 1e-6), None)
        if path is None:  # published before the status: it may still be in this tool's queue
            self.ros.sleep_until(time.monotonic() + 0.5, spin=True)
            path = next((m for m in self.paths if abs(time_conv.time_from_msg(m.header.stamp) - stamp) < 1e-6), None)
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
    with Ros(a.ros_args, "context_echo", a.namespace) as ros:
        from ..conversions import context as context_conv, interfaces as interfaces_conv

        interfaces_conv.require_interfaces()
        topic = ros.resolve(a.topic)
        got = [0]

        def on_msg(msg: Any) -> None:
            if a.count is not None and got[0] >= a.count:
                return
            got[0] += 1
            c = context_conv.context_from_msg(msg, check=False)  # print what came, NaN and all
            values = [float(v) for v in c.values]
            if a.json:
                print(json.dumps({"values": [v if math.isfinite(v) else None for v in values],
                                  "names": list(c.names), "stamp": c.stamp, "frame_id": c.frame_id}), flush=True)
            else:
                print(fmt_values(values, c.names), flush=True)

        ros.node.create_subscription(context_conv.Context, topic, on_msg, sub_qos(ros.node, topic))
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
