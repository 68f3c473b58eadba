"""What every node shares, written once: parameter declaration with descriptions and ranges, the controlled robot's
parameters, the QoS profiles, status publishing on ``/diagnostics``, throttled logging, and :func:`run`, the body
of every node's ``main`` (accepts ``--ros-args`` exactly as ``ros2 run`` passes them).

Importing this module changes nothing global. :func:`run` — called only by the nodes' ``main`` entry points —
sets one BLAS thread (:func:`drgmm_core.threads.configure_blas`) and logs the DDS set-up the node runs with
(:func:`drgmm_ros.env.describe`); it leaves the DDS environment as the user gave it (the venv's console scripts fill
in the loopback default before: :mod:`drgmm_ros.venv_entry`).
"""

from __future__ import annotations

import signal
import sys
import time
from collections import OrderedDict
from typing import Any, Callable, Mapping, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from drgmm_core.errors import DrgmmInputError, error_line
from drgmm_core.settings import Setting, SettingsTable

from .conversions import diagnostics as diagnostics_conv
from . import env
from .teardown import TEARDOWN_TIMEOUT_S, exit_deadline, exit_now, run_bounded

#: where every node's status goes: the ROS-wide diagnostics topic (absolute: one for the whole system, whatever the
#: node's namespace), read by rqt_robot_monitor and diagnostic_aggregator
STATUS_TOPIC = "/diagnostics"


# ============================================================================ parameters
def declare(node: Node, name: str, default: Any, description: str, *, lo: float | None = None,
            hi: float | None = None, choices: Sequence[str] | None = None, read_only: bool = False) -> Any:
    """Declare a parameter with a description (and a numeric range or a list of choices); returns its value."""
    d = ParameterDescriptor(description=description + (f" One of: {', '.join(choices)}." if choices else ""),
                            read_only=read_only)
    if lo is not None and hi is not None:
        if isinstance(default, bool):
            pass
        elif isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        elif isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    node.declare_parameter(name, default, d)
    value = node.get_parameter(name).value
    if choices is not None and value not in choices:
        raise ValueError(f"parameter {name}={value!r} must be one of {list(choices)}")
    return value


_ARRAY_TYPES = {bool: "BOOL_ARRAY", int: "INTEGER_ARRAY", float: "DOUBLE_ARRAY", str: "STRING_ARRAY"}


def setting_descriptor(s: Setting) -> ParameterDescriptor:
    """The ROS descriptor of a setting: its summary (description, unit, allowed values), read-only, dynamic typing,
    and its range (inclusive: an open end is refused by the table's check)."""
    d = ParameterDescriptor(description=s.summary(), read_only=s.read_only, dynamic_typing=s.dynamic_typing)
    if s.range is not None and not s.array and not s.dynamic_typing:
        lo, hi = s.range
        if s.type is int:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        elif s.type is float:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


def declare_table(node: Node, table: SettingsTable, names: Sequence[str] | None = None) -> dict[str, Any]:
    """Declare a table's settings (or the ``names`` of them) as ROS parameters, each with its descriptor
    (:func:`setting_descriptor`) and default; returns their values, checked by the table (its rules too when
    every setting is declared).

    Raises
    ------
    DrgmmInputError
        A value the table does not allow (one line naming the parameter).
    """
    from rclpy.parameter import Parameter

    chosen = table if names is None else table.select(names)
    values = {}
    for s in chosen:
        default = list(s.default) if s.array else s.default
        if s.array and not default and not s.dynamic_typing:  # an empty list has no type of its own
            default = getattr(Parameter.Type, _ARRAY_TYPES[s.type])
        node.declare_parameter(s.name, default, setting_descriptor(s))
        values[s.name] = node.get_parameter(s.name).value
    return table.check(values, partial=names is not None)


def table_changes(table: SettingsTable, current: Mapping[str, Any], params: list) -> dict[str, Any]:
    """The run-time parameter changes ``params`` that are a table's settings, checked through the same table as
    at start-up (each value, then the rules on ``current`` with the changes): name -> checked value.

    Raises
    ------
    DrgmmInputError
        A value not allowed or a rule broken (one line).
    """
    changes = {p.name: p.value for p in params if p.name in table}
    if not changes:
        return {}
    checked = table.check(changes, partial=True)
    merged = {**current, **checked}
    if all(name in merged for name in table.names):
        table.check_rules(merged)
    return checked


