"""policy_node: contexts in, joint trajectories out, executed through the arm's controller.

A managed (lifecycle) node, a thin shell on :mod:`drgmm_core.robot.policy` (the policy) and
:mod:`drgmm_core.robot.acting` (the rules of a request); the controller's goals go through
:class:`drgmm_ros.controller_client.ControllerClient`, new models through
:class:`drgmm_ros.model_reloader.ModelReloader`.

Topics, services, actions, parameters: ``docs/nodes.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import os
import time
import uuid
from pathlib import Path
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.task import Future
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import JointState as JointStateMsg
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from drgmm_core.errors import DrgmmInputError, error_line
from drgmm_core.model import DrGmmModel
from drgmm_core.robot.acting import (ACT_ON_CONTEXT, GOAL_MODES, ActFeedback, ActGoal, ActResult, JointStates,
                                     RequestGate, act_on_context_choice, check_tolerance, controller_outcome,
                                     in_model_order, pick_context, pick_joint_state, progress)
from drgmm_core.robot.kinematics import Q_HOME, BatchForwardKinematics, PoseReference
from drgmm_core.robot.gripper import GripperSettings, gripper_switches
from drgmm_core.robot.learner import Rollout
from drgmm_core.robot.urdf import urdf_summary
from drgmm_core.robot.policy import Action, NoAction, Policy, PolicySettings
from drgmm_core.settings import Setting, SettingsTable
from drgmm_core.tasks.resolve import TASK, resolve_task
from drgmm_core.robot.joint_trajectory import JointTolerance, TrajectoryGoal

from .conversions import (act as act_conv, context as context_conv, geometry as geometry_conv,
                          interfaces as interfaces_conv, learning as learning_conv, time as time_conv,
                          trajectory as trajectory_conv)
from .controller_client import FEEDBACK_PERIOD, POLL_PERIOD, ControllerClient, wait_for_future
from .gripper_client import GripperClient, describe as describe_gripper
from .model_reloader import ModelReloader
from .node_utils import (StatusPublisher, ThrottledLog, build_robot_from, declare_robot_params,
                         declare_table, latched_qos, reliable_qos, robot_status, run, sensor_qos, table_changes)
from .robot_description import DescriptionWatcher, RobotSource
from .resources import share_dir

NODE_NAME = "policy_node"
MODEL_FILE = Path("models") / "feeding.npz"
SHARE_PACKAGES = ("drgmm_ros", "drgmm_bringup")




#: the FollowJointTrajectory tolerances every goal carries for each joint: parameter -> (default, what it bounds)
TOLERANCES = {
    "path_tolerance.position": (0.05, "|desired - actual| position (rad; m for a prismatic joint) while the motion "
                                      "runs, and at its first point"),
    "path_tolerance.velocity": (0.5, "|desired - actual| velocity (rad/s) while the motion runs (measured by "
                                     "controllers with velocity state and command interfaces)"),
    "path_tolerance.acceleration": (0.0, "|desired - actual| acceleration (rad/s^2) while the motion runs (measured "
                                         "only with acceleration state and command interfaces)"),
    "goal_tolerance.position": (0.01, "|last point - actual| position (rad) at the end"),
    "goal_tolerance.velocity": (0.05, "|actual| velocity (rad/s) at the end (measured as path_tolerance.velocity)"),
    "goal_tolerance.acceleration": (0.0, "|actual| acceleration (rad/s^2) at the end"),
}
_CONVENTIONS = " > 0 a bound, 0 the controller's own default, -1 no bound."


#: the node's parameters: the policy's settings (PolicySettings.TABLE) and the node's own; written once here,
#: declared by declare_table and written into drgmm_bringup's policy.yaml (drgmm_ros.params_yaml)
PARAMETERS = SettingsTable(NODE_NAME, [
    TASK,
    Setting("model_path", str, "", "Model file (.npz of DrGmmModel.save); empty = the task's model, without a task "
            "the shipped feeding model (models/feeding.npz of the source tree, or share/drgmm_ros/models/feeding.npz "
            "of an installed package). Setting it at run time loads that model in the background."),
    Setting("follow_model_updates", bool, True, "Reload the model the learner announces on drgmm/model."),
    *PolicySettings.TABLE,
    Setting("autostart", bool, True, "Configure and activate at start-up (false: wait for the lifecycle "
            "transitions, e.g. from a lifecycle manager).", read_only=True),
    Setting("act_on_context", str, "plan", "What a drgmm/context message does beside becoming the latest context: "
            "plan = one plan-only request, its plan published on ~/planned_trajectory and ~/planned_path, nothing "
            "sent to the arm; execute = one executing request, sent to the arm (a topic pub or a bag replay moves "
            "it: ask for it explicitly); off = nothing more (an unquoted off or false, which ROS reads as the "
            "boolean false, is off).", choices=ACT_ON_CONTEXT, convert=act_on_context_choice, dynamic_typing=True),
    Setting("controller_action", str, "", "FollowJointTrajectory action of the arm's controller, e.g. "
            "/panda_arm_controller/follow_joint_trajectory; empty = publish the trajectories on trajectory_topic "
            "(the simulated arm's topic interface).", read_only=True),
    Setting("trajectory_topic", str, "drgmm/joint_trajectory", "JointTrajectory topic the trajectories go to "
            "when controller_action is empty.", read_only=True),
    Setting("gripper_action", str, "", "GripperCommand action of the hand's controller (e.g. "
            "/panda_hand_controller/gripper_cmd), for models with the gripper DoF: its commands are sent where the "
            "decoded opening crosses gripper_threshold, timed from the arm's trajectory; empty = no gripper (such "
            "a model's executing requests are refused).", read_only=True),
    *GripperSettings.TABLE,
    Setting("max_context_age", float, 1.0, "Largest age of the latest context an ~/act goal without values uses "
            "(from its header stamp, else its arrival); 0 = any age.", range=(0.0, 1e6), unit="s"),
    Setting("max_joint_state_age", float, 0.5, "Largest age of the joint state an executing request starts "
            "from; 0 = any age.", range=(0.0, 1e6), unit="s"),
    Setting("controller_timeout", float, 5.0, "Seconds the controller has to accept or reject a goal, and beyond "
            "the motion's duration to send its result (then its goal is canceled: controller_failed).",
            range=(0.01, 3600.0), unit="s"),
    Setting("controller_wait", float, 2.0, "Seconds to wait for the controller's action server when a goal is "
            "sent (then controller_unavailable), and for the arm's joint state of an executing request (then "
            "no_joint_state).", range=(0.0, 3600.0), unit="s"),
    *(Setting(name, float, default, f"FollowJointTrajectory {name.split('.')[0]} of every joint: {what}."
              + _CONVENTIONS, range=(-1.0, 100.0), convert=functools.partial(check_tolerance, name))
      for name, (default, what) in TOLERANCES.items()),
    Setting("goal_time_tolerance", float, 1.0, "Seconds after the trajectory's last point the controller allows "
            "to reach the goal tolerances, then GOAL_TOLERANCE_VIOLATED;" + _CONVENTIONS, range=(-1.0, 3600.0),
            convert=functools.partial(check_tolerance, "goal_time_tolerance")),
    Setting("rest_velocity", float, 0.02, "Trajectory topic (controller_action empty): after its duration a "
            "motion has ended once a joint state shows every joint velocity at most this, or every joint within "
            "rest_position_tolerance of the last point.", range=(0.0, 100.0), unit="rad/s"),
    Setting("rest_position_tolerance", float, 0.01, "Trajectory topic: how close to the last point the arm must "
            "end; at rest farther away -> controller_failed.", range=(0.0, 100.0), unit="rad"),
    Q_HOME,
    *PoseReference.TABLE,
    Setting("qos_depth", int, 100, "Keep-last depth of the RELIABLE context subscription and of the publishers.",
            range=(1, 100000), read_only=True),
    Setting("model_cache_dir", str, "", "Where the model versions received over ROS are written: a learner on "
            "another computer announces each version with its file's bytes and sha256; the policy uses the "
            "announced path when it can read that file there, else writes the checked bytes into this directory "
            "(its own: older received files are removed). Empty = $ROS_HOME/drgmm_model_cache/<namespace>/<node "
            "name> ($ROS_HOME: ~/.ros).", read_only=True),
])
#: the node's parameters that are not the policy's settings
NODE_PARAMETERS = tuple(n for n in PARAMETERS.names if n not in PolicySettings.TABLE)
#: node parameter -> the attribute that holds its value
_ATTRIBUTES = {"follow_model_updates": "follow_updates", "qos_depth": "depth", "task": "task_name"}


# ============================================================================ defaults
def default_model_path() -> Path:
    """The shipped feeding model: the package data of :mod:`drgmm_core.experiments.shipped` (the checkout's
    ``models/feeding.npz``, a wheel's or a colcon install's copy), else ``share/<drgmm_ros|drgmm_bringup>/models/
    feeding.npz`` of an installed ROS package (ament index), else the package-data path (so that the error names
    where the file is expected)."""
    from drgmm_core.experiments.shipped import path_of

    packaged = path_of("feeding").resolve()
    if packaged.is_file():
        return packaged
    for share in (share_dir(pkg) for pkg in SHARE_PACKAGES):
        if share is not None and (share / MODEL_FILE).is_file():
            return share / MODEL_FILE
    return packaged


def default_model_cache(node_name: str) -> Path:
    """``$ROS_HOME/drgmm_model_cache/<node_name>`` (``$ROS_HOME``: ``~/.ros``): a directory of the node's own, by its
    fully qualified name (``/arm1/policy_node`` -> ``.../arm1/policy_node``)."""
    home = os.environ.get("ROS_HOME") or os.path.join("~", ".ros")
    return Path(os.path.expanduser(home)) / "drgmm_model_cache" / node_name.strip("/")


def base_frame(robot) -> str:
    """The robot's root link (the frame its planned paths are in): the first frame of its model on the universe."""
    return next((f.name for f in list(robot.model.frames)[1:] if f.parentJoint == 0), "")


