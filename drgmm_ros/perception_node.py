"""perception_node: QR tags in the camera image -> the context of a task file (``task``: feeding by default).

A thin ROS shell on :class:`drgmm_core.robot.vision.TagDetector` and :mod:`drgmm_core.tasks.task_file`: each
tag's pose from the image and camera_info, mapped to the robot's base frame with the camera's pose from TF.

Topics, services, actions, parameters: ``docs/nodes.md``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from visualization_msgs.msg import MarkerArray

from drgmm_core.errors import DrgmmInputError, error_line
from drgmm_core.robot import frames, vision
from drgmm_core.settings import Setting, SettingsTable
from drgmm_core.tasks.task_file import Task, load_task

from .conversions import (context as context_conv, geometry as geometry_conv, interfaces as interfaces_conv,
                          time as time_conv, vision as vision_conv)
from .node_utils import (ROBOT_DESCRIPTION_TIMEOUT, StatusPublisher, ThrottledLog, choices_guard, declare_table,
                         default_urdf_path, run, sensor_qos, table_changes)
from .robot_description import DescriptionWatcher, RobotSource
from .task_choices import TaskChoices
from .tf import Broadcaster, TfBuffer

NODE_NAME = "perception_node"
#: where the camera pose of a frame came from
POSE_SOURCES = ("tf", "parameter", "none")


def parse_T_table_cam(values: Any) -> np.ndarray | None:
    """The 4 x 4 camera pose from 16 row-major numbers, None for none (empty); DrgmmInputError unless it is a
    rigid transform."""
    if values is None:
        return None
    try:
        v = np.asarray(list(values), float)
    except (TypeError, ValueError):
        raise DrgmmInputError("T_table_cam must be empty or 16 numbers (4 x 4 row major)") from None
    if v.size == 0:
        return None
    if v.shape != (16,) or not np.all(np.isfinite(v)):
        raise DrgmmInputError(f"T_table_cam must be 16 finite numbers (4 x 4 row major) or empty, got {len(v)} "
                              "values")
    T = v.reshape(4, 4)
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6):
        raise DrgmmInputError(f"T_table_cam: last row must be 0 0 0 1, got {T[3].tolist()}")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise DrgmmInputError("T_table_cam: the 3 x 3 block is not a rotation (orthonormal, det +1)")
    return T


def tag_sizes(task: Task, tag_size: float) -> dict[str, float]:
    """Payload -> printed size of the task's tags: ``tag_size`` for all when > 0, else the task file's (each tag
    must have one)."""
    if tag_size > 0:
        return {p: float(tag_size) for p in task.of_kind("qr")}
    unsized = [p for p in task.of_kind("qr") if task.tags[p].size is None]
    if unsized:
        raise DrgmmInputError(f"tag_size is 0 (the task file's sizes) but task {task.name} gives no size for "
                              f"{', '.join(unsized)}")
    return task.tag_sizes(0.0)


def _T_table_cam_values(values: Any) -> list:
    """T_table_cam as given (None, an empty list in a params file: none), once :func:`parse_T_table_cam` accepts
    it (the table's check of it)."""
    return [] if parse_T_table_cam(values) is None else list(values)


#: perception_node's parameters (a task's choices come on top, from its task file: :class:`~drgmm_ros.task_choices.
#: TaskChoices`)
PARAMETERS = SettingsTable(NODE_NAME, [
    Setting("task", str, "feeding", "The task whose context is published on drgmm/context: a shipped task's name "
            "(feeding, peg) or a task file's path (docs/tasks.md: its tags and their printed sizes, the context "
            "entries, the choices).", read_only=True),
    Setting("tag_size", float, 0.0, "Printed side of every QR code without its quiet zone (the white border); 0 = "
            "each tag's size in the task file.", range=(0.0, 1.0), unit="m"),
    Setting("T_table_cam", float, (), "Fallback camera pose, used only when TF has no transform from the image's "
            "header.frame_id to the base frame: empty (none), or the pose of the image's frame in the base frame, "
            "the 4 x 4 homogeneous matrix as 16 numbers row major, mapping camera coordinates (OpenCV: x right, y "
            "down, z forward) to the base frame; rigid (orthonormal rotation, det +1, last row 0 0 0 1). A "
            "calibrated camera is better given to TF (a static_transform_publisher of its camera_link).",
            array=True, dynamic_typing=True, convert=_T_table_cam_values),
    Setting("full_search_every", int, 30, "A full-frame search every N frames even when every tag is tracked "
            "(catches moved or swapped tags); 0 = never.", range=(0, 100000)),
    Setting("warn_period", float, 2.0, "Minimum seconds between two warnings of the same kind (missing tags, bad "
            "messages).", range=(0.0, 3600.0), unit="s"),
    Setting("status_period", float, 1.0, "Seconds between two status messages on /diagnostics.",
            range=(0.05, 3600.0), unit="s", read_only=True),
    Setting("base_frame", str, "", "The robot's base frame: frame_id of the contexts, detections and markers, and "
            "the frame the camera's pose is looked up in; empty = the root link of the URDF on robot_description "
            "(latched, as robot_state_publisher publishes it)."),
    Setting("robot_description_timeout", float, ROBOT_DESCRIPTION_TIMEOUT, "Seconds from start to wait for the "
            "latched robot_description topic when base_frame is empty; then the base frame is the root link of the "
            "Panda of example-robot-data (panda_link0, a warning) until a URDF comes.", range=(0.0, 3600.0),
            unit="s", read_only=True),
    Setting("publish_tag_frames", bool, True, "Publish each tag seen as a TF frame tag_frame_prefix + payload "
            "(child of the image's frame, on /tf at the image's stamp)."),
    Setting("tag_frame_prefix", str, "tag_", "Prefix of the tags' TF frames (tag_ -> tag_soup_plate)."),
    Setting("stale_after", float, 5.0, "Seconds without an image after which the status turns STALE (the contexts "
            "it reported are out of date).", range=(0.05, 3600.0), unit="s"),
    Setting("rectified", bool, False, "The images are rectified (an image_rect topic): camera_info's projection "
            "matrix P is the camera, no distortion; false: K, D and distortion_model (plumb_bob, "
            "rational_polynomial or equidistant; another model is an error status).", read_only=True),
])


class PerceptionNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        interfaces_conv.require_interfaces()
        values = declare_table(self, PARAMETERS)
        self.task = load_task(values["task"])
        not_qr = [f"{n} ({self.task.tags[n].kind})" for n in self.task.of_kind("tf", "pose_topic")]
        if not_qr:
            raise DrgmmInputError(f"task {self.task.name}: tag(s) {', '.join(not_qr)} are no QR codes (context_node "
                                  "reads TF frames and pose topics)")
        self.tag_size = values["tag_size"]
        self.T_table_cam = parse_T_table_cam(values["T_table_cam"])
        full_every = values["full_search_every"]
        self.warn_period, self.status_period = values["warn_period"], values["status_period"]
        self.base_frame_param = values["base_frame"]
        self.publish_tag_frames, self.tag_frame_prefix = values["publish_tag_frames"], values["tag_frame_prefix"]
        self.stale_after, self.rectified = values["stale_after"], values["rectified"]
        # the task's discrete choices (feeding: food), each a parameter, set by its topic too
        self.choices = TaskChoices(self, self.task, lambda kind, text: self._problem(kind, "warn", text,
                                                                                     throttle=False))
        choices_guard(self, self.choices.allowed, extra=self._check_params)
        self.add_post_set_parameters_callback(self._on_params)

        self.detector = vision.TagDetector(self.task.of_kind("qr"), tag_sizes(self.task, self.tag_size),
                                           full_search_every=int(full_every))
        self.camera: vision.Camera | None = None
        self._camera_info_key: tuple | None = None
        self._log = ThrottledLog(self.get_logger(), self.warn_period)
        self._logged_unknown: set[str] = set()
        self.counts = {"frames": 0, "contexts": 0, "missing": 0, "bad_messages": 0}
        self._last_problem: tuple[str, str] | None = None  # (level, message) of the last frame
        self._missing: list[str] = []
        self._proc_s: list[float] = []
        self._last_image: float | None = None  # monotonic time of the last image message
        self.camera_frame = ""  # header.frame_id of the last image
        self.pose_source = "none"  # where the last frame's camera pose came from (POSE_SOURCES)
        self.tf = TfBuffer(self)
        self.tf_out = Broadcaster(self)
        timeout = values["robot_description_timeout"]
        self._default_root: str | None = None  # the Panda's root link, read once the timeout passed
        self.description = DescriptionWatcher(self, float(timeout), on_description=self._on_description)

        self.pub_context = self.create_publisher(context_conv.Context, "drgmm/context", 10)
        self.pub_dets = self.create_publisher(PoseArray, "~/detections", 10)
        self.pub_markers = self.create_publisher(MarkerArray, "~/markers", 10)
        self.status = StatusPublisher(self)
        self.image_topic = self.create_subscription(Image, "camera/image_raw", self._on_image,
                                                    sensor_qos()).topic_name
        self.info_topic = self.create_subscription(CameraInfo, "camera/camera_info", self._on_camera_info,
                                                   sensor_qos()).topic_name
        self.create_timer(float(self.status_period), self._publish_status)
        self.get_logger().info(f"waiting for {self.image_topic} and {self.info_topic}; task {self.task.name} "
                               f"({self.task.source}): context {', '.join(self.task.context_names)}, tags "
                               + ", ".join(f"{p} {m:g} m" for p, m in tag_sizes(self.task, self.tag_size).items())
                               + "".join(f", {c} {v}" for c, v in self.choices.values().items()) + ", base frame "
                               f"{self.base_frame_param or 'the root link of ' + self.description.sub.topic_name}"
                               f", TF by {self.tf.backend}")

    # ------------------------------------------------------------------ parameters
    def _check_params(self, params: list) -> SetParametersResult | None:
        try:
            table_changes(PARAMETERS, {n: self.get_parameter(n).value for n in PARAMETERS.names}, params)
        except DrgmmInputError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for p in params:
            try:
                if p.name == "tag_size":
                    tag_sizes(self.task, float(p.value))
            except (DrgmmInputError, TypeError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return None

    def _on_params(self, params: list) -> None:
        for p in params:
            if p.name == "T_table_cam":
                self.T_table_cam = parse_T_table_cam(p.value)
            elif p.name == "tag_size":
                self.tag_size = float(p.value)
                self.detector.tag_size = tag_sizes(self.task, self.tag_size)
            elif p.name == "full_search_every":
                self.detector.full_search_every = int(p.value)
            elif p.name == "warn_period":
                self.warn_period = self._log.period = float(p.value)
            elif p.name == "base_frame":
                self.base_frame_param = str(p.value)
            elif p.name == "publish_tag_frames":
                self.publish_tag_frames = bool(p.value)
            elif p.name == "tag_frame_prefix":
                self.tag_frame_prefix = str(p.value)
            elif p.name == "stale_after":
                self.stale_after = float(p.value)
            elif p.name in self.task.choices:
                self.get_logger().info(f"{p.name}: {p.value}")
                self.status.publish("ok", f"{p.name}: {p.value}", {p.name: p.value})

    def _on_description(self, xml: str) -> None:
        root = self.description.root()
        if root is None:
            self._problem("description", "warn", f"{self.description.sub.topic_name}: a URDF without one root link; "
                          "no base frame from it", throttle=False)
        elif not self.base_frame_param:
            self.get_logger().info(f"base frame: {root} (the root link of {self.description.sub.topic_name})")

    @property
    def base_frame(self) -> str | None:
        """``base_frame``, else the root link of the last robot_description, else (robot_description_timeout
        passed) the Panda's root link; None: none yet."""
        return self._base_frame()[0]

    def _base_frame(self) -> tuple[str | None, str]:
        """(the base frame, where it came from: parameter, topic, panda_default or "")."""
        if self.base_frame_param:
            return self.base_frame_param, "parameter"
        root = self.description.root()
        if root is not None:
            return root, "topic"
        if not self.description.expired:
            return None, ""
        if self._default_root is None:
            try:
                self._default_root = RobotSource("panda_default", path=default_urdf_path()).summary().root or ""
            except DrgmmInputError as exc:
                self._default_root = ""
                self.get_logger().error(f"no base frame: {exc}")
            if self._default_root:
                self.get_logger().warning(
                    f"no URDF on {self.description.sub.topic_name} within {self.description.timeout:g} s and "
                    f"base_frame is empty: base frame {self._default_root}, the root link of the Panda of "
                    "example-robot-data")
        return (self._default_root or None), ("panda_default" if self._default_root else "")

    # ------------------------------------------------------------------ logging and status
    def _problem(self, kind: str, level: str, message: str, throttle: bool = True) -> None:
        """Log a problem (at most every warn_period per kind) and publish a status right away when logged."""
        if self._log(kind, level, message, period=None if throttle else 0.0):
            self.status.publish(level, message, self._status_values())

    def _status_values(self) -> dict:
        proc = np.asarray(self._proc_s[-100:])
        return {**self.counts, "task": self.task.name, **self.choices.values(),
                "missing_tags": ",".join(self._missing),
                "unknown_payloads": ",".join(sorted(self._logged_unknown)),
                "camera_info": self.camera is not None,
                "base_frame": self.base_frame or "", "base_frame_source": self._base_frame()[1],
                "camera_frame": self.camera_frame,
                "camera_pose": self.pose_source, "tf_backend": self.tf.backend,
                "processing_ms_p50": f"{1e3 * np.median(proc):.1f}" if proc.size else "",
                "max_fps": f"{1.0 / np.median(proc):.0f}" if proc.size else ""}

    def _publish_status(self) -> None:
        if self.camera is None:
            level, message = "error", f"no camera_info received yet on {self.info_topic}"
        elif self._last_image is not None and time.monotonic() - self._last_image > self.stale_after:
            level, message = "stale", (f"no image on {self.image_topic} for "
                                       f"{time.monotonic() - self._last_image:.1f} s")
        elif self._last_problem is not None:
            level, message = self._last_problem
        elif self.counts["frames"] == 0:
            level, message = "warn", f"no image received yet on {self.image_topic}"
        else:
            level, message = "ok", "all tags seen"
        self.status.publish(level, message, self._status_values())

    # ------------------------------------------------------------------ messages
    def _on_camera_info(self, msg: CameraInfo) -> None:
        try:
            key = (msg.width, msg.height, msg.distortion_model, tuple(msg.k), tuple(msg.d), tuple(msg.p))
            if key == self._camera_info_key:
                return
            cam = vision_conv.camera_from_msg(msg, np.eye(4), rectified=self.rectified)
        except Exception as exc:
            self.counts["bad_messages"] += 1
            self._last_problem = ("error", f"camera_info ignored: {exc}")
            self._problem("camera_info", "error", f"camera_info ignored: {exc}")
            return
        self.camera, self._camera_info_key = cam, key
        self.detector.reset()
        self.get_logger().info(f"camera_info: {cam.width}x{cam.height}, fx {cam.K[0, 0]:.1f}")

    def _on_image(self, msg: Image) -> None:
        t0 = time.perf_counter()
        self._last_image = time.monotonic()
        try:
            if self.camera is None:
                self.counts["bad_messages"] += 1
                self._problem("no_camera_info", "error", "image skipped: no camera_info received yet on "
                              f"{self.info_topic}")
                return
            img = vision_conv.image_from_msg(msg)
            if (img.shape[1], img.shape[0]) != (self.camera.width, self.camera.height):
                raise DrgmmInputError(f"image is {img.shape[1]}x{img.shape[0]} but camera_info says "
                                      f"{self.camera.width}x{self.camera.height}")
        except Exception as exc:
            self.counts["bad_messages"] += 1
            text = f"image skipped: {exc}"
            self._last_problem = ("error", text)
            self._problem(f"image:{type(exc).__name__}:{str(exc)[:40]}", "error", text)
            return
        try:
            self._process(img, msg)
        except Exception as exc:  # a detector failure on a strange image: skip the frame, keep running
            self.counts["bad_messages"] += 1
            text = f"image skipped: {error_line(exc)}"
            self._last_problem = ("error", text)
            self._problem(f"process:{type(exc).__name__}", "error", text)
        finally:
            self._proc_s = self._proc_s[-200:] + [time.perf_counter() - t0]

    def _camera_pose(self, msg: Image) -> tuple[np.ndarray | None, str, str]:
        """The camera's pose in the base frame at the image's stamp: (pose or None, its source, why there is none)."""
        base, frame = self.base_frame, msg.header.frame_id
        if base is None:
            return None, "none", (f"no base frame: base_frame is empty and no URDF has come on "
                                  f"{self.description.sub.topic_name} (robot_description_timeout "
                                  f"{self.description.timeout:g} s)")
        if frame:
            try:
                return self.tf.lookup(base, frame, msg.header.stamp), "tf", ""
            except frames.TransformError as exc:
                why = (f"no transform from {frame!r} (the image's frame) to {base!r} at "
                       f"{time_conv.time_from_msg(msg.header.stamp):.3f} s in TF: {exc}")
        else:
            why = "the image has no header.frame_id to look its camera pose up in TF"
        if self.T_table_cam is not None:
            return self.T_table_cam, "parameter", ""
        return None, "none", why + "; and T_table_cam (the fallback) is empty"

    def _process(self, img: np.ndarray, msg: Image) -> None:
        camera = self.camera
        T_base_cam, source, why = self._camera_pose(msg)
        if source != self.pose_source and source != "none":
            self.get_logger().info(f"camera pose of {msg.header.frame_id!r} in {self.base_frame!r}: "
                                   + ("from TF" if source == "tf" else "the T_table_cam parameter (not in TF)"))
        self.camera_frame, self.pose_source = msg.header.frame_id, source
        camera.T_table_cam = np.eye(4) if T_base_cam is None else T_base_cam
        dets = self.detector.detect(img, camera)
        self.counts["frames"] += 1
        for payload in sorted(self.detector.unknown_payloads - self._logged_unknown):
            self._logged_unknown.add(payload)
            self.get_logger().warning(f"ignoring a QR code with the unknown payload {payload!r} "
                                      f"(known: {', '.join(self.task.payloads)})")
        seen = [t for t in self.task.payloads if t in dets]
        stamp = msg.header.stamp
        if self.publish_tag_frames and msg.header.frame_id:
            self.tf_out.send([geometry_conv.transform_to_msg(dets[t].T_cam_tag, msg.header.frame_id,
                                                             self.tag_frame_prefix + t, stamp) for t in seen])
        out_frame = msg.header.frame_id if T_base_cam is None else self.base_frame
        self.pub_dets.publish(geometry_conv.poses_to_msg([dets[t].T_table_tag for t in seen], out_frame, stamp))
        self.pub_markers.publish(vision_conv.tag_markers_to_msg(
            [(t, dets[t].T_table_tag, self.detector.size_of(t)) for t in seen], out_frame, stamp))
        poses = {t: dets[t].T_table_tag for t in seen}
        self._missing = self.task.missing_tags(poses)
        if T_base_cam is None:
            text = f"no context: {why}"
            self._last_problem = ("error", text)
            self._problem("no_pose", "error", text)
            return
        if self._missing:
            self.counts["missing"] += 1
            text = f"no context: tag(s) {', '.join(self._missing)} not seen"
            self._last_problem = ("warn", text)
            self._problem("missing", "warn", text)
            return
        names, ctx = self.task.context(poses, self.choices.values())
        if not np.all(np.isfinite(ctx)):  # pragma: no cover - finite poses give finite quantities
            return
        self.pub_context.publish(context_conv.context_to_msg(ctx, names, stamp, self.base_frame))
        self.counts["contexts"] += 1
        self._last_problem = None


def main(argv: list[str] | None = None) -> int:
    """``perception_node`` entry point: one BLAS thread, DDS as given (:func:`drgmm_ros.node_utils.run`)."""
    return run(PerceptionNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
