"""drgmm_bringup's launch file, run without a ROS install against stand-ins of launch/launch_ros: it compiles, every
argument it reads is declared, every name it starts exists (the drgmm_ros executables, the params files, the RViz
file), which nodes it starts with which files (drgmm_ros.bringup), the task and its robot file."""

from __future__ import annotations

import py_compile
import re
import sys
import types
from pathlib import Path

import pytest

from drgmm_core.tasks.task_file import TaskFileError

REPO = Path(__file__).resolve().parents[2]
WS_SRC = REPO / "ros2_ws" / "src"
BRINGUP = WS_SRC / "drgmm_bringup"
LAUNCH_FILE = BRINGUP / "launch" / "drgmm.launch.py"
NODES = ("perception_node", "policy_node", "learner_node", "camera_sim_node", "executor_sim_node")
SIMULATORS = ("camera_sim_node", "executor_sim_node")
PEG_TASK = REPO / "drgmm_core" / "tasks" / "peg" / "peg.task.yaml"


class _Cfg:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


class _Action:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _launch_stubs(share: dict[str, Path]) -> dict[str, types.ModuleType]:
    mods = {n: types.ModuleType(n) for n in ("launch", "launch.actions", "launch.substitutions", "launch_ros",
                                             "launch_ros.actions", "ament_index_python",
                                             "ament_index_python.packages")}
    mods["launch"].LaunchDescription = lambda entities: list(entities)
    for name in ("DeclareLaunchArgument", "LogInfo", "OpaqueFunction"):
        setattr(mods["launch.actions"], name, type(name, (_Action,), {}))
    mods["launch.substitutions"].LaunchConfiguration = _Cfg
    mods["launch_ros.actions"].Node = type("Node", (_Action,), {})
    mods["ament_index_python.packages"].get_package_share_directory = lambda pkg: str(share[pkg])
    return mods


def run_launch(tmp_path, monkeypatch, **overrides):
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / "launch.pyc"), doraise=True)
    share = {"drgmm_bringup": BRINGUP, "drgmm_ros": tmp_path / "share" / "drgmm_ros"}
    for name, mod in _launch_stubs(share).items():
        monkeypatch.setitem(sys.modules, name, mod)
    ns = {"__name__": "drgmm_launch", "__file__": str(LAUNCH_FILE)}
    exec(compile(LAUNCH_FILE.read_text(), str(LAUNCH_FILE), "exec"), ns)
    entities = ns["generate_launch_description"]()
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
    assert set(overrides) <= set(declared), set(overrides) - set(declared)
    (opaque,) = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    actions = opaque.kwargs["function"]({**declared, **overrides})
    return declared, {a.kwargs["executable"]: a.kwargs for a in actions if type(a).__name__ == "Node"}


def box_task(folder: Path, robot: str = "") -> Path:
    """A task of one box whose pose is a TF frame (a user's own detector), with ``robot`` as its robot section."""
    f = folder / "box.task.yaml"
    f.write_text("task: box\ntags:\n  box: {tf: box_link}\ncontext:\n  - {name: box_x, tag: box, quantity: x}\n"
                 f"  - {{name: box_y, tag: box, quantity: y}}\n{robot}")
    return f


