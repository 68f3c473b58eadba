"""Benchmark of the perception pipeline at 1280 x 720 with the three QR codes of the feeding scene.

Run:  .venv/bin/python benchmarks/bench_perception.py [--frames 150] [--scenes 3] [--quick]

Frames come from the simulated camera (drgmm_core.tasks.feeding.tags.render_feeding_scene, default camera, noise 2,
blur 0.6): one noiseless render per scene and fresh Gaussian noise per frame, so every frame is a new image of a
static scene, as a camera on a tripod delivers it. Measured per frame (wall clock, one thread, after warm-up, in
interleaved rounds of 10 frames; fps = frames / total time, periodic full searches included; ratios = median of
the per-round ratios):

A. ``TagDetector`` as the node runs it: decode once, then track the sticker edges (verify the modules), a full
   search every 30 frames (``full_search_every``) — plus the message conversion the node does
   (``image_from_msg`` of a mono8 sensor_msgs/Image);
B. the same detector with a full-frame decode on every frame (no tracking: ``full_search_every=1``);
C. OpenCV's own multi-code decoder on every frame (``QRCodeDetectorAruco`` then ``QRCodeDetector``
   ``detectAndDecodeMulti``, what a straightforward node would do; its corners are not refined).

Printed: frames per second of each, the ratios A/B and A/C (speed-up from tracking), how often each found all
three tags, and the context error of A against the ground truth. Target: A >= 15 fps (PASS/FAIL line; the script
always exits 0). The script runs BLAS on one thread (``drgmm_core.threads.configure_blas(1)``) and OpenCV on one.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import cv2
import numpy as np

from drgmm_core.tasks.feeding import random_scene
from drgmm_core.tasks.feeding import tags as FT
from drgmm_core.threads import configure_blas

TARGET_FPS = 15.0
HEAD_OFFSET = np.array(FT.HEAD_OFFSET)


def frames_of(scene, camera, rng, n: int) -> list[np.ndarray]:
    clean = FT.render_feeding_scene(camera, scene, rng, noise=0.0).astype(np.float32)
    return [np.clip(clean + rng.normal(0, 2.0, clean.shape), 0, 255).astype(np.uint8) for _ in range(n)]


def opencv_multi(img: np.ndarray, detectors) -> set[str]:
    found: set[str] = set()
    for det in detectors:
        ok, texts, _pts, _ = det.detectAndDecodeMulti(img)
        if ok:
            found |= {t for t in texts if t}
        if found >= set(FT.TAGS):
            break
    return found


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=150, help="frames per scene and method (default 150)")
    ap.add_argument("--scenes", type=int, default=3, help="random scenes (default 3)")
    ap.add_argument("--quick", action="store_true", help="30 frames, 2 scenes")
    args = ap.parse_args()
    if args.quick:
        args.frames, args.scenes = 30, 2
    configure_blas(1)
    cv2.setNumThreads(1)

    camera = FT.feeding_camera()
    rng = np.random.default_rng(0)
    print(f"perception benchmark: {camera.width}x{camera.height} mono8, 3 QR codes ({FT.SIM_TAG_SIZE * 100:.0f} cm), "
          f"{args.scenes} scenes x {args.frames} frames; {platform.processor() or platform.machine()}, "
          f"OpenCV {cv2.__version__}, 1 thread")
    cv_dets = [cv2.QRCodeDetectorAruco(), cv2.QRCodeDetector()] if hasattr(cv2, "QRCodeDetectorAruco") else \
        [cv2.QRCodeDetector()]
    m = Measurements()
    for s in range(args.scenes):
        stats = measure_scene(random_scene(rng), camera, rng, args.frames, cv_dets, m)
        print(f"  scene {s}: tracker stats {stats}")
    report(m)


class Measurements:
    """Per-round mean times (s / frame) of the three methods, frames with all three tags found, context errors."""

    def __init__(self) -> None:
        self.per: dict[str, list[float]] = {"A": [], "B": [], "C": []}
        self.found = {"A": 0, "B": 0, "C": 0}
        self.total = 0
        self.errors: list[float] = []


def measure_scene(scene, camera, rng, n_frames: int, cv_dets, m: Measurements) -> dict[str, int]:
    """Time the three methods on ``n_frames`` frames of ``scene`` in interleaved rounds of 10 frames (machine
    noise hits the three alike); returns the tracker's stats."""
    from drgmm_ros import conversions as conv  # the node's message conversion (rclpy message types)

    truth = scene.context("soup")
    frames = frames_of(scene, camera, rng, n_frames)
    msgs = [conv.image_to_msg(f, "mono8") for f in frames]
    tracker = FT.feeding_detector()  # A (node settings: full search every 30 frames)
    full = FT.feeding_detector(full_search_every=1)  # B
    for det in (tracker, full):  # warm-up (first decode, caches)
        det.detect(frames[0], camera)
    opencv_multi(frames[0], cv_dets)
    for r0 in range(0, n_frames, 10):
        chunk = range(r0, min(r0 + 10, n_frames))
        t = time.perf_counter()
        for i in chunk:
            d = tracker.detect(conv.image_from_msg(msgs[i]), camera)
            if len(d) == 3:
                m.found["A"] += 1
                ctx = FT.context_from_detections(d, "soup", HEAD_OFFSET)
                m.errors.append(float(np.max(np.abs(ctx[:6] - truth[:6]))))
        m.per["A"].append((time.perf_counter() - t) / len(chunk))
        t = time.perf_counter()
        for i in chunk:
            m.found["B"] += len(full.detect(frames[i], camera)) == 3
        m.per["B"].append((time.perf_counter() - t) / len(chunk))
        t = time.perf_counter()
        for i in chunk:
            m.found["C"] += opencv_multi(frames[i], cv_dets) >= set(FT.TAGS)
        m.per["C"].append((time.perf_counter() - t) / len(chunk))
        m.total += len(chunk)
    return tracker.stats


def report(m: Measurements) -> None:
    """Print fps, speed-ups, context error and the PASS / FAIL line."""
    # fps over all frames (the periodic full searches included); per-round times are means over 10 frames;
    # ratios per round (interleaved), then the median
    fps = {k: 1.0 / statistics.fmean(v) for k, v in m.per.items()}
    ratio_b = statistics.median(b / a for a, b in zip(m.per["A"], m.per["B"]))
    ratio_c = statistics.median(c / a for a, c in zip(m.per["A"], m.per["C"]))
    names = {"A": "tracking (node pipeline, incl. image_from_msg)", "B": "full-frame decode every frame (ours)",
             "C": "OpenCV detectAndDecodeMulti every frame"}
    print()
    for k in "ABC":
        print(f"  {k}. {names[k]:<50} {fps[k]:7.1f} fps  ({1000 / fps[k]:6.1f} ms/frame), all 3 tags in "
              f"{m.found[k]}/{m.total} frames")
    print(f"  speed-up of tracking: {ratio_b:.1f}x vs B, {ratio_c:.1f}x vs C")
    if m.errors:
        e = np.array(m.errors) * 1000
        print(f"  context error of A vs ground truth: median {np.median(e):.2f} mm, max {e.max():.2f} mm")
    ok = fps["A"] >= TARGET_FPS and m.found["A"] == m.total
    print(f"{'PASS' if ok else 'FAIL'}: tracking at {fps['A']:.0f} fps >= {TARGET_FPS:.0f} fps at 1280x720 "
          f"with 3 codes, all tags in every frame")


if __name__ == "__main__":
    main()
