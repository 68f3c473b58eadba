"""The peg scene as the simulated camera draws it: the board (a light rectangle on the table), the hole (a dark
disc on the semicircle, its entrance a slot along the axis) and their tags (:mod:`.scene`), and the scene kind the
camera simulator runs peg episodes with (:class:`PegScenes`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...robot.vision import Camera, Shape, TagPlacement, render
from .scene import BOARD_TAG_SIZE, HOLE_TAG_SIZE, RADIUS, PegScene, random_scene, scene_from_context
from .task import PegTask, make_task

#: the board's half sides (m) along its x and y, its thickness, and the grey levels of table, board and hole
BOARD_HALF = (RADIUS + 0.08, RADIUS + 0.08)
BOARD_HEIGHT = 0.02
_GREY = {"table": 135, "board": 205.0, "hole": 60.0}
HOLE_RADIUS = 0.012


def peg_tags(scene: PegScene, board_size: float = BOARD_TAG_SIZE, hole_size: float = HOLE_TAG_SIZE
             ) -> list[TagPlacement]:
    """The board's and the hole's tags, flat on the board (their poses :meth:`PegScene.board_pose`,
    :meth:`PegScene.hole_pose` raised to the board's top).

    Parameters
    ----------
    scene : PegScene
    board_size, hole_size : float
        Printed sides (m).

    Returns
    -------
    list of TagPlacement
    """
    out = []
    for payload, T, size in (("board", scene.board_pose(), board_size), ("hole", scene.hole_pose(), hole_size)):
        out.append(TagPlacement(payload, T[:3, 3] + np.array([0.0, 0.0, BOARD_HEIGHT]), T[:3, :3].copy(), size))
    return out


def peg_shapes(scene: PegScene) -> list[Shape]:
    """The board and the hole's mark under the tags.

    Parameters
    ----------
    scene : PegScene

    Returns
    -------
    list of Shape
    """
    z = scene.table_z + BOARD_HEIGHT
    hx, hy = BOARD_HALF
    corners = scene.to_base(np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]))
    board = Shape(np.column_stack([corners, np.full(4, z)]), _GREY["board"])
    a = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    hole_xy = scene.hole_xy + HOLE_RADIUS * np.column_stack([np.cos(a), np.sin(a)])
    hole = Shape(np.column_stack([hole_xy, np.full(len(a), z)]), _GREY["hole"])
    return [board, hole]


def render_peg_scene(camera: Camera, scene: PegScene, board_size: float = BOARD_TAG_SIZE,
                     hole_size: float = HOLE_TAG_SIZE, **look: Any) -> np.ndarray:
    """A grey image (H, W) of the peg scene.

    Parameters
    ----------
    camera : Camera
    scene : PegScene
    board_size, hole_size : float
        The tags' printed sides (m).
    **look : Any
        Keyword arguments of :func:`drgmm_core.robot.vision.render` (noise, blur, generator, quiet_zone, texture,
        ...).

    Returns
    -------
    (H, W) uint8 array
    """
    return render(camera, peg_tags(scene, board_size, hole_size), background=_GREY["table"],
                  shapes=peg_shapes(scene), **look)


class PegScenes:
    """The peg scenes of the camera simulator (:class:`drgmm_core.sim.camera.CameraSimulator`): contexts drawn from
    the peg task's context mixture (``make_task(task_seed)``), drawn as :func:`render_peg_scene`.

    Parameters
    ----------
    task_seed : int
        The peg task whose context mixture the scenes come from.
    """

    name = "peg"

    def __init__(self, task_seed: int = 0) -> None:
        self.peg: PegTask = make_task(task_seed)

    def random(self, rng: np.random.Generator, table_z: float) -> PegScene:
        """The next scene (one draw of ``rng``'s context sequence).

        Parameters
        ----------
        rng : Generator
        table_z : float

        Returns
        -------
        PegScene
        """
        return random_scene(rng, self.peg, table_z)

    def arranged(self, values: np.ndarray, table_z: float) -> PegScene:
        """The scene of a context [s1, s2] (``sim/arrange``); DrgmmInputError when it is no peg scene.

        Parameters
        ----------
        values : (2,) array
        table_z : float

        Returns
        -------
        PegScene
        """
        from ...errors import DrgmmInputError

        scene = scene_from_context(values, table_z)
        if not 0.0 < scene.s1 < math.pi:
            raise DrgmmInputError(f"the hole's angle s1 = {scene.s1:.3f} is off the semicircle (0, pi)")
        return scene

    def render(self, camera: Camera, scene: PegScene, yaws: Any, look: Any) -> np.ndarray:
        """The clean rendering (no noise, no JPEG) of ``scene`` in ``look`` (a SceneLook: its codes, table, light,
        blur; the plates' settings do not apply).

        Parameters
        ----------
        camera : Camera
        scene : PegScene
        yaws : Any
            Unused (the tags' yaws are the scene's).
        look : SceneLook

        Returns
        -------
        (H, W) uint8 array
        """
        s = look.render_settings()
        keep = ("blur", "generator", "quiet_zone", "texture", "texture_seed", "light_gradient", "light_angle")
        return render_peg_scene(camera, scene, noise=0.0, **{k: s[k] for k in keep})

    def truth(self, scene: PegScene, choices: dict) -> np.ndarray:
        """The true context [s1, s2] (2,).

        Parameters
        ----------
        scene : PegScene
        choices : dict
            Unused (peg has no choice).

        Returns
        -------
        (2,) array
        """
        return scene.context

    def describe(self, scene: PegScene) -> dict:
        """The scene's values for the status and the log.

        Parameters
        ----------
        scene : PegScene

        Returns
        -------
        dict
        """
        return {"s1": float(scene.s1), "s2": float(scene.s2), "hole_xy": [float(v) for v in scene.hole_xy]}
