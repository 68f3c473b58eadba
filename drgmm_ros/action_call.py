"""One action goal from a client, sent so that it can always be stopped: the policy's goals to the arm controller,
``drgmm act``'s and the demo's goals to the policy.

:meth:`ActionCall.call` waits for the server, sends the goal with an id of the caller's own
(:mod:`drgmm_ros.goal_ids`), and when no answer comes within the resend period cancels that id on the action's
cancel service (and again if the acceptance arrives late: a lost reply must not leave a motion running) and sends
the goal again under a new id, until the acceptance deadline (:meth:`ActionCall.send` is that part alone: it returns
the goal's handle to a caller that follows the goal itself). A server's reply is lost when its reply writer has not
yet matched the client's reader (DDS discovery is not symmetric: the client can see the server before the server
sees the client); rclpy's and rclcpp's servers then never execute that goal (rclpy keeps it as accepted, so the same
id again would be refused as a known goal), and a copy under a new id is what gets it done. Once accepted it waits
for the result up to a timeout (:meth:`ActionCall.result`: asked again every resend period without an answer, as a
result's reply can be lost too), canceling the goal on timeout or on the caller's cancel request. The feedback of
the goal is collected by its id from the action's feedback topic; feedback sent before the result travels on that
topic while the result comes as a service reply, so after the result the call waits for the feedback still in
flight: until it has them all when the result says how many were sent (Act's ``feedback_count``), else a short
grace.

Every wait is a coroutine of the node's executor (:func:`wait_for_future`: futures, done-callbacks and a timer of a
steady clock, never a spin inside a callback), so a call runs in a lifecycle node's multi-threaded executor as well
as in a :class:`drgmm_ros.participant.Participant` (:meth:`~drgmm_ros.participant.Participant.run`).

Importing this module changes nothing global.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.task import Future

from . import goal_ids
from .goal_status import status_name
from .participant import RESEND_EVERY, resend_step

POLL_PERIOD = 0.05  # s between two checks for the action server


async def wait_for_future(node: Node, clock: Clock, future: Future, timeout: float | None, *also: Future) -> bool:
    """Wait, in a coroutine of ``node``'s executor, until ``future`` is done, one of ``also`` is, or ``timeout`` s
    of ``clock`` passed (None: no deadline); returns whether ``future`` is done."""
    if future.done():
        return True
    woken = Future(executor=node.executor)

    def wake(*_: Any) -> None:
        if not woken.done():
            woken.set_result(None)

    for f in (future, *also):
        f.add_done_callback(wake)
    timer = None if timeout is None else node.create_timer(max(timeout, 1e-6), wake, clock=clock)
    try:
        await woken
    finally:
        if timer is not None:
            node.destroy_timer(timer)
    return future.done()


@dataclass
class GoalOutcome:
    """How one goal ended.

    ``outcome``: the goal's terminal state (``succeeded``, ``aborted``, ``canceled``) when its result came, else
    ``unavailable`` (no server in time), ``no_response`` (no acceptance in time: canceled by its id), ``rejected``,
    ``timeout`` (no result in time: canceled), ``canceled`` (the caller's cancel request, before a result);
    ``accepted`` from :meth:`ActionCall.send`, which does not wait for the result.
    ``goal_id`` the id of the last copy sent; ``attempts`` how many copies of the goal were sent (each unanswered
    one canceled by its id). ``status`` the result's ``action_msgs/GoalStatus`` code (STATUS_UNKNOWN without a
    result); ``result`` the result message (None without one, also after a cancel whose result did not come);
    ``feedback`` the goal's feedback messages in arrival order; ``accepted`` whether the server accepted it;
    ``cancel_requested`` whether this call asked the server to cancel it; ``note`` a sentence on a cancel left
    unanswered.
    """

    outcome: str
    goal_id: Any
    attempts: int = 0
    status: int = GoalStatus.STATUS_UNKNOWN
    result: Any = None
    feedback: list = field(default_factory=list)
    accepted: bool = False
    cancel_requested: bool = False
    note: str = ""
    handle: Any = field(default=None, repr=False)  # rclpy's ClientGoalHandle once the server answered

    @property
    def status_name(self) -> str:
        """The name of :attr:`status` (:mod:`drgmm_ros.goal_status`)."""
        return status_name(self.status)


class ActionCall:
    """A client of ``node`` on action ``name`` (resolved as the node resolves it) of type ``action_type``, with
    the client of the action's cancel service; ``clock`` times every wait (default a steady clock); ``log``: warn
    in the node's log when a goal is canceled unanswered (a tool that prints one error line says it itself)."""

    def __init__(self, node: Node, action_type: Any, name: str, clock: Clock | None = None, *,
                 log: bool = True, feedback: bool = True) -> None:
        self.node, self.name, self.log = node, name, log
        self.clock = clock if clock is not None else Clock(clock_type=ClockType.STEADY_TIME)
        self.client = ActionClient(node, action_type, name)
        # created with the action client, so that it is discovered by the time an unanswered goal needs it
        self.cancel_client = goal_ids.cancel_client(node, name)
        # the feedback topic read here, by goal id (``feedback`` False: not read): rclpy's client drops a goal's
        # feedback callback once its result is in, and the feedback sent before the result may come after it
        self._collectors: dict[bytes, Callable[[Any], None]] = {}
        self.feedback_sub = None if not feedback else node.create_subscription(
            action_type.Impl.FeedbackMessage, f"{name}/_action/feedback", self._on_feedback, QoSProfile(depth=100))

    def destroy(self) -> None:
        """Destroy the feedback subscription, the cancel service's client, then the action client."""
        if self.feedback_sub is not None:
            self.node.destroy_subscription(self.feedback_sub)
        self.node.destroy_client(self.cancel_client)
        self.client.destroy()

    def _on_feedback(self, msg: Any) -> None:
        collect = self._collectors.get(bytes(msg.goal_id.uuid))
        if collect is not None:
            collect(msg.feedback)

    def server_is_ready(self) -> bool:
        return self.client.server_is_ready()

    async def wait(self, future: Future, timeout: float | None, *also: Future) -> bool:
        """:func:`wait_for_future` on this call's node and clock."""
        return await wait_for_future(self.node, self.clock, future, timeout, *also)

    async def wait_server(self, timeout: float, cancel: Future | None = None) -> bool:
        """Whether the server appeared within ``timeout`` s (False at once on ``cancel``)."""
        deadline = time.monotonic() + timeout
        stop = () if cancel is None else (cancel,)
        while not self.client.server_is_ready():
            if time.monotonic() >= deadline or (cancel is not None and cancel.done()):
                return False
            await self.wait(Future(), min(POLL_PERIOD, max(1e-3, deadline - time.monotonic())), *stop)
        return True

    async def send(self, goal: Any, *, server_timeout: float, accept_timeout: float,
                   resend_every: float | None = RESEND_EVERY, cancel: Future | None = None, cancel_wait: float = 0.0,
                   on_feedback: Callable[[Any], None] | None = None) -> GoalOutcome:
        """Send ``goal`` (the action's Goal message) until the server answers; the result is not waited for.

        ``server_timeout``: s for the server to appear; ``accept_timeout``: s for the acceptance; ``resend_every``:
        s after which a copy without an answer is canceled by its id (again if accepted late) and the goal sent again
        under a new id (None: one copy); ``cancel`` done = stop sending (the copy in flight canceled as an
        unanswered one); ``cancel_wait``: s spent waiting for the last cancel's answer. The outcome is
        ``accepted`` (:attr:`GoalOutcome.handle` set; the goal's feedback goes to ``out.feedback`` and
        ``on_feedback(msg)`` until :meth:`forget`), ``rejected``, ``unavailable``, ``no_response`` or
        ``canceled``.
        """
        out = GoalOutcome("unavailable", goal_ids.new_goal_id())  # our id, so that an unanswered goal can be canceled

        def canceled() -> bool:
            return cancel is not None and cancel.done()

        def collect(msg: Any) -> None:
            out.feedback.append(msg)
            if on_feedback is not None:
                on_feedback(msg)

        if not await self.wait_server(server_timeout, cancel):
            out.outcome = "canceled" if canceled() else "unavailable"
            return out
        stop = () if cancel is None else (cancel,)
        deadline = time.monotonic() + accept_timeout
        while True:
            out.attempts += 1
            self._collectors[bytes(out.goal_id.uuid)] = collect
            sent, t_sent = self.client.send_goal_async(goal, goal_uuid=out.goal_id), time.monotonic()
            left = max(0.0, deadline - t_sent)
            if await self.wait(sent, resend_step(left, resend_every), *stop):
                break
            self.forget(out)
            sent.add_done_callback(self._cancel_late)  # accepted after all: stop it
            last = canceled() or resend_every is None or deadline - time.monotonic() < 1e-3
            answer = self._cancel_unanswered(out.goal_id, time.monotonic() - t_sent, again=not last)
            if last:
                out.cancel_requested = True
                if cancel_wait > 0:
                    await self.wait(answer, cancel_wait)
                out.outcome = "canceled" if canceled() else "no_response"
                return out
            out.goal_id = goal_ids.new_goal_id()
        out.handle = sent.result()
        out.accepted = out.handle.accepted
        out.outcome = "accepted" if out.accepted else "rejected"
        if not out.accepted:
            self.forget(out)
        return out

    async def result(self, handle: Any, timeout: float | None, *, resend_every: float | None = RESEND_EVERY,
                     cancel: Future | None = None, asked: list[Future] | None = None) -> Any:
        """The result response (``status``, ``result``) of the accepted goal ``handle``, None after ``timeout`` s
        (None: no deadline) or on ``cancel``. The result is asked for again every ``resend_every`` s without an
        answer (None: once): asking is idempotent, and its reply can be lost as a goal's can; the server answers
        every request once the goal ends. ``asked``: the requests so far (appended to; passed again for the same
        goal, an earlier request's answer still counts)."""
        asked = [] if asked is None else asked
        stop = () if cancel is None else (cancel,)
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            asked.append(handle.get_result_async())
            left = None if end is None else max(0.0, end - time.monotonic())
            await self.wait(asked[-1], resend_step(left, resend_every), *asked[:-1], *stop)
            answered = next((f for f in asked if f.done()), None)
            if answered is not None:
                return answered.result()
            if (cancel is not None and cancel.done()) or resend_every is None or (
                    end is not None and end - time.monotonic() < 1e-3):
                return None

    def forget(self, out: GoalOutcome) -> None:
        """Stop collecting the feedback of the goal of ``out``."""
        self._collectors.pop(bytes(out.goal_id.uuid), None)

    async def call(self, goal: Any, *, server_timeout: float, accept_timeout: float, result_timeout: float | None,
                   cancel: Future | None = None, cancel_timeout: float = 5.0, cancel_wait: float = 0.0,
                   resend_every: float | None = RESEND_EVERY,
                   on_accepted: Callable[[Any], None] | None = None,
                   on_feedback: Callable[[Any], None] | None = None,
                   feedback_grace: float = 0.0, feedback_count: Callable[[Any], int | None] | None = None,
                   feedback_timeout: float = 2.0) -> GoalOutcome:
        """Send ``goal`` (the action's Goal message, by :meth:`send`) and wait for its end.

        ``server_timeout``, ``accept_timeout``, ``resend_every``, ``cancel_wait``: as :meth:`send`; a goal unanswered
        at the deadline ends ``no_response``. ``result_timeout``: s from the acceptance for the result (None: no
        deadline; late: the goal is canceled); ``cancel`` done = stop the goal (before its acceptance: as an
        unanswered one); ``cancel_timeout``: s for the answer to a cancel and then for the result of the canceled
        goal. ``on_accepted(handle)`` runs once the goal is accepted, ``on_feedback(msg)`` on each feedback message
        of this goal. After the result the call takes the feedback still in flight: until there are
        ``feedback_count(result)`` messages, at most ``feedback_timeout`` s, when the result says how many were sent;
        else for ``feedback_grace`` s.
        """
        arrived = Future(executor=self.node.executor)  # done when the feedback expected is all there
        expected: int | None = None
        received = 0

        def feedback(msg: Any) -> None:
            nonlocal received
            received += 1
            if on_feedback is not None:
                on_feedback(msg)
            if expected is not None and received >= expected and not arrived.done():
                arrived.set_result(None)

        out = await self.send(goal, server_timeout=server_timeout, accept_timeout=accept_timeout,
                              resend_every=resend_every, cancel=cancel, cancel_wait=cancel_wait, on_feedback=feedback)
        if out.outcome != "accepted":
            return out
        try:
            handle = out.handle
            if on_accepted is not None:
                on_accepted(handle)
            asked: list[Future] = []
            got = await self.result(handle, result_timeout, resend_every=resend_every, cancel=cancel, asked=asked)
            if got is None:
                out.outcome = "canceled" if cancel is not None and cancel.done() else "timeout"
                out.cancel_requested = True
                await self.wait(handle.cancel_goal_async(), cancel_timeout)
                got = await self.result(handle, cancel_timeout, resend_every=resend_every, asked=asked)
                if got is None:
                    out.note = (f"no result from {self.name} within {cancel_timeout:g} s of the cancel: its goal "
                                "may still be executing")
                    return out
                out.status, out.result = got.status, got.result
                return out
            out.status, out.result = got.status, got.result
            out.outcome = status_name(out.status)
            expected = None if feedback_count is None else feedback_count(out.result)
            if expected is None and feedback_grace > 0:
                await self.wait(Future(), feedback_grace)
            elif expected is not None and received < expected:
                await self.wait(arrived, feedback_timeout)
            return out
        finally:
            self.forget(out)

    def _cancel_unanswered(self, goal_id: Any, waited: float, again: bool) -> Future:
        """Ask the server to cancel a goal it never answered (within ``waited`` s): it may have accepted it, its
        reply lost; ``again``: the goal is sent again."""
        if self.log:
            self.node.get_logger().warning(
                f"no answer from {self.name} to goal {goal_ids.goal_id_hex(goal_id)} within {waited:.3g} s: asking it "
                "to cancel that goal in case it was accepted" + ("; sending the goal again" if again else ""))
        return goal_ids.cancel_by_id(self.cancel_client, goal_id)

    @staticmethod
    def _cancel_late(sent: Future) -> None:
        goal = sent.result()
        if goal is not None and goal.accepted:
            goal.cancel_goal_async()
