"""``drgmm act``: one ``drgmm_interfaces/action/Act`` goal to a policy node, its feedback and result printed."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any, Sequence

from drgmm_core.errors import DrgmmError
from drgmm_core.robot.policy_settings import PolicySettings

from .common import ACTED, DEFAULT_POLICY_NODE, NO_ACTION, CliError, Ros, add_namespace, context_values
from .context import task_context_names


def add_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--context", default="", metavar="V,...",
                   help="the context values, comma-separated (default none: the policy's latest context)")
    p.add_argument("--names", default="", metavar="N,...", help="comma-separated names of the values (default "
                   "none: the model's order; with --task the task's)")
    p.add_argument("--task", default="", metavar="NAME|FILE", help="the task (a shipped name or a task file, "
                   "docs/tasks.md): names the --context values as its context entries, refused when their count "
                   "or --names are not the task's")
    mode = PolicySettings.TABLE["mode"]
    p.add_argument("--mode", choices=mode.choices, default="", help=f"{mode.summary()} Default: the node's mode "
                   "parameter.")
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
    add_namespace(p)
    p.set_defaults(func=cmd_act)


def _act_context(a: argparse.Namespace) -> tuple[list[float], list[str]]:
    """The goal's context values and names from ``--context`` / ``--names`` (both empty: the latest context)."""
    values = context_values([a.context]) if a.context.strip() else []
    names = [n.strip() for n in a.names.split(",")] if a.names.strip() else []
    if names and len(names) != len(values):
        raise CliError(f"--names has {len(names)} names for {len(values)} values" if values else
                       "--names needs --context (the values they name)")
    if values and a.task.strip():
        names = list(task_context_names(a.task, values, names))
    if not (math.isfinite(a.wait) and a.wait > 0):
        raise CliError(f"--wait must be > 0 s, got {a.wait}")
    if a.timeout is not None and not (math.isfinite(a.timeout) and a.timeout > 0):
        raise CliError(f"--timeout must be > 0 s, got {a.timeout}")
    return values, names


def _act_interface() -> Any:
    try:
        from drgmm_interfaces.action import Act
    except ImportError:
        from ..conversions.interfaces import INTERFACES_MISSING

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
    with Ros(a.ros_args, "act", a.namespace) as ros:
        from rclpy.task import Future

        from drgmm_core.robot.acting import ActGoal
        from drgmm_core.robot.context import Context

        from .. import goal_ids
        from ..action_call import ActionCall
        from ..conversions import act as act_conv

        name = ros.resolve(f"{a.node.strip().rstrip('/') or DEFAULT_POLICY_NODE}/act")
        call = ActionCall(ros.node, Act, name, log=False)  # the unanswered goal is this tool's one error line
        ros.owned.append(call)
        ros.wait_for(call.server_is_ready, a.wait, f"no Act server at {name} (is the policy node running and "
                     "active?)")
        now = ros.node.get_clock().now().nanoseconds * 1e-9 if values else 0.0  # given now, on the command line
        goal = act_conv.act_goal_to_msg(ActGoal(Context(values, tuple(names), now), a.mode, not a.dry_run))
        feedback: list[tuple[str, float]] = []

        def on_feedback(msg: Any) -> None:
            try:
                fb = act_conv.act_feedback_from_msg(msg)
            except DrgmmError as exc:  # a server that is not ours: say it, keep waiting for the result
                print(f"drgmm: warning: {exc}", file=sys.stderr, flush=True)
                return
            feedback.append((fb.stage, fb.progress))
            if not a.json:
                print(f"feedback: {fb.stage} {100 * fb.progress:.0f} %", flush=True)

        accepted = []

        def on_accepted(_handle: Any) -> None:
            accepted.append(True)
            if not a.json:
                print(f"goal accepted by {name}" + (" (plan only)" if a.dry_run else ""), flush=True)

        stop = Future()  # a Ctrl-C cancels an accepted goal; before its acceptance the goal must be known first
        task = ros.executor.create_task(call.call(
            goal, server_timeout=a.wait, accept_timeout=a.wait, result_timeout=a.timeout, cancel=stop,
            cancel_timeout=5.0, cancel_wait=2.0, on_accepted=on_accepted, on_feedback=on_feedback,
            feedback_count=lambda result: result.feedback_count or None, feedback_timeout=FEEDBACK_DEADLINE,
            feedback_grace=FEEDBACK_DRAIN))
        while not task.done():
            if ros.stopped and accepted and not stop.done():
                stop.set_result(None)
            ros.spin()
        out = task.result()
        if out.outcome == "no_response":
            if out.attempts == 1:
                raise CliError(f"no answer to the goal from {name} within {a.wait:g} s; asked it to cancel that "
                               f"goal ({goal_ids.goal_id_hex(out.goal_id)}) in case it was accepted")
            raise CliError(f"no answer to the goal from {name} within {a.wait:g} s ({out.attempts} copies sent, "
                           f"the last {goal_ids.goal_id_hex(out.goal_id)}); asked it to cancel each in case it was "
                           "accepted")
        if out.outcome == "unavailable":
            raise CliError(f"no Act server at {name} within {a.wait:g} s")
        if out.outcome == "rejected":
            _print_act(None, "rejected", feedback, a.json, f"goal rejected by {name} (another goal is running, or "
                       "the node is not active)")
            return NO_ACTION
        if ros.stopped:
            raise KeyboardInterrupt
        if out.outcome == "timeout":
            raise CliError(f"no result from {name} within {a.timeout:g} s: the goal was canceled")
        result = act_conv.act_result_from_msg(out.result)
        _print_act(result, out.status_name, feedback, a.json)
        return ACTED if result.acted else NO_ACTION


#: seconds ``drgmm act`` waits after the result for the feedback sent before it, when the result says how many
FEEDBACK_DEADLINE = 2.0
#: seconds it keeps taking feedback after the result of a server that does not count its feedback
FEEDBACK_DRAIN = 0.2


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
