"""The simulated camera of a task's scene (feeding by default, peg), ROS-free: one scene per episode, rendered once,
a fresh sensor noise per frame — the logic of ``camera_sim_node``.

Scene kinds: what is the task's — drawing a scene, arranging one from a context, drawing it, its true context — is
a scene kind (:class:`FeedingScenes` here, :class:`drgmm_core.tasks.peg.look.PegScenes`, a task file's ``scene``
section's :class:`drgmm_core.sim.task_scene.TaskScenes`; :func:`scenes_for` a task's); the episodes, the noise,
the look and the frames are this module's, the same for every task.

Episodes: scene k of a run is the k-th draw of :func:`drgmm_core.tasks.feeding.random_scene` from
``numpy.random.default_rng(seed)`` (the table frame is the robot base frame), so a seed replays the same scene
sequence. The plate tags' yaws (and, when the simulator plays the user, the food) of each episode come from a second
generator ``default_rng([seed, 2])``; the sensor noise from a third, ``default_rng([seed, 1])``.

Noise: one standard normal field a little larger than the image (:class:`NoiseBank`) is drawn once; each frame adds
a random window of it, with a random sign, times the noise level, to the clean rendering (blur included), so a frame
costs far less than rendering the scene (docs/core_figures.md); JPEG compression is applied to each frame after the
noise.

Frames: the scene is laid out in the simulated arm's base frame (:data:`SIM_BASE_FRAME`, the Panda's root link);
the camera's pose ``Camera.T_table_cam`` is that of its optical frame (:data:`SIM_CAMERA_FRAME`, REP 103's optical
convention: z forward, x right, y down, the axes the rendering projects with), child of the camera's body frame
(:data:`SIM_CAMERA_BODY_FRAME`, x forward, y left, z up); ``camera_sim_node`` publishes both on ``/tf_static``
(:func:`camera_frames`).

Looks: :class:`SceneLook` says how the scene is drawn; its defaults are the original look (OpenCV codes with a
2-module quiet zone on grey plates, the faint sinusoid table, blur 0.6 px, noise 2, no light gradient, no JPEG).
:func:`varied_look` and :func:`varied_camera` draw looks and cameras that vary like the world's (code generators,
quiet zones, plates, textures, light, blur, noise, JPEG, lens distortion, resolution), for benchmarks and tests.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import DrgmmInputError
from ..robot.vision import Camera
from ..robot.vision.rendering import GENERATORS, PATTERNS, TEXTURES, jpeg
from ..settings import setting, settings_class
from ..tasks.feeding import FOODS, Scene, random_scene
from ..tasks.feeding.tags import (PLATE_COLOUR, PLATES, SIM_CAMERA_EYE, SIM_CAMERA_FOV_X, SIM_CAMERA_TARGET,
                                  SIM_HEAD_TAG_ABOVE_MOUTH, SIM_PLATE_HEIGHT, SIM_TAG_SIZE, render_feeding_scene)

#: the frame the simulated scene is laid out in: the simulated arm's root link (the Panda of example-robot-data)
SIM_BASE_FRAME = "panda_link0"
#: the simulated camera's optical frame (REP 103's ``_optical`` suffix, the name a ROS camera driver gives the frame
#: of its colour image)
SIM_CAMERA_FRAME = "camera_color_optical_frame"
#: the simulated camera's body frame (REP 103's axes: x forward, y left, z up), parent of :data:`SIM_CAMERA_FRAME`
SIM_CAMERA_BODY_FRAME = "camera_link"
NOISE_BANK_MARGIN = 64  # the per-frame noise is a random window of a pre-drawn field this much larger
FOOD_CHOICES = tuple(FOODS.values())


#: quiet zones (modules) a look may have
QUIET_ZONE_RANGE = (0, 16)
#: the image sizes (width, height) :func:`varied_camera` draws from
RESOLUTIONS = ((640, 480), (1280, 720))
#: the settings of a look that only change the frames, not the clean rendering of a scene
FRAME_SETTINGS = ("noise", "jpeg_quality")


def _one_colour(values) -> str | None:
    """plate_colour is one RGB colour: three values."""
    colour = values.get("plate_colour", PLATE_COLOUR)
    if len(colour) != 3:
        return f"plate_colour={list(colour)} must be 3 integers in [0, 255] (RGB)"
    return None


@settings_class(rules=(_one_colour,))
class SceneLook:
    """How the scene is drawn: the printed codes, the plates, the table, the light, the camera's blur and noise.

    Its settings are camera_sim_node's look parameters, run-time changeable but the tag geometry.
    """

    tag_size: float = setting(SIM_TAG_SIZE, "Printed side of each QR code without its quiet zone (perception_node's "
                              "tag_size must be the same).", range=(0.01, 0.5), unit="m", read_only=True)
    plate_height: float = setting(SIM_PLATE_HEIGHT, "Height of the plate tags above the table.", range=(0.0, 0.2),
                                  unit="m", read_only=True)
    head_tag_above_mouth: float = setting(SIM_HEAD_TAG_ABOVE_MOUTH, "Height of the head tag's centre above the mouth "
                                          "(perception_node's head_offset must be [0, -this, 0]).", range=(0.0, 0.3),
                                          unit="m", read_only=True)
    blur: float = setting(0.6, "Optical blur, Gaussian sigma.", range=(0.0, 10.0), unit="px")
    noise: float = setting(2.0, "Sensor noise standard deviation, in grey levels.", range=(0.0, 50.0))
    generator: str = setting("opencv", "QR code generator of the printed codes, each with its own defaults (segno and "
                             "qrcode are Python packages of the test extra).", choices=GENERATORS)
    quiet_zone: int = setting(2, "White margin around each code, in modules, outside tag_size.",
                              range=QUIET_ZONE_RANGE)
    plate: str = setting("grey", "Look of the plates under the tags.", choices=PLATES)
    plate_colour: tuple[int, int, int] = setting(PLATE_COLOUR, "RGB (3 integers) of colour plates and of the "
                                                 "pattern plates' bands (drawn as its grey level).", range=(0, 255),
                                                 array=True, type=int)
    plate_pattern: str = setting("stripes", "Pattern of pattern plates.", choices=PATTERNS)
    pattern_period: float = setting(0.012, "Period of the plates' pattern.", range=(0.001, 0.1), unit="m")
    texture: str = setting("sinusoid", "Table texture.", choices=TEXTURES)
    texture_seed: int = setting(0, "Seed of the table texture's random features (0 = the sinusoid's own phase).",
                                range=(0, 2**31 - 1))
    light_gradient: float = setting(0.0, "Strength of a linear light gradient across the image (0 = even light, "
                                    "0.4 = +-40 %).", range=(0.0, 0.9))
    light_angle: float = setting(0.0, "Direction of the light gradient, from image x toward image y.",
                                 range=(-3.15, 3.15), unit="rad")
    jpeg_quality: int = setting(0, "JPEG quality each frame is compressed with (0 = raw frames).", range=(0, 100))

    def render_settings(self) -> dict:
        """The keyword arguments of :func:`~drgmm_core.tasks.feeding.tags.render_feeding_scene` for the clean
        rendering of this look (geometry, codes, plates, table, light, blur; no noise, no JPEG).

        Returns
        -------
        dict
        """
        return dict(blur=float(self.blur), tag_size=float(self.tag_size), plate_height=float(self.plate_height),
                    head_tag_above_mouth=float(self.head_tag_above_mouth), generator=self.generator,
                    quiet_zone=int(self.quiet_zone), plate=self.plate, plate_colour=self.plate_colour,
                    plate_pattern=self.plate_pattern, pattern_period=float(self.pattern_period),
                    texture=self.texture, texture_seed=int(self.texture_seed),
                    light_gradient=float(self.light_gradient), light_angle=float(self.light_angle))


def varied_look(rng: np.random.Generator | int | None = None, base: SceneLook | None = None) -> SceneLook:
    """A look drawn at random among the world's variations (the scene's geometry kept from ``base``).

    Draws, in this order: generator (uniform over :data:`~drgmm_core.robot.vision.rendering.GENERATORS`), quiet zone
    (2-8 modules), plate (white 40 %, grey, colour, pattern 20 % each), plate colour (a saturated hue), pattern
    (stripes or checks, period 6-20 mm), texture (uniform over the textures but ``plain``) and its seed, blur
    (0.4-1.5 px), noise (1-5 grey levels), light gradient (0-40 %, any direction), JPEG (none 30 %, else quality
    50-95).

    Parameters
    ----------
    rng : numpy Generator or seed
        The draws (a seed replays the same look).
    base : SceneLook, optional
        Tag size, plate height and head tag height (default: the default look's).

    Returns
    -------
    SceneLook
    """
    rng = np.random.default_rng(rng)
    base = SceneLook() if base is None else base
    generator = GENERATORS[int(rng.integers(len(GENERATORS)))]
    quiet_zone = int(rng.integers(2, 9))
    plate = str(rng.choice(["white", "grey", "colour", "pattern"], p=[0.4, 0.2, 0.2, 0.2]))
    rgb = colorsys.hsv_to_rgb(float(rng.random()), 1.0, float(rng.uniform(0.6, 1.0)))
    plate_pattern = PATTERNS[int(rng.integers(len(PATTERNS)))]
    pattern_period = float(rng.uniform(0.006, 0.02))
    textures = [t for t in TEXTURES if t != "plain"]
    texture = textures[int(rng.integers(len(textures)))]
    texture_seed = int(rng.integers(1, 2**31 - 1))
    blur = float(rng.uniform(0.4, 1.5))
    noise = float(rng.uniform(1.0, 5.0))
    light_gradient = float(rng.uniform(0.0, 0.4))
    light_angle = float(rng.uniform(-np.pi, np.pi))
    jpeg_quality = 0 if rng.random() < 0.3 else int(rng.integers(50, 96))
    return replace(base, blur=blur, noise=noise, generator=generator, quiet_zone=quiet_zone, plate=plate,
                   plate_colour=tuple(int(round(255 * v)) for v in rgb), plate_pattern=plate_pattern,
                   pattern_period=pattern_period, texture=texture, texture_seed=texture_seed,
                   light_gradient=light_gradient, light_angle=light_angle, jpeg_quality=jpeg_quality)


def mild_distortion(rng: np.random.Generator, model: str) -> np.ndarray:
    """Distortion coefficients (k,) of ``model`` like a real lens's: a corner pixel of a 70 deg camera moves by at
    most ~7 % of the image diagonal. plumb_bob (k1, k2, p1, p2, k3), rational_polynomial (k1, k2, p1, p2, k3, k4,
    k5, k6), equidistant (k1..k4 near the Taylor series of tan, i.e. a pinhole-like lens, plus a few percent).

    Parameters
    ----------
    rng : Generator
        Random source.
    model : {"plumb_bob", "rational_polynomial", "equidistant"}
        Distortion model.

    Returns
    -------
    (k,) array
    """
    if model == "plumb_bob":
        return np.array([rng.uniform(-0.1, 0.05), rng.uniform(-0.02, 0.02), rng.uniform(-1e-3, 1e-3),
                         rng.uniform(-1e-3, 1e-3), 0.0])
    if model == "rational_polynomial":
        return np.array([rng.uniform(-0.1, 0.05), rng.uniform(-0.02, 0.02), rng.uniform(-1e-3, 1e-3),
                         rng.uniform(-1e-3, 1e-3), 0.0, rng.uniform(-0.05, 0.05), rng.uniform(-0.01, 0.01), 0.0])
    if model == "equidistant":
        tan_series = np.array([1 / 3, 2 / 15, 17 / 315, 62 / 2835])
        return tan_series + np.array([rng.uniform(-0.1, 0.05), rng.uniform(-0.03, 0.03), 0.0, 0.0])
    raise DrgmmInputError(f"distortion model {model!r} is not one of plumb_bob, rational_polynomial, equidistant")


def varied_camera(rng: np.random.Generator | int | None = None, eye: Sequence[float] = SIM_CAMERA_EYE,
                  target: Sequence[float] = SIM_CAMERA_TARGET, fov_x_deg: float = SIM_CAMERA_FOV_X) -> Camera:
    """A camera at the feeding camera's pose with a random resolution and lens.

    Draws, in this order: the image size (:data:`RESOLUTIONS`, 640 x 480 or 1280 x 720, even odds), the lens (none
    with probability 1/4, else a distortion model, uniform over plumb_bob, rational_polynomial, equidistant, with
    :func:`mild_distortion` coefficients).

    Parameters
    ----------
    rng : numpy Generator or seed
    eye, target : array_like, shape (3,)
        The pose (default: the feeding camera's, the perception node's default extrinsics).
    fov_x_deg : float
        Horizontal field of view of the pinhole K (deg).

    Returns
    -------
    Camera
    """
    rng = np.random.default_rng(rng)
    width, height = RESOLUTIONS[int(rng.integers(len(RESOLUTIONS)))]
    if rng.random() < 0.25:
        dist, model = None, "plumb_bob"
    else:
        model = ("plumb_bob", "rational_polynomial", "equidistant")[int(rng.integers(3))]
        dist = mild_distortion(rng, model)
    return Camera.looking_at(np.asarray(eye, float), np.asarray(target, float), width, height, fov_x_deg, dist,
                             model)


class FeedingScenes:
    """The feeding scenes of the camera simulator: :func:`drgmm_core.tasks.feeding.random_scene` draws, drawn by
    :func:`~drgmm_core.tasks.feeding.tags.render_feeding_scene`, the truth the feeding context for the food asked."""

    name = "feeding"

    def random(self, rng: np.random.Generator, table_z: float) -> Scene:
        """The next scene of ``rng``'s sequence.

        Parameters
        ----------
        rng : Generator
        table_z : float

        Returns
        -------
        Scene
        """
        return random_scene(rng, table_z=table_z)

    def arranged(self, values: np.ndarray, table_z: float) -> Scene:
        """The layout of a feeding context (``sim/arrange``); DrgmmInputError for a bad one.

        Parameters
        ----------
        values : (7,) array
        table_z : float

        Returns
        -------
        Scene
        """
        from ..tasks.feeding import layout_ok, scene_from_context

        scene, _ = scene_from_context(values, table_z)
        if not layout_ok(scene.soup_xy, scene.apple_xy, scene.head_xy):
            raise DrgmmInputError("the plates are too close together or the head too close to a plate")
        return scene

    def render(self, camera: Camera, scene: Scene, yaws: tuple[float, float], look: "SceneLook") -> np.ndarray:
        """The clean rendering of ``scene`` in ``look``.

        Parameters
        ----------
        camera : Camera
        scene : Scene
        yaws : (float, float)
            The plate tags' yaws.
        look : SceneLook

        Returns
        -------
        (H, W) uint8 array
        """
        return render_feeding_scene(camera, scene, noise=0.0, yaws=yaws, **look.render_settings())

    def truth(self, scene: Scene, choices: dict) -> np.ndarray:
        """The feeding context (7,) of ``scene`` for ``choices["food"]``.

        Parameters
        ----------
        scene : Scene
        choices : dict

        Returns
        -------
        (7,) array
        """
        return scene.context(choices["food"])

    def describe(self, scene: Scene) -> dict:
        """The scene's values for the status and the log.

        Parameters
        ----------
        scene : Scene

        Returns
        -------
        dict
        """
        return {"soup_xy": list(scene.soup_xy), "apple_xy": list(scene.apple_xy), "head_xy": list(scene.head_xy)}


#: the scene kind of each shipped task (module:class)
SCENE_KINDS = {"feeding": "drgmm_core.sim.camera:FeedingScenes", "peg": "drgmm_core.tasks.peg.look:PegScenes"}


def shipped_kind(task) -> str | None:
    """The shipped task a task is, whose simulators' own code (:data:`SCENE_KINDS`) it runs with: its name when its
    file is the shipped file of that name, else None (a user file named as a shipped task is run by its own
    sections, never by the shipped code).

    Parameters
    ----------
    task : str, Path or Task
        A shipped task's name, a task file's path, or a loaded task.

    Returns
    -------
    str or None
    """
    from drgmm_core.tasks.task_file import load_task, shipped_tasks

    spec = load_task(task) if isinstance(task, (str, Path)) else task
    shipped = shipped_tasks().get(spec.name)
    if spec.name not in SCENE_KINDS or shipped is None:
        return None
    return spec.name if Path(spec.source).resolve() == shipped.resolve() else None


def scenes_for(task):
    """The scene kind of a task: a shipped one's (:data:`SCENE_KINDS`, :func:`shipped_kind`), else that of its
    file's ``scene`` section (:class:`drgmm_core.sim.task_scene.TaskScenes`); DrgmmInputError when it has neither.

    Parameters
    ----------
    task : str, Path or Task
        A shipped task's name, a task file's path, or a task (a :class:`~drgmm_core.tasks.task_file.Task`).

    Returns
    -------
    FeedingScenes or PegScenes or TaskScenes
    """
    import importlib

    from drgmm_core.tasks.task_file import TaskFileError, load_task

    try:
        spec = load_task(task) if isinstance(task, (str, Path)) else task
    except TaskFileError as exc:
        raise DrgmmInputError(f"no simulated scene for task {str(task)!r}: {exc}") from None
    kind = shipped_kind(spec)
    if kind is None:
        if spec.scene:
            from .task_scene import TaskScenes

            return TaskScenes(spec)
        raise DrgmmInputError(f"no simulated scene for task {spec.name!r} ({spec.source}): the simulators know the "
                              f"shipped {', '.join(SCENE_KINDS)} and task files with a scene section")
    module, _, name = SCENE_KINDS[kind].partition(":")
    return getattr(importlib.import_module(module), name)()


@dataclass(frozen=True)
class Episode:
    """One episode: its index (0, 1, ...), the scene, the plate tags' yaws (rad) and the food the simulator drew
    for it (None unless it plays the user).

    Attributes
    ----------
    index : int
    scene : Scene or PegScene
        The scene kind's scene.
    yaws : (float, float)
    food : str or None
    """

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
        """``clean`` (H, W) float32 plus ``sigma`` times a random window of the field, clipped -> uint8 (H, W).

        Parameters
        ----------
        clean : (H, W) float32 array
            The clean rendering.
        sigma : float
            Noise standard deviation (grey levels).

        Returns
        -------
        (H, W) uint8 array
        """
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
        How the scene is drawn (changeable with :meth:`set_look`).
    table_z : float
        Height of the table top in the robot base frame (m).
    random_yaw : bool
        Rotate the plate tags at random in each episode.
    noise : float, optional
        Sensor noise standard deviation (grey levels), default the look's; ``noise`` is an attribute, changeable
        at any time (it is the look's ``noise``).
    scenes : FeedingScenes or PegScenes, optional
        The task's scene kind (:func:`scenes_for`; default feeding's).

    Attributes
    ----------
    episode : Episode or None
        The current episode (None before :meth:`new_episode`).
    """

    def __init__(self, camera: Camera, seed: int = 0, look: SceneLook | None = None, table_z: float = 0.0,
                 random_yaw: bool = True, noise: float | None = None, scenes=None) -> None:
        self.camera = camera
        self.scenes = FeedingScenes() if scenes is None else scenes
        self.look = SceneLook() if look is None else look
        if noise is not None:
            self.look = replace(self.look, noise=float(noise))
        self.table_z = float(table_z)
        self.random_yaw = bool(random_yaw)
        self._scene_rng = np.random.default_rng(int(seed))  # random_scene draws only
        self._extra_rng = np.random.default_rng([int(seed), 2])  # tag yaws, random food
        self.noise_bank = NoiseBank(camera.height, camera.width, np.random.default_rng([int(seed), 1]))
        self.episode: Episode | None = None
        self._clean: np.ndarray | None = None

    def new_episode(self, draw_food: bool = False, scene: Scene | None = None) -> Episode:
        """The next scene of the sequence (and a food from :data:`FOOD_CHOICES` when ``draw_food``); ``scene``: this
        layout instead (someone arranged the plates and the head: the sequence does not advance).

        Parameters
        ----------
        draw_food : bool
            Also draw a food.
        scene : Scene, optional
            A layout to use.

        Returns
        -------
        Episode
        """
        scene = self.scenes.random(self._scene_rng, self.table_z) if scene is None else \
            replace(scene, table_z=self.table_z)
        yaw = self._extra_rng.uniform(-np.pi, np.pi, 2)
        food = FOOD_CHOICES[int(self._extra_rng.integers(len(FOOD_CHOICES)))] if draw_food else None
        index = 0 if self.episode is None else self.episode.index + 1
        self.episode = Episode(index, scene, (float(yaw[0]), float(yaw[1])) if self.random_yaw else (0.0, 0.0),
                               food)
        self._clean = None
        return self.episode

    @property
    def noise(self) -> float:
        """Sensor noise standard deviation (grey levels): the look's."""
        return float(self.look.noise)

    @noise.setter
    def noise(self, value: float) -> None:
        self.look = replace(self.look, noise=float(value))

    def set_look(self, **changes) -> None:
        """Change how the scene is drawn (e.g. ``blur=1.0``; fields of :class:`SceneLook`); the next frame is
        rendered again unless only :data:`FRAME_SETTINGS` changed.

        Parameters
        ----------
        **changes : Any
            Fields of :class:`SceneLook` and their new values.
        """
        unknown = set(changes) - {f.name for f in fields(SceneLook)}
        if unknown:
            raise DrgmmInputError(f"SceneLook has no setting {', '.join(sorted(unknown))}")
        new = replace(self.look, **changes)
        if any(getattr(new, k) != getattr(self.look, k) for k in changes if k not in FRAME_SETTINGS):
            self._clean = None
        self.look = new

    def clean(self) -> np.ndarray:
        """The current episode's rendering without sensor noise, float32 (H, W) (rendered once per episode).

        Returns
        -------
        (H, W) float32 array
        """
        if self.episode is None:
            raise RuntimeError("no episode yet: call new_episode() first")
        if self._clean is None:
            img = self.scenes.render(self.camera, self.episode.scene, self.episode.yaws, self.look)
            self._clean = img.astype(np.float32)
        return self._clean

    def frame(self) -> np.ndarray:
        """The current episode's image with fresh sensor noise (then JPEG compression if the look has it), grey
        uint8 (H, W).

        Returns
        -------
        (H, W) uint8 array
        """
        img = self.noise_bank.apply(self.clean(), self.noise)
        return jpeg(img, self.look.jpeg_quality) if self.look.jpeg_quality else img

    def truth(self, food: str | None = None) -> np.ndarray:
        """The true context (n,) of the current scene (the layout of ``/drgmm/context``), for ``food`` in feeding.

        Parameters
        ----------
        food : str, optional
            The food requested (feeding).

        Returns
        -------
        (n,) array
        """
        if self.episode is None:
            raise RuntimeError("no episode yet: call new_episode() first")
        return self.scenes.truth(self.episode.scene, {"food": food})


def camera_frames(T_base_optical: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The poses a camera driver publishes for an optical frame whose pose in the base frame is ``T_base_optical``
    (4 x 4): (the body frame in the base frame, the optical frame in the body frame,
    :data:`drgmm_core.robot.frames.OPTICAL_IN_BODY`); their product is ``T_base_optical``.

    Parameters
    ----------
    T_base_optical : (4, 4) array
        The optical frame in the base frame.

    Returns
    -------
    T_base_body : (4, 4) array
    T_body_optical : (4, 4) array
    """
    from ..robot.frames import OPTICAL_IN_BODY, inverse

    T = np.asarray(T_base_optical, float)
    return T @ inverse(OPTICAL_IN_BODY), OPTICAL_IN_BODY.copy()


def as_encoding(img: np.ndarray, encoding: str) -> np.ndarray:
    """A grey frame (H, W) in ``mono8`` (itself) or ``bgr8`` (the grey image in 3 channels, (H, W, 3)).

    Parameters
    ----------
    img : (H, W) uint8 array
        Grey frame.
    encoding : {"mono8", "bgr8"}
        The image encoding.

    Returns
    -------
    (H, W) or (H, W, 3) uint8 array
    """
    return np.repeat(img[:, :, None], 3, axis=2) if encoding == "bgr8" else img


def vec3(name: str, value: Sequence[float]) -> np.ndarray:
    """Three finite numbers [x, y, z] (a position parameter); DrgmmInputError naming ``name`` otherwise.

    Parameters
    ----------
    name : str
        The parameter's name.
    value : sequence of float
        Its value.

    Returns
    -------
    (3,) array
    """
    v = np.asarray(list(value), float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise DrgmmInputError(f"parameter {name} must be 3 finite numbers [x, y, z], got {list(value)}")
    return v
