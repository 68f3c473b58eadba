"""Feeding test data shared by the reward and the simulated-arm tests."""

from __future__ import annotations

import numpy as np

from drgmm_core.experiments.feeding import demonstration
from drgmm_core.robot.kinematics import RobotModel
from drgmm_core.tasks.feeding import Scene, random_scene

FOOD_NAMES = ("soup", "apple")


def feasible_joint_paths(robot: RobotModel, seed: int, n_scenes: int = 2, n_steps: int = 100
                         ) -> list[tuple[Scene, dict[str, np.ndarray]]]:
    """``n_scenes`` random scenes, each with the joint path (n_steps, nq) of an IK-feasible demonstration of
    each food (drawn in the order soup, apple from ``default_rng(seed)``)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_scenes):
        scene = random_scene(rng)
        out.append((scene, {f: demonstration(scene, f, rng, n_steps, robot=robot, return_ik=True)[1].q
                            for f in FOOD_NAMES}))
    return out
