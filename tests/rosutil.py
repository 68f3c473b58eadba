"""Helpers for tests that touch ROS: loopback environment, a DDS domain of the run's own, node processes, and
waits with deadlines (never fixed sleeps).

Importing it changes no environment variable. The test process itself gets this run's domain and the loopback
DDS set-up from :func:`configure_test_process` (tests/conftest.py calls it before any test module is imported);
every child process gets them from :func:`ros_env` (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and the loopback
Fast DDS profile of drgmm_ros.env, where the caller set none).
"""

from __future__ import annotations

import contextlib
import os
import random
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

from drgmm_ros import env as ros_env_mod
from drgmm_ros import participant
from drgmm_ros.participant import RESEND_EVERY, call_service, wait_until

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "ros2_ws" / "src" / "drgmm_bringup" / "config"



def _domain() -> str:
    """One DDS domain per test process (1..101 keeps the ports out of the Linux ephemeral range): DRGMM_TEST_DOMAIN,
    else a random one; each pytest-xdist worker (gw0, gw1, ...) takes the next one after it, so that parallel
    workers never see each other's nodes."""
    base = int(os.environ.get("DRGMM_TEST_DOMAIN") or random.Random(os.getpid() ^ int(time.time())).randrange(1, 102))
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    offset = int(worker[2:]) if worker.startswith("gw") and worker[2:].isdigit() else 0
    return str((base - 1 + offset) % 101 + 1)


DOMAIN = _domain()

DEADLINE = float(os.environ.get("DRGMM_TEST_DEADLINE", "60"))  # generous for a loaded 2-core machine


def configure_test_process() -> None:
    """This run's domain and the loopback DDS set-up for the test process's own participants (before rclpy.init)."""
    os.environ["ROS_DOMAIN_ID"] = DOMAIN
    ros_env_mod.configure()


def ros_env(**extra: str) -> dict[str, str]:
    """Environment for a child ROS process: loopback DDS, this run's domain, one BLAS thread."""
    e = ros_env_mod.loopback_env()
    e.update({"ROS_DOMAIN_ID": DOMAIN, "OPENBLAS_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"})
    e.update(extra)
    return e


def wait_for(predicate: Callable[[], bool], timeout: float = DEADLINE, spin: Callable[[], None] | None = None,
             what: str = "condition") -> None:
    """Poll ``predicate`` (spinning ``spin`` between polls) until it holds; fail after ``timeout`` seconds."""
    if not wait_until(predicate, timeout, spin):
        raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def stamp_of(msg) -> float:
    """A message's header stamp (s)."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def stamped_after(msgs: list, t: float):
    """The first of ``msgs`` (received messages with a header) stamped later than ``t`` (s), None while none is:
    e.g. a joint state published after a request, not one received before it."""
    return next((m for m in msgs if stamp_of(m) > t), None)


def call(client, request=None, *, spin: Callable[[], None] | None = None, what: str | None = None,
         timeout: float = DEADLINE, resend_every: float | None = RESEND_EVERY):
    """:func:`drgmm_ros.participant.call_service` (an idempotent call sent again after ``resend_every`` s without an
    answer; None: sent once), its timeout a test failure."""
    try:
        return call_service(client, request, timeout=timeout, spin=spin, what=what, resend_every=resend_every)
    except TimeoutError as exc:
        raise AssertionError(str(exc)) from None


def send_goal(peer, call, goal, *, what: str = "the goal's acceptance", timeout: float = DEADLINE,
              resend_every: float | None = RESEND_EVERY, on_feedback=None):
    """The goal handle (accepted or not) of ``goal`` sent by ``call`` (an
    :class:`~drgmm_ros.action_call.ActionCall` of the participant ``peer``) with
    :meth:`~drgmm_ros.action_call.ActionCall.send`, for a test that follows the goal itself; ``on_feedback(msg)``
    gets the goal's feedback messages; no answer within ``timeout`` s is a test failure."""
    out = peer.run(call.send(goal, server_timeout=timeout, accept_timeout=timeout, resend_every=resend_every,
                             on_feedback=on_feedback))
    if out.handle is None:
        raise AssertionError(f"{out.outcome} after {timeout:.0f} s waiting for {what} ({out.attempts} copies sent)")
    return out.handle


