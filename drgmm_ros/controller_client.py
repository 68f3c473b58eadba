"""The policy node's client of the arm controller's ``control_msgs/action/FollowJointTrajectory`` action.

One goal at a time from :meth:`ControllerClient.follow`: wait for the server, send the goal with an id of our own,
and when no accept/reject comes in time cancel that id on the controller's ``_action/cancel_goal`` service, and
cancel it again if the acceptance arrives late (:mod:`drgmm_ros.goal_ids`: a reply lost in DDS discovery must not
leave the arm moving); once accepted, wait for the result up to the motion's duration plus the timeout, canceling
the goal on a cancel request or when the result is late. The timeouts are arguments, since the node's parameters
change at run time.

Importing this module changes nothing global.
"""

from __future__ import annotations

import time
from typing import Any, Callable

from rclpy.action import ActionClient
from rclpy.clock import Clock
from rclpy.node import Node
from rclpy.task import Future

from drgmm_core.robot.acting import progress
from drgmm_core.robot.joint_trajectory import TrajectoryGoal

from .conversions import trajectory as trajectory_conv
from . import goal_ids

FEEDBACK_PERIOD = 0.1  # s between two progress reports of a motion
POLL_PERIOD = 0.05  # s between two checks for the controller's server


async def wait_for_future(node: Node, clock: Clock, future: Future, timeout: float, *also: Future) -> bool:
    """Wait, in a coroutine of ``node``'s executor, until ``future`` is done, one of ``also`` is, or ``timeout`` s
    of ``clock`` passed; returns whether ``future`` is done."""
    if future.done():
        return True
    woken = Future(executor=node.executor)

    def wake(*_: Any) -> None:
        if not woken.done():
            woken.set_result(None)

    for f in (future, *also):
        f.add_done_callback(wake)
    timer = node.create_timer(timeout, wake, clock=clock)
    try:
        await woken
    finally:
        node.destroy_timer(timer)
    return future.done()


class ControllerClient:
    """A FollowJointTrajectory client of ``node`` on ``action`` (a name resolved as the node resolves it), with the
    client of that action's cancel service; ``clock`` (a steady clock) times every wait."""

    def __init__(self, node: Node, action: str, clock: Clock) -> None:
        self.node, self.action, self.clock = node, action, clock
        self.client = ActionClient(node, trajectory_conv.FollowJointTrajectory, action)
        # the controller's cancel service, for a goal whose answer never came (_cancel_unanswered); created with
        # the action client, so that it is discovered by the time it is needed
        self.cancel_client = goal_ids.cancel_client(node, action)

    def destroy(self) -> None:
        """Destroy the cancel service's client, then the action client."""
        self.node.destroy_client(self.cancel_client)
        self.client.destroy()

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
        if not await self._server_ready(cancel, wait):
            return ("canceled" if cancel.done() else "unavailable"), 0, "", ""
        report(0.0)
        goal_id = goal_ids.new_goal_id()  # ours, so that an unanswered goal can still be canceled
        sent = self.client.send_goal_async(trajectory_conv.fjt_goal_to_msg(goal), goal_uuid=goal_id)
        if not await self._wait(sent, timeout, cancel):
            sent.add_done_callback(self._cancel_late)  # accepted after all: stop it
            self._cancel_unanswered(goal_id, timeout)
            return ("canceled" if cancel.done() else "no_response"), 0, "", ""
        handle = sent.result()
        if not handle.accepted:
            return "rejected", 0, "", ""
        rid = on_accepted()
        started = time.monotonic()
        timer = None if on_progress is None else self.node.create_timer(
            FEEDBACK_PERIOD, lambda: report(progress(time.monotonic() - started, duration)), clock=self.clock)
        try:
            done = handle.get_result_async()
            if await self._wait(done, duration + timeout, cancel):
                r = trajectory_conv.fjt_result_from_msg(done.result().result, done.result().status)
                report(1.0 if r.status == "succeeded" else progress(time.monotonic() - started, duration))
                return r.status, r.error_code, r.error_string, rid
            outcome = "canceled" if cancel.done() else "timeout"
            await self._wait(handle.cancel_goal_async(), timeout)
            if await self._wait(done, timeout) and outcome == "canceled":
                r = trajectory_conv.fjt_result_from_msg(done.result().result, done.result().status)
                return ("succeeded" if r.status == "succeeded" else "canceled"), r.error_code, r.error_string, rid
            if outcome == "canceled":  # the controller did not end the goal: say so, the arm may still move
                return outcome, 0, (f"no result from the controller within {timeout:g} s of the cancel: its goal "
                                    "may still be executing"), rid
            return outcome, 0, "", rid
        finally:
            if timer is not None:
                self.node.destroy_timer(timer)

    async def _server_ready(self, cancel: Future, wait: float) -> bool:
        deadline = time.monotonic() + wait
        while not self.client.server_is_ready():
            if time.monotonic() >= deadline or cancel.done():
                return False
            await self._wait(Future(), min(POLL_PERIOD, max(1e-3, deadline - time.monotonic())), cancel)
        return True

    def _cancel_unanswered(self, goal_id, timeout: float) -> None:
        """Ask the controller to cancel a goal it never answered: it may have accepted it, its reply lost
        (:mod:`drgmm_ros.goal_ids`), and be moving the arm."""
        self.node.get_logger().warning(
            f"no answer from {self.action} to goal {goal_ids.goal_id_hex(goal_id)} within {timeout:g} s: asking it "
            "to cancel that goal in case it was accepted")
        goal_ids.cancel_by_id(self.cancel_client, goal_id)

    @staticmethod
    def _cancel_late(sent: Future) -> None:
        goal = sent.result()
        if goal is not None and goal.accepted:
            goal.cancel_goal_async()

    async def _wait(self, future: Future, timeout: float, *also: Future) -> bool:
        return await wait_for_future(self.node, self.clock, future, timeout, *also)
