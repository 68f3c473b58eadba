"""What `drgmm fit`'s default time alignment does to label sets and to continuous-context sets, and what it costs.

1. Label contexts: the letters A-L (real data when present) and held-out generated handwriting sets
   (``make_shapes``, 12 classes, seeds 1-5), fitted through ``drgmm fit`` with its defaults, with ``--align none``
   and with the alignment that takes the label as a number (``TimeAlignment(labels=())``, the former default):
   per letter the conditioned mean's time-indexed error against the demonstrations' mean motion, relative to the
   shape's size (``experiments.letters.letter_rmse``), and how many are within 10 %.
2. Feeding (a continuous scene and a food of two values): the default's aligned demonstrations against those of the
   former default (the largest difference), and the plate hits of the fitted models (``experiments.feeding``).
3. Cost: ``drgmm fit`` of 5000 demonstrations with the default and with ``--align none`` in the same run,
   alternated ``--repeat`` times (the least of each and their ratio, wall-clock and CPU seconds: on a shared
   machine the ratio to the peer and the CPU time are the figures that carry over), on the letters tiled with a
   little noise (labels) and on generated strokes placed by a 2-D context (continuous); the load average is
   printed with them.

Run:
    .venv/bin/python benchmarks/alignment_study.py [--letters DIR] [--quick] [--only cost] [--n 5000] [--repeat 3]
The figures in docs/derivations.md (section 9) come from this script.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drgmm_core import cli  # noqa: E402
from drgmm_core.experiments.datasets import default_letters_dir, load_letters, make_shapes  # noqa: E402
from drgmm_core.experiments.letters import letter_rmse  # noqa: E402
from drgmm_core.model.alignment import TimeAlignment, align_demos  # noqa: E402
from drgmm_core.model.demos import DemoSet  # noqa: E402
from drgmm_core.model.drgmm import DrGmmModel  # noqa: E402
from drgmm_core.threads import configure_blas  # noqa: E402


def fit_cli(demos: DemoSet, work: Path, *options: str) -> tuple[DrGmmModel, float, float]:
    """``drgmm fit`` in this process; the model, the command's wall-clock seconds and its CPU seconds (this process
    only: the fit runs in it, on one BLAS thread, so on a loaded machine the CPU time is the steadier figure)."""
    src, out = work / "demos.npz", work / "model.npz"
    demos.save(src)
    t0, c0 = time.perf_counter(), time.process_time()
    with contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["fit", str(src), "-o", str(out), "--json", *options])
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    if code != 0:
        raise SystemExit(f"drgmm fit {' '.join(options)} failed ({code})")
    return DrGmmModel.load(out), seconds, cpu


def label_sets(letters_dir: Path | None, quick: bool) -> dict[str, DemoSet]:
    sets = {}
    d = letters_dir or default_letters_dir()
    if (d / "A.mat").is_file():
        sets["letters A-L"] = load_letters(d)
    for seed in range(1, 3 if quick else 6):
        sets[f"shapes seed {seed}"] = make_shapes(n_classes=12, demos_per_class=(10, 15), seed=seed)
    return sets


def study_labels(sets: dict[str, DemoSet], work: Path) -> None:
    print("1. label contexts: per class the conditioned mean's time-indexed RMSE / the shape's size")
    for name, demos in sets.items():
        default = fit_cli(demos, work)[0]
        none = fit_cli(demos, work, "--align", "none")[0]
        as_number = DrGmmModel().fit(align_demos(demos, TimeAlignment(labels=()))[0])
        for label, model in (("default", default), ("--align none", none), ("label as a number", as_number)):
            r, _ = letter_rmse(model, demos)
            print(f"   {name:15s} {label:18s} within 10 %: {int(np.sum(r < 0.10)):2d} of {len(r)}; "
                  f"max {100 * r.max():5.1f} %, median {100 * np.median(r):4.1f} %")


def study_feeding(work: Path, quick: bool) -> None:
    from drgmm_core.experiments.feeding import evaluate, make_feeding_demos

    print("2. feeding: the default against the former alignment (the food as a number), and the plate hits")
    for seed in range(1 if quick else 3):
        demos = make_feeding_demos(20, seed=seed)
        new = TimeAlignment().fit(demos.trajectories, demos.contexts)
        old = TimeAlignment(labels=()).fit(demos.trajectories, demos.contexts)
        diff = float(np.abs(new.aligned_ - old.aligned_).max())
        rates = {}
        for label, opts in (("default", ()), ("--align none", ("--align", "none"))):
            model = fit_cli(demos, work, "--n-basis", "15", "--rho", "0.998", *opts)[0]
            rates[label] = evaluate(model, n_scenes=25 if quick else 50)["plate_hit_rate_when_acting"]
        print(f"   seed {seed}: label entries {new.summary()['label_entries']}, largest difference of the aligned "
              f"demonstrations {diff:.1e}; plate hits when acting: default {rates['default']:.2f}, "
              f"--align none {rates['--align none']:.2f}")


def tiled(demos: DemoSet, n: int, rng: np.random.Generator) -> DemoSet:
    """``n`` demonstrations: the set repeated with a little noise (a set of that size of the same kind)."""
    idx = np.arange(n) % demos.n_demos
    scale = 0.005 * max(float(np.ptp(np.concatenate(demos.trajectories), axis=0).max()), 1e-9)
    return DemoSet([demos.trajectories[i] + rng.normal(0, scale, demos.trajectories[i].shape) for i in idx],
                   demos.contexts[idx], demos.dof_names, demos.context_names,
                   None if demos.labels is None else demos.labels[idx])


def study_cost(sets: dict[str, DemoSet], work: Path, n: int, repeat: int) -> None:
    print(f"3. cost: drgmm fit of {n} demonstrations, the default against --align none (same run, alternated "
          f"{repeat} times, the least of each)")
    rng = np.random.default_rng(0)
    first = next(iter(sets))
    big = {f"labels ({first}, tiled)": tiled(sets[first], n, rng),
           "continuous (strokes placed by a 2-D context)": make_shapes(n_classes=4, demos_per_class=n // 4,
                                                                       seed=0, context="position")}
    for name, demos in big.items():
        wall: dict[str, list[float]] = {"default": [], "none": []}
        cpu: dict[str, list[float]] = {"default": [], "none": []}
        for _ in range(repeat):
            for key, opts in (("none", ("--align", "none")), ("default", ())):
                _, w, c = fit_cli(demos, work, *opts)
                wall[key].append(w)
                cpu[key].append(c)
        for label, t in (("wall-clock", wall), ("CPU", cpu)):
            best_default, best_none = min(t["default"]), min(t["none"])
            print(f"   {name}, {label}: default {best_default:.2f} s, --align none {best_none:.2f} s, ratio "
                  f"{best_default / best_none:.2f} (all: default {', '.join(f'{v:.2f}' for v in t['default'])}; "
                  f"none {', '.join(f'{v:.2f}' for v in t['none'])})")
        print(f"   load average {', '.join(f'{v:.1f}' for v in os.getloadavg())}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--letters", type=Path, default=None, help="the 2Dletters folder")
    ap.add_argument("--quick", action="store_true", help="fewer sets and scenes, 1000 demonstrations")
    ap.add_argument("--only", choices=("labels", "feeding", "cost"), action="append",
                    help="run only this study (repeatable; default all three)")
    ap.add_argument("--n", type=int, default=None, help="demonstrations of the cost study (default 5000)")
    ap.add_argument("--repeat", type=int, default=3, help="alternated runs of each fit in the cost study")
    args = ap.parse_args(argv)
    only = set(args.only or ("labels", "feeding", "cost"))
    configure_blas(1)  # one BLAS thread for the process (drgmm_core.threads)
    sets = label_sets(args.letters, args.quick)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        if "labels" in only:
            study_labels(sets, work)
        if "feeding" in only:
            study_feeding(work, args.quick)
        if "cost" in only:
            study_cost(sets, work, args.n or (1000 if args.quick else 5000), max(1, args.repeat))
    return 0


if __name__ == "__main__":
    sys.exit(main())