def test_launch_file_starts_the_five_nodes_with_their_params(tmp_path, monkeypatch):
    declared, nodes = run_launch(tmp_path, monkeypatch)
    assert {"use_sim", "model_path"} <= set(declared) and declared["use_sim"] == "true"
    assert set(nodes) == set(NODES)
    model = str(tmp_path / "share" / "drgmm_ros" / "models" / "feeding.npz")
    for exe, kw in nodes.items():
        assert kw["package"] == "drgmm_ros" and kw["name"] == exe
        files = [p for p in kw["parameters"] if isinstance(p, str)]
        assert all(Path(f).parent == BRINGUP / "config" and Path(f).is_file() for f in files)
        overrides = [p for p in kw["parameters"] if isinstance(p, dict)]
        assert overrides == ([{"model_path": model}] if exe in ("policy_node", "learner_node") else []) + (
            [{"act_on_context": "execute"}] if exe == "policy_node" else [])  # the simulated arm moves, asked here
        assert kw["remappings"] == [] and kw["namespace"] is None  # the root namespace by default
    # every params file in config/ is used, and names its node (but teach.yaml: teach_node is the teaching
    # workflow's, run on its own, README "Teach your own model"; context.yaml: context_node's, context_source:=poses)
    import yaml

    used = {Path(f).name: exe for exe, kw in nodes.items() for f in kw["parameters"] if isinstance(f, str)}
    assert used.keys() == {p.name for p in (BRINGUP / "config").glob("*.yaml")} - {"teach.yaml", "context.yaml"}
    assert set(yaml.safe_load((BRINGUP / "config" / "teach.yaml").read_text())) == {"/**/teach_node"}
    for fname, exe in used.items():
        # keyed /**/<node> (issue 8): the file applies to the node under any namespace
        assert set(yaml.safe_load((BRINGUP / "config" / fname).read_text())) <= {f"/**/{exe}", "/**/*"}, fname


def test_launch_file_for_a_real_camera_and_arm(tmp_path, monkeypatch):
    _, nodes = run_launch(tmp_path, monkeypatch, use_sim="false", model_path="/data/m.npz",
                          trajectory_topic="/panda_arm_controller/joint_trajectory",
                          controller_action="/panda_arm_controller/follow_joint_trajectory",
                          image_topic="/camera/color/image_raw", camera_info_topic="/camera/color/camera_info")
    assert set(nodes) == set(NODES) - set(SIMULATORS)
    assert {"model_path": "/data/m.npz"} in nodes["policy_node"]["parameters"]
    assert {"model_path": "/data/m.npz"} in nodes["learner_node"]["parameters"]
    # a real arm: the policy acts on Act goals only, through the controller's action
    assert {"act_on_context": "off"} in nodes["policy_node"]["parameters"]
    assert {"controller_action": "/panda_arm_controller/follow_joint_trajectory"} in nodes["policy_node"]["parameters"]
    assert set(nodes["policy_node"]["remappings"]) == {
        ("drgmm/joint_trajectory", "/panda_arm_controller/joint_trajectory"),
        ("camera/image_raw", "/camera/color/image_raw"), ("camera/camera_info", "/camera/color/camera_info")}
    with pytest.raises(ValueError, match="use_sim"):
        run_launch(tmp_path, monkeypatch, use_sim="maybe")


def test_launch_file_pushes_the_namespace_onto_every_node(tmp_path, monkeypatch):
    declared, nodes = run_launch(tmp_path, monkeypatch, namespace="arm1", image_topic="image")
    assert declared["namespace"] == ""
    assert set(nodes) == set(NODES) and {kw["namespace"] for kw in nodes.values()} == {"arm1"}
    # a relative remap target resolves in the namespace too: /arm1/image
    assert ("camera/image_raw", "image") in nodes["perception_node"]["remappings"]


