"""Benchmark of the perception on varied scenes: our detector against OpenCV's two QR decoders, in the same run.

Run:  .venv/bin/python benchmarks/bench_perception.py [--scenes 40] [--frames 10] [--quick]

Scenes (drgmm_core.sim.camera): a random feeding scene with a varied look (``varied_look``: codes of three
generators, quiet zones 2-8 modules, white / grey / coloured / patterned plates, table textures, blur 0.4-1.5 px,
noise 1-5, light gradients up to 40 %, JPEG 50-95 or none) and 10 cm codes (the issue's geometry: camera 1.1 m above
the robot base), seen by the default camera pose with a random lens (none, plumb_bob, rational_polynomial or
equidistant, ``mild_distortion``), at 1280 x 720 and, in a second set, 640 x 480. Each scene gives ``--frames``
frames (fresh noise and JPEG per frame: a camera on a tripod).

Per set, measured on the same frames (wall clock, one thread, interleaved per scene):

A. ``TagDetector`` as perception_node runs it (read in the whole frame once, then tracked in regions of interest,
   a full search every 30 frames): frames with all three contexts positions within 5 mm of the truth, frames with a
   wrong tag (a payload detected more than 5 cm from where that tag is), mean time per frame (fps);
B. OpenCV ``QRCodeDetector.detectAndDecodeMulti`` on each frame: codes decoded per frame (of 3), time per frame;
C. OpenCV ``QRCodeDetectorAruco.detectAndDecodeMulti`` likewise.

Then the size the codes must be printed: frames of the default camera at 1280 x 720 with codes of 4 to 12 cm (blur
0.6 and 1.0), the modules per pixel of the plate codes against the fraction of frames in which our detector gives
all three positions within 5 mm.

Targets (issue 9): >= 95 % of 1280 x 720 frames within 5 mm, no wrong tag, >= 15 fps at 1280 x 720 (PASS / FAIL
lines; the script always exits 0). One BLAS thread, one OpenCV thread.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time

import cv2
import numpy as np

from drgmm_core.robot.vision import Camera
from drgmm_core.sim.camera import CameraSimulator, SceneLook, mild_distortion, varied_look
from drgmm_core.tasks.feeding import tags as FT
from drgmm_core.threads import configure_blas

TARGET_RATE, TARGET_FPS, TOL, WRONG = 0.95, 15.0, 0.005, 0.05
TAG_SIZE = 0.10
HEAD_OFFSET = np.array(FT.HEAD_OFFSET)


def scene_camera(rng: np.random.Generator, width: int, height: int) -> Camera:
    """The default camera pose at ``width`` x ``height`` with a random lens (none 1/4)."""
    if rng.random() < 0.25:
        return FT.feeding_camera(width=width, height=height)
    model = ("plumb_bob", "rational_polynomial", "equidistant")[int(rng.integers(3))]
    return Camera.looking_at(np.array(FT.SIM_CAMERA_EYE), np.array(FT.SIM_CAMERA_TARGET), width, height,
                             FT.SIM_CAMERA_FOV_X, dist=mild_distortion(rng, model), model=model)


def opencv_decoded(det, img: np.ndarray) -> int:
    ok, texts, _pts, _ = det.detectAndDecodeMulti(img)
    return len({t for t in texts if t in FT.TAGS}) if ok else 0


def evaluate(dets: dict, scene, look_tags: dict) -> tuple[bool, bool]:
    """(all three positions within TOL, a wrong tag) of one frame's detections."""
    wrong = any(np.linalg.norm(d.T_table_tag[:3, 3] - look_tags[p].centre) > WRONG for p, d in dets.items())
    ctx = FT.context_from_detections(dets, "soup", HEAD_OFFSET)
    good = ctx is not None and float(np.max(np.abs(ctx[:6] - scene.context("soup")[:6]))) < TOL
    return good, wrong


