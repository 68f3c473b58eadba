"""QR-tag vision, ROS-free and task-free: cameras, tag rendering for simulators, detection with region-of-
interest tracking, and tag poses by solvePnP.

Rendering (``render``): tags (:class:`TagPlacement`, e.g. ``flat_tag``, ``facing_tag``) and flat shapes
(:class:`Shape`) seen by a pinhole :class:`Camera`. Rendering samples every tag's area (no aliased edges), so the
sticker corners the detector finds are the projected ones to ~0.05 px. What a scene looks like (which tags, where,
which shapes) belongs to the task that renders it (the feeding world: :mod:`drgmm_core.tasks.feeding.tags`).

Detection (``TagDetector``, given the payloads it knows): the white stickers are found by their edges
(``sticker_candidates``), refined to sub-pixel lines (``refine_outline``), and identified by sampling their 21 x 21
modules against the known payloads' patterns (``sample_modules``, ``code_modules``), with OpenCV's QR decoders for
codes that match none; then tracked frame to frame by their edges. At 2.5-3.5 px per module, OpenCV's multi-code
decoder alone reads three codes in almost no frame.

Frames: the *table* frame is the world frame of the camera's pose: ``T_table_cam`` (4 x 4) maps camera
coordinates (OpenCV convention: x right, y down, z forward) to the table frame. A tag's pose is that of its
centre, x/y along its sides, z out of its printed face. Payloads the detector does not know are reported as
unknown (``TagDetector.unknown_payloads``), never detected.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Sequence

import cv2
import numpy as np

from ...errors import DrgmmInputError

from .camera import Camera
from .render import tag_image


@dataclass
class Detection:
    """One tag found in a frame: its payload, sticker outline, pose in the camera and table frames, the RMS
    reprojection error of its corners (px), and whether it was decoded in this frame or tracked by its edges."""

    payload: str
    corners: np.ndarray  # (4, 2) pixels of the sticker outline (TL, TR, BR, BL of the code)
    T_cam_tag: np.ndarray  # 4 x 4
    T_table_tag: np.ndarray  # 4 x 4
    reprojection_error: float
    decoded: bool  # True when the payload was decoded in this frame, False when tracked by its edges


class TagDetector:
    """Finds the QR tags of known payloads in camera frames: decode once, then track.

    Tracking: a tag seen in the previous frame is re-found by its sticker edges around the last outline
    (``refine_outline``, < 1 ms) and verified by its modules against those seen when it was decoded, without
    decoding. Decoding runs on a region of interest around a lost tag's last outline, then on the full frame when
    that fails (``_decode``: the white stickers found by their edges, rectified and identified; OpenCV's QR
    detectors as a fallback on the first frame, every ``full_search_every`` frames and in the regions of
    interest), and on the full frame every ``full_search_every`` frames to catch tags that moved far or were
    swapped (0: never).

    Parameters
    ----------
    payloads : sequence of str
        The payloads to detect (version-1 codes, i.e. at most 17 bytes, whose module patterns differ pairwise
        in more than ``2 * MAX_MODULE_ERRORS`` of their 441 modules, so that a sampled sticker matches one
        payload at most). Any other payload read in a frame goes to ``unknown_payloads``.
    tag_size : float or dict of str to float
        Printed side of each code without its quiet zone (m), one value or one per payload.
    roi_margin : float
        Growth of a lost tag's region of interest, as a fraction of its last outline's size.
    full_search_every : int
        A full-frame search every that many frames (0: only on the first frame and when a tag is lost).
    max_reprojection_error : float
        A pose whose corners reproject worse than this (px) is rejected (not a flat square).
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
        self._detectors = [cv2.QRCodeDetectorAruco(), cv2.QRCodeDetector()] if hasattr(
            cv2, "QRCodeDetectorAruco") else [cv2.QRCodeDetector()]
        self._patch_detectors = [cv2.QRCodeDetector()] + self._detectors[:1]
        self._templates = _distinct_templates(self.payloads)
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
        """The known tags in one frame.

        Parameters
        ----------
        image : ndarray, shape (H, W), (H, W, 1) or (H, W, 3+)
            Grey or BGR(A) image, uint8.
        camera : Camera
            The camera that took it (intrinsics, distortion, pose in the table frame).

        Returns
        -------
        dict of str to Detection
            One detection per payload found (a subset of ``payloads``); payloads read but not known are added to
            ``unknown_payloads``. DrgmmInputError for an array that is not an image.
        """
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
        for payload in [t for t in self.payloads if t not in outlines and t in self._last]:
            x0, y0, x1, y1 = self._roi(self._last[payload], img.shape)
            self.stats["roi_decodes"] += 1
            for text, outline in self._decode(img[y0:y1, x0:x1], (x0, y0), thorough=True).items():
                self._accept(img, text, outline, outlines)
        if not periodic and any(t not in outlines for t in self.payloads):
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
        if thorough and not all(t in out for t in self.payloads):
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
                if all(t in out for t in self.payloads):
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
        if text not in self.payloads:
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
    """Sub-pixel corners of a white sticker from its four outer edges, starting from an outline guess.

    Along each side, the intensity profile across the edge is sampled at ``n_samples`` points; the edge is the
    centroid of the outward gradient near its peak (``_side_edge_points``); a total-least-squares line through
    the edge points of each side, refitted without the points more than 2.5 robust deviations (at least 0.75 px)
    off it (``_robust_line``); adjacent lines intersect at the corners (``_intersect_sides``).

    The peak is the strongest outward gradient in the window (``half_width`` px each side), or with
    ``outermost`` the outermost peak of at least 30 % of the strongest: for a wide search from a rough guess,
    whose window reaches the code's own white -> black module edges inside the sticker, which can be stronger
    than the sticker's edge on a light background.

    Parameters
    ----------
    img : ndarray, shape (H, W)
        Grey image.
    outline : ndarray, shape (4, 2)
        The guess: the sticker's corners (pixels), in order around it.
    n_samples, half_width, max_drift, outermost
        Edge points per side, half width of the search window across an edge (px), largest allowed move of a
        corner from the guess (px), peak rule (above).

    Returns
    -------
    ndarray, shape (4, 2), or None
        The refined corners in the guess's order; None when an edge is weak, a side degenerate, or the result
        drifts more than ``max_drift`` from the guess (the tag is not there any more).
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
        pts = _side_edge_points(f, origin, outer[i], outer[(i + 1) % 4], centre, n_samples, half_width, outermost)
        if pts is None:
            return None
        lines.append(_robust_line(pts, n_samples // 2))
    corners = _intersect_sides(lines)
    if corners is None or not np.all(np.isfinite(corners)) or np.max(
            np.linalg.norm(corners - outer, axis=1)) > max_drift:
        return None  # refinement drifted: do not trust it
    return corners


def _side_edge_points(f: np.ndarray, origin: np.ndarray, a: np.ndarray, b: np.ndarray, centre: np.ndarray,
                      n_samples: int, half_width: float, outermost: bool) -> np.ndarray | None:
    """Sub-pixel edge points (n, 2), n >= n_samples / 2, along the side a -> b of an outline (``f``: the float
    crop of the image at ``origin``); None when the side is degenerate or too few of its profiles show an edge."""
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
    return p[ok] + pos[:, None] * nrm[None]


def _robust_line(pts: np.ndarray, min_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares line (point, unit direction) through ``pts`` (n, 2), refitted without the points more
    than 2.5 robust deviations (at least 0.75 px) off it when at least ``min_points`` remain."""
    m, d = _fit_line(pts)
    r = np.abs((pts - m) @ np.array([d[1], -d[0]]))
    keep = r <= max(0.75, 2.5 * 1.4826 * float(np.median(r)))
    if keep.sum() >= min_points and not keep.all():
        m, d = _fit_line(pts[keep])
    return m, d


