"""Message conversions, one place, symmetric ``*_to_msg`` / ``*_from_msg`` pairs. No node logic here.

The project's records travel as the core's dataclasses: ``context_to_msg(Context)`` / ``context_from_msg(msg) ->
Context`` (:mod:`drgmm_core.robot.context`), ``trajectory_to_msg(Trajectory)`` / ``trajectory_from_msg(msg) ->
Trajectory`` (:mod:`drgmm_core.robot.trajectory`; the policy's ``Action`` converts like a Trajectory),
``rollout_to_msg(Rollout)`` / ``rollout_from_msg(msg) -> Rollout``, ``reward_to_msg(Reward)`` / ``reward_from_msg(msg)
-> Reward`` (its terms: ``reward_term_to_msg`` / ``reward_term_from_msg``, :mod:`drgmm_core.model.credit`),
``model_update_to_msg(UpdateResult)`` / ``model_update_from_msg(msg) -> UpdateResult``
(:mod:`drgmm_core.robot.learner`). Times: :func:`seconds_to_sec_nanosec` is the one split of
seconds into (sec, nanosec) of ``Duration`` and ``Time``.

Every ``*_from_msg`` validates what it reads and raises :class:`drgmm_core.errors.DrgmmInputError` with one clear
line, so a node can log it and go on.

Contexts (``drgmm_interfaces/Context`` on ``drgmm/context`` and ``sim/context_truth``): ``values``, ``names`` (empty
= the model's order, as ``ros2 topic pub drgmm/context drgmm_interfaces/msg/Context "{values: [...]}"`` sends), the
header's stamp (when it was observed) and frame_id (the frame of its positions).
"""

from __future__ import annotations

import array
import math
from pathlib import Path
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion, TransformStamped
from sensor_msgs.msg import CameraInfo, Image
from sensor_msgs.msg import JointState as JointStateMsg
from std_msgs.msg import Empty, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from drgmm_core.errors import DrgmmInputError
from drgmm_core.model.credit import RewardTerm
from drgmm_core.robot import context as ctxcore
from drgmm_core.robot import learner as core
from drgmm_core.robot.trajectory import JointState, Trajectory
from drgmm_core.sim import arm
from drgmm_core.sim.camera import SIM_BASE_FRAME, SIM_CAMERA_FRAME
from drgmm_core.robot.vision import Camera

try:  # the project's own interfaces (built into the venv by `make venv`, or by colcon on a full install)
    from drgmm_interfaces.msg import Context, ModelUpdate, Reward, Rollout
    from drgmm_interfaces.msg import RewardTerm as RewardTermMsg
except ImportError:  # pragma: no cover - only the nodes that need them fail, with a clear message
    Context = ModelUpdate = Reward = Rollout = RewardTermMsg = None

try:  # control_msgs: the Jazzy package on a full install, the venv's build of it otherwise (`make venv`)
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointTolerance as JointToleranceMsg
except ImportError:  # pragma: no cover - only the arm's nodes need it
    FollowJointTrajectory = JointToleranceMsg = None

try:  # tf2_msgs: the Jazzy package on a full install, the venv's build of it otherwise (`make venv`)
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - only TF needs it
    TFMessage = None

TF2_MSGS_MISSING = "tf2_msgs is not installed: run `make venv` (or install ros-jazzy-tf2-msgs)"

try:  # the policy's Act action (drgmm_interfaces, as the messages above)
    from drgmm_interfaces.action import Act
except ImportError:  # pragma: no cover - only policy_node and `drgmm act` need it
    Act = None

INTERFACES_MISSING = "drgmm_interfaces is not built: run `make venv` (or colcon build on a full install)"


def interfaces_available() -> bool:
    """Whether the project's messages (Context, Rollout, Reward, ModelUpdate) can be imported."""
    return Rollout is not None


def require_interfaces() -> None:
    """Raise ImportError (one line saying what to run) when the project's messages are not built."""
    if Rollout is None:
        raise ImportError(INTERFACES_MISSING)


