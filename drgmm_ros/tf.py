"""TF for the nodes: look transforms up, broadcast them, on the ROS-wide ``/tf`` and ``/tf_static``
(``tf2_msgs/TFMessage``).

:class:`TfBuffer` fills a buffer from both topics and answers lookups. Where ``tf2_ros`` is importable (a Jazzy
install) it is tf2_ros's ``Buffer`` with a ``TransformListener``; elsewhere (the venv, which has tf2_msgs built in
but no tf2 library) it subscribes both topics with tf2_ros's listener QoS (:func:`tf_qos`,
:func:`static_listener_qos`) and composes the transforms in :class:`drgmm_core.robot.frames.TransformTree`, which
keeps tf2's rules (static transforms at every time, a 10 s cache of dynamic ones, interpolation, extrapolation
errors).

:class:`StaticBroadcaster` and :class:`Broadcaster` publish as tf2_ros's broadcasters do: ``/tf_static`` latched
(reliable, transient local, keep-last 1), each message carrying every transform the node has made static;
``/tf`` reliable, keep-last 100.

The topics are absolute, as tf2_ros's: under a namespace remap them (``-r /tf:=tf -r /tf_static:=tf_static``) to
keep one tree per robot.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot import frames

from .conversions import geometry as geometry_conv, time as time_conv
from .node_utils import ThrottledLog

TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
#: the backends of :class:`TfBuffer`
BACKENDS = ("tf2_ros", "drgmm")


def tf_qos() -> QoSProfile:
    """``/tf`` as tf2_ros's listener and broadcaster use it: RELIABLE, VOLATILE, keep-last 100."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=100)


def static_listener_qos() -> QoSProfile:
    """``/tf_static`` as tf2_ros's listener reads it: RELIABLE, TRANSIENT_LOCAL, keep-last 100."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      history=HistoryPolicy.KEEP_LAST, depth=100)


def static_broadcaster_qos() -> QoSProfile:
    """``/tf_static`` as tf2_ros's static broadcaster writes it: RELIABLE, TRANSIENT_LOCAL, keep-last 1."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      history=HistoryPolicy.KEEP_LAST, depth=1)


def tf2_ros_available() -> bool:
    """Whether the tf2_ros Python package can be imported (a Jazzy install; not the venv)."""
    try:
        import tf2_ros  # noqa: F401
    except ImportError:
        return False
    return True


def matrix_of(msg: TransformStamped) -> np.ndarray:
    """The 4 x 4 pose a ``TransformStamped`` gives (of its child in its parent)."""
    _parent, _child, _stamp, t, q = geometry_conv.transform_from_msg(msg)
    return frames.matrix_from_tq(t, q / np.linalg.norm(q))


