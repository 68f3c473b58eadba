"""Executing a joint trajectory on the robot model in a feeding scene, and its reward (ROS-free).

The simulated executor of the feeding task (``executor_sim_node`` is a thin shell on this module). A joint
trajectory (joint names, times ``t`` (T,), positions ``Q`` (T, n)) is "executed" by forward kinematics of the
robot (the Panda with the spoon of :mod:`drgmm_core.robot.kinematics` by default): no dynamics, the arm is assumed to follow
the commanded positions exactly. The forward kinematics is vectorised over the waypoints (one batched 4x4 product
per joint, :class:`BatchForwardKinematics`), and so is every term of the reward.

Scene and food come from the feeding context layout (:data:`drgmm_core.experiments.feeding.CONTEXT_NAMES`: soup x, y, apple
x, y, head x, y, choice; 1 = soup, 2 = apple), see :func:`scene_from_context`.

Reward (higher is better, 0 is the best possible)
-------------------------------------------------
``reward = -(w_food * food_distance + w_mouth * mouth_distance + w_smooth * smoothness
             + w_collision * collision_depth + w_limits * limit_violation)``

with the weights of :class:`RewardWeights` (defaults in brackets) and the terms, all >= 0:

* ``food_distance`` (m) [w_food = 10 /m]: the smallest 3-D distance between the spoon-bowl centre and the chosen
  food point (plate centre at the food height, ``Scene.food_point``) while the phase ``t / t[-1]`` is inside the
  food phase ``feeding.FOOD_PHASE``. 2 cm (the evaluation's plate-hit tolerance) costs 0.2.
* ``mouth_distance`` (m) [w_mouth = 10 /m]: distance between the spoon-bowl centre at the last waypoint and the
  mouth.
* ``smoothness`` (dimensionless) [w_smooth = 0.02]: the time-weighted RMS joint acceleration over
  ``ACC_SCALE`` = 1 rad/s^2 plus the RMS joint jerk over ``JERK_SCALE`` = 10 rad/s^3 (derivatives by second-order
  finite differences on the given, possibly non-uniform, times). The feeding demonstrations
  (``feeding.demonstration``, IK joint paths executed in 10 s) score 0.5 - 1.3 (cost 0.01 - 0.03, less than a
  5 mm miss); 2 mrad of white joint noise on 200 waypoints doubles it.
* ``collision_depth`` (m) [w_collision = 50 /m]: the deepest penetration, over all waypoints, of any checked point
  (the spoon-bowl centre, the controlled frame's parent joint origin and every joint origin) into the *other*
  plate — a vertical cylinder of radius ``feeding.PLATE_RADIUS`` and height ``OTHER_PLATE_HEIGHT`` = 0.05 m above
  the table — or below the table top. The depth inside the cylinder is the smaller of the radial and the vertical
  distances to its surface. 1 cm costs 0.5.
* ``limit_violation`` [w_limits = 10]: the largest excursion beyond a joint position limit (rad) plus the largest
  excess of a joint speed over its velocity limit, as a fraction of that limit.

The result also carries the evaluation's checks (``plate_hit``: food distance <= 2 cm, ``mouth_hit``: mouth
distance <= 2 cm, ``collision``: any penetration) and the spoon path.

Input errors (wrong or repeated joint names, NaN, fewer than 4 waypoints, times not strictly increasing) raise
:class:`drgmm_core.errors.DrgmmInputError` with one line; no reward is computed for them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Sequence

import numpy as np

from ..errors import DrgmmInputError
from ..experiments.feeding import (CONTEXT_NAMES, FOOD_PHASE, FOODS, MOUTH_HIT_TOL, PLATE_HIT_TOL, PLATE_RADIUS, Scene,
                      default_robot, food_name)
from ..robot.kinematics import RobotModel

#: height above the table of the other plate's collision cylinder (plate rim plus food), metres
OTHER_PLATE_HEIGHT = 0.05
#: normalisers of the smoothness term
ACC_SCALE = 1.0  # rad/s^2
JERK_SCALE = 10.0  # rad/s^3
MIN_WAYPOINTS = 4


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see the module docstring for units)."""

    food: float = 10.0
    mouth: float = 10.0
    smooth: float = 0.02
    collision: float = 50.0
    limits: float = 10.0

    def __post_init__(self) -> None:
        for k, v in asdict(self).items():
            if not (np.isfinite(v) and v >= 0.0):
                raise DrgmmInputError(f"reward weight {k} must be finite and >= 0, got {v}")


