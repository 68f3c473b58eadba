"""The simulated camera of the feeding scene, ROS-free: one scene per episode, rendered once, a fresh sensor noise
per frame — the logic of ``camera_sim_node``.

Episodes: scene k of a run is the k-th draw of :func:`drgmm_core.tasks.feeding.random_scene` from
``numpy.random.default_rng(seed)`` (the table frame is the robot base frame), so a seed replays the same scene
sequence. The plate tags' yaws (and, when the simulator plays the user, the food) of each episode come from a second
generator ``default_rng([seed, 2])``; the sensor noise from a third, ``default_rng([seed, 1])``.

Noise: one standard normal field a little larger than the image (:class:`NoiseBank`) is drawn once; each frame adds
a random window of it, with a random sign, times the noise level, to the clean rendering (blur included). Rendering
the scene costs ~100 ms; a frame ~3 ms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import DrgmmInputError
from ..robot.vision import Camera
from ..tasks.feeding import FOODS, Scene, random_scene
from ..tasks.feeding.tags import (SIM_HEAD_TAG_ABOVE_MOUTH, SIM_PLATE_HEIGHT, SIM_TAG_SIZE,
                                  render_feeding_scene)

NOISE_BANK_MARGIN = 64  # the per-frame noise is a random window of a pre-drawn field this much larger
FOOD_CHOICES = tuple(FOODS.values())


@dataclass(frozen=True)
class SceneLook:
    """How the scene is drawn: tag side (m), plate tags' height above the table (m), head tag's centre above the
    mouth (m), optical blur (Gaussian sigma, px)."""

    tag_size: float = SIM_TAG_SIZE
    plate_height: float = SIM_PLATE_HEIGHT
    head_tag_above_mouth: float = SIM_HEAD_TAG_ABOVE_MOUTH
    blur: float = 0.6


@dataclass(frozen=True)
class Episode:
    """One episode: its index (0, 1, ...), the scene, the plate tags' yaws (rad) and the food the simulator drew
    for it (None unless it plays the user)."""

    index: int
    scene: Scene
    yaws: tuple[float, float]
    food: str | None


class NoiseBank:
    """Sensor noise from one pre-drawn standard normal field (H + margin, W + margin), float32.

    Parameters
    ----------
    height, width : int
        Image size (px).
    rng : numpy Generator
        Draws the field, then each frame's window and sign.
    margin : int
        Extra rows and columns of the field.
    """

    def __init__(self, height: int, width: int, rng: np.random.Generator, margin: int = NOISE_BANK_MARGIN) -> None:
        self.height, self.width, self.margin = int(height), int(width), int(margin)
        self.rng = rng
        self.field = rng.standard_normal((self.height + self.margin, self.width + self.margin), dtype=np.float32)

    def apply(self, clean: np.ndarray, sigma: float) -> np.ndarray:
        """``clean`` (H, W) float32 plus ``sigma`` times a random window of the field, clipped -> uint8 (H, W)."""
        if sigma <= 0:
            return clean.astype(np.uint8)
        dy, dx = self.rng.integers(0, self.margin, 2)
        window = self.field[dy:dy + self.height, dx:dx + self.width]
        sign = 1.0 if self.rng.random() < 0.5 else -1.0
        return np.clip(clean + (sign * float(sigma)) * window, 0, 255).astype(np.uint8)


class CameraSimulator:
    """Episodes and frames of the simulated camera (module docstring).

    Parameters
    ----------
    camera : Camera
        Intrinsics, image size and pose in the table frame.
    seed : int
        Seed of the scene sequence, the episode extras and the noise.
    look : SceneLook, optional
        How the scene is drawn (``blur`` changeable with :meth:`set_look`).
    table_z : float
        Height of the table top in the robot base frame (m).
    random_yaw : bool
        Rotate the plate tags at random in each episode.
    noise : float
        Sensor noise standard deviation (grey levels); an attribute, changeable at any time.

    Attributes
    ----------
    episode : Episode or None
        The current episode (None before :meth:`new_episode`).
    """

    def __init__(self, camera: Camera, seed: int = 0, look: SceneLook | None = None, table_z: float = 0.0,
                 random_yaw: bool = True, noise: float = 2.0) -> None:
        self.camera = camera
        self.look = SceneLook() if look is None else look
        self.table_z = float(table_z)
        self.random_yaw = bool(random_yaw)
        self.noise = float(noise)
        self._scene_rng = np.random.default_rng(int(seed))  # random_scene draws only
        self._extra_rng = np.random.default_rng([int(seed), 2])  # tag yaws, random food
        self.noise_bank = NoiseBank(camera.height, camera.width, np.random.default_rng([int(seed), 1]))
        self.episode: Episode | None = None
        self._clean: np.ndarray | None = None

    def new_episode(self, draw_food: bool = False) -> Episode:
        """The next scene of the sequence (and a food from :data:`FOOD_CHOICES` when ``draw_food``)."""
        scene = random_scene(self._scene_rng, table_z=self.table_z)
        yaw = self._extra_rng.uniform(-np.pi, np.pi, 2)
        food = FOOD_CHOICES[int(self._extra_rng.integers(len(FOOD_CHOICES)))] if draw_food else None
        index = 0 if self.episode is None else self.episode.index + 1
        self.episode = Episode(index, scene, (float(yaw[0]), float(yaw[1])) if self.random_yaw else (0.0, 0.0),
                               food)
        self._clean = None
        return self.episode

    def set_look(self, **changes: float) -> None:
        """Change how the scene is drawn (e.g. ``blur=1.0``); the next frame is rendered again."""
        self.look = SceneLook(**{**self.look.__dict__, **changes})
        self._clean = None

    def clean(self) -> np.ndarray:
        """The current episode's rendering without sensor noise, float32 (H, W) (rendered once per episode)."""
        if self.episode is None:
            raise RuntimeError("no episode yet: call new_episode() first")
        if self._clean is None:
            lk = self.look
            img = render_feeding_scene(self.camera, self.episode.scene, noise=0.0, blur=float(lk.blur),
                                       tag_size=float(lk.tag_size), plate_height=float(lk.plate_height),
                                       head_tag_above_mouth=float(lk.head_tag_above_mouth), yaws=self.episode.yaws)
            self._clean = img.astype(np.float32)
        return self._clean

    def frame(self) -> np.ndarray:
        """The current episode's image with fresh sensor noise, grey uint8 (H, W)."""
        return self.noise_bank.apply(self.clean(), self.noise)

    def truth(self, food: str) -> np.ndarray:
        """The true context (7,) of the current scene for ``food`` (the layout of ``/drgmm/context``)."""
        if self.episode is None:
            raise RuntimeError("no episode yet: call new_episode() first")
        return self.episode.scene.context(food)


def as_encoding(img: np.ndarray, encoding: str) -> np.ndarray:
    """A grey frame (H, W) in ``mono8`` (itself) or ``bgr8`` (the grey image in 3 channels, (H, W, 3))."""
    return np.repeat(img[:, :, None], 3, axis=2) if encoding == "bgr8" else img


def vec3(name: str, value: Sequence[float]) -> np.ndarray:
    """Three finite numbers [x, y, z] (a position parameter); DrgmmInputError naming ``name`` otherwise."""
    v = np.asarray(list(value), float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise DrgmmInputError(f"parameter {name} must be 3 finite numbers [x, y, z], got {list(value)}")
    return v
