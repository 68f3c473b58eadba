"""DR-ProMP (paper Sec. II-A and Appendix): the Woodbury E-step against the naive formulas with the full
Gamma = I (x) Sigma_y + H Omega Sigma_nu Omega^T H^T, EM monotonicity of the objective (the weighted marginal
log-likelihood plus the prior on Sigma_y), and the equivalence of integer weights d_j with repeated demonstrations."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.stats import multivariate_normal

from drgmm_core import BasisSettings, DrgmmInputError, DRProMP, ProMP
from drgmm_core.model.promp import phase, segment_statistics
from drgmm_core.model.reduction import _Groups, n_latent_for_variance
import numutil


def smooth_trajectory(rng, n_steps, d, n_waves=3, noise=0.05):
    return numutil.smooth_trajectory(rng, n_steps, d, n_waves, noise)


def random_spd(rng, n, scale=1.0, jitter=0.2):
    return numutil.random_spd(rng, n, scale, jitter)


def model_with_random_parameters(rng, basis, d, m):
    model = DRProMP(basis, n_latent=m)
    model.n_dofs_ = d
    model.omega_ = rng.normal(size=(d * basis.n_basis, m))
    model.mu_nu_ = rng.normal(size=m)
    model.sigma_nu_ = random_spd(rng, m)
    model.sigma_y_ = random_spd(rng, d, 0.05)  # full: correlated DoF noise
    return model


def design_for(basis, n_steps, d):
    """Stacked H_j = [Psi_1^T; ...; Psi_N^T] through ProMP.design with the same basis."""
    promp = ProMP(n_basis=basis.n_basis, width_factor=basis.width_factor, margin=basis.margin)
    return promp.design(phase(n_steps), d)


def naive_posterior(model, y):
    """The paper's E-step with the explicit (N_j d) x (N_j d) matrix Gamma."""
    n, d = y.shape
    H = design_for(model.basis, n, d)
    HO = H @ model.omega_
    gamma = np.kron(np.eye(n), model.sigma_y_) + HO @ model.sigma_nu_ @ HO.T
    Y = y.reshape(-1)  # rows (t, dof), the order of H's rows
    m0 = HO @ model.mu_nu_
    gain = model.sigma_nu_ @ HO.T @ np.linalg.inv(gamma)
    mu = model.mu_nu_ + gain @ (Y - m0)
    cov = model.sigma_nu_ - gain @ HO @ model.sigma_nu_
    ll = multivariate_normal(m0, gamma).logpdf(Y)
    return mu, cov, ll


def posterior_cov_of(post, groups, j):
    for g, idx in enumerate(groups.index):
        if j in idx:
            return post["covs"][g]
    raise AssertionError(j)


