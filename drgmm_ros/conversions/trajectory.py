"""The arm's messages: ``trajectory_msgs/JointTrajectory`` <-> :class:`drgmm_core.robot.trajectory.Trajectory`,
``sensor_msgs/JointState`` <-> :class:`drgmm_core.robot.trajectory.JointState`, and
``control_msgs/action/FollowJointTrajectory`` (goal, feedback, result) and ``control_msgs/JointTolerance`` <->
:mod:`drgmm_core.robot.joint_trajectory`'s TrajectoryGoal, Feedback, Result and JointTolerance.

A goal's conversion does not judge it: the controller's rules do (``validate_goal``), each with its own reason and
error code.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time
from sensor_msgs.msg import JointState as JointStateMsg
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot import joint_trajectory as jt
from drgmm_core.robot.trajectory import JointState, Trajectory

from ..goal_status import TERMINAL, terminal_name
from .time import duration_from_msg, duration_to_msg, seconds_to_sec_nanosec, time_from_msg, time_to_msg

try:  # control_msgs: the Jazzy package on a full install, the venv's build of it otherwise (`make venv`)
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointTolerance as JointToleranceMsg
except ImportError:  # pragma: no cover - only the arm's nodes need it
    FollowJointTrajectory = JointToleranceMsg = None


def trajectory_to_msg(trajectory: Trajectory, stamp: Time | None = None, frame_id: str = "") -> JointTrajectory:
    """A :class:`drgmm_core.robot.trajectory.Trajectory` (or the policy's ``Action``, which has the same
    ``joint_names``, ``times`` (T,), ``positions`` and ``velocities`` (T, n)) as a JointTrajectory; the header
    stamp is zero unless given (a JointTrajectoryController starts a zero-stamped trajectory on receipt)."""
    Q = np.asarray(trajectory.positions, float)
    V = np.asarray(trajectory.velocities, float)
    t = np.asarray(trajectory.times, float).reshape(-1)
    names = list(trajectory.joint_names)
    if Q.ndim != 2 or Q.shape != (len(t), len(names)) or V.shape != Q.shape or len(t) < 2:
        raise DrgmmInputError(f"trajectory must be (T >= 2, {len(names)}), got {Q.shape} at {len(t)} times")
    msg = JointTrajectory()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.joint_names = names
    msg.points = [JointTrajectoryPoint(positions=Q[i].tolist(), velocities=V[i].tolist(),
                                       time_from_start=duration_to_msg(t[i])) for i in range(len(Q))]
    return msg


def trajectory_from_msg(msg: JointTrajectory) -> Trajectory:
    """The trajectory of a JointTrajectory (velocities zero where a point has none); DrgmmInputError on no points,
    ragged points or NaN/inf. Monotonic times are the executor's check, not a conversion's."""
    names = list(msg.joint_names)
    if not msg.points:
        raise DrgmmInputError("trajectory has no points")
    n = len(names)
    bad = [i for i, p in enumerate(msg.points) if len(p.positions) != n or len(p.velocities) not in (0, n)]
    if bad:  # checked before np.array, which would raise a numpy error on ragged rows
        raise DrgmmInputError(f"trajectory point {bad[0]} has {len(msg.points[bad[0]].positions)} positions / "
                              f"{len(msg.points[bad[0]].velocities)} velocities for {n} joint names")
    Q = np.array([p.positions for p in msg.points], float).reshape(len(msg.points), n)
    V = np.array([p.velocities if len(p.velocities) else np.zeros(n) for p in msg.points], float).reshape(Q.shape)
    t = np.array([duration_from_msg(p.time_from_start) for p in msg.points])
    return Trajectory(tuple(names), t, Q, V)


def joint_state_to_msg(state: JointState, frame_id: str = "") -> JointStateMsg:
    """``sensor_msgs/JointState`` of a :class:`~drgmm_core.robot.trajectory.JointState` (stamp in s; velocities
    empty when the state has none; no efforts)."""
    msg = JointStateMsg(name=[str(n) for n in state.names],
                        position=np.asarray(state.positions, float).reshape(-1).tolist())
    if state.velocities is not None:
        msg.velocity = np.asarray(state.velocities, float).reshape(-1).tolist()
    msg.header.stamp = time_to_msg(state.stamp)
    msg.header.frame_id = frame_id
    return msg


def joint_state_from_msg(msg: JointStateMsg) -> JointState:
    """The :class:`~drgmm_core.robot.trajectory.JointState` of a message: names (tuple), positions (m,), velocities
    (m,) or None when the message has none, stamp (s).

    Raises
    ------
    DrgmmInputError
        No names, a name twice, positions not one per name, velocities neither empty nor one per name, NaN/inf.
    """
    names = tuple(msg.name)
    q, v = np.asarray(msg.position, float), np.asarray(msg.velocity, float)
    if not names:
        raise DrgmmInputError("joint state names no joints")
    if len(set(names)) != len(names):
        raise DrgmmInputError("joint state names a joint twice")
    if q.size != len(names) or v.size not in (0, len(names)):
        raise DrgmmInputError(f"joint state has {q.size} positions and {v.size} velocities for {len(names)} names")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        raise DrgmmInputError("joint state has NaN or infinite positions or velocities")
    return JointState(names, q, v if v.size else None, time_from_msg(msg.header.stamp))


def trajectory_goal_to_msg(goal: jt.TrajectoryGoal, frame_id: str = "") -> JointTrajectory:
    """The ``trajectory_msgs/JointTrajectory`` of a goal (its tolerances aside): header stamp = ``goal.stamp`` (0 =
    start now), every point's fields as they are (empty fields stay empty)."""
    msg = JointTrajectory(joint_names=list(goal.joint_names))
    msg.header.stamp = time_to_msg(goal.stamp)
    msg.header.frame_id = frame_id
    msg.points = [JointTrajectoryPoint(positions=p.positions.tolist(), velocities=p.velocities.tolist(),
                                       accelerations=p.accelerations.tolist(), effort=p.effort.tolist(),
                                       time_from_start=duration_to_msg(p.time_from_start)) for p in goal.points]
    return msg


