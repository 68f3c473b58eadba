"""QR-tag perception of the feeding scene, ROS-free: tag rendering for the simulator, detection with region-of-
interest tracking, pose by solvePnP, and the table-frame context.

The simulated scene (``feeding_camera``, ``feeding_tags``, ``feeding_shapes``, ``render_feeding_scene``): a tag
flat at each plate centre, one upright on the head's forehead ``SIM_HEAD_TAG_ABOVE_MOUTH`` above the mouth, the
camera above and behind the robot base. Rendering samples every tag's area (no aliased edges), so the sticker
corners the detector finds are the projected ones to ~0.05 px.

Detection (``TagDetector``): the white stickers are found by their edges (``sticker_candidates``), refined to
sub-pixel lines (``refine_outline``), and identified by sampling their 21 x 21 modules against the known payloads'
patterns (``sample_modules``, ``code_modules``), with OpenCV's QR decoders for codes that match none; then
tracked frame to frame by their edges. At the simulated camera's 2.5-3.5 px per module, OpenCV's multi-code
decoder alone reads all three codes in almost no frame.

Frames: the *table* frame has its origin at the robot base, z up, the table top at ``table_z``. A camera pose
``T_table_cam`` (4 x 4) maps camera coordinates (OpenCV convention: x right, y down, z forward) to the table
frame. A tag's pose is that of its centre, x/y along its sides, z out of its printed face. The payloads that
count are ``soup_plate``, ``apple_plate`` and ``head``; any other payload is reported as unknown.

Context layout (the feeding context, paper Sec. V-B): [soup_x, soup_y, apple_x, apple_y, head_x, head_y, choice]
with choice 1 = soup, 2 = apple.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Sequence

import cv2
import numpy as np

from ..errors import DrgmmInputError

TAGS = ("soup_plate", "apple_plate", "head")
CONTEXT_NAMES = ("soup_x", "soup_y", "apple_x", "apple_y", "head_x", "head_y", "choice")
FOODS = {"soup": 1.0, "apple": 2.0}


@dataclass
class Camera:
    """Pinhole camera: intrinsics K (3 x 3), distortion (OpenCV order), image size and pose in the table frame."""

    K: np.ndarray
    width: int
    height: int
    T_table_cam: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))

    @classmethod
    def looking_at(cls, eye: np.ndarray, target: np.ndarray, width: int = 1280, height: int = 720,
                   fov_x_deg: float = 70.0) -> "Camera":
        """A camera at ``eye`` (table frame) looking at ``target``, horizontal field of view ``fov_x_deg``."""
        eye, target = np.asarray(eye, float), np.asarray(target, float)
        z = target - eye
        z /= np.linalg.norm(z)
        up = np.array([0.0, 0.0, 1.0])
        x = np.cross(z, up)
        if np.linalg.norm(x) < 1e-9:
            x = np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, y, z])
        T[:3, 3] = eye
        f = 0.5 * width / np.tan(np.deg2rad(fov_x_deg) / 2)
        K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])
        return cls(K, width, height, T)

    def project(self, pts_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) of table-frame points (N, 3) and their depth (N,)."""
        T_cam_table = np.linalg.inv(self.T_table_cam)
        pc = pts_table @ T_cam_table[:3, :3].T + T_cam_table[:3, 3]
        px, _ = cv2.projectPoints(pc.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.dist)
        return px.reshape(-1, 2), pc[:, 2]


@dataclass
class TagPlacement:
    """A tag in the scene: payload, centre (table frame), rotation (3 x 3, columns = tag x, y, z axes), side (m)."""

    payload: str
    centre: np.ndarray
    R: np.ndarray
    size: float

    def corners(self, margin: float = 0.0) -> np.ndarray:
        """Corners (4, 3) of the tag (TL, TR, BR, BL in the tag image), ``margin`` = extra side fraction."""
        h = 0.5 * self.size * (1 + margin)
        local = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
        return self.centre + local @ self.R.T


