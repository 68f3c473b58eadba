"""The model and demo-set file formats: exact round trips, atomic writes and one-line errors for bad files."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from drgmm_core.experiments.datasets import make_shapes
from drgmm_core.model.demos import DemoSet
from drgmm_core.errors import DrgmmInputError, ModelFormatError
from drgmm_core.model.fileio import META_KEY
from drgmm_core.model import FORMAT_VERSION, MODEL_KIND, DrGmmModel


# ----------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def demos() -> DemoSet:
    return make_shapes(n_classes=3, demos_per_class=(8, 12), seed=0)


@pytest.fixture(scope="module")
def model(demos) -> DrGmmModel:
    m = DrGmmModel(n_basis=10, rho=0.98).fit(demos)
    assert m.homology_ is not None
    return m


@pytest.fixture(scope="module")
def fixed_model(demos) -> DrGmmModel:
    """K fixed (k-means++ init): a model without persistent-homology arrays."""
    m = DrGmmModel(n_basis=8, n_latent=4, n_components=2, seed=3).fit(demos)
    assert m.homology_ is None
    return m


def _rollouts(model: DrGmmModel, seed: int = 0, n: int = 12):
    rng = np.random.default_rng(seed)
    contexts = rng.choice(np.unique(model.training_x_[:, 0]), n)[:, None]
    latents = np.stack([model.sample(s, 1, seed=int(rng.integers(1 << 30)))[0].latent for s in contexts])
    rewards = -np.sum((latents - latents.mean(axis=0)) ** 2, axis=1)
    return contexts, latents, rewards


@pytest.fixture(scope="module")
def updated_model(model) -> DrGmmModel:
    m1 = model.update(*_rollouts(model, 0))
    m2 = m1.update(*_rollouts(m1, 1))
    assert (m1.version_, m2.version_) == (1, 2)
    return m2


def _model_arrays(m: DrGmmModel) -> dict[str, np.ndarray]:
    out = {
        "omega": m.dr_.omega_, "mu_nu": m.dr_.mu_nu_, "sigma_nu": m.dr_.sigma_nu_, "sigma_y": m.dr_.sigma_y_,
        "singular_values": m.dr_.singular_values_, "dr_ll": np.asarray(m.dr_.log_likelihood_, float),
        "gmm_weights": m.gmm_.weights, "gmm_means": m.gmm_.means, "gmm_covariances": m.gmm_.covariances,
        "counts": m.counts_, "reg_vector": m.reg_vector_, "context_min": m.context_min_,
        "context_max": m.context_max_, "training_x": m.training_x_,
        "dr_ridge_y": m.dr_.ridge_y_, "dr_floor_y": m.dr_.floor_y_, "dr_floor_nu": m.dr_.floor_nu_,
    }
    if m.homology_ is not None:
        out.update(barcode=m.homology_.barcode, ph_clusters=m.homology_.clusters, ph_labels=m.homology_.labels)
    return {k: np.asarray(v) for k, v in out.items()}


def _assert_bitwise_equal(a: np.ndarray, b: np.ndarray, name: str = "") -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype, name
    assert a.shape == b.shape, name
    assert a.tobytes() == b.tobytes(), name


def _assert_same_model(m: DrGmmModel, r: DrGmmModel) -> None:
    ma, ra = _model_arrays(m), _model_arrays(r)
    assert ma.keys() == ra.keys()
    for k in ma:
        _assert_bitwise_equal(ma[k], ra[k], k)
    assert r.version_ == m.version_
    assert r.get_params() == m.get_params()
    assert r.summary() == m.summary()
    assert r.provenance_ == m.provenance_
    assert r.component_rule_ == m.component_rule_
    assert (r.dof_names_, r.context_names_) == (m.dof_names_, m.context_names_)
    assert (r.n_dofs_, r.n_context_, r.n_latent_, r.n_demos_) == (m.n_dofs_, m.n_context_, m.n_latent_, m.n_demos_)
    assert r.dr_.explained_variance_ == m.dr_.explained_variance_
    assert (r.basis_.n_basis, r.basis_.width_factor, r.basis_.margin) == \
        (m.basis_.n_basis, m.basis_.width_factor, m.basis_.margin)
    assert getattr(r, "last_update_", None) == getattr(m, "last_update_", None)
    if m.homology_ is None:
        assert r.homology_ is None
    else:
        assert r.homology_.to_dict() == m.homology_.to_dict()
        assert r.homology_.n_components == m.homology_.n_components


def _contexts_to_probe(m: DrGmmModel) -> list[float]:
    lo, hi = float(m.context_min_[0]), float(m.context_max_[0])
    return [lo, hi, 0.5 * (lo + hi), lo + 0.5, lo - 3.0, hi + 3.0, 2.0]


def _assert_same_behaviour(m: DrGmmModel, r: DrGmmModel) -> None:
    for s in _contexts_to_probe(m):
        a, b = m.condition(np.array([s])), r.condition(np.array([s]))
        assert a.in_support == b.in_support and a.component == b.component
        for field in ("responsibilities", "means", "covariances", "support", "mahalanobis2"):
            _assert_bitwise_equal(getattr(a, field), getattr(b, field), field)
        if a.latent_mean is None:
            assert b.latent_mean is None
        else:
            _assert_bitwise_equal(a.latent_mean, b.latent_mean)
            _assert_bitwise_equal(m.trajectory(a.latent_mean, 50), r.trajectory(b.latent_mean, 50))
        sa, sb = m.sample(np.array([s]), 4, seed=7), r.sample(np.array([s]), 4, seed=7)
        assert len(sa) == len(sb)
        for x, y in zip(sa, sb):
            assert x.component == y.component
            _assert_bitwise_equal(x.latent, y.latent)
            _assert_bitwise_equal(x.trajectory, y.trajectory)
    grid = np.linspace(m.context_min_[0] - 1, m.context_max_[0] + 1, 37)[:, None]
    ca, cb = m.condition_batch(grid), r.condition_batch(grid)
    _assert_bitwise_equal(ca.responsibilities, cb.responsibilities)
    _assert_bitwise_equal(ca.component, cb.component)


# ----------------------------------------------------------------------------------------------- round trips
def test_loaded_model_keeps_the_prior_so_the_penalised_log_likelihood_is_the_same(model, demos, tmp_path):
    """The DR fit's prior (ridge_y_) and floors are saved: a loaded model's penalised log-likelihood is the fitted
    one's, not the unpenalised value."""
    model.save(tmp_path / "m.npz")
    r = DrGmmModel.load(tmp_path / "m.npz")
    trajs = demos.trajectories
    fitted = model.dr_.log_likelihood(trajs, penalised=True)
    assert model.dr_.ridge_y_ > 0 and fitted != model.dr_.log_likelihood(trajs)  # the prior is not a no-op here
    assert r.dr_.log_likelihood(trajs, penalised=True) == fitted
    assert (r.dr_.ridge_y_, r.dr_.floor_y_, r.dr_.floor_nu_) == \
        (model.dr_.ridge_y_, model.dr_.floor_y_, model.dr_.floor_nu_)


