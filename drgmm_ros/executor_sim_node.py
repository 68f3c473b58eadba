"""executor_sim_node: "executes" each rollout's joint trajectory on the Panda model by forward kinematics in the
simulated feeding scene and publishes its reward — a thin ROS shell on :mod:`drgmm_core.tasks.feeding`.

Topics
------
* subscribes ``/drgmm/rollout`` (``drgmm_interfaces/Rollout``, RELIABLE keep-last ``qos_depth``): the unit of
  execution. A Rollout carries its id *and* the trajectory, so no pairing is needed to know which rollout a
  reward belongs to.
* subscribes ``/drgmm/joint_trajectory`` (``trajectory_msgs/JointTrajectory``, RELIABLE): the same trajectories the
  policy sends to the arm. A trajectory whose content (joint names, times, positions) equals the trajectory of a
  rollout received within ``pair_timeout`` s (before or after it) is that rollout's and is not executed twice. A
  trajectory without a rollout (e.g. from ``ros2 topic pub``) is executed after ``pair_timeout`` when
  ``score_bare_trajectories`` is true, and its score goes to the status and the log only: there is no rollout id to
  publish a reward for.
* subscribes ``/sim/context_truth`` (``std_msgs/Float64MultiArray``, the feeding context layout: soup x, y, apple
  x, y, head x, y, choice; RELIABLE, once VOLATILE and once TRANSIENT_LOCAL so that the latched last scene of
  ``camera_sim_node`` reaches an executor started later) from ``camera_sim_node``: the ground-truth scene (the
  table height is this node's ``table_z`` parameter: keep it equal to the camera simulator's). The last ``scene_history``
  distinct scenes are kept; a rollout is executed in the newest one whose object positions are within
  ``scene_match_tolerance`` (m, max over the 6 coordinates) of the rollout's context, i.e. the scene the rollout was
  planned for even when the simulator has already moved on (0 = always the newest scene); the scene's choice must
  equal the rollout's (the same table asked for the other food is another episode). The food to reach is the
  ground truth's choice. A rollout without a matching scene waits up to ``scene_timeout`` s, then is dropped.
* publishes ``/drgmm/reward`` (``drgmm_interfaces/Reward``: rollout id, reward; RELIABLE keep-last ``qos_depth``).
* publishes ``/sim/next_episode`` (``std_msgs/Empty``) after each executed rollout — and, when
  ``next_episode_on_failure`` is true, after a rollout that was refused or dropped — so that the camera simulator
  draws a new scene.
* publishes ``/drgmm/status`` (``diagnostic_msgs/DiagnosticArray``, name ``executor_sim_node``): after every
  execution (level ok; values rollout_id, reward, its terms and distances, context_error = max |rollout context -
  ground truth| over the object coordinates, food, planned_food) and every refusal (warn, with the reason).

The reward (``drgmm_core.tasks.feeding``): -(w_food * food distance in the food phase + w_mouth * final mouth distance
+ w_smooth * joint acceleration/jerk + w_collision * penetration into the other plate or the table + w_limits *
joint limit excess); the weights are parameters, changeable at run time.

Bad rollouts/trajectories (empty id, NaN/inf, joint names other than the robot's, ragged points, fewer than 4
points, times not strictly increasing) and bad ground-truth messages (wrong size or names, NaN, a choice that is not
1/2) are refused with one log line and a warn status; no reward is published for them and the node stays up.
"""

from __future__ import annotations

import hashlib
import time
from collections import OrderedDict, deque
from dataclasses import dataclass

import numpy as np

from drgmm_ros.node_utils import declare, run  # first: loopback DDS env before rclpy

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Empty, Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from drgmm_core.errors import DrgmmInputError  # noqa: E402
from drgmm_core.tasks.feeding import FeedingExecutor, RewardWeights, scene_from_context  # noqa: E402
from drgmm_core.tasks.feeding import CONTEXT_NAMES, FOODS, Scene  # noqa: E402
from drgmm_core.robot.kinematics import PANDA_ARM_JOINTS, PANDA_TCP_FRAME, RobotModel, load_panda  # noqa: E402
from drgmm_core.tasks.feeding import spoon_offset  # noqa: E402
from drgmm_ros import conversions as conv  # noqa: E402

NODE_NAME = "executor_sim_node"
WEIGHTS = ("food", "mouth", "smooth", "collision", "limits")
_DEFAULT_W = RewardWeights()


@dataclass
class _Truth:
    values: np.ndarray
    scene: Scene
    food: str
    received: float


