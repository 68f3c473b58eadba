"""What the ROS tools of ``drgmm`` share: the error type, the default names, the ROS participant (rclpy, one node,
signals turned into a stop request, a bounded teardown) and the argument helpers."""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Sequence

from drgmm_core.errors import DrgmmError, error_line  # noqa: F401  (error_line: the tools' one line)

from ..participant import Participant

DEFAULT_CONTEXT_TOPIC = "drgmm/context"
DEFAULT_POLICY_NODE = "policy_node"
#: exit statuses of ``drgmm act``: the policy acted; it answered with no action (or refused the goal); errors are 2
ACTED, NO_ACTION = 0, 1


class CliError(DrgmmError):
    """An error of a ROS tool (a bad argument, nothing received within a deadline): one line, exit status 2."""


def add_namespace(p: argparse.ArgumentParser) -> None:
    p.add_argument("-n", "--namespace", default="",
                   help="namespace the relative topic names resolve in (default: the root, or --ros-args -r "
                        "__ns:=NS)")


# ----------------------------------------------------------------- ROS session
#: set when a command's DDS teardown did not finish in time (see :mod:`drgmm_ros.teardown`)
TEARDOWN_HUNG = threading.Event()


class Ros(Participant):
    """The tool's participant (:class:`drgmm_ros.participant.Participant`, in the DDS environment as given): one
    node ``drgmm_<name>_<pid>``, SIGINT/SIGTERM turned into ``stopped``, waits that raise a CliError."""

    spin_period = 0.05

    def __init__(self, ros_args: Sequence[str], name: str, namespace: str = "") -> None:
        try:
            import rclpy  # noqa: F401
        except ImportError as exc:
            raise CliError(f"ROS 2 (rclpy) is not available ({exc}): run `make venv`, or source a ROS 2 Jazzy "
                           "install") from None
        self.stopped = False
        self._old = {s: signal.signal(s, self._stop) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            super().__init__(f"drgmm_{name}_{os.getpid()}", namespace=namespace.strip() or None,
                             args=["drgmm", *ros_args])
        except BaseException:
            self._restore_signals()
            raise
        self.label = "drgmm"

    def _stop(self, *_: Any) -> None:
        self.stopped = True

    def _restore_signals(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)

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

    def check(self) -> None:
        """A stop request ends every wait (KeyboardInterrupt: exit status 130)."""
        if self.stopped:
            raise KeyboardInterrupt

    def timed_out(self, what: str, timeout: float) -> Exception:
        return CliError(f"{what} within {timeout:g} s")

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
        """Spin until ``cond`` holds; a CliError ``"<what> within <timeout> s"`` after ``timeout`` s."""
        self.wait(cond, what, timeout)

    def close(self, status: int = 0) -> bool:
        """Close the participant within :data:`drgmm_ros.teardown.TEARDOWN_TIMEOUT_S`: when the DDS teardown
        deadlocks, :func:`main` leaves with the command's exit status without it. A deadlock that holds the GIL
        (no Python runs) ends the process with ``status`` (the command's, as far as known here) instead
        (:attr:`~drgmm_ros.participant.Participant.frozen_exit_status`; :func:`main` arms the same for the
        interpreter's finalisation with the final status)."""
        self.frozen_exit_status = status
        try:
            done = super().close()
            if not done:
                TEARDOWN_HUNG.set()
            return done
        finally:
            self._restore_signals()

    def __enter__(self) -> "Ros":
        return self

    def __exit__(self, exc_type: Any, exc: BaseException | None, _tb: Any) -> None:
        if isinstance(exc, Exception) and not isinstance(exc, BrokenPipeError):
            report_error(exc)  # now: a teardown that freezes the process would lose it
        self.close(exit_status(exc_type))


def report_error(exc: BaseException) -> None:
    """Print the one line of a command's error on stderr, once (a second call for the same error prints nothing)."""
    if getattr(exc, "_drgmm_reported", False):
        return
    print(f"drgmm: error: {error_line(exc)}", file=sys.stderr, flush=True)
    try:
        exc._drgmm_reported = True  # type: ignore[attr-defined]
    except AttributeError:  # an exception type without a __dict__
        pass


def exit_status(exc_type: type[BaseException] | None) -> int:
    """A tool's exit status for the exception that ended its command (None: it returned): 0, 130 for Ctrl-C
    (KeyboardInterrupt), 0 for a reader gone (BrokenPipeError), 2 for every other error."""
    if exc_type is None or issubclass(exc_type, BrokenPipeError):
        return 0
    return 130 if issubclass(exc_type, KeyboardInterrupt) else 2


def sub_qos(node: Any, topic: str, depth: int = 10) -> Any:
    """A subscription QoS that matches every current publisher of ``topic`` (best effort if any of them is,
    transient local if all of them are), reliable and volatile when there is none yet."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from ..node_utils import matching_qos

    infos = node.get_publishers_info_by_topic(topic)
    best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
    latched = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return matching_qos(best_effort, latched, depth)


def wait_acked(publishers: Sequence[Any], timeout: float) -> None:
    from rclpy.duration import Duration
    from rclpy.qos import ReliabilityPolicy

    end = time.monotonic() + timeout
    for p in publishers:
        if p.qos_profile.reliability == ReliabilityPolicy.RELIABLE and p.get_subscription_count() > 0:
            p.wait_for_all_acked(Duration(seconds=max(0.0, end - time.monotonic())))


def context_values(tokens: Sequence[str]) -> list[float]:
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


def fmt_values(values: Sequence[float], names: Sequence[str]) -> str:
    if names and len(names) == len(values):
        return " ".join(f"{n}={v:.6g}" for n, v in zip(names, values))
    return "[" + ", ".join(f"{v:.6g}" for v in values) + "]"
