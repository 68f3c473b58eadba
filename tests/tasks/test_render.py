"""The simulator's rendering (drgmm_core.robot.vision.rendering): codes of three generators, quiet zones, the corner
invariant (a code's corners are where the camera projects them, through a lens too), the lens maps, light, JPEG,
plates and table textures. Decoding is checked with zxing-cpp, a decoder independent of the generators."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.vision import Camera
from drgmm_core.tasks.feeding import random_scene
from drgmm_core.tasks.feeding import tags as FT

zxingcpp = pytest.importorskip("zxingcpp")
from drgmm_core.robot.vision import rendering as R

PAYLOADS = ("soup_plate", "apple_plate", "head")
#: the error correction each generator chooses by default for "soup_plate" (zxing reads it from the code's format
#: bits): OpenCV L, segno Q (L boosted as far as version 1 allows), qrcode M
DEFAULT_EC = {"opencv": "L", "segno": "Q", "qrcode": "M"}
LENSES = {"plumb_bob": [-0.1, 0.02, 5e-4, -5e-4, 0.0],
          "rational_polynomial": [-0.1, 0.02, 5e-4, -5e-4, 0.0, 0.05, 0.01, 0.0],
          "equidistant": [0.25, 0.1, 0.054, 0.022]}


def decode(img: np.ndarray) -> list:
    return zxingcpp.read_barcodes(img, formats=zxingcpp.BarcodeFormat.QRCode)


def overhead(dist=None, model: str = "plumb_bob", width: int = 1280, height: int = 720) -> Camera:
    """A camera 0.45 m above the table, looking almost straight down (60 deg): ~9 px per module of a 6 cm code."""
    return Camera.looking_at([0.0, -0.05, 0.45], [0.0, 0.0, 0.0], width, height, 60.0, dist, model)


# ------------------------------------------------------------------------------------------- codes
@pytest.mark.parametrize("generator", R.GENERATORS)
@pytest.mark.parametrize("quiet_zone", [2, 8])
def test_each_generator_prints_a_code_that_decodes_to_its_payload_with_its_own_defaults(generator, quiet_zone):
    for payload in PAYLOADS:
        img = R.tag_image(payload, 4, generator, quiet_zone)
        n = R.qr_modules(payload, generator).shape[0]
        assert n == 21 and img.shape == (4 * (n + 2 * quiet_zone),) * 2
        q = 4 * quiet_zone  # the quiet zone is white, the code reaches its edge (finder patterns)
        assert img[:q].min() == 255 and img[-q:].min() == 255 and img[:, :q].min() == 255
        assert img[q, q] == 0 and img[q, -q - 1] == 0 and img[-q - 1, q] == 0
        (res,) = decode(img)
        assert res.text == payload
        if payload == "soup_plate":
            assert res.ec_level == DEFAULT_EC[generator]


def test_the_generators_make_different_codes_and_opencv_stays_the_original():
    import cv2

    mods = {g: R.qr_modules("soup_plate", g) for g in R.GENERATORS}
    assert not np.array_equal(mods["opencv"], mods["segno"]) and not np.array_equal(mods["opencv"], mods["qrcode"])
    assert not np.array_equal(mods["segno"], mods["qrcode"])
    enc = cv2.QRCodeEncoder.create()  # the default code is OpenCV's own image, quiet zone included
    for payload in PAYLOADS:
        np.testing.assert_array_equal(R.tag_image(payload, 1), enc.encode(payload))
    # a longer payload: a larger version, from every generator
    long = "a payload too long for a version 1 code"
    assert all(R.qr_modules(long, g).shape[0] > 21 for g in R.GENERATORS)
    assert decode(R.tag_image(long, 4, "qrcode", 4))[0].text == long


def test_a_missing_generator_package_or_an_unknown_generator_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "segno", None)  # import segno -> ImportError
    with pytest.raises(DrgmmInputError, match="needs the Python package 'segno'"):
        R.qr_modules("only-here-uncached", "segno")
    with pytest.raises(DrgmmInputError, match="not one of opencv, segno, qrcode"):
        R.qr_modules("soup_plate", "zint")
    with pytest.raises(DrgmmInputError, match="quiet_zone"):
        R.tag_image("soup_plate", 4, "opencv", -1)


# ------------------------------------------------------------------------------------------- corners
def _edge_points(img: np.ndarray, c: np.ndarray, e: np.ndarray, inward: np.ndarray, m: float) -> tuple:
    """Sub-pixel points of a code's side, from the corner ``c`` (px) along the unit direction ``e``, ``inward``
    the unit direction into the code, ``m`` px per module; from 0.5 to 5 modules along the side (the finder's dark
    outer ring). A near-vertical side is scanned along rows, else along columns. On each scan line the edge between
    the white quiet zone and the dark ring is where the summed darkness of a window says (exact for an area-sampled
    step: the window's dark end + 0.5 - the sum of the darkness fractions)."""
    dark = (255.0 - img.astype(float)) / 255.0
    vertical = abs(e[1]) > abs(e[0])
    a, b = (1, 0) if vertical else (0, 1)  # scan-line coordinate, coordinate along the scan line
    lo, hi = sorted([c[a] + e[a] * 0.5 * m, c[a] + e[a] * 5.0 * m])
    pts = []
    for t in range(int(np.ceil(lo)), int(np.floor(hi)) + 1):
        s = c[b] + e[b] * (t - c[a]) / e[a]
        line = dark[t, :] if vertical else dark[:, t]
        if inward[b] > 0:
            i0, i1 = int(np.floor(s - 1.5 * m)), int(np.ceil(s + 0.35 * m))
            pos = i1 + 0.5 - line[i0:i1 + 1].sum()
        else:
            i0, i1 = int(np.floor(s - 0.35 * m)), int(np.ceil(s + 1.5 * m))
            pos = i0 - 0.5 + line[i0:i1 + 1].sum()
        pts.append((pos, t) if vertical else (t, pos))
    return np.array(pts), vertical


def measure_corner(img: np.ndarray, px: np.ndarray, k: int, n: int) -> np.ndarray:
    """The corner ``k`` (0 TL, 1 TR, 3 BL: the finder patterns' corners) of a code measured in ``img``: the
    crossing of its two sides, each a quadratic fitted to its edge points (a lens bends them). ``px`` (4, 2): the
    expected corners, only used to place the scan windows; ``n`` modules per side."""
    c = px[k]
    fits = {}
    for nb, other in ((px[(k + 1) % 4], px[(k - 1) % 4]), (px[(k - 1) % 4], px[(k + 1) % 4])):
        e = (nb - c) / np.linalg.norm(nb - c)
        pts, vertical = _edge_points(img, c, e, (other - c) / np.linalg.norm(other - c),
                                     np.linalg.norm(nb - c) / n)
        assert len(pts) >= 10
        fits[vertical] = np.polyfit(pts[:, 1], pts[:, 0], 2) if vertical else np.polyfit(pts[:, 0], pts[:, 1], 2)
    assert set(fits) == {True, False}
    x, y = c
    for _ in range(30):  # x = f(y) on the near-vertical side, y = g(x) on the other
        x = np.polyval(fits[True], y)
        y = np.polyval(fits[False], x)
    return np.array([x, y])


PLACEMENTS = (((0.0, 0.0), 0.15), ((0.17, 0.08), -0.3), ((-0.15, -0.06), 1.2))


@pytest.mark.parametrize("generator, quiet_zone, lens", [
    ("opencv", 2, None), ("segno", 8, None), ("qrcode", 2, None), ("qrcode", 8, None),
    ("opencv", 2, "plumb_bob"), ("segno", 4, "rational_polynomial"), ("qrcode", 8, "equidistant")])
def test_code_corners_are_where_the_camera_projects_them(generator, quiet_zone, lens):
    """The code's modules span TagPlacement.size centred on the tag (the quiet zone outside), rows along the tag's
    axes, TL TR BR BL as TagPlacement.corners: the corners measured in the image are camera.project's, within
    0.1 px, through a distorting lens too."""
    cam = overhead(LENSES[lens], lens) if lens else overhead()
    n = R.qr_modules("soup_plate", generator).shape[0]
    worst = 0.0
    for xy, yaw in PLACEMENTS:
        tag = R.flat_tag("soup_plate", np.array(xy), 0.0, 0.06, yaw)
        img = R.render(cam, [tag], noise=0.0, blur=0.0, background=128, generator=generator,
                       quiet_zone=quiet_zone, texture="plain")
        px, _ = cam.project(tag.corners())
        for k in (0, 1, 3):
            worst = max(worst, float(np.linalg.norm(measure_corner(img, px, k, n) - px[k])))
    assert worst < 0.1
    if lens:  # the measurement sees the lens: the pinhole projection is not where the corners are
        tag = R.flat_tag("soup_plate", np.array(PLACEMENTS[1][0]), 0.0, 0.06, PLACEMENTS[1][1])
        img = R.render(cam, [tag], noise=0.0, blur=0.0, background=128, generator=generator,
                       quiet_zone=quiet_zone, texture="plain")
        pin, _ = cam.pinhole.project(tag.corners())
        assert np.linalg.norm(measure_corner(img, pin, 0, n) - pin[0]) > 1.0


def test_the_quiet_zone_lies_outside_the_printed_size():
    """Quiet zones of 2 and 8 modules: the code's own corners do not move; the white sticker grows around them."""
    cam = overhead()
    tag = R.flat_tag("head", np.zeros(2), 0.0, 0.06, 0.0)
    imgs = {q: R.render(cam, [tag], noise=0.0, blur=0.0, background=100, quiet_zone=q, texture="plain")
            for q in (2, 8)}
    px, _ = cam.project(tag.corners())
    for q, img in imgs.items():
        assert np.linalg.norm(measure_corner(img, px, 0, 21) - px[0]) < 0.1
        white = cam.project(tag.corners(margin=2 * q / 21 * 0.9))[0]  # just inside the sticker's corners
        out = cam.project(tag.corners(margin=2 * q / 21 * 1.1))[0]  # just outside
        for w, o in zip(np.round(white).astype(int), np.round(out).astype(int)):
            assert img[w[1], w[0]] == 255 and img[o[1], o[0]] == 100


# ------------------------------------------------------------------------------------------- lens
@pytest.mark.parametrize("model", sorted(LENSES))
def test_lens_maps_are_the_cameras_ideal_pixel_maps(model):
    cam = Camera.looking_at([0, 0, 1], [0.5, 0, 0], 640, 480, 70.0, LENSES[model], model)
    exact_x, exact_y = cam.ideal_pixel_maps
    mx, my = R.lens_maps(cam)
    assert mx.shape == (480, 640) and np.abs(mx - exact_x).max() < 1e-3 and np.abs(my - exact_y).max() < 1e-3
    assert np.abs(exact_x - np.arange(640)).max() > 5  # a real lens: the maps are not the identity


def test_a_distorted_camera_renders_through_its_lens_without_empty_borders():
    cam = Camera.looking_at(FT.SIM_CAMERA_EYE, FT.SIM_CAMERA_TARGET, 1280, 720, 70.0, LENSES["plumb_bob"])
    scene = random_scene(np.random.default_rng(2))
    img = FT.render_feeding_scene(cam, scene, 0, noise=0.0)
    pin = FT.render_feeding_scene(cam.pinhole, scene, 0, noise=0.0)
    assert np.mean(np.abs(img.astype(float) - pin) > 3) > 0.05  # the lens moves what the pinhole sees
    assert {"apple_plate", "soup_plate"} <= {r.text for r in decode(img)}  # (the head's code is marginal: 3.5 px
    # per module, oblique)
    # barrel distortion: the image corners see beyond the pinhole image; the pinhole canvas covers every ray
    canvas, (mx, my) = R._lens_canvas(cam)
    assert canvas.width > 1280 and canvas.height > 720
    assert 0 <= mx.min() and mx.max() <= canvas.width - 1 and 0 <= my.min() and my.max() <= canvas.height - 1
    # ... so a striped table reaches the image corners (a border filled by replication would be constant)
    table = np.array([[0.05, -3.0, 0.0], [3.0, -3.0, 0.0], [3.0, 3.0, 0.0], [0.05, 3.0, 0.0]])  # in front
    striped = R.render(cam, [], noise=0.0, blur=0.0, texture="plain",
                       shapes=[R.Shape(table, 200.0, "stripes", 60.0, 0.012, 0.4)])
    for patch in (striped[:24, :24], striped[:24, -24:], striped[-24:, :24], striped[-24:, -24:]):
        assert np.ptp(patch[0]) > 50 and np.ptp(patch[:, 0]) > 50


# ------------------------------------------------------------------------------------------- light, JPEG
def test_light_gradient_and_jpeg_change_the_image_and_keep_it_decodable():
    cam = overhead()
    tag = R.flat_tag("apple_plate", np.zeros(2), 0.0, 0.06, 0.2)
    kw = dict(noise=2.0, blur=0.8, background=140, texture="wood", texture_seed=3)
    base = R.render(cam, [tag], 5, **kw)
    lit = R.render(cam, [tag], 5, light_gradient=0.4, light_angle=0.0, **kw)
    jp = R.render(cam, [tag], 5, jpeg_quality=50, **kw)
    for img in (base, lit, jp):
        assert [r.text for r in decode(img)] == ["apple_plate"]
    left, right = lit[:, :100].astype(float).mean(), lit[:, -100:].astype(float).mean()
    assert right / left == pytest.approx(1.4 / 0.6, rel=0.1)  # +-40 % from left to right
    diff = np.abs(jp.astype(float) - base)
    assert 0.5 < diff.mean() < 6.0 and diff.max() > 10  # compressed: close, not equal
    np.testing.assert_array_equal(R.jpeg(base, 100).shape, base.shape)
    field = R.light_field(480, 640, 0.3, np.pi / 2)
    assert field.min() == pytest.approx(0.7, abs=1e-5) and field.max() == pytest.approx(1.3, abs=1e-5)
    assert np.allclose(field[:, 0], field[:, -1])  # along image y only
    with pytest.raises(DrgmmInputError, match="JPEG quality"):
        R.jpeg(base, 0)


# ------------------------------------------------------------------------------------------- plates, table
@pytest.mark.parametrize("plate", FT.PLATES)
def test_plate_looks_and_every_one_decodes(plate):
    cam = FT.feeding_camera()
    scene = random_scene(np.random.default_rng(2))
    shapes = FT.feeding_shapes(scene, plate=plate, plate_colour=(30, 60, 220), plate_pattern="stripes",
                               pattern_period=0.01)
    rim, well = shapes[0], shapes[1]
    expected = {"grey": (200.0, 185.0), "white": (250.0, 243.0)}
    if plate in expected:
        assert (rim.grey, well.grey) == expected[plate] and well.pattern is None
    elif plate == "colour":
        assert rim.grey == pytest.approx(0.299 * 30 + 0.587 * 60 + 0.114 * 220) and well.pattern is None
    else:
        assert well.pattern == "stripes" and well.period == 0.01 and well.pattern_grey < 100
    img = FT.render_feeding_scene(cam, scene, 0, noise=1.0, plate=plate, plate_colour=(30, 60, 220),
                                  quiet_zone=2, texture="plain")
    # the ring of the well just outside the sticker: stripes vary, plain wells do not
    c = np.array([*scene.soup_xy, scene.table_z + FT.SIM_PLATE_HEIGHT])
    a = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    ring = c + 0.068 * np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    px = np.round(cam.project(ring)[0]).astype(int)
    values = img[px[:, 1], px[:, 0]].astype(float)
    assert (values.std() > 20) == (plate == "pattern")
    assert {"apple_plate", "soup_plate"} <= {r.text for r in decode(img)}


def test_checks_pattern_and_bad_plate_settings():
    cam = overhead()
    sq = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]])
    img = R.render(cam, [], noise=0.0, blur=0.0, background=0, texture="plain",
                   shapes=[R.Shape(sq, 220.0, "checks", 40.0, 0.04)])
    centre = cam.project(np.array([[0.005, 0.005, 0.0], [0.025, 0.005, 0.0], [0.025, 0.025, 0.0]]))[0]
    v = [float(img[int(round(p[1])), int(round(p[0]))]) for p in centre]
    assert v[0] == pytest.approx(v[2], abs=5) and abs(v[0] - v[1]) > 150  # a check pattern
    with pytest.raises(DrgmmInputError, match="plate look"):
        FT.feeding_shapes(random_scene(np.random.default_rng(0)), plate="glass")
    with pytest.raises(DrgmmInputError, match="shape pattern"):
        R.render(cam, [], shapes=[R.Shape(sq, 200.0, "dots")])


def test_table_textures_differ_reproduce_from_their_seed_and_the_default_is_the_original():
    yy, xx = np.mgrid[0:90, 0:160].astype(np.float32)
    np.testing.assert_array_equal(R.table_texture("sinusoid", 90, 160), 10.0 * np.sin(xx / 37.0) * np.cos(yy / 53.0))
    texs = {k: R.table_texture(k, 90, 160, 4) for k in R.TEXTURES}
    assert not np.any(texs["plain"])
    for k in ("sinusoid", "wood", "cloth"):
        t = texs[k]
        assert t.shape == (90, 160) and t.dtype == np.float32 and 2.0 < t.std() < 15.0 and abs(t.mean()) < 3.0
        np.testing.assert_array_equal(t, R.table_texture(k, 90, 160, 4))  # the seed replays it
        assert not np.array_equal(t, R.table_texture(k, 90, 160, 5))
    assert not np.allclose(texs["wood"], texs["cloth"])
    with pytest.raises(DrgmmInputError, match="table texture"):
        R.table_texture("marble", 10, 10)
