"""executor_sim_node: the simulated ros2_control arm, scoring each executed motion in the task's simulated scene.

A thin ROS shell on :class:`drgmm_core.sim.recording.RecordingArm` (a ``FollowJointTrajectory`` server that acts as
Jazzy's joint_trajectory_controller does, ``docs/controller.md``) and :class:`drgmm_core.sim.executor.SimExecutor`
(the reward of each rollout in its scene).

Topics, services, actions, parameters: ``docs/nodes.md``.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from std_msgs.msg import Empty
from trajectory_msgs.msg import JointTrajectory

from drgmm_core.errors import DrgmmInputError, error_line
from drgmm_core.robot import learner as core
from drgmm_core.robot.kinematics import PANDA_HOME, tool_offset_se3
from drgmm_core.robot.urdf import LinkTransforms
from drgmm_core.robot.joint_trajectory import ErrorCode, TrajectoryGoal
from drgmm_core.sim.jtc.controller import SimulatedJointTrajectoryController
from drgmm_core.sim.jtc.parameters import ControllerSettings, parameter_table
from drgmm_core.sim.executor import ExecutorSettings, Outcome, SimExecutor, reward_settings, reward_table
from drgmm_core.sim.scoring import reward_function
from drgmm_core.sim.pacing import Pacer
from drgmm_core.sim.recording import Execution, RecordingArm, goal_key
from drgmm_core.settings import Setting, SettingsTable
from drgmm_core.tasks.task_file import load_task

from .conversions import (context as context_conv, geometry as geometry_conv, interfaces as interfaces_conv,
                          learning as learning_conv, std as std_conv, trajectory as trajectory_conv)
from .node_utils import (StatusPublisher, build_robot_from, declare_robot_params, declare_table, latched_qos,
                         params_source, reliable_qos, robot_status, run, table_changes)
from . import gripper_server
from .robot_description import DescriptionWatcher, publish_description
from .tf import Broadcaster, StaticBroadcaster

NODE_NAME = "executor_sim_node"
CONTROLLER_ACTION = "/panda_arm_controller/follow_joint_trajectory"


#: executor_sim_node's parameters but the controller's (:func:`controller_parameters`), the robot's (robot.yaml) and
#: the task's reward's own (:func:`drgmm_core.sim.executor.reward_table`: feeding's w_* weights)
PARAMETERS = SettingsTable(NODE_NAME, [
    Setting("task", str, "feeding", "The task scored: a shipped task's name (feeding, peg) or a task file's path; "
            "its context is sim/context_truth's layout and its reward function (the file's reward: module:function) "
            "scores each executed motion.", read_only=True),
    Setting("publish_robot_description", bool, True, "Stand for robot_state_publisher: build the simulated arm from "
            "robot_description / urdf_path (both empty: the Panda of example-robot-data) and publish its URDF on "
            "robot_description (latched). false: take the URDF as every other node does (the parameters, else the "
            "robot_description topic).", read_only=True),
    Setting("publish_tf", bool, True, "Stand for robot_state_publisher's TF too: every link of the URDF on /tf "
            "(moving joints, with each joint state and its stamp) and /tf_static (fixed joints, and tool_frame in "
            "tip_frame). false: a real robot_state_publisher publishes them.", read_only=True),
    *ExecutorSettings.TABLE,
    Setting("next_episode_on_failure", bool, True, "Publish sim/next_episode also after a refused or dropped "
            "rollout."),
    Setting("scene_history", int, 50, "Ground-truth scenes kept for matching.", range=(1, 100000), read_only=True),
    Setting("qos_depth", int, 100, "Keep-last depth of the RELIABLE rollout subscription and reward publisher.",
            range=(1, 1000000), read_only=True),
    *gripper_server.PARAMETERS,
])


def controller_parameters(joints) -> SettingsTable:
    """The simulated arm's parameters for ``joints``: its action, pace and start, then the controller's
    (:func:`drgmm_core.sim.jtc.parameters.parameter_table`: Jazzy joint_trajectory_controller's names and defaults);
    all read-only, as a configured controller's."""
    return SettingsTable("controller", [
        Setting("controller_action", str, CONTROLLER_ACTION, "Name of the FollowJointTrajectory action server "
                "(a relative name resolves in the node's namespace).", read_only=True),
        Setting("real_time_factor", float, 1.0, "Simulated seconds per wall-clock second: the arm runs the control "
                "cycles the wall clock owes at this factor (a late timer call catches up on up to 0.1 s of them; 1 "
                "= real time, as a real arm). Header stamps of goals are honoured at 1 only.", range=(0.1, 100.0),
                read_only=True),
        Setting("initial_positions", float, tuple(float(q) for q in PANDA_HOME), "Where the arm starts, one position "
                "per joint of joint_names (default the Panda home).", array=True, read_only=True),
    ]) + parameter_table(joints)


@dataclasses.dataclass
class _ActiveGoal:
    handle: object
    result: object = None  # the controller's Result once the goal ended


class ExecutorSimNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        interfaces_conv.require_interfaces()
        if trajectory_conv.FollowJointTrajectory is None:
            raise ImportError("control_msgs is not built: run `make venv` (or source a ROS install that has it)")
        declare_robot_params(self)
        values = declare_table(self, PARAMETERS)
        self.task = load_task(values["task"])  # a task file or reward that does not resolve stops the node (one line)
        self.reward = reward_function(self.task)
        self.publish_description, self.publish_tf = values["publish_robot_description"], values["publish_tf"]
        self.links = None  # the URDF's link transforms (drgmm_core.robot.urdf.LinkTransforms), with publish_tf
        self.tf_pub = self.tf_static_pub = None
        own = None  # the arm's own URDF, built first: a bad one stops the node (one line, exit code 2)
        if self.publish_description:
            source = params_source(self)
            own = (source, *build_robot_from(self, source))
        joints = tuple(self._param("joint_names"))
        self.controller_table = controller_parameters(joints)
        controller = declare_table(self, self.controller_table)
        # the settings the task's reward declares are parameters too; one that a node parameter has stops the node
        mine = reward_table(self.reward)
        taken = [name for name in mine.names if self.has_parameter(name)]
        if taken:
            raise DrgmmInputError(f"{self.task.source}: the reward's setting(s) {', '.join(taken)} "
                                  f"are {NODE_NAME} parameters: rename them in its settings class")
        declare_table(self, mine)
        self.table = PARAMETERS + mine
        self.add_on_set_parameters_callback(self._check_params)
        self.gripper = None  # the GripperCommand server (gripper_server), built with the robot
        self.core: SimExecutor | None = None  # built with the robot (_use_robot)
        self.robot_error = "waiting for the robot's URDF"  # why there is no core ("" once there is one)
        self.robot_values: dict = {}
        self._truths: deque = deque(maxlen=int(self._param("scene_history")))  # ground truth before the core
        self.add_post_set_parameters_callback(
            lambda _params: self.core is not None and setattr(self.core, "settings", self._settings()))
        settings = ControllerSettings.from_parameters(controller, joints)
        self.arm = RecordingArm(SimulatedJointTrajectoryController(joints, controller["initial_positions"],
                                                                   settings))
        self.rate = settings.update_rate
        # control cycles due on the wall clock at the real-time factor (late timer calls catch up, up to 0.1 s)
        self.pacer = Pacer(self.rate, float(self._param("real_time_factor")))
        self._cycles, self._offset = 0, self._ros_seconds()  # the arm's clock: cycles / rate; ROS = arm + offset
        self._goal: _ActiveGoal | None = None
        self.n_rejected = 0
        self._make_interfaces()
        self.get_logger().info(f"simulated arm {list(joints)} at {self.rate:g} Hz, FollowJointTrajectory server "
                               f"{self._param('controller_action')!r}")
        self.description = None
        if own is not None:
            source, robot, summary = own
            self.description_pub = publish_description(self, source.text())
            self._use_robot(source, summary, robot)
        else:
            self.description = DescriptionWatcher(self, float(self._param("robot_description_timeout")),
                                                  on_description=self._on_description)
            self.description.when_ready(self._try_robot)

    # ------------------------------------------------------------------ the robot
    def _try_robot(self, source) -> None:
        """Build the robot of ``source``; a URDF that does not fit (joints, tip frame) -> ERROR status, the arm
        refuses goals, trajectories and rollouts until a description that fits comes on the topic."""
        try:
            robot, summary = build_robot_from(self, source)
        except DrgmmInputError as exc:
            self.robot_error = str(exc)
            self.get_logger().error(f"no robot: {exc}")
            self.status.publish("error", f"no robot: {exc}", {"event": "robot_refused", "robot_source": source.kind})
            return
        self._use_robot(source, summary, robot)

    def _use_robot(self, source, summary, robot) -> None:
        self.core = SimExecutor(robot, self.task, self._settings(), int(self._param("scene_history")))
        self.robot_error = ""
        if self.gripper is None:
            self.gripper = gripper_server.start(self, source.text(), self.rate, self.status)
        level, text, self.robot_values = robot_status(self, source, summary, robot)
        self.robot_source = source
        if self.publish_tf:
            self._start_tf(source, summary, robot)
        if self.publish_description:
            level, text = "ok", f"simulating {text}; published on {self.description_pub.topic_name}"
        if level == "warn":  # the Panda default of a consumer: loudly
            self.get_logger().warn(f"scoring on {text}")
        else:
            self.get_logger().info(f"scoring on {text}")
        self.status.publish(level, f"ready: {text}", {"event": "ready", **self.robot_values})
        for values, t in self._truths:
            self._publish(self.core.add_truth(values, t))
        self._truths.clear()

    def _start_tf(self, source, summary, robot) -> None:
        """The links' transforms of the arm's URDF: the static ones now (latched), the moving ones with every joint
        state (:meth:`_cycle`). A URDF whose joints cannot be read leaves TF out (ERROR log and status)."""
        try:
            links = LinkTransforms(source.text())
        except DrgmmInputError as exc:
            text = f"no TF of the robot's links: {exc}"
            self.get_logger().error(text)
            self.status.publish("error", text, {"event": "no_tf"})
            return
        stamp = self.get_clock().now().to_msg()
        static = [geometry_conv.transform_tq_to_msg(t.translation, t.quaternion, t.parent, t.child, stamp)
                  for t in links.static_transforms()]
        tip, tool = str(self._param("tip_frame")), str(self._param("tool_frame"))
        if robot.frame != tip and tip in summary.links and tool not in summary.links:
            static.append(geometry_conv.transform_to_msg(tool_offset_se3(self._param("tool_offset")).homogeneous,
                                                         tip, tool, stamp))
        if self.tf_pub is None:
            self.tf_pub, self.tf_static_pub = Broadcaster(self), StaticBroadcaster(self)
        self.links = links
        if static:
            self.tf_static_pub.send(static)
        self.get_logger().info(f"TF of robot {summary.name}: {len(links.moving)} moving joints on /tf, "
                               f"{len(static)} static frames on /tf_static, root {links.root}")

    def _send_tf(self, msg) -> None:
        """The moving links at the positions of joint state ``msg``, stamped with its stamp."""
        positions = dict(zip(msg.name, msg.position))
        self.tf_pub.send([geometry_conv.transform_tq_to_msg(t.translation, t.quaternion, t.parent, t.child,
                                                            msg.header.stamp)
                          for t in self.links.moving_transforms(positions, default=0.0)])

    def _on_description(self, text: str) -> None:
        """A new URDF on robot_description: tried while the node has no robot, else kept out (WARN status)."""
        if self.description.override() is not None:
            return
        if self.core is None:
            if self.robot_error != "waiting for the robot's URDF":  # a description was refused: try this one
                self._try_robot(self.description.source())
            return
        msg = (f"a new robot_description arrived; the simulated arm keeps robot "
               f"{self.robot_values.get('robot_name', '?')} ({self.robot_source.describe()}) until it restarts")
        self.get_logger().warn(msg)
        self.status.publish("warn", msg, {"event": "robot_description_changed", **self.robot_values})

    def _refuse_without_robot(self, what: str) -> None:
        text = f"{what} refused: no robot ({self.robot_error})"
        self.get_logger().warning(text)
        self.status.publish("error", text, {"event": "no_robot", **self._counts()})

    def _make_interfaces(self) -> None:
        reliable = reliable_qos(int(self._param("qos_depth")))
        self.reward_pub = self.create_publisher(learning_conv.Reward, "drgmm/reward", reliable)
        self.episode_pub = self.create_publisher(Empty, "sim/next_episode", 10)
        self.joint_state_pub = self.create_publisher(trajectory_conv.JointStateMsg, "joint_states", reliable_qos(10))
        self.status = StatusPublisher(self)
        self.create_subscription(learning_conv.Rollout, "drgmm/rollout", self._on_rollout, reliable)
        self.create_subscription(JointTrajectory, "drgmm/joint_trajectory", self._on_trajectory, 10,
                                 event_callbacks=SubscriptionEventCallbacks(matched=self._on_trajectory_matched))
        # ground truth twice: VOLATILE matches every reliable publisher (``ros2 topic pub`` too), TRANSIENT_LOCAL
        # also gets camera_sim_node's latched last scene when this node starts later; repeats are merged
        self.create_subscription(context_conv.Context, "sim/context_truth", self._on_truth, 20)
        self.create_subscription(context_conv.Context, "sim/context_truth", self._on_truth, latched_qos())
        self.action = ActionServer(self, trajectory_conv.FollowJointTrajectory, str(self._param("controller_action")),
                                   execute_callback=self._execute, goal_callback=self._on_goal,
                                   cancel_callback=lambda _handle: CancelResponse.ACCEPT)
        self.create_timer(1.0 / self.rate, self._cycle)
        self.create_timer(0.05, self._tick)

    # ------------------------------------------------------------------ parameters, clocks
    def _param(self, name):
        return self.get_parameter(name).value

    def _check_params(self, params: list) -> SetParametersResult:
        """A change :data:`PARAMETERS` (and the reward's own settings) refuse is refused (the controller's are
        read-only)."""
        try:
            table_changes(self.table, {name: self._param(name) for name in self.table.names}, params)
        except DrgmmInputError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _settings(self) -> ExecutorSettings:
        return ExecutorSettings(reward=reward_settings(self.reward, self._param),
                                **{name: self._param(name) for name in ExecutorSettings.TABLE.names})

    def _ros_seconds(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    @property
    def arm_now(self) -> float:
        """The simulated arm's clock (s): one period per control cycle."""
        return self._cycles / self.rate

    def _arm_goal(self, goal: TrajectoryGoal) -> TrajectoryGoal:
        """A goal with its header stamp (ROS time) on the arm's clock (0 stays "start now")."""
        return goal if goal.stamp == 0.0 else dataclasses.replace(goal, stamp=goal.stamp - self._offset)

    # ------------------------------------------------------------------ the controller: goals, topic, cycles
    def _on_goal(self, request) -> GoalResponse:
        if self.core is None:
            self._refuse_without_robot("goal")
            return GoalResponse.REJECT
        goal = self._arm_goal(trajectory_conv.fjt_goal_from_msg(request))
        verdict = self.arm.validate(goal, self.arm_now)
        if verdict.ok:
            return GoalResponse.ACCEPT
        self._rejected("goal", verdict)
        return GoalResponse.REJECT

    def _rejected(self, what: str, verdict) -> None:
        self.n_rejected += 1
        text = f"{what} rejected ({ErrorCode(verdict.error_code).name}): {verdict.reason}"
        self.get_logger().warning(text)
        self.status.publish("warn", text, {"error_code": int(verdict.error_code), **self._counts()})

    async def _execute(self, handle):
        goal = self._arm_goal(trajectory_conv.fjt_goal_from_msg(handle.request))
        outcome, ended = self.arm.start(goal, self.arm_now, action=True)
        if not outcome.verdict.ok:  # the arm moved on since the goal callback accepted it
            self._rejected("goal", outcome.verdict)
            handle.abort()
            return trajectory_conv.FollowJointTrajectory.Result(error_code=int(outcome.verdict.error_code),
                                                                error_string=outcome.verdict.reason)
        if outcome.tolerance_warning:
            self.get_logger().warning(outcome.tolerance_warning)
        mine, previous = _ActiveGoal(handle), self._goal
        self._goal = mine
        if previous is not None and outcome.preempted is not None:
            previous.result = outcome.preempted  # its execute callback answers it
        self._started(goal, "goal", ended)
        while mine.result is None:  # the control cycles set it (result, cancel, preemption)
            await _Turn()
        return self._finish(mine)

    def _finish(self, goal: _ActiveGoal):
        """Put the goal in its terminal state; its result message."""
        result, handle = goal.result, goal.handle
        {"succeeded": handle.succeed, "canceled": handle.canceled}.get(result.status, handle.abort)()
        if self._goal is goal:
            self._goal = None
        self.get_logger().info(f"goal {result.status} (error code {int(result.error_code)}"
                               f"{': ' + result.error_string if result.error_string else ''})")
        return trajectory_conv.fjt_result_to_msg(result)

    def _on_trajectory_matched(self, info) -> None:
        """A publisher of the trajectory topic came or went (DDS matched it to this node's reader): a status with
        their number, so that a client knows a trajectory it publishes now reaches the arm."""
        n = int(info.current_count)
        self.status.publish("ok", f"{n} publisher(s) on the trajectory topic",
                            {"event": "trajectory_topic_matched", "publishers": n})

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        if self.core is None:
            self._refuse_without_robot("trajectory")
            return
        goal = self._arm_goal(trajectory_conv.trajectory_goal_from_msg(msg))
        outcome, ended = self.arm.start(goal, self.arm_now, action=False)
        if not outcome.verdict.ok:
            self._rejected("trajectory", outcome.verdict)
            self._publish([self.core.refuse(f"trajectory refused: {outcome.verdict.reason}")])
            return
        self._started(goal, "trajectory", ended)

    def _started(self, goal: TrajectoryGoal, what: str, ended: tuple[Execution, ...]) -> None:
        for exe in ended:
            self._execution_ended(exe)
        self.core.started(goal_key(goal), time.monotonic())
        self.get_logger().info(f"{what} accepted: {len(goal.points)} points over {goal.duration:.2f} s")

    def _cycle(self) -> None:
        """One timer period: the control cycles the wall clock owes at ``real_time_factor``
        (:class:`~drgmm_core.sim.pacing.Pacer`: ``real_time_factor`` per period on average, more after a late call),
        then the latest cycle's feedback of the goal still executing (one per period, the rate a real arm's
        controller publishes it at on the wall clock, however fast the simulated clock runs), joint_states and the
        links' TF."""
        try:
            n = self.pacer.due(time.monotonic())
            ros = self.get_clock().now()
            feedback = None
            for _ in range(n):
                feedback = self._control_cycle(ros) or feedback
            active = self._goal
            if feedback is not None and active is not None and active.result is None:
                active.handle.publish_feedback(trajectory_conv.fjt_feedback_to_msg(feedback, stamp=ros.to_msg()))
            state = dataclasses.replace(self.arm.joint_state(self.arm_now), stamp=ros.nanoseconds * 1e-9)
            msg = trajectory_conv.joint_state_to_msg(state)
            if self.gripper is not None:
                self.gripper.add_to(msg)
            self.joint_state_pub.publish(msg)
            if self.links is not None:
                self._send_tf(msg)
        except Exception as exc:  # pragma: no cover - never let the timer take the node down
            self.get_logger().error(f"control cycle: {error_line(exc)}")

    def _control_cycle(self, ros) -> Any:
        """One control cycle of the arm's clock: cancel requests, the controller's step and results; returns the
        step's feedback for the executing goal (None when there is none)."""
        self._cycles += 1
        now = self.arm_now
        self._offset = ros.nanoseconds * 1e-9 - now
        active = self._goal
        if active is not None and active.result is None and active.handle.is_cancel_requested:
            active.result, ended = self.arm.cancel(now)
            for exe in ended:
                self._execution_ended(exe)
        step = self.arm.step(now)
        if self.gripper is not None:
            self.gripper.cycle(now)
        feedback = None
        if active is not None and active.result is None:
            feedback = step.feedback
            if step.result is not None:
                active.result = step.result
        for exe in step.ended:
            self._execution_ended(exe)
        return feedback

    def _execution_ended(self, exe: Execution) -> None:
        self._publish(self.core.add_execution(exe, time.monotonic()))

    # ------------------------------------------------------------------ scoring inputs: convert, call the core
    def _on_truth(self, msg) -> None:
        try:
            values = context_conv.context_from_msg(msg, self.task.context_names).values
        except DrgmmInputError as exc:
            if self.core is not None:
                self._publish([self.core.refuse(f"ground truth refused: {exc}")])
            else:
                self.get_logger().warning(f"ground truth refused: {exc}")
            return
        if self.core is None:  # kept for the core built with the robot
            self._truths.append((values, time.monotonic()))
            return
        self._publish(self.core.add_truth(values, time.monotonic()))

    def _on_rollout(self, msg) -> None:
        if self.core is None:
            self._refuse_without_robot(f"rollout {msg.id or '<no id>'}")
            return
        try:
            rollout = learning_conv.rollout_from_msg(msg)
        except DrgmmInputError as exc:
            self._publish([self.core.refuse(f"rollout {msg.id or '<no id>'} refused: {exc}", episode=True)])
            return
        self._publish(self.core.add_rollout(rollout, time.monotonic()))

    def _tick(self) -> None:
        if self.core is None:
            return
        try:
            self._publish(self.core.tick(time.monotonic()))
        except Exception as exc:  # pragma: no cover - never let the timer take the node down
            self.get_logger().error(error_line(exc))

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
                    self.episode_pub.publish(std_conv.empty_to_msg())

    def _executed(self, o: Outcome) -> None:
        res, truth, exe = o.result, o.truth, o.execution
        self.reward_pub.publish(learning_conv.reward_to_msg(core.Reward(o.rollout_id, res.reward, res.reward_terms()),
                                                            stamp=self.get_clock().now().to_msg()))
        motion = {"execution": exe.status if exe is not None else "planned (not executed)",
                  "samples": len(exe.motion.times) if exe is not None else 0}
        planned = {f"planned_{name}": o.planned.get(name, "") for name in self.task.choices}
        values = {"rollout_id": o.rollout_id, **planned, "context_error": o.context_error,
                  **motion, **self._counts(), **_rounded(res.summary())}
        for name, value in o.planned.items():
            if value != truth.choices.get(name):
                self.get_logger().warning(f"rollout {o.rollout_id} was planned for {name} {value}, the scene asks "
                                          f"for {truth.choices.get(name)}")
        terms = ", ".join(f"{t.name} {t.value:.4f}" for t in res.reward_terms())
        self.get_logger().info(f"{o.message} ({', '.join(truth.choices.values()) or self.task.name}: {terms})")
        self.status.publish("ok", o.message, values)
        self.episode_pub.publish(std_conv.empty_to_msg())

    def _counts(self) -> dict:
        if self.core is None:
            return {"executed": 0, "refused": 0, "goals_rejected": self.n_rejected}
        return {"executed": self.core.n_executed, "refused": self.core.n_refused, "goals_rejected": self.n_rejected}


class _Turn:
    """Awaiting it gives the executor one turn: rclpy resumes a task that yielded after its next wait (the control
    timer wakes it every cycle)."""

    def __await__(self):
        yield


def _rounded(summary: dict) -> dict:
    return {k: (round(v, 6) if isinstance(v, float) else v) for k, v in summary.items()}


def main(argv=None) -> int:
    """``executor_sim_node`` entry point: one BLAS thread, DDS as given (:func:`drgmm_ros.node_utils.run`)."""
    return run(ExecutorSimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
