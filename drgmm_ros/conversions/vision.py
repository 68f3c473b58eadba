"""Cameras: ``sensor_msgs`` Image <-> arrays, CameraInfo <-> :class:`drgmm_core.robot.vision.Camera`, and the
detected tags as ``visualization_msgs/MarkerArray`` (RViz). Loads OpenCV (the camera model): only the nodes that see
import it."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import CameraInfo, Image
from visualization_msgs.msg import Marker, MarkerArray

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.vision import Camera

from .geometry import pose_from_msg, pose_to_msg
from .time import duration_to_msg


_CHANNELS = {"mono8": (1, np.uint8), "8UC1": (1, np.uint8), "rgb8": (3, np.uint8), "bgr8": (3, np.uint8),
             "rgba8": (4, np.uint8), "bgra8": (4, np.uint8), "mono16": (1, np.uint16), "16UC1": (1, np.uint16)}


def image_to_msg(img: np.ndarray, encoding: str = "mono8", stamp: Time | None = None,
                 frame_id: str = "") -> Image:
    """A ``sensor_msgs/Image`` of an array in ``encoding``; ``frame_id`` the camera's optical frame (what the
    receiver looks the camera's pose up by in TF; "" = none)."""
    img = np.ascontiguousarray(img)
    ch, dt = _CHANNELS[encoding]
    if img.dtype != dt or (img.ndim == 2 and ch != 1) or (img.ndim == 3 and img.shape[2] != ch):
        raise DrgmmInputError(f"image of shape {img.shape} and dtype {img.dtype} is not {encoding}")
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(img.strides[0])
    msg.data = img.tobytes()
    return msg


def image_from_msg(msg: Image) -> np.ndarray:
    """A grey (H, W) uint8 or a BGR (H, W, 3) uint8 array; 16-bit mono is scaled to 8 bits."""
    if msg.encoding not in _CHANNELS:
        raise DrgmmInputError(f"unsupported image encoding {msg.encoding!r} (supported: {', '.join(_CHANNELS)})")
    ch, dt = _CHANNELS[msg.encoding]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    item = np.dtype(dt).itemsize
    if h == 0 or w == 0:
        raise DrgmmInputError("empty image")
    if step < w * ch * item or len(msg.data) < step * h:
        raise DrgmmInputError(f"image data too short: {len(msg.data)} bytes for {h} rows of step {step}")
    buf = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, (bytes, bytearray)) else msg.data,
                        dtype=np.uint8, count=step * h).reshape(h, step)
    arr = buf[:, : w * ch * item].copy().view(np.dtype(dt).newbyteorder(">" if msg.is_bigendian else "<"))
    arr = arr.reshape(h, w, ch) if ch > 1 else arr.reshape(h, w)
    if dt == np.uint16:
        arr = (arr >> 8).astype(np.uint8)
    if msg.encoding in ("rgb8", "rgba8"):
        arr = arr[:, :, [2, 1, 0]]
    elif msg.encoding == "bgra8":
        arr = arr[:, :, :3]
    return np.ascontiguousarray(arr)


def camera_info_to_msg(camera: Camera, stamp: Time | None = None, frame_id: str = "") -> CameraInfo:
    """The CameraInfo of ``camera``: its K, distortion model and D, R = I, P = [K | 0] (a monocular camera);
    ``frame_id`` as :func:`image_to_msg`'s."""
    msg = CameraInfo()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(camera.width), int(camera.height)
    msg.distortion_model = camera.model
    msg.d = np.asarray(camera.dist, float).reshape(-1).tolist()
    msg.k = np.asarray(camera.K, float).reshape(-1).tolist()
    P = np.zeros((3, 4))
    P[:, :3] = camera.K
    msg.p = P.reshape(-1).tolist()
    msg.r = np.eye(3).reshape(-1).tolist()
    return msg


def camera_from_msg(msg: CameraInfo, T_table_cam: np.ndarray, rectified: bool = False) -> Camera:
    """The camera of a CameraInfo (:meth:`Camera.from_info`: its model checked; ``rectified``: the camera of P,
    for ``image_rect`` topics); a DrgmmInputError says what is wrong or unsupported."""
    return Camera.from_info(msg.width, msg.height, msg.distortion_model, list(msg.d), list(msg.k), list(msg.p),
                            T_table_cam, rectified=rectified)


def tag_markers_to_msg(tags: Sequence[tuple[str, np.ndarray, float]], frame_id: str = "",
                       stamp: Time | None = None, lifetime: float = 0.5) -> MarkerArray:
    """One thin white CUBE (namespace = payload, the tag's pose and side) and one TEXT_VIEW_FACING label
    (namespace ``<payload>/label``) per tag; ``tags`` = (payload, T_frame_tag (4 x 4), side in m). The markers
    expire after ``lifetime`` seconds, so a tag that is no longer seen disappears from RViz."""
    arr = MarkerArray()
    for i, (payload, T, side) in enumerate(tags):
        T = np.asarray(T, float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not side > 0:
            raise DrgmmInputError(f"tag marker {payload!r}: needs a finite 4 x 4 pose and a positive side")
        cube = Marker(ns=str(payload), id=i, type=Marker.CUBE, action=Marker.ADD, pose=pose_to_msg(T))
        cube.scale.x = cube.scale.y = float(side)
        cube.scale.z = 0.002
        cube.color.r = cube.color.g = cube.color.b = cube.color.a = 1.0
        label = Marker(ns=f"{payload}/label", id=i, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD, text=str(payload))
        label.pose.position.x, label.pose.position.y, label.pose.position.z = (float(v) for v in T[:3, 3])
        label.pose.position.z += 0.05
        label.pose.orientation.w = 1.0
        label.scale.z = 0.03
        label.color.r, label.color.g, label.color.b, label.color.a = 1.0, 1.0, 0.2, 1.0
        for m in (cube, label):
            m.header.frame_id = frame_id
            if stamp is not None:
                m.header.stamp = stamp
            m.lifetime = duration_to_msg(lifetime)
        arr.markers += [cube, label]
    return arr


def tag_markers_from_msg(msg: MarkerArray) -> list[tuple[str, np.ndarray, float]]:
    """(payload, pose (4 x 4), side) of every tag CUBE of a :func:`tag_markers_to_msg` array (labels skipped)."""
    out = []
    for m in msg.markers:
        if m.type != Marker.CUBE or m.action != Marker.ADD:
            continue
        T = pose_from_msg(m.pose)
        if not np.all(np.isfinite(T)) or not m.scale.x > 0:
            raise DrgmmInputError(f"tag marker {m.ns!r}: non-finite pose or non-positive side")
        out.append((m.ns, T, float(m.scale.x)))
    return out