# ------------------------------------------------------------------ time
def seconds_to_sec_nanosec(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) with 0 <= nanosec < 1e9 of ``seconds`` rounded to the nearest nanosecond (a fraction that
    rounds up to a whole second carries into ``sec``: 0.9999999999999999 s -> (1, 0)). The whole seconds are split
    off first (exactly), so a stamp since the epoch keeps its fraction: 1.7e9 s x 1e9 would round to 256 ns."""
    whole = math.floor(float(seconds))
    carry, nanosec = divmod(int(round((float(seconds) - whole) * 1e9)), 1_000_000_000)
    return int(whole) + carry, int(nanosec)


def duration_to_msg(seconds: float) -> Duration:
    sec, nanosec = seconds_to_sec_nanosec(seconds)
    return Duration(sec=sec, nanosec=nanosec)


def duration_from_msg(msg: Duration) -> float:
    return float(msg.sec) + 1e-9 * float(msg.nanosec)


def time_to_msg(seconds: float) -> Time:
    sec, nanosec = seconds_to_sec_nanosec(seconds)
    return Time(sec=sec, nanosec=nanosec)


def time_from_msg(msg: Time) -> float:
    return float(msg.sec) + 1e-9 * float(msg.nanosec)


# ------------------------------------------------------------------ context
def context_to_msg(context, names: Sequence[str] = (), stamp: Time | None = None, frame_id: str | None = None):
    """A context as a ``drgmm_interfaces/Context`` (not validated: a receiver's checks see what was sent).

    Parameters
    ----------
    context : drgmm_core.robot.context.Context or array-like (n,)
        The context, or its values.
    names : sequence of str
        With values only: their names (empty = the model's order).
    stamp : builtin_interfaces/Time, optional
        The header stamp (e.g. the camera image's, exactly); default: the Context's ``stamp`` (zero when it has
        none, or for bare values).
    frame_id : str, optional
        The header frame_id; default: the Context's ``frame_id`` ("" for bare values).

    Returns
    -------
    drgmm_interfaces/Context
    """
    require_interfaces()
    c = context if isinstance(context, ctxcore.Context) else ctxcore.Context(context, tuple(names))
    msg = Context(names=list(c.names), values=c.values.tolist())
    if stamp is not None:
        msg.header.stamp = stamp
    elif c.stamp:
        msg.header.stamp = time_to_msg(c.stamp)
    msg.header.frame_id = c.frame_id if frame_id is None else frame_id
    return msg


def context_from_msg(msg, expected_names: Sequence[str] | None = None, check: bool = True) -> ctxcore.Context:
    """The :class:`drgmm_core.robot.context.Context` of a message: values (n,), names, stamp (s), frame_id.

    Parameters
    ----------
    msg : drgmm_interfaces/Context
    expected_names : sequence of str, optional
        The receiver's context names: the values must match them (by name when the message names them; reordered
        to this order), :meth:`~drgmm_core.robot.context.Context.checked`.
    check : bool
        False: the conversion only, nothing checked (the policy checks the values itself, to answer with a
        no-action reason code).

    Returns
    -------
    drgmm_core.robot.context.Context

    Raises
    ------
    DrgmmInputError
        With ``check``: an empty context, NaN/inf, names not one per value, or not the expected ones.
    """
    c = ctxcore.Context(np.asarray(msg.values, float), tuple(msg.names), time_from_msg(msg.header.stamp),
                        msg.header.frame_id)
    return c.checked(expected_names) if check else c


# ------------------------------------------------------------------ trajectories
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


# ------------------------------------------------------------------ the arm: joint states, FollowJointTrajectory
# sensor_msgs/JointState <-> drgmm_core.robot.trajectory.JointState; control_msgs/action/FollowJointTrajectory
# (goal, feedback, result) and control_msgs/JointTolerance <-> drgmm_core.sim.arm's TrajectoryGoal, Feedback, Result,
# JointTolerance. A goal's conversion does not judge it: the controller's rules do
# (drgmm_core.sim.arm.validate_goal), each with its own reason and error code.

#: action_msgs/GoalStatus codes of the terminal states a FollowJointTrajectory goal ends in (Result.status names)
GOAL_STATUS = {"succeeded": 4, "canceled": 5, "aborted": 6}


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


def trajectory_goal_to_msg(goal: arm.TrajectoryGoal, frame_id: str = "") -> JointTrajectory:
    """The ``trajectory_msgs/JointTrajectory`` of a goal (its tolerances aside): header stamp = ``goal.stamp`` (0 =
    start now), every point's fields as they are (empty fields stay empty)."""
    msg = JointTrajectory(joint_names=list(goal.joint_names))
    msg.header.stamp = time_to_msg(goal.stamp)
    msg.header.frame_id = frame_id
    msg.points = [JointTrajectoryPoint(positions=p.positions.tolist(), velocities=p.velocities.tolist(),
                                       accelerations=p.accelerations.tolist(), effort=p.effort.tolist(),
                                       time_from_start=duration_to_msg(p.time_from_start)) for p in goal.points]
    return msg


def trajectory_goal_from_msg(msg: JointTrajectory) -> arm.TrajectoryGoal:
    """A JointTrajectory (the controller's topic, or a goal's trajectory) as a
    :class:`~drgmm_core.sim.arm.TrajectoryGoal` without tolerances, every field as sent (ragged or NaN included):
    the controller's :func:`~drgmm_core.sim.arm.validate_goal` judges it. Never raises."""
    points = tuple(arm.TrajectoryPoint(duration_from_msg(p.time_from_start), p.positions, p.velocities,
                                       p.accelerations, p.effort) for p in msg.points)
    return arm.TrajectoryGoal(tuple(msg.joint_names), points, time_from_msg(msg.header.stamp))


def joint_tolerance_to_msg(tol: arm.JointTolerance):
    """``control_msgs/JointTolerance`` of a :class:`~drgmm_core.sim.arm.JointTolerance`."""
    return JointToleranceMsg(name=tol.name, position=float(tol.position), velocity=float(tol.velocity),
                             acceleration=float(tol.acceleration))


def joint_tolerance_from_msg(msg) -> arm.JointTolerance:
    """The :class:`~drgmm_core.sim.arm.JointTolerance` of a message (values as sent: the controller resolves them)."""
    return arm.JointTolerance(msg.name, float(msg.position), float(msg.velocity), float(msg.acceleration))


def fjt_goal_to_msg(goal: arm.TrajectoryGoal, frame_id: str = ""):
    """``FollowJointTrajectory.Goal`` of a :class:`~drgmm_core.sim.arm.TrajectoryGoal`: the trajectory
    (:func:`trajectory_goal_to_msg`), path / goal tolerances, goal_time_tolerance (s; -1 = wait without limit, sent
    as -1 s as the controller reads it). Build the goal with ``TrajectoryGoal.from_arrays(names, times, positions,
    velocities, accelerations)``."""
    msg = FollowJointTrajectory.Goal(trajectory=trajectory_goal_to_msg(goal, frame_id))
    msg.path_tolerance = [joint_tolerance_to_msg(t) for t in goal.path_tolerance]
    msg.goal_tolerance = [joint_tolerance_to_msg(t) for t in goal.goal_tolerance]
    sec, nanosec = seconds_to_sec_nanosec(goal.goal_time_tolerance)
    msg.goal_time_tolerance = Duration(sec=sec, nanosec=nanosec)
    return msg


def fjt_goal_from_msg(msg) -> arm.TrajectoryGoal:
    """The :class:`~drgmm_core.sim.arm.TrajectoryGoal` of a ``FollowJointTrajectory.Goal`` (the inverse of
    :func:`fjt_goal_to_msg`; the multi-DOF trajectory and the component tolerances, which Jazzy's
    joint_trajectory_controller does not use, are ignored). Never raises: the controller judges the goal."""
    from dataclasses import replace

    return replace(trajectory_goal_from_msg(msg.trajectory),
                   path_tolerance=tuple(joint_tolerance_from_msg(t) for t in msg.path_tolerance),
                   goal_tolerance=tuple(joint_tolerance_from_msg(t) for t in msg.goal_tolerance),
                   goal_time_tolerance=duration_from_msg(msg.goal_time_tolerance))


def _sample_to_point(sample: arm.JointSample, time_from_start: float) -> JointTrajectoryPoint:
    return JointTrajectoryPoint(positions=sample.positions.tolist(), velocities=sample.velocities.tolist(),
                                accelerations=sample.accelerations.tolist(),
                                time_from_start=duration_to_msg(time_from_start))


def _point_to_sample(p: JointTrajectoryPoint) -> arm.JointSample:
    q = np.asarray(p.positions, float)

    def full(values) -> np.ndarray:
        a = np.asarray(values, float)
        return a if a.size else np.zeros_like(q)
    return arm.JointSample(q, full(p.velocities), full(p.accelerations))


def fjt_feedback_to_msg(feedback: arm.Feedback, stamp: Time | None = None):
    """``FollowJointTrajectory.Feedback`` of a :class:`~drgmm_core.sim.arm.Feedback`: header stamp ``stamp`` (default
    ``feedback.time``), joint names, desired / actual / error points with ``time_from_start`` = the trajectory time."""
    t = feedback.time_from_start
    msg = FollowJointTrajectory.Feedback(joint_names=list(feedback.joint_names),
                                         desired=_sample_to_point(feedback.desired, t),
                                         actual=_sample_to_point(feedback.actual, t),
                                         error=_sample_to_point(feedback.error, t))
    msg.header.stamp = stamp if stamp is not None else time_to_msg(feedback.time)
    return msg


def fjt_feedback_from_msg(msg) -> arm.Feedback:
    """The :class:`~drgmm_core.sim.arm.Feedback` of a message (time = header stamp (s), time_from_start = the desired
    point's; missing velocities / accelerations read as 0). DrgmmInputError when a point's positions are not one per
    joint name."""
    names = tuple(msg.joint_names)
    for label in ("desired", "actual", "error"):
        if len(getattr(msg, label).positions) != len(names):
            raise DrgmmInputError(f"feedback {label} has {len(getattr(msg, label).positions)} positions for "
                                  f"{len(names)} joints")
    return arm.Feedback(time_from_msg(msg.header.stamp), names, _point_to_sample(msg.desired),
                        _point_to_sample(msg.actual), _point_to_sample(msg.error),
                        duration_from_msg(msg.desired.time_from_start))


def fjt_result_to_msg(result: arm.Result):
    """``FollowJointTrajectory.Result`` (error_code, error_string) of a :class:`~drgmm_core.sim.arm.Result`; its
    ``status`` is the goal's terminal state (``GOAL_STATUS``), set on the goal handle, not in the message."""
    return FollowJointTrajectory.Result(error_code=int(result.error_code), error_string=str(result.error_string))


def fjt_result_from_msg(msg, status: int | str) -> arm.Result:
    """The :class:`~drgmm_core.sim.arm.Result` of a result message and the goal's terminal status (an
    ``action_msgs/GoalStatus`` code, as ``get_result_async`` answers it, or a :data:`GOAL_STATUS` name); ``time`` is
    not carried by the message (0). DrgmmInputError on a status that is not terminal."""
    names = {v: k for k, v in GOAL_STATUS.items()}
    name = status if status in GOAL_STATUS else names.get(status)
    if name is None:
        raise DrgmmInputError(f"goal status {status!r} is not a terminal one ({', '.join(GOAL_STATUS)})")
    return arm.Result(name, int(msg.error_code), str(msg.error_string), 0.0)


def tool_path_to_msg(transforms: np.ndarray, frame_id: str, stamp: Time | None = None):
    """A planned tool path as a ``nav_msgs/Path`` (what RViz draws): one ``PoseStamped`` per 4x4 pose of the tool in
    ``frame_id`` (the robot's root), every header stamped ``stamp`` (default zero: the latest transforms)."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg

    msg = PathMsg()
    msg.header.frame_id = str(frame_id)
    if stamp is not None:
        msg.header.stamp = stamp
    for T in np.asarray(transforms, float).reshape(-1, 4, 4):
        p = PoseStamped(pose=pose_to_msg(T))
        p.header = msg.header
        msg.poses.append(p)
    return msg


def tool_path_from_msg(msg) -> tuple[np.ndarray, str]:
    """(the 4x4 poses (T, 4, 4), frame_id) of a ``nav_msgs/Path`` (the inverse of :func:`tool_path_to_msg`)."""
    return np.array([pose_from_msg(p.pose) for p in msg.poses]).reshape(-1, 4, 4), str(msg.header.frame_id)


# ------------------------------------------------------------------ rollouts, rewards, model updates
def rollout_to_msg(rollout: core.Rollout, stamp: Time | None = None,
                   trajectory_msg: JointTrajectory | None = None):
    """A :class:`drgmm_core.robot.learner.Rollout` (with its trajectory, when it has one) as a
    ``drgmm_interfaces/Rollout``; ``stamp``: the header stamp (default: the Rollout's ``stamp``; frame_id stays
    empty); ``trajectory_msg``: the trajectory already converted (the policy sends the same message to the arm),
    used instead of converting ``rollout.trajectory`` again."""
    require_interfaces()
    msg = Rollout()
    msg.id = rollout.id
    _stamp_header(msg.header, stamp, rollout.stamp)
    msg.context = np.asarray(rollout.context, float).tolist()
    msg.context_names = list(rollout.context_names)
    msg.component = int(rollout.component)
    msg.weights = np.asarray(rollout.responsibilities, float).tolist()
    msg.latent = np.asarray(rollout.latent, float).tolist()
    if trajectory_msg is not None:
        msg.trajectory = trajectory_msg
    elif rollout.trajectory is not None:
        msg.trajectory = trajectory_to_msg(rollout.trajectory)
    msg.model_version = int(rollout.model_version)
    n_motion = len(np.asarray(rollout.motion_times).reshape(-1))
    if n_motion:  # the motion is the trajectory's tail
        n_points = len(msg.trajectory.points)
        if n_motion > n_points:
            raise DrgmmInputError(f"rollout {rollout.id}: {n_motion} motion times for {n_points} trajectory points")
        msg.motion_start = n_points - n_motion
    return msg


def rollout_from_msg(msg) -> core.Rollout:
    """The Rollout of a message: id, context (n_s,), context_names, component, weights (K,), latent (M,),
    model_version, the trajectory (None when the message carries no points), the motion times (the times of the
    trajectory's points from ``motion_start`` on; empty without a trajectory) and the header stamp (s).
    DrgmmInputError on an empty id, an empty context or latent, NaN/inf, a malformed trajectory or a motion start
    past its end; the model-specific checks are :meth:`drgmm_core.robot.learner.Learner.check_rollout`'s."""
    if not msg.id:
        raise DrgmmInputError("rollout without an id")
    ctx = np.asarray(msg.context, float)
    lat = np.asarray(msg.latent, float)
    w = np.asarray(msg.weights, float)
    if ctx.size == 0 or lat.size == 0:
        raise DrgmmInputError(f"rollout {msg.id}: empty context or latent")
    if not (np.all(np.isfinite(ctx)) and np.all(np.isfinite(lat)) and np.all(np.isfinite(w))):
        raise DrgmmInputError(f"rollout {msg.id}: NaN or infinite values")
    try:
        traj = trajectory_from_msg(msg.trajectory) if msg.trajectory.points else None
    except DrgmmInputError as exc:
        raise DrgmmInputError(f"rollout {msg.id}: {exc}") from None
    start = int(msg.motion_start)
    if traj is not None and start >= len(traj.times):
        raise DrgmmInputError(f"rollout {msg.id}: motion start {start} past the trajectory's {len(traj.times)} "
                              "points")
    times = np.zeros(0) if traj is None else np.asarray(traj.times[start:], float)
    return core.Rollout(msg.id, ctx, lat, int(msg.component), int(msg.model_version),
                        tuple(msg.context_names), w, traj, times, time_from_msg(msg.header.stamp))


def reward_term_to_msg(term: RewardTerm):
    """A :class:`drgmm_core.model.credit.RewardTerm` as a ``drgmm_interfaces/RewardTerm``."""
    require_interfaces()
    return RewardTermMsg(name=term.name, value=float(term.value), start=float(term.start), end=float(term.end),
                         feature=term.feature)


def reward_term_from_msg(msg) -> RewardTerm:
    """The RewardTerm of a message; DrgmmInputError (its checks) on a bad one."""
    return RewardTerm(str(msg.name), float(msg.value), float(msg.start), float(msg.end), str(msg.feature))


def reward_to_msg(reward: core.Reward, stamp: Time | None = None):
    """A :class:`drgmm_core.robot.learner.Reward` (and its terms) as a ``drgmm_interfaces/Reward``; ``stamp``: the
    header stamp (default: the Reward's ``stamp``; frame_id stays empty)."""
    require_interfaces()
    msg = Reward(rollout_id=reward.rollout_id, reward=float(reward.reward),
                 terms=[reward_term_to_msg(t) for t in reward.terms])
    _stamp_header(msg.header, stamp, reward.stamp)
    return msg


def reward_from_msg(msg) -> core.Reward:
    """(rollout_id, reward, terms, stamp) of a Reward message, or of a SubmitReward request (no header: stamp 0);
    DrgmmInputError on an empty id, a non-finite reward or bad terms (the learner checks that they sum to the
    reward)."""
    if not msg.rollout_id:
        raise DrgmmInputError("reward without a rollout id")
    if not np.isfinite(msg.reward):
        raise DrgmmInputError(f"reward for {msg.rollout_id} is not finite")
    try:
        terms = tuple(reward_term_from_msg(t) for t in msg.terms)
    except DrgmmInputError as exc:
        raise DrgmmInputError(f"reward for {msg.rollout_id}: {exc}") from None
    header = getattr(msg, "header", None)
    return core.Reward(msg.rollout_id, float(msg.reward), terms, 0.0 if header is None else time_from_msg(header.stamp))


def model_update_to_msg(update: core.UpdateResult, stamp: Time | None = None):
    """A model version (:class:`drgmm_core.robot.learner.UpdateResult`) as a ``drgmm_interfaces/ModelUpdate``: its
    path (a hint), sha256, size and the file's bytes when the UpdateResult has them; ``stamp``: the header stamp
    (default: the UpdateResult's ``stamp``). A non-finite mean reward is sent as 0."""
    require_interfaces()
    mean = float(update.mean_reward)
    msg = ModelUpdate(version=int(update.version), path=str(update.path or ""), n_rollouts=int(update.n_rollouts),
                      mean_reward=mean if np.isfinite(mean) else 0.0, sha256=str(update.sha256),
                      size=int(update.size or len(update.data)))
    if update.data:
        msg.data = array.array("B", update.data)
    _stamp_header(msg.header, stamp, update.stamp)
    return msg


def model_update_from_msg(msg) -> core.UpdateResult:
    """The announced version, path, n_rollouts, mean_reward, sha256, size, the file's bytes and the header stamp
    (``model`` None); DrgmmInputError (one line) on an announcement with neither a path nor bytes, a sha256 that is
    not 64 hex digits, or bytes without a sha256 or of another size than announced
    (:func:`drgmm_core.robot.model_transfer.check_announcement`; the checksum itself is checked where the bytes
    are used, :func:`~drgmm_core.robot.model_transfer.place_model`)."""
    from drgmm_core.robot.model_transfer import check_announcement

    update = core.UpdateResult(int(msg.version), Path(msg.path) if msg.path else None, int(msg.n_rollouts),
                               float(msg.mean_reward), None, str(msg.sha256), int(msg.size), bytes(msg.data),
                               time_from_msg(msg.header.stamp))
    check_announcement(update)
    return update


def _stamp_header(header, stamp: Time | None, seconds: float) -> None:
    """Fill a message header's stamp: ``stamp`` when given, else ``seconds`` (s) when not 0."""
    if stamp is not None:
        header.stamp = stamp
    elif seconds:
        header.stamp = time_to_msg(seconds)


#: kinds of records the learner acknowledges on ``~/ack`` (``/learner_node/ack``)
ACK_KINDS = ("rollout", "reward")


def learner_ack_to_msg(kind: str, record_id: str) -> String:
    """``std_msgs/String`` "<kind> <id>": the learner journaled (fsync) the rollout / the reward of that id."""
    if kind not in ACK_KINDS:
        raise DrgmmInputError(f"ack kind must be one of {ACK_KINDS}, got {kind!r}")
    if not record_id:
        raise DrgmmInputError("ack without an id")
    return String(data=f"{kind} {record_id}")


def learner_ack_from_msg(msg: String) -> tuple[str, str]:
    """(kind, id) of a learner acknowledgement."""
    kind, _, record_id = msg.data.partition(" ")
    if kind not in ACK_KINDS or not record_id:
        raise DrgmmInputError(f"not a learner ack: {msg.data!r}")
    return kind, record_id


def empty_to_msg() -> Empty:
    """``std_msgs/Empty`` (an event without data, e.g. ``sim/next_episode``)."""
    return Empty()


def empty_from_msg(msg: Empty) -> None:
    if not isinstance(msg, Empty):
        raise DrgmmInputError(f"expected std_msgs/Empty, got {type(msg).__name__}")
    return None


# ------------------------------------------------------------------ images and cameras
_CHANNELS = {"mono8": (1, np.uint8), "8UC1": (1, np.uint8), "rgb8": (3, np.uint8), "bgr8": (3, np.uint8),
             "rgba8": (4, np.uint8), "bgra8": (4, np.uint8), "mono16": (1, np.uint16), "16UC1": (1, np.uint16)}


def image_to_msg(img: np.ndarray, encoding: str = "mono8", stamp: Time | None = None,
                 frame_id: str = SIM_CAMERA_FRAME) -> Image:
    """A ``sensor_msgs/Image`` of an array in ``encoding``; ``frame_id`` the camera's optical frame (default the
    simulated camera's, which camera_sim_node puts on TF)."""
    img = np.ascontiguousarray(img)
    ch, dt = _CHANNELS[encoding]
    if img.dtype != dt or (img.ndim == 2 and ch != 1) or (img.ndim == 3 and img.shape[2] != ch):
        raise DrgmmInputError(f"image of shape {img.shape} and dtype {img.dtype} is not {encoding}")
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(img.strides[0])
    msg.data = img.tobytes()
    return msg


def image_from_msg(msg: Image) -> np.ndarray:
    """A grey (H, W) uint8 or a BGR (H, W, 3) uint8 array; 16-bit mono is scaled to 8 bits."""
    if msg.encoding not in _CHANNELS:
        raise DrgmmInputError(f"unsupported image encoding {msg.encoding!r} (supported: {', '.join(_CHANNELS)})")
    ch, dt = _CHANNELS[msg.encoding]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    item = np.dtype(dt).itemsize
    if h == 0 or w == 0:
        raise DrgmmInputError("empty image")
    if step < w * ch * item or len(msg.data) < step * h:
        raise DrgmmInputError(f"image data too short: {len(msg.data)} bytes for {h} rows of step {step}")
    buf = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, (bytes, bytearray)) else msg.data,
                        dtype=np.uint8, count=step * h).reshape(h, step)
    arr = buf[:, : w * ch * item].copy().view(np.dtype(dt).newbyteorder(">" if msg.is_bigendian else "<"))
    arr = arr.reshape(h, w, ch) if ch > 1 else arr.reshape(h, w)
    if dt == np.uint16:
        arr = (arr >> 8).astype(np.uint8)
    if msg.encoding in ("rgb8", "rgba8"):
        arr = arr[:, :, [2, 1, 0]]
    elif msg.encoding == "bgra8":
        arr = arr[:, :, :3]
    return np.ascontiguousarray(arr)


def camera_info_to_msg(camera: Camera, stamp: Time | None = None, frame_id: str = SIM_CAMERA_FRAME) -> CameraInfo:
    """The CameraInfo of ``camera``: its K, distortion model and D, R = I, P = [K | 0] (a monocular camera);
    ``frame_id`` as :func:`image_to_msg`'s."""
    msg = CameraInfo()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(camera.width), int(camera.height)
    msg.distortion_model = camera.model
    msg.d = np.asarray(camera.dist, float).reshape(-1).tolist()
    msg.k = np.asarray(camera.K, float).reshape(-1).tolist()
    P = np.zeros((3, 4))
    P[:, :3] = camera.K
    msg.p = P.reshape(-1).tolist()
    msg.r = np.eye(3).reshape(-1).tolist()
    return msg


def camera_from_msg(msg: CameraInfo, T_table_cam: np.ndarray, rectified: bool = False) -> Camera:
    """The camera of a CameraInfo (:meth:`Camera.from_info`: its model checked; ``rectified``: the camera of P,
    for ``image_rect`` topics); a DrgmmInputError says what is wrong or unsupported."""
    return Camera.from_info(msg.width, msg.height, msg.distortion_model, list(msg.d), list(msg.k), list(msg.p),
                            T_table_cam, rectified=rectified)


# ------------------------------------------------------------------ poses, status
def _rot_to_quat(R: np.ndarray) -> Quaternion:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def pose_to_msg(T: np.ndarray) -> Pose:
    return Pose(position=Point(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])), orientation=_rot_to_quat(T[:3, :3]))


