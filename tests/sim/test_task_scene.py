"""A task file's simulation sections (drgmm_core/sim/task_scene.py, teacher.py, scoring.reach_reward): scenes drawn
from a seed, given back by their true context, drawn by the simulated camera and read back by the detector; the
simulated teacher's path and IK to the declared target; the reach reward of a motion."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.trajectory import Trajectory
from drgmm_core.robot.vision import TagDetector
from drgmm_core.sim import task_scene as TS, teacher as T
from drgmm_core.sim.camera import CameraSimulator, scenes_for
from drgmm_core.sim.executor import ExecutorSettings
from drgmm_core.sim.scoring import TrueScene, reach_reward, reward_function
from drgmm_core.tasks.feeding import feeding_robot
from drgmm_core.tasks.feeding.tags import feeding_camera
from drgmm_core.tasks.task_file import task_from_yaml

# a box whose place, height and turn vary, a lid on it at a varying height; the target above the lid
REACH = """
task: reach_box
tags:
  box: {size: 0.06}
  lid: {size: 0.05}
scene:
  box: {x: [0.45, 0.60], y: [-0.10, 0.05], z: [0.02, 0.08], yaw: {choices: [0.0, 0.4]}}
  lid: {frame: box, x: 0.09, z: [0.0, 0.04]}
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_y, tag: box, quantity: y, offset: [0.01, 0.02, 0.0]}
  - {name: box_z, tag: box, quantity: z}
  - {name: box_yaw, tag: box, quantity: yaw}
  - {name: lid_h, tag: lid, quantity: z, frame: box}
teach:
  target: {tag: lid, offset: [0.0, 0.0, 0.10]}
  approach: [0.0, 0.0, 0.06]
