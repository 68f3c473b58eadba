"""task:=NAME|FILE on policy_node, learner_node, teach_node and the drgmm tool (issue 20 item 1): what the task
declares is the default (the model, the tool frames, the context names), a contradiction stops the node with one line.

The resolver itself: tests/tasks/test_task_resolve.py.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import rosutil
from rosutil import DEADLINE, Participant, ros_env, start_node, stop_node  # noqa: I001

from drgmm_core.experiments.shipped import path_of  # noqa: E402
from drgmm_core.model import DrGmmModel  # noqa: E402
from drgmm_core.robot.policy import Policy, PolicySettings  # noqa: E402
from drgmm_core.tasks.feeding import CONTEXT_NAMES, feeding_robot  # noqa: E402
from drgmm_ros.node_utils import default_urdf_path  # noqa: E402
from test_learner_node import Peer, assert_same_model, core_update, make_rollouts  # noqa: E402
from test_policy_node import SOUP, ActPeer, assert_trajectory_equals, run_at_most  # noqa: E402

PEG_TASK = Path(__file__).resolve().parents[2] / "drgmm_core" / "tasks" / "peg" / "peg.task.yaml"


@pytest.fixture(scope="module")
def peg_task(tmp_path_factory) -> tuple[Path, Path]:
    """A copy of the peg task file naming, by a path relative to it, a model of the simulated robot teacher's peg
    demonstrations (context [s1, s2], the tool's pose): (task file, model file)."""
    from drgmm_core.experiments.peg import robot as peg_robot

    d = tmp_path_factory.mktemp("peg_task")
    (d / "models").mkdir()
    model = d / "models" / "peg_robot.npz"
    peg_robot.fit(peg_robot.teach()).save(model)
    text, n = re.subn(r"(?m)^model: .*$", "model: models/peg_robot.npz", PEG_TASK.read_text())
    assert n == 1
    task = d / "mypeg.task.yaml"
    task.write_text(text)
    return task, model


def test_policy_with_only_a_task_plans_with_the_tasks_model(peg_task, tmp_path):
    """task:=feeding alone plans as the shipped feeding model does (today's explicit model_path); a task file naming
    its model by a relative path loads that model and plans the task's context."""
    task_file, peg_model = peg_task
    urdf = default_urdf_path()
    common = ("-p", "act_on_context:=off", "-p", f"urdf_path:={urdf}")
    feed = start_node("policy_node", "-r", "__ns:=/task_feed", "-p", "task:=feeding", *common,
                      log=tmp_path / "feed.log")
    peg = start_node("policy_node", "-r", "__ns:=/task_peg", "-p", f"task:={task_file}", *common,
                     log=tmp_path / "peg.log")
    peers = {"feed": ActPeer("/task_feed"), "peg": ActPeer("/task_peg")}
    try:
        for k, p in peers.items():
            p.wait(lambda: p.client.server_is_ready() or feed.poll() is not None or peg.poll() is not None,
                   f"the {k} policy's Act server")
        assert feed.poll() is None, (tmp_path / "feed.log").read_text()
        assert peg.poll() is None, (tmp_path / "peg.log").read_text()
        shipped = path_of("feeding").resolve()
        core = Policy(DrGmmModel.load(shipped), feeding_robot(), PolicySettings())
        _, res, _, raw = peers["feed"].act(SOUP, list(CONTEXT_NAMES))
        assert res.acted, res
        assert_trajectory_equals(raw.trajectory, core.act(SOUP, list(CONTEXT_NAMES)))
        assert f"({shipped})" in (tmp_path / "feed.log").read_text()  # "configured: model v0 (<path>)"
        # a model of another context set at run time is refused too; the task's model stays
        n = len(peers["feed"].status)
        assert peers["feed"].set_params(model_path=str(path_of("peg"))) == [True]
        peers["feed"].wait(lambda: any(v.get("event") == "model_refused" for *_, v in peers["feed"].status[n:]),
                           "the refusal of the peg model")
        text = next(t for _, _, t, v in peers["feed"].status[n:] if v.get("event") == "model_refused")
        assert "[goal_angle, arrival_angle] is not task feeding's context" in text, text
        _, res, _, raw = peers["feed"].act(SOUP, list(CONTEXT_NAMES))
        assert_trajectory_equals(raw.trajectory, core.act(SOUP, list(CONTEXT_NAMES)))

        ctx = np.array([1.2, 0.4])
        peg_core = Policy(DrGmmModel.load(peg_model), feeding_robot(), PolicySettings())
        _, res, _, raw = peers["peg"].act(ctx, ["s1", "s2"])
        assert res.acted, res
        assert_trajectory_equals(raw.trajectory, peg_core.act(ctx, ["s1", "s2"]))
        assert f"({peg_model.resolve()})" in (tmp_path / "peg.log").read_text()
    finally:
        codes = [stop_node(feed), stop_node(peg)]
        for p in peers.values():
            p.close()
    assert codes == [0, 0], codes


def test_contradictions_stop_the_node_with_one_line(peg_task, tmp_path):
    """An explicit parameter or model that contradicts the task: the node exits at start with one line naming
    both."""
    task_file, _ = peg_task
    arm_task = tmp_path / "arm.task.yaml"
    text, n = re.subn(r"(?m)^robot:\n(?:  .*\n)+", "robot: {tip_frame: tool0, tool_frame: gripper}\n",
                      PEG_TASK.read_text())
    assert n == 1
    arm_task.write_text(text)
    bin_dir = Path(sys.executable).parent
    policy, learner, teach = (str(bin_dir / n) for n in ("policy_node", "learner_node", "teach_node"))
    feeding, peg = path_of("feeding"), path_of("peg")
    cases = {
        "policy tool_frame": ([policy, "--ros-args", "-p", "task:=feeding", "-p", "tool_frame:=gripper"],
                              ["tool_frame 'gripper' contradicts task feeding's robot.tool_frame 'spoon'"]),
        "policy model": ([policy, "--ros-args", "-p", "task:=feeding", "-p", f"model_path:={peg}"],
                         [f"model {peg.resolve()}: context [goal_angle, arrival_angle] is not task feeding's"]),
        "policy task file's model": ([policy, "--ros-args", "-p", f"task:={task_file}", "-p",
                                      f"model_path:={feeding}"],
                                     ["is not task peg's context [s1, s2]", "soup_x"]),
        "learner model": ([learner, "--ros-args", "-p", "task:=feeding", "-p", f"model_path:={peg}", "-p",
                           f"out_dir:={tmp_path / 'learn'}"], ["goal_angle", "is not task feeding's context"]),
        "teach tip_frame": ([teach, "--ros-args", "-p", f"task:={arm_task}", "-p", "tip_frame:=panda_hand_tcp"],
                            ["tip_frame 'panda_hand_tcp' contradicts task peg's robot.tip_frame 'tool0'"]),
        "no such task": ([learner, "--ros-args", "-p", "task:=nope"], ["task 'nope': no such file"]),
    }
    outputs = run_at_most(3, {k: cmd for k, (cmd, _) in cases.items()})
    for k, (code, out) in outputs.items():
        lines = [ln for ln in out.splitlines() if ln.strip()]
        assert code != 0, (k, out)
        assert len(lines) == 1 and all(s in lines[0] for s in cases[k][1]), (k, out)


def test_learner_with_only_task_feeding_learns_as_with_its_model_path(tmp_path):
    """learner_node task:=feeding: the shipped feeding model is its start model (announced as v0), and a batch
    gives the core's update of it, as model_path:= that file does."""
    shipped = path_of("feeding").resolve()
    model = DrGmmModel.load(shipped)
    pairs = make_rollouts(model, 10, seed=3, prefix="task")
    peer = Peer(f"task_learner_{id(pairs)}")
    proc = start_node("learner_node", "-p", "task:=feeding", "-p", f"out_dir:={tmp_path / 'learn'}", "-p",
                      "batch_size:=10", "-p", "forgetting:=0.7", "-p", "epsilon:=0.4", "-p", "status_period:=0.2",
                      log=tmp_path / "learner.log")
    try:
        peer.wait(lambda: proc.poll() is not None or (peer.rollout_pub.get_subscription_count() >= 1 and
                  peer.reward_pub.get_subscription_count() >= 1 and peer.model_sub.get_publisher_count() >= 1),
                  "the learner's endpoints")
        assert proc.poll() is None, (tmp_path / "learner.log").read_text()
        peer.wait(lambda: any(m.version == 0 for m in peer.models), "the start model's announcement")
        assert Path(peer.models[0].path) == shipped
        for r, w in pairs:
            peer.rollout_pub.publish(r)
            peer.reward_pub.publish(w)
        peer.wait(lambda: any(m.version == 1 for m in peer.models), "model v1")
        ann = [m for m in peer.models if m.version == 1][0]
        assert_same_model(ann.path, core_update(model, pairs, 0.7, 0.4))
    finally:
        code = stop_node(proc)
        peer.close()
    assert code == 0, (tmp_path / "learner.log").read_text()


# ------------------------------------------------------------------------------------ the drgmm tool
def _drgmm(*args: str, timeout: float = DEADLINE) -> tuple[int, list[str]]:
    p = rosutil.popen(rosutil.drgmm_cmd(*args), env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                      text=True, stdin=subprocess.DEVNULL)
    try:
        out, _ = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
        raise AssertionError(f"drgmm {' '.join(args)} did not exit within {timeout:.0f} s") from None
    return p.returncode, [ln for ln in out.splitlines() if ln.strip()]


@pytest.mark.parametrize("args, needle", [
    (("context", "pub", "1", "2", "--task", "feeding", "--once"),
     "context of 2 value(s) for task feeding, whose context has 7"),
    (("context", "pub", "1", "2", "--task", "peg", "--names", "a,b", "--once"),
     "--names: context [a, b] is not task peg's context [s1, s2]"),
    (("act", "--context", "1,2,3", "--task", "peg"), "context of 3 value(s) for task peg"),
    (("act", "--context", "1,2", "--task", "nope"), "task 'nope': no such file"),
])
def test_tool_refuses_a_context_that_is_not_the_tasks(args, needle):
    code, lines = _drgmm(*args)
    assert code == 2 and len(lines) == 1 and needle in lines[0], (code, lines)


def test_context_pub_task_names_the_values():
    """``drgmm context pub --task feeding``: the values go out named as the task's entries."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from drgmm_ros.conversions import context as context_conv

    got: list = []
    peer = Participant("task_cli_listener")
    peer.node.create_subscription(context_conv.Context, "/task_cli/drgmm/context", got.append,
                                  QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                                             history=HistoryPolicy.KEEP_LAST, depth=10))
    values = [float(v) for v in SOUP]
    try:
        p = rosutil.popen(rosutil.drgmm_cmd("context", "pub", *map(str, values), "--task", "feeding", "--once",
                                            "--topic", "/task_cli/drgmm/context"),
                          env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        peer.wait(lambda: got or p.poll() is not None, "the published context")
        peer.wait(lambda: got, "the published context")
        out, _ = p.communicate(timeout=DEADLINE)
        assert p.returncode == 0, out
    finally:
        peer.close()
    c = context_conv.context_from_msg(got[0])
    assert tuple(c.names) == tuple(CONTEXT_NAMES) and np.allclose(c.values, values)


def test_teach_with_a_task_refuses_a_context_not_named_as_its_entries(tmp_path):
    """teach_node task:=peg: ~/start on a context named as feeding's is refused, naming both contexts; on one named
    [s1, s2] it goes on to the next check (the joint states)."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_srvs.srv import Trigger

    from drgmm_core.robot.context import Context
    from drgmm_ros.conversions import context as context_conv

    proc = start_node("teach_node", "-r", "__ns:=/task_teach", "-p", "task:=peg", "-p",
                      f"urdf_path:={default_urdf_path()}", log=tmp_path / "teach.log")
    peer = Participant("task_teach_peer")
    pub = peer.node.create_publisher(context_conv.Context, "/task_teach/drgmm/context",
                                     QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                                                history=HistoryPolicy.KEEP_LAST, depth=10))
    start = peer.node.create_client(Trigger, "/task_teach/teach_node/start")
    try:
        peer.wait(lambda: proc.poll() is not None or (start.service_is_ready() and pub.get_subscription_count() > 0),
                  "teach_node's ~/start and context subscription")
        assert proc.poll() is None, (tmp_path / "teach.log").read_text()

        def answer_to(names, values) -> str:
            pub.publish(context_conv.context_to_msg(Context(values, tuple(names), 0.0)))
            return rosutil.call(start, Trigger.Request(), spin=peer.spin).message

        peer.wait(lambda: "is not task peg's context" in answer_to(CONTEXT_NAMES, SOUP), "the refusal")
        text = answer_to(CONTEXT_NAMES, SOUP)
        assert text.startswith("refused: drgmm/context: context [soup_x") and "[s1, s2]" in text, text
        peer.wait(lambda: "joint states" in answer_to(("s1", "s2"), np.array([1.2, 0.4])),
                  "the task's context passing to the joint-state check")
    finally:
        code = stop_node(proc)
        peer.close()
    assert code == 0, (tmp_path / "teach.log").read_text()