def test_model_file_without_the_prior_loads_and_refuses_only_the_penalised_log_likelihood(model, demos, tmp_path):
    """A file written before the prior was saved (the shipped models) loads as before; its penalised
    log-likelihood is undefined and says so in one line instead of leaving the prior out."""
    model.save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz", allow_pickle=False) as z:
        old = {k: z[k] for k in z.files if k not in ("dr_ridge_y", "dr_floor_y", "dr_floor_nu")}
    np.savez(tmp_path / "old.npz", **old)
    r = DrGmmModel.load(tmp_path / "old.npz")
    trajs = demos.trajectories
    assert r.dr_.log_likelihood(trajs) == model.dr_.log_likelihood(trajs)
    with pytest.raises(DrgmmInputError, match="prior on Sigma_y is unknown"):
        r.dr_.log_likelihood(trajs, penalised=True)
    r.save(tmp_path / "again.npz")  # and saves again as it came (the learner saves its updates of such models)
    again = DrGmmModel.load(tmp_path / "again.npz")
    assert again.dr_.ridge_y_ is None
    _assert_same_model(r, again)


@pytest.mark.parametrize("which", ["model", "fixed_model", "updated_model"])
def test_save_load_round_trip_is_exact(which, request, tmp_path):
    m = request.getfixturevalue(which)
    path = tmp_path / "m.npz"
    m.save(path)
    r = DrGmmModel.load(path)
    _assert_same_model(m, r)
    _assert_same_behaviour(m, r)


