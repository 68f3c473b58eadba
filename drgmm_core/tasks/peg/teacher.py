"""The simulated teacher of the peg scene: a person guiding the arm's peg from the board's centre into the hole, as
the planar task's demonstrations do (:func:`drgmm_core.tasks.peg.task.make_demos`: a quadratic through a via point
bulging to the side of the demonstrator's habit for that part of the semicircle, an end point near the hole), on
the board (:mod:`.scene`: the planar task's unit is the semicircle's radius) with the tool's orientation held, then
through the robot's IK to a joint path.
"""

from __future__ import annotations

import numpy as np

from ...model.promp import phase
from .scene import RADIUS, PegScene
from .task import PegTask, make_task


def component_of(task: PegTask, context: np.ndarray) -> int:
    """The context component a context most likely comes from (the demonstrator's habit there).

    Parameters
    ----------
    task : PegTask
    context : (2,) array

    Returns
    -------
    int
    """
    gmm = task.context_gmm()
    d = np.asarray(context, float)[None] - task.context_means
    d[:, 1] = (d[:, 1] + np.pi) % (2 * np.pi) - np.pi  # s2 is an angle: its nearest turn
    return int(np.argmin(np.sum(d ** 2, axis=1) / task.context_var - 2 * np.log(np.asarray(gmm.weights))))


def demonstration_path(scene: PegScene, rng: np.random.Generator, n_steps: int = 100,
                       task: PegTask | None = None, short: float = 0.0) -> np.ndarray:
    """The tool's path (n_steps, 3) of one demonstration in ``scene`` (base frame, m): the planar demonstration's
    shape for the scene's context, scaled by the radius onto the board, in the peg's plane; ``short`` > 0: a
    teacher who stops that far (m) before the hole along its axis (a mistaught start for learning to correct).

    Parameters
    ----------
    scene : PegScene
    rng : Generator
    n_steps : int
    task : PegTask, optional
        The demonstrator's habits and noise (default ``make_task(0)``).
    short : float
        Metres short of the hole the demonstration ends.

    Returns
    -------
    (n_steps, 3) array
    """
    task = make_task(0) if task is None else task
    k = component_of(task, scene.context)
    z = phase(n_steps)[:, None]
    a, b = 4.0 * z * (1.0 - z), z * (2.0 * z - 1.0)
    g = task.goal(scene.s1)
    end = g + task.end_std * rng.standard_normal(2) - (short / RADIUS) * np.array([np.cos(scene.s2),
                                                                                  np.sin(scene.s2)])
    normal = np.array([-np.sin(scene.s1), np.cos(scene.s1)])
    via = 0.5 * g + (task.via_offsets[k] + task.via_offset_std * rng.standard_normal()) * normal
    Phi = task.basis(phase(n_steps))
    y = a * via + b * end + Phi @ (task.weight_jitter * rng.standard_normal((task.n_basis, 2)))
    y -= y[0]  # from the board's centre
    xy = scene.to_base(RADIUS * y)
    return np.column_stack([xy, np.full(n_steps, scene.start[2])])


def demonstration(scene: PegScene, robot, rng: np.random.Generator, n_steps: int = 100,
                  task: PegTask | None = None, max_tries: int = 20, short: float = 0.0):
    """One demonstration's joint path in ``scene``, feasible on ``robot``: IK within its tolerances at every
    sample with the tool's orientation at the robot's home held (redrawn up to ``max_tries`` times).

    Parameters
    ----------
    scene : PegScene
    robot : RobotModel
    rng : Generator
    n_steps : int
    task : PegTask, optional
    max_tries : int
    short : float
        Metres short of the hole (:func:`demonstration_path`).

    Returns
    -------
    P : (n_steps, 3) array
        The tool's path.
    ik : IKResult
        Its joint path (``ik.q``, (n_steps, nq)).
    """
    from ...robot.ik import Clik, IKSettings
    from ...robot.kinematics import BatchForwardKinematics

    q_home = np.asarray(robot.q_home, float)
    R = BatchForwardKinematics(robot)(q_home[None])[1][0, :3, :3]
    clik = Clik(robot, IKSettings(extrapolate=False))
    for _ in range(max_tries):
        P = demonstration_path(scene, rng, n_steps, task, short)
        ik = clik.solve_path(P, np.tile(R, (n_steps, 1, 1)), q_home)
        if ik.success:
            return P, ik
    raise RuntimeError(f"no IK-feasible peg demonstration for {scene} in {max_tries} draws")