def flat_tag(payload: str, xy: np.ndarray, z: float, size: float, yaw: float = 0.0) -> TagPlacement:
    """A tag lying face-up on the table (or a plate rim) at height z."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return TagPlacement(payload, np.array([xy[0], xy[1], z], float), R, size)


def facing_tag(payload: str, centre: np.ndarray, facing: np.ndarray, size: float) -> TagPlacement:
    """A vertical tag at ``centre`` whose face points along the horizontal direction ``facing``."""
    zc = np.asarray(facing, float).copy()
    zc[2] = 0.0
    zc /= np.linalg.norm(zc)
    y = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, zc)
    return TagPlacement(payload, np.asarray(centre, float), np.column_stack([x, y, zc]), size)


def tag_image(payload: str, pixels_per_module: int = 8) -> np.ndarray:
    """The QR code of ``payload`` (with its quiet zone), uint8 grey, nearest-neighbour upscaled."""
    enc = cv2.QRCodeEncoder.create() if hasattr(cv2.QRCodeEncoder, "create") else cv2.QRCodeEncoder()
    img = enc.encode(payload)
    return cv2.resize(img, None, fx=pixels_per_module, fy=pixels_per_module, interpolation=cv2.INTER_NEAREST)


@lru_cache(maxsize=4)
def _table_texture(height: int, width: int) -> np.ndarray:
    """A faint table texture (float32, zero mean) so the detector sees a realistic background."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    tex = 10.0 * np.sin(xx / 37.0) * np.cos(yy / 53.0)
    tex.setflags(write=False)
    return tex


SUPERSAMPLE = 4  # sub-pixels per pixel side when a tag is rendered


@dataclass
class Shape:
    """A flat filled polygon of the scene drawn under the tags: vertices (N, 3) in the table frame, grey level."""

    vertices: np.ndarray
    grey: float


