"""drgmm_ros.participant: the retried service call, waits with deadlines and the check hook, coroutines run on the
participant's executor, each participant in a context of its own."""

from __future__ import annotations

import os
import time

import pytest

import rosutil  # noqa: F401,I001  (tests/conftest.py set this run's domain and loopback DDS)

from drgmm_ros.participant import Participant, call_service, resend_step


class FakeFuture:
    def __init__(self) -> None:
        self.value = None

    def done(self) -> bool:
        return self.value is not None

    def result(self):
        return self.value


def test_an_unanswered_request_is_sent_again_and_the_first_answer_of_any_copy_is_taken():
    sent: list[FakeFuture] = []

    def send() -> FakeFuture:
        sent.append(FakeFuture())
        return sent[-1]

    def spin() -> None:  # the first copy's answer never comes; the second copy is answered once it is sent
        if len(sent) == 2:
            sent[1].value = "second"
        time.sleep(0.005)

    assert call_service(send, timeout=10.0, spin=spin, resend_every=0.1) == "second"
    assert len(sent) == 2


def test_the_wait_before_a_resend_is_the_period_bounded_by_the_deadline():
    assert resend_step(3.0, 5.0) == 3.0  # the deadline comes first
    assert resend_step(8.0, 5.0) == 5.0
    assert resend_step(None, 5.0) == 5.0  # no deadline: the period
    assert resend_step(8.0, None) == 8.0  # sent once: up to the deadline
    assert resend_step(None, None) is None


def test_a_call_sent_once_times_out_with_the_number_of_requests():
    sent: list[FakeFuture] = []

    def send() -> FakeFuture:
        sent.append(FakeFuture())
        return sent[-1]

    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match=r"waiting for the answer of x \(1 request\(s\) sent\)"):
        call_service(send, timeout=0.3, what="the answer of x", resend_every=None)
    assert len(sent) == 1 and time.monotonic() - t0 >= 0.3


class Checked(Participant):
    def __init__(self) -> None:
        super().__init__(f"test_participant_{os.getpid()}")
        self.checks = 0

    def check(self) -> None:
        self.checks += 1
        if self.checks >= 5:
            raise RuntimeError("a node process exited")

    def timed_out(self, what: str, timeout: float) -> Exception:
        return LookupError(what)


def test_waits_check_between_spins_and_time_out_with_the_subclass_error():
    p = Checked()
    try:
        with pytest.raises(RuntimeError, match="a node process exited"):
            p.spin_until(lambda: False, 30.0)
        p.checks = -10**6
        t0 = time.monotonic()
        with pytest.raises(LookupError, match="nothing"):
            p.wait(lambda: False, "nothing", 0.2)
        assert time.monotonic() - t0 >= 0.2
        assert p.spin_until(lambda: True, 0.0)
    finally:
        assert p.close()


def test_a_coroutine_runs_on_the_participants_executor_and_two_participants_have_their_own_contexts():
    from rclpy.task import Future

    a, b = Participant(f"test_participant_a_{os.getpid()}"), Participant(f"test_participant_b_{os.getpid()}")
    try:
        assert a.ctx is not b.ctx and a.ctx.ok() and b.ctx.ok()

        async def two_steps() -> str:
            woken = Future(executor=a.executor)
            timer = a.node.create_timer(0.05, lambda: woken.done() or woken.set_result("woken"))
            try:
                return await woken
            finally:
                a.node.destroy_timer(timer)

        assert a.run(two_steps()) == "woken"
    finally:
        assert a.close() and b.close()
    assert not a.ctx.ok() and not b.ctx.ok()
