"""drgmm_core.robot.vision (rendering, the QR-tag detector: read and decode, refine the corners, track; poses by solvePnP) on the simulated
feeding scene of drgmm_core.tasks.feeding.tags (its camera, tags, look, the context from detections): accuracy
against the rendered ground truth over many random scenes, tracking, unknown payloads, missing tags, bad images;
the detector knows only the payloads it is given."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.robot import vision as V
from drgmm_core.errors import DrgmmInputError
from drgmm_core.tasks.feeding import Scene, random_scene
from drgmm_core.tasks.feeding import tags as FT

HEAD_OFFSET = np.array(FT.HEAD_OFFSET)
TOL = 0.005  # the accuracy bound (m)


@pytest.fixture(scope="module")
def camera() -> V.Camera:
    return FT.feeding_camera()


def _frame(camera, scene, rng, yaws=(0.0, 0.0), **kw):
    return FT.render_feeding_scene(camera, scene, rng, yaws=yaws, **kw)


def free_spot(scene: Scene, camera: V.Camera, clearance: float = 0.16) -> np.ndarray:
    """A table point in view, at least ``clearance`` from the plates and the head (for an extra tag)."""
    for x in np.linspace(0.22, 0.9, 35):
        for y in np.linspace(-0.4, 0.4, 41):
            p = np.array([x, y])
            objects = (scene.soup_xy, scene.apple_xy, scene.head_xy)
            if min(np.linalg.norm(p - np.asarray(q)) for q in objects) < clearance:
                continue
            px, _ = camera.project(V.flat_tag("x", p, 0.0, FT.SIM_TAG_SIZE).corners(margin=0.5))
            if px.min() > 20 and px[:, 0].max() < camera.width - 20 and px[:, 1].max() < camera.height - 20:
                return p
    raise AssertionError("no free spot")  # pragma: no cover


def read_all(img) -> list:
    """One reading per payload, at the detector's search scales in turn (what a full search reads)."""
    found: dict = {}
    for scale in V.detector.FULL_SEARCH_SCALES:
        for r in V.detector.read_codes(img, upscale=scale):
            found.setdefault(r.payload, r)
    return list(found.values())


# ------------------------------------------------------------------------------------------ rendering
def test_render_is_reproducible_and_the_scene_is_in_view(camera):
    rng = np.random.default_rng(0)
    scene = random_scene(rng)
    a = _frame(camera, scene, np.random.default_rng(5))
    b = _frame(camera, scene, np.random.default_rng(5))
    c = _frame(camera, scene, np.random.default_rng(6))
    assert a.shape == (720, 1280) and a.dtype == np.uint8
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # every tag of scenes at the corners of the ranges projects inside the image with a margin
    for sx in (0.35, 0.60):
        for hy in (-0.30, 0.30):
            s = Scene((sx, -hy), (sx, hy), (0.85 if sx < 0.5 else 0.70, hy))
            for tag in FT.feeding_tags(s):
                px, depth = camera.project(tag.corners(margin=4 / 21))
                assert np.all(depth > 0)
                assert px.min() > 10 and px[:, 0].max() < 1270 and px[:, 1].max() < 710


def test_refined_code_corners_are_where_the_camera_projects_them(camera):
    """The reader's corners (~1 px) refined from the finder patterns' and the sides' edges: within 0.5 px of the
    projected code corners (median < 0.1 px) in noiseless unblurred frames and with the default blur and noise
    (measured: 0.39 / 0.19 px at most, 0.06 px median; the reader's own corners were off by up to 2.7 px)."""
    rng = np.random.default_rng(1)
    errs, raw = [], []
    for _ in range(6):
        scene = random_scene(rng)
        yaws = rng.uniform(-np.pi, np.pi, 2)
        tags = {t.payload: t for t in FT.feeding_tags(scene, yaws=yaws)}
        for blur, noise in ((0.0, 0.0), (0.6, 2.0)):
            img = _frame(camera, scene, rng, yaws, noise=noise, blur=blur)
            readings = read_all(img)
            assert sorted(r.payload for r in readings) == sorted(FT.TAGS)
            for r in readings:
                true, _ = camera.project(tags[r.payload].corners())
                found = V.detector.refine_corners(img, r, camera)
                assert found is not None and r.modules == 21
                errs.append(np.linalg.norm(found - true, axis=1))
                raw.append(np.linalg.norm(r.corners - true, axis=1))
    errs = np.concatenate(errs)
    assert errs.max() < 0.5 and np.median(errs) < 0.1
    assert np.concatenate(raw).max() > 3 * errs.max()  # the refinement is what makes them exact


