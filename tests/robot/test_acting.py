"""drgmm_core.robot.acting: the rules policy_node applies around Policy.act (busy, the context and its age, the
merged joint state and its age, the controller's answer), without ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drgmm_core.robot.acting import (CONTROLLER_OUTCOMES, JointStates, RequestGate, age, controller_outcome,
                                     in_model_order, pick_context, pick_joint_state, progress)
from drgmm_core.robot.context import Context
from drgmm_core.robot.policy import REASONS, JointState, NoAction

JOINTS = ["j1", "j2", "j3"]


def test_gate_admits_one_request_at_a_time():
    g = RequestGate()
    assert g.enter("a", 0, now=10.0) is None and g.busy
    r = g.enter("b", 1, now=12.5)
    assert isinstance(r, NoAction) and r.reason == "busy" and r.index == 1
    assert "a" in r.message and "2.50 s" in r.message
    g.leave("b")  # not the holder: changes nothing
    assert g.busy and g.holder == "a"
    g.leave("a")
    assert not g.busy and g.enter("b", 2, now=13.0) is None


def test_age_counts_from_the_stamp_else_the_arrival():
    assert age(stamp=5.0, received=9.0, now=10.0) == 5.0
    assert age(stamp=0.0, received=9.0, now=10.0) == 1.0
    assert age(stamp=11.0, received=9.0, now=10.0) == 0.0  # ahead of the clock: fresh


def test_pick_context_own_latest_none_stale():
    own = Context([1.0, 2.0], ("a", "b"), stamp=1.0)
    latest = (Context([3.0, 4.0], stamp=95.0), 99.0)
    assert pick_context(own, latest, now=100.0, max_age=1.0, index=0) is own  # its old stamp is not checked
    assert pick_context(Context([]), latest, now=100.0, max_age=10.0, index=0) is latest[0]
    assert pick_context(None, latest, now=100.0, max_age=0.0, index=0) is latest[0]  # 0 = any age
    none = pick_context(Context([]), None, now=100.0, max_age=1.0, index=3)
    assert isinstance(none, NoAction) and none.reason == "no_context" and none.index == 3
    stale = pick_context(None, latest, now=100.0, max_age=2.0, index=4)
    assert stale.reason == "stale_context" and stale.details["age"] == pytest.approx(5.0)
    np.testing.assert_array_equal(stale.context, [3.0, 4.0])
    unstamped = (Context([3.0, 4.0]), 99.0)  # its arrival counts: 1 s old
    assert pick_context(None, unstamped, now=100.0, max_age=2.0, index=0) is unstamped[0]


def test_in_model_order_reorders_a_permutation_only():
    c = Context([2.0, 1.0, 3.0], ("b", "a", "c"))
    v, n = in_model_order(c, ["a", "b", "c"])
    np.testing.assert_array_equal(v, [1.0, 2.0, 3.0])
    assert n == ["a", "b", "c"]
    for ctx in (Context([1.0, 2.0, 3.0], ("a", "b", "x")), Context([1.0, 2.0], ("b", "a")),
                Context([1.0, 2.0, 3.0])):
        v, n = in_model_order(ctx, ["a", "b", "c"])  # left as they are, for the policy's check
        np.testing.assert_array_equal(v, ctx.values)
        assert n == list(ctx.names)


def test_joint_states_merge_messages():
    js = JointStates()
    assert js.state(JOINTS, 0.0) == (None, math.inf, JOINTS)
    js.update(JointState(("j1", "j2", "finger"), (0.1, 0.2, 0.04)), received=5.0)
    state, a, missing = js.state(JOINTS, 6.0)
    assert missing == ["j3"] and state.names == ("j1", "j2") and a == 1.0
    js.update(JointState(("j3",), (0.3,), (0.5,), stamp=5.5), received=99.0)  # another publisher, stamped
    state, a, missing = js.state(JOINTS, 6.0)
    assert missing == [] and a == 1.0  # the oldest joint counts
    assert state == JointState(("j1", "j2", "j3"), (0.1, 0.2, 0.3), (0.0, 0.0, 0.5), 5.0)


def test_pick_joint_state_required_or_optional():
    js = JointStates()
    r = pick_joint_state(js, JOINTS, 10.0, 0.5, required=True, index=2)
    assert r.reason == "no_joint_state" and "j1, j2, j3" in r.message and r.index == 2
    assert pick_joint_state(js, JOINTS, 10.0, 0.5, required=False, index=2) is None
    js.update(JointState(tuple(JOINTS), (0.0, 0.1, 0.2)), received=9.0)
    old = pick_joint_state(js, JOINTS, 10.0, 0.5, required=True, index=0)
    assert old.reason == "no_joint_state" and "1 s old" in old.message
    assert pick_joint_state(js, JOINTS, 10.0, 0.5, required=False, index=0) is None
    assert pick_joint_state(js, JOINTS, 10.0, 0.0, required=True, index=0).names == tuple(JOINTS)  # any age
    js.refuse("joint state has NaN or infinite positions or velocities")  # what the node's conversion said
    old = pick_joint_state(js, JOINTS, 10.0, 0.5, required=True, index=0)
    assert "1 s old" in old.message and "last joint state refused: joint state has NaN" in old.message


def test_a_state_received_before_the_last_motion_ended_is_not_where_the_arm_is():
    """Fresh by its stamp, but received before the motion ended: refused when required; one message of every joint
    received after the end is needed (a gripper's message alone does not do)."""
    js = JointStates()
    js.update(JointState(tuple(JOINTS), (0.0, 0.1, 0.2), stamp=9.9), received=9.9)
    assert pick_joint_state(js, JOINTS, 10.0, 0.5, True, 0).names == tuple(JOINTS)  # no motion yet
    r = pick_joint_state(js, JOINTS, 10.0, 0.5, True, 3, after=9.95)
    assert r.reason == "no_joint_state" and "since the last motion ended 0.05 s ago" in r.message and r.index == 3
    assert pick_joint_state(js, JOINTS, 10.0, 0.5, False, 3, after=9.95) is None
    js.update(JointState(("j1", "j2"), (0.5, 0.6), stamp=9.9), received=9.97)  # j3 still from before
    assert not js.received_since(JOINTS, 9.95) and js.received_since(("j1", "j2"), 9.95)
    assert pick_joint_state(js, JOINTS, 10.0, 0.5, True, 3, after=9.95).reason == "no_joint_state"
    js.update(JointState(("j3",), (0.7,)), received=9.98)
    state = pick_joint_state(js, JOINTS, 10.0, 0.5, True, 3, after=9.95)
    assert state.positions == (0.5, 0.6, 0.7)


def test_controller_outcomes_map_to_documented_reasons():
    expected = {"succeeded": "", "unavailable": "controller_unavailable", "rejected": "controller_rejected",
                "no_response": "controller_failed", "aborted": "controller_failed", "canceled": "canceled",
                "timeout": "controller_failed"}
    assert set(expected) == set(CONTROLLER_OUTCOMES)
    for outcome, reason in expected.items():
        r = controller_outcome(outcome, "/arm/follow", error_code=0, timeout=2.0)
        assert r.reason == reason and r.acted == (reason == "") and "/arm/follow" in r.message
        assert not reason or reason in REASONS
    bad = controller_outcome("aborted", "/c", -4, "joint j2 left its path tolerance")
    assert "error code -4" in bad.message and "path tolerance" in bad.message
    assert controller_outcome("succeeded", "/c", -5).reason == "controller_failed"  # a code, whatever the status
    assert "2 s" in controller_outcome("timeout", "/c", timeout=2.0).message


def test_progress_is_a_clamped_fraction():
    assert progress(-1.0, 4.0) == 0.0 and progress(1.0, 4.0) == 0.25 and progress(9.0, 4.0) == 1.0
    assert progress(0.0, 0.0) == 1.0


def test_the_gate_can_stay_held_until_a_motion_it_left_running_ends():
    """A request that ends while its motion runs on (a trajectory topic cannot stop the arm) leaves the gate busy
    until that motion's end; another token cannot change that."""
    g = RequestGate()
    assert g.enter("a", 0, now=10.0) is None
    g.leave("a", until=14.0)
    assert g.busy_at(13.9) and not g.busy_at(14.0)
    r = g.enter("b", 1, now=12.0)
    assert r.reason == "busy" and "its motion ends in 2.00 s" in r.message
    g.leave("a")  # the holder leaving again does not free it early
    assert g.busy_at(13.0)
    assert g.enter("c", 2, now=14.5) is None and g.holder == "c" and g.until is None  # the motion is over


def test_at_rest_by_velocities_or_by_the_last_point_after_the_motion_ended():
    js = JointStates()
    target = (1.0, 2.0, 3.0)
    assert not js.seen(JOINTS) and js.distance(JOINTS, target) == math.inf
    js.update(JointState(tuple(JOINTS), (0.5, 2.0, 3.0), (0.3, 0.0, 0.0)), received=5.0)
    assert js.seen(JOINTS)
    assert not js.at_rest(JOINTS, target, 0.01, 0.01, after=5.0)  # no state received after the motion's end
    assert not js.at_rest(JOINTS, target, 0.01, 0.01, after=4.0)  # moving, and 0.5 rad from the last point
    js.update(JointState(tuple(JOINTS), (0.5, 2.0, 3.0), (0.005, 0.0, -0.005)), received=6.0)
    assert js.at_rest(JOINTS, target, 0.01, 0.01, after=5.5)  # still, though far: it stopped
    assert js.distance(JOINTS, target) == pytest.approx(0.5)
    js.update(JointState(tuple(JOINTS), (0.995, 2.0, 3.0), (0.3, 0.3, 0.3)), received=7.0)
    assert js.at_rest(JOINTS, target, 0.01, 0.01, after=6.5)  # there (its velocities aside)
    js.update(JointState(tuple(JOINTS), (0.5, 2.0, 3.0)), received=8.0)  # no velocities: not known to be still
    assert not js.at_rest(JOINTS, target, 0.01, 0.01, after=7.5)
    js.update(JointState(tuple(JOINTS), (1.0, 2.0, 3.0)), received=9.0)
    assert js.at_rest(JOINTS, target, 0.01, 0.01, after=8.5)


def test_tolerances_follow_the_joint_tolerance_conventions():
    from drgmm_core.errors import DrgmmInputError
    from drgmm_core.robot.acting import check_tolerance

    assert [check_tolerance("t", v) for v in (0.05, 0.0, -1.0)] == [0.05, 0.0, -1.0]
    for bad in (-0.5, -2.0, math.nan, math.inf):
        with pytest.raises(DrgmmInputError, match="t must be > 0"):
            check_tolerance("t", bad)


def test_act_on_context_choices_are_the_documented_ones():
    from drgmm_core.robot.acting import ACT_ON_CONTEXT

    assert ACT_ON_CONTEXT == ("plan", "execute", "off")


def test_act_on_context_reads_rosparam_false_as_off_and_refuses_true():
    """ROS parses an unquoted ``off`` (``-p act_on_context:=off``, a params file) as the boolean false."""
    from drgmm_core.errors import DrgmmInputError
    from drgmm_core.robot.acting import act_on_context_choice

    assert [act_on_context_choice(v) for v in ("plan", "execute", "off", False)] == ["plan", "execute", "off", "off"]
    with pytest.raises(DrgmmInputError, match="write execute"):
        act_on_context_choice(True)  # the old boolean's executing meaning is never guessed
    for bad in ("Plan", "", 0, None):
        with pytest.raises(DrgmmInputError, match="must be one of"):
            act_on_context_choice(bad)
