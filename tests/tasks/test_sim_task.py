"""The task ``drgmm teach-sim`` and ``drgmm demo`` run (drgmm_ros/bringup.py sim_task, robot_from_params_file;
drgmm_core/sim/camera.py shipped_kind): the shipped code only for the shipped file, the task's robot file for the
nodes and the teacher, and the teacher's joint states in the order their names say (drgmm_ros/teach_sim.py
named_path). ROS-free."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.sim.camera import FeedingScenes, scenes_for, shipped_kind
from drgmm_core.sim.task_scene import TaskScenes
from drgmm_core.tasks.feeding import feeding_robot
from drgmm_core.tasks.task_file import shipped_tasks
from drgmm_ros import bringup
from drgmm_ros.resources import params_file
from drgmm_ros.teach_sim import named_path

CONFIG = params_file("robot").parent

# a user's task named as a shipped one, with its own scene and teach sections
OWN_FEEDING = """
task: feeding
tags:
  box: {size: 0.06}
scene:
  box: {x: [0.45, 0.60], y: [-0.10, 0.05]}
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_y, tag: box, quantity: y}
teach:
  target: {tag: box, offset: [0.0, 0.0, 0.10]}
reward: drgmm_core.sim.scoring:reach_reward
"""


def test_the_shipped_code_runs_only_the_shipped_file(tmp_path):
    assert shipped_kind("feeding") == "feeding" and shipped_kind(str(shipped_tasks()["peg"])) == "peg"
    own = tmp_path / "feeding.task.yaml"
    own.write_text(OWN_FEEDING)
    assert shipped_kind(str(own)) is None
    assert isinstance(scenes_for("feeding"), FeedingScenes)
    assert isinstance(scenes_for(str(own)), TaskScenes)  # its own scene, not the shipped plates
    copy = tmp_path / "peg.task.yaml"  # the shipped peg's text in a user's file: no scene section of its own
    copy.write_text(shipped_tasks()["peg"].read_text())
    with pytest.raises(DrgmmInputError, match="no simulated scene for task 'peg'"):
        scenes_for(str(copy))


def test_sim_task_kinds_and_arguments(tmp_path):
    run = bringup.sim_task("feeding", "demo", ("scene", "reward"), CONFIG)
    assert (run.kind, run.arg, run.robot_file) == ("feeding", "feeding", CONFIG / bringup.ROBOT_FILE)
    run = bringup.sim_task(str(shipped_tasks()["peg"]), "teach-sim", ("scene", "teach"), CONFIG)
    assert (run.kind, run.arg) == ("peg", "peg")
    own = tmp_path / "feeding.task.yaml"
    own.write_text(OWN_FEEDING)
    run = bringup.sim_task(str(own), "teach-sim", ("scene", "teach"), CONFIG)
    assert (run.kind, run.arg, run.task.name) == ("file", str(own.resolve()), "feeding")
    copy = tmp_path / "peg.task.yaml"
    copy.write_text(shipped_tasks()["peg"].read_text())
    with pytest.raises(DrgmmInputError, match=r"has no scene and teach sections \(not the shipped peg"):
        bringup.sim_task(str(copy), "teach-sim", ("scene", "teach"), CONFIG)


def test_sim_task_takes_the_tasks_robot_file(tmp_path):
    (tmp_path / "arm.yaml").write_text(
        '/**/*:\n  ros__parameters:\n    tip_frame: "panda_link8"\n    tool_frame: "probe"\n'
        '    tool_offset: [0.0, 0.0, 0.2, 0.0, 0.0, 0.0]\n'
        '    joint_names: [panda_joint7, panda_joint6, panda_joint5, panda_joint4, panda_joint3, panda_joint2, '
        'panda_joint1]\n')
    task = tmp_path / "probe.task.yaml"
    task.write_text(OWN_FEEDING.replace("task: feeding", "task: probe")
                    + "robot: {params: arm.yaml, tool_frame: probe}\n")
    run = bringup.sim_task(str(task), "demo", ("scene", "reward"), CONFIG)
    assert run.robot_file == tmp_path / "arm.yaml"
    robot, xml = bringup.robot_from_params_file(run.robot_file)
    assert robot.frame == "probe" and list(robot.joint_names)[0] == "panda_joint7" and "<robot" in xml
    bad = tmp_path / "bad.task.yaml"
    bad.write_text(task.read_text().replace("tool_frame: probe", "tool_frame: spoon"))
    with pytest.raises(DrgmmInputError, match="contradicts task probe's robot.tool_frame 'spoon'"):
        bringup.sim_task(str(bad), "demo", ("scene", "reward"), CONFIG)


def test_the_shipped_robot_file_is_the_feeding_robot():
    robot, _ = bringup.robot_from_params_file(CONFIG / bringup.ROBOT_FILE)
    spoon = feeding_robot()
    assert list(robot.joint_names) == list(spoon.joint_names) and robot.frame == spoon.frame
    q = spoon.q_home
    for mine, theirs in zip(robot.fk(q), spoon.fk(q)):
        assert np.allclose(mine, theirs, atol=1e-9)


def test_demos_from_bag_reads_robot_yaml_as_the_nodes_do():
    """``drgmm demos from-bag`` without robot options: the arm of robot.yaml, read by bringup's one reader."""
    import argparse

    from drgmm_ros.cli.teach import _bag_robot

    robot = _bag_robot(argparse.Namespace(urdf=None, tip_frame=None, joint_names=None, tool_offset=None,
                                          q_home=None))
    nodes, _ = bringup.robot_from_params_file(CONFIG / bringup.ROBOT_FILE)
    assert list(robot.joint_names) == list(nodes.joint_names) and robot.frame == nodes.frame
    for mine, theirs in zip(robot.fk(robot.q_home), nodes.fk(robot.q_home)):
        assert np.allclose(mine, theirs, atol=1e-9)
    assert bringup.robot_params(CONFIG / bringup.ROBOT_FILE)["joint_names"] == list(robot.joint_names)


