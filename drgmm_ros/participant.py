"""A ROS participant of its own for a program that drives ROS from a plain loop: the ``drgmm`` tools, the demo's
coordinator, the simulated teacher and the tests.

:class:`Participant` holds an rclpy context of its own (so several can live in one process, and none touches the
default context's signal handlers), one node and its executor. Waits have deadlines and spin the executor while they
wait (:meth:`Participant.spin_until`, :meth:`Participant.wait`); a coroutine (an action call of
:mod:`drgmm_ros.action_call`) runs as a task of the executor (:meth:`Participant.run`); idempotent service calls are
sent again when their answer is late (:func:`call_service`: DDS drops a reply sent before the server's reply writer
matched the client). Subclasses say what to check between spins (:meth:`Participant.check`) and which error a timeout
raises (:meth:`Participant.timed_out`).

Importing this module changes nothing global and does not import rclpy (the model commands run without ROS).
"""

from __future__ import annotations

import time
from typing import Any, Callable

from drgmm_core.errors import DrgmmInputError

#: seconds without an answer after which an idempotent service request is sent again
RESEND_EVERY = 5.0


def resend_step(left: float | None, resend_every: float | None) -> float | None:
    """How long to wait for an answer before the next copy: ``resend_every`` s, no longer than the ``left`` s to
    the deadline (None for either: no bound from it)."""
    if resend_every is None or left is None:
        return left if resend_every is None else resend_every
    return min(resend_every, left)


def wait_until(predicate: Callable[[], bool], timeout: float, spin: Callable[[], None] | None = None) -> bool:
    """Poll ``predicate`` (running ``spin`` between polls, else sleeping 10 ms) until it holds or ``timeout``
    seconds passed; returns whether it held."""
    end = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= end:
            return False
        if spin is not None:
            spin()
        else:
            time.sleep(0.01)


def call_service(client: Any, request: Any = None, *, timeout: float, spin: Callable[[], None] | None = None,
                 what: str | None = None, resend_every: float | None = RESEND_EVERY) -> Any:
    """The answer to a service call, the request sent again after ``resend_every`` seconds without one (None: sent
    once, for a call that is not idempotent); the first answer to any of the copies is returned.

    ``client``: an rclpy ``Client`` and its ``request`` (the service is waited for first, within the same
    deadline), or a function that sends the request and returns its future (``lambda:
    param_client.set_parameters([...])``). ``spin``: what runs between polls (a participant's spin). A
    ``TimeoutError`` after ``timeout`` seconds.
    """
    end = time.monotonic() + timeout
    if request is not None:
        what = what or f"the answer of {client.srv_name}"
        if not wait_until(client.service_is_ready, timeout, spin):
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for the service {client.srv_name}")

        def send() -> Any:
            return client.call_async(request)
    else:
        what, send = what or "the answer of a service call", client
    futures: list[Any] = []
    try:
        while True:
            futures.append(send())
            left = end - time.monotonic()
            step = resend_step(left, resend_every)
            if wait_until(lambda: any(f.done() for f in futures), max(0.0, step), spin):
                return next(f for f in futures if f.done()).result()
            if time.monotonic() >= end or resend_every is None:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what} ({len(futures)} request(s) "
                                   "sent)")
    finally:
        if request is not None and hasattr(client, "remove_pending_request"):
            for f in futures:
                if not f.done():
                    client.remove_pending_request(f)


