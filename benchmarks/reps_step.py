"""How far one REPS-weighted update moves a Gaussian's mean with few rollouts (docs/learning.md, issue 11).

Run:  .venv/bin/python benchmarks/reps_step.py [--rho 0.56] [--trials 2000] [--seed 0]

Each trial draws n standard normal explorations z_j and rewards R_j = rho z_j + sqrt(1 - rho^2) xi_j (a linear
reward of correlation rho with the explored coordinate plus everything else), weights them by episodic REPS
(``policy_search.reps_weights``, KL bound epsilon) and takes the weighted mean of z: the update's step in units of
the exploration's standard deviation. Printed per epsilon and n: the mean step and its standard deviation over
the trials, and the large-sample value sqrt(2 epsilon) rho.
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv: list[str] | None = None) -> int:
    from drgmm_core.model.policy_search import reps_weights
    from drgmm_core.threads import configure_blas

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rho", type=float, default=0.56, help="correlation of the reward with the explored coordinate")
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    configure_blas(1)
    rng = np.random.default_rng(a.seed)
    print(f"REPS-weighted mean of z (units of sigma), rho = {a.rho}, {a.trials} trials each")
    for eps in (0.5, 1.0, 2.0):
        for n in (5, 10, 20, 100):
            z = rng.standard_normal((a.trials, n))
            R = a.rho * z + np.sqrt(1.0 - a.rho ** 2) * rng.standard_normal((a.trials, n))
            steps = np.array([d @ zz / d.sum() for d, zz in ((reps_weights(r, eps).sample_weights, zz)
                                                              for r, zz in zip(R, z))])
            print(f"  epsilon {eps:3.1f}  n {n:3d}: step {steps.mean():.3f} (std {steps.std():.3f}); "
                  f"large-sample {np.sqrt(2 * eps) * a.rho:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
