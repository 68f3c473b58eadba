"""Every frame connected in TF in the simulated set-up (REP 105).

The core: :class:`drgmm_core.robot.urdf.LinkTransforms` (robot_state_publisher's computation) against Pinocchio's
forward kinematics of every link, on the Panda and on a URDF with every joint type, unaligned axes and a mimic
joint; what it refuses. Over DDS: executor_sim_node, camera_sim_node, perception_node and policy_node started as
the launch file's simulated set-up starts them (robot.yaml, their params files); /tf_static and /tf collected into
a :class:`drgmm_core.robot.frames.TransformTree`; every frame of the tree and every frame_id the nodes publish
(image, camera_info, ground truth, context, detections, markers, planned path) connected to the robot's root at the
message's stamp; the tool frame's TF at a joint state's stamp equal to the forward kinematics of that joint state,
while the arm moves.
"""

from __future__ import annotations

import time

import rosutil  # noqa: F401,I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, Participant, start_node, stop_node

import numpy as np
import pinocchio as pin
import pytest
import yaml

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot import frames
from drgmm_core.robot.kinematics import build_robot, panda_urdf_path
from drgmm_core.robot.urdf import LinkTransforms, urdf_joints

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

PANDA = panda_urdf_path().read_text()

#: every joint type, an unaligned axis (not unit length), rpy origins, a continuous joint, a mimic with multiplier
#: and offset, a floating and a planar joint
ALL_TYPES = """<?xml version="1.0"?>
<robot name="every_joint">
  <link name="base"/> <link name="a"/> <link name="b"/> <link name="c"/> <link name="d"/> <link name="e"/>
  <link name="f"/> <link name="g"/>
  <joint name="j_rev" type="revolute">
    <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.7 1.1"/> <parent link="base"/> <child link="a"/>
    <axis xyz="0 2 2"/> <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <joint name="j_fixed" type="fixed">
    <origin xyz="0 0 0.25" rpy="-1.2 0.4 0.0"/> <parent link="a"/> <child link="b"/>
  </joint>
  <joint name="j_cont" type="continuous">
    <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/> <parent link="b"/> <child link="c"/>
    <axis xyz="1 0 0"/>
  </joint>
  <joint name="j_pris" type="prismatic">
    <origin xyz="0 0.1 0" rpy="0.2 0.1 -0.3"/> <parent link="c"/> <child link="d"/>
    <axis xyz="1 1 0"/> <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="j_mimic" type="revolute">
    <origin xyz="0 0 0.1"/> <parent link="d"/> <child link="e"/>
    <axis xyz="0 0 1"/> <limit lower="-3" upper="3" effort="1" velocity="1"/>
    <mimic joint="j_rev" multiplier="-0.5" offset="0.25"/>
  </joint>
  <joint name="j_float" type="floating">
    <origin xyz="1 1 1"/> <parent link="base"/> <child link="f"/>
  </joint>
  <joint name="j_planar" type="planar">
    <origin xyz="0 0 -0.5" rpy="0 0 0.5"/> <parent link="e"/> <child link="g"/>
    <axis xyz="0 0 1"/>
  </joint>
</robot>
"""


def poses_in_root(links: LinkTransforms, positions: dict, default=None) -> dict[str, np.ndarray]:
    """The pose of every link reached from the root, composing the static and moving transforms."""
    edges = {t.child: t for t in links.static_transforms() + links.moving_transforms(positions, default)}
    out = {links.root: np.eye(4)}

    def pose(link: str) -> np.ndarray:
        if link not in out:
            t = edges[link]
            out[link] = pose(t.parent) @ t.matrix
        return out[link]

    for child in edges:
        pose(child)
    return out


def pinocchio_link_poses(model: pin.Model, q: np.ndarray) -> dict[str, np.ndarray]:
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    return {f.name: data.oMf[i].homogeneous for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY}