def render(camera: Camera, tags: list[TagPlacement], rng: np.random.Generator | None = None,
           noise: float = 2.0, blur: float = 0.6, background: int = 150,
           shapes: Sequence[Shape] = ()) -> np.ndarray:
    """A grey image (H, W) of the table with the tags, projective warping, blur and sensor noise.

    ``shapes`` (plates, the head and its stand...) are drawn in order on the table before the tags; a shape or a
    tag with a vertex behind the camera is skipped. Each tag is warped into its own bounding box only.
    """
    rng = np.random.default_rng(rng)
    W, Hh = camera.width, camera.height
    img = np.full((Hh, W), background, np.float32)
    img += _table_texture(Hh, W)
    for shape in shapes:
        px, depth = camera.project(np.asarray(shape.vertices, float))
        if np.any(depth <= 0):
            continue
        cv2.fillPoly(img, [np.round(px * 16).astype(np.int32)], float(shape.grey), lineType=cv2.LINE_8, shift=4)
    for tag in tags:
        tex = tag_image(tag.payload).astype(np.float32)
        n = tex.shape[0]
        modules = n // 8  # pixels_per_module = 8; 21 code modules + the quiet zone
        corners3 = tag.corners(margin=modules / 21.0 - 1.0)  # the printed size spans the 21 code modules
        px, depth = camera.project(corners3)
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
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if noise > 0:
        img = img + rng.normal(0, noise, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


# ------------------------------------------------------------------ the simulated feeding scene
#: default simulated camera: above and behind the robot base, looking down at the workspace (table frame, m)
SIM_CAMERA_EYE = (0.0, 0.0, 1.1)
SIM_CAMERA_TARGET = (0.60, 0.0, 0.10)
SIM_CAMERA_FOV_X = 70.0
SIM_TAG_SIZE = 0.08  # printed code side (m); the sticker is 25/21 of it
SIM_PLATE_HEIGHT = 0.015  # the plate tags lie on the plates, this high above the table
SIM_HEAD_TAG_ABOVE_MOUTH = 0.10  # the head tag is on the forehead, this far above the mouth
SIM_PLATE_RADIUS = {"soup_plate": 0.10, "apple_plate": 0.09}


def feeding_camera(eye=SIM_CAMERA_EYE, target=SIM_CAMERA_TARGET, width: int = 1280, height: int = 720,
                   fov_x_deg: float = SIM_CAMERA_FOV_X) -> Camera:
    """The simulated camera of the feeding scene (its pose is the perception node's default extrinsics)."""
    return Camera.looking_at(np.asarray(eye, float), np.asarray(target, float), width, height, fov_x_deg)


def feeding_tags(scene, tag_size: float = SIM_TAG_SIZE, plate_height: float = SIM_PLATE_HEIGHT,
                 head_tag_above_mouth: float = SIM_HEAD_TAG_ABOVE_MOUTH,
                 yaws: Sequence[float] = (0.0, 0.0)) -> list[TagPlacement]:
    """The three tags of a feeding scene (``drgmm_core.experiments.feeding.Scene``, duck-typed: ``soup_xy``, ``apple_xy``,
    ``table_z``, ``mouth``, ``face_normal``): one flat at each plate centre (rotated by ``yaws``), one vertical on
    the forehead, facing the robot, ``head_tag_above_mouth`` above the mouth (the perception node's
    ``head_offset`` is then (0, -head_tag_above_mouth, 0) in the tag frame: tag y points up)."""
    z = scene.table_z + plate_height
    return [flat_tag("soup_plate", np.asarray(scene.soup_xy, float), z, tag_size, yaws[0]),
            flat_tag("apple_plate", np.asarray(scene.apple_xy, float), z, tag_size, yaws[1]),
            facing_tag("head", scene.mouth + np.array([0.0, 0.0, head_tag_above_mouth]), scene.face_normal,
                       tag_size)]


def feeding_shapes(scene, plate_height: float = SIM_PLATE_HEIGHT,
                   head_tag_above_mouth: float = SIM_HEAD_TAG_ABOVE_MOUTH) -> list[Shape]:
    """Plates (rim and well), the head's stand and the head (an upright ellipse facing the robot)."""
    shapes: list[Shape] = []
    a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    for payload, xy in (("soup_plate", scene.soup_xy), ("apple_plate", scene.apple_xy)):
        c = np.array([xy[0], xy[1], scene.table_z + plate_height])
        r = SIM_PLATE_RADIUS[payload]
        shapes.append(Shape(c + r * ring, 200.0))
        shapes.append(Shape(c + 0.75 * r * ring, 185.0))
    n = scene.face_normal
    side = np.cross([0.0, 0.0, 1.0], n)
    up = np.array([0.0, 0.0, 1.0])
    mouth = scene.mouth
    # the stand: a post 6 cm wide behind the face, from the table to just under the head
    post = mouth - 0.05 * n
    bottom, top = scene.table_z - mouth[2], -0.06
    shapes.append(Shape(np.array([post + 0.03 * side + bottom * up, post - 0.03 * side + bottom * up,
                                  post - 0.03 * side + top * up, post + 0.03 * side + top * up]), 90.0))
    # the head: an upright ellipse (17 cm x 26 cm) in the plane of the face, around mouth and forehead
    centre = mouth + 0.5 * head_tag_above_mouth * up + 0.005 * n
    shapes.append(Shape(centre + 0.085 * np.cos(a)[:, None] * side + 0.13 * np.sin(a)[:, None] * up, 120.0))
    return shapes


def render_feeding_scene(camera: Camera, scene, rng: np.random.Generator | None = None, noise: float = 2.0,
                         blur: float = 0.6, tag_size: float = SIM_TAG_SIZE, plate_height: float = SIM_PLATE_HEIGHT,
                         head_tag_above_mouth: float = SIM_HEAD_TAG_ABOVE_MOUTH,
                         yaws: Sequence[float] = (0.0, 0.0), extra_tags: Sequence[TagPlacement] = ()) -> np.ndarray:
    """A camera frame of a feeding scene: table, plates, head and stand, the three tags (and ``extra_tags``)."""
    tags = feeding_tags(scene, tag_size, plate_height, head_tag_above_mouth, yaws) + list(extra_tags)
    return render(camera, tags, rng, noise=noise, blur=blur, background=135,
                  shapes=feeding_shapes(scene, plate_height, head_tag_above_mouth))


@dataclass
class Detection:
    payload: str
    corners: np.ndarray  # (4, 2) pixels of the sticker outline (TL, TR, BR, BL of the code)
    T_cam_tag: np.ndarray  # 4 x 4
    T_table_tag: np.ndarray  # 4 x 4
    reprojection_error: float
    decoded: bool  # True when the payload was decoded in this frame, False when tracked by its edges


class TagDetector:
    """Finds the feeding scene's QR tags: decode once, then track.

    Tracking: a tag seen in the previous frame is re-found by its sticker edges around the last outline
    (``refine_outline``, < 1 ms) and verified by its modules against those seen when it was decoded, without
    decoding. Decoding runs on a region of interest around a lost tag's last outline, then on the full frame when
    that fails (``_decode``: the white stickers found by their edges, rectified and identified; OpenCV's QR
    detectors as a fallback on the first frame, every ``full_search_every`` frames and in the regions of
    interest), and on the full frame every ``full_search_every`` frames to catch tags that moved far or were
    swapped (0: never).

    tag_size : printed side of each code without its quiet zone (m), one value or a dict per payload.
    max_reprojection_error : a pose whose corners reproject worse than this (px) is rejected (not a flat square).
    """

    def __init__(self, tag_size: float | dict[str, float] = 0.1, roi_margin: float = 0.6,
                 full_search_every: int = 30, max_reprojection_error: float = 2.0) -> None:
        self.tag_size = tag_size
        self.roi_margin = float(roi_margin)
        self.full_search_every = int(full_search_every)
        self.max_reprojection_error = float(max_reprojection_error)
        self._detectors = [cv2.QRCodeDetectorAruco(), cv2.QRCodeDetector()] if hasattr(
            cv2, "QRCodeDetectorAruco") else [cv2.QRCodeDetector()]
        self._patch_detectors = [cv2.QRCodeDetector()] + self._detectors[:1]
        self._templates = {t: code_modules(t) for t in TAGS}
        self._last: dict[str, np.ndarray] = {}  # payload -> sticker outline (4, 2)
        self._bits: dict[str, np.ndarray] = {}  # payload -> modules (21, 21) seen when it was last decoded
        self._frames = 0
        self.unknown_payloads: set[str] = set()
        self.stats = {"tracked": 0, "roi_decodes": 0, "full_decodes": 0}

    def reset(self) -> None:
        """Forget the tracked tags (the next frame is searched in full, with every decoder)."""
        self._last.clear()
        self._bits.clear()
        self._frames = 0

    def detect(self, image: np.ndarray, camera: Camera) -> dict[str, Detection]:
        """Detections of the known tags in a grey or BGR image (H, W[, 3])."""
        img = _to_grey(image)
        self._frames += 1
        outlines: dict[str, tuple[np.ndarray, bool]] = {}
        periodic = self._frames == 1 or (self.full_search_every > 0 and self._frames % self.full_search_every == 0)
        if periodic:
            self.stats["full_decodes"] += 1
            for text, outline in self._decode(img, thorough=True).items():
                self._accept(img, text, outline, outlines)
        for payload, last in self._last.items():
            if payload in outlines:
                continue
            tracked = refine_outline(img, last)
            if tracked is not None and self._verify(img, payload, tracked) and not _overlaps(tracked, outlines):
                outlines[payload] = (tracked, False)
                self.stats["tracked"] += 1
        for payload in [t for t in TAGS if t not in outlines and t in self._last]:
            x0, y0, x1, y1 = self._roi(self._last[payload], img.shape)
            self.stats["roi_decodes"] += 1
            for text, outline in self._decode(img[y0:y1, x0:x1], (x0, y0), thorough=True).items():
                self._accept(img, text, outline, outlines)
        if not periodic and any(t not in outlines for t in TAGS):
            self.stats["full_decodes"] += 1
            for text, outline in self._decode(img).items():
                self._accept(img, text, outline, outlines)
        dets: dict[str, Detection] = {}
        self._last = {}
        for payload, (outline, decoded) in outlines.items():
            d = self._pose(payload, outline, camera, decoded)
            if d is not None and d.reprojection_error <= self.max_reprojection_error:
                dets[payload] = d
                self._last[payload] = outline
        return dets

    def _verify(self, img: np.ndarray, payload: str, outline: np.ndarray) -> bool:
        """The tracked outline still shows the modules seen when the tag was decoded (not another tag)."""
        ref = self._bits.get(payload)
        bits = sample_modules(img, outline)
        return ref is not None and bits is not None and int(np.sum(bits != ref)) <= MAX_MODULE_ERRORS

    def size_of(self, payload: str) -> float:
        return float(self.tag_size[payload] if isinstance(self.tag_size, dict) else self.tag_size)

    def _decode(self, img: np.ndarray, offset: tuple[int, int] = (0, 0),
                thorough: bool = False) -> dict[str, np.ndarray]:
        """payload -> sub-pixel sticker outline (4, 2) in full-image pixels, TL, TR, BR, BL of the code (``img``
        is a crop at ``offset``).

        First the bright quadrilaterals (the white stickers) are refined to sub-pixel edges and identified one
        by one (about 10 ms for a whole frame); when that leaves one of the known tags unfound and ``thorough``
        is set, OpenCV's QR detectors run on the whole region (50-100 ms on a full frame), and a code they locate
        but cannot read (small, oblique) is identified from its sticker edges.
        """
        out: dict[str, np.ndarray] = {}
        for quad in sticker_candidates(img):
            r = self._decode_sticker(img, quad)
            if r is not None:
                out.setdefault(*r)
        if thorough and not all(t in out for t in TAGS):
            for det in self._detectors:
                try:
                    ok, texts, pts, _ = det.detectAndDecodeMulti(img)
                except cv2.error:
                    continue
                if not ok or pts is None:
                    continue
                for text, p in zip(texts, pts):
                    try:
                        outline = code_to_outline(np.asarray(p, float).reshape(4, 2))
                    except cv2.error:  # degenerate corners
                        continue
                    if not text:
                        r = self._decode_sticker(img, outline)
                        if r is None:
                            continue
                        text, outline = r
                    else:
                        outline = polish_outline(img, outline)
                        if outline is None:
                            continue
                    out.setdefault(text, outline)
                if all(t in out for t in TAGS):
                    break
        return {k: v + np.array(offset, float) for k, v in out.items()}

    def _decode_sticker(self, img: np.ndarray, guess: np.ndarray) -> tuple[str, np.ndarray] | None:
        """Identify a sticker from a rough outline (4, 2; any corner first, clockwise in the image): (payload,
        sub-pixel outline in the code's own TL, TR, BR, BL order), or None when it is not a readable code.

        The outline is refined to the sticker's edges, the 21 x 21 modules are sampled through that homography
        and compared, in the 4 rotations, with the module patterns of the known payloads (as this library encodes
        them): a match within ``MAX_MODULE_ERRORS`` identifies the tag and its orientation, and is robust where a
        decoder's own localisation of a small, oblique code is not. A code that matches none (an unknown payload,
        or a known one printed by another encoder) is rectified and read by OpenCV's decoders.
        """
        outline = polish_outline(img, guess)
        if outline is None:
            return None  # no sticker edges there
        best: tuple[int, str, int] | None = None
        finder_ok = False
        for k in range(4):
            grid = sample_modules(img, np.roll(outline, -k, axis=0))
            if grid is None:
                return None
            finder_ok |= int(np.sum(grid[_FINDER_MASK] != _FINDER_BITS[_FINDER_MASK])) <= 12
            for payload, bits in self._templates.items():
                err = int(np.sum(grid != bits))
                if best is None or err < best[0]:
                    best = (err, payload, k)
        if best is not None and best[0] <= MAX_MODULE_ERRORS:
            return best[1], np.roll(outline, -best[2], axis=0)
        if not finder_ok:
            return None  # no QR finder patterns: a bright quadrilateral, not a code
        return self._read_sticker(img, outline)

    def _read_sticker(self, img: np.ndarray, outline: np.ndarray) -> tuple[str, np.ndarray] | None:
        """Rectify a sticker (white margin added) and read it with OpenCV's decoders, at a few scales."""
        for ppm in (6, 4, 8):
            m, s = 2 * ppm, 25 * ppm
            dst = np.float32([[m, m], [m + s, m], [m + s, m + s], [m, m + s]]) - 0.5
            try:
                H = cv2.getPerspectiveTransform(outline.astype(np.float32), dst)
                patch = cv2.warpPerspective(img, H, (s + 2 * m, s + 2 * m), flags=cv2.INTER_LINEAR,
                                            borderMode=cv2.BORDER_REPLICATE)
            except cv2.error:
                return None
            patch[:m], patch[-m:], patch[:, :m], patch[:, -m:] = 255, 255, 255, 255
            for det in self._patch_detectors:
                try:
                    text, pts, _ = det.detectAndDecode(patch)
                except cv2.error:
                    continue
                if text and pts is not None:
                    code = cv2.perspectiveTransform(np.asarray(pts, np.float32).reshape(-1, 1, 2), np.linalg.inv(H))
                    rough = code_to_outline(code.reshape(4, 2))
                    # the code's orientation: the rotation of the outline closest to the decoder's corners
                    k = min(range(4), key=lambda k: float(np.sum((np.roll(outline, -k, axis=0) - rough) ** 2)))
                    return text, np.roll(outline, -k, axis=0)
        return None

    def _accept(self, img: np.ndarray, text: str, outline: np.ndarray,
                outlines: dict[str, tuple[np.ndarray, bool]]) -> None:
        """Take a decoded sticker (its sub-pixel outline from ``_decode``) unless its payload is unknown or
        already found, or another payload's sticker is there."""
        if text not in TAGS:
            self.unknown_payloads.add(text)
            return
        if text in outlines or _overlaps(outline, outlines):
            return
        bits = sample_modules(img, outline)
        if bits is None:
            return
        outlines[text] = (outline, True)
        self._bits[text] = bits

    def _roi(self, corners: np.ndarray, shape: tuple[int, ...]) -> tuple[int, int, int, int]:
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        grow = self.roi_margin * (hi - lo) + 8
        x0, y0 = np.maximum(lo - grow, 0).astype(int)
        x1, y1 = np.minimum(hi + grow, [shape[1], shape[0]]).astype(int)
        return x0, y0, x1, y1

    def _pose(self, payload: str, outline: np.ndarray, camera: Camera, decoded: bool) -> Detection | None:
        h = 0.5 * self.size_of(payload) * QUIET_RATIO
        obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], float)
        ok, rvec, tvec = cv2.solvePnP(obj, outline.astype(np.float64), camera.K, camera.dist,
                                      flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if not ok:
            return None
        proj, _ = cv2.projectPoints(obj, rvec, tvec, camera.K, camera.dist)
        err = float(np.sqrt(np.mean(np.sum((proj.reshape(4, 2) - outline) ** 2, axis=1))))
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec.reshape(3)
        return Detection(payload, outline, T, camera.T_table_cam @ T, err, decoded)


QUIET_RATIO = 25.0 / 21.0  # sticker side (code + 2-module quiet zone each side) over the printed code side


def code_to_outline(code_corners: np.ndarray) -> np.ndarray:
    """The sticker outline (4, 2): the code's corners (TL, TR, BR, BL) pushed 2 modules out by the homography."""
    src = np.float32([[0, 0], [21, 0], [21, 21], [0, 21]])
    H = cv2.getPerspectiveTransform(src, np.asarray(code_corners, np.float32))
    out_sq = np.float32([[-2, -2], [23, -2], [23, 23], [-2, 23]]).reshape(-1, 1, 2)
    return cv2.perspectiveTransform(out_sq, H).reshape(4, 2).astype(float)


def refine_outline(img: np.ndarray, outline: np.ndarray, n_samples: int = 24,
                   half_width: float = 3.0, max_drift: float = 3.0, outermost: bool = False) -> np.ndarray | None:
    """Sub-pixel corners (4, 2) of a white sticker from its four outer edges, starting from an outline guess.

    Along each side, the intensity profile across the edge is sampled at ``n_samples`` points; the edge is the
    centroid of the outward gradient near its peak; a total-least-squares line through the edge points of each
    side, refitted without the points more than 2.5 robust deviations (at least 0.75 px) off it; adjacent lines
    intersect at the corners. None when an edge is weak or the result drifts > ``max_drift`` px from the guess
    (the tag is not there any more).

    The peak is the strongest outward gradient in the window (``half_width`` px each side), or with
    ``outermost`` the outermost peak of at least 30 % of the strongest: for a wide search from a rough guess,
    whose window reaches the code's own white -> black module edges inside the sticker, which can be stronger
    than the sticker's edge on a light background.
    """
    outer = np.asarray(outline, float)
    if outer.shape != (4, 2) or not np.all(np.isfinite(outer)):
        return None
    centre = outer.mean(axis=0)
    # only the outline's neighbourhood is converted to float (a whole 1280 x 720 frame would cost ~1 ms)
    x0, y0 = np.clip(np.floor(outer.min(axis=0) - half_width - 2), 0, None).astype(int)
    x1, y1 = np.ceil(outer.max(axis=0) + half_width + 3).astype(int)
    f = img[y0:y1, x0:x1].astype(np.float32)
    if f.size == 0:
        return None
    origin = np.array([x0, y0], float)
    lines = []
    for i in range(4):
        a, b = outer[i], outer[(i + 1) % 4]
        if np.linalg.norm(b - a) < 2.0:
            return None  # degenerate side
        t = np.linspace(0.15, 0.85, n_samples)
        p = a[None] + t[:, None] * (b - a)[None]
        tang = (b - a) / np.linalg.norm(b - a)
        nrm = np.array([tang[1], -tang[0]])
        if np.dot(nrm, p.mean(axis=0) - centre) < 0:
            nrm = -nrm  # outward
        offs = np.arange(-half_width, half_width + 0.5, 0.5)
        q = p[:, None, :] + offs[None, :, None] * nrm[None, None, :]
        q = q - origin
        prof = cv2.remap(f, q[..., 0].astype(np.float32), q[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
        g = -np.diff(prof, axis=1)  # white inside -> darker outside: positive gradient outward
        if outermost:
            strong = np.maximum(8.0, 0.3 * g.max(axis=1, keepdims=True))
            peak = (g[:, 1:-1] >= g[:, :-2]) & (g[:, 1:-1] > g[:, 2:]) & (g[:, 1:-1] > strong)
            ok = peak.any(axis=1)
            j = np.where(ok, g.shape[1] - 2 - np.argmax(peak[:, ::-1], axis=1), 0)
        else:
            j = np.argmax(g, axis=1)
            ok = (j > 0) & (j < g.shape[1] - 1) & (g[np.arange(len(j)), j] > 8.0)
        if ok.sum() < n_samples // 2:
            return None
        # edge = centroid of the positive gradient within 1.5 px of its peak (unbiased for the linear ramps of
        # a rendered or blurred edge, where a parabola through the peak is not)
        gg = np.clip(g[ok], 0.0, None)
        centres = offs[:-1] + 0.25  # diff k sits between samples k and k+1
        near = np.abs(centres[None, :] - centres[j[ok]][:, None]) <= 1.5
        w = gg * near
        pos = (w @ centres) / w.sum(axis=1)
        pts = p[ok] + pos[:, None] * nrm[None]
        m, d = _fit_line(pts)
        r = np.abs((pts - m) @ np.array([d[1], -d[0]]))
        keep = r <= max(0.75, 2.5 * 1.4826 * float(np.median(r)))
        if keep.sum() >= n_samples // 2 and not keep.all():
            m, d = _fit_line(pts[keep])
        lines.append((m, d))
    corners = []
    for i in range(4):  # corner i is where side i-1 meets side i
        (m1, d1), (m2, d2) = lines[i - 1], lines[i]
        A = np.column_stack([d1, -d2])
        if abs(np.linalg.det(A)) < 1e-9:
            return None
        t = np.linalg.solve(A, m2 - m1)
        corners.append(m1 + t[0] * d1)
    corners = np.array(corners)
    if not np.all(np.isfinite(corners)) or np.max(np.linalg.norm(corners - outer, axis=1)) > max_drift:
        # refinement drifted: do not trust it
        return None
    return corners


MAX_MODULE_ERRORS = 30  # of 441 modules; the three known payloads differ in >= 72 (finder, timing, format are common)


def code_modules(payload: str) -> np.ndarray:
    """The 21 x 21 module pattern (True = black) of ``payload`` as ``tag_image`` prints it (version-1 codes)."""
    img = tag_image(payload, 1)
    if img.shape[0] != 25:
        raise DrgmmInputError(f"payload {payload!r} does not fit a 21 x 21 (version 1) QR code")
    return img[2:23, 2:23] < 128


def _finder_pattern() -> tuple[np.ndarray, np.ndarray]:
    """Mask and bits (21 x 21) of the three finder patterns with their separators, common to every code."""
    mask = np.zeros((21, 21), bool)
    bits = np.zeros((21, 21), bool)
    f = np.ones((7, 7), bool)
    f[1:6, 1:6] = False
    f[2:5, 2:5] = True
    for r, c in ((0, 0), (0, 14), (14, 0)):
        bits[r:r + 7, c:c + 7] = f
    mask[:8, :8] = mask[:8, 13:] = mask[13:, :8] = True
    return mask, bits


_FINDER_MASK, _FINDER_BITS = _finder_pattern()


def sample_modules(img: np.ndarray, outline: np.ndarray) -> np.ndarray | None:
    """The 21 x 21 modules (True = dark) of a sticker (outline (4, 2), TL, TR, BR, BL of the code): grey values
    at the module centres through the sticker's homography, split at the midpoint of their 5th and 95th
    percentiles; None when there is no contrast (< 40 grey levels) or the outline is degenerate."""
    src = np.float32([[-2, -2], [23, -2], [23, 23], [-2, 23]])
    try:
        H = cv2.getPerspectiveTransform(src, np.asarray(outline, np.float32))
    except cv2.error:
        return None
    c = np.arange(21, dtype=np.float32) + 0.5
    grid = np.stack(np.meshgrid(c, c), axis=-1).reshape(-1, 1, 2)
    px = cv2.perspectiveTransform(grid, H).reshape(21, 21, 2)
    if not np.all(np.isfinite(px)):
        return None
    vals = cv2.remap(img, px[..., 0], px[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    lo, hi = np.percentile(vals, [5, 95])
    if hi - lo < 40:
        return None
    return vals < 0.5 * (lo + hi)


def _overlaps(outline: np.ndarray, others: dict[str, tuple[np.ndarray, bool]]) -> bool:
    """The outline's centre lies within half a side of another accepted outline's centre (one sticker, two
    payloads: a stale track of a tag that was replaced)."""
    c = outline.mean(axis=0)
    for o, _ in others.values():
        side = np.mean(np.linalg.norm(o - np.roll(o, 1, axis=0), axis=1))
        if np.linalg.norm(o.mean(axis=0) - c) < 0.5 * side:
            return True
    return False


def _fit_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total least squares: a point of the line and its unit direction."""
    m = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - m)
    return m, vt[0]


def polish_outline(img: np.ndarray, guess: np.ndarray) -> np.ndarray | None:
    """Sticker outline from a rough guess (a decoder's corners, a few px off): a wide edge search (6 px), then
    the fine one (3 px) from its result."""
    coarse = refine_outline(img, guess, half_width=6.0, max_drift=8.0, outermost=True)
    if coarse is None:
        return None
    fine = refine_outline(img, coarse)
    return coarse if fine is None else fine


def sticker_candidates(img: np.ndarray, min_side: float = 12.0, max_candidates: int = 12) -> list[np.ndarray]:
    """Bright convex quadrilaterals (4, 2) of a grey image, largest first: where the white stickers may be.

    A pixel is bright when it is above the midpoint of its neighbourhood's (41 x 41) mean and maximum and that
    neighbourhood has contrast (max - mean > 20): a white sticker on a light plate stays apart from the plate.
    Then a 3 x 3 opening (noise bridges), the outer boundaries of the components (also those inside another
    one's hole), the convex hull simplified to 4 vertices, kept when the component fills that quadrilateral."""
    mean = cv2.blur(img, (41, 41)).astype(np.int16)
    top = cv2.dilate(img, np.ones((41, 41), np.uint8)).astype(np.int16)
    bw = ((img > (mean + top) // 2) & (top - mean > 20)).astype(np.uint8) * 255
    bw = cv2.morphologyEx(bw, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    contours, hierarchy = cv2.findContours(bw, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    found = []
    for c, h in zip(contours, hierarchy[0] if hierarchy is not None else []):
        if h[3] >= 0:
            continue  # a hole
        area = cv2.contourArea(c)
        if area < min_side * min_side:
            continue
        hull = cv2.convexHull(c)
        quad = cv2.approxPolyDP(hull, 0.04 * cv2.arcLength(hull, True), True)
        if len(quad) != 4:
            continue
        qa = cv2.contourArea(quad)
        if qa <= 0 or area < 0.8 * qa:
            continue
        q = quad.reshape(4, 2).astype(float)
        if np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1]) < 0:
            q = q[::-1]  # clockwise in the image (y down), as the rectification expects
        found.append((area, q))
    found.sort(key=lambda t: -t[0])
    return [q for _, q in found[:max_candidates]]


def _to_grey(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.size == 0 or img.ndim not in (2, 3):
        raise DrgmmInputError(f"expected a non-empty (H, W) or (H, W, C) image, got shape {img.shape}")
    if img.ndim == 3:
        if img.shape[2] == 1:
            return img[:, :, 0]
        return cv2.cvtColor(img[:, :, :3], cv2.COLOR_BGR2GRAY)
    return img


def context_from_detections(dets: dict[str, Detection], food: str,
                            head_offset: np.ndarray | None = None) -> np.ndarray | None:
    """The 7-value feeding context, or None when a tag is missing. ``head_offset``: mouth position relative to
    the head tag, in the tag frame (default: the tag marks the mouth)."""
    if food not in FOODS:
        raise DrgmmInputError(f"food must be one of {sorted(FOODS)}, got {food!r}")
    if not all(t in dets for t in TAGS):
        return None
    head = dets["head"].T_table_tag
    mouth = head[:3, 3] + (head[:3, :3] @ head_offset if head_offset is not None else 0.0)
    soup, apple = dets["soup_plate"].T_table_tag[:3, 3], dets["apple_plate"].T_table_tag[:3, 3]
    return np.array([soup[0], soup[1], apple[0], apple[1], mouth[0], mouth[1], FOODS[food]])