def pose_from_msg(msg: Pose) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    q = msg.orientation
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = [msg.position.x, msg.position.y, msg.position.z]
    return T


def poses_to_msg(transforms: Sequence[np.ndarray], frame_id: str = SIM_BASE_FRAME,
                 stamp: Time | None = None) -> PoseArray:
    """A ``geometry_msgs/PoseArray`` of 4 x 4 poses in ``frame_id`` (default the simulated arm's root link)."""
    msg = PoseArray()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.poses = [pose_to_msg(T) for T in transforms]
    return msg


def poses_from_msg(msg: PoseArray) -> list[np.ndarray]:
    return [pose_from_msg(p) for p in msg.poses]


# ------------------------------------------------------------------ TF
def stamp_to_ns(msg: Time) -> int:
    """A stamp in integer nanoseconds (the time of :class:`drgmm_core.robot.frames.TransformTree`)."""
    return int(msg.sec) * 1_000_000_000 + int(msg.nanosec)


def transform_to_msg(T: np.ndarray, parent: str, child: str, stamp: Time | None = None) -> TransformStamped:
    """The ``TransformStamped`` giving the pose ``T`` (4 x 4) of ``child`` in ``parent``."""
    from drgmm_core.robot.frames import tq_from_matrix

    T = np.asarray(T, float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise DrgmmInputError(f"transform {parent} -> {child}: needs a finite 4 x 4 pose")
    return transform_tq_to_msg(*tq_from_matrix(T), parent, child, stamp)


def transform_tq_to_msg(translation, quaternion, parent: str, child: str, stamp: Time | None = None
                        ) -> TransformStamped:
    """The ``TransformStamped`` of ``child`` in ``parent`` from a translation (3) and a unit quaternion (x, y, z, w)
    (the fields of :func:`transform_from_msg`), unchecked."""
    msg = TransformStamped(child_frame_id=str(child))
    msg.header.frame_id = str(parent)
    if stamp is not None:
        msg.header.stamp = stamp
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (
        float(v) for v in translation)
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = (float(v) for v in quaternion)
    return msg


def transform_from_msg(msg: TransformStamped) -> tuple[str, str, int, np.ndarray, np.ndarray]:
    """(parent, child, stamp in ns, translation (3,), quaternion (x, y, z, w)) of a ``TransformStamped``, unchecked
    (:meth:`drgmm_core.robot.frames.TransformTree.set_transform` checks them as tf2 does)."""
    tr, r = msg.transform.translation, msg.transform.rotation
    return (msg.header.frame_id, msg.child_frame_id, stamp_to_ns(msg.header.stamp),
            np.array([tr.x, tr.y, tr.z], float), np.array([r.x, r.y, r.z, r.w], float))


def tf_message_to_msg(transforms: Sequence[TransformStamped]):
    """A ``tf2_msgs/TFMessage`` of transforms (what ``/tf`` and ``/tf_static`` carry)."""
    if TFMessage is None:
        raise ImportError(TF2_MSGS_MISSING)
    return TFMessage(transforms=list(transforms))


def tf_message_from_msg(msg) -> list[TransformStamped]:
    """The transforms of a ``tf2_msgs/TFMessage`` (the inverse of :func:`tf_message_to_msg`)."""
    return list(msg.transforms)


#: the status levels of ``diagnostic_msgs/DiagnosticStatus``: ok, warn, error, and stale (the node's input stopped
#: arriving: what it reports is out of date)
LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR,
          "stale": DiagnosticStatus.STALE}


