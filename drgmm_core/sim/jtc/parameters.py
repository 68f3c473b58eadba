"""The joint_trajectory_controller parameters the simulation honours, with Jazzy's defaults (the real controller's
``joint_trajectory_controller_parameters.yaml``).

Its own module because goal validation, the tolerances and the controller all read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

from ...errors import DrgmmInputError

COMMAND_INTERFACES = ("position", "velocity", "acceleration")  # effort (a PID on effort) is not simulated
STATE_INTERFACES = ("position", "velocity", "acceleration")


@dataclass(frozen=True)
class ControllerSettings:
    """The joint_trajectory_controller parameters the simulation honours (defaults: Jazzy's).

    Parameters
    ----------
    update_rate : float
        Controller manager rate (Hz): the command is sampled one period ahead.
    command_interfaces, state_interfaces : tuple of str
        Subsets of position / velocity / acceleration, position first. Velocity errors are measured only with a
        velocity state and command interface, acceleration errors likewise (as the real controller does).
    allow_partial_joints_goal, allow_nonzero_velocity_at_trajectory_end, allow_integration_in_goal_trajectories,
    interpolate_from_desired_state : bool
    interpolation_method : {"splines", "none"}
    stopped_velocity_tolerance : float
        The default goal velocity tolerance of every joint.
    goal_time : float
        Default goal time tolerance (s); 0 = wait without limit for the goal tolerances.
    trajectory, goal : mapping joint name -> float
        ``constraints.<joint>.trajectory`` / ``.goal`` position tolerances (missing or 0 = not enforced).
    lag : float
        The simulated arm's first-order time constant (s); 0 = the arm is exactly at its last command.
    max_velocity : mapping joint name -> float
        The fastest the simulated arm moves each joint (rad/s; missing or 0 = no bound): a slower joint falls
        behind its command (a disturbance for the tolerance checks).
    """

    update_rate: float = 100.0
    command_interfaces: tuple[str, ...] = ("position",)
    state_interfaces: tuple[str, ...] = ("position", "velocity")
    allow_partial_joints_goal: bool = False
    allow_nonzero_velocity_at_trajectory_end: bool = False
    allow_integration_in_goal_trajectories: bool = False
    interpolate_from_desired_state: bool = False
    interpolation_method: str = "splines"
    stopped_velocity_tolerance: float = 0.01
    goal_time: float = 0.0
    trajectory: Mapping[str, float] = field(default_factory=dict)
    goal: Mapping[str, float] = field(default_factory=dict)
    lag: float = 0.0
    max_velocity: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, allowed in (("command_interfaces", COMMAND_INTERFACES), ("state_interfaces", STATE_INTERFACES)):
            value = tuple(getattr(self, name))
            if not value or value[0] != "position" or not set(value) <= set(allowed) or len(set(value)) != len(value):
                raise DrgmmInputError(f"{name} must start with 'position' and use only {allowed}, got {value}")
            object.__setattr__(self, name, value)
        if not self.update_rate > 0.0:
            raise DrgmmInputError(f"update_rate must be > 0 Hz, got {self.update_rate}")
        if self.interpolation_method not in ("splines", "none"):
            raise DrgmmInputError(f"interpolation_method must be 'splines' or 'none', "
                                  f"got {self.interpolation_method!r}")
        if self.goal_time < 0.0 or self.lag < 0.0:
            raise DrgmmInputError("goal_time and lag must be >= 0")
        object.__setattr__(self, "trajectory", dict(self.trajectory))
        object.__setattr__(self, "goal", dict(self.goal))
        object.__setattr__(self, "max_velocity", {str(k): float(v) for k, v in dict(self.max_velocity).items()})
        if not all(math.isfinite(v) and v >= 0.0 for v in self.max_velocity.values()):
            raise DrgmmInputError(f"max_velocity must be >= 0 rad/s (0 = no bound), got {self.max_velocity}")

    def measures(self, interface: str) -> bool:
        """Whether errors of ``interface`` (velocity, acceleration) are measured, hence their tolerances checked.

        Parameters
        ----------
        interface : {"velocity", "acceleration"}
            The interface.

        Returns
        -------
        bool
        """
        if interface == "velocity":
            return "velocity" in self.state_interfaces and "velocity" in self.command_interfaces
        return ("acceleration" in self.state_interfaces and "velocity" in self.state_interfaces
                and "acceleration" in self.command_interfaces)
