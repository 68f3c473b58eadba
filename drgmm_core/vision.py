"""QR-tag perception of the feeding scene, ROS-free: tag rendering for the simulator, detection with region-of-
interest tracking, pose by solvePnP, and the table-frame context.

Frames: the *table* frame has its origin at the robot base, z up, the table top at ``table_z``. A camera pose
``T_table_cam`` (4 x 4) maps camera coordinates (OpenCV convention: x right, y down, z forward) to the table
frame. A tag's pose is that of its centre, x/y along its sides, z out of its printed face. The payloads that
count are ``soup_plate``, ``apple_plate`` and ``head``; any other payload is reported as unknown.

Context layout (the feeding context, paper Sec. V-B): [soup_x, soup_y, apple_x, apple_y, head_x, head_y, choice]
with choice 1 = soup, 2 = apple.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .errors import DrgmmInputError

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


def render(camera: Camera, tags: list[TagPlacement], rng: np.random.Generator | None = None,
           noise: float = 2.0, blur: float = 0.6, background: int = 150) -> np.ndarray:
    """A grey image (H, W) of the table with the tags, projective warping, blur and sensor noise."""
    rng = np.random.default_rng(rng)
    img = np.full((camera.height, camera.width), background, np.float32)
    # a faint table texture so the detector sees a realistic background
    yy, xx = np.mgrid[0:camera.height, 0:camera.width]
    img += 10.0 * np.sin(xx / 37.0) * np.cos(yy / 53.0)
    for tag in tags:
        tex = tag_image(tag.payload).astype(np.float32)
        n = tex.shape[0]
        modules = n // 8  # pixels_per_module = 8; 21 code modules + the quiet zone
        corners3 = tag.corners(margin=modules / 21.0 - 1.0)  # the printed size spans the 21 code modules
        px, depth = camera.project(corners3)
        if np.any(depth <= 0):
            continue
        # texel centres sit at integer coordinates: the texture's outer edges are at -0.5 and n - 0.5
        src = np.float32([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]])
        H = cv2.getPerspectiveTransform(src, px.astype(np.float32))
        warped = cv2.warpPerspective(tex, H, (camera.width, camera.height), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        mask = cv2.warpPerspective(np.ones_like(tex), H, (camera.width, camera.height), flags=cv2.INTER_LINEAR)
        img = img * (1 - mask) + warped  # warped is already weighted by coverage (black border)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if noise > 0:
        img = img + rng.normal(0, noise, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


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
    (``refine_outline``, < 1 ms), without decoding. Decoding (OpenCV's QR detectors) runs on a region of
    interest around a lost tag's last outline, then on the full frame when that fails, and on the full frame every
    ``full_search_every`` frames to catch tags that moved far or were swapped.

    tag_size : printed side of each code without its quiet zone (m), one value or a dict per payload.
    """

    def __init__(self, tag_size: float | dict[str, float] = 0.1, roi_margin: float = 0.6,
                 full_search_every: int = 30) -> None:
        self.tag_size = tag_size
        self.roi_margin = float(roi_margin)
        self.full_search_every = int(full_search_every)
        self._detectors = [cv2.QRCodeDetectorAruco(), cv2.QRCodeDetector()] if hasattr(
            cv2, "QRCodeDetectorAruco") else [cv2.QRCodeDetector()]
        self._last: dict[str, np.ndarray] = {}  # payload -> sticker outline (4, 2)
        self._frames = 0
        self.unknown_payloads: set[str] = set()
        self.stats = {"tracked": 0, "roi_decodes": 0, "full_decodes": 0}

    def reset(self) -> None:
        self._last.clear()

    def size_of(self, payload: str) -> float:
        return float(self.tag_size[payload] if isinstance(self.tag_size, dict) else self.tag_size)

    def _decode(self, img: np.ndarray, offset: tuple[int, int] = (0, 0)) -> dict[str, np.ndarray]:
        """payload -> code corners (4, 2) in full-image pixels; every detector is tried until one finds codes."""
        out: dict[str, np.ndarray] = {}
        for det in self._detectors:
            try:
                ok, texts, pts, _ = det.detectAndDecodeMulti(img)
            except cv2.error:
                continue
            if ok and pts is not None:
                for text, p in zip(texts, pts):
                    if text and text not in out:
                        out[text] = np.asarray(p, float).reshape(4, 2) + np.array(offset, float)
            if out:
                break
        return out

    def detect(self, image: np.ndarray, camera: Camera) -> dict[str, Detection]:
        """Detections of the known tags in a grey or BGR image (H, W[, 3])."""
        img = _to_grey(image)
        self._frames += 1
        outlines: dict[str, tuple[np.ndarray, bool]] = {}
        periodic = self._frames % self.full_search_every == 0
        if not periodic:
            for payload, last in self._last.items():
                tracked = refine_outline(img, last)
                if tracked is not None:
                    outlines[payload] = (tracked, False)
                    self.stats["tracked"] += 1
        lost = [t for t in TAGS if t not in outlines]
        if lost and not periodic:
            for payload in [t for t in lost if t in self._last]:
                x0, y0, x1, y1 = self._roi(self._last[payload], img.shape)
                self.stats["roi_decodes"] += 1
                for text, code in self._decode(img[y0:y1, x0:x1], (x0, y0)).items():
                    self._accept(img, text, code, outlines)
            lost = [t for t in TAGS if t not in outlines]
        if lost or periodic:
            self.stats["full_decodes"] += 1
            for text, code in self._decode(img).items():
                self._accept(img, text, code, outlines)
        dets: dict[str, Detection] = {}
        self._last = {}
        for payload, (outline, decoded) in outlines.items():
            d = self._pose(payload, outline, camera, decoded)
            if d is not None:
                dets[payload] = d
                self._last[payload] = outline
        return dets

    def _accept(self, img: np.ndarray, text: str, code: np.ndarray,
                outlines: dict[str, tuple[np.ndarray, bool]]) -> None:
        if text not in TAGS:
            self.unknown_payloads.add(text)
            return
        outline = refine_outline(img, code_to_outline(code))
        if outline is not None:
            outlines[text] = (outline, True)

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
                   half_width: float = 3.0) -> np.ndarray | None:
    """Sub-pixel corners (4, 2) of a white sticker from its four outer edges, starting from an outline guess.

    Along each side, the intensity profile across the edge is sampled at ``n_samples`` points; the edge is the
    centroid of the outward gradient near its peak; a total-least-squares line through the edge points of each
    side; adjacent lines intersect at the corners. None when an edge is weak or the result drifts > 3 px from
    the guess (the tag is not there any more).
    """
    outer = np.asarray(outline, float)
    centre = outer.mean(axis=0)
    f = img.astype(np.float32)
    lines = []
    for i in range(4):
        a, b = outer[i], outer[(i + 1) % 4]
        t = np.linspace(0.15, 0.85, n_samples)
        p = a[None] + t[:, None] * (b - a)[None]
        tang = (b - a) / np.linalg.norm(b - a)
        nrm = np.array([tang[1], -tang[0]])
        if np.dot(nrm, p.mean(axis=0) - centre) < 0:
            nrm = -nrm  # outward
        offs = np.arange(-half_width, half_width + 0.5, 0.5)
        q = p[:, None, :] + offs[None, :, None] * nrm[None, None, :]
        prof = cv2.remap(f, q[..., 0].astype(np.float32), q[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
        g = -np.diff(prof, axis=1)  # white inside -> darker outside: positive gradient outward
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
        m = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - m)
        lines.append((m, vt[0]))
    corners = []
    for i in range(4):  # corner i is where side i-1 meets side i
        (m1, d1), (m2, d2) = lines[i - 1], lines[i]
        A = np.column_stack([d1, -d2])
        if abs(np.linalg.det(A)) < 1e-9:
            return None
        t = np.linalg.solve(A, m2 - m1)
        corners.append(m1 + t[0] * d1)
    corners = np.array(corners)
    if np.max(np.linalg.norm(corners - outer, axis=1)) > 3.0:  # refinement drifted: do not trust it
        return None
    return corners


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
