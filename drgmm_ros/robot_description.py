"""The robot's URDF as ROS hands it out: the latched ``robot_description`` topic (``std_msgs/String``) that
robot_state_publisher (and through it ros2_control and MoveIt set-ups) publishes, with the node's own
``robot_description`` and ``urdf_path`` parameters as overrides.

robot_state_publisher publishes the topic relative (``robot_description`` in its namespace), reliable, keep-last
1, transient local, once at start and again whenever its ``robot_description`` parameter is set to a URDF it can
parse. :func:`description_qos` is that profile: a late subscriber gets the last description.

Where a node's URDF comes from (:meth:`DescriptionWatcher.source`), first match wins:

1. ``parameter``: the node's ``robot_description`` parameter, when not empty;
2. ``urdf_path``: the node's ``urdf_path`` parameter, when not empty;
3. ``topic``: the last message on ``robot_description``;
4. ``panda_default``: nothing came within ``robot_description_timeout`` s of the watcher's start: the Panda of
   example-robot-data (the nodes say so with a WARN status).

Until one of them is known the source is None: the node waits (a timer, never a blocking call).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from drgmm_core.errors import DrgmmInputError, error_line
from drgmm_core.robot.urdf import UrdfSummary, urdf_summary

#: the topic, relative as robot_state_publisher's
TOPIC = "robot_description"
#: where a URDF came from, in the order of precedence
SOURCES = ("parameter", "urdf_path", "topic", "panda_default")
#: how often a waiting watcher checks its deadline (s)
POLL_PERIOD = 0.05


def description_qos() -> QoSProfile:
    """robot_state_publisher's profile of ``robot_description``: RELIABLE, keep-last 1, TRANSIENT_LOCAL."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


@dataclass(frozen=True)
class RobotSource:
    """Where a node's URDF comes from.

    Attributes
    ----------
    kind : str
        One of :data:`SOURCES`.
    xml : str
        The URDF text (``parameter``, ``topic``); "" for a file (``urdf_path``, ``panda_default``).
    path : str
        The file (``urdf_path``, ``panda_default``); "" otherwise.
    """

    kind: str
    xml: str = ""
    path: str = ""

    def describe(self) -> str:
        """Where the URDF came from, in words (for a status or a log line)."""
        return {"parameter": "the robot_description parameter",
                "urdf_path": f"urdf_path {self.path}",
                "topic": f"the {TOPIC} topic",
                "panda_default": f"the Panda of example-robot-data ({self.path}): no {TOPIC} and no urdf_path "
                                 "came"}[self.kind]

    def text(self) -> str:
        """The URDF's text (a file is read); DrgmmInputError when the file cannot be read."""
        if self.xml:
            return self.xml
        try:
            with open(self.path, encoding="utf-8") as f:
                return f.read()
        except OSError as exc:
            raise DrgmmInputError(f"URDF {self.path}: {exc.strerror or exc}") from None

    def summary(self) -> UrdfSummary:
        """:func:`drgmm_core.robot.urdf.urdf_summary` of the URDF."""
        return urdf_summary(self.text())


def choose_source(xml_param: str, urdf_path: str, latest: str | None, expired: bool,
                  default_path: Callable[[], str]) -> RobotSource | None:
    """Where a node's URDF comes from (the module docstring's precedence), first match wins.

    Parameters
    ----------
    xml_param : str
        The ``robot_description`` parameter (blank = not set).
    urdf_path : str
        The ``urdf_path`` parameter ("" = not set).
    latest : str or None
        The last description on the topic (None = none came).
    expired : bool
        Whether ``robot_description_timeout`` has passed.
    default_path : callable() -> str
        The Panda URDF's path, called only for ``panda_default``.

    Returns
    -------
    RobotSource or None
        None: nothing yet and the timeout not passed (keep waiting).
    """
    if xml_param.strip():
        return RobotSource("parameter", xml=xml_param)
    if urdf_path:
        return RobotSource("urdf_path", path=urdf_path)
    if latest is not None:
        return RobotSource("topic", xml=latest)
    return RobotSource("panda_default", path=default_path()) if expired else None


def _panda_path() -> str:
    from .node_utils import default_urdf_path

    return default_urdf_path()


