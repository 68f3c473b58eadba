"""The component-count rule where several actions share one context (points, not trajectories)."""

import numpy as np

from drgmm_core.model.homology import PersistentHomologyCounter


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


def test_context_led_weight_alone_fails_there_which_is_why_auto_scans():
    found = [PersistentHomologyCounter(3, 10.0).fit(_two_actions_one_context(s)[0], 2).n_components
             for s in range(20)]
    assert sum(k == 2 for k in found) < 15, found


def test_labels_of_the_two_actions_are_pure():
    for seed in range(5):
        x, mode = _two_actions_one_context(seed)
        r = PersistentHomologyCounter().fit(x, 2)
        assert r.n_components == 2
        for c in range(2):
            members = mode[r.labels == c]
            assert len(members) > 0 and (np.all(members == 0) or np.all(members == 1))
