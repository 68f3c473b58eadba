"""The nodes of the bringup and the params files each reads: the one list that drgmm_bringup's ``drgmm.launch.py``,
``drgmm demo`` and ``drgmm teach-sim`` start their nodes from, which of them a set-up starts, and the robot params
file a task is run with.

``robot.yaml`` (the robot and its tool) comes first for the nodes that plan or score the tool, so that the planner
and the scorer share one tool definition; then each node's own file. A task's ``robot.params`` names the robot
file it is run with (the shipped ``robot.yaml`` or its own, :func:`robot_params_file`); the frames the task names
must be that file's (a contradiction is one line naming both). Plain data and ROS-free: the launch file imports it
from the installed drgmm_ros package, without rclpy.

Importing this module changes nothing global.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: the robot and its tool, shared by the nodes that plan or score it
ROBOT_FILE = "robot.yaml"


@dataclass(frozen=True)
class BringupNode:
    """A node of the bringup: its drgmm_ros ``executable`` (also its node name), the ``params_files`` it is started
    with in that order (names in drgmm_bringup's config folder), whether it is a ``simulator`` (started only with a
    simulated scene and arm), and whether it takes the start model (``uses_model``: its ``model_path``)."""

    executable: str
    params_files: tuple[str, ...]
    simulator: bool = False
    uses_model: bool = False

    @property
    def name(self) -> str:
        """The short name (``policy`` for policy_node): the demo's process and log name."""
        return self.executable.removesuffix("_node")

    @property
    def params_names(self) -> tuple[str, ...]:
        """The params files without their ``.yaml`` (:func:`drgmm_ros.resources.params_file` names)."""
        return tuple(f.removesuffix(".yaml") for f in self.params_files)


#: the nodes of a set-up that learns (the perception, the policy, the learner and the two simulators), in their
#: start order
NODES = (
    BringupNode("perception_node", ("perception.yaml",)),
    BringupNode("policy_node", (ROBOT_FILE, "policy.yaml"), uses_model=True),
    BringupNode("learner_node", ("learner.yaml",), uses_model=True),
    BringupNode("camera_sim_node", ("camera_sim.yaml",), simulator=True),
    BringupNode("executor_sim_node", (ROBOT_FILE, "executor_sim.yaml"), simulator=True),
)
#: the teaching nodes of ``drgmm teach-sim`` (the camera and perception of :data:`NODES`, and teach_node)
TEACH_NODES = (
    NODES[3],
    NODES[0],
    BringupNode("teach_node", (ROBOT_FILE, "teach.yaml")),
)
#: the node that makes the contexts from a task's TF frames and pose topics, in perception_node's place
#: (``drgmm.launch.py context_source:=poses``)
CONTEXT_NODE = BringupNode("context_node", ("context.yaml",))
#: ``context_source`` -> the node that makes the contexts (None: the user's own node publishes drgmm/context)
CONTEXT_SOURCES = {"camera": "perception_node", "poses": CONTEXT_NODE.executable, "none": None}


def node(executable: str) -> BringupNode:
    """The bringup entry of ``executable`` (``policy_node``); KeyError naming the known ones."""
    for n in (*NODES, *TEACH_NODES, CONTEXT_NODE):
        if n.executable == executable:
            return n
    known = ", ".join(n.executable for n in (*NODES, TEACH_NODES[-1], CONTEXT_NODE))
    raise KeyError(f"{executable!r} is not a bringup node ({known})")


def params_args(executable: str, robot_file: Path | None = None) -> list[str]:
    """The ``--params-file`` arguments of bringup node ``executable`` in its files' order, the task's robot file
    ``robot_file`` (None: the shipped robot.yaml) in robot.yaml's place: how ``drgmm demo`` and ``drgmm teach-sim``
    start a node as the launch file does."""
    from .resources import params_file

    spec = node(executable)
    files = [str(robot_file) if f == ROBOT_FILE and robot_file is not None else str(params_file(name))
             for f, name in zip(spec.params_files, spec.params_names)]
    return [a for f in files for a in ("--params-file", f)]


