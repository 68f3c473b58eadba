"""The feeding scene: layout, ranges, geometry, food codes, the context layout and the evaluation's tolerances.

Scene (robot base frame: origin at the base of the Panda, x forward, z up; metres)
-----------------------------------------------------------------------------
The robot stands on the table (``table_z`` = 0 by default). On the table: a soup plate and an apple plate
(centres ``soup_xy``, ``apple_xy``, radii ``PLATE_RADIUS``) and the mannequin's head, whose mouth is at
``head_xy`` and the fixed height ``table_z + MOUTH_HEIGHT`` (0.25 m: the head stands on a stand), the face looking
horizontally toward the robot base (face normal n = -head_xy / |head_xy|). The ranges (checked reachable with the
Panda IK, see the tests):

* plates: x in [0.35, 0.60], y in [-0.30, 0.30], centres at least ``MIN_PLATE_SEPARATION`` = 0.22 m apart;
* head (mouth): x in [0.70, 0.85], y in [-0.30, 0.30], at least ``MIN_HEAD_CLEARANCE`` = 0.20 m from each plate.

(The ranges keep the demonstrations within the Panda's reach and the spoon off the robot's own base; how they were
chosen is in docs/core_figures.md. A draw that still needs it redraws the variability, and a layout without any
feasible demonstration is redrawn.)

The food lies at ``FOOD_HEIGHT`` above the table at the plate centre: 0.02 m (soup), 0.03 m (apple pieces).

Context: s = [soup x, soup y, apple x, apple y, head x, head y, choice] (``CONTEXT_NAMES``), choice = the food code
(``FOODS``: 1 = soup, 2 = apple). ``Scene.context`` writes it, :func:`scene_from_context` reads it back.

Tolerances of the feeding checks (:func:`drgmm_core.tasks.feeding.reward.feeding_checks`): the spoon passes
within ``PLATE_HIT_TOL`` = 2 cm of the chosen food point while the phase is in ``FOOD_PHASE``, never within
``OTHER_PLATE_CLEARANCE`` = 8 cm of the other food point, and ends within ``MOUTH_HIT_TOL`` = 2 cm of the mouth.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ...errors import DrgmmInputError

#: food code (the context's choice value) -> food
FOODS = MappingProxyType({1: "soup", 2: "apple"})
#: food -> food code
FOOD_CODES = MappingProxyType({v: k for k, v in FOODS.items()})
#: the demonstrations' degrees of freedom: the spoon pose (position, rotation vector)
DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")
#: the feeding context layout
CONTEXT_NAMES = ("soup_x", "soup_y", "apple_x", "apple_y", "head_x", "head_y", "choice")

PLATE_RANGE = ((0.35, 0.60), (-0.30, 0.30))
HEAD_RANGE = ((0.70, 0.85), (-0.30, 0.30))
RANGES = MappingProxyType({"soup": PLATE_RANGE, "apple": PLATE_RANGE, "head": HEAD_RANGE})
MIN_PLATE_SEPARATION = 0.22
MIN_HEAD_CLEARANCE = 0.20
MOUTH_HEIGHT = 0.25
FOOD_HEIGHT = MappingProxyType({"soup": 0.02, "apple": 0.03})
PLATE_RADIUS = MappingProxyType({"soup": 0.10, "apple": 0.09})
PRE_MOUTH_DISTANCE = 0.10
#: phase window of the food phase used by the evaluation (nominal [0.22, 0.50] widened by the timing warps)
FOOD_PHASE = (0.12, 0.62)
PLATE_HIT_TOL = 0.02
OTHER_PLATE_CLEARANCE = 0.08
MOUTH_HIT_TOL = 0.02
N_STEPS = 200
#: nominal duration of a demonstration (s): its joint path must respect the Panda's velocity limits at this pace
#: (a person moving the real robot cannot make it jump between IK branches)
DEMO_DURATION = 10.0


@dataclass(frozen=True)
class Scene:
    """A feeding scene: plate centres and mouth position on the table (m, robot base frame).

    Parameters
    ----------
    soup_xy, apple_xy : (float, float)
        Plate centres.
    head_xy : (float, float)
        Horizontal position of the mouth.
    table_z : float
        Height of the table top.
    mouth_height : float
        Height of the mouth above the table.
    """

    soup_xy: tuple[float, float]
    apple_xy: tuple[float, float]
    head_xy: tuple[float, float]
    table_z: float = 0.0
    mouth_height: float = MOUTH_HEIGHT

    @property
    def mouth(self) -> np.ndarray:
        """The mouth (3,)."""
        return np.array([self.head_xy[0], self.head_xy[1], self.table_z + self.mouth_height])

    @property
    def face_normal(self) -> np.ndarray:
        """Unit horizontal vector (3,) from the mouth toward the robot base (the face looks at the robot)."""
        h = np.array([self.head_xy[0], self.head_xy[1], 0.0])
        return -h / np.linalg.norm(h)

    def plate_xy(self, food: str | int) -> np.ndarray:
        """Centre (2,) of the plate of ``food`` (name or code).

        Parameters
        ----------
        food : str or int
            Food name or code.

        Returns
        -------
        (2,) array
        """
        f = food_name(food)
        return np.array(self.soup_xy if f == "soup" else self.apple_xy, float)

    def food_point(self, food: str | int) -> np.ndarray:
        """The food (3,): the plate centre at the food's height.

        Parameters
        ----------
        food : str or int
            Food name or code.

        Returns
        -------
        (3,) array
        """
        f = food_name(food)
        xy = self.plate_xy(f)
        return np.array([xy[0], xy[1], self.table_z + FOOD_HEIGHT[f]])

    def context(self, food: str | int) -> np.ndarray:
        """The feeding context (7,) of this scene with ``food`` requested (layout ``CONTEXT_NAMES``).

        Parameters
        ----------
        food : str or int
            Food name or code.

        Returns
        -------
        (7,) array
        """
        return np.array([*self.soup_xy, *self.apple_xy, *self.head_xy, float(FOOD_CODES[food_name(food)])])

    def in_ranges(self) -> bool:
        """Every object inside its range box.

        Returns
        -------
        bool
        """
        return all(_inside(getattr(self, f"{k}_xy"), r) for k, r in RANGES.items())

    def distance_outside(self) -> float:
        """Largest distance (m) by which an object lies outside its range box (0 inside).

        Returns
        -------
        float
        """
        return max(_outside_distance(getattr(self, f"{k}_xy"), r) for k, r in RANGES.items())


def food_name(food: str | int) -> str:
    """'soup' or 'apple' from a food name or code (1, 2, or a float within rounding of one); DrgmmInputError
    otherwise.

    Parameters
    ----------
    food : str or int or float
        Food name or code.

    Returns
    -------
    str
    """
    if isinstance(food, str) and food in FOOD_CODES:
        return food
    try:
        code = int(round(float(food)))
    except (TypeError, ValueError):
        code = -1
    if code not in FOODS:
        raise DrgmmInputError(f"food must be 'soup'/'apple' or 1/2, got {food!r}")
    return FOODS[code]


def other_food(food: str | int) -> str:
    """The food that was not requested.

    Parameters
    ----------
    food : str or int
        The requested food.

    Returns
    -------
    str
    """
    return "apple" if food_name(food) == "soup" else "soup"


def _inside(xy, rng_box) -> bool:
    (x0, x1), (y0, y1) = rng_box
    return x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1


def _outside_distance(xy, rng_box) -> float:
    (x0, x1), (y0, y1) = rng_box
    dx = max(x0 - xy[0], 0.0, xy[0] - x1)
    dy = max(y0 - xy[1], 0.0, xy[1] - y1)
    return float(np.hypot(dx, dy))


def layout_ok(soup, apple, head) -> bool:
    """Whether a layout keeps the scene's constraints: the plates at least ``MIN_PLATE_SEPARATION`` apart, the
    head at least ``MIN_HEAD_CLEARANCE`` from each (xy, m).

    Parameters
    ----------
    soup, apple, head : (2,) array_like
        Positions on the table (m).

    Returns
    -------
    bool
    """
    soup, apple, head = (np.asarray(v, float) for v in (soup, apple, head))
    return (np.linalg.norm(soup - apple) >= MIN_PLATE_SEPARATION
            and np.linalg.norm(head - soup) >= MIN_HEAD_CLEARANCE
            and np.linalg.norm(head - apple) >= MIN_HEAD_CLEARANCE)


def _uniform(rng: np.random.Generator, box, grow: float = 0.0) -> tuple[float, float]:
    (x0, x1), (y0, y1) = box
    return (float(rng.uniform(x0 - grow, x1 + grow)), float(rng.uniform(y0 - grow, y1 + grow)))


def random_scene(rng: np.random.Generator, table_z: float = 0.0) -> Scene:
    """Plates and head uniform in their ranges, redrawn until the layout constraints hold.

    Parameters
    ----------
    rng : Generator
        Random source.
    table_z : float
        Height of the table (m).

    Returns
    -------
    Scene
    """
    for _ in range(10000):
        soup, apple, head = (_uniform(rng, RANGES[k]) for k in ("soup", "apple", "head"))
        if layout_ok(soup, apple, head):
            return Scene(soup, apple, head, table_z)
    raise RuntimeError("could not draw a valid scene")  # pragma: no cover


def out_of_range_scene(rng: np.random.Generator, margin: tuple[float, float] = (0.10, 0.40),
                       table_z: float = 0.0) -> Scene:
    """A valid layout with at least one object outside its range box by a distance drawn in ``margin``:
    one object (chosen at random) is moved out along x or y, the others stay inside.

    Parameters
    ----------
    rng : Generator
        Random source.
    margin : (float, float)
        Range of the distance outside (m).
    table_z : float
        Height of the table (m).

    Returns
    -------
    Scene
    """
    for _ in range(10000):
        s = random_scene(rng, table_z)
        objs = {"soup": s.soup_xy, "apple": s.apple_xy, "head": s.head_xy}
        key = ("soup", "apple", "head")[int(rng.integers(3))]
        (x0, x1), (y0, y1) = RANGES[key]
        d = float(rng.uniform(*margin))
        side = int(rng.integers(4))
        x, y = objs[key]
        if side == 0:
            x = x0 - d
        elif side == 1:
            x = x1 + d
        elif side == 2:
            y = y0 - d
        else:
            y = y1 + d
        objs[key] = (x, y)
        if np.hypot(x, y) < 0.15:  # not inside the robot
            continue
        if layout_ok(objs["soup"], objs["apple"], objs["head"]):
            return Scene(objs["soup"], objs["apple"], objs["head"], table_z)
    raise RuntimeError("could not draw an out-of-range scene")  # pragma: no cover


def scene_from_context(context: np.ndarray, table_z: float = 0.0) -> tuple[Scene, str]:
    """The scene and the requested food of a feeding context.

    Parameters
    ----------
    context : array_like, shape (7,)
        [soup x, soup y, apple x, apple y, head x, head y, choice] (``CONTEXT_NAMES``).
    table_z : float
        Height of the table top.

    Returns
    -------
    (Scene, str)
        The scene and the food's name. DrgmmInputError for a wrong length, a non-finite value, a choice that is
        not a food code, or a head at the robot base.
    """
    c = np.asarray(context, float).reshape(-1)
    if len(c) != len(CONTEXT_NAMES):
        raise DrgmmInputError(f"a feeding context has {len(CONTEXT_NAMES)} values ({', '.join(CONTEXT_NAMES)}), "
                              f"got {len(c)}")
    if not np.all(np.isfinite(c)):
        raise DrgmmInputError("feeding context contains NaN or infinite values")
    if abs(c[6] - round(c[6])) > 1e-6 or int(round(c[6])) not in FOODS:
        raise DrgmmInputError(f"food choice must be 1 (soup) or 2 (apple), got {c[6]}")
    food = food_name(c[6])
    if np.hypot(c[4], c[5]) < 1e-6:
        raise DrgmmInputError("the head cannot be at the robot base")
    return Scene((float(c[0]), float(c[1])), (float(c[2]), float(c[3])), (float(c[4]), float(c[5])),
                 float(table_z)), food
