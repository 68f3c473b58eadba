"""The models shipped in ``models/``: how each is built (fixed seeds, deterministic), where it lives, and
``python -m drgmm_core.experiments.shipped [--out models] [--only NAME]`` (what ``make models`` runs) to rebuild them.

* ``letters.npz`` — Algorithm 2 on the real 2Dletters A-L (N_f = 10, rho = 0.98); needs ../shared/data/2Dletters.
* ``feeding.npz`` — Algorithm 2 on the 40 simulated kinesthetic demonstrations (data seed 0, N_f = 15,
  rho = 0.998); the policy node's default model.
* ``peg.npz`` — the peg-in-hole model after learning: Algorithm 2 on the initial demonstrations (task seed 0),
  then Algorithm 1 for 100 updates of 100 rollouts (trial 0 of the experiment's RWR+GMM+DR method).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable

from ..model.drgmm import DrGmmModel

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
NAMES = ("letters", "feeding", "peg")


def build_letters() -> DrGmmModel:
    from .datasets import load_letters

    return DrGmmModel(n_basis=10, rho=0.98, seed=0).fit(load_letters())


def build_feeding() -> DrGmmModel:
    from .feeding import RHO, make_feeding_demos

    return DrGmmModel(n_basis=15, rho=RHO, seed=0).fit(make_feeding_demos(20, seed=0))


def build_peg(n_updates: int = 100, n_samples: int = 100) -> DrGmmModel:
    import numpy as np

    from . import peg

    task = peg.make_task(0)
    demos = peg.make_demos(task, 20, np.random.default_rng([0, 0]))
    start = peg.build_initial_models(task, demos, 0)["rwr_gmm_dr"]
    ctx_rng, pol_rng = peg._trial_rngs(0, 0, "rwr_gmm_dr")
    return peg.run_rwr_trial(start, task, n_updates, n_samples, ctx_rng, pol_rng)["model"]


BUILDERS: dict[str, Callable[[], DrGmmModel]] = {"letters": build_letters, "feeding": build_feeding,
                                                  "peg": build_peg}


def path_of(name: str, directory: Path = MODELS_DIR) -> Path:
    return Path(directory) / f"{name}.npz"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m drgmm_core.experiments.shipped", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(MODELS_DIR))
    ap.add_argument("--only", choices=NAMES, action="append")
    a = ap.parse_args(argv)
    from ..threads import single_blas_thread

    with single_blas_thread():
        for name in a.only or NAMES:
            try:
                model = BUILDERS[name]()
            except Exception as exc:  # e.g. the letters data are absent
                print(f"{name}: not rebuilt ({exc})", file=sys.stderr)
                continue
            model.provenance_ = dict(model.provenance_, shipped=name, builder=f"drgmm_core.experiments.shipped.build_{name}")
            path = path_of(name, Path(a.out))
            model.save(path)
            print(f"{name}: {path} (M_f = {model.n_latent_}, K = {model.gmm_.n_components}, "
                  f"version {model.version_})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
