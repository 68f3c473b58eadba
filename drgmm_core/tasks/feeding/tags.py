"""The feeding world as the camera sees it: its QR tags, the simulated scene's look, the context from detections.

Tags: one flat at each plate centre (payloads ``soup_plate``, ``apple_plate``), lying on the plate
``SIM_PLATE_HEIGHT`` above the table, and one upright on the head's forehead (``head``), facing the robot,
``SIM_HEAD_TAG_ABOVE_MOUTH`` above the mouth; printed codes ``SIM_TAG_SIZE`` wide. The simulated camera
(:func:`feeding_camera`) stands above and behind the robot base, looking down at the workspace; its pose is the
perception node's default extrinsics.

The context is the feeding task file's (``feeding.task.yaml``, :func:`feeding_task`;
:func:`context_from_detections`): the plate tags' centres are the plates, the head tag's pose moved by
``HEAD_OFFSET`` = (0, -``SIM_HEAD_TAG_ABOVE_MOUTH``, 0) in the tag frame (its y axis pointing up) is the mouth, the
choice the requested food's code.

The look (:func:`render_feeding_scene`): every setting defaults to the original look (OpenCV codes with a 2-module
quiet zone on grey plates, the faint sinusoid table); the codes' generator and quiet zone, the plates (``PLATES``:
grey, white, colour, pattern), the table texture, a light gradient, JPEG and the camera's lens can vary
(:func:`drgmm_core.sim.camera.varied_look` draws them).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from types import MappingProxyType
from typing import Sequence

import numpy as np

from ...errors import DrgmmInputError
from ...robot.vision import Camera, Detection, Shape, TagDetector, TagPlacement, facing_tag, flat_tag, render
from ..task_file import MissingTags, Task, load_task
from .world import FOOD_CODES, PLATE_RADIUS, Scene, food_name

#: payload of the tag that marks each object of the scene
TAG_OF = MappingProxyType({"soup": "soup_plate", "apple": "apple_plate", "head": "head"})
#: the feeding scene's tag payloads (what a feeding tag detector knows)
TAGS = tuple(TAG_OF.values())

#: default simulated camera: above and behind the robot base, looking down at the workspace (table frame, m)
SIM_CAMERA_EYE = (0.0, 0.0, 1.1)
SIM_CAMERA_TARGET = (0.60, 0.0, 0.10)
SIM_CAMERA_FOV_X = 70.0
SIM_TAG_SIZE = 0.08  # printed code side (m) without its quiet zone; the sticker is (N + 2 q) / N of it
SIM_PLATE_HEIGHT = 0.015  # the plate tags lie on the plates, this high above the table
SIM_HEAD_TAG_ABOVE_MOUTH = 0.10  # the head tag is on the forehead, this far above the mouth
#: the mouth in the simulated head tag's frame (tag y points up)
HEAD_OFFSET = (0.0, -SIM_HEAD_TAG_ABOVE_MOUTH, 0.0)
#: grey levels of the simulated scene: table background, plate rim, plate well, the head's stand, the head
_GREY = MappingProxyType({"table": 135, "rim": 200.0, "well": 185.0, "stand": 90.0, "head": 120.0})
#: plate looks (:func:`feeding_shapes`): grey (the original look), white (as white as the codes' quiet zone),
#: colour (a saturated colour, drawn as its grey level), pattern (white with stripes or checks of the colour in the
#: well, so the pattern meets the quiet zone's edge)
PLATES = ("grey", "white", "colour", "pattern")
#: grey levels (rim, well) of a white plate
_WHITE_PLATE = MappingProxyType({"rim": 250.0, "well": 243.0})
#: the default plate colour (RGB, 0-255) of the colour and pattern looks
PLATE_COLOUR = (200, 40, 40)


def colour_grey(rgb: Sequence[float]) -> float:
    """The grey level (ITU-R BT.601 luma, OpenCV's ``COLOR_RGB2GRAY`` weights) of a colour (R, G, B), 0-255.

    Parameters
    ----------
    rgb : sequence of float
        (R, G, B), 0-255.

    Returns
    -------
    float
    """
    r, g, b = (float(v) for v in rgb)
    return 0.299 * r + 0.587 * g + 0.114 * b


def feeding_camera(eye=SIM_CAMERA_EYE, target=SIM_CAMERA_TARGET, width: int = 1280, height: int = 720,
                   fov_x_deg: float = SIM_CAMERA_FOV_X) -> Camera:
    """The simulated camera of the feeding scene (its pose is the perception node's default extrinsics).

    Parameters
    ----------
    eye, target : array_like, shape (3,)
        Camera position and the point it looks at (table frame, m).
    width, height : int
        Image size (px).
    fov_x_deg : float
        Horizontal field of view (deg).

    Returns
    -------
    Camera
    """
    return Camera.looking_at(np.asarray(eye, float), np.asarray(target, float), width, height, fov_x_deg)


def feeding_detector(tag_size: float = SIM_TAG_SIZE, **kw) -> TagDetector:
    """A :class:`TagDetector` of the feeding scene's tags (``TAGS``); ``kw`` go to the detector.

    Parameters
    ----------
    tag_size : float
        Side of the tags (m).
    **kw : Any
        Keyword arguments of :class:`TagDetector`.

    Returns
    -------
    TagDetector
    """
    return TagDetector(TAGS, tag_size, **kw)


def feeding_tags(scene: Scene, tag_size: float = SIM_TAG_SIZE, plate_height: float = SIM_PLATE_HEIGHT,
                 head_tag_above_mouth: float = SIM_HEAD_TAG_ABOVE_MOUTH,
                 yaws: Sequence[float] = (0.0, 0.0)) -> list[TagPlacement]:
    """The three tags of a feeding scene.

    Parameters
    ----------
    scene : Scene
        The scene (``soup_xy``, ``apple_xy``, ``table_z``, ``mouth`` and ``face_normal`` are used).
    tag_size : float
        Printed code side (m).
    plate_height : float
        Height of the plate tags above the table (m).
    head_tag_above_mouth : float
        Height of the head tag's centre above the mouth (m).
    yaws : (float, float)
        Rotation of the soup and apple plate tags about the vertical (rad).

    Returns
    -------
    list of TagPlacement
        Soup plate, apple plate, head: flat at each plate centre, and vertical on the forehead facing the robot.
    """
    z = scene.table_z + plate_height
    return [flat_tag(TAG_OF["soup"], np.asarray(scene.soup_xy, float), z, tag_size, yaws[0]),
            flat_tag(TAG_OF["apple"], np.asarray(scene.apple_xy, float), z, tag_size, yaws[1]),
            facing_tag(TAG_OF["head"], scene.mouth + np.array([0.0, 0.0, head_tag_above_mouth]), scene.face_normal,
                       tag_size)]


def feeding_shapes(scene: Scene, plate_height: float = SIM_PLATE_HEIGHT,
                   head_tag_above_mouth: float = SIM_HEAD_TAG_ABOVE_MOUTH, plate: str = "grey",
                   plate_colour: Sequence[float] = PLATE_COLOUR, plate_pattern: str = "stripes",
                   pattern_period: float = 0.012) -> list[Shape]:
    """The scene's look under the tags: the plates (rim and well, radii ``PLATE_RADIUS``), the head's stand and
    the head (an upright ellipse facing the robot), in drawing order.

    Parameters
    ----------
    scene : Scene
    plate_height, head_tag_above_mouth : float
        As in :func:`feeding_tags`.
    plate : str
        The plates' look, one of :data:`PLATES` (``grey`` = the original).
    plate_colour : (R, G, B)
        The colour (0-255) of ``colour`` plates and of the ``pattern`` plates' bands.
    plate_pattern : str
        ``stripes`` or ``checks`` (:data:`drgmm_core.robot.vision.rendering.PATTERNS`), for ``pattern`` plates.
    pattern_period : float
        Period of the pattern (m).

    Returns
    -------
    list of Shape
    """
    if plate not in PLATES:
        raise DrgmmInputError(f"plate look {plate!r} is not one of {', '.join(PLATES)}")
    shapes: list[Shape] = []
    a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    if plate == "grey":
        rim, well = _GREY["rim"], _GREY["well"]
    elif plate == "colour":
        rim = colour_grey(plate_colour)
        well = 0.92 * rim
    else:
        rim, well = _WHITE_PLATE["rim"], _WHITE_PLATE["well"]
    for food in ("soup", "apple"):
        xy = scene.plate_xy(food)
        c = np.array([xy[0], xy[1], scene.table_z + plate_height])
        r = PLATE_RADIUS[food]
        shapes.append(Shape(c + r * ring, rim))
        if plate == "pattern":
            shapes.append(Shape(c + 0.75 * r * ring, well, plate_pattern, colour_grey(plate_colour),
                                float(pattern_period)))
        else:
            shapes.append(Shape(c + 0.75 * r * ring, well))
    n = scene.face_normal
    side = np.cross([0.0, 0.0, 1.0], n)
    up = np.array([0.0, 0.0, 1.0])
    mouth = scene.mouth
    # the stand: a post 6 cm wide behind the face, from the table to just under the head
    post = mouth - 0.05 * n
    bottom, top = scene.table_z - mouth[2], -0.06
    shapes.append(Shape(np.array([post + 0.03 * side + bottom * up, post - 0.03 * side + bottom * up,
                                  post - 0.03 * side + top * up, post + 0.03 * side + top * up]), _GREY["stand"]))
    # the head: an upright ellipse (17 cm x 26 cm) in the plane of the face, around mouth and forehead
    centre = mouth + 0.5 * head_tag_above_mouth * up + 0.005 * n
    shapes.append(Shape(centre + 0.085 * np.cos(a)[:, None] * side + 0.13 * np.sin(a)[:, None] * up,
                        _GREY["head"]))
    return shapes


def render_feeding_scene(camera: Camera, scene: Scene, rng: np.random.Generator | None = None, noise: float = 2.0,
                         blur: float = 0.6, tag_size: float = SIM_TAG_SIZE, plate_height: float = SIM_PLATE_HEIGHT,
                         head_tag_above_mouth: float = SIM_HEAD_TAG_ABOVE_MOUTH,
                         yaws: Sequence[float] = (0.0, 0.0), extra_tags: Sequence[TagPlacement] = (), *,
                         generator: str = "opencv", quiet_zone: int = 2, plate: str = "grey",
                         plate_colour: Sequence[float] = PLATE_COLOUR, plate_pattern: str = "stripes",
                         pattern_period: float = 0.012, texture: str = "sinusoid", texture_seed: int = 0,
                         light_gradient: float = 0.0, light_angle: float = 0.0,
                         jpeg_quality: int = 0) -> np.ndarray:
    """A camera frame of a feeding scene: table, plates, head and stand, the three tags (and ``extra_tags``).

    Parameters
    ----------
    camera : Camera
        The camera (its lens distortion included).
    scene : Scene
        The scene.
    rng : numpy Generator or seed, optional
        Sensor noise.
    noise, blur : float
        Sensor noise standard deviation (grey levels) and Gaussian blur (px).
    tag_size, plate_height, head_tag_above_mouth, yaws
        As in :func:`feeding_tags`.
    extra_tags : sequence of TagPlacement
        Further tags (e.g. unknown payloads) drawn after the scene's.
    generator, quiet_zone, texture, texture_seed, light_gradient, light_angle, jpeg_quality
        The codes and the image (:func:`drgmm_core.robot.vision.rendering.render`).
    plate, plate_colour, plate_pattern, pattern_period
        The plates (:func:`feeding_shapes`).

    Every look setting defaults to the original look.

    Returns
    -------
    ndarray, shape (camera.height, camera.width), uint8
    """
    tags = feeding_tags(scene, tag_size, plate_height, head_tag_above_mouth, yaws) + list(extra_tags)
    return render(camera, tags, rng, noise=noise, blur=blur, background=_GREY["table"],
                  shapes=feeding_shapes(scene, plate_height, head_tag_above_mouth, plate, plate_colour,
                                        plate_pattern, pattern_period),
                  generator=generator, quiet_zone=quiet_zone, texture=texture, texture_seed=texture_seed,
                  light_gradient=light_gradient, light_angle=light_angle, jpeg_quality=jpeg_quality)


def feeding_task() -> Task:
    """The feeding task file (``feeding.task.yaml``: its tags, the context entries, the food choice), read once.

    Returns
    -------
    Task
    """
    return _feeding_task()


@lru_cache(maxsize=1)
def _feeding_task() -> Task:
    return load_task("feeding")


def context_from_detections(dets: dict[str, Detection], food: str | int,
                            head_offset: np.ndarray | Sequence[float] | None = None) -> np.ndarray | None:
    """The feeding context of a frame's tag detections, as the feeding task file defines it.

    Parameters
    ----------
    dets : dict of str to Detection
        Detections by payload (``TagDetector.detect``).
    food : str or int
        The requested food (DrgmmInputError when it is none).
    head_offset : array_like, shape (3,), optional
        The mouth relative to the head tag, in the tag frame (default: the task file's, ``HEAD_OFFSET``).

    Returns
    -------
    ndarray, shape (7,), or None
        [soup_x, soup_y, apple_x, apple_y, head_x, head_y, choice] in the table frame; None when a tag is missing.
    """
    task = feeding_task()
    if head_offset is not None:
        offset = tuple(float(v) for v in np.asarray(head_offset, float).reshape(3))
        task = dataclasses.replace(task, entries=tuple(
            dataclasses.replace(e, offset=offset) if e.tag == TAG_OF["head"] else e for e in task.entries))
    code = float(FOOD_CODES[food_name(food)])
    try:
        return task.context_values({p: d.T_table_tag for p, d in dets.items()}, {"food": code})
    except MissingTags:
        return None