@pytest.mark.parametrize("lengths", [[7, 7, 7, 7, 7], [5, 8, 12, 8, 6, 12]], ids=["one-length", "multi-length"])
def test_woodbury_e_step_equals_naive_gamma_formulas(lengths):
    rng = np.random.default_rng(0)
    d, n_f, m = 2, 4, 3
    basis = BasisSettings(n_f, width_factor=0.8)
    trajs = [smooth_trajectory(rng, n, d) for n in lengths]
    model = model_with_random_parameters(rng, basis, d, m)
    stats = segment_statistics(basis, trajs)
    groups = _Groups(stats)
    post = model._e_step(stats, groups)
    for j, y in enumerate(trajs):
        mu, cov, ll = naive_posterior(model, y)
        np.testing.assert_allclose(post["mu"][j], mu, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(posterior_cov_of(post, groups, j), cov, rtol=1e-9, atol=1e-11)
        np.testing.assert_allclose(post["loglik"][j], ll, rtol=1e-10, atol=1e-9)
    # the public weighted marginal log-likelihood is sum_j d_j log N(Y^j | H Omega mu_nu, Gamma_j)
    w = rng.uniform(0.5, 2.0, size=len(trajs))
    naive = sum(wj * naive_posterior(model, y)[2] for wj, y in zip(w, trajs))
    np.testing.assert_allclose(model.log_likelihood(trajs, w), naive, rtol=1e-10)


def test_e_step_after_fit_still_matches_naive_formulas():
    rng = np.random.default_rng(1)
    basis = BasisSettings(5)
    trajs = [smooth_trajectory(rng, n, 2) for n in (9, 11, 9, 14, 11, 10, 9, 12)]
    model = DRProMP(basis, n_latent=3, max_iter=20).fit(trajs)
    stats = segment_statistics(basis, trajs)
    groups = _Groups(stats)
    post = model._e_step(stats, groups)
    for j, y in enumerate(trajs):
        mu, cov, ll = naive_posterior(model, y)
        np.testing.assert_allclose(post["mu"][j], mu, rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(posterior_cov_of(post, groups, j), cov, rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(post["loglik"][j], ll, rtol=1e-9)
    # the last trace entry is the log-likelihood of the parameters that entered the last E-step
    assert model.log_likelihood_[-1] <= model.log_likelihood(trajs) + 1e-9 * abs(model.log_likelihood_[-1])


# --------------------------------------------------------------------------------------- eq. (30), (31)
@settings(max_examples=25, deadline=None)
@given(sv=st.lists(st.floats(0.0, 100.0), min_size=1, max_size=12), rho=st.floats(0.01, 1.0))
def test_n_latent_for_variance_is_the_smallest_count_reaching_rho(sv, rho):
    sv = np.sort(np.asarray(sv))[::-1]
    m = n_latent_for_variance(sv, rho)
    assert 1 <= m <= len(sv)
    total = np.sum(sv ** 2)
    if total > 0:
        frac = np.cumsum(sv ** 2) / total
        assert frac[m - 1] >= rho - 1e-9
        if m > 1:
            assert frac[m - 2] < rho


@pytest.mark.parametrize("rho", [0.0, -0.1, 1.5])
def test_n_latent_for_variance_rejects_bad_rho(rho):
    with pytest.raises(DrgmmInputError):
        n_latent_for_variance(np.array([3.0, 1.0]), rho)


def test_latents_are_the_least_squares_solution_of_eq31():
    rng = np.random.default_rng(2)
    basis = BasisSettings(6)
    trajs = [smooth_trajectory(rng, n, 2) for n in (20, 26, 31, 20, 26)]
    model = DRProMP(basis, n_latent=4, max_iter=10).fit(trajs)
    nu = model.latents(trajs)
    for j, y in enumerate(trajs):
        A = design_for(basis, len(y), 2) @ model.omega_
        np.testing.assert_allclose(nu[j], np.linalg.lstsq(A, y.reshape(-1), rcond=None)[0], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(model.latents_, nu, atol=1e-12)
    assert model.omega_from_latent(nu).shape == (len(trajs), 2 * 6)


def test_pca_init_and_em_recover_a_planted_latent_subspace():
    rng = np.random.default_rng(3)
    d, n_f, m = 2, 6, 2
    basis = BasisSettings(n_f)
    om_true = np.linalg.qr(rng.normal(size=(d * n_f, m)))[0]
    promp = ProMP(n_basis=n_f)
    promp.n_dofs_ = d
    nus = rng.normal(size=(40, m)) * [3.0, 1.0] + [1.0, -2.0]
    noise = 1e-2
    trajs = [promp.trajectory(om_true @ nu, 50) + noise * rng.normal(size=(50, d)) for nu in nus]
    model = DRProMP(basis, n_latent=m, max_iter=50).fit(trajs)
    q = np.linalg.qr(model.omega_)[0]
    np.testing.assert_allclose(q @ q.T, om_true @ om_true.T, atol=2e-2)
    # the noise covariance is estimated close to noise^2 I
    np.testing.assert_allclose(model.sigma_y_, noise ** 2 * np.eye(d), atol=0.3 * noise ** 2)
    # reconstruction of the demos through the latents is at noise level
    rec = [promp.trajectory(model.omega_from_latent(nu), 50) for nu in model.latents_]
    rms = np.sqrt(np.mean([(r - y) ** 2 for r, y in zip(rec, trajs)]))
    assert rms < 1.5 * noise


def test_rho_selects_n_latent_and_reports_explained_variance():
    rng = np.random.default_rng(4)
    trajs = [smooth_trajectory(rng, 30, 2) for _ in range(20)]
    model = DRProMP(BasisSettings(6), rho=0.9, max_iter=2).fit(trajs)
    sv = model.singular_values_
    assert model.n_latent_ == n_latent_for_variance(sv, 0.9)
    assert model.omega_.shape == (12, model.n_latent_)
    np.testing.assert_allclose(model.explained_variance_, np.sum(sv[:model.n_latent_] ** 2) / np.sum(sv ** 2))
    assert model.explained_variance_ >= 0.9 - 1e-12


@pytest.mark.parametrize("w", [np.array([1.0, -1.0, 1.0]), np.array([0.0, 0.0, 0.0]),
                               np.array([1.0, np.nan, 1.0]), np.array([1.0, 1.0])])
def test_fit_rejects_bad_sample_weights(w):
    rng = np.random.default_rng(5)
    trajs = [smooth_trajectory(rng, 20, 2) for _ in range(3)]
    with pytest.raises(DrgmmInputError):
        DRProMP(BasisSettings(4), n_latent=2).fit(trajs, sample_weight=w)


# ----------------------------------------------------------------------------------- EM monotonicity
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), multi_length=st.booleans(), n_latent=st.integers(1, 4),
       n_demos=st.integers(5, 14))
def test_weighted_em_log_likelihood_never_decreases(seed, multi_length, n_latent, n_demos):
    rng = np.random.default_rng(seed)
    d, n_f = 2, 5
    lengths = rng.integers(15, 40, size=n_demos) if multi_length else np.full(n_demos, 25)
    trajs = [smooth_trajectory(rng, int(n), d) for n in lengths]
    w = rng.uniform(0.05, 5.0, size=n_demos)
    model = DRProMP(BasisSettings(n_f), n_latent=n_latent, max_iter=30, tol=-np.inf).fit(trajs, w)
    ll = np.asarray(model.log_likelihood_)
    assert len(ll) == 30 and np.all(np.isfinite(ll))
    # what EM never decreases is the objective, the log-likelihood plus the default reg_covar's prior on Sigma_y
    # (docs/derivations.md, "The objective"; tests/model/test_reduction_objective.py)
    obj = np.asarray(model.objective_)
    steps = np.diff(obj)
    assert np.all(steps >= -1e-9 * np.abs(obj[1:])), steps.min()
    # the trace holds the objective of the parameters entering each E-step: after the last M-step the objective
    # is at least the last recorded value
    assert model.log_likelihood(trajs, w, penalised=True) >= obj[-1] - 1e-9 * abs(obj[-1])
    for S in (model.sigma_nu_, model.sigma_y_):
        np.testing.assert_allclose(S, S.T, atol=1e-12)
        np.linalg.cholesky(S)


def test_em_improves_on_the_pca_initialisation():
    rng = np.random.default_rng(6)
    trajs = [smooth_trajectory(rng, n, 2) for n in rng.integers(20, 35, size=12)]
    model = DRProMP(BasisSettings(6), n_latent=3, max_iter=60).fit(trajs)
    assert model.log_likelihood_[-1] > model.log_likelihood_[0] + 1.0
    assert model.n_iter_ == len(model.log_likelihood_)


# ------------------------------------------------------------------ integer weights == repeated demos
def _repeat(trajs, counts):
    return [y for y, c in zip(trajs, counts) for _ in range(int(c))]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), multi_length=st.booleans())
