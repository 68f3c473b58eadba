"""Paper Sec. V-A on the real 2-D letters A-L: M_f, K = 12 by persistent homology, regeneration, no action at 6.5."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drgmm_core.experiments.datasets import LETTERS, default_letters_dir, load_letters
from drgmm_core.experiments.letters import letter_rmse, run_letters
from drgmm_core.model import DrGmmModel
from drgmm_core.model.promp import phase

LETTERS_DIR = default_letters_dir()
pytestmark = pytest.mark.skipif(not (LETTERS_DIR / "A.mat").exists(),
                                reason=f"real 2Dletters data not found at {LETTERS_DIR} "
                                       "(set DRGMM_LETTERS_DIR or put the .mat files in ../shared/data/2Dletters)")

COUNTS = {"A": 10, "B": 12, "C": 14, "D": 14, "E": 15, "F": 14, "G": 13, "H": 13, "I": 13, "J": 14, "K": 11,
          "L": 15}


@pytest.fixture(scope="module")
def demos():
    return load_letters()


@pytest.fixture(scope="module")
def model(demos):
    return DrGmmModel(n_basis=10, rho=0.98).fit(demos)


def test_load_letters(demos):
    assert demos.n_demos == 158 == sum(COUNTS.values())
    assert demos.n_dofs == 2 and demos.n_context == 1
    assert demos.dof_names == ["x", "y"] and demos.context_names == ["letter"]
    for k, letter in enumerate(LETTERS):
        sel = demos.contexts[:, 0] == k + 1
        assert sel.sum() == COUNTS[letter], letter
        assert np.all(demos.labels[sel] == k)
    assert all(t.shape == (200, 2) and np.all(np.isfinite(t)) for t in demos.trajectories)


def test_load_subset_of_letters_reindexes_context(tmp_path):
    d = load_letters(letters="CAL")
    assert d.n_demos == COUNTS["C"] + COUNTS["A"] + COUNTS["L"]
    assert np.array_equal(np.unique(d.contexts), [1.0, 2.0, 3.0])
    assert (d.contexts[:, 0] == 1).sum() == COUNTS["C"]


def _independent_singular_values(demos, n_basis: int) -> np.ndarray:
    """Singular values of the demos' least-squares ProMP weight vectors (uncentred, equal demo weights),
    computed here without the package's EM code."""
    from drgmm_core.model.promp import BasisSettings

    basis = BasisSettings(n_basis)
    rows = []
    for y in demos.trajectories:
        phi = basis(phase(len(y)))
        w, *_ = np.linalg.lstsq(phi, y, rcond=None)  # (N_f, d)
        rows.append(w.T.reshape(-1))  # DoF-major omega
    omegas = np.array(rows) / np.sqrt(len(rows))
    return np.linalg.svd(omegas, compute_uv=False)


def test_latent_dimension_follows_the_rho_rule(model, demos):
    sv = model.dr_.singular_values_
    energy = np.cumsum(sv ** 2) / np.sum(sv ** 2)
    m_rule = int(np.argmax(energy >= 0.98) + 1)  # eq. (30)
    print(f"\nletters: M_f = {model.n_latent_} (rho = 0.98, of {model.n_dofs_ * model.n_basis} ProMP weights; "
          f"the paper reports 14); kept fraction {model.dr_.explained_variance_:.4f}")
    assert 8 <= model.n_latent_ <= 20
    assert model.n_latent_ == m_rule
    assert energy[m_rule - 1] >= 0.98 > (energy[m_rule - 2] if m_rule > 1 else 0.0)
    assert model.dr_.explained_variance_ == pytest.approx(energy[m_rule - 1], abs=1e-12)
    # the package's PCA (ridge 1e-8 on Phi^T Phi) against plain least squares, and eq. (30) on the latter
    ind = _independent_singular_values(demos, 10)
    np.testing.assert_allclose(sv, ind, rtol=1e-5)
    ind_energy = np.cumsum(ind ** 2) / np.sum(ind ** 2)
    assert int(np.argmax(ind_energy >= 0.98) + 1) == model.n_latent_


def test_persistent_homology_finds_twelve_components(model):
    assert model.component_rule_ == "persistent-homology"
    assert model.homology_.n_components == 12
    assert model.gmm_.n_components == 12
    assert model.gmm_.weights.shape == (12,)


