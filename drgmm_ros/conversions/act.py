"""The policy's ``drgmm_interfaces/action/Act`` (goal, result, feedback) <-> :mod:`drgmm_core.robot.acting`'s
ActGoal, ActResult and ActFeedback."""

from __future__ import annotations

from trajectory_msgs.msg import JointTrajectory

from drgmm_core.errors import DrgmmInputError

from .context import context_from_msg, context_to_msg
from .interfaces import Act, require_interfaces
from .trajectory import trajectory_from_msg, trajectory_to_msg


def act_goal_to_msg(goal) -> "Act.Goal":
    """``drgmm_interfaces/action/Act`` goal of a :class:`drgmm_core.robot.acting.ActGoal` (context, mode,
    execute)."""
    require_interfaces()
    return Act.Goal(context=context_to_msg(goal.context), mode=str(goal.mode), execute=bool(goal.execute))


def act_goal_from_msg(msg):
    """The :class:`drgmm_core.robot.acting.ActGoal` of a goal message; the context is converted, not checked (the
    policy answers a bad one with a no-action reason), and so is the mode (``bad_goal``)."""
    from drgmm_core.robot.acting import ActGoal

    return ActGoal(context_from_msg(msg.context, check=False), str(msg.mode), bool(msg.execute))


def act_result_to_msg(result, trajectory_msg: JointTrajectory | None = None, feedback_count: int = 0) -> "Act.Result":
    """The Act result of a :class:`drgmm_core.robot.acting.ActResult`; ``trajectory_msg``: its trajectory already
    converted (what was sent to the arm), used instead of converting ``result.trajectory`` (empty when None);
    ``feedback_count``: the feedback messages published for the goal before it (a transport detail, not the
    core's)."""
    require_interfaces()
    msg = Act.Result(acted=bool(result.acted), reason=str(result.reason), message=str(result.message),
                     rollout_id=str(result.rollout_id), component=int(result.component),
                     controller_error_code=int(result.controller_error_code),
                     controller_error_string=str(result.controller_error_string),
                     feedback_count=int(feedback_count))
    if trajectory_msg is not None:
        msg.trajectory = trajectory_msg
    elif result.trajectory is not None:
        msg.trajectory = trajectory_to_msg(result.trajectory)
    return msg


def act_result_from_msg(msg):
    """The :class:`drgmm_core.robot.acting.ActResult` of a result message (``trajectory`` a
    :class:`~drgmm_core.robot.trajectory.Trajectory`, None without points); DrgmmInputError on a malformed
    trajectory."""
    from drgmm_core.robot.acting import ActResult

    traj = trajectory_from_msg(msg.trajectory) if msg.trajectory.points else None
    return ActResult(bool(msg.acted), str(msg.reason), str(msg.message), str(msg.rollout_id), int(msg.component),
                     traj, int(msg.controller_error_code), str(msg.controller_error_string))


def act_feedback_to_msg(feedback, sequence: int = 0) -> "Act.Feedback":
    """The Act feedback of a :class:`drgmm_core.robot.acting.ActFeedback` (stage, progress 0..1), numbered
    ``sequence`` (1, 2, ... per goal; the result's ``feedback_count`` is the last one)."""
    require_interfaces()
    return Act.Feedback(stage=str(feedback.stage), progress=float(feedback.progress), sequence=int(sequence))


def act_feedback_from_msg(msg):
    """The :class:`drgmm_core.robot.acting.ActFeedback` of a feedback message; DrgmmInputError on an unknown stage
    or a progress outside 0..1."""
    from drgmm_core.robot.acting import STAGES, ActFeedback

    if msg.stage not in STAGES or not 0.0 <= msg.progress <= 1.0:
        raise DrgmmInputError(f"Act feedback stage {msg.stage!r} / progress {msg.progress!r} is not one of "
                              f"{list(STAGES)} / within 0..1")
    return ActFeedback(str(msg.stage), float(msg.progress))
