"""context_node: a task file's context from TF frames and geometry_msgs/PoseStamped topics, without a camera (issue
20 item 2). The test publishes TF and poses as another detector would, and waits for each context by its stamp or
its values."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosutil import DEADLINE, Participant, ros_env, start_node, stop_node, subscribe_statuses  # noqa: I001

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from drgmm_ros.conversions import context as context_conv, geometry as geometry_conv, time as time_conv  # noqa: E402
from drgmm_ros.tf import static_broadcaster_qos  # noqa: E402

RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=100,
                      durability=DurabilityPolicy.VOLATILE)
#: a box from TF, a lid from a pose topic (its height in the box's frame), a choice by topic
TASK = """
task: box_and_lid
tags:
  box: {tf: box_link}
  lid: {pose_topic: lid/pose}
choices:
  grip:
    codes: {soft: 1, firm: 2}
    topic: drgmm/grip
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_y, tag: box, quantity: y}
  - {name: box_yaw, tag: box, quantity: yaw}
  - {name: lid_above_box, tag: lid, quantity: z, frame: box}
  - {name: lid_distance, tag: lid, quantity: distance, to: box}
  - {name: grip, choice: grip}
"""
TF_ONLY = """
task: tf_only
tags:
  cup: {tf: cup_link}
choices:
  side:
    codes: {left: 1, right: 2}
    topic: drgmm/side
context:
  - {name: cup_x, tag: cup, quantity: x}
  - {name: cup_z, tag: cup, quantity: z}
  - {name: side, choice: side}
"""


def pose(yaw: float = 0.0, t=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    T[:3, 3] = t
    return T


class Probe(Participant):
    def __init__(self) -> None:
        super().__init__("context_test")
        n = self.node
        self.contexts: list = []
        self.status: list = []
        n.create_subscription(context_conv.Context, "/drgmm/context",
                              lambda m: self.contexts.append(context_conv.context_from_msg(m)), RELIABLE)
        subscribe_statuses(n, self.status, "/context_node")
        self.tf_static = n.create_publisher(geometry_conv.TFMessage, "/tf_static", static_broadcaster_qos())
        self.lid = n.create_publisher(PoseStamped, "/lid/pose", RELIABLE)
        self.grip = n.create_publisher(String, "/drgmm/grip", RELIABLE)
        self.side = n.create_publisher(String, "/drgmm/side", RELIABLE)

    def static(self, *transforms: tuple[str, str, np.ndarray]) -> None:
        self.tf_static.publish(geometry_conv.tf_message_to_msg(
            [geometry_conv.transform_to_msg(T, parent, child, time_conv.time_to_msg(0.0))
             for parent, child, T in transforms]))

    def send_lid(self, T: np.ndarray, frame: str, stamp_s: float) -> None:
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.header.stamp = time_conv.time_to_msg(stamp_s)
        msg.pose = geometry_conv.pose_to_msg(T)
        self.lid.publish(msg)

    def context_at(self, stamp_s: float, timeout: float = DEADLINE):
        self.until(lambda: any(c.stamp == stamp_s for c in self.contexts), f"the context stamped {stamp_s}",
                   timeout)
        return next(c for c in self.contexts if c.stamp == stamp_s)


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()


def _task(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "mine.task.yaml"
    path.write_text(text)
    return path


def test_tf_frames_and_pose_topics_give_the_tasks_context(probe, tmp_path):
    """The box from /tf_static, the lid from PoseStamped in another frame (looked up in TF at its stamp): each lid
    message gives the context stamped as it is, with the box's latest pose; the choice comes from its topic."""
    proc = start_node("context_node", "-p", f"task:={_task(tmp_path, TASK)}", "-p", "base_frame:=world",
                      log=tmp_path / "context.log")
    try:
        probe.until(lambda: proc.poll() is None and probe.lid.get_subscription_count() > 0
                    and probe.grip.get_subscription_count() > 0
                    and probe.node.count_publishers("/drgmm/context") > 0
                    and probe.tf_static.get_subscription_count() > 0, "context_node's topics")
        box = pose(0.6, (0.5, -0.2, 0.1))
        T_world_cam = pose(np.pi / 2, (0.0, 0.0, 1.0))
        probe.static(("world", "box_link", box), ("world", "camera", T_world_cam))
        lid_world = pose(0.0, (0.5, -0.2, 0.25))
        for k in range(20):  # the static transforms reach the node some time after it matched: resend the lid
            probe.send_lid(np.linalg.inv(T_world_cam) @ lid_world, "camera", 10.0 + k)
            try:
                ctx = probe.context_at(10.0 + k, 1.0)
                break
            except AssertionError:
                continue
        else:
            raise AssertionError("no context from the box's TF and the lid's pose")
        assert ctx.names == ("box_x", "box_y", "box_yaw", "lid_above_box", "lid_distance", "grip")
        assert ctx.frame_id == "world"
        np.testing.assert_allclose(ctx.values, [0.5, -0.2, 0.6, 0.15, 0.15, 1.0], atol=1e-9)
        # the choice by its topic: the next lid message's context carries it
        n_st = len(probe.status)
        probe.grip.publish(String(data="firm"))
        probe.until(lambda: any(s[2] == "grip: firm" for s in probe.status[n_st:]), "the grip's status")
        probe.send_lid(lid_world, "world", 50.0)
        assert probe.context_at(50.0).values[-1] == 2.0
        probe.grip.publish(String(data="crushing"))
        probe.until(lambda: any("'crushing' ignored" in s[2] for s in probe.status[n_st:] if s[1] == "warn"),
                    "the refused grip's warning")
        probe.send_lid(lid_world, "world", 51.0)
        assert probe.context_at(51.0).values[-1] == 2.0
        # a lid in a frame TF does not know: no context, a status naming the tag and why
        n_st = len(probe.status)
        probe.send_lid(lid_world, "nowhere", 52.0)
        probe.until(lambda: any("lid not seen" in s[2] and "nowhere" in s[2] and s[3].get("missing_tags") == "lid"
                                for s in probe.status[n_st:] if s[1] == "warn"), "the missing lid's status")
        assert not any(c.stamp == 52.0 for c in probe.contexts)
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0


