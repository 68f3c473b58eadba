"""The gripper's action: ``control_msgs/action/GripperCommand`` (goal, result) <-> :mod:`drgmm_core.robot.gripper`'s
GripperGoal and GripperResult.

A goal's conversion does not judge it: the controller accepts every goal (its rules, :mod:`drgmm_core.sim.gripper`).
"""

from __future__ import annotations

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.gripper import GripperGoal, GripperResult

from ..goal_status import TERMINAL, terminal_name

try:  # control_msgs: the Jazzy package on a full install, the venv's build of it otherwise (`make venv`)
    from control_msgs.action import GripperCommand
except ImportError:  # pragma: no cover - only the gripper's nodes need it
    GripperCommand = None


def gripper_goal_to_msg(goal: GripperGoal):
    """``GripperCommand.Goal`` of a :class:`~drgmm_core.robot.gripper.GripperGoal`."""
    msg = GripperCommand.Goal()
    msg.command.position, msg.command.max_effort = float(goal.position), float(goal.max_effort)
    return msg


def gripper_goal_from_msg(msg) -> GripperGoal:
    """The :class:`~drgmm_core.robot.gripper.GripperGoal` of a ``GripperCommand.Goal`` (never raises: a NaN
    position is the controller's to handle)."""
    return GripperGoal(float(msg.command.position), float(msg.command.max_effort))


def gripper_result_to_msg(result: GripperResult):
    """``GripperCommand.Result`` of a :class:`~drgmm_core.robot.gripper.GripperResult`; its ``status`` is the goal's
    terminal state, set on the goal handle, not in the message."""
    return GripperCommand.Result(position=float(result.position), effort=float(result.effort),
                                 stalled=bool(result.stalled), reached_goal=bool(result.reached_goal))


def gripper_result_from_msg(msg, status: int | str) -> GripperResult:
    """The :class:`~drgmm_core.robot.gripper.GripperResult` of a result message and the goal's terminal status (an
    ``action_msgs/GoalStatus`` code or a :data:`drgmm_ros.goal_status.TERMINAL` name); ``time`` is not carried
    (0). DrgmmInputError on a status that is not terminal."""
    name = terminal_name(status)
    if name is None:
        raise DrgmmInputError(f"goal status {status!r} is not a terminal one ({', '.join(TERMINAL)})")
    return GripperResult(name, float(msg.position), float(msg.effort), bool(msg.stalled), bool(msg.reached_goal))
