"""On-robot action selection (ROS-free core of the policy node): context -> GMR -> latent -> end-effector
trajectory -> joint trajectory, or a clear "no action".

Pipeline of :meth:`Policy.act` for one context s (n_s,):

1. **check** the context: not empty, finite, the model's length, and (when the caller knows them) the model's
   context names in the model's order;
2. **condition** the model (GMR, eqs. 15-18, the support test of :mod:`drgmm_core.model.regression`): no supporting
   component -> no action ``out_of_support``;
3. **select**: the most responsible supporting component k; its conditional mean (``mode="mean"``) or one draw
   nu ~ N(mu_k(s), Sigma_k(s)) (``mode="sample"``) from ``numpy.random.default_rng([seed, index])``, where
   ``index`` counts the requests (so a replay of the same contexts with the same seed gives the same samples);
4. **decode** the end-effector trajectory on ``n_waypoints`` phase points with the model's one decoder,
   y_t = D[t] nu (eq. 4; ``DrGmmModel.decoder``, cached per ``n_waypoints``). The model's ``dof_names`` say what
   it decodes: a *pose model* (``x, y, z, rx, ry, rz``) a pose vector [p; r] of the controlled frame
   (:mod:`drgmm_core.robot.kinematics`: position and rotation vector relative to the reference orientation the
   model was taught with, stored in its provenance, identity when none), turned into rotation matrices by the one
   vectorised Rodrigues formula (:func:`~drgmm_core.robot.kinematics.split_pose_vectors`); a *joint-space model*
   (DoFs named by the robot's joints, in its order) the joint path itself: no IK (step 5), every waypoint inside
   the joint limits (else ``joint_limits``), then timed as a pose model's path (without the self-motion
   smoothing). Either may carry one more DoF, ``gripper``: the hand's opening, decoded beside the arm's and
   returned as ``Action.gripper`` (:mod:`drgmm_core.robot.gripper`). Any other names are refused when the
   policy is built;
5. **IK** (:class:`drgmm_core.robot.ik.Clik`, the one CLIK of drgmm_core; its own pinocchio Data; a warm-started
   waypoint needs few steps, docs/core_figures.md) through the waypoints in order, each warm-started from the
   *extrapolation* of the two previous solutions. The first waypoint starts from the arm's current configuration
   when the request gives one (``current``), else from a seed cached when the policy is built: the IK solution of
   the start pose of each component's mean trajectory; then from that cached seed, ``q_home`` and seeded random
   restarts. If a waypoint cannot be reached the request ends there: ``joint_limits`` when the waypoint is
   reachable without the limits, ``ik_unreachable`` otherwise;
6. **time** the path for a joint_trajectory_controller (:mod:`drgmm_core.robot.timing`): positions, velocities and
   accelerations on a rest-to-rest profile (a smooth trapezoid of the phase rate, ramps of ``ramp`` of the
   duration) over ``duration`` seconds, zero velocity and acceleration at both ends, every joint within
   ``max_speed_ratio`` x its URDF velocity limit and ``max_acceleration`` on the curve the controller interpolates
   (quintic segments) between the points. When the limits need more time, the joint path is first *smoothed in
   its self-motion* (:meth:`drgmm_core.robot.ik.Clik.smooth_path`: every waypoint moved along the arm's
   null-space direction, the pose kept, to lower the joint accelerations and velocities scaled by their limits;
   up to ``smooth_iterations`` linearisations): a joint that ran into its limit makes the others take over its
   motion within a few waypoints, a burst the smoothing spreads over the path. The smoothed path is kept when it
   needs less time. If the limits still need more than ``duration`` the motion is *stretched*, up to
   ``max_duration``; beyond that the request ends with ``velocity_limits`` or ``acceleration_limits`` (whichever
   needs the longer duration). A user expects a real arm to slow down rather than refuse; ``max_duration`` still
   refuses IK branch jumps and paths far too fast for the arm;
7. **approach** (only with ``current``): the trajectory starts with the current state at time 0, moves in joint
   space on one quintic (minimum jerk from rest) to the first waypoint, as fast as the limits allow but at least
   one waypoint interval, arrives there at rest, then runs the timed motion; ``Action.motion_start`` is the index
   of the motion's first point. A current state that lacks a robot joint or is not finite gives ``no_joint_state``.
   The approach is a straight line in joint space with no collision check (the policy knows no obstacles): start
   the arm near the model's start poses (the demonstrations start at ``q_home``) or bring it there first.

The result is an :class:`Action` or a :class:`NoAction` (``reason`` is one of :data:`REASONS`, ``message`` one line
for a log). Nothing here raises on bad *input*; bad *settings* raise :class:`DrgmmInputError`.

Deterministic: an action depends only on the model, the robot, the settings, the context, the current joint state
(when given) and (in sample mode) the request index; never on earlier requests (the IK warm start of a request comes
from its current state or the cached seeds, not from the previous request).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

from ..errors import DrgmmInputError
from ..model.drgmm import DrGmmModel
from .ik import Clik, IKResult
from .gripper import split_gripper
from .kinematics import REFERENCE_KEY, RobotModel, rotation_angle, split_pose_vectors, stored_orientation_reference
from .policy_settings import IK_SETTINGS, MODES, PolicySettings  # noqa: F401  (re-exported)
from .timing import TimedPath, TimingFailure, approach, join, time_path
from .teaching import POSE_DOF_NAMES
from .trajectory import JointState  # noqa: F401  (the arm state Policy.act starts from; re-exported)


#: no-action reasons, with what they mean
REASONS = {
    "empty_context": "the context has no values",
    "nan_context": "the context contains NaN or infinite values",
    "wrong_length": "the context does not have the model's number of values",
    "wrong_names": "the context's names differ from the model's context names",
    "out_of_support": "no mixture component supports the context (GMR support test)",
    "bad_trajectory": "the decoded end-effector trajectory is not finite",
    "ik_unreachable": "a waypoint of the end-effector trajectory is out of the robot's reach",
    "joint_limits": "a waypoint is reachable only outside the joint limits",
    "velocity_limits": "the joint path needs more than max_duration to stay within the URDF velocity limits "
                       "(times max_speed_ratio), or the arm already moves faster than them",
    "acceleration_limits": "the joint path needs more than max_duration to stay within max_acceleration",
    "no_joint_state": "no usable current joint state: none received or too old (the node's check), or it lacks a "
                      "joint of the robot, or its positions or velocities are not finite",
    # the request's own reasons (policy_node's Act action and context topic, drgmm_core.robot.acting)
    "bad_goal": "the Act goal is malformed: a mode other than \"\", \"mean\" or \"sample\"",
    "busy": "another request is executing on the arm (one at a time)",
    "canceled": "the request was canceled (by its client, or the node was deactivated) while it executed",
    "no_context": "the request has no context values and no context was received on the context topic",
    "stale_context": "the latest context received is older than max_context_age",
    "controller_unavailable": "no FollowJointTrajectory server at controller_action when the goal was sent",
    "controller_rejected": "the controller rejected the trajectory",
    "controller_failed": "the controller aborted the motion or ended it with an error code, or did not answer "
                         "within controller_timeout",
    "internal_error": "the node failed while serving the request (a bug: its log says where)",
}

@dataclass
class Action:
    """A joint trajectory for one context, as a joint_trajectory_controller takes it: ``positions``, ``velocities``,
    ``accelerations`` (T', n) at strictly increasing ``times`` (T',) seconds from 0 for ``joint_names``, at rest at
    the end; the points from ``motion_start`` on (T of them, T' = motion_start + T) track ``poses`` (T, 6), the
    end-effector pose vectors of the decoded motion, the ones before are the approach from the current state
    (none without one). Also the GMR facts that produced it (``component``, ``responsibilities`` h_k(s), ``latent``
    nu); IK quality (largest position / orientation error, total iterations); ``speed_ratio`` (largest joint speed /
    URDF velocity limit) and ``acceleration_ratio`` (largest joint acceleration / ``max_acceleration``, 0 without a
    limit) on the controller's curve; ``timings`` (ms).

    Attributes
    ----------
    index : int
        Request index.
    context : (n_s,) array
    component : int
    responsibilities : (K,) array
    latent : (M_f,) array
    poses : (T, 6) array
    times : (T',) array
    positions, velocities, accelerations : (T', n) array
    joint_names : list of str
    model_version : int
    mode : str
        How the component was chosen.
    max_position_error, max_orientation_error : float
    ik_iterations : int
    speed_ratio, acceleration_ratio : float
    motion_start : int
    timings : dict of str to float
    ok : bool
        True.
    gripper : (T,) array or None
        The decoded opening of the hand at the motion's points (a model with the
        :data:`~drgmm_core.robot.gripper.GRIPPER_DOF` DoF), None without one.
    """

    index: int
    context: np.ndarray
    component: int
    responsibilities: np.ndarray
    latent: np.ndarray
    poses: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    joint_names: list[str]
    model_version: int
    mode: str
    max_position_error: float
    max_orientation_error: float
    ik_iterations: int
    speed_ratio: float
    acceleration_ratio: float
    motion_start: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    ok: bool = True
    gripper: np.ndarray | None = None

    @property
    def duration(self) -> float:
        """Seconds from the first point (the current state, when given) to the last."""
        return float(self.times[-1])

    @property
    def approach_duration(self) -> float:
        """Seconds before the decoded motion starts (0 without a current state)."""
        return float(self.times[self.motion_start])


@dataclass
class NoAction:
    """No trajectory: ``reason`` (a key of :data:`REASONS`), a one-line ``message`` and ``details``.

    Attributes
    ----------
    index : int
        Request index.
    reason : str
    message : str
    details : dict
    context : array or None
        The context, when it could be read.
    timings : dict of str to float
        Milliseconds per stage.
    ok : bool
        False.
    """

    index: int
    reason: str
    message: str
    details: dict[str, Any] = field(default_factory=dict)
    context: np.ndarray | None = None
    timings: dict[str, float] = field(default_factory=dict)
    ok: bool = False


def check_reference(model_reference: np.ndarray, policy_reference: np.ndarray, atol: float = 1e-6) -> None:
    """DrgmmInputError (one line) when a model's reference orientation is not the policy's.

    Parameters
    ----------
    model_reference, policy_reference : ndarray, shape (3, 3)
        Rotation matrices.
    atol : float
        Largest element-wise difference taken as the same reference.
    """
    A, B = np.asarray(model_reference, float).reshape(3, 3), np.asarray(policy_reference, float).reshape(3, 3)
    if not np.allclose(A, B, atol=atol):
        raise DrgmmInputError(f"the model was taught with another orientation reference, "
                              f"{np.degrees(rotation_angle(A.T @ B)):.1f} deg from the policy's: teach and act "
                              "with the same orientation_reference and q_home")


# ============================================================================ policy
class Policy:
    """A DR-GMM policy on a robot: context -> GMR -> latent -> pose trajectory -> joint trajectory (module docstring).

    Parameters
    ----------
    model : DrGmmModel
        Fitted; its DoFs a pose vector [x, y, z, rx, ry, rz] of the robot's controlled frame, or the robot's joints
        (``robot.joint_names``, in order: a joint-space model).
    robot : RobotModel
        The robot whose controlled frame the trajectories are for.
    settings : PolicySettings, optional
        May be replaced later (``policy.settings = ...``); the next request uses them.
    reference : ndarray, shape (3, 3), optional
        The policy's reference orientation R_ref (:class:`~drgmm_core.robot.kinematics.PoseReference` of the
        node's ``orientation_reference``): a pose model that stores another is refused. The pose vectors are
        decoded with the model's stored one (:func:`~drgmm_core.robot.kinematics.stored_orientation_reference`;
        a model that stores none, fitted before teaching stored it, with the identity it was taught with).

    Attributes
    ----------
    ik : Clik
        The IK solver (its own pinocchio Data).
    start_seeds : ndarray, shape (K, n)
        IK warm start of the first waypoint per mixture component.
    context_names : list of str
        The model's context names, in order (n_s of them).
    joint_names : list of str
        The robot's n joints, the columns of :attr:`Action.positions`.
    joint_space : bool
        The model's DoFs are the robot's joints.
    gripper_index : int or None
        The model's column of the gripper DoF, None without one.

    Notes
    -----
    :meth:`act` and :meth:`act_batch` return an :class:`Action` (positions / velocities / accelerations (T', n) at
    times (T',)) or a :class:`NoAction` (``reason`` in :data:`REASONS`); they never raise on bad input.
    """

    def __init__(self, model: DrGmmModel, robot: RobotModel, settings: PolicySettings | None = None,
                 reference: np.ndarray | None = None) -> None:
        if not hasattr(model, "gmm_"):
            raise DrgmmInputError("the model is not fitted")
        if len(model.dof_names_) != model.n_dofs_:
            raise DrgmmInputError(f"the policy needs a 6-DoF pose model or a joint-space model; this model has "
                                  f"{model.n_dofs_} DoFs and {len(model.dof_names_)} DoF names "
                                  f"({', '.join(model.dof_names_)})")
        # the hand's opening (a DoF of its own, drgmm_core.robot.gripper) is not the arm's
        arm_dofs, self.gripper_index = split_gripper(model.dof_names_)
        self.joint_space = check_dof_names(arm_dofs, robot.joint_names)
        self.model = model
        self.robot = robot
        self.settings = settings if settings is not None else PolicySettings()
        R = stored_orientation_reference(model.provenance_)
        if reference is not None and not self.joint_space and REFERENCE_KEY in model.provenance_:
            check_reference(R, reference)
        self.reference = None if np.array_equal(R, np.eye(3)) else R
        self.ik = Clik(robot)
        self.context_names = list(model.context_names_)
        self.n_context = int(model.n_context_)
        self.model_version = int(model.version_)
        self.joint_names = list(robot.joint_names)
        self._count = 0
        # warm the GMR conditioner (built on the first call) with the first component's context mean
        self.model.policy.condition(model.gmm_.means[:1, : self.n_context])
        self.start_seeds = self._start_seeds()

    @property
    def settings(self) -> PolicySettings:
        """The settings of the next request; a per-joint ``max_acceleration`` must have one value per joint."""
        return self._settings

    @settings.setter
    def settings(self, settings: PolicySettings) -> None:
        acc = settings.max_acceleration
        if isinstance(acc, tuple) and len(acc) not in (1, self.robot.nq):
            raise DrgmmInputError(f"max_acceleration has {len(acc)} values for {self.robot.nq} joints "
                                  f"({', '.join(self.robot.joint_names)})")
        self._settings = settings

    def _start_seeds(self) -> np.ndarray:
        """IK of the start pose of every component's mean trajectory (K, n), from ``q_home`` with restarts;
        ``q_home`` where it fails. These warm-start the first waypoint of every request."""
        nu = self.model.gmm_.means[:, self.n_context:]
        Y0 = nu @ self.model.decoder(2)[0].T  # (K, 6) or (K, n): phase 0
        if self.gripper_index is not None:
            Y0 = np.delete(Y0, self.gripper_index, axis=1)
        if self.joint_space:  # the decoded start itself
            return np.clip(np.where(np.isfinite(Y0), Y0, self.robot.q_home), self.robot.lower, self.robot.upper)
        P0, R0 = split_pose_vectors(Y0, self.reference)
        ik = self.settings.ik.replace(n_restarts=max(self.settings.n_restarts, 16))
        seeds = np.tile(self.robot.q_home, (len(Y0), 1))
        for k in range(len(Y0)):
            if not np.all(np.isfinite(Y0[k])):
                continue
            path = self.ik.solve_path(P0[k:k + 1], R0[k:k + 1], self.robot.q_home, settings=ik)
            if path.success:
                seeds[k] = path.q[0]
        return seeds

    # ------------------------------------------------------------------ checks
    def check_context(self, context, names: Sequence[str] | None = None, index: int = -1
                      ) -> tuple[np.ndarray | None, NoAction | None]:
        """The context as (n_s,) floats, or a NoAction saying what is wrong with it.

        Parameters
        ----------
        context : array_like
            The context values.
        names : sequence of str, optional
            Their names (checked against the model's when given).
        index : int
            Request index of the NoAction.

        Returns
        -------
        context : (n_s,) array or None
        no_action : NoAction or None
        """
        try:
            s = np.asarray(context, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            return None, NoAction(index, "nan_context", f"context is not numeric ({exc})")
        if s.size == 0:
            return None, NoAction(index, "empty_context", "context has no values", context=s)
        if not np.all(np.isfinite(s)):
            bad = [self.context_names[i] if i < len(self.context_names) else str(i)
                   for i in np.flatnonzero(~np.isfinite(s))]
            return None, NoAction(index, "nan_context", f"context contains NaN or infinite values ({', '.join(bad)})",
                                  {"bad": bad}, context=s)
        if s.size != self.n_context:
            return None, NoAction(index, "wrong_length", f"context has {s.size} values, the model expects "
                                  f"{self.n_context} ({', '.join(self.context_names)})",
                                  {"got": int(s.size), "expected": self.n_context}, context=s)
        if names and list(names) != self.context_names:
            return None, NoAction(index, "wrong_names", f"context names {list(names)} differ from the model's "
                                  f"{self.context_names}", {"got": list(names)}, context=s)
        return s, None

    def check_joint_state(self, current, index: int = -1) -> tuple[tuple[np.ndarray, np.ndarray] | None,
                                                                   NoAction | None]:
        """The robot's joints' current positions and velocities (n,) each, or a NoAction ``no_joint_state``.

        Parameters
        ----------
        current : JointState or an object with ``names``, ``positions`` and optional ``velocities``
        index : int
            Request index of the NoAction.

        Returns
        -------
        state : (positions, velocities) or None
        no_action : NoAction or None
        """
        def refuse(why: str, details: dict | None = None):
            return None, NoAction(index, "no_joint_state", f"current joint state {why}", details or {})

        try:
            names = [str(n) for n in current.names]
            pos = np.asarray(current.positions, dtype=float).reshape(-1)
            vel = getattr(current, "velocities", None)
            vel = np.zeros(len(names)) if vel is None or len(vel) == 0 else np.asarray(vel, float).reshape(-1)
        except (AttributeError, TypeError, ValueError) as exc:
            return refuse(f"is not a joint state ({exc})")
        if len(pos) != len(names) or len(vel) != len(names):
            return refuse(f"has {len(names)} names, {len(pos)} positions and {len(vel)} velocities")
        where = {n: i for i, n in enumerate(names)}
        missing = [n for n in self.joint_names if n not in where]
        if missing:
            return refuse(f"lacks {', '.join(missing)}", {"missing": missing})
        rows = [where[n] for n in self.joint_names]
        q, v = pos[rows], vel[rows]
        bad = [n for n, x, y in zip(self.joint_names, q, v) if not (np.isfinite(x) and np.isfinite(y))]
        if bad:
            return refuse(f"has NaN or infinite values ({', '.join(bad)})", {"bad": bad})
        return (q, v), None

    # ------------------------------------------------------------------ acting
    def act(self, context, names: Sequence[str] | None = None, index: int | None = None,
            current: JointState | None = None) -> Action | NoAction:
        """One request.

        Parameters
        ----------
        context : array-like, shape (n_s,)
        names : sequence of str, optional
            The context's names, when the caller knows them: must be the model's, in its order.
        index : int, optional
            Request index (default: an internal counter of calls); picks the sample-mode draw.
        current : JointState, optional
            The arm's current state: the IK starts from it and the trajectory from it (an approach, then the
            motion). None: the cached seeds, the trajectory starts at the motion's first waypoint.

        Returns
        -------
        Action or NoAction
        """
        t0 = time.perf_counter()
        if index is None:
            index = self._count
        self._count = int(index) + 1
        s, bad = self.check_context(context, names, index)
        start = None
        if bad is None and current is not None:
            start, bad = self.check_joint_state(current, index)
            bad = None if bad is None else replace(bad, context=s)
        if bad is not None:
            return bad
        with np.errstate(over="ignore", invalid="ignore"):  # huge values: out of support, without warnings
            cond = self.model.policy.condition(s[None])
        return self._finish(s, cond, 0, index, t0, start)

    def act_batch(self, contexts, names: Sequence[str] | None = None, start_index: int | None = None,
                  current: JointState | None = None) -> list[Action | NoAction]:
        """Many contexts: one batched GMR, then IK per context. Equal to :meth:`act` on each row in order.

        Parameters
        ----------
        contexts : array-like, shape (B, n_s), or a list of B contexts
        names : sequence of str, optional
        start_index : int, optional
            Request index of the first row (default: the internal counter); row i is request start_index + i.
        current : JointState, optional
            The arm's current state, the start of every row's trajectory (as in :meth:`act`).

        Returns
        -------
        list of B Action or NoAction
        """
        t0 = time.perf_counter()
        first = self._count if start_index is None else int(start_index)
        rows = list(np.asarray(contexts, dtype=float)) if not isinstance(contexts, list) else contexts
        self._count = first + len(rows)
        out: list[Action | NoAction | None] = [None] * len(rows)
        good, S = [], []
        start, bad_state = (None, None) if current is None else self.check_joint_state(current)
        for i, row in enumerate(rows):
            s, bad = self.check_context(row, names, first + i)
            if bad is None and bad_state is not None:
                bad = replace(bad_state, index=first + i, context=s)
            if bad is not None:
                out[i] = bad
            else:
                good.append(i)
                S.append(s)
        if good:
            with np.errstate(over="ignore", invalid="ignore"):
                cond = self.model.policy.condition(np.stack(S))
            for j, i in enumerate(good):
                out[i] = self._finish(S[j], cond, j, first + i, t0 if j == 0 else time.perf_counter(), start)
        return out  # type: ignore[return-value]

    # ------------------------------------------------------------------ the steps of one request
    def _out_of_support(self, s: np.ndarray, cond, row: int, index: int, timings: dict) -> NoAction:
        m2 = np.where(np.isnan(cond.mahalanobis2[row]), np.inf, cond.mahalanobis2[row])
        k = int(np.argmin(m2))
        radius = self.model.policy.support_radius2
        return NoAction(index, "out_of_support",
                        f"context out of support: smallest squared Mahalanobis distance {m2[k]:.1f} "
                        f"(component {k}) > {radius:.1f} (chi-square level {self.model.support_level:g}, "
                        f"{self.n_context} values)",
                        {"mahalanobis2": m2.tolist(), "radius2": radius,
                         "responsibilities": cond.responsibilities[row].tolist()},
                        context=s, timings=timings)

    def _latent(self, cond, row: int, comp: int, index: int, draw: int = 0) -> np.ndarray:
        """The selected component's conditional mean, or in sample mode draw ``draw`` of request ``index``."""
        st = self.settings
        if st.mode == "mean":
            return np.array(cond.means[row, comp])
        key = [int(st.seed), int(index)] + ([int(draw)] if draw else [])
        z = np.random.default_rng(key).standard_normal((1, cond.means.shape[2]))
        return cond.draw(np.array([row]), np.array([comp]), z, st.exploration)[0]

    def _ik_failure(self, s: np.ndarray, Y: np.ndarray, path: IKResult, comp: int, index: int,
                    timings: dict) -> NoAction:
        st = self.settings
        t = int(path.failed_at)
        z = t / (len(Y) - 1)
        where = (f"waypoint {t + 1}/{len(Y)} (phase {z:.2f}, position [{Y[t, 0]:.3f}, {Y[t, 1]:.3f}, "
                 f"{Y[t, 2]:.3f}] m)")
        err = (f"position error {1e3 * path.position_error[t]:.1f} mm (tolerance {1e3 * st.pos_tol:g}), "
               f"orientation error {np.rad2deg(path.orientation_error[t]):.2f} deg "
               f"(tolerance {np.rad2deg(st.rot_tol):g})")
        details = {"waypoint": t, "phase": z, "position_error": float(path.position_error[t]),
                   "orientation_error": float(path.orientation_error[t]), "component": comp}
        if path.limited:
            return NoAction(index, "joint_limits", f"IK: {where} is reachable only outside the joint limits "
                            f"({err} inside them)", details, context=s, timings=timings)
        return NoAction(index, "ik_unreachable", f"IK unreachable: {where}, {err}", details, context=s,
                        timings=timings)

    def _limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Velocity and acceleration limits (n,) of the timing (inf: none)."""
        st = self.settings
        v = self.robot.velocity_limit * st.max_speed_ratio
        a = np.broadcast_to(np.asarray(st.max_acceleration, float), (self.robot.nq,))
        return np.where(v > 0, v, np.inf), np.where(a > 0, a, np.inf)

    def _timing_failure(self, f: TimingFailure, s: np.ndarray, comp: int, index: int, timings: dict,
                        what: str) -> NoAction:
        st = self.settings
        joint = self.joint_names[f.joint]
        if f.reason == "velocity_limits":
            limit = (f"{st.max_speed_ratio:g} x its URDF velocity limit "
                     f"({st.max_speed_ratio * self.robot.velocity_limit[f.joint]:.3g} rad/s)")
        else:
            limit = f"max_acceleration ({self._limits()[1][f.joint]:g} rad/s^2)"
        if math.isinf(f.needed):
            msg = f"{what}: {joint} already moves faster than {limit}"
        else:
            msg = (f"{what} needs {f.needed:.3g} s to keep {joint} within {limit}; allowed {f.allowed:g} s "
                   f"(duration {st.duration:g}, max_duration {st.max_duration:g})")
        return NoAction(index, f.reason, msg, {"needed": f.needed, "allowed": f.allowed, "joint": joint,
                                               "component": comp}, context=s, timings=timings)

    def _trajectory(self, Q: np.ndarray, start: tuple[np.ndarray, np.ndarray] | None
                    ) -> tuple[TimedPath | TimingFailure, str, float]:
        """The timed motion through the joint path Q, after the approach from ``start`` (q, qdot) when given;
        what failed ("" when nothing did) and the duration the motion alone needs (s)."""
        st = self.settings
        vmax, amax = self._limits()
        motion = time_path(Q, vmax, amax, st.duration, st.max_duration, st.ramp)
        needed = motion.needed if isinstance(motion, TimingFailure) else motion.duration
        if isinstance(motion, TimingFailure) or start is None:
            return motion, "the motion", needed
        spacing = st.duration / (st.n_waypoints - 1)
        move = approach(start[0], Q[0], vmax, amax, start[1], min_duration=spacing, spacing=spacing)
        if isinstance(move, TimingFailure):
            return move, "the approach from the current state", needed
        return join(move, motion), "", needed

    def _smoothed(self, path: IKResult, Y: np.ndarray) -> IKResult:
        """The path smoothed in its self-motion, its accelerations and velocities weighted by the limits over the
        nominal duration (:meth:`Clik.smooth_path`)."""
        st = self.settings
        vmax, amax = self._limits()
        P, R = split_pose_vectors(Y, self.reference)

        def fits(Q: np.ndarray) -> bool:  # the motion runs in the nominal duration: no more smoothing needed
            motion = time_path(Q, vmax, amax, st.duration, st.duration, st.ramp)
            return not isinstance(motion, TimingFailure)

        return self.ik.smooth_path(path, P, R, 1.0 / (amax * st.duration ** 2), 1.0 / (vmax * st.duration),
                                   st.smooth_iterations, settings=st.ik, good_enough=fits)

    def _timed(self, s: np.ndarray, cond, row: int, comp: int, latent: np.ndarray, Y: np.ndarray,
               path: IKResult, index: int, timings: dict, t0: float,
               start: tuple[np.ndarray, np.ndarray] | None) -> Action | NoAction:
        """Time the joint path (and the approach from ``start``) for the controller, within the limits; a path
        the limits would stretch is smoothed in its self-motion first (kept when it needs less time)."""
        st = self.settings
        t1 = time.perf_counter()
        timed, what, needed = self._trajectory(path.q, start)
        timings["timing_ms"] = 1e3 * (time.perf_counter() - t1)
        if st.smooth_iterations > 0 and not self.joint_space and needed > st.duration * (1.0 + 1e-9):
            t2 = time.perf_counter()
            smooth = self._smoothed(path, Y)
            if smooth is not path:
                timed2, what2, needed2 = self._trajectory(smooth.q, start)
                if needed2 < needed:
                    path, timed, what = smooth, timed2, what2
            timings["smooth_ms"] = 1e3 * (time.perf_counter() - t2)
        timings["total_ms"] = 1e3 * (time.perf_counter() - t0)
        if isinstance(timed, TimingFailure):
            return self._timing_failure(timed, s, comp, index, timings, what)
        urdf = np.where(self.robot.velocity_limit > 0, self.robot.velocity_limit, np.inf)
        amax = self._limits()[1]
        return Action(index=index, context=s, component=comp, responsibilities=np.array(cond.responsibilities[row]),
                      latent=latent, poses=Y, times=timed.times, positions=timed.positions,
                      velocities=timed.velocities, accelerations=timed.accelerations, joint_names=self.joint_names,
                      model_version=self.model_version, mode=st.mode,
                      max_position_error=float(path.position_error.max()),
                      max_orientation_error=float(path.orientation_error.max()),
                      ik_iterations=int(path.iterations.sum()),
                      speed_ratio=float(np.max(timed.peak_velocity / urdf)),
                      acceleration_ratio=float(np.max(timed.peak_acceleration / amax)),
                      motion_start=len(timed.times) - len(path.q), timings=timings)

    def _finish(self, s: np.ndarray, cond, row: int, index: int, t0: float,
                start: tuple[np.ndarray, np.ndarray] | None = None) -> Action | NoAction:
        """Steps 3-7 of a request whose context ``s`` is row ``row`` of the GMR result ``cond``; ``start`` the
        current (q, qdot) of the robot's joints, when known."""
        st = self.settings
        comp = int(cond.component[row])
        t1 = time.perf_counter()
        if comp < 0:
            return self._out_of_support(s, cond, row, index, {"condition_ms": 1e3 * (t1 - t0)})
        draws = st.max_draws if st.mode == "sample" else 1
        for k in range(draws):  # sample mode: the next draw when the robot cannot run this one
            out = self._run_draw(s, cond, row, comp, index, k, t0, start)
            if out.ok:
                return out
            if draws > 1:
                out.details["draws"] = k + 1
        return out

    def _run_draw(self, s: np.ndarray, cond, row: int, comp: int, index: int, draw: int, t0: float,
                  start: tuple[np.ndarray, np.ndarray] | None) -> Action | NoAction:
        """Steps 4-7 for one latent (the mean, or sample ``draw``): decode, IK, timing (``t0``: the request's
        start; ``condition_ms`` is the first draw's GMR time, 0 for the next draws)."""
        st = self.settings
        t1 = time.perf_counter()
        latent = self._latent(cond, row, comp, index, draw)
        Y = self.model.decoder(st.n_waypoints) @ latent  # (T, 6), and the hand's opening (T,) of a gripper DoF
        if not np.all(np.isfinite(Y)):
            return NoAction(index, "bad_trajectory", "the decoded end-effector trajectory is not finite",
                            context=s)
        opening = None
        if self.gripper_index is not None:  # the hand's opening, apart from the arm's DoFs
            opening, Y = Y[:, self.gripper_index].copy(), np.delete(Y, self.gripper_index, axis=1)
        out = self._arm_draw(s, cond, row, comp, index, draw, t0, t1, start, latent, Y)
        if out.ok:
            out.gripper = opening
        return out

    def _arm_draw(self, s: np.ndarray, cond, row: int, comp: int, index: int, draw: int, t0: float, t1: float,
                  start: tuple[np.ndarray, np.ndarray] | None, latent: np.ndarray, Y: np.ndarray
                  ) -> Action | NoAction:
        """Steps 5-7 of a draw whose arm DoFs decode to ``Y``: the joint path (joint-space model) or IK, timing."""
        st = self.settings
        if self.joint_space:
            return self._joint_path(s, cond, row, comp, latent, Y, index, draw, t0, t1, start)
        P, R = split_pose_vectors(Y, self.reference)
        t2 = time.perf_counter()
        if start is None:
            path = self.ik.solve_path(P, R, self.start_seeds[comp], (self.robot.q_home,), st.ik)
        else:
            path = self.ik.solve_path(P, R, start[0], (self.start_seeds[comp], self.robot.q_home), st.ik)
        t3 = time.perf_counter()
        timings = {"condition_ms": 1e3 * (t1 - t0) if draw == 0 else 0.0, "decode_ms": 1e3 * (t2 - t1),
                   "ik_ms": 1e3 * (t3 - t2)}
        if not path.success:
            return self._ik_failure(s, Y, path, comp, index, timings)
        return self._timed(s, cond, row, comp, latent, Y, path, index, timings, t0, start)

    def _joint_path(self, s: np.ndarray, cond, row: int, comp: int, latent: np.ndarray, Y: np.ndarray, index: int,
                    draw: int, t0: float, t1: float, start: tuple[np.ndarray, np.ndarray] | None
                    ) -> Action | NoAction:
        """Steps 5-7 of a joint-space model: the decoded path Y (T, n) is the joint path (a continuous joint's
        angles shifted by the whole turns that bring its start nearest the current state: the same poses, no full
        turn in the approach); inside the limits, then timed."""
        timings = {"condition_ms": 1e3 * (t1 - t0) if draw == 0 else 0.0,
                   "decode_ms": 1e3 * (time.perf_counter() - t1), "ik_ms": 0.0}
        unbounded = self.robot.unbounded
        if start is not None and unbounded.any():
            turns = np.round((start[0] - Y[0]) / (2.0 * np.pi))
            Y = Y + np.where(unbounded, 2.0 * np.pi * turns, 0.0)
        out = (Y < self.robot.lower - 1e-9) | (Y > self.robot.upper + 1e-9)
        if out.any():
            t, j = (int(v) for v in np.argwhere(out)[0])
            z = t / (len(Y) - 1)
            return NoAction(index, "joint_limits", f"waypoint {t + 1}/{len(Y)} (phase {z:.2f}): "
                            f"{self.joint_names[j]} at {Y[t, j]:.3f} is outside its limits "
                            f"[{self.robot.lower[j]:.3f}, {self.robot.upper[j]:.3f}]",
                            {"waypoint": t, "phase": z, "joint": self.joint_names[j], "component": comp},
                            context=s, timings=timings)
        T = len(Y)
        path = IKResult(np.array(Y, float), np.zeros(T), np.zeros(T), np.zeros(T, int), np.ones(T, bool), None)
        return self._timed(s, cond, row, comp, latent, Y, path, index, timings, t0, start)


def check_dof_names(dof_names: Sequence[str], joint_names: Sequence[str]) -> bool:
    """Whether a model's DoFs are the robot's joints (a joint-space model) rather than the pose vector.

    Parameters
    ----------
    dof_names : sequence of str
        The model's ``dof_names_``.
    joint_names : sequence of str
        The robot's joints, in order.

    Returns
    -------
    bool
        True: joint space; False: the pose vector ``x, y, z, rx, ry, rz``.

    Raises
    ------
    DrgmmInputError
        Names that are neither, in one line naming both.
    """
    names = [str(n) for n in dof_names]
    if names == list(POSE_DOF_NAMES):
        return False
    if names == [str(n) for n in joint_names]:
        return True
    raise DrgmmInputError(f"the model's DoFs ({', '.join(names)}) are neither the 6-DoF pose vector "
                          f"({', '.join(POSE_DOF_NAMES)}) nor the robot's joints ({', '.join(joint_names)})")


def load_policy(model_path, robot: RobotModel, settings: PolicySettings | None = None) -> Policy:
    """DrGmmModel.load + Policy (raises ModelFormatError / DrgmmInputError with one line).

    Parameters
    ----------
    model_path : str or PathLike
        The model file.
    robot : RobotModel
        The robot.
    settings : PolicySettings, optional
        Default settings when None.

    Returns
    -------
    Policy
    """
    return Policy(DrGmmModel.load(model_path), robot, settings)