# ============================================================================ the core
def test_the_panda_links_are_pinocchios_forward_kinematics_of_each_link():
    links = LinkTransforms(PANDA)
    assert links.root == "panda_link0" and links.skipped == ()
    assert [j.name for j in links.static] == ["panda_joint8", "panda_hand_joint", "panda_hand_tcp_joint"]
    assert [(t.parent, t.child) for t in links.static_transforms()] == [
        ("panda_link7", "panda_link8"), ("panda_link8", "panda_hand"), ("panda_hand", "panda_hand_tcp")]
    model = pin.buildModelFromXML(PANDA)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = model.lowerPositionLimit + rng.random(model.nq) * (model.upperPositionLimit - model.lowerPositionLimit)
        names = [model.names[i] for i in range(1, model.njoints)]
        ours = poses_in_root(links, dict(zip(names, q)))
        theirs = pinocchio_link_poses(model, q)
        assert set(ours) == set(theirs) == set(links_of(PANDA))
        for name, T in theirs.items():
            np.testing.assert_allclose(ours[name], T, atol=1e-12, err_msg=name)


def links_of(xml: str) -> list[str]:
    import xml.etree.ElementTree as ET

    return [el.get("name") for el in ET.fromstring(xml).findall("link")]


def test_every_joint_type_unaligned_axes_and_a_mimic_match_pinocchio():
    links = LinkTransforms(ALL_TYPES)
    assert links.root == "base"
    assert links.skipped == ("j_float",)  # robot_state_publisher: no TF of a floating joint
    assert [j.name for j in links.static] == ["j_fixed", "j_planar"]  # planar: fixed at its origin
    assert [j.name for j in links.moving] == ["j_rev", "j_cont", "j_pris", "j_mimic"]
    model = pin.buildModelFromXML(ALL_TYPES, True)  # mimic joints as mimics
    data = model.createData()
    rng = np.random.default_rng(3)
    for _ in range(20):
        rev, cont, pris = rng.uniform(-3, 3), rng.uniform(-6, 6), rng.uniform(-1, 1)
        q = pin.neutral(model)  # the floating and planar joints at their origin
        for name, value in (("j_rev", rev), ("j_pris", pris)):
            q[model.joints[model.getJointId(name)].idx_q] = value
        i_cont = model.joints[model.getJointId("j_cont")].idx_q
        q[i_cont:i_cont + 2] = np.cos(cont), np.sin(cont)
        ours = poses_in_root(links, {"j_rev": rev, "j_cont": cont, "j_pris": pris})
        theirs = pinocchio_link_poses(model, q)
        assert "f" not in ours and set(ours) == set(theirs) - {"f", "universe"}
        for name in ours:
            np.testing.assert_allclose(ours[name], theirs[name], atol=1e-12, err_msg=name)


def test_positions_follow_robot_state_publishers_rules():
    links = LinkTransforms(ALL_TYPES)
    # a joint without a position has no transform; a mimic follows its joint; its own position wins
    assert links.positions({"j_rev": 0.5}) == {"j_rev": 0.5, "j_mimic": -0.5 * 0.5 + 0.25}
    assert links.positions({"j_rev": 0.5, "j_mimic": 2.0}) == {"j_rev": 0.5, "j_mimic": 2.0}
    assert [t.child for t in links.moving_transforms({"j_cont": 1.0})] == ["c"]
    # a default locks the others there (the simulated arm's joints not in joint_names)
    assert links.positions({"j_cont": 1.0}, default=0.0) == {"j_rev": 0.0, "j_cont": 1.0, "j_pris": 0.0,
                                                            "j_mimic": 0.25}
    with pytest.raises(DrgmmInputError, match="j_pris"):
        links.moving_transforms({"j_pris": float("nan")})
    joint = urdf_joints(ALL_TYPES)[0]
    np.testing.assert_allclose(joint.axis, [0.0, 2 ** -0.5, 2 ** -0.5])


@pytest.mark.parametrize("change, words", [
    (('type="continuous"', 'type="spherical"'), "unknown type 'spherical'"),
    (('xyz="0.05 0 0"', 'xyz="0.05 0"'), "j_cont origin xyz"),
    (('rpy="0.3 -0.7 1.1"', 'rpy="0.3 nan 1.1"'), "j_rev origin rpy"),
    (('<axis xyz="1 0 0"/>', '<axis xyz="0 0 0"/>'), "j_cont has a zero axis"),
    (('mimic joint="j_rev"', 'mimic joint="nope"'), "mimics 'nope'"),
    (('<child link="b"/>', '<child link="a"/>'), "root links"),
])
def test_a_urdf_that_gives_no_transforms_is_refused_with_one_line(change, words):
    with pytest.raises(DrgmmInputError, match=words):
        LinkTransforms(ALL_TYPES.replace(*change, 1))


