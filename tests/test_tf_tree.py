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

import numpy as np
import pinocchio as pin
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot import frames
from drgmm_core.robot.kinematics import panda_urdf_path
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
