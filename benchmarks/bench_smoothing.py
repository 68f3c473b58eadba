"""What the self-motion smoothing of stretched joint paths changes (Clik.smooth_path, docs/derivations.md 8).

Run:  .venv/bin/python benchmarks/bench_smoothing.py [--n 200] [--seed 7] [--models feeding feeding_mistaught]

For each shipped model and each mode (mean; sample, the demo's exploration), the same ``--n`` random feeding scenes
(both foods) go through ``Policy.act`` twice, with ``smooth_iterations=0`` (the path timed as the IK left it) and
with the default: printed per arm of the comparison are the refusals by reason, the motions stretched past the
nominal duration, their mean duration, how many requests were smoothed and the smoothing's median time, and the
ratio of the two arms' total request time (timings here are noisy: read the ratio, not the milliseconds).
Changes its process (``main``): BLAS on one thread (``drgmm_core.threads.configure_blas(1)``).
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np


def run_arm(model, robot, contexts, mode: str, smooth: int) -> dict:
    from drgmm_core.robot.policy import Policy, PolicySettings

    pol = Policy(model, robot, PolicySettings(mode=mode, smooth_iterations=smooth))
    pol.act(contexts[0], index=0)  # warm-up (the decoder cache, scipy's first import)
    t0 = time.perf_counter()
    acts = [pol.act(c, index=i) for i, c in enumerate(contexts)]
    wall = time.perf_counter() - t0
    ok = [a for a in acts if a.ok]
    nominal = pol.settings.duration
    stretched = [a.times[-1] for a in ok if a.times[-1] > nominal * (1 + 1e-9)]
    smooth_ms = [a.timings["smooth_ms"] for a in acts if "smooth_ms" in a.timings]
    return {"refused": collections.Counter(a.reason for a in acts if not a.ok), "acted": len(ok),
            "stretched": len(stretched), "stretched_mean_s": float(np.mean(stretched)) if stretched else nominal,
            "smoothed": len(smooth_ms), "smooth_ms_p50": float(np.median(smooth_ms)) if smooth_ms else 0.0,
            "wall": wall}


def main() -> None:
    from drgmm_core.threads import configure_blas

    configure_blas(1)
    from drgmm_core.experiments.shipped import path_of
    from drgmm_core.model import DrGmmModel
    from drgmm_core.tasks.feeding import feeding_robot, random_scene

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=200, help="scenes per arm")
    p.add_argument("--seed", type=int, default=7, help="seed of the scenes")
    p.add_argument("--models", nargs="+", default=["feeding", "feeding_mistaught"], help="shipped model names")
    a = p.parse_args()
    robot = feeding_robot()
    rng = np.random.default_rng(a.seed)
    contexts = np.array([random_scene(rng).context(("soup", "apple")[i % 2]) for i in range(a.n)])
    print(f"{a.n} random feeding scenes (seed {a.seed}); nominal duration 10 s, max_duration 30 s, 5 rad/s^2")
    for name in a.models:
        model = DrGmmModel.load(path_of(name))
        for mode in ("mean", "sample"):
            off = run_arm(model, robot, contexts, mode, 0)
            on = run_arm(model, robot, contexts, mode, 8)
            for label, r in (("no smoothing", off), ("smoothing", on)):
                refused = ", ".join(f"{k} {v}" for k, v in sorted(r["refused"].items())) or "none"
                print(f"{name:18s} {mode:6s} {label:12s}: acted {r['acted']}/{a.n}; refused: {refused}; "
                      f"stretched {r['stretched']} (mean {r['stretched_mean_s']:.1f} s); smoothed {r['smoothed']} "
                      f"(median {r['smooth_ms_p50']:.0f} ms)", flush=True)
            print(f"{name:18s} {mode:6s} total request time, smoothing / none: {on['wall'] / off['wall']:.2f}",
                  flush=True)


if __name__ == "__main__":
    main()