def trajectory_goal_from_msg(msg: JointTrajectory) -> jt.TrajectoryGoal:
    """A JointTrajectory (the controller's topic, or a goal's trajectory) as a
    :class:`~drgmm_core.robot.joint_trajectory.TrajectoryGoal` without tolerances, every field as sent (ragged or NaN
    included): the controller judges it. Never raises."""
    points = tuple(jt.TrajectoryPoint(duration_from_msg(p.time_from_start), p.positions, p.velocities,
                                      p.accelerations, p.effort) for p in msg.points)
    return jt.TrajectoryGoal(tuple(msg.joint_names), points, time_from_msg(msg.header.stamp))


def joint_tolerance_to_msg(tol: jt.JointTolerance):
    """``control_msgs/JointTolerance`` of a :class:`~drgmm_core.robot.joint_trajectory.JointTolerance`."""
    return JointToleranceMsg(name=tol.name, position=float(tol.position), velocity=float(tol.velocity),
                             acceleration=float(tol.acceleration))


def joint_tolerance_from_msg(msg) -> jt.JointTolerance:
    """The :class:`~drgmm_core.robot.joint_trajectory.JointTolerance` of a message (values as sent: the controller
    resolves them)."""
    return jt.JointTolerance(msg.name, float(msg.position), float(msg.velocity), float(msg.acceleration))


def fjt_goal_to_msg(goal: jt.TrajectoryGoal, frame_id: str = ""):
    """``FollowJointTrajectory.Goal`` of a :class:`~drgmm_core.robot.joint_trajectory.TrajectoryGoal`: the trajectory
    (:func:`trajectory_goal_to_msg`), path / goal tolerances, goal_time_tolerance (s; -1 = wait without limit, sent
    as -1 s as the controller reads it). Build the goal with ``TrajectoryGoal.from_arrays(names, times, positions,
    velocities, accelerations)``."""
    msg = FollowJointTrajectory.Goal(trajectory=trajectory_goal_to_msg(goal, frame_id))
    msg.path_tolerance = [joint_tolerance_to_msg(t) for t in goal.path_tolerance]
    msg.goal_tolerance = [joint_tolerance_to_msg(t) for t in goal.goal_tolerance]
    sec, nanosec = seconds_to_sec_nanosec(goal.goal_time_tolerance)
    msg.goal_time_tolerance = Duration(sec=sec, nanosec=nanosec)
    return msg