def test_round_trip_of_a_loaded_model_gives_the_same_file_contents(model, tmp_path):
    model.save(tmp_path / "a.npz")
    DrGmmModel.load(tmp_path / "a.npz").save(tmp_path / "b.npz")
    with np.load(tmp_path / "a.npz", allow_pickle=False) as za, np.load(tmp_path / "b.npz", allow_pickle=False) as zb:
        assert sorted(za.files) == sorted(zb.files)
        for k in za.files:
            if k != META_KEY:
                _assert_bitwise_equal(za[k], zb[k], k)
        assert json.loads(str(za[META_KEY][()])) == json.loads(str(zb[META_KEY][()]))


def test_updated_model_keeps_version_and_update_record(updated_model, model, tmp_path):
    assert model.version_ == 0  # update returns a new model and leaves the old one untouched
    updated_model.save(tmp_path / "u.npz")
    r = DrGmmModel.load(tmp_path / "u.npz")
    assert r.version_ == 2
    assert r.summary()["version"] == 2
    assert r.provenance_["source"] == "update" and r.provenance_["n_rollouts"] == 12
    assert set(r.last_update_) == {"eta", "kl", "n_iter", "mean_reward"}
    assert not np.array_equal(r.gmm_.means, model.gmm_.means)


def test_file_is_plain_npz_without_pickle(model, tmp_path):
    path = tmp_path / "m.npz"
    model.save(path)
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}  # raises if anything needs pickle
    assert all(a.dtype != object for a in arrays.values())
    meta = json.loads(str(arrays.pop(META_KEY)[()]))
    assert meta["kind"] == MODEL_KIND
    assert meta["format_version"] == FORMAT_VERSION
    assert meta["version"] == 0
    assert meta["dims"] == {"n_dofs": 2, "n_basis": 10, "n_latent": model.n_latent_, "n_context": 1,
                            "n_components": model.gmm_.n_components}
    for k in ("omega", "gmm_weights", "gmm_means", "gmm_covariances", "counts", "barcode", "ph_labels"):
        assert k in arrays
    _assert_bitwise_equal(arrays["omega"], model.dr_.omega_)


# ----------------------------------------------------------------------------------------------- atomic write
def _only_file(directory) -> list[str]:
    return sorted(os.listdir(directory))


@pytest.mark.parametrize("exc_type", [OSError, KeyboardInterrupt])
def test_failed_save_leaves_old_file_intact_and_no_temp_file(model, updated_model, tmp_path, monkeypatch,
                                                            exc_type):
    path = tmp_path / "m.npz"
    model.save(path)
    before = path.read_bytes()
    real_savez = np.savez

    def failing_savez(file, *args, **kwds):
        # write a real, partial archive into the temp file, then fail as a full disk or a kill would
        real_savez(file, **dict(list(kwds.items())[:3]))
        file.write(b"\0" * 1000)
        raise exc_type("simulated failure while writing")

    monkeypatch.setattr(np, "savez", failing_savez)
    with pytest.raises(exc_type, match="simulated failure"):
        updated_model.save(path)
    monkeypatch.undo()
    assert _only_file(tmp_path) == ["m.npz"]
    assert path.read_bytes() == before
    r = DrGmmModel.load(path)
    assert r.version_ == 0
    _assert_same_model(model, r)


def test_failed_demo_save_leaves_old_file_intact(demos, tmp_path, monkeypatch):
    path = tmp_path / "d.npz"
    demos.save(path)
    before = path.read_bytes()

    def failing_savez(file, *args, **kwds):
        file.write(b"PK\x03\x04partial")
        raise OSError("No space left on device")

    monkeypatch.setattr(np, "savez", failing_savez)
    with pytest.raises(OSError):
        make_shapes(n_classes=2, seed=5).save(path)
    monkeypatch.undo()
    assert _only_file(tmp_path) == ["d.npz"]
    assert path.read_bytes() == before
    assert DemoSet.load(path).n_demos == demos.n_demos


def test_save_replaces_existing_model(model, updated_model, tmp_path):
    path = tmp_path / "m.npz"
    model.save(path)
    updated_model.save(path)
    assert DrGmmModel.load(path).version_ == 2
    assert _only_file(tmp_path) == ["m.npz"]


def test_save_unfitted_model_is_an_input_error(tmp_path):
    with pytest.raises(DrgmmInputError, match="not fitted"):
        DrGmmModel().save(tmp_path / "m.npz")
    assert not (tmp_path / "m.npz").exists()


