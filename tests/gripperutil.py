"""Panda models with the gripper DoF, for the gripper's tests: demonstrations that move the arm a little from
PANDA_HOME (by a 1-D context s) while the hand, open at the start, closes over the phases CLOSE and opens again at
OPEN (the finger joint's position: 0.04 m open, 0 closed); as a joint-space model and as a pose model."""

from __future__ import annotations

import numpy as np

from drgmm_core.robot.gripper import GRIPPER_DOF
from drgmm_core.robot.kinematics import PANDA_ARM_JOINTS, PANDA_HOME

CLOSE, OPEN = 0.35, 0.7  # phases where the demonstrated opening crosses half its range
T = 100


def opening(z: np.ndarray) -> np.ndarray:
    """The demonstrated finger position at phases z: open, closed from CLOSE, open again from OPEN (smooth steps)."""
    step = lambda c: 1.0 / (1.0 + np.exp(-(z - c) / 0.02))  # noqa: E731
    return 0.04 * (1.0 - step(CLOSE) + step(OPEN))


def _demos(n: int, seed: int):
    """(contexts (n,), joint paths (T, 7) each, openings (T,) each)."""
    z = np.linspace(0.0, 1.0, T)
    mj = 10 * z**3 - 15 * z**4 + 6 * z**5
    S = np.linspace(-0.2, 0.2, n)
    rng = np.random.default_rng(seed)
    home = np.asarray(PANDA_HOME, float)
    arms, hands = [], []
    for s in S:
        goal = home + np.array([s, 0.2, 0.0, 0.2, 0.0, 0.1, s]) + rng.normal(scale=0.005, size=7)
        arms.append(home + mj[:, None] * (goal - home))
        hands.append(opening(z) + rng.normal(scale=1e-4, size=T))
    return S, arms, hands


def _fit(S, paths, names):
    from drgmm_core.model import DemoSet, DrGmmModel

    return DrGmmModel(n_basis=20, rho=0.999, seed=0).fit(DemoSet(paths, S[:, None], names, ["s"]))


def gripper_model(n: int = 10, seed: int = 0):
    """A fitted joint-space DrGmmModel of PANDA_ARM_JOINTS + ``gripper``, context ``s`` in [-0.2, 0.2]."""
    S, arms, hands = _demos(n, seed)
    return _fit(S, [np.column_stack([q, g]) for q, g in zip(arms, hands)], [*PANDA_ARM_JOINTS, GRIPPER_DOF])


def gripper_pose_model(n: int = 10, seed: int = 0):
    """The same demonstrations as a pose model: the Panda's tool pose vectors (identity reference) + ``gripper``."""
    from drgmm_core.robot.kinematics import load_panda
    from drgmm_core.robot.teaching import POSE_DOF_NAMES, pose_vectors

    S, arms, hands = _demos(n, seed)
    robot = load_panda()
    paths = [np.column_stack([pose_vectors(robot, q, np.eye(3)), g]) for q, g in zip(arms, hands)]
    return _fit(S, paths, [*POSE_DOF_NAMES, GRIPPER_DOF])
