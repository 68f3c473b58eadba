"""Degenerate demo sets (docs/derivations.md, "Covariance floor"): noise-free demos in the basis' span whose variation
is rank one, identical demos, a constant DoF, fewer demos than M_f. The fit stays well defined (covariances held at
their floor, M_f at the weights' rank, EM's objective monotone to rounding); a set with nothing to model, or one
demonstration, is one error line from `drgmm fit`."""

import numpy as np
import pytest

from drgmm_core import BasisSettings, DRProMP
from drgmm_core.cli import main
from drgmm_core.model.demos import DemoSet
from drgmm_core.model.promp import phase
from drgmm_core.model.reduction import FLOOR, floor_eigenvalues

N_F, D, N_T = 10, 7, 100


def _sets():
    """name -> (trajectories, contexts): all but the first exactly in the span of the N_F basis (no residual)."""
    Phi = BasisSettings(N_F)(phase(N_T))
    rng = np.random.default_rng(3)
    W0, Wd, W2 = (rng.normal(size=(N_F, D)) for _ in range(3))
    c = np.linspace(0.0, 1.0, 20)
    W0c, Wdc = W0.copy(), Wd.copy()
    W0c[:, 3], Wdc[:, 3] = 0.3, 0.0  # DoF 3 constant
    W0z, Wdz = W0.copy(), Wd.copy()
    W0z[:, 3], Wdz[:, 3] = 0.0, 0.0  # DoF 3 zero throughout
    z = phase(N_T)[:, None]
    base = np.sin(np.pi * z * np.arange(1, D + 1) / 3)  # not in the span: Sigma_y above its floor, Sigma_nu at it
    return {
        "rank_one_off_span": ([base + s * z * np.linspace(0.2, 1.0, D) for s in c], c),
        "rank_one": ([Phi @ (W0 + s * Wd) for s in c], c),
        "rank_one_lengths": ([BasisSettings(N_F)(phase(int(n))) @ (W0 + s * Wd)  # the Kronecker M-step
                              for s, n in zip(c, rng.integers(60, 140, size=len(c)))], c),
        "identical": ([Phi @ W0 for _ in c], c),
        "fewer_than_latent": ([Phi @ (W0 + s * Wd + s ** 2 * W2) for s in c[:3]], c[:3]),
        "constant_dof": ([Phi @ (W0c + s * Wdc) for s in c], c),
        "zero_dof": ([Phi @ (W0z + s * Wdz) for s in c], c),
    }


SETS = _sets()
#: the rank of each set's weight matrix (the noise-free weights W0 + s Wd span two directions)
RANK = {"rank_one_off_span": 2, "rank_one": 2, "rank_one_lengths": 2, "identical": 1, "fewer_than_latent": 3,
        "constant_dof": 2, "zero_dof": 2}


@pytest.mark.parametrize("name", sorted(SETS))
@pytest.mark.parametrize("n_latent", [None, 5])
def test_degenerate_set_fits_with_floored_covariances(name, n_latent):
    trajs, _ = SETS[name]
    dr = DRProMP(BasisSettings(N_F), n_latent=n_latent).fit(trajs)
    per_sample = np.mean([np.mean(t ** 2) for t in trajs])
    assert dr.floor_y_ == pytest.approx(FLOOR * per_sample, rel=1e-12)
    for S, floor in ((dr.sigma_y_, dr.floor_y_), (dr.sigma_nu_, dr.floor_nu_)):
        lam = np.linalg.eigvalsh(S)
        assert lam[0] >= floor - 64 * np.finfo(float).eps * lam[-1], (lam[0], floor)  # eigh's rounding
        np.linalg.cholesky(S)
    # M_f stops at the rank of the demos' weights (uncentred: their mean direction and their variation)
    assert dr.n_latent_ == dr.omega_.shape[1] <= RANK[name]
    if n_latent is not None:
        assert dr.n_latent_ == RANK[name]
    ll = np.asarray(dr.log_likelihood_)
    assert np.all(np.isfinite(ll)) and np.all(np.isfinite(dr.latents_))
    if dr.n_latent_ < RANK[name] or len({len(t) for t in trajs}) > 1:  # M_f below the rank: the mean approximated
        return
    # with every direction kept, the mean motion is the demos' mean projected on the basis (itself, in the span)
    Phi = BasisSettings(N_F)(phase(N_T))
    mean = Phi @ dr.omega_from_latent(dr.mu_nu_).reshape(D, N_F).T
    projected = Phi @ np.linalg.lstsq(Phi, np.mean(trajs, axis=0), rcond=None)[0]
    np.testing.assert_allclose(mean, projected, atol=1e-6 * np.abs(trajs).max())