def _intersect_sides(lines: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray | None:
    """Corners (4, 2) of four side lines (point, direction): corner i is where side i-1 meets side i; None when
    two adjacent sides are parallel."""
    corners = []
    for i in range(4):
        (m1, d1), (m2, d2) = lines[i - 1], lines[i]
        A = np.column_stack([d1, -d2])
        if abs(np.linalg.det(A)) < 1e-9:
            return None
        t = np.linalg.solve(A, m2 - m1)
        corners.append(m1 + t[0] * d1)
    return np.array(corners)


#: sampled modules (of 441) that may differ from a payload's pattern for a sticker to be identified as that payload;
#: the payloads a detector knows must differ pairwise in more than twice this (finder, timing, format are common)
MAX_MODULE_ERRORS = 30


def code_modules(payload: str) -> np.ndarray:
    """The 21 x 21 module pattern (True = black) of ``payload`` as ``tag_image`` prints it (version-1 codes)."""
    img = tag_image(payload, 1)
    if img.shape[0] != 25:
        raise DrgmmInputError(f"payload {payload!r} does not fit a 21 x 21 (version 1) QR code")
    return img[2:23, 2:23] < 128


def _distinct_templates(payloads: Sequence[str]) -> dict[str, np.ndarray]:
    """payload -> its module pattern (21, 21); DrgmmInputError when two patterns are too close to tell apart."""
    templates = {p: code_modules(p) for p in payloads}
    names = list(templates)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            diff = int(np.sum(templates[a] != templates[b]))
            if diff <= 2 * MAX_MODULE_ERRORS:
                raise DrgmmInputError(f"payloads {a!r} and {b!r} differ in only {diff} modules (need more than "
                                      f"{2 * MAX_MODULE_ERRORS} to tell them apart)")
    return templates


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
    neighbourhood has contrast (max - mean > 20): a white sticker on a light object stays apart from the
    object. Then a 3 x 3 opening (noise bridges), the outer boundaries of the components (also those inside another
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
