"""Rendering QR tags and flat shapes as a camera sees them, for simulators and tests.

Rendering (:func:`render`): tags (:class:`TagPlacement`, e.g. ``flat_tag``, ``facing_tag``) and flat shapes
(:class:`Shape`) seen by a :class:`~drgmm_core.robot.vision.camera.Camera`. Rendering samples every tag's area (no
aliased edges), so the corners a detector finds are the projected ones (to a small fraction of a pixel:
docs/core_figures.md). What a scene looks like (which
tags, where, which shapes) belongs to the task that renders it (the feeding world:
:mod:`drgmm_core.tasks.feeding.tags`).

The look varies like the world's (every setting defaults to the original look):

* the codes (:func:`qr_modules`, :func:`tag_image`) come from one of :data:`GENERATORS`, each with its own defaults
  (version, mask, error correction) as a user printing with it gets them: OpenCV's ``cv2.QRCodeEncoder``, segno's
  ``segno.make_qr`` and qrcode's ``qrcode.QRCode`` (error correction M); segno and qrcode are imported when
  used. The modules are the generator's; they are printed black on white with a white quiet zone of
  ``quiet_zone`` modules around them. The code's N modules span ``TagPlacement.size``, the quiet zone lies outside;
* the table texture (:func:`table_texture`, one of :data:`TEXTURES`), shapes filled with a stripe or check pattern
  (:class:`Shape`), a multiplicative light gradient (:func:`light_field`);
* the lens: a distorted camera's image is rendered through its pinhole camera on a canvas large enough for every
  ray, then warped with ``cv2.remap`` by the ideal pixel of each image pixel (:func:`lens_maps`);
* optical blur, sensor noise, JPEG compression (:func:`jpeg`), in that order after the lens.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import import_module
from typing import Sequence

import cv2
import numpy as np

from ...errors import DrgmmInputError

from .camera import Camera

#: QR code generators: OpenCV (the default, always available), segno and qrcode (Python packages, test extras)
GENERATORS = ("opencv", "segno", "qrcode")
#: table textures: the original faint sinusoid, wood grain, cloth (weave and mottle), none
TEXTURES = ("sinusoid", "wood", "cloth", "plain")
#: fill patterns of a :class:`Shape`
PATTERNS = ("stripes", "checks")


@dataclass
class TagPlacement:
    """A tag in the scene: payload, centre (table frame), rotation (3 x 3, columns = tag x, y, z axes), side (m).

    Attributes
    ----------
    payload : str
    centre : (3,) array
    R : (3, 3) array
    size : float
    """

    payload: str
    centre: np.ndarray
    R: np.ndarray
    size: float

    def corners(self, margin: float = 0.0) -> np.ndarray:
        """Corners (4, 3) of the tag (TL, TR, BR, BL in the tag image), ``margin`` = extra side fraction.

        Parameters
        ----------
        margin : float
            Extra side fraction.

        Returns
        -------
        (4, 3) array
        """
        h = 0.5 * self.size * (1 + margin)
        local = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
        return self.centre + local @ self.R.T


def flat_tag(payload: str, xy: np.ndarray, z: float, size: float, yaw: float = 0.0) -> TagPlacement:
    """A tag lying face-up on the table (or on an object on it) at height z.

    Parameters
    ----------
    payload : str
        The tag's payload.
    xy : (2,) array
        Centre on the table (m).
    z : float
        Height (m).
    size : float
        Side (m).
    yaw : float
        Rotation about z (rad).

    Returns
    -------
    TagPlacement
    """
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return TagPlacement(payload, np.array([xy[0], xy[1], z], float), R, size)


def facing_tag(payload: str, centre: np.ndarray, facing: np.ndarray, size: float) -> TagPlacement:
    """A vertical tag at ``centre`` whose face points along the horizontal direction ``facing``.

    Parameters
    ----------
    payload : str
        The tag's payload.
    centre : (3,) array
        Centre (table frame).
    facing : (3,) array
        Direction its face points to (only the horizontal part counts).
    size : float
        Side (m).

    Returns
    -------
    TagPlacement
    """
    zc = np.asarray(facing, float).copy()
    zc[2] = 0.0
    zc /= np.linalg.norm(zc)
    y = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, zc)
    return TagPlacement(payload, np.asarray(centre, float), np.column_stack([x, y, zc]), size)


# ============================================================================ codes
def _package(name: str, generator: str):
    """The Python package ``name`` a generator needs; DrgmmInputError naming it when it is not installed."""
    try:
        return import_module(name)
    except ImportError:
        raise DrgmmInputError(f"QR generator {generator!r} needs the Python package {name!r}, which is not "
                              f"installed (pip install {name}; it is a test dependency, requirements-test.txt)"
                              ) from None


def _dark_bbox(dark: np.ndarray) -> np.ndarray:
    """``dark`` (H, W) bool cropped to the bounding box of its True cells (a code's finder patterns reach its
    corners, so this drops exactly the quiet zone)."""
    rows, cols = np.flatnonzero(dark.any(axis=1)), np.flatnonzero(dark.any(axis=0))
    return dark[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]


@lru_cache(maxsize=64)
def qr_modules(payload: str, generator: str = "opencv") -> np.ndarray:
    """The module matrix of the QR code ``generator`` makes of ``payload``, with its own defaults.

    Parameters
    ----------
    payload : str
    generator : str
        One of :data:`GENERATORS`: ``opencv`` (``cv2.QRCodeEncoder``, its default parameters), ``segno``
        (``segno.make_qr(payload)``: a regular QR code, not a Micro QR, the smallest version, error correction
        boosted as far as that version allows, segno's mask choice) or ``qrcode`` (``qrcode.QRCode()``: the
        smallest version that fits, error correction M, qrcode's mask choice).

    Returns
    -------
    ndarray, shape (N, N), bool
        True = dark module, without quiet zone (N = 21 for version 1); read-only.

    Raises
    ------
    DrgmmInputError
        An unknown generator, or its package is not installed.
    """
    if generator == "opencv":
        enc = cv2.QRCodeEncoder.create() if hasattr(cv2.QRCodeEncoder, "create") else cv2.QRCodeEncoder()
        m = _dark_bbox(enc.encode(payload) < 128)
    elif generator == "segno":
        m = np.array([list(row) for row in _package("segno", generator).make_qr(payload).matrix], bool)
    elif generator == "qrcode":
        qr = _package("qrcode", generator).QRCode()
        qr.add_data(payload)
        qr.make(fit=True)
        m = np.array(qr.modules, bool)
    else:
        raise DrgmmInputError(f"QR generator {generator!r} is not one of {', '.join(GENERATORS)}")
    m = np.ascontiguousarray(m)
    m.setflags(write=False)
    return m


def tag_image(payload: str, pixels_per_module: int = 8, generator: str = "opencv",
              quiet_zone: int = 2) -> np.ndarray:
    """The printed QR code of ``payload``: its modules (:func:`qr_modules`) black on white with a white quiet
    zone of ``quiet_zone`` modules, each module ``pixels_per_module`` pixels.

    Parameters
    ----------
    payload : str
        The text encoded.
    pixels_per_module : int
        Pixels per module.
    generator : str
        The QR generator (:func:`qr_modules`).
    quiet_zone : int
        Modules of white border.

    Returns
    -------
    ndarray, shape ((N + 2 quiet_zone) ppm, (N + 2 quiet_zone) ppm), uint8
        0 = black, 255 = white.
    """
    q = int(quiet_zone)
    if q < 0:
        raise DrgmmInputError(f"quiet_zone must be >= 0 modules, got {quiet_zone}")
    img = np.pad(np.where(qr_modules(payload, generator), 0, 255).astype(np.uint8), q, constant_values=255)
    return np.repeat(np.repeat(img, int(pixels_per_module), axis=0), int(pixels_per_module), axis=1)


@lru_cache(maxsize=64)
def _tag_texture(payload: str, generator: str, quiet_zone: int) -> tuple[np.ndarray, int]:
    """(:func:`tag_image` at 8 px per module as float32, read-only; N, its code's modules per side)."""
    tex = tag_image(payload, 8, generator, quiet_zone).astype(np.float32)
    tex.setflags(write=False)
    return tex, qr_modules(payload, generator).shape[0]


# ============================================================================ table, light, lens, JPEG
def _smooth_noise(rng: np.random.Generator, height: int, width: int, cell: float) -> np.ndarray:
    """Zero-mean, unit-std noise (H, W) float32, smooth over ``cell`` pixels."""
    gh, gw = int(np.ceil(height / cell)) + 3, int(np.ceil(width / cell)) + 3
    coarse = rng.standard_normal((gh, gw)).astype(np.float32)
    fine = cv2.resize(coarse, (int(gw * cell), int(gh * cell)), interpolation=cv2.INTER_CUBIC)
    fine = fine[int(cell):int(cell) + height, int(cell):int(cell) + width]
    return (fine - fine.mean()) / max(float(fine.std()), 1e-6)


@lru_cache(maxsize=8)
def table_texture(kind: str, height: int, width: int, seed: int = 0) -> np.ndarray:
    """A table texture to add to the background grey level.

    Parameters
    ----------
    kind : str
        One of :data:`TEXTURES`: ``sinusoid`` (the original faint pattern, +-10 grey levels; ``seed`` != 0 shifts
        its phase), ``wood`` (grain along a random direction, warped, with fine streaks), ``cloth`` (a fine weave
        on a mottled ground) or ``plain`` (none).
    height, width : int
        Image size (px).
    seed : int
        Seed of the texture's random features.

    Returns
    -------
    ndarray, shape (height, width), float32
        Read-only, about zero mean.
    """
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    rng = np.random.default_rng([int(seed), 17])
    if kind == "sinusoid":
        if seed:
            ox, oy = rng.uniform(0, 400, 2).astype(np.float32)
            xx, yy = xx + ox, yy + oy
        tex = 10.0 * np.sin(xx / 37.0) * np.cos(yy / 53.0)
    elif kind == "wood":
        # growth rings across v, gently warped, and fibres: streaks constant along the grain
        a = rng.uniform(-np.pi, np.pi)
        period = rng.uniform(12.0, 26.0)
        v = -np.sin(a) * xx + np.cos(a) * yy
        rings = np.sin(2 * np.pi * (v + 6.0 * _smooth_noise(rng, height, width, 160.0)) / period)
        knots = np.arange(-(height + width) - 4.0, height + width + 4.0, 2.0)  # |v| <= height + width
        fibres = np.interp(v.ravel(), knots, rng.standard_normal(knots.size)).reshape(v.shape)
        tex = 8.0 * rings + 4.0 * fibres + 4.0 * _smooth_noise(rng, height, width, 120.0)
    elif kind == "cloth":
        p = rng.uniform(3.0, 6.0)
        a = rng.uniform(0, np.pi / 2)
        u, v = np.cos(a) * xx + np.sin(a) * yy, -np.sin(a) * xx + np.cos(a) * yy
        tex = (6.0 * np.sin(2 * np.pi * u / p) * np.sin(2 * np.pi * v / p)
               + 4.0 * _smooth_noise(rng, height, width, 40.0) + 3.0 * _smooth_noise(rng, height, width, 1.5))
    elif kind == "plain":
        tex = np.zeros((height, width), np.float32)
    else:
        raise DrgmmInputError(f"table texture {kind!r} is not one of {', '.join(TEXTURES)}")
    tex = np.ascontiguousarray(tex, np.float32)
    tex.setflags(write=False)
    return tex


def light_field(height: int, width: int, strength: float, angle: float = 0.0) -> np.ndarray:
    """A linear light gradient: the factor (H, W) float32 by which the lit scene is multiplied, 1 at the image
    centre, 1 - strength and 1 + strength at the two extreme corners, rising along direction ``angle`` (rad, image
    x toward image y).

    Parameters
    ----------
    height, width : int
        Image size (px).
    strength : float
        Relative change at the extreme corners.
    angle : float
        Direction of the gradient (rad).

    Returns
    -------
    (H, W) float32 array
    """
    c, s = np.cos(angle), np.sin(angle)
    x = (np.arange(width, dtype=np.float32) - (width - 1) / 2) * np.float32(c)
    y = (np.arange(height, dtype=np.float32) - (height - 1) / 2) * np.float32(s)
    reach = 0.5 * ((width - 1) * abs(c) + (height - 1) * abs(s))
    return (1.0 + (float(strength) / max(reach, 1e-9)) * (y[:, None] + x[None, :])).astype(np.float32)


def lens_maps(camera: Camera, step: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """``camera.ideal_pixel_maps`` (the ideal pixel of every image pixel), computed on a grid every ``step``
    pixels (undistorted exactly) and interpolated by a bicubic spline: close to the exact maps for the mild
    distortions of real lenses, and cheaper (docs/core_figures.md gives both).

    Parameters
    ----------
    camera : Camera
        The camera.
    step : int
        Grid spacing (px).

    Returns
    -------
    (ndarray, ndarray), each shape (camera.height, camera.width), float32
        Ideal x and y of each pixel.
    """
    from scipy.interpolate import RectBivariateSpline

    W, H = camera.width, camera.height
    xs = np.arange(-step, W + 2 * step, step, dtype=float)
    ys = np.arange(-step, H + 2 * step, step, dtype=float)
    gx, gy = np.meshgrid(xs, ys)
    ideal = camera.undistort(np.stack([gx.ravel(), gy.ravel()], axis=1))
    fx, fy = np.arange(W, dtype=float), np.arange(H, dtype=float)
    return tuple(RectBivariateSpline(ys, xs, ideal[:, k].reshape(gx.shape))(fy, fx).astype(np.float32)
                 for k in (0, 1))


#: the pinhole canvas of a distorted camera extends at most this fraction of the image size beyond each side
MAX_LENS_MARGIN = 0.5


def _lens_canvas(camera: Camera) -> tuple[Camera, tuple[np.ndarray, np.ndarray] | None]:
    """The pinhole camera to render with and, for a distorted camera, the maps (H, W) from the camera's pixels to
    that canvas's pixels (the canvas covers every ideal pixel the image needs, with a 2 px border)."""
    if not camera.distorted:
        return camera, None
    mx, my = lens_maps(camera)
    W, H = camera.width, camera.height
    cap_x, cap_y = int(MAX_LENS_MARGIN * W), int(MAX_LENS_MARGIN * H)
    left = int(np.clip(np.ceil(-float(mx.min())) + 2, 0, cap_x))
    right = int(np.clip(np.ceil(float(mx.max()) - (W - 1)) + 2, 0, cap_x))
    top = int(np.clip(np.ceil(-float(my.min())) + 2, 0, cap_y))
    bottom = int(np.clip(np.ceil(float(my.max()) - (H - 1)) + 2, 0, cap_y))
    K = camera.K.copy()
    K[0, 2] += left
    K[1, 2] += top
    canvas = Camera(K, W + left + right, H + top + bottom, camera.T_table_cam.copy())
    return canvas, (mx + np.float32(left), my + np.float32(top))


def jpeg(img: np.ndarray, quality: int) -> np.ndarray:
    """``img`` (H, W) uint8 after JPEG compression at ``quality`` (1-100): encoded and decoded with OpenCV.

    Parameters
    ----------
    img : (H, W) uint8 array
        The image.
    quality : int
        JPEG quality, 1-100.

    Returns
    -------
    (H, W) uint8 array
    """
    q = int(quality)
    if not 1 <= q <= 100:
        raise DrgmmInputError(f"JPEG quality must be in [1, 100], got {quality}")
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise RuntimeError("JPEG encoding failed")
    return cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)


# ============================================================================ shapes
SUPERSAMPLE = 4  # sub-pixels per pixel side when a tag is rendered


@dataclass
class Shape:
    """A flat filled polygon of the scene drawn under the tags: vertices (N, 3) in the table frame, grey level.

    With ``pattern`` (``stripes`` or ``checks``, :data:`PATTERNS`) it is filled with bands of ``grey`` and
    ``pattern_grey``, each ``period`` / 2 wide (m) in the polygon's plane, the stripes along ``angle`` (rad, from
    the direction of its first edge), centred on the polygon's centroid; edges anti-aliased.

    Attributes
    ----------
    vertices : (N, 3) array
    grey : float
    pattern : str or None
    pattern_grey : float
    period : float
    angle : float
    """

    vertices: np.ndarray
    grey: float
    pattern: str | None = None
    pattern_grey: float = 0.0
    period: float = 0.01
    angle: float = 0.0


def _fill_pattern(img: np.ndarray, camera: Camera, shape: Shape, px: np.ndarray) -> None:
    """Fill ``shape`` (its pixels ``px`` (N, 2) by the pinhole ``camera``) with its pattern, in place."""
    if shape.pattern not in PATTERNS:
        raise DrgmmInputError(f"shape pattern {shape.pattern!r} is not one of {', '.join(PATTERNS)}")
    H, W = img.shape
    x0, y0 = np.maximum(np.floor(px.min(axis=0)).astype(int) - 1, 0)
    x1, y1 = np.minimum(np.ceil(px.max(axis=0)).astype(int) + 2, [W, H])
    if x1 <= x0 or y1 <= y0:
        return
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillPoly(mask, [np.round((px - [x0, y0]) * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    v = np.asarray(shape.vertices, float)
    origin = v.mean(axis=0)
    n = np.cross(v[1] - v[0], v[2] - v[0])
    n /= np.linalg.norm(n)
    e1 = (v[1] - v[0]) / np.linalg.norm(v[1] - v[0])
    e2 = np.cross(n, e1)
    ca, sa = np.cos(shape.angle), np.sin(shape.angle)
    e1, e2 = ca * e1 + sa * e2, -sa * e1 + ca * e2
    # rays of the pixels (table frame), cut with the shape's plane
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(float)
    rays_cam = np.stack([xx, yy, np.ones_like(xx)], axis=-1) @ np.linalg.inv(camera.K).T
    R, eye = camera.T_table_cam[:3, :3], camera.T_table_cam[:3, 3]
    rays = rays_cam @ R.T
    denom = rays @ n
    t = np.where(np.abs(denom) > 1e-12, ((origin - eye) @ n) / np.where(np.abs(denom) > 1e-12, denom, 1.0), 0.0)
    p = eye + t[..., None] * rays - origin
    footprint = np.maximum(t / camera.K[0, 0], 1e-9)  # plane metres per pixel, near enough

    def square(u: np.ndarray) -> np.ndarray:  # an anti-aliased square wave in [-1, 1]
        return np.clip(np.sin(2 * np.pi * u / shape.period) * shape.period / (np.pi * footprint), -1.0, 1.0)

    s = square(p @ e1) if shape.pattern == "stripes" else square(p @ e1) * square(p @ e2)
    mix = 0.5 * (1.0 + s)
    values = (mix * float(shape.grey) + (1 - mix) * float(shape.pattern_grey)).astype(np.float32)
    roi = img[y0:y1, x0:x1]
    roi[mask > 0] = values[mask > 0]


# ============================================================================ rendering
def render(camera: Camera, tags: list[TagPlacement], rng: np.random.Generator | None = None,
           noise: float = 2.0, blur: float = 0.6, background: int = 150,
           shapes: Sequence[Shape] = (), *, generator: str = "opencv", quiet_zone: int = 2,
           texture: str = "sinusoid", texture_seed: int = 0, light_gradient: float = 0.0,
           light_angle: float = 0.0, jpeg_quality: int = 0) -> np.ndarray:
    """A grey image (H, W) of the table with the tags, projective warping, lens, blur, sensor noise and JPEG.

    ``shapes`` (the objects of the scene) are drawn in order on the table before the tags; a shape or a
    tag with a vertex behind the camera is skipped. Each tag is warped into its own bounding box only.

    Parameters
    ----------
    camera : Camera
        The camera; a distorted one's image is rendered through its pinhole camera, then through the lens.
    tags : list of TagPlacement
    rng : numpy Generator or seed, optional
        Sensor noise.
    noise, blur : float
        Sensor noise standard deviation (grey levels) and Gaussian blur sigma (px).
    background : int
        Grey level of the table.
    shapes : sequence of Shape
    generator : str
        QR code generator of every tag (:data:`GENERATORS`).
    quiet_zone : int
        White margin around each code (modules); the code itself spans ``TagPlacement.size``.
    texture, texture_seed
        Table texture (:func:`table_texture`).
    light_gradient, light_angle : float
        Strength (relative, e.g. 0.4 = +-40 %) and direction (rad) of the light gradient (:func:`light_field`).
    jpeg_quality : int
        0 = no compression, else the JPEG quality (1-100) the image is compressed with last.

    Returns
    -------
    ndarray, shape (camera.height, camera.width), uint8
    """
    rng = np.random.default_rng(rng)
    canvas, maps = _lens_canvas(camera)
    W, Hh = canvas.width, canvas.height
    img = np.full((Hh, W), background, np.float32)
    img += table_texture(texture, Hh, W, int(texture_seed))
    for shape in shapes:
        px, depth = canvas.project(np.asarray(shape.vertices, float))
        if np.any(depth <= 0):
            continue
        if shape.pattern is None:
            cv2.fillPoly(img, [np.round(px * 16).astype(np.int32)], float(shape.grey), lineType=cv2.LINE_8,
                         shift=4)
        else:
            _fill_pattern(img, canvas, shape, px)
    for tag in tags:
        tex, modules = _tag_texture(tag.payload, generator, int(quiet_zone))
        n = tex.shape[0]
        # the printed size spans the code's modules; the quiet zone is outside it
        corners3 = tag.corners(margin=(n // 8) / float(modules) - 1.0)
        px, depth = canvas.project(corners3)
        if np.any(depth <= 0):
            continue
        x0, y0 = np.maximum(np.floor(px.min(axis=0)).astype(int) - 2, 0)
        x1, y1 = np.minimum(np.ceil(px.max(axis=0)).astype(int) + 3, [W, Hh])
        if x1 <= x0 or y1 <= y0:
            continue  # outside the image
        # texel centres sit at integer coordinates: the texture's outer edges are at -0.5 and n - 0.5.
        # The tag is warped into its bounding box at SUPERSAMPLE x the resolution, then area-averaged: every
        # pixel gets its true coverage (a bilinear warp that minifies the texture would alias the sticker's
        # edges by up to half a pixel, a bias of millimetres in the pose)
        ss = SUPERSAMPLE
        src = np.float32([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]])
        dst = ss * (px - [x0, y0] + 0.5) - 0.5
        H = cv2.getPerspectiveTransform(src, dst.astype(np.float32))
        size = (int(x1 - x0) * ss, int(y1 - y0) * ss)
        warped = cv2.warpPerspective(tex, H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                     borderValue=0)
        mask = cv2.warpPerspective(np.ones_like(tex), H, size, flags=cv2.INTER_LINEAR)
        small = (int(x1 - x0), int(y1 - y0))
        warped = cv2.resize(warped, small, interpolation=cv2.INTER_AREA)
        mask = cv2.resize(mask, small, interpolation=cv2.INTER_AREA)
        roi = img[y0:y1, x0:x1]
        roi *= 1 - mask
        roi += warped  # warped is already weighted by coverage (black border)
    if light_gradient:
        img *= light_field(Hh, W, float(light_gradient), float(light_angle))
    if maps is not None:
        img = cv2.remap(img, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if noise > 0:
        img = img + rng.normal(0, noise, img.shape).astype(np.float32)
    out = np.clip(img, 0, 255).astype(np.uint8)
    return jpeg(out, jpeg_quality) if jpeg_quality else out
