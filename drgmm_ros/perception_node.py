"""perception_node: QR tags in the camera image -> the feeding context.

Subscribes ``camera/image_raw`` (``sensor_msgs/Image``, sensor-data QoS; mono8, bgr8, rgb8, bgra8, rgba8, 8UC1,
mono16, 16UC1) and ``camera/camera_info`` (sensor-data QoS: compatible with reliable and best-effort cameras),
finds the tags ``soup_plate``, ``apple_plate`` and ``head`` with :class:`drgmm_core.robot.vision.TagDetector` (any
standard printed QR code, decoded by zxing-cpp in the whole frame, then in a region of interest around each tag's
last place; corners refined to sub-pixel from the finder patterns), estimates each tag's pose with solvePnP
(camera_info's K, D and ``distortion_model`` — plumb_bob, rational_polynomial, equidistant — or, with ``rectified``,
its P; ``tag_size``), maps it to the table frame with ``T_table_cam`` and publishes, for every frame in which all
three tags are seen:

* ``drgmm/context`` (``drgmm_interfaces/Context``, reliable keep-last 10): values [soup_x, soup_y, apple_x, apple_y,
  head_x, head_y, choice] named ``drgmm_core.tasks.feeding.CONTEXT_NAMES`` (head = the mouth: the head tag's pose
  moved by ``head_offset``; choice 1 = soup, 2 = apple, from ``food``); header stamp = the image's (so that a
  policy can tell a stale context from a fresh one), frame_id = ``table_frame`` (the robot base frame);

and for every frame (the tags seen, possibly none):

* ``~/detections`` (``geometry_msgs/PoseArray``, frame ``table_frame``, the image's stamp): the poses of the
  tags seen, in the order soup_plate, apple_plate, head (missing ones skipped; the markers name them);
* ``~/markers`` (``visualization_msgs/MarkerArray``): a square and a label per tag seen (0.5 s lifetime).

``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``) every ``status_period`` s: ok / warn (tags missing) / error
(no camera_info yet, bad messages) / stale (no image for ``stale_after`` s), with counters. A missing tag gives no
context, a warning at most every ``warn_period`` s and a warn status. A QR code with another payload is ignored and
logged once. A bad message (unsupported encoding, empty image, truncated data, an image that does not match
camera_info, invalid camera_info or an unsupported distortion model, an image before any camera_info) is skipped with
one log line (throttled per kind) and an error status; the node goes on.

The food: parameter ``food`` (soup|apple, settable at run time: ``ros2 param set /perception_node food apple``;
anything else is rejected) and topic ``drgmm/food`` (``std_msgs/String``: a bad value is logged and ignored).

``T_table_cam``: the camera pose in the table (robot base) frame, 16 floats of the 4 x 4 homogeneous matrix, row
major (it maps camera coordinates, OpenCV convention x right / y down / z forward, to the table frame). It must
be a rigid transform (orthonormal rotation, det +1, last row 0 0 0 1); write floats in YAML (1.0, not 1). The
default is the simulated camera's pose (``drgmm_core.tasks.feeding.tags.feeding_camera``).

Names: the topics are relative (``camera/image_raw`` is ``/arm1/camera/image_raw`` under ``__ns:=/arm1``),
``~/detections`` and ``~/markers`` the node's own; the status goes to the global ``/diagnostics``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot import vision
from drgmm_core.tasks.feeding import CONTEXT_NAMES, FOOD_CODES
from drgmm_core.tasks.feeding import tags as feeding_tags

from . import conversions as conv
from .node_utils import StatusPublisher, ThrottledLog, choices_guard, declare, run, sensor_qos

NODE_NAME = "perception_node"
FOOD_CHOICES = tuple(FOOD_CODES)


def default_T_table_cam() -> list[float]:
    return [float(v) for v in feeding_tags.feeding_camera().T_table_cam.reshape(-1)]


def parse_T_table_cam(values: Any) -> np.ndarray:
    """The 4 x 4 camera pose from 16 row-major floats; DrgmmInputError unless it is a rigid transform."""
    v = np.asarray(list(values), float)
    if v.shape != (16,) or not np.all(np.isfinite(v)):
        raise DrgmmInputError(f"T_table_cam must be 16 finite numbers (4 x 4 row major), got {len(v)} values")
    T = v.reshape(4, 4)
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6):
        raise DrgmmInputError(f"T_table_cam: last row must be 0 0 0 1, got {T[3].tolist()}")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise DrgmmInputError("T_table_cam: the 3 x 3 block is not a rotation (orthonormal, det +1)")
    return T


def parse_head_offset(values: Any) -> np.ndarray:
    v = np.asarray(list(values), float)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) > 1.0:
        raise DrgmmInputError(f"head_offset must be 3 finite numbers (m, |offset| <= 1), got {list(values)}")
    return v


class PerceptionNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        conv.require_interfaces()
        self.tag_size = declare(self, "tag_size", float(feeding_tags.SIM_TAG_SIZE),
                                "Printed side of each QR code without its quiet zone (m).", lo=0.005, hi=1.0)
        self.T_table_cam = parse_T_table_cam(declare(
            self, "T_table_cam", default_T_table_cam(),
            "Camera pose in the table (robot base) frame: 4 x 4 homogeneous matrix, 16 floats row major, "
            "mapping camera coordinates (OpenCV: x right, y down, z forward) to the table frame."))
        self.head_offset = parse_head_offset(declare(
            self, "head_offset", [float(v) for v in feeding_tags.HEAD_OFFSET],
            "Mouth position relative to the head tag, in the tag frame (x right, y up along the printed code, "
            "z out of its face), m."))
        declare(self, "food", "soup", "Food to bring (the context's choice: soup = 1, apple = 2); also set by "
                "drgmm/food.", choices=FOOD_CHOICES)
        full_every = declare(self, "full_search_every", 30, "A full-frame search every N frames even when every "
                             "tag is tracked (catches moved or swapped tags; 0: never).", lo=0, hi=100000)
        self.warn_period = declare(self, "warn_period", 2.0, "Minimum seconds between two warnings of the same "
                                   "kind (missing tags, bad messages).", lo=0.0, hi=3600.0)
        self.status_period = declare(self, "status_period", 1.0, "Seconds between two status messages on "
                                     "/diagnostics.", lo=0.05, hi=3600.0, read_only=True)
        self.table_frame = declare(self, "table_frame", "table", "frame_id of the contexts, detections and "
                                   "markers (the table = robot base frame).")
        self.stale_after = declare(self, "stale_after", 5.0, "Seconds without an image after which the status "
                                   "turns STALE (the contexts it reported are out of date).", lo=0.05, hi=3600.0)
        self.rectified = declare(self, "rectified", False, "The images are rectified (an image_rect topic): use "
                                 "camera_info's projection matrix P and no distortion; false: K, D and "
                                 "distortion_model (plumb_bob, rational_polynomial, equidistant).", read_only=True)
        choices_guard(self, {"food": FOOD_CHOICES}, extra=self._check_params)
        self.add_post_set_parameters_callback(self._on_params)

        self.detector = feeding_tags.feeding_detector(self.tag_size, full_search_every=int(full_every))
        self.camera: vision.Camera | None = None
        self._camera_info_key: tuple | None = None
        self._log = ThrottledLog(self.get_logger(), self.warn_period)
        self._logged_unknown: set[str] = set()
        self.counts = {"frames": 0, "contexts": 0, "missing": 0, "bad_messages": 0}
        self._last_problem: tuple[str, str] | None = None  # (level, message) of the last frame
        self._missing: list[str] = []
        self._proc_s: list[float] = []
        self._last_image: float | None = None  # monotonic time of the last image message

        self.pub_context = self.create_publisher(conv.Context, "drgmm/context", 10)
        self.pub_dets = self.create_publisher(PoseArray, "~/detections", 10)
        self.pub_markers = self.create_publisher(MarkerArray, "~/markers", 10)
        self.status = StatusPublisher(self)
        self.image_topic = self.create_subscription(Image, "camera/image_raw", self._on_image,
                                                    sensor_qos()).topic_name
        self.info_topic = self.create_subscription(CameraInfo, "camera/camera_info", self._on_camera_info,
                                                   sensor_qos()).topic_name
        self.create_subscription(String, "drgmm/food", self._on_food, 10)
        self.create_timer(float(self.status_period), self._publish_status)
        self.get_logger().info(f"waiting for {self.image_topic} and {self.info_topic}; tag size "
                               f"{self.tag_size:g} m, food {self.food}")

    # ------------------------------------------------------------------ parameters
    @property
    def food(self) -> str:
        return self.get_parameter("food").value

    def _check_params(self, params: list) -> SetParametersResult | None:
        for p in params:
            try:
                if p.name == "T_table_cam":
                    parse_T_table_cam(p.value)
                elif p.name == "head_offset":
                    parse_head_offset(p.value)
            except (DrgmmInputError, TypeError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return None

    def _on_params(self, params: list) -> None:
        for p in params:
            if p.name == "T_table_cam":
                self.T_table_cam = parse_T_table_cam(p.value)
                if self.camera is not None:
                    self.camera.T_table_cam = self.T_table_cam
            elif p.name == "head_offset":
                self.head_offset = parse_head_offset(p.value)
            elif p.name == "tag_size":
                self.tag_size = float(p.value)
                self.detector.tag_size = self.tag_size
            elif p.name == "full_search_every":
                self.detector.full_search_every = int(p.value)
            elif p.name == "warn_period":
                self.warn_period = self._log.period = float(p.value)
            elif p.name == "table_frame":
                self.table_frame = str(p.value)
            elif p.name == "stale_after":
                self.stale_after = float(p.value)
            elif p.name == "food":
                self.get_logger().info(f"food: {p.value}")
                self.status.publish("ok", f"food: {p.value}", {"food": p.value})

    def _on_food(self, msg: String) -> None:
        food = conv.string_from_msg(msg).strip()
        if food == self.food:
            return
        result = self.set_parameters([Parameter("food", value=food)])[0]
        if not result.successful:
            self._problem("food", "warn", f"drgmm/food: {food!r} ignored: {result.reason}", throttle=False)

    # ------------------------------------------------------------------ logging and status
    def _problem(self, kind: str, level: str, message: str, throttle: bool = True) -> None:
        """Log a problem (at most every warn_period per kind) and publish a status right away when logged."""
        if self._log(kind, level, message, period=None if throttle else 0.0):
            self.status.publish(level, message, self._status_values())

    def _status_values(self) -> dict:
        proc = np.asarray(self._proc_s[-100:])
        return {**self.counts, "food": self.food, "missing_tags": ",".join(self._missing),
                "unknown_payloads": ",".join(sorted(self._logged_unknown)),
                "camera_info": self.camera is not None,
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
            cam = conv.camera_from_msg(msg, self.T_table_cam, rectified=self.rectified)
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
            img = conv.image_from_msg(msg)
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
            text = f"image skipped: {type(exc).__name__}: {exc}"
            self._last_problem = ("error", text)
            self._problem(f"process:{type(exc).__name__}", "error", text)
        finally:
            self._proc_s = self._proc_s[-200:] + [time.perf_counter() - t0]

    def _process(self, img: np.ndarray, msg: Image) -> None:
        camera = self.camera
        dets = self.detector.detect(img, camera)
        self.counts["frames"] += 1
        for payload in sorted(self.detector.unknown_payloads - self._logged_unknown):
            self._logged_unknown.add(payload)
            self.get_logger().warning(f"ignoring a QR code with the unknown payload {payload!r} "
                                      f"(known: {', '.join(feeding_tags.TAGS)})")
        seen = [t for t in feeding_tags.TAGS if t in dets]
        stamp = msg.header.stamp
        self.pub_dets.publish(conv.poses_to_msg([dets[t].T_table_tag for t in seen], self.table_frame, stamp))
        self.pub_markers.publish(conv.tag_markers_to_msg(
            [(t, dets[t].T_table_tag, self.detector.size_of(t)) for t in seen], self.table_frame, stamp))
        self._missing = [t for t in feeding_tags.TAGS if t not in dets]
        if self._missing:
            self.counts["missing"] += 1
            text = f"no context: tag(s) {', '.join(self._missing)} not seen"
            self._last_problem = ("warn", text)
            self._problem("missing", "warn", text)
            return
        ctx = feeding_tags.context_from_detections(dets, self.food, self.head_offset)
        if ctx is None or not np.all(np.isfinite(ctx)):  # pragma: no cover - all tags are there
            return
        self.pub_context.publish(conv.context_to_msg(ctx, CONTEXT_NAMES, stamp, self.table_frame))
        self.counts["contexts"] += 1
        self._last_problem = None


def main(argv: list[str] | None = None) -> int:
    """``perception_node`` entry point: one BLAS thread, DDS as given (:func:`drgmm_ros.node_utils.run`)."""
    return run(PerceptionNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
