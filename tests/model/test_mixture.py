"""Weighted GMM (paper Sec. III-A, eqs. 6-13, 19-23): EM against scikit-learn from the same initialisation,
conditioning (eqs. 15-18) against gmr, and EM invariants as hypothesis properties."""

import warnings

import gmr
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.stats import multivariate_normal
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from drgmm_core import DrgmmInputError, GMM
from drgmm_core.model.mixture import kmeans_labels, weighted_statistics
import numutil


def blobs(rng, sizes, dim, spread=4.0):
    centres = rng.normal(size=(len(sizes), dim)) * spread
    parts = []
    for c, n in zip(centres, sizes):
        a = rng.normal(size=(dim, dim)) * 0.3 + np.eye(dim)
        parts.append(c + rng.normal(size=(n, dim)) @ a.T)
    return np.vstack(parts)


def random_spd(rng, n, scale=1.0, jitter=0.2):
    return numutil.random_spd(rng, n, scale, jitter)


def random_gmm(rng, k, dim):
    w = rng.uniform(0.2, 1.0, size=k)
    return GMM(w, rng.normal(size=(k, dim)) * 2.0, np.stack([random_spd(rng, dim) for _ in range(k)]))


def run_em(init, X, n_iter, reg, sample_weight=None):
    g = GMM(init.weights, init.means, init.covariances, reg_covar=reg, max_iter=n_iter, tol=-np.inf)
    return g.fit(X, sample_weight=sample_weight, init="given")


# ----------------------------------------------------------------------------------- oracle: sklearn
@pytest.mark.parametrize("seed,k,dim,reg", [(0, 3, 2, 1e-6), (1, 2, 4, 1e-3), (2, 4, 3, 1e-5)])
def test_unweighted_em_equals_sklearn_from_the_same_initialisation(seed, k, dim, reg):
    rng = np.random.default_rng(seed)
    X = blobs(rng, rng.integers(30, 80, size=k), dim)
    n_iter = 25
    init = GMM(n_components=k, reg_covar=reg, max_iter=0, random_state=seed).fit(X)
    assert init.n_iter_ == 0
    ours = run_em(init, X, n_iter, reg)
    assert ours.n_iter_ == n_iter
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sk = GaussianMixture(k, covariance_type="full", tol=0.0, reg_covar=reg, max_iter=n_iter,
                             weights_init=init.weights, means_init=init.means,
                             precisions_init=np.linalg.inv(init.covariances)).fit(X)
    assert sk.n_iter_ == n_iter
    np.testing.assert_allclose(ours.weights, sk.weights_, atol=1e-8)
    np.testing.assert_allclose(ours.means, sk.means_, atol=1e-8)
    np.testing.assert_allclose(ours.covariances, sk.covariances_, atol=1e-8)
    # the log-likelihood and the densities agree too
    np.testing.assert_allclose(ours.score_samples(X), sk.score_samples(X), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ours.responsibilities(X), sk.predict_proba(X), atol=1e-8)


def test_score_samples_equals_scipy_mixture_density():
    rng = np.random.default_rng(3)
    g = random_gmm(rng, 3, 3)
    X = rng.normal(size=(40, 3)) * 3
    dens = sum(w * multivariate_normal(m, c).pdf(X) for w, m, c in zip(g.weights, g.means, g.covariances))
    np.testing.assert_allclose(g.score_samples(X), np.log(dens), rtol=1e-11)
    lj = np.column_stack([np.log(w) + multivariate_normal(m, c).logpdf(X)
                          for w, m, c in zip(g.weights, g.means, g.covariances)])
    np.testing.assert_allclose(g.log_joint(X), lj, rtol=1e-11)
    np.testing.assert_allclose(g.responsibilities(X), np.exp(lj) / np.exp(lj).sum(1, keepdims=True), atol=1e-12)
    sw = rng.uniform(size=40)
    np.testing.assert_allclose(g.log_likelihood(X, sw), sw @ np.log(dens), rtol=1e-11)


def test_weighted_statistics_equal_numpy_weighted_moments():
    rng = np.random.default_rng(4)
    X = rng.normal(size=(25, 3))
    resp = rng.uniform(size=(25, 2))
    nk, means, covs = weighted_statistics(X, resp)
    for k in range(2):
        np.testing.assert_allclose(nk[k], resp[:, k].sum())
        np.testing.assert_allclose(means[k], np.average(X, axis=0, weights=resp[:, k]), atol=1e-13)
        np.testing.assert_allclose(covs[k], np.cov(X.T, aweights=resp[:, k], bias=True), atol=1e-13)