def choices_guard(node: Node, allowed: dict[str, Sequence[str]],
                  extra: Callable[[list], SetParametersResult | None] | None = None) -> None:
    """Reject run-time parameter changes outside the allowed choices (ranges are enforced by rclpy itself)."""

    def check(params: list) -> SetParametersResult:
        for p in params:
            if p.name in allowed and p.value not in allowed[p.name]:
                return SetParametersResult(successful=False,
                                           reason=f"{p.name} must be one of {list(allowed[p.name])}")
        if extra is not None:
            r = extra(params)
            if r is not None:
                return r
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)


#: the parameters that define the controlled robot and its tool, the same for every node that needs the robot
ROBOT_PARAMS = ("robot_description", "urdf_path", "robot_description_timeout", "tip_frame", "tool_frame",
                "tool_offset", "joint_names")
#: default of ``robot_description_timeout`` (s): how long a node waits for the robot_description topic
ROBOT_DESCRIPTION_TIMEOUT = 5.0


def default_urdf_path() -> str:
    """The Panda URDF of example-robot-data: the Python package's, else ``share/example-robot-data`` of a prefix on
    ``AMENT_PREFIX_PATH`` (``ros-jazzy-example-robot-data`` on a full install)."""
    from drgmm_core.robot.kinematics import panda_urdf_path

    from .resources import ament_prefixes

    try:
        return str(panda_urdf_path())
    except FileNotFoundError:
        pass
    for prefix in ament_prefixes():
        p = prefix / "share" / "example-robot-data" / "robots" / "panda_description" / "urdf" / "panda.urdf"
        if p.is_file():
            return str(p)
    raise DrgmmInputError("the Panda URDF of example-robot-data was not found: install example-robot-data or set "
                          "the urdf_path parameter")


#: the default tool: the frame and the [x, y, z, roll, pitch, yaw] in the Panda's TCP frame (m, rad) of the spoon
#: both shipped tasks hold (drgmm_core.tasks.feeding.tool), as values: a real robot's node imports no task module
#: (tests/install/test_layers.py checks both, and that these are the spoon's)
DEFAULT_TOOL_FRAME = "spoon"
DEFAULT_TOOL_OFFSET = (0.12, 0.0, 0.0, 3.141592653589793, 0.0, 0.0)


def robot_settings() -> SettingsTable:
    """The robot parameters (:data:`ROBOT_PARAMS`, all read-only), one table for every node that needs the robot
    (drgmm_bringup's ``robot.yaml`` is written from it)."""
    from drgmm_core.robot.kinematics import PANDA_ARM_JOINTS, PANDA_TCP_FRAME

    return SettingsTable("robot", [
        Setting("robot_description", str, "", "The robot's URDF as text; overrides urdf_path and the "
                "robot_description topic. Both empty (the default): the latched robot_description topic, as "
                "robot_state_publisher (ros2_control, MoveIt) publishes it; in the simulated set-ups "
                "executor_sim_node and the teach-sim teacher publish it.", read_only=True),
        Setting("urdf_path", str, "", "URDF file of the robot, read when the robot_description parameter is empty; "
                "overrides the robot_description topic.", read_only=True),
        Setting("robot_description_timeout", float, ROBOT_DESCRIPTION_TIMEOUT, "Seconds from start to wait for the "
                "latched robot_description topic when neither parameter gives the URDF; then the Panda of "
                "example-robot-data, with a WARN status.", range=(0.0, 3600.0), unit="s", read_only=True),
        Setting("tip_frame", str, PANDA_TCP_FRAME, "Frame of the URDF the tool is attached to.", read_only=True),
        Setting("tool_frame", str, DEFAULT_TOOL_FRAME, "Name of the controlled tool frame.", read_only=True),
        Setting("tool_offset", float, DEFAULT_TOOL_OFFSET, "Tool placement in tip_frame, [x, y, z, roll, "
                "pitch, yaw] (m, rad); all zeros = control tip_frame itself. The default is the feeding spoon "
                "(drgmm_core.tasks.feeding.SPOON_TOOL_OFFSET).", array=True, read_only=True),
        Setting("joint_names", str, tuple(PANDA_ARM_JOINTS), "Controlled joints (the URDF's other joints are "
                "locked at neutral); trajectories name exactly these.", array=True, read_only=True),
    ])


