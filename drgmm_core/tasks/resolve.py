"""What a task decides for the nodes that take ``task:=NAME|FILE``: its model file, its robot's tip and tool frames,
its context entries' names; and the checks that an explicit setting agrees with it.

One resolver for every node and tool (policy, learner, teach, ``drgmm act``, ``drgmm context pub``): a node with
``task`` empty behaves as without a task; with one, what the task declares becomes the default and a setting that
contradicts it is refused with one :class:`~drgmm_core.tasks.task_file.TaskFileError` line naming both.
ROS-free.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from ..errors import DrgmmInputError
from ..settings import Setting
from .task_file import Task, TaskFileError, load_task

#: the ``task`` setting of the nodes and tools that take one (policy, learner, teach): declared once here
TASK = Setting("task", str, "", "The task (docs/tasks.md): a shipped task's name (feeding, peg) or a task file's "
               "path; what it declares (its model, robot.tip_frame and robot.tool_frame, its context's names) is the "
               "default, and a setting or model that contradicts it is refused at start. Empty = no task.",
               read_only=True)


@dataclass(frozen=True)
class TaskDefaults:
    """What a task decides (all None without a task: :func:`resolve_task` of ``""``).

    Attributes
    ----------
    task : Task or None
    model : Path or None
        The task's model file: a shipped model of that name, else a path (relative to the task file's folder).
    tip_frame : str or None
    tool_frame : str or None
    context_names : tuple of str or None
    """

    task: Task | None = None
    model: Path | None = None
    tip_frame: str | None = None
    tool_frame: str | None = None
    context_names: tuple[str, ...] | None = None

    @property
    def name(self) -> str:
        """The task's name ('' without one)."""
        return "" if self.task is None else self.task.name

    def frames(self) -> dict[str, str]:
        """The robot frames the task gives.

        Returns
        -------
        dict of str to str
            ``tip_frame`` / ``tool_frame`` -> value, those the task names.
        """
        return {k: v for k, v in (("tip_frame", self.tip_frame), ("tool_frame", self.tool_frame)) if v is not None}

    def check_frames(self, values: dict[str, Any]) -> None:
        """Refuse a ``tip_frame`` / ``tool_frame`` value other than the task's.

        Parameters
        ----------
        values : dict of str to Any
            The settings as given (name -> value).
        """
        for key, want in self.frames().items():
            if key in values and values[key] != want:
                raise TaskFileError(f"{key} {values[key]!r} contradicts task {self.name}'s robot.{key} {want!r} "
                                    f"({self.task.source})")

    def check_context_names(self, names: Sequence[str], what: str) -> None:
        """Refuse context names other than the task's.

        Parameters
        ----------
        names : sequence of str
            The names ``what`` has (a model's ``context_names_``, a message's names).
        what : str
            What has them, for the error (``model /x/y.npz``).
        """
        if self.context_names is not None and tuple(names) != self.context_names:
            raise TaskFileError(f"{what}: context [{', '.join(names)}] is not task {self.name}'s context "
                                f"[{', '.join(self.context_names)}] ({self.task.source})")

    def check_context_values(self, values: Sequence[float]) -> None:
        """Refuse a context given as values whose count is not the task's.

        Parameters
        ----------
        values : sequence of float, shape (n_context,)
        """
        if self.context_names is not None and len(values) != len(self.context_names):
            raise TaskFileError(f"context of {len(values)} value(s) for task {self.name}, whose context has "
                                f"{len(self.context_names)} ([{', '.join(self.context_names)}])")

    def name_context(self, values: Sequence[float], names: Sequence[str] = ()) -> tuple[str, ...]:
        """The names of a context given as values: the task's, checked against the values' count and the names
        given (a tool's ``--names``); without a task the names given.

        Parameters
        ----------
        values : sequence of float, shape (n_context,)
        names : sequence of str
            The names given ('' none).

        Returns
        -------
        tuple of str
        """
        if self.context_names is None:
            return tuple(names)
        self.check_context_values(values)
        if names:
            self.check_context_names(names, "--names")
        return self.context_names

    def model_path(self, given: str | Path = "") -> Path | None:
        """The model file to use: ``given`` when set (its context is checked on load: :meth:`check_model`), else the
        task's.

        Parameters
        ----------
        given : str or Path
            The explicit model path ('' none).

        Returns
        -------
        Path or None
            None: neither (the caller's own default).
        """
        if str(given):
            return Path(given).expanduser().resolve()
        return self.model

    def check_model(self, model: Any, path: str | Path) -> None:
        """Refuse a model (a :class:`~drgmm_core.model.DrGmmModel`) whose context names are not the task's.

        Parameters
        ----------
        model : DrGmmModel
        path : str or Path
            Its file, for the error.
        """
        self.check_context_names(list(getattr(model, "context_names_", None) or ()), f"model {path}")


def model_file(task: Task) -> Path | None:
    """The file of a task's ``model``: a shipped model's name (:mod:`drgmm_core.experiments.shipped`), else a path,
    relative to the task file's folder when not absolute.

    Parameters
    ----------
    task : Task

    Returns
    -------
    Path or None
        None: the task names no model.
    """
    if task.model is None:
        return None
    from drgmm_core.experiments.shipped import NAMES, path_of

    if task.model in NAMES:
        return path_of(task.model).resolve()
    p = Path(task.model).expanduser()
    if not p.is_absolute():
        if task.source.startswith("<"):
            raise TaskFileError(f"{task.source}: model: {task.model!r} is a relative path of a task not read from a "
                                "file")
        p = Path(task.source).parent / p
    return p.resolve()


def check_tool_offset(tool_frame: str, tool_offset: Sequence[float], default_frame: str,
                      default_offset: Sequence[float]) -> None:
    """Refuse a tool frame other than the default tool's that keeps the default tool's offset.

    A ``tool_offset`` belongs to its frame: a task's ``robot.tool_frame`` or a ``tool_frame`` parameter naming
    another tool with the offset left at its default (the spoon's) would plan for the spoon. The default offset
    under another frame is taken as not given (give zeros to control the tip itself).

    Parameters
    ----------
    tool_frame : str
    tool_offset : sequence of float, shape (6,)
        [x, y, z, roll, pitch, yaw] as given.
    default_frame : str
        The default tool's frame.
    default_offset : sequence of float, shape (6,)
        The default tool's offset.

    Raises
    ------
    DrgmmInputError
        One line naming the frame.
    """
    if tool_frame != default_frame and [float(v) for v in tool_offset] == [float(v) for v in default_offset]:
        raise DrgmmInputError(f"tool_frame {tool_frame!r} has no tool_offset: give it (zeros = the tip)")


def resolve_task(task: str | Path | Task) -> TaskDefaults:
    """What a task decides.

    Parameters
    ----------
    task : str, Path or Task
        A shipped task's name, a task file's path, a loaded task, or '' (no task).

    Returns
    -------
    TaskDefaults

    Raises
    ------
    TaskFileError
        The task cannot be read or breaks the schema (one line).
    """
    if not isinstance(task, Task):
        if not str(task).strip():
            return TaskDefaults()
        task = load_task(task)
    return TaskDefaults(task, model_file(task), task.robot.tip_frame, task.robot.tool_frame, task.context_names)