def test_the_transforms_fill_a_tree_whose_lookups_are_the_forward_kinematics():
    """The tree of frames.TransformTree (what the nodes look transforms up in) from the core's transforms."""
    links = LinkTransforms(PANDA)
    tree = frames.TransformTree()
    for t in links.static_transforms():
        tree.set_transform(t.parent, t.child, *frames.tq_from_matrix(t.matrix), 0, static=True)
    q = {f"panda_joint{i}": 0.1 * i for i in range(1, 8)}
    for t in links.moving_transforms(q, default=0.0):
        tree.set_transform(t.parent, t.child, *frames.tq_from_matrix(t.matrix), 5_000_000_000)
    model = pin.buildModelFromXML(PANDA)
    theirs = pinocchio_link_poses(model, np.array([*q.values(), 0.0, 0.0]))
    for link in links_of(PANDA):
        np.testing.assert_allclose(tree.lookup("panda_link0", link, 5_000_000_000), theirs[link], atol=1e-9)


# ============================================================================ the simulated set-up over DDS
ROOT = "panda_link0"
ROBOT_PARAMS = yaml.safe_load((CONFIG / "robot.yaml").read_text())["/**/*"]["ros__parameters"]
TOOL = ROBOT_PARAMS["tool_frame"]
#: as drgmm.launch.py starts the simulated set-up: robot.yaml first for the nodes that use the robot
NODES = {
    "executor_sim_node": ["robot.yaml", "executor_sim.yaml"],
    "camera_sim_node": ["camera_sim.yaml"],
    "perception_node": ["perception.yaml"],
    "policy_node": ["robot.yaml", "policy.yaml"],  # act_on_context plan: each context's plan, nothing executed
}
#: topic -> message type name, of the messages whose frame_id must be a frame of the tree
FRAMED = {
    "/camera/image_raw": "Image", "/camera/camera_info": "CameraInfo", "/sim/context_truth": "Context",
    "/drgmm/context": "Context", "/perception_node/detections": "PoseArray",
    "/perception_node/markers": "MarkerArray", "/policy_node/planned_path": "Path",
}


