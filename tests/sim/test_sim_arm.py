"""The simulated ros2_control arm (drgmm_core.sim.jtc): Jazzy joint_trajectory_controller's goal rules, its
spline, path / goal tolerances, results, cancel and preemption (docs/controller.md)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.joint_trajectory import (ErrorCode, Feedback, JointTolerance, Result, TrajectoryGoal,
                                              TrajectoryPoint)
from drgmm_core.sim.jtc.controller import SimulatedJointTrajectoryController
from drgmm_core.sim.jtc.parameters import ControllerSettings
from drgmm_core.sim.jtc.tolerances import default_tolerances, merge_tolerances, resolve_tolerance
from drgmm_core.sim.jtc.trajectory import interpolate

J = ("a", "b", "c")
Q0 = np.array([0.1, -0.2, 0.3])
RATE = 100.0
DT = 1.0 / RATE


def make(**settings) -> SimulatedJointTrajectoryController:
    return SimulatedJointTrajectoryController(J, Q0, ControllerSettings(update_rate=RATE, **settings))


def goal(times=(0.5, 1.0), positions=None, velocities="zero-end", names=J, **kw) -> TrajectoryGoal:
    """From Q0 through two points; velocities: the middle one moving, the last one 0 (or None for none)."""
    if positions is None:
        positions = [Q0 + [0.2, 0.1, -0.1], Q0 + [0.4, 0.2, -0.3]][:len(times)]
    if velocities == "zero-end":
        velocities = [np.array([0.4, 0.3, -0.4])] * (len(times) - 1) + [np.zeros(len(names))]
    return TrajectoryGoal.from_arrays(names, times, positions, velocities, **kw)


def run(ctl, t0=0.0, cycles=400):
    """Step at the update rate from t0 + DT; returns (feedback list, result, time of the last step)."""
    feedback, now = [], t0
    for k in range(1, cycles + 1):
        now = t0 + k * DT
        out = ctl.step(now)
        if isinstance(out, Result):
            return feedback, out, now
        if isinstance(out, Feedback):
            feedback.append(out)
    return feedback, None, now


def reject(ctl, g, now=0.0):
    ok, code, reason = ctl.validate(g, now)
    assert not ok and reason
    outcome = ctl.start(g, now)
    assert not outcome.verdict.ok and not ctl.active
    return code, reason


# ------------------------------------------------------------------------------------------------ goal rules

def test_a_good_goal_is_accepted():
    ok, code, reason = make().validate(goal(), 0.0)
    assert ok and code == ErrorCode.SUCCESSFUL and reason == ""


@pytest.mark.parametrize("names", [J[:2], J + ("d",)])
def test_a_goal_without_every_joint_is_refused_unless_partial_goals_are_allowed(names):
    g = goal(names=names, positions=np.zeros((2, len(names))), velocities=None)
    code, reason = reject(make(), g)
    assert code == ErrorCode.INVALID_JOINTS and "partial" in reason


def test_unknown_duplicate_and_missing_joint_names_are_refused():
    ctl = make(allow_partial_joints_goal=True)
    assert reject(ctl, goal(names=("a", "b", "x"), velocities=None))[0] == ErrorCode.INVALID_JOINTS
    assert "'x'" in reject(ctl, goal(names=("a", "b", "x"), velocities=None))[1]
    assert "twice" in reject(ctl, goal(names=("a", "a", "c"), velocities=None))[1]
    empty = TrajectoryGoal((), (TrajectoryPoint(1.0),))
    assert reject(ctl, empty)[0] == ErrorCode.INVALID_JOINTS


def test_joints_in_any_order_are_mapped_by_name():
    target = Q0 + [0.3, -0.1, 0.2]
    order = [2, 0, 1]
    g = TrajectoryGoal.from_arrays([J[i] for i in order], [1.0], [target[order]], [np.zeros(3)])
    ctl = make()
    assert ctl.start(g, 0.0).verdict.ok
    _, result, now = run(ctl)
    assert result.error_code == ErrorCode.SUCCESSFUL
    np.testing.assert_allclose(ctl.joint_state(now).positions, target, atol=1e-12)


def test_a_partial_goal_holds_the_joints_it_leaves_out():
    ctl = make(allow_partial_joints_goal=True)
    g = TrajectoryGoal.from_arrays(["c", "a"], [0.5, 1.0], [[0.0, 0.5], [-0.1, 0.6]], [[0.1, 0.1], [0.0, 0.0]])
    assert ctl.start(g, 0.0).verdict.ok
    feedback, result, now = run(ctl)
    assert result.status == "succeeded"
    np.testing.assert_allclose(ctl.joint_state(now).positions, [0.6, Q0[1], -0.1], atol=1e-12)
    assert all(f.desired.positions[1] == Q0[1] for f in feedback)


def test_an_empty_trajectory_is_refused():
    code, reason = reject(make(), TrajectoryGoal(J, ()))
    assert code == ErrorCode.INVALID_GOAL and "no points" in reason


@pytest.mark.parametrize("field, sizes, words", [
    ("positions", (3, 2), "2 positions"),
    ("velocities", (3, 4), "4 velocities"),
    ("accelerations", (3, 1), "1 accelerations"),
])
def test_every_point_field_must_have_one_value_per_joint(field, sizes, words):
    points = [TrajectoryPoint(0.5, Q0, np.zeros(3), np.zeros(3)), TrajectoryPoint(1.0, Q0, np.zeros(3), np.zeros(3))]
    bad = {"positions": Q0, "velocities": np.zeros(3), "accelerations": np.zeros(3)}
    bad[field] = np.zeros(sizes[1])
    points[1] = TrajectoryPoint(1.0, **bad)
    code, reason = reject(make(), TrajectoryGoal(J, tuple(points)))
    assert code == ErrorCode.INVALID_GOAL and words in reason and "point 1" in reason


def test_empty_velocities_and_accelerations_are_allowed_positions_are_not():
    assert make().validate(goal(velocities=None), 0.0).ok
    code, reason = reject(make(), TrajectoryGoal(J, (TrajectoryPoint(1.0, velocities=np.zeros(3)),)))
    assert "0 positions" in reason


def test_effort_is_refused_on_a_position_controller():
    g = TrajectoryGoal(J, (TrajectoryPoint(1.0, Q0, effort=np.ones(3)),))
    assert "effort" in reject(make(), g)[1]


def test_accelerations_without_velocities_are_refused():
    g = TrajectoryGoal(J, (TrajectoryPoint(1.0, Q0, accelerations=np.zeros(3)),))
    assert "no velocities" in reject(make(), g)[1]


def test_nan_values_are_refused():
    assert "NaN" in reject(make(), goal(positions=[Q0, [np.nan, 0.0, 0.0]]))[1]
    assert "NaN" in reject(make(), goal(stamp=float("nan")))[1]


@pytest.mark.parametrize("times", [(1.0, 1.0), (1.0, 0.5)])
def test_time_from_start_must_increase_strictly(times):
    code, reason = reject(make(), goal(times=times))
    assert code == ErrorCode.INVALID_GOAL and "strictly increasing" in reason


def test_a_moving_last_point_is_refused_unless_allowed():
    moving = goal(velocities=[np.zeros(3), np.array([0.0, 0.01, 0.0])])
    code, reason = reject(make(), moving)
    assert code == ErrorCode.INVALID_GOAL and "'b'" not in reason and "b is 0.01" in reason
    assert make(allow_nonzero_velocity_at_trajectory_end=True).validate(moving, 0.0).ok
    nearly = goal(velocities=[np.zeros(3), np.array([0.0, 1e-9, 0.0])])  # below float32 epsilon: zero
    assert make().validate(nearly, 0.0).ok


def test_a_stamped_trajectory_that_already_ended_is_refused():
    code, reason = reject(make(), goal(stamp=5.0), now=7.0)
    assert code == ErrorCode.OLD_HEADER_TIMESTAMP and "ended at 6.000" in reason
    assert make().validate(goal(stamp=5.0), 5.5).ok  # started in the past, still running: accepted
    assert make().validate(goal(stamp=0.0), 1e9).ok  # stamp 0 = start now


def test_a_future_stamp_moves_from_now_to_reach_the_first_point_at_its_time():
    ctl = make()
    assert ctl.start(goal(stamp=1.0), 0.0).verdict.ok
    feedback, result, now = run(ctl, cycles=300)
    first = next(f for f in feedback if f.time >= 1.5 - 1e-9)
    np.testing.assert_allclose(first.desired.positions, Q0 + [0.2, 0.1, -0.1], atol=1e-9)
    np.testing.assert_allclose(feedback[0].desired.positions, Q0)  # the first cycle samples the arm itself
    assert feedback[1].desired.positions[0] > Q0[0]  # then it moves, it does not wait for the stamp
    assert result.status == "succeeded" and now == pytest.approx(2.0)


def test_a_past_stamp_joins_the_trajectory_where_it_is_now():
    ctl = make()
    g = goal(stamp=9.5)
    assert ctl.start(g, 10.0).verdict.ok
    feedback, result, _ = run(ctl, 10.0)
    a, b = g.points
    want = interpolate(0.5, a, b, 10.0 + DT - 9.5 - 0.5)
    np.testing.assert_allclose(feedback[0].desired.positions, want.positions, atol=1e-12)
    assert result.status == "succeeded"


def test_integration_goals_need_the_setting_and_integrate_velocities():
    points = tuple(TrajectoryPoint(t, velocities=v) for t, v in ((0.5, [0.2, 0.0, 0.0]), (1.0, [0.0, 0.0, 0.0])))
    g = TrajectoryGoal(J, points)
    assert "0 positions" in reject(make(), g)[1]
    ctl = make(allow_integration_in_goal_trajectories=True)
    assert ctl.start(g, 0.0).verdict.ok
    _, result, now = run(ctl)
    assert result.status == "succeeded"
    # trapezoid rule of the real controller: 0.5 s at mean 0.1 rad/s, then 0.5 s at mean 0.1 rad/s
    np.testing.assert_allclose(ctl.joint_state(now).positions, Q0 + [0.1, 0.0, 0.0], atol=1e-12)
    empty = TrajectoryGoal(J, (TrajectoryPoint(1.0),))
    assert "no positions, velocities or accelerations" in reject(ctl, empty)[1]


# ------------------------------------------------------------------------------------------------ tolerances

def test_resolve_tolerance_follows_the_joint_tolerance_conventions():
    assert resolve_tolerance(0.1, 0.3) == 0.3
    assert resolve_tolerance(0.1, 0.0) == 0.1
    assert resolve_tolerance(0.1, -1.0) == 0.0
    with pytest.raises(DrgmmInputError):
        resolve_tolerance(0.1, -0.5)


def test_goal_tolerances_override_by_joint_and_bad_ones_fall_back_to_the_defaults():
    settings = ControllerSettings(trajectory={"a": 0.1, "b": 0.1}, goal={"c": 0.02}, goal_time=0.5)
    defaults = default_tolerances(J, settings)
    np.testing.assert_array_equal(defaults.goal[:, 1], 0.01)  # stopped_velocity_tolerance
    g = goal(path_tolerance=[JointTolerance("b", position=-1.0, velocity=0.4)],
             goal_tolerance=[JointTolerance("a", position=0.05)], goal_time_tolerance=2.0)
    merged, warning = merge_tolerances(defaults, g, J)
    assert warning == ""
    np.testing.assert_array_equal(merged.path[:, 0], [0.1, 0.0, 0.0])
    np.testing.assert_array_equal(merged.path[:, 1], [0.0, 0.4, 0.0])
    np.testing.assert_array_equal(merged.goal[:, 0], [0.05, 0.0, 0.02])
    assert merged.goal_time == 2.0
    for bad in (goal(path_tolerance=[JointTolerance("x", 0.2)]), goal(goal_tolerance=[JointTolerance("a", -0.3)]),
                goal(goal_time_tolerance=-2.0)):
        merged, warning = merge_tolerances(defaults, bad, J)
        assert merged is defaults and "default tolerances" in warning


def _far_start_goal():
    return goal(times=(0.0, 1.0), positions=[Q0 + [0.2, 0.0, 0.0], Q0 + [0.3, 0.0, 0.0]])


def test_a_first_point_at_time_zero_away_from_the_arm_violates_the_path_tolerance():
    ctl = make(trajectory={"a": 0.05})
    assert ctl.start(_far_start_goal(), 0.0).verdict.ok  # accepted: the check is on the first cycle
    feedback, result, now = run(ctl)
    assert result.error_code == ErrorCode.PATH_TOLERANCE_VIOLATED and now == pytest.approx(DT)
    run(ctl, now, 20)
    np.testing.assert_allclose(ctl.joint_state(now + 0.2).positions, Q0)  # held where it was


def test_the_path_tolerance_is_checked_on_the_first_sample_even_past_the_last_point():
    ctl = make(trajectory={"a": 0.05})
    single = goal(times=(0.0,), positions=[Q0 + [0.2, 0.0, 0.0]], velocities=[np.zeros(3)])
    assert ctl.start(single, 0.0).verdict.ok
    assert run(ctl)[1].error_code == ErrorCode.PATH_TOLERANCE_VIOLATED


def test_without_a_path_tolerance_the_far_first_point_is_jumped_to():
    ctl = make()
    ctl.start(_far_start_goal(), 0.0)
    _, result, _ = run(ctl)
    assert result.status == "succeeded"


def test_the_goal_path_tolerance_overrides_the_controller_s():
    g = _far_start_goal()
    ctl = make()
    ctl.start(TrajectoryGoal(g.joint_names, g.points, path_tolerance=(JointTolerance("a", 0.05),)), 0.0)
    assert run(ctl)[1].error_code == ErrorCode.PATH_TOLERANCE_VIOLATED
    ctl = make(trajectory={"a": 0.05})
    ctl.start(TrajectoryGoal(g.joint_names, g.points, path_tolerance=(JointTolerance("a", -1.0),)), 0.0)
    assert run(ctl)[1].status == "succeeded"


def test_a_first_point_later_than_zero_starts_from_the_arm_without_a_jump():
    ctl = make(trajectory={j: 1e-9 for j in J})
    ctl.start(goal(), 0.0)
    feedback, result, _ = run(ctl)
    assert result.status == "succeeded"
    np.testing.assert_allclose(feedback[0].desired.positions, Q0)
    assert max(np.abs(f.error.positions).max() for f in feedback) < 1e-9


def test_a_lagging_arm_aborts_on_the_path_tolerance_and_holds():
    ctl = make(lag=0.2, trajectory={"a": 0.02})
    ctl.start(goal(), 0.0)
    feedback, result, now = run(ctl)
    assert result.error_code == ErrorCode.PATH_TOLERANCE_VIOLATED and result.status == "aborted"
    assert result.error_string == "Aborted due to path tolerance violation"  # Jazzy's own string
    assert 0.0 < now < 1.0 and abs(feedback[-1].error.positions[0]) <= 0.02
    held = ctl.joint_state(now).positions
    run(ctl, now, 50)
    np.testing.assert_allclose(ctl.joint_state(now + 0.5 + 5.0).positions, held, atol=1e-9)
    assert ctl.step(now + 10.0) is None and not ctl.active


def test_goal_tolerance_with_a_goal_time_aborts_and_without_waits_for_the_arm():
    end = Q0 + [0.4, 0.2, -0.3]
    ctl = make(lag=0.2, goal={"a": 0.001}, goal_time=0.1)
    ctl.start(goal(), 0.0)
    _, result, now = run(ctl)
    assert result.error_code == ErrorCode.GOAL_TOLERANCE_VIOLATED and result.status == "aborted"
    assert now == pytest.approx(1.0 + DT + 0.1 + DT, abs=1.5 * DT)
    late = float(result.error_string.split(" by ")[1].split()[0])  # the seconds since the last point, as %f
    assert result.error_string == f"Aborted due to goal_time_tolerance exceeding by {late:.6f} seconds"
    assert 0.1 < late <= 0.1 + 1.5 * DT
    ctl = make(lag=0.2, goal={"a": 0.001})  # goal_time 0: no limit
    ctl.start(goal(), 0.0)
    _, result, now = run(ctl, cycles=1000)
    assert result.status == "succeeded" and now > 1.2
    assert abs(ctl.joint_state(now).positions[0] - end[0]) <= 0.001
    ctl = make(lag=0.2, goal={"a": 0.001})  # the goal's goal_time_tolerance applies
    ctl.start(goal(goal_time_tolerance=0.1), 0.0)
    assert run(ctl)[1].error_code == ErrorCode.GOAL_TOLERANCE_VIOLATED


def test_a_slow_joint_falls_behind_violates_the_path_then_the_goal_time_and_otherwise_arrives_late():
    """max_joint_velocity: joint a moves at most 0.2 rad/s (the goal asks 0.4 rad in 1 s): with a path tolerance
    the goal aborts while moving; without one it misses the goal time tolerance at the end; without either it
    arrives, late, and succeeds. The other joints follow their command."""
    end = Q0 + [0.4, 0.2, -0.3]
    ctl = make(max_joint_velocity={"a": 0.2}, trajectory={"a": 0.02})
    ctl.start(goal(), 0.0)
    feedback, result, now = run(ctl)
    assert (result.status, result.error_code) == ("aborted", ErrorCode.PATH_TOLERANCE_VIOLATED) and now < 1.0
    steps = np.diff([Q0[0]] + [f.actual.positions[0] for f in feedback])
    assert np.all(np.abs(steps) <= 0.2 * DT + 1e-12) and steps.max() == pytest.approx(0.2 * DT)
    ctl = make(max_joint_velocity={"a": 0.2}, goal={"a": 0.001}, goal_time=0.1)
    ctl.start(goal(), 0.0)
    _, result, now = run(ctl)
    assert result.error_code == ErrorCode.GOAL_TOLERANCE_VIOLATED and now == pytest.approx(1.1 + 2 * DT, abs=DT)
    assert result.error_string.startswith("Aborted due to goal_time_tolerance exceeding by ")
    ctl = make(max_joint_velocity={"a": 0.2}, goal={"a": 0.001})
    ctl.start(goal(), 0.0)
    _, result, now = run(ctl, cycles=1000)
    assert result.status == "succeeded" and 0.4 / 0.2 <= now <= 0.4 / 0.2 + 0.1  # a's 0.4 rad at 0.2 rad/s
    np.testing.assert_allclose(ctl.joint_state(now).positions, end, atol=1e-3)
    with pytest.raises(DrgmmInputError, match="max_joint_velocity"):
        make(max_joint_velocity={"a": -1.0})


def test_velocity_errors_count_only_with_a_velocity_command_interface():
    g = goal(path_tolerance=[JointTolerance(j, velocity=0.05) for j in J])
    position_only = make(lag=0.2)
    position_only.start(g, 0.0)
    assert run(position_only)[1].status == "succeeded"  # the velocity error is not measured
    both = make(lag=0.2, command_interfaces=("position", "velocity"))
    both.start(g, 0.0)
    feedback, result, _ = run(both)
    assert result.error_code == ErrorCode.PATH_TOLERANCE_VIOLATED
    assert np.any(np.abs(feedback[-1].error.velocities) > 0.0)


# ------------------------------------------------------------------------------------------------ execution

def test_a_good_goal_runs_to_success_and_ends_at_the_last_point():
    ctl = make(trajectory={j: 0.01 for j in J}, goal={j: 1e-6 for j in J})
    g = goal()
    assert ctl.start(g, 0.0).verdict.ok and ctl.active
    feedback, result, now = run(ctl)
    assert (result.status, result.error_code, result.error_string) == ("succeeded", 0, "Goal successfully reached!")
    assert now == pytest.approx(1.0 + DT) and not ctl.active
    np.testing.assert_allclose(ctl.joint_state(now).positions, g.points[-1].positions, atol=1e-12)
    assert len(feedback) == pytest.approx(RATE, abs=1)
    assert all(f.joint_names == J for f in feedback)
    np.testing.assert_allclose(feedback[-1].time_from_start, 1.0 - DT)
    assert ctl.step(now + DT) is None  # holding, no goal


def test_a_motion_samples_the_same_instants_whatever_the_clock_reads_when_it_starts():
    """The real controller's times are integer nanoseconds: a goal started at cycle c of a 100 Hz clock (time c / 100)
    runs the same cycles, with the same feedback, as when started at cycle 0. In float seconds, starts at cycles
    such as 77 or 238 came out one cycle longer."""
    def cycles_from(c0: int):
        ctl = make(trajectory={j: 0.01 for j in J}, goal={j: 1e-6 for j in J})
        assert ctl.start(goal(times=(0.37, 2.0)), c0 / RATE).verdict.ok
        feedback = []
        for k in range(1, 1000):
            out = ctl.step((c0 + k) / RATE)
            if isinstance(out, Result):
                return k, np.array([f.time_from_start for f in feedback]), np.array([f.desired.positions
                                                                                  for f in feedback])
            feedback.append(out)
        raise AssertionError("no result")

    k0, tfs0, q0 = cycles_from(0)
    for c0 in (77, 238, 280, 371, 602, 12_345, 1_000_003):
        k, tfs, q = cycles_from(c0)
        assert k == k0, c0
        np.testing.assert_array_equal(tfs, tfs0)
        np.testing.assert_allclose(q, q0, rtol=0, atol=1e-12)


def test_the_desired_state_is_the_spline_between_the_points_at_every_cycle():
    g = goal()
    ctl = make()
    ctl.start(g, 0.0)
    feedback, _, _ = run(ctl)
    start = DT  # the first cycle
    before = TrajectoryPoint(0.0, Q0, np.zeros(3))  # the arm at the first cycle, velocity state 0
    knots = [(0.0, before)] + [(p.time_from_start, p) for p in g.points]
    for f in feedback:
        t = f.time - start
        k = max(i for i, (tk, _) in enumerate(knots[:-1]) if tk <= t + 1e-12)
        (ta, a), (tb, b) = knots[k], knots[k + 1]
        want = _polynomial(tb - ta, a, b, t - ta)
        np.testing.assert_allclose(f.desired.positions, want[0], atol=1e-9)
        np.testing.assert_allclose(f.desired.velocities, want[1], atol=1e-9)
        np.testing.assert_allclose(f.actual.positions, f.desired.positions, atol=1e-12)


def test_interpolation_none_forwards_the_next_point():
    ctl = make(interpolation_method="none")
    g = goal()
    ctl.start(g, 0.0)
    feedback, result, _ = run(ctl)
    mid = [f for f in feedback if 0.6 < f.time_from_start < 0.9]
    assert mid and all(np.array_equal(f.desired.positions, g.points[1].positions) for f in mid)
    assert result.status == "succeeded"


def test_interpolating_from_the_desired_state_ignores_the_lagging_arm():
    first = goal(times=(0.5,), positions=[Q0 + 0.2], velocities=[np.zeros(3)])
    second = goal(times=(0.5,), positions=[Q0 + 0.4], velocities=[np.zeros(3)])
    for from_desired in (False, True):
        ctl = make(lag=0.3, interpolate_from_desired_state=from_desired)
        ctl.start(first, 0.0)
        commanded = run(ctl, 0.0, 30)[0][-1].desired.positions  # 0.3 s in: the arm lags behind
        arm = ctl.joint_state(0.3 + DT).positions  # where the next cycle reads the arm
        assert np.abs(arm - commanded).max() > 0.02
        ctl.start(second, 0.3)
        starts = run(ctl, 0.3, 1)[0][0].desired.positions
        if from_desired:  # from the last command (sampled one period ahead, written at 0.3), not the arm
            c = interpolate(0.5, TrajectoryPoint(0.0, Q0, np.zeros(3)), first.points[0], 0.3)
            command = TrajectoryPoint(0.0, c.positions, c.velocities, c.accelerations)
            want = interpolate(0.5 + DT, command, second.points[0], DT)
            np.testing.assert_allclose(starts, want.positions, atol=1e-12)
            assert np.abs(starts - arm).max() > 0.02
        else:
            np.testing.assert_allclose(starts, arm, atol=1e-12)


def test_cancel_ends_the_goal_and_holds_the_position():
    ctl = make()
    ctl.start(goal(), 0.0)
    run(ctl, 0.0, 40)
    assert ctl.active
    here = ctl.joint_state(0.4).positions
    result = ctl.cancel(0.405)
    assert (result.status, result.error_code) == ("canceled", ErrorCode.SUCCESSFUL)
    assert not ctl.active and ctl.cancel(0.41) is None
    assert run(ctl, 0.4, 50)[1] is None
    np.testing.assert_allclose(ctl.joint_state(1.0).positions, ctl.joint_state(0.45).positions)
    assert np.abs(ctl.joint_state(1.0).positions - here).max() < 0.02  # within one cycle of motion


def test_a_new_goal_preempts_the_active_one():
    ctl = make()
    ctl.start(goal(), 0.0)
    run(ctl, 0.0, 20)
    outcome = ctl.start(goal(times=(1.0,), positions=[Q0], velocities=[np.zeros(3)]), 0.2)
    assert outcome.verdict.ok and outcome.preempted.error_code == ErrorCode.INVALID_GOAL
    _, result, now = run(ctl, 0.2)
    assert result.status == "succeeded"
    np.testing.assert_allclose(ctl.joint_state(now).positions, Q0, atol=1e-12)


def test_a_topic_trajectory_runs_without_a_goal():
    ctl = make()
    outcome = ctl.start(goal(), 0.0, action=False)
    assert outcome.verdict.ok and not ctl.active
    feedback, result, now = run(ctl)
    assert feedback == [] and result is None
    np.testing.assert_allclose(ctl.joint_state(now).positions, Q0 + [0.4, 0.2, -0.3], atol=1e-12)


def test_bad_construction_is_refused():
    with pytest.raises(DrgmmInputError):
        SimulatedJointTrajectoryController(J, [0.0, 0.0])
    with pytest.raises(DrgmmInputError):
        ControllerSettings(command_interfaces=("effort",))
    with pytest.raises(DrgmmInputError):
        ControllerSettings(interpolation_method="cubic")


# ------------------------------------------------------------------------------------------------ the spline

def _polynomial(T, a, b, tau):
    """Independent reference: the lowest-degree polynomial matching the fields both points carry."""
    rows, rhs = [], []
    orders = 1 + (a.velocities.size > 0 and b.velocities.size > 0) \
        + (a.velocities.size > 0 and b.velocities.size > 0 and a.accelerations.size > 0 and b.accelerations.size > 0)
    degree = 2 * orders - 1
    for t, p in ((0.0, a), (T, b)):
        fields = (p.positions, p.velocities, p.accelerations)[:orders]
        for d, values in enumerate(fields):
            rows.append([np.prod(range(k - d + 1, k + 1)) * t ** (k - d) if k >= d else 0.0
                         for k in range(degree + 1)])
            rhs.append(values)
    coef = np.linalg.solve(np.array(rows), np.array(rhs))
    out = []
    for d in range(3):
        out.append(sum(np.prod(range(k - d + 1, k + 1)) * tau ** (k - d) * coef[k]
                       for k in range(d, degree + 1)) if d <= degree else np.zeros(3))
    return out


@pytest.mark.parametrize("fields", ["p", "pv", "pva"])
def test_the_spline_matches_the_points_and_the_reference_polynomial(fields):
    rng = np.random.default_rng(1)
    make_point = lambda: TrajectoryPoint(0.0, rng.normal(size=3), rng.normal(size=3) if "v" in fields else (),
                                         rng.normal(size=3) if "a" in fields else ())
    a, b, T = make_point(), make_point(), 0.7
    start, end = interpolate(T, a, b, 0.0), interpolate(T, a, b, T)
    np.testing.assert_allclose(start.positions, a.positions, atol=1e-12)
    np.testing.assert_allclose(end.positions, b.positions, atol=1e-12)
    if "v" in fields:
        np.testing.assert_allclose(start.velocities, a.velocities, atol=1e-12)
        np.testing.assert_allclose(end.velocities, b.velocities, atol=1e-12)
    if "a" in fields:
        np.testing.assert_allclose(start.accelerations, a.accelerations, atol=1e-12)
        np.testing.assert_allclose(end.accelerations, b.accelerations, atol=1e-12)
    for tau in rng.uniform(0.0, T, 10):
        got, want = interpolate(T, a, b, tau), _polynomial(T, a, b, tau)
        np.testing.assert_allclose(got.positions, want[0], atol=1e-10)
        np.testing.assert_allclose(got.velocities, want[1], atol=1e-10)
        if fields != "p":
            np.testing.assert_allclose(got.accelerations, want[2], atol=1e-9)


def test_the_spline_is_continuous_across_points_and_clamped_outside_its_segment():
    g = goal(times=(0.4, 0.9, 1.5), positions=[Q0 + 0.1, Q0 + 0.3, Q0 + 0.2],
             velocities=[np.full(3, 0.5), np.full(3, -0.2), np.zeros(3)])
    ctl = make()
    ctl.start(g, 0.0)
    feedback, _, _ = run(ctl)
    P = np.array([f.desired.positions for f in feedback])
    V = np.array([f.desired.velocities for f in feedback])
    assert np.abs(np.diff(P, axis=0)).max() < 0.01  # no jump at any point
    assert np.abs(np.diff(V, axis=0)).max() < 0.05  # velocity continuous at the points too
    a, b = g.points[0], g.points[1]
    low, high = interpolate(0.5, a, b, -0.1), interpolate(0.5, a, b, 0.6)
    np.testing.assert_allclose(low.positions, a.positions)
    np.testing.assert_allclose(high.positions, b.positions)
    np.testing.assert_allclose(high.velocities, (b.positions - a.positions) / 0.5)  # treated as linear


def test_quintic_goals_follow_the_interpolant_cycle_after_cycle():
    """Points with velocities and accelerations: every cycle's desired state is the quintic Hermite curve from the
    arm's state through the points (drgmm_core.robot.timing.sample_interpolant), however the controller keeps its
    segments' coefficients between cycles; the segments are visited in order and the last point is held."""
    from drgmm_core.robot.timing import sample_interpolant

    rng = np.random.default_rng(3)
    times = np.array([0.35, 0.8, 1.2, 1.7])
    P = Q0 + np.cumsum(rng.normal(0.0, 0.1, (4, 3)), axis=0)
    V = np.vstack([rng.normal(0.0, 0.3, (3, 3)), np.zeros((1, 3))])
    A = np.vstack([rng.normal(0.0, 1.0, (3, 3)), np.zeros((1, 3))])
    ctl = make()
    assert ctl.start(TrajectoryGoal.from_arrays(J, times, P, V, A), 0.0).verdict.ok
    feedback, result, _ = run(ctl)
    assert result is not None and result.status == "succeeded"
    tau = np.array([f.time_from_start for f in feedback])
    assert tau.min() == 0.0 and tau.max() >= times[-1] - DT - 1e-9 and np.all(np.diff(tau) > 0)  # to the result
    zero = np.zeros(3)
    want = sample_interpolant(np.r_[0.0, times], np.vstack([Q0, P]), np.vstack([zero, V]), np.vstack([zero, A]), tau)
    got = [np.array([getattr(f.desired, name) for f in feedback]) for name in ("positions", "velocities",
                                                                               "accelerations")]
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ctl.joint_state(5.0).positions, P[-1], atol=1e-12)


