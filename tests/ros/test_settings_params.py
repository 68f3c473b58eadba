"""The ROS side of the settings tables: the shipped params files are the tables' output (comments included), and
every parameter a node declares is a row of its table, with the table's description, range and read-only flag."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

import rosutil
from drgmm_core.settings import SettingsTable

CONFIG = Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "drgmm_bringup" / "config"


def test_the_shipped_params_files_are_generated_from_the_tables():
    from drgmm_ros import params_yaml

    assert params_yaml.differences() == {}, "run tools/params_yaml.py --write"
    for name in params_yaml.FILES:  # and ROS reads them back as the tables' defaults
        f = params_yaml.FILES[name]
        (key,) = yaml.safe_load((CONFIG / name).read_text())
        values = rosutil._dotted(yaml.safe_load((CONFIG / name).read_text())[key]["ros__parameters"])
        table = SettingsTable(name, [s for t in f.tables() for s in t])
        assert list(values) == list(table.names)
        assert {k: table.check_value(k, v) for k, v in values.items()} == table.defaults()


@pytest.mark.parametrize("module, cls, files", [
    ("policy_node", "PolicyNode", ("robot.yaml", "policy.yaml")),
    ("learner_node", "LearnerNode", ("learner.yaml",)),
    ("teach_node", "TeachNode", ("robot.yaml", "teach.yaml")),
    ("perception_node", "PerceptionNode", ("perception.yaml",)),
    ("camera_sim_node", "CameraSimNode", ("camera_sim.yaml",)),
    ("executor_sim_node", "ExecutorSimNode", ("robot.yaml", "executor_sim.yaml")),
    ("context_node", "ContextNode", ("context.yaml",)),
])
def test_every_declared_parameter_is_a_row_of_the_nodes_tables(module, cls, files, tmp_path):
    from drgmm_core.experiments.shipped import path_of
    from drgmm_ros import params_yaml

    tables = [t for name in files for t in params_yaml.FILES[name].tables()]
    rows = {s.name: s for t in tables for s in t}
    extra = ["-p", f"model_path:={path_of('feeding')}", "-p", f"out_dir:={tmp_path / 'learner'}"] \
        if module == "learner_node" else ["-p", "autostart:=false"]
    if module == "context_node":  # a task it serves, without choices (those are declared from the task file)
        task = tmp_path / "cup.task.yaml"
        task.write_text("task: cup\ntags:\n  cup: {tf: cup_link}\n"
                        "context:\n  - {name: cup_x, tag: cup, quantity: x}\n")
        extra = ["-p", f"task:={task}"]
    first, *rest = files
    more = [a for f in rest for a in ("--params-file", str(CONFIG / f))]
    key = yaml.safe_load((CONFIG / first).read_text())
    _, desc = rosutil.describe_parameters(module, cls, CONFIG / first, next(iter(key)), *more, *extra)
    assert set(desc) == set(rows)
    for name, d in desc.items():
        s = rows[name]
        assert d["description"] == s.summary(), name
        assert d["read_only"] == s.read_only, name
        numeric = s.type in (int, float) and not s.array and not s.dynamic_typing
        assert d["n_ranges"] == (1 if numeric and s.range is not None else 0), name


def test_drgmm_demo_takes_the_learners_batch_size_from_its_table(capsys):
    """drgmm demo's --batch-size is LearningSettings' batch_size (the learner's row): its help, default and check."""
    import argparse

    from drgmm_core.experiments.learning_demo import LearningSettings
    from drgmm_ros.cli import build_parser
    from drgmm_ros.cli.common import CliError
    from drgmm_ros.cli.demo import cmd_demo

    row = LearningSettings.TABLE["batch_size"]
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    (opt,) = [a for a in sub.choices["demo"]._actions if a.dest == "batch_size"]
    assert opt.default == row.default and opt.type is int and row.summary().replace("%", "%%") in opt.help
    assert set(opt.option_strings) == {"--batch_size", "--batch-size"}
    assert parser.parse_args(["demo", "--batch-size", "4"]).batch_size == 4
    with pytest.raises(CliError, match="--batch-size: batch_size=0 is outside"):
        cmd_demo(parser.parse_args(["demo", "--batch-size", "0"]))


def test_table_z_is_one_setting_of_both_simulators():
    """camera_sim_node's table_z is ExecutorSettings' (the same range, unit and description: the table the camera
    renders is the one the executor scores on), read-only in the camera."""
    import dataclasses

    from drgmm_core.sim.executor import ExecutorSettings
    from drgmm_ros.camera_sim_node import PARAMETERS as CAMERA

    assert CAMERA["table_z"] == dataclasses.replace(ExecutorSettings.TABLE["table_z"], read_only=True)
