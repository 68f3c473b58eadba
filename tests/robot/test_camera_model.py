"""The camera model of drgmm_core.robot.vision.camera: CameraInfo's distortion models, rectified cameras, checks."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.vision import Camera

MODELS = {"plumb_bob": [-0.2, 0.05, 0.001, -0.001, 0.01],
          "rational_polynomial": [0.1, -0.05, 0.001, 0.0005, 0.0, 0.3, -0.02, 0.01],
          "equidistant": [0.05, -0.01, 0.002, -0.0005]}
EYE, TARGET = (0.0, 0.0, 1.1), (0.6, 0.0, 0.1)


def points(n: int = 300) -> np.ndarray:
    return np.random.default_rng(0).uniform([0.2, -0.4, 0.0], [1.0, 0.4, 0.3], (n, 3))


@pytest.mark.parametrize("model", sorted(MODELS))
def test_undistort_inverts_the_lens_of_every_model(model):
    cam = Camera.looking_at(EYE, TARGET, dist=MODELS[model], model=model)
    px, depth = cam.project(points())
    ideal, _ = cam.pinhole.project(points())
    assert np.all(depth > 0)
    assert np.abs(px - ideal).max() > 5.0  # the lens does move the points
    np.testing.assert_allclose(cam.undistort(px), ideal, atol=1e-6)


def test_the_ideal_pixel_maps_send_each_pixel_to_its_ray():
    cam = Camera.looking_at(EYE, TARGET, 640, 480, dist=MODELS["plumb_bob"])
    mx, my = cam.ideal_pixel_maps
    assert mx.shape == my.shape == (480, 640) and mx.dtype == np.float32
    for y, x in [(0, 0), (240, 320), (479, 639), (100, 500)]:
        np.testing.assert_allclose([mx[y, x], my[y, x]], cam.undistort([[x, y]])[0], atol=1e-3)


def test_from_info_builds_each_model_and_a_pinhole_for_zero_coefficients():
    T = np.eye(4)
    K = [900.0, 0, 640, 0, 900.0, 360, 0, 0, 1]
    P = [800.0, 0, 630, 0, 0, 800.0, 350, 0, 0, 0, 1, 0]
    for model, d in MODELS.items():
        cam = Camera.from_info(1280, 720, model, d, K, P, T)
        assert cam.model == model and cam.distorted and cam.K[0, 0] == 900.0
    pin = Camera.from_info(1280, 720, "", [], K, P, T)
    assert not pin.distorted and pin.model == "plumb_bob"
    assert not Camera.from_info(1280, 720, "rational_polynomial", [0.0] * 8, K, P, T).distorted
    rect = Camera.from_info(1280, 720, "plumb_bob", MODELS["plumb_bob"], K, P, T, rectified=True)
    assert not rect.distorted and rect.K[0, 0] == 800.0 and rect.K[1, 2] == 350.0


@pytest.mark.parametrize("kwargs, words", [
    ({"model": "fov"}, "distortion model 'fov' is not supported"),
    ({"model": "", "D": [0.1, 0, 0, 0, 0]}, "distortion model '' is not supported"),
    ({"model": "equidistant", "D": [0.1, 0.0, 0.0, 0.0, 0.0]}, "takes 4 coefficients, got 5"),
    ({"model": "rational_polynomial", "D": [0.1] * 5}, "takes 8 coefficients, got 5"),
    ({"model": "plumb_bob", "D": [0.1, float("nan"), 0, 0, 0]}, "finite"),
    ({"K": [0.0] * 9}, "no valid intrinsics K"),
    ({"width": 0}, "no image size"),
    ({"rectified": True, "P": [0.0] * 12}, "no valid projection matrix P"),
])
def test_from_info_refuses_what_would_give_a_wrong_pose(kwargs, words):
    args = {"width": 1280, "height": 720, "model": "plumb_bob", "D": [0.0] * 5,
            "K": [900.0, 0, 640, 0, 900.0, 360, 0, 0, 1], "P": [900.0, 0, 640, 0, 0, 900.0, 360, 0, 0, 0, 1, 0],
            "T_table_cam": np.eye(4), **kwargs}
    with pytest.raises(DrgmmInputError, match=words.replace("(", r"\(").replace(")", r"\)")):
        Camera.from_info(**args)