def test_the_controller_parameters_are_the_settings_fields_by_the_real_controllers_names():
    """parameter_table declares every ControllerSettings field once, under joint_trajectory_controller's names, at
    the dataclass's defaults; from_parameters reads them back by joint."""
    from drgmm_core.sim.jtc.parameters import parameter_table

    table = parameter_table(("a", "b"))
    by_joint = {"trajectory", "goal", "max_joint_velocity"}
    for f in dataclasses.fields(ControllerSettings):
        if f.name not in by_joint:
            name = f.name if f.name in table else f"constraints.{f.name}"
            assert table[name].default == getattr(ControllerSettings(), f.name), f.name
    assert {"constraints.a.trajectory", "constraints.b.goal", "max_joint_velocity"} <= set(table.names)
    assert ControllerSettings.from_parameters(table.defaults(), ("a", "b")).goal == {"a": 0.0, "b": 0.0}
    values = {**table.defaults(), "constraints.b.goal": 0.02, "constraints.goal_time": 0.5,
              "max_joint_velocity": (0.0, 0.3), "command_interfaces": ("position", "velocity")}
    s = ControllerSettings.from_parameters(table.check(values), ("a", "b"))
    assert s.goal == {"a": 0.0, "b": 0.02} and s.goal_time == 0.5 and s.max_joint_velocity == {"a": 0.0, "b": 0.3}
    assert s.measures("velocity")
    with pytest.raises(DrgmmInputError, match="max_joint_velocity needs one value per joint"):
        ControllerSettings.from_parameters({"max_joint_velocity": (0.1,)}, ("a", "b"))
    with pytest.raises(DrgmmInputError, match="command_interfaces"):
        table.check({"command_interfaces": ("effort",)})


def test_the_simulated_arm_imports_without_the_robot_model_or_the_tasks():
    """drgmm_core.sim's lazy exports (its docstring): the arm is numpy only, no pinocchio, no task loader."""
    import subprocess
    import sys

    code = ("import sys, drgmm_core.sim.jtc.controller, drgmm_core.sim.jtc.parameters; "
            "print(sorted(m for m in sys.modules if m == 'pinocchio' or m.startswith(('drgmm_core.tasks', "
            "'drgmm_core.robot.kinematics'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "[]"