# -------------------------------------------------------------------------------------- oracle: gmr
@pytest.mark.parametrize("indices", [[0], [0, 1], [2], [3, 1], [4, 0, 2]])
def test_condition_equals_gmr(indices):
    rng = np.random.default_rng(5)
    k, dim = 3, 5
    g = random_gmm(rng, k, dim)
    ref = gmr.GMM(n_components=k, priors=g.weights, means=g.means, covariances=g.covariances)
    for _ in range(4):
        values = g.means[rng.integers(k), indices] + 0.5 * rng.normal(size=len(indices))
        ours = g.condition(np.array(indices), values)
        theirs = ref.condition(np.array(indices), values)
        np.testing.assert_allclose(ours.weights, theirs.priors, atol=1e-10)
        np.testing.assert_allclose(ours.means, theirs.means, atol=1e-10)
        np.testing.assert_allclose(ours.covariances, theirs.covariances, atol=1e-10)
        assert ours.n_dims == dim - len(indices)
        # the conditioned model is a usable GMM (its cached Cholesky factors are those of its covariances)
        Y = rng.normal(size=(5, ours.n_dims))
        np.testing.assert_allclose(np.exp(ours.score_samples(Y)), theirs.to_probability_density(Y), rtol=1e-9)


def test_condition_batch_equals_explicit_eqs_15_18():
    rng = np.random.default_rng(6)
    g = random_gmm(rng, 2, 4)
    idx = np.array([1, 3])
    out = np.array([0, 2])
    V = rng.normal(size=(7, 2))
    r = g.condition_batch(idx, V)
    for b in range(len(V)):
        h = np.array([w * multivariate_normal(m[idx], c[np.ix_(idx, idx)]).pdf(V[b])
                      for w, m, c in zip(g.weights, g.means, g.covariances)])
        np.testing.assert_allclose(np.exp(r["log_h"][b]), h / h.sum(), atol=1e-12)
        for k in range(2):
            c = g.covariances[k]
            A = c[np.ix_(out, idx)] @ np.linalg.inv(c[np.ix_(idx, idx)])
            np.testing.assert_allclose(r["means"][b, k], g.means[k, out] + A @ (V[b] - g.means[k, idx]),
                                       atol=1e-11)
            np.testing.assert_allclose(r["covariances"][k], c[np.ix_(out, out)] - A @ c[np.ix_(idx, out)],
                                       atol=1e-11)
            diff = V[b] - g.means[k, idx]
            np.testing.assert_allclose(r["mahalanobis2"][b, k], diff @ np.linalg.solve(c[np.ix_(idx, idx)], diff),
                                       rtol=1e-10)


@pytest.mark.parametrize("indices", [[0, 0], [-1], [5]])
def test_condition_rejects_bad_indices(indices):
    g = random_gmm(np.random.default_rng(7), 2, 5)
    with pytest.raises(DrgmmInputError):
        g.condition_batch(np.array(indices), np.zeros((1, len(indices))))


def test_condition_rejects_nan_values():
    g = random_gmm(np.random.default_rng(8), 2, 3)
    with pytest.raises(DrgmmInputError):
        g.condition([0], [np.nan])


# -------------------------------------------------------------------------------- EM as properties
# EM is monotone for the exact M-step only: a reg_covar added after it is not a maximiser of the expected
# complete-data log-likelihood, so when a component's smallest eigenvalue is comparable to reg_covar the
# log-likelihood can drop (as in scikit-learn). The data here are separated, well-conditioned blobs whose
# components keep eigenvalues far above reg_covar, so the 1e-9 relative tolerance only absorbs round-off.
em_case = dict(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 4), dim=st.integers(1, 4),
               weighted=st.booleans(), reg=st.sampled_from([1e-6, 1e-9]))


@settings(max_examples=25, deadline=None)
@given(**em_case)
def test_em_log_likelihood_is_monotone_and_parameters_stay_valid(seed, k, dim, weighted, reg):
    rng = np.random.default_rng(seed)
    X = blobs(rng, rng.integers(10 * dim + 10, 60, size=k), dim, spread=8.0)
    w = rng.uniform(0.1, 5.0, size=len(X)) if weighted else None
    g = GMM(n_components=k, reg_covar=reg, max_iter=60, tol=-np.inf, random_state=seed).fit(X, sample_weight=w)
    ll = np.asarray(g.log_likelihood_)
    assert len(ll) == 61 and np.all(np.isfinite(ll))
    assert np.all(np.diff(ll) >= -1e-9 * np.abs(ll[1:])), np.diff(ll).min()
    # the recorded values are the weighted log-likelihood of eq. (13)
    np.testing.assert_allclose(ll[-1], g.log_likelihood(X, w), rtol=1e-12)
    np.testing.assert_allclose(g.weights.sum(), 1.0, atol=1e-12)
    assert np.all(g.weights >= 0)
    np.testing.assert_array_equal(g.covariances, np.swapaxes(g.covariances, 1, 2))
    np.linalg.cholesky(g.covariances)
    assert np.all(np.linalg.eigvalsh(g.covariances) > 0)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 3), dim=st.integers(1, 3))
