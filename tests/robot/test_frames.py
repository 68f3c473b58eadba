"""The pure transform tree (drgmm_core.robot.frames) with tf2's rules.

The tree's rules are tf2's (``tf2::BufferCore``, Jazzy): a static transform holds at every time; dynamic ones are
interpolated between stamps and refused outside them; time 0 is the latest common time; bad input (a frame its own
parent, empty names, NaN, a quaternion off unit norm by 0.01 or more) is refused on insertion.
"""
from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot import frames as F

S = 1_000_000_000  # ns per s


def rot(axis: str, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler(axis, angle).as_matrix()
    return T


def pose(t, axis: str = "z", angle: float = 0.0) -> np.ndarray:
    T = rot(axis, angle)
    T[:3, 3] = t
    return T


def put(tree: F.TransformTree, parent: str, child: str, T: np.ndarray, stamp: int = 0, static: bool = False):
    t, q = F.tq_from_matrix(T)
    return tree.set_transform(parent, child, t, q, stamp, static=static)


# ============================================================================ rigid transforms
def test_matrix_and_quaternion_round_trip_and_the_inverse():
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation

    for R in Rotation.random(20, random_state=1):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R.as_matrix(), rng.normal(size=3)
        t, q = F.tq_from_matrix(T)
        assert q[3] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        np.testing.assert_allclose(F.matrix_from_tq(t, q), T, atol=1e-12)
        np.testing.assert_allclose(F.inverse(T) @ T, np.eye(4), atol=1e-12)
        np.testing.assert_allclose(F.matrix_from_tq(t, -q), T, atol=1e-12)  # q and -q: one rotation


def test_slerp_follows_the_shorter_arc_at_constant_speed():
    q0 = F.tq_from_matrix(np.eye(4))[1]
    q1 = F.tq_from_matrix(rot("z", np.pi / 2))[1]
    for r in (0.0, 0.25, 0.5, 1.0):
        np.testing.assert_allclose(F.matrix_from_tq([0, 0, 0], F.slerp(q0, q1, r)), rot("z", r * np.pi / 2),
                                   atol=1e-12)
    # -q1 is the same rotation: the shorter arc still goes +90 degrees about z, not -270
    np.testing.assert_allclose(F.matrix_from_tq([0, 0, 0], F.slerp(q0, -q1, 0.5)), rot("z", np.pi / 4), atol=1e-12)


def test_the_optical_frame_in_the_body_frame_is_rep_103s():
    """Optical z (forward) is body x, optical x (right) is body -y, optical y (down) is body -z."""
    R = F.OPTICAL_IN_BODY[:3, :3]
    np.testing.assert_array_equal(R @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_array_equal(R @ [1, 0, 0], [0, -1, 0])
    np.testing.assert_array_equal(R @ [0, 1, 0], [0, 0, -1])
    np.testing.assert_allclose(F.tq_from_matrix(F.OPTICAL_IN_BODY)[1], [-0.5, 0.5, -0.5, 0.5])


def test_camera_frames_compose_to_the_optical_pose():
    from drgmm_core.sim.camera import camera_frames
    from drgmm_core.tasks.feeding.tags import feeding_camera

    T = feeding_camera().T_table_cam
    body, optical = camera_frames(T)
    np.testing.assert_allclose(body @ optical, T, atol=1e-12)
    # the body frame of a camera that looks down and forward: x forward (toward the table), z up-ish
    assert body[0, 0] > 0.5 and body[2, 2] > 0.5


# ============================================================================ the tree: lookups
def test_lookup_composes_chains_inverts_and_crosses_branches():
    tree = F.TransformTree()
    A = pose([0.1, 0.2, 1.0], "z", 0.3)
    B = pose([0.0, 0.05, 0.0], "x", -0.4)
    C = pose([0.3, -0.1, 0.5], "y", 1.1)
    put(tree, "base", "camera_link", A, static=True)
    put(tree, "camera_link", "optical", B, static=True)
    put(tree, "base", "table", C, static=True)
    np.testing.assert_allclose(tree.lookup("base", "optical"), A @ B, atol=1e-12)
    np.testing.assert_allclose(tree.lookup("optical", "base"), F.inverse(A @ B), atol=1e-12)
    # across two branches of one tree: optical -> base -> table
    np.testing.assert_allclose(tree.lookup("table", "optical"), F.inverse(C) @ A @ B, atol=1e-12)
    np.testing.assert_allclose(tree.lookup("optical", "optical"), np.eye(4))
    assert tree.frames() == ["base", "camera_link", "optical", "table"]
    assert tree.parent("optical") == "camera_link" and tree.parent("base") is None
    # a point in the optical frame maps to the base frame
    p = np.array([0.0, 0.0, 1.0, 1.0])
    np.testing.assert_allclose(tree.lookup("base", "optical") @ p, A @ B @ p)


def test_static_transforms_hold_at_every_time_and_a_new_one_replaces_the_old():
    tree = F.TransformTree()
    put(tree, "base", "cam", pose([1, 0, 0]), stamp=5 * S, static=True)
    for t in (0, 1, 5 * S, 10**6 * S):
        np.testing.assert_allclose(tree.lookup("base", "cam", t)[:3, 3], [1, 0, 0])
    assert tree.latest_common_time("base", "cam") == 0
    put(tree, "base", "cam", pose([2, 0, 0]), stamp=1 * S, static=True)  # a moved camera: the latest wins
    np.testing.assert_allclose(tree.lookup("base", "cam", 99 * S)[:3, 3], [2, 0, 0])


def test_dynamic_transforms_interpolate_between_stamps_and_refuse_extrapolation():
    tree = F.TransformTree()
    put(tree, "base", "tool", pose([0, 0, 0], "z", 0.0), stamp=10 * S)
    put(tree, "base", "tool", pose([1, 0, 0], "z", 1.0), stamp=12 * S)
    T = tree.lookup("base", "tool", 11 * S)
    np.testing.assert_allclose(T, pose([0.5, 0, 0], "z", 0.5), atol=1e-12)
    np.testing.assert_allclose(tree.lookup("base", "tool", 12 * S), pose([1, 0, 0], "z", 1.0), atol=1e-12)
    with pytest.raises(F.ExtrapolationError, match="into the future"):
        tree.lookup("base", "tool", 13 * S)
    with pytest.raises(F.ExtrapolationError, match="into the past"):
        tree.lookup("base", "tool", 9 * S)
    # time 0: the latest common time, the newest stamp here
    assert tree.latest_common_time("base", "tool") == 12 * S
    np.testing.assert_allclose(tree.lookup("base", "tool"), pose([1, 0, 0], "z", 1.0), atol=1e-12)
    # one stamp only: that stamp, nothing else
    put(tree, "tool", "tag", pose([0, 0, 0.1]), stamp=20 * S)
    np.testing.assert_allclose(tree.lookup("tool", "tag", 20 * S)[:3, 3], [0, 0, 0.1])
    with pytest.raises(F.ExtrapolationError, match="only time 20.000000"):
        tree.lookup("tool", "tag", 20 * S + 1)


def test_the_latest_common_time_is_the_oldest_newest_stamp_of_the_dynamic_links():
    tree = F.TransformTree()
    put(tree, "base", "cam", pose([0, 0, 1]), static=True)  # static: does not count
    for t in (1, 2, 3):
        put(tree, "cam", "tag", pose([0, 0, t]), stamp=t * S)
    for t in (1, 2):
        put(tree, "base", "tool", pose([t, 0, 0]), stamp=t * S)
    assert tree.latest_common_time("base", "tag") == 3 * S
    assert tree.latest_common_time("tool", "tag") == 2 * S
    T = tree.lookup("tool", "tag")  # at 2 s: tag z = 2 (in cam, 1 m up), tool x = 2
    np.testing.assert_allclose(T[:3, 3], [-2, 0, 3], atol=1e-12)
    # at a stamp past one of the links: extrapolation on that link
    with pytest.raises(F.ExtrapolationError):
        tree.lookup("tool", "tag", 3 * S)


def test_a_frames_first_transform_makes_it_static_or_dynamic_for_good():
    """As tf2 (a frame's cache is allocated once): dynamic data for a static frame replaces its transform, valid at
    every time; static data for a dynamic frame is one more stamped sample."""
    tree = F.TransformTree()
    put(tree, "base", "cam", pose([1, 0, 0]), static=True)
    put(tree, "base", "cam", pose([2, 0, 0]), stamp=5 * S)
    np.testing.assert_allclose(tree.lookup("base", "cam", 1 * S)[:3, 3], [2, 0, 0])
    put(tree, "base", "tool", pose([1, 0, 0]), stamp=5 * S)
    put(tree, "base", "tool", pose([3, 0, 0]), stamp=7 * S, static=True)
    np.testing.assert_allclose(tree.lookup("base", "tool", 6 * S)[:3, 3], [2, 0, 0])
    with pytest.raises(F.ExtrapolationError):
        tree.lookup("base", "tool", 8 * S)


def test_the_cache_keeps_cache_time_behind_the_newest_and_ignores_older_data():
    tree = F.TransformTree(cache_time=10.0)
    put(tree, "base", "tool", pose([0, 0, 0]), stamp=100 * S)
    put(tree, "base", "tool", pose([1, 0, 0]), stamp=115 * S)
    put(tree, "base", "tool", pose([2, 0, 0]), stamp=116 * S)  # 100 s is now more than 10 s behind: dropped
    with pytest.raises(F.ExtrapolationError, match="into the past"):
        tree.lookup("base", "tool", 101 * S)
    assert put(tree, "base", "tool", pose([9, 0, 0]), stamp=104 * S) is False  # TF_OLD_DATA: ignored
    assert put(tree, "base", "tool", pose([1.5, 0, 0]), stamp=110 * S) is True  # within the cache: kept
    np.testing.assert_allclose(tree.lookup("base", "tool", 110 * S)[:3, 3], [1.5, 0, 0])


def test_a_frame_can_change_parent():
    tree = F.TransformTree()
    put(tree, "base", "table", pose([1, 0, 0]), static=True)
    put(tree, "base", "cup", pose([0, 1, 0]), stamp=1 * S)
    put(tree, "table", "cup", pose([0, 0, 0.1]), stamp=2 * S)  # put down on the table
    assert tree.parent("cup") == "table"
    np.testing.assert_allclose(tree.lookup("base", "cup", 2 * S)[:3, 3], [1, 0, 0.1])
    np.testing.assert_allclose(tree.lookup("base", "cup", 1 * S)[:3, 3], [0, 1, 0])
    # between the two: tf2 takes the older sample when the parent differs (no interpolation across parents)
    np.testing.assert_allclose(tree.lookup("base", "cup", 1 * S + S // 2)[:3, 3], [0, 1, 0])


# ============================================================================ the tree: what it refuses
def test_unknown_frames_and_two_trees_are_errors_that_say_which():
    tree = F.TransformTree()
    put(tree, "base", "cam", np.eye(4), static=True)
    put(tree, "world", "marker", np.eye(4), static=True)
    with pytest.raises(F.UnknownFrameError, match="'camera_color_optical_frame'.*known frames: base, cam, marker"):
        tree.lookup("base", "camera_color_optical_frame")
    with pytest.raises(F.ConnectivityError, match="'base' and 'marker'"):
        tree.lookup("base", "marker")
    ok, why = tree.can_transform("base", "marker")
    assert not ok and "not part of the same tree" in why
    assert tree.can_transform("base", "cam") == (True, "")
    with pytest.raises(F.UnknownFrameError):
        F.TransformTree().lookup("a", "b")  # an empty tree


def test_lookup_names_with_a_slash_or_empty_are_invalid_and_a_slash_is_dropped_on_insertion():
    tree = F.TransformTree()
    put(tree, "/base", "/cam", pose([0, 0, 1]), static=True)
    assert tree.frames() == ["base", "cam"]
    np.testing.assert_allclose(tree.lookup("base", "cam")[:3, 3], [0, 0, 1])
    with pytest.raises(F.InvalidFrameError, match="starts with a '/'"):
        tree.lookup("/base", "cam")
    with pytest.raises(F.InvalidFrameError, match="empty"):
        tree.lookup("base", "")


@pytest.mark.parametrize("parent, child, t, q, code", [
    ("cam", "cam", [0, 0, 0], [0, 0, 0, 1], "TF_SELF_TRANSFORM"),
    ("base", "", [0, 0, 0], [0, 0, 0, 1], "TF_NO_CHILD_FRAME_ID"),
    ("", "cam", [0, 0, 0], [0, 0, 0, 1], "TF_NO_FRAME_ID"),
    ("base", "cam", [0, np.nan, 0], [0, 0, 0, 1], "TF_NAN_INPUT"),
    ("base", "cam", [0, 0, 0], [0, 0, np.inf, 1], "TF_NAN_INPUT"),
    ("base", "cam", [0, 0, 0], [0, 0, 0, 0], "TF_DENORMALIZED_QUATERNION"),
    ("base", "cam", [0, 0, 0], [0, 0, 0, 1.006], "TF_DENORMALIZED_QUATERNION"),  # |q|^2 = 1.012
])
def test_bad_transforms_are_refused_as_tf2_refuses_them(parent, child, t, q, code):
    tree = F.TransformTree()
    with pytest.raises(F.TransformError, match=code) as exc:
        tree.set_transform(parent, child, t, q, 0)
    assert isinstance(exc.value, DrgmmInputError) and "\n" not in str(exc.value)
    assert tree.frames() == []  # nothing stored


def test_a_nearly_unit_quaternion_is_normalised():
    tree = F.TransformTree()
    q = np.array([0.0, 0.0, 0.0, 1.004])  # |q|^2 = 1.008: within tf2's 0.01
    assert tree.set_transform("base", "cam", [0, 0, 0], q, 0, static=True)
    R = tree.lookup("base", "cam")[:3, :3]
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)  # a rotation, not a scaled one


def test_a_loop_is_an_error_not_a_hang():
    tree = F.TransformTree()
    put(tree, "a", "b", np.eye(4), static=True)
    put(tree, "b", "c", np.eye(4), static=True)
    put(tree, "c", "a", np.eye(4), static=True)
    with pytest.raises(F.TransformError, match="loop"):
        tree.lookup("a", "c")
