"""The camera model: intrinsics, lens distortion, image size and pose in the table frame — what a ROS
``sensor_msgs/CameraInfo`` says about a camera, checked once (:meth:`Camera.from_info`).

Distortion models (``CameraInfo.distortion_model``, the names of ROS's ``sensor_msgs/distortion_models.h``):

* ``plumb_bob``: radial-tangential, D = (k1, k2, p1, p2, k3) (4 or 5 values; OpenCV's own model);
* ``rational_polynomial``: D = (k1, k2, p1, p2, k3, k4, k5, k6) (8 values; OpenCV's rational model);
* ``equidistant``: the fisheye model, D = (k1, k2, k3, k4) (4 values; OpenCV's ``cv2.fisheye``).

An all-zero D is a pinhole camera whatever the model. A *rectified* image (``image_rect``: undistorted, and for a
stereo pair rotated by R) is a pinhole image of the projection matrix P: :meth:`Camera.from_info` with
``rectified=True`` builds that camera (K = P's left 3 x 3, no distortion); the pose is the rectified frame's.

Pixels: a *distorted* pixel is where a point shows in the camera's image; its *ideal* pixel is where a pinhole camera
of the same K would show it (:meth:`Camera.undistort`). Straight lines of the world are straight in ideal pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from ...errors import DrgmmInputError

#: supported ``distortion_model`` values and the numbers of coefficients each accepts
DISTORTION_MODELS = {"plumb_bob": (4, 5), "rational_polynomial": (8,), "equidistant": (4,)}
#: iterations and tolerance (px) of the iterative undistortion
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-9)


@dataclass
class Camera:
    """A camera: intrinsics K (3 x 3), distortion ``dist`` of ``model``, image size, pose in the table frame.

    Parameters
    ----------
    K : ndarray, shape (3, 3)
    width, height : int
        Image size (px).
    T_table_cam : ndarray, shape (4, 4)
        The camera's optical frame (x right, y down, z forward) in the table frame.
    dist : ndarray, shape (k,)
        Distortion coefficients of ``model`` (zeros: none).
    model : str
        One of :data:`DISTORTION_MODELS`.
    """

    K: np.ndarray
    width: int
    height: int
    T_table_cam: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    model: str = "plumb_bob"

    def __post_init__(self) -> None:
        self.K = np.asarray(self.K, float).reshape(3, 3)
        self.T_table_cam = np.asarray(self.T_table_cam, float).reshape(4, 4)
        self.dist = np.asarray(self.dist, float).reshape(-1)
        if self.model not in DISTORTION_MODELS:
            raise DrgmmInputError(f"distortion model {self.model!r} is not supported (one of "
                                  f"{', '.join(DISTORTION_MODELS)})")
        sizes = DISTORTION_MODELS[self.model]
        if self.dist.size not in sizes and not (self.dist.size == 0 or not np.any(self.dist)):
            raise DrgmmInputError(f"distortion model {self.model} takes {' or '.join(map(str, sizes))} "
                                  f"coefficients, got {self.dist.size}")
        if not np.all(np.isfinite(self.dist)):
            raise DrgmmInputError("distortion coefficients must be finite")
        if not np.any(self.dist):  # none: a pinhole camera, whatever the model says
            self.dist = np.zeros(max(sizes))

    # ------------------------------------------------------------------ construction
    @classmethod
    def looking_at(cls, eye: np.ndarray, target: np.ndarray, width: int = 1280, height: int = 720,
                   fov_x_deg: float = 70.0, dist=None, model: str = "plumb_bob") -> "Camera":
        """A camera at ``eye`` (table frame) looking at ``target``, horizontal field of view ``fov_x_deg``
        (of its pinhole K), with distortion ``dist`` of ``model`` (default none).

        Parameters
        ----------
        eye, target : (3,) array
            Camera position and the point it looks at (table frame).
        width, height : int
            Image size (px).
        fov_x_deg : float
            Horizontal field of view (degrees).
        dist : array_like, optional
            Distortion coefficients.
        model : str
            Distortion model.

        Returns
        -------
        Camera
        """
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
        return cls(K, width, height, T, np.zeros(5) if dist is None else dist, model)

    @classmethod
    def from_info(cls, width: int, height: int, model: str, D, K, P, T_table_cam,
                  rectified: bool = False) -> "Camera":
        """The camera a ``CameraInfo`` describes (its fields as plain values), checked.

        Parameters
        ----------
        width, height : int
        model : str
            ``distortion_model`` ("" with no D: a pinhole camera).
        D : sequence of float
        K : sequence of 9 float
        P : sequence of 12 float
        T_table_cam : array (4, 4)
        rectified : bool
            The images are the rectified ones (``image_rect``): the camera of P, without distortion.

        Returns
        -------
        Camera

        Raises
        ------
        DrgmmInputError
            Unsupported model, wrong number of coefficients, invalid K or P, empty size.
        """
        if int(width) <= 0 or int(height) <= 0:
            raise DrgmmInputError("camera_info has no image size")
        if rectified:
            Pm = np.asarray(P, float).reshape(-1)
            if Pm.size != 12 or not np.all(np.isfinite(Pm)) or Pm[0] <= 0 or Pm[5] <= 0:
                raise DrgmmInputError("camera_info has no valid projection matrix P (rectified images need it)")
            return cls(Pm.reshape(3, 4)[:, :3], int(width), int(height), T_table_cam, np.zeros(5), "plumb_bob")
        Km = np.asarray(K, float).reshape(-1)
        if Km.size != 9 or not np.all(np.isfinite(Km)) or Km[0] <= 0 or Km[4] <= 0:
            raise DrgmmInputError("camera_info has no valid intrinsics K")
        d = np.asarray(D, float).reshape(-1)
        model = str(model).strip() or ("plumb_bob" if not np.any(d) else "")
        return cls(Km.reshape(3, 3), int(width), int(height), T_table_cam, d, model)

    # ------------------------------------------------------------------ geometry
    @property
    def distorted(self) -> bool:
        """Whether the lens has any distortion."""
        return bool(np.any(self.dist))

    @property
    def pinhole(self) -> "Camera":
        """The same camera without distortion (its ideal pixels are this camera's)."""
        return Camera(self.K.copy(), self.width, self.height, self.T_table_cam.copy(), np.zeros(5), "plumb_bob")

    def project_camera(self, pc: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) of points (N, 3) in the camera frame (z > 0), through the lens.

        Parameters
        ----------
        pc : (N, 3) array
            Points in the camera frame.

        Returns
        -------
        (N, 2) array
        """
        pc = np.asarray(pc, float).reshape(-1, 1, 3)
        if self.model == "equidistant" and self.distorted:
            px, _ = cv2.fisheye.projectPoints(pc, np.zeros(3), np.zeros(3), self.K, self.dist[:4])
        else:
            px, _ = cv2.projectPoints(pc, np.zeros(3), np.zeros(3), self.K, self.dist)
        return px.reshape(-1, 2)

    def project(self, pts_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) of table-frame points (N, 3) and their depth (N,).

        Parameters
        ----------
        pts_table : (N, 3) array
            Points in the table frame.

        Returns
        -------
        pixels : (N, 2) array
        depth : (N,) array
        """
        T_cam_table = np.linalg.inv(self.T_table_cam)
        pc = np.asarray(pts_table, float) @ T_cam_table[:3, :3].T + T_cam_table[:3, 3]
        return self.project_camera(pc), pc[:, 2]

    def undistort(self, px: np.ndarray) -> np.ndarray:
        """Ideal pixels (N, 2) of image pixels (N, 2): where the pinhole camera of K sees the same rays.

        Parameters
        ----------
        px : (N, 2) array
            Image pixels.

        Returns
        -------
        (N, 2) array
        """
        px = np.asarray(px, np.float64).reshape(-1, 1, 2)
        if not self.distorted:
            return px.reshape(-1, 2).copy()
        if self.model == "equidistant":
            out = cv2.fisheye.undistortPoints(px, self.K, self.dist[:4], P=self.K)
        else:
            out = cv2.undistortPoints(px, self.K, self.dist, None, None, self.K, _UNDISTORT_CRITERIA)
        return out.reshape(-1, 2)

    @cached_property
    def ideal_pixel_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """For every pixel of this camera's image, its ideal pixel: maps (H, W) float32 x and y, what
        ``cv2.remap`` needs to make this camera's image from a pinhole rendering (a renderer's lens)."""
        yy, xx = np.mgrid[0:self.height, 0:self.width].astype(np.float64)
        ideal = self.undistort(np.stack([xx.ravel(), yy.ravel()], axis=1))
        return (ideal[:, 0].reshape(self.height, self.width).astype(np.float32),
                ideal[:, 1].reshape(self.height, self.width).astype(np.float32))
