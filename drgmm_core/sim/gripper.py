"""The simulated gripper: a ROS-free model of Jazzy's ``gripper_controllers/GripperActionController`` (position
interface) on a simulated finger joint, the core of the simulated arm's ``GripperCommand`` server.

Its rules are the real controller's (``gripper_action_controller_impl.hpp``, parameters of
``gripper_action_controller_parameters.yaml``, ``docs/gripper.md``):

* **Goals**: every goal is accepted (the real goal callback accepts all); a new goal preempts the active one; its
  ``command.position`` becomes the command and ``max_effort`` the effort reported.
* **Each control cycle** (``update``): the fingers move toward the command at most ``max_velocity``, within the
  joint's limits and stopped by an object at ``stop`` (a finger position the fingers cannot close past). Then
  ``check_for_success``: |command - position| < ``goal_tolerance`` -> succeeded, ``reached_goal``; else a finger
  speed above ``stall_velocity_threshold`` marks movement, and no movement for more than ``stall_timeout`` s is a
  stall: ``stalled``, succeeded with ``allow_stalling``, else aborted. The result's ``effort`` is the command of
  the cycle before (the real one reads its last computed command: a position interface's is ``max_effort``).
* **Results** go out at the goal's monitor timer (``action_monitor_rate`` Hz from its acceptance), as the real
  goal handle's ``runNonRealtime``.
* **Cancel**: the fingers hold where they are (effort limit the configured ``max_effort``); the goal ends canceled
  with an empty result. **Preemption**: the real controller asks for the same canceled state, which the action
  state machine refuses for a goal that is executing and not canceling (its client then never hears of it); here
  the preempted goal ends *aborted* with that empty result, so a client is never left waiting.
* **Bad goals**: a command outside the joint's limits is accepted and the fingers stop at the limit (a stall); a
  non-finite command leaves the fingers where they are (a stall).

Times are seconds on the caller's clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import DrgmmInputError
from ..robot.gripper import GripperGoal, GripperResult


@dataclass(frozen=True)
class GripperControllerSettings:
    """The GripperActionController parameters (Jazzy's names and defaults) and the simulated finger joint.

    Parameters
    ----------
    joint : str
        The controlled finger joint.
    goal_tolerance, max_effort, stall_velocity_threshold, stall_timeout, action_monitor_rate : float
        The real controller's parameters (m, N, m/s, s, Hz).
    allow_stalling : bool
    update_rate : float
        Control cycles per second (Hz).
    lower, upper : float
        The finger joint's limits.
    max_velocity : float
        The fingers' speed (m/s; the URDF's velocity limit).
    stop : float
        A finger position the fingers cannot close past (an object held); at or below ``lower``: none.
    """

    joint: str
    goal_tolerance: float = 0.01
    max_effort: float = 0.0
    allow_stalling: bool = False
    stall_velocity_threshold: float = 0.001
    stall_timeout: float = 1.0
    action_monitor_rate: float = 20.0
    update_rate: float = 100.0
    lower: float = 0.0
    upper: float = 0.04
    max_velocity: float = 0.2
    stop: float = 0.0

    def __post_init__(self) -> None:
        if not self.joint:
            raise DrgmmInputError("the gripper's joint name cannot be empty")
        if self.action_monitor_rate < 0.1 or self.goal_tolerance < 0.0 or self.max_effort < 0.0:
            raise DrgmmInputError("action_monitor_rate must be >= 0.1 Hz, goal_tolerance and max_effort >= 0")
        if not (self.update_rate > 0.0 and self.max_velocity > 0.0 and self.lower <= self.upper):
            raise DrgmmInputError(f"the gripper needs update_rate > 0, max_velocity > 0 and lower <= upper, got "
                                  f"{self.update_rate}, {self.max_velocity}, [{self.lower}, {self.upper}]")


class SimulatedGripperController:
    """Jazzy's GripperActionController on a simulated position-controlled finger joint (module docstring).

    Parameters
    ----------
    settings : GripperControllerSettings
    position : float
        Where the fingers start; the controller holds it.
    """

    def __init__(self, settings: GripperControllerSettings, position: float) -> None:
        self.settings = settings
        self.position = min(max(float(position), settings.lower), settings.upper)
        self.velocity = 0.0
        self.command = GripperGoal(self.position, settings.max_effort)
        self._effort = 0.0  # the last computed command (a position interface's: the command's max_effort)
        self._active = False  # a goal the control cycle checks
        self._accepted_at = 0.0
        self._last_movement = 0.0
        self._last_cycle: float | None = None
        self._result: GripperResult | None = None  # the active goal's end, sent at its next monitor tick
        self._monitor = 1.0 / settings.action_monitor_rate

    @property
    def active(self) -> bool:
        """Whether a goal has not had its result yet."""
        return self._active or self._result is not None

    def accept(self, goal: GripperGoal, now: float) -> GripperResult | None:
        """Accept ``goal`` (every goal is), preempting the active one.

        Parameters
        ----------
        goal : GripperGoal
        now : float

        Returns
        -------
        GripperResult or None
            The preempted goal's end (aborted, empty result), None when none was active.
        """
        preempted = GripperResult("aborted", time=now) if self.active else None
        self.command = GripperGoal(float(goal.position), float(goal.max_effort))
        self._active, self._result = True, None
        self._accepted_at = self._last_movement = now
        return preempted

    def cancel(self, now: float) -> GripperResult | None:
        """Cancel the active goal: the fingers hold where they are; canceled with an empty result.

        Parameters
        ----------
        now : float

        Returns
        -------
        GripperResult or None
            None when no goal was active.
        """
        if not self.active:
            return None
        self.command = GripperGoal(self.position, self.settings.max_effort)
        self._active, self._result = False, None
        return GripperResult("canceled", time=now)

    def step(self, now: float) -> GripperResult | None:
        """One control cycle at ``now``: move the fingers, check the active goal, and send its result when its
        monitor timer ticks.

        Parameters
        ----------
        now : float

        Returns
        -------
        GripperResult or None
            The goal's result, at the first monitor tick after it ended.
        """
        dt = 1.0 / self.settings.update_rate if self._last_cycle is None else now - self._last_cycle
        if dt <= 0.0:
            return None
        self._last_cycle = now
        self._move(dt)
        if self._active:
            self._check(now)
        self._effort = self.command.max_effort
        if self._result is not None and self._monitor_ticked(now):
            result, self._result = self._result, None
            return result
        return None

    def _move(self, dt: float) -> None:
        """The simulated hardware: toward the command at most max_velocity, within the limits and the stop."""
        st, target = self.settings, self.command.position
        before = self.position
        if math.isfinite(target):
            lo = max(st.lower, st.stop) if before >= st.stop else st.lower
            target = min(max(target, lo), st.upper)
            step = st.max_velocity * dt
            self.position = before + max(-step, min(step, target - before))
        self.velocity = (self.position - before) / dt

    def _check(self, now: float) -> None:
        """The real ``check_for_success``."""
        st = self.settings
        error = self.command.position - self.position
        if abs(error) < st.goal_tolerance:
            self._end("succeeded", now, reached=True)
        elif abs(self.velocity) > st.stall_velocity_threshold:
            self._last_movement = now
        elif now - self._last_movement > st.stall_timeout:
            self._end("succeeded" if st.allow_stalling else "aborted", now, stalled=True)

    def _end(self, status: str, now: float, reached: bool = False, stalled: bool = False) -> None:
        self._active = False
        self._result = GripperResult(status, self.position, self._effort, stalled, reached, now)

    def _monitor_ticked(self, now: float) -> bool:
        """Whether a tick of the goal's monitor timer (every 1 / action_monitor_rate s from its acceptance) fell
        between the goal's end and ``now``."""
        end = self._result.time
        k = math.ceil((end - self._accepted_at) / self._monitor - 1e-9)
        return now >= self._accepted_at + k * self._monitor - 1e-9