class TfPeer(Participant):
    """/tf and /tf_static into a TransformTree (as the drgmm backend of drgmm_ros.tf does), the joint states by
    stamp, and the header of every message on :data:`FRAMED`."""

    def __init__(self) -> None:
        from geometry_msgs.msg import PoseArray
        from nav_msgs.msg import Path as PathMsg
        from sensor_msgs.msg import CameraInfo, Image
        from trajectory_msgs.msg import JointTrajectory
        from visualization_msgs.msg import MarkerArray

        from drgmm_ros.conversions import (context as context_conv, geometry as geometry_conv, time as time_conv,
                                           trajectory as trajectory_conv, vision as vision_conv)
        from drgmm_ros import tf as drgmm_tf
        from drgmm_ros.node_utils import latched_qos, reliable_qos, sensor_qos

        super().__init__("tf_tree_test")
        self.context_conv, self.geometry_conv, self.time_conv = context_conv, geometry_conv, time_conv
        self.trajectory_conv, self.vision_conv = trajectory_conv, vision_conv
        self.tree = frames.TransformTree(cache_time=3600.0)  # every transform of the test kept: lookups at any stamp
        self.static_children: set[str] = set()
        self.dynamic: dict[str, set[int]] = {}  # child -> the stamps (ns) of its /tf transforms
        self.joint_states: dict[int, dict[str, float]] = {}  # stamp (ns) -> positions by joint
        self.framed: list[tuple[str, object]] = []  # (topic, message)
        n = self.node
        n.create_subscription(geometry_conv.TFMessage, "/tf", lambda m: self._on_tf(m, False), drgmm_tf.tf_qos())
        n.create_subscription(geometry_conv.TFMessage, "/tf_static", lambda m: self._on_tf(m, True),
                              drgmm_tf.static_listener_qos())
        n.create_subscription(trajectory_conv.JointStateMsg, "/joint_states", self._on_joint_state, reliable_qos(100))
        types = {"Image": Image, "CameraInfo": CameraInfo, "Context": context_conv.Context, "PoseArray": PoseArray,
                 "MarkerArray": MarkerArray, "Path": PathMsg}
        for topic, kind in FRAMED.items():
            qos = (sensor_qos() if kind in ("Image", "CameraInfo") else latched_qos() if topic == "/sim/context_truth"
                   else reliable_qos(10))
            n.create_subscription(types[kind], topic, lambda m, t=topic: self.framed.append((t, m)), qos)
        self.traj_pub = n.create_publisher(JointTrajectory, "/drgmm/joint_trajectory", 10)

    def _on_tf(self, msg, static: bool) -> None:
        for t in self.geometry_conv.tf_message_from_msg(msg):
            parent, child, stamp, trans, quat = self.geometry_conv.transform_from_msg(t)
            self.tree.set_transform(parent, child, trans, quat, stamp, static=static)
            if static:
                self.static_children.add(child)
            else:
                self.dynamic.setdefault(child, set()).add(stamp)

    def _on_joint_state(self, msg) -> None:
        self.joint_states[self.time_conv.stamp_to_ns(msg.header.stamp)] = dict(zip(msg.name, msg.position))

    def headers(self, topic: str) -> list:
        """(frame_id, stamp ns) of each message received on ``topic`` (a MarkerArray: of each marker)."""
        out = []
        for t, m in self.framed:
            if t != topic:
                continue
            for h in ([mk.header for mk in m.markers] if FRAMED[topic] == "MarkerArray" else [m.header]):
                out.append((h.frame_id, self.time_conv.stamp_to_ns(h.stamp)))
        return out


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    logs = tmp_path_factory.mktemp("tf_tree_logs")
    procs = {}
    for exe, files in NODES.items():
        args = [a for f in files for a in ("--params-file", str(CONFIG / f))]
        if exe == "camera_sim_node":
            args += ["-p", "rate:=5.0"]
        procs[exe] = start_node(exe, *args, log=logs / f"{exe}.log")
    peer = TfPeer()
    try:
        yield peer, procs, logs
    finally:
        peer.close()
        codes = {exe: stop_node(p) for exe, p in procs.items()}
        assert set(codes.values()) == {0}, {e: (c, (logs / f"{e}.log").read_text()[-2000:])
                                             for e, c in codes.items() if c != 0}


def _alive(procs, logs) -> None:
    dead = {e: (logs / f"{e}.log").read_text()[-2000:] for e, p in procs.items() if p.poll() is not None}
    assert not dead, dead


def test_publish_tf_false_leaves_the_links_to_a_real_robot_state_publisher(tmp_path):
    """Run before the simulated set-up starts (file order): nothing else publishes TF then."""
    from std_msgs.msg import String

    from drgmm_ros.robot_description import description_qos

    log = tmp_path / "executor.log"
    proc = start_node("executor_sim_node", "--params-file", str(CONFIG / "robot.yaml"), "--params-file",
                      str(CONFIG / "executor_sim.yaml"), "-p", "publish_tf:=false", log=log)
    peer = TfPeer()
    try:
        descriptions: list = []
        peer.node.create_subscription(String, "/robot_description", descriptions.append, description_qos())

        def enough() -> bool:  # TF would go out with each joint state, with its stamp
            assert proc.poll() is None, log.read_text()[-2000:]
            return bool(descriptions) and bool(peer.joint_states) and \
                max(peer.joint_states) - min(peer.joint_states) >= 500_000_000

        peer.wait(enough, "the arm's latched URDF and its joint states over 0.5 s of their stamps")
        assert not peer.tree.frames() and not peer.dynamic and not peer.static_children
        assert peer.node.count_publishers("/tf") == peer.node.count_publishers("/tf_static") == 0
    finally:
        peer.close()
        assert stop_node(proc) == 0, log.read_text()[-2000:]