def declare_robot_params(node: Node, defaults: Mapping[str, Any] | None = None) -> None:
    """Declare the robot parameters (:data:`ROBOT_PARAMS`, read-only), without building the robot (a managed node
    builds it when it is configured: :func:`build_robot_from`).

    Every node that plans or scores the tool reads it from these parameters (``config/robot.yaml`` of
    drgmm_bringup gives them once, for every node): the URDF — the ``robot_description`` parameter (its text),
    else the file ``urdf_path``, else the latched ``robot_description`` topic, waited for up to
    ``robot_description_timeout`` s, else the Panda of example-robot-data (:mod:`drgmm_ros.robot_description`) —,
    the frame the tool is attached to, the controlled joints (checked against the URDF), and the tool —
    ``tool_offset`` [x, y, z, roll, pitch, yaw] in ``tip_frame``, default the feeding spoon
    (:data:`DEFAULT_TOOL_OFFSET`, frame :data:`DEFAULT_TOOL_FRAME`).
    ``defaults``: name -> default replacing the table's (what a node's ``task`` decides: its tip and tool frames).
    """
    table = robot_settings()
    if defaults:
        import dataclasses

        table = SettingsTable(table.concept, [dataclasses.replace(s, default=defaults[s.name]) if s.name in defaults
                                              else s for s in table], table.rules)
    declare_table(node, table)


def params_source(node: Node):
    """The URDF source the parameters give (:class:`drgmm_ros.robot_description.RobotSource`): the
    ``robot_description`` parameter, else ``urdf_path``, else the Panda of example-robot-data."""
    from .robot_description import choose_source

    return choose_source(str(node.get_parameter("robot_description").value), str(node.get_parameter("urdf_path").value),
                         None, True, default_urdf_path)


def build_robot_from(node: Node, source, q_home: Sequence[float] | None = None):
    """The controlled robot of a URDF source and the node's tip, tool and joint parameters.

    Parameters
    ----------
    node : rclpy Node
        With the parameters of :func:`declare_robot_params`.
    source : drgmm_ros.robot_description.RobotSource
    q_home : sequence of float (n,), optional
        The home configuration (IK seed); None = the neutral configuration.

    Returns
    -------
    robot : drgmm_core.robot.kinematics.RobotModel
    summary : drgmm_core.robot.urdf.UrdfSummary
        The URDF's name, root link and joints.

    Raises
    ------
    DrgmmInputError
        "robot from <source>: <why>": not a URDF, ``joint_names`` or ``tip_frame`` not in it, a bad tool offset;
        a ``tool_frame`` other than :data:`DEFAULT_TOOL_FRAME` with the default offset
        (:func:`drgmm_core.tasks.resolve.check_tool_offset`).
    """
    from drgmm_core.robot.kinematics import build_robot
    from drgmm_core.tasks.resolve import check_tool_offset

    value = {name: node.get_parameter(name).value for name in ROBOT_PARAMS}
    check_tool_offset(value["tool_frame"], value["tool_offset"], DEFAULT_TOOL_FRAME, DEFAULT_TOOL_OFFSET)
    try:
        xml = source.text()
        summary = source.summary()
        missing = [j for j in value["joint_names"] if j not in summary.movable]
        if missing:
            raise DrgmmInputError(f"joint_names {missing}: joints not in the movable joints of robot "
                                  f"{summary.name!r} ({', '.join(summary.movable) or 'none'})")
        if not summary.has_frame(value["tip_frame"]):
            raise DrgmmInputError(f"tip_frame {value['tip_frame']!r} is not a link or joint of robot "
                                  f"{summary.name!r}")
        robot = build_robot(source.path or "robot_description", value["tip_frame"], value["joint_names"],
                            value["tool_offset"], value["tool_frame"], q_home, urdf_xml=xml)
    except DrgmmInputError as exc:
        raise DrgmmInputError(f"robot from {source.describe()}: {exc}") from None
    return robot, summary


def robot_status(node: Node, source, summary, robot) -> tuple[str, str, dict]:
    """What a node says about the robot it uses: (level, text, values) — level ``warn`` for the Panda default
    (nothing gave a URDF), else ``ok``; values ``robot_source`` (topic | parameter | urdf_path | panda_default),
    ``robot_name``, ``robot_root``, ``robot_tip``, ``robot_tool`` ("" = none), ``robot_joints``."""
    tip = str(node.get_parameter("tip_frame").value)
    tool = robot.frame if robot.frame != tip else ""
    values = {"robot_source": source.kind, "robot_name": summary.name, "robot_root": summary.root,
              "robot_tip": tip, "robot_tool": tool, "robot_joints": ",".join(robot.joint_names)}
    text = (f"robot {summary.name} from {source.describe()}: root {summary.root}, tip {tip}"
            + (f", tool {tool}" if tool else "") + f", joints {', '.join(robot.joint_names)}")
    return ("warn" if source.kind == "panda_default" else "ok"), text, values


