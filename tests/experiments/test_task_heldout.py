"""drgmm_core.experiments.task_heldout: a task file's held-out evaluation ranks model versions by the file's reward
on the same scenes (what ``drgmm demo --task FILE`` reports)."""

from __future__ import annotations

import numpy as np
import pytest
from ruamel.yaml import YAML

from drgmm_core.experiments import task_heldout
from drgmm_core.model import DrGmmModel
from drgmm_core.model.alignment import align_demos
from drgmm_core.robot.kinematics import PoseReference
from drgmm_core.robot.teaching import TeachSettings, demo_set, demonstration
from drgmm_core.sim import teacher as sim_teacher
from drgmm_core.sim.task_scene import random_scene, target_point
from drgmm_core.tasks.feeding import feeding_robot
from drgmm_core.tasks.task_file import parse_task
from taskutil import REACH_BOX as TASK

N_DEMOS = 20
N_STEPS = 60
HELD_OUT = 8


def task_of(text: str):
    return parse_task(YAML(typ="safe").load(text))


def fit_taught(task, robot, seed: int) -> DrGmmModel:
    """The model of ``N_DEMOS`` demonstrations of the task's teacher (its IK paths, 6 s each), fitted with one
    component."""
    rng = np.random.default_rng(seed)
    ref = PoseReference().matrix(robot)
    demos = []
    for _ in range(N_DEMOS):
        scene = random_scene(task, rng)
        _, ik = sim_teacher.demonstration(task, scene, robot, rng, N_STEPS)
        demos.append(demonstration(robot, np.linspace(0.0, 6.0, len(ik.q)), ik.q, scene.context(),
                                   task.context_names, settings=TeachSettings(n_steps=N_STEPS), reference=ref))
    aligned, _ = align_demos(demo_set(demos))
    return DrGmmModel(n_basis=8, rho=0.999, n_components=1).fit(aligned)


@pytest.fixture(scope="module")
def taught():
    robot = feeding_robot()
    task = task_of(TASK)
    # the same scenes taught 5 cm short of the target (the tool 5 cm above the box, not 10): a mistaught start
    short = task_of(TASK.replace("offset: [0.0, 0.0, 0.10]", "offset: [0.0, 0.0, 0.05]"))
    return {"robot": robot, "task": task, "good": fit_taught(task, robot, 0), "short": fit_taught(short, robot, 0)}


def test_the_heldout_contexts_are_the_files_scenes_of_their_own_seed():
    task = task_of(TASK)
    c = task_heldout.heldout_contexts(task, 5, seed=7)
    rng = np.random.default_rng(7)
    np.testing.assert_array_equal(c, [random_scene(task, rng).context() for _ in range(5)])
    assert c.shape == (5, 3) and not np.array_equal(c, task_heldout.heldout_contexts(task, 5, seed=8))


def test_the_evaluation_scores_each_version_by_the_files_reward_on_the_same_scenes(taught):
    task, robot = taught["task"], taught["robot"]
    contexts = task_heldout.heldout_contexts(task, HELD_OUT)
    h = task_heldout.heldout_evaluation([taught["good"], taught["short"]], task, contexts, robot)
    assert h["n_scenes"] == HELD_OUT and h["versions"] == [0, 0] and h["no_action_rate"] == [0.0, 0.0]
    assert list(h["terms"]) == ["miss"] and "miss_m" in h["details"]
    # reach_reward: the reward is its one term, minus the miss of the motion's end to the file's target
    np.testing.assert_allclose(h["terms"]["miss"], h["reward_mean"])
    np.testing.assert_allclose(h["details"]["miss_m"], np.negative(h["reward_mean"]))
    good, short = h["details"]["miss_m"]
    assert good < 0.02, h  # the taught target reached
    assert 0.035 < short < 0.065, h  # taught 5 cm short of it
    assert all(c > 0 for c in h["reward_ci95"])


def test_the_miss_is_measured_against_the_target_of_each_true_scene(taught):
    """One context: the evaluation's miss is the distance of the planned end to that scene's target."""
    from drgmm_core.robot.policy import PolicySettings
    from drgmm_core.sim.task_scene import scene_from_context

    task, robot = taught["task"], taught["robot"]
    c = task_heldout.heldout_contexts(task, 1, seed=11)
    h = task_heldout.heldout_evaluation([taught["good"]], task, c, robot)
    act = task_heldout.task_policy(taught["good"], robot, PolicySettings(mode="mean")).act(
        c[0], current=task_heldout.home_state(robot))
    end = robot.fk(np.asarray(act.positions[-1]))[0]
    target = target_point(task, scene_from_context(task, c[0]).poses)
    assert h["details"]["miss_m"][0] == pytest.approx(float(np.linalg.norm(end - target)), abs=1e-9)


def test_contexts_of_another_task_are_refused(taught):
    with pytest.raises(ValueError, match="3 entries"):
        task_heldout.heldout_evaluation([taught["good"]], taught["task"], np.zeros((2, 7)), taught["robot"])
