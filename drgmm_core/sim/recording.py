"""The simulated arm recording what it executes: :class:`RecordingArm` drives a
:class:`~drgmm_core.sim.jtc.controller.SimulatedJointTrajectoryController` and keeps, for every trajectory it runs
(an action goal's or a topic message's), the motion the arm actually made — the joint positions read at each
control cycle, with their times — as an :class:`Execution`. The executor (:mod:`.executor`) scores that motion,
not the plan.

Each execution carries the content key of the trajectory as it was sent (:func:`trajectory_key` of its joint names,
times and positions), so that it pairs with the rollout that carried the same trajectory.

Times are seconds on the controller's clock (the caller's). ROS-free, numpy only.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..robot.trajectory import JointState, Trajectory
from ..robot.joint_trajectory import Feedback, Result, TrajectoryGoal
from .jtc.controller import SimulatedJointTrajectoryController, StartOutcome
from .jtc.validation import Verdict


def trajectory_key(names: Sequence[str], times: np.ndarray, positions: np.ndarray) -> str:
    """Content key of a trajectory (joint names, times (T,), positions (T, n)), to recognise a rollout's.

    Parameters
    ----------
    names : sequence of str
        Joint names.
    times : (T,) array
        Times from start (s).
    positions : (T, n) array
        Joint positions.

    Returns
    -------
    str
        Hex digest.
    """
    h = hashlib.sha1()
    h.update("\0".join(names).encode())
    h.update(np.ascontiguousarray(times, float).tobytes())
    h.update(np.ascontiguousarray(positions, float).tobytes())
    return h.hexdigest()


def goal_key(goal: TrajectoryGoal) -> str | None:
    """:func:`trajectory_key` of a goal's joint names, times and positions; None when a point has no positions or
    not one per joint (such a goal pairs with no rollout).

    Parameters
    ----------
    goal : TrajectoryGoal
        The goal.

    Returns
    -------
    str or None
    """
    n = len(goal.joint_names)
    if not goal.points or any(p.positions.size != n for p in goal.points):
        return None
    times = np.array([p.time_from_start for p in goal.points])
    return trajectory_key(goal.joint_names, times, np.stack([p.positions for p in goal.points]))


@dataclass(frozen=True)
class Execution:
    """One trajectory the arm ran and how it ended.

    Parameters
    ----------
    key : str or None
        :func:`goal_key` of the trajectory as sent.
    source : {"action", "topic"}
    status : str
        An action goal's result status ("succeeded", "aborted", "canceled"); a topic trajectory's "completed" (the
        arm reached its last point) or "stopped" (a tolerance held it); "replaced" when a new trajectory took over
        before it ended.
    motion : Trajectory or None
        What the arm did: the controller's joint names, times from the first cycle (T,), the positions and
        velocities read (T, n); None when no control cycle ran.
    started, ended : float
        Controller times of the start request and of the end.
    error_code : int
        The action's error code (0 for topic trajectories).
    error_string : str
    """

    key: str | None
    source: str
    status: str
    motion: Trajectory | None
    started: float
    ended: float
    error_code: int = 0
    error_string: str = ""


@dataclass(frozen=True)
class ArmStep:
    """One control cycle: the action goal's feedback and result (:meth:`SimulatedJointTrajectoryController.step`)
    and the executions that ended.

    Attributes
    ----------
    feedback : Feedback or None
    result : Result or None
    ended : tuple of Execution
    """

    feedback: Feedback | None
    result: Result | None
    ended: tuple[Execution, ...] = ()


@dataclass
class _Recorder:
    key: str | None
    source: str
    started: float
    target: dict[str, float]  # the last point's positions by joint (a topic trajectory's "completed" check)
    times: list[float] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    velocities: list[np.ndarray] = field(default_factory=list)

    def finish(self, joints: tuple[str, ...], status: str, now: float, code: int = 0, text: str = "") -> Execution:
        motion = None
        if self.times:
            t = np.asarray(self.times) - self.times[0]
            motion = Trajectory(joints, t, np.stack(self.positions), np.stack(self.velocities))
        return Execution(self.key, self.source, status, motion, self.started, now, int(code), text)


def _target(goal: TrajectoryGoal) -> dict[str, float]:
    last = goal.points[-1].positions if goal.points else np.zeros(0)
    return dict(zip(goal.joint_names, last.tolist())) if last.size == len(goal.joint_names) else {}


class RecordingArm:
    """A simulated controller that records each trajectory's executed motion (module docstring).

    Parameters
    ----------
    controller : SimulatedJointTrajectoryController
        Driven only through this object from now on (it owns the recording).
    """

    def __init__(self, controller: SimulatedJointTrajectoryController) -> None:
        self.controller = controller
        self._current: _Recorder | None = None
        self._last_cycle: float | None = None

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The controller's joints, in its order."""
        return self.controller.joint_names

    def joint_state(self, now: float) -> JointState:
        """Where the arm is at ``now``: names, positions and velocities (n,), stamp ``now``.

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        JointState
        """
        s = self.controller.joint_state(now)
        return JointState(self.joint_names, s.positions, s.velocities, float(now))

    def validate(self, goal: TrajectoryGoal, now: float) -> Verdict:
        """The controller's verdict on ``goal`` (:func:`~drgmm_core.sim.jtc.validation.validate_goal`).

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
        return self.controller.validate(goal, now)

    def start(self, goal: TrajectoryGoal, now: float, action: bool = True
              ) -> tuple[StartOutcome, tuple[Execution, ...]]:
        """Start ``goal`` (:meth:`SimulatedJointTrajectoryController.start`) and record it.

        Parameters
        ----------
        goal : TrajectoryGoal
            The goal.
        now : float
            The clock's time (s).
        action : bool
            Sent as an action goal (False: a topic message).

        Returns
        -------
        outcome : StartOutcome
            The verdict (nothing changes when it rejects), the action goal it preempted, a tolerance warning.
        ended : tuple of Execution
            The execution the new trajectory replaced (status "replaced", or the preempted goal's "aborted").
        """
        outcome = self.controller.start(goal, now, action)
        if not outcome.verdict.ok:
            return outcome, ()
        ended = ()
        if self._current is not None:
            p = outcome.preempted
            ended = (self._current.finish(self.joint_names, p.status, now, p.error_code, p.error_string) if p
                     else self._current.finish(self.joint_names, "replaced", now),)
        self._current = _Recorder(goal_key(goal), "action" if action else "topic", float(now), _target(goal))
        return outcome, ended

    def cancel(self, now: float) -> tuple[Result | None, tuple[Execution, ...]]:
        """Cancel the active action goal (the arm holds); returns its result (None without one) and its execution.

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        result : Result or None
        ended : tuple of Execution
        """
        result = self.controller.cancel(now)
        if result is None or self._current is None or self._current.source != "action":
            return result, ()
        ended = self._current.finish(self.joint_names, result.status, now, result.error_code, result.error_string)
        self._current = None
        return result, (ended,)

    def step(self, now: float) -> ArmStep:
        """One control cycle at ``now``: records the position read, ends the execution whose goal got its result
        (or whose topic trajectory the arm no longer follows).

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        ArmStep
        """
        ctl, rec = self.controller, self._current
        state = ctl.joint_state(now)
        cycle_ran = self._last_cycle is None or now > self._last_cycle  # the controller skips the others
        if cycle_ran:
            self._last_cycle = float(now)
        out = ctl.step(now)
        feedback = out if isinstance(out, Feedback) else None
        result = out if isinstance(out, Result) else None
        if rec is None or not cycle_ran:
            return ArmStep(feedback, result)
        rec.times.append(float(now))
        rec.positions.append(state.positions.copy())
        rec.velocities.append(state.velocities.copy())
        ended: tuple[Execution, ...] = ()
        if rec.source == "action" and result is not None:
            ended = (rec.finish(self.joint_names, result.status, now, result.error_code, result.error_string),)
        elif rec.source == "topic" and not ctl.moving:
            ended = (rec.finish(self.joint_names, self._topic_status(state.positions), now),)
        if ended:
            self._current = None
        return ArmStep(feedback, result, ended)

    def _topic_status(self, positions: np.ndarray) -> str:
        target = self._current.target if self._current else {}
        reached = all(abs(positions[self.joint_names.index(j)] - q) <= 1e-9 for j, q in target.items())
        return "completed" if target and reached else "stopped"