def test_m_step_with_integer_weights_equals_m_step_on_repeated_demos(seed, multi_length):
    rng = np.random.default_rng(seed)
    d, n_f, m = 2, 5, 3
    basis = BasisSettings(n_f)
    n_demos = 6
    lengths = rng.integers(12, 30, size=n_demos) if multi_length else np.full(n_demos, 20)
    trajs = [smooth_trajectory(rng, int(n), d) for n in lengths]
    counts = rng.integers(1, 4, size=n_demos)
    a = model_with_random_parameters(rng, basis, d, m)
    b = model_with_random_parameters(np.random.default_rng(0), basis, d, m)
    for name in ("omega_", "mu_nu_", "sigma_nu_", "sigma_y_"):
        setattr(b, name, getattr(a, name).copy())
    stats_a = segment_statistics(basis, trajs)
    stats_b = segment_statistics(basis, _repeat(trajs, counts))
    ga, gb = _Groups(stats_a), _Groups(stats_b)
    post_a, post_b = a._e_step(stats_a, ga), b._e_step(stats_b, gb)
    np.testing.assert_allclose(counts @ post_a["loglik"], post_b["loglik"].sum(), rtol=1e-11)
    a._m_step(stats_a, ga, post_a, counts.astype(float))
    b._m_step(stats_b, gb, post_b, np.ones(int(counts.sum())))
    for name in ("omega_", "mu_nu_", "sigma_nu_", "sigma_y_"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-8, atol=1e-10, err_msg=name)


