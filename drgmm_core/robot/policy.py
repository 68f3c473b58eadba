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
   y_t = D[t] nu (eq. 4; ``DrGmmModel.decoder``, cached per ``n_waypoints``); the model's 6 DoFs are a pose vector
   [p; r] of the controlled frame (:mod:`drgmm_core.robot.kinematics`: position and rotation vector relative to a
   reference orientation), turned into rotation matrices by the one vectorised Rodrigues formula
   (:func:`~drgmm_core.robot.kinematics.split_pose_vectors`);
5. **IK** (:class:`drgmm_core.robot.ik.Clik`, the one CLIK of drgmm_core; its own pinocchio Data, about 1 step
   of ~35 us per waypoint on the feeding model) through the waypoints in order, each warm-started from the
   *extrapolation* of the two previous solutions. The first waypoint starts from a seed cached when the policy is
   built: the IK solution of the start pose of each component's mean trajectory (then ``q_home``, then seeded
   random restarts). If a waypoint cannot be reached the request ends there: ``joint_limits`` when the
   waypoint is reachable without the limits, ``ik_unreachable`` otherwise;
6. **time** the path uniformly over ``duration`` seconds, velocities by finite differences (``numpy.gradient``),
   and check the joint speeds against the URDF velocity limits (``max_speed_ratio``; 0 disables the check):
   ``velocity_limits``.

The result is an :class:`Action` or a :class:`NoAction` (``reason`` is one of :data:`REASONS`, ``message`` one line
for a log). Nothing here raises on bad *input*; bad *settings* raise :class:`DrgmmInputError`.

Deterministic: an action depends only on the model, the robot, the settings, the context and (in sample mode) the
request index; never on earlier requests (the IK warm start of a request comes from the cached seeds, not from the
previous request).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace
from typing import Any, Sequence

import numpy as np

from ..errors import DrgmmInputError
from ..model.drgmm import DrGmmModel
from .ik import IK_RANGES, Clik, IKResult, IKSettings, check_ranges
from .kinematics import RobotModel, split_pose_vectors
from .trajectory import Trajectory

MODES = ("mean", "sample")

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
    "velocity_limits": "the joint path is too fast for the URDF velocity limits over the duration",
}

#: the numeric settings and their ranges (the ROS node declares its parameters with these)
SETTING_RANGES: dict[str, tuple[float, float]] = {
    **IK_RANGES,
    "duration": (0.01, 3600.0),
    "n_waypoints": (2, 10000),
    "max_speed_ratio": (0.0, 100.0),
    "exploration": (0.0, 10.0),
}

_IK = IKSettings()  # the IK defaults (frozen); the policy extrapolates the warm starts (the default)


@dataclass(frozen=True)
class PolicySettings:
    """Settings of :class:`Policy` (validated against :data:`SETTING_RANGES`).

    Parameters
    ----------
    mode : {"mean", "sample"}
        The conditional mean of the selected component, or one draw from it.
    seed : int
        Sample-mode seed (draw ``index`` uses ``default_rng([seed, index])``) and the IK restarts' seed.
    duration : float
        Seconds from the first to the last waypoint.
    n_waypoints : int
        Points of the trajectory.
    pos_tol, rot_tol, max_iter, max_iter_first, n_restarts, damping, max_step, null_gain : float or int
        The IK settings (:class:`drgmm_core.robot.ik.IKSettings`, same names and defaults).
    max_speed_ratio : float
        Largest allowed joint speed as a fraction of the URDF velocity limits (0: no check).
    exploration : float
        Sample mode draws nu = mean + exploration * L z, L the Cholesky factor of the selected component's
        conditional covariance (1: the model's own distribution, as in the paper; smaller: less noise).

    Attributes
    ----------
    ik : IKSettings
        The IK part of these settings (``seed`` included), what :class:`Policy` passes to its :class:`Clik`.
    """

    mode: str = "mean"
    seed: int = _IK.seed
    duration: float = 10.0
    n_waypoints: int = 100
    pos_tol: float = _IK.pos_tol
    rot_tol: float = _IK.rot_tol
    max_iter: int = _IK.max_iter
    max_iter_first: int = _IK.max_iter_first
    n_restarts: int = _IK.n_restarts
    damping: float = _IK.damping
    max_step: float = _IK.max_step
    null_gain: float = _IK.null_gain
    max_speed_ratio: float = 1.0
    exploration: float = 1.0
    ik: IKSettings = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise DrgmmInputError(f"mode must be one of {list(MODES)}, got {self.mode!r}")
        check_ranges(self, SETTING_RANGES)
        object.__setattr__(self, "ik", IKSettings(**{name: getattr(self, name) for name in _IK_FIELDS}))

    def replace(self, **changes: Any) -> "PolicySettings":
        return replace(self, **changes)