@dataclass
class ExecutionResult:
    """The reward, its weighted terms (each <= 0, summing to the reward), the raw measurements and the checks."""

    reward: float
    terms: dict[str, float]
    food: str
    food_distance: float
    mouth_distance: float
    other_plate_distance: float
    smoothness: float
    rms_acceleration: float
    rms_jerk: float
    collision_depth: float
    limit_violation: float
    plate_hit: bool
    mouth_hit: bool
    collision: bool
    spoon_path: np.ndarray = field(repr=False)

    def summary(self) -> dict[str, Any]:
        """Everything but the path, as plain Python values (for logs and status messages)."""
        out = {k: v for k, v in asdict(self).items() if k not in ("spoon_path", "terms")}
        out.update({f"term_{k}": v for k, v in self.terms.items()})
        return {k: (bool(v) if isinstance(v, (bool, np.bool_)) else v) for k, v in out.items()}


# ============================================================================ scene from a context
def scene_from_context(context: np.ndarray, table_z: float = 0.0) -> tuple[Scene, str]:
    """The scene and the requested food of a feeding context [soup x, y, apple x, y, head x, y, choice]."""
    c = np.asarray(context, float).reshape(-1)
    if len(c) != len(CONTEXT_NAMES):
        raise DrgmmInputError(f"a feeding context has {len(CONTEXT_NAMES)} values ({', '.join(CONTEXT_NAMES)}), "
                              f"got {len(c)}")
    if not np.all(np.isfinite(c)):
        raise DrgmmInputError("feeding context contains NaN or infinite values")
    if abs(c[6] - round(c[6])) > 1e-6 or int(round(c[6])) not in FOODS:
        raise DrgmmInputError(f"food choice must be 1 (soup) or 2 (apple), got {c[6]}")
    food = food_name(c[6])
    if np.hypot(c[4], c[5]) < 1e-6:
        raise DrgmmInputError("the head cannot be at the robot base")
    return Scene((float(c[0]), float(c[1])), (float(c[2]), float(c[3])), (float(c[4]), float(c[5])),
                 float(table_z)), food


# ============================================================================ forward kinematics
_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def _joint_kind(joint) -> tuple[str, np.ndarray] | None:
    """('R' | 'P', unit axis) of a 1-DoF pinocchio joint model, None when not supported by the batch FK."""
    name = joint.shortname()
    for prefix, kind in (("JointModelR", "R"), ("JointModelP", "P")):
        if name.startswith(prefix):
            rest = name[len(prefix):]
            if rest in _AXES:
                return kind, _AXES[rest]
            if rest in ("evoluteUnaligned", "rismaticUnaligned"):
                axis = np.asarray(joint.extract().axis, float).reshape(3)
                return kind, axis / np.linalg.norm(axis)
    return None


