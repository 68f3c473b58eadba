"""Robot kinematics with Pinocchio (ROS-free): forward kinematics, closed-loop IK and the 6-DoF pose vector.

Robot
-----
``load_panda(tool)`` builds the Franka Emika Panda of example-robot-data (the 7 arm joints; the two finger
joints are locked at their neutral value), controlling the ``panda_hand_tcp`` frame (between the fingertips,
0.1034 m out of the flange) or a tool rigidly attached to it (the feeding task's spoon:
:func:`drgmm_core.tasks.feeding.feeding_robot`).

``RobotModel.from_urdf(path, frame, joint_names, tool_offset)`` does the same for any URDF (all joints not in
``joint_names`` are locked at the neutral configuration); the ROS policy node takes these as parameters.

Pose parameterisation (the 6 DoFs of the movement primitives)
-------------------------------------------------------------
A pose (p, R) of the controlled frame in the robot base frame is the vector ``y = [p; r]`` (6,):

* ``p`` (3,) the position in metres, base frame;
* ``r`` (3,) the rotation vector (axis times angle, radians) of ``R_ref^T R``: the rotation *relative to a fixed
  reference orientation* ``R_ref``, expressed in the reference frame, ``R = R_ref exp([r]_x)``. The default
  ``R_ref`` is the identity, which for the spoon frame is "spoon level, pointing along +x, bowl up": a level
  spoon turned by a yaw psi is ``r = (0, 0, psi)``, a spoon tilted tip-down by theta is ``r = (0, theta, 0)``.

``log`` gives ``|r| <= pi``; a rotation through pi has two vectors (r and -r) and a path through it jumps by
2 pi in |r|. ``poses_to_vectors`` therefore *unwraps* along a trajectory: every rotation vector is replaced by
the equivalent one ``(|r| + 2 pi k) r/|r|`` (k integer) nearest to the previous sample, so consecutive vectors
differ by about the true rotation step and the 6 DoFs are continuous (the ProMP basis can fit them). Any vector,
unwrapped or not, maps back to the same pose (``vector_to_pose`` uses exp, which is 2 pi periodic along the axis).

IK
--
``RobotModel.solve_ik`` is damped-least-squares closed-loop IK on the 6-D error ``e = log6(oMdes^-1 oMf(q))``
(a twist in the *local* frame of the controlled frame), with the exact error Jacobian ``Jlog6(.) J_local``
(``pin.computeFrameJacobian`` in ``pin.LOCAL``), step ``dq = -J^T (J J^T + lambda^2 I)^-1 e`` (at most
``max_step`` rad per joint; Levenberg-Marquardt damping: lambda^2 grows tenfold when a step does not reduce |e|,
which keeps the iteration stable at the border of the workspace), ``pin.integrate``, and joint limits by clamping
plus an active set (a joint at a limit whose step points outward is dropped from the Jacobian for the next step).
A secondary task in the null space of the pose task pulls the joints away from their limits (toward mid-range)
during the first iterations of every waypoint. Waypoints are solved in order, each warm-started from the previous
solution, so the joint path follows one IK branch (``speed_ratio`` measures the joint speeds of a path against
the URDF's velocity limits, which also catches branch jumps). A waypoint succeeds when its position error is
within ``pos_tol`` (1 mm) and its orientation error within ``rot_tol`` (1 degree) with every joint inside its
limits; an unreachable pose is reported (``success=False`` and its errors), never raised. The first waypoint is
retried from random configurations when the warm start does not reach it.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pinocchio as pin

from ..errors import DrgmmInputError

PANDA_ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
PANDA_TCP_FRAME = "panda_hand_tcp"
#: the SRDF ``default`` posture (hand pointing down in front of the robot)
PANDA_HOME = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])
POS_TOL = 1e-3  # m
ROT_TOL = np.deg2rad(1.0)  # rad


# ============================================================================ URDF location
def example_robot_data_dir() -> Path:
    """The ``robots`` folder of example-robot-data: from its Python module when it has one (older releases),
    else the cmeel prefix of any ``site-packages`` on sys.path (the pip wheel), else /opt/openrobots."""
    try:  # example-robot-data < 5 ships a Python module
        import example_robot_data  # type: ignore

        getter = getattr(example_robot_data, "getModelPath", None)
        if getter is not None:
            p = Path(getter("panda_description/urdf/panda.urdf"))
            if (p / "panda_description").is_dir():
                return p
            if (p / "robots" / "panda_description").is_dir():
                return p / "robots"
    except ImportError:
        pass
    candidates = [Path(p) / "cmeel.prefix" / "share" / "example-robot-data" / "robots" for p in sys.path if p]
    candidates += [Path(p) / "share" / "example-robot-data" / "robots"
                   for p in (sys.prefix, "/opt/openrobots", "/usr/local", "/usr")]
    for c in candidates:
        if (c / "panda_description").is_dir():
            return c
    raise FileNotFoundError("example-robot-data not found: install it (pip install example-robot-data) or pass "
                            "a URDF path to RobotModel.from_urdf")


def panda_urdf_path() -> Path:
    return example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"


# ============================================================================ pose vectors
def _as_rotation(x) -> np.ndarray:
    return np.asarray(x, float).reshape(3, 3)


def pose_to_vector(pose, reference: np.ndarray | None = None) -> np.ndarray:
    """(p, R) tuple, pin.SE3 or 4x4 matrix -> y = [p; log3(R_ref^T R)] (6,)."""
    p, R = split_pose(pose)
    Rr = np.eye(3) if reference is None else _as_rotation(reference)
    return np.concatenate([p, pin.log3(Rr.T @ R)])


def vector_to_pose(y: np.ndarray, reference: np.ndarray | None = None, as_se3: bool = False):
    """y = [p; r] (6,) -> (p, R) with R = R_ref exp(r), or a pin.SE3 with ``as_se3``."""
    y = np.asarray(y, float).reshape(6)
    Rr = np.eye(3) if reference is None else _as_rotation(reference)
    R = Rr @ pin.exp3(y[3:])
    if as_se3:
        return pin.SE3(R, y[:3].copy())
    return y[:3].copy(), R


def unwrap_rotation_vectors(r: np.ndarray) -> np.ndarray:
    """(T, 3) rotation vectors -> the equivalent vectors (|r_t| + 2 pi k) r_t/|r_t| nearest to the previous one."""
    r = np.array(r, float).reshape(-1, 3)
    out = r.copy()
    for t in range(1, len(r)):
        prev = out[t - 1]
        theta = float(np.linalg.norm(r[t]))
        if theta > 1e-9:
            axis = r[t] / theta
        else:
            n_prev = float(np.linalg.norm(prev))
            if n_prev < 1e-9:
                continue
            axis, theta = prev / n_prev, 0.0
        # (theta + 2 pi k) axis closest to prev: k from the projection of prev on the axis
        k0 = np.round((float(axis @ prev) - theta) / (2 * np.pi))
        cands = [(theta + 2 * np.pi * k) * axis for k in (k0 - 1, k0, k0 + 1)]
        out[t] = min(cands, key=lambda c: float(np.sum((c - prev) ** 2)))
    return out


def poses_to_vectors(poses, reference: np.ndarray | None = None, unwrap: bool = True) -> np.ndarray:
    """A trajectory of poses (sequence of SE3 / (p, R) / 4x4, or an array (T, 4, 4)) -> (T, 6), continuous."""
    Y = np.stack([pose_to_vector(p, reference) for p in _iter_poses(poses)])
    if unwrap:
        Y[:, 3:] = unwrap_rotation_vectors(Y[:, 3:])
    return Y


def vectors_to_poses(Y: np.ndarray, reference: np.ndarray | None = None) -> list[pin.SE3]:
    Y = np.asarray(Y, float).reshape(-1, 6)
    return [vector_to_pose(y, reference, as_se3=True) for y in Y]


def split_pose(pose) -> tuple[np.ndarray, np.ndarray]:
    """(p, R) from a pin.SE3, a 4x4 matrix or a (p, R) pair."""
    if isinstance(pose, pin.SE3):
        return np.array(pose.translation, float), np.array(pose.rotation, float)
    if isinstance(pose, (tuple, list)) and len(pose) == 2:
        return np.asarray(pose[0], float).reshape(3), _as_rotation(pose[1])
    a = np.asarray(pose, float)
    if a.shape == (4, 4):
        return a[:3, 3].copy(), a[:3, :3].copy()
    raise DrgmmInputError(f"a pose must be a pin.SE3, a 4x4 matrix or (p, R); got shape {np.shape(pose)}")


def _iter_poses(poses) -> Iterable:
    if isinstance(poses, np.ndarray) and poses.ndim == 3 and poses.shape[1:] == (4, 4):
        return list(poses)
    return list(poses)


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix, robust near 0 and pi."""
    return float(np.linalg.norm(pin.log3(_as_rotation(R))))