def _invariants(model):
    """Quantities that do not depend on the basis of the latent space (PCA signs are arbitrary)."""
    om = model.omega_
    return {"mean_weights": om @ model.mu_nu_, "cov_weights": om @ model.sigma_nu_ @ om.T,
            "projector": om @ np.linalg.pinv(om), "sigma_y": model.sigma_y_}


@pytest.mark.parametrize("multi_length", [False, True])
def test_fit_with_integer_weights_equals_fit_on_repeated_demos(multi_length):
    rng = np.random.default_rng(7)
    basis = BasisSettings(5)
    n_demos = 8
    lengths = rng.integers(15, 30, size=n_demos) if multi_length else np.full(n_demos, 22)
    trajs = [smooth_trajectory(rng, int(n), 2) for n in lengths]
    counts = rng.integers(1, 5, size=n_demos)
    a = DRProMP(basis, n_latent=3, max_iter=25, tol=-np.inf).fit(trajs, counts.astype(float))
    b = DRProMP(basis, n_latent=3, max_iter=25, tol=-np.inf).fit(_repeat(trajs, counts))
    # the PCA initialisation is the SVD of diag(sqrt(d_j / sum d)) W: same Gram matrix as the repeated rows
    np.testing.assert_allclose(a.singular_values_[:3], b.singular_values_[:3], rtol=1e-10)
    np.testing.assert_allclose(a.log_likelihood_, b.log_likelihood_, rtol=1e-8)
    ia, ib = _invariants(a), _invariants(b)
    for key in ia:
        np.testing.assert_allclose(ia[key], ib[key], rtol=1e-6, atol=1e-8, err_msg=key)


def test_fit_is_invariant_to_scaling_all_weights():
    rng = np.random.default_rng(8)
    basis = BasisSettings(5)
    trajs = [smooth_trajectory(rng, n, 2) for n in rng.integers(15, 30, size=9)]
    w = rng.uniform(0.1, 2.0, size=9)
    a = DRProMP(basis, n_latent=2, max_iter=15, tol=-np.inf).fit(trajs, w)
    b = DRProMP(basis, n_latent=2, max_iter=15, tol=-np.inf).fit(trajs, 1000.0 * w)
    np.testing.assert_allclose(1000.0 * np.asarray(a.log_likelihood_), b.log_likelihood_, rtol=1e-9)
    for name in ("omega_", "mu_nu_", "sigma_nu_", "sigma_y_"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-7, atol=1e-10, err_msg=name)


def test_zero_weight_demo_has_no_influence():
    rng = np.random.default_rng(9)
    basis = BasisSettings(5)
    trajs = [smooth_trajectory(rng, 25, 2) for _ in range(8)]
    outlier = 50.0 + smooth_trajectory(rng, 25, 2)
    w = np.ones(9)
    w[-1] = 0.0
    a = DRProMP(basis, n_latent=2, max_iter=10, tol=-np.inf).fit(trajs + [outlier], w)
    b = DRProMP(basis, n_latent=2, max_iter=10, tol=-np.inf).fit(trajs)
    ia, ib = _invariants(a), _invariants(b)
    for key in ia:
        np.testing.assert_allclose(ia[key], ib[key], rtol=1e-6, atol=1e-8, err_msg=key)