def test_the_arm_of_a_urdf_on_the_topic_publishes_that_urdfs_links(tmp_path):
    """publish_robot_description false: the arm takes its URDF from the latched topic (here the Panda with its root
    renamed), and its TF is that URDF's: every link under the topic's root. Run before the simulated set-up."""
    from std_msgs.msg import String

    from drgmm_ros.robot_description import description_qos

    urdf = PANDA.replace("panda_link0", "world_base")
    log = tmp_path / "executor.log"
    proc = start_node("executor_sim_node", "--params-file", str(CONFIG / "robot.yaml"), "--params-file",
                      str(CONFIG / "executor_sim.yaml"), "-p", "publish_robot_description:=false", log=log)
    peer = TfPeer()
    try:
        pub = peer.node.create_publisher(String, "/robot_description", description_qos())
        pub.publish(String(data=urdf))
        wanted = set(links_of(urdf)) | {TOOL}

        def ready() -> bool:
            assert proc.poll() is None, log.read_text()[-2000:]
            return wanted <= set(peer.tree.frames()) and bool(peer.joint_states)

        peer.wait(ready, "every link of the topic's URDF in TF")
        assert "panda_link0" not in peer.tree.frames() and peer.tree.parent("panda_link1") == "world_base"
        for f in wanted:
            ok, why = peer.tree.can_transform("world_base", f)
            assert ok, f"{f}: {why}"
    finally:
        peer.close()
        assert stop_node(proc) == 0, log.read_text()[-2000:]


def test_every_published_frame_is_connected_to_the_robot_root(simulated):
    peer, procs, logs = simulated
    links = links_of(PANDA)
    tags = [f"tag_{t}" for t in ("soup_plate", "apple_plate", "head")]

    def ready() -> bool:
        _alive(procs, logs)
        return (all(peer.headers(t) for t in FRAMED) and set(links + tags + [TOOL]) <= set(peer.tree.frames())
                and any(f == ROOT for f, _ in peer.headers("/perception_node/markers")))

    peer.wait(ready, "a message on every framed topic (a context, its plan, detections in the base frame), every "
              "link, the tool and the tags in TF")
    tree = peer.tree
    # robot_state_publisher's split: fixed joints' links (and the tool) latched, moving joints' links on /tf
    moving = {f"panda_link{i}" for i in range(1, 8)} | {"panda_leftfinger", "panda_rightfinger"}
    assert {"panda_link8", "panda_hand", "panda_hand_tcp", TOOL, "camera_link",
            "camera_color_optical_frame"} <= peer.static_children
    assert moving <= set(peer.dynamic) and not moving & peer.static_children
    assert tree.parent("panda_link1") == ROOT and tree.parent(TOOL) == ROBOT_PARAMS["tip_frame"]
    # every frame of the tree has the robot's root as its root (REP 105: one tree)
    for f in tree.frames():
        ok, why = tree.can_transform(ROOT, f)
        assert ok, f"{f}: {why}"
    # every frame_id the nodes publish is a frame of that tree, at the message's stamp
    for topic in FRAMED:
        for frame_id, stamp in peer.headers(topic):
            assert frame_id, f"{topic}: a message without frame_id"
            ok, why = tree.can_transform(ROOT, frame_id, stamp)
            assert ok, f"{topic}: frame {frame_id!r} at {stamp * 1e-9:.3f} s: {why}"
    assert {f for f, _ in peer.headers("/drgmm/context")} == {ROOT}
    assert {f for f, _ in peer.headers("/policy_node/planned_path")} == {ROOT}
    assert {f for f, _ in peer.headers("/camera/image_raw")} == {"camera_color_optical_frame"}
    # each tag's TF frame at the image's stamp is where the detections put it (the markers, in the base frame)
    n_checked = 0
    for topic, msg in peer.framed:
        if topic != "/perception_node/markers" or not msg.markers or msg.markers[0].header.frame_id != ROOT:
            continue
        stamp = peer.time_conv.stamp_to_ns(msg.markers[0].header.stamp)
        seen = peer.vision_conv.tag_markers_from_msg(msg)
        if not all(stamp in peer.dynamic.get(f"tag_{payload}", ()) for payload, _, _ in seen):
            continue  # its tags' /tf message is still on its way (another topic)
        for payload, pose, _side in seen:
            np.testing.assert_allclose(tree.lookup(ROOT, f"tag_{payload}", stamp), pose, atol=1e-6)
            n_checked += 1
    assert n_checked >= 3


