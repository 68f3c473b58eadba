"""The shipped models: how each is built (fixed seeds, deterministic), where it lives, and
``python -m drgmm_core.experiments.shipped [--out DIR] [--only NAME]`` (what ``make models`` runs) to rebuild them.

* ``letters.npz`` — Algorithm 2 on the real 2Dletters A-L (N_f = 10, rho = 0.98); needs the letters data
  (:func:`drgmm_core.experiments.datasets.default_letters_dir`).
* ``feeding.npz`` — Algorithm 2 on the 40 simulated kinesthetic demonstrations (data seed 0, N_f = 15,
  rho = 0.998); the policy node's default model.
* ``feeding_mistaught.npz`` — the same, on 40 demonstrations taught with a systematic error: the mannequin's
  head tag 4 cm to the side of its face's midline (:data:`MISTAUGHT_OFFSET`,
  ``make_feeding_demos(mouth_offset=...)``), so that the model misses every user's mouth by 4 cm; the start model
  of ``drgmm demo``, whose learner removes the error from rewards (docs/learning.md).
* ``peg.npz`` — the peg-in-hole model after learning: Algorithm 2 on the initial demonstrations (task seed 0),
  then Algorithm 1 for 100 updates of 100 rollouts (trial 0 of the experiment's RWR+GMM+DR method); planar, the
  paper's experiment.
* ``peg_robot.npz`` — the peg task on the Panda (``peg.task.yaml``'s model, context [s1, s2], tool poses): the fit
  ``drgmm fit --rho 0.998`` makes of the simulated teacher's 80 demonstrations in the camera's scenes of seed 0
  (:mod:`drgmm_core.experiments.peg.robot`); what policy_node acts on with ``task:=peg``.

Where they live: :data:`MODELS_DIR`, the package data directory ``models`` of :mod:`drgmm_core.experiments`
(found with :mod:`importlib.resources`, so a wheel, a colcon install and the checkout read the same files). In the
checkout it is a relative symlink to the top-level ``models/``, which ``make models`` writes.
"""

from __future__ import annotations

import argparse
import sys
from importlib import resources
from pathlib import Path
from typing import Callable

from ..errors import DrgmmError, error_line
from ..model.drgmm import DrGmmModel


def _package_models_dir() -> Path:
    root = resources.files(__package__)
    if not isinstance(root, Path):  # e.g. a zipped install: the models are files, never zipped (zip_safe False)
        raise DrgmmError(f"drgmm_core.experiments is not installed as files ({root!r}): no shipped models")
    return root / "models"


#: the shipped models' directory (package data; in the checkout a symlink to the top-level models/)
MODELS_DIR = _package_models_dir()
NAMES = ("letters", "feeding", "feeding_mistaught", "peg", "peg_robot")
#: the mistaught teacher's error (m, face frame: to the face's left, toward the robot, up)
MISTAUGHT_OFFSET = (0.04, 0.0, 0.0)


def build_letters() -> DrGmmModel:
    """The shipped letters model: Algorithm 2 on the 2Dletters data.

    Returns
    -------
    DrGmmModel
    """
    from .datasets import load_letters

    return DrGmmModel(n_basis=10, rho=0.98, seed=0).fit(load_letters())


def build_feeding() -> DrGmmModel:
    """The shipped feeding model: Algorithm 2 on 20 simulated demonstrations (seed 0).

    Returns
    -------
    DrGmmModel
    """
    from .feeding import RHO, make_feeding_demos

    return DrGmmModel(n_basis=15, rho=RHO, seed=0).fit(make_feeding_demos(20, seed=0))


def build_feeding_mistaught() -> DrGmmModel:
    """The feeding model of a teacher whose mouth point is off by :data:`MISTAUGHT_OFFSET` (what learning corrects).

    Returns
    -------
    DrGmmModel
    """
    from .feeding import RHO, make_feeding_demos

    return DrGmmModel(n_basis=15, rho=RHO, seed=0).fit(make_feeding_demos(20, seed=0, mouth_offset=MISTAUGHT_OFFSET))


def build_peg(n_updates: int = 100, n_samples: int = 100) -> DrGmmModel:
    """The shipped peg model: trial 0 of ours in the peg experiment, after ``n_updates`` updates.

    Parameters
    ----------
    n_updates : int
        Policy updates.
    n_samples : int
        Rollouts per update.

    Returns
    -------
    DrGmmModel
    """
    import numpy as np

    from ..tasks.peg import make_demos, make_task
    from .peg import runner

    task = make_task(0)
    demos = make_demos(task, 20, np.random.default_rng([0, 0]))
    start = runner.build_initial_models(task, demos, 0)["rwr_gmm_dr"]
    ctx_rng, pol_rng = runner._trial_rngs(0, 0, "rwr_gmm_dr")
    return runner.run_rwr_trial(start, task, n_updates, n_samples, ctx_rng, pol_rng)["model"]


def build_peg_robot() -> DrGmmModel:
    """The peg task's model on the Panda: the simulated teacher's demonstrations (faithful, scene seed 0), fitted.

    Returns
    -------
    DrGmmModel
    """
    from .peg import robot

    return robot.fit(robot.teach(robot.N_DEMOS, 0))


BUILDERS: dict[str, Callable[[], DrGmmModel]] = {"letters": build_letters, "feeding": build_feeding,
                                                  "feeding_mistaught": build_feeding_mistaught, "peg": build_peg,
                                                  "peg_robot": build_peg_robot}


def path_of(name: str, directory: Path = MODELS_DIR) -> Path:
    """The file of shipped model ``name`` (one of :data:`NAMES`) in ``directory`` (default :data:`MODELS_DIR`).

    Parameters
    ----------
    name : str
        The model's name.
    directory : Path
        The models' folder.

    Returns
    -------
    Path
        ``directory / f"{name}.npz"`` (it may not exist).
    """
    return Path(directory) / f"{name}.npz"


def main(argv: list[str] | None = None) -> int:
    """Rebuild the shipped models; sets one BLAS thread for the process (:func:`drgmm_core.threads.configure_blas`).

    Parameters
    ----------
    argv : list of str, optional
        ``[--out DIR] [--only NAME ...]`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 when every requested model was rebuilt, 1 when a builder failed (the others are still built; each
        failure is one line on stderr, its model file is left as it was).
    """
    ap = argparse.ArgumentParser(prog="python -m drgmm_core.experiments.shipped",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(MODELS_DIR))
    ap.add_argument("--only", choices=NAMES, action="append")
    a = ap.parse_args(argv)
    from ..threads import configure_blas

    configure_blas(1)
    failed = []
    for name in a.only or NAMES:
        try:
            model = BUILDERS[name]()
        except (DrgmmError, OSError) as exc:  # e.g. the letters data are absent; a bug keeps its traceback
            print(f"{name}: not rebuilt: {error_line(exc)}", file=sys.stderr)
            failed.append(name)
            continue
        model.provenance_ = dict(model.provenance_, shipped=name,
                                 builder=f"drgmm_core.experiments.shipped.build_{name}")
        path = path_of(name, Path(a.out))
        model.save(path)
        print(f"{name}: {path} (M_f = {model.n_latent_}, K = {model.gmm_.n_components}, version {model.version_})")
    if failed:
        print(f"not rebuilt: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
