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
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from ..errors import DrgmmInputError
from ..robot.kinematics import RobotModel, load_panda


# ============================================================================ the tool
#: distance from the Panda TCP to the spoon-bowl centre along the spoon (m)
SPOON_LENGTH = 0.12
#: angle of the spoon below the TCP x axis, toward the TCP z (approach) axis (rad)
SPOON_ANGLE = 0.0


def spoon_offset(length: float = SPOON_LENGTH, angle: float = SPOON_ANGLE) -> pin.SE3:
    """TCP -> spoon frame. In TCP coordinates: spoon x = (cos a, 0, sin a), spoon y = (0, -1, 0), spoon z =
    (sin a, 0, -cos a) (the bowl normal), origin ``length`` along spoon x.

    The spoon is rigidly held by the hand: its frame is the ``panda_hand_tcp`` frame (between the fingertips,
    0.1034 m out of the flange) composed with this placement. Origin: the centre of the spoon bowl, the point
    that touches the food and the mouth. Axes: spoon x (the direction the spoon points) = TCP x turned by
    ``angle`` toward TCP z (0 by default: the handle lies straight across the fingers, horizontal when the hand
    points down), spoon z (the bowl normal) = -TCP z turned alike (*up* when the hand points down), spoon y =
    z cross x (= -TCP y). So with the Panda in its SRDF ``default`` posture (hand pointing down) the spoon frame
    is aligned with the base frame: the spoon is level, points along +x and its bowl faces up. (A bent spoon,
    ``angle`` > 0, was tried: it brings the wrist closer to the base and makes plates near the robot
    unreachable.)
    """
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, 0.0, s], [0.0, -1.0, 0.0], [s, 0.0, -c]])
    return pin.SE3(R, length * R[:, 0])


SPOON_OFFSET = spoon_offset()
#: the spoon as the ``tool_offset`` parameter of the nodes (policy, executor): [x, y, z, roll, pitch, yaw] of the
#: spoon frame in the Panda TCP frame (m, rad); the one definition of the tool every node reads
SPOON_TOOL_OFFSET = (*(float(v) for v in SPOON_OFFSET.translation),
                     *(float(v) for v in pin.rpy.matrixToRpy(SPOON_OFFSET.rotation)))
#: the name of the controlled frame the spoon adds to the robot model
SPOON_FRAME = "spoon"


def feeding_robot(urdf_path: str | Path | None = None) -> RobotModel:
    """The feeding robot: the Panda arm (7 joints, fingers locked) controlling the ``spoon`` frame."""
    return load_panda(SPOON_OFFSET, urdf_path, tool_frame=SPOON_FRAME)


# ============================================================================ the world
FOODS = {1: "soup", 2: "apple"}
FOOD_CODES = {v: k for k, v in FOODS.items()}
DOF_NAMES = ["x", "y", "z", "rx", "ry", "rz"]
CONTEXT_NAMES = ["soup_x", "soup_y", "apple_x", "apple_y", "head_x", "head_y", "choice"]

PLATE_RANGE = ((0.35, 0.60), (-0.30, 0.30))
HEAD_RANGE = ((0.70, 0.85), (-0.30, 0.30))
RANGES = {"soup": PLATE_RANGE, "apple": PLATE_RANGE, "head": HEAD_RANGE}
MIN_PLATE_SEPARATION = 0.22
MIN_HEAD_CLEARANCE = 0.20
MOUTH_HEIGHT = 0.25
FOOD_HEIGHT = {"soup": 0.02, "apple": 0.03}
PLATE_RADIUS = {"soup": 0.10, "apple": 0.09}
PRE_MOUTH_DISTANCE = 0.10
#: phase window of the food phase used by the evaluation (nominal [0.22, 0.50] widened by the timing warps)
FOOD_PHASE = (0.12, 0.62)
PLATE_HIT_TOL = 0.02
OTHER_PLATE_CLEARANCE = 0.08
MOUTH_HIT_TOL = 0.02
N_STEPS = 200
#: nominal duration of a demonstration (s): its joint path must respect the Panda's velocity limits at this pace
#: (a person moving the real robot cannot make it jump between IK branches)
DEMO_DURATION = 10.0


