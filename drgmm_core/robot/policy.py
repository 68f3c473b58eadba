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
4. **decode** the end-effector trajectory on ``n_waypoints`` phase points, y_t = Psi_t^T Omega nu (eq. 4), with a
   decoding matrix cached per ``n_waypoints`` (equal to :meth:`DrGmmModel.trajectory` to rounding); the model's 6
   DoFs are a pose vector [p; r] of the controlled frame (:mod:`drgmm_core.robot.kinematics`: position and rotation vector
   relative to a reference orientation), turned into rotation matrices by one vectorised Rodrigues formula;
5. **IK** (:class:`Clik`): damped least-squares closed-loop IK (Levenberg-Marquardt damping, clamping plus an active
   set for the joint limits, a joint-limit avoidance task in the null space of the pose task; pinocchio with its
   own Data, about 1 step of ~35 us per waypoint on the feeding model) through the waypoints in order, each warm-started from the *extrapolation* of the two
   previous solutions (2 q_{t-1} - q_{t-2}, second-order accurate, so most waypoints need one step). The first
   waypoint starts from a seed cached when the policy is built: the IK solution of the start pose of each
   component's mean trajectory (then ``q_home``, then seeded random restarts). A waypoint that is not reached is
   retried from the previous solution; if it still fails the request ends there: ``joint_limits`` when the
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

import math
import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from ..errors import DrgmmInputError
from ..model.drgmm import DrGmmModel
from ..model.promp import phase
from .kinematics import (PANDA_ARM_JOINTS, PANDA_HOME, PANDA_TCP_FRAME, POS_TOL, ROT_TOL, RobotModel,
                    panda_urdf_path)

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
    "seed": (0, 2**31 - 1),
    "duration": (0.01, 3600.0),
    "n_waypoints": (2, 10000),
    "pos_tol": (1e-6, 0.1),
    "rot_tol": (1e-6, 0.5),
    "max_iter": (1, 1000),
    "max_iter_first": (1, 10000),
    "n_restarts": (0, 100),
    "damping": (0.0, 1.0),
    "max_step": (1e-3, 3.2),
    "null_gain": (0.0, 1.0),
    "max_speed_ratio": (0.0, 100.0),
    "exploration": (0.0, 10.0),
}


@dataclass(frozen=True)
class PolicySettings:
    """Settings of :class:`Policy`.

    mode : ``mean`` (conditional mean of the selected component) or ``sample`` (one draw from it);
    seed : sample-mode seed (draw ``index`` uses ``default_rng([seed, index])``) and the IK restarts' seed;
    duration : seconds from the first to the last waypoint; n_waypoints : points of the trajectory;
    pos_tol (m), rot_tol (rad) : IK acceptance per waypoint (the iteration aims at a tenth of them);
    max_iter : IK iterations per waypoint (warm-started); max_iter_first : for the first waypoint and retries;
    n_restarts : random restarts of the first waypoint; damping : Levenberg-Marquardt lambda^2 (its floor);
    max_step : largest joint change of one IK step (rad); null_gain : gain of the joint-limit avoidance in the
    null space of the pose task (0: none); max_speed_ratio : largest allowed joint speed as a
    fraction of the URDF velocity limits (0: no check); exploration : sample mode draws
    nu = mean + exploration * L z, L the Cholesky factor of the selected component's conditional covariance
    (1: the model's own distribution, as in the paper; smaller: less exploration noise).
    """

    mode: str = "mean"
    seed: int = 0
    duration: float = 10.0
    n_waypoints: int = 100
    pos_tol: float = POS_TOL
    rot_tol: float = ROT_TOL
    max_iter: int = 20
    max_iter_first: int = 200
    n_restarts: int = 8
    damping: float = 1e-6
    max_step: float = 0.25
    null_gain: float = 0.05
    max_speed_ratio: float = 1.0
    exploration: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise DrgmmInputError(f"mode must be one of {list(MODES)}, got {self.mode!r}")
        for f in fields(self):
            if f.name not in SETTING_RANGES:
                continue
            v = getattr(self, f.name)
            lo, hi = SETTING_RANGES[f.name]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise DrgmmInputError(f"{f.name} must be a number, got {v!r}")
            if not math.isfinite(float(v)) or not (lo <= v <= hi):
                raise DrgmmInputError(f"{f.name}={v!r} is outside [{lo:g}, {hi:g}]")
            if f.type in ("int", int):
                if int(v) != v:
                    raise DrgmmInputError(f"{f.name} must be an integer, got {v!r}")
                object.__setattr__(self, f.name, int(v))
            else:
                object.__setattr__(self, f.name, float(v))

    def replace(self, **changes: Any) -> "PolicySettings":
        return replace(self, **changes)


