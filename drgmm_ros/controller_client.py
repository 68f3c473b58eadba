"""The policy node's client of the arm controller's ``control_msgs/action/FollowJointTrajectory`` action.

One goal at a time from :meth:`ControllerClient.follow`, sent by :class:`drgmm_ros.action_call.ActionCall` (our
own goal id, the cancel by id of an unanswered goal and of a late acceptance, a copy sent again under a new id
when half the accept timeout passed unanswered, the result wait up to the motion's
duration plus the timeout, the cancel on a cancel request or a late result); this class turns its outcome into the
controller's terminal status, error code and string, and reports the motion's progress. The timeouts are
arguments, since the node's parameters change at run time.

Importing this module changes nothing global.
"""

from __future__ import annotations

import time
from typing import Any, Callable

from rclpy.clock import Clock
from rclpy.node import Node
from rclpy.task import Future

from drgmm_core.robot.acting import progress
from drgmm_core.robot.joint_trajectory import TrajectoryGoal

from .conversions import trajectory as trajectory_conv
from .action_call import POLL_PERIOD, ActionCall, wait_for_future  # noqa: F401  (the node's waits)

FEEDBACK_PERIOD = 0.1  # s between two progress reports of a motion


class ControllerClient:
    """A FollowJointTrajectory client of ``node`` on ``action`` (a name resolved as the node resolves it), with the
    client of that action's cancel service; ``clock`` (a steady clock) times every wait."""

    def __init__(self, node: Node, action: str, clock: Clock) -> None:
        self.node, self.action, self.clock = node, action, clock
        self.call = ActionCall(node, trajectory_conv.FollowJointTrajectory, action, clock, feedback=False)
        self.client = self.call.client

    def destroy(self) -> None:
        """Destroy the cancel service's client, then the action client."""
        self.call.destroy()

    async def follow(self, goal: TrajectoryGoal, duration: float, cancel: Future, *, wait: float, timeout: float,
                     on_accepted: Callable[[], str],
                     on_progress: Callable[[float], None] | None = None) -> tuple[str, int, str, str]:
        """Send ``goal`` (a motion of ``duration`` s) and wait for its end; ``cancel`` done = stop it.

        ``wait``: seconds for the server to appear; ``timeout``: seconds for the controller to accept or reject the
        goal, beyond ``duration`` for its result, and for the answer to a cancel. ``on_accepted`` is called once
        the goal is accepted and returns the rollout id; ``on_progress`` gets the motion's progress 0..1 (0 once the
        server is there, then every :data:`FEEDBACK_PERIOD` while it runs, and at its result).

        Returns (outcome, error code, error string, rollout id): outcome the controller's terminal status
        (``succeeded``, ``aborted``, ``canceled``), or ``unavailable``, ``no_response``, ``rejected``, ``timeout``,
        ``canceled`` (:func:`drgmm_core.robot.acting.controller_outcome` reads it).
        """
        report = on_progress or (lambda _fraction: None)
        if not await self.call.wait_server(wait, cancel):
            return ("canceled" if cancel.done() else "unavailable"), 0, "", ""
        report(0.0)
        accepted: dict[str, Any] = {}

        def started(_handle: Any) -> None:
            accepted["rid"], accepted["t0"] = on_accepted(), time.monotonic()
            if on_progress is not None:
                accepted["timer"] = self.node.create_timer(FEEDBACK_PERIOD, lambda: report(
                    progress(time.monotonic() - accepted["t0"], duration)), clock=self.clock)

        try:
            out = await self.call.call(trajectory_conv.fjt_goal_to_msg(goal), server_timeout=wait,
                                       accept_timeout=timeout, result_timeout=duration + timeout, cancel=cancel,
                                       cancel_timeout=timeout, on_accepted=started, resend_every=timeout / 2)
        finally:
            if "timer" in accepted:
                self.node.destroy_timer(accepted["timer"])
        if not out.accepted:  # unavailable, no_response, rejected, or canceled before an acceptance
            return out.outcome, 0, "", ""
        rid = accepted["rid"]
        if not out.cancel_requested:
            r = trajectory_conv.fjt_result_from_msg(out.result, out.status)
            report(1.0 if r.status == "succeeded" else progress(time.monotonic() - accepted["t0"], duration))
            return r.status, r.error_code, r.error_string, rid
        if out.outcome == "canceled" and out.result is not None:
            r = trajectory_conv.fjt_result_from_msg(out.result, out.status)
            return ("succeeded" if r.status == "succeeded" else "canceled"), r.error_code, r.error_string, rid
        if out.outcome == "canceled":  # the controller did not end the goal: say so, the arm may still move
            return out.outcome, 0, (f"no result from the controller within {timeout:g} s of the cancel: its goal "
                                    "may still be executing"), rid
        return out.outcome, 0, "", rid
