"""Kinesthetic teaching (ROS-free core of ``teach_node`` and ``drgmm demos from-bag``): joint states recorded while a
person guides the arm -> one demonstration of the model's DoFs, with its context.

Pipeline of one demonstration
-----------------------------
1. **record** (:class:`JointRecorder`): the joint states of the robot's joints, checked as they come: every joint
   present (messages of one instant, i.e. with the same time, are merged by name; a message that names none of
   the robot's joints, e.g. a gripper's, is ignored), finite, time (the message's stamp, else the time it was
   received) never going backwards;
2. **trim** (:func:`trim_rests`): the still parts at both ends removed: the arm is at rest while the norm of its
   joint speed (rad/s, over a window of :data:`SPEED_WINDOW` s, so that sensor noise at a high rate does not look
   like motion) is below ``rest_velocity``; pauses *inside* the motion are kept;
3. **check** the duration against ``min_duration``;
4. **resample** (:func:`resample`) to ``n_steps`` points uniform in time (joint-space linear interpolation; 0 =
   keep the samples);
5. **forward kinematics** (Pinocchio's model, :class:`drgmm_core.robot.kinematics.BatchForwardKinematics`): the
   6-D pose vector [x, y, z, rx, ry, rz] of the robot's controlled frame (``tip_frame`` + ``tool_offset``, built by
   :func:`drgmm_core.robot.kinematics.build_robot` from the same parameters as the policy's), relative to the
   reference orientation the policy decodes with (``reference``: identity when None, the shipped feeding models';
   :class:`drgmm_core.robot.kinematics.PoseReference` chooses the home pose's, away from the rotation vector's
   wrap, and the fitted model stores it, :func:`~drgmm_core.robot.kinematics.store_orientation_reference`, for the
   policy to decode with), rotation vectors unwrapped along the path (:mod:`drgmm_core.robot.kinematics`).
   ``split_pose_vectors(poses, policy.reference)`` gives back the frames, so a model fitted on taught
   demonstrations drives the policy without conversion. With ``dof_space`` ``joints`` the model's DoFs are the
   joint positions themselves (named by the joints): the policy acts such a model without IK.

A bag holds many demonstrations: :func:`split_motions` finds each motion between rests. :func:`demo_set` and
:func:`save_demos` make the demo-set ``.npz`` of :class:`drgmm_core.model.demos.DemoSet` (``dof_names`` =
:data:`POSE_DOF_NAMES` or the joints, ``context_names``, ``labels``, the pose sets' ``orientation_reference``),
written atomically, optionally appended to an existing set of the same DoFs and reference.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import DrgmmInputError
from ..model.demos import DemoSet
from ..settings import setting, settings_class
from .gripper import GRIPPER_DOF
from .kinematics import BatchForwardKinematics, RobotModel, unwrap_rotation_vectors
from .trajectory import JointState

#: the model's DoFs: the pose vector of the controlled frame (the names the feeding demonstrations use)
POSE_DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")
#: seconds over which the joint speed is estimated to tell rest from motion
SPEED_WINDOW = 0.1
#: no label (``Demonstration.label``, the demo set's ``labels``)
NO_LABEL = -1
#: what a demonstration records as the model's DoFs (``TeachSettings.dof_space``)
DOF_SPACES = ("pose", "joints")


# ============================================================================ settings
def _n_steps_not_one(values) -> str | None:
    """n_steps is 0 (keep the samples) or >= 2: one point is no motion."""
    if values.get("n_steps") == 1:
        return "n_steps must be 0 (keep the samples) or >= 2, got 1"
    return None


@settings_class(rules=(_n_steps_not_one,))
class TeachSettings:
    """How joint states become a demonstration (teach_node's ``~/start`` and ``~/stop``, ``drgmm demos from-bag``).

    Raises
    ------
    DrgmmInputError
        A value out of its range, or n_steps 1.
    """

    rest_velocity: float = setting(0.05, "Joint speed (norm over the joints) below which the arm is at rest: the "
                                   "still parts at both ends of a demonstration are trimmed.", range=(0.0, 100.0),
                                   closed="right", unit="rad/s")
    min_duration: float = setting(1.0, "Shortest demonstration kept (seconds of motion, after the trimming).",
                                  range=(0.0, 3600.0), unit="s")
    n_steps: int = setting(0, "Points each demonstration is resampled to (uniform in time), 0 or >= 2; 0 = keep "
                           "the samples as recorded.", range=(0, 1000000))
    max_context_age: float = setting(1.0, "Largest age of the latest context ~/start snapshots (from its stamp, "
                                     "else its arrival); 0 = any age.", range=(0.0, 1e6), unit="s")
    dof_space: str = setting("pose", "The model's DoFs a demonstration records: pose = the controlled frame's pose "
                             "vector x, y, z, rx, ry, rz (rotation relative to orientation_reference), joints = "
                             "the robot's joint positions, named by the joints (the policy acts such a model "
                             "without IK).", choices=DOF_SPACES)
    gripper_joint: str = setting("", "A finger joint (e.g. panda_finger_joint1) whose position on joint_states is "
                                 "recorded as the demonstrations' last DoF, gripper (the hand's opening, "
                                 "docs/gripper.md); empty = no gripper DoF.", read_only=True)


# ============================================================================ recording
class JointRecorder:
    """The joint states of one demonstration, checked as they come.

    Parameters
    ----------
    joint_names : sequence of str, length n
        The robot's joints, the columns of :attr:`positions`.

    Attributes
    ----------
    times : ndarray, shape (T,)
        Seconds (the messages' stamps, else their reception times), non-decreasing.
    positions : ndarray, shape (T, n)
        Joint positions (rad or m).

    Notes
    -----
    A message that names only some of the robot's joints is merged by name with the latest values of the others:
    messages with the same time make one sample; once every joint has been seen, a message with a new time makes a
    new sample with the latest values of the joints it does not name. A message that names none of the robot's
    joints (another device's) is ignored.
    """

    def __init__(self, joint_names: Sequence[str]) -> None:
        self.joint_names = tuple(str(j) for j in joint_names)
        if not self.joint_names:
            raise DrgmmInputError("a recorder needs at least one joint")
        if len(set(self.joint_names)) != len(self.joint_names):
            raise DrgmmInputError(f"joint names repeat: {list(self.joint_names)}")
        self._index = {j: i for i, j in enumerate(self.joint_names)}
        self._latest = np.full(len(self.joint_names), np.nan)
        self._times: list[float] = []
        self._rows: list[np.ndarray] = []
        self._pending_t: float | None = None  # time of an instant not yet complete (before the first sample)

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def times(self) -> np.ndarray:
        """Sample times (N,), s."""
        return np.array(self._times, float)

    @property
    def positions(self) -> np.ndarray:
        """Joint positions (N, n) in ``joint_names`` order."""
        if not self._rows:
            return np.empty((0, len(self.joint_names)))
        return np.stack(self._rows)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample (0 with fewer than 2)."""
        return self._times[-1] - self._times[0] if len(self._times) > 1 else 0.0

    @property
    def missing(self) -> tuple[str, ...]:
        """The robot's joints no message has named yet."""
        return tuple(j for j, v in zip(self.joint_names, self._latest) if np.isnan(v))

    def add(self, state: JointState, received: float) -> None:
        """Add one joint state.

        Parameters
        ----------
        state : drgmm_core.robot.trajectory.JointState
            Names, positions (velocities are not used), stamp (s; 0 = not stamped).
        received : float
            When it was received (s, the same clock as the stamps), its time when it has no stamp.

        Raises
        ------
        DrgmmInputError
            Names and positions of different lengths or a name twice; a robot joint's position NaN or infinite;
            the time going backwards; an instant that lacks joints (never named before) followed by another.
            Nothing is recorded from a refused state.
        """
        names = [str(n) for n in state.names]
        try:
            q = np.asarray(state.positions, float).reshape(-1)
        except (TypeError, ValueError):
            raise DrgmmInputError("joint state positions are not numbers") from None
        if q.size != len(names):
            raise DrgmmInputError(f"joint state has {q.size} positions for {len(names)} names")
        if len(set(names)) != len(names):
            raise DrgmmInputError("joint state names a joint twice")
        cols = [(self._index[n], k) for k, n in enumerate(names) if n in self._index]
        if not cols:
            return  # another device's joints
        idx = np.array([c[0] for c in cols])
        vals = q[[c[1] for c in cols]]
        if not np.all(np.isfinite(vals)):
            bad = [self.joint_names[i] for i, v in zip(idx, vals) if not np.isfinite(v)]
            raise DrgmmInputError(f"joint state has NaN or infinite positions ({', '.join(bad)})")
        stamp = float(state.stamp or 0.0)
        t = stamp if stamp > 0 else float(received)
        if not np.isfinite(t):
            raise DrgmmInputError(f"joint state time is not finite ({t})")
        last = self._times[-1] if self._times else self._pending_t
        if last is not None and t < last:
            raise DrgmmInputError(f"joint state time went backwards ({t:.6f} s after {last:.6f} s)")
        merged = self._latest.copy()
        merged[idx] = vals
        complete = not np.any(np.isnan(merged))
        if not self._rows:  # before the first complete sample
            if self._pending_t is not None and t > self._pending_t and np.any(np.isnan(self._latest)):
                lacking = [j for j, v in zip(self.joint_names, self._latest) if np.isnan(v)]
                raise DrgmmInputError(f"joint state lacks joints {', '.join(lacking)}")
            self._latest = merged
            if complete:
                self._pending_t = None
                self._times.append(t)
                self._rows.append(merged)
            else:
                self._pending_t = t
            return
        self._latest = merged
        if t == self._times[-1]:  # the same instant: merge into its sample
            self._rows[-1] = merged
        else:
            self._times.append(t)
            self._rows.append(merged)

    def check_complete(self) -> None:
        """DrgmmInputError when an instant was left lacking joints (the recording's last messages)."""
        if self._pending_t is not None and not self._rows:
            raise DrgmmInputError(f"joint state lacks joints {', '.join(self.missing)}")


# ============================================================================ rest, motion, resampling
def _check_path(times, positions) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(times, float).reshape(-1)
    Q = np.asarray(positions, float)
    if Q.ndim == 1 and len(t) == len(Q):
        Q = Q[:, None]
    if Q.ndim != 2 or len(Q) != len(t):
        raise DrgmmInputError(f"times ({len(t)},) and positions {Q.shape} must be (T,) and (T, n)")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(Q))):
        raise DrgmmInputError("times or positions contain NaN or infinite values")
    if np.any(np.diff(t) < 0):
        raise DrgmmInputError("times go backwards")
    return t, Q


def joint_speeds(times, positions, window: float = SPEED_WINDOW) -> np.ndarray:
    """The norm of the joint speed at every sample, over a window.

    Parameters
    ----------
    times : ndarray, shape (T,)
        Non-decreasing seconds.
    positions : ndarray, shape (T, n)
    window : float
        Seconds: the speed at t_i is |q(b) - q(a)| / (t_b - t_a) with a, b the samples at t_i -+ window / 2 (at
        least the neighbours of i).

    Returns
    -------
    ndarray, shape (T,)
        rad/s (0 where the samples around i have the same time; empty for T = 0).
    """
    t, Q = _check_path(times, positions)
    T = len(t)
    if T < 2:
        return np.zeros(T)
    i = np.arange(T)
    a = np.minimum(np.searchsorted(t, t - 0.5 * window, side="left"), np.maximum(i - 1, 0))
    b = np.maximum(np.searchsorted(t, t + 0.5 * window, side="right") - 1, np.minimum(i + 1, T - 1))
    dt = t[b] - t[a]
    dq = np.linalg.norm(Q[b] - Q[a], axis=1)
    return np.divide(dq, dt, out=np.zeros(T), where=dt > 0)


def _moving(t: np.ndarray, Q: np.ndarray, rest_velocity: float) -> np.ndarray:
    if not (np.isfinite(rest_velocity) and rest_velocity > 0):
        raise DrgmmInputError(f"rest_velocity must be > 0 rad/s, got {rest_velocity}")
    return joint_speeds(t, Q) >= rest_velocity


def trim_rests(times, positions, rest_velocity: float) -> tuple[np.ndarray, np.ndarray]:
    """The path without its still ends.

    Parameters
    ----------
    times : ndarray, shape (T,)
    positions : ndarray, shape (T, n)
    rest_velocity : float
        Joint speed norm (rad/s, :func:`joint_speeds`) below which the arm is at rest.

    Returns
    -------
    times : ndarray, shape (T',)
    positions : ndarray, shape (T', n)
        From the first to the last moving sample (pauses between them kept); empty (T' = 0) when the arm never
        moved.
    """
    t, Q = _check_path(times, positions)
    moving = np.flatnonzero(_moving(t, Q, rest_velocity))
    if moving.size == 0:
        return t[:0].copy(), Q[:0].copy()
    return t[moving[0]:moving[-1] + 1].copy(), Q[moving[0]:moving[-1] + 1].copy()


def split_motions(times, positions, rest_velocity: float, min_duration: float, min_rest: float = 0.5,
                  max_gap: float = 0.5) -> list[tuple[int, int]]:
    """The motions between rests of a long joint stream (a bag recorded while teaching).

    Parameters
    ----------
    times : ndarray, shape (T,)
    positions : ndarray, shape (T, n)
    rest_velocity : float
        Joint speed norm (rad/s) below which the arm is at rest.
    min_duration : float
        Motions shorter than this (s) are dropped (a bump of the arm).
    min_rest : float
        A rest shorter than this (s) inside a motion does not split it (a hesitation of the teacher).
    max_gap : float
        Two samples further apart than this (s) are in different motions (the joint states stopped).

    Returns
    -------
    list of (start, end)
        Index ranges [start, end) of the motions, in time order, each from its first to its last moving sample.
    """
    t, Q = _check_path(times, positions)
    if len(t) < 2:
        return []
    moving = _moving(t, Q, rest_velocity)
    gap = np.diff(t) > max_gap  # gap[k]: between samples k and k+1
    # runs of moving samples, broken at gaps
    edges = np.diff(np.r_[0, moving.astype(int), 0])
    starts, ends = list(np.flatnonzero(edges == 1)), list(np.flatnonzero(edges == -1) - 1)  # inclusive ends
    runs: list[list[int]] = []
    for s, e in zip(starts, ends):
        cuts = s + np.flatnonzero(gap[s:e])  # a gap after sample c
        lo = s
        for c in cuts:
            runs.append([lo, int(c)])
            lo = int(c) + 1
        runs.append([lo, int(e)])
    merged: list[list[int]] = []
    for r in runs:
        if merged:
            prev = merged[-1]
            between = t[r[0]] - t[prev[1]]
            if between < min_rest and not np.any(gap[prev[1]:r[0]]):
                prev[1] = r[1]
                continue
        merged.append(r)
    return [(s, e + 1) for s, e in merged if t[e] - t[s] >= min_duration and e > s]


def resample(times, positions, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """A path at ``n_steps`` times uniform over its span (joint-space linear interpolation).

    Parameters
    ----------
    times : ndarray, shape (T,), T >= 2 unless ``n_steps`` is 0
    positions : ndarray, shape (T, n)
    n_steps : int
        0: the path unchanged (copies); else >= 2.

    Returns
    -------
    times : ndarray, shape (n_steps,) or (T,)
        linspace(t_0, t_end, n_steps).
    positions : ndarray, shape (n_steps, n) or (T, n)
    """
    t, Q = _check_path(times, positions)
    n = int(n_steps)
    if n == 0:
        return t.copy(), Q.copy()
    if n < 2:
        raise DrgmmInputError(f"n_steps must be 0 or >= 2, got {n_steps}")
    if len(t) < 2 or not t[-1] > t[0]:
        raise DrgmmInputError(f"cannot resample {len(t)} samples spanning {t[-1] - t[0] if len(t) else 0:g} s")
    tn = np.linspace(t[0], t[-1], n)
    k = np.clip(np.searchsorted(t, tn, side="right") - 1, 0, len(t) - 2)
    # repeated times: step k to the last sample of its time so that t[k+1] > t[k]
    dt = t[k + 1] - t[k]
    w = np.divide(tn - t[k], dt, out=np.zeros(n), where=dt > 0)
    w = np.clip(w, 0.0, 1.0)
    return tn, Q[k] + w[:, None] * (Q[k + 1] - Q[k])


# ============================================================================ poses
def pose_vectors(robot: RobotModel, positions, reference: np.ndarray | None = None) -> np.ndarray:
    """The pose vectors of the controlled frame along a joint path (what the policy decodes).

    Parameters
    ----------
    robot : RobotModel
        The controlled robot (``build_robot`` of the policy's parameters).
    positions : ndarray, shape (T, n)
        The robot's joints in ``robot.joint_names`` order.
    reference : ndarray, shape (3, 3), optional
        R_ref of the pose vectors (the policy's ``reference``; default identity).

    Returns
    -------
    ndarray, shape (T, 6)
        [p; r] with R = R_ref exp([r]_x), rotation vectors unwrapped along the path.
    """
    Q = np.asarray(positions, float)
    if Q.ndim != 2 or Q.shape[1] != robot.nq:
        raise DrgmmInputError(f"joint positions must be (T, {robot.nq}), got {Q.shape}")
    if len(Q) == 0:
        return np.empty((0, 6))
    _, F = BatchForwardKinematics(robot)(Q)
    R = F[:, :3, :3]
    if reference is not None:
        R = np.asarray(reference, float).reshape(3, 3).T @ R
    r = Rotation.from_matrix(R).as_rotvec()
    return np.concatenate([F[:, :3, 3], unwrap_rotation_vectors(r)], axis=1)


# ============================================================================ demonstrations
@dataclass(frozen=True)
class Demonstration:
    """One taught demonstration.

    Parameters
    ----------
    times : ndarray, shape (T,)
        Seconds from its start (0) to its end.
    joint_positions : ndarray, shape (T, n)
        The robot's joints.
    poses : ndarray, shape (T, 6)
        The pose vectors of the controlled frame (:func:`pose_vectors`), the model's DoFs when ``dof_space`` is
        ``pose``.
    context : ndarray, shape (n_s,)
    context_names : tuple of str, length n_s or 0 (the model's order)
    label : int
        A known grouping (e.g. the food), :data:`NO_LABEL` = none.
    joint_names : tuple of str, length n or 0
    start : float
        The time of its first sample on the recording's clock (s; ``times`` count from there).
    dof_space : {"pose", "joints"}
        What :attr:`dofs` are: ``poses`` or ``joint_positions``.
    reference : ndarray, shape (3, 3), optional
        R_ref of ``poses`` (None: identity).
    gripper : ndarray, shape (T,), optional
        The hand's opening (the finger joint's position), the last DoF :data:`~drgmm_core.robot.gripper.GRIPPER_DOF`
        when recorded (None: no gripper DoF).
    """

    times: np.ndarray
    joint_positions: np.ndarray
    poses: np.ndarray
    context: np.ndarray
    context_names: tuple[str, ...] = ()
    label: int = NO_LABEL
    joint_names: tuple[str, ...] = field(default=())
    start: float = 0.0
    dof_space: str = "pose"
    reference: np.ndarray | None = None
    gripper: np.ndarray | None = None

    @property
    def dofs(self) -> np.ndarray:
        """The model's DoFs (T, d): ``poses`` (d = 6) or ``joint_positions`` (d = n), as ``dof_space`` says, then
        the hand's opening when recorded."""
        arm = self.joint_positions if self.dof_space == "joints" else self.poses
        return arm if self.gripper is None else np.column_stack([arm, self.gripper])

    @property
    def dof_names(self) -> tuple[str, ...]:
        """The names of :attr:`dofs`: :data:`POSE_DOF_NAMES` or the joints, then ``gripper`` when recorded."""
        arm = tuple(self.joint_names) if self.dof_space == "joints" else POSE_DOF_NAMES
        return arm if self.gripper is None else (*arm, GRIPPER_DOF)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        return float(self.times[-1] - self.times[0]) if len(self.times) else 0.0

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(len(self.times))

    def summary(self) -> str:
        """One line: samples, duration, context.

        Returns
        -------
        str
        """
        ctx = ", ".join(f"{v:.3g}" for v in self.context)
        return f"{self.n_samples} samples, {self.duration:.1f} s, context [{ctx}]"


def _check_context(context, context_names: Sequence[str]) -> tuple[np.ndarray, tuple[str, ...]]:
    try:
        s = np.array(context, float).reshape(-1)
    except (TypeError, ValueError):
        raise DrgmmInputError("context values are not numbers") from None
    if s.size == 0:
        raise DrgmmInputError("context has no values")
    if not np.all(np.isfinite(s)):
        raise DrgmmInputError("context has NaN or infinite values")
    names = tuple(str(n) for n in context_names)
    if names and len(names) != s.size:
        raise DrgmmInputError(f"{len(names)} context names for {s.size} values")
    if len(set(names)) != len(names):
        raise DrgmmInputError(f"context names repeat: {list(names)}")
    return s, names


def demonstration(robot: RobotModel, times, positions, context, context_names: Sequence[str] = (),
                  label: int = NO_LABEL, settings: TeachSettings = TeachSettings(),
                  reference: np.ndarray | None = None, gripper=None) -> Demonstration:
    """A recorded joint path -> a demonstration (module docstring: trim, check, resample, FK).

    Parameters
    ----------
    robot : RobotModel
        The controlled robot: ``positions`` columns are ``robot.joint_names``.
    times : ndarray, shape (T,)
        Seconds, non-decreasing.
    positions : ndarray, shape (T, n)
    context : array-like, shape (n_s,)
        The context the demonstration was taught in.
    context_names : sequence of str, length n_s or 0
    label : int
        :data:`NO_LABEL` = none.
    settings : TeachSettings
        ``rest_velocity``, ``min_duration``, ``n_steps``, ``dof_space``.
    reference : ndarray, shape (3, 3), optional
        The policy's reference orientation (:class:`~drgmm_core.robot.kinematics.PoseReference`; default
        identity).
    gripper : ndarray, shape (T,), optional
        The finger joint's position at ``times``: trimmed and resampled with the joints, the demonstration's
        ``gripper`` DoF.

    Returns
    -------
    Demonstration
        Times from 0; poses (T', 6) and joint positions (T', n) with T' = ``n_steps`` (or the trimmed samples).

    Raises
    ------
    DrgmmInputError
        With a one-line reason: bad shapes or values, the arm never moved, a motion shorter than
        ``min_duration``, a bad context.
    """
    t, Q = _check_path(times, positions)
    if Q.shape[1] != robot.nq:
        raise DrgmmInputError(f"joint positions have {Q.shape[1]} columns for the robot's {robot.nq} joints")
    if gripper is not None:  # one more column, trimmed and resampled with the joints
        g = np.asarray(gripper, float).reshape(-1)
        if g.shape != (len(t),) or not np.all(np.isfinite(g)):
            raise DrgmmInputError(f"the gripper opening needs one finite value per joint state ({len(t)}), got "
                                  f"{g.size}")
        Q = np.column_stack([Q, g])
    s, names = _check_context(context, context_names)
    if len(t) < 2:
        raise DrgmmInputError(f"only {len(t)} joint state{'s' if len(t) != 1 else ''} recorded")
    t, Q = trim_rests(t, Q, settings.rest_velocity)
    if len(t) < 2:
        raise DrgmmInputError(f"the arm did not move (joint speed always below rest_velocity "
                              f"{settings.rest_velocity:g} rad/s)")
    dur = float(t[-1] - t[0])
    if dur < settings.min_duration:
        raise DrgmmInputError(f"demonstration of {dur:.2f} s is shorter than min_duration "
                              f"{settings.min_duration:g} s")
    t, Q = resample(t, Q, settings.n_steps)
    opening = None if gripper is None else Q[:, -1].copy()
    Q = Q[:, :robot.nq]
    R = np.eye(3) if reference is None else np.asarray(reference, float).reshape(3, 3)
    Y = pose_vectors(robot, Q, R)
    return Demonstration(t - t[0], Q, Y, s, names, int(label), tuple(robot.joint_names), float(t[0]),
                         settings.dof_space, R, opening)


def demo_set(demos: Sequence[Demonstration]) -> DemoSet:
    """The demo set of demonstrations (their DoFs, contexts, context names, labels and reference orientation).

    Parameters
    ----------
    demos : sequence of Demonstration, at least one
        All with the same context length and names, DoFs and reference.

    Returns
    -------
    DemoSet
        ``labels`` (N_d,) ints, :data:`NO_LABEL` where none; ``orientation_reference`` the poses' R_ref for a
        pose set, None for a joint-space set.

    Raises
    ------
    DrgmmInputError
        No demonstration ("nothing to save"), contexts of different lengths or names, different DoFs or
        references.
    """
    demos = list(demos)
    if not demos:
        raise DrgmmInputError("nothing to save: no demonstration kept")
    n_s, names = len(demos[0].context), tuple(demos[0].context_names)
    for j, d in enumerate(demos):
        if len(d.context) != n_s:
            raise DrgmmInputError(f"demonstration {j} has a context of {len(d.context)} values, the first {n_s}")
        if tuple(d.context_names) != names:
            raise DrgmmInputError(f"demonstration {j} has context names {list(d.context_names)}, the first "
                                  f"{list(names)}")
        if d.dof_names != demos[0].dof_names:
            raise DrgmmInputError(f"demonstration {j} has DoFs {', '.join(d.dof_names)}, the first "
                                  f"{', '.join(demos[0].dof_names)}")
    joints = demos[0].dof_space == "joints"
    ref = None if joints else _reference(demos[0])
    if not joints and any(not np.allclose(_reference(d), ref, atol=1e-9) for d in demos):
        raise DrgmmInputError("the demonstrations' poses are relative to different orientation references")
    return DemoSet([d.dofs for d in demos], np.stack([np.asarray(d.context, float) for d in demos]),
                   list(demos[0].dof_names), list(names), np.array([int(d.label) for d in demos], int), ref)


def _reference(demo: Demonstration) -> np.ndarray:
    return np.eye(3) if demo.reference is None else np.asarray(demo.reference, float).reshape(3, 3)


def demonstrations_from_stream(robot: RobotModel, times, positions, contexts: Sequence[tuple[float, object]],
                               settings: TeachSettings = TeachSettings(), order_times=None, label: int = NO_LABEL,
                               min_rest: float = 0.5, max_gap: float = 0.5,
                               reference: np.ndarray | None = None,
                               return_tolerance: float | None = None,
                               gripper=None) -> tuple[list[Demonstration], list[str]]:
    """The demonstrations of a long joint stream (a bag recorded while teaching): one per motion between rests
    (:func:`split_motions`), each with the latest context before it starts.

    Parameters
    ----------
    robot : RobotModel
    times : ndarray, shape (T,)
        The joint states' times (stamps), non-decreasing.
    positions : ndarray, shape (T, n)
    contexts : sequence of (float, Context-like)
        (time, context) in time order; a context has ``values`` and ``names``
        (:class:`drgmm_core.robot.context.Context`).
    settings : TeachSettings
        ``rest_velocity``, ``min_duration``, ``n_steps``.
    order_times : ndarray, shape (T,), optional
        The joint states' times on the clock of the contexts' times (e.g. when a bag received them); default
        ``times``.
    label : int
    min_rest, max_gap : float
        Of :func:`split_motions`.
    reference : ndarray, shape (3, 3), optional
    return_tolerance : float, optional
        When given (rad): a motion that ends within this distance (joint-space norm) of the first motion's start is
        the teacher bringing the arm back to the start, not a demonstration: skipped. None: every motion is one.
    gripper : ndarray, shape (T,), optional
        The finger joint's position with every joint state (``TeachSettings.gripper_joint``): each demonstration's
        ``gripper`` DoF, as :func:`demonstration` records it; the hand's motion counts as motion in the split, as
        it does in :func:`demonstration`'s trimming (a grasp at rest is kept).

    Returns
    -------
    demos : list of Demonstration
    skipped : list of str
        One line per motion not kept (a return, no context before it, or refused by :func:`demonstration`).
    """
    t, Q = _check_path(times, positions)
    order = t if order_times is None else np.asarray(order_times, float).reshape(-1)
    if order.shape != t.shape:
        raise DrgmmInputError(f"order_times ({order.size},) for {t.size} joint states")
    g = None if gripper is None else np.asarray(gripper, float).reshape(-1)
    if g is not None and (g.shape != t.shape or not np.all(np.isfinite(g))):
        raise DrgmmInputError(f"the gripper opening needs one finite value per joint state ({t.size}), got {g.size}")
    ctx_t = np.array([float(c[0]) for c in contexts], float)
    demos: list[Demonstration] = []
    skipped: list[str] = []
    moving = Q if g is None else np.column_stack([Q, g])
    motions = split_motions(t, moving, settings.rest_velocity, settings.min_duration, min_rest, max_gap)
    for s, e in motions:
        k = int(np.searchsorted(ctx_t, order[s], side="right")) - 1
        where = f"motion at {t[s] - t[0]:.2f}-{t[e - 1] - t[0]:.2f} s"
        if return_tolerance is not None and np.linalg.norm(Q[e - 1] - Q[motions[0][0]]) <= return_tolerance:
            skipped.append(f"{where}: a return to the start")
            continue
        if k < 0:
            skipped.append(f"{where}: no context before it")
            continue
        c = contexts[k][1]
        try:
            demos.append(demonstration(robot, t[s:e], Q[s:e], c.values, tuple(c.names), label, settings,
                                       reference, gripper=None if g is None else g[s:e]))
        except DrgmmInputError as exc:
            skipped.append(f"{where}: {exc}")
    return demos, skipped


def save_demos(path: str | os.PathLike, demos: Sequence[Demonstration], append: bool = False) -> DemoSet:
    """Write demonstrations to a demo-set ``.npz`` atomically (a failed write leaves the old file as it was).

    Parameters
    ----------
    path : str or PathLike
    demos : sequence of Demonstration, at least one
    append : bool
        True and ``path`` exists: the file's demonstrations first, then these (the file must be a compatible
        demo set: the same DoF names, context names and orientation reference); else the file is replaced.

    Returns
    -------
    DemoSet
        What was written.

    Raises
    ------
    DrgmmInputError
        Nothing to save, an incompatible existing set (or one that cannot be read).
    OSError
        The file cannot be written (the old one is left intact).
    """
    new = demo_set(demos)
    p = Path(path)
    if append and p.exists():
        old = DemoSet.load(p)  # ModelFormatError (a DrgmmError) for an unreadable file
        if list(old.dof_names) != list(new.dof_names):
            raise DrgmmInputError(f"cannot append to {p}: its DoFs are {', '.join(old.dof_names)}, not "
                                  f"{', '.join(new.dof_names)}")
        if list(old.context_names) != list(new.context_names):
            raise DrgmmInputError(f"cannot append to {p}: its contexts are {', '.join(old.context_names)} "
                                  f"({old.n_context} values), not {', '.join(new.context_names)} "
                                  f"({new.n_context} values)")
        old_ref = old.orientation_reference  # a pose set saved before sets recorded it: the identity
        if old_ref is None and tuple(old.dof_names) == POSE_DOF_NAMES:
            old_ref = np.eye(3)
        if (old_ref is None) != (new.orientation_reference is None) or (
                old_ref is not None and not np.allclose(old_ref, new.orientation_reference, atol=1e-9)):
            raise DrgmmInputError(f"cannot append to {p}: its poses are relative to another orientation reference "
                                  "(orientation_reference, q_home)")
        labels_old = old.labels if old.labels is not None else np.full(old.n_demos, NO_LABEL)
        new = DemoSet(old.trajectories + new.trajectories, np.concatenate([old.contexts, new.contexts]),
                      list(new.dof_names), list(new.context_names),
                      np.concatenate([labels_old, new.labels]), new.orientation_reference)
    new.save(p)
    return new