class DescriptionWatcher:
    """Subscribes the latched ``robot_description`` topic and decides where the node's URDF comes from.

    Parameters
    ----------
    node : rclpy Node
        Its ``robot_description`` and ``urdf_path`` parameters (when declared) override the topic.
    timeout : float
        Seconds from now after which, with neither parameter nor a message, the source is ``panda_default``.
    on_description : callable(str), optional
        Called (in the node's executor) with each description that differs from the previous one.
    topic : str
        The topic (default :data:`TOPIC`, relative).
    default_path : callable() -> str, optional
        The Panda URDF's path (default :func:`drgmm_ros.node_utils.default_urdf_path`).

    Attributes
    ----------
    latest : str or None
        The last description received (None: none yet).
    received : int
        Messages received (repeats included).
    """

    def __init__(self, node: Node, timeout: float, on_description: Callable[[str], None] | None = None,
                 topic: str = TOPIC, default_path: Callable[[], str] | None = None) -> None:
        self.node = node
        self.timeout = float(timeout)
        self.on_description = on_description
        self.latest: str | None = None
        self.received = 0
        self._start = time.monotonic()
        self._default_path = default_path
        self._timers: list = []
        self.sub = node.create_subscription(String, topic, self._on_msg, description_qos())

    # ------------------------------------------------------------------ the topic
    def _on_msg(self, msg: String) -> None:
        self.received += 1
        text = msg.data
        if not text.strip():
            self.node.get_logger().warn(f"empty {TOPIC} message ignored")
            return
        if text == self.latest:
            return  # a republished description: nothing changed
        self.latest = text
        if self.on_description is not None:
            try:
                self.on_description(text)
            except Exception as exc:  # the node's reaction must not take the subscription down
                self.node.get_logger().error(f"{TOPIC} handling failed: {error_line(exc)}")

    @property
    def expired(self) -> bool:
        """Whether ``timeout`` s have passed since the watcher started."""
        return time.monotonic() - self._start >= self.timeout

    def root(self) -> str | None:
        """The root link of the last description (None: none yet, or it has no single root)."""
        if self.latest is None:
            return None
        try:
            return urdf_summary(self.latest).root
        except DrgmmInputError:
            return None

    # ------------------------------------------------------------------ the source
    def _param(self, name: str) -> str:
        return str(self.node.get_parameter(name).value) if self.node.has_parameter(name) else ""

    def override(self) -> RobotSource | None:
        """The source the parameters give (``parameter``, else ``urdf_path``), None when both are empty."""
        return choose_source(self._param("robot_description"), self._param("urdf_path"), None, False, str)

    def source(self) -> RobotSource | None:
        """Where the URDF comes from now (:func:`choose_source`); None = keep waiting for the topic."""
        return choose_source(self._param("robot_description"), self._param("urdf_path"), self.latest, self.expired,
                             self._default_path or _panda_path)

    def when_ready(self, callback: Callable[[RobotSource], None]) -> None:
        """Call ``callback(source)`` once, in the node's executor, as soon as :meth:`source` is known (at the next
        executor turn when a parameter gives it). Never blocks."""
        state = {"done": False}

        def check() -> None:
            if state["done"]:
                return
            try:
                src = self.source()
            except DrgmmInputError as exc:  # no Panda URDF installed: the node says why
                src = RobotSource("panda_default", path=f"(not found: {exc})")
            if src is None:
                return
            state["done"] = True
            timer.cancel()
            self.node.destroy_timer(timer)
            self._timers.remove(timer)
            callback(src)

        timer = self.node.create_timer(POLL_PERIOD, check)
        self._timers.append(timer)

    def destroy(self) -> None:
        """Destroy the subscription and any waiting timer."""
        for t in self._timers:
            self.node.destroy_timer(t)
        self._timers = []
        self.node.destroy_subscription(self.sub)


def publish_description(node: Node, xml: str, topic: str = TOPIC):
    """Publish ``xml`` on ``topic`` latched (:func:`description_qos`), as robot_state_publisher does: a simulated
    arm's description. Returns the publisher (keep it: the last message lives as long as it)."""
    pub = node.create_publisher(String, topic, description_qos())
    pub.publish(String(data=xml))
    return pub
