"""The one closed-loop inverse kinematics (CLIK) of drgmm_core: a joint path through end-effector waypoints.

Every user of IK runs this solver with its settings (:class:`IKSettings`): the on-robot policy
(:mod:`drgmm_core.robot.policy`), the feeding experiment's demonstration feasibility and IK success rate, the
tests. This is the only module of drgmm_core that calls Pinocchio's frame Jacobian.

One iteration (:meth:`Clik.solve_point`)
----------------------------------------
The 6-D error e = log6(oMdes^-1 oMf(q)) (a twist in the *local* frame of the controlled frame) and its exact
Jacobian Je = Jlog6(.) J, J = ``computeFrameJacobian`` in ``pin.LOCAL``; the damped least-squares step
dq = -Je^T (Je Je^T + lambda^2 I)^-1 e plus the joint-limit avoidance gradient g = -null_gain (q - mid) / span^2
(times the mean span^2; 0 for unlimited joints) projected into the damped null space of the task (one solve with
two right-hand sides). Joint limits: clamping plus an active set (a joint at a limit whose step points outward
is dropped from the Jacobian, up to three rounds). At most ``max_step`` rad per joint. The step is kept when
|e| decreases; otherwise lambda^2 grows tenfold (Levenberg-Marquardt, which keeps the iteration stable at the
border of the workspace; the null-space term is dropped for the rest of the waypoint) and it shrinks back by 3
after a good step. The iteration stops within a tenth of the tolerances, after ``max_iter`` steps, or when
lambda^2 exceeds 100.

A path (:meth:`Clik.solve_path`)
--------------------------------
Waypoints are solved in order. The first starts from ``q0`` (default ``q_home``), then from the caller's
``seeds``, then from ``n_restarts`` random configurations (``default_rng(seed)``, drawn ``RESTART_MARGIN`` rad
inside the limits), each with ``max_iter_first`` iterations, keeping the best. Every later waypoint starts, with
``max_iter`` iterations, from the *extrapolation* of the two previous solutions (2 q_{t-1} - q_{t-2}, second-order
accurate, so most waypoints need one step: the policy's setting) or, with ``extrapolate=False``, from the previous
solution itself; it is retried from the previous solution with ``max_iter_first`` when that fails. Either way
the joint path follows one IK branch; the extrapolation also carries on any self-motion of a redundant arm
(joints moving without moving the frame) from waypoint to waypoint, which the previous-solution start damps out
(the feeding demonstrations' feasibility check uses it: it judges the demonstration, not the warm start).

Smoothing a path in the self-motion (:meth:`Clik.smooth_path`)
--------------------------------------------------------------
A path solved waypoint by waypoint can be smooth in the task and still jerk in the joints: when a joint runs into
its limit, the others take over the motion it can no longer make within a few waypoints (a burst of self-motion),
and the timing must then stretch the whole motion to keep that burst within the acceleration limit. With one
degree of redundancy (7 joints, a 6-D pose task: the Panda) every waypoint may move along its null-space direction
n_t without moving the frame; ``smooth_path`` chooses those moves s_t (one scalar per waypoint) to minimise the
joint accelerations and velocities of the whole path, each scaled by its joint's limit, in closed form: a linear
least-squares problem in s (second and first differences of Q + s n) whose joint-limit constraints are bounds on
each s_t alone (scipy's ``lsq_linear``), inside a trust region; then every waypoint goes back onto its pose with
the CLIK (the null-space move is exact only to first order). A step is kept when every waypoint is still reached
and the cost fell (otherwise the trust region halves). docs/derivations.md section 8 derives it. With k = n - 6 >= 2
redundant degrees each waypoint moves by N_t x_t over an orthonormal null-space basis N_t (n, k): the same cost,
a sparse bounded least-squares problem in the T k coefficients, |x_tj| within the trust region and the joint
limits kept by clamping before the CLIK pass (section 10). A 6-joint arm has no self-motion: its path is returned
as it is.

A waypoint is *reached* when its position error is within ``pos_tol`` (1 mm) and its orientation error within
``rot_tol`` (1 degree); joints never leave their limits. An unreachable pose is reported (:class:`IKResult`),
never raised; for the first unreached waypoint the result also says whether it would be reached without the
joint limits (``limited``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import pinocchio as pin
from scipy.linalg import cholesky_banded, solveh_banded
from scipy.optimize import lsq_linear
from scipy.sparse import dia_matrix
from scipy.sparse.linalg import spsolve_triangular

from ..errors import DrgmmInputError
from .ik_settings import POS_TOL, ROT_TOL, IKSettings  # noqa: F401  (re-exported: the solver's settings)
from .kinematics import RobotModel

#: random restarts are drawn this far (rad) inside the joint limits
RESTART_MARGIN = 0.2

_FRAMES = {"local": pin.LOCAL, "world": pin.WORLD, "aligned": pin.LOCAL_WORLD_ALIGNED}


def _difference_bands(T: int) -> np.ndarray:
    """The upper bands (solveh_banded's form: row 2 - k holds diagonal k, right-aligned) of the Gram matrices of
    the second and first differences at uniform phase over T points: (2, 3, T), [Delta2^T Delta2, Delta^T Delta],
    Delta2 = (T - 1)^2 [1 -2 1], Delta = (T - 1) [-1 1] (docs/derivations.md 8)."""
    m = T - 1
    t = np.arange(T)
    out = np.zeros((2, 3, T))
    for j, (c, rows) in enumerate((((1.0, -2.0, 1.0), T - 2), ((-1.0, 1.0), T - 1))):
        scale = float(m) ** (2 * (len(c) - 1))  # (m^2)^2 and m^2
        for k in range(len(c)):
            # (D^T D)[t, t + k] = sum over rows r = t - i (0 <= r < rows) of c_i c_{i+k}
            band = sum(c[i] * c[i + k] * ((t - i >= 0) & (t - i < rows)) for i in range(len(c) - k))
            out[j, 2 - k, k:] = scale * band[:T - k]
    return out


#: paths up to this many waypoints solve a bounded step with dense matrices (exact, fast); longer ones sparse
DENSE_MAX_WAYPOINTS = 1000


def _bounded_move(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """argmin x^T H x + 2 g^T x over lo <= x <= hi, H banded ((3, T), positive definite): with H = U^T U (banded
    Cholesky) the least-squares problem min |U x + U^-T g|^2 within the bounds (scipy's lsq_linear; dense up to
    :data:`DENSE_MAX_WAYPOINTS` unknowns, sparse beyond)."""
    T = len(g)
    U = dia_matrix((cholesky_banded(H), [2, 1, 0]), shape=(T, T)).tocsr()
    y = spsolve_triangular(U.T.tocsr(), g, lower=True)
    if T <= DENSE_MAX_WAYPOINTS:
        return lsq_linear(U.toarray(), -y, bounds=(lo, hi), method="trf").x
    return lsq_linear(U, -y, bounds=(lo, hi), method="trf", lsq_solver="lsmr").x


def _differences(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Delta2 Q (T - 2, n) and Delta Q (T - 1, n): the second and first phase derivatives of a path at uniform phase
    by differences, (T - 1)^2 (q_{t+1} - 2 q_t + q_{t-1}) and (T - 1) (q_{t+1} - q_t)."""
    m = len(Q) - 1
    return (Q[2:] - 2.0 * Q[1:-1] + Q[:-2]) * (m * m), (Q[1:] - Q[:-1]) * m


def _move_problem(Q: np.ndarray, N: np.ndarray, wa: np.ndarray, wv: np.ndarray, B: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """H (banded, (3, T)) and g (T,) of cost(Q + diag(x) N) = x^T H x + 2 g^T x + cost(Q) (derivations 8):
    H = sum_i diag(n_i) G_i diag(n_i), g = sum_i n_i * (G_i q_i), G_i = wa_i^2 Delta2^T Delta2 + wv_i^2 Delta^T Delta;
    a tiny ridge keeps H positive definite where the cost does not see a move."""
    T = len(Q)
    H = np.zeros((3, T))
    for k in (0, 1, 2):
        # band k of G_i per joint (T - k, n), times n_t,i n_t+k,i, summed over the joints
        Gk = B[0, 2 - k, k:, None] * wa ** 2 + B[1, 2 - k, k:, None] * wv ** 2
        H[2 - k, k:] = np.einsum("ti,ti,ti->t", Gk, N[:T - k], N[k:])
    m = T - 1
    a, v = _differences(Q)  # Delta2 Q, Delta Q (per joint)
    GQ = np.zeros_like(Q)  # G_i q_i = wa_i^2 Delta2^T (Delta2 q_i) + wv_i^2 Delta^T (Delta q_i)
    GQ[:-2] += a * (m * m)
    GQ[1:-1] -= 2.0 * a * (m * m)
    GQ[2:] += a * (m * m)
    GQ *= wa ** 2
    GQ[:-1] -= v * m * wv ** 2
    GQ[1:] += v * m * wv ** 2
    g = np.sum(N * GQ, axis=1)
    H[2] += 1e-9 * (np.mean(H[2]) + 1.0)
    return H, g


def _null_space_move(Q: np.ndarray, N: np.ndarray, wa: np.ndarray, wv: np.ndarray, rho: float) -> np.ndarray:
    """The move Q + N_t x_t (x_t in R^k per waypoint, |x_tj| <= rho) minimising the weighted second and first
    differences of the path, cost = sum_i wa_i^2 |Delta2 (q_i + m_i)|^2 + wv_i^2 |Delta (q_i + m_i)|^2 with
    m_ti = N_ti x_t: a sparse bounded linear least-squares problem in the T k unknowns (scipy's lsq_linear).

    Parameters
    ----------
    Q : ndarray, shape (T, n)
    N : ndarray, shape (T, n, k)
        Null-space bases.
    wa, wv : ndarray, shape (n,)
    rho : float
        Trust region: the largest coefficient of a move.

    Returns
    -------
    ndarray, shape (T, n)
        The joint moves m_t = N_t x_t.
    """
    from scipy.sparse import csr_matrix, diags, vstack

    T, n, k = N.shape
    m = T - 1
    D2 = diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(T - 2, T)) * float(m * m)
    D1 = diags([-1.0, 1.0], [0, 1], shape=(T - 1, T)) * float(m)
    rows, cols = np.repeat(np.arange(T), k), np.arange(T * k)
    blocks, rhs = [], []
    for i in range(n):
        S = csr_matrix((N[:, i, :].reshape(-1), (rows, cols)), shape=(T, T * k))  # x -> m_i (T,)
        for w, D in ((wa[i], D2), (wv[i], D1)):
            if w > 0:
                blocks.append((w * D) @ S)
                rhs.append(w * (D @ Q[:, i]))
    if not blocks:
        return np.zeros_like(Q)
    A, b = vstack(blocks).tocsr(), np.concatenate(rhs)
    x = lsq_linear(A, -b, bounds=(-rho, rho), method="trf", lsq_solver="lsmr").x.reshape(T, k)
    return np.einsum("tik,tk->ti", N, x)


@dataclass
class IKResult:
    """A joint path through waypoints, solved in order.

    Attributes
    ----------
    q : ndarray, shape (T', n)
        Joint configurations of the waypoints solved (T' = T, or up to the first unreached waypoint when the
        solve stopped there); always inside the joint limits.
    position_error, orientation_error : ndarray, shape (T',)
        Distance (m) and rotation angle (rad) between each target and the pose reached.
    iterations : int ndarray, shape (T',)
        Iterations spent on each waypoint (restarts and retries included).
    reached : bool ndarray, shape (T',)
        Within (pos_tol, rot_tol).
    failed_at : int or None
        The first unreached waypoint, None when all were reached.
    limited : bool
        The waypoint ``failed_at`` is reached when the joint limits are ignored.
    """

    q: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    reached: np.ndarray
    failed_at: int | None
    limited: bool = False

    @property
    def success(self) -> bool:
        """Every waypoint reached."""
        return self.failed_at is None

    @property
    def max_position_error(self) -> float:
        """Largest position error over the path (m)."""
        return float(np.max(self.position_error))

    @property
    def max_orientation_error_deg(self) -> float:
        """Largest orientation error over the path (degrees)."""
        return float(np.rad2deg(np.max(self.orientation_error)))

    @property
    def max_joint_step(self) -> float:
        """Largest joint change between consecutive waypoints (rad)."""
        return float(np.max(np.abs(np.diff(self.q, axis=0)))) if len(self.q) > 1 else 0.0


class Clik:
    """Damped least-squares CLIK for the controlled frame of a :class:`RobotModel` (see the module docstring).

    It has its own Pinocchio Data, so it never touches ``robot.data``; one instance is not thread-safe.

    Parameters
    ----------
    robot : RobotModel
        The arm, its controlled frame, joint limits and ``q_home``.
    settings : IKSettings, optional
        Default settings of :meth:`solve_path` (default ``IKSettings()``).
    """

    def __init__(self, robot: RobotModel, settings: IKSettings | None = None) -> None:
        self.robot = robot
        self.settings = IKSettings() if settings is None else settings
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
        self._mid = np.where(finite, 0.5 * (np.where(finite, self.lower, 0.0) + np.where(finite, self.upper, 0.0)),
                             0.0)
        self._null_unit = np.where(finite, -mean2 / np.where(finite, span, 1.0) ** 2, 0.0)
        self._gscale: dict[float, np.ndarray] = {}  # null_gain * _null_unit per gain (settings may change)
        inf = np.full(self.nq, np.inf)
        self._bounds = (self.lower, self.upper, self.lower + 1e-12, self.upper - 1e-12)
        self._no_bounds = (-inf, inf, -inf, inf)

    # ------------------------------------------------------------------ Jacobian
    def jacobian(self, q: np.ndarray, reference: str = "local") -> np.ndarray:
        """The frame Jacobian of the controlled frame.

        Parameters
        ----------
        q : ndarray, shape (n,)
        reference : {"local", "world", "aligned"}
            Frame of the twist: the controlled frame, the world, or local-world-aligned.

        Returns
        -------
        ndarray, shape (6, n)
            Rows: linear velocity (3), angular velocity (3).
        """
        rf = _FRAMES[reference]
        q = self.robot.check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.fid)
        return np.array(pin.computeFrameJacobian(self.model, self.data, q, self.fid, rf))

    # ------------------------------------------------------------------ one waypoint
    def _active_set(self, Je: np.ndarray, e: np.ndarray, dq: np.ndarray, lam: float, at_lo: np.ndarray,
                    at_hi: np.ndarray) -> np.ndarray:
        """Drop the joints whose step points out of the limits (up to three rounds); the task step on the rest."""
        active = np.ones(self.nq, bool)
        for _ in range(3):
            blocked = active & ((at_lo & (dq < 0)) | (at_hi & (dq > 0)))
            if not blocked.any():
                break
            active &= ~blocked
            Ja = Je * active  # zero columns: no step for the blocked joints
            A = Ja @ Ja.T
            A += lam * self._eye6
            dq = -(Ja.T @ np.linalg.solve(A, e))
        return dq

    def solve_point(self, target: pin.SE3, q: np.ndarray, max_iter: int, settings: IKSettings,
                    limits: bool = True) -> tuple[np.ndarray, float, float, int]:
        """Iterate from ``q`` toward ``target`` until within a tenth of the tolerances or ``max_iter`` steps.

        Parameters
        ----------
        target : pin.SE3
            Desired placement of the controlled frame in the base frame.
        q : ndarray, shape (n,)
            Start configuration.
        max_iter : int
        settings : IKSettings
            Tolerances, damping, max_step, null_gain.
        limits : bool
            Respect the joint limits (False: the diagnosis "reachable without the limits").

        Returns
        -------
        q : ndarray, shape (n,)
        position_error : float
            m.
        orientation_error : float
            rad.
        iterations : int
        """
        m, d, f = self.model, self.data, self.fid
        lo, hi, lo_eps, hi_eps = self._bounds if limits else self._no_bounds
        fk, place, cfj, log6, jlog6, LOCAL = (pin.forwardKinematics, pin.updateFramePlacement,
                                              pin.computeFrameJacobian, pin.log6, pin.Jlog6, pin.LOCAL)
        tp2, tr2 = (0.1 * settings.pos_tol) ** 2, (0.1 * settings.rot_tol) ** 2
        damping, max_step = settings.damping, settings.max_step
        gscale = self._gscale.get(settings.null_gain) if settings.null_gain > 0 else None
        if gscale is None and settings.null_gain > 0:
            gscale = self._gscale.setdefault(settings.null_gain, settings.null_gain * self._null_unit)
        rhs, eye6, mid, solve, active_set = np.empty((6, 2)), self._eye6, self._mid, np.linalg.solve, self._active_set
        fk(m, d, q)
        dM = target.actInv(place(m, d, f))  # a new SE3: computeFrameJacobian below overwrites data.oMi
        e = log6(dM).vector
        cost, lam, it = float(e @ e), damping, 0
        while True:
            tr = dM.translation
            ep2, er2 = float(tr @ tr), float(e[3:] @ e[3:])
            if (ep2 <= tp2 and er2 <= tr2) or it >= max_iter:
                break
            it += 1
            Je = jlog6(dM) @ cfj(m, d, q, f, LOCAL)
            A = Je @ Je.T
            A += lam * eye6
            if gscale is None:  # the damped least-squares step of the task
                dq = -(Je.T @ solve(A, e))
            else:  # plus the limit-avoidance gradient projected into the task's null space: one solve, two columns
                g = gscale * (q - mid)
                rhs[:, 0] = e
                rhs[:, 1] = Je @ g
                x = solve(A, rhs)
                dq = g - Je.T @ (x[:, 0] + x[:, 1])
            at_lo, at_hi = q <= lo_eps, q >= hi_eps
            if at_lo.any() or at_hi.any():
                dq = active_set(Je, e, dq, lam, at_lo, at_hi)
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
            else:  # Levenberg-Marquardt: more damping, no secondary task for the rest of the waypoint
                gscale = None
                lam *= 10.0
                if lam > 1e2:
                    break
        return q, math.sqrt(ep2), math.sqrt(er2), it

    # ------------------------------------------------------------------ a path
    def _first(self, target: pin.SE3, q0: np.ndarray, seeds: Sequence[np.ndarray], s: IKSettings
               ) -> tuple[np.ndarray, float, float, int]:
        """The first waypoint: from q0, then the seeds, then random restarts; the best one."""
        q, ep, er, it = self.solve_point(target, q0, s.max_iter_first, s)
        if ep <= s.pos_tol and er <= s.rot_tol:
            return q, ep, er, it
        starts = [np.asarray(x, float) for x in seeds]
        rng = np.random.default_rng(s.seed)
        starts += [self.robot.random_configuration(rng, RESTART_MARGIN) for _ in range(s.n_restarts)]
        for start in starts:
            qr, epr, err, itr = self.solve_point(target, start, s.max_iter_first, s)
            it += itr
            if epr / s.pos_tol + err / s.rot_tol < ep / s.pos_tol + er / s.rot_tol:
                q, ep, er = qr, epr, err
            if ep <= s.pos_tol and er <= s.rot_tol:
                break
        return q, ep, er, it

    def _next(self, target: pin.SE3, Q: np.ndarray, t: int, s: IKSettings) -> tuple[np.ndarray, float, float, int]:
        """Waypoint t > 0: from the extrapolated previous solutions (or the previous one), retried from the
        previous one."""
        if t == 1 or not s.extrapolate:
            start = Q[t - 1]
        else:
            start = np.minimum(np.maximum(2.0 * Q[t - 1] - Q[t - 2], self.lower), self.upper)
        q, ep, er, it = self.solve_point(target, start, s.max_iter, s)
        if not (ep <= s.pos_tol and er <= s.rot_tol):  # retry from the previous solution, longer
            q2, ep2, er2, it2 = self.solve_point(target, Q[t - 1], s.max_iter_first, s)
            it += it2
            if ep2 / s.pos_tol + er2 / s.rot_tol < ep / s.pos_tol + er / s.rot_tol:
                q, ep, er = q2, ep2, er2
        return q, ep, er, it

    def _check_targets(self, P: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        P = np.asarray(P, float)
        R = np.asarray(R, float)
        if P.ndim != 2 or P.shape[1] != 3 or R.shape != (len(P), 3, 3):
            raise DrgmmInputError(f"IK targets must be positions (T, 3) and rotations (T, 3, 3), got {P.shape} "
                                  f"and {R.shape}")
        if len(P) == 0:
            raise DrgmmInputError("IK needs at least one waypoint")
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(R))):
            raise DrgmmInputError("IK target contains NaN or infinite values")
        return P, R

    def solve_path(self, P: np.ndarray, R: np.ndarray, q0: np.ndarray | None = None,
                   seeds: Sequence[np.ndarray] = (), settings: IKSettings | None = None,
                   stop_on_failure: bool = True) -> IKResult:
        """The joint path through the waypoints (see the module docstring).

        Parameters
        ----------
        P : ndarray, shape (T, 3)
            Target positions of the controlled frame (m, base frame).
        R : ndarray, shape (T, 3, 3)
            Target rotations (``kinematics.split_pose_vectors`` makes P, R from pose vectors).
        q0 : ndarray, shape (n,), optional
            Start of the first waypoint (default ``robot.q_home``), clipped to the limits.
        seeds : sequence of ndarray, shape (n,)
            Further starts of the first waypoint, tried before the random restarts.
        settings : IKSettings, optional
            Default: this solver's ``settings``.
        stop_on_failure : bool
            Stop at the first unreached waypoint (the result then holds T' = failed_at + 1 waypoints);
            False: solve every waypoint (each after a failure still starts from the previous solutions).

        Returns
        -------
        IKResult

        Raises
        ------
        DrgmmInputError
            Targets of the wrong shape, none, or not finite; a q0 of the wrong length.
        """
        s = self.settings if settings is None else settings
        P, R = self._check_targets(P, R)
        q0 = self.robot.q_home if q0 is None else self.robot.check_q(q0)
        q0 = np.minimum(np.maximum(q0, self.lower), self.upper)
        T = len(P)
        Q = np.empty((T, self.nq))
        pe, re, iters = np.empty(T), np.empty(T), np.zeros(T, int)
        failed_at, limited = None, False
        for t in range(T):
            target = pin.SE3(R[t], P[t])
            q, ep, er, it = self._first(target, q0, seeds, s) if t == 0 else self._next(target, Q, t, s)
            Q[t], pe[t], re[t], iters[t] = q, ep, er, it
            if failed_at is None and not (ep <= s.pos_tol and er <= s.rot_tol):
                failed_at = t
                # would the waypoint be reached without the joint limits?
                _, epf, erf, _ = self.solve_point(target, q0 if t == 0 else Q[t - 1], s.max_iter_first, s, False)
                limited = epf <= s.pos_tol and erf <= s.rot_tol
                if stop_on_failure:
                    T = t + 1
                    break
        reached = (pe[:T] <= s.pos_tol) & (re[:T] <= s.rot_tol)
        return IKResult(Q[:T], pe[:T], re[:T], iters[:T], reached, failed_at, limited)

    # ------------------------------------------------------------------ smoothing a path in the self-motion
    def null_directions(self, Q: np.ndarray) -> np.ndarray:
        """The unit null-space direction of the frame Jacobian at each configuration (one degree of redundancy).

        Parameters
        ----------
        Q : ndarray, shape (T, n), n = 7

        Returns
        -------
        ndarray, shape (T, n)
            n_t with J(q_t) n_t = 0, |n_t| = 1 (its sign is arbitrary).
        """
        return self.null_basis(Q)[:, :, -1]

    def null_basis(self, Q: np.ndarray) -> np.ndarray:
        """An orthonormal basis of the frame Jacobian's null space at each configuration (n - 6 directions).

        Parameters
        ----------
        Q : ndarray, shape (T, n), n > 6

        Returns
        -------
        ndarray, shape (T, n, n - 6)
            Columns N_t with J(q_t) N_t = 0, N_t^T N_t = I: the last n - 6 right singular vectors of J(q_t) (a
            full-rank Jacobian; the basis is arbitrary up to a rotation).
        """
        J = np.stack([self.jacobian(q) for q in Q])  # (T, 6, n)
        return np.transpose(np.linalg.svd(J)[2][:, 6:, :], (0, 2, 1))

    @staticmethod
    def path_cost(Q: np.ndarray, wa: np.ndarray, wv: np.ndarray) -> float:
        """sum_t,i (wa_i q''_i(s_t))^2 + (wv_i q'_i(s_t))^2 of a path at uniform phase s (derivatives by
        differences, :func:`_differences`).

        Parameters
        ----------
        Q : (T, n) array
            Joint path.
        wa, wv : (n,) array
            Acceleration and velocity weights.

        Returns
        -------
        float
        """
        a, v = _differences(Q)
        a, v = a * wa, v * wv
        return float(np.sum(a * a) + np.sum(v * v))

    def smooth_path(self, path: IKResult, P: np.ndarray, R: np.ndarray, wa, wv, iterations: int = 8,
                    trust: float = 1.0, settings: IKSettings | None = None,
                    good_enough: Callable[[np.ndarray], bool] | None = None) -> IKResult:
        """The path moved along its self-motion to lower :meth:`path_cost` (module docstring; derivations 8).

        Parameters
        ----------
        path : IKResult
            A solved path (every waypoint reached) of the targets ``P``, ``R``.
        P : ndarray, shape (T, 3)
        R : ndarray, shape (T, 3, 3)
        wa, wv : float or ndarray, shape (n,)
            Weights of each joint's acceleration and velocity (e.g. 1 / (amax tau^2), 1 / (vmax tau) for a
            motion of tau s; 0: not counted).
        iterations : int
            Linearisations at most (each one least-squares solve and one CLIK pass over the waypoints).
        trust : float
            Initial largest move of a waypoint along its null direction (rad).
        settings : IKSettings, optional
            Tolerances and iterations of the CLIK pass (default: this solver's); no limit-avoidance gradient.
        good_enough : callable, optional
            ``good_enough(Q)`` True for a path (T, n) that needs no more smoothing (e.g. one the timing fits in the
            nominal duration): checked after every kept step.

        Returns
        -------
        IKResult
            The smoothed path (every waypoint reached, inside the limits; ``iterations`` adds the CLIK steps), or
            ``path`` itself when the arm has no redundancy (n <= 6 joints), the path is not fully reached, or it
            could not be improved.
        """
        s = (self.settings if settings is None else settings).replace(null_gain=0.0)
        P, R = self._check_targets(P, R)
        Q = np.array(path.q, float)
        T, n = Q.shape
        if not path.success or T < 3 or n <= 6 or len(P) != T:
            return path
        wa = np.broadcast_to(np.asarray(wa, float), (n,))
        wv = np.broadcast_to(np.asarray(wv, float), (n,))
        B = _difference_bands(T)  # (2, 3, T): the bands of Delta2^T Delta2 and Delta^T Delta
        targets = [pin.SE3(R[t], P[t]) for t in range(T)]
        cost = self.path_cost(Q, wa, wv)
        pe, re, its = path.position_error.copy(), path.orientation_error.copy(), path.iterations.copy()
        rho = float(trust)
        for _ in range(int(iterations)):
            if n == 7:  # one redundant degree: a scalar per waypoint, the joint limits exact bounds on it
                N = self.null_directions(Q)  # (T, n)
                H, g = _move_problem(Q, N, wa, wv, B)
                lo, hi = self._move_bounds(Q, N, rho)
                x = solveh_banded(H, -g)  # the unconstrained minimiser (H is banded: O(T))
                if np.any(x < lo) or np.any(x > hi):  # a bound binds (a third of the steps on feeding paths)
                    x = _bounded_move(H, g, lo, hi)
                move = x[:, None] * N
            else:  # n - 6 >= 2 redundant degrees: a vector per waypoint (derivations, the null space)
                move = _null_space_move(Q, self.null_basis(Q), wa, wv, rho)
            Qn = np.minimum(np.maximum(Q + move, self.lower), self.upper)
            out = [self.solve_point(targets[t], Qn[t], s.max_iter_first, s) for t in range(T)]
            ok = all(ep <= s.pos_tol and er <= s.rot_tol for _, ep, er, _ in out)
            Qn = np.stack([o[0] for o in out])
            cn = self.path_cost(Qn, wa, wv) if ok else np.inf
            if cn < cost:
                done = cost - cn <= 1e-3 * cost
                Q, cost = Qn, cn
                pe, re = np.array([o[1] for o in out]), np.array([o[2] for o in out])
                its = its + np.array([o[3] for o in out])
                if done or (good_enough is not None and good_enough(Q)):
                    break
            else:
                rho *= 0.5
                if rho < 1e-3:
                    break
        if np.array_equal(Q, path.q):
            return path
        return IKResult(Q, pe, re, its, np.ones(T, bool), None, False)

    def _move_bounds(self, Q: np.ndarray, N: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (T,) on the moves s_t: |s_t| <= rho and lower <= q_t + s_t n_t <= upper (each joint bounds s_t
        alone: a bound divided by n_ti, flipped when n_ti < 0)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            a = (self.lower - Q) / N
            b = (self.upper - Q) / N
        small = np.abs(N) < 1e-12
        a, b = np.where(small, -np.inf, np.minimum(a, b)), np.where(small, np.inf, np.maximum(a, b))
        lo = np.maximum(np.max(a, axis=1), -rho)
        hi = np.minimum(np.min(b, axis=1), rho)
        lo, hi = np.minimum(lo, 0.0), np.maximum(hi, 0.0)  # q_t is inside its limits: 0 is always allowed
        hi = np.where(hi - lo < 1e-12, lo + 1e-12, hi)  # lsq_linear needs lo < hi
        return lo, hi