def test_the_reader_decodes_the_payload_and_the_code_size():
    """Codes of versions 1 to 4 (21 to 33 modules), read at 6 px per module, frontal: payload and size."""
    camera = V.Camera.looking_at((0.0, 0.0, 0.6), (0.0, 0.001, 0.0), 1280, 720, 60.0)
    for payload, modules in (("head", 21), ("a" * 30, 25), ("b" * 50, 29), ("c" * 70, 33)):
        img = V.render(camera, [V.flat_tag(payload, (0.0, 0.0), 0.0, 0.3)], noise=0.0, blur=0.0)
        readings = V.detector.read_codes(img)
        assert [(r.payload, r.modules) for r in readings] == [(payload, modules)]


# ------------------------------------------------------------------------------------------ detection accuracy
def test_context_within_5mm_over_many_random_scenes(camera):
    """80 random scenes (positions in the feeding ranges, random plate-tag yaw, noise 2, blur 0.6): every tag
    found in the first frame, the context within 5 mm (measured: < 1 mm), the tag orientations within 1.5 deg,
    the choice from the food."""
    rng = np.random.default_rng(3)
    worst, worst_deg = 0.0, 0.0
    for i in range(80):
        scene = random_scene(rng)
        yaws = rng.uniform(-np.pi, np.pi, 2)
        img = _frame(camera, scene, rng, yaws)
        det = FT.feeding_detector()
        dets = det.detect(img, camera)
        assert set(dets) == set(FT.TAGS), f"scene {i}: found {sorted(dets)}"
        food = ("soup", "apple")[i % 2]
        ctx = FT.context_from_detections(dets, food, HEAD_OFFSET)
        truth = scene.context(food)
        assert ctx[6] == truth[6]
        worst = max(worst, float(np.max(np.abs(ctx[:6] - truth[:6]))))
        for tag in FT.feeding_tags(scene, yaws=yaws):
            d = dets[tag.payload]
            assert d.decoded and d.reprojection_error < 0.5
            c = (np.trace(tag.R.T @ d.T_table_tag[:3, :3]) - 1) / 2
            worst_deg = max(worst_deg, float(np.degrees(np.arccos(np.clip(c, -1, 1)))))
    assert worst < TOL, f"worst context error {worst * 1000:.2f} mm"
    assert worst < 0.002  # what it measures here: well inside the bound
    assert worst_deg < 1.5


def test_bgr_and_grey_images_give_the_same_context(camera):
    rng = np.random.default_rng(4)
    scene = random_scene(rng)
    grey = _frame(camera, scene, rng)
    bgr = np.repeat(grey[:, :, None], 3, axis=2)
    a = FT.context_from_detections(FT.feeding_detector().detect(grey, camera), "soup", HEAD_OFFSET)
    b = FT.context_from_detections(FT.feeding_detector().detect(bgr, camera), "soup", HEAD_OFFSET)
    one = FT.context_from_detections(FT.feeding_detector().detect(grey[:, :, None], camera), "soup",
                                    HEAD_OFFSET)
    np.testing.assert_allclose(a, b, atol=1e-9)
    np.testing.assert_allclose(a, one, atol=1e-9)