def test_integer_weights_equal_repeated_rows(seed, k, dim):
    rng = np.random.default_rng(seed)
    X = blobs(rng, rng.integers(10, 30, size=k), dim)
    counts = rng.integers(0, 4, size=len(X))
    counts[0] = 1  # not all zero
    labels = kmeans_labels(X, k, counts.astype(float), random_state=seed)
    a = GMM(n_components=k, reg_covar=1e-6, max_iter=15, tol=-np.inf)
    b = GMM(n_components=k, reg_covar=1e-6, max_iter=15, tol=-np.inf)
    Xr = np.repeat(X, counts, axis=0)
    lr = np.repeat(labels, counts)
    if len(np.unique(lr)) < k:
        with pytest.raises(DrgmmInputError):
            a.fit(X, sample_weight=counts.astype(float), init=labels)
        return
    a.fit(X, sample_weight=counts.astype(float), init=labels)
    b.fit(Xr, init=lr)
    np.testing.assert_allclose(a.log_likelihood_, b.log_likelihood_, rtol=1e-9)
    np.testing.assert_allclose(a.weights, b.weights, atol=1e-9)
    np.testing.assert_allclose(a.means, b.means, atol=1e-8)
    np.testing.assert_allclose(a.covariances, b.covariances, atol=1e-8)


def test_scaling_all_weights_leaves_the_fit_unchanged():
    rng = np.random.default_rng(9)
    X = blobs(rng, [30, 40], 2)
    w = rng.uniform(0.1, 2.0, size=len(X))
    init = GMM(n_components=2, max_iter=0).fit(X, sample_weight=w)
    a = run_em(init, X, 20, 1e-6, w)
    b = run_em(init, X, 20, 1e-6, 1e4 * w)
    np.testing.assert_allclose(a.means, b.means, atol=1e-10)
    np.testing.assert_allclose(a.covariances, b.covariances, atol=1e-10)
    np.testing.assert_allclose(a.weights, b.weights, atol=1e-12)


def test_one_em_step_is_the_weighted_m_step_of_eqs_20_23():
    rng = np.random.default_rng(10)
    X = blobs(rng, [20, 25, 15], 3)
    w = rng.uniform(0.1, 3.0, size=len(X))
    g0 = random_gmm(rng, 3, 3)
    reg = 1e-4
    g1 = run_em(g0, X, 1, reg, w)
    phi = w[:, None] * g0.responsibilities(X)  # eq. (19)
    nk = phi.sum(0)
    np.testing.assert_allclose(g1.weights, nk / nk.sum(), atol=1e-12)
    for k in range(3):
        mu = phi[:, k] @ X / nk[k]
        S = (phi[:, k, None] * (X - mu)).T @ (X - mu) / nk[k] + reg * np.eye(3)
        np.testing.assert_allclose(g1.means[k], mu, atol=1e-11)
        np.testing.assert_allclose(g1.covariances[k], S, atol=1e-11)


def test_zero_weight_samples_are_ignored():
    rng = np.random.default_rng(11)
    X = blobs(rng, [30, 30], 2)
    far = np.array([[1e3, -1e3], [5e2, 7e2]])
    labels = kmeans_labels(X, 2, random_state=0)
    a = GMM(n_components=2, max_iter=20, tol=-np.inf).fit(np.vstack([X, far]),
                                                         sample_weight=np.r_[np.ones(60), 0.0, 0.0],
                                                         init=np.r_[labels, 0, 1])
    b = GMM(n_components=2, max_iter=20, tol=-np.inf).fit(X, init=labels)
    np.testing.assert_allclose(a.means, b.means, atol=1e-9)
    np.testing.assert_allclose(a.covariances, b.covariances, atol=1e-9)


def test_fit_converges_and_stops_with_a_positive_tolerance():
    rng = np.random.default_rng(12)
    X = blobs(rng, [50, 50], 2, spread=6.0)
    g = GMM(n_components=2, max_iter=500, tol=1e-10).fit(X)
    assert g.converged_ and g.n_iter_ < 500
    assert len(g.log_likelihood_) == g.n_iter_ + 1