def test_the_tool_frame_in_tf_is_the_forward_kinematics_of_the_joint_state_with_its_stamp(simulated):
    from drgmm_core.robot.trajectory import Trajectory

    peer, procs, logs = simulated
    robot = build_robot(ROBOT_PARAMS["urdf_path"] or None, ROBOT_PARAMS["tip_frame"], ROBOT_PARAMS["joint_names"],
                        ROBOT_PARAMS["tool_offset"], TOOL)
    joints = list(ROBOT_PARAMS["joint_names"])
    peer.wait(lambda: bool(peer.joint_states), "a joint state")
    start = np.array([peer.joint_states[max(peer.joint_states)][j] for j in joints])
    goal = start + np.array([0.3, -0.2, 0.25, 0.2, -0.3, 0.25, 0.3])
    t = np.linspace(0.0, 2.0, 30)
    u = t / 2.0  # a smooth start and stop: the controller takes no non-zero velocity at the end
    Q = start + (3 * u ** 2 - 2 * u ** 3)[:, None] * (goal - start)
    V = (6 * u * (1 - u) / 2.0)[:, None] * (goal - start)
    peer.wait(lambda: peer.traj_pub.get_subscription_count() > 0, "the arm's trajectory subscription")
    sent = time.time_ns()
    peer.traj_pub.publish(peer.trajectory_conv.trajectory_to_msg(Trajectory(tuple(joints), t, Q, V)))

    def moved() -> list[int]:
        """Stamps of joint states of this motion (stamped after it was sent, away from the start) whose moving
        links' TF came with that stamp."""
        return [ns for ns, q in list(peer.joint_states.items()) if ns > sent
                and np.max(np.abs(np.array([q[j] for j in joints]) - start)) > 0.05
                and all(ns in peer.dynamic.get(f"panda_link{i}", ()) for i in range(1, 8))]

    def enough() -> bool:
        _alive(procs, logs)
        return len(moved()) >= 20

    peer.wait(enough, "20 joint states of the motion with their links' TF")
    stamps = sorted(moved())[:20]  # the first ones: while the arm moves
    worst = 0.0
    for ns in stamps:
        q = np.array([peer.joint_states[ns][j] for j in joints])
        T_fk = robot.fk_matrix(q)
        for frame, T in ((TOOL, T_fk), (ROBOT_PARAMS["tip_frame"], robot.fk_matrix(q) @ np.linalg.inv(
                np.asarray(tool_offset(ROBOT_PARAMS["tool_offset"]))))):
            T_tf = peer.tree.lookup(ROOT, frame, ns)
            worst = max(worst, float(np.max(np.abs(T_tf - T))))
    assert worst < 1e-6, worst


def tool_offset(xyzrpy) -> np.ndarray:
    from drgmm_core.robot.kinematics import tool_offset_se3

    return tool_offset_se3(xyzrpy).homogeneous


def test_the_quaternion_path_is_the_matrix_path_and_round_trips_through_a_transform_message():
    """What the node sends (translation and quaternion of each joint, no matrix) is the joint's origin composed
    with its motion, and a TransformStamped carries it as given."""
    from drgmm_ros.conversions import geometry as geometry_conv, time as time_conv

    rng = np.random.default_rng(11)
    for joint in urdf_joints(ALL_TYPES) + urdf_joints(PANDA):
        for x in rng.uniform(-3, 3, 4):
            t, q = joint.transform_tq(x)
            np.testing.assert_allclose(frames.matrix_from_tq(t, q), joint.transform(x), atol=1e-12,
                                       err_msg=joint.name)
            assert abs(float(np.dot(q, q)) - 1.0) < 1e-12
            msg = geometry_conv.transform_tq_to_msg(t, q, "a", "b", time_conv.time_to_msg(3.5))
            parent, child, stamp, t2, q2 = geometry_conv.transform_from_msg(msg)
            assert (parent, child, stamp) == ("a", "b", 3_500_000_000)
            assert tuple(t2) == tuple(t) and tuple(q2) == tuple(q)