reward: drgmm_core.sim.scoring:reach_reward
"""


@pytest.fixture(scope="module")
def task():
    return task_from_yaml(REACH)


@pytest.fixture(scope="module")
def robot():
    return feeding_robot()


def test_a_seed_gives_the_same_scenes_inside_the_declared_ranges(task):
    one = [TS.random_scene(task, np.random.default_rng(4), 0.1) for _ in range(2)]
    assert all(np.array_equal(one[0].poses[k], one[1].poses[k]) for k in ("box", "lid"))
    rng = np.random.default_rng(5)
    for _ in range(100):
        s = TS.random_scene(task, rng, table_z=0.1)
        box, lid = s.poses["box"], s.poses["lid"]
        assert 0.45 <= box[0, 3] <= 0.60 and 0.12 <= box[2, 3] <= 0.18  # z above the table at 0.1
        yaw = np.arctan2(box[1, 0], box[0, 0])
        assert min(abs(yaw), abs(yaw - 0.4)) < 1e-12
        local = np.linalg.inv(box) @ lid  # the lid in the box's frame: x fixed, z drawn, turned with it
        assert local[:3, 3] == pytest.approx([0.09, 0.0, local[2, 3]]) and 0.0 <= local[2, 3] <= 0.04
        np.testing.assert_allclose(local[:3, :3], np.eye(3), atol=1e-12)


def test_the_true_context_gives_the_scene_back(task):
    rng = np.random.default_rng(6)
    for _ in range(50):
        s = TS.random_scene(task, rng, table_z=-0.05)
        ctx = s.context()
        back = TS.scene_from_context(task, ctx, table_z=-0.05)
        for k in ("box", "lid"):
            np.testing.assert_allclose(back.poses[k], s.poses[k], atol=1e-12)
        assert TS.target_point(task, back.poses) == pytest.approx(TS.target_point(task, s.poses), abs=1e-12)
    with pytest.raises(DrgmmInputError, match="a reach_box context is 5 finite values"):
        TS.scene_from_context(task, [0.5, 0.0])


def test_the_camera_draws_the_scene_and_the_detector_reads_its_context(task):
    cam = feeding_camera()
    sim = CameraSimulator(cam, 2, scenes=scenes_for(task))
    det = TagDetector(task.payloads, task.tag_sizes(0.08))
    errors = []
    for _ in range(6):
        sim.new_episode()
        dets = det.detect(sim.frame(), cam)
        assert set(dets) == {"box", "lid"}
        errors.append(np.abs(task.context_values({p: d.T_table_tag for p, d in dets.items()}) - sim.truth()))
    # positions within a centimetre, the box's yaw within a few degrees (the 5-6 cm codes at about 1 m)
    E = np.array(errors)
    assert E[:, [0, 1, 2, 4]].max() < 0.01 and E[:, 3].max() < 0.05, E
    assert sim.scenes.describe(sim.episode.scene)["box_xyz"] == pytest.approx(sim.episode.scene.poses["box"][:3, 3])


def test_a_task_without_a_scene_has_no_scene_kind():
    with pytest.raises(DrgmmInputError, match="no simulated scene for task 'one'"):
        scenes_for(task_from_yaml("task: one\ntags: {box: }\ncontext: [{name: x, tag: box, quantity: x}]\n"))


def test_the_teachers_path_goes_from_the_start_through_the_approach_to_the_target(task):
    s = TS.random_scene(task, np.random.default_rng(7))
    start = np.array([0.43, 0.0, 0.49])
    pts = T.teach_points(task, s, start)
    target = TS.target_point(task, s.poses)
    assert pts[0] == pytest.approx(start) and pts[-1] == pytest.approx(target)
    assert pts[1] == pytest.approx(target + s.poses["lid"][:3, :3] @ [0.0, 0.0, 0.06])
    P = T.teach_path(pts, 101)
    assert P[0] == pytest.approx(start) and P[-1] == pytest.approx(target)
    assert np.min(np.linalg.norm(P - pts[1], axis=1)) < 0.002  # it passes the waypoint
    v = np.linalg.norm(np.diff(P, axis=0), axis=1)
    assert v[0] < 0.1 * v.max() and v[-1] < 0.1 * v.max()  # from rest to rest


def test_the_teachers_demonstration_reaches_the_target_on_the_panda(task, robot):
    rng = np.random.default_rng(8)
    R_home = robot.fk(robot.q_home)[1]
    for _ in range(3):
        s = TS.random_scene(task, rng)
        P, ik = T.demonstration(task, s, robot, rng, 60)
        p, R = robot.fk(ik.q[-1])
        assert np.linalg.norm(p - TS.target_point(task, s.poses)) < 0.002
        assert np.linalg.norm(R - R_home) < 0.01  # the tool's orientation held


def test_the_reach_reward_is_minus_the_distance_of_the_tools_end_to_the_target(task, robot):
    assert reward_function(task) is reach_reward
    rng = np.random.default_rng(9)
    s = TS.random_scene(task, rng)
    _, ik = T.demonstration(task, s, robot, rng, 40)
    names = list(robot.joint_names)
    motion = Trajectory(names[::-1], np.linspace(0.0, 4.0, 40), ik.q[:, ::-1], np.zeros_like(ik.q))  # any order
    scene = TrueScene(task, s.context(), robot, ExecutorSettings())
    reward, terms, details = reach_reward(scene, motion)
    assert reward == terms["miss"] == -details["miss_m"] and details["miss_m"] < 0.002
    short = Trajectory(names, np.linspace(0.0, 4.0, 20), ik.q[:20], np.zeros_like(ik.q[:20]))  # stopped halfway
    reward, terms, details = reach_reward(scene, short)
    miss = robot.fk(ik.q[19])[0] - TS.target_point(task, s.poses)
    assert reward == pytest.approx(-np.linalg.norm(miss)) and details["miss_z"] == pytest.approx(miss[2])


def test_the_reach_reward_of_a_panda_listing_its_joints_in_another_order_is_the_urdf_orders(task, robot):
    """robot.joint_names in another order than the model's q: the tool's end is still the forward kinematics of the
    motion's joints by name (the model's q order, as MotionCheck maps it)."""
    from drgmm_core.robot.kinematics import build_robot
    from drgmm_core.tasks.feeding import SPOON_FRAME, SPOON_TOOL_OFFSET

    names = list(robot.joint_names)
    shuffled = build_robot(None, "panda_hand_tcp", names[::-1], SPOON_TOOL_OFFSET, SPOON_FRAME, None)
    assert list(shuffled.joint_names) == names[::-1]
    rng = np.random.default_rng(4)
    s = TS.random_scene(task, rng)
    _, ik = T.demonstration(task, s, robot, rng, 40)
    motion = Trajectory(names, np.linspace(0.0, 4.0, 40), ik.q, np.zeros_like(ik.q))
    want = reach_reward(TrueScene(task, s.context(), robot, ExecutorSettings()), motion)
    got = reach_reward(TrueScene(task, s.context(), shuffled, ExecutorSettings()), motion)
    assert want[1]["miss"] > -0.002 and got[0] == pytest.approx(want[0], abs=1e-12)
    assert got[2]["miss_m"] == pytest.approx(want[2]["miss_m"], abs=1e-12)