def run_set(width: int, height: int, n_scenes: int, n_frames: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    cv_b, cv_c = cv2.QRCodeDetector(), cv2.QRCodeDetectorAruco()
    out = {"frames": 0, "good": 0, "wrong": 0, "t_a": 0.0, "t_b": 0.0, "t_c": 0.0, "dec_b": 0, "dec_c": 0,
           "dec_a": 0, "bad_scenes": []}
    for s in range(n_scenes):
        look = dataclasses.replace(varied_look(rng), tag_size=TAG_SIZE)
        camera = scene_camera(rng, width, height)
        sim = CameraSimulator(camera, seed=seed * 1000 + s, look=look)
        ep = sim.new_episode()
        tags = {t.payload: t for t in FT.feeding_tags(ep.scene, TAG_SIZE, look.plate_height,
                                                      look.head_tag_above_mouth, ep.yaws)}
        frames = [sim.frame() for _ in range(n_frames)]
        det = FT.feeding_detector(TAG_SIZE)
        good = 0
        t = time.perf_counter()
        results = [det.detect(f, camera) for f in frames]
        out["t_a"] += time.perf_counter() - t
        for dets in results:
            g, w = evaluate(dets, ep.scene, tags)
            good += g
            out["wrong"] += w
            out["dec_a"] += len(dets)
        t = time.perf_counter()
        out["dec_b"] += sum(opencv_decoded(cv_b, f) for f in frames)
        out["t_b"] += time.perf_counter() - t
        t = time.perf_counter()
        out["dec_c"] += sum(opencv_decoded(cv_c, f) for f in frames)
        out["t_c"] += time.perf_counter() - t
        out["frames"] += n_frames
        out["good"] += good
        if good < n_frames:
            out["bad_scenes"].append((s, good, look.generator, look.quiet_zone, look.plate, round(look.blur, 2),
                                      look.jpeg_quality, camera.model if camera.distorted else "none"))
    return out


def print_set(name: str, r: dict) -> None:
    n = r["frames"]
    print(f"\n{name}: {n} frames")
    print(f"  A. ours (tracking)           {100 * r['good'] / n:5.1f} % frames all 3 within 5 mm, "
          f"{r['wrong']} wrong tags, {r['dec_a'] / n:.2f} codes/frame, {1e3 * r['t_a'] / n:6.1f} ms/frame "
          f"({n / r['t_a']:.0f} fps)")
    print(f"  B. QRCodeDetector            {r['dec_b'] / n:.2f} codes/frame decoded, {1e3 * r['t_b'] / n:6.1f} ms/frame")
    print(f"  C. QRCodeDetectorAruco       {r['dec_c'] / n:.2f} codes/frame decoded, {1e3 * r['t_c'] / n:6.1f} ms/frame")
    print(f"  time ratios: B/A {r['t_b'] / r['t_a']:.1f}, C/A {r['t_c'] / r['t_a']:.1f}")
    for b in r["bad_scenes"]:
        print(f"    scene {b[0]}: {b[1]} good frames; generator {b[2]}, quiet zone {b[3]}, plate {b[4]}, blur {b[5]}, "
              f"jpeg {b[6]}, lens {b[7]}")


def size_sweep(n_scenes: int, seed: int) -> None:
    """Modules per pixel against success, default camera 1280 x 720, blur 0.6 and 1.0, no lens."""
    camera = FT.feeding_camera()
    print("\nprint size (default camera 1280x720, 1.1 m above the base; px/module of the plate codes, median):")
    for blur in (0.6, 1.0):
        for size in (0.04, 0.05, 0.06, 0.08, 0.10, 0.12):
            rng = np.random.default_rng(seed)
            good, ppm = 0, []
            for s in range(n_scenes):
                look = SceneLook(tag_size=size, blur=blur)
                sim = CameraSimulator(camera, seed=seed * 1000 + s, look=look)
                ep = sim.new_episode()
                tags = {t.payload: t for t in FT.feeding_tags(ep.scene, size, yaws=ep.yaws)}
                for p in ("soup_plate", "apple_plate"):
                    px, _ = camera.project(tags[p].corners())
                    ppm.append(np.mean(np.linalg.norm(np.diff(np.vstack([px, px[:1]]), axis=0), axis=1)) / 21)
                dets = FT.feeding_detector(size).detect(sim.frame(), camera)
                good += evaluate(dets, ep.scene, tags)[0]
            _ = rng
            print(f"  blur {blur}: {100 * size:4.0f} cm codes, {np.median(ppm):4.1f} px/module: "
                  f"{100 * good / n_scenes:5.1f} % of frames within 5 mm")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=40, help="varied scenes per set (default 40)")
    ap.add_argument("--frames", type=int, default=10, help="frames per scene (default 10)")
    ap.add_argument("--quick", action="store_true", help="8 scenes x 5 frames, a short size sweep")
    a = ap.parse_args()
    if a.quick:
        a.scenes, a.frames = 8, 5
    configure_blas(1)
    cv2.setNumThreads(1)
    print(f"perception benchmark: {a.scenes} varied scenes x {a.frames} frames per set, 10 cm codes; "
          f"{platform.processor() or platform.machine()}, OpenCV {cv2.__version__}, 1 thread")
    hd = run_set(1280, 720, a.scenes, a.frames, seed=1)
    print_set("1280x720", hd)
    vga = run_set(640, 480, a.scenes, a.frames, seed=2)
    print_set("640x480", vga)
    size_sweep(max(6, a.scenes // 2), seed=3)
    rate, fps = hd["good"] / hd["frames"], hd["frames"] / hd["t_a"]
    print(f"\n{'PASS' if rate >= TARGET_RATE else 'FAIL'}: {100 * rate:.1f} % of 1280x720 frames within 5 mm "
          f"(target {100 * TARGET_RATE:.0f} %)")
    print(f"{'PASS' if hd['wrong'] + vga['wrong'] == 0 else 'FAIL'}: {hd['wrong'] + vga['wrong']} wrong tags")
    print(f"{'PASS' if fps >= TARGET_FPS else 'FAIL'}: {fps:.0f} fps at 1280x720 with tracking "
          f"(target {TARGET_FPS:.0f})")


if __name__ == "__main__":
    main()
