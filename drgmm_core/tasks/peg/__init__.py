"""Peg insertion in a movable hole (paper Sec. V-C).

Modules:

* :mod:`.task` — the planar task (context distribution, ProMP, demonstrations) the learning experiment
  (:mod:`drgmm_core.experiments.peg`) runs on;
* :mod:`.reward` — its reward, of planar trajectories and of the robot tool's motion over the board
  (``peg.task.yaml``'s reward function, :func:`~.reward.peg_reward`);
* :mod:`.scene` — the board and its tagged hole on the robot's table (:class:`~.scene.PegScene`);
* :mod:`.look` — the scene as the simulated camera draws it (imports OpenCV: not re-exported here).

The public names of ``task`` and ``reward`` are re-exported: ``from drgmm_core.tasks.peg import make_task``.
"""

from .reward import peg_reward, peg_reward_single, peg_rewards, reward_terms
from .task import (ARRIVAL_WINDOW, FAMILY_DIM, MU_S1, N_DOFS, W_ACC, W_ANGLE, W_GOAL, PegTask, make_demos,
                   make_task, variance_outside, with_outside_variance)

__all__ = ["peg_reward", "peg_reward_single", "peg_rewards", "reward_terms", "ARRIVAL_WINDOW", "FAMILY_DIM",
           "MU_S1", "N_DOFS", "W_ACC", "W_ANGLE", "W_GOAL", "PegTask", "make_demos", "make_task",
           "variance_outside", "with_outside_variance"]