def fjt_goal_from_msg(msg) -> jt.TrajectoryGoal:
    """The :class:`~drgmm_core.robot.joint_trajectory.TrajectoryGoal` of a ``FollowJointTrajectory.Goal`` (the inverse
    of :func:`fjt_goal_to_msg`; the multi-DOF trajectory and the component tolerances, which Jazzy's
    joint_trajectory_controller does not use, are ignored). Never raises: the controller judges the goal."""
    from dataclasses import replace

    return replace(trajectory_goal_from_msg(msg.trajectory),
                   path_tolerance=tuple(joint_tolerance_from_msg(t) for t in msg.path_tolerance),
                   goal_tolerance=tuple(joint_tolerance_from_msg(t) for t in msg.goal_tolerance),
                   goal_time_tolerance=duration_from_msg(msg.goal_time_tolerance))


def _sample_to_point(sample: jt.JointSample, time_from_start: float) -> JointTrajectoryPoint:
    return JointTrajectoryPoint(positions=sample.positions.tolist(), velocities=sample.velocities.tolist(),
                                accelerations=sample.accelerations.tolist(),
                                time_from_start=duration_to_msg(time_from_start))


def _point_to_sample(p: JointTrajectoryPoint) -> jt.JointSample:
    q = np.asarray(p.positions, float)

    def full(values) -> np.ndarray:
        a = np.asarray(values, float)
        return a if a.size else np.zeros_like(q)
    return jt.JointSample(q, full(p.velocities), full(p.accelerations))


def fjt_feedback_to_msg(feedback: jt.Feedback, stamp: Time | None = None):
    """``FollowJointTrajectory.Feedback`` of a :class:`~drgmm_core.robot.joint_trajectory.Feedback`: header stamp
    ``stamp`` (default ``feedback.time``), joint names, desired / actual / error points with ``time_from_start`` = the
    trajectory time."""
    t = feedback.time_from_start
    msg = FollowJointTrajectory.Feedback(joint_names=list(feedback.joint_names),
                                         desired=_sample_to_point(feedback.desired, t),
                                         actual=_sample_to_point(feedback.actual, t),
                                         error=_sample_to_point(feedback.error, t))
    msg.header.stamp = stamp if stamp is not None else time_to_msg(feedback.time)
    return msg


def fjt_feedback_from_msg(msg) -> jt.Feedback:
    """The :class:`~drgmm_core.robot.joint_trajectory.Feedback` of a message (time = header stamp (s), time_from_start =
    the desired point's; missing velocities / accelerations read as 0). DrgmmInputError when a point's positions are not
    one per joint name."""
    names = tuple(msg.joint_names)
    for label in ("desired", "actual", "error"):
        if len(getattr(msg, label).positions) != len(names):
            raise DrgmmInputError(f"feedback {label} has {len(getattr(msg, label).positions)} positions for "
                                  f"{len(names)} joints")
    return jt.Feedback(time_from_msg(msg.header.stamp), names, _point_to_sample(msg.desired),
                       _point_to_sample(msg.actual), _point_to_sample(msg.error),
                       duration_from_msg(msg.desired.time_from_start))


def fjt_result_to_msg(result: jt.Result):
    """``FollowJointTrajectory.Result`` (error_code, error_string) of a
    :class:`~drgmm_core.robot.joint_trajectory.Result`; its ``status`` is the goal's terminal state
    (:data:`drgmm_ros.goal_status.TERMINAL`), set on the goal handle, not in the message."""
    return FollowJointTrajectory.Result(error_code=int(result.error_code), error_string=str(result.error_string))


def fjt_result_from_msg(msg, status: int | str) -> jt.Result:
    """The :class:`~drgmm_core.robot.joint_trajectory.Result` of a result message and the goal's terminal status (an
    ``action_msgs/GoalStatus`` code, as ``get_result_async`` answers it, or a
    :data:`drgmm_ros.goal_status.TERMINAL` name); ``time`` is not carried by the message (0). DrgmmInputError on a
    status that is not terminal."""
    name = terminal_name(status)
    if name is None:
        raise DrgmmInputError(f"goal status {status!r} is not a terminal one ({', '.join(TERMINAL)})")
    return jt.Result(name, int(msg.error_code), str(msg.error_string), 0.0)