def selected_nodes(use_sim: bool, context_source: str = "camera", task: str = "") -> tuple[BringupNode, ...]:
    """The nodes a set-up starts, in :data:`NODES`' order.

    Parameters
    ----------
    use_sim : bool
        Also the simulators (the simulated camera only when perception_node makes the contexts).
    context_source : str
        A key of :data:`CONTEXT_SOURCES`: ``camera`` (perception_node), ``poses`` (context_node in its place: a
        user's detector's TF frames and pose topics; needs ``task``) or ``none`` (the user's own node).
    task : str
        The task given ('' none).

    Returns
    -------
    tuple of BringupNode

    Raises
    ------
    ValueError
        An unknown ``context_source``, or ``poses`` without a task (one line).
    """
    source = context_source.strip().lower()
    if source not in CONTEXT_SOURCES:
        raise ValueError(f"context_source must be one of {', '.join(CONTEXT_SOURCES)}, got {context_source!r}")
    if source == "poses" and not str(task).strip():
        raise ValueError("context_source:=poses needs task:= (a task file whose tags are TF frames or pose topics)")
    maker = CONTEXT_SOURCES[source]
    out = []
    for spec in NODES:
        if spec.simulator and not use_sim:
            continue
        if spec.executable == "camera_sim_node" and maker != "perception_node":
            continue  # the simulated camera serves perception_node only
        if spec.executable == "perception_node":
            if maker is None:
                continue
            spec = node(maker)
        out.append(spec)
    return tuple(out)


def robot_params_file(task: Any, config_dir: str | Path, given: str | Path = "") -> Path:
    """The robot params file a task runs with: ``given`` when set (the launch file's ``robot_file``), else its
    ``robot.params`` — ``robot.yaml`` is the one of ``config_dir``, another path is relative to the task file's
    folder — else ``config_dir``'s ``robot.yaml``.

    The frames the task names (``robot.tip_frame``, ``robot.tool_frame``) must be the file's: the tool's offset
    belongs to its frame, so a task of another tool than the file's needs its own file, never a renamed frame.

    Parameters
    ----------
    task : str, Path or Task
        A shipped task's name, a task file, a loaded task, or '' (no task: ``robot.yaml``).
    config_dir : str or Path
        The folder of the bringup's params files.
    given : str or Path
        An explicit robot file ('' none); it must exist, and its frames are checked against the task's too.

    Returns
    -------
    Path

    Raises
    ------
    drgmm_core.tasks.task_file.TaskFileError
        The task does not load, its ``robot.params`` is no file, or a frame of the file contradicts the task's
        (one line naming the file, the task and both values).
    """
    from drgmm_core.tasks.task_file import Task, TaskFileError, load_task

    default = Path(config_dir) / ROBOT_FILE
    if str(given).strip():
        default = Path(given).expanduser()
        if not default.is_file():
            raise TaskFileError(f"robot_file {str(given)!r}: no such file")
    if not isinstance(task, (str, Path)) or str(task).strip():
        loaded = task if isinstance(task, Task) else load_task(task)
        params = loaded.robot.params
        if str(given).strip() or params is None or params == ROBOT_FILE:
            path = default
        else:
            path = Path(params).expanduser()
            if not path.is_absolute():
                path = Path(loaded.source).parent / path
            if not path.is_file():
                raise TaskFileError(f"{loaded.source}: robot.params: {params!r}: no such file ({path})")
        check_robot_frames(loaded, path)
        return path
    return default


def check_robot_frames(task: Any, path: str | Path) -> None:
    """Refuse a robot params file whose ``tip_frame`` / ``tool_frame`` (under any node key) is not the task's.

    Parameters
    ----------
    task : Task
    path : str or Path
        A ROS 2 params file (``<node key>: {ros__parameters: {...}}``); a missing file names no frame.
    """
    from drgmm_core.tasks.task_file import TaskFileError

    path = Path(path)
    if not path.is_file():
        return
    from ruamel.yaml.error import YAMLError

    try:
        sections = params_sections(path)
    except (OSError, UnicodeDecodeError, YAMLError) as exc:
        raise TaskFileError(f"{path}: cannot read: {' '.join(str(exc).split())}") from None
    for key, params in sections.items():
        for name in ("tip_frame", "tool_frame"):
            want = getattr(task.robot, name)
            if want is not None and name in params and params[name] != want:
                raise TaskFileError(f"{path}: {name} {params[name]!r} ({key}) contradicts task {task.name}'s "
                                    f"robot.{name} {want!r} ({task.source}); a task of another tool names its "
                                    "own robot.params")