def status_to_msg(name: str, level: str, message: str, values: dict | None = None, stamp: Time | None = None,
                  hardware_id: str = "drgmm") -> DiagnosticArray:
    """One ``DiagnosticStatus`` in a ``DiagnosticArray`` (what a node publishes on ``/diagnostics``).

    Parameters
    ----------
    name : str
        The status's name: the publishing node's fully qualified name (``/arm1/policy_node``).
    level : str
        A key of :data:`LEVELS` (ok | warn | error | stale).
    message : str
        One line.
    values : dict, optional
        Key/value pairs, stringified.
    stamp : builtin_interfaces/Time, optional
        The array's header stamp.
    hardware_id : str
        What the status is about (the robot, the camera, ``drgmm`` for the software).

    Returns
    -------
    diagnostic_msgs/DiagnosticArray
    """
    if level not in LEVELS:
        raise DrgmmInputError(f"status level {level!r} is not one of {list(LEVELS)}")
    arr = DiagnosticArray()
    if stamp is not None:
        arr.header.stamp = stamp
    st = DiagnosticStatus(level=LEVELS[level], name=name, message=message, hardware_id=hardware_id)
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    arr.status = [st]
    return arr


def statuses_from_msg(msg: DiagnosticArray) -> list[tuple[str, str, str, dict]]:
    """Every status of a ``DiagnosticArray`` (``/diagnostics`` carries arrays of any publisher, of any length).

    Returns
    -------
    list of (name, level, message, values)
        ``level`` a key of :data:`LEVELS` (an unknown level reads as error), ``values`` {key: value} strings.
    """
    names = {v: k for k, v in LEVELS.items()}
    return [(st.name, names.get(st.level, "error"), st.message, {kv.key: kv.value for kv in st.values})
            for st in msg.status]


