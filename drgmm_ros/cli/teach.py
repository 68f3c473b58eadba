"""``drgmm demos from-bag`` (a bag recorded while teaching -> a demo set) and ``drgmm teach-sim``."""

from __future__ import annotations

import argparse
import json
import math
import sys

from drgmm_core import cli as core
from drgmm_core.robot.kinematics import Q_HOME, PoseReference
from drgmm_core.robot.teaching import TeachSettings
from drgmm_core.settings import SettingsTable, add_arguments

from .common import DEFAULT_CONTEXT_TOPIC, CliError, error_line

DEFAULT_JOINT_STATES_TOPIC = "joint_states"


def add_demos_parser(d: argparse.ArgumentParser) -> None:
    dsub = d.add_subparsers(dest="action", required=True, parser_class=core.OneLineParser)
    fb = dsub.add_parser("from-bag", help="one demonstration per motion between rests of a bag's joint states, "
                                          "each with the latest context before it starts")
    fb.add_argument("bag")
    fb.add_argument("-o", "--output", required=True, metavar="DEMOS.npz", help="the demo set to write (atomically)")
    fb.add_argument("--joint-states", default=DEFAULT_JOINT_STATES_TOPIC, metavar="TOPIC",
                    help=f"sensor_msgs/JointState topic (default {DEFAULT_JOINT_STATES_TOPIC}; relative = under /)")
    fb.add_argument("--context", default=DEFAULT_CONTEXT_TOPIC, metavar="TOPIC",
                    help=f"drgmm_interfaces/Context topic (default {DEFAULT_CONTEXT_TOPIC})")
    # --rest-velocity, --min-duration, --n-steps, --dof-space, --gripper-joint (also spelled --rest_velocity ...):
    # TeachSettings' own settings; --orientation-reference and --q-home: the policy's (teach_node's parameters of
    # those names)
    add_arguments(fb, TeachSettings.TABLE, ("rest_velocity", "min_duration", "n_steps", "dof_space", "gripper_joint"))
    add_arguments(fb, PoseReference.TABLE)
    add_arguments(fb, SettingsTable("q_home", [Q_HOME]), defaults={"q_home": None})
    fb.add_argument("--min-rest", type=float, default=0.5, metavar="S",
                    help="a rest shorter than S s inside a motion does not end it (default 0.5)")
    fb.add_argument("--skip-returns", type=float, nargs="?", const=0.1, default=None, metavar="RAD",
                    help="skip the motions that end within RAD (joint-space norm, default 0.1) of where the first "
                         "motion started: the teacher bringing the arm back between demonstrations")
    fb.add_argument("--label", type=int, default=-1, help="label of every demonstration (default -1: none)")
    fb.add_argument("--append", action="store_true", help="append to the demo set when it exists")
    fb.add_argument("--urdf", default=None, metavar="PATH",
                    help="the robot's URDF (default robot.yaml's urdf_path: the Panda of example-robot-data)")
    fb.add_argument("--tip-frame", default=None, metavar="F", help="frame the tool is attached to (default "
                                                                   "robot.yaml's)")
    fb.add_argument("--tool-offset", type=float, nargs=6, default=None, metavar=("X", "Y", "Z", "R", "P", "YAW"),
                    help="the tool in the tip frame, m and rad (default robot.yaml's: the feeding spoon); all "
                         "zeros = the tip frame itself")
    fb.add_argument("--joint-names", default=None, metavar="J,...", help="the controlled joints, comma-separated "
                                                                         "(default robot.yaml's)")
    fb.add_argument("--json", action="store_true",
                    help="print one JSON object: n_demos, demos (duration, samples, context, start), skipped")
    fb.set_defaults(func=cmd_demos_from_bag)


