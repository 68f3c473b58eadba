"""The QR-tag detector: standard printed QR codes found, decoded, located to sub-pixel accuracy and posed.

* **Found and identified by the code itself**: zxing-cpp's QR reader (finder patterns, timing and alignment
  patterns, error-corrected decoding) on the frame, or, for tags seen in the last frame, on a region of interest
  around each (tracking). Any standard code is read — versions 1-40, every mask and error-correction level, any
  generator, any quiet zone the reader can see (the QR standard asks for 4 modules; 2 are enough here), on white,
  coloured or patterned plates — and identified by its decoded payload. A payload the detector was not given is
  reported in :attr:`TagDetector.unknown_payloads`, never detected.
* **Sub-pixel corners** (:func:`refine_corners`): the reader's corners (to ~1 px) give the code's module grid; the
  outer edges of the three finder patterns — a black ring with at least two white modules of quiet zone outside,
  whatever the code's data — are located to sub-pixel along their normals, taken to ideal pixels (the camera's
  lens undone: :meth:`~drgmm_core.robot.vision.camera.Camera.undistort`), and fitted with lines: the top and left
  sides through two finder patterns each, the right and bottom sides through one; the four lines intersect at
  the code's corners.
* **Pose**: ``cv2.solvePnP`` (IPPE for a square) of the four corners on the pinhole camera of the ideal pixels; a
  pose whose corners reproject worse than ``max_reprojection_error`` px is rejected.

Frames: the *table* frame is the world frame of the camera's pose (``Camera.T_table_cam``). A tag's pose is that of
its code's centre, x/y along its sides (x to the right of the printed code, y up), z out of its printed face.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from ...errors import DrgmmInputError
from .camera import Camera

#: edge points sampled per module along a finder pattern's side; the first and last 0.6 module are skipped (the
#: corner's blur)
_SAMPLES_PER_MODULE = 3
_EDGE_INSET = 0.6
#: the search window across an edge, in modules: from this far inside (the finder's 1-module black ring) to this far
#: outside (the quiet zone)
_SEARCH_IN, _SEARCH_OUT = 0.6, 1.2
#: the edge is the centroid of the gradient's run around its peak above this fraction of it. Under blur a
#: neighbouring edge of the other sign (the finder ring's inner edge, one module in) cuts the run's inner flank and
#: pulls the edge out (1-D, 4.5 px modules, blur 1.5 px: 0.16 px at 1/3, 0.15 at 0.5, 0.04 at 0.7); 0.7 loses
#: precision on sharp edges (simulated scenes, 10 cm codes, contexts p50 / max: blur 0.6 0.17 / 0.57 mm at 1/3,
#: 0.19 / 0.38 at 0.5, 0.25 / 1.13 at 0.7; blur 1.5 5.1 / 6.5, 4.5 / 5.6, 3.4 / 4.4 mm)
_RUN_FRACTION = 0.5
#: an edge point is kept when its gradient is at least this fraction of the side's median one
_MIN_GRADIENT_FRACTION = 0.35
#: the refined corners may move at most this far (modules) from the reader's
_MAX_CORNER_SHIFT = 1.5
#: a search of the whole frame reads it at these scales in turn until every payload is found (2, 3: codes of 2-3 px
#: per module); a region of interest is read at ROI_UPSCALE
FULL_SEARCH_SCALES = (1.0, 2.0, 3.0)
ROI_UPSCALE = 3.0


@dataclass
class Detection:
    """One tag found in a frame: its payload, code corners (image pixels, TL, TR, BR, BL of the printed code),
    pose in the camera and table frames, the RMS reprojection error of its corners (ideal px), and whether it was
    read in a search of the whole frame (False: in the region of interest where it was in the last frame).

    Attributes
    ----------
    payload : str
    corners : (4, 2) array
    T_cam_tag, T_table_tag : (4, 4) array
    reprojection_error : float
    decoded : bool
    """

    payload: str
    corners: np.ndarray  # (4, 2)
    T_cam_tag: np.ndarray  # 4 x 4
    T_table_tag: np.ndarray  # 4 x 4
    reprojection_error: float
    decoded: bool


@dataclass(frozen=True)
class Reading:
    """A QR code the reader decoded: payload, corners (4, 2) in image pixels in the code's own order (TL, TR, BR, BL
    of the printed code: TL, TR and BL carry the finder patterns), and its size in modules (21 for version 1).

    Attributes
    ----------
    payload : str
    corners : (4, 2) array
    modules : int
    """

    payload: str
    corners: np.ndarray
    modules: int


def read_codes(grey: np.ndarray, offset: tuple[int, int] = (0, 0), upscale: float = 1.0) -> list[Reading]:
    """Every QR code zxing-cpp decodes in ``grey`` (H, W) uint8, read ``upscale`` times larger (bicubic: small
    codes of 2-3 px per module are read better so); corners in ``grey``'s pixels shifted by ``offset`` (x, y) (a
    region of interest's origin in the frame).

    Parameters
    ----------
    grey : (H, W) uint8 array
        The image.
    offset : (int, int)
        Added to the corners (x, y).
    upscale : float
        Resize factor before reading.

    Returns
    -------
    list of Reading
    """
    import zxingcpp

    img = np.ascontiguousarray(grey)
    if upscale != 1.0:
        img = cv2.resize(img, None, fx=upscale, fy=upscale, interpolation=cv2.INTER_CUBIC)
    out = []
    for r in zxingcpp.read_barcodes(img, formats=zxingcpp.BarcodeFormat.QRCode, try_rotate=True,
                                    try_downscale=upscale == 1.0, try_invert=False):
        if not r.valid:
            continue
        p = r.position
        corners = np.array([[p.top_left.x, p.top_left.y], [p.top_right.x, p.top_right.y],
                            [p.bottom_right.x, p.bottom_right.y], [p.bottom_left.x, p.bottom_left.y]], float)
        try:
            version = int(str(r.extra.get("Version", "0")).strip())
        except ValueError:
            version = 0
        if version < 1:
            continue  # a Micro QR or rMQR code, or no version: not a standard QR code
        corners = (corners + 0.5) / upscale - 0.5  # pixel centres at integers in both images
        out.append(Reading(r.text, corners + np.asarray(offset, float), 17 + 4 * version))
    return out


# ============================================================================ sub-pixel corners
def _sample(grey: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``grey`` at pixel coordinates ``pts`` (..., 2) (x, y); outside the image: NaN."""
    shape = pts.shape[:-1]
    p = pts.reshape(-1, 2).astype(np.float32)
    mx, my = p[:, 0].reshape(-1, 1), p[:, 1].reshape(-1, 1)
    vals = cv2.remap(grey, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    return vals.reshape(shape)


def _segments(modules: np.ndarray | None, n: int) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """Per side of an ``n``-module code, the (points along it, outward normal) in module coordinates (x right, y
    down, the code in [0, n]^2) where its outer boundary is a dark -> bright edge: the finder patterns' outer
    sides, and, given the code's boundary ``modules`` (n, n) bool (True = dark), every dark module on the side."""
    t_finder = np.arange(_EDGE_INSET, 7.0 - _EDGE_INSET + 1e-9, 1.0 / _SAMPLES_PER_MODULE)
    runs: dict[str, list[np.ndarray]] = {"top": [t_finder, n - 7 + t_finder], "left": [t_finder, n - 7 + t_finder],
                                         "right": [t_finder], "bottom": [t_finder]}
    if modules is not None:
        edge_modules = {"top": modules[0, :], "left": modules[:, 0], "right": modules[:, n - 1],
                        "bottom": modules[n - 1, :]}
        for side, dark in edge_modules.items():
            finder = [range(0, 8), range(n - 8, n)] if side in ("top", "left") else [range(0, 8)]
            covered = {j for r in finder for j in r}  # the finder patterns and their separators
            free = np.array([bool(dark[j]) and j not in covered for j in range(n)])
            # runs of dark modules along the side, sampled away from their ends (blur rounds a run's corners)
            j = 0
            while j < n:
                if not free[j]:
                    j += 1
                    continue
                end = j
                while end + 1 < n and free[end + 1]:
                    end += 1
                a, b = j + 0.5, end + 0.5  # the first and last module centres of the run
                runs[side].append(np.arange(a, b + 1e-9, 1.0 / _SAMPLES_PER_MODULE))
                j = end + 1
    out = {}
    for side, parts in runs.items():
        t = np.concatenate(parts)
        zero, full = np.zeros_like(t), np.full_like(t, float(n))
        along = {"top": np.stack([t, zero], 1), "left": np.stack([zero, t], 1), "right": np.stack([full, t], 1),
                 "bottom": np.stack([t, full], 1)}[side]
        normal = {"top": (0.0, -1.0), "left": (-1.0, 0.0), "right": (1.0, 0.0), "bottom": (0.0, 1.0)}[side]
        out[side] = [(along, np.array(normal))]
    return out


def _edge_points(grey: np.ndarray, to_image, along: np.ndarray, normal: np.ndarray,
                 window: tuple[float, float] = (_SEARCH_IN, _SEARCH_OUT)) -> np.ndarray:
    """Sub-pixel image points (K, 2) of a dark -> bright edge: along each module-space normal through the points
    ``along`` (P, 2), from ``window[0]`` modules inside to ``window[1]`` outside, the gradient peak (parabola
    through the three samples around the maximum); ``to_image`` maps module coordinates (M, 2) to image pixels."""
    steps = np.linspace(-window[0], window[1], 25)
    mod = along[:, None, :] + steps[None, :, None] * normal  # (P, S, 2) module coordinates
    img = to_image(mod.reshape(-1, 2)).reshape(mod.shape)
    prof = _sample(grey, img)  # (P, S)
    grad = np.diff(prof, axis=1)  # dark inside -> bright outside: positive; grad[:, i] sits between i and i + 1
    grad = np.where(np.isfinite(grad), grad, 0.0)
    rows = np.arange(grad.shape[0])
    k = np.argmax(grad, axis=1)
    peak = grad[rows, k]
    # the edge: the centroid of the gradient over the contiguous run around the peak above _RUN_FRACTION of it
    idx = np.arange(grad.shape[1])[None, :]
    above = grad >= _RUN_FRACTION * peak[:, None]
    below_left = np.where(~above & (idx < k[:, None]), idx, -1).max(axis=1)
    below_right = np.where(~above & (idx > k[:, None]), idx, grad.shape[1]).min(axis=1)
    run = (idx > below_left[:, None]) & (idx < below_right[:, None])
    w = np.where(run, grad, 0.0)
    pos = (w * (idx + 0.5)).sum(axis=1) / np.where(w.sum(axis=1) > 0, w.sum(axis=1), 1.0)
    ok = (peak > 0) & (k > 0) & (k < grad.shape[1] - 1) & np.all(np.isfinite(prof), axis=1)
    i0 = np.floor(pos).astype(int).clip(0, len(steps) - 2)
    f = (pos - i0)[:, None]
    pt = img[rows, i0] * (1 - f) + img[rows, i0 + 1] * f
    if ok.sum() >= 3:
        ok &= peak >= _MIN_GRADIENT_FRACTION * np.median(peak[ok])
    return pt[ok]


def _boundary_modules(grey: np.ndarray, to_image, n: int) -> np.ndarray | None:
    """The code's outermost rows and columns of modules, dark (True) or light, sampled at their centres and split
    at the middle between the finder patterns' dark ring and the quiet zone; None when they do not contrast."""
    c = np.arange(n) + 0.5
    cells = np.concatenate([np.stack([c, np.full(n, 0.5)], 1), np.stack([c, np.full(n, n - 0.5)], 1),
                            np.stack([np.full(n, 0.5), c], 1), np.stack([np.full(n, n - 0.5), c], 1)])
    ring = np.array([[0.5, 3.5], [3.5, 0.5], [n - 0.5, 3.5], [n - 3.5, 0.5], [0.5, n - 3.5], [3.5, n - 0.5]])
    quiet = np.array([[-1.0, 3.5], [3.5, -1.0], [n + 1.0, 3.5], [n - 3.5, -1.0], [-1.0, n - 3.5], [3.5, n + 1.0]])
    v = _sample(grey, to_image(np.vstack([cells, ring, quiet])))
    vc, vr, vq = v[:len(cells)], v[len(cells):len(cells) + 6], v[len(cells) + 6:]
    if not (np.all(np.isfinite(vr)) and np.all(np.isfinite(vq))) or np.median(vq) - np.median(vr) < 20:
        return None
    dark = vc < 0.5 * (np.median(vq) + np.median(vr))
    out = np.zeros((n, n), bool)
    out[0, :], out[n - 1, :], out[:, 0], out[:, n - 1] = dark[:n], dark[n:2 * n], dark[2 * n:3 * n], dark[3 * n:]
    return out


def _fit_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Total-least-squares line (point, unit direction) through ``pts`` (K, 2), refitted without the points more
    than 2.5 robust deviations (at least 0.3 px) off it; None with fewer than 4 points."""
    if len(pts) < 4:
        return None
    for _ in range(3):
        c = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
        d = vt[0]
        dist = np.abs((pts - c) @ np.array([-d[1], d[0]]))
        mad = 1.4826 * np.median(dist)
        keep = dist <= max(2.5 * mad, 0.3)
        if keep.all() or keep.sum() < 4:
            break
        pts = pts[keep]
    return c, d


def _intersect(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> np.ndarray | None:
    (p, d), (q, e) = a, b
    A = np.array([d, -e]).T
    if abs(np.linalg.det(A)) < 1e-6:
        return None
    s = np.linalg.solve(A, q - p)
    return p + s[0] * d


def _to_distorted(camera: Camera, ideal: np.ndarray) -> np.ndarray:
    """Image pixels (N, 2) of ideal pixels (N, 2): the rays of the pinhole camera of K through the lens."""
    if not camera.distorted:
        return np.asarray(ideal, float)
    rays = np.column_stack([ideal, np.ones(len(ideal))]) @ np.linalg.inv(camera.K).T
    return camera.project_camera(rays)


def refine_corners(grey: np.ndarray, reading: Reading, camera: Camera, passes: int = 2) -> np.ndarray | None:
    """The code's four corners (TL, TR, BR, BL) in ideal pixels (the lens undone), to sub-pixel (module docstring).

    Each pass maps the module grid into the image (first by the reader's corners, then by the last pass's
    corners through the lens), reads the code's outermost modules, locates the dark -> bright edges of its outer
    boundary (the finder patterns' sides and every dark module on a side), undoes the lens and fits one line per
    side; the lines intersect at the corners.

    Parameters
    ----------
    grey : ndarray, shape (H, W), uint8 or float32
        The frame.
    reading : Reading
        The decoded code (its corners to ~1 px, its size in modules).
    camera : Camera
        The frame's camera (its lens).
    passes : int
        Refinement passes after the first (which uses the finder patterns only).

    Returns
    -------
    ndarray, shape (4, 2), or None
        None when a side has too few edge points or a corner moved more than ``_MAX_CORNER_SHIFT`` modules from
        the reader's.
    """
    n = reading.modules
    square = np.float32([[0, 0], [n, 0], [n, n], [0, n]])
    H = cv2.getPerspectiveTransform(square, reading.corners.astype(np.float32))

    def by_reader(mod: np.ndarray) -> np.ndarray:
        return cv2.perspectiveTransform(mod.reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)

    # work on a float crop around the code (edges sampled with sub-pixel bilinear interpolation)
    lo = np.floor(reading.corners.min(axis=0) - 0.5 * np.ptp(reading.corners, axis=0) - 4).astype(int)
    hi = np.ceil(reading.corners.max(axis=0) + 0.5 * np.ptp(reading.corners, axis=0) + 4).astype(int)
    lo, hi = np.maximum(lo, 0), np.minimum(hi, [grey.shape[1], grey.shape[0]])
    crop = grey[lo[1]:hi[1], lo[0]:hi[0]].astype(np.float32)
    to_image, corners = by_reader, None
    for k in range(1 + max(1, int(passes))):
        def local(mod: np.ndarray, f=to_image) -> np.ndarray:
            return f(mod) - lo
        # the first pass, from the reader's corners, on the finder patterns only; then the dark modules of the
        # sides too, read with the last pass's grid, in a narrower window
        modules = _boundary_modules(crop, local, n) if k > 0 else None
        window = (_SEARCH_IN, _SEARCH_OUT) if k == 0 else (0.75, 0.9)
        lines = {}
        for side, parts in _segments(modules, n).items():
            pts = np.concatenate([_edge_points(crop, local, a, nrm, window) for a, nrm in parts]) + lo
            line = _fit_line(camera.undistort(pts)) if len(pts) >= 4 else None
            if line is None:
                return None
            lines[side] = line
        found = [_intersect(lines[a], lines[b]) for a, b in
                 (("top", "left"), ("top", "right"), ("bottom", "right"), ("bottom", "left"))]
        if any(c is None for c in found):
            return None
        corners = np.array(found)
        Hi = cv2.getPerspectiveTransform(square, corners.astype(np.float32))

        def to_image(mod: np.ndarray, Hi=Hi) -> np.ndarray:
            ideal = cv2.perspectiveTransform(mod.reshape(-1, 1, 2).astype(np.float64), Hi).reshape(-1, 2)
            return _to_distorted(camera, ideal)
    module = np.linalg.norm(np.diff(np.vstack([corners, corners[:1]]), axis=0), axis=1).mean() / n
    if np.max(np.linalg.norm(corners - camera.undistort(reading.corners), axis=1)) > _MAX_CORNER_SHIFT * module:
        return None
    return corners


# ============================================================================ the detector
class TagDetector:
    """Finds the QR tags of known payloads in camera frames: read once in the whole frame, then in a region of
    interest around each tag's last place (tracking), with a search of the whole frame when a tag is lost and
    every ``full_search_every`` frames.

    Parameters
    ----------
    payloads : sequence of str
        The payloads to detect; any other code read goes to ``unknown_payloads``.
    tag_size : float or dict of str to float
        Printed side of each code without its quiet zone (m), one value or one per payload.
    roi_margin : float
        Growth of a tag's region of interest on each side, as a fraction of its last corners' extent.
    full_search_every : int
        A search of the whole frame every that many frames (0: only on the first frame and when a tag is lost).
    max_reprojection_error : float
        A pose whose corners reproject worse than this (px) is rejected.

    Attributes
    ----------
    unknown_payloads : set of str
        Payloads read that the detector was not given.
    stats : dict
        Counts: ``tracked`` (tags read in their region of interest), ``full_searches`` (frames searched whole),
        ``refine_failures`` (codes read whose corners could not be refined: no detection).
    """

    def __init__(self, payloads: Sequence[str], tag_size: float | dict[str, float] = 0.1,
                 roi_margin: float = 0.6, full_search_every: int = 30,
                 max_reprojection_error: float = 2.0) -> None:
        if isinstance(payloads, str):
            raise DrgmmInputError("payloads must be a sequence of strings, not one string")
        self.payloads = tuple(dict.fromkeys(str(p) for p in payloads))
        if not self.payloads:
            raise DrgmmInputError("a tag detector needs at least one payload")
        if isinstance(tag_size, dict) and any(p not in tag_size for p in self.payloads):
            raise DrgmmInputError(f"tag_size has no size for {[p for p in self.payloads if p not in tag_size]}")
        self.tag_size = tag_size
        self.roi_margin = float(roi_margin)
        self.full_search_every = int(full_search_every)
        self.max_reprojection_error = float(max_reprojection_error)
        self._last: dict[str, np.ndarray] = {}  # payload -> image corners (4, 2) in the last frame
        self._frames = 0
        self.unknown_payloads: set[str] = set()
        self.stats = {"tracked": 0, "full_searches": 0, "refine_failures": 0}

    def reset(self) -> None:
        """Forget the tracked tags (the next frame is searched whole)."""
        self._last.clear()
        self._frames = 0

    def size_of(self, payload: str) -> float:
        """Side (m) of the tag with ``payload``.

        Parameters
        ----------
        payload : str
            The tag's payload.

        Returns
        -------
        float
        """
        return float(self.tag_size[payload] if isinstance(self.tag_size, dict) else self.tag_size)

    def detect(self, image: np.ndarray, camera: Camera) -> dict[str, Detection]:
        """The known tags in one frame.

        Parameters
        ----------
        image : ndarray, shape (H, W), (H, W, 1) or (H, W, 3+)
            The frame (grey, or BGR(A)), uint8.
        camera : Camera
            Its camera (intrinsics, lens, pose in the table frame).

        Returns
        -------
        dict of str to Detection
            By payload, the tags found in this frame with a pose.
        """
        grey = _to_grey(image)
        readings: dict[str, tuple[Reading, bool]] = {}
        periodic = self._frames == 0 or (self.full_search_every > 0 and self._frames % self.full_search_every == 0)
        if periodic:
            self._search(grey, readings)
        for payload, corners in list(self._last.items()):  # tracking: where each tag was
            if payload not in readings:
                x0, y0, x1, y1 = self._roi(corners, grey.shape)
                for r in read_codes(grey[y0:y1, x0:x1], (x0, y0), upscale=ROI_UPSCALE):
                    self._take(r, readings, full=False)
        if not periodic and len(readings) < len(self.payloads):
            self._search(grey, readings)
        self._frames += 1
        out: dict[str, Detection] = {}
        for payload, (reading, full) in readings.items():
            det = self._pose(grey, reading, camera, full)
            if det is not None:
                out[payload] = det
        self.stats["tracked"] += sum(1 for _, full in readings.values() if not full)
        self._last = {p: d.corners for p, d in out.items()}
        return out

    def _search(self, grey: np.ndarray, readings: dict[str, tuple[Reading, bool]]) -> None:
        """Read the whole frame at :data:`FULL_SEARCH_SCALES` in turn until every payload is read."""
        self.stats["full_searches"] += 1
        for scale in FULL_SEARCH_SCALES:
            for r in read_codes(grey, upscale=scale):
                self._take(r, readings, full=True)
            if all(p in readings for p in self.payloads):
                break

    def _take(self, r: Reading, readings: dict[str, tuple[Reading, bool]], full: bool) -> None:
        if r.payload not in self.payloads:
            self.unknown_payloads.add(r.payload)
            return
        if r.payload not in readings:
            readings[r.payload] = (r, full)

    def _roi(self, corners: np.ndarray, shape: tuple[int, ...]) -> tuple[int, int, int, int]:
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        grow = self.roi_margin * (hi - lo) + 8
        x0, y0 = np.maximum(lo - grow, 0).astype(int)
        x1, y1 = np.minimum(hi + grow, [shape[1], shape[0]]).astype(int)
        return x0, y0, x1, y1

    def _pose(self, grey: np.ndarray, reading: Reading, camera: Camera, full: bool) -> Detection | None:
        ideal = refine_corners(grey, reading, camera)
        if ideal is None:
            self.stats["refine_failures"] += 1
            return None
        h = 0.5 * self.size_of(reading.payload)
        obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], float)
        pin = camera.pinhole
        ok, rvec, tvec = cv2.solvePnP(obj, ideal.astype(np.float64), pin.K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if not ok:
            return None
        proj, _ = cv2.projectPoints(obj, rvec, tvec, pin.K, None)
        err = float(np.sqrt(np.mean(np.sum((proj.reshape(4, 2) - ideal) ** 2, axis=1))))
        if err > self.max_reprojection_error:
            return None
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec.reshape(3)
        corners = camera.project_camera(obj @ T[:3, :3].T + T[:3, 3])
        return Detection(reading.payload, corners, T, camera.T_table_cam @ T, err, full)


def _to_grey(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.size == 0 or img.ndim not in (2, 3):
        raise DrgmmInputError(f"expected a non-empty (H, W) or (H, W, C) image, got shape {img.shape}")
    if img.dtype != np.uint8:
        raise DrgmmInputError(f"expected a uint8 image, got {img.dtype}")
    if img.ndim == 3:
        img = img[:, :, 0] if img.shape[2] == 1 else cv2.cvtColor(np.ascontiguousarray(img[:, :, :3]),
                                                                   cv2.COLOR_BGR2GRAY)
    return np.ascontiguousarray(img)