#: the IK settings a PolicySettings sets (all but ``extrapolate``)
_IK_FIELDS = tuple(f.name for f in fields(IKSettings) if f.name in {g.name for g in fields(PolicySettings)})


@dataclass
class Action:
    """A joint trajectory for one context: ``positions`` / ``velocities`` (T, n) at ``times`` (T,) seconds for
    ``joint_names``; ``poses`` (T, 6) the end-effector pose vectors it tracks; the GMR facts that produced it
    (``component``, ``responsibilities`` h_k(s), ``latent`` nu); IK quality (largest position / orientation error, total
    iterations, joint speed ratio) and ``timings`` (ms)."""

    index: int
    context: np.ndarray
    component: int
    responsibilities: np.ndarray
    latent: np.ndarray
    poses: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    joint_names: list[str]
    model_version: int
    mode: str
    max_position_error: float
    max_orientation_error: float
    ik_iterations: int
    speed_ratio: float
    timings: dict[str, float] = field(default_factory=dict)
    ok: bool = True

    @property
    def duration(self) -> float:
        return float(self.times[-1])


@dataclass
class NoAction:
    """No trajectory: ``reason`` (a key of :data:`REASONS`), a one-line ``message`` and ``details``."""

    index: int
    reason: str
    message: str
    details: dict[str, Any] = field(default_factory=dict)
    context: np.ndarray | None = None
    timings: dict[str, float] = field(default_factory=dict)
    ok: bool = False