# ============================================================================ robot model
@dataclass
class IKResult:
    """Joint trajectory q (T, n), per-waypoint position error (m) and orientation error (rad), the joint limits
    check, the success flag (every waypoint within pos_tol / rot_tol and inside the limits) and iterations."""

    q: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    within_limits: np.ndarray
    reached: np.ndarray
    success: bool
    iterations: np.ndarray

    @property
    def max_position_error(self) -> float:
        return float(np.max(self.position_error))

    @property
    def max_orientation_error_deg(self) -> float:
        return float(np.rad2deg(np.max(self.orientation_error)))

    @property
    def max_joint_step(self) -> float:
        """Largest joint change between consecutive waypoints (rad)."""
        return float(np.max(np.abs(np.diff(self.q, axis=0)))) if len(self.q) > 1 else 0.0


class RobotModel:
    """Kinematics of a serial arm for one controlled frame.

    Parameters
    ----------
    model : pinocchio Model (only the controlled joints; use ``from_urdf`` to reduce a full URDF).
    frame : name of the controlled frame (already in the model).
    q_home : a default configuration (warm start of the IK), default the neutral one clipped to the limits.
    """

    def __init__(self, model: pin.Model, frame: str, q_home: np.ndarray | None = None,
                 joint_names: Sequence[str] | None = None) -> None:
        if not model.existFrame(frame):
            raise DrgmmInputError(f"frame {frame!r} is not in the model")
        self.model = model
        self.data = model.createData()
        self.frame = frame
        self.frame_id = model.getFrameId(frame)
        self.lower = np.array(model.lowerPositionLimit, float)
        self.upper = np.array(model.upperPositionLimit, float)
        self.velocity_limit = np.array(model.velocityLimit, float)
        if model.nq != model.nv:
            raise DrgmmInputError("RobotModel handles revolute/prismatic joints only (nq == nv)")
        self.joint_names = list(joint_names) if joint_names is not None else [
            model.names[i] for i in range(1, model.njoints)]
        q = pin.neutral(model) if q_home is None else np.asarray(q_home, float)
        self.q_home = np.clip(q, self.lower, self.upper)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_urdf(cls, urdf_path: str | Path, frame: str, joint_names: Sequence[str] | None = None,
                  tool_offset: pin.SE3 | np.ndarray | None = None, tool_frame: str = "tool",
                  q_home: np.ndarray | None = None) -> "RobotModel":
        """Build from any URDF: keep ``joint_names`` (default: every non-fixed joint), lock the others at the
        neutral configuration; control ``frame`` or, with ``tool_offset`` (SE3 or 4x4 of the tool in ``frame``),
        a new frame ``tool_frame`` rigidly attached to it."""
        full = pin.buildModelFromUrdf(str(urdf_path))
        if joint_names is not None:
            missing = [j for j in joint_names if not full.existJointName(j)]
            if missing:
                raise DrgmmInputError(f"joints not in {urdf_path}: {missing}")
            keep = {full.getJointId(j) for j in joint_names}
            lock = [i for i in range(1, full.njoints) if i not in keep]
            model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        else:
            model = full
        if not model.existFrame(frame):
            raise DrgmmInputError(f"frame {frame!r} is not in {urdf_path}")
        name = frame
        if tool_offset is not None:
            off = tool_offset if isinstance(tool_offset, pin.SE3) else pin.SE3(np.asarray(tool_offset, float))
            parent = model.frames[model.getFrameId(frame)]
            model.addFrame(pin.Frame(tool_frame, parent.parentJoint, model.getFrameId(frame),
                                     parent.placement * off, pin.FrameType.OP_FRAME))
            name = tool_frame
        return cls(model, name, q_home, joint_names)

    # ------------------------------------------------------------------ kinematics
    @property
    def nq(self) -> int:
        return self.model.nq

    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float).reshape(-1)
        if q.shape != (self.nq,):
            raise DrgmmInputError(f"q must have {self.nq} values, got {q.shape}")
        return q

    def fk_se3(self, q: np.ndarray) -> pin.SE3:
        q = self._check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        M = self.data.oMf[self.frame_id]
        return pin.SE3(np.array(M.rotation), np.array(M.translation))  # a copy, not a view into data

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and rotation (3, 3) of the controlled frame in the base frame."""
        M = self.fk_se3(q)
        return np.array(M.translation), np.array(M.rotation)

    def fk_matrix(self, q: np.ndarray) -> np.ndarray:
        """Homogeneous 4x4 of the controlled frame."""
        return self.fk_se3(q).homogeneous

    def fk_vector(self, q: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        return pose_to_vector(self.fk_se3(q), reference)

    def jacobian(self, q: np.ndarray, reference: str = "local") -> np.ndarray:
        """6 x nq frame Jacobian (linear; angular) in the local, world or local-world-aligned frame."""
        rf = {"local": pin.LOCAL, "world": pin.WORLD, "aligned": pin.LOCAL_WORLD_ALIGNED}[reference]
        q = self._check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        return np.array(pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, rf))

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = np.asarray(q, float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def speed_ratio(self, Q: np.ndarray, duration: float) -> float:
        """Largest |dq/dt| / velocity limit of a joint path Q (T, nq) sampled uniformly over ``duration`` s
        (> 1: the path is too fast for the robot, or it jumps between IK branches)."""
        Q = np.asarray(Q, float)
        if len(Q) < 2:
            return 0.0
        v = np.abs(np.diff(Q, axis=0)) * (len(Q) - 1) / float(duration)
        lim = np.where(self.velocity_limit > 0, self.velocity_limit, np.inf)
        return float(np.max(v / lim))

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        lo, hi = self.lower + margin, self.upper - margin
        return lo + rng.random(self.nq) * (hi - lo)

    # ------------------------------------------------------------------ inverse kinematics
    def _task_error(self, oMdes: pin.SE3, q: np.ndarray) -> tuple[np.ndarray, pin.SE3]:
        """e = log6(oMdes^-1 oMf(q)) and that relative placement (forward kinematics at q left in data)."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        dM = oMdes.actInv(self.data.oMf[self.frame_id])  # the current frame seen from the desired one
        return pin.log6(dM).vector, dM

    def _ik_one(self, oMdes: pin.SE3, q: np.ndarray, max_iter: int, damping: float, max_step: float,
                null_gain: float, tol_pos: float, tol_rot: float, margin: float, null_iters: int = 10
                ) -> tuple[np.ndarray, int]:
        """Damped least squares (Levenberg-Marquardt: the damping grows when a step does not reduce |e| and
        shrinks back when it does) with joint clamping, active set and the limit-avoidance null-space task in
        the first ``null_iters`` iterations."""
        model, data, fid = self.model, self.data, self.frame_id
        lo, hi = self.lower + margin, self.upper - margin
        mid, span = 0.5 * (self.lower + self.upper), self.upper - self.lower
        n = self.nq
        lam = damping
        e, dM = self._task_error(oMdes, q)
        cost = float(e @ e)
        it = 0
        for it in range(1, max_iter + 1):
            if np.linalg.norm(e[:3]) < tol_pos and np.linalg.norm(e[3:]) < tol_rot:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            Je = pin.Jlog6(dM) @ J
            active = np.ones(n, bool)
            use_null = null_gain > 0 and it <= null_iters
            for _ in range(3):  # active set of joints not blocked at a limit
                Ja = Je[:, active]
                A = Ja @ Ja.T + lam * np.eye(6)
                dq = np.zeros(n)
                dq[active] = -Ja.T @ np.linalg.solve(A, e)
                # secondary task: away from the limits, projected into the (damped) null space of the task
                if use_null:
                    g = -null_gain * (q - mid) / (span ** 2) * (span.mean() ** 2)
                    ga = g[active]
                    dq[active] += ga - Ja.T @ np.linalg.solve(A, Ja @ ga)
                blocked = active & (((q <= lo + 1e-12) & (dq < 0)) | ((q >= hi - 1e-12) & (dq > 0)))
                if not blocked.any():
                    break
                active &= ~blocked
            big = np.max(np.abs(dq))
            if big > max_step:
                dq *= max_step / big
            q_new = np.clip(pin.integrate(model, q, dq), lo, hi)
            e_new, dM_new = self._task_error(oMdes, q_new)
            cost_new = float(e_new @ e_new)
            if cost_new < cost or use_null:
                q, e, dM, cost = q_new, e_new, dM_new, cost_new
                lam = max(lam / 3.0, damping)
            else:
                lam *= 10.0
                if lam > 1e2:
                    break
                e, dM = self._task_error(oMdes, q)  # restore the kinematics of q in data
        return q, it

    def _pose_errors(self, oMdes: pin.SE3, q: np.ndarray) -> tuple[float, float]:
        M = self.fk_se3(q)
        return (float(np.linalg.norm(M.translation - oMdes.translation)),
                rotation_angle(oMdes.rotation.T @ M.rotation))

    def solve_ik(self, poses, q0: np.ndarray | None = None, reference: np.ndarray | None = None,
                 max_iter: int = 200, max_iter_first: int = 400, damping: float = 1e-6, max_step: float = 0.25,
                 null_gain: float = 0.05, pos_tol: float = POS_TOL, rot_tol: float = ROT_TOL,
                 limit_margin: float = 0.0, n_restarts: int = 8, seed: int = 0) -> IKResult:
        """CLIK through a sequence of waypoints, each warm-started from the previous solution.

        poses : sequence of pin.SE3 / 4x4 / (p, R), an array (T, 4, 4) or pose vectors (T, 6) (with ``reference``).
        q0 : warm start of the first waypoint (default ``q_home``); when the first waypoint is not reached from
        it, up to ``n_restarts`` random configurations are tried (``seed``). The iteration converges to 1/10 of
        the tolerances; the tolerances decide the success.
        """
        if isinstance(poses, np.ndarray) and poses.ndim == 2 and poses.shape[1] == 6:
            targets = vectors_to_poses(poses, reference)
        else:
            targets = []
            for p in _iter_poses(poses):
                pos, R = split_pose(p)
                targets.append(pin.SE3(R, pos))
        if len(targets) == 0:
            raise DrgmmInputError("solve_ik needs at least one pose")
        for t in targets:
            if not (np.all(np.isfinite(t.translation)) and np.all(np.isfinite(t.rotation))):
                raise DrgmmInputError("pose contains NaN or infinite values")
        q = self.q_home.copy() if q0 is None else np.clip(self._check_q(q0), self.lower, self.upper)
        T = len(targets)
        Q = np.empty((T, self.nq))
        pe, re, iters = np.empty(T), np.empty(T), np.zeros(T, int)
        ctol_p, ctol_r = 0.1 * pos_tol, 0.1 * rot_tol
        rng = np.random.default_rng(seed)
        for t, target in enumerate(targets):
            qi, it = self._ik_one(target, q, max_iter_first if t == 0 else max_iter, damping, max_step, null_gain,
                                  ctol_p, ctol_r, limit_margin)
            ep, er = self._pose_errors(target, qi)
            if t == 0 and not (ep <= pos_tol and er <= rot_tol):
                score = ep / pos_tol + er / rot_tol
                for _ in range(n_restarts):
                    qr, itr = self._ik_one(target, self.random_configuration(rng, 0.2), max_iter_first, damping,
                                           max_step, null_gain, ctol_p, ctol_r, limit_margin)
                    epr, err = self._pose_errors(target, qr)
                    it += itr
                    if epr / pos_tol + err / rot_tol < score:
                        qi, ep, er, score = qr, epr, err, epr / pos_tol + err / rot_tol
                    if ep <= pos_tol and er <= rot_tol:
                        break
            Q[t], pe[t], re[t], iters[t] = qi, ep, er, it
            q = qi
        inside = (Q >= self.lower - 1e-9).all(axis=1) & (Q <= self.upper + 1e-9).all(axis=1)
        reached = (pe <= pos_tol) & (re <= rot_tol) & inside
        return IKResult(q=Q, position_error=pe, orientation_error=re, within_limits=inside, reached=reached,
                        success=bool(reached.all()), iterations=iters)


def load_panda(tool: pin.SE3 | np.ndarray | None = None, urdf_path: str | Path | None = None,
               tool_frame: str = "tool") -> RobotModel:
    """The Panda arm (7 joints, fingers locked) controlling the ``panda_hand_tcp`` frame, or with ``tool`` (the
    placement of a tool in the TCP frame, SE3 or 4x4) a new frame ``tool_frame`` rigidly attached to it."""
    path = panda_urdf_path() if urdf_path is None else Path(urdf_path)
    return RobotModel.from_urdf(path, PANDA_TCP_FRAME, PANDA_ARM_JOINTS, tool_offset=tool, tool_frame=tool_frame,
                                q_home=PANDA_HOME)