def test_launch_file_takes_the_task_and_where_the_contexts_come_from(tmp_path, monkeypatch):
    """task:= goes to every node (the task's model theirs unless model_path:= is given); context_source:= poses
    starts context_node (a user's own detector's TF frames and pose topics, with its params file) instead of
    perception_node and the simulated camera, none starts neither."""
    import yaml

    _, nodes = run_launch(tmp_path, monkeypatch, task="peg")
    assert {"task": "peg"} in nodes["perception_node"]["parameters"] and "context_node" not in nodes
    # task:= reaches every node, and without model_path the task's model is the nodes' (no model_path override)
    assert set(nodes) == set(NODES)
    for exe, kw in nodes.items():
        overrides = [p for p in kw["parameters"] if isinstance(p, dict)]
        assert {"task": "peg"} in overrides, exe
        assert not any("model_path" in p for p in overrides), exe
    _, nodes = run_launch(tmp_path, monkeypatch, task="peg", model_path="/data/peg_v3.npz")
    for exe in ("policy_node", "learner_node"):
        assert {"model_path": "/data/peg_v3.npz"} in nodes[exe]["parameters"] and \
            {"task": "peg"} in nodes[exe]["parameters"]
    task_file = str(box_task(tmp_path))
    _, nodes = run_launch(tmp_path, monkeypatch, use_sim="false", context_source="poses", task=task_file,
                          namespace="arm1")
    assert set(nodes) == (set(NODES) - set(SIMULATORS) - {"perception_node"}) | {"context_node"}
    ctx = nodes["context_node"]
    assert ctx["parameters"] == [str(BRINGUP / "config" / "context.yaml"), {"task": task_file}]
    assert ctx["namespace"] == "arm1" and ctx["name"] == "context_node"
    assert set(yaml.safe_load((BRINGUP / "config" / "context.yaml").read_text())) == {"/**/context_node"}
    _, nodes = run_launch(tmp_path, monkeypatch, context_source="poses", task=task_file)  # simulated arm, no camera
    assert "camera_sim_node" not in nodes and {"context_node", "executor_sim_node"} <= set(nodes)
    _, nodes = run_launch(tmp_path, monkeypatch, use_sim="false", context_source="none")
    assert set(nodes) == set(NODES) - set(SIMULATORS) - {"perception_node"}
    with pytest.raises(ValueError, match="context_source must be one of camera, poses, none"):
        run_launch(tmp_path, monkeypatch, context_source="lidar")
    with pytest.raises(ValueError, match="needs task"):
        run_launch(tmp_path, monkeypatch, context_source="poses")


def test_every_name_the_launch_file_uses_exists(tmp_path, monkeypatch):
    """Each argument it reads is declared, each executable it starts is an entry point of drgmm_ros, each params
    file a bringup node reads is in config/, and the RViz file is there."""
    from drgmm_ros import bringup

    declared, nodes = run_launch(tmp_path, monkeypatch, rviz="true")
    read = set(re.findall(r"\barg\(\"(\w+)\"\)", LAUNCH_FILE.read_text()))
    assert read and read <= set(declared), read - set(declared)
    setup = (WS_SRC / "drgmm_ros" / "setup.py").read_text()
    (entry_nodes,) = re.findall(r"NODES = \(([^)]*)\)", setup)
    executables = set(re.findall(r'"(\w+)"', entry_nodes))
    every = {n.executable for n in (*bringup.NODES, *bringup.TEACH_NODES, bringup.CONTEXT_NODE)}
    assert every <= executables, every - executables
    assert set(nodes) - {"rviz2"} <= executables
    for spec in (*bringup.NODES, *bringup.TEACH_NODES, bringup.CONTEXT_NODE):
        for name in spec.params_files:
            assert (BRINGUP / "config" / name).is_file(), (spec.executable, name)
    (rviz,) = [kw for exe, kw in nodes.items() if exe == "rviz2"]
    assert Path(rviz["arguments"][1]) == BRINGUP / "rviz" / "drgmm.rviz" and Path(rviz["arguments"][1]).is_file()
    # the launch file is the only one, named for what it starts (no task's name)
    assert sorted(p.name for p in (BRINGUP / "launch").glob("*.py")) == ["drgmm.launch.py"]


def _robot_files(nodes) -> dict[str, list[str]]:
    """Executable -> the params files it reads that are no node's own (robot.yaml, a task's robot file)."""
    own = {f.name for f in (BRINGUP / "config").glob("*.yaml")} - {"robot.yaml"}
    return {exe: [p for p in kw["parameters"] if isinstance(p, str) and Path(p).name not in own]
            for exe, kw in nodes.items()}


