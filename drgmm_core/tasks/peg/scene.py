"""The peg scene on the robot's table: a board with a tagged hole whose place and approach direction vary.

The board lies on the table at ``BOARD_XY`` (the robot's base frame), turned by ``BOARD_YAW``; its tag (payload
``board``) lies flat at its centre, x and y along the board. The hole is on the semicircle of radius ``RADIUS``
about the board's centre at the angle s1 (board frame), its axis u(s2) = [cos s2, sin s2] (board frame) the
direction the peg arrives along; the hole's tag (payload ``hole``) lies flat beside the hole's entrance with its x
axis along u(s2). The context [s1, s2] is that of :mod:`.task` (in semicircle radii there), read by
``peg.task.yaml`` from the two tags.

The peg moves in the horizontal plane ``PLANE_HEIGHT`` above the table, from the board's centre (the start of
every demonstration) to the hole: the planar task of :mod:`.task` scaled by ``RADIUS`` and placed on the board.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import DrgmmInputError
from .task import PegTask

#: the board's centre on the table (robot base frame, m) and its yaw (rad)
BOARD_XY = (0.50, 0.0)
BOARD_YAW = 0.0
#: radius of the hole's semicircle (m): the planar task's unit
RADIUS = 0.15
#: height above the table of the plane the peg moves in (m)
PLANE_HEIGHT = 0.12
#: printed sides of the tags (m), as peg.task.yaml declares them
BOARD_TAG_SIZE = 0.08
HOLE_TAG_SIZE = 0.06
#: the hole's tag sits this far behind the hole along its axis, clear of the arriving peg (m)
HOLE_TAG_BEHIND = 0.0
#: the hole's angle s1 stays this far inside (0, pi) (rad): the semicircle's ends are not drawn
S1_MARGIN = 0.05


@dataclass(frozen=True)
class PegScene:
    """One peg scene: the hole's angle s1 and axis direction s2 (board frame, rad), the board's place.

    Attributes
    ----------
    s1, s2 : float
    board_xy : (float, float)
    board_yaw : float
    table_z : float
    """

    s1: float
    s2: float
    board_xy: tuple[float, float] = BOARD_XY
    board_yaw: float = BOARD_YAW
    table_z: float = 0.0

    @property
    def context(self) -> np.ndarray:
        """[s1, s2] (2,): the peg context."""
        return np.array([self.s1, self.s2])

    def board_pose(self) -> np.ndarray:
        """The board tag's pose (4, 4) in the base frame (flat on the table, x along the board).

        Returns
        -------
        (4, 4) array
        """
        return _flat(self.board_xy, self.table_z, self.board_yaw)

    def to_base(self, xy_board: np.ndarray) -> np.ndarray:
        """Board-frame points (..., 2) -> base-frame (..., 2).

        Parameters
        ----------
        xy_board : (..., 2) array

        Returns
        -------
        (..., 2) array
        """
        c, s = math.cos(self.board_yaw), math.sin(self.board_yaw)
        p = np.asarray(xy_board, float)
        return np.stack([c * p[..., 0] - s * p[..., 1], s * p[..., 0] + c * p[..., 1]], -1) + np.asarray(
            self.board_xy)

    def to_board(self, xy_base: np.ndarray) -> np.ndarray:
        """Base-frame points (..., 2) -> board frame (..., 2).

        Parameters
        ----------
        xy_base : (..., 2) array

        Returns
        -------
        (..., 2) array
        """
        c, s = math.cos(self.board_yaw), math.sin(self.board_yaw)
        p = np.asarray(xy_base, float) - np.asarray(self.board_xy)
        return np.stack([c * p[..., 0] + s * p[..., 1], -s * p[..., 0] + c * p[..., 1]], -1)

    @property
    def hole_xy(self) -> np.ndarray:
        """The hole's centre (2,) in the base frame."""
        return self.to_base(RADIUS * np.array([math.cos(self.s1), math.sin(self.s1)]))

    @property
    def start(self) -> np.ndarray:
        """Where every insertion starts (3,): above the board's centre, in the peg's plane (base frame)."""
        return np.array([*self.board_xy, self.table_z + PLANE_HEIGHT])

    @property
    def goal(self) -> np.ndarray:
        """Where the peg ends (3,): the hole, in the peg's plane (base frame)."""
        return np.array([*self.hole_xy, self.table_z + PLANE_HEIGHT])

    def hole_pose(self) -> np.ndarray:
        """The hole tag's pose (4, 4) in the base frame: flat, x along the hole's axis u(s2).

        Returns
        -------
        (4, 4) array
        """
        axis = np.array([math.cos(self.s2), math.sin(self.s2)])
        xy = RADIUS * np.array([math.cos(self.s1), math.sin(self.s1)]) + HOLE_TAG_BEHIND * axis
        return _flat(self.to_base(xy), self.table_z, self.board_yaw + self.s2)


def _flat(xy, z: float, yaw: float) -> np.ndarray:
    """A pose (4, 4) lying flat at (x, y, z), turned by ``yaw`` about the vertical."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [float(xy[0]), float(xy[1]), float(z)]
    return T


def scene_from_context(context: np.ndarray, table_z: float = 0.0) -> PegScene:
    """The scene of a peg context [s1, s2] on the shipped board.

    Parameters
    ----------
    context : (2,) array
    table_z : float

    Returns
    -------
    PegScene
    """
    c = np.asarray(context, float).reshape(-1)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise DrgmmInputError(f"a peg context is 2 finite values [s1, s2], got {c.tolist()}")
    return PegScene(float(c[0]), float(c[1]), table_z=float(table_z))


def random_scene(rng: np.random.Generator, task: PegTask, table_z: float = 0.0) -> PegScene:
    """A scene whose context is drawn from the task's context mixture (s1 kept inside the semicircle, s2 wrapped
    into (-pi, pi] as the hole tag's yaw is measured).

    Parameters
    ----------
    rng : Generator
    task : PegTask
    table_z : float

    Returns
    -------
    PegScene
    """
    for _ in range(1000):
        (s,), _ = task.sample_contexts(1, rng)
        if S1_MARGIN <= s[0] <= math.pi - S1_MARGIN:  # s2 as a tag's yaw reads: in (-pi, pi]
            return PegScene(float(s[0]), math.atan2(math.sin(s[1]), math.cos(s[1])), table_z=float(table_z))
    raise RuntimeError("no context inside the semicircle in 1000 draws")  # pragma: no cover