def test_persistent_homology_labels_are_pure(model, demos):
    labels = model.homology_.labels
    assert sorted(np.unique(labels)) == list(range(12))
    seen = {}
    for k, letter in enumerate(LETTERS):
        clusters = np.unique(labels[demos.labels == k])
        assert len(clusters) == 1, f"letter {letter} split over clusters {clusters}"
        seen[letter] = int(clusters[0])
    assert len(set(seen.values())) == 12, seen  # and no cluster holds two letters


def test_conditioning_regenerates_every_letter(model, demos):
    rmse, comps = letter_rmse(model, demos)
    print("\nletters: conditioned-mean RMSE / bounding-box diagonal: "
          + " ".join(f"{c}={r:.3f}" for c, r in zip(LETTERS, rmse)))
    assert len(rmse) == 12
    assert None not in comps
    assert len(set(comps)) == 12, comps  # every letter selects its own component
    for letter, r in zip(LETTERS, rmse):
        assert r < 0.10, f"letter {letter}: RMSE {r:.3f} of the bounding-box diagonal"


def test_the_cli_defaults_keep_every_letters_timing(demos, tmp_path, capsys):
    """``drgmm fit`` with its defaults aligns the demonstrations in time (DTW); the letter index is a label, so
    each letter is aligned within its own demonstrations and its conditioned mean stays within 10 % of their mean
    motion, time-indexed (issue 20 item 8; a ridge on the index as a number warped 4 letters beyond it)."""
    from drgmm_core import cli

    demos.save(tmp_path / "letters.npz")
    assert cli.main(["fit", str(tmp_path / "letters.npz"), "-o", str(tmp_path / "model.npz"), "--json"]) == 0
    capsys.readouterr()
    model = DrGmmModel.load(tmp_path / "model.npz")
    assert model.provenance_["time_alignment"]["method"] == "dtw"
    assert model.provenance_["time_alignment"]["label_entries"] == [0]
    rmse, comps = letter_rmse(model, demos)
    assert None not in comps
    for letter, r in zip(LETTERS, rmse):
        assert r < 0.10, f"letter {letter}: RMSE {r:.3f} of the bounding-box diagonal"


def test_conditioned_component_is_the_letters_cluster(model, demos):
    """The GMM was initialised from the PH labels: s = k must select the component of letter k's cluster."""
    resp = model.gmm_.responsibilities(model.training_x_)
    for k, letter in enumerate(LETTERS):
        r = model.condition(np.array([k + 1.0]))
        assert r.in_support, letter
        assert r.responsibilities[r.component] > 0.99, letter
        owners = np.argmax(resp[demos.labels == k], axis=1)
        assert np.all(owners == r.component), letter


def test_between_f_and_g_gives_no_action(model):
    r = model.condition(np.array([6.5]))
    assert r.in_support is False
    assert r.component is None
    assert r.latent_mean is None
    assert not np.any(np.isnan(r.responsibilities)) and r.responsibilities.shape == (12,)
    assert r.responsibilities.sum() == pytest.approx(1.0)
    assert model.sample(np.array([6.5]), 3, seed=0) == []


@pytest.mark.parametrize("s", [0.0, 0.5, 12.5, 13.0, 2.5, 9.5])
def test_no_action_outside_and_between_letters(model, s):
    r = model.condition(np.array([s]))
    assert r.in_support is False and r.component is None
    assert np.all(np.isfinite(r.responsibilities))


def test_demo_pipeline_writes_figures_and_results(tmp_path):
    res = run_letters(out_dir=tmp_path, quick=True)
    for name in ("fig2_barcode.png", "fig3_letters.png", "fig4_mixing.png"):
        f = tmp_path / name
        assert f.is_file() and f.stat().st_size > 1000, name
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["n_components"] == 12
    assert results["n_demos"] == 158
    assert results["component_rule"] == "persistent-homology"
    assert len(results["rmse"]) == 12 and max(results["rmse"]) < 0.10
    assert results["between_6_7"]["in_support"] is False and results["between_6_7"]["component"] is None
    assert res["n_components"] == 12
    m = DrGmmModel.load(results["model"])
    assert m.gmm_.n_components == 12
