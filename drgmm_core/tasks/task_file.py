"""The task file: a YAML declaration of a task (its context entries and where each comes from, its model, robot,
tool and reward), validated, and the context vector it defines computed from tag poses and discrete choices.

Generic and ROS-free: a perception node reads a task file instead of knowing one task's context. The schema is
documented in docs/tasks.md; every mistake is one :class:`TaskFileError` line naming the file and the key path
(``context[2].quantity: 'yawn' is not one of x, y, z, yaw, roll, pitch, angle_about, distance``).

Optional ``scene`` and ``teach`` sections declare a task's simulation (where each tag is placed, what the
simulated teacher does); :mod:`drgmm_core.sim.task_scene` and :mod:`drgmm_core.sim.teacher` run them.

A shipped task is named by its file's stem: ``drgmm_core/tasks/<name>/<name>.task.yaml`` or
``drgmm_core/tasks/<name>.task.yaml`` (:func:`shipped_tasks`); anything else given to :func:`load_task` is a path.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import DrgmmInputError

#: the quantities a tag entry can measure
QUANTITIES = ("x", "y", "z", "yaw", "roll", "pitch", "angle_about", "distance")
#: the reference frame of the poses given to :meth:`Task.context` (the robot's base frame)
BASE = "base"
#: the file name ending of task files
SUFFIX = ".task.yaml"
_TOP_KEYS = ("task", "description", "tags", "choices", "context", "model", "robot", "reward", "scene", "teach")
_TAG_KEYS = ("size", "tf", "pose_topic")
#: where a tag's pose comes from: a QR code in the camera image, a TF frame, a geometry_msgs/PoseStamped topic
TAG_KINDS = ("qr", "tf", "pose_topic")
_FRAME = re.compile(r"[A-Za-z_][A-Za-z0-9_/.-]*\Z")
_CHOICE_KEYS = ("codes", "default", "topic")
_ENTRY_KEYS = ("name", "tag", "quantity", "frame", "offset", "about", "to", "choice")
_ROBOT_KEYS = ("params", "urdf", "tip_frame", "tool_frame")
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_TOPIC = re.compile(r"~?/?[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*\Z")
_DOTTED = r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*"
_REWARD = re.compile(rf"{_DOTTED}:{_DOTTED}\Z")
_MAX_SIZE = 1.0  # m: a printed tag larger than this is a typo
#: the coordinates a ``scene`` places a tag by: its position and its orientation as tf2's RPY (as the entries read)
PLACEMENT_COORDS = ("x", "y", "z", "yaw", "pitch", "roll")
#: the frame a ``scene`` places a tag in by default: the table top (the base frame's axes, its origin the table's
#: height ``table_z`` above the base's)
TABLE = "table"
_PLACEMENT_KEYS = (*PLACEMENT_COORDS, "frame")
_TEACH_KEYS = ("target", "approach", "duration", "noise")
_TARGET_KEYS = ("tag", "offset")
_MAX_REACH = 2.0  # m: an offset or a placement farther than this from its frame is a typo
_MAX_TEACH_DURATION = 120.0  # s
_MAX_TEACH_NOISE = 0.1  # m
#: the generic reward: the distance of the motion's end to ``teach.target`` (needs a ``teach`` section)
REACH_REWARD = "drgmm_core.sim.scoring:reach_reward"


class TaskFileError(DrgmmInputError):
    """A task file that cannot be read or breaks the schema; the message is one line naming the key path."""


class MissingTags(DrgmmInputError):
    """The poses lack tags a context needs.

    Parameters
    ----------
    missing : sequence of str
        The payloads missing, in the task's order (kept as the tuple ``missing``).
    """

    def __init__(self, missing: Sequence[str]) -> None:
        self.missing = tuple(missing)
        super().__init__(f"tag(s) {', '.join(self.missing)} not seen")


@dataclass(frozen=True)
class Tag:
    """A tracked object of the task: a printed QR code (its payload and size), or a pose another detector gives, as
    a TF frame or a ``geometry_msgs/PoseStamped`` topic.

    Attributes
    ----------
    name : str
        The name entries use (a QR code's payload).
    size : float or None
        A QR code's printed side without its quiet zone (m); None: not given (the detector's default).
    tf : str or None
        The TF frame whose pose is the object's.
    pose_topic : str or None
        The ``geometry_msgs/PoseStamped`` topic of the object's pose (relative names).
    """

    name: str
    size: float | None = None
    tf: str | None = None
    pose_topic: str | None = None

    @property
    def kind(self) -> str:
        """One of :data:`TAG_KINDS`."""
        return "tf" if self.tf is not None else "pose_topic" if self.pose_topic is not None else "qr"


@dataclass(frozen=True)
class Choice:
    """A discrete context value set by name (a parameter or a topic): feeding's food.

    Attributes
    ----------
    name : str
        The choice's name (also the name of the parameter that sets it).
    codes : mapping of str to float
        Value name -> the number the context carries.
    default : str
        The value before any is set.
    topic : str or None
        A ``std_msgs/String`` topic that sets it too (relative names), None for none.
    """

    name: str
    codes: Mapping[str, float]
    default: str
    topic: str | None = None

    def code(self, value: str | float) -> float:
        """The context value of ``value`` (a value name, or one of the codes).

        Parameters
        ----------
        value : str or float

        Returns
        -------
        float
        """
        if isinstance(value, str):
            if value not in self.codes:
                raise DrgmmInputError(f"{self.name}: {value!r} is not one of {', '.join(self.codes)}")
            return float(self.codes[value])
        if not isinstance(value, bool) and isinstance(value, (int, float)) and float(value) in self.codes.values():
            return float(value)
        raise DrgmmInputError(f"{self.name}: {value!r} is not one of {', '.join(self.codes)} (or their codes "
                              f"{', '.join(f'{c:g}' for c in self.codes.values())})")


@dataclass(frozen=True)
class Entry:
    """One context value: a quantity of a tag, or a choice.

    Attributes
    ----------
    name : str
    tag : str or None
        The payload of the tag measured (None for a choice).
    quantity : str or None
        One of :data:`QUANTITIES`.
    frame : str
        The reference frame: :data:`BASE` or another tag's payload (the quantity in that tag's frame).
    offset : tuple of float or None, shape (3,)
        The point measured, in the tag's frame (None: the tag's centre).
    about : tuple of float or None, shape (2,)
        The point (x, y in ``frame``) that ``angle_about`` turns about.
    to : str or None
        The other tag of ``distance``.
    choice : str or None
        The choice's name (None for a tag entry).
    """

    name: str
    tag: str | None = None
    quantity: str | None = None
    frame: str = BASE
    offset: tuple[float, float, float] | None = None
    about: tuple[float, float] | None = None
    to: str | None = None
    choice: str | None = None

    @property
    def tags(self) -> tuple[str, ...]:
        """The payloads this entry needs, in order (its tag, its frame's, the other tag of a distance)."""
        needed = [t for t in (self.tag, None if self.frame == BASE else self.frame, self.to) if t]
        return tuple(dict.fromkeys(needed))


@dataclass(frozen=True)
class Coordinate:
    """How a simulated scene sets one coordinate of a tag: a fixed value, a uniform draw from a range, or one of
    a few values, each as likely.

    Attributes
    ----------
    fixed : float or None
        The value (None: drawn).
    low, high : float or None
        The range drawn from (``low < high``).
    choices : tuple of float
        The values drawn from (empty: a range or fixed).
    """

    fixed: float | None = 0.0
    low: float | None = None
    high: float | None = None
    choices: tuple[float, ...] = ()

    @property
    def sampled(self) -> bool:
        """Whether each scene draws it."""
        return self.fixed is None

    def draw(self, rng: np.random.Generator) -> float:
        """A value: the fixed one (no draw), one uniform draw in the range, or one integer draw among the choices.

        Parameters
        ----------
        rng : numpy Generator

        Returns
        -------
        float
        """
        if self.fixed is not None:
            return float(self.fixed)
        if self.choices:
            return float(self.choices[int(rng.integers(len(self.choices)))])
        return float(rng.uniform(self.low, self.high))


@dataclass(frozen=True)
class Placement:
    """Where a simulated scene puts one tag (the ``scene`` section).

    Attributes
    ----------
    tag : str
        The tag's name.
    frame : str
        :data:`TABLE`, or a tag placed before it (the coordinates in that tag's frame).
    coords : mapping of str to Coordinate
        One per :data:`PLACEMENT_COORDS` (0 where the file gives none).
    """

    tag: str
    frame: str
    coords: Mapping[str, Coordinate]


@dataclass(frozen=True)
class Teach:
    """What the simulated teacher does in a scene (the ``teach`` section): it moves the tool from where the arm is
    to the target, through the approach waypoint when there is one, the tool's orientation held.

    Attributes
    ----------
    tag : str
        The tag whose pose the target is given in (a placed one).
    offset : tuple of float, shape (3,)
        The target in the tag's frame (m).
    approach : tuple of float or None, shape (3,)
        A waypoint before the target, from the target along the tag's axes (m); None: straight there.
    duration : tuple of float or None, shape (2,)
        The range (s) each demonstration's motion lasts (None: the simulated teacher's default).
    noise : float
        Standard deviation (m) of the teacher's miss of the target, on each axis.
    """

    tag: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    approach: tuple[float, float, float] | None = None
    duration: tuple[float, float] | None = None
    noise: float = 0.0


@dataclass(frozen=True)
class Robot:
    """The robot and tool a task is taught and acted with (references only: the nodes read the files).

    Attributes
    ----------
    params : str or None
        The robot's params file (the nodes' ``robot.yaml``: a shipped name or a path).
    urdf : str or None
        The URDF (a path; None: the robot_description topic or the params file's).
    tip_frame : str or None
        The URDF frame the tool is attached to.
    tool_frame : str or None
        The tool's frame.
    """

    params: str | None = None
    urdf: str | None = None
    tip_frame: str | None = None
    tool_frame: str | None = None


@dataclass(frozen=True)
class Task:
    """A validated task file (:func:`load_task`, :func:`parse_task`).

    Attributes
    ----------
    name : str
    entries : tuple of Entry
        The context entries, in the context's order.
    tags : mapping of str to Tag
        The tracked objects by name, in the file's order.
    choices : mapping of str to Choice
    description : str
    model : str or None
        The model (a shipped name or a path).
    robot : Robot
    reward : str or None
        ``module:function`` of the reward (syntax checked only).
    source : str
        Where it was read from (a path, or ``<string>``).
    scene : tuple of Placement
        The simulated scene (empty: none declared; the shipped tasks bring their own code).
    teach : Teach or None
        The simulated teacher's motion.
    """

    name: str
    entries: tuple[Entry, ...]
    tags: Mapping[str, Tag]
    choices: Mapping[str, Choice] = field(default_factory=dict)
    description: str = ""
    model: str | None = None
    robot: Robot = Robot()
    reward: str | None = None
    source: str = "<string>"
    scene: tuple[Placement, ...] = ()
    teach: Teach | None = None

    @property
    def context_names(self) -> tuple[str, ...]:
        """The context's names, in order."""
        return tuple(e.name for e in self.entries)

    @property
    def payloads(self) -> tuple[str, ...]:
        """The names of the task's tags, in the file's order."""
        return tuple(self.tags)

    def of_kind(self, *kinds: str) -> tuple[str, ...]:
        """The names of the tags of these kinds (:data:`TAG_KINDS`), in the file's order.

        Parameters
        ----------
        *kinds : str

        Returns
        -------
        tuple of str
        """
        return tuple(n for n, t in self.tags.items() if t.kind in kinds)

    def tag_sizes(self, default: float) -> dict[str, float]:
        """Payload -> printed size (m) of the QR tags, ``default`` where the file gives none.

        Parameters
        ----------
        default : float

        Returns
        -------
        dict of str to float
        """
        return {p: float(default if t.size is None else t.size) for p, t in self.tags.items() if t.kind == "qr"}

    def missing_tags(self, poses: Mapping[str, Any]) -> list[str]:
        """The payloads the context needs that ``poses`` lacks, in the task's order.

        Parameters
        ----------
        poses : mapping of str to array_like, shape (4, 4)

        Returns
        -------
        list of str
        """
        needed = dict.fromkeys(t for e in self.entries for t in e.tags)
        return [p for p in self.payloads if p in needed and p not in poses]

    def context_values(self, poses: Mapping[str, Any], choices: Mapping[str, str | float] | None = None
                       ) -> np.ndarray:
        """The context vector from tag poses and choices.

        Parameters
        ----------
        poses : mapping of str to array_like, shape (4, 4)
            Payload -> the tag's pose (homogeneous, the tag's centre, z out of its face) in the base frame.
        choices : mapping of str to str or float, optional
            Choice name -> value name (or code); a choice not given takes its default.

        Returns
        -------
        ndarray, shape (len(context),)
            The values, in the order of :attr:`context_names`.

        Raises
        ------
        MissingTags
            A tag the context needs is not in ``poses`` (``missing`` names them).
        """
        missing = self.missing_tags(poses)
        if missing:
            raise MissingTags(missing)
        choices = dict(choices or {})
        unknown = sorted(set(choices) - set(self.choices))
        if unknown:
            raise DrgmmInputError(f"task {self.name}: no choice {', '.join(map(repr, unknown))} (choices: "
                                  f"{', '.join(self.choices) or 'none'})")
        out = np.empty(len(self.entries))
        for i, e in enumerate(self.entries):
            if e.choice is not None:
                c = self.choices[e.choice]
                out[i] = c.code(choices.get(e.choice, c.default))
            else:
                out[i] = _quantity(e, poses)
        return out

    def context(self, poses: Mapping[str, Any], choices: Mapping[str, str | float] | None = None
                ) -> tuple[tuple[str, ...], np.ndarray]:
        """(names, values) of the context (:meth:`context_values`).

        Parameters
        ----------
        poses : mapping of str to array_like, shape (4, 4)
        choices : mapping of str to str or float, optional

        Returns
        -------
        names : tuple of str
        values : ndarray, shape (len(names),)
        """
        return self.context_names, self.context_values(poses, choices)


# ------------------------------------------------------------------------------------------------ the quantities
def _point(T: np.ndarray, offset) -> np.ndarray:
    """The point ``offset`` of a tag frame T (4 x 4), in T's parent frame."""
    return T[:3, 3] + T[:3, :3] @ np.asarray(offset, float) if offset is not None else T[:3, 3]


def _quantity(e: Entry, poses: Mapping[str, Any]) -> float:
    T = np.asarray(poses[e.tag], float)
    if e.quantity == "distance":
        return float(np.linalg.norm(_point(T, e.offset) - np.asarray(poses[e.to], float)[:3, 3]))
    F = None if e.frame == BASE else np.asarray(poses[e.frame], float)
    if e.quantity in ("yaw", "roll", "pitch"):
        R = T[:3, :3] if F is None else F[:3, :3].T @ T[:3, :3]
        from scipy.spatial.transform import Rotation

        yaw, pitch, roll = Rotation.from_matrix(R).as_euler("ZYX")  # R = Rz(yaw) Ry(pitch) Rx(roll), as tf2's RPY
        return float({"yaw": yaw, "pitch": pitch, "roll": roll}[e.quantity])
    p = _point(T, e.offset)
    if F is not None:
        p = F[:3, :3].T @ (p - F[:3, 3])
    if e.quantity == "angle_about":
        return float(math.atan2(p[1] - e.about[1], p[0] - e.about[0]))
    return float(p["xyz".index(e.quantity)])


# ------------------------------------------------------------------------------------------------ reading
def shipped_tasks() -> dict[str, Path]:
    """The shipped task files by name.

    Returns
    -------
    dict of str to Path
        Name -> file, for ``drgmm_core/tasks/<name>.task.yaml`` and ``drgmm_core/tasks/<name>/<name>.task.yaml``.
    """
    root = Path(str(resources.files("drgmm_core.tasks")))
    found = sorted(root.glob("*" + SUFFIX)) + sorted(root.glob("*/*" + SUFFIX))
    out: dict[str, Path] = {}
    for f in found:
        name = f.name[:-len(SUFFIX)]
        if f.parent == root or f.parent.name == name:
            out.setdefault(name, f)
    return out


def task_path(task: str | Path) -> Path:
    """The file of a task: a shipped name (``feeding``) or a path.

    Parameters
    ----------
    task : str or Path

    Returns
    -------
    Path
    """
    text = str(task).strip()
    if not text:
        raise TaskFileError("task: empty (a shipped name or a task file's path)")
    shipped = shipped_tasks()
    if isinstance(task, str) and text in shipped:
        return shipped[text]
    p = Path(text).expanduser()
    if p.is_file():
        return p
    raise TaskFileError(f"task {text!r}: no such file and no shipped task of that name (shipped: "
                        f"{', '.join(shipped) or 'none'})")


def load_task(task: str | Path) -> Task:
    """Read and validate a task file.

    Parameters
    ----------
    task : str or Path
        A shipped name (:func:`shipped_tasks`) or a file's path.

    Returns
    -------
    Task
    """
    path = task_path(task)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TaskFileError(f"{path}: cannot read: {exc}") from None
    return task_from_yaml(text, str(path))


def task_from_yaml(text: str, source: str = "<string>") -> Task:
    """Parse and validate a task file's text.

    Parameters
    ----------
    text : str
        The YAML.
    source : str
        Its name in errors.

    Returns
    -------
    Task
    """
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    try:
        data = YAML(typ="safe", pure=True).load(text)
    except YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise TaskFileError(f"{source}: not YAML{where}: {problem}") from None
    return parse_task(data, source)


def parse_task(data: Any, source: str = "<string>") -> Task:
    """Validate a task file's data (the YAML's top mapping).

    Parameters
    ----------
    data : Any
        The parsed YAML.
    source : str
        Its name in errors.

    Returns
    -------
    Task
    """
    return _Parser(source).task(data)


class _Parser:
    """The validation: every check raises one :class:`TaskFileError` line naming the key path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, problem: str):
        raise TaskFileError(f"{self.source}: {path}: {problem}" if path else f"{self.source}: {problem}")

    def mapping(self, value: Any, path: str, known: Sequence[str], required: Sequence[str] = ()) -> dict:
        if not isinstance(value, dict):
            self.fail(path, f"must be a mapping, got {_kind(value)}")
        for k in value:
            if not isinstance(k, str) or k not in known:
                self.fail(f"{path}.{k}" if path else str(k), f"unknown key (known: {', '.join(known)})")
        for k in required:
            if k not in value:
                self.fail(path, f"missing key {k!r}")
        return value

    def string(self, value: Any, path: str, pattern: re.Pattern | None = None, what: str = "") -> str:
        if not isinstance(value, str) or not value.strip():
            self.fail(path, f"must be a non-empty string, got {_kind(value)}")
        if pattern is not None and not pattern.match(value):
            self.fail(path, f"{value!r} is not {what}")
        return value

    def number(self, value: Any, path: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(path, f"must be a finite number, got {_kind(value)}")
        return float(value)

    def numbers(self, value: Any, path: str, n: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            self.fail(path, f"must be a list of {n} numbers, got {_kind(value)}")
        return tuple(self.number(v, f"{path}[{i}]") for i, v in enumerate(value))

    def task(self, data: Any) -> Task:
        d = self.mapping(data, "", _TOP_KEYS, ("task", "context"))
        name = self.string(d["task"], "task", _NAME, "a name (a letter, then letters, digits, _)")
        description = "" if d.get("description") is None else self.string(d["description"], "description")
        tags = self.tags(d.get("tags", {}))
        choices = self.choices(d.get("choices", {}))
        context = self.context(d["context"], tags, choices)
        model = None if d.get("model") is None else self.string(d["model"], "model")
        robot = self.robot(d.get("robot", {}))
        reward = None if d.get("reward") is None else self.string(
            d["reward"], "reward", _REWARD, "module:function (dotted module, a colon, a function name)")
        scene = self.scene(d.get("scene"), tags, context)
        teach = self.teach(d.get("teach"), scene)
        if reward == REACH_REWARD and teach is None:
            self.fail("reward", f"{REACH_REWARD} scores the distance to teach.target: declare a teach section")
        return Task(name, context, MappingProxyType(tags), MappingProxyType(choices), description, model, robot,
                    reward, self.source, scene, teach)

    def tags(self, value: Any) -> dict[str, Tag]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            self.fail("tags", f"must be a mapping of name -> {{size: m}} | {{tf: frame}} | {{pose_topic: topic}}, got "
                      f"{_kind(value)}")
        out: dict[str, Tag] = {}
        for name, spec in value.items():
            path = f"tags.{name}"
            self.string(name, path)
            if spec is None:
                out[name] = Tag(name)
                continue
            spec = self.mapping(spec, path, _TAG_KEYS)
            if len(spec) > 1:
                self.fail(path, f"one of size (a QR code), tf or pose_topic, not {' and '.join(spec)}")
            size = None if spec.get("size") is None else self.number(spec["size"], f"{path}.size")
            if size is not None and not 0.0 < size <= _MAX_SIZE:
                self.fail(f"{path}.size", f"{size:g} m is outside (0, {_MAX_SIZE:g}]")
            tf = None if "tf" not in spec else self.string(spec["tf"], f"{path}.tf", _FRAME, "a TF frame name")
            topic = None if "pose_topic" not in spec else self.string(spec["pose_topic"], f"{path}.pose_topic",
                                                                       _TOPIC, "a ROS topic name")
            out[name] = Tag(name, size, tf, topic)
        return out

    def choices(self, value: Any) -> dict[str, Choice]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            self.fail("choices", f"must be a mapping of name -> {{codes, default, topic}}, got {_kind(value)}")
        out: dict[str, Choice] = {}
        for name, spec in value.items():
            path = f"choices.{name}"
            self.string(name, path, _NAME, "a name (a letter, then letters, digits, _)")
            spec = self.mapping(spec, path, _CHOICE_KEYS, ("codes",))
            codes_in = spec["codes"]
            if not isinstance(codes_in, dict) or not codes_in:
                self.fail(f"{path}.codes", f"must be a non-empty mapping of value -> number, got {_kind(codes_in)}")
            codes = {self.string(k, f"{path}.codes"): self.number(v, f"{path}.codes.{k}")
                     for k, v in codes_in.items()}
            if len(set(codes.values())) != len(codes):
                self.fail(f"{path}.codes", "two values have the same code")
            default = spec.get("default", next(iter(codes)))
            if default not in codes:
                self.fail(f"{path}.default", f"{default!r} is not one of {', '.join(codes)}")
            topic = None if spec.get("topic") is None else self.string(
                spec["topic"], f"{path}.topic", _TOPIC, "a ROS topic name")
            out[name] = Choice(name, MappingProxyType(codes), default, topic)
        return out

    def context(self, value: Any, tags: dict, choices: dict) -> tuple[Entry, ...]:
        if not isinstance(value, list) or not value:
            self.fail("context", f"must be a non-empty list of entries, got {_kind(value)}")
        entries, names = [], set()
        for i, spec in enumerate(value):
            path = f"context[{i}]"
            spec = self.mapping(spec, path, _ENTRY_KEYS, ("name",))
            name = self.string(spec["name"], f"{path}.name", _NAME, "a name (a letter, then letters, digits, _)")
            if name in names:
                self.fail(f"{path}.name", f"{name!r} is given twice")
            names.add(name)
            if ("tag" in spec) == ("choice" in spec):
                self.fail(path, "needs exactly one source: 'tag' (with a quantity) or 'choice'")
            if "choice" in spec:
                extra = [k for k in spec if k not in ("name", "choice")]
                if extra:
                    self.fail(f"{path}.{extra[0]}", "not for a choice entry")
                choice = self.string(spec["choice"], f"{path}.choice")
                if choice not in choices:
                    self.fail(f"{path}.choice", f"{choice!r} is not one of the choices "
                              f"({', '.join(choices) or 'none declared'})")
                entries.append(Entry(name, choice=choice))
                continue
            entries.append(self.tag_entry(spec, path, name, tags))
        return tuple(entries)

    def declared_tag(self, value: Any, path: str, tags: dict) -> str:
        tag = self.string(value, path)
        if tag not in tags:
            self.fail(path, f"{tag!r} is not one of the tags ({', '.join(tags) or 'none declared'})")
        return tag

    def tag_entry(self, spec: dict, path: str, name: str, tags: dict) -> Entry:
        tag = self.declared_tag(spec["tag"], f"{path}.tag", tags)
        if "quantity" not in spec:
            self.fail(path, "missing key 'quantity'")
        quantity = spec["quantity"]
        if quantity not in QUANTITIES:
            self.fail(f"{path}.quantity", f"{quantity!r} is not one of {', '.join(QUANTITIES)}")
        frame = BASE if spec.get("frame") is None else self.string(spec["frame"], f"{path}.frame")
        if frame != BASE:
            if frame not in tags:
                self.fail(f"{path}.frame", f"{frame!r} is neither {BASE!r} nor one of the tags ({', '.join(tags)})")
            if frame == tag:
                self.fail(f"{path}.frame", f"{frame!r} is the entry's own tag")
        offset = None if spec.get("offset") is None else self.numbers(spec["offset"], f"{path}.offset", 3)
        about = to = None
        if quantity == "angle_about":
            if "about" not in spec:
                self.fail(path, "missing key 'about' (the point [x, y] the angle turns about) for angle_about")
            about = self.numbers(spec["about"], f"{path}.about", 2)
        elif "about" in spec:
            self.fail(f"{path}.about", f"only for angle_about, not {quantity}")
        if quantity == "distance":
            if "to" not in spec:
                self.fail(path, "missing key 'to' (the other tag) for distance")
            to = self.declared_tag(spec["to"], f"{path}.to", tags)
            if to == tag:
                self.fail(f"{path}.to", f"{to!r} is the entry's own tag")
            if frame != BASE:
                self.fail(f"{path}.frame", "a distance is the same in every frame: leave frame out")
        elif "to" in spec:
            self.fail(f"{path}.to", f"only for distance, not {quantity}")
        if quantity in ("yaw", "roll", "pitch") and offset is not None:
            self.fail(f"{path}.offset", f"an offset moves a point; {quantity} is the tag's orientation")
        return Entry(name, tag, quantity, frame, offset, about, to)

    def scene(self, value: Any, tags: dict, entries: tuple[Entry, ...]) -> tuple[Placement, ...]:
        if value is None:
            return ()
        if not isinstance(value, dict) or not value:
            self.fail("scene", f"must be a mapping of tag -> its placement, got {_kind(value)}")
        out: list[Placement] = []
        for tag, spec in value.items():
            path = f"scene.{tag}"
            self.declared_tag(tag, path, tags)
            if tags[tag].kind != "qr":
                self.fail(path, f"a {tags[tag].kind} tag: the simulated camera draws QR codes only")
            spec = self.mapping({} if spec is None else spec, path, _PLACEMENT_KEYS)
            frame = TABLE if spec.get("frame") is None else self.string(spec["frame"], f"{path}.frame")
            placed = [p.tag for p in out]
            if frame != TABLE and frame not in placed:
                self.fail(f"{path}.frame", f"{frame!r} is neither {TABLE!r} nor a tag placed before it "
                          f"({', '.join(placed) or 'none'})")
            coords = {c: self.coordinate(spec.get(c), f"{path}.{c}") for c in PLACEMENT_COORDS}
            pitch = coords["pitch"]
            if any(abs(v) >= math.pi / 2 for v in (pitch.fixed, pitch.low, pitch.high, *pitch.choices)
                   if v is not None):
                self.fail(f"{path}.pitch", "must stay inside (-pi/2, pi/2) (tf2's RPY: a tag turned over is a roll)")
            out.append(Placement(tag, frame, MappingProxyType(coords)))
        placed = {p.tag for p in out}
        for e in entries:
            for t in e.tags:
                if t not in placed:
                    self.fail("scene", f"tag {t!r} (context entry {e.name!r}) is not placed")
        for p in out:  # the simulator recovers a scene from its true context: every drawn coordinate is measured
            measured_in = BASE if p.frame == TABLE else p.frame
            for c, coord in p.coords.items():
                if coord.sampled and not any(e.tag == p.tag and e.quantity == c and e.frame == measured_in
                                             for e in entries):
                    self.fail(f"scene.{p.tag}.{c}", f"drawn, but no context entry measures it ({{tag: {p.tag}, "
                              f"quantity: {c}, frame: {measured_in}}}): the context must determine the scene")
        return tuple(out)

    def coordinate(self, value: Any, path: str) -> Coordinate:
        if value is None:
            return Coordinate()
        if isinstance(value, list):
            if len(value) != 2:
                self.fail(path, f"a range is [low, high], got {_kind(value)}")
            low, high = (self.number(v, f"{path}[{i}]") for i, v in enumerate(value))
            if not low < high:
                self.fail(path, f"a range [low, high] needs low < high, got [{low:g}, {high:g}] (a number fixes it)")
            c = Coordinate(None, low, high)
        elif isinstance(value, dict):
            self.mapping(value, path, ("choices",), ("choices",))
            values = value["choices"]
            if not isinstance(values, list) or not values:
                self.fail(f"{path}.choices", f"must be a non-empty list of numbers, got {_kind(values)}")
            c = Coordinate(None, choices=tuple(self.number(v, f"{path}.choices[{i}]") for i, v in enumerate(values)))
        else:
            c = Coordinate(self.number(value, path))
        if path.rsplit(".", 1)[-1] in ("x", "y", "z") and any(
                abs(v) > _MAX_REACH for v in (c.fixed, c.low, c.high, *c.choices) if v is not None):
            self.fail(path, f"more than {_MAX_REACH:g} m from its frame")
        if path.rsplit(".", 1)[-1] in ("yaw", "roll", "pitch") and c.sampled and any(
                not -math.pi < v <= math.pi for v in (c.low, c.high, *c.choices) if v is not None):
            self.fail(path, "a drawn angle must stay inside (-pi, pi] (the measured context wraps there: 3.2 reads "
                      "as -3.08)")
        return c

    def teach(self, value: Any, scene: tuple[Placement, ...]) -> Teach | None:
        if value is None:
            return None
        if not scene:
            self.fail("teach", "needs a scene section (the teacher moves to a placed tag)")
        d = self.mapping(value, "teach", _TEACH_KEYS, ("target",))
        target = self.mapping(d["target"], "teach.target", _TARGET_KEYS, ("tag",))
        tag = self.string(target["tag"], "teach.target.tag")
        placed = [p.tag for p in scene]
        if tag not in placed:
            self.fail("teach.target.tag", f"{tag!r} is not one of the placed tags ({', '.join(placed)})")
        offset = (0.0, 0.0, 0.0) if target.get("offset") is None else self.point(target["offset"],
                                                                                 "teach.target.offset")
        approach = None if d.get("approach") is None else self.point(d["approach"], "teach.approach")
        duration = None
        if d.get("duration") is not None:
            raw = d["duration"]
            lo, hi = self.numbers(raw, "teach.duration", 2) if isinstance(raw, list) else \
                (self.number(raw, "teach.duration"),) * 2
            if not 0.0 < lo <= hi <= _MAX_TEACH_DURATION:
                self.fail("teach.duration", f"[{lo:g}, {hi:g}] s is not a range inside (0, {_MAX_TEACH_DURATION:g}]")
            duration = (lo, hi)
        noise = 0.0 if d.get("noise") is None else self.number(d["noise"], "teach.noise")
        if not 0.0 <= noise <= _MAX_TEACH_NOISE:
            self.fail("teach.noise", f"{noise:g} m is outside [0, {_MAX_TEACH_NOISE:g}]")
        return Teach(tag, offset, approach, duration, noise)

    def point(self, value: Any, path: str) -> tuple[float, float, float]:
        p = self.numbers(value, path, 3)
        if float(np.linalg.norm(p)) > _MAX_REACH:
            self.fail(path, f"more than {_MAX_REACH:g} m from its tag")
        return p

    def robot(self, value: Any) -> Robot:
        if value is None:
            return Robot()
        d = self.mapping(value, "robot", _ROBOT_KEYS)
        return Robot(**{k: None if d.get(k) is None else self.string(d[k], f"robot.{k}") for k in _ROBOT_KEYS})


def _kind(value: Any) -> str:
    """A value as an error shows it: its YAML kind, and short scalars themselves."""
    if value is None:
        return "nothing"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return f"{type(value).__name__} {value!r}"[:60]