def test_the_task_names_the_robot_file_of_the_nodes_that_use_the_robot(tmp_path, monkeypatch):
    """The task's robot.params is the file policy_node and executor_sim_node read first (robot.yaml: config_dir's;
    another path relative to the task file); the shipped tasks name robot.yaml."""
    shipped = str(BRINGUP / "config" / "robot.yaml")
    for task in ("", "feeding", "peg"):
        _, nodes = run_launch(tmp_path, monkeypatch, task=task)
        assert {exe: f for exe, f in _robot_files(nodes).items() if f} == {
            "policy_node": [shipped], "executor_sim_node": [shipped]}, task
        assert nodes["policy_node"]["parameters"][0] == shipped
    arm = tmp_path / "arm"
    arm.mkdir()
    own = arm / "ur5.yaml"
    own.write_text("/**/*:\n  ros__parameters:\n    tip_frame: tool0\n    tool_frame: gripper\n")
    task = box_task(arm, "robot: {params: ur5.yaml, tip_frame: tool0, tool_frame: gripper}\n")
    _, nodes = run_launch(tmp_path, monkeypatch, task=str(task))
    assert {exe: f for exe, f in _robot_files(nodes).items() if f} == {
        "policy_node": [str(own)], "executor_sim_node": [str(own)]}
    assert nodes["policy_node"]["parameters"][:2] == [str(own), str(BRINGUP / "config" / "policy.yaml")]
    # robot_file:= instead of the task's (checked alike), or of robot.yaml without a task
    other = arm / "ur5_copy.yaml"
    other.write_text(own.read_text())
    for given_task in (str(task), ""):
        _, nodes = run_launch(tmp_path, monkeypatch, task=given_task, robot_file=str(other))
        assert {exe: f for exe, f in _robot_files(nodes).items() if f} == {
            "policy_node": [str(other)], "executor_sim_node": [str(other)]}
    with pytest.raises(TaskFileError, match="robot_file '/no/arm.yaml': no such file"):
        run_launch(tmp_path, monkeypatch, robot_file="/no/arm.yaml")
    with pytest.raises(TaskFileError, match="ur5_copy.yaml: tip_frame 'tool0'.*contradicts task peg's robot.tip_frame"):
        run_launch(tmp_path, monkeypatch, task="peg", robot_file=str(other))


def test_a_robot_file_that_contradicts_the_task_stops_the_launch_with_one_line(tmp_path, monkeypatch):
    """The rule: the frames a task names must be its robot file's (the tool's offset belongs to its frame), so a
    task of another tool than robot.yaml's spoon names its own robot.params; a contradiction is one line naming the
    file, the task and both values, before any node starts."""
    task = box_task(tmp_path, "robot: {tip_frame: panda_hand_tcp, tool_frame: gripper}\n")
    with pytest.raises(TaskFileError) as exc:
        run_launch(tmp_path, monkeypatch, task=str(task))
    line = str(exc.value)
    assert "\n" not in line and str(BRINGUP / "config" / "robot.yaml") in line and str(task) in line
    assert "tool_frame 'spoon'" in line and "task box's robot.tool_frame 'gripper'" in line
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text("/**/*:\n  ros__parameters:\n    tip_frame: flange\n")
    task = box_task(tmp_path, "robot: {params: wrong.yaml, tip_frame: tool0}\n")
    with pytest.raises(TaskFileError, match=r"wrong.yaml: tip_frame 'flange' \(/\*\*/\*\) contradicts task box's "
                                            r"robot.tip_frame 'tool0'"):
        run_launch(tmp_path, monkeypatch, task=str(task))
    task = box_task(tmp_path, "robot: {params: none.yaml}\n")
    with pytest.raises(TaskFileError, match=r"robot.params: 'none.yaml': no such file"):
        run_launch(tmp_path, monkeypatch, task=str(task))
    # a task that agrees with robot.yaml (the shipped peg names its frames) starts
    text = PEG_TASK.read_text()
    assert re.search(r"(?m)^  tool_frame: spoon$", text) and re.search(r"(?m)^  params: robot.yaml$", text)