def test_joint_states_name_each_value_by_its_joint(tmp_path):
    (tmp_path / "arm.yaml").write_text(
        '/**/*:\n  ros__parameters:\n    joint_names: [panda_joint3, panda_joint1, panda_joint2, panda_joint4, '
        'panda_joint5, panda_joint6, panda_joint7]\n')
    robot, _ = bringup.robot_from_params_file(tmp_path / "arm.yaml")
    m = robot.model
    q = np.arange(3 * robot.nq, dtype=float).reshape(3, robot.nq)
    named = named_path(robot, q)
    for k, name in enumerate(robot.joint_names):
        assert np.array_equal(named[:, k], q[:, m.joints[m.getJointId(name)].idx_q])
    assert not np.array_equal(named, q)  # the names' order is not the model's here


def test_teach_sim_prints_the_summary_of_the_resolved_kind(monkeypatch, capsys):
    """``--task path/to/peg.task.yaml`` is peg: the peg lines, not the feeding branch's foods."""
    import argparse

    from drgmm_ros import env, teach_sim

    row = {"demo": 1, "label": 0, "message": "kept", "context_error_rad": 0.001, "ok": True}
    summary = {"task": "peg", "kind": "peg", "n_demos": 1, "requested": 1, "out": "d.npz", "saved": True,
               "save_message": "saved 1", "wall_s": 1.0, "context_error_max_rad": 0.001, "rows": [row]}
    monkeypatch.setattr(env, "configure", lambda: None)
    monkeypatch.setattr(teach_sim, "run_teach_sim", lambda *a, **k: summary)
    args = argparse.Namespace(demos=1, out="d.npz", seed=0, json=False, task=str(shipped_tasks()["peg"]))
    assert teach_sim.cmd_teach_sim(args) == 0
    out = capsys.readouterr().out
    assert "component 0 kept" in out and "peg_model.npz" in out


MIXED = """
task: turned_box
tags:
  box: {size: 0.06}
scene:
  box: {x: [0.45, 0.60], yaw: [-3.0, 3.0]}
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_yaw, tag: box, quantity: yaw}
teach:
  target: {tag: box, offset: [0.0, 0.0, 0.10]}
reward: drgmm_core.sim.scoring:reach_reward
"""


def test_a_task_files_context_error_is_per_entry_in_its_unit(monkeypatch, capsys):
    """teach-sim's printed summary of a task file names each entry's error with its unit (the errors:
    tests/tasks/test_context_errors.py)."""
    import argparse

    from ruamel.yaml import YAML

    from drgmm_core.tasks.context_errors import entry_error_summary, entry_errors, entry_units
    from drgmm_core.tasks.task_file import parse_task
    from drgmm_ros import env, teach_sim

    task = parse_task(YAML(typ="safe").load(MIXED))
    err = entry_errors(task, [0.502, -3.13], [0.500, 3.13])
    rows = [{"demo": 1, "message": "kept", "ok": True, "context_errors": err},
            {"demo": 2, "message": "kept", "ok": True, "context_errors": {"box_x": 0.004, "box_yaw": 0.001}},
            {"demo": 3, "message": "refused", "ok": False, "context_errors": {"box_x": 9.0, "box_yaw": 9.0}}]
    s = entry_error_summary(entry_units(task), [r["context_errors"] for r in rows if r["ok"]])
    summary = {"task": "/t/turned_box.task.yaml", "kind": "file", "n_demos": 2, "requested": 3, "out": "d.npz",
               "saved": True, "save_message": "saved 2", "wall_s": 1.0, "context_errors": s, "rows": rows}
    monkeypatch.setattr(env, "configure", lambda: None)
    monkeypatch.setattr(teach_sim, "run_teach_sim", lambda *a, **k: summary)
    args = argparse.Namespace(demos=3, out="d.npz", seed=0, json=False, task="/t/turned_box.task.yaml")
    assert teach_sim.cmd_teach_sim(args) == 1
    out = capsys.readouterr().out
    assert "demo 2 kept (perceived within box_x 0.0040 m, box_yaw 0.0010 rad)" in out
    assert "contexts within box_x 0.0040 m, box_yaw 0.0232 rad of the scenes" in out
