"""teach_node: kinesthetic teaching on the arm, joint states recorded into demonstrations and saved as a demo set.

A thin ROS shell on :mod:`drgmm_core.robot.teaching`: the person guides the arm by hand and calls ``~/start``,
``~/stop`` (``~/discard``) around each demonstration, then ``~/save``.

Topics, services, actions, parameters: ``docs/nodes.md``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState as JointStateMsg
from std_srvs.srv import Trigger

from drgmm_core.errors import DrgmmError, DrgmmInputError, error_line
from drgmm_core.robot import teaching
from drgmm_core.robot.acting import JointStates, NoAction, age, pick_context
from drgmm_core.robot.kinematics import Q_HOME, PoseReference
from drgmm_core.settings import Setting, SettingsTable
from drgmm_core.tasks.resolve import TASK, resolve_task

from .conversions import (context as context_conv, geometry as geometry_conv, interfaces as interfaces_conv,
                          trajectory as trajectory_conv)
from .node_utils import (StatusPublisher, ThrottledLog, build_robot_from, declare_robot_params, declare_table,
                         latched_qos, reliable_qos, robot_status, run, sensor_qos, table_changes, take_pending)
from .robot_description import DescriptionWatcher

NODE_NAME = "teach_node"
DEFAULT_OUT_PATH = "~/.ros/drgmm_teach/demos.npz"
SERVICES = ("start", "stop", "discard", "save")  # the Trigger services ~/<name>, each a method _<name>
#: teach_node's parameters: :class:`drgmm_core.robot.teaching.TeachSettings`', the policy's orientation reference
#: and home (the same declarations as policy_node's) and the node's own (the robot's are robot.yaml's,
#: :func:`drgmm_ros.node_utils.declare_robot_params`); the run-time changeable ones are read at each service call
PARAMETERS = SettingsTable(NODE_NAME, [
    TASK,
    *teaching.TeachSettings.TABLE,
    *PoseReference.TABLE,
    Q_HOME,
    Setting("max_joint_state_age", float, 0.5, "~/start needs a joint state of every robot joint received within "
            "this many seconds; 0 = any age.", range=(0.0, 1e6), unit="s"),
    Setting("label", int, teaching.NO_LABEL, "Label of the next demonstrations (e.g. the food code: 1 soup, 2 "
            "apple), saved in the demo set's labels; -1 = none.", range=(-1, 2**31 - 1)),
    Setting("out_path", str, DEFAULT_OUT_PATH, "Demo set file (.npz) ~/save writes, atomically (~ expanded)."),
    Setting("append", bool, False, "~/save appends the demonstrations not saved yet to an existing out_path "
            "(false: the file is replaced by every demonstration kept since the node started)."),
    Setting("base_frame", str, "", "frame_id of the ~/demonstration paths: the robot base frame the poses are in; "
            "empty = the root link of the robot's URDF.", read_only=True),
    Setting("qos_depth", int, 1000, "Keep-last depth of the RELIABLE context subscription and of the best-effort "
            "joint-state queue (a recording takes every joint state: at 1 kHz, a second of them).",
            range=(1, 100000), read_only=True),
    Setting("status_period", float, 1.0, "Seconds between two periodic status messages on /diagnostics.",
            range=(0.05, 3600.0), unit="s", read_only=True),
    Setting("max_samples", int, 1000000, "Largest number of joint states one recording holds; beyond it the "
            "recording is refused at ~/stop.", range=(10, 100000000), read_only=True),
], teaching.TeachSettings.TABLE.rules)


def _fmt(values) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in np.asarray(values, float).reshape(-1)) + "]"


class TeachNode(Node):
    """The teaching node (docs/nodes.md)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        interfaces_conv.require_interfaces()
        self._declare_parameters()
        self.task = resolve_task(self._p("task"))  # its frames are the defaults; its context names are checked
        declare_robot_params(self, self.task.frames())
        self.task.check_frames({n: self._p(n) for n in self.task.frames()})
        self.robot = None  # built when the URDF's source is known (_use_robot)
        self.reference = None  # R_ref of the pose vectors, the policy's (orientation_reference, q_home)
        self.robot_error = ""  # why the URDF that came does not fit ("" = none refused)
        self.robot_level, self.robot_values, self.robot_source = "warn", {}, None
        self.joint_names = [str(j) for j in self._p("joint_names")]
        self.status = StatusPublisher(self, depth=self.depth)
        self._log = ThrottledLog(self.get_logger(), period=1.0)
        self.joints = JointStates()
        self.latest = None  # (Context, received) of the last context message
        self.recorder: teaching.JointRecorder | None = None
        self.recording_context = None  # the Context snapshot of the running recording
        self.recording_label = -1
        self.recording_error = ""  # why the running recording can no longer be kept ("" = fine)
        self.demos: list[teaching.Demonstration] = []
        self.saved = 0  # how many of self.demos (the first ones) the file out_path holds since the last save
        self.saved_path = ""
        self.last_refusal = ""
        self.bad_joint_states = 0
        self.bad_contexts = 0
        self.n_started = 0

        reliable = reliable_qos(self.depth)
        self.inputs = [  # what ~/start and ~/stop take first (take_pending): every input received before them
            self.create_subscription(JointStateMsg, "joint_states", self._on_joint_state, sensor_qos(self.depth)),
            self.create_subscription(context_conv.Context, "drgmm/context", self._on_context, reliable)]
        self.path_pub = self.create_publisher(PathMsg, "~/demonstration", latched_qos(1))
        self.calls = dict.fromkeys(SERVICES, 0)  # the calls of each service so far (in every status)
        for name in SERVICES:
            self.create_service(Trigger, f"~/{name}", self._guarded(name, getattr(self, f"_{name}")))
        self.create_timer(self.status_period, self._periodic_status)
        self.description = DescriptionWatcher(self, float(self._p("robot_description_timeout")),
                                              on_description=self._on_description)
        source = self.description.override()
        if source is not None:  # a URDF of the parameters that does not fit: the node does not start
            self._use_robot(source, *build_robot_from(self, source, self._p("q_home")))
        else:
            self.get_logger().info(f"waiting up to {self.description.timeout:g} s for the robot's URDF on "
                                   f"{self.description.sub.topic_name}")
            self.description.when_ready(self._try_robot)

    # ------------------------------------------------------------------ the robot
    def _try_robot(self, source) -> None:
        """Build the robot of ``source``; one that does not fit -> ERROR status, ~/start refused, and the next
        description on the topic is tried."""
        try:
            robot, summary = build_robot_from(self, source, self._p("q_home"))
        except DrgmmInputError as exc:
            self.robot_error = str(exc)
            self.get_logger().error(f"no robot: {exc}")
            self.status.publish("error", f"no robot: {exc}", {"event": "robot_refused", "robot_source": source.kind,
                                                              **self._values()})
            return
        self._use_robot(source, robot, summary)

    def _use_robot(self, source, robot, summary) -> None:
        self.robot, self.robot_error, self.robot_source = robot, "", source
        self.reference = PoseReference(orientation_reference=self._p("orientation_reference")).matrix(robot)
        self.robot_level, text, self.robot_values = robot_status(self, source, summary, robot)
        msg = (f"ready: {text}; demonstrations to {self._out_path()} (append={self._p('append')}); services "
               "~/start ~/stop ~/discard ~/save")
        if self.robot_level == "warn":  # the Panda default: loudly
            self.get_logger().warn(msg)
        else:
            self.get_logger().info(msg)
        self.status.publish(self.robot_level, msg, {"event": "ready", **self._values()})

    def _on_description(self, text: str) -> None:
        """A new URDF on robot_description: tried while the node has none that fits; else kept out (WARN)."""
        if self.description.override() is not None:
            return
        if self.robot is None:
            if self.robot_error:
                self._try_robot(self.description.source())
            return
        msg = (f"a new robot_description arrived; teach_node keeps robot {self.robot_values.get('robot_name', '?')}"
               f" ({self.robot_source.describe()}) until it restarts")
        self.get_logger().warn(msg)
        self.status.publish("warn", msg, {"event": "robot_description_changed", **self._values()})

    # ------------------------------------------------------------------ parameters
    def _declare_parameters(self) -> None:
        """Declare :data:`PARAMETERS`; each value is checked by the table, at start-up and at every change."""
        values = declare_table(self, PARAMETERS)
        self.base_frame, self.depth = values["base_frame"], values["qos_depth"]
        self.status_period, self.max_samples = values["status_period"], values["max_samples"]
        self.add_on_set_parameters_callback(self._check_params)

    def _check_params(self, params: list) -> SetParametersResult:
        try:
            table_changes(PARAMETERS, self._values_of(PARAMETERS), params)
        except DrgmmInputError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _values_of(self, table) -> dict:
        return {name: self._p(name) for name in table.names}

    def _p(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _settings(self) -> teaching.TeachSettings:
        """The teaching settings as the parameters are now (read at each service call)."""
        return teaching.TeachSettings(**self._values_of(teaching.TeachSettings.TABLE))

    def _out_path(self) -> Path:
        return Path(os.path.expanduser(str(self._p("out_path"))))

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ inputs
    def _on_joint_state(self, msg) -> None:
        now = self._now()
        try:
            # the positions only: teaching does not use the velocities (a driver's NaN velocities must not refuse)
            state = trajectory_conv.joint_state_from_msg(JointStateMsg(header=msg.header, name=list(msg.name),
                                                                       position=list(msg.position)))
        except DrgmmInputError as exc:
            self._bad_joint_state(str(exc))
            return
        except Exception as exc:  # never let a message take the node down
            self._bad_joint_state(error_line(exc))
            return
        self.joints.update(state, now)
        if self.recorder is None or self.recording_error:
            return
        try:
            if len(self.recorder) >= self.max_samples:
                raise DrgmmInputError(f"the recording reached max_samples={self.max_samples} joint states")
            self.recorder.add(state, now)
        except DrgmmInputError as exc:
            self._recording_failed(str(exc))
        except Exception as exc:
            self._recording_failed(error_line(exc))

    def _bad_joint_state(self, why: str) -> None:
        self.bad_joint_states += 1
        self.joints.refuse(why)
        self._log("joint_state", "warn", f"joint state refused: {why}")
        if self.recorder is not None and not self.recording_error:
            self._recording_failed(why)

    def _recording_failed(self, why: str) -> None:
        self.recording_error = why
        text = f"recording {self.n_started} can no longer be kept: {why}"
        self.get_logger().warning(text)
        self.status.publish("warn", text, self._values())

    def _on_context(self, msg) -> None:
        try:
            ctx = context_conv.context_from_msg(msg)  # non-empty, finite, one name per value
        except Exception as exc:
            self.bad_contexts += 1
            self._log("context", "warn", f"context refused: {error_line(exc)}")
            return
        self.latest = (ctx, self._now())

    # ------------------------------------------------------------------ services
    def _guarded(self, name: str, handler):
        """The callback of service ``~/<name>``: ``handler()`` -> (success, message); a failure inside is an answer,
        never a crash; every answer is logged and is one status, which names the service and the call's number
        (``service``, ``call``): a client whose reply DDS lost reads its answer there."""

        def callback(request, response):
            self.calls[name] += 1
            try:
                ok, message = handler()
            except Exception as exc:  # pragma: no cover - a bug: answer it, stay up
                ok, message = False, f"internal error: {error_line(exc)}"
            message = " ".join(str(message).split())  # one line
            response.success, response.message = bool(ok), message
            if ok:
                self.get_logger().info(message)
            else:
                self.last_refusal = message
                self.get_logger().warning(message)
            self.status.publish("ok" if ok else "warn", message,
                                {**self._values(), "service": name, "call": self.calls[name]})
            return response

        return callback

    def _start(self) -> tuple[bool, str]:
        take_pending(self.inputs, self.depth)
        if self.robot is None:
            return False, "refused: no robot: " + (self.robot_error or "waiting for the URDF on robot_description")
        if self.recorder is not None:
            return False, (f"refused: recording {self.n_started} is already running ({len(self.recorder)} joint "
                           "states); call ~/stop first")
        now = self._now()
        ctx = pick_context(None, self.latest, now, self._settings().max_context_age, self.n_started + 1)
        if isinstance(ctx, NoAction):
            what = "no context was received on drgmm/context" if ctx.reason == "no_context" else \
                f"no fresh context: {ctx.message}"
            return False, f"refused: {what}"
        try:
            self.task.check_context_names(ctx.names, "drgmm/context")
        except DrgmmInputError as exc:
            return False, f"refused: {exc}"
        if self.demos and tuple(ctx.names) != tuple(self.demos[-1].context_names):
            return False, (f"refused: the context names {list(ctx.names)} are not those of the demonstrations kept "
                           f"so far {list(self.demos[-1].context_names)}")
        max_age = float(self._p("max_joint_state_age"))
        recorded = self._recorded_joints()
        _, _, missing = self.joints.state(recorded, now)
        if missing:
            why = f" (last refused: {self.joints.refused})" if self.joints.refused else ""
            return False, f"refused: no joint states of {', '.join(missing)} on joint_states{why}"
        if max_age > 0 and not self.joints.received_since(recorded, now - max_age):
            return False, (f"refused: no joint states of every robot joint in the last {max_age:g} s "
                           "(max_joint_state_age)")
        self.recorder = teaching.JointRecorder(recorded)
        self.recording_context = ctx
        self.recording_label = int(self._p("label"))
        self.recording_error = ""
        self.n_started += 1
        return True, (f"recording {self.n_started} started: context {_fmt(ctx.values)} "
                      f"({age(ctx.stamp, self.latest[1], now):.2f} s old), label {self.recording_label}")

    def _recorded_joints(self) -> list[str]:
        """The robot's joints, then ``gripper_joint`` when set."""
        finger = str(self._p("gripper_joint"))
        return [*self.joint_names, finger] if finger else list(self.joint_names)

    def _stop(self) -> tuple[bool, str]:
        take_pending(self.inputs, self.depth)
        if self.recorder is None:
            return False, "refused: stop without start (no recording is running)"
        rec, ctx, label, error = self.recorder, self.recording_context, self.recording_label, self.recording_error
        self.recorder, self.recording_context, self.recording_error = None, None, ""
        n = self.n_started
        if error:
            return False, f"refused: recording {n} not kept: {error}"
        try:
            rec.check_complete()  # joint states came, but never with every robot joint
        except DrgmmInputError as exc:
            return False, f"refused: recording {n} not kept: {exc}"
        if len(rec) == 0:
            return False, f"refused: recording {n} not kept: no joint states were received while recording"
        try:
            settings = self._settings()
            times, positions = rec.times, rec.positions
            n_arm = len(self.joint_names)  # the robot's joints, then the finger joint when recorded
            opening = positions[:, n_arm] if positions.shape[1] > n_arm else None
            positions = positions[:, :n_arm]
            demo = teaching.demonstration(self.robot, times, positions, ctx.values, ctx.names, label, settings,
                                          self.reference, gripper=opening)
            # the trimmed start on the joint states' clock: the path's poses are stamped with their times
            start = float(teaching.trim_rests(times, positions, settings.rest_velocity)[0][0])
        except DrgmmInputError as exc:
            return False, f"refused: recording {n} not kept ({len(rec)} joint states): {exc}"
        self.demos.append(demo)
        self._publish_path(demo, start)
        return True, f"demo {len(self.demos)}: {demo.summary()}, label {demo.label}"


    def _discard(self) -> tuple[bool, str]:
        if not self.demos:
            return False, "refused: no demonstration to discard"
        k = len(self.demos)
        self.demos.pop()
        note = ""
        if self.saved >= k:
            self.saved = k - 1
            note = (f"; it is already in {self.saved_path}, which stays as it is until the next ~/save (with append "
                    "false to rewrite it without it)")
        return True, f"demo {k} discarded, {len(self.demos)} kept{note}"

    def _save(self) -> tuple[bool, str]:
        path = self._out_path()
        append = bool(self._p("append"))
        new = self.demos[self.saved:] if append and self.saved_path == str(path) else self.demos
        if not new:
            return False, ("refused: nothing to save (no demonstration kept)" if not self.demos else
                           f"refused: nothing to save (the {len(self.demos)} demonstrations are in {path} already)")
        try:
            ds = teaching.save_demos(path, list(new), append=append)
        except (DrgmmError, OSError, ValueError) as exc:
            return False, f"refused: not saved to {path} (the file is as it was): {error_line(exc)}"
        self.saved, self.saved_path = len(self.demos), str(path)
        how = f"appended to {path}" if append and ds.n_demos > len(new) else f"written to {path}"
        return True, f"{len(new)} demonstrations {how}: {ds.n_demos} in the file"

    # ------------------------------------------------------------------ outputs
    def _publish_path(self, demo, start: float) -> None:
        """The demonstration's poses as a Path, each pose stamped with its time on the joint states' clock (the
        recorded stamps themselves when the samples are kept)."""
        try:
            frame = self.base_frame or self.robot_values.get("robot_root", "")
            self.path_pub.publish(geometry_conv.pose_path_to_msg(demo.poses, start + demo.times, frame,
                                                                 reference=demo.reference))
        except Exception as exc:  # pragma: no cover - a path that cannot be drawn must not lose the demonstration
            self.get_logger().error(f"~/demonstration not published: {error_line(exc)}")

    def _values(self) -> dict:
        return {"recording": self.recorder is not None, "samples": len(self.recorder) if self.recorder else 0,
                "recording_error": self.recording_error, "kept": len(self.demos),
                "unsaved": len(self.demos) - self.saved, "out_path": str(self._out_path()),
                "last_refusal": self.last_refusal, "bad_joint_states": self.bad_joint_states,
                "bad_contexts": self.bad_contexts, "robot_error": self.robot_error, **self.robot_values,
                **{f"{name}_calls": n for name, n in self.calls.items()}}

    def _periodic_status(self) -> None:
        if self.recorder is not None:
            level = "warn" if self.recording_error else "ok"
            text = f"recording {self.n_started}: {len(self.recorder)} joint states" + (
                f" (can no longer be kept: {self.recording_error})" if self.recording_error else "")
        elif self.robot is None:
            level = "error" if self.robot_error else "warn"
            text = f"no robot: {self.robot_error or 'waiting for the URDF on robot_description'}"
        else:
            level, text = "ok", f"idle: {len(self.demos)} demonstrations kept, {len(self.demos) - self.saved} unsaved"
        if self.robot is not None and self.robot_level == "warn" and level == "ok":  # the Panda default, loudly
            level, text = "warn", f"{text}; robot: {self.robot_source.describe()}"
        self.status.publish(level, text, self._values())


def main(argv=None) -> int:
    """``teach_node`` entry point: one BLAS thread, DDS as given (:func:`drgmm_ros.node_utils.run`)."""
    return run(TeachNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