@dataclass
class _Job:
    rollout_id: str
    context: np.ndarray
    names: list
    times: np.ndarray
    positions: np.ndarray
    planned_food: str | None
    deadline: float


def trajectory_key(names, times: np.ndarray, positions: np.ndarray) -> str:
    """Content key of a trajectory (joint names, times, positions), to recognise a rollout's trajectory."""
    h = hashlib.sha1()
    h.update("\0".join(names).encode())
    h.update(np.ascontiguousarray(times, float).tobytes())
    h.update(np.ascontiguousarray(positions, float).tobytes())
    return h.hexdigest()


class ExecutorSimNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        if conv.Rollout is None:
            raise ImportError("drgmm_interfaces is not built: run `make venv` (or colcon build on a full install)")
        urdf = declare(self, "urdf_path", "", "Robot URDF; empty = the Panda of example-robot-data.",
                       read_only=True)
        tip = declare(self, "tip_frame", PANDA_TCP_FRAME, "Frame holding the spoon.", read_only=True)
        joints = declare(self, "joint_names", list(PANDA_ARM_JOINTS), "Controlled joints (the others are locked "
                         "at their neutral value); trajectories must name exactly these.", read_only=True)
        spoon = declare(self, "spoon_length", 0.12, "Distance (m) from tip_frame to the spoon-bowl centre along the "
                        "spoon.", lo=0.0, hi=1.0, read_only=True)
        self.table_z = declare(self, "table_z", 0.0, "Height (m) of the table top in the robot base frame.",
                               lo=-2.0, hi=2.0)
        for w in WEIGHTS:
            declare(self, f"w_{w}", float(getattr(_DEFAULT_W, w)), f"Weight of the {w} term of the reward "
                    "(drgmm_core.tasks.feeding).", lo=0.0, hi=1e6)
        declare(self, "scene_match_tolerance", 0.03, "Max distance (m) between a rollout's context and a ground-"
                "truth scene to execute it there; 0 = always the newest scene.", lo=0.0, hi=10.0)
        declare(self, "scene_timeout", 5.0, "Seconds a rollout waits for a matching ground-truth scene.",
                lo=0.0, hi=3600.0)
        declare(self, "pair_timeout", 1.0, "Seconds a trajectory on /drgmm/joint_trajectory waits for its rollout.",
                lo=0.0, hi=3600.0)
        declare(self, "score_bare_trajectories", True, "Score trajectories that come without a rollout (status and "
                "log only).")
        declare(self, "next_episode_on_failure", True, "Publish /sim/next_episode also after a refused or dropped "
                "rollout.")
        history = declare(self, "scene_history", 50, "Ground-truth scenes kept for matching.", lo=1, hi=100000,
                          read_only=True)
        depth = declare(self, "qos_depth", 100, "Keep-last depth of the rollout subscription and the reward "
                        "publisher (RELIABLE).", lo=1, hi=1000000, read_only=True)

        if urdf:
            robot = RobotModel.from_urdf(urdf, tip, list(joints), tool_offset=spoon_offset(spoon),
                                         tool_frame="spoon")
        else:
            if tip != PANDA_TCP_FRAME or list(joints) != list(PANDA_ARM_JOINTS):
                from drgmm_core.robot.kinematics import panda_urdf_path

                robot = RobotModel.from_urdf(panda_urdf_path(), tip, list(joints),
                                             tool_offset=spoon_offset(spoon), tool_frame="spoon")
            else:
                robot = load_panda(spoon_offset(spoon), tool_frame="spoon")
        self.sim = FeedingExecutor(robot, self._weights())
        self.truths: deque[_Truth] = deque(maxlen=int(history))
        self.waiting: deque[_Job] = deque()
        self.bare: OrderedDict[str, tuple[float, list, np.ndarray, np.ndarray]] = OrderedDict()
        self.rollout_keys: OrderedDict[str, float] = OrderedDict()  # trajectory keys of received rollouts
        self.done_ids: OrderedDict[str, None] = OrderedDict()
        self.n_executed = 0
        self.n_refused = 0

        reliable = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                              depth=int(depth), durability=DurabilityPolicy.VOLATILE)
        self.reward_pub = self.create_publisher(conv.Reward, "/drgmm/reward", reliable)
        self.episode_pub = self.create_publisher(Empty, "/sim/next_episode", 10)
        self.status_pub = self.create_publisher(DiagnosticArray, "/drgmm/status", 10)
        self.create_subscription(conv.Rollout, "/drgmm/rollout", self._on_rollout, reliable)
        self.create_subscription(JointTrajectory, "/drgmm/joint_trajectory", self._on_trajectory, 10)
        # ground truth twice: VOLATILE matches every reliable publisher (``ros2 topic pub`` too), TRANSIENT_LOCAL
        # also gets camera_sim_node's latched last scene when this node starts later; repeats are merged
        self.create_subscription(Float64MultiArray, "/sim/context_truth", self._on_truth, 20)
        latched = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(Float64MultiArray, "/sim/context_truth", self._on_truth, latched)
        self.create_timer(0.05, self._tick)
        self.get_logger().info(f"executing {robot.joint_names} on {robot.frame!r}; waiting for /sim/context_truth")

    # ------------------------------------------------------------------ parameters
    def _param(self, name):
        return self.get_parameter(name).value

    def _weights(self) -> RewardWeights:
        return RewardWeights(**{w: float(self._param(f"w_{w}")) for w in WEIGHTS})

    # ------------------------------------------------------------------ inputs
    def _on_truth(self, msg: Float64MultiArray) -> None:
        try:
            values = conv.context_from_msg(msg, CONTEXT_NAMES)
            scene, food = scene_from_context(values, float(self._param("table_z")))
        except Exception as exc:
            self._refuse(f"ground truth refused: {exc}")
            return
        if not self.truths or not np.array_equal(self.truths[-1].values, values):
            self.truths.append(_Truth(values, scene, food, time.monotonic()))
        self._run_waiting()

    def _on_rollout(self, msg) -> None:
        rid = msg.id or "<no id>"
        try:
            d = conv.rollout_from_msg(msg)
            rid = d["id"]
            if rid in self.done_ids:
                self.get_logger().info(f"rollout {rid} repeated: executed once already, ignored")
                return
            names, t, Q, _ = conv.trajectory_from_msg(d["trajectory"])
            self.sim.joint_matrix(names, Q)  # joint names, NaN: refuse now, not after waiting for a scene
            self._check_times(t, len(Q))
        except Exception as exc:
            self._refuse(f"rollout {rid} refused: {exc}", episode=True)
            return
        key = trajectory_key(names, t, Q)
        self.bare.pop(key, None)
        self.rollout_keys[key] = time.monotonic()
        self._trim(self.rollout_keys, 10000)
        self._mark_done(rid)
        planned = None
        ctx = d["context"]
        if len(ctx) == len(CONTEXT_NAMES) and int(round(ctx[-1])) in FOODS:
            planned = FOODS[int(round(ctx[-1]))]
        self.waiting.append(_Job(rid, ctx, names, t, Q, planned,
                                 time.monotonic() + float(self._param("scene_timeout"))))
        self._run_waiting()

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            names, t, Q, _ = conv.trajectory_from_msg(msg)
            self.sim.joint_matrix(names, Q)
            self._check_times(t, len(Q))
        except Exception as exc:
            self._refuse(f"trajectory refused: {exc}")
            return
        key = trajectory_key(names, t, Q)
        if key in self.rollout_keys:
            return  # a rollout's trajectory: executed with the rollout
        self.bare[key] = (time.monotonic(), names, t, Q)
        self._trim(self.bare, 1000)

    @staticmethod
    def _check_times(t: np.ndarray, n: int) -> None:
        from drgmm_core.tasks.feeding import MIN_WAYPOINTS

        if n < MIN_WAYPOINTS:
            raise DrgmmInputError(f"a trajectory needs at least {MIN_WAYPOINTS} points, got {n}")
        if not np.all(np.diff(t) > 0):
            raise DrgmmInputError("time_from_start must be strictly increasing")

    # ------------------------------------------------------------------ execution
    def _match(self, context: np.ndarray) -> _Truth | None:
        if not self.truths:
            return None
        tol = float(self._param("scene_match_tolerance"))
        if tol <= 0.0 or len(context) < 6:
            return self.truths[-1]
        for tr in reversed(self.truths):
            same_food = len(context) < 7 or len(tr.values) < 7 or tr.values[6] == context[6]
            if same_food and float(np.max(np.abs(tr.values[:6] - context[:6]))) <= tol:
                return tr  # the scene *and the food* the rollout was planned for
        return None

    def _run_waiting(self) -> None:
        now = time.monotonic()
        keep = deque()
        while self.waiting:
            job = self.waiting.popleft()
            truth = self._match(job.context)
            if truth is not None:
                self._execute(job, truth)
            elif now >= job.deadline:
                near = (min(float(np.max(np.abs(tr.values[:6] - job.context[:6]))) for tr in self.truths)
                        if self.truths and len(job.context) >= 6 else None)
                why = "no ground truth received" if not self.truths else \
                    f"no ground-truth scene within {self._param('scene_match_tolerance')} m of its context" + \
                    (f" (nearest {near:.3f} m)" if near is not None else "")
                self._refuse(f"rollout {job.rollout_id} dropped after {self._param('scene_timeout')} s: {why}",
                             episode=True)
            else:
                keep.append(job)
        self.waiting = keep

    def _execute(self, job: _Job, truth: _Truth) -> None:
        try:
            self.sim.weights = self._weights()
            res = self.sim.execute(truth.scene, truth.food, job.names, job.times, job.positions)
        except Exception as exc:
            self._refuse(f"rollout {job.rollout_id} refused: {exc}", episode=True)
            return
        self.reward_pub.publish(conv.reward_to_msg(job.rollout_id, res.reward,
                                                   stamp=self.get_clock().now().to_msg()))
        self.n_executed += 1
        ctx_err = float(np.max(np.abs(truth.values[:6] - job.context[:6]))) if len(job.context) >= 6 else \
            float("nan")
        values = {"rollout_id": job.rollout_id, "planned_food": job.planned_food or "", "context_error": ctx_err,
                  "executed": self.n_executed, "refused": self.n_refused}
        values.update({k: (round(v, 6) if isinstance(v, float) else v) for k, v in res.summary().items()})
        if job.planned_food is not None and job.planned_food != truth.food:
            self.get_logger().warning(f"rollout {job.rollout_id} was planned for {job.planned_food}, the scene asks "
                                      f"for {truth.food}")
        self.get_logger().info(
            f"rollout {job.rollout_id}: reward {res.reward:.4f} ({truth.food}: food {100 * res.food_distance:.1f} "
            f"cm, mouth {100 * res.mouth_distance:.1f} cm, smoothness {res.smoothness:.2f}, collision "
            f"{100 * res.collision_depth:.1f} cm)")
        self.status_pub.publish(conv.status_to_msg(NODE_NAME, "ok", f"rollout {job.rollout_id}: reward "
                                                   f"{res.reward:.4f}", values,
                                                   stamp=self.get_clock().now().to_msg()))
        self.episode_pub.publish(conv.empty_to_msg())

    def _tick(self) -> None:
        try:
            self._run_waiting()
            self._score_bare()
            # a rollout's copy on /drgmm/joint_trajectory comes within pair_timeout of it: forget older keys
            keep = max(2.0 * float(self._param("pair_timeout")), 1.0)
            now = time.monotonic()
            while self.rollout_keys and now - next(iter(self.rollout_keys.values())) > keep:
                self.rollout_keys.popitem(last=False)
        except Exception as exc:  # pragma: no cover - never let the timer take the node down
            self.get_logger().error(f"{type(exc).__name__}: {exc}")

    def _score_bare(self) -> None:
        timeout = float(self._param("pair_timeout"))
        now = time.monotonic()
        while self.bare:
            key, (arrived, names, t, Q) = next(iter(self.bare.items()))
            if now - arrived < timeout:
                return
            self.bare.pop(key)
            if not self._param("score_bare_trajectories"):
                continue
            if not self.truths:
                self.get_logger().warning("trajectory without a rollout and no ground truth: not scored")
                continue
            truth = self.truths[-1]
            try:
                self.sim.weights = self._weights()
                res = self.sim.execute(truth.scene, truth.food, names, t, Q)
            except Exception as exc:
                self._refuse(f"trajectory refused: {exc}")
                continue
            text = (f"trajectory without a rollout: reward {res.reward:.4f} in the newest scene (no reward "
                    "published: no rollout id)")
            self.get_logger().info(text)
            values = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in res.summary().items()}
            self.status_pub.publish(conv.status_to_msg(NODE_NAME, "ok", text, values,
                                                       stamp=self.get_clock().now().to_msg()))

    # ------------------------------------------------------------------ helpers
    def _refuse(self, text: str, episode: bool = False) -> None:
        self.n_refused += 1
        self.get_logger().warning(text)
        self.status_pub.publish(conv.status_to_msg(NODE_NAME, "warn", text,
                                                   {"executed": self.n_executed, "refused": self.n_refused},
                                                   stamp=self.get_clock().now().to_msg()))
        if episode and self._param("next_episode_on_failure"):
            self.episode_pub.publish(conv.empty_to_msg())

    def _mark_done(self, rid: str) -> None:
        self.done_ids[rid] = None
        self._trim(self.done_ids, 100000)

    @staticmethod
    def _trim(d: OrderedDict, n: int) -> None:
        while len(d) > n:
            d.popitem(last=False)


def main(argv=None) -> int:
    return run(ExecutorSimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