# ----------------------------------------------------------------------------------------------- bad files
def _load_error(path) -> str:
    with pytest.raises(ModelFormatError) as info:
        DrGmmModel.load(path)
    msg = str(info.value)
    assert "\n" not in msg, msg
    assert str(path) in msg
    return msg


@pytest.fixture()
def saved(model, tmp_path):
    path = tmp_path / "good.npz"
    model.save(path)
    return path


def _rewrite(src, dst, change_meta=None, extra=None, drop=()):
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k not in drop}
    if change_meta is not None:
        meta = json.loads(str(arrays[META_KEY][()]))
        change_meta(meta)
        arrays[META_KEY] = np.array(json.dumps(meta))
    arrays.update(extra or {})
    np.savez(dst, **arrays)


@pytest.mark.parametrize("fraction", [0.0, 0.0001, 0.001, 0.01, 0.1, 0.5, 0.9, 0.99, 0.999])
def test_truncated_file(saved, tmp_path, fraction):
    raw = saved.read_bytes()
    cut = min(int(len(raw) * fraction), len(raw) - 1)
    bad = tmp_path / "cut.npz"
    bad.write_bytes(raw[:cut])
    assert "truncated or corrupt" in _load_error(bad)


@pytest.mark.parametrize("cut", [1, 2, 3, 4, 5, 30, -22, -1])
def test_truncated_file_at_small_and_tail_offsets(saved, tmp_path, cut):
    raw = saved.read_bytes()
    bad = tmp_path / "cut.npz"
    bad.write_bytes(raw[:cut])
    assert "truncated or corrupt" in _load_error(bad)


@pytest.mark.parametrize("seed", range(4))
def test_random_bytes(tmp_path, seed):
    bad = tmp_path / "random.npz"
    bad.write_bytes(np.random.default_rng(seed).bytes(5000))
    assert "truncated or corrupt" in _load_error(bad)


def test_random_bytes_behind_a_zip_signature(tmp_path):
    bad = tmp_path / "random.npz"
    bad.write_bytes(b"PK\x03\x04" + np.random.default_rng(1).bytes(5000))
    assert "truncated or corrupt" in _load_error(bad)


def test_damaged_bytes_inside_the_archive(saved, tmp_path):
    raw = bytearray(saved.read_bytes())
    mid = len(raw) // 2
    raw[mid:mid + 300] = np.random.default_rng(2).bytes(300)
    bad = tmp_path / "damaged.npz"
    bad.write_bytes(bytes(raw))
    assert "truncated or corrupt" in _load_error(bad)


def test_npy_file_with_npz_name(tmp_path):
    bad = tmp_path / "array.npz"
    with open(bad, "wb") as fh:
        np.save(fh, np.arange(10.0))
    msg = _load_error(bad)
    assert "truncated or corrupt" in msg or "not a" in msg


def test_missing_file_and_directory(tmp_path):
    assert "no such file" in _load_error(tmp_path / "absent.npz")
    assert "directory" in _load_error(tmp_path)


def test_npz_without_metadata_is_not_a_model(tmp_path):
    bad = tmp_path / "plain.npz"
    np.savez(bad, omega=np.zeros((3, 2)), weights=np.ones(2))
    assert "not a drgmm model" in _load_error(bad)


def test_demo_set_file_is_not_a_model(demos, tmp_path):
    path = tmp_path / "demos.npz"
    demos.save(path)
    msg = _load_error(path)
    assert "not a drgmm model" in msg and "drgmm-demos" in msg


def test_newer_format_version(saved, tmp_path):
    bad = tmp_path / "newer.npz"
    _rewrite(saved, bad, change_meta=lambda m: m.update(format_version=99))
    msg = _load_error(bad)
    assert "newer" in msg and "99" in msg


def test_same_format_version_rewritten_still_loads(saved, tmp_path, model):
    """Control for the rewrite helper: an unchanged rewrite loads and equals the model."""
    ok = tmp_path / "same.npz"
    _rewrite(saved, ok, change_meta=lambda m: None)
    _assert_same_model(model, DrGmmModel.load(ok))


def test_non_integer_format_version(saved, tmp_path):
    bad = tmp_path / "v.npz"
    _rewrite(saved, bad, change_meta=lambda m: m.update(format_version="1"))
    assert "format_version" in _load_error(bad)