# ============================================================================ scene
@dataclass(frozen=True)
class Scene:
    soup_xy: tuple[float, float]
    apple_xy: tuple[float, float]
    head_xy: tuple[float, float]
    table_z: float = 0.0
    mouth_height: float = MOUTH_HEIGHT

    @property
    def mouth(self) -> np.ndarray:
        return np.array([self.head_xy[0], self.head_xy[1], self.table_z + self.mouth_height])

    @property
    def face_normal(self) -> np.ndarray:
        """Unit horizontal vector from the mouth toward the robot base (the face looks at the robot)."""
        h = np.array([self.head_xy[0], self.head_xy[1], 0.0])
        return -h / np.linalg.norm(h)

    def plate_xy(self, food: str | int) -> np.ndarray:
        f = food_name(food)
        return np.array(self.soup_xy if f == "soup" else self.apple_xy, float)

    def food_point(self, food: str | int) -> np.ndarray:
        f = food_name(food)
        xy = self.plate_xy(f)
        return np.array([xy[0], xy[1], self.table_z + FOOD_HEIGHT[f]])

    def context(self, food: str | int) -> np.ndarray:
        return np.array([*self.soup_xy, *self.apple_xy, *self.head_xy, float(FOOD_CODES[food_name(food)])])

    def in_ranges(self) -> bool:
        return all(_inside(getattr(self, f"{k}_xy"), r) for k, r in RANGES.items())

    def distance_outside(self) -> float:
        """Largest distance (m) by which an object lies outside its range box (0 inside)."""
        return max(_outside_distance(getattr(self, f"{k}_xy"), r) for k, r in RANGES.items())


def food_name(food: str | int) -> str:
    if isinstance(food, str) and food in FOOD_CODES:
        return food
    try:
        code = int(round(float(food)))
    except (TypeError, ValueError):
        code = -1
    if code not in FOODS:
        raise DrgmmInputError(f"food must be 'soup'/'apple' or 1/2, got {food!r}")
    return FOODS[code]


def _inside(xy, rng_box) -> bool:
    (x0, x1), (y0, y1) = rng_box
    return x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1


def _outside_distance(xy, rng_box) -> float:
    (x0, x1), (y0, y1) = rng_box
    dx = max(x0 - xy[0], 0.0, xy[0] - x1)
    dy = max(y0 - xy[1], 0.0, xy[1] - y1)
    return float(np.hypot(dx, dy))


def _layout_ok(soup, apple, head) -> bool:
    soup, apple, head = (np.asarray(v, float) for v in (soup, apple, head))
    return (np.linalg.norm(soup - apple) >= MIN_PLATE_SEPARATION
            and np.linalg.norm(head - soup) >= MIN_HEAD_CLEARANCE
            and np.linalg.norm(head - apple) >= MIN_HEAD_CLEARANCE)


def _uniform(rng: np.random.Generator, box, grow: float = 0.0) -> tuple[float, float]:
    (x0, x1), (y0, y1) = box
    return (float(rng.uniform(x0 - grow, x1 + grow)), float(rng.uniform(y0 - grow, y1 + grow)))


def random_scene(rng: np.random.Generator, table_z: float = 0.0) -> Scene:
    """Plates and head uniform in their ranges, redrawn until the layout constraints hold."""
    for _ in range(10000):
        soup, apple, head = (_uniform(rng, RANGES[k]) for k in ("soup", "apple", "head"))
        if _layout_ok(soup, apple, head):
            return Scene(soup, apple, head, table_z)
    raise RuntimeError("could not draw a valid scene")  # pragma: no cover


def out_of_range_scene(rng: np.random.Generator, margin: tuple[float, float] = (0.10, 0.40),
                       table_z: float = 0.0) -> Scene:
    """A valid layout with at least one object outside its range box by a distance drawn in ``margin``:
    one object (chosen at random) is moved out along x or y, the others stay inside."""
    for _ in range(10000):
        s = random_scene(rng, table_z)
        objs = {"soup": s.soup_xy, "apple": s.apple_xy, "head": s.head_xy}
        key = ("soup", "apple", "head")[int(rng.integers(3))]
        (x0, x1), (y0, y1) = RANGES[key]
        d = float(rng.uniform(*margin))
        side = int(rng.integers(4))
        x, y = objs[key]
        if side == 0:
            x = x0 - d
        elif side == 1:
            x = x1 + d
        elif side == 2:
            y = y0 - d
        else:
            y = y1 + d
        objs[key] = (x, y)
        if np.hypot(x, y) < 0.15:  # not inside the robot
            continue
        if _layout_ok(objs["soup"], objs["apple"], objs["head"]):
            return Scene(objs["soup"], objs["apple"], objs["head"], table_z)
    raise RuntimeError("could not draw an out-of-range scene")  # pragma: no cover



# ============================================================================ reward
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
        self.robot = feeding_robot() if robot is None else robot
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