@dataclass
class Action:
    """A joint trajectory for one context: ``positions`` / ``velocities`` (T, n) at ``times`` (T,) seconds for
    ``joint_names``; ``poses`` (T, 6) the end-effector pose vectors it tracks; the GMR facts that produced it
    (``component``, ``weights`` h_k(s), ``latent`` nu); IK quality (largest position / orientation error, total
    iterations, joint speed ratio) and ``timings`` (ms)."""

    index: int
    context: np.ndarray
    component: int
    weights: np.ndarray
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


# ============================================================================ rotations
def rotation_vectors_to_matrices(r: np.ndarray) -> np.ndarray:
    """exp([r]_x) of rotation vectors (T, 3) -> (T, 3, 3), vectorised Rodrigues (Taylor terms near 0)."""
    r = np.asarray(r, float).reshape(-1, 3)
    th2 = np.einsum("ij,ij->i", r, r)
    th = np.sqrt(th2)
    small = th < 1e-4
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    K = np.zeros((len(r), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
    R = a[:, None, None] * K + b[:, None, None] * (K @ K)
    R[:, 0, 0] += 1.0
    R[:, 1, 1] += 1.0
    R[:, 2, 2] += 1.0
    return R


# ============================================================================ IK
@dataclass
class IKPath:
    """Joint path (t_done, n) of the waypoints solved so far; ``failed_at`` is None when all were reached."""

    q: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    failed_at: int | None
    limited: bool = False

    @property
    def success(self) -> bool:
        return self.failed_at is None


class Clik:
    """Fast damped least-squares CLIK for one controlled frame of a :class:`RobotModel` (its own pinocchio Data,
    so it never touches ``robot.data``).

    One iteration: e = log6(oMdes^-1 oMf(q)) (forward kinematics and the frame placement), its exact Jacobian
    Je = Jlog6 J with J = ``computeFrameJacobian`` (LOCAL), dq = -Je^T (Je Je^T + lambda^2 I)^-1 e plus the
    joint-limit avoidance gradient g = -null_gain (q - mid) / span^2 (times the mean span^2) projected into the
    damped null space of the task (one solve with two right-hand sides), on the joints not blocked at a limit
    (active set), at most ``max_step`` per joint, clamped to the limits. The step is kept when |e| decreases; else
    lambda^2 grows tenfold (Levenberg-Marquardt; the null-space term is dropped for the rest of the waypoint) and it
    shrinks back by 3 after a good step. The iteration stops within (tol_pos, tol_rot) or after ``max_iter``.
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.fid = robot.frame_id
        self.lower = np.array(robot.lower, float)
        self.upper = np.array(robot.upper, float)
        self.nq = robot.nq
        self._eye6 = np.eye(6)
        # limit avoidance: the gradient -(q - mid) / span^2, scaled by the mean span^2 (0 for unlimited joints)
        span = self.upper - self.lower
        finite = np.isfinite(span) & (span > 0)
        mean2 = float(np.mean(span[finite] ** 2)) if finite.any() else 1.0
        self._mid = np.where(finite, 0.5 * (self.lower + self.upper), 0.0)
        self._null_unit = np.where(finite, -mean2 / np.where(finite, span, 1.0) ** 2, 0.0)
        self._gscale: dict[float, np.ndarray] = {}
        inf = np.full(self.nq, np.inf)
        self._bounds = (self.lower, self.upper, self.lower + 1e-12, self.upper - 1e-12)
        self._no_bounds = (-inf, inf, -inf, inf)

    def solve_point(self, target: pin.SE3, q: np.ndarray, max_iter: int, tol_pos: float, tol_rot: float,
                    damping: float, max_step: float, null_gain: float = 0.0, limits: bool = True
                    ) -> tuple[np.ndarray, float, float, int]:
        """Iterate from q toward ``target`` until within (tol_pos, tol_rot) or ``max_iter``; returns q, the
        position error (m), the orientation error (rad) and the iterations used."""
        m, d, f = self.model, self.data, self.fid
        lo, hi, lo_eps, hi_eps = self._bounds if limits else self._no_bounds
        fk, place = pin.forwardKinematics, pin.updateFramePlacement
        cfj, log6, jlog6, solve, LOCAL = pin.computeFrameJacobian, pin.log6, pin.Jlog6, np.linalg.solve, pin.LOCAL
        tp2, tr2 = tol_pos * tol_pos, tol_rot * tol_rot
        fk(m, d, q)
        dM = target.actInv(place(m, d, f))  # a new SE3: computeFrameJacobian below overwrites data.oMi
        e = log6(dM).vector
        cost = float(e @ e)
        lam = damping
        use_null = null_gain > 0
        gscale = self._gscale.get(null_gain)
        if gscale is None:
            gscale = self._gscale.setdefault(null_gain, null_gain * self._null_unit)
        mid = self._mid
        rhs = np.empty((6, 2))
        it = 0
        while True:
            tr = dM.translation
            ep2 = float(tr @ tr)
            er2 = float(e[3:] @ e[3:])
            if (ep2 <= tp2 and er2 <= tr2) or it >= max_iter:
                break
            it += 1
            Je = jlog6(dM) @ cfj(m, d, q, f, LOCAL)
            A = Je @ Je.T
            A += lam * self._eye6
            if use_null:  # task step and the limit-avoidance gradient projected into the task's null space
                g = gscale * (q - mid)
                rhs[:, 0] = e
                rhs[:, 1] = Je @ g
                x = solve(A, rhs)
                dq = g - Je.T @ (x[:, 0] + x[:, 1])
            else:
                dq = -(Je.T @ solve(A, e))
            at_lo = q <= lo_eps
            at_hi = q >= hi_eps
            if at_lo.any() or at_hi.any():  # active set: drop the joints whose step points out of the limits
                active = np.ones(self.nq, bool)
                for _ in range(3):
                    blocked = active & ((at_lo & (dq < 0)) | (at_hi & (dq > 0)))
                    if not blocked.any():
                        break
                    active &= ~blocked
                    Ja = Je * active  # zero columns: no step for the blocked joints
                    A = Ja @ Ja.T
                    A += lam * self._eye6
                    dq = -(Ja.T @ solve(A, e))
            big = float(np.max(np.abs(dq)))
            if big > max_step:
                dq *= max_step / big
            qn = np.minimum(np.maximum(q + dq, lo), hi)
            fk(m, d, qn)
            dMn = target.actInv(place(m, d, f))
            en = log6(dMn).vector
            cn = float(en @ en)
            if cn < cost:
                q, dM, e, cost = qn, dMn, en, cn
                lam = max(lam / 3.0, damping)
            else:
                use_null = False
                lam *= 10.0
                if lam > 1e2:
                    break
        return q, math.sqrt(ep2), math.sqrt(er2), it

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.2) -> np.ndarray:
        lo, hi = self.lower + margin, self.upper - margin
        return lo + rng.random(self.nq) * (hi - lo)

    def solve_path(self, P: np.ndarray, R: np.ndarray, q0: np.ndarray, s: PolicySettings,
                   seeds: Sequence[np.ndarray] = ()) -> IKPath:
        """Waypoints (P (T, 3), R (T, 3, 3)) in order; the first from q0, then ``seeds``, then ``n_restarts``
        random configurations (``default_rng(s.seed)``); the others from the extrapolated previous solutions
        (retried from the previous solution itself with ``max_iter_first`` when that fails). Stops at the first
        waypoint that cannot be reached."""
        T = len(P)
        Q = np.empty((T, self.nq))
        pe, re, iters = np.empty(T), np.empty(T), np.zeros(T, int)
        cp, cr = 0.1 * s.pos_tol, 0.1 * s.rot_tol
        lo, hi = self.lower, self.upper

        def solve(target, start, n_iter, limits=True):
            return self.solve_point(target, start, n_iter, cp, cr, s.damping, s.max_step, s.null_gain, limits)

        def score(ep, er):
            return ep / s.pos_tol + er / s.rot_tol

        for t in range(T):
            target = pin.SE3(R[t], P[t])
            if t == 0:
                q, ep, er, it = solve(target, q0, s.max_iter_first)
                if not (ep <= s.pos_tol and er <= s.rot_tol):
                    starts = [np.asarray(x, float) for x in seeds]
                    rng = np.random.default_rng(s.seed)
                    starts += [self.random_configuration(rng) for _ in range(s.n_restarts)]
                    for start in starts:
                        qr, epr, err, itr = solve(target, start, s.max_iter_first)
                        it += itr
                        if score(epr, err) < score(ep, er):
                            q, ep, er = qr, epr, err
                        if ep <= s.pos_tol and er <= s.rot_tol:
                            break
            else:
                start = Q[t - 1] if t == 1 else np.minimum(np.maximum(2.0 * Q[t - 1] - Q[t - 2], lo), hi)
                q, ep, er, it = solve(target, start, s.max_iter)
                if not (ep <= s.pos_tol and er <= s.rot_tol):  # retry from the previous solution, longer
                    q2, ep2, er2, it2 = solve(target, Q[t - 1], s.max_iter_first)
                    it += it2
                    if score(ep2, er2) < score(ep, er):
                        q, ep, er = q2, ep2, er2
            Q[t], pe[t], re[t], iters[t] = q, ep, er, it
            if not (ep <= s.pos_tol and er <= s.rot_tol):
                # would the waypoint be reached without the joint limits?
                _, epf, erf, _ = solve(target, q0 if t == 0 else Q[t - 1], s.max_iter_first, limits=False)
                limited = epf <= s.pos_tol and erf <= s.rot_tol
                return IKPath(Q[: t + 1], pe[: t + 1], re[: t + 1], iters[: t + 1], t, limited)
        return IKPath(Q, pe, re, iters, None)


# ============================================================================ robot
#: no tool: control the tip frame itself
NO_TOOL = (0.0,) * 6


def tool_offset_se3(xyzrpy: Sequence[float]) -> pin.SE3:
    """[x, y, z, roll, pitch, yaw] -> SE3 (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    v = np.asarray(xyzrpy, float).reshape(-1)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise DrgmmInputError(f"a tool offset is 6 finite values [x, y, z, roll, pitch, yaw], got {list(v)}")
    return pin.SE3(pin.rpy.rpyToMatrix(float(v[3]), float(v[4]), float(v[5])), v[:3].copy())


def build_robot(urdf_path: str | None = None, tip_frame: str = PANDA_TCP_FRAME,
                joint_names: Sequence[str] = PANDA_ARM_JOINTS, tool_offset: Sequence[float] = NO_TOOL,
                tool_frame: str = "tool", q_home: Sequence[float] | None = PANDA_HOME) -> RobotModel:
    """The controlled robot from the policy node's parameters: ``urdf_path`` (None/"" = the Panda of
    example-robot-data), the joints to control (the others locked at the neutral configuration), the tip frame,
    a tool rigidly attached to it (``tool_offset`` [x, y, z, roll, pitch, yaw] in the tip frame; all zeros = control
    the tip frame itself) and the home configuration (the Panda default, ignored when its length is not the number
    of joints and it is the Panda default: the neutral configuration then)."""
    path = panda_urdf_path() if not urdf_path else urdf_path
    if not Path(path).is_file():  # before pinocchio, whose parser prints its own lines
        raise DrgmmInputError(f"URDF {path}: no such file")
    joints = list(joint_names)
    if not joints:
        raise DrgmmInputError("joint_names is empty")
    off = np.asarray(tool_offset, float).reshape(-1)
    se3 = None if off.shape == (6,) and not off.any() else tool_offset_se3(off)
    home = None if q_home is None else np.asarray(q_home, float).reshape(-1)
    if home is not None and home.shape != (len(joints),):
        if home.shape == PANDA_HOME.shape and np.array_equal(home, PANDA_HOME):
            home = None
        else:
            raise DrgmmInputError(f"q_home has {home.size} values for {len(joints)} joints")
    try:
        return RobotModel.from_urdf(path, tip_frame, joints, tool_offset=se3, tool_frame=tool_frame, q_home=home)
    except DrgmmInputError:
        raise
    except (OSError, ValueError, RuntimeError) as exc:  # pinocchio's URDF parser errors
        raise DrgmmInputError(f"cannot build the robot from {path}: {str(exc).strip().splitlines()[0]}") from None


# ============================================================================ policy
class Policy:
    """A DR-GMM feeding-style policy on a robot: see the module docstring.

    Parameters
    ----------
    model : a fitted :class:`DrGmmModel` whose DoFs are a 6-D pose vector [x, y, z, rx, ry, rz].
    robot : the :class:`RobotModel` whose controlled frame the trajectories are for.
    settings : :class:`PolicySettings` (may be replaced later: ``policy.settings = ...``).
    reference : reference orientation R_ref of the pose vectors (default identity).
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
        self._decoders: dict[int, np.ndarray] = {}
        self._count = 0
        self._omega3 = np.asarray(model.dr_.omega_, float).reshape(model.n_dofs_, model.basis_.n_basis, -1)
        # warm the GMR conditioner (built on the first call) with the first component's context mean
        self.model.policy.condition(model.gmm_.means[:1, : self.n_context])
        self.start_seeds = self._start_seeds()

    # ------------------------------------------------------------------ caches
    def decoder(self, n_waypoints: int) -> np.ndarray:
        """D (T, 6, M): y_t = D[t] nu, cached per number of waypoints."""
        D = self._decoders.get(int(n_waypoints))
        if D is None:
            Phi = self.model.basis_(phase(int(n_waypoints)))
            D = np.ascontiguousarray(np.einsum("tb,dbm->tdm", Phi, self._omega3))
            self._decoders[int(n_waypoints)] = D
        return D

    def _start_seeds(self) -> np.ndarray:
        """IK of the start pose of every component's mean trajectory (K, n), from ``q_home`` with restarts;
        ``q_home`` where it fails. These warm-start the first waypoint of every request."""
        K = self.model.gmm_.n_components
        nu = self.model.gmm_.means[:, self.n_context:]
        D0 = self.decoder(2)[0]  # phase 0
        Y0 = nu @ D0.T  # (K, 6)
        R0 = self._rotations(Y0[:, 3:])
        s = self.settings
        seeds = np.tile(self.robot.q_home, (K, 1))
        for k in range(K):
            if not np.all(np.isfinite(Y0[k])):
                continue
            path = self.ik.solve_path(Y0[k:k + 1, :3], R0[k:k + 1], self.robot.q_home,
                                      s.replace(n_restarts=max(s.n_restarts, 16)))
            if path.success:
                seeds[k] = path.q[0]
        return seeds

    def _rotations(self, r: np.ndarray) -> np.ndarray:
        R = rotation_vectors_to_matrices(r)
        return R if self.reference is None else self.reference @ R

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
        """One request: an :class:`Action` or a :class:`NoAction` (never raises on bad input). ``index`` (default:
        an internal counter of calls) picks the sample-mode draw."""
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
        """Many contexts (B, n_s): one batched GMR, then IK per context; request indices start_index + i.
        Equal to calling :meth:`act` on each row in order, to rounding."""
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

    def _finish(self, s: np.ndarray, cond, row: int, index: int, t0: float) -> Action | NoAction:
        st = self.settings
        comp = int(cond.component[row])
        weights = np.array(cond.weights[row])
        t1 = time.perf_counter()
        if comp < 0:
            maha = np.where(np.isnan(cond.maha[row]), np.inf, cond.maha[row])
            k = int(np.argmin(maha))
            radius = self.model.policy.support_radius2
            return NoAction(index, "out_of_support",
                            f"context out of support: smallest squared Mahalanobis distance {maha[k]:.1f} "
                            f"(component {k}) > {radius:.1f} (chi-square level {self.model.support_level:g}, "
                            f"{self.n_context} values)",
                            {"mahalanobis2": maha.tolist(), "radius2": radius, "weights": weights.tolist()},
                            context=s, timings={"condition_ms": 1e3 * (t1 - t0)})
        if st.mode == "mean":
            latent = np.array(cond.means[row, comp])
        else:
            rng = np.random.default_rng([int(st.seed), int(index)])
            z = rng.standard_normal(cond.means.shape[2])
            latent = cond.means[row, comp] + st.exploration * (cond.chols[comp] @ z)
        D = self.decoder(st.n_waypoints)
        Y = D @ latent  # (T, 6)
        if not np.all(np.isfinite(Y)):
            return NoAction(index, "bad_trajectory", "the decoded end-effector trajectory is not finite",
                            context=s)
        R = self._rotations(Y[:, 3:])
        t2 = time.perf_counter()
        seeds = [self.robot.q_home]
        path = self.ik.solve_path(Y[:, :3], R, self.start_seeds[comp], st, seeds)
        t3 = time.perf_counter()
        timings = {"condition_ms": 1e3 * (t1 - t0), "decode_ms": 1e3 * (t2 - t1), "ik_ms": 1e3 * (t3 - t2)}
        if not path.success:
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
        Q = path.q
        times = np.linspace(0.0, float(st.duration), len(Q))
        V = np.gradient(Q, times, axis=0)
        ratio = self.robot.speed_ratio(Q, st.duration)
        timings["total_ms"] = 1e3 * (time.perf_counter() - t0)
        if st.max_speed_ratio > 0 and ratio > st.max_speed_ratio:
            return NoAction(index, "velocity_limits", f"joint speeds reach {ratio:.2f} x the URDF velocity limits "
                            f"over {st.duration:g} s (allowed {st.max_speed_ratio:g}); raise the duration",
                            {"speed_ratio": ratio, "component": comp}, context=s, timings=timings)
        return Action(index=index, context=s, component=comp, weights=weights, latent=latent, poses=Y, times=times,
                      positions=Q, velocities=V, joint_names=self.joint_names, model_version=self.model_version,
                      mode=st.mode, max_position_error=float(path.position_error.max()),
                      max_orientation_error=float(path.orientation_error.max()),
                      ik_iterations=int(path.iterations.sum()), speed_ratio=ratio, timings=timings)


def load_policy(model_path, robot: RobotModel, settings: PolicySettings | None = None) -> Policy:
    """DrGmmModel.load + Policy (raises ModelFormatError / DrgmmInputError with one line)."""
    return Policy(DrGmmModel.load(model_path), robot, settings)