def test_pickled_object_array(saved, tmp_path):
    bad = tmp_path / "pickled.npz"
    _rewrite(saved, bad, extra={"evil": np.array([{"a": 1}, None], dtype=object)})
    assert "pickle" in _load_error(bad)


def test_corrupt_metadata_json(saved, tmp_path):
    bad = tmp_path / "meta.npz"
    _rewrite(saved, bad, extra={META_KEY: np.array("{not json")})
    assert "corrupt metadata" in _load_error(bad)


def test_missing_array(saved, tmp_path):
    bad = tmp_path / "missing.npz"
    _rewrite(saved, bad, drop=("gmm_means",))
    msg = _load_error(bad)
    assert "missing" in msg and "gmm_means" in msg


def test_inconsistent_shapes(saved, tmp_path):
    bad = tmp_path / "shape.npz"
    with np.load(saved, allow_pickle=False) as z:
        omega = z["omega"]
    _rewrite(saved, bad, extra={"omega": omega[:, :-1]})
    assert "omega" in _load_error(bad)


def test_missing_metadata_field(saved, tmp_path):
    bad = tmp_path / "field.npz"
    _rewrite(saved, bad, change_meta=lambda m: m.pop("settings"))
    assert "inconsistent contents" in _load_error(bad)


# ----------------------------------------------------------------------------------------------- demo sets
def _assert_same_demos(a: DemoSet, b: DemoSet) -> None:
    assert a.n_demos == b.n_demos
    for x, y in zip(a.trajectories, b.trajectories):
        _assert_bitwise_equal(x, y)
    _assert_bitwise_equal(a.contexts, b.contexts)
    assert a.dof_names == b.dof_names and a.context_names == b.context_names
    if a.labels is None:
        assert b.labels is None
    else:
        assert np.array_equal(a.labels, b.labels)


def test_demo_set_round_trip_equal_lengths(demos, tmp_path):
    path = tmp_path / "d.npz"
    demos.save(path)
    with np.load(path, allow_pickle=False) as z:
        assert "trajectories" in z.files and "points" not in z.files and "lengths" not in z.files
        assert z["trajectories"].shape == (demos.n_demos, 200, 2)
    _assert_same_demos(demos, DemoSet.load(path))


def test_demo_set_round_trip_unequal_lengths(tmp_path):
    d = make_shapes(n_classes=3, seed=4, variable_length=True)
    lengths = [len(t) for t in d.trajectories]
    assert len(set(lengths)) > 1
    path = tmp_path / "d.npz"
    d.save(path)
    with np.load(path, allow_pickle=False) as z:
        assert "trajectories" not in z.files
        assert z["points"].shape == (sum(lengths), 2)
        assert z["lengths"].tolist() == lengths
    _assert_same_demos(d, DemoSet.load(path))


def test_demo_set_round_trip_without_labels_and_with_names(tmp_path):
    rng = np.random.default_rng(0)
    d = DemoSet([rng.normal(size=(n, 3)) for n in (5, 7, 5)], np.array([[1.0, -2.0], [3.0, 4.5], [0.0, 0.0]]),
                dof_names=["q1", "q2", "q3"], context_names=["x", "y"])
    path = tmp_path / "d.npz"
    d.save(path)
    r = DemoSet.load(path)
    _assert_same_demos(d, r)
    assert r.labels is None and r.n_context == 2 and r.n_dofs == 3


