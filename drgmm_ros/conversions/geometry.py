"""Poses and frames: ``geometry_msgs`` Pose / PoseArray / TransformStamped <-> 4 x 4 poses, ``tf2_msgs/TFMessage``,
and ``nav_msgs/Path`` of a planned tool path or of a taught demonstration's pose vectors (what RViz draws)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion, TransformStamped

from drgmm_core.errors import DrgmmInputError

from .time import stamp_to_ns, time_from_msg, time_to_msg

try:  # tf2_msgs: the Jazzy package on a full install, the venv's build of it otherwise (`make venv`)
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - only TF needs it
    TFMessage = None


TF2_MSGS_MISSING = "tf2_msgs is not installed: run `make venv` (or install ros-jazzy-tf2-msgs)"


def _rot_to_quat(R: np.ndarray) -> Quaternion:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def pose_to_msg(T: np.ndarray) -> Pose:
    return Pose(position=Point(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
                orientation=_rot_to_quat(T[:3, :3]))


def pose_from_msg(msg: Pose) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    q = msg.orientation
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = [msg.position.x, msg.position.y, msg.position.z]
    return T


def poses_to_msg(transforms: Sequence[np.ndarray], frame_id: str = "",
                 stamp: Time | None = None) -> PoseArray:
    """A ``geometry_msgs/PoseArray`` of 4 x 4 poses in ``frame_id`` (the robot's base frame)."""
    msg = PoseArray()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.poses = [pose_to_msg(T) for T in transforms]
    return msg


def poses_from_msg(msg: PoseArray) -> list[np.ndarray]:
    return [pose_from_msg(p) for p in msg.poses]


def transform_to_msg(T: np.ndarray, parent: str, child: str, stamp: Time | None = None) -> TransformStamped:
    """The ``TransformStamped`` giving the pose ``T`` (4 x 4) of ``child`` in ``parent``."""
    from drgmm_core.robot.frames import tq_from_matrix

    T = np.asarray(T, float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise DrgmmInputError(f"transform {parent} -> {child}: needs a finite 4 x 4 pose")
    return transform_tq_to_msg(*tq_from_matrix(T), parent, child, stamp)


def transform_tq_to_msg(translation, quaternion, parent: str, child: str, stamp: Time | None = None
                        ) -> TransformStamped:
    """The ``TransformStamped`` of ``child`` in ``parent`` from a translation (3) and a unit quaternion (x, y, z, w)
    (the fields of :func:`transform_from_msg`), unchecked."""
    msg = TransformStamped(child_frame_id=str(child))
    msg.header.frame_id = str(parent)
    if stamp is not None:
        msg.header.stamp = stamp
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (
        float(v) for v in translation)
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = (float(v) for v in quaternion)
    return msg


def transform_from_msg(msg: TransformStamped) -> tuple[str, str, int, np.ndarray, np.ndarray]:
    """(parent, child, stamp in ns, translation (3,), quaternion (x, y, z, w)) of a ``TransformStamped``, unchecked
    (:meth:`drgmm_core.robot.frames.TransformTree.set_transform` checks them as tf2 does)."""
    tr, r = msg.transform.translation, msg.transform.rotation
    return (msg.header.frame_id, msg.child_frame_id, stamp_to_ns(msg.header.stamp),
            np.array([tr.x, tr.y, tr.z], float), np.array([r.x, r.y, r.z, r.w], float))


def tf_message_to_msg(transforms: Sequence[TransformStamped]):
    """A ``tf2_msgs/TFMessage`` of transforms (what ``/tf`` and ``/tf_static`` carry)."""
    if TFMessage is None:
        raise ImportError(TF2_MSGS_MISSING)
    return TFMessage(transforms=list(transforms))


def tf_message_from_msg(msg) -> list[TransformStamped]:
    """The transforms of a ``tf2_msgs/TFMessage`` (the inverse of :func:`tf_message_to_msg`)."""
    return list(msg.transforms)


def tool_path_to_msg(transforms: np.ndarray, frame_id: str, stamp: Time | None = None):
    """A planned tool path as a ``nav_msgs/Path`` (what RViz draws): one ``PoseStamped`` per 4x4 pose of the tool in
    ``frame_id`` (the robot's root), every header stamped ``stamp`` (default zero: the latest transforms)."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg

    msg = PathMsg()
    msg.header.frame_id = str(frame_id)
    if stamp is not None:
        msg.header.stamp = stamp
    for T in np.asarray(transforms, float).reshape(-1, 4, 4):
        p = PoseStamped(pose=pose_to_msg(T))
        p.header = msg.header
        msg.poses.append(p)
    return msg


def tool_path_from_msg(msg) -> tuple[np.ndarray, str]:
    """(the 4x4 poses (T, 4, 4), frame_id) of a ``nav_msgs/Path`` (the inverse of :func:`tool_path_to_msg`)."""
    return np.array([pose_from_msg(p.pose) for p in msg.poses]).reshape(-1, 4, 4), str(msg.header.frame_id)


def pose_path_to_msg(poses: np.ndarray, times: Sequence[float] | None = None, frame_id: str = "",
                     stamp: Time | None = None, reference: np.ndarray | None = None):
    """A path of 6-D pose vectors as a ``nav_msgs/Path`` (what RViz draws): one ``PoseStamped`` per pose.

    Parameters
    ----------
    poses : ndarray, shape (T, 6)
        Pose vectors [x, y, z, r_x, r_y, r_z] (:func:`drgmm_core.robot.kinematics.pose_to_vector`: position and
        rotation vector relative to ``reference``), e.g. a taught demonstration's poses.
    times : sequence of float (T,), optional
        Each pose's time (s, on the ROS clock): its ``PoseStamped`` stamp; None = unstamped poses.
    frame_id : str
        The frame of the poses (the robot's base frame), in the path's and every pose's header.
    stamp : builtin_interfaces/Time, optional
        The path's header stamp; default the first pose's time (zero without times).
    reference : ndarray (3, 3), optional
        R_ref of the pose vectors (default identity, the policy's).

    Returns
    -------
    nav_msgs/Path
    """
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg

    from drgmm_core.robot.kinematics import split_pose_vectors

    Y = np.asarray(poses, float).reshape(-1, 6)
    t = None if times is None else np.asarray(times, float).reshape(-1)
    if t is not None and len(t) != len(Y):
        raise DrgmmInputError(f"pose path: {len(t)} times for {len(Y)} poses")
    P, R = split_pose_vectors(Y, reference)
    msg = PathMsg()
    msg.header.frame_id = str(frame_id)
    if stamp is not None:
        msg.header.stamp = stamp
    elif t is not None and len(t):
        msg.header.stamp = time_to_msg(float(t[0]))
    out = []
    for i in range(len(Y)):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[i], P[i]
        ps = PoseStamped(pose=pose_to_msg(T))
        ps.header.frame_id = msg.header.frame_id
        if t is not None:
            ps.header.stamp = time_to_msg(float(t[i]))
        out.append(ps)
    msg.poses = out
    return msg


def pose_path_from_msg(msg, reference: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The (times (T,), pose vectors (T, 6)) of a ``nav_msgs/Path`` (:func:`pose_path_to_msg`'s inverse): each
    pose's stamp (s), its position and rotation vector relative to ``reference`` (continuous along the path).

    Raises
    ------
    DrgmmInputError
        No poses, NaN/inf, a quaternion that is not a rotation (norm far from 1).
    """
    from drgmm_core.robot.kinematics import poses_to_vectors

    if not msg.poses:
        raise DrgmmInputError("pose path has no poses")
    times, transforms = [], []
    for i, ps in enumerate(msg.poses):
        p, q = ps.pose.position, ps.pose.orientation
        vals = np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w], float)
        if not np.all(np.isfinite(vals)):
            raise DrgmmInputError(f"pose path: pose {i} has NaN or infinite values")
        if abs(float(np.linalg.norm(vals[3:])) - 1.0) > 1e-3:
            raise DrgmmInputError(f"pose path: pose {i} has a quaternion of norm {np.linalg.norm(vals[3:]):.4g}, "
                                  "not a rotation")
        times.append(time_from_msg(ps.header.stamp))
        transforms.append(pose_from_msg(ps.pose))
    return np.array(times, float), poses_to_vectors(transforms, reference)