def goal_result(peer, call, handle, *, what: str = "the goal's result", timeout: float = DEADLINE,
                resend_every: float | None = RESEND_EVERY):
    """The result response (``status``, ``result``) of the accepted goal ``handle`` of ``call`` (an ActionCall of
    the participant ``peer``) by :meth:`~drgmm_ros.action_call.ActionCall.result` (asked again every
    ``resend_every`` s without an answer); none within ``timeout`` s is a test failure."""
    got = peer.run(call.result(handle, timeout, resend_every=resend_every))
    if got is None:
        raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
    return got


def drgmm_cmd(*args: str | os.PathLike) -> list[str]:
    """The command line of the venv's ``drgmm`` console script (``python -m drgmm_ros.cli`` without it)."""
    exe = Path(sys.executable).parent / "drgmm"
    head = [str(exe)] if exe.exists() else [sys.executable, "-m", "drgmm_ros.cli"]
    return head + [str(a) for a in args]


def popen(cmd, **kwargs) -> subprocess.Popen:
    """:class:`subprocess.Popen` for every process a test starts: it dies (SIGKILL) with the test's process
    (:func:`drgmm_ros.child_process.popen`), so a run that is interrupted or crashes leaves no node behind on its
    DDS domain to answer the next run's tests."""
    import signal

    from drgmm_ros import child_process

    return child_process.popen(cmd, death_signal=signal.SIGKILL, **kwargs)


def start_node(executable: str, *ros_args: str, log: Path | None = None, **extra_env: str) -> subprocess.Popen:
    """Start a console-script node (``perception_node`` ...) from the venv as its own process."""
    exe = Path(sys.executable).parent / executable
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", f"drgmm_ros.{executable}"]
    cmd += ["--ros-args", *ros_args] if ros_args else []
    out = open(log, "w") if log is not None else subprocess.DEVNULL
    return popen(cmd, env=ros_env(**extra_env), stdout=out, stderr=subprocess.STDOUT)


def node_report(procs: dict, node=None, since: float | None = None) -> str:
    """What a failure message needs to say why nodes were not up: for each ``procs`` entry (its log path ->
    its Popen), whether it runs or its exit code, and its log's tail; the load average; ``node`` given, the nodes
    its graph shows (a node that is up but not discovered is in the log and not in the graph); ``since`` given
    (time.monotonic()), the seconds waited."""
    parts = [f"after {time.monotonic() - since:.0f} s" if since is not None else "",
             "load average %.1f %.1f %.1f" % os.getloadavg()]
    if node is not None:
        try:
            names = sorted(f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces())
        except Exception as exc:  # a destroyed node: say so, the report is still worth having
            names = [f"(no graph: {exc})"]
        parts.append(f"nodes in the graph: {', '.join(names) or 'none'}")
    for log, p in procs.items():
        state = "running" if p.poll() is None else f"exit code {p.returncode}"
        tail = Path(log).read_text(errors="replace")[-1500:] if Path(log).exists() else "(no log)"
        parts.append(f"{Path(log).name} (pid {p.pid}, {state}):\n{tail}")
    return "; ".join(x for x in parts if x)


@contextlib.contextmanager
def reporting(procs: dict, node=None):
    """Within it, an AssertionError (a failed assert or wait) carries :func:`node_report` of ``procs`` ({log path:
    Popen}): the nodes' log tails say what they did while the test saw something else."""
    t0 = time.monotonic()
    try:
        yield
    except AssertionError as exc:
        raise AssertionError(f"{exc}; {node_report(procs, node, t0)}") from None