@pytest.mark.parametrize("name", sorted(SETS))
@pytest.mark.parametrize("n_latent", [None, 5])
@pytest.mark.parametrize("reg_covar", [0.0, 1e-9, 1e-3])
def test_em_on_a_degenerate_set_does_not_decrease_the_objective_beyond_rounding(name, n_latent, reg_covar):
    """The floor's M-step is exact, and so is the prior's (the default reg_covar 1e-9 included); with reg_covar 0
    the objective is the log-likelihood."""
    trajs, _ = SETS[name]
    dr = DRProMP(BasisSettings(N_F), n_latent=n_latent, max_iter=30, tol=-np.inf, reg_covar=reg_covar).fit(trajs)
    obj = np.asarray(dr.objective_)
    # with Sigma_y at its floor the quadratic term of every sample is ~d / FLOOR, so the log-likelihood carries a
    # rounding of about eps * d / FLOOR per sample: steps down are never larger than that
    rounding = np.finfo(float).eps * D / FLOOR * sum(len(t) for t in trajs)
    assert np.all(np.diff(obj) >= -rounding), (np.diff(obj).min(), rounding)
    assert obj[-1] >= obj[0] - rounding
    assert dr.log_likelihood(trajs, penalised=True) >= obj[-1] - rounding  # the last M-step (not recorded) too
    if reg_covar == 0.0:
        np.testing.assert_array_equal(obj, dr.log_likelihood_)


def test_floor_eigenvalues_is_the_constrained_maximum_likelihood():
    rng = np.random.default_rng(0)
    V = np.linalg.qr(rng.normal(size=(4, 4)))[0]
    S = (V * np.array([0.0, 1e-20, 0.5, 2.0])) @ V.T
    floor = 1e-3
    C = floor_eigenvalues(S, floor)
    np.testing.assert_allclose(np.linalg.eigvalsh(C), [1e-3, 1e-3, 0.5, 2.0], rtol=1e-9)

    def objective(X):
        return -np.linalg.slogdet(X)[1] - np.trace(np.linalg.solve(X, S))

    for _ in range(200):  # every feasible neighbour (X >= floor I) is no better
        E = rng.normal(size=(4, 4)) * 1e-3
        X = floor_eigenvalues(C + 0.5 * (E + E.T), floor)
        assert objective(X) <= objective(C) + 1e-12
    well = (V * np.array([1.0, 2.0, 3.0, 4.0])) @ V.T
    assert floor_eigenvalues(well, floor) is well  # unchanged (bitwise) above the floor
    assert floor_eigenvalues(S, 0.0) is S  # no floor


def _save(tmp_path, trajs, contexts):
    path = tmp_path / "demos.npz"
    DemoSet(trajs, contexts).save(path)
    return path


@pytest.mark.parametrize("name", sorted(SETS))
@pytest.mark.parametrize("extra", [[], ["--n-latent", "5"], ["--rho", "1.0"], ["--align", "none"]])
def test_drgmm_fit_on_a_degenerate_set_writes_a_model(tmp_path, capsys, name, extra):
    path = _save(tmp_path, *SETS[name])
    assert main(["fit", str(path), "-o", str(tmp_path / "m.npz"), *extra]) == 0, capsys.readouterr().err
    assert (tmp_path / "m.npz").exists()


@pytest.mark.parametrize("trajs,contexts,expected", [
    ([np.zeros((50, 3)) for _ in range(5)], np.arange(5.0), "every sample of every demonstration is zero"),
    ([np.ones((50, 3))], np.zeros(1), "a fit needs at least 2"),
])
def test_drgmm_fit_on_a_set_with_nothing_to_model_is_one_error_line(tmp_path, capsys, trajs, contexts, expected):
    path = _save(tmp_path, trajs, contexts)
    assert main(["fit", str(path), "-o", str(tmp_path / "m.npz")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err and "Traceback" not in err, err
    assert not (tmp_path / "m.npz").exists()