# ------------------------------------------------------------------------------------------ tracking
def test_tracking_follows_the_tags_without_decoding_and_stays_accurate(camera):
    rng = np.random.default_rng(5)
    scene = random_scene(rng)
    clean = _frame(camera, scene, rng, noise=0.0).astype(np.float32)
    det = FT.feeding_detector(full_search_every=10)
    truth = scene.context("apple")
    for k in range(25):
        img = np.clip(clean + rng.normal(0, 2.0, clean.shape), 0, 255).astype(np.uint8)
        dets = det.detect(img, camera)
        assert set(dets) == set(FT.TAGS)
        periodic = k % 10 == 0
        assert all(d.decoded == periodic for d in dets.values()), k  # tracked between the periodic searches
        ctx = FT.context_from_detections(dets, "apple", HEAD_OFFSET)
        assert np.max(np.abs(ctx[:6] - truth[:6])) < TOL
    assert det.stats["tracked"] == 3 * (25 - 3)
    assert det.stats["full_searches"] == 3 and det.stats["refine_failures"] == 0


def test_a_new_scene_is_found_again_and_swapped_tags_are_not_confused(camera):
    """Every tracked tag is decoded again in its region of interest: when the plates swap places, each is read
    under its own payload at its new place in the same frame, never tracked under the other's."""
    rng = np.random.default_rng(6)
    a = random_scene(rng)
    swapped = Scene(a.apple_xy, a.soup_xy, a.head_xy)
    moved = random_scene(rng)
    det = FT.feeding_detector(full_search_every=0)  # no periodic search: only tracking and recovery
    for scene in (a, a, swapped, swapped, moved, moved):
        dets = det.detect(_frame(camera, scene, rng), camera)
        assert set(dets) == set(FT.TAGS)
        ctx = FT.context_from_detections(dets, "soup", HEAD_OFFSET)
        assert np.max(np.abs(ctx[:6] - scene.context("soup")[:6])) < TOL


def test_a_lost_tag_is_recovered_near_its_last_position(camera):
    rng = np.random.default_rng(7)
    scene = random_scene(rng)
    det = FT.feeding_detector(full_search_every=0)
    full = _frame(camera, scene, rng)
    assert set(det.detect(full, camera)) == set(FT.TAGS)
    # the head is hidden for one frame (the tag is not rendered): no head detection, no context
    no_head = V.render(camera, FT.feeding_tags(scene)[:2], rng, shapes=FT.feeding_shapes(scene), background=135)
    dets = det.detect(no_head, camera)
    assert set(dets) == {"soup_plate", "apple_plate"}
    assert FT.context_from_detections(dets, "soup", HEAD_OFFSET) is None
    # back in view: found again (full-frame search, the head is no longer tracked)
    dets = det.detect(_frame(camera, scene, rng), camera)
    assert set(dets) == set(FT.TAGS) and dets["head"].decoded


# ---------------------------------------------------------------------------------- unknown payloads, bad images
def test_unknown_payloads_are_reported_and_ignored(camera):
    rng = np.random.default_rng(8)
    scene = random_scene(rng)
    spot = free_spot(scene, camera)
    extra = [V.flat_tag("spoon", spot, 0.0, FT.SIM_TAG_SIZE, 0.4)]
    det = FT.feeding_detector()
    dets = det.detect(_frame(camera, scene, rng, extra_tags=extra), camera)
    assert set(dets) == set(FT.TAGS)
    assert det.unknown_payloads == {"spoon"}
    ctx = FT.context_from_detections(dets, "soup", HEAD_OFFSET)
    assert np.max(np.abs(ctx[:6] - scene.context("soup")[:6])) < TOL
    # an unknown code alone: nothing detected
    det2 = FT.feeding_detector()
    alone = V.render(camera, extra, rng)
    assert det2.detect(alone, camera) == {} and det2.unknown_payloads == {"spoon"}


