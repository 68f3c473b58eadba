"""The simulated teacher of a task file's ``teach`` section: a person guiding the arm's tool from where it is to
the declared target (a tag's pose and an offset), through the approach waypoint when there is one, the tool's
orientation held; then the robot's IK turns the path into joint positions.

The path passes its points (start, approach, target) at phases proportional to the distance along them, a
shape-preserving cubic through them (C1 at the waypoint), timed by a minimum-jerk profile (at rest at both ends);
the teacher misses the target by ``teach.noise`` (m, each axis; the approach moves with it).
"""

from __future__ import annotations

import numpy as np

from ..errors import DrgmmInputError
from ..tasks.task_file import Task
from .task_scene import TaskScene, target_point


def minimum_jerk(n_steps: int) -> np.ndarray:
    """s (n_steps,) = 10 z^3 - 15 z^4 + 6 z^5 on a uniform z grid 0..1: from rest to rest.

    Parameters
    ----------
    n_steps : int

    Returns
    -------
    ndarray, shape (n_steps,)
    """
    z = np.linspace(0.0, 1.0, int(n_steps))
    return 10 * z**3 - 15 * z**4 + 6 * z**5


def teach_points(task: Task, scene: TaskScene, start: np.ndarray, rng: np.random.Generator | None = None
                 ) -> np.ndarray:
    """The points (k, 3) the teacher's tool passes, base frame: the start, the approach waypoint (when the file
    gives one), the target (missed by ``teach.noise`` drawn from ``rng``: one normal draw of 3).

    Parameters
    ----------
    task : Task
        A task with a ``teach`` section.
    scene : TaskScene
    start : array_like, shape (3,)
        Where the tool is.
    rng : numpy Generator, optional
        The teacher's miss (None: none).

    Returns
    -------
    ndarray, shape (2, 3) or (3, 3)
    """
    if task.teach is None:
        raise DrgmmInputError(f"task {task.name} has no teach section ({task.source})")
    miss = np.zeros(3)
    if rng is not None and task.teach.noise > 0:
        miss = task.teach.noise * rng.standard_normal(3)
    points = [np.asarray(start, float)]
    if task.teach.approach is not None:
        points.append(target_point(task, scene.poses, task.teach.approach) + miss)
    points.append(target_point(task, scene.poses) + miss)
    return np.array(points)


def teach_path(points: np.ndarray, n_steps: int) -> np.ndarray:
    """The tool's path (n_steps, 3) through ``points`` (module docstring).

    Parameters
    ----------
    points : array_like, shape (k, 3)
        k >= 2 points, the first the start.
    n_steps : int

    Returns
    -------
    ndarray, shape (n_steps, 3)
    """
    from scipy.interpolate import PchipInterpolator

    P = np.asarray(points, float)
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    keep = np.concatenate([[True], np.diff(knots) > 1e-9])  # a waypoint where the path already is adds nothing
    P, knots = P[keep], knots[keep]
    s = minimum_jerk(n_steps)
    if len(P) < 2:
        return np.repeat(P[:1], len(s), axis=0)
    return PchipInterpolator(knots / knots[-1], P, axis=0)(s)


def demonstration(task: Task, scene: TaskScene, robot, rng: np.random.Generator, n_steps: int = 100,
                  max_tries: int = 20):
    """One demonstration in ``scene`` from the robot's home: the tool's path and its joint path, the tool's
    orientation at home held, feasible on ``robot`` (IK within its tolerances at every sample; the miss drawn
    again up to ``max_tries`` times).

    Parameters
    ----------
    task : Task
        A task with a ``teach`` section.
    scene : TaskScene
    robot : RobotModel
    rng : numpy Generator
    n_steps : int
    max_tries : int

    Returns
    -------
    P : ndarray, shape (n_steps, 3)
        The tool's path.
    ik : IKResult
        Its joint path (``ik.q``, (n_steps, nq)).
    """
    from ..robot.ik import Clik, IKSettings

    q_home = np.asarray(robot.q_home, float)
    start, R = robot.fk(q_home)
    clik = Clik(robot, IKSettings(extrapolate=False))
    for _ in range(int(max_tries)):
        P = teach_path(teach_points(task, scene, start, rng), n_steps)
        ik = clik.solve_path(P, np.tile(R, (n_steps, 1, 1)), q_home)
        if ik.success:
            return P, ik
    raise DrgmmInputError(f"task {task.name}: no IK-feasible demonstration to {target_point(task, scene.poses)} "
                          f"in {max_tries} draws (the target out of the arm's reach?)")
