"""The models shipped in models/ load with the safe reader and agree with a fresh build (drgmm_core.experiments.shipped)."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.experiments import shipped
from drgmm_core.experiments.datasets import default_letters_dir
from drgmm_core.model import DrGmmModel

HAVE_LETTERS = (default_letters_dir() / "A.mat").exists()


@pytest.mark.parametrize("name", shipped.NAMES)
def test_shipped_model_loads_without_pickle(name):
    path = shipped.path_of(name)
    assert path.exists(), f"{path} missing: run `make models`"
    with np.load(path, allow_pickle=False) as z:
        assert "__metadata__" in z.files
    m = DrGmmModel.load(path)
    assert m.gmm_.n_components >= 1 and m.n_latent_ >= 1
    assert m.provenance_.get("shipped") == name


@pytest.mark.parametrize("name", [pytest.param("letters", marks=pytest.mark.skipif(
    not HAVE_LETTERS, reason="../shared/data/2Dletters is absent (a user's fresh clone has no ../shared)")),
    "feeding", "peg"])
def test_shipped_model_agrees_with_a_fresh_build(name):
    shipped_model = DrGmmModel.load(shipped.path_of(name))
    fresh = shipped.BUILDERS[name]()
    assert fresh.version_ == shipped_model.version_
    assert fresh.gmm_.n_components == shipped_model.gmm_.n_components
    assert fresh.n_latent_ == shipped_model.n_latent_
    for a, b in [(fresh.dr_.omega_, shipped_model.dr_.omega_), (fresh.gmm_.weights, shipped_model.gmm_.weights),
                 (fresh.gmm_.means, shipped_model.gmm_.means), (fresh.counts_, shipped_model.counts_),
                 (fresh.gmm_.covariances, shipped_model.gmm_.covariances)]:
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9 * max(1.0, float(np.max(np.abs(b)))))
    # and it behaves the same: the same decision on the training contexts
    S = shipped_model.training_x_[:, : shipped_model.n_context_]
    np.testing.assert_array_equal(fresh.condition_batch(S).component, shipped_model.condition_batch(S).component)
