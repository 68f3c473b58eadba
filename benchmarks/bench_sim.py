"""What the simulators cost, against peers measured in the same run (they used to be timed inside unit tests).

Run:  .venv/bin/python benchmarks/bench_sim.py [--rounds 7]

1. The simulated camera: one clean render of the feeding scene with a varied look (segno codes, wood texture,
   pattern plates, blur, light gradient) against the default look, and the noise + JPEG of one frame against the
   clean render it starts from.
2. The simulated executor: scoring one 100-waypoint joint path (``FeedingExecutor.execute``: forward kinematics of
   the path and the reward's terms) against the batch forward kinematics of the same path alone.

Every figure is the median over ``--rounds`` interleaved rounds; ratios are medians of the per-round ratios.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Callable

import numpy as np

from drgmm_core.threads import configure_blas


def _seconds(fn: Callable[[], object], number: int) -> float:
    t0 = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - t0) / number


def compare(name: str, a: Callable[[], object], b: Callable[[], object], rounds: int, number: int) -> None:
    """Print the median seconds of ``a`` and ``b`` and the median per-round ratio a / b."""
    a(), b()  # warm-up
    ta, tb = [], []
    for _ in range(rounds):
        ta.append(_seconds(a, number))
        tb.append(_seconds(b, number))
    ratio = statistics.median(x / y for x, y in zip(ta, tb))
    print(f"{name:58s} {statistics.median(ta) * 1e3:9.2f} ms  vs {statistics.median(tb) * 1e3:9.2f} ms"
          f"  ratio {ratio:6.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args(argv)
    configure_blas()

    from drgmm_core.robot.kinematics import BatchForwardKinematics
    from drgmm_core.sim import CameraSimulator, SceneLook
    from drgmm_core.tasks.feeding import FeedingExecutor
    from drgmm_core.tasks.feeding.tags import feeding_camera
    from drgmm_core.tasks.feeding.world import random_scene

    cam = feeding_camera()
    varied = CameraSimulator(cam, seed=1, look=SceneLook(generator="segno", quiet_zone=6, plate="pattern",
                                                         texture="wood", texture_seed=4, blur=1.0,
                                                         light_gradient=0.3, jpeg_quality=60, noise=3.0))
    plain = CameraSimulator(cam, seed=1)

    def render(sim):
        def run():
            sim.new_episode()
            return sim.clean()
        return run

    compare("camera: clean render, varied look / default look", render(varied), render(plain), args.rounds, 1)
    varied.new_episode()
    varied.clean()
    compare("camera: noise + JPEG of a frame / its clean render", varied.frame, render(varied), args.rounds, 1)

    ex = FeedingExecutor()
    rng = np.random.default_rng(0)
    scene = random_scene(rng)
    q0 = np.asarray(ex.robot.q_home, float)
    Q = q0 + 0.1 * np.sin(np.linspace(0, np.pi, 100))[:, None] * rng.normal(size=q0.size)
    t = np.linspace(0.0, 10.0, 100)
    fk = BatchForwardKinematics(ex.robot)
    compare("executor: score a 100-point path / its batch FK alone", lambda: ex.execute(scene, "soup", ex.joint_names,
            t, Q), lambda: fk(Q), args.rounds, 20)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
