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
always exits 0).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from drgmm_core.tasks.feeding import random_scene  # noqa: E402
from drgmm_core.tasks.feeding import tags as FT  # noqa: E402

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
    cv2.setNumThreads(1)

    from drgmm_ros import conversions as conv  # the node's message conversion (rclpy message types)

    camera = FT.feeding_camera()
    rng = np.random.default_rng(0)
    print(f"perception benchmark: {camera.width}x{camera.height} mono8, 3 QR codes ({FT.SIM_TAG_SIZE * 100:.0f} cm), "
          f"{args.scenes} scenes x {args.frames} frames; {platform.processor() or platform.machine()}, "
          f"OpenCV {cv2.__version__}, 1 thread")
    cv_dets = [cv2.QRCodeDetectorAruco(), cv2.QRCodeDetector()] if hasattr(cv2, "QRCodeDetectorAruco") else \
        [cv2.QRCodeDetector()]
    per = {"A": [], "B": [], "C": []}
    found = {"A": 0, "B": 0, "C": 0}
    total = 0
    errors: list[float] = []
    for s in range(args.scenes):
        scene = random_scene(rng)
        truth = scene.context("soup")
        frames = frames_of(scene, camera, rng, args.frames)
        msgs = [conv.image_to_msg(f, "mono8") for f in frames]
        tracker = FT.feeding_detector()  # A (node settings: full search every 30 frames)
        full = FT.feeding_detector(full_search_every=1)  # B
        for det in (tracker, full):  # warm-up (first decode, caches)
            det.detect(frames[0], camera)
        opencv_multi(frames[0], cv_dets)
        # interleaved rounds of 10 frames: machine noise hits the three alike
        for r0 in range(0, args.frames, 10):
            chunk = range(r0, min(r0 + 10, args.frames))
            t = time.perf_counter()
            for i in chunk:
                d = tracker.detect(conv.image_from_msg(msgs[i]), camera)
                if len(d) == 3:
                    found["A"] += 1
                    ctx = FT.context_from_detections(d, "soup", HEAD_OFFSET)
                    errors.append(float(np.max(np.abs(ctx[:6] - truth[:6]))))
            per["A"].append((time.perf_counter() - t) / len(chunk))
            t = time.perf_counter()
            for i in chunk:
                found["B"] += len(full.detect(frames[i], camera)) == 3
            per["B"].append((time.perf_counter() - t) / len(chunk))
            t = time.perf_counter()
            for i in chunk:
                found["C"] += opencv_multi(frames[i], cv_dets) >= set(FT.TAGS)
            per["C"].append((time.perf_counter() - t) / len(chunk))
            total += len(chunk)
        print(f"  scene {s}: tracker stats {tracker.stats}")
    # ratios per round (interleaved), then the median
    # fps over all frames (the periodic full searches included); per-round times are means over 10 frames
    fps = {k: 1.0 / statistics.fmean(v) for k, v in per.items()}
    ratio_b = statistics.median(b / a for a, b in zip(per["A"], per["B"]))
    ratio_c = statistics.median(c / a for a, c in zip(per["A"], per["C"]))
    names = {"A": "tracking (node pipeline, incl. image_from_msg)", "B": "full-frame decode every frame (ours)",
             "C": "OpenCV detectAndDecodeMulti every frame"}
    print()
    for k in "ABC":
        print(f"  {k}. {names[k]:<50} {fps[k]:7.1f} fps  ({1000 / fps[k]:6.1f} ms/frame), all 3 tags in "
              f"{found[k]}/{total} frames")
    print(f"  speed-up of tracking: {ratio_b:.1f}x vs B, {ratio_c:.1f}x vs C")
    if errors:
        e = np.array(errors) * 1000
        print(f"  context error of A vs ground truth: median {np.median(e):.2f} mm, max {e.max():.2f} mm")
    ok = fps["A"] >= TARGET_FPS and found["A"] == total
    print(f"{'PASS' if ok else 'FAIL'}: tracking at {fps['A']:.0f} fps >= {TARGET_FPS:.0f} fps at 1280x720 "
          f"with 3 codes, all tags in every frame")


if __name__ == "__main__":
    main()
