"""The learning loop's messages: ``drgmm_interfaces`` Rollout, Reward (and RewardTerm), ModelUpdate <->
:mod:`drgmm_core.robot.learner`'s Rollout, Reward, UpdateResult (:class:`drgmm_core.model.credit.RewardTerm`), and
the learner's acknowledgements (``std_msgs/String``)."""

from __future__ import annotations

import array
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from drgmm_core.errors import DrgmmInputError
from drgmm_core.model.credit import RewardTerm
from drgmm_core.robot import learner as core

from .interfaces import ModelUpdate, Reward, RewardTermMsg, Rollout, require_interfaces
from .time import time_from_msg, time_to_msg
from .trajectory import trajectory_from_msg, trajectory_to_msg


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
