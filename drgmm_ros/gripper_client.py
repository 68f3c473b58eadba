"""The policy node's client of the gripper controller's ``control_msgs/action/GripperCommand`` action.

:meth:`GripperClient.run` sends a motion's gripper commands (:func:`drgmm_core.robot.gripper.gripper_switches`),
each at its ``time_from_start`` counted from the arm's acceptance of the trajectory, one after the other, each sent
by :class:`drgmm_ros.action_call.ActionCall` (our goal id, canceled when unanswered, late or stopped), and says how
each ended. :func:`describe` puts that in one phrase for the Act result.

Importing this module changes nothing global.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence

from rclpy.clock import Clock
from rclpy.node import Node
from rclpy.task import Future

from drgmm_core.robot.gripper import GripperGoal, GripperResult, GripperSwitch

from .action_call import ActionCall
from .conversions import gripper as gripper_conv


@dataclass(frozen=True)
class GripperOutcome:
    """How one command ended: ``outcome`` the goal's terminal state (``succeeded``, ``aborted``, ``canceled``) or
    ``unavailable``, ``no_response``, ``rejected``, ``timeout``, ``not_sent`` (the motion stopped first); ``result``
    the controller's result (None without one)."""

    switch: GripperSwitch
    outcome: str
    result: GripperResult | None = None

    @property
    def ok(self) -> bool:
        """The controller ended the command succeeded."""
        return self.outcome == "succeeded"


class GripperClient:
    """A GripperCommand client of ``node`` on ``action``; ``clock`` (a steady clock) times every wait."""

    def __init__(self, node: Node, action: str, clock: Clock) -> None:
        self.node, self.action = node, action
        self.call = ActionCall(node, gripper_conv.GripperCommand, action, clock, feedback=False)

    def destroy(self) -> None:
        """Destroy the cancel service's client, then the action client."""
        self.call.destroy()

    async def run(self, switches: Sequence[GripperSwitch], start: float, stop: Future, *, max_effort: float,
                  wait: float, timeout: float) -> list[GripperOutcome]:
        """Send each command at ``start`` (``time.monotonic()`` of the trajectory's time 0) + its time, after the
        previous one ended; ``stop`` done = send no more (the one running is canceled). ``wait``: s for the server,
        ``timeout``: s for the acceptance and for the result."""
        out: list[GripperOutcome] = []
        for sw in switches:
            delay = start + sw.time - time.monotonic()
            if delay > 0 and not stop.done():
                await self.call.wait(Future(), delay, stop)
            if stop.done():
                out.append(GripperOutcome(sw, "not_sent"))
                continue
            goal = gripper_conv.gripper_goal_to_msg(GripperGoal(sw.position, max_effort))
            r = await self.call.call(goal, server_timeout=wait, accept_timeout=timeout, result_timeout=timeout,
                                     cancel=stop, cancel_timeout=timeout, resend_every=timeout / 2)
            ended = r.result is not None and r.outcome in ("succeeded", "aborted", "canceled")
            result = gripper_conv.gripper_result_from_msg(r.result, r.status) if ended else None
            out.append(GripperOutcome(sw, r.outcome, result))
        return out


def describe(outcomes: Sequence[GripperOutcome], action: str) -> str:
    """One phrase for the Act result: each command, when it was due and how it ended."""
    if not outcomes:
        return f"gripper ({action}): no command (the opening stays on one side of gripper_threshold)"
    parts = []
    for o in outcomes:
        what = f"{'close' if o.switch.closing else 'open'} at {o.switch.time:.2f} s"
        parts.append(f"{what} {o.result.describe() if o.result is not None else o.outcome}")
    return f"gripper ({action}): " + "; ".join(parts)
