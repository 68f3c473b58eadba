"""Executing a joint trajectory on the robot model in a feeding scene, and its reward (ROS-free).

The simulated executor of the feeding task (``executor_sim_node`` is a thin shell on this module). A joint
trajectory (joint names, times ``t`` (T,), positions ``Q`` (T, n)) is "executed" by forward kinematics of the
robot (the Panda with the spoon, :func:`drgmm_core.tasks.feeding.tool.feeding_robot`, by default): no dynamics,
the arm is assumed to follow the commanded positions exactly. The forward kinematics is vectorised over the
waypoints (one batched 4x4 product per joint, :class:`~drgmm_core.robot.kinematics.BatchForwardKinematics`), and
so is every term.

Scene and food come from the feeding context layout (:data:`drgmm_core.tasks.feeding.world.CONTEXT_NAMES`: soup x, y,
apple x, y, head x, y, choice; 1 = soup, 2 = apple), see :func:`drgmm_core.tasks.feeding.world.scene_from_context`.

Reward (higher is better, 0 is the best possible)
-------------------------------------------------
``reward = -(w_food * food_distance + w_mouth * mouth_distance + w_smooth * smoothness
             + w_collision * collision_depth + w_limits * limit_violation)``

with the weights of :class:`RewardWeights` (defaults in brackets) and the terms, all >= 0:

* ``food_distance`` (m) [w_food = 10 /m]: the smallest 3-D distance between the spoon-bowl centre and the chosen
  food point (plate centre at the food height, ``Scene.food_point``) while the phase ``t / t[-1]`` is inside the
  food phase ``world.FOOD_PHASE``. 2 cm (the evaluation's plate-hit tolerance) costs 0.2.
* ``mouth_distance`` (m) [w_mouth = 10 /m]: distance between the spoon-bowl centre at the last waypoint and the
  mouth.
* ``smoothness`` (dimensionless) [w_smooth = 0.02]: the time-weighted RMS joint acceleration over
  ``ACC_SCALE`` = 1 rad/s^2 plus the RMS joint jerk over ``JERK_SCALE`` = 10 rad/s^3 (derivatives by second-order
  finite differences on the given, possibly non-uniform, times). The feeding demonstrations
  (``drgmm_core.experiments.feeding.demonstration``, IK joint paths executed in 10 s) score 0.5 - 1.3 (cost
  0.01 - 0.03, less than a 5 mm miss); 2 mrad of white joint noise on 200 waypoints doubles it.
* ``collision_depth`` (m) [w_collision = 50 /m]: the deepest penetration, over all waypoints, of any checked point
  (the spoon-bowl centre, the controlled frame's parent joint origin and every joint origin) into the *other*
  plate — a vertical cylinder of radius ``world.PLATE_RADIUS`` and height ``OTHER_PLATE_HEIGHT`` = 0.05 m above
  the table — or below the table top. The depth inside the cylinder is the smaller of the radial and the vertical
  distances to its surface. 1 cm costs 0.5.
* ``limit_violation`` [w_limits = 10]: the largest excursion beyond a joint position limit (rad) plus the largest
  excess of a joint speed over its velocity limit, as a fraction of that limit.

The feeding checks (:func:`feeding_checks`, the one computation of them: the executor's result, the experiment's
evaluation and the demo's use it): ``food_distance`` as above, ``mouth_distance`` as above, ``other_plate_distance``
(the smallest distance of the spoon path to the other food point), ``plate_hit`` (food distance <= 2 cm),
``mouth_hit`` (mouth distance <= 2 cm), ``other_plate_clear`` (other-plate distance >= 8 cm). The result of
:meth:`FeedingExecutor.execute` carries them, ``collision`` (any penetration) and the spoon path.

Input errors (wrong or repeated joint names, NaN, fewer than 4 waypoints, times not strictly increasing) raise
:class:`drgmm_core.errors.DrgmmInputError` with one line; no reward is computed for them.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import asdict, dataclass, field
from typing import Any, Sequence

import numpy as np

from ...errors import DrgmmInputError
from ...model.credit import RewardTerm
from ...robot.kinematics import BatchForwardKinematics, RobotModel
from ...robot.motion import MotionCheck
from ...settings import setting, settings_class
from .tool import feeding_robot
from .world import (FOOD_PHASE, MOUTH_HIT_TOL, OTHER_PLATE_CLEARANCE, PLATE_HIT_TOL, PLATE_RADIUS, Scene, food_name,
                    other_food, scene_from_context)


# ============================================================================ reward
#: what each term depends on, for credit by terms (the others: the arm's pose)
TERM_FEATURE = {"food": "position", "mouth": "position"}
#: height above the table of the other plate's collision cylinder (plate rim plus food), metres
OTHER_PLATE_HEIGHT = 0.05
#: normalisers of the smoothness term
ACC_SCALE = 1.0  # rad/s^2
JERK_SCALE = 10.0  # rad/s^3


@dataclass(frozen=True)
class FeedingChecks:
    """The feeding checks of one spoon path (distances in m, 3-D, to the scene's food points and mouth).

    ``food_distance``: closest approach to the requested food point during the food phase; ``mouth_distance``:
    the last point to the mouth; ``other_plate_distance``: closest approach to the other food point over the
    whole path; ``plate_hit`` = food distance <= ``PLATE_HIT_TOL``, ``mouth_hit`` = mouth distance <=
    ``MOUTH_HIT_TOL``, ``other_plate_clear`` = other-plate distance >= ``OTHER_PLATE_CLEARANCE``; ``food_index``:
    the path point of the closest approach to the food.

    Attributes
    ----------
    food : str
    food_distance, mouth_distance, other_plate_distance : float
    plate_hit, mouth_hit, other_plate_clear : bool
    food_index : int
    """

    food: str
    food_distance: float
    mouth_distance: float
    other_plate_distance: float
    plate_hit: bool
    mouth_hit: bool
    other_plate_clear: bool
    food_index: int = 0


def feeding_checks(scene: Scene, food: str | int, spoon_path: np.ndarray,
                   phase: np.ndarray | None = None) -> FeedingChecks:
    """The feeding checks of a spoon path in ``scene`` for ``food`` (the one implementation of them).

    Parameters
    ----------
    scene : Scene
        The feeding scene.
    food : str or int
        The requested food (name or code).
    spoon_path : ndarray, shape (T, 3) or (T, >= 3)
        Spoon-bowl centre along the motion (further columns, e.g. a rotation vector, are ignored).
    phase : ndarray, shape (T,), optional
        Phase in [0, 1] of each point (default: uniform, ``linspace(0, 1, T)``). The food distance is taken over
        the points whose phase lies in ``FOOD_PHASE``, over the whole path when there is none.

    Returns
    -------
    FeedingChecks
    """
    f = food_name(food)
    pos = np.asarray(spoon_path, float)
    if pos.ndim != 2 or pos.shape[1] < 3 or len(pos) == 0:
        raise DrgmmInputError(f"a spoon path is (T >= 1, 3), got {pos.shape}")
    pos = pos[:, :3]
    z = np.linspace(0.0, 1.0, len(pos)) if phase is None else np.asarray(phase, float).reshape(-1)
    if len(z) != len(pos):
        raise DrgmmInputError(f"{len(z)} phase values for {len(pos)} path points")
    in_phase = (z >= FOOD_PHASE[0]) & (z <= FOOD_PHASE[1])
    near = np.flatnonzero(in_phase) if in_phase.any() else np.arange(len(pos))
    dist = np.linalg.norm(pos[near] - scene.food_point(f), axis=1)
    i_food = int(near[np.argmin(dist)])
    d_food = float(dist.min())
    d_mouth = float(np.linalg.norm(pos[-1] - scene.mouth))
    d_other = float(np.min(np.linalg.norm(pos - scene.food_point(other_food(f)), axis=1)))
    return FeedingChecks(food=f, food_distance=d_food, mouth_distance=d_mouth, other_plate_distance=d_other,
                         plate_hit=d_food <= PLATE_HIT_TOL, mouth_hit=d_mouth <= MOUTH_HIT_TOL,
                         other_plate_clear=d_other >= OTHER_PLATE_CLEARANCE, food_index=i_food)


_WEIGHT = "Weight of the {} in the feeding reward (minus the sum of each weight times its term)."


@settings_class
class RewardWeights:
    """Weights of the reward terms (the module docstring gives each term and its unit); executor_sim_node's
    parameters of the same names."""

    w_food: float = setting(10.0, _WEIGHT.format("food distance (the spoon's closest approach to the chosen food "
                                                 "in the food phase)"), range=(0.0, 1e6), unit="1/m")
    w_mouth: float = setting(10.0, _WEIGHT.format("mouth distance (the spoon's distance to the mouth at the end)"),
                             range=(0.0, 1e6), unit="1/m")
    w_smooth: float = setting(0.02, _WEIGHT.format("smoothness (RMS joint acceleration and jerk, scaled)"),
                              range=(0.0, 1e6))
    w_collision: float = setting(50.0, _WEIGHT.format("collision depth (the deepest penetration into the other "
                                                      "plate or below the table)"), range=(0.0, 1e6), unit="1/m")
    w_limits: float = setting(10.0, _WEIGHT.format("joint limit excess (beyond a position limit, rad, plus over a "
                                                   "velocity limit, as a fraction of it)"), range=(0.0, 1e6))


@dataclass
class ExecutionResult:
    """The reward, its weighted terms (each <= 0, summing to the reward), the raw measurements and the checks
    (the fields of :class:`FeedingChecks`, ``collision``: any penetration), and the spoon path (T, 3).
    ``term_times`` says when each term was measured (s from the trajectory's first point, (start, end)): the food
    term at the closest approach to the food, the mouth term at the last point; the collision term (the deepest
    penetration anywhere), smoothness and limits over the whole trajectory; :meth:`reward_terms` gives them as the
    learner takes them.

    Attributes
    ----------
    reward : float
    terms : dict of str to float
    food : str
    food_distance, mouth_distance, other_plate_distance : float
    smoothness, rms_acceleration, rms_jerk : float
    collision_depth, limit_violation : float
    plate_hit, mouth_hit, other_plate_clear, collision : bool
    spoon_path : (T, 3) array
    term_times : dict of str to (float, float)
    food_index : int
    """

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
    other_plate_clear: bool
    collision: bool
    spoon_path: np.ndarray = field(repr=False)
    term_times: dict[str, tuple[float, float]] = field(default_factory=dict, repr=False)
    food_index: int = 0

    def reward_terms(self) -> tuple[RewardTerm, ...]:
        """The terms with the interval each was measured on and what it depends on (the spoon's position for
        food and mouth, the arm's pose otherwise), for credit by terms (:mod:`drgmm_core.model.credit`).

        Returns
        -------
        tuple of RewardTerm
        """
        out = []
        for name, value in self.terms.items():
            start, end = self.term_times.get(name, (0.0, math.inf))
            out.append(RewardTerm(name, float(value), float(start), float(end), TERM_FEATURE.get(name, "pose")))
        return tuple(out)

    def summary(self) -> dict[str, Any]:
        """Everything but the path, as plain Python values (for logs and status messages).

        Returns
        -------
        dict
        """
        out = {k: v for k, v in asdict(self).items() if k not in ("spoon_path", "terms", "term_times")}
        out.update({f"term_{k}": v for k, v in self.terms.items()})
        return {k: (bool(v) if isinstance(v, (bool, np.bool_)) else v) for k, v in out.items()}


# ============================================================================ the executor
class FeedingExecutor(MotionCheck):
    """Executes joint trajectories by forward kinematics in feeding scenes and scores them; a trajectory is checked
    as the simulated arm checks every motion (:class:`~drgmm_core.robot.motion.MotionCheck`: ``joint_matrix``,
    ``checked``).

    Parameters
    ----------
    robot : RobotModel, optional
        The controlled robot (default: :func:`feeding_robot`, the Panda with the spoon).
    weights : RewardWeights, optional
        Weights of the reward terms (default: ``RewardWeights()``).
    """

    def __init__(self, robot: RobotModel | None = None, weights: RewardWeights | None = None) -> None:
        super().__init__(feeding_robot() if robot is None else robot)
        self.weights = RewardWeights() if weights is None else weights
        self.fk = BatchForwardKinematics(self.robot)

    def execute(self, scene: Scene, food: str | int, joint_names: Sequence[str], times: np.ndarray,
                positions: np.ndarray) -> ExecutionResult:
        """Run the trajectory by forward kinematics in ``scene`` for ``food`` and score it.

        Parameters
        ----------
        scene : Scene
            The true scene.
        food : str or int
            The requested food.
        joint_names : sequence of str, length n
            The robot's joints, in any order.
        times : ndarray, shape (T,)
            Strictly increasing times from the start (s), T >= ``MIN_WAYPOINTS``.
        positions : ndarray, shape (T, n)
            Joint positions (rad, m) in the order of ``joint_names``.

        Returns
        -------
        ExecutionResult
        """
        f = food_name(food)
        Q, t = self.checked(joint_names, times, positions)
        w = self.weights
        joints, tool = self.fk(Q)
        spoon = tool[:, :3, 3]
        # reach the food during the food phase, the mouth at the end
        checks = feeding_checks(scene, f, spoon, (t - t[0]) / (t[-1] - t[0]))
        V, rms_acc, rms_jerk = _rms_acceleration_and_jerk(Q, t)
        smooth = rms_acc / ACC_SCALE + rms_jerk / JERK_SCALE
        # collisions: spoon, controlled frame's joint and every joint origin vs the other plate and the table
        pts = np.concatenate([spoon[:, None, :], joints[:, 1:, :3, 3]], axis=1)  # (T, P, 3)
        depth = _collision_depth(scene, other_food(f), pts)
        limits = self._limit_violation(Q, V)
        terms = {"food": -w.w_food * checks.food_distance, "mouth": -w.w_mouth * checks.mouth_distance,
                 "smooth": -w.w_smooth * smooth, "collision": -w.w_collision * depth, "limits": -w.w_limits * limits}
        reward = float(sum(terms.values()))
        if not np.isfinite(reward):  # pragma: no cover - finite inputs give a finite reward
            raise DrgmmInputError("the reward is not finite")
        t0, whole = float(t[0]), (0.0, float(t[-1] - t[0]))
        when = {"food": (float(t[checks.food_index]) - t0,) * 2, "mouth": (whole[1],) * 2,
                "collision": whole, "smooth": whole, "limits": whole}
        return ExecutionResult(reward=reward, terms=terms, **asdict(checks), smoothness=float(smooth),
                               rms_acceleration=rms_acc, rms_jerk=rms_jerk, collision_depth=depth,
                               limit_violation=limits, collision=depth > 0.0, spoon_path=spoon, term_times=when)

    def _limit_violation(self, Q: np.ndarray, V: np.ndarray) -> float:
        """Largest excursion beyond a position limit (rad) plus the largest speed excess over the velocity limit
        (fraction of the limit) of positions Q and velocities V (T, nq)."""
        lo, hi = self.robot.lower, self.robot.upper
        pos_excess = float(np.max(np.maximum(lo - Q, 0.0) + np.maximum(Q - hi, 0.0)))
        vlim = np.where(self.robot.velocity_limit > 0, self.robot.velocity_limit, np.inf)
        vel_excess = float(max(np.max(np.abs(V) / vlim) - 1.0, 0.0))
        return pos_excess + vel_excess

    def execute_context(self, context: np.ndarray, joint_names: Sequence[str], times: np.ndarray,
                        positions: np.ndarray, table_z: float = 0.0) -> ExecutionResult:
        """:meth:`execute` in the scene and for the food of a feeding context (the ground truth layout).

        Parameters
        ----------
        context : (7,) array
            The feeding context.
        joint_names : sequence of str
            The trajectory's joints.
        times : (T,) array
            Times from start (s).
        positions : (T, n) array
            Joint positions.
        table_z : float
            Height of the table (m).

        Returns
        -------
        ExecutionResult
        """
        scene, food = scene_from_context(context, table_z)
        return self.execute(scene, food, joint_names, times, positions)


def _rms_acceleration_and_jerk(Q: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Joint velocities (T, n) and the time-weighted RMS joint acceleration and jerk of positions Q (T, n) at
    times t (T,) (second-order finite differences)."""
    V = np.gradient(Q, t, axis=0, edge_order=2)
    A = np.gradient(V, t, axis=0, edge_order=2)
    Jk = np.gradient(A, t, axis=0, edge_order=2)
    dt = np.gradient(t)
    wt = dt / dt.sum()
    rms_acc = float(np.sqrt(np.sum(wt * np.sum(A ** 2, axis=1)) / Q.shape[1]))
    rms_jerk = float(np.sqrt(np.sum(wt * np.sum(Jk ** 2, axis=1)) / Q.shape[1]))
    return V, rms_acc, rms_jerk


def _collision_depth(scene: Scene, other: str, pts: np.ndarray) -> float:
    """Deepest penetration (m) of points (T, P, 3) into the ``other`` plate's cylinder or below the table."""
    centre = scene.plate_xy(other)
    r_xy = np.linalg.norm(pts[..., :2] - centre, axis=-1)
    height = pts[..., 2] - scene.table_z
    radial = PLATE_RADIUS[other] - r_xy
    vertical = OTHER_PLATE_HEIGHT - height
    inside = (radial > 0) & (vertical > 0) & (height >= 0)
    plate_depth = np.where(inside, np.minimum(radial, vertical), 0.0)
    table_depth = np.maximum(-height, 0.0)
    return float(max(plate_depth.max(), table_depth.max()))


# ============================================================================ the task file's reward
_EXECUTORS: "weakref.WeakKeyDictionary[RobotModel, FeedingExecutor]" = weakref.WeakKeyDictionary()


def feeding_reward(scene: Any, motion: Any) -> tuple[float, tuple[RewardTerm, ...], dict[str, Any]]:
    """Feeding's reward function (``feeding.task.yaml``'s ``reward``): :meth:`FeedingExecutor.execute` of the
    motion in the true scene, with the executor's weights.

    Parameters
    ----------
    scene : drgmm_core.sim.scoring.TrueScene
        The true feeding context, the robot, the executor's settings (``table_z``; ``reward``: the
        :class:`RewardWeights` built from the node's ``w_*`` parameters, :attr:`feeding_reward.settings`; None: the
        defaults).
    motion : Trajectory
        The executed motion (joint names, times, positions).

    Returns
    -------
    reward : float
    terms : tuple of RewardTerm
    details : dict
        :meth:`ExecutionResult.summary` (the distances and checks).
    """
    executor = _EXECUTORS.get(scene.robot)
    if executor is None:
        executor = _EXECUTORS[scene.robot] = FeedingExecutor(scene.robot)
    weights = getattr(scene.settings, "reward", None)
    executor.weights = RewardWeights() if weights is None else weights
    res = executor.execute_context(scene.values, motion.joint_names, motion.times, motion.positions,
                                   float(scene.settings.table_z))
    return res.reward, res.reward_terms(), res.summary()


#: the settings feeding's reward takes (the simulated executor builds them from its parameters of these names)
feeding_reward.settings = RewardWeights
