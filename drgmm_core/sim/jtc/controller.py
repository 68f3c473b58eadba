"""The simulated joint_trajectory_controller (the real one's ``joint_trajectory_controller.cpp``) on a simulated
position-controlled arm.

* **Goals**: :meth:`SimulatedJointTrajectoryController.validate` accepts or rejects a goal as the real controller's
  goal callback does (:func:`~.validation.validate_goal`); :meth:`~SimulatedJointTrajectoryController.start`
  takes an action goal (with its tolerances, preempting the active one) or a topic message.
* **Execution**: :meth:`~SimulatedJointTrajectoryController.step` is one control cycle (``update``): read the arm,
  sample the trajectory (:mod:`.trajectory`), check the path tolerances while moving and the goal tolerances after
  the last point (:mod:`.tolerances`), write the command sampled one period ahead. The arm's position is the last
  command (``lag`` = 0) or follows it with a first-order lag of time constant ``lag`` s.
* **Results**: the ``FollowJointTrajectory`` error codes and the real controller's error strings (:data:`REACHED`,
  :data:`PATH_VIOLATED`, :data:`GOAL_TIME_EXCEEDED`); cancel and every abort hold the position the arm was read at;
  success holds the last point.

Times are seconds on the caller's clock (the node's ROS clock); a header stamp of 0 means "start now".
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from ...errors import DrgmmInputError
from ...robot.joint_trajectory import ErrorCode, Feedback, JointSample, Result, TrajectoryGoal
from .parameters import ControllerSettings
from .tolerances import default_tolerances, merge_tolerances, within
from .trajectory import Motion, Point, to_ns, to_seconds
from .validation import Verdict, validate_goal

# the error strings of Jazzy's controller results (a client may show or match them; docs/controller.md)
REACHED = "Goal successfully reached!"
PATH_VIOLATED = "Aborted due to path tolerance violation"
GOAL_TIME_EXCEEDED = "Aborted due to goal_time_tolerance exceeding by {:.6f} seconds"  # C++ std::to_string: %f
PREEMPTED = "Current goal preempted by new incoming action."


class StartOutcome(NamedTuple):
    """What :meth:`SimulatedJointTrajectoryController.start` did: the verdict, the goal it preempted (aborted),
    and a warning when the goal's tolerances were unusable and the defaults apply.

    Attributes
    ----------
    verdict : Verdict
    preempted : Result or None
    tolerance_warning : str
        "" when the goal's tolerances apply.
    """

    verdict: Verdict
    preempted: Result | None
    tolerance_warning: str


class SimulatedJointTrajectoryController:
    """Jazzy's joint_trajectory_controller on a simulated position-controlled arm (module docstring).

    Parameters
    ----------
    joint_names : sequence of str, length n
        The controller's ``joints``.
    initial_positions : array (n,)
        Where the arm is; the controller starts by holding it.
    settings : ControllerSettings, optional
    """

    def __init__(self, joint_names: Sequence[str], initial_positions, settings: ControllerSettings | None = None):
        self.joint_names = tuple(str(j) for j in joint_names)
        self.settings = settings or ControllerSettings()
        q = np.asarray(initial_positions, float).reshape(-1)
        if q.size != len(self.joint_names) or not np.all(np.isfinite(q)) or len(set(self.joint_names)) != q.size:
            raise DrgmmInputError(f"{len(self.joint_names)} distinct joints need as many finite initial positions, "
                                  f"got {q.size}")
        zero = np.zeros_like(q)
        self.period = 1.0 / self.settings.update_rate
        self._period_ns = to_ns(self.period)
        vmax = np.array([self.settings.max_joint_velocity.get(j, 0.0) for j in self.joint_names])
        self._bounded = vmax > 0.0  # the joints that move at most self._vmax rad/s
        self._vmax = np.where(self._bounded, vmax, np.inf)
        self._defaults = default_tolerances(self.joint_names, self.settings)
        self.tolerances = self._defaults
        self._command = JointSample(q.copy(), zero, zero.copy())  # last written command
        self._arm = JointSample(q.copy(), zero.copy(), zero.copy())  # the arm at the last write
        self._write_time: float | None = None
        self._last_cycle: int | None = None  # ns, as every time of the control cycle
        self._traj_time = 0
        self._pending: Motion | None = None
        self._motion = self._hold(q)
        self._last_read = self._read(0.0)
        self._goal_active = False

    # -- the arm ------------------------------------------------------------------------------------------------
    def joint_state(self, now: float) -> JointSample:
        """The simulated arm at ``now`` (the last command, or on its way there with the first-order lag; a joint
        bounded by ``max_joint_velocity`` moves at most that fast from where the last command found it).

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        JointSample
            Positions and velocities (n,) (accelerations: the command's).
        """
        tau, cmd, arm = self.settings.lag, self._command, self._arm
        if self._write_time is None:
            return JointSample(cmd.positions.copy(), cmd.velocities.copy(), cmd.accelerations.copy())
        dt = max(now - self._write_time, 0.0)
        if tau <= 0.0:
            pos, vel = cmd.positions.copy(), cmd.velocities.copy()
        else:
            decay = math.exp(-dt / tau)
            pos = cmd.positions + (arm.positions - cmd.positions) * decay
            vel = cmd.velocities + (arm.velocities - cmd.velocities) * decay
        if self._bounded.any():
            moved = pos - arm.positions
            reach = np.where(self._bounded, self._vmax, 0.0) * dt
            slow = self._bounded & (np.abs(moved) > reach)
            pos = np.where(slow, arm.positions + np.sign(moved) * reach, pos)
            vel = np.where(slow, np.sign(moved) * np.where(slow, self._vmax, 0.0), vel)
        return JointSample(pos, vel, cmd.accelerations.copy())

    def _read(self, now: float) -> Point:
        """The state interfaces: positions always, velocities and accelerations as configured."""
        s, state = self.settings.state_interfaces, self.joint_state(now)
        empty = np.zeros(0)
        vel = state.velocities if "velocity" in s else empty
        acc = state.accelerations if "velocity" in s and "acceleration" in s else empty
        return Point(0.0, state.positions, vel, acc)

    def _write(self, command: JointSample, now: float) -> None:
        self._arm = self.joint_state(now)
        self._command, self._write_time = command, now

    # -- goals --------------------------------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        """Whether an action goal is being executed."""
        return self._goal_active

    @property
    def moving(self) -> bool:
        """Whether the arm follows a trajectory (an action goal's or a topic message's, also one accepted and not yet
        picked up by :meth:`step`) rather than holding a position."""
        upcoming = self._pending if self._pending is not None else self._motion
        return not upcoming.holding

    def validate(self, goal: TrajectoryGoal, now: float) -> Verdict:
        """:func:`validate_goal` with this controller's joints and settings.

        Parameters
        ----------
        goal : TrajectoryGoal
            The goal.
        now : float
            The clock's time (s).

        Returns
        -------
        Verdict
        """
        return validate_goal(goal, self.joint_names, self.settings, now)

    def start(self, goal: TrajectoryGoal, now: float, action: bool = True) -> StartOutcome:
        """Accept ``goal`` if valid; it is picked up at the next :meth:`step`.

        Parameters
        ----------
        goal : TrajectoryGoal
        now : float
        action : bool
            True: an action goal (preempts the active one, which is aborted, and brings its tolerances);
            False: a ``joint_trajectory`` topic message (replaces the trajectory only, as the real one does).

        Returns
        -------
        StartOutcome
        """
        verdict = self.validate(goal, now)
        if not verdict.ok:
            return StartOutcome(verdict, None, "")
        self._pending = Motion(self._local_points(goal), goal.stamp, holding=False)
        if not action:
            return StartOutcome(verdict, None, "")
        preempted = None
        if self._goal_active:
            preempted = Result("aborted", ErrorCode.INVALID_GOAL, PREEMPTED, now)
        self.tolerances, warning = merge_tolerances(self._defaults, goal, self.joint_names)
        self._goal_active = True
        return StartOutcome(verdict, preempted, warning)

    def _local_points(self, goal: TrajectoryGoal) -> list[Point]:
        """The goal's points in the controller's joint order; joints a partial goal leaves out hold their last
        commanded position (zero velocity and acceleration where the point has those fields)."""
        index = [self.joint_names.index(j) for j in goal.joint_names]
        n, hold = len(self.joint_names), self._command.positions

        def local(values: np.ndarray, fill: np.ndarray) -> np.ndarray:
            if not values.size:
                return values.copy()
            out = fill.copy()
            out[index] = values
            return out
        return [Point(p.time_from_start, local(p.positions, hold), local(p.velocities, np.zeros(n)),
                       local(p.accelerations, np.zeros(n))) for p in goal.points]

    def _hold(self, positions: np.ndarray, point: Point | None = None) -> Motion:
        """A one-point motion holding ``positions`` (or holding ``point``), with no tolerance checks."""
        empty = np.zeros(0)
        p = point.copy() if point is not None else Point(0.0, positions.copy(), empty, empty)
        p.time = 0.0
        return Motion([p], 0.0, holding=True)

    def cancel(self, now: float) -> Result | None:
        """Cancel the active goal: it ends "canceled" (code 0) and the arm holds the position it was last read at.

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        Result or None
            None when no goal was active.
        """
        if not self._goal_active:
            return None
        self._goal_active = False
        self._pending = self._hold(self._last_read.positions)
        return Result("canceled", ErrorCode.SUCCESSFUL, "", now)

    # -- the control cycle --------------------------------------------------------------------------------------
    def step(self, now: float) -> Feedback | Result | None:
        """One control cycle at ``now`` (the real ``update``; call it at ``update_rate``).

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        Feedback, Result or None
            The goal's result when it ended this cycle, else its feedback while a goal is active, else None.
        """
        now_ns = to_ns(now)
        period = self._period_ns if self._last_cycle is None else now_ns - self._last_cycle
        if period <= 0:
            return None
        self._last_cycle = now_ns
        if self._pending is not None:
            self._motion, self._pending = self._pending, None
        current = self._last_read = self._read(now)
        motion = self._motion
        if not motion.sampled:
            if self.settings.interpolate_from_desired_state and self._write_time is not None:
                c = self._command
                motion.set_before(to_ns(self._write_time), Point(0.0, c.positions, c.velocities, c.accelerations),
                                  now_ns)
            else:
                motion.set_before(now_ns, current, now_ns)
            self._traj_time, first_sample = now_ns, True
        else:
            self._traj_time, first_sample = self._traj_time + period, False
        return self._cycle(motion, current, now, first_sample)

    def _error(self, desired: JointSample, current: Point) -> JointSample:
        zero = np.zeros_like(desired.positions)
        ev = desired.velocities - current.velocities if self.settings.measures("velocity") else zero
        ea = desired.accelerations - current.accelerations if self.settings.measures("acceleration") else zero
        return JointSample(desired.positions - current.positions, ev, ea)

    def _cycle(self, motion: Motion, current: Point, now: float, first_sample: bool) -> Feedback | Result | None:
        splines = self.settings.interpolation_method == "splines"
        sampled = motion.sample(self._traj_time, splines)
        ahead = motion.sample(self._traj_time + self._period_ns, splines)
        if sampled is None or ahead is None:
            return None
        desired, segment, past_end = sampled
        since = to_seconds(self._traj_time - (motion.start + motion.times[segment]))
        error = self._error(desired, current)
        checking = not motion.holding  # a hold (after a result, a cancel, at start) checks nothing
        path_checked = checking and (not past_end or first_sample)  # the first sample even if it is past the end
        path_ok = not path_checked or bool(np.all(within(error, self.tolerances.path)))
        goal_ok = not (checking and past_end) or bool(np.all(within(error, self.tolerances.goal)))
        goal_time = self.tolerances.goal_time
        late = checking and past_end and not goal_ok and goal_time != 0.0 and since > goal_time
        if path_ok and not late:
            self._write(ahead[0], now)
        actual = JointSample(current.positions, _pad(current.velocities, desired), _pad(current.accelerations, desired))
        feedback = Feedback(now, self.joint_names, desired, actual, error, to_seconds(self._traj_time - motion.start))
        if not path_ok or late:
            self._motion = self._hold(current.positions)
        elif past_end and goal_ok and checking:
            self._motion = self._hold(current.positions, motion.points[-1])
        if not self._goal_active:
            return None
        return self._finish(path_ok, goal_ok, late, past_end, since, now) or feedback

    def _finish(self, path_ok: bool, goal_ok: bool, late: bool, past_end: bool, since: float,
                now: float) -> Result | None:
        if not path_ok:
            self._goal_active = False
            return Result("aborted", ErrorCode.PATH_TOLERANCE_VIOLATED, PATH_VIOLATED, now)
        if not past_end:
            return None
        if goal_ok:
            self._goal_active = False
            return Result("succeeded", ErrorCode.SUCCESSFUL, REACHED, now)
        if late:
            self._goal_active = False
            return Result("aborted", ErrorCode.GOAL_TOLERANCE_VIOLATED, GOAL_TIME_EXCEEDED.format(since), now)
        return None


def _pad(values: np.ndarray, like: JointSample) -> np.ndarray:
    return values.copy() if values.size else np.zeros_like(like.positions)