def test_sample_matches_the_mixture_moments():
    rng = np.random.default_rng(13)
    g = random_gmm(rng, 3, 2)
    X, labels = g.sample(40000, rng=1)
    freq = np.bincount(labels, minlength=3) / len(labels)
    np.testing.assert_allclose(freq, g.weights, atol=0.015)
    mean = g.weights @ g.means
    cov = sum(w * (c + np.outer(m - mean, m - mean)) for w, m, c in zip(g.weights, g.means, g.covariances))
    se = np.sqrt(np.diag(cov) / len(X))
    assert np.all(np.abs(X.mean(0) - mean) < 5 * se)
    np.testing.assert_allclose(np.cov(X.T), cov, rtol=0.05, atol=0.05)


@pytest.mark.parametrize("kwargs", [dict(sample_weight=-np.ones(10)), dict(sample_weight=np.zeros(10)),
                                    dict(sample_weight=np.ones(9))])
def test_fit_rejects_bad_weights(kwargs):
    X = np.random.default_rng(14).normal(size=(10, 2))
    with pytest.raises(DrgmmInputError):
        GMM(n_components=2).fit(X, **kwargs)


def test_fit_rejects_nan_data_and_bad_parameters():
    X = np.random.default_rng(15).normal(size=(10, 2))
    X[3, 1] = np.nan
    with pytest.raises(DrgmmInputError):
        GMM(n_components=2).fit(X)
    with pytest.raises(DrgmmInputError):
        GMM([1.0, 1.0], np.zeros((2, 2)), np.stack([np.eye(2), -np.eye(2)]))  # not SPD
    with pytest.raises(DrgmmInputError):
        GMM([1.0, -1.0], np.zeros((2, 2)), np.stack([np.eye(2)] * 2))
    with pytest.raises(DrgmmInputError):
        GMM(n_components=20).fit(np.zeros((5, 2)))


def test_normalize_false_takes_the_weights_exactly():
    w = np.array([0.1, 0.2, 0.7])  # sums to 1 only up to round-off: w / w.sum() changes its last bits
    means, covs = np.zeros((3, 2)), np.tile(np.eye(2), (3, 1, 1))
    g = GMM(w, means, covs, normalize=False)
    assert g.weights.tobytes() == w.tobytes()
    assert GMM(w, means, covs).weights.sum() == pytest.approx(1.0)
    with pytest.raises(DrgmmInputError, match="sum to 1"):
        GMM(2 * w, means, covs, normalize=False)


def test_condition_batch_returns_the_conditional_cholesky_factors():
    """What regression needs from the conditioning (the factors of Sigma_k|s) is public output, not the private
    cache of the GMM."""
    rng = np.random.default_rng(21)
    A = rng.normal(size=(4, 4, 4))
    g = GMM(np.full(4, 0.25), rng.normal(size=(4, 4)), A @ np.swapaxes(A, 1, 2) + 0.5 * np.eye(4))
    r = g.condition_batch(np.array([0, 1]), rng.normal(size=(5, 2)))
    L = r["chols"]
    assert L.shape == (4, 2, 2)
    np.testing.assert_allclose(L @ np.swapaxes(L, 1, 2), r["covariances"], atol=1e-12)
    assert np.allclose(np.triu(L[0], 1), 0.0)
    assert r["mahalanobis2"].shape == (5, 4) and "maha" not in r


def test_a_conditional_mixture_carries_the_conditioners_factors_read_only():
    """GMM.condition returns the cached conditioner's covariances and Cholesky factors (no second factorisation):
    they factor each other, and the returned arrays cannot be written (they are views of the cache: a write would
    change every later conditioning on the same inputs)."""
    rng = np.random.default_rng(7)
    K, D = 3, 5
    A = rng.normal(size=(K, D, D))
    g = GMM(np.full(K, 1 / K), rng.normal(size=(K, D)), A @ np.swapaxes(A, 1, 2) + 0.5 * np.eye(D))
    idx, s = np.arange(2), rng.normal(size=2)
    c1 = g.condition(idx, s)
    np.testing.assert_allclose(c1.chols @ np.swapaxes(c1.chols, 1, 2), c1.covariances, atol=1e-12)
    assert abs(c1.weights.sum() - 1.0) < 1e-12 and c1.n_components == K and c1.means.shape == (K, D - 2)
    with pytest.raises(ValueError):
        c1.covariances[0, 0, 0] = 1e6
    c2 = g.condition(idx, s)
    np.testing.assert_array_equal(c2.covariances, c1.covariances)
    np.testing.assert_allclose(c2.log_likelihood(c2.means[:1]), c1.log_likelihood(c1.means[:1]))
