"""The simulated scene of a task file's ``scene`` section: its tags placed as the file says, drawn reproducibly
from a generator, recovered from a true context, and the scene kind the camera simulator runs such a task with
(:class:`TaskScenes`).

A placement's coordinates are in its frame: ``table`` (the base frame's axes, its origin the table's height
``table_z`` above the base's) or a tag placed before it. A scene draws, tag by tag in the file's order and in the
order x, y, z, yaw, pitch, roll, one value per drawn coordinate (a range: one uniform draw; choices: one integer
draw; a fixed value: none), so one generator's state gives one scene. The file's validation makes every drawn
coordinate measured by a context entry in the placement's frame, so the true context gives the scene back
(:func:`scene_from_context`): what the simulated teacher, ``sim/arrange`` and the reach reward use.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..errors import DrgmmInputError
from ..tasks.task_file import BASE, TABLE, Placement, Task

#: the grey level of the simulated table under the tags
TABLE_GREY = 135


def rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """R (3, 3) = Rz(yaw) Ry(pitch) Rx(roll): tf2's RPY, as the task file's entries read it.

    Parameters
    ----------
    yaw, pitch, roll : float
        Radians.

    Returns
    -------
    ndarray, shape (3, 3)
    """
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


def _local(coords: Mapping[str, float]) -> np.ndarray:
    """The pose (4, 4) of six coordinate values in their frame."""
    T = np.eye(4)
    T[:3, :3] = rotation(coords["yaw"], coords["pitch"], coords["roll"])
    T[:3, 3] = [coords["x"], coords["y"], coords["z"]]
    return T


def table_pose(table_z: float) -> np.ndarray:
    """The table frame (4, 4) in the base frame: the base's axes, raised by ``table_z``.

    Parameters
    ----------
    table_z : float

    Returns
    -------
    ndarray, shape (4, 4)
    """
    T = np.eye(4)
    T[2, 3] = float(table_z)
    return T


@dataclass(frozen=True)
class TaskScene:
    """One scene of a task file's ``scene`` section.

    Attributes
    ----------
    task : Task
    poses : mapping of str to ndarray, shape (4, 4)
        Each placed tag's pose in the base frame (its centre, z out of its face).
    table_z : float
        The table's height in the base frame.
    """

    task: Task = field(repr=False)
    poses: Mapping[str, np.ndarray]
    table_z: float = 0.0

    def context(self, choices: Mapping[str, Any] | None = None) -> np.ndarray:
        """The true context (n,): the task file's entries measured on the placed tags.

        Parameters
        ----------
        choices : mapping of str to str or float, optional
            Choice values (the task's choices only; a choice not given takes its default).

        Returns
        -------
        ndarray, shape (n,)
        """
        given = {k: v for k, v in (choices or {}).items() if k in self.task.choices and v is not None}
        return self.task.context_values(self.poses, given)


def _poses(task: Task, values: Mapping[str, Mapping[str, float]], table_z: float) -> dict[str, np.ndarray]:
    """Base-frame poses of the placements' coordinate values (tag -> coordinate -> value), parents first."""
    out: dict[str, np.ndarray] = {}
    for p in task.scene:
        parent = table_pose(table_z) if p.frame == TABLE else out[p.frame]
        out[p.tag] = parent @ _local(values[p.tag])
    return out


def random_scene(task: Task, rng: np.random.Generator, table_z: float = 0.0) -> TaskScene:
    """The next scene of ``rng``'s sequence (module docstring: the order of the draws).

    Parameters
    ----------
    task : Task
        A task with a ``scene`` section.
    rng : numpy Generator
    table_z : float

    Returns
    -------
    TaskScene
    """
    if not task.scene:
        raise DrgmmInputError(f"task {task.name} has no scene section ({task.source})")
    values = {p.tag: {c: coord.draw(rng) for c, coord in p.coords.items()} for p in task.scene}
    return TaskScene(task, _poses(task, values, table_z), float(table_z))


def _measuring(task: Task, p: Placement, coordinate: str) -> int:
    """The index of the first entry that measures ``coordinate`` of ``p`` in its frame (validated to exist)."""
    frame = BASE if p.frame == TABLE else p.frame
    return next(i for i, e in enumerate(task.entries)
                if e.tag == p.tag and e.quantity == coordinate and e.frame == frame)


def scene_from_context(task: Task, values: np.ndarray, table_z: float = 0.0) -> TaskScene:
    """The scene whose true context is ``values``: each drawn coordinate from the entry that measures it (a
    position less its entry's offset turned by the tag's orientation; the table's height taken off), each fixed
    one as the file gives it.

    Parameters
    ----------
    task : Task
        A task with a ``scene`` section.
    values : array_like, shape (n,)
        A context of the task.
    table_z : float

    Returns
    -------
    TaskScene
    """
    v = np.asarray(values, float).reshape(-1)
    if v.shape != (len(task.entries),) or not np.all(np.isfinite(v)):
        raise DrgmmInputError(f"a {task.name} context is {len(task.entries)} finite values "
                              f"({', '.join(task.context_names)}), got {v.tolist()}")
    if not task.scene:
        raise DrgmmInputError(f"task {task.name} has no scene section ({task.source})")
    coords: dict[str, dict[str, float]] = {}
    for p in task.scene:
        c = {name: (float(v[_measuring(task, p, name)]) if coord.sampled else float(coord.fixed))
             for name, coord in p.coords.items() if name in ("yaw", "pitch", "roll")}
        R = rotation(c["yaw"], c["pitch"], c["roll"])
        lift = float(table_z) if p.frame == TABLE else 0.0  # the entries measure in the base frame, z from its origin
        for k, name in enumerate("xyz"):
            coord = p.coords[name]
            if not coord.sampled:
                c[name] = float(coord.fixed)
                continue
            e = task.entries[_measuring(task, p, name)]
            offset = np.zeros(3) if e.offset is None else np.asarray(e.offset, float)
            c[name] = float(v[task.entries.index(e)] - (R @ offset)[k] - (lift if name == "z" else 0.0))
        coords[p.tag] = c
    return TaskScene(task, _poses(task, coords, table_z), float(table_z))


def target_point(task: Task, poses: Mapping[str, np.ndarray], offset: np.ndarray | None = None) -> np.ndarray:
    """The teach section's target (3,) in the base frame: its tag's pose applied to its offset (plus ``offset``,
    in the tag's frame).

    Parameters
    ----------
    task : Task
        A task with a ``teach`` section.
    poses : mapping of str to ndarray, shape (4, 4)
        Tag poses in the base frame.
    offset : array_like, shape (3,), optional
        Added to the target's offset (the approach waypoint's).

    Returns
    -------
    ndarray, shape (3,)
    """
    if task.teach is None:
        raise DrgmmInputError(f"task {task.name} has no teach section ({task.source})")
    T = np.asarray(poses[task.teach.tag], float)
    local = np.asarray(task.teach.offset, float) + (0.0 if offset is None else np.asarray(offset, float))
    return T[:3, 3] + T[:3, :3] @ local


class TaskScenes:
    """The scene kind of a task file with a ``scene`` section (:class:`drgmm_core.sim.camera.CameraSimulator`):
    the placed tags, drawn flat in the look's codes on a plain table.

    Parameters
    ----------
    task : Task
        A task with a ``scene`` section.
    """

    def __init__(self, task: Task) -> None:
        if not task.scene:
            raise DrgmmInputError(f"task {task.name} has no scene section ({task.source})")
        self.task = task
        self.name = task.name

    def random(self, rng: np.random.Generator, table_z: float) -> TaskScene:
        """The next scene of ``rng``'s sequence (:func:`random_scene`).

        Parameters
        ----------
        rng : numpy Generator
        table_z : float

        Returns
        -------
        TaskScene
        """
        return random_scene(self.task, rng, table_z)

    def arranged(self, values: np.ndarray, table_z: float) -> TaskScene:
        """The scene of a context (``sim/arrange``, :func:`scene_from_context`).

        Parameters
        ----------
        values : ndarray, shape (n,)
        table_z : float

        Returns
        -------
        TaskScene
        """
        return scene_from_context(self.task, values, table_z)

    def render(self, camera: Any, scene: TaskScene, yaws: Any, look: Any) -> np.ndarray:
        """The clean rendering (no noise, no JPEG) of the placed tags in ``look`` (a SceneLook: its codes, table
        texture, light, blur and tag size for the tags the file gives none; the plates' settings do not apply).

        Parameters
        ----------
        camera : Camera
        scene : TaskScene
        yaws : Any
            Unused (the tags' yaws are the scene's).
        look : SceneLook

        Returns
        -------
        ndarray, shape (H, W), uint8
        """
        from ..robot.vision import TagPlacement, render

        sizes = self.task.tag_sizes(float(look.tag_size))
        tags = [TagPlacement(name, np.asarray(T, float)[:3, 3].copy(), np.asarray(T, float)[:3, :3].copy(),
                             sizes[name]) for name, T in scene.poses.items()]
        s = look.render_settings()
        keep = ("blur", "generator", "quiet_zone", "texture", "texture_seed", "light_gradient", "light_angle")
        return render(camera, tags, noise=0.0, background=TABLE_GREY, **{k: s[k] for k in keep})

    def truth(self, scene: TaskScene, choices: dict) -> np.ndarray:
        """The true context (n,) of ``scene`` (the task's choices from ``choices``, else their defaults).

        Parameters
        ----------
        scene : TaskScene
        choices : dict

        Returns
        -------
        ndarray, shape (n,)
        """
        return scene.context(choices)

    def describe(self, scene: TaskScene) -> dict:
        """Each placed tag's position (base frame, m) for the status and the log.

        Parameters
        ----------
        scene : TaskScene

        Returns
        -------
        dict
        """
        return {f"{name}_xyz": [float(v) for v in np.asarray(T)[:3, 3]] for name, T in scene.poses.items()}
