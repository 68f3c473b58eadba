"""perception_node and camera_sim_node, each its own process over DDS (loopback, this run's domain).

* A rosbag2 bag (MCAP, written with ``rosbags``) of camera frames recorded from camera_sim_node in a session
  fixture: for three episodes (a new scene on ``/sim/next_episode``, the food set on ``/drgmm/food``), the raw CDR
  records of ``/camera/image_raw`` and ``/camera/camera_info`` as they came over DDS, with the simulator's
  ``/sim/context_truth``, the food and its camera frames on ``/tf_static``. About 11 MB: written to the test's
  temporary directory, never committed.
* Replay: the records are published as they are (what ``ros2 bag play`` does; ``/tf_static`` latched), one frame
  at a time, into a perception_node process with its shipped parameters (the camera pose from TF, the base frame
  the root link of the URDF on ``/robot_description``); every frame gives a context within 5 mm of the ground
  truth, with its choice.
* TF: a moved camera (its pose on ``/tf_static``, a wrong fallback parameter) and a camera on a moving link (its
  pose on ``/tf`` at two stamps, each frame matched by its stamp) give the right contexts; each tag seen is a frame
  on ``/tf``; with no TF and no fallback there is no context and the status names the frames it looked for.
* The bad-input matrix: an image before any camera_info, unsupported encoding, empty image, truncated data, a size
  that does not match camera_info, invalid camera_info, an image without tags, an unknown payload, a bad food on
  /drgmm/food, bad parameter values at run time (rejected) and at start (exit status 2, one line on stderr).
  The node is alive afterwards and publishes nothing wrong.

Conditions are waited on with deadlines (rosutil.wait_for), never fixed sleeps.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rosutil import CONFIG, DEADLINE, Participant, ros_env, start_node, stop_node, subscribe_statuses  # noqa: I001
import rosutil  # noqa: E402,I001

from geometry_msgs.msg import PoseArray  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,  # noqa: E402
                       qos_profile_sensor_data)
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402
from std_msgs.msg import Empty, String  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from drgmm_core.robot import frames as F  # noqa: E402
from drgmm_core.robot import vision as V  # noqa: E402
from drgmm_core.sim.camera import SIM_BASE_FRAME, SIM_CAMERA_BODY_FRAME, SIM_CAMERA_FRAME, camera_frames  # noqa: E402
from drgmm_core.tasks.feeding import CONTEXT_NAMES, random_scene  # noqa: E402
from drgmm_core.tasks.feeding import tags as FT  # noqa: E402
from drgmm_ros import bags  # noqa: E402
from drgmm_ros.conversions import (context as context_conv, geometry as geometry_conv, std as std_conv,  # noqa: E402
                                   time as time_conv, vision as vision_conv)
from drgmm_ros.tf import static_broadcaster_qos, static_listener_qos, tf_qos  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

TOL = 0.005  # m
FOOD_CODE = {"soup": 1.0, "apple": 2.0}
RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=100,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
TOPIC_TYPES = {"/camera/image_raw": "sensor_msgs/msg/Image", "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
               "/sim/context_truth": "drgmm_interfaces/msg/Context", "/drgmm/food": "std_msgs/msg/String",
               "/tf_static": "tf2_msgs/msg/TFMessage"}
EPISODES = (("soup", 4), ("apple", 4), ("soup", 4))  # food, frames per episode


class Ros(Participant):
    """This test's own rclpy context, node and executor (independent of other test modules' rclpy use)."""

    def __init__(self, name: str) -> None:
        super().__init__(name)



# ============================================================================ the bag, recorded from the simulator
def _settled(events: list, target: np.ndarray) -> list[int]:
    """Indices of image events bracketed by truths equal to ``target``: frames of that scene for sure (the
    simulator publishes each frame's truth right after its image)."""
    out, before, pending = [], None, []
    for i, (topic, _raw, values) in enumerate(events):
        if topic == "/camera/image_raw":
            if before is not None and np.array_equal(before, target):
                pending.append(i)
        elif topic == "/sim/context_truth":
            if np.array_equal(values, target):
                out += pending
            pending, before = [], values
    return out


@pytest.fixture(scope="session")
def sim_bag(tmp_path_factory) -> Path:
    """Three episodes of camera_sim_node frames (raw CDR as received), with truth and food, in an MCAP bag."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    out = tmp_path_factory.mktemp("perception_bag")
    sim = start_node("camera_sim_node", "--params-file", str(CONFIG / "camera_sim.yaml"), "-p", "seed:=11",
                     "-p", "rate:=12.0", log=out / "camera_sim.log")
    ros = Ros("perception_bag_recorder")
    events: list[tuple] = []  # (topic, raw bytes, truth values or None), in arrival order

    def keep(topic: str):
        def cb(raw: bytes) -> None:
            values = truth_values(raw) if topic == "/sim/context_truth" else None
            events.append((topic, raw, values))
        return cb

    n = ros.node
    n.create_subscription(Image, "/camera/image_raw", keep("/camera/image_raw"), qos_profile_sensor_data, raw=True)
    n.create_subscription(CameraInfo, "/camera/camera_info", keep("/camera/camera_info"), qos_profile_sensor_data,
                          raw=True)
    n.create_subscription(context_conv.Context, "/sim/context_truth", keep("/sim/context_truth"), LATCHED, raw=True)
    n.create_subscription(geometry_conv.TFMessage, "/tf_static", keep("/tf_static"), static_listener_qos(), raw=True)
    next_pub = n.create_publisher(Empty, "/sim/next_episode", RELIABLE)
    food_pub = n.create_publisher(String, "/drgmm/food", RELIABLE)
    segments = []  # (food, truth values, truth raw, [(info raw, image raw)])
    try:
        ros.until(lambda: sim.poll() is None and next_pub.get_subscription_count() > 0
                  and food_pub.get_subscription_count() > 0 and any(e[0] == "/sim/context_truth" for e in events)
                  and any(e[0] == "/tf_static" for e in events), "camera_sim_node, its frames and its first frame")
        tf_static = next(e[1] for e in events if e[0] == "/tf_static")
        previous = None
        for k, (food, frames) in enumerate(EPISODES):
            start = len(events)
            if k > 0:
                next_pub.publish(Empty())
            food_pub.publish(std_conv.string_to_msg(food))

            def target():  # the episode's truth: the first of a new scene with its food
                return next((e[2] for e in events[start:] if e[0] == "/sim/context_truth"
                             and (previous is None or not np.array_equal(e[2][:6], previous[:6]))
                             and e[2][6] == FOOD_CODE[food]), None)

            ros.until(lambda: target() is not None and len(_settled(events[start:], target())) >= frames,
                      f"{frames} frames of episode {k}")
            seg = events[start:]
            truth = target()
            picked = _settled(seg, truth)[:frames]
            info = next(e[1] for e in reversed(seg) if e[0] == "/camera/camera_info")
            truth_raw = next(e[1] for e in reversed(seg)
                             if e[0] == "/sim/context_truth" and np.array_equal(e[2], truth))
            segments.append((food, truth, truth_raw, [(info, seg[i][1]) for i in picked]))
            previous = truth
        assert sim.poll() is None
    finally:
        ros.close()
        stop_node(sim)

    bag = out / "camera_sim_bag"
    typestore = bags.typestore(TOPIC_TYPES.values(), get_typestore(Stores.ROS2_JAZZY))  # + drgmm_interfaces
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {t: w.add_connection(t, m, typestore=typestore) for t, m in TOPIC_TYPES.items()}
        t_ns = 1_000_000_000
        w.write(conns["/tf_static"], t_ns - 1_000_000, tf_static)
        for food, _truth, truth_raw, frames in segments:
            for topic, raw in (("/drgmm/food", bytes(serialize_message(std_conv.string_to_msg(food)))),
                               ("/sim/context_truth", truth_raw)):
                w.write(conns[topic], t_ns, raw)
                t_ns += 1_000_000
            for info, image in frames:
                w.write(conns["/camera/camera_info"], t_ns, info)
                w.write(conns["/camera/image_raw"], t_ns + 1000, image)
                t_ns += 100_000_000
    return bag


def truth_values(raw: bytes) -> np.ndarray:
    """The values of a raw sim/context_truth message."""
    return context_conv.context_from_msg(deserialize_message(raw, context_conv.Context)).values


def read_bag(bag: Path) -> list[tuple[str, bytes]]:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:
        return [(c.topic, bytes(raw)) for c, _t, raw in r.messages()]


def test_the_bag_holds_the_recorded_episodes(sim_bag):
    from rosbags.rosbag2 import Reader

    with Reader(sim_bag) as r:
        topics = {c.topic: c.msgtype for c in r.connections}
        counts = {t: i.msgcount for t, i in r.topics.items()}
    assert topics == TOPIC_TYPES
    n_frames = sum(f for _, f in EPISODES)
    assert counts["/camera/image_raw"] == counts["/camera/camera_info"] == n_frames
    assert counts["/sim/context_truth"] == counts["/drgmm/food"] == len(EPISODES)
    assert counts["/tf_static"] == 1
    records = read_bag(sim_bag)
    truths = [truth_values(raw) for t, raw in records if t == "/sim/context_truth"]
    assert [t[6] for t in truths] == [FOOD_CODE[f] for f, _ in EPISODES]
    assert all(not np.array_equal(a[:6], b[:6]) for a, b in zip(truths, truths[1:]))  # one scene per episode
    for t in truths:
        assert np.all(np.isfinite(t)) and len(t) == len(CONTEXT_NAMES)
    img = deserialize_message(next(raw for t, raw in records if t == "/camera/image_raw"), Image)
    assert (img.width, img.height, img.encoding) == (1280, 720, "mono8")
    info = deserialize_message(next(raw for t, raw in records if t == "/camera/camera_info"), CameraInfo)
    cam = vision_conv.camera_from_msg(info, np.eye(4))
    np.testing.assert_allclose(cam.K, FT.feeding_camera().K)
    # the camera's frames: the image's frame in camera_link in panda_link0, the simulated camera's pose
    assert img.header.frame_id == info.header.frame_id == SIM_CAMERA_FRAME
    tf = deserialize_message(next(raw for t, raw in records if t == "/tf_static"), geometry_conv.TFMessage)
    tree = F.TransformTree()
    for t in tf.transforms:
        parent, child, stamp, trans, quat = geometry_conv.transform_from_msg(t)
        tree.set_transform(parent, child, trans, quat, stamp, static=True)
    assert tree.parent(SIM_CAMERA_FRAME) == SIM_CAMERA_BODY_FRAME and tree.parent(SIM_CAMERA_BODY_FRAME) == SIM_BASE_FRAME
    np.testing.assert_allclose(tree.lookup(SIM_BASE_FRAME, SIM_CAMERA_FRAME), FT.feeding_camera().T_table_cam,
                               atol=1e-9)


# ============================================================================ replay into the perception node
class Probe(Ros):
    """Publishers of camera frames and food into one perception node; everything it publishes."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        n = self.node
        self.contexts: list = []  # drgmm_core.robot.context.Context of every drgmm/context message
        self.detections: list[PoseArray] = []
        self.markers: list[MarkerArray] = []
        self.status: list[tuple[str, str, str, dict]] = []
        n.create_subscription(context_conv.Context, "/drgmm/context",
                              lambda m: self.contexts.append(context_conv.context_from_msg(m)), RELIABLE)
        n.create_subscription(PoseArray, "/perception_node/detections", self.detections.append, RELIABLE)
        n.create_subscription(MarkerArray, "/perception_node/markers", self.markers.append, RELIABLE)
        subscribe_statuses(n, self.status, "/perception_node")
        self.image_pub = n.create_publisher(Image, "/camera/image_raw", qos_profile_sensor_data)
        self.info_pub = n.create_publisher(CameraInfo, "/camera/camera_info", qos_profile_sensor_data)
        self.food_pub = n.create_publisher(String, "/drgmm/food", RELIABLE)
        # TF as a static broadcaster and a robot_state_publisher publish it
        self.tf_static_pub = n.create_publisher(geometry_conv.TFMessage, "/tf_static", static_broadcaster_qos())
        self.tf_pub = n.create_publisher(geometry_conv.TFMessage, "/tf", tf_qos())
        self.tf: list = []  # every TransformStamped on /tf
        n.create_subscription(geometry_conv.TFMessage, "/tf", lambda m: self.tf.extend(m.transforms), tf_qos())
        self.description_pub = n.create_publisher(String, "/robot_description", LATCHED)
        self.resent = 0  # frames published again (best effort: lost on the way)

    def connected(self, proc) -> None:
        assert proc.poll() is None
        self.until(lambda: self.image_pub.get_subscription_count() > 0 and self.info_pub.get_subscription_count() > 0
                   and self.food_pub.get_subscription_count() > 0
                   and self.node.count_publishers("/drgmm/context") > 0
                   and self.node.count_publishers("/diagnostics") > 0
                   and self.node.count_publishers("/perception_node/detections") > 0
                   and self.tf_static_pub.get_subscription_count() > 0, "perception_node's topics")

    def context_of(self, stamp, timeout: float = 5.0):
        """The context stamped ``stamp`` (the image's), waited for."""
        t = time_conv.time_from_msg(stamp)
        self.until(lambda: any(c.stamp == t for c in self.contexts), f"the context stamped {t}", timeout)
        return next(c for c in self.contexts if c.stamp == t)

    def frame_context(self, image: bytes | Image, info: bytes | CameraInfo | None = None, tries: int = 5):
        """(detections, context) of a frame, sent again until its context comes: /tf_static is latched but may
        reach the node after the first frames (those give no context: no camera pose)."""
        img = deserialize_message(image, Image) if isinstance(image, bytes) else image
        key = (img.header.stamp.sec, img.header.stamp.nanosec)
        for _ in range(tries):
            self.frame(image, info)
            try:
                c = self.context_of(img.header.stamp, 2.0)
            except AssertionError:
                self.resent += 1
                continue

            def dets():  # those of the frame that gave the context: in its frame (earlier ones: the camera's)
                return [d for d in self.detections if (d.header.stamp.sec, d.header.stamp.nanosec) == key
                        and d.header.frame_id == c.frame_id]

            self.until(lambda: bool(dets()), "the detections of the context's frame")
            return dets()[-1], c
        raise AssertionError(f"no context for the frame stamped {time_conv.time_from_msg(img.header.stamp)}")

    def status_values(self, since: int = 0) -> list[dict]:
        return [s[3] for s in self.status[since:]]

    def statuses(self, since: int = 0, level: str | None = None) -> list[tuple[str, str, str, dict]]:
        return [s for s in self.status[since:] if level is None or s[1] == level]

    def frame(self, image: bytes | Image, info: bytes | CameraInfo | None = None, timeout: float = 1.5,
              tries: int = 5) -> PoseArray:
        """Publish (camera_info and) an image; wait for the detections of its stamp (re-sent when the
        best-effort frame was lost)."""
        img = deserialize_message(image, Image) if isinstance(image, bytes) else image
        stamp = (img.header.stamp.sec, img.header.stamp.nanosec)
        for _ in range(tries):
            if info is not None:
                self.info_pub.publish(info)
            self.image_pub.publish(image)
            try:
                self.until(lambda: any((d.header.stamp.sec, d.header.stamp.nanosec) == stamp for d in self.detections),
                           "the detections of a frame", timeout)
            except AssertionError:
                self.resent += 1
                continue
            return next(d for d in self.detections if (d.header.stamp.sec, d.header.stamp.nanosec) == stamp)
        raise AssertionError(f"no detections for the frame stamped {stamp}")


@pytest.fixture
def probe():
    p = Probe("perception_test")
    yield p
    p.close()


#: the base frame and the fallback camera pose as parameters (the simulated camera's pose): frames whose frame_id TF
#: does not know (``camera``, conversions' default) get contexts
FALLBACK = ("-p", f"base_frame:={SIM_BASE_FRAME}",
            "-p", f"T_table_cam:={[float(v) for v in FT.feeding_camera().T_table_cam.reshape(-1)]}")


def _perception(tmp_path: Path, *extra: str):
    return start_node("perception_node", "--params-file", str(CONFIG / "perception.yaml"), *extra,
                      log=tmp_path / "perception.log")


def test_bag_replay_gives_the_context_within_5mm(sim_bag, probe, tmp_path):
    """The shipped parameters: the camera's pose from the bag's /tf_static, the base frame the root link of the
    Panda's URDF on /robot_description."""
    from drgmm_ros.node_utils import default_urdf_path

    proc = _perception(tmp_path)
    try:
        probe.connected(proc)
        n_st = len(probe.status)
        probe.description_pub.publish(String(data=Path(default_urdf_path()).read_text()))
        records = read_bag(sim_bag)
        assert records[0][0] == "/tf_static"  # the bag's first record, played first
        probe.tf_static_pub.publish(records[0][1])
        probe.until(lambda: any(v.get("base_frame") == SIM_BASE_FRAME for v in probe.status_values(n_st)),
                    "the base frame from /robot_description")
        truth, food, worst = None, "soup", 0.0
        info = last = None
        for topic, raw in records[1:]:
            if topic == "/sim/context_truth":
                truth = truth_values(raw)
            elif topic == "/drgmm/food":
                new = deserialize_message(raw, String).data
                if new != food:
                    n0 = len(probe.status)
                    probe.food_pub.publish(raw)
                    probe.until(lambda: any(s[2] == f"food: {new}" for s in probe.statuses(n0)), "the food change")
                    food = new
            elif topic == "/camera/camera_info":
                info = raw
            elif topic == "/camera/image_raw":
                img = last = deserialize_message(raw, Image)
                dets, c = probe.frame_context(raw, info)
                ctx = c.values
                assert c.names == CONTEXT_NAMES
                assert c.stamp == time_conv.time_from_msg(img.header.stamp) > 0  # the image's: a stale one can be told
                assert c.frame_id == SIM_BASE_FRAME  # the base frame: the URDF's root link
                assert ctx[6] == truth[6] == FOOD_CODE[food]
                err = float(np.max(np.abs(ctx[:6] - truth[:6])))
                assert err < TOL, f"context error {err * 1000:.2f} mm"
                worst = max(worst, err)
                # the detections: the three tags, table frame, soup and apple plates at their truth
                assert dets.header.frame_id == SIM_BASE_FRAME and len(dets.poses) == 3
                poses = geometry_conv.poses_from_msg(dets)
                np.testing.assert_allclose([poses[0][0, 3], poses[0][1, 3], poses[1][0, 3], poses[1][1, 3]],
                                           truth[:4], atol=TOL)
        assert len({c.stamp for c in probe.contexts}) == sum(f for _, f in EPISODES)
        print(f"\nbag replay: {len(probe.contexts)} frames, worst context error {worst * 1000:.2f} mm, "
              f"{probe.resent} frames sent again")
        def markers_of_last():  # the markers of the last frame, by its stamp
            return next((m for m in probe.markers if m.markers and m.markers[0].header.stamp == last.header.stamp),
                        None)
        probe.until(lambda: markers_of_last() is not None, "the markers of the last frame")
        tags = vision_conv.tag_markers_from_msg(markers_of_last())
        assert [t[0] for t in tags] == list(FT.TAGS) and all(abs(t[2] - FT.SIM_TAG_SIZE) < 1e-12 for t in tags)
        probe.until(lambda: any(s[1] == "ok" and s[2] == "all tags seen" for s in probe.statuses()), "an ok status")
        ok = next(s[3] for s in probe.statuses() if s[1] == "ok" and s[2] == "all tags seen")
        assert (ok["camera_pose"], ok["base_frame"], ok["camera_frame"]) == ("tf", SIM_BASE_FRAME, SIM_CAMERA_FRAME)
        assert ok["base_frame_source"] == "topic"
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0


def test_the_status_turns_stale_when_images_stop_and_recovers(probe, tmp_path):
    rng = np.random.default_rng(5)
    proc = _perception(tmp_path, *FALLBACK, "-p", "status_period:=0.1", "-p", "stale_after:=0.5")
    try:
        probe.connected(proc)
        _, image, info = _scene_frame(rng, stamp_s=1)
        probe.frame(image, info)
        n0 = len(probe.status)
        probe.until(lambda: any(s[1] == "stale" and "no image on /camera/image_raw for" in s[2]
                                for s in probe.statuses(n0)), "a stale status")
        _, image, _ = _scene_frame(rng, stamp_s=2)
        probe.frame(image)
        n1 = len(probe.status)
        probe.until(lambda: any(s[1] != "stale" for s in probe.statuses(n1)), "a fresh status after the new image")
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0


# ============================================================================ the camera's pose from TF
def _visible_scene(rng, *cameras):
    """A random scene whose three tags every camera sees (the core detector, on a noise-free rendering)."""
    for _ in range(50):
        scene = random_scene(rng)
        if all(len(FT.feeding_detector(FT.SIM_TAG_SIZE).detect(FT.render_feeding_scene(c, scene, rng, noise=0.0),
                                                               c)) == 3 for c in cameras):
            return scene
    raise AssertionError("no scene with every tag in view")


def _static_camera(stamp, T_base_optical, base=SIM_BASE_FRAME, body=SIM_CAMERA_BODY_FRAME, optical=SIM_CAMERA_FRAME):
    """The /tf_static message of a camera driver plus its calibration: body in base, optical in body."""
    T_body, T_optical = camera_frames(T_base_optical)
    return geometry_conv.tf_message_to_msg([geometry_conv.transform_to_msg(T_body, base, body, stamp),
                                            geometry_conv.transform_to_msg(T_optical, body, optical, stamp)])


def _camera_frame(cam, scene, rng, stamp_s: float, frame_id: str = SIM_CAMERA_FRAME):
    img = FT.render_feeding_scene(cam, scene, rng)
    return (vision_conv.image_to_msg(img, "mono8", time_conv.time_to_msg(stamp_s), frame_id),
            vision_conv.camera_info_to_msg(cam, time_conv.time_to_msg(stamp_s), frame_id))


def _context_error(ctx, scene) -> float:
    return float(np.max(np.abs(ctx.values[:6] - scene.context("soup")[:6])))


def test_a_moved_camera_gives_the_right_context_from_tf_static_and_each_tag_is_a_tf_frame(probe, tmp_path):
    """The camera 27 cm from the simulator's pose, said by /tf_static; then the T_table_cam fallback set to the old
    pose: TF still wins (the fallback's contexts would be centimetres off). Each tag seen is a frame on /tf, child of the
    image's frame at its stamp, where the detection is."""
    rng = np.random.default_rng(8)
    moved = V.Camera.looking_at([0.1, 0.25, 1.05], FT.SIM_CAMERA_TARGET, 1280, 720, FT.SIM_CAMERA_FOV_X)
    assert np.linalg.norm(moved.T_table_cam[:3, 3] - FT.feeding_camera().T_table_cam[:3, 3]) > 0.25
    scene = _visible_scene(rng, moved, FT.feeding_camera())
    probe.tf_static_pub.publish(_static_camera(time_conv.time_to_msg(1.0), moved.T_table_cam))
    proc = _perception(tmp_path, "-p", f"base_frame:={SIM_BASE_FRAME}", "-p", "status_period:=0.2")
    try:
        probe.connected(proc)
        client = AsyncParameterClient(probe.node, "perception_node")
        assert client.wait_for_services(timeout_sec=DEADLINE)
        # the old pose (the fallback) applied to the moved camera's image: what a parameter-only node would say
        wrong = FT.context_from_detections(
            FT.feeding_detector(FT.SIM_TAG_SIZE).detect(FT.render_feeding_scene(moved, scene, rng), FT.feeding_camera()),
            "soup", FT.HEAD_OFFSET)
        assert np.max(np.abs(wrong[:6] - scene.context("soup")[:6])) > 0.05
        stamps = []
        for k in range(3):
            if k == 1:  # the fallback: the old pose; TF has the image's frame, so it is not used
                result = rosutil.call(lambda: client.set_parameters([Parameter(
                    "T_table_cam", value=[float(v) for v in FT.feeding_camera().T_table_cam.reshape(-1)])]),
                    spin=probe.spin, what="set T_table_cam")
                assert result.results[0].successful
            image, info = _camera_frame(moved, scene, rng, 500.0 + k)
            stamps.append(image.header.stamp)
            dets, c = probe.frame_context(image, info)
            assert c.frame_id == dets.header.frame_id == SIM_BASE_FRAME
            assert _context_error(c, scene) < TOL, f"context error {_context_error(c, scene) * 1000:.1f} mm"
        n0 = len(probe.status)
        probe.until(lambda: any(v.get("camera_pose") == "tf" for v in probe.status_values(n0)), "camera_pose tf")
        # the tags on /tf at the last frame's stamp, children of the optical frame
        last = stamps[-1]
        names = {f"tag_{t}" for t in FT.TAGS}

        def tags_at(stamp):
            return {t.child_frame_id: t for t in probe.tf if t.header.stamp == stamp and t.child_frame_id in names}

        probe.until(lambda: len(tags_at(last)) == 3, "the three tag frames on /tf")
        poses = dict(zip(FT.TAGS, geometry_conv.poses_from_msg(dets)))
        for tag, t in tags_at(last).items():
            assert t.header.frame_id == SIM_CAMERA_FRAME
            _, _, _, trans, quat = geometry_conv.transform_from_msg(t)
            T_base_tag = moved.T_table_cam @ F.matrix_from_tq(trans, quat)
            np.testing.assert_allclose(T_base_tag, poses[tag.removeprefix("tag_")], atol=1e-6)
        np.testing.assert_allclose([poses["soup_plate"][0, 3], poses["soup_plate"][1, 3]], scene.soup_xy, atol=TOL)
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0


def test_a_camera_on_a_moving_link_is_looked_up_at_each_frames_stamp(probe, tmp_path):
    """The camera's link on /tf at two stamps with two poses (a camera on the arm), its optical frame on
    /tf_static; frames at both stamps, sent after both poses: each context is right, so each frame was mapped with
    the pose of its own stamp (the latest pose would put the first one centimetres off). A frame at a stamp TF
    does not cover gives no context and an error status that says why."""
    rng = np.random.default_rng(3)
    cams = [V.Camera.looking_at(eye, FT.SIM_CAMERA_TARGET, 1280, 720, FT.SIM_CAMERA_FOV_X)
            for eye in ([0.0, 0.0, 1.1], [-0.05, 0.15, 1.15])]
    scene = _visible_scene(rng, *cams)
    body, optical = "wrist_camera_link", "wrist_camera_optical_frame"
    probe.tf_static_pub.publish(geometry_conv.tf_message_to_msg(
        [geometry_conv.transform_to_msg(F.OPTICAL_IN_BODY, body, optical, time_conv.time_to_msg(1.0))]))
    proc = _perception(tmp_path, "-p", f"base_frame:={SIM_BASE_FRAME}", "-p", "warn_period:=0.0")
    try:
        probe.connected(proc)
        probe.until(lambda: probe.tf_pub.get_subscription_count() > 0, "perception_node's /tf subscription")
        stamps = (700.0, 700.5)
        for cam, t in zip(cams, stamps):
            T_body = camera_frames(cam.T_table_cam)[0]
            probe.tf_pub.publish(geometry_conv.tf_message_to_msg(
                [geometry_conv.transform_to_msg(T_body, SIM_BASE_FRAME, body, time_conv.time_to_msg(t))]))
        for cam, t in zip(cams, stamps):
            image, info = _camera_frame(cam, scene, rng, t, optical)
            _, c = probe.frame_context(image, info)  # sent again while /tf has not reached the node
            assert _context_error(c, scene) < TOL, f"{t}: context error {_context_error(c, scene) * 1000:.1f} mm"
        # a stamp past the link's last pose: extrapolation, no context, the status says so
        n_st, n_ctx = len(probe.status), len(probe.contexts)
        image, info = _camera_frame(cams[1], scene, rng, 702.0, optical)
        probe.frame(image, info)
        probe.until(lambda: any(s[1] == "error" and "no context" in s[2] and repr(optical) in s[2]
                                and "extrapolation into the future" in s[2] for s in probe.statuses(n_st)),
                    "an error status naming the extrapolation")
        assert len(probe.contexts) == n_ctx
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0


def test_without_tf_or_fallback_there_is_no_context_and_the_status_says_why(probe, tmp_path):
    """No base frame (no URDF, base_frame empty): no context, the status says so. A base frame but no transform
    for the image's frame and an empty T_table_cam: no context, the status names both frames; detections stay in
    the image's frame. Setting T_table_cam at run time: contexts (camera_pose parameter); emptying it: none again."""
    rng = np.random.default_rng(4)
    cam = FT.feeding_camera()
    scene = _visible_scene(rng, cam)
    stamp = iter(np.arange(800.0, 900.0))
    proc = _perception(tmp_path, "-p", "warn_period:=0.0", "-p", "status_period:=0.2",
                       "-p", "robot_description_timeout:=3600.0")

    def no_context(expect: list[str]) -> None:
        n_st, n_ctx = len(probe.status), len(probe.contexts)
        image, info = _camera_frame(cam, scene, rng, next(stamp))
        dets = probe.frame(image, info)
        assert dets.header.frame_id == SIM_CAMERA_FRAME and len(dets.poses) == 3  # in the camera's frame
        probe.until(lambda: any(s[1] == "error" and all(e in s[2] for e in expect) for s in probe.statuses(n_st)),
                    f"an error status with {expect}")
        assert len(probe.contexts) == n_ctx
        assert any(v.get("camera_pose") == "none" for v in probe.status_values(n_st))

    try:
        probe.connected(proc)
        no_context(["no context", "no base frame", "/robot_description"])
        client = AsyncParameterClient(probe.node, "perception_node")
        assert client.wait_for_services(timeout_sec=DEADLINE)

        def set_param(name, value) -> None:
            result = rosutil.call(lambda n=name, v=value: client.set_parameters([Parameter(n, value=v)]),
                                  spin=probe.spin, what=f"set {name}")
            assert result.results[0].successful, result.results[0].reason

        set_param("base_frame", SIM_BASE_FRAME)
        no_context(["no context", f"no transform from {SIM_CAMERA_FRAME!r}", repr(SIM_BASE_FRAME),
                    "T_table_cam (the fallback) is empty"])
        set_param("T_table_cam", [float(v) for v in cam.T_table_cam.reshape(-1)])
        n_st = len(probe.status)
        image, info = _camera_frame(cam, scene, rng, next(stamp))
        probe.frame(image, info)
        c = probe.context_of(image.header.stamp)
        assert c.frame_id == SIM_BASE_FRAME and _context_error(c, scene) < TOL
        probe.until(lambda: any(v.get("camera_pose") == "parameter" for v in probe.status_values(n_st)),
                    "camera_pose parameter")
        set_param("T_table_cam", [])
        no_context(["no context", "T_table_cam (the fallback) is empty"])
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0


def test_without_a_urdf_the_base_frame_is_the_pandas_root_after_the_timeout(probe, tmp_path):
    """As the other nodes: no URDF within robot_description_timeout -> the Panda of example-robot-data (its root
    link, with a warning); a URDF that comes later gives its own root."""
    proc = _perception(tmp_path, "-p", "robot_description_timeout:=0.0", "-p", "status_period:=0.1")
    try:
        probe.connected(proc)
        probe.until(lambda: any(v.get("base_frame_source") == "panda_default" and v.get("base_frame") == "panda_link0"
                                for v in probe.status_values()), "the Panda's root as the base frame")
        assert "the root link of the Panda of example-robot-data" in (tmp_path / "perception.log").read_text()
        urdf = '<robot name="r"><link name="world_base"/><link name="l1"/><joint name="j" type="fixed">' \
               '<parent link="world_base"/><child link="l1"/></joint></robot>'
        n0 = len(probe.status)
        probe.description_pub.publish(String(data=urdf))
        probe.until(lambda: any(v.get("base_frame_source") == "topic" and v.get("base_frame") == "world_base"
                                for v in probe.status_values(n0)), "the URDF's root as the base frame")
    finally:
        assert stop_node(proc) == 0


# ============================================================================ the bad-input matrix
def _scene_frame(rng, scene=None, extra=(), stamp_s: int = 0):
    cam = FT.feeding_camera()
    scene = scene or random_scene(rng)
    img = FT.render_feeding_scene(cam, scene, rng, extra_tags=extra)
    stamp = time_conv.time_to_msg(100.0 + stamp_s)
    return (scene, vision_conv.image_to_msg(img, "mono8", stamp, SIM_CAMERA_FRAME),
            vision_conv.camera_info_to_msg(cam, frame_id=SIM_CAMERA_FRAME))


def _log_count(path: Path, text: str) -> int:
    return path.read_text(errors="replace").count(text)


def test_bad_inputs_are_skipped_with_a_status_and_the_node_stays_up(probe, tmp_path):
    from test_vision import free_spot

    rng = np.random.default_rng(21)
    proc = _perception(tmp_path, *FALLBACK, "-p", "warn_period:=0.0")
    log = tmp_path / "perception.log"
    stamp = iter(range(1, 1000))

    def bad(msg: Image, expect: str, info: CameraInfo | None = None, keeps_camera: bool = False) -> None:
        """A bad frame: an error status that says why, no context, no detections for it; the node is up.
        ``keeps_camera``: the bad one is the camera_info; the node keeps its last good camera (its frames may give
        contexts)."""
        n_st, n_ctx, n_det = len(probe.status), len(probe.contexts), len(probe.detections)
        for _ in range(5):  # best effort: re-send until the node reacts
            if info is not None:
                probe.info_pub.publish(info)
            probe.image_pub.publish(msg)
            try:
                probe.until(lambda: any(expect in s[2] for s in probe.statuses(n_st, "error")),
                            f"status {expect!r}", 3.0)
                break
            except AssertionError:
                continue
        else:
            raise AssertionError(f"no error status containing {expect!r}")
        if not keeps_camera:  # nothing for the bad frame, by its stamp (others may be late answers to good frames)
            key, t = (msg.header.stamp.sec, msg.header.stamp.nanosec), time_conv.time_from_msg(msg.header.stamp)
            assert not [c for c in probe.contexts[n_ctx:] if c.stamp == t], probe.contexts[n_ctx:]
            assert not [d for d in probe.detections[n_det:]
                        if (d.header.stamp.sec, d.header.stamp.nanosec) == key], probe.detections[n_det:]
        assert proc.poll() is None

    def good(scene, msg: Image) -> np.ndarray:
        probe.frame(msg, info)
        ctx = probe.context_of(msg.header.stamp).values  # by its stamp: a late context of a re-sent frame is not it
        assert np.max(np.abs(ctx[:6] - scene.context("soup")[:6])) < TOL
        return ctx

    try:
        probe.connected(proc)
        scene, msg, info = _scene_frame(rng, stamp_s=next(stamp))
        # 1. an image before any camera_info
        bad(msg, "no camera_info")
        # 2. a camera_info without intrinsics: ignored, the node still has none
        bad(msg, "camera_info ignored", info=CameraInfo(width=1280, height=720))
        # a good frame: the node works
        probe.info_pub.publish(info)
        ctx = good(scene, _scene_frame(rng, scene, stamp_s=next(stamp))[1])
        assert ctx[6] == 1.0
        # 2b. an unsupported distortion model, and D of the wrong size: a clear error, the last good camera kept
        fov = vision_conv.camera_info_to_msg(FT.feeding_camera())
        fov.distortion_model, fov.d = "fov", [0.1]
        bad(msg, "distortion model 'fov' is not supported", info=fov, keeps_camera=True)
        ragged = vision_conv.camera_info_to_msg(FT.feeding_camera())
        ragged.distortion_model, ragged.d = "equidistant", [0.1, 0.0, 0.0, 0.0, 0.0]
        bad(msg, "distortion model equidistant takes 4 coefficients, got 5", info=ragged, keeps_camera=True)
        ctx = good(scene, _scene_frame(rng, scene, stamp_s=next(stamp))[1])
        # 3. unsupported encoding, empty image, truncated data, a size that does not match camera_info (stamps of
        # their own: no good frame has them)
        wrong = vision_conv.image_to_msg(np.zeros((720, 1280), np.uint8), "mono8", time_conv.time_to_msg(101.0))
        wrong.encoding = "yuv422"
        bad(wrong, "unsupported image encoding 'yuv422'")
        bad(Image(encoding="mono8"), "empty image")
        short = vision_conv.image_to_msg(np.zeros((720, 1280), np.uint8), "mono8", time_conv.time_to_msg(102.0))
        short.data = bytes(short.data)[: 1280 * 300]
        bad(short, "image data too short")
        bad(vision_conv.image_to_msg(np.zeros((480, 640), np.uint8), "mono8", time_conv.time_to_msg(103.0)),
            "but camera_info says 1280x720")
        float_img = vision_conv.image_to_msg(np.zeros((720, 1280), np.uint8), "mono8", time_conv.time_to_msg(104.0))
        float_img.encoding, float_img.step = "32FC1", 1280 * 4
        bad(float_img, "unsupported image encoding '32FC1'")
        # 4. an image without tags: empty detections, no context, a warning that names the missing tags
        n_st, n_ctx = len(probe.status), len(probe.contexts)
        noise = vision_conv.image_to_msg(rng.integers(0, 256, (720, 1280), dtype=np.uint8), "mono8",
                                         time_conv.time_to_msg(200.0 + next(stamp)), SIM_CAMERA_FRAME)
        assert len(probe.frame(noise, info).poses) == 0
        probe.until(lambda: any("soup_plate, apple_plate, head not seen" in s[2] for s in probe.statuses(n_st, "warn")),
                    "a missing-tags warning")
        noise_t = time_conv.time_from_msg(noise.header.stamp)
        assert not [c for c in probe.contexts[n_ctx:] if c.stamp == noise_t], probe.contexts[n_ctx:]
        # 5. an unknown payload in view: ignored, logged once, the context is still right (bgr8 this time)
        cam = FT.feeding_camera()
        scene2 = random_scene(rng)
        spoon = [V.flat_tag("spoon", free_spot(scene2, cam), 0.0, FT.SIM_TAG_SIZE, 0.3)]
        for _ in range(3):
            img = FT.render_feeding_scene(cam, scene2, rng, extra_tags=spoon)
            good(scene2, vision_conv.image_to_msg(np.repeat(img[:, :, None], 3, axis=2), "bgr8",
                                                  time_conv.time_to_msg(300.0 + next(stamp)), SIM_CAMERA_FRAME))
        probe.until(lambda: _log_count(log, "unknown payload 'spoon'") >= 1, "the unknown-payload log line")
        assert _log_count(log, "unknown payload 'spoon'") == 1
        # 6. the food: a bad value on /drgmm/food is ignored (warning), a good one is taken
        n_st = len(probe.status)
        probe.food_pub.publish(String(data="banana"))
        probe.until(lambda: any("'banana' ignored" in s[2] for s in probe.statuses(n_st, "warn")), "food warning")
        assert good(scene2, _scene_frame(rng, scene2, stamp_s=next(stamp))[1])[6] == 1.0
        # 7. bad parameter values at run time: rejected, the node keeps its values
        client = AsyncParameterClient(probe.node, "perception_node")
        assert client.wait_for_services(timeout_sec=DEADLINE)
        for name, value in [("food", "banana"), ("tag_size", -0.1), ("T_table_cam", [1.0] * 15),
                            ("T_table_cam", [2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0,
                                             0.0, 0.0, 0.0, 1.0]),
                            ("head_offset", [0.0, 5.0, 0.0]), ("status_period", 3.0)]:
            result = rosutil.call(lambda n=name, v=value: client.set_parameters([Parameter(n, value=v)]),
                                  spin=probe.spin, what=f"set {name}")
            assert not result.results[0].successful, name
        result = rosutil.call(lambda: client.set_parameters([Parameter("food", value="apple")]), spin=probe.spin,
                              what="set food")
        assert result.results[0].successful
        ctx = good(scene2, _scene_frame(rng, scene2, stamp_s=next(stamp))[1])
        assert ctx[6] == 2.0  # apple now; the rejected values changed nothing (the context is still right)
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0


def _start_fails(executable: str, *ros_args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).parent / executable
    return subprocess.run([str(exe), "--ros-args", *ros_args], env=ros_env(), capture_output=True, text=True,
                          timeout=DEADLINE)


@pytest.mark.parametrize("executable, arg, expect", [
    ("perception_node", "food:=banana", "food"),
    ("perception_node", "tag_size:=-1.0", "tag_size"),
    ("perception_node", "T_table_cam:=[1.0,0.0,0.0]", "T_table_cam must be 16"),
    ("camera_sim_node", "encoding:=yuv422", "encoding"),
    ("camera_sim_node", "rate:=0.0", "rate"),
    ("camera_sim_node", "frame_id:=camera_link", "three different non-empty frames"),
    ("perception_node", "robot_description_timeout:=-1.0", "robot_description_timeout"),
])
def test_a_bad_parameter_at_start_exits_with_one_clear_line(executable, arg, expect):
    r = _start_fails(executable, "-p", arg)
    assert r.returncode == 2
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1 and "error" in lines[0] and expect in lines[0], lines


# ============================================================================ the simulator on its own
def test_camera_sim_episodes_food_and_encoding(tmp_path):
    """Scene k is the k-th random_scene draw of the seed; episode_period advances it; random_food publishes
    the food on /drgmm/food and the truth carries it; bgr8 frames with a matching camera_info."""
    sim = start_node("camera_sim_node", "--params-file", str(CONFIG / "camera_sim.yaml"), "-p", "seed:=5",
                     "-p", "rate:=20.0", "-p", "episode_period:=0.25", "-p", "random_food:=true",
                     "-p", "encoding:=bgr8", log=tmp_path / "camera_sim.log")
    ros = Ros("camera_sim_test")
    truths, foods, images, infos, status = [], [], [], [], []
    n = ros.node
    n.create_subscription(context_conv.Context, "/sim/context_truth", lambda m: truths.append(np.asarray(m.values)),
                          RELIABLE)
    n.create_subscription(String, "/drgmm/food", lambda m: foods.append(m.data), RELIABLE)
    n.create_subscription(Image, "/camera/image_raw", images.append, qos_profile_sensor_data)
    n.create_subscription(CameraInfo, "/camera/camera_info", infos.append, qos_profile_sensor_data)
    subscribe_statuses(n, status, "/camera_sim_node")

    def scenes() -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for t in truths:
            if not out or not np.array_equal(t[:6], out[-1][:6]):
                out.append(t)
        return out

    try:
        ros.until(lambda: len(scenes()) >= 4 and images and infos and foods, "four scenes")
        draws = np.random.default_rng(5)
        expected = [random_scene(draws).context("soup")[:6] for _ in range(12)]
        got = scenes()[1:4]  # the first one may predate our subscription
        for t in got:
            assert any(np.allclose(t[:6], e) for e in expected)
        idx = [next(i for i, e in enumerate(expected) if np.allclose(t[:6], e)) for t in got]
        assert idx == list(range(idx[0], idx[0] + 3))  # consecutive draws: one per episode
        assert set(foods) <= {"soup", "apple"} and all(t[6] in (1.0, 2.0) for t in truths)
        # the truth follows the food the simulator announced: every truth of an episode's scene carries that
        # episode's food, and the episodes' foods are the announcements', in order
        for t in got:
            assert {u[6] for u in truths if np.array_equal(u[:6], t[:6])} == {t[6]}, t

        def announced() -> bool:
            codes, said = [t[6] for t in got], [FOOD_CODE[f] for f in foods]
            return any(said[i:i + len(codes)] == codes for i in range(len(said)))
        ros.until(announced, "the announcements of the three episodes' foods")
        # playing the user, it follows no drgmm/food: a late echo of its own announcement would set an earlier
        # episode's food on a later scene (seen in a flake tally: one scene's truths with both foods)
        def subscriptions() -> dict:
            return dict(n.get_subscriber_names_and_types_by_node("camera_sim_node", "/"))
        ros.until(lambda: "/sim/next_episode" in subscriptions(), "the camera's subscriptions in the graph")
        assert "/drgmm/food" not in subscriptions(), subscriptions()
        def frame():  # an image and the camera_info of the same frame (by stamp; best effort: either can be lost)
            by_stamp = {(i.header.stamp.sec, i.header.stamp.nanosec): i for i in infos}
            return next(((m, by_stamp[(m.header.stamp.sec, m.header.stamp.nanosec)]) for m in images
                         if (m.header.stamp.sec, m.header.stamp.nanosec) in by_stamp), None)
        ros.until(lambda: frame() is not None, "an image and its camera_info")
        img_msg, info = frame()
        img = vision_conv.image_from_msg(img_msg)
        assert img.shape == (720, 1280, 3) and img_msg.encoding == "bgr8"
        assert np.array_equal(img[:, :, 0], img[:, :, 2])  # grey in three channels
        cam = vision_conv.camera_from_msg(info, np.eye(4))
        assert (cam.width, cam.height) == (1280, 720) and info.header.frame_id == SIM_CAMERA_FRAME
        eps = [int(v["episode"]) for _name, _lvl, _msg, v in status]
        assert eps == sorted(eps) and len(eps) >= 2
        assert sim.poll() is None
    finally:
        ros.close()
        assert stop_node(sim) == 0


# ============================================================================ a task file of one's own
ONE_TAG_TASK = """
task: one_box
tags:
  box: {size: 0.06}
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_y, tag: box, quantity: y}
  - {name: box_z, tag: box, quantity: z}
  - {name: box_yaw, tag: box, quantity: yaw}
"""


def test_a_task_file_of_one_tag_gives_its_own_context(probe, tmp_path):
    """``task:=<file>``: the detector knows the file's tag at its printed size, the context is the file's entries
    (x, y, z and yaw of one tag, named as the file names them); the feeding tags are unknown payloads."""
    path = tmp_path / "one_box.task.yaml"
    path.write_text(ONE_TAG_TASK)
    cam = FT.feeding_camera()
    rng = np.random.default_rng(11)
    proc = _perception(tmp_path, *FALLBACK, "-p", f"task:={path}")
    try:
        probe.until(lambda: proc.poll() is None and probe.image_pub.get_subscription_count() > 0
                    and probe.info_pub.get_subscription_count() > 0
                    and probe.node.count_publishers("/drgmm/context") > 0
                    and probe.node.count_publishers("/perception_node/detections") > 0, "perception_node's topics")
        for k in range(3):
            xy, z, yaw = np.array([rng.uniform(0.4, 0.6), rng.uniform(-0.2, 0.2)]), rng.uniform(0.0, 0.1), \
                rng.uniform(-np.pi, np.pi)
            head = V.flat_tag("head", np.array([0.45, -0.25 if xy[1] > 0 else 0.25]), 0.0, 0.06)
            img = V.render(cam, [V.flat_tag("box", xy, z, 0.06, yaw), head], rng)
            stamp = time_conv.time_to_msg(500.0 + k)
            _, ctx = probe.frame_context(vision_conv.image_to_msg(img, "mono8", stamp, "camera"),
                                         vision_conv.camera_info_to_msg(cam, stamp, "camera"))
            assert ctx.names == ("box_x", "box_y", "box_z", "box_yaw") and ctx.frame_id == SIM_BASE_FRAME
            assert np.max(np.abs(ctx.values[:3] - [xy[0], xy[1], z])) < 0.005, (ctx.values, xy, z)
            assert abs(np.angle(np.exp(1j * (ctx.values[3] - yaw)))) < np.radians(2.0), (ctx.values[3], yaw)
        # a frame without the box: no context, the status names the missing tag and the task
        n_st = len(probe.status)
        stamp = time_conv.time_to_msg(600.0)
        probe.frame(vision_conv.image_to_msg(V.render(cam, [head], rng), "mono8", stamp, "camera"),
                    vision_conv.camera_info_to_msg(cam, frame_id="camera"))
        probe.until(lambda: any(s[3].get("missing_tags") == "box" and s[3].get("task") == "one_box"
                                for s in probe.statuses(n_st, "warn")), "the missing tag's status")
        assert not any(c.stamp == 600.0 for c in probe.contexts)
        log = tmp_path / "perception.log"
        probe.until(lambda: _log_count(log, "unknown payload 'head'") >= 1, "the unknown-payload log line")
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0


@pytest.mark.parametrize("task, expect", [("nosuch", "task 'nosuch': no such file and no shipped task"),
                                          ("/tmp/no/such.task.yaml", "no such file")])
def test_an_unknown_task_at_start_exits_with_one_clear_line(task, expect):
    r = _start_fails("perception_node", "-p", f"task:={task}")
    assert r.returncode == 2
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1 and "error" in lines[0] and expect in lines[0], lines


def test_a_task_file_with_a_mistake_exits_naming_the_key(tmp_path):
    path = tmp_path / "bad.task.yaml"
    path.write_text(ONE_TAG_TASK.replace("quantity: yaw", "quantity: yawn"))
    r = _start_fails("perception_node", "-p", f"task:={path}")
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1
    assert f"{path}: context[3].quantity: 'yawn' is not one of x, y, z, yaw" in lines[0], lines