def _demo_error(tmp_path, error, **arrays) -> str:
    path = tmp_path / "bad_demos.npz"
    np.savez(path, **arrays)
    with pytest.raises(error) as info:
        DemoSet.load(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg
    return msg


def test_demo_load_missing_contexts(tmp_path):
    msg = _demo_error(tmp_path, ModelFormatError, trajectories=np.zeros((3, 10, 2)))
    assert "contexts" in msg


def test_demo_load_missing_trajectories(tmp_path):
    msg = _demo_error(tmp_path, ModelFormatError, contexts=np.zeros((3, 1)))
    assert "trajectories" in msg


def test_demo_load_lengths_not_summing(tmp_path):
    msg = _demo_error(tmp_path, ModelFormatError, points=np.zeros((20, 2)), lengths=np.array([5, 5, 5]),
                      contexts=np.zeros((3, 1)))
    assert "lengths" in msg


def test_demo_load_negative_length(tmp_path):
    msg = _demo_error(tmp_path, ModelFormatError, points=np.zeros((10, 2)), lengths=np.array([12, -2]),
                      contexts=np.zeros((2, 1)))
    assert "lengths" in msg


def test_demo_load_nan_in_trajectories(tmp_path):
    t = np.random.default_rng(0).normal(size=(3, 10, 2))
    t[1, 4, 0] = np.nan
    msg = _demo_error(tmp_path, DrgmmInputError, trajectories=t, contexts=np.zeros((3, 1)))
    assert "NaN" in msg and "demonstration 1" in msg


def test_demo_load_nan_in_contexts(tmp_path):
    msg = _demo_error(tmp_path, DrgmmInputError, trajectories=np.zeros((3, 10, 2)),
                      contexts=np.array([[1.0], [np.inf], [2.0]]))
    assert "NaN" in msg


def test_demo_load_wrong_contexts_length(tmp_path):
    msg = _demo_error(tmp_path, DrgmmInputError, trajectories=np.zeros((3, 10, 2)), contexts=np.zeros((4, 1)))
    assert "contexts" in msg


def test_demo_load_two_dimensional_trajectories(tmp_path):
    msg = _demo_error(tmp_path, ModelFormatError, trajectories=np.zeros((10, 2)), contexts=np.zeros((10, 1)))
    assert "trajectories" in msg


def test_demo_load_non_string_names(tmp_path):
    msg = _demo_error(tmp_path, ModelFormatError, trajectories=np.zeros((3, 10, 2)), contexts=np.zeros((3, 1)),
                      dof_names=np.array([1, 2]))
    assert "dof_names" in msg


def test_demo_load_corrupt_and_model_file(model, tmp_path):
    bad = tmp_path / "junk.npz"
    bad.write_bytes(b"junk" * 100)
    with pytest.raises(ModelFormatError, match="truncated or corrupt"):
        DemoSet.load(bad)
    mpath = tmp_path / "model.npz"
    model.save(mpath)
    with pytest.raises(ModelFormatError, match="contexts"):
        DemoSet.load(mpath)


def test_atomic_write_bytes_replaces_a_file_whole_or_not_at_all(saved, tmp_path, monkeypatch):
    """A received model file: written whole into a new directory, loadable; a write that fails leaves the old file
    and no temp file."""
    from drgmm_core.model import fileio

    data = saved.read_bytes()
    path = tmp_path / "cache" / "sub" / "m.npz"
    fileio.atomic_write_bytes(path, data)
    assert path.read_bytes() == data and DrGmmModel.load(path).version_ == DrGmmModel.load(saved).version_
    assert _only_file(path.parent) == ["m.npz"]

    real = fileio._atomic_write

    def failing(target, write):
        def half(fh):
            fh.write(data[: len(data) // 2])
            raise OSError("simulated full disk")
        return real(target, half)

    monkeypatch.setattr(fileio, "_atomic_write", failing)
    with pytest.raises(OSError, match="simulated full disk"):
        fileio.atomic_write_bytes(path, b"other bytes")
    monkeypatch.undo()
    assert path.read_bytes() == data and _only_file(path.parent) == ["m.npz"]


# ----------------------------------------------------------------------------------------------- file mode
def test_new_file_gets_the_mode_a_plain_open_would(model, tmp_path):
    plain = tmp_path / "plain.bin"
    plain.write_bytes(b"x")
    path = tmp_path / "m.npz"
    model.save(path)
    assert (path.stat().st_mode & 0o777) == (plain.stat().st_mode & 0o777)


def test_overwrite_keeps_the_existing_mode(model, tmp_path):
    path = tmp_path / "m.npz"
    model.save(path)
    os.chmod(path, 0o640)
    model.save(path)
    assert (path.stat().st_mode & 0o777) == 0o640


# ----------------------------------------------------------------------------------------------- exact parameters
def test_the_mixture_is_loaded_with_its_stored_parameters_exactly(saved, tmp_path, model):
    """load builds the GMM from the stored parameters (GMM(..., normalize=False)) instead of constructing it and
    then patching its weights: the weights are bit-exact, and weights that do not sum to 1 are a corrupt file,
    not silently renormalised."""
    m = DrGmmModel.load(saved)
    _assert_bitwise_equal(m.gmm_.weights, model.gmm_.weights)
    bad = tmp_path / "bad_weights.npz"
    _rewrite(saved, bad, extra={"gmm_weights": 2.0 * model.gmm_.weights})
    msg = _load_error(bad)
    assert "sum to 1" in msg