def params_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """A ROS 2 params file's ``ros__parameters`` by node key (the one reader of the robot files).

    Parameters
    ----------
    path : str or Path
        ``<node key>: {ros__parameters: {...}}``; a key without parameters maps to ``{}``.

    Returns
    -------
    dict of str to dict

    Raises
    ------
    OSError, UnicodeDecodeError, ruamel.yaml.error.YAMLError
        The file cannot be read or parsed.
    """
    from ruamel.yaml import YAML

    data = YAML(typ="safe", pure=True).load(Path(path).read_text(encoding="utf-8")) or {}
    return {str(key): dict((section.get("ros__parameters") or {}) if isinstance(section, dict) else {})
            for key, section in (data.items() if isinstance(data, dict) else ())}


def robot_params(path: str | Path) -> dict[str, Any]:
    """The parameters of a robot params file, every node key's merged (later keys winning): what the nodes that
    read it get (urdf_path, tip_frame, tool_frame, tool_offset, joint_names, robot_description).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict of str to Any
    """
    out: dict[str, Any] = {}
    for params in params_sections(path).values():
        out.update(params)
    return out


def robot_from_params_file(path: str | Path) -> tuple[Any, str]:
    """The robot a robot params file defines, as the nodes that read it build it, and its URDF's text (what a
    simulated arm publishes on ``robot_description``).

    Parameters
    ----------
    path : str or Path
        A ROS 2 params file (the values of every node key, later keys winning); its ``robot_description`` text,
        else its ``urdf_path``, else the Panda of example-robot-data.

    Returns
    -------
    robot : drgmm_core.robot.kinematics.RobotModel
    urdf_xml : str
    """
    from drgmm_core.robot.kinematics import NO_TOOL, PANDA_ARM_JOINTS, PANDA_TCP_FRAME, build_robot, panda_urdf_path

    p = robot_params(path)
    xml = str(p.get("robot_description") or "")
    urdf = str(p.get("urdf_path") or "")
    robot = build_robot(urdf or None, p.get("tip_frame", PANDA_TCP_FRAME), p.get("joint_names", PANDA_ARM_JOINTS),
                        p.get("tool_offset", NO_TOOL), p.get("tool_frame", "tool"), urdf_xml=xml)
    return robot, xml or Path(urdf or panda_urdf_path()).read_text(encoding="utf-8")


@dataclass(frozen=True)
class SimTask:
    """A task as ``drgmm teach-sim`` and ``drgmm demo`` run it.

    Attributes
    ----------
    kind : str
        ``feeding`` or ``peg`` (the shipped file: their own code, :func:`drgmm_core.sim.camera.shipped_kind`) or
        ``file`` (any other task file: its own sections).
    arg : str
        The task as the nodes get it (``task:=``): the shipped name, else the file's absolute path.
    task : Task
    robot_file : Path
        Its robot params file (:func:`robot_params_file`, frames checked).
    """

    kind: str
    arg: str
    task: Any
    robot_file: Path


def sim_task(task: str, tool: str, needs: tuple[str, ...], config_dir: str | Path) -> SimTask:
    """The :class:`SimTask` of ``tool --task`` (``tool``: the command's name, for the message).

    Parameters
    ----------
    task : str
        A shipped task's name or a task file's path.
    tool : str
        ``teach-sim`` or ``demo``.
    needs : tuple of str
        The sections a task file other than a shipped one must have (``scene``, ``teach``, ``reward``).
    config_dir : str or Path
        The folder of the bringup's params files (its ``robot.yaml``).

    Returns
    -------
    SimTask

    Raises
    ------
    drgmm_core.errors.DrgmmInputError
        The task does not load, lacks a section of ``needs``, or its robot file does not fit it (one line).
    """
    from drgmm_core.errors import DrgmmInputError
    from drgmm_core.sim.camera import SCENE_KINDS, shipped_kind
    from drgmm_core.tasks.task_file import load_task, task_path

    spec = load_task(task)
    path = task_path(task).resolve()
    kind = shipped_kind(spec)
    if kind is None:
        missing = [s for s in needs if not getattr(spec, s)]
        if missing:
            shadow = (f" (not the shipped {spec.name}: a task file of its own runs by its own sections)"
                      if spec.name in SCENE_KINDS else "")
            raise DrgmmInputError(f"{tool} --task: task {spec.name} ({path}) has no {' and '.join(needs)} "
                                  f"sections{shadow}: {tool} runs the shipped {', '.join(SCENE_KINDS)} and task "
                                  f"files with both (docs/tasks.md)")
    return SimTask(kind or "file", kind or str(path), spec, robot_params_file(spec, config_dir))
