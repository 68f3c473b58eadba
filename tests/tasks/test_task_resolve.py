"""The task resolver (drgmm_core.tasks.resolve): what a task decides for the nodes, and each contradiction one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from drgmm_core.experiments.shipped import path_of
from drgmm_core.model import DrGmmModel
from drgmm_core.errors import DrgmmInputError
from drgmm_core.tasks.feeding import SPOON_FRAME, SPOON_TOOL_OFFSET
from drgmm_core.tasks.resolve import TASK, TaskDefaults, check_tool_offset, resolve_task
from drgmm_core.tasks.task_file import TaskFileError, load_task, shipped_tasks

FEEDING_NAMES = ("soup_x", "soup_y", "apple_x", "apple_y", "head_x", "head_y", "choice")

TASK_TEXT = """\
task: reach
tags:
  box: {size: 0.06}
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_y, tag: box, quantity: y}
model: MODEL
robot:
  tip_frame: tool0
  tool_frame: gripper
"""


def _task_file(tmp_path: Path, model: str) -> Path:
    f = tmp_path / "tasks" / "reach.task.yaml"
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(TASK_TEXT.replace("MODEL", model))
    return f


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_no_task_decides_nothing():
    d = resolve_task("")
    assert d == TaskDefaults() and d.name == "" and d.frames() == {}
    assert d.model_path("") is None
    d.check_frames({"tip_frame": "anything", "tool_frame": "x"})
    d.check_context_names(["a", "b"], "model m")
    d.check_context_values([1.0])
    assert TASK.default == "" and TASK.read_only


def test_shipped_feeding():
    d = resolve_task("feeding")
    assert d.name == "feeding" and d.context_names == FEEDING_NAMES
    assert d.model == path_of("feeding").resolve() and d.model.is_file()
    assert d.frames() == {"tip_frame": "panda_hand_tcp", "tool_frame": SPOON_FRAME}
    assert d.model_path("") == d.model
    d.check_model(DrGmmModel.load(d.model), d.model)  # the shipped model is the task's


def test_shipped_peg_names_its_model_and_feedings_robot():
    """The Panda holds the peg where feeding holds its spoon: the same robot file and frames."""
    d = resolve_task("peg")
    assert d.context_names == ("s1", "s2") and d.model == path_of("peg_robot").resolve()
    assert d.frames() == resolve_task("feeding").frames() == {"tip_frame": "panda_hand_tcp", "tool_frame": SPOON_FRAME}
    assert d.task.robot == resolve_task("feeding").task.robot


@pytest.mark.parametrize("name", sorted(shipped_tasks()))
def test_every_shipped_task_names_a_shipped_model_of_its_own_context(name):
    """`ros2 launch drgmm_bringup drgmm.launch.py task:=NAME` starts the policy and the learner on the task's model:
    it exists and its context entries are the task's (the planar `peg` model is not the Panda's peg task's)."""
    d = resolve_task(name)
    assert d.model is not None and d.model.is_file(), d.model
    model = DrGmmModel.load(d.model)
    d.check_model(model, d.model)
    assert tuple(model.context_names_) == d.context_names


def test_a_loaded_task_and_a_file_path(tmp_path):
    f = _task_file(tmp_path, "models/reach.npz")
    for given in (str(f), f, load_task(f)):
        d = resolve_task(given)
        assert d.model == (f.parent / "models" / "reach.npz").resolve()  # relative to the task file
        assert d.frames() == {"tip_frame": "tool0", "tool_frame": "gripper"}
        assert d.context_names == ("box_x", "box_y")


def test_absolute_model_path_and_explicit_model_wins(tmp_path):
    model = tmp_path / "elsewhere" / "m.npz"
    d = resolve_task(_task_file(tmp_path, str(model)))
    assert d.model == model.resolve()
    assert d.model_path(str(tmp_path / "other.npz")) == (tmp_path / "other.npz").resolve()


def test_unknown_task_is_one_line():
    with pytest.raises(TaskFileError) as exc:
        resolve_task("no_such_task")
    assert "no such file and no shipped task" in _one_line(exc)


def test_frame_contradiction_names_both(tmp_path):
    d = resolve_task(_task_file(tmp_path, "m.npz"))
    d.check_frames({"tip_frame": "tool0", "tool_frame": "gripper"})
    with pytest.raises(TaskFileError) as exc:
        d.check_frames({"tip_frame": "tool0", "tool_frame": "spoon"})
    line = _one_line(exc)
    assert "tool_frame 'spoon'" in line and "robot.tool_frame 'gripper'" in line and "task reach" in line
    with pytest.raises(TaskFileError) as exc:
        resolve_task("feeding").check_frames({"tip_frame": "tool0"})
    assert "tip_frame 'tool0'" in _one_line(exc) and "'panda_hand_tcp'" in str(exc.value)


def test_model_context_contradiction_names_both():
    peg_model = DrGmmModel.load(path_of("peg"))
    with pytest.raises(TaskFileError) as exc:
        resolve_task("feeding").check_model(peg_model, path_of("peg"))
    line = _one_line(exc)
    assert f"model {path_of('peg')}" in line and "goal_angle" in line and "soup_x" in line


def test_context_names_and_values_checked():
    d = resolve_task("feeding")
    d.check_context_names(FEEDING_NAMES, "drgmm/context")
    with pytest.raises(TaskFileError) as exc:
        d.check_context_names(FEEDING_NAMES[:6], "drgmm/context")
    assert _one_line(exc).startswith("drgmm/context: context [soup_x")
    d.check_context_values([0.0] * 7)
    with pytest.raises(TaskFileError) as exc:
        d.check_context_values([0.0] * 6)
    assert "6 value(s) for task feeding" in _one_line(exc) and "has 7" in str(exc.value)


def test_relative_model_of_a_task_not_from_a_file():
    from drgmm_core.tasks.task_file import task_from_yaml

    with pytest.raises(TaskFileError) as exc:
        resolve_task(task_from_yaml(TASK_TEXT.replace("MODEL", "m.npz")))
    assert "relative path" in _one_line(exc)


def test_another_tool_frame_with_the_spoons_offset_is_refused_in_one_line(tmp_path):
    """A task (or parameter) naming tool frame 'gripper' and no tool_offset would plan for the spoon: refused,
    naming the frame; an offset given (zeros = the tip) or the spoon's own frame passes."""
    d = resolve_task(_task_file(tmp_path, "feeding"))
    with pytest.raises(DrgmmInputError) as exc:
        check_tool_offset(d.tool_frame, SPOON_TOOL_OFFSET, SPOON_FRAME, SPOON_TOOL_OFFSET)
    assert _one_line(exc) == "tool_frame 'gripper' has no tool_offset: give it (zeros = the tip)"
    check_tool_offset(d.tool_frame, [0.0] * 6, SPOON_FRAME, SPOON_TOOL_OFFSET)
    check_tool_offset(d.tool_frame, [0.05, 0.0, 0.1, 0.0, 0.0, 0.0], SPOON_FRAME, SPOON_TOOL_OFFSET)
    check_tool_offset(SPOON_FRAME, SPOON_TOOL_OFFSET, SPOON_FRAME, SPOON_TOOL_OFFSET)
