"""context_node: a task file's context from poses other detectors give — TF frames and ``geometry_msgs/PoseStamped``
topics — without a camera: the same entries perception_node builds from QR tags (:mod:`drgmm_core.tasks.task_file`).

Topics, services, actions, parameters: ``docs/nodes.md``.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot import frames
from drgmm_core.settings import Setting, SettingsTable
from drgmm_core.tasks.task_file import MissingTags, load_task

from .conversions import (context as context_conv, geometry as geometry_conv, interfaces as interfaces_conv,
                          time as time_conv)
from .node_utils import StatusPublisher, ThrottledLog, choices_guard, declare_table, run, table_changes
from .robot_description import DescriptionWatcher
from .task_choices import TaskChoices
from .tf import TfBuffer

NODE_NAME = "context_node"

#: context_node's parameters (its task's choices are declared from the task file, drgmm_ros.task_choices)
PARAMETERS = SettingsTable(NODE_NAME, [
    Setting("task", str, "", "The task whose context is published: a shipped task's name or a task file's path "
            "(docs/tasks.md); its tags must be tf or pose_topic ones. Empty: none (the node does not start).",
            read_only=True),
    Setting("base_frame", str, "", "The frame of the contexts (the robot's base frame), where every pose is looked "
            "up; empty = the root link of the URDF on robot_description."),
    Setting("rate", float, 10.0, "Contexts per second when the task has TF tags (looked up at the latest time TF "
            "has); with pose topics only, one context per pose message.", range=(0.1, 1000.0), unit="Hz",
            read_only=True),
    Setting("max_age", float, 0.0, "A pose message older than this (by its stamp) counts as missing; 0 = any age.",
            range=(0.0, 3600.0), unit="s"),
    Setting("warn_period", float, 2.0, "Minimum seconds between two warnings of the same kind.",
            range=(0.0, 3600.0), unit="s"),
    Setting("status_period", float, 1.0, "Seconds between two status messages on /diagnostics.",
            range=(0.05, 3600.0), unit="s", read_only=True),
])


class ContextNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        interfaces_conv.require_interfaces()
        values = declare_table(self, PARAMETERS)
        self.task = load_task(values["task"])
        qr = self.task.of_kind("qr")
        if qr:
            raise DrgmmInputError(f"task {self.task.name}: tag(s) {', '.join(qr)} are QR codes (perception_node "
                                  "finds them); context_node reads tf and pose_topic tags")
        self.base_frame_param, self.rate = values["base_frame"], values["rate"]
        self.max_age, self.warn_period = values["max_age"], values["warn_period"]
        status_period = values["status_period"]
        self.choices = TaskChoices(self, self.task, lambda kind, text: self._problem(kind, "warn", text))
        choices_guard(self, self.choices.allowed, self._check_params)
        self.add_post_set_parameters_callback(self._on_params)

        self._log = ThrottledLog(self.get_logger(), self.warn_period)
        self.counts = {"contexts": 0, "missing": 0, "bad_messages": 0}
        self._last_problem: tuple[str, str] | None = None
        self._missing: list[str] = []
        self._poses: dict[str, PoseStamped] = {}  # the last message of each pose_topic tag
        self.tf = TfBuffer(self)
        self.description = DescriptionWatcher(self, 0.0)
        self.pub_context = self.create_publisher(context_conv.Context, "drgmm/context", 10)
        self.status = StatusPublisher(self)
        for name in self.task.of_kind("pose_topic"):
            self.create_subscription(PoseStamped, self.task.tags[name].pose_topic,
                                     lambda msg, n=name: self._on_pose(n, msg), 10)
        if self.task.of_kind("tf"):
            self.create_timer(1.0 / float(self.rate), self._evaluate)
        self.create_timer(float(status_period), self._publish_status)
        self.get_logger().info(
            f"task {self.task.name} ({self.task.source}): context {', '.join(self.task.context_names)} from "
            + ", ".join(f"{n} ({t.tf or t.pose_topic})" for n, t in self.task.tags.items())
            + f"; base frame {self.base_frame_param or 'the root link of ' + self.description.sub.topic_name}")

    def _check_params(self, params: list) -> SetParametersResult | None:
        """A run-time change :data:`PARAMETERS` refuses is refused (one line naming the parameter)."""
        try:
            table_changes(PARAMETERS, {n: self.get_parameter(n).value for n in PARAMETERS.names}, params)
        except DrgmmInputError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return None

    def _on_params(self, params: list) -> None:
        for p in params:
            if p.name == "base_frame":
                self.base_frame_param = str(p.value)
            elif p.name == "max_age":
                self.max_age = float(p.value)
            elif p.name == "warn_period":
                self.warn_period = self._log.period = float(p.value)
            elif p.name in self.task.choices:
                self.get_logger().info(f"{p.name}: {p.value}")
                self.status.publish("ok", f"{p.name}: {p.value}", {p.name: p.value})

    @property
    def base_frame(self) -> str | None:
        """``base_frame``, else the root link of the last robot_description; None: none yet."""
        return self.base_frame_param or self.description.root()

    # ------------------------------------------------------------------ status
    def _problem(self, kind: str, level: str, message: str) -> None:
        self._last_problem = (level, message)
        if self._log(kind, level, message):
            self.status.publish(level, message, self._status_values())

    def _status_values(self) -> dict:
        return {**self.counts, "task": self.task.name, **self.choices.values(),
                "missing_tags": ",".join(self._missing), "base_frame": self.base_frame or "",
                "tf_backend": self.tf.backend}

    def _publish_status(self) -> None:
        level, message = self._last_problem or ("ok", "every tag's pose known")
        if self.counts["contexts"] == 0 and self._last_problem is None:
            level, message = "warn", "no context yet"
        self.status.publish(level, message, self._status_values())

    # ------------------------------------------------------------------ poses
    def _on_pose(self, name: str, msg: PoseStamped) -> None:
        try:
            geometry_conv.pose_from_msg(msg.pose)
        except Exception as exc:  # a bad pose: skipped, the node goes on
            self.counts["bad_messages"] += 1
            self._problem(f"bad:{name}", "error", f"{self.task.tags[name].pose_topic}: pose ignored: {exc}")
            return
        self._poses[name] = msg
        self._evaluate()

    def _pose(self, name: str, base: str, now: float) -> tuple[np.ndarray | None, str, float | None]:
        """(the tag's pose in ``base`` or None, why not, the pose's stamp in s or None for TF's latest)."""
        tag = self.task.tags[name]
        try:
            if tag.tf is not None:
                return self.tf.lookup(base, tag.tf), "", None
            msg = self._poses.get(name)
            if msg is None:
                return None, f"no message on {tag.pose_topic} yet", None
            t = time_conv.time_from_msg(msg.header.stamp)
            if self.max_age > 0 and now - t > self.max_age:
                return None, f"its pose on {tag.pose_topic} is {now - t:.2f} s old (max_age {self.max_age:g} s)", t
            T = geometry_conv.pose_from_msg(msg.pose)
            frame = msg.header.frame_id or base
            if frame != base:
                T = self.tf.lookup(base, frame, msg.header.stamp) @ T
            return T, "", t
        except frames.TransformError as exc:
            return None, f"not in TF in {base!r}: {exc}", None

    def _evaluate(self) -> None:
        base = self.base_frame
        if base is None:
            self._problem("no_base", "error", f"no base frame: base_frame is empty and no URDF has come on "
                          f"{self.description.sub.topic_name}")
            return
        now = self.get_clock().now().nanoseconds * 1e-9
        poses, why, stamps = {}, {}, []
        for name in self.task.payloads:
            T, reason, t = self._pose(name, base, now)
            if T is None:
                why[name] = reason
            else:
                poses[name] = T
                if t is not None:
                    stamps.append(t)
        self._missing = self.task.missing_tags(poses)
        try:
            names, values = self.task.context(poses, self.choices.values())
        except MissingTags as exc:
            self.counts["missing"] += 1
            reasons = "; ".join(f"{n}: {why[n]}" for n in exc.missing if n in why)
            self._problem("missing", "warn", f"no context: {exc}" + (f" ({reasons})" if reasons else ""))
            return
        # the stamp: the oldest pose message's (a context is as old as its oldest measurement), else now (TF only)
        when = time_conv.time_to_msg(min(stamps)) if stamps else self.get_clock().now().to_msg()
        self.pub_context.publish(context_conv.context_to_msg(values, names, when, base))
        self.counts["contexts"] += 1
        self._last_problem = None


def main(argv: list[str] | None = None) -> int:
    """``context_node`` entry point (:func:`drgmm_ros.node_utils.run`)."""
    return run(ContextNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
