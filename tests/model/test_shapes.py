"""The component-count rule (persistent homology, Algorithm 2 step 4) on sets it has never seen.

Generated shape sets (``make_shapes``: 2-8 classes, 6-14 demos per class, 5 % sloppy demos, s = class index) and
random subsets of the real letters re-indexed s = 1..k. The rule is not tuned here: sets where it is measured to
miss are marked xfail (strict, so a rule that starts getting them right shows up) with the K it found.
"""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.experiments.datasets import LETTERS, default_letters_dir, load_letters, make_shapes
from drgmm_core.model.demos import DemoSet
from drgmm_core.model import DrGmmModel

SEEDS = [*range(15), *range(1000, 1005)]
N_CLASSES = range(2, 9)
DEMOS_PER_CLASS = (6, 14)

# Measured misses of the default rule (seed, n_classes) -> K found. Seeds 0-14 once missed 5 sets, all of one
# kind: the size-filtered finite bars were exactly the n_classes - 1 bars of the true classes, and the gap from the
# shortest bar down to zero was not a candidate cut. The rule now counts that gap (homology._choose); seeds
# 1000-1004 were never looked at while the rule was written.
KNOWN_MISSES: dict[tuple[int, int], int] = {}
KNOWN_MISSES_VARIABLE_LENGTH: dict[tuple[int, int], int] = {}


def _fit_k(demos: DemoSet) -> DrGmmModel:
    return DrGmmModel(n_basis=10, rho=0.98).fit(demos)


def _cases(known: dict[tuple[int, int], int], seeds=SEEDS, slow_seeds=()):
    """(seed, n_classes) for every seed and class count; the sets of ``slow_seeds`` marked slow (make test runs
    them, make test-fast does not)."""
    out = []
    for seed in seeds:
        for n in N_CLASSES:
            marks = [pytest.mark.slow] if seed in slow_seeds else []
            if (seed, n) in known:
                marks.append(pytest.mark.xfail(strict=True, reason=f"measured: the PH rule finds K={known[seed, n]} "
                                                                   f"for {n} classes (seed {seed})"))
            out.append(pytest.param(seed, n, marks=marks, id=f"seed{seed}-{n}classes"))
    return out


@pytest.mark.parametrize("seed,n_classes", _cases(KNOWN_MISSES))
def test_ph_rule_counts_generated_classes(seed, n_classes):
    demos = make_shapes(n_classes=n_classes, demos_per_class=DEMOS_PER_CLASS, seed=seed, outlier_rate=0.05)
    assert len(np.unique(demos.labels)) == n_classes
    m = _fit_k(demos)
    assert m.component_rule_ == "persistent-homology"
    assert m.gmm_.n_components == n_classes, f"seed {seed}: found K={m.gmm_.n_components}, true {n_classes}"


# a variable-length fit is several times a fixed-length one (a posterior per distinct length): the fast tier fits the
# sets of the first seed, make test those of all four
@pytest.mark.parametrize("seed,n_classes", _cases(KNOWN_MISSES_VARIABLE_LENGTH, seeds=range(100, 104),
                                                  slow_seeds=range(101, 104)))
def test_ph_rule_counts_generated_classes_of_variable_length(seed, n_classes):
    demos = make_shapes(n_classes=n_classes, demos_per_class=DEMOS_PER_CLASS, seed=seed, outlier_rate=0.05,
                        variable_length=True)
    assert len({len(t) for t in demos.trajectories}) > 1
    m = _fit_k(demos)
    assert m.gmm_.n_components == n_classes, f"seed {seed}: found K={m.gmm_.n_components}, true {n_classes}"


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_each_generated_class_selects_its_own_component(seed):
    """Where K is right, the PH labels are pure up to sloppy demos and s = c selects a different component for
    every class."""
    n = 5
    demos = make_shapes(n_classes=n, demos_per_class=DEMOS_PER_CLASS, seed=seed, outlier_rate=0.05)
    m = _fit_k(demos)
    assert m.gmm_.n_components == n
    labels = m.homology_.labels
    for c in range(n):
        members = labels[demos.labels == c]
        assert np.bincount(members).max() >= len(members) - 1, (c, members)
    comps = [m.condition(np.array([c + 1.0])).component for c in range(n)]
    assert None not in comps and len(set(comps)) == n, comps


# ----------------------------------------------------------------------------------------------- letters subsets
LETTERS_DIR = default_letters_dir()
needs_letters = pytest.mark.skipif(not (LETTERS_DIR / "A.mat").exists(),
                                   reason=f"2Dletters data not found at {LETTERS_DIR}")


@pytest.fixture(scope="module")
def letters() -> DemoSet:
    return load_letters(LETTERS_DIR)


def _subset(letters: DemoSet, chosen: list[int]) -> DemoSet:
    """The demos of the chosen letters (0-based), s re-indexed 1..k in the order given."""
    idx = [i for k in chosen for i in np.flatnonzero(letters.labels == k)]
    new_s = {k: j + 1 for j, k in enumerate(chosen)}
    ctx = np.array([[new_s[int(letters.labels[i])]] for i in idx], float)
    return DemoSet([letters.trajectories[i] for i in idx], ctx, letters.dof_names, letters.context_names,
                   np.array([new_s[int(letters.labels[i])] - 1 for i in idx]))


SUBSET_CASES = [(k, rep) for k in range(2, 12) for rep in range(2)]


@needs_letters
@pytest.mark.parametrize("k,rep", SUBSET_CASES, ids=[f"{k}letters-{rep}" for k, rep in SUBSET_CASES])
def test_ph_rule_counts_random_letter_subsets(letters, k, rep):
    rng = np.random.default_rng(1000 * k + rep)
    chosen = [int(c) for c in rng.choice(len(LETTERS), k, replace=False)]  # random order too
    demos = _subset(letters, chosen)
    assert np.array_equal(np.unique(demos.contexts), np.arange(1, k + 1))
    m = _fit_k(demos)
    names = "".join(LETTERS[c] for c in chosen)
    assert m.gmm_.n_components == k, f"letters {names}: found K={m.gmm_.n_components}, true {k}"
    # and the clusters are the letters
    for j in range(k):
        assert len(np.unique(m.homology_.labels[demos.labels == j])) == 1, names
