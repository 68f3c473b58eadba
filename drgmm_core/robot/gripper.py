"""The gripper, ROS-free: the vocabulary of ``control_msgs/action/GripperCommand`` (:class:`GripperGoal`,
:class:`GripperResult`), the model DoF of the hand's opening (:data:`GRIPPER_DOF`) and the commands a motion's
opening asks for (:func:`gripper_switches`).

A model whose ``dof_names`` include :data:`GRIPPER_DOF` decodes, beside the arm's DoFs, the opening of the hand: the
finger joint's position as ``teach_node`` recorded it (m for the Panda's prismatic fingers). The policy executes the
arm's DoFs as today and sends one ``GripperCommand`` goal each time the decoded opening crosses
``gripper_threshold``: open (``gripper_open_position``) or closed (``gripper_closed_position``), at the
``time_from_start`` of the first waypoint past the crossing (``docs/gripper.md``).

Both ends of the action speak it: the policy's gripper client and the simulated gripper controller
(:mod:`drgmm_core.sim.gripper`); :mod:`drgmm_ros.conversions.gripper` converts it to and from the messages.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import DrgmmInputError
from ..settings import setting, settings_class

#: the model DoF of the hand's opening (the finger joint's position)
GRIPPER_DOF = "gripper"


@dataclass(frozen=True)
class GripperGoal:
    """A ``GripperCommand`` goal (``control_msgs/GripperCommand``).

    Attributes
    ----------
    position : float
        The opening to reach (the finger joint's position).
    max_effort : float
        Effort limit (N); a position-controlled gripper only reports it.
    """

    position: float
    max_effort: float = 0.0


@dataclass(frozen=True)
class GripperResult:
    """How a ``GripperCommand`` goal ended.

    Attributes
    ----------
    status : {"succeeded", "aborted", "canceled"}
    position : float
        The opening when it ended.
    effort : float
        The effort commanded then.
    stalled : bool
        The fingers stopped moving before the goal.
    reached_goal : bool
        Within the controller's goal tolerance of the goal's position.
    time : float
        When it ended (s, the caller's clock).
    """

    status: str
    position: float = 0.0
    effort: float = 0.0
    stalled: bool = False
    reached_goal: bool = False
    time: float = 0.0

    def describe(self) -> str:
        """One phrase: the status, the opening and the flags.

        Returns
        -------
        str
        """
        flags = [f for f, on in (("reached", self.reached_goal), ("stalled", self.stalled)) if on]
        return f"{self.status} at {self.position:.4g}" + (f" ({', '.join(flags)})" if flags else "")


@settings_class
class GripperSettings:
    """How the policy turns a model's opening into ``GripperCommand`` goals (``GripperSettings.TABLE``)."""

    gripper_threshold: float = setting(
        0.02, "Opening (the finger joint's position, m for the Panda) that separates open from closed in a model "
        "with the gripper DoF: a GripperCommand goal is sent where the decoded opening crosses it.",
        range=(0.0, 10.0))
    gripper_open_position: float = setting(0.04, "GripperCommand position of an opening command (the Panda's "
                                           "fingers fully open).", range=(0.0, 10.0))
    gripper_closed_position: float = setting(0.0, "GripperCommand position of a closing command (fully closed: "
                                             "on an object the fingers stall).", range=(0.0, 10.0))
    gripper_max_effort: float = setting(20.0, "GripperCommand max_effort of every command.", range=(0.0, 1e4),
                                        unit="N")


@dataclass(frozen=True)
class GripperSwitch:
    """One command of a motion: at ``time`` (s from the trajectory's start) open or close.

    Attributes
    ----------
    time : float
    waypoint : int
        The motion's waypoint where the new state first holds.
    closing : bool
    position : float
        The command's opening.
    """

    time: float
    waypoint: int
    closing: bool
    position: float


def split_gripper(dof_names: Sequence[str]) -> tuple[list[str], int | None]:
    """The arm's DoF names and the column of :data:`GRIPPER_DOF` (None without one).

    Parameters
    ----------
    dof_names : sequence of str
        A model's ``dof_names_``.

    Returns
    -------
    arm_names : list of str
    index : int or None
    """
    names = [str(n) for n in dof_names]
    if GRIPPER_DOF not in names:
        return names, None
    index = names.index(GRIPPER_DOF)
    return names[:index] + names[index + 1:], index


def gripper_switches(times, opening, settings: GripperSettings | None = None) -> list[GripperSwitch]:
    """The commands of a motion whose opening at its waypoints is ``opening``: one where it crosses the threshold.

    Parameters
    ----------
    times : array (T,)
        Seconds from the trajectory's start of each waypoint of the motion.
    opening : array (T,)
        The decoded opening at those waypoints.
    settings : GripperSettings, optional

    Returns
    -------
    list of GripperSwitch
        In time order; none when the opening stays on one side.
    """
    st = settings or GripperSettings()
    t = np.asarray(times, float).reshape(-1)
    is_open = np.asarray(opening, float).reshape(-1) >= st.gripper_threshold
    out = []
    for k in np.flatnonzero(is_open[1:] != is_open[:-1]) + 1:
        closing = not bool(is_open[k])
        out.append(GripperSwitch(float(t[k]), int(k), closing,
                                 st.gripper_closed_position if closing else st.gripper_open_position))
    return out


@dataclass(frozen=True)
class FingerJoint:
    """A URDF's finger joint: its name and ``<limit>``.

    Attributes
    ----------
    name : str
    lower, upper : float
        Its position limits.
    velocity : float
        Its velocity limit (0: none given).
    """

    name: str
    lower: float
    upper: float
    velocity: float


def finger_joint(urdf: str, name: str) -> FingerJoint:
    """The finger joint ``name`` of a URDF (a prismatic or revolute joint with limits).

    Parameters
    ----------
    urdf : str
        The URDF's XML.
    name : str
        The finger joint.

    Returns
    -------
    FingerJoint

    Raises
    ------
    DrgmmInputError
        The URDF has no such joint (one line naming its movable joints), or it is not a prismatic / revolute joint
        with lower < upper limits: no gripper.
    """
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise DrgmmInputError(f"the URDF is not XML ({exc}): no gripper") from None
    joints = {el.get("name"): el for el in root.iter("joint")}
    el = joints.get(name)
    if el is None:
        movable = [n for n, j in joints.items() if j.get("type") in ("prismatic", "revolute")]
        raise DrgmmInputError(f"robot {root.get('name', '?')!r} has no finger joint {name!r} (its prismatic and "
                              f"revolute joints: {', '.join(movable) or 'none'}): no gripper")
    limit = el.find("limit")
    if el.get("type") not in ("prismatic", "revolute") or limit is None:
        raise DrgmmInputError(f"finger joint {name!r} is a {el.get('type')} joint without limits; a gripper needs "
                              "a prismatic or revolute joint with <limit>")
    try:
        lower, upper = float(limit.get("lower", "0")), float(limit.get("upper", "0"))
        velocity = float(limit.get("velocity", "0"))
    except ValueError:
        raise DrgmmInputError(f"finger joint {name!r} has unreadable limits") from None
    if not lower < upper:
        raise DrgmmInputError(f"finger joint {name!r} needs lower < upper limits, got [{lower}, {upper}]")
    return FingerJoint(name, lower, upper, velocity)
