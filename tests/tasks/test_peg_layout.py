"""The peg scene on the robot's table (drgmm_core/tasks/peg/: scene, look, teacher): the task file measures the
context the scene was made with, from the tags' poses and from rendered frames; the camera simulator runs peg
episodes; the simulated teacher's demonstrations go from the board's centre into the hole, feasible on the Panda."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.vision import TagDetector
from drgmm_core.sim.camera import CameraSimulator, scenes_for
from drgmm_core.tasks.feeding import feeding_robot
from drgmm_core.tasks.feeding.tags import feeding_camera
from drgmm_core.tasks.peg import look as L, scene as S, teacher as T
from drgmm_core.tasks.task_file import load_task


def test_the_task_file_measures_the_scenes_context_from_its_tag_poses():
    task = load_task("peg")
    rng = np.random.default_rng(0)
    for _ in range(50):
        sc = S.PegScene(rng.uniform(0.05, np.pi - 0.05), rng.uniform(-np.pi + 0.01, np.pi - 0.01),
                        tuple(rng.uniform(0.3, 0.6, 2)), rng.uniform(-1.0, 1.0), rng.uniform(-0.1, 0.1))
        values = task.context_values({"board": sc.board_pose(), "hole": sc.hole_pose()})
        assert values == pytest.approx(sc.context, abs=1e-9)
        assert np.linalg.norm(sc.hole_xy - np.asarray(sc.board_xy)) == pytest.approx(S.RADIUS)
        assert sc.to_board(sc.to_base(np.array([0.1, -0.2]))) == pytest.approx([0.1, -0.2])


def test_rendered_frames_give_the_context_within_hundredths_of_a_radian():
    task = load_task("peg")
    cam = feeding_camera()
    det = TagDetector(task.payloads, {p: t.size for p, t in task.tags.items()})
    kind = scenes_for("peg")
    rng = np.random.default_rng(1)
    for _ in range(8):
        sc = kind.random(rng, 0.0)
        img = L.render_peg_scene(cam, sc, noise=2.0, rng=rng)
        dets = det.detect(img, cam)
        assert set(dets) == {"board", "hole"}
        values = task.context_values({p: d.T_table_tag for p, d in dets.items()})
        err = (values - sc.context + np.pi) % (2 * np.pi) - np.pi
        assert np.abs(err).max() < 0.02


def test_the_camera_simulator_runs_peg_episodes():
    cam = feeding_camera(width=640, height=360)
    one, two = (CameraSimulator(cam, seed=3, scenes=scenes_for("peg")) for _ in range(2))
    a = [one.new_episode().scene for _ in range(3)]
    assert a == [two.new_episode().scene for _ in range(3)] and len(set(a)) == 3  # the seed's sequence
    assert all(0.0 < s.s1 < math.pi and -math.pi < s.s2 <= math.pi for s in a)
    assert np.array_equal(one.truth(), a[-1].context)
    frame = one.frame()
    assert frame.shape == (360, 640) and frame.dtype == np.uint8 and frame.std() > 10
    placed = one.new_episode(scene=S.PegScene(1.0, 0.5)).scene
    assert placed.context.tolist() == [1.0, 0.5] and one.truth().tolist() == [1.0, 0.5]
    assert scenes_for("peg").arranged(np.array([1.0, 0.5]), 0.0) == S.PegScene(1.0, 0.5)
    with pytest.raises(DrgmmInputError, match="off the semicircle"):
        scenes_for("peg").arranged(np.array([-0.5, 0.5]), 0.0)
    with pytest.raises(DrgmmInputError, match="no simulated scene for task 'reach'"):
        scenes_for("reach")


def test_the_teachers_demonstrations_go_from_the_boards_centre_into_the_hole():
    robot = feeding_robot()
    peg = T.make_task(0)
    rng = np.random.default_rng(2)
    kind = scenes_for("peg")
    for _ in range(6):
        sc = kind.random(rng, 0.0)
        P, ik = T.demonstration(sc, robot, rng, 100, peg)
        assert ik.success and ik.q.shape == (100, robot.nq)
        assert np.linalg.norm(P[0] - sc.start) < 1e-9
        assert np.linalg.norm(P[-1] - sc.goal) < 0.04  # the teacher's end point is near the hole, not on it
        assert np.allclose(P[:, 2], sc.start[2])  # in the peg's plane
        d = sc.context - peg.context_means
        d[:, 1] = np.angle(np.exp(1j * d[:, 1]))  # s2 to the nearest turn
        assert T.component_of(peg, sc.context) == int(np.argmin(np.linalg.norm(d, axis=1)))  # equal weights