def string_to_msg(text: str) -> String:
    return String(data=text)


def string_from_msg(msg: String) -> str:
    return msg.data


# ------------------------------------------------------------------ RViz markers of the detected tags
def tag_markers_to_msg(tags: Sequence[tuple[str, np.ndarray, float]], frame_id: str = SIM_BASE_FRAME,
                       stamp: Time | None = None, lifetime: float = 0.5) -> MarkerArray:
    """One thin white CUBE (namespace = payload, the tag's pose and side) and one TEXT_VIEW_FACING label
    (namespace ``<payload>/label``) per tag; ``tags`` = (payload, T_frame_tag (4 x 4), side in m). The markers
    expire after ``lifetime`` seconds, so a tag that is no longer seen disappears from RViz."""
    arr = MarkerArray()
    for i, (payload, T, side) in enumerate(tags):
        T = np.asarray(T, float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not side > 0:
            raise DrgmmInputError(f"tag marker {payload!r}: needs a finite 4 x 4 pose and a positive side")
        cube = Marker(ns=str(payload), id=i, type=Marker.CUBE, action=Marker.ADD, pose=pose_to_msg(T))
        cube.scale.x = cube.scale.y = float(side)
        cube.scale.z = 0.002
        cube.color.r = cube.color.g = cube.color.b = cube.color.a = 1.0
        label = Marker(ns=f"{payload}/label", id=i, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD, text=str(payload))
        label.pose.position.x, label.pose.position.y, label.pose.position.z = (float(v) for v in T[:3, 3])
        label.pose.position.z += 0.05
        label.pose.orientation.w = 1.0
        label.scale.z = 0.03
        label.color.r, label.color.g, label.color.b, label.color.a = 1.0, 1.0, 0.2, 1.0
        for m in (cube, label):
            m.header.frame_id = frame_id
            if stamp is not None:
                m.header.stamp = stamp
            m.lifetime = duration_to_msg(lifetime)
        arr.markers += [cube, label]
    return arr


def tag_markers_from_msg(msg: MarkerArray) -> list[tuple[str, np.ndarray, float]]:
    """(payload, pose (4 x 4), side) of every tag CUBE of a :func:`tag_markers_to_msg` array (labels skipped)."""
    out = []
    for m in msg.markers:
        if m.type != Marker.CUBE or m.action != Marker.ADD:
            continue
        T = pose_from_msg(m.pose)
        if not np.all(np.isfinite(T)) or not m.scale.x > 0:
            raise DrgmmInputError(f"tag marker {m.ns!r}: non-finite pose or non-positive side")
        out.append((m.ns, T, float(m.scale.x)))
    return out


# ------------------------------------------------------------------ the policy's Act action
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


def act_result_to_msg(result, trajectory_msg: JointTrajectory | None = None) -> "Act.Result":
    """The Act result of a :class:`drgmm_core.robot.acting.ActResult`; ``trajectory_msg``: its trajectory already
    converted (what was sent to the arm), used instead of converting ``result.trajectory`` (empty when None)."""
    require_interfaces()
    msg = Act.Result(acted=bool(result.acted), reason=str(result.reason), message=str(result.message),
                     rollout_id=str(result.rollout_id), component=int(result.component),
                     controller_error_code=int(result.controller_error_code),
                     controller_error_string=str(result.controller_error_string))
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


def act_feedback_to_msg(feedback) -> "Act.Feedback":
    """The Act feedback of a :class:`drgmm_core.robot.acting.ActFeedback` (stage, progress 0..1)."""
    require_interfaces()
    return Act.Feedback(stage=str(feedback.stage), progress=float(feedback.progress))


def act_feedback_from_msg(msg):
    """The :class:`drgmm_core.robot.acting.ActFeedback` of a feedback message; DrgmmInputError on an unknown stage
    or a progress outside 0..1."""
    from drgmm_core.robot.acting import STAGES, ActFeedback

    if msg.stage not in STAGES or not 0.0 <= msg.progress <= 1.0:
        raise DrgmmInputError(f"Act feedback stage {msg.stage!r} / progress {msg.progress!r} is not one of "
                              f"{list(STAGES)} / within 0..1")
    return ActFeedback(str(msg.stage), float(msg.progress))


# ------------------------------------------------------------------ pose paths (RViz: a taught demonstration)
def pose_path_to_msg(poses: np.ndarray, times: Sequence[float] | None = None, frame_id: str = SIM_BASE_FRAME,
                     stamp: Time | None = None, reference: np.ndarray | None = None):
    """A path of 6-D pose vectors as a ``nav_msgs/Path`` (what RViz draws): one ``PoseStamped`` per pose.

    Parameters
    ----------
    poses : ndarray, shape (T, 6)
        Pose vectors [x, y, z, r_x, r_y, r_z] (:func:`drgmm_core.robot.kinematics.pose_to_vector`: position and
        rotation vector relative to ``reference``), e.g. a taught demonstration's poses.
    times : sequence of float (T,), optional
        Each pose's time (s, on the ROS clock): its ``PoseStamped`` stamp; None = unstamped poses.
    frame_id : str
        The frame of the poses (the robot base frame; default the simulated arm's root link), in the path's and
        every pose's header.
    stamp : builtin_interfaces/Time, optional
        The path's header stamp; default the first pose's time (zero without times).
    reference : ndarray (3, 3), optional
        R_ref of the pose vectors (default identity, the policy's).

    Returns
    -------
    nav_msgs/Path
    """
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg

    from drgmm_core.robot.kinematics import split_pose_vectors

    Y = np.asarray(poses, float).reshape(-1, 6)
    t = None if times is None else np.asarray(times, float).reshape(-1)
    if t is not None and len(t) != len(Y):
        raise DrgmmInputError(f"pose path: {len(t)} times for {len(Y)} poses")
    P, R = split_pose_vectors(Y, reference)
    msg = PathMsg()
    msg.header.frame_id = str(frame_id)
    if stamp is not None:
        msg.header.stamp = stamp
    elif t is not None and len(t):
        msg.header.stamp = time_to_msg(float(t[0]))
    out = []
    for i in range(len(Y)):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[i], P[i]
        ps = PoseStamped(pose=pose_to_msg(T))
        ps.header.frame_id = msg.header.frame_id
        if t is not None:
            ps.header.stamp = time_to_msg(float(t[i]))
        out.append(ps)
    msg.poses = out
    return msg


def pose_path_from_msg(msg, reference: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The (times (T,), pose vectors (T, 6)) of a ``nav_msgs/Path`` (:func:`pose_path_to_msg`'s inverse): each
    pose's stamp (s), its position and rotation vector relative to ``reference`` (continuous along the path).

    Raises
    ------
    DrgmmInputError
        No poses, NaN/inf, a quaternion that is not a rotation (norm far from 1).
    """
    from drgmm_core.robot.kinematics import poses_to_vectors

    if not msg.poses:
        raise DrgmmInputError("pose path has no poses")
    times, transforms = [], []
    for i, ps in enumerate(msg.poses):
        p, q = ps.pose.position, ps.pose.orientation
        vals = np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w], float)
        if not np.all(np.isfinite(vals)):
            raise DrgmmInputError(f"pose path: pose {i} has NaN or infinite values")
        if abs(float(np.linalg.norm(vals[3:])) - 1.0) > 1e-3:
            raise DrgmmInputError(f"pose path: pose {i} has a quaternion of norm {np.linalg.norm(vals[3:]):.4g}, "
                                  "not a rotation")
        times.append(time_from_msg(ps.header.stamp))
        transforms.append(pose_from_msg(ps.pose))
    return np.array(times, float), poses_to_vectors(transforms, reference)