def test_a_tf_only_task_publishes_at_its_rate_and_follows_the_frame(probe, tmp_path):
    proc = start_node("context_node", "-p", f"task:={_task(tmp_path, TF_ONLY)}", "-p", "base_frame:=world",
                      "-p", "rate:=20.0", log=tmp_path / "context.log")
    try:
        probe.until(lambda: proc.poll() is None and probe.side.get_subscription_count() > 0
                    and probe.tf_static.get_subscription_count() > 0, "context_node's topics")
        probe.static(("world", "cup_link", pose(0.0, (0.3, 0.1, 0.05))))

        def context_with(values):
            probe.until(lambda: any(np.allclose(c.values, values, atol=1e-9) for c in probe.contexts),
                        f"a context {values}")
            return next(c for c in probe.contexts if np.allclose(c.values, values, atol=1e-9))

        first = context_with([0.3, 0.05, 1.0])
        assert first.names == ("cup_x", "cup_z", "side") and first.frame_id == "world" and first.stamp > 0
        probe.static(("world", "cup_link", pose(0.0, (0.35, 0.1, 0.08))))  # the cup moved
        context_with([0.35, 0.08, 1.0])
        probe.side.publish(String(data="right"))
        later = context_with([0.35, 0.08, 2.0])
        assert later.stamp > first.stamp
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0


def _start_fails(*ros_args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).parent / "context_node"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "drgmm_ros.context_node"]
    return subprocess.run([*cmd, "--ros-args", *ros_args], env=ros_env(), capture_output=True, text=True,
                          timeout=DEADLINE)


@pytest.mark.parametrize("args, expect", [
    (("-p", "task:=feeding"), "task feeding: tag(s) soup_plate, apple_plate, head are QR codes (perception_node "
                              "finds them)"),
    ((), "task: empty (a shipped name or a task file's path)"),  # no default task: a camera-less task is one's own
])
def test_a_task_it_cannot_serve_exits_with_one_clear_line(args, expect):
    r = _start_fails("-p", "base_frame:=world", *args)
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "error" in lines[0] and expect in lines[0], lines


def test_perception_refuses_a_task_of_tf_tags(tmp_path):
    exe = Path(sys.executable).parent / "perception_node"
    r = subprocess.run([str(exe), "--ros-args", "-p", f"task:={_task(tmp_path, TF_ONLY)}"], env=ros_env(),
                       capture_output=True, text=True, timeout=DEADLINE)
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "cup (tf) are no QR codes" in lines[0], lines


def test_the_context_nodes_import_no_task_and_no_simulator():
    """The nodes that publish a task's context know tasks by their files only (issue 20 item 9)."""
    code = ("import sys, drgmm_ros.perception_node, drgmm_ros.context_node\n"
            "print(sorted(m for m in sys.modules if m.startswith(('drgmm_core.tasks.', 'drgmm_core.sim', "
            "'drgmm_core.experiments'))))")
    r = subprocess.run([sys.executable, "-c", code], env=ros_env(), capture_output=True, text=True, timeout=DEADLINE)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split("\n")[-2] == "['drgmm_core.tasks.task_file']", r.stdout