# ============================================================================ policy
class Policy:
    """A DR-GMM policy on a robot: context -> GMR -> latent -> pose trajectory -> joint trajectory (module docstring).

    Parameters
    ----------
    model : DrGmmModel
        Fitted, with 6 DoFs: a pose vector [x, y, z, rx, ry, rz] of the robot's controlled frame.
    robot : RobotModel
        The robot whose controlled frame the trajectories are for.
    settings : PolicySettings, optional
        May be replaced later (``policy.settings = ...``); the next request uses them.
    reference : ndarray, shape (3, 3), optional
        Reference orientation R_ref of the pose vectors (default identity).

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

    Notes
    -----
    :meth:`act` and :meth:`act_batch` return an :class:`Action` (positions / velocities (T, n) at times (T,)) or a
    :class:`NoAction` (``reason`` in :data:`REASONS`); they never raise on bad input.
    """

    def __init__(self, model: DrGmmModel, robot: RobotModel, settings: PolicySettings | None = None,
                 reference: np.ndarray | None = None) -> None:
        if not hasattr(model, "gmm_"):
            raise DrgmmInputError("the model is not fitted")
        if model.n_dofs_ != 6:
            raise DrgmmInputError(f"the policy needs a model of 6-DoF pose vectors (x, y, z, rx, ry, rz); this "
                                  f"model has {model.n_dofs_} DoFs ({', '.join(model.dof_names_)})")
        self.model = model
        self.robot = robot
        self.settings = settings if settings is not None else PolicySettings()
        self.reference = None if reference is None else np.asarray(reference, float).reshape(3, 3)
        self.ik = Clik(robot)
        self.context_names = list(model.context_names_)
        self.n_context = int(model.n_context_)
        self.model_version = int(model.version_)
        self.joint_names = list(robot.joint_names)
        self._count = 0
        # warm the GMR conditioner (built on the first call) with the first component's context mean
        self.model.policy.condition(model.gmm_.means[:1, : self.n_context])
        self.start_seeds = self._start_seeds()

    def _start_seeds(self) -> np.ndarray:
        """IK of the start pose of every component's mean trajectory (K, n), from ``q_home`` with restarts;
        ``q_home`` where it fails. These warm-start the first waypoint of every request."""
        nu = self.model.gmm_.means[:, self.n_context:]
        Y0 = nu @ self.model.decoder(2)[0].T  # (K, 6): phase 0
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
        """The context as (n_s,) floats, or a NoAction saying what is wrong with it."""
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

    # ------------------------------------------------------------------ acting
    def act(self, context, names: Sequence[str] | None = None, index: int | None = None) -> Action | NoAction:
        """One request.

        Parameters
        ----------
        context : array-like, shape (n_s,)
        names : sequence of str, optional
            The context's names, when the caller knows them: must be the model's, in its order.
        index : int, optional
            Request index (default: an internal counter of calls); picks the sample-mode draw.

        Returns
        -------
        Action or NoAction
        """
        t0 = time.perf_counter()
        if index is None:
            index = self._count
        self._count = int(index) + 1
        s, bad = self.check_context(context, names, index)
        if bad is not None:
            return bad
        with np.errstate(over="ignore", invalid="ignore"):  # huge values: out of support, without warnings
            cond = self.model.policy.condition(s[None])
        return self._finish(s, cond, 0, index, t0)

    def act_batch(self, contexts, names: Sequence[str] | None = None, start_index: int | None = None
                  ) -> list[Action | NoAction]:
        """Many contexts: one batched GMR, then IK per context. Equal to :meth:`act` on each row in order.

        Parameters
        ----------
        contexts : array-like, shape (B, n_s), or a list of B contexts
        names : sequence of str, optional
        start_index : int, optional
            Request index of the first row (default: the internal counter); row i is request start_index + i.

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
        for i, row in enumerate(rows):
            s, bad = self.check_context(row, names, first + i)
            if bad is not None:
                out[i] = bad
            else:
                good.append(i)
                S.append(s)
        if good:
            with np.errstate(over="ignore", invalid="ignore"):
                cond = self.model.policy.condition(np.stack(S))
            for j, i in enumerate(good):
                out[i] = self._finish(S[j], cond, j, first + i, t0 if j == 0 else time.perf_counter())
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

    def _latent(self, cond, row: int, comp: int, index: int) -> np.ndarray:
        """The selected component's conditional mean, or in sample mode draw ``index`` from it."""
        st = self.settings
        if st.mode == "mean":
            return np.array(cond.means[row, comp])
        z = np.random.default_rng([int(st.seed), int(index)]).standard_normal((1, cond.means.shape[2]))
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

    def _timed(self, s: np.ndarray, cond, row: int, comp: int, latent: np.ndarray, Y: np.ndarray,
               path: IKResult, index: int, timings: dict, t0: float) -> Action | NoAction:
        """Time the joint path uniformly over the duration and check its joint speeds."""
        st = self.settings
        Q = path.q
        timed = Trajectory.uniform(self.joint_names, Q, st.duration)
        times, V = timed.times, timed.velocities
        ratio = self.robot.speed_ratio(Q, st.duration)
        timings["total_ms"] = 1e3 * (time.perf_counter() - t0)
        if st.max_speed_ratio > 0 and ratio > st.max_speed_ratio:
            return NoAction(index, "velocity_limits", f"joint speeds reach {ratio:.2f} x the URDF velocity limits "
                            f"over {st.duration:g} s (allowed {st.max_speed_ratio:g}); raise the duration",
                            {"speed_ratio": ratio, "component": comp}, context=s, timings=timings)
        return Action(index=index, context=s, component=comp, responsibilities=np.array(cond.responsibilities[row]),
                      latent=latent, poses=Y, times=times, positions=Q, velocities=V, joint_names=self.joint_names,
                      model_version=self.model_version, mode=st.mode,
                      max_position_error=float(path.position_error.max()),
                      max_orientation_error=float(path.orientation_error.max()),
                      ik_iterations=int(path.iterations.sum()), speed_ratio=ratio, timings=timings)

    def _finish(self, s: np.ndarray, cond, row: int, index: int, t0: float) -> Action | NoAction:
        """Steps 3-6 of a request whose context ``s`` is row ``row`` of the GMR result ``cond``."""
        st = self.settings
        comp = int(cond.component[row])
        t1 = time.perf_counter()
        if comp < 0:
            return self._out_of_support(s, cond, row, index, {"condition_ms": 1e3 * (t1 - t0)})
        latent = self._latent(cond, row, comp, index)
        Y = self.model.decoder(st.n_waypoints) @ latent  # (T, 6)
        if not np.all(np.isfinite(Y)):
            return NoAction(index, "bad_trajectory", "the decoded end-effector trajectory is not finite",
                            context=s)
        P, R = split_pose_vectors(Y, self.reference)
        t2 = time.perf_counter()
        path = self.ik.solve_path(P, R, self.start_seeds[comp], (self.robot.q_home,), st.ik)
        t3 = time.perf_counter()
        timings = {"condition_ms": 1e3 * (t1 - t0), "decode_ms": 1e3 * (t2 - t1), "ik_ms": 1e3 * (t3 - t2)}
        if not path.success:
            return self._ik_failure(s, Y, path, comp, index, timings)
        return self._timed(s, cond, row, comp, latent, Y, path, index, timings, t0)


def load_policy(model_path, robot: RobotModel, settings: PolicySettings | None = None) -> Policy:
    """DrGmmModel.load + Policy (raises ModelFormatError / DrgmmInputError with one line)."""
    return Policy(DrGmmModel.load(model_path), robot, settings)