def last_status_value(statuses: list, name: str, event: str, key: str) -> str | None:
    """The value ``key`` of the last status of node ``name`` (fully qualified) with event ``event`` in
    ``statuses`` (as :func:`subscribe_statuses` collects them), None when there is none."""
    return next((v.get(key) for n, _, _, v in reversed(statuses) if n == name and v.get("event") == event), None)


def wait_up(participant, predicate: Callable[[], bool], what: str, procs: dict, timeout: float = DEADLINE) -> None:
    """``participant.wait`` for ``predicate`` while every process of ``procs`` ({log path: Popen}) runs; a
    timeout or an exit fails with :func:`node_report` (each log's tail, the graph, the load), so that a node
    that did not come up says why."""
    t0 = time.monotonic()
    try:
        participant.wait(lambda: predicate() or any(p.poll() is not None for p in procs.values()), what, timeout)
    except AssertionError as exc:
        raise AssertionError(f"{exc}; {node_report(procs, participant.node, t0)}") from None
    if any(p.poll() is not None for p in procs.values()):
        raise AssertionError(f"a node exited while waiting for {what}: {node_report(procs, participant.node, t0)}")


def shm_files_of(pid: int) -> set[Path]:
    """The Fast DDS shared-memory files process ``pid`` has mapped (its participants' segments and the ports it
    uses), each with its lock file (``<name>_el``) where one exists."""
    maps = Path(f"/proc/{pid}/maps").read_text().splitlines()
    files = {Path(line.split()[-1]) for line in maps if "/dev/shm/fastrtps_" in line}
    return files | {f.with_name(f.name + "_el") for f in files if f.with_name(f.name + "_el").exists()}


