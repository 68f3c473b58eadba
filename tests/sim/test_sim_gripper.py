"""The simulated gripper controller follows Jazzy's GripperActionController (drgmm_core.sim.gripper): reaching
the goal tolerance, stalling (abort, or success with allow_stalling), preemption, cancel, the monitor rate of its
results and goals it cannot reach; and the policy's gripper commands (drgmm_core.robot.gripper)."""

import math

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.gripper import GRIPPER_DOF, GripperSettings, gripper_switches, split_gripper
from drgmm_core.robot.gripper import GripperGoal
from drgmm_core.sim.gripper import GripperControllerSettings, SimulatedGripperController

RATE = 100.0


def run(ctrl, start, until, rate=RATE):
    """Step ``ctrl`` from ``start`` on every 1/rate s until it returns a result or ``until``; (result, time)."""
    k = 1
    while True:
        now = start + k / rate
        if now > until + 1e-9:
            return None, now
        r = ctrl.step(now)
        if r is not None:
            return r, now
        k += 1


def make(**kw):
    """A Panda finger's controller (0..0.04 m at 0.2 m/s, Jazzy's defaults but ``kw``), fingers open."""
    return SimulatedGripperController(GripperControllerSettings("panda_finger_joint1", **kw), 0.04)


def test_a_goal_within_reach_succeeds_with_reached_goal_at_the_tolerance():
    g = make()
    assert g.accept(GripperGoal(0.0, 30.0), 0.0) is None
    r, t = run(g, 0.0, 2.0)
    assert r.status == "succeeded" and r.reached_goal and not r.stalled
    # 0.04 m at 0.2 m/s: within goal_tolerance (0.01) of 0 after 0.03 m, i.e. 0.15 s (a tick of the 20 Hz monitor)
    assert abs(r.position) < 0.01 and r.position == pytest.approx(0.04 - 0.2 * r.time, abs=1e-9)
    assert r.time == pytest.approx(0.15) and t == pytest.approx(0.15)
    assert r.effort == 30.0  # a position interface reports the command's max_effort
    assert not g.active
    # the fingers keep going to the command after the result
    run(g, t, t + 0.2)
    assert g.position == pytest.approx(0.0)


def test_an_object_stalls_the_fingers_aborted_or_succeeded_with_allow_stalling():
    for allow, status in ((False, "aborted"), (True, "succeeded")):
        g = make(stop=0.02, allow_stalling=allow, stall_timeout=0.5)
        g.accept(GripperGoal(0.0, 10.0), 0.0)
        r, _ = run(g, 0.0, 3.0)
        assert r.status == status and r.stalled and not r.reached_goal
        assert r.position == pytest.approx(0.02)
        # stopped at 0.1 s; stalled once no movement for more than stall_timeout
        assert 0.6 < r.time < 0.65


def test_a_new_goal_preempts_the_active_one_and_a_cancel_holds_the_fingers():
    g = make()
    g.accept(GripperGoal(0.0), 0.0)
    run(g, 0.0, 0.05)
    preempted = g.accept(GripperGoal(0.04), 0.05)
    assert preempted is not None and preempted.status == "aborted"
    assert not preempted.reached_goal and not preempted.stalled and preempted.position == 0.0
    r, _ = run(g, 0.05, 1.0)
    assert r.status == "succeeded" and r.reached_goal
    g = make()
    g.accept(GripperGoal(0.0), 1.0)
    run(g, 1.0, 1.05)
    where = g.position
    c = g.cancel(1.05)
    assert c.status == "canceled" and not c.reached_goal
    assert g.cancel(1.05) is None  # nothing active any more
    assert run(g, 1.05, 1.5)[0] is None and g.position == pytest.approx(where)


def test_goals_out_of_reach_are_accepted_and_stall():
    for bad in (0.08, math.nan):
        g = make(stall_timeout=0.3)
        assert g.accept(GripperGoal(bad), 0.0) is None
        r, _ = run(g, 0.0, 2.0)
        assert r.status == "aborted" and r.stalled and not r.reached_goal
        assert 0.0 <= r.position <= 0.04
    with pytest.raises(DrgmmInputError):
        GripperControllerSettings("")
    with pytest.raises(DrgmmInputError):
        GripperControllerSettings("f", action_monitor_rate=0.0)


def test_the_result_waits_for_the_goal_s_monitor_tick():
    g = make(action_monitor_rate=2.0)
    g.accept(GripperGoal(0.03), 0.1)
    r, t = run(g, 0.1, 2.0)
    assert r.reached_goal and r.time < 0.2 and t == pytest.approx(0.6, abs=1e-6)


def test_the_gripper_dof_and_its_switches():
    assert split_gripper(["x", "y", GRIPPER_DOF, "z"]) == (["x", "y", "z"], 2)
    assert split_gripper(["x", "y"]) == (["x", "y"], None)
    t = np.linspace(0.0, 1.0, 11)
    opening = np.r_[np.full(3, 0.04), np.full(5, 0.001), np.full(3, 0.035)]
    s = gripper_switches(t, opening, GripperSettings())
    assert [(x.waypoint, x.closing, x.position) for x in s] == [(3, True, 0.0), (8, False, 0.04)]
    assert [x.time for x in s] == pytest.approx([0.3, 0.8])
    assert gripper_switches(t, np.full(11, 0.04)) == []
