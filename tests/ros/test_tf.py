"""TF over ROS: the TF conversions, camera_sim_node's frames on /tf_static and its reliable images, and the launch
file's rviz argument with its RViz configuration (the pure tree: tests/robot/test_frames.py)."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot import frames as F

from test_frames import S, pose  # tests/robot: the pure tree's helpers


# ============================================================================ conversions
def test_transform_messages_round_trip():
    from drgmm_ros.conversions import geometry as geometry_conv, time as time_conv

    T = pose([0.1, -0.2, 1.1], "x", 2.5)
    msg = geometry_conv.transform_to_msg(T, "panda_link0", "camera_link", time_conv.time_to_msg(12.25))
    assert (msg.header.frame_id, msg.child_frame_id) == ("panda_link0", "camera_link")
    parent, child, stamp, t, q = geometry_conv.transform_from_msg(msg)
    assert (parent, child, stamp) == ("panda_link0", "camera_link", 12 * S + S // 4)
    np.testing.assert_allclose(F.matrix_from_tq(t, q), T, atol=1e-12)
    tf = geometry_conv.tf_message_to_msg([msg])
    assert geometry_conv.tf_message_from_msg(tf) == [msg]
    with pytest.raises(DrgmmInputError, match="finite 4 x 4"):
        geometry_conv.transform_to_msg(np.full((4, 4), np.nan), "a", "b")


# ============================================================================ the launch file and RViz
def test_the_rviz_argument_opens_rviz2_with_the_shipped_config(tmp_path, monkeypatch):
    from test_launch import BRINGUP, run_launch

    declared, nodes = run_launch(tmp_path, monkeypatch)
    assert declared["rviz"] == "false" and "rviz2" not in nodes
    declared, nodes = run_launch(tmp_path, monkeypatch, rviz="true", namespace="arm1")
    kw = nodes["rviz2"]
    assert kw["package"] == "rviz2" and kw["namespace"] == "arm1"  # the config's relative topics resolve in it
    flag, config = kw["arguments"]
    assert flag == "-d" and config == str(BRINGUP / "rviz" / "drgmm.rviz")
    _, nodes = run_launch(tmp_path, monkeypatch, rviz="true", rviz_config="/tmp/mine.rviz")
    assert nodes["rviz2"]["arguments"] == ["-d", "/tmp/mine.rviz"]
    with pytest.raises(ValueError, match="rviz must be true or false"):
        run_launch(tmp_path, monkeypatch, rviz="perhaps")


def test_the_rviz_config_shows_what_the_nodes_publish():
    """Every display of drgmm.rviz subscribes a topic a node of the suite publishes, with a QoS that matches it."""
    import yaml

    from drgmm_core.sim.camera import SIM_BASE_FRAME
    from test_launch import BRINGUP

    cfg = yaml.safe_load((BRINGUP / "rviz" / "drgmm.rviz").read_text())
    vm = cfg["Visualization Manager"]
    assert vm["Global Options"]["Fixed Frame"] == SIM_BASE_FRAME
    displays = {d["Class"].split("/")[1]: d for d in vm["Displays"]}
    topics = {k: (d.get("Topic") or d.get("Description Topic")) for k, d in displays.items()
              if "Topic" in d or "Description Topic" in d}
    # the names the nodes use (relative, as the nodes' own: rviz2 runs in their namespace)
    assert {k: t["Value"] for k, t in topics.items()} == {
        "RobotModel": "robot_description", "Image": "camera/image_raw", "PoseArray": "perception_node/detections",
        "MarkerArray": "perception_node/markers", "Path": "policy_node/planned_path"}
    assert "TF" in displays
    assert displays["RobotModel"]["Description Source"] == "Topic"
    # latched robot_description (robot_state_publisher's QoS); reliable everywhere: the publishers are reliable
    assert topics["RobotModel"]["Durability Policy"] == "Transient Local"
    assert {t["Reliability Policy"] for t in topics.values()} == {"Reliable"}
    # the topics exist in the code under those names
    from pathlib import Path

    src = {n: (Path(__file__).resolve().parents[2] / "drgmm_ros" / f"{n}.py").read_text()
           for n in ("camera_sim_node", "perception_node", "policy_node")}
    assert '"camera/image_raw"' in src["camera_sim_node"] and '"~/detections"' in src["perception_node"]
    assert '"~/markers"' in src["perception_node"] and '"~/planned_path"' in src["policy_node"]


# ============================================================================ camera_sim_node's frames and images
@pytest.fixture
def ros():
    from rosutil import Participant

    p = Participant("tf_test")
    yield p
    p.close()


def test_camera_sim_publishes_its_frames_on_tf_static_and_reliable_images(ros, tmp_path):
    """The optical frame (REP 103 naming) in camera_link in panda_link0, latched, composing to the camera's pose;
    images and camera_info in the optical frame, RELIABLE (a reliable subscriber such as RViz's gets them); a
    moved camera (camera_eye) moves the frames."""
    from rclpy.qos import ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image

    from drgmm_core.robot.vision import Camera
    from drgmm_core.sim.camera import SIM_BASE_FRAME, SIM_CAMERA_BODY_FRAME, SIM_CAMERA_FRAME
    from drgmm_core.tasks.feeding import tags as FT
    from drgmm_ros.node_utils import reliable_qos
    from drgmm_ros.tf import TfBuffer
    from rosutil import CONFIG, start_node, stop_node

    eye = [0.1, -0.3, 1.2]  # not the default pose
    sim = start_node("camera_sim_node", "--params-file", str(CONFIG / "camera_sim.yaml"), "-p", "rate:=5.0",
                     "-p", "width:=320", "-p", "height:=240", "-p", f"camera_eye:={eye}",
                     log=tmp_path / "camera_sim.log")
    images, infos = [], []
    n = ros.node
    buf = TfBuffer(n, backend="drgmm")
    n.create_subscription(Image, "/camera/image_raw", images.append, reliable_qos(5))
    n.create_subscription(CameraInfo, "/camera/camera_info", infos.append, reliable_qos(5))
    try:
        ros.until(lambda: images and infos and buf.tree.can_transform(SIM_BASE_FRAME, SIM_CAMERA_FRAME)[0]
                  or sim.poll() is not None, "the camera's frames and a reliable image")
        assert sim.poll() is None, (tmp_path / "camera_sim.log").read_text()
        assert buf.tree.parent(SIM_CAMERA_FRAME) == SIM_CAMERA_BODY_FRAME
        assert buf.tree.parent(SIM_CAMERA_BODY_FRAME) == SIM_BASE_FRAME
        expected = Camera.looking_at(eye, FT.SIM_CAMERA_TARGET, 320, 240, FT.SIM_CAMERA_FOV_X).T_table_cam
        np.testing.assert_allclose(buf.lookup(SIM_BASE_FRAME, SIM_CAMERA_FRAME), expected, atol=1e-9)
        np.testing.assert_allclose(buf.lookup(SIM_CAMERA_BODY_FRAME, SIM_CAMERA_FRAME), F.OPTICAL_IN_BODY, atol=1e-9)
        assert images[-1].header.frame_id == infos[-1].header.frame_id == SIM_CAMERA_FRAME
        (info,) = n.get_publishers_info_by_topic("/camera/image_raw")
        assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        # a late subscriber gets the static frames too (transient local)
        late = TfBuffer(n, backend="drgmm")
        ros.until(lambda: late.tree.can_transform(SIM_BASE_FRAME, SIM_CAMERA_FRAME)[0], "the frames, late")
    finally:
        assert stop_node(sim) == 0


def test_where_tf2_ros_is_importable_the_buffer_is_tf2_ros(ros, monkeypatch):
    """The Jazzy path, with a stand-in tf2_ros module (the venv has none): TfBuffer('auto') takes tf2_ros's Buffer
    and TransformListener on the node, looks up (target, source) at the image's stamp, converts the
    TransformStamped, and turns tf2's exceptions into the tree's (same meaning, one line)."""
    import sys
    import types

    from rclpy.time import Time

    from drgmm_ros.conversions import geometry as geometry_conv, time as time_conv
    from drgmm_ros.tf import TfBuffer

    tf2 = types.ModuleType("tf2_ros")
    made = {}

    class TransformException(Exception):
        pass

    for name in ("LookupException", "ConnectivityException", "ExtrapolationException", "InvalidArgumentException"):
        setattr(tf2, name, type(name, (TransformException,), {}))
    tf2.TransformException = TransformException
    T = pose([0.1, 0.2, 0.3], "y", 0.7)

    class Buffer:
        def __init__(self, cache_time=None, node=None):
            made["buffer"] = (cache_time.nanoseconds, node)
            self.calls = []
            self.raise_next = None

        def lookup_transform(self, target_frame, source_frame, time, timeout=None):
            self.calls.append((target_frame, source_frame, time))
            if self.raise_next is not None:
                raise self.raise_next
            return geometry_conv.transform_to_msg(T, target_frame, source_frame, time.to_msg())

    def TransformListener(buffer, node, **kwargs):  # noqa: N802 - tf2_ros's class name
        made["listener"] = (buffer, node)
        return object()

    tf2.Buffer, tf2.TransformListener = Buffer, TransformListener
    monkeypatch.setitem(sys.modules, "tf2_ros", tf2)
    buf = TfBuffer(ros.node)
    assert buf.backend == "tf2_ros"
    assert made["buffer"] == (10 * S, ros.node) and made["listener"] == (buf._buffer, ros.node)
    stamp = time_conv.time_to_msg(42.5)
    np.testing.assert_allclose(buf.lookup("panda_link0", "camera_color_optical_frame", stamp), T, atol=1e-12)
    target, source, when = buf._buffer.calls[-1]
    assert (target, source, when) == ("panda_link0", "camera_color_optical_frame", Time.from_msg(stamp))
    buf.lookup("a", "b")
    assert buf._buffer.calls[-1][2] == Time()  # no stamp: the latest (time 0)
    for exc, ours in ((tf2.LookupException, F.UnknownFrameError), (tf2.ConnectivityException, F.ConnectivityError),
                      (tf2.ExtrapolationException, F.ExtrapolationError),
                      (tf2.InvalidArgumentException, F.InvalidFrameError), (TransformException, F.TransformError)):
        buf._buffer.raise_next = exc("why")
        with pytest.raises(ours, match="why"):
            buf.lookup("a", "b", stamp)