def clean_dead_shm() -> str:
    """Remove the Fast DDS shared-memory files of processes that died without closing their participants (the
    learner's SIGKILL tests, a hung teardown's ``os._exit``), which Fast DDS leaves in /dev/shm (8.4 MiB a
    participant), with Fast DDS's own ``fastdds shm clean``: a file no live process holds the lock of is a zombie, so
    a live participant's (another run's too) are kept. Returns the tool's report, or why there is none (not
    installed, failed): hygiene at the end of a run never fails it, tests/ros/test_shm_clean.py checks the report."""
    import shutil

    exe = Path(sys.executable).parent / "fastdds"
    tool = str(exe) if exe.exists() else shutil.which("fastdds")
    if tool is None:
        return "fastdds: not installed"
    try:
        p = subprocess.run([tool, "shm", "clean"], capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"fastdds shm clean: {exc}"
    return p.stdout if p.returncode == 0 else f"fastdds shm clean: exit {p.returncode}: {p.stderr.strip()}"


def stop_node(p: subprocess.Popen, timeout: float = 15.0) -> int:
    """SIGINT, then wait (SIGKILL after ``timeout``); returns the exit code."""
    if p.poll() is None:
        p.send_signal(2)
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    return p.returncode


class Participant(participant.Participant):
    """A test's own ROS participant (:class:`drgmm_ros.participant.Participant`: a private rclpy context, one node
    and its executor; ``threads`` > 1: a multi-threaded one) whose waits fail the test. Subclasses add their
    publishers and subscriptions to ``self.node``, and entities with a ``destroy`` of their own (an ActionServer) to
    ``self.owned``."""

    def __init__(self, name: str, threads: int = 1) -> None:
        super().__init__(name, threads=threads)
        self.label = f"test participant {name}"

    def timed_out(self, what: str, timeout: float) -> Exception:
        return AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")

    def wait(self, pred: Callable[[], bool], what: str, timeout: float = DEADLINE) -> None:
        super().wait(pred, what, timeout)

    until = wait


#: parameters rclpy itself declares on every node (not ours to describe)
RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")


def describe_parameters(module: str, node_class: str, yaml_path: Path, node_key: str, *ros_args: str
                        ) -> tuple[dict, dict]:
    """Construct ``drgmm_ros.<module>.<node_class>`` in a child process with the params file ``yaml_path`` (plus
    ``ros_args``) and describe every parameter the node declares (rclpy's own, :data:`RCLPY_PARAMETERS`, aside).

    Returns (the values the file sets under ``node_key`` (``/**/policy_node``, ``/**``), by dotted parameter name,
    {name: {"description", "n_ranges", "read_only", "value", "type"}} of every declared parameter; ``type`` is the
    rcl_interfaces ParameterType of the descriptor).
    """
    import json

    import yaml

    params = _dotted(yaml.safe_load(Path(yaml_path).read_text())[node_key]["ros__parameters"])
    args = ["x", "--ros-args", "--params-file", str(yaml_path), *ros_args]
    code = f"""
import json
import rclpy
from drgmm_ros import {module}
rclpy.init(args={args!r})
n = {module}.{node_class}()
out = {{}}
for name in n.list_parameters([], 0).names:
    if name in {RCLPY_PARAMETERS!r}:
        continue
    d = n.describe_parameter(name)
    out[name] = {{"description": d.description, "n_ranges": len(d.integer_range) + len(d.floating_point_range),
                 "read_only": d.read_only, "value": n.get_parameter(name).value, "type": d.type}}
print(json.dumps(out))
n.destroy_node(); rclpy.shutdown()
"""
    res = subprocess.run([sys.executable, "-c", code], env=ros_env(), capture_output=True, text=True,
                         timeout=DEADLINE)
    assert res.returncode == 0, res.stderr
    return params, json.loads(res.stdout.strip().splitlines()[-1])


def _dotted(params: dict, prefix: str = "") -> dict:
    """A params file's values by parameter name: nested mappings are dotted names (``constraints: {goal_time: 0}``
    sets ``constraints.goal_time``), as ROS reads them."""
    out = {}
    for k, v in params.items():
        out.update(_dotted(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def subscribe_statuses(node, into: list, name: str | None = None, depth: int = 100, latched: bool = False):
    """Subscribe ``node`` to ``/diagnostics`` and append to ``into`` every status (name, level, message, values)
    it carries, only those named ``name`` (a node's fully qualified name, ``/policy_node``) when given; ``latched``:
    transient local, so that the statuses a node published before this subscription matched it arrive too (its
    publisher keeps its last 10). Returns the subscription."""
    from diagnostic_msgs.msg import DiagnosticArray

    from drgmm_ros.conversions.diagnostics import statuses_from_msg
    from drgmm_ros.node_utils import STATUS_TOPIC

    def on_msg(msg) -> None:
        into.extend(st for st in statuses_from_msg(msg) if name is None or st[0] == name)

    from drgmm_ros.node_utils import latched_qos, reliable_qos

    return node.create_subscription(DiagnosticArray, STATUS_TOPIC, on_msg,
                                    latched_qos(depth) if latched else reliable_qos(depth))



class ThreadedParticipant(Participant):
    """A stand-in server's own participant, spun by a multi-threaded executor on a daemon thread (a callback that
    blocks does not stop the others): create the entities on ``self.node``, then :meth:`start`."""

    def __init__(self, name: str, threads: int = 2) -> None:
        super().__init__(f"{name}_{os.getpid()}", threads)

    def start(self) -> None:
        import threading

        self.closing = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        from rclpy.exceptions import InvalidHandle

        try:
            self.executor.spin()
        except InvalidHandle:  # a held reply sent while close destroys the node: by design, see below
            if not self.closing:
                raise

    def close(self) -> None:
        self.closing = True
        super().close()
        self.thread.join(5.0)
        self._retrieve_lost_replies()

    def _retrieve_lost_replies(self) -> None:
        """Take the InvalidHandle of each callback that was still answering when the node was destroyed (a request
        held until :meth:`close`, as :class:`SilentActionServer` holds its goals: its reply is lost by design).

        rclpy's multi-threaded executor takes a callback's outcome only in its next turn, so after its shutdown
        nobody does and Python prints "exception was never retrieved" when the task is collected; any other
        exception is printed with its traceback (it is a fault of the stand-in)."""
        import traceback

        from rclpy.exceptions import InvalidHandle

        for task in list(getattr(self.executor, "_futures", ())):  # the handlers the executor did not check
            exc = task.exception() if task.done() else None
            if exc is not None and not isinstance(exc, InvalidHandle):
                traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)


class SilentActionServer(ThreadedParticipant):
    """An action server whose goal replies are lost (as DDS loses a reply sent before the server's reply writer has
    matched the client): the action's three services and two topics by hand (``action_type.Impl``). A goal
    request's callback waits until :meth:`close` (its reply never arrives in time); a cancel request is recorded
    and answered as by a server that had accepted the goal. ``lose`` given, only the first ``lose`` goals are lost:
    the later ones are accepted and their result request answered at once, status SUCCEEDED and ``result`` (the
    action's default Result without one), except the first ``lose_results`` result requests, lost as well;
    ``feedback`` given (a Feedback message), it is published once for each accepted goal. ``goal_ids`` /
    ``cancel_ids`` / ``result_ids``: the ids of the requests received (bytes)."""

    def __init__(self, action_type, name: str, lose: int | None = None, result=None, feedback=None,
                 lose_results: int = 0) -> None:
        import threading

        from action_msgs.msg import GoalStatusArray
        from action_msgs.srv import CancelGoal
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.qos import qos_profile_action_status_default

        super().__init__("silent_action_server", threads=8)  # held goals each keep a thread
        self.goal_ids: list[bytes] = []
        self.cancel_ids: list[bytes] = []
        self.result_ids: list[bytes] = []
        self.answered: list[bytes] = []
        self.lose, self.result, self.feedback, self.lose_results = lose, result, feedback, lose_results
        self.FeedbackMessage = action_type.Impl.FeedbackMessage
        self.CancelGoal = CancelGoal
        self.released = threading.Event()
        n, group, impl = self.node, ReentrantCallbackGroup(), action_type.Impl
        for srv_type, suffix, cb in ((impl.SendGoalService, "send_goal", self._on_goal),
                                     (impl.GetResultService, "get_result", self._on_result),
                                     (CancelGoal, "cancel_goal", self._on_cancel)):
            n.create_service(srv_type, f"{name}/_action/{suffix}", cb, callback_group=group)
        self.feedback_pub = n.create_publisher(impl.FeedbackMessage, f"{name}/_action/feedback", 10)
        n.create_publisher(GoalStatusArray, f"{name}/_action/status", qos_profile_action_status_default)
        self.start()

    def _hold(self, request, response):
        self.released.wait(120.0)
        return response

    def _on_goal(self, request, response):
        self.goal_ids.append(bytes(request.goal_id.uuid))
        if self.lose is None or len(self.goal_ids) <= self.lose:
            return self._hold(request, response)
        self.answered.append(bytes(request.goal_id.uuid))
        response.accepted = True
        response.stamp = self.node.get_clock().now().to_msg()
        if self.feedback is not None:
            self.feedback_pub.publish(self.FeedbackMessage(goal_id=request.goal_id, feedback=self.feedback))
        return response

    def _on_result(self, request, response):
        from action_msgs.msg import GoalStatus

        self.result_ids.append(bytes(request.goal_id.uuid))
        if bytes(request.goal_id.uuid) not in self.answered or len(self.result_ids) <= self.lose_results:
            return self._hold(request, response)
        response.status = GoalStatus.STATUS_SUCCEEDED
        if self.result is not None:
            response.result = self.result
        return response

    def _on_cancel(self, request, response):
        self.cancel_ids.append(bytes(request.goal_info.goal_id.uuid))
        response.return_code = self.CancelGoal.Response.ERROR_NONE
        response.goals_canceling = [request.goal_info]
        return response

    def _release(self) -> None:
        self.released.set()
