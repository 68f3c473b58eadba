"""Rendering QR tags and flat shapes as a camera sees them, for simulators and tests.

Rendering (``render``): tags (:class:`TagPlacement`, e.g. ``flat_tag``, ``facing_tag``) and flat shapes
(:class:`Shape`) seen by a :class:`~drgmm_core.robot.vision.camera.Camera`. Rendering samples every tag's area (no
aliased edges), so the corners a detector finds are the projected ones to ~0.05 px. What a scene looks like (which
tags, where, which shapes) belongs to the task that renders it (the feeding world:
:mod:`drgmm_core.tasks.feeding.tags`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Sequence

import cv2
import numpy as np

from ...errors import DrgmmInputError

from .camera import Camera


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
    """A tag lying face-up on the table (or on an object on it) at height z."""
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

    ``shapes`` (the objects of the scene) are drawn in order on the table before the tags; a shape or a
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
