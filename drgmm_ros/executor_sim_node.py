"""executor_sim_node: "executes" each rollout's joint trajectory on the Panda model by forward kinematics in the
simulated feeding scene and publishes its reward — a thin ROS shell on :class:`drgmm_core.sim.executor.SimExecutor`
(scene matching, deadlines, pairing) and :class:`drgmm_core.tasks.feeding.FeedingExecutor` (the reward).

The robot and its tool come from the shared robot parameters (:func:`drgmm_ros.node_utils.declare_robot`:
urdf_path, tip_frame, tool_frame, tool_offset, joint_names; drgmm_bringup's ``config/robot.yaml``), the same the
policy node plans with, so the executor scores the tool the policy plans for.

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
* subscribes ``/sim/context_truth`` (``drgmm_interfaces/Context``, the feeding context: soup x, y, apple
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
* publishes ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``, name ``/executor_sim_node``): after every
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

import time

from rclpy.node import Node
from std_msgs.msg import Empty
from trajectory_msgs.msg import JointTrajectory

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot import learner as core
from drgmm_core.sim.executor import ExecutorSettings, Outcome, SimExecutor
from drgmm_core.tasks.feeding import CONTEXT_NAMES, FeedingExecutor, RewardWeights

from . import conversions as conv
from .node_utils import StatusPublisher, declare, declare_robot, latched_qos, reliable_qos, run

NODE_NAME = "executor_sim_node"
WEIGHTS = ("food", "mouth", "smooth", "collision", "limits")
_DEFAULT_W = RewardWeights()


def declare_parameters(node: Node) -> None:
    """Declare the executor's own parameters (``config/executor_sim.yaml``; the robot's are
    :func:`~drgmm_ros.node_utils.declare_robot`'s)."""
    declare(node, "table_z", 0.0, "Height (m) of the table top in the robot base frame.", lo=-2.0, hi=2.0)
    for w in WEIGHTS:
        declare(node, f"w_{w}", float(getattr(_DEFAULT_W, w)), f"Weight of the {w} term of the reward "
                "(drgmm_core.tasks.feeding).", lo=0.0, hi=1e6)
    declare(node, "scene_match_tolerance", 0.03, "Max distance (m) between a rollout's context and a ground-truth "
            "scene to execute it there; 0 = always the newest scene.", lo=0.0, hi=10.0)
    declare(node, "scene_timeout", 5.0, "Seconds a rollout waits for a matching ground-truth scene.", lo=0.0,
            hi=3600.0)
    declare(node, "pair_timeout", 1.0, "Seconds a trajectory on /drgmm/joint_trajectory waits for its rollout.",
            lo=0.0, hi=3600.0)
    declare(node, "score_bare_trajectories", True, "Score trajectories that come without a rollout (status and log "
            "only).")
    declare(node, "next_episode_on_failure", True, "Publish /sim/next_episode also after a refused or dropped "
            "rollout.")
    declare(node, "scene_history", 50, "Ground-truth scenes kept for matching.", lo=1, hi=100000, read_only=True)
    declare(node, "qos_depth", 100, "Keep-last depth of the rollout subscription and the reward publisher "
            "(RELIABLE).", lo=1, hi=1000000, read_only=True)


class ExecutorSimNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        conv.require_interfaces()
        robot = declare_robot(self)
        declare_parameters(self)
        self.core = SimExecutor(FeedingExecutor(robot), self._settings(), int(self._param("scene_history")))
        self.add_post_set_parameters_callback(lambda _params: setattr(self.core, "settings", self._settings()))

        reliable = reliable_qos(int(self._param("qos_depth")))
        self.reward_pub = self.create_publisher(conv.Reward, "drgmm/reward", reliable)
        self.episode_pub = self.create_publisher(Empty, "sim/next_episode", 10)
        self.status = StatusPublisher(self)
        self.create_subscription(conv.Rollout, "drgmm/rollout", self._on_rollout, reliable)
        self.create_subscription(JointTrajectory, "drgmm/joint_trajectory", self._on_trajectory, 10)
        # ground truth twice: VOLATILE matches every reliable publisher (``ros2 topic pub`` too), TRANSIENT_LOCAL
        # also gets camera_sim_node's latched last scene when this node starts later; repeats are merged
        self.create_subscription(conv.Context, "sim/context_truth", self._on_truth, 20)
        self.create_subscription(conv.Context, "sim/context_truth", self._on_truth, latched_qos())
        self.create_timer(0.05, self._tick)
        self.get_logger().info(f"executing {robot.joint_names} on {robot.frame!r}; waiting for /sim/context_truth")

    # ------------------------------------------------------------------ parameters
    def _param(self, name):
        return self.get_parameter(name).value

    def _settings(self) -> ExecutorSettings:
        return ExecutorSettings(RewardWeights(**{w: float(self._param(f"w_{w}")) for w in WEIGHTS}),
                                float(self._param("table_z")), float(self._param("scene_match_tolerance")),
                                float(self._param("scene_timeout")), float(self._param("pair_timeout")),
                                bool(self._param("score_bare_trajectories")))

    # ------------------------------------------------------------------ inputs: convert, call the core, publish
    def _on_truth(self, msg) -> None:
        try:
            values = conv.context_from_msg(msg, CONTEXT_NAMES).values
        except DrgmmInputError as exc:
            self._publish([self.core.refuse(f"ground truth refused: {exc}")])
            return
        self._publish(self.core.add_truth(values, time.monotonic()))

    def _on_rollout(self, msg) -> None:
        try:
            rollout = conv.rollout_from_msg(msg)
        except DrgmmInputError as exc:
            self._publish([self.core.refuse(f"rollout {msg.id or '<no id>'} refused: {exc}", episode=True)])
            return
        self._publish(self.core.add_rollout(rollout, time.monotonic()))

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            traj = conv.trajectory_from_msg(msg)
        except DrgmmInputError as exc:
            self._publish([self.core.refuse(f"trajectory refused: {exc}")])
            return
        self._publish(self.core.add_trajectory(traj, time.monotonic()))

    def _tick(self) -> None:
        try:
            self._publish(self.core.tick(time.monotonic()))
        except Exception as exc:  # pragma: no cover - never let the timer take the node down
            self.get_logger().error(f"{type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ outputs
    def _publish(self, outcomes: list[Outcome]) -> None:
        for o in outcomes:
            if o.kind == "executed":
                self._executed(o)
            elif o.kind == "scored":
                self.get_logger().info(o.message)
                self.status.publish("ok", o.message, _rounded(o.result.summary()))
            elif o.kind == "repeated":
                self.get_logger().info(o.message)
            elif o.kind == "unscored":
                self.get_logger().warning(o.message)
            else:  # refused, dropped
                self.get_logger().warning(o.message)
                self.status.publish("warn", o.message, self._counts())
                if o.episode and self._param("next_episode_on_failure"):
                    self.episode_pub.publish(conv.empty_to_msg())

    def _executed(self, o: Outcome) -> None:
        res, truth = o.result, o.truth
        self.reward_pub.publish(conv.reward_to_msg(core.Reward(o.rollout_id, res.reward),
                                                   stamp=self.get_clock().now().to_msg()))
        values = {"rollout_id": o.rollout_id, "planned_food": o.planned_food or "", "context_error": o.context_error,
                  **self._counts(), **_rounded(res.summary())}
        if o.planned_food is not None and o.planned_food != truth.food:
            self.get_logger().warning(f"rollout {o.rollout_id} was planned for {o.planned_food}, the scene asks "
                                      f"for {truth.food}")
        self.get_logger().info(
            f"{o.message} ({truth.food}: food {100 * res.food_distance:.1f} cm, mouth {100 * res.mouth_distance:.1f}"
            f" cm, smoothness {res.smoothness:.2f}, collision {100 * res.collision_depth:.1f} cm)")
        self.status.publish("ok", o.message, values)
        self.episode_pub.publish(conv.empty_to_msg())

    def _counts(self) -> dict:
        return {"executed": self.core.n_executed, "refused": self.core.n_refused}


def _rounded(summary: dict) -> dict:
    return {k: (round(v, 6) if isinstance(v, float) else v) for k, v in summary.items()}


def main(argv=None) -> int:
    """``executor_sim_node`` entry point: loopback DDS and one BLAS thread (:func:`drgmm_ros.node_utils.run`)."""
    return run(ExecutorSimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
