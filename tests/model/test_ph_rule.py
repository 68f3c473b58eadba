"""The component-count rule where several actions share one context: points with two actions for one uniformly drawn
context, and the peg task (issue 11: four actions whose context blobs overlap, told apart by the motion)."""

import functools

import numpy as np
import pytest

from drgmm_core.experiments.peg import runner as peg_runner
from drgmm_core.model import DrGmmModel
from drgmm_core.model.homology import PersistentHomologyCounter, _choose, balance_weight
from drgmm_core.tasks import peg as peg_task
from test_homology import same_partition


def _two_actions_one_context(seed: int) -> np.ndarray:
    r = np.random.default_rng(seed)
    n = 40
    s = r.uniform(0, 1, (n, 2))
    mode = r.integers(0, 2, n)
    nu = np.column_stack([3 * (2 * mode - 1) + 0.3 * r.normal(size=n),
                          s @ r.normal(size=(2, 3)) + 0.1 * r.normal(size=(n, 3)),
                          0.1 * r.normal(size=(n, 4))])
    return np.hstack([s, nu]), mode


def test_auto_weight_finds_two_actions_sharing_a_context():
    found = [PersistentHomologyCounter(3, "auto").fit(_two_actions_one_context(s)[0], 2).n_components
             for s in range(20)]
    assert sum(k == 2 for k in found) >= 17, found  # measured: 18 of 20


def test_labels_of_the_two_actions_are_pure():
    for seed in range(5):
        x, mode = _two_actions_one_context(seed)
        r = PersistentHomologyCounter().fit(x, 2)
        assert r.n_components == 2
        for c in range(2):
            members = mode[r.labels == c]
            assert len(members) > 0 and (np.all(members == 0) or np.all(members == 1))


# ------------------------------------------------------------------------------------ peg insertion (issue 11)
@functools.lru_cache(maxsize=None)
def _peg_fit(seed: int) -> tuple[np.ndarray, np.ndarray, DrGmmModel]:
    """x = [s; nu] (80, 2 + M_f) of the peg demonstrations of a task seed (as ph_seed_study fits them), the true
    actions (80,), and the model."""
    task = peg_task.make_task(seed)
    demos = peg_task.make_demos(task, 20, np.random.default_rng([seed, 0]))
    model = DrGmmModel(n_basis=task.n_basis, rho=0.98, seed=seed).fit(demos)
    return model.training_x_, demos.labels, model


def test_peg_task_seeds_find_the_four_actions():
    """The issue's measurement: K of Algorithm 2 on the peg demonstrations (20 per action) of task seeds 0-9; the
    truth is the 4 actions. The old rule found 4 on 3 seeds: its scan kept a context-led weight, under which the
    context blobs of two actions overlap (docs/homology.md, 'Balancing the blocks')."""
    found = [r["n_components"] for r in peg_runner.ph_seed_study(10)]
    assert sum(k == 4 for k in found) >= 8, found


@pytest.mark.parametrize("seed", [5, 7])
def test_peg_clusters_are_the_actions(seed):
    _, actions, model = _peg_fit(seed)
    res = model.homology_
    assert res.n_components == 4
    assert same_partition(res.labels, actions)
    assert 0.8 < res.settings["context_weight"] < 1.25  # measured 1.00 and 1.08
    assert len(res.settings["scan"]) > 4  # the scan's first partition was re-weighted


def test_a_context_led_weight_alone_merges_peg_actions_which_is_why_auto_balances():
    # at w = 10 the context decides, and the context blobs of neighbouring actions overlap (measured: 4 on 0 of 5)
    found = [PersistentHomologyCounter(3, 10.0).fit(_peg_fit(s)[0], 2).n_components for s in range(5)]
    assert sum(k == 4 for k in found) <= 1, found


def test_balance_weight_equalises_the_within_cluster_spreads():
    x, actions, _ = _peg_fit(0)
    w = balance_weight(x, 2, actions, bounds=(1e-3, 1e3))
    z = np.hstack([w * (x[:, :2] - x[:, :2].mean(0)) / np.sqrt(x[:, :2].var(0).sum()),
                   (x[:, 2:] - x[:, 2:].mean(0)) / np.sqrt(x[:, 2:].var(0).sum())])
    means = np.array([z[actions == a].mean(0) for a in range(4)])
    r = z - means[actions]
    np.testing.assert_allclose(np.sum(r[:, :2] ** 2), np.sum(r[:, 2:] ** 2), rtol=1e-10)
    # a context constant within every cluster (the letters) takes the upper bound, one cluster gives w = 1
    letters_like = np.column_stack([np.repeat([1.0, 2.0, 3.0], 5), np.random.default_rng(0).normal(size=(15, 4))])
    assert balance_weight(letters_like, 1, np.repeat([0, 1, 2], 5)) == 30.0
    np.testing.assert_allclose(balance_weight(x, 2, np.zeros(len(x), int)), 1.0)


def test_the_cut_is_the_largest_ratio_not_the_largest_difference():
    # the size-filtered persistences of peg seed 5 at w = 1 (three actions' bars over noise bars): the largest
    # difference falls below the first bar (K = 2), the largest ratio below the third (K = 4)
    pers = np.array([1.041, 0.615, 0.442, 0.221, 0.122, 0.120, 0.103])
    k, threshold, score = _choose(pers, floor=0.15)
    assert k == 4 and 0.221 < threshold < 0.442
    np.testing.assert_allclose(score, np.log(0.442 / 0.221))
    # bars under the floor are noise: raised to it, they leave the cut below the real bars
    assert _choose(np.array([2.0, 1.9, 0.05, 0.01]), floor=0.2)[0] == 3
    assert _choose(np.array([]), floor=0.2)[0] == 1


def test_the_balance_step_is_what_separates_the_peg_actions():
    # the scan alone keeps its most decisive count, which merges actions on most seeds (measured: 4 on 2 of 5)
    scan_only = [PersistentHomologyCounter(balance=False).fit(_peg_fit(s)[0], 2).n_components for s in range(5)]
    balanced = [_peg_fit(s)[2].homology_.n_components for s in range(5)]
    assert sum(k == 4 for k in scan_only) < sum(k == 4 for k in balanced) == 5, (scan_only, balanced)
