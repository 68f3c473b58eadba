"""The models shipped in models/ load with the safe reader and agree with a fresh build; `make models` fails loudly."""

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
    "feeding", "feeding_mistaught", "peg", "peg_robot"])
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


# ----------------------------------------------------------------------------------------------- make models
def _small_model() -> DrGmmModel:
    from drgmm_core.experiments.datasets import make_shapes

    return DrGmmModel(n_basis=5, n_latent=2, n_components=2, seed=0).fit(
        make_shapes(n_classes=2, demos_per_class=(6, 6), seed=0))


def test_main_exits_non_zero_when_a_builder_fails(tmp_path, monkeypatch, capsys):
    """`make models` must fail when a model is not rebuilt (it returned 0 and kept the stale file)."""
    from drgmm_core import threads
    from drgmm_core.errors import DrgmmInputError

    def no_data():
        raise DrgmmInputError("letters: A.mat not found")

    blas = []
    monkeypatch.setattr(threads, "configure_blas", blas.append)  # the entry point chooses one thread
    monkeypatch.setitem(shipped.BUILDERS, "letters", no_data)
    monkeypatch.setitem(shipped.BUILDERS, "feeding", _small_model)
    monkeypatch.setitem(shipped.BUILDERS, "feeding_mistaught", _small_model)
    monkeypatch.setitem(shipped.BUILDERS, "peg", _small_model)
    monkeypatch.setitem(shipped.BUILDERS, "peg_robot", _small_model)
    assert shipped.main(["--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "letters: not rebuilt" in err and "A.mat not found" in err
    # the others are still built
    assert sorted(p.name for p in tmp_path.iterdir()) == ["feeding.npz", "feeding_mistaught.npz", "peg.npz",
                                                              "peg_robot.npz"]
    assert blas == [1]
    assert DrGmmModel.load(tmp_path / "peg.npz").provenance_["shipped"] == "peg"
    assert shipped.main(["--out", str(tmp_path), "--only", "feeding"]) == 0


def test_a_builder_bug_keeps_its_traceback(tmp_path, monkeypatch):
    from drgmm_core import threads

    def bug():
        raise TypeError("a bug in a builder")

    monkeypatch.setattr(threads, "configure_blas", lambda n: None)
    monkeypatch.setitem(shipped.BUILDERS, "feeding", bug)
    with pytest.raises(TypeError):
        shipped.main(["--out", str(tmp_path), "--only", "feeding"])


def test_models_are_package_data_and_the_top_level_folder():
    """The shipped models are found through importlib.resources (as in a wheel or a colcon install); in the
    checkout the package folder is a relative symlink to models/, which `make models` writes."""
    from importlib import resources
    from pathlib import Path

    assert shipped.MODELS_DIR == resources.files("drgmm_core.experiments") / "models"
    repo = Path(__file__).resolve().parents[2]
    link = repo / "drgmm_core" / "experiments" / "models"
    assert link.is_symlink() and not Path(link.readlink()).is_absolute()
    assert link.resolve() == (repo / "models").resolve()
    for name in shipped.NAMES:
        assert shipped.path_of(name).resolve() == (repo / "models" / f"{name}.npz").resolve()