class Participant:
    """An rclpy context of its own, one node ``name`` (in ``namespace``, with the command-line ``args`` such as
    ``["prog", "--ros-args", "-r", ...]``) and its executor (``threads`` > 1: a multi-threaded one).

    Entities with a ``destroy`` of their own (an ActionServer, an :class:`~drgmm_ros.action_call.ActionCall`) go
    in ``self.owned``: :meth:`close` destroys them before the node.
    """

    #: seconds one spin of the plain loop waits for work
    spin_period = 0.02

    def __init__(self, name: str, *, namespace: str | None = None, args: list[str] | None = None,
                 threads: int = 1) -> None:
        import rclpy
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(args=args, context=self.ctx, signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node = rclpy.create_node(name, namespace=namespace or None, context=self.ctx)
        except Exception:
            rclpy.try_shutdown(context=self.ctx)
            raise
        self.executor = (SingleThreadedExecutor(context=self.ctx) if threads == 1
                         else MultiThreadedExecutor(num_threads=threads, context=self.ctx))
        self.executor.add_node(self.node)
        self.owned: list[Any] = []
        self.label = f"participant {name}"  # what a teardown warning names

    # ------------------------------------------------------------------ spinning and waiting
    def spin(self, timeout: float | None = None) -> None:
        """Run the work that is ready, waiting up to ``timeout`` s (default :attr:`spin_period`) for some."""
        self.executor.spin_once(timeout_sec=max(0.0, self.spin_period if timeout is None else timeout))

    def check(self) -> None:
        """Called between spins of every wait: raise to stop waiting (e.g. a node process that died)."""

    def timed_out(self, what: str, timeout: float) -> Exception:
        """The error :meth:`wait` raises when ``what`` did not happen within ``timeout`` s."""
        return TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")

    def _spin_and_check(self) -> None:
        self.spin()
        self.check()

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``predicate`` holds (True) or ``timeout`` seconds passed (False), calling :meth:`check`
        between spins."""
        return wait_until(predicate, timeout, self._spin_and_check)

    def wait(self, predicate: Callable[[], bool], what: str, timeout: float) -> None:
        """Spin until ``predicate`` holds; :meth:`timed_out` ``(what, timeout)`` is raised after ``timeout`` s."""
        if not self.spin_until(predicate, timeout):
            raise self.timed_out(what, timeout)

    def call(self, client: Any, request: Any = None, *, timeout: float, what: str | None = None,
             resend_every: float | None = RESEND_EVERY) -> Any:
        """:func:`call_service` spinning this participant; its timeout raised as :meth:`timed_out`."""
        try:
            return call_service(client, request, timeout=timeout, spin=self._spin_and_check, what=what,
                                resend_every=resend_every)
        except TimeoutError as exc:
            raise self.timed_out(str(exc).removeprefix(f"timed out after {timeout:.0f} s waiting for "),
                                 timeout) from None

    def run(self, coroutine: Any) -> Any:
        """Run ``coroutine`` as a task of the executor, spinning (and :meth:`check`-ing) until it is done (its own
        deadlines bound it); returns its result, raises its exception."""
        task = self.executor.create_task(coroutine)
        while not task.done():
            self._spin_and_check()
        return task.result()

    # ------------------------------------------------------------------ entities
    def subscribe(self, msg_type: Any, topic: str, callback: Callable[[Any], None], qos: Any) -> Any:
        """A subscription whose ``callback`` may raise DrgmmInputError on a malformed message of another
        participant: that message is skipped."""
        def convert_or_skip(msg: Any) -> None:
            try:
                callback(msg)
            except DrgmmInputError:
                pass

        return self.node.create_subscription(msg_type, topic, convert_or_skip, qos)

    # ------------------------------------------------------------------ teardown
    def _release(self) -> None:
        """What to let go of before the executor stops (subclasses: e.g. callbacks that wait)."""

    #: the status this process ends with if the teardown deadlocks with the GIL held, when the participant belongs
    #: to a program that ends after it (a tool, the demo's coordinator); None: never (a test's participant)
    frozen_exit_status: int | None = None

    def close(self) -> bool:
        """Release what waits, shut the executor down, destroy the owned entities, the node and the context, within
        :data:`drgmm_ros.teardown.TEARDOWN_TIMEOUT_S`; returns False when the DDS teardown deadlocked (it is left
        behind on its thread after a warning, so one stuck participant does not hang its program). A deadlock that
        holds the GIL ends the process with :attr:`frozen_exit_status` when set (docs/teardown.md)."""
        from .teardown import TEARDOWN_TIMEOUT_S, cancel_exit_deadline, exit_deadline, run_bounded

        self._release()

        def steps() -> None:
            try:
                self.executor.shutdown()
                for entity in self.owned:
                    entity.destroy()
                self.node.destroy_node()
            finally:
                self._rclpy.try_shutdown(context=self.ctx)

        if self.frozen_exit_status is None:
            return run_bounded(steps, self.label)
        exit_deadline(self.frozen_exit_status, 2 * TEARDOWN_TIMEOUT_S)
        try:
            return run_bounded(steps, self.label)
        finally:  # Python runs again: the program goes on (a report to write) under its own control
            cancel_exit_deadline()

    def __enter__(self) -> "Participant":
        return self

    def __exit__(self, *_: Any) -> None:
        self.close()