class TfBuffer:
    """The transforms of ``/tf`` and ``/tf_static`` (module docstring).

    Parameters
    ----------
    node : rclpy Node
    backend : str
        ``auto`` (tf2_ros where importable, else ``drgmm``), ``tf2_ros`` or ``drgmm``.
    cache_time : float
        Seconds of dynamic transforms kept.

    Attributes
    ----------
    backend : str
        The one in use (:data:`BACKENDS`).
    """

    def __init__(self, node: Node, backend: str = "auto", cache_time: float = frames.CACHE_TIME) -> None:
        if backend == "auto":
            backend = "tf2_ros" if tf2_ros_available() else "drgmm"
        if backend not in BACKENDS:
            raise DrgmmInputError(f"TF backend {backend!r} is not one of {', '.join(BACKENDS)}")
        self.node, self.backend = node, backend
        self._log = ThrottledLog(node.get_logger(), 5.0)
        if backend == "tf2_ros":
            import tf2_ros
            from rclpy.duration import Duration

            self._tf2 = tf2_ros
            self._buffer = tf2_ros.Buffer(cache_time=Duration(seconds=float(cache_time)), node=node)
            self._listener = tf2_ros.TransformListener(self._buffer, node)
            return
        if geometry_conv.TFMessage is None:
            raise ImportError(geometry_conv.TF2_MSGS_MISSING)
        self.tree = frames.TransformTree(cache_time)
        self._subs = [node.create_subscription(geometry_conv.TFMessage, TF_TOPIC, lambda m: self._on_tf(m, False),
                                               tf_qos()),
                      node.create_subscription(geometry_conv.TFMessage, TF_STATIC_TOPIC, lambda m: self._on_tf(m, True),
                                               static_listener_qos())]

    def _on_tf(self, msg, static: bool) -> None:
        for t in geometry_conv.tf_message_from_msg(msg):
            try:
                parent, child, stamp, trans, quat = geometry_conv.transform_from_msg(t)
                if not self.tree.set_transform(parent, child, trans, quat, stamp, static=static):
                    self._log(f"old:{child}", "warn", f"TF_OLD_DATA or TF_REPEATED_DATA: ignoring data for frame "
                              f"{child} (parent {parent}) at {stamp * 1e-9:.6f} s: older than the cache or a stamp "
                              "it already has")
            except DrgmmInputError as exc:  # as tf2: logged, the transform ignored, the others kept
                self._log(str(exc).split(":")[0], "error", f"{TF_STATIC_TOPIC if static else TF_TOPIC}: {exc}")

    def lookup(self, target: str, source: str, stamp: Time | None = None) -> np.ndarray:
        """The pose (4 x 4) of ``source`` in ``target`` at ``stamp`` (None or zero: the latest common time).

        Raises
        ------
        drgmm_core.robot.frames.TransformError
            Why not (an unknown or empty frame, two trees, a time the buffer does not cover), in one line.
        """
        if self.backend == "drgmm":
            return self.tree.lookup(target, source, 0 if stamp is None else time_conv.stamp_to_ns(stamp))
        from rclpy.time import Time as RclpyTime

        when = RclpyTime() if stamp is None else RclpyTime.from_msg(stamp)
        tf2 = self._tf2
        try:
            return matrix_of(self._buffer.lookup_transform(target, source, when))
        except tf2.LookupException as exc:
            raise frames.UnknownFrameError(str(exc)) from None
        except tf2.ConnectivityException as exc:
            raise frames.ConnectivityError(str(exc)) from None
        except tf2.ExtrapolationException as exc:
            raise frames.ExtrapolationError(str(exc)) from None
        except tf2.InvalidArgumentException as exc:
            raise frames.InvalidFrameError(str(exc)) from None
        except tf2.TransformException as exc:
            raise frames.TransformError(str(exc)) from None

    def frames(self) -> list[str]:
        """The frames known so far (sorted; the drgmm backend only, [] with tf2_ros)."""
        return self.tree.frames() if self.backend == "drgmm" else []


class StaticBroadcaster:
    """Publishes static transforms on ``/tf_static``, latched: every message holds all of them, the last one given
    per child frame (a late subscriber gets the whole set)."""

    def __init__(self, node: Node) -> None:
        if geometry_conv.TFMessage is None:
            raise ImportError(geometry_conv.TF2_MSGS_MISSING)
        self.pub = node.create_publisher(geometry_conv.TFMessage, TF_STATIC_TOPIC, static_broadcaster_qos())
        self._by_child: dict[str, TransformStamped] = {}

    def send(self, transforms: Sequence[TransformStamped]) -> None:
        for t in transforms:
            self._by_child[t.child_frame_id] = t
        self.pub.publish(geometry_conv.tf_message_to_msg(list(self._by_child.values())))


class Broadcaster:
    """Publishes transforms on ``/tf`` (one message per :meth:`send`)."""

    def __init__(self, node: Node) -> None:
        if geometry_conv.TFMessage is None:
            raise ImportError(geometry_conv.TF2_MSGS_MISSING)
        self.pub = node.create_publisher(geometry_conv.TFMessage, TF_TOPIC, tf_qos())

    def send(self, transforms: Sequence[TransformStamped]) -> None:
        if transforms:
            self.pub.publish(geometry_conv.tf_message_to_msg(list(transforms)))