# ============================================================================ QoS
def reliable_qos(depth: int = 10) -> QoSProfile:
    """RELIABLE, keep-last ``depth``, VOLATILE: commands and records (contexts, trajectories, rollouts, rewards)."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos(depth: int = 1) -> QoSProfile:
    """RELIABLE, keep-last ``depth``, TRANSIENT_LOCAL: the last ``depth`` messages reach a late subscriber (model
    announcements, acks, the simulator's ground truth)."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def matching_qos(best_effort: bool, latched: bool, depth: int = 10, keep_all: bool = False) -> QoSProfile:
    """The profile a reader or a replaying writer takes to match its peers: BEST_EFFORT when any peer is (a reliable
    reader gets nothing from a best-effort writer), TRANSIENT_LOCAL when all are, else RELIABLE / VOLATILE; keep-last
    ``depth`` (keep-all with ``keep_all``). Used by ``drgmm context echo`` and ``drgmm bag play``."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def take_pending(subscriptions: Sequence[Any], limit: int) -> int:
    """Run each subscription's callback on the messages DDS already holds for it (at most ``limit`` each, oldest
    first), as the executor would; returns how many. A service request can be served before the executor took the
    messages that arrived before it (it takes one message per subscription per wait), so a request whose answer
    depends on them (teach_node's ~/stop: every joint state of the recording) takes them first. Call it from a
    callback of a single-threaded executor (no other take runs meanwhile)."""
    n = 0
    for sub in subscriptions:
        for _ in range(limit):
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                break
            sub.callback(taken[0])
            n += 1
    return n


def sensor_qos(depth: int | None = None) -> QoSProfile:
    """The sensor-data profile (BEST_EFFORT, keep-last 5, or ``depth``): images and camera_info, joint states;
    compatible with reliable and best-effort publishers. A subscriber that needs every sample (a recording) gives a
    deeper queue."""
    return QoSProfile(reliability=qos_profile_sensor_data.reliability, history=qos_profile_sensor_data.history,
                      depth=qos_profile_sensor_data.depth if depth is None else int(depth),
                      durability=qos_profile_sensor_data.durability)


# ============================================================================ status and logging
class StatusPublisher:
    """The node's status on ``/diagnostics`` (:data:`STATUS_TOPIC`, ``diagnostic_msgs/DiagnosticArray``): one
    ``DiagnosticStatus`` per message, named with the node's fully qualified name (``/arm1/policy_node`` under a
    namespace), ``hardware_id`` what it is about, the array stamped with the node's clock. A failure to publish is
    logged, never raised (a status must not take a request down).

    Parameters
    ----------
    node : rclpy Node
    hardware_id : str
        The status's ``hardware_id`` (default ``drgmm``: the software; a camera driver would name the camera).
    depth : int
        Keep-last depth of the RELIABLE TRANSIENT_LOCAL publisher: a node's status is latched state, so a monitor
        that subscribes transient local after an event (a node that configured before it was discovered) still
        gets the last ``depth`` statuses; volatile subscribers (diagnostic_aggregator's) match as before.
    """

    def __init__(self, node: Node, hardware_id: str = "drgmm", depth: int = 10) -> None:
        self.node = node
        self.name = node.get_fully_qualified_name()
        self.hardware_id = str(hardware_id)
        self.pub = node.create_publisher(DiagnosticArray, STATUS_TOPIC, latched_qos(depth))

    def publish(self, level: str, message: str, values: dict | None = None) -> None:
        """Publish one status: ``level`` ok | warn | error | stale
        (:data:`drgmm_ros.conversions.diagnostics.LEVELS`), a one-line ``message`` and key/value pairs (stringified)."""
        try:
            self.pub.publish(diagnostics_conv.status_to_msg(self.name, level, message, values,
                                                            stamp=self.node.get_clock().now().to_msg(),
                                                            hardware_id=self.hardware_id))
        except Exception as exc:  # pragma: no cover - rclpy errors at shutdown; logged, the caller goes on
            self.node.get_logger().error(f"status not published: {error_line(exc)}")


class ThrottledLog:
    """At most one line per key and ``period`` seconds; the next line logged says how many were suppressed. Keeps
    the ``max_keys`` most recent keys."""

    def __init__(self, logger: Any, period: float = 1.0, max_keys: int = 64) -> None:
        self.logger = logger
        self.period = float(period)
        self.max_keys = int(max_keys)
        self._state: OrderedDict[str, tuple[float, int]] = OrderedDict()  # key -> (last logged, suppressed)

    def __call__(self, key: str, level: str, text: str, period: float | None = None) -> bool:
        """Log ``text`` at ``level`` (info | warn | error) unless ``key`` was logged within the period; returns
        whether it was logged."""
        now = time.monotonic()
        last, suppressed = self._state.get(key, (-float("inf"), 0))
        if now - last < (self.period if period is None else float(period)):
            self._state[key] = (last, suppressed + 1)
            return False
        if suppressed:
            text += f" ({suppressed} similar lines suppressed)"
        self._state[key] = (now, 0)
        self._state.move_to_end(key)
        while len(self._state) > self.max_keys:
            self._state.popitem(last=False)
        if level == "error":  # one call site per severity (rclpy refuses to change it at a call site)
            self.logger.error(text)
        elif level == "info":
            self.logger.info(text)
        else:
            self.logger.warning(text)
        return True


# ============================================================================ main
def run(node_factory: Callable[[], Node], argv: Sequence[str] | None = None,
        executor_threads: int = 1, *, ends_process: bool = True) -> int:
    """The body of a node's ``main``: one BLAS thread, rclpy.init with the given arguments (``--ros-args`` and all)
    in the DDS environment as given, one INFO line saying what that DDS set-up is, spin until SIGINT/SIGTERM, clean
    shutdown. A node that cannot start (a bad parameter, a bad model file) -> one line on stderr, exit code 2.

    SIGINT and SIGTERM are handled here, not by rclpy (whose handler shuts the context down at once): on the first
    one the node's ``before_shutdown(spin)`` runs while the node can still talk (the policy cancels the controller
    goal it is executing and waits for the answer; ``spin(seconds)`` spins and returns True, False once a second
    signal came: the wait ends). Then the node is destroyed within
    :data:`drgmm_ros.teardown.TEARDOWN_TIMEOUT_S`. With ``ends_process`` (a node's main) the process also ends
    with the status returned here when a DDS teardown blocks with the GIL held, during the node's destruction or
    in the interpreter's finalisation (:func:`drgmm_ros.teardown.exit_deadline`); a caller that goes on after this
    returns passes False.
    """
    from rclpy.signals import SignalHandlerOptions

    from drgmm_core.threads import configure_blas

    configure_blas(1)
    args = list(sys.argv if argv is None else argv)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

    executor = MultiThreadedExecutor(executor_threads) if executor_threads > 1 else SingleThreadedExecutor()
    signals: list[int] = []
    node = None

    def on_signal(signum: int, _frame: Any) -> None:
        signals.append(signum)
        if node is None and len(signals) > 1:  # asked twice while the node is still starting: stop at once
            raise KeyboardInterrupt
        executor.wake()

    # handled from the start: a signal while the node is starting (e.g. the learner replaying its journal) lets it
    # finish starting, then shuts it down cleanly
    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        node = node_factory()
    except Exception as exc:  # a bad parameter or a bad model file: one line, non-zero exit
        for sig, handler in old.items():
            signal.signal(sig, handler)
        print(f"{args[0] if args else 'node'}: error: {exc}", file=sys.stderr)
        if ends_process:
            exit_deadline(2, TEARDOWN_TIMEOUT_S)
        rclpy.try_shutdown()
        return 2
    node.get_logger().info(env.describe(rmw=rclpy.get_rmw_implementation_identifier()))
    executor.add_node(node)

    def spin(seconds: float) -> None:
        executor.spin_once(timeout_sec=max(0.0, seconds))

    try:
        while not signals and rclpy.ok():
            spin(0.1)
        hook = getattr(node, "before_shutdown", None)
        if hook is not None and rclpy.ok():
            seen = len(signals)

            def spin_unless_asked_again(seconds: float) -> bool:
                if len(signals) > seen:
                    return False
                spin(seconds)
                return True

            hook(spin_unless_asked_again)
    except ExternalShutdownException:
        pass
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)

        def steps() -> None:
            _destroy(node)
            rclpy.try_shutdown()

        if ends_process:  # a deadlock in the steps that holds the GIL (run_bounded's wait could not end)
            exit_deadline(0, 2 * TEARDOWN_TIMEOUT_S)
        if not run_bounded(steps, node.get_fully_qualified_name()):
            exit_now(0)  # stopped as asked; the deadlocked DDS teardown is left to the operating system
        if ends_process:  # the participant goes with the context, often in the interpreter's finalisation
            exit_deadline(0, TEARDOWN_TIMEOUT_S)
    return 0


def _destroy(node: Node) -> None:
    """destroy_node, saying on stderr what went wrong if it fails (the process is exiting anyway)."""
    try:
        node.destroy_node()
    except (RuntimeError, OSError, rclpy.exceptions.InvalidHandle) as exc:
        print(f"{node.get_name()}: error while shutting down: {error_line(exc)}", file=sys.stderr)
