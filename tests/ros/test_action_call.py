"""ActionCall against a server whose first replies are lost (DDS loses a server's reply sent before its reply writer
matched the client's reader; rclpy's and rclcpp's servers then keep the goal without executing it): the goal is sent
again under a new id, every unanswered copy canceled by its id."""

from __future__ import annotations

import rosutil  # noqa: F401,I001  (tests/conftest.py set this run's domain and loopback DDS)
from rosutil import DEADLINE, Participant, SilentActionServer, wait_for

from action_msgs.msg import GoalStatus
from control_msgs.action import FollowJointTrajectory

from drgmm_ros.action_call import ActionCall

NAME = "/action_call_test/follow_joint_trajectory"


def _call(name: str, **kw):
    p = Participant("action_call_client")
    call = ActionCall(p.node, FollowJointTrajectory, name, log=False)
    p.owned.append(call)
    try:
        return p.run(call.call(FollowJointTrajectory.Goal(), server_timeout=DEADLINE, result_timeout=DEADLINE, **kw))
    finally:
        p.close()


def test_a_goal_whose_reply_is_lost_is_sent_again_under_a_new_id_and_the_lost_one_canceled():
    result = FollowJointTrajectory.Result(error_string="done by the second copy")
    server = SilentActionServer(FollowJointTrajectory, f"{NAME}_lossy", lose=1, result=result)
    try:
        out = _call(f"{NAME}_lossy", accept_timeout=DEADLINE, resend_every=1.0)
        assert out.outcome == "succeeded" and out.accepted and out.attempts == 2, out
        assert out.result.error_string == "done by the second copy"
        first, second = server.goal_ids
        assert bytes(out.goal_id.uuid) == second != first and server.answered == [second]
        wait_for(lambda: first in server.cancel_ids, what="the cancel of the lost copy")
        assert second not in server.cancel_ids and not out.cancel_requested
    finally:
        server.close()


def test_send_returns_the_handle_of_the_copy_answered_and_its_feedback():
    feedback = FollowJointTrajectory.Feedback(joint_names=["j1"])
    server = SilentActionServer(FollowJointTrajectory, f"{NAME}_send", lose=1, feedback=feedback)
    p = Participant("action_call_sender")
    call = ActionCall(p.node, FollowJointTrajectory, f"{NAME}_send", log=False)
    p.owned.append(call)
    seen: list = []
    try:
        out = p.run(call.send(FollowJointTrajectory.Goal(), server_timeout=DEADLINE, accept_timeout=DEADLINE,
                              resend_every=1.0, on_feedback=seen.append))
        assert out.outcome == "accepted" and out.handle.accepted and out.attempts == 2, out
        first, second = server.goal_ids
        assert bytes(out.handle.goal_id.uuid) == bytes(out.goal_id.uuid) == second != first
        p.wait(lambda: len(seen) == 1, "the accepted copy's feedback")
        assert out.feedback == seen and list(seen[0].joint_names) == ["j1"]
        got = p.run(call.result(out.handle, DEADLINE))
        assert got is not None and got.status == GoalStatus.STATUS_SUCCEEDED
        wait_for(lambda: first in server.cancel_ids, what="the cancel of the lost copy")
        assert second not in server.cancel_ids and not out.cancel_requested
    finally:
        p.close()
        server.close()


def test_a_result_whose_reply_is_lost_is_asked_for_again():
    result = FollowJointTrajectory.Result(error_string="the second answer")
    server = SilentActionServer(FollowJointTrajectory, f"{NAME}_result", lose=0, lose_results=1, result=result)
    try:
        out = _call(f"{NAME}_result", accept_timeout=DEADLINE, resend_every=1.0)
        assert out.outcome == "succeeded" and out.attempts == 1 and out.result.error_string == "the second answer"
        assert len(server.result_ids) >= 2 and set(server.result_ids) == {bytes(out.goal_id.uuid)}, out
        assert not server.cancel_ids
    finally:
        server.close()


def test_a_goal_never_answered_is_sent_until_the_deadline_each_copy_canceled():
    server = SilentActionServer(FollowJointTrajectory, f"{NAME}_mute")
    try:
        out = _call(f"{NAME}_mute", accept_timeout=2.5, resend_every=1.0)
        assert out.outcome == "no_response" and not out.accepted and out.cancel_requested, out
        assert out.attempts == 3 == len(server.goal_ids) == len(set(server.goal_ids)), out
        assert bytes(out.goal_id.uuid) == server.goal_ids[-1]
        wait_for(lambda: set(server.goal_ids) <= set(server.cancel_ids), what="the cancel of every copy")
    finally:
        server.close()


def test_without_a_resend_period_one_copy_is_sent():
    server = SilentActionServer(FollowJointTrajectory, f"{NAME}_once")
    try:
        out = _call(f"{NAME}_once", accept_timeout=1.5, resend_every=None)
        assert out.outcome == "no_response" and out.attempts == 1 == len(server.goal_ids), out
        wait_for(lambda: server.goal_ids[0] in server.cancel_ids, what="the cancel of the copy")
    finally:
        server.close()