def add_teach_sim_parser(t: argparse.ArgumentParser) -> None:
    t.add_argument("--demos", type=int, default=40, help="demonstrations to teach (default 40)")
    t.add_argument("--out", default="build/teach/demos.npz", help="the demo set (default build/teach/demos.npz)")
    t.add_argument("--seed", type=int, default=0, help="seed of the scenes and of the teacher")
    t.add_argument("--task", default="feeding", metavar="NAME|FILE",
                   help="the task taught: feeding (default), peg (the board with its tagged hole), or a task file "
                        "with scene and teach sections (docs/tasks.md); the nodes and the teacher's arm use its robot file "
                        "(robot.params, else robot.yaml)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=cmd_teach_sim)


JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
CONTEXT_TYPE = "drgmm_interfaces/msg/Context"


def _bag_topic(name: str) -> str:
    name = name.strip()
    if not name:
        raise CliError("empty topic name")
    return name if name.startswith("/") else "/" + name


def _teach_settings(a: argparse.Namespace):
    """The trimming / resampling settings of ``demos from-bag`` (checked by TeachSettings' table)."""
    settings = TeachSettings(rest_velocity=a.rest_velocity, min_duration=a.min_duration, n_steps=a.n_steps,
                             dof_space=a.dof_space, gripper_joint=a.gripper_joint)
    if not (math.isfinite(a.min_rest) and a.min_rest >= 0):
        raise CliError(f"--min-rest must be >= 0 s, got {a.min_rest}")
    if a.skip_returns is not None and not (math.isfinite(a.skip_returns) and a.skip_returns > 0):
        raise CliError(f"--skip-returns must be > 0 rad, got {a.skip_returns}")
    return settings


def _check_bag_topics(bag: str, info: dict, wanted: tuple[tuple[str, str], ...]) -> None:
    """Each (topic, type) of ``wanted`` is in the bag with that type, else a one-line error."""
    for topic, typ in wanted:
        if topic not in info["topics"]:
            has = ", ".join(info["topics"]) or "no topics"
            raise CliError(f"topic {topic} is not in bag {bag} (it has {has})")
        if info["topics"][topic]["type"] != typ:
            raise CliError(f"topic {topic} of bag {bag} is {info['topics'][topic]['type']}, not {typ}")


def _bag_robot(a: argparse.Namespace):
    """The robot of ``demos from-bag``: the options, else robot.yaml's defaults (the policy's convention); its
    ``q_home`` --q-home, else the policy's default (the Panda's home, the neutral configuration of another arm)."""
    from drgmm_core.robot.kinematics import build_robot

    from ..bringup import robot_params
    from ..resources import params_file

    d = robot_params(params_file("robot"))
    joints = [j.strip() for j in a.joint_names.split(",") if j.strip()] if a.joint_names else d["joint_names"]
    q_home = getattr(a, "q_home", None)
    return build_robot(a.urdf if a.urdf is not None else d.get("urdf_path", ""), a.tip_frame or d["tip_frame"],
                       joints, a.tool_offset if a.tool_offset is not None else d["tool_offset"],
                       d.get("tool_frame", "tool"), Q_HOME.default if q_home is None else q_home)


def _read_teaching_bag(a: argparse.Namespace, robot, js_topic: str, ctx_topic: str, info: dict):
    """The bag's joint states (a JointRecorder of the robot's joints, then --gripper-joint's as teach_node records
    them, with each kept sample's bag time) and contexts; a bad message is skipped and noted (``bad``: one line per
    message, by kind), never fatal."""
    from drgmm_core.robot.teaching import JointRecorder

    from ..bags import deserialize, iter_raw
    from ..conversions.context import context_from_msg
    from ..conversions.trajectory import joint_state_from_msg

    rec = JointRecorder([*robot.joint_names, a.gripper_joint] if a.gripper_joint else robot.joint_names)
    order: list[float] = []  # the bag's time of every recorded sample
    contexts: list = []  # (bag time, Context)
    bad: dict[str, list[str]] = {"joint state": [], "context": []}
    n_js = 0
    for m in iter_raw(a.bag, [js_topic, ctx_topic]):
        t_bag = m.t_ns * 1e-9
        try:
            msg = deserialize(m.data, m.msgtype)
            if m.topic == ctx_topic:
                contexts.append((t_bag, context_from_msg(msg)))
                continue
            n_js += 1
            before = len(rec)
            rec.add(joint_state_from_msg(msg), t_bag)
            if len(rec) > before:
                order.append(t_bag)
        except Exception as exc:  # noqa: BLE001 - a bad message is skipped and reported, never fatal
            kind = "context" if m.topic == ctx_topic else "joint state"
            bad[kind].append(f"{kind} at {t_bag - info['start_ns'] * 1e-9:.3f} s: {error_line(exc)}")
    if n_js == 0:
        raise CliError(f"bag {a.bag} has no joint states on {js_topic}")
    if len(rec) < 2:
        why = bad["joint state"][0] if bad["joint state"] else f"missing joints {', '.join(rec.missing)}"
        raise CliError(f"bag {a.bag}: no usable joint states on {js_topic} ({why})")
    if not contexts:
        why = f" ({bad['context'][0]})" if bad["context"] else ""
        raise CliError(f"bag {a.bag} has no usable context on {ctx_topic}{why}")
    return rec, order, contexts, bad


def _print_demos(a: argparse.Namespace, demos: list, out, t0: float, skipped: list[str],
                 bad: dict[str, list[str]]) -> None:
    """The warnings (at most 10 lines) and the result of ``demos from-bag``, as lines or as JSON."""
    notes = bad["joint state"] + bad["context"] + skipped
    for note in notes[:10]:
        print(f"drgmm: warning: {note}", file=sys.stderr)
    if len(notes) > 10:
        print(f"drgmm: warning: ... and {len(notes) - 10} more", file=sys.stderr)
    if a.json:
        print(json.dumps({
            "n_demos": len(demos), "output": str(a.output), "n_demos_in_file": out.n_demos,
            "demos": [{"duration": dm.duration, "samples": dm.n_samples, "context": dm.context.tolist(),
                       "context_names": list(dm.context_names), "label": dm.label, "start": dm.start - t0}
                      for dm in demos],
            "skipped": skipped, "bad_messages": {k: len(v) for k, v in bad.items()}}))
        return
    for i, dm in enumerate(demos):
        print(f"demo {i}: {dm.summary()}, from {dm.start - t0:.2f} s")
    total = f" ({out.n_demos} in the file)" if out.n_demos != len(demos) else ""
    print(f"{len(demos)} demonstrations{total} -> {a.output}", flush=True)


def cmd_demos_from_bag(a: argparse.Namespace) -> None:
    import numpy as np

    from drgmm_core.robot.teaching import demonstrations_from_stream, save_demos

    from ..bags import bag_info

    settings = _teach_settings(a)
    try:
        import rclpy.serialization  # noqa: F401  (the messages are deserialized by rclpy)
    except ImportError as exc:
        raise CliError(f"ROS 2 (rclpy) is not available ({exc}): run `make venv`, or source a ROS 2 Jazzy "
                       "install") from None
    js_topic, ctx_topic = _bag_topic(a.joint_states), _bag_topic(a.context)
    info = bag_info(a.bag)
    _check_bag_topics(a.bag, info, ((js_topic, JOINT_STATE_TYPE), (ctx_topic, CONTEXT_TYPE)))
    robot = _bag_robot(a)
    rec, order, contexts, bad = _read_teaching_bag(a, robot, js_topic, ctx_topic, info)
    reference = PoseReference(orientation_reference=a.orientation_reference).matrix(robot)
    n_arm = len(robot.joint_names)  # the robot's joints, then the finger joint when recorded (teach_node's split)
    positions = rec.positions
    opening = positions[:, n_arm] if positions.shape[1] > n_arm else None
    demos, skipped = demonstrations_from_stream(robot, rec.times, positions[:, :n_arm], contexts, settings,
                                                np.array(order), a.label, a.min_rest, reference=reference,
                                                return_tolerance=a.skip_returns, gripper=opening)
    if not demos:
        why = f": {skipped[0]}" if skipped else ""
        raise CliError(f"bag {a.bag}: no motion between rests of at least {settings.min_duration:g} s{why}")
    out = save_demos(a.output, demos, append=a.append)
    _print_demos(a, demos, out, rec.times[0], skipped, bad)


def cmd_teach_sim(a: argparse.Namespace) -> int:
    if a.demos < 1:
        raise CliError("--demos must be >= 1")
    try:
        from ..teach_sim import cmd_teach_sim as run
    except ImportError as exc:
        raise CliError(f"drgmm teach-sim is not available: drgmm_ros.teach_sim cannot be imported ({exc})") from None
    return run(a)