@pytest.mark.parametrize("image", [
    np.zeros((0, 0), np.uint8), np.zeros((720, 0), np.uint8), np.zeros((2, 3, 4, 5), np.uint8),
    np.zeros(10, np.uint8)], ids=["empty", "no-columns", "4-d", "1-d"])
def test_malformed_arrays_raise_a_clear_input_error(camera, image):
    with pytest.raises(DrgmmInputError, match="image"):
        V.TagDetector(FT.TAGS).detect(image, camera)


@pytest.mark.parametrize("kind", ["black", "white", "noise", "tiny", "stripes", "bgra"])
def test_images_without_tags_give_no_detection_and_no_error(camera, kind):
    rng = np.random.default_rng(9)
    img = {"black": np.zeros((720, 1280), np.uint8), "white": np.full((720, 1280), 255, np.uint8),
           "noise": rng.integers(0, 256, (720, 1280), dtype=np.uint8), "tiny": np.full((5, 7), 128, np.uint8),
           "stripes": np.tile((np.arange(1280) // 16 % 2 * 255).astype(np.uint8), (720, 1)),
           "bgra": rng.integers(0, 256, (720, 1280, 4), dtype=np.uint8)}[kind]
    det = FT.feeding_detector()
    for _ in range(2):
        assert det.detect(img, camera) == {}
    assert FT.context_from_detections({}, "soup") is None


def test_context_needs_a_known_food(camera):
    with pytest.raises(DrgmmInputError, match="food"):
        FT.context_from_detections({}, "banana")


def test_a_tag_behind_the_camera_is_not_drawn(camera):
    behind = V.flat_tag("head", camera.T_table_cam[:2, 3] - [0.5, 0.0], 0.0, 0.1)
    img = V.render(camera, [behind], noise=0.0, blur=0.0)
    assert img.max() < 200  # no white sticker anywhere


# ---------------------------------------------------------------------------------- a generic detector
def test_the_detector_finds_the_payloads_it_is_given_and_only_those(camera):
    """Vision knows no task: a detector of other payloads finds them (poses from the rendered ground truth) and
    reports the feeding tags in the same frame as unknown."""
    rng = np.random.default_rng(10)
    scene = random_scene(rng)
    spot = free_spot(scene, camera)
    cup = V.flat_tag("cup", spot, 0.0, FT.SIM_TAG_SIZE, 0.7)
    img = FT.render_feeding_scene(camera, scene, rng, extra_tags=[cup])
    det = V.TagDetector(["cup"], FT.SIM_TAG_SIZE)
    dets = det.detect(img, camera)
    assert set(dets) == {"cup"} and det.unknown_payloads == set(FT.TAGS)
    np.testing.assert_allclose(dets["cup"].T_table_tag[:3, 3], cup.centre, atol=0.003)
    # sizes per payload: the pose scales with the declared size
    half = V.TagDetector(["cup"], {"cup": FT.SIM_TAG_SIZE / 2}).detect(img, camera)
    cam = camera.T_table_cam[:3, 3]
    np.testing.assert_allclose(half["cup"].T_table_tag[:3, 3] - cam, 0.5 * (cup.centre - cam), atol=0.003)


def test_the_detector_refuses_bad_settings():
    with pytest.raises(DrgmmInputError, match="payload"):
        V.TagDetector([])
    with pytest.raises(DrgmmInputError, match="sequence"):
        V.TagDetector("head")  # one string, not a sequence of payloads
    with pytest.raises(DrgmmInputError, match="size"):
        V.TagDetector(["cup", "fork"], {"cup": 0.05})
    assert V.TagDetector(["cup", "cup", "fork"]).payloads == ("cup", "fork")
    # payloads that differ by one character are told apart: each is decoded, not matched against a pattern
    assert V.TagDetector(["fc", "hc"]).payloads == ("fc", "hc")


def test_vision_knows_nothing_of_the_feeding_world():
    import inspect
    import re

    src = inspect.getsource(V)
    assert not re.search(r"\b(soup|apple|head|plate|mouth|feeding)\b", src.split('"""', 2)[2].lower())
    assert "tasks" not in {m.split(".")[0] for m in re.findall(r"^from \.\.(\w+)", src, re.M)}


def test_feeding_tags_are_the_scene_objects(camera):
    """Each object's tag is where the world puts it: plate tags at the plate centres, the head tag above the
    mouth facing the robot, so the context from perfect detections is the scene's."""
    scene = Scene((0.45, 0.12), (0.52, -0.15), (0.78, 0.05))
    tags = {t.payload: t for t in FT.feeding_tags(scene)}
    assert set(tags) == set(FT.TAGS) == set(FT.TAG_OF.values())
    np.testing.assert_allclose(tags[FT.TAG_OF["soup"]].centre[:2], scene.soup_xy)
    np.testing.assert_allclose(tags[FT.TAG_OF["apple"]].centre[:2], scene.apple_xy)
    head = tags[FT.TAG_OF["head"]]
    np.testing.assert_allclose(head.R[:, 2], scene.face_normal, atol=1e-12)

    def det(t):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = t.R, t.centre
        return V.Detection(t.payload, np.zeros((4, 2)), np.eye(4), T, 0.0, True)

    for food in ("soup", "apple", 1, 2):
        ctx = FT.context_from_detections({p: det(t) for p, t in tags.items()}, food, FT.HEAD_OFFSET)
        np.testing.assert_allclose(ctx, scene.context(food), atol=1e-12)


# ---------------------------------------------------------------------------------- printed codes, varied scenes
def test_varied_printed_codes_give_the_context_within_5mm_and_never_a_wrong_tag():
    """Issue 9's target on fixed seeds: 1280 x 720 frames of 10 cm codes of three generators, quiet zones 2-8,
    white / grey / coloured / patterned plates, textures, blur 0.4-1.5 px, noise, light gradients, JPEG and lenses
    (drgmm_core.sim.camera.varied_look, a random lens): >= 95 % of the frames give all three positions within
    5 mm (white plates among them), no frame a tag more than 5 cm from where it is (measured here: 58 of 60 frames,
    18 of them on white plates; benchmarks/bench_perception.py: 99.8 % of 400)."""
    import dataclasses

    from drgmm_core.sim.camera import CameraSimulator, mild_distortion, varied_look

    rng = np.random.default_rng(91)
    good = frames = white = 0
    for s in range(20):
        look = dataclasses.replace(varied_look(rng), tag_size=0.10)
        model = ("none", "plumb_bob", "rational_polynomial", "equidistant")[s % 4]
        camera = FT.feeding_camera() if model == "none" else V.Camera.looking_at(
            np.array(FT.SIM_CAMERA_EYE), np.array(FT.SIM_CAMERA_TARGET), 1280, 720, FT.SIM_CAMERA_FOV_X,
            dist=mild_distortion(rng, model), model=model)
        sim = CameraSimulator(camera, seed=500 + s, look=look)
        ep = sim.new_episode()
        tags = {t.payload: t for t in FT.feeding_tags(ep.scene, 0.10, look.plate_height, look.head_tag_above_mouth,
                                                      ep.yaws)}
        det = FT.feeding_detector(0.10)
        for _ in range(3):
            dets = det.detect(sim.frame(), camera)
            for p, d in dets.items():
                assert np.linalg.norm(d.T_table_tag[:3, 3] - tags[p].centre) < 0.05, (s, p, look)
            ctx = FT.context_from_detections(dets, "soup", HEAD_OFFSET)
            ok = ctx is not None and np.max(np.abs(ctx[:6] - ep.scene.context("soup")[:6])) < TOL
            good += ok
            white += ok and look.plate == "white"
            frames += 1
    assert good >= 0.95 * frames, f"{good} of {frames} frames within 5 mm"
    assert white > 0
