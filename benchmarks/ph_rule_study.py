"""How component-count rules behave on the real letters, random letter subsets, generated shape sets and the peg task.

Prints, for each rule, the K found on A-L and the fraction of held-out sets where K is right; the peg columns are
the demonstrations of task seeds 0-9 (the issue's measurement, ``experiments.peg.runner.ph_seed_study``) and 10-19
(4 actions each). Run:
    .venv/bin/python benchmarks/ph_rule_study.py [--letters DIR] [--quick]
The numbers in docs/homology.md come from this script.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.cluster.hierarchy import linkage

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drgmm_core.experiments.datasets import LETTERS, default_letters_dir, load_letters, make_shapes  # noqa: E402
from drgmm_core.model.demos import DemoSet  # noqa: E402
from drgmm_core.model.drgmm import DrGmmModel  # noqa: E402
from drgmm_core.model.homology import PersistentHomologyCounter, paper_l_max, scale_blocks  # noqa: E402
from drgmm_core.model.promp import BasisSettings  # noqa: E402
from drgmm_core.model.reduction import DRProMP  # noqa: E402
from drgmm_core.tasks.peg import make_demos, make_task  # noqa: E402
from drgmm_core.threads import configure_blas  # noqa: E402


def joint(demos: DemoSet) -> np.ndarray:
    nu = DRProMP(BasisSettings(10), rho=0.98).fit(demos.trajectories).latents_
    return np.hstack([demos.contexts, nu])


def peg_joint(seed: int) -> np.ndarray:
    """x = [s; nu] of the peg demonstrations of a task seed, fitted as ``experiments.peg.runner.ph_seed_study`` does."""
    task = make_task(seed)
    demos = make_demos(task, 20, np.random.default_rng([seed, 0]))
    return DrGmmModel(n_basis=task.n_basis, rho=0.98, seed=seed).fit(demos).training_x_


def k_paper_threshold(x: np.ndarray, n_ctx: int) -> int:
    """Components alive at the paper's L_max used as the cut (raw x)."""
    h = linkage(x, "single")[:, 2]
    return int(1 + np.sum(h > paper_l_max(x)))


def k_largest_gap_raw(x: np.ndarray, n_ctx: int) -> int:
    h = np.sort(linkage(x, "single")[:, 2])[::-1]
    return int(np.argmax(h[:-1] - h[1:]) + 2)


def k_largest_gap_scaled(x: np.ndarray, n_ctx: int) -> int:
    h = np.sort(linkage(scale_blocks(x, n_ctx, 1.0), "single")[:, 2])[::-1]
    return int(np.argmax(h[:-1] - h[1:]) + 2)


def rule(min_size: int, weight: float | str, balance: bool = True):
    def f(x: np.ndarray, n_ctx: int) -> int:
        return PersistentHomologyCounter(min_size, weight, balance=balance).fit(x, n_ctx).n_components
    return f


def subset(demos: DemoSet, classes: list[int]) -> DemoSet:
    trajs, ctx = [], []
    for new, c in enumerate(classes):
        idx = np.flatnonzero(demos.labels == c)
        trajs += [demos.trajectories[i] for i in idx]
        ctx += [new + 1] * len(idx)
    return DemoSet(trajs, np.array(ctx, float)[:, None])


def study_sets(letters_dir: str, quick: bool) -> list[tuple[str, int, np.ndarray, int]]:
    """(label, true K, x = [s; nu] (N, n_s + M_f), n_s) of every set of the study."""
    rng = np.random.default_rng(2024)
    sets: list[tuple[str, int, np.ndarray, int]] = []
    letters = load_letters(letters_dir) if (Path(letters_dir) / "A.mat").exists() else None
    if letters is not None:
        sets.append(("A-L", 12, joint(letters), 1))
        for k in range(2, 12):
            for _ in range(1 if quick else 3):
                cls = sorted(rng.choice(12, size=k, replace=False).tolist())
                sets.append((f"letters {''.join(LETTERS[c] for c in cls)}", k, joint(subset(letters, cls)), 1))
    for seed in range(4 if quick else 40):
        k = int(rng.integers(2, 9))
        demos = make_shapes(n_classes=k, demos_per_class=(6, 14), seed=100 + seed, outlier_rate=0.05,
                            variable_length=bool(seed % 2))
        sets.append((f"shapes seed {100 + seed}", k, joint(demos), 1))
    for seed in range(4 if quick else 20):
        k = int(rng.integers(2, 6))
        demos = make_shapes(n_classes=k, demos_per_class=(8, 14), seed=300 + seed, outlier_rate=0.05,
                            context="position")
        sets.append((f"shared seed {300 + seed}", k, joint(demos), 2))
    for seed in [*range(2), *range(10, 12)] if quick else range(20):
        sets.append((f"peg {'0-9' if seed < 10 else '10-19'} seed {seed}", 4, peg_joint(seed), 2))
    return sets


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--letters", default=str(default_letters_dir()))
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    configure_blas(1)  # one BLAS thread for the process (drgmm_core.threads)
    rules = {
        "paper L_max as cut (raw x)": k_paper_threshold,
        "largest gap, raw x": k_largest_gap_raw,
        "largest gap, block-scaled x": k_largest_gap_scaled,
    }
    for w in (1.0, 3.0, 10.0, 30.0, "auto"):
        for m in (2, 3, 4):
            rules[f"size-filtered m={m}, context weight {w}"] = rule(m, w)
    rules["size-filtered m=3, auto without balance"] = rule(3, "auto", balance=False)
    sets = study_sets(a.letters, a.quick)
    columns = {"letter subsets": "letters", "shape sets": "shapes", "shared-context sets": "shared",
               "peg 0-9": "peg 0-9", "peg 10-19": "peg 10-19"}
    print(f"{'rule':44s} {'K on A-L':>8s} " + " ".join(f"{c:>{max(len(c), 5)}s}" for c in columns))
    for name, f in rules.items():
        found = [(label, k, f(x, n)) for label, k, x, n in sets]
        al = next((kk for label, _, kk in found if label == "A-L"), None)
        rates = [np.mean([kk == k for label, k, kk in found if label.startswith(p)] or [np.nan])
                 for p in columns.values()]
        print(f"{name:44s} {str(al):>8s} " + " ".join(f"{r:{max(len(c), 5)}.2f}" for c, r in zip(columns, rates)))
    print("(" + ", ".join(f"{sum(1 for s in sets if s[0].startswith(p))} {c}" for c, p in columns.items())
          + "; BLAS pinned to 1 thread)")


if __name__ == "__main__":
    main()
