"""The joint_trajectory_controller parameters the simulation honours, with Jazzy's defaults (the real controller's
``joint_trajectory_controller_parameters.yaml``), declared once: :class:`ControllerSettings` holds the values,
:func:`parameter_table` declares them under the real controller's parameter names (``constraints.<joint>.goal``
...), the table executor_sim_node's parameters, its params file and docs/nodes.md are derived from, and
:meth:`ControllerSettings.from_parameters` reads them back.

Its own module because goal validation, the tolerances and the controller all read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Mapping, Sequence

from ...errors import DrgmmInputError
from ...settings import Setting, SettingsTable

COMMAND_INTERFACES = ("position", "velocity", "acceleration")  # effort (a PID on effort) is not simulated
STATE_INTERFACES = ("position", "velocity", "acceleration")
#: the fields that are ``constraints.<field>`` parameters, and those given by joint
_CONSTRAINTS = ("stopped_velocity_tolerance", "goal_time")
_BY_JOINT = ("trajectory", "goal", "max_joint_velocity")
#: the goal-handling switches, each a boolean parameter of the real controller
SWITCHES = ("allow_partial_joints_goal", "allow_nonzero_velocity_at_trajectory_end",
            "allow_integration_in_goal_trajectories", "interpolate_from_desired_state")


@dataclass(frozen=True)
class ControllerSettings:
    """The joint_trajectory_controller parameters the simulation honours (defaults: Jazzy's).

    Each field is the parameter of the same name (:func:`parameter_table` describes them):
    ``stopped_velocity_tolerance`` and ``goal_time`` are ``constraints.<name>``, ``trajectory`` and ``goal`` the
    ``constraints.<joint>.trajectory`` / ``.goal`` position tolerances by joint (missing or 0 = not enforced),
    ``max_joint_velocity`` the list parameter by joint (missing or 0 = no bound).

    Parameters
    ----------
    update_rate : float
    command_interfaces, state_interfaces : tuple of str
    allow_partial_joints_goal, allow_nonzero_velocity_at_trajectory_end, allow_integration_in_goal_trajectories,
    interpolate_from_desired_state : bool
    interpolation_method : {"splines", "none"}
    stopped_velocity_tolerance, goal_time : float
    trajectory, goal : mapping joint name -> float
    lag : float
    max_joint_velocity : mapping joint name -> float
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
    max_joint_velocity: Mapping[str, float] = field(default_factory=dict)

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
        object.__setattr__(self, "max_joint_velocity",
                           {str(k): float(v) for k, v in dict(self.max_joint_velocity).items()})
        if not all(math.isfinite(v) and v >= 0.0 for v in self.max_joint_velocity.values()):
            raise DrgmmInputError(f"max_joint_velocity must be >= 0 rad/s (0 = no bound), "
                                  f"got {self.max_joint_velocity}")

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any], joints: Sequence[str]) -> "ControllerSettings":
        """The settings of parameter values by :func:`parameter_table`'s names (those missing keep their defaults).

        Parameters
        ----------
        values : mapping of str to Any
            Parameter name -> value.
        joints : sequence of str
            The controlled joints (``constraints.<joint>.*``, one ``max_joint_velocity`` each).

        Returns
        -------
        ControllerSettings

        Raises
        ------
        DrgmmInputError
            ``max_joint_velocity`` not one value per joint, or a value the controller refuses.
        """
        joints = tuple(joints)
        kw: dict[str, Any] = {}
        for f in fields(cls):
            key = f"constraints.{f.name}" if f.name in _CONSTRAINTS else f.name
            if f.name not in _BY_JOINT and key in values:
                kw[f.name] = values[key]
        for kind in ("trajectory", "goal"):
            kw[kind] = {j: float(values[f"constraints.{j}.{kind}"]) for j in joints
                        if f"constraints.{j}.{kind}" in values}
        if "max_joint_velocity" in values:
            v = [float(x) for x in values["max_joint_velocity"]]
            if len(v) != len(joints):
                raise DrgmmInputError(f"max_joint_velocity needs one value per joint ({len(joints)}), got {len(v)}")
            kw["max_joint_velocity"] = dict(zip(joints, v))
        return cls(**kw)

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

def parameter_table(joints: Sequence[str]) -> SettingsTable:
    """The controller's parameters for ``joints``, under joint_trajectory_controller's names, at
    :class:`ControllerSettings`' defaults, read-only (as a configured controller's).

    Parameters
    ----------
    joints : sequence of str
        The controlled joints: ``constraints.<joint>.trajectory`` / ``.goal`` each, ``max_joint_velocity`` one
        value each.

    Returns
    -------
    SettingsTable
    """
    joints = tuple(joints)
    d = ControllerSettings()
    switch_text = {"allow_nonzero_velocity_at_trajectory_end": " (false: a goal whose last point has a non-zero "
                   "velocity is rejected)."}
    return SettingsTable("ControllerSettings", [
        Setting("update_rate", float, float(d.update_rate), "Control cycles per second; joint_states are "
                "published every 1 / update_rate wall seconds.", range=(1.0, 2000.0), unit="Hz", read_only=True),
        Setting("command_interfaces", str, d.command_interfaces, "The simulated command interfaces, position "
                "first (velocity errors are measured with a velocity command and state interface, as the real "
                "controller does).", choices=COMMAND_INTERFACES, array=True, read_only=True),
        Setting("state_interfaces", str, d.state_interfaces, "The simulated state interfaces, position first.",
                choices=STATE_INTERFACES, array=True, read_only=True),
        *(Setting(name, bool, bool(getattr(d, name)), f"joint_trajectory_controller's {name}"
                  + switch_text.get(name, "."), read_only=True) for name in SWITCHES),
        Setting("interpolation_method", str, d.interpolation_method, "How the controller samples between "
                "points.", choices=("splines", "none"), read_only=True),
        Setting("lag", float, float(d.lag), "The simulated arm's first-order time constant; 0 = the arm is "
                "where it was commanded.", range=(0.0, 10.0), unit="s", read_only=True),
        Setting("max_joint_velocity", float, (0.0,) * len(joints), "The fastest the simulated arm moves each joint "
                "of joint_names, one per joint (0 = no bound): a slower joint falls behind its command, and the "
                "path and goal tolerances see it (a disturbance to try them on).", range=(0.0, 1e6), unit="rad/s",
                array=True, read_only=True),
        Setting("constraints.stopped_velocity_tolerance", float, float(d.stopped_velocity_tolerance),
                "Default goal velocity tolerance of every joint (checked only with a velocity command interface).",
                range=(0.0, 100.0), unit="rad/s", read_only=True),
        Setting("constraints.goal_time", float, float(d.goal_time), "Default seconds after the last point to "
                "reach the goal tolerances; 0 = wait without limit.", range=(0.0, 3600.0), unit="s",
                read_only=True),
        *(Setting(f"constraints.{j}.{kind}", float, 0.0, f"Default {what} position tolerance of {j} (rad, or m for "
                  "a prismatic joint); 0 = not enforced.", range=(0.0, 100.0), read_only=True)
          for j in joints for kind, what in (("trajectory", "path"), ("goal", "goal"))),
    ])