# ============================================================================ node
class PolicyNode(LifecycleNode):
    """The managed policy node (docs/nodes.md); ``autostart`` is done by :func:`make_node`, not here."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        interfaces_conv.require_interfaces()
        if trajectory_conv.FollowJointTrajectory is None:
            raise ImportError("control_msgs is not available: run `make venv` (or source a ROS 2 Jazzy install)")
        self._declare_parameters()
        self.status = StatusPublisher(self, depth=self.depth)
        self._log = ThrottledLog(self.get_logger(), period=1.0)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.robot = None
        self.reference = None  # R_ref of orientation_reference for the robot (configure)
        self.policy: Policy | None = None
        self.policy_path = ""
        self.configure_error = ""
        self.active = False
        self.requests = 0
        self.published = 0
        self.no_actions: dict[str, int] = {}
        self.gate = RequestGate()
        self.joints = JointStates()
        self.motion_end: float | None = None  # when (self._now()) the last motion sent to the arm ended
        self._motion_until: dict[Any, float] = {}  # token -> when its motion ends (a canceled topic request)
        self._fk: tuple | None = None  # (robot, its BatchForwardKinematics, its root frame) of the planned paths
        self.latest = None  # (Context, received time) of the last context message
        self._running: tuple[Any, Future] | None = None  # the executing request's token and cancel signal
        self._feedback_seq: dict[int, Any] = {}  # goal handle -> the numbers of its feedback (itertools.count)
        self._entities: list[tuple[str, Any]] = []
        self.controller: ControllerClient | None = None  # the controller's action client (controller_action set)
        self.gripper: GripperClient | None = None  # the hand's GripperCommand client (gripper_action set)
        # model files announced, asked for by ~/reload_model or set as model_path: loaded and swapped in the background
        self.reloader = ModelReloader(self, self.model_cache, self._resolve, self._status)
        self.add_on_set_parameters_callback(self._check_params)
        self.add_post_set_parameters_callback(self._apply_params)
        self.robot_source: RobotSource | None = None  # where the configured robot's URDF came from
        self.robot_values: dict = {}  # the robot's status values (node_utils.robot_status)
        self._robot_level = "ok"  # warn when the robot is the Panda default
        self._preloaded: tuple[str, DrGmmModel] | None = None  # autostart's model, read before the robot came
        self._autostart_tried = False  # autostart waits for the robot: a configure was tried
        self._autostart_waiting = False  # autostart waits for the robot: not configured yet
        self.description = DescriptionWatcher(self, float(self.get_parameter("robot_description_timeout").value),
                                              on_description=self._on_description)

    def _declare_parameters(self) -> None:
        """Every parameter of :data:`PARAMETERS`, checked by its table: the policy's settings and the node's own
        (attributes of the same names, :data:`_ATTRIBUTES` aside; the tolerances in ``tolerances``)."""
        values = declare_table(self, PARAMETERS)
        self.settings = PolicySettings(**{name: values[name] for name in PolicySettings.TABLE.names})
        self.tolerances = {name: values[name] for name in [*TOLERANCES, "goal_time_tolerance"]}
        for name in NODE_PARAMETERS:
            if name not in self.tolerances:
                setattr(self, _ATTRIBUTES.get(name, name), values[name])
        cache = values["model_cache_dir"]
        self.model_cache = default_model_cache(self.get_fully_qualified_name()) if not cache else \
            Path(os.path.expanduser(cache))
        self.task = resolve_task(values["task"])  # what the task decides: the defaults below, checked
        declare_robot_params(self, self.task.frames())  # the robot and tool parameters every node shares
        self.task.check_frames({n: self.get_parameter(n).value for n in self.task.frames()})

    # ------------------------------------------------------------------ helpers
    def _resolve(self, path: str) -> Path:
        return self.task.model_path(path) or default_model_path()

    def _status(self, level: str, message: str, values: dict | None = None) -> None:
        self.status.publish(level, message, values)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def start(self) -> None:
        """Configure and activate (``autostart``). With the URDF given by a parameter (``robot_description``,
        ``urdf_path``) both are done now, DrgmmInputError with the reason when either fails. Else the model file is
        read now (DrgmmInputError when it cannot be) and the node configures and activates once the
        ``robot_description`` topic gave the URDF or ``robot_description_timeout`` passed (:meth:`_autostart`),
        without blocking its executor."""
        if self.description.override() is None:
            path = self._resolve(self.model_path)
            self._preloaded = (str(path), DrGmmModel.load(path))
            self.task.check_model(self._preloaded[1], path)
            self._autostart_waiting = True
            self.get_logger().info(f"waiting up to {self.description.timeout:g} s for the robot's URDF on "
                                   f"{self.description.sub.topic_name}")
            self.description.when_ready(lambda _source: self._autostart())
            return
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            raise DrgmmInputError(self.configure_error or "configure failed")
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            raise DrgmmInputError("activate failed")

    def _autostart(self) -> None:
        """``autostart`` once the robot's URDF source is known: configure, then activate. A failure leaves the
        node up and unconfigured, its status saying why; a new description on the topic is tried again."""
        self._autostart_tried = True
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error(f"configure failed: {self.configure_error}")
            return
        self._autostart_waiting = False
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error("activate failed")

    def _on_description(self, text: str) -> None:
        """A new URDF on ``robot_description``: tried at once while autostart waits after a failed configure;
        else used by the next configure (a configured node keeps its robot and says so in a WARN status)."""
        override = self.description.override()
        if override is not None:
            self.get_logger().info(f"robot_description topic ignored: {override.describe()} overrides it")
            return
        if self.policy is None:
            if self._autostart_waiting and self._autostart_tried:
                self._autostart()
            return
        try:
            name = f"robot {urdf_summary(text).name}"
        except DrgmmInputError as exc:
            name = f"not a usable URDF: {exc}"
        msg = (f"a new robot_description arrived ({name}); the node keeps robot "
               f"{self.robot_values.get('robot_name', '?')} from {self.robot_source.describe()} until its next "
               "configure (cleanup, then configure)")
        self.get_logger().warn(msg)
        self._status("warn", msg, {"event": "robot_description_changed", **self.robot_values})

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        source = self.description.source()
        try:
            if source is None:
                raise DrgmmInputError(f"no URDF yet: none on {self.description.sub.topic_name} within "
                                      f"robot_description_timeout ({self.description.timeout:g} s from start), and "
                                      "neither robot_description nor urdf_path is set")
            robot, summary = build_robot_from(self, source, self.q_home)
            path = self._resolve(self.model_path)
            preloaded, self._preloaded = self._preloaded, None
            model = preloaded[1] if preloaded is not None and preloaded[0] == str(path) else DrGmmModel.load(path)
            self.task.check_model(model, path)
            self.reference = PoseReference(orientation_reference=self.orientation_reference).matrix(robot)
            policy = Policy(model, robot, self.settings, self.reference)
        except Exception as exc:  # a bad URDF, robot or model: the node stays unconfigured and says why
            self.configure_error = error_line(exc)
            if not self.autostart:  # an autostart failure is the one line of the exit, not a log line too
                self.get_logger().error(f"configure failed: {self.configure_error}")
            self._status("error", f"configure failed: {self.configure_error}",
                         {"event": "configure_failed", "robot_source": source.kind if source else "none"})
            return TransitionCallbackReturn.FAILURE
        self.robot, self.policy, self.policy_path = robot, policy, str(path)
        self._robot_level, robot_text, self.robot_values = robot_status(self, source, summary, robot)
        self.robot_source = source
        self._create_entities()
        p = self.policy
        msg = (f"configured: model v{p.model_version} ({self.policy_path}), {p.model.gmm_.n_components} "
               f"components, context {', '.join(p.context_names)}; {robot_text}; mode={self.settings.mode}, "
               f"{self.settings.n_waypoints} waypoints over {self.settings.duration:g} s; trajectories to "
               f"{self.controller_action or self.traj_pub.topic_name}")
        if self._robot_level == "warn":  # the Panda default: loudly
            self.get_logger().warn(msg)
        else:
            self.get_logger().info(msg)
        self._status(self._robot_level, msg, {"event": "configured", "model_version": p.model_version,
                                              "model_path": self.policy_path, **self.robot_values})
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        self.get_logger().info("active: answering goals on ~/act" + {"plan": " and planning contexts (not sent to "
                               "the arm)", "execute": " and executing contexts"}.get(self.act_on_context, ""))
        self._status(self._robot_level, "active" + (f" on the Panda default ({self.robot_source.describe()})"
                                                    if self._robot_level == "warn" else ""),
                     {"event": "ready", "model_version": self.policy.model_version, "model_path": self.policy_path,
                      **self.robot_values})
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self._cancel_running("the node was deactivated")
        self._status("ok", "inactive", {"event": "inactive"})
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        self._status("ok", "unconfigured", {"event": "cleanup"})
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self._cancel_running("the node is shutting down")
        self._release()
        return super().on_shutdown(state)

    def before_shutdown(self, spin: Callable[[float], bool]) -> None:
        """SIGINT / SIGTERM (:func:`drgmm_ros.node_utils.run`): a goal executing on the controller is canceled there
        (the arm stops), and its Act goal ends ``canceled``, before the node goes; waits at most twice
        ``controller_timeout`` (the cancel's answer, then the result), or until a second signal."""
        if self._running is None:
            return
        self.get_logger().warn("shutting down: canceling the controller goal being executed")
        self._cancel_running("the node is shutting down")
        end = time.monotonic() + 2.0 * self.controller_timeout + 0.5
        while self._running is not None and time.monotonic() < end and spin(0.05):
            pass
        for _ in range(5):  # the Act result goes out
            if not spin(0.02):
                break

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error("lifecycle error: releasing everything (back to unconfigured)")
        self.active = False
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _create_entities(self) -> None:
        reliable = reliable_qos(self.depth)
        self.traj_pub = self.create_lifecycle_publisher(
            JointTrajectory, self.trajectory_topic, reliable,
            event_callbacks=PublisherEventCallbacks(matched=self._on_trajectory_matched))
        self.rollout_pub = self.create_lifecycle_publisher(learning_conv.Rollout, "drgmm/rollout", reliable)
        self.plan_pub = self.create_lifecycle_publisher(JointTrajectory, "~/planned_trajectory", reliable)
        self.path_pub = self.create_lifecycle_publisher(PathMsg, "~/planned_path", reliable)
        self.controller = (ControllerClient(self, self.controller_action, self._steady)
                           if self.controller_action else None)
        self.gripper = GripperClient(self, self.gripper_action, self._steady) if self.gripper_action else None
        self._entities = [
            ("publisher", self.traj_pub), ("publisher", self.rollout_pub), ("publisher", self.plan_pub),
            ("publisher", self.path_pub),
            ("subscription", self.create_subscription(context_conv.Context, "drgmm/context", self._on_context,
                                                      reliable)),
            ("subscription", self.create_subscription(JointStateMsg, "joint_states", self._on_joint_state,
                                                      sensor_qos())),
            ("subscription", self.create_subscription(learning_conv.ModelUpdate, "drgmm/model", self.reloader.on_model,
                                                      reliable)),
            ("subscription", self.create_subscription(learning_conv.ModelUpdate, "drgmm/model", self.reloader.on_model,
                                                      latched_qos())),
            ("service", self.create_service(Trigger, "~/reload_model", self.reloader.on_reload,
                                            callback_group=MutuallyExclusiveCallbackGroup())),
            ("action", ActionServer(self, act_conv.Act, "~/act", self._execute_goal, goal_callback=self._on_goal,
                                    cancel_callback=self._on_cancel)),
        ]
        if self.controller is not None:
            self._entities.append(("controller", self.controller))
        if self.gripper is not None:
            self._entities.append(("controller", self.gripper))

    def _release(self) -> None:
        destroy = {"publisher": self.destroy_lifecycle_publisher, "subscription": self.destroy_subscription,
                   "service": self.destroy_service, "client": self.destroy_client, "action": lambda e: e.destroy(),
                   "controller": lambda e: e.destroy()}
        for kind, entity in reversed(self._entities):
            destroy[kind](entity)
        self._entities = []
        self.controller = None
        self.gripper = None
        self.policy = None

    # ------------------------------------------------------------------ inputs
    def _on_context(self, msg) -> None:
        ctx = context_conv.context_from_msg(msg, check=False)  # the policy checks it, with a reason code
        self.latest = (ctx, self._now())
        if self.active and self.act_on_context != "off" and self.policy is not None:
            token = f"context message {uuid.uuid4().hex[:8]}"
            execute = self.act_on_context == "execute"
            self.executor.create_task(self._serve(ActGoal(ctx, "", execute), token, None))

    def _on_joint_state(self, msg) -> None:
        try:
            self.joints.update(trajectory_conv.joint_state_from_msg(msg), self._now())
        except DrgmmInputError as exc:
            self.joints.refuse(str(exc))
            self._log("joint_state", "warn", f"joint state refused: {exc}")

    # ------------------------------------------------------------------ the Act action
    def _on_goal(self, goal) -> GoalResponse:
        return GoalResponse.ACCEPT if self.active and self.policy is not None else GoalResponse.REJECT

    def _on_cancel(self, handle) -> CancelResponse:
        token = bytes(handle.goal_id.uuid).hex()
        if self._running is not None and self._running[0] == token:
            self._cancel_running("canceled by its client")
        return CancelResponse.ACCEPT

    def _cancel_running(self, why: str) -> None:
        if self._running is not None and not self._running[1].done():
            self._running[1].set_result(why)

    async def _execute_goal(self, handle):
        token = bytes(handle.goal_id.uuid).hex()
        self._feedback_seq[id(handle)] = itertools.count(1)
        try:
            result, traj_msg = await self._serve(act_conv.act_goal_from_msg(handle.request), token, handle)
        finally:
            sent = next(self._feedback_seq.pop(id(handle))) - 1  # the feedback published before the result
        if result.acted:
            handle.succeed()
        elif result.reason == act_conv.Act.Result.REASON_CANCELED and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        return act_conv.act_result_to_msg(result, trajectory_msg=traj_msg, feedback_count=sent)

    def _feedback(self, handle, stage: str, fraction: float = 0.0) -> None:
        """Publish one numbered feedback message of goal ``handle`` (none without a handle)."""
        numbers = None if handle is None else self._feedback_seq.get(id(handle))
        if numbers is not None:
            handle.publish_feedback(act_conv.act_feedback_to_msg(ActFeedback(stage, fraction), next(numbers)))

    # ------------------------------------------------------------------ requests
    async def _serve(self, goal: ActGoal, token: Any, handle) -> tuple[ActResult, JointTrajectory | None]:
        """One request from start to end: (its result, the trajectory message sent, None when none)."""
        t0 = time.perf_counter()
        index = self.requests
        self.requests += 1
        policy, traj_msg, planned = self.policy, None, None
        try:
            if goal.execute and policy is not None and self._needs_arm(policy, handle) \
                    and not self.gate.busy_at(self._now()):
                await self._arm_state(policy.joint_names)
            planned, stamp = self._plan(goal, token, index, policy, handle)
            if isinstance(planned, NoAction):
                result = ActResult(False, planned.reason, planned.message)
            else:
                traj_msg = trajectory_conv.trajectory_goal_to_msg(self._trajectory_goal(planned))
                self._publish_plan(planned, traj_msg, stamp)
                if not goal.execute:
                    result = ActResult(True, "", "planned, not executed", "", planned.component, planned)
                elif self.controller is None:
                    result = await self._execute_topic(planned, policy, traj_msg, token, handle)
                else:
                    result = await self._execute(planned, policy, traj_msg, token, handle)
        except Exception as exc:  # never let a request take the node down
            self._log("exception", "error", f"request {index} failed: {error_line(exc)}")
            result = ActResult(False, act_conv.Act.Result.REASON_INTERNAL_ERROR, error_line(exc))
        finally:
            self.gate.leave(token, self._motion_until.pop(token, None))
        self._report(index, goal, result, planned, policy, t0)
        return result, traj_msg

    def _needs_arm(self, policy: Policy, handle) -> bool:
        """Whether an executing request needs a fresh joint state of every joint: through the controller's action,
        as an Act goal, or once the node has seen joint states of every robot joint."""
        return self.controller is not None or handle is not None or self.joints.seen(policy.joint_names)

    def _plan(self, goal: ActGoal, token: Any, index: int, policy: Policy,
              handle) -> tuple[Action | NoAction, float]:
        """The request's checks (mode, busy, context, joint state), then the policy: (its answer, the context's
        stamp, 0 when none); an executing request holds the gate from here on."""
        now = self._now()
        if goal.mode not in GOAL_MODES:
            return NoAction(index, act_conv.Act.Result.REASON_BAD_GOAL,
                            f"mode {goal.mode!r} is not one of {list(GOAL_MODES)}"), 0.0
        busy = self.gate.enter(token, index, now)
        if busy is not None:
            return busy, 0.0
        if not goal.execute:
            self.gate.leave(token)  # planning only: never holds the gate
        ctx = goal.context if handle is None else pick_context(goal.context, self.latest, now,
                                                               self.max_context_age, index)
        if isinstance(ctx, NoAction):
            return ctx, 0.0
        required = goal.execute and self._needs_arm(policy, handle)
        current = pick_joint_state(self.joints, policy.joint_names, now, self.max_joint_state_age, required, index,
                                   after=self.motion_end)
        if isinstance(current, NoAction):
            return current, ctx.stamp
        self._feedback(handle, act_conv.Act.Feedback.STAGE_PLANNING)
        values, names = in_model_order(ctx, policy.context_names)
        settings = self.settings if goal.mode in ("", self.settings.mode) else self.settings.replace(mode=goal.mode)
        policy.settings = settings  # this request's mode; the executor runs one request's planning at a time
        try:
            return policy.act(values, names, index, current=current), ctx.stamp
        finally:
            policy.settings = self.settings

    @staticmethod
    def _trajectory_goal(a: Action) -> TrajectoryGoal:
        return TrajectoryGoal.from_arrays(a.joint_names, a.times, a.positions, a.velocities, a.accelerations)

    def _controller_goal(self, a: Action) -> TrajectoryGoal:
        """The FollowJointTrajectory goal of an action: its trajectory, and the tolerance parameters for every
        joint."""
        t = self.tolerances

        def per_joint(kind: str) -> tuple[JointTolerance, ...]:
            return tuple(JointTolerance(j, t[f"{kind}.position"], t[f"{kind}.velocity"], t[f"{kind}.acceleration"])
                         for j in a.joint_names)
        return dataclasses.replace(self._trajectory_goal(a), path_tolerance=per_joint("path_tolerance"),
                                   goal_tolerance=per_joint("goal_tolerance"),
                                   goal_time_tolerance=t["goal_time_tolerance"])

    def _rollout(self, a: Action, policy: Policy, traj_msg: JointTrajectory) -> str:
        """Publish the rollout of an action sent to the arm; returns its id."""
        rid = str(uuid.uuid4())
        rollout = Rollout(rid, a.context, a.latent, a.component, a.model_version, tuple(policy.context_names),
                          a.responsibilities, motion_times=a.times[a.motion_start:])
        self.rollout_pub.publish(learning_conv.rollout_to_msg(rollout, stamp=self.get_clock().now().to_msg(),
                                                              trajectory_msg=traj_msg))
        self.published += 1
        return rid

    def _publish_plan(self, a: Action, traj_msg: JointTrajectory, stamp: float) -> None:
        """Publish a plan: the trajectory on ``~/planned_trajectory``, the tool's path on ``~/planned_path`` (in
        the robot's root frame); both stamped with the request's context stamp ``stamp`` (s), else now, so that a
        client can tell which request a plan answers (the trajectory sent to the arm keeps its zero stamp)."""
        when = time_conv.time_to_msg(stamp) if stamp > 0 else self.get_clock().now().to_msg()
        self.plan_pub.publish(JointTrajectory(header=Header(stamp=when, frame_id=traj_msg.header.frame_id),
                                              joint_names=traj_msg.joint_names, points=traj_msg.points))
        robot = self.robot
        if self._fk is None or self._fk[0] is not robot:
            self._fk = (robot, BatchForwardKinematics(robot), base_frame(robot))
        _, tool = self._fk[1](a.positions)
        self.path_pub.publish(geometry_conv.tool_path_to_msg(tool, self._fk[2], when))

    # ------------------------------------------------------------------ executing on the trajectory topic
    def _on_trajectory_matched(self, info) -> None:
        """A subscriber of ``trajectory_topic`` came or went (DDS matched it to this node's writer): a status with
        their number when the trajectories go there (``controller_action`` empty); WARN when none is left."""
        if self.controller_action:
            return
        n, where = int(info.current_count), self.traj_pub.topic_name
        self._status("ok" if n else "warn", f"{n} subscriber(s) on {where}" if n else
                     f"no subscriber on {where}: contexts to execute are answered controller_unavailable",
                     {"event": "trajectory_topic_matched", "subscribers": n})

    async def _execute_topic(self, a: Action, policy: Policy, traj_msg: JointTrajectory, token: Any,
                             handle) -> ActResult:
        """Publish on ``trajectory_topic``, then hold the gate until the motion has ended (docs/nodes.md)."""
        if a.gripper is not None:  # the topic carries the arm only
            return ActResult(False, "controller_unavailable", "the model has the gripper DoF: its GripperCommand "
                             "goals are timed from the arm's controller goal, and controller_action is empty "
                             "(nothing sent)", "", a.component, a)
        where = self.traj_pub.topic_name
        if self.traj_pub.get_subscription_count() == 0:  # published to nobody, the arm would not move
            return ActResult(False, "controller_unavailable", f"no subscriber on {where} (nothing sent): is the "
                             "controller's trajectory topic remapped to it?", "", a.component, a)
        cancel = Future(executor=self.executor)
        self._running = (token, cancel)
        try:
            self.traj_pub.publish(traj_msg)
            rid = self._rollout(a, policy, traj_msg)
            end = self._now() + a.duration
            timer = self._progress(handle, a)
            try:
                outcome, why = await self._motion_ended(a, cancel)
            finally:
                if timer is not None:
                    self.destroy_timer(timer)
        finally:
            self._running = None
            self.motion_end = self._now()
        if outcome == "canceled":
            self._motion_until[token] = end  # the topic cannot stop the arm: no request until its motion is over
            return ActResult(False, "canceled", f"{cancel.result()}: the trajectory sent on {where} cannot be "
                             f"stopped from here and runs to its end ({max(0.0, end - self._now()):.2f} s from now; "
                             "requests are answered busy until then)", rid, a.component, a)
        if outcome == "failed":
            return ActResult(False, "controller_failed", f"published on {where}, but {why}", rid, a.component, a)
        self._feedback(handle, act_conv.Act.Feedback.STAGE_EXECUTING, 1.0)
        return ActResult(True, "", f"published on {where}; {why}", rid, a.component, a)

    async def _motion_ended(self, a: Action, cancel: Future) -> tuple[str, str]:
        """Wait for the end of a motion sent on the trajectory topic: its duration, then — when the node has seen
        joint states of its joints — a state received after that shows the arm at rest
        (:meth:`~drgmm_core.robot.acting.JointStates.at_rest`) within ``controller_timeout``. Returns
        ("ended" | "failed" | "canceled", why)."""
        await self._wait(Future(), a.duration, cancel)
        if cancel.done():
            return "canceled", ""
        joints, target = list(a.joint_names), a.positions[-1]
        if not self.joints.seen(joints):
            return "ended", f"its {a.duration:.3g} s are over (no joint states of the arm to check its end)"
        after, deadline = self._now(), time.monotonic() + self.controller_timeout
        while not self.joints.at_rest(joints, target, self.rest_velocity, self.rest_position_tolerance, after):
            left = deadline - time.monotonic()
            if left <= 0:
                return "failed", (f"the arm was not at rest within controller_timeout ({self.controller_timeout:g} s) "
                                  f"after the motion's {a.duration:.3g} s (largest distance to its last point "
                                  f"{self.joints.distance(joints, target):.3g} rad)")
            await self._wait(Future(), min(POLL_PERIOD, max(1e-3, left)), cancel)
            if cancel.done():
                return "canceled", ""
        d = self.joints.distance(joints, target)
        if d > self.rest_position_tolerance:
            return "failed", (f"the arm came to rest {d:.3g} rad from the trajectory's last point "
                              f"(rest_position_tolerance {self.rest_position_tolerance:g} rad)")
        return "ended", f"the arm at rest at its end ({d:.2g} rad from it) after {a.duration:.3g} s"

    def _progress(self, handle, a: Action):
        """Feedback ``executing`` with the motion's progress every FEEDBACK_PERIOD (None without a goal handle): the
        timer, to destroy when the motion ends."""
        self._feedback(handle, act_conv.Act.Feedback.STAGE_EXECUTING)
        if handle is None:
            return None
        started = time.monotonic()
        return self.create_timer(FEEDBACK_PERIOD, lambda: self._feedback(
            handle, act_conv.Act.Feedback.STAGE_EXECUTING, progress(time.monotonic() - started, a.duration)),
            clock=self._steady)

    # ------------------------------------------------------------------ executing through the controller
    async def _execute(self, a: Action, policy: Policy, traj_msg: JointTrajectory, token: Any,
                       handle) -> ActResult:
        if a.gripper is not None and self.gripper is None:
            return ActResult(False, "controller_unavailable", "the model has the gripper DoF and gripper_action is "
                             "empty: no GripperCommand server to open and close the hand (nothing sent)", "",
                             a.component, a)
        cancel = Future(executor=self.executor)
        self._running = (token, cancel)
        hand: dict[str, Any] = {}  # the gripper's commands, started with the arm's motion
        try:
            outcome, code, text, rid = await self.controller.follow(
                self._controller_goal(a), a.duration, cancel, wait=self.controller_wait,
                timeout=self.controller_timeout, on_accepted=lambda: self._motion_started(a, policy, traj_msg, cancel,
                                                                                          hand),
                on_progress=None if handle is None else
                lambda fraction: self._feedback(handle, act_conv.Act.Feedback.STAGE_EXECUTING, fraction))
            if "task" in hand:  # the arm's motion ended: commands not sent by now are not sent after a failure
                if outcome != "succeeded" and not hand["stop"].done():
                    hand["stop"].set_result(None)
                hand["outcomes"] = await hand["task"]
        finally:
            if "stop" in hand and not hand["stop"].done():  # an error on the way: no more gripper commands
                hand["stop"].set_result(None)
            self._running = None
            self.motion_end = self._now()
        ex = controller_outcome(outcome, self.controller_action, code, text, self.controller_timeout)
        message = ex.message if outcome != "canceled" else f"{cancel.result()}: {ex.message}"
        acted, reason = ex.acted, ex.reason
        if "outcomes" in hand:
            message = f"{message}; {describe_gripper(hand['outcomes'], self.gripper_action)}"
            if acted and not all(o.ok for o in hand["outcomes"]):
                acted, reason = False, "controller_failed"
        return ActResult(acted, reason, message, rid, a.component, a, code, text)

    def _motion_started(self, a: Action, policy: Policy, traj_msg: JointTrajectory, cancel: Future,
                        hand: dict) -> str:
        """The arm accepted the trajectory: publish its rollout (returns its id) and, for a model with the gripper
        DoF, start the gripper's commands on the trajectory's clock (``hand``: their stop signal and task)."""
        rid = self._rollout(a, policy, traj_msg)
        if a.gripper is not None:
            settings = GripperSettings(**{n: getattr(self, n) for n in GripperSettings.TABLE.names})
            switches = gripper_switches(a.times[a.motion_start:], a.gripper, settings)
            stop = hand["stop"] = Future(executor=self.executor)
            cancel.add_done_callback(lambda _f: stop.done() or stop.set_result(None))
            hand["task"] = self.executor.create_task(
                self.gripper.run, switches, time.monotonic(), stop, max_effort=settings.gripper_max_effort,
                wait=self.controller_wait, timeout=self.controller_timeout)
        return rid

    async def _arm_state(self, joints: Sequence[str]) -> None:
        """Wait (at most ``controller_wait``) for the state an executing request starts from: every joint fresher
        than ``max_joint_state_age`` and, after a motion, received after that motion ended (a node just started,
        or a publisher just discovered, has none yet); the request's joint-state check then says whether it came."""
        deadline = time.monotonic() + self.controller_wait
        while time.monotonic() < deadline:
            state = pick_joint_state(self.joints, joints, self._now(), self.max_joint_state_age, True, -1,
                                     after=self.motion_end)
            if not isinstance(state, NoAction):
                return
            await self._wait(Future(), min(POLL_PERIOD, max(1e-3, deadline - time.monotonic())))

    async def _wait(self, future: Future, timeout: float, *also: Future) -> bool:
        """Wait until ``future`` is done, one of ``also`` is, or ``timeout`` s (steady clock) passed; returns
        whether ``future`` is done."""
        return await wait_for_future(self, self._steady, future, timeout, *also)

    # ------------------------------------------------------------------ reporting
    def _report(self, index: int, goal: ActGoal, result: ActResult, planned, policy: Policy | None,
                t0: float) -> None:
        """The request's log line (throttled) and status."""
        version = policy.model_version if policy is not None else -1
        # which request this answers for a client that only published a context (``drgmm context pub --plan``)
        stamp = repr(float(goal.context.stamp)) if len(goal.context) or goal.context.stamp else ""
        if not result.acted:
            self.no_actions[result.reason] = self.no_actions.get(result.reason, 0) + 1
            self._log(result.reason, "info", f"no action for request {index} ({result.reason}): {result.message}")
            self._status("warn", f"no action ({result.reason}): {result.message}",
                         {"event": "no_action", "reason": result.reason, "index": index, "model_version": version,
                          "rollout_id": result.rollout_id, "controller_error_code": result.controller_error_code,
                          "context_stamp": stamp})
            return
        a: Action = planned
        latency = 1e3 * (time.perf_counter() - t0)
        text = (f"request {index}: {result.message}; rollout {result.rollout_id or '-'}, component {a.component}, "
                f"{len(a.times)} points over {a.duration:.3g} s")
        self._log("action", "info", text)
        self._status("ok", text, {
            "event": "action", "index": index, "rollout_id": result.rollout_id, "component": a.component,
            "executed": goal.execute, "points": len(a.times), "duration": f"{a.duration:.6g}",
            "context_stamp": stamp, "model_version": a.model_version, "latency_ms": f"{latency:.3f}",
            "ik_ms": f"{a.timings.get('ik_ms', 0.0):.3f}", "max_position_error": f"{a.max_position_error:.3g}",
            "max_orientation_error": f"{a.max_orientation_error:.3g}", "speed_ratio": f"{a.speed_ratio:.3f}"})

    # ------------------------------------------------------------------ parameters
    def _settings_with(self, params: list) -> PolicySettings:
        current = {name: getattr(self.settings, name) for name in PolicySettings.TABLE.names}
        changes = table_changes(PolicySettings.TABLE, current, params)
        return self.settings.replace(**changes) if changes else self.settings

    def _check_params(self, params: list) -> SetParametersResult:
        try:
            table_changes(PARAMETERS, {}, params)
            self._settings_with(params)
        except (DrgmmInputError, TypeError) as exc:
            self.get_logger().warn(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_params(self, params: list) -> None:
        self.settings = self._settings_with(params)
        if self.policy is not None:
            self.policy.settings = self.settings
        for name, value in table_changes(PARAMETERS, {}, params).items():
            if name in self.tolerances:
                self.tolerances[name] = value
            elif name in NODE_PARAMETERS:
                setattr(self, _ATTRIBUTES.get(name, name), value)
                if name == "model_path" and self.policy is not None:
                    self.reloader.request_reload(value)


def make_node() -> PolicyNode:
    """A PolicyNode, configured and activated when its ``autostart`` parameter is true (raises with the reason when
    that fails: :func:`drgmm_ros.node_utils.run` prints it as one line and exits with code 2)."""
    node = PolicyNode()
    if node.autostart:
        try:
            node.start()
        except Exception:
            node.destroy_node()
            raise
    return node


def main(argv: list[str] | None = None) -> int:
    """``policy_node`` entry point: one BLAS thread, DDS as given (:func:`drgmm_ros.node_utils.run`)."""
    return run(make_node, argv)


if __name__ == "__main__":
    raise SystemExit(main())