def _batch_axis_rotation(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues: (T, 3, 3) rotations by ``angles`` (T,) about the unit ``axis``."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


class BatchForwardKinematics:
    """Forward kinematics of a :class:`RobotModel` for many configurations at once.

    ``__call__(Q)`` with Q (T, nq) returns the world placements of every joint (T, njoints, 4, 4) (index 0 is
    the universe) and of the controlled frame (T, 4, 4). Revolute and prismatic joints (aligned or not) are
    computed in numpy, one batched product per joint; a model with any other joint type falls back to pinocchio,
    waypoint by waypoint.
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        m = robot.model
        self.parents = [int(m.parents[i]) for i in range(m.njoints)]
        self.placements = [np.array(m.jointPlacements[i].homogeneous) for i in range(m.njoints)]
        self.idx_q = [int(m.joints[i].idx_q) for i in range(m.njoints)]
        kinds = [_joint_kind(m.joints[i]) for i in range(1, m.njoints)]
        self.vectorised = all(k is not None for k in kinds)
        self.kinds = [None, *kinds]
        frame = m.frames[robot.frame_id]
        self.frame_joint = int(frame.parentJoint)
        self.frame_placement = np.array(frame.placement.homogeneous)

    def __call__(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Q = np.asarray(Q, float)
        if Q.ndim != 2 or Q.shape[1] != self.robot.nq:
            raise DrgmmInputError(f"configurations must be (T, {self.robot.nq}), got {Q.shape}")
        if not self.vectorised:
            return self._pinocchio(Q)
        T = len(Q)
        n = len(self.parents)
        out = np.empty((T, n, 4, 4))
        out[:, 0] = np.eye(4)
        for i in range(1, n):
            kind, axis = self.kinds[i]
            J = np.tile(np.eye(4), (T, 1, 1))
            q = Q[:, self.idx_q[i]]
            if kind == "R":
                J[:, :3, :3] = _batch_axis_rotation(axis, q)
            else:
                J[:, :3, 3] = q[:, None] * axis
            out[:, i] = out[:, self.parents[i]] @ (self.placements[i] @ J)
        return out, out[:, self.frame_joint] @ self.frame_placement

    def _pinocchio(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import pinocchio as pin

        m, d = self.robot.model, self.robot.data
        T, n = len(Q), len(self.parents)
        out = np.empty((T, n, 4, 4))
        tool = np.empty((T, 4, 4))
        for t in range(T):
            pin.forwardKinematics(m, d, Q[t])
            pin.updateFramePlacement(m, d, self.robot.frame_id)
            for i in range(n):
                out[t, i] = d.oMi[i].homogeneous
            tool[t] = d.oMf[self.robot.frame_id].homogeneous
        return out, tool


# ============================================================================ the executor
class FeedingExecutor:
    """Executes joint trajectories on ``robot`` (default: the Panda with the spoon) in feeding scenes."""

    def __init__(self, robot: RobotModel | None = None, weights: RewardWeights | None = None) -> None:
        self.robot = default_robot() if robot is None else robot
        self.weights = RewardWeights() if weights is None else weights
        self.fk = BatchForwardKinematics(self.robot)
        m = self.robot.model
        # joint name -> column of q (the model's order, whatever order RobotModel.joint_names lists them in)
        self.q_index = {name: int(m.joints[m.getJointId(name)].idx_q) for name in self.robot.joint_names}

    @property
    def joint_names(self) -> list[str]:
        return list(self.robot.joint_names)

    def joint_matrix(self, joint_names: Sequence[str], positions: np.ndarray) -> np.ndarray:
        """positions (T, len(joint_names)) in any joint order -> (T, nq) in the model's order (validated)."""
        names = list(joint_names)
        P = np.asarray(positions, float)
        if len(set(names)) != len(names):
            raise DrgmmInputError(f"repeated joint names in {names}")
        unknown = [n for n in names if n not in self.q_index]
        missing = [n for n in self.q_index if n not in names]
        if unknown or missing:
            raise DrgmmInputError(f"trajectory joints do not match the robot: unknown {unknown}, missing {missing} "
                                  f"(expected {self.joint_names})")
        if P.ndim != 2 or P.shape[1] != len(names):
            raise DrgmmInputError(f"positions must be (T, {len(names)}), got {P.shape}")
        if not np.all(np.isfinite(P)):
            raise DrgmmInputError("trajectory positions contain NaN or infinite values")
        Q = np.empty((len(P), self.robot.nq))
        for j, n in enumerate(names):
            Q[:, self.q_index[n]] = P[:, j]
        return Q

    def execute(self, scene: Scene, food: str | int, joint_names: Sequence[str], times: np.ndarray,
                positions: np.ndarray) -> ExecutionResult:
        """Run the trajectory by forward kinematics in ``scene`` for ``food`` and score it."""
        f = food_name(food)
        Q = self.joint_matrix(joint_names, positions)
        t = np.asarray(times, float).reshape(-1)
        if len(Q) < MIN_WAYPOINTS:
            raise DrgmmInputError(f"a trajectory needs at least {MIN_WAYPOINTS} waypoints, got {len(Q)}")
        if len(t) != len(Q):
            raise DrgmmInputError(f"{len(t)} times for {len(Q)} waypoints")
        if not np.all(np.isfinite(t)):
            raise DrgmmInputError("trajectory times contain NaN or infinite values")
        if not np.all(np.diff(t) > 0):
            raise DrgmmInputError("trajectory times (time_from_start) must be strictly increasing")
        w = self.weights
        joints, tool = self.fk(Q)
        spoon = tool[:, :3, 3]

        # reach the food during the food phase, the mouth at the end
        z = (t - t[0]) / (t[-1] - t[0])
        phase = (z >= FOOD_PHASE[0]) & (z <= FOOD_PHASE[1])
        food_pt = scene.food_point(f)
        other = "apple" if f == "soup" else "soup"
        d_food = float(np.min(np.linalg.norm(spoon[phase] - food_pt, axis=1))) if phase.any() else float(
            np.min(np.linalg.norm(spoon - food_pt, axis=1)))
        d_mouth = float(np.linalg.norm(spoon[-1] - scene.mouth))
        d_other = float(np.min(np.linalg.norm(spoon - scene.food_point(other), axis=1)))

        # smoothness: time-weighted RMS acceleration and jerk
        V = np.gradient(Q, t, axis=0, edge_order=2)
        A = np.gradient(V, t, axis=0, edge_order=2)
        Jk = np.gradient(A, t, axis=0, edge_order=2)
        dt = np.gradient(t)
        wt = dt / dt.sum()
        rms_acc = float(np.sqrt(np.sum(wt * np.sum(A ** 2, axis=1)) / Q.shape[1]))
        rms_jerk = float(np.sqrt(np.sum(wt * np.sum(Jk ** 2, axis=1)) / Q.shape[1]))
        smooth = rms_acc / ACC_SCALE + rms_jerk / JERK_SCALE

        # collisions: spoon, controlled frame's joint and every joint origin vs the other plate and the table
        pts = np.concatenate([spoon[:, None, :], joints[:, 1:, :3, 3]], axis=1)  # (T, P, 3)
        centre = scene.plate_xy(other)
        r_xy = np.linalg.norm(pts[..., :2] - centre, axis=-1)
        height = pts[..., 2] - scene.table_z
        radial = PLATE_RADIUS[other] - r_xy
        vertical = OTHER_PLATE_HEIGHT - height
        inside = (radial > 0) & (vertical > 0) & (height >= 0)
        plate_depth = np.where(inside, np.minimum(radial, vertical), 0.0)
        table_depth = np.maximum(-height, 0.0)
        depth = float(max(plate_depth.max(), table_depth.max()))

        # joint position and velocity limits
        lo, hi = self.robot.lower, self.robot.upper
        pos_excess = float(np.max(np.maximum(lo - Q, 0.0) + np.maximum(Q - hi, 0.0)))
        vlim = np.where(self.robot.velocity_limit > 0, self.robot.velocity_limit, np.inf)
        vel_excess = float(max(np.max(np.abs(V) / vlim) - 1.0, 0.0))
        limits = pos_excess + vel_excess

        terms = {"food": -w.food * d_food, "mouth": -w.mouth * d_mouth, "smooth": -w.smooth * smooth,
                 "collision": -w.collision * depth, "limits": -w.limits * limits}
        reward = float(sum(terms.values()))
        if not np.isfinite(reward):  # pragma: no cover - finite inputs give a finite reward
            raise DrgmmInputError("the reward is not finite")
        return ExecutionResult(reward=reward, terms=terms, food=f, food_distance=d_food, mouth_distance=d_mouth,
                               other_plate_distance=d_other, smoothness=float(smooth), rms_acceleration=rms_acc,
                               rms_jerk=rms_jerk, collision_depth=depth, limit_violation=limits,
                               plate_hit=d_food <= PLATE_HIT_TOL, mouth_hit=d_mouth <= MOUTH_HIT_TOL,
                               collision=depth > 0.0, spoon_path=spoon)

    def execute_context(self, context: np.ndarray, joint_names: Sequence[str], times: np.ndarray,
                        positions: np.ndarray, table_z: float = 0.0) -> ExecutionResult:
        """:meth:`execute` in the scene and for the food of a feeding context (the ground truth layout)."""
        scene, food = scene_from_context(context, table_z)
        return self.execute(scene, food, joint_names, times, positions)
