"""Policy search (paper Sec. III-C/D, Algorithm 1): episodic REPS weights and the iterative reward-weighted
responsibility GMM update with the old model as a prior of pseudo-counts (eqs. 24-29)."""

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from drgmm_core import DrgmmInputError, GMM, reps_weights, rwr_gmm_update
from drgmm_core.model.mixture import weighted_statistics
from drgmm_core.model import policy_search as ps
from drgmm_core.model.policy_search import creps_weights, prior_objective


def kl_to_uniform(weights):
    p = np.asarray(weights) / np.sum(weights)
    nz = p > 0
    return float(np.sum(p[nz] * np.log(p[nz] * len(p))))


def reps_dual(rewards, eta, eps):
    """g(eta) = eta eps + eta log mean exp(R / eta), written directly (not max-shifted: moderate rewards)."""
    return eta * eps + eta * (logsumexp(rewards / eta) - np.log(len(rewards)))


# --------------------------------------------------------------------------------------------- REPS
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 60), frac=st.floats(0.05, 0.8))
@example(seed=13, n=7, frac=0.75)  # weights that underflow to 0 (found by hypothesis)
def test_reps_kl_meets_the_bound_when_active(seed, n, frac):
    rng = np.random.default_rng(seed)
    R = rng.normal(size=n) * rng.uniform(0.1, 10.0)
    eps = frac * np.log(n)  # below log n, the KL of all weight on the (unique) best sample: the bound binds
    res = reps_weights(R, eps)
    w = res.sample_weights
    # every weight is positive in exact arithmetic; in float64 exp((R_i - max R) / eta) underflows to 0 once the
    # exponent is below about -745 (hypothesis found such a case: a tight bound, two close best rewards)
    representable = (R - R.max()) / res.eta > -700.0
    assert w.shape == (n,) and np.all(np.isfinite(w)) and np.all(w >= 0) and np.all(w[representable] > 0)
    np.testing.assert_allclose(w.mean(), 1.0, rtol=1e-12)
    kl = kl_to_uniform(w)
    np.testing.assert_allclose(kl, eps, rtol=1e-3)
    np.testing.assert_allclose(res.kl, kl, rtol=1e-9, atol=1e-12)
    # exponential weighting with the returned temperature: log w_i - log w_j = (R_i - R_j) / eta
    best = int(np.argmax(R))
    lw = np.log(w[representable]) - np.log(w[best])
    np.testing.assert_allclose(lw, (R[representable] - R[best]) / res.eta,
                               atol=1e-8 * (1 + np.abs(R).max() / res.eta))
    # eta is the minimiser of the dual (checked independently of the implementation's parametrisation)
    g = reps_dual(R - R.max(), res.eta, eps)
    for f in (0.99, 1.01):
        assert reps_dual(R - R.max(), f * res.eta, eps) >= g - 1e-12 * abs(g)


def test_reps_weights_order_follows_the_rewards():
    R = np.array([3.0, -1.0, 0.5, 2.0, 10.0])
    w = reps_weights(R, 0.5).sample_weights
    np.testing.assert_array_equal(np.argsort(w), np.argsort(R))


def test_larger_epsilon_concentrates_the_weights():
    rng = np.random.default_rng(0)
    R = rng.normal(size=40)
    eps = [0.05, 0.2, 0.5, 1.0, 2.0, 3.0]
    results = [reps_weights(R, e) for e in eps]
    kls = [r.kl for r in results]
    top = [r.sample_weights[np.argmax(R)] for r in results]
    entropy = [-np.sum(r.sample_weights / 40 * np.log(r.sample_weights / 40)) for r in results]
    assert np.all(np.diff(kls) > 0)
    assert np.all(np.diff(top) > 0)
    assert np.all(np.diff(entropy) < 0)
    assert np.all(np.diff([r.eta for r in results]) < 0)  # colder temperature


def test_constant_rewards_give_uniform_weights():
    for value in (0.0, -3.5, 1e6):
        res = reps_weights(np.full(7, value), 0.5)
        np.testing.assert_array_equal(res.sample_weights, np.ones(7))
        assert res.kl == 0.0


def test_single_reward_gives_weight_one():
    np.testing.assert_array_equal(reps_weights(np.array([4.2]), 1.0).sample_weights, [1.0])


@pytest.mark.parametrize("scale", [1e-6, 1e6, 1e150])
def test_reps_is_scale_invariant_and_does_not_overflow(scale):
    rng = np.random.default_rng(1)
    base = rng.normal(size=30)
    ref = reps_weights(base, 0.7)
    res = reps_weights(scale * base, 0.7)
    assert np.all(np.isfinite(res.sample_weights))
    # the dual is flat at its minimum: eta is located to ~sqrt(machine eps), not to round-off
    np.testing.assert_allclose(res.sample_weights, ref.sample_weights, rtol=1e-4)
    np.testing.assert_allclose(res.eta, scale * ref.eta, rtol=1e-4)
    np.testing.assert_allclose(res.kl, 0.7, rtol=1e-3)


@pytest.mark.parametrize("offset", [1e6, -1e6, 1e9])
def test_reps_is_shift_invariant_for_large_offsets(offset):
    rng = np.random.default_rng(2)
    base = rng.normal(size=25)
    ref = reps_weights(base, 0.5)
    res = reps_weights(base + offset, 0.5)  # exp(1e6 / eta) would overflow without the max shift
    assert np.all(np.isfinite(res.sample_weights))
    np.testing.assert_allclose(res.sample_weights, ref.sample_weights, rtol=1e-4)
    np.testing.assert_allclose(res.sample_weights.mean(), 1.0, rtol=1e-12)


def test_inactive_bound_puts_the_weight_on_the_best_samples():
    # two tied best samples: the largest reachable KL is log(n / 2) < epsilon, so the bound cannot bind
    R = np.array([0.0, 1.0, 5.0, 5.0, 2.0, -1.0])
    res = reps_weights(R, 5.0)
    assert res.kl <= 5.0
    np.testing.assert_allclose(res.sample_weights[[2, 3]], [3.0, 3.0], rtol=1e-6)
    np.testing.assert_allclose(res.kl, np.log(3.0), rtol=1e-6)


@pytest.mark.parametrize("bad", [[1.0, np.nan, 2.0], [np.inf, 0.0], [-np.inf, 1.0], []])
def test_reps_rejects_non_finite_or_empty_rewards(bad):
    with pytest.raises(DrgmmInputError):
        reps_weights(np.array(bad, float), 0.5)


@pytest.mark.parametrize("eps", [0.0, -1.0, np.nan])
def test_reps_rejects_bad_epsilon(eps):
    with pytest.raises(DrgmmInputError):
        reps_weights(np.array([1.0, 2.0]), eps)


# ------------------------------------------------------------------------------------------ RWR-GMM
def blobs(rng, sizes, dim, spread=5.0):
    centres = rng.normal(size=(len(sizes), dim)) * spread
    return np.vstack([c + rng.normal(size=(n, dim)) for c, n in zip(centres, sizes)])


def old_model_from(rng, A, k):
    """Old model GMM^0 from data A with fixed (soft) responsibilities: its exact sufficient statistics."""
    R = rng.dirichlet(np.ones(k) * 0.3, size=len(A)) * rng.uniform(0.5, 2.0, size=(len(A), 1))
    n0, mu0, S0 = weighted_statistics(A, R)
    return R, n0, GMM(n0, mu0, S0)


@pytest.mark.parametrize("n_iter", [1, 5, 30])
def test_unit_weights_and_zero_prior_counts_equal_plain_em(n_iter):
    rng = np.random.default_rng(3)
    X = blobs(rng, [40, 30, 50], 3)
    reg = 1e-4
    g0 = GMM(n_components=3, reg_covar=reg, max_iter=0).fit(X)
    em = GMM(g0.weights, g0.means, g0.covariances, reg_covar=reg, max_iter=n_iter, tol=-np.inf)
    em.fit(X, init="given")
    new, counts, report = rwr_gmm_update(g0, np.zeros(3), X, np.ones(len(X)), max_iter=n_iter, tol=-1.0,
                                         reg_covar=reg)
    assert report["n_iter"] == n_iter
    np.testing.assert_allclose(new.weights, em.weights, atol=1e-10)
    np.testing.assert_allclose(new.means, em.means, atol=1e-9)
    np.testing.assert_allclose(new.covariances, em.covariances, atol=1e-9)
    np.testing.assert_allclose(counts.sum(), len(X), rtol=1e-12)
    np.testing.assert_allclose(counts / counts.sum(), new.weights, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 3), dim=st.integers(1, 3),
       forgetting=st.sampled_from([1.0, 0.5, 0.1]), reg=st.sampled_from([0.0, 1e-3]))
def test_old_model_as_prior_equals_pooling_the_old_sufficient_statistics(seed, k, dim, forgetting, reg):
    """One update step (max_iter=1) is the M-step on [A; B] with A's fixed responsibilities (scaled by the
    forgetting factor) and B's reward-weighted responsibilities under the current (= old) model."""
    rng = np.random.default_rng(seed)
    A = blobs(rng, [30] * k, dim)
    R_A, n0, g0 = old_model_from(rng, A, k)
    # the old model's covariances carry reg_covar once, as they would after its own M-step
    g0 = GMM(g0.weights, g0.means, g0.covariances + reg * np.eye(dim))
    B = A[rng.integers(len(A), size=20)] + rng.normal(size=(20, dim)) + 1.0
    d = rng.uniform(0.0, 3.0, size=20)
    new, counts, _ = rwr_gmm_update(g0, n0, B, d, forgetting=forgetting, max_iter=1, reg_covar=reg)
    phi_B = d[:, None] * g0.responsibilities(B)  # eq. (24) with the current model
    nk, mu, S = weighted_statistics(np.vstack([A, B]), np.vstack([forgetting * R_A, phi_B]))
    np.testing.assert_allclose(counts, nk, rtol=1e-12)
    np.testing.assert_allclose(new.weights, nk / nk.sum(), atol=1e-12)
    np.testing.assert_allclose(new.means, mu, atol=1e-9)
    np.testing.assert_allclose(new.covariances, S + reg * np.eye(dim), atol=1e-9)


def test_converged_update_is_a_fixed_point_of_the_pooled_m_step():
    rng = np.random.default_rng(4)
    A = blobs(rng, [40, 40], 2)
    R_A, n0, g0 = old_model_from(rng, A, 2)
    B = blobs(rng, [25], 2, spread=3.0)
    d = reps_weights(-np.sum(B ** 2, axis=1), 0.5).sample_weights
    new, counts, report = rwr_gmm_update(g0, n0, B, d, max_iter=500, tol=1e-13)
    assert report["n_iter"] < 500
    phi_B = d[:, None] * new.responsibilities(B)
    nk, mu, S = weighted_statistics(np.vstack([A, B]), np.vstack([R_A, phi_B]))
    np.testing.assert_allclose(new.means, mu, atol=1e-9)
    np.testing.assert_allclose(new.covariances, S, atol=1e-9)
    np.testing.assert_allclose(counts, nk, rtol=1e-9)


def test_prior_objective_equals_the_log_likelihood_of_the_pooled_data():
    """With the old statistics from data A and fixed responsibilities R_A, the prior term of the objective is
    sum_ik R_A[i, k] (log pi_k + log N(a_i | mu_k, Sigma_k)) for any model."""
    rng = np.random.default_rng(5)
    A = blobs(rng, [30, 30, 30], 2)
    R_A, n0, g0 = old_model_from(rng, A, 3)
    B = rng.normal(size=(15, 2)) * 3
    d = rng.uniform(size=15)
    other = GMM(rng.uniform(0.2, 1, 3), rng.normal(size=(3, 2)) * 2,
                np.stack([np.eye(2) * s for s in (0.5, 1.0, 2.0)]))
    for model in (g0, other):
        lj = np.column_stack([np.log(w) + multivariate_normal(m, c).logpdf(A)
                              for w, m, c in zip(model.weights, model.means, model.covariances)])
        expected = model.log_likelihood(B, d) + np.sum(R_A * lj)
        np.testing.assert_allclose(prior_objective(model, g0, n0, B, d), expected, rtol=1e-10)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 3), dim=st.integers(1, 3),
       forgetting=st.sampled_from([1.0, 0.7, 0.2]), n_new=st.integers(5, 40), per_component=st.booleans())
def test_objective_trace_never_decreases(seed, k, dim, forgetting, n_new, per_component):
    """The iterative RWR-GMM is EM on J with the weights of either REPS (global, or per component: the rollouts
    credited to their most probable component under the old model, each component's weights summing to n_k)."""
    rng = np.random.default_rng(seed)
    A = blobs(rng, [25] * k, dim)
    _, n0, g0 = old_model_from(rng, A, k)
    B = blobs(rng, [n_new], dim, spread=4.0)
    if per_component:
        d = ps.per_component_reps_weights(rng.normal(size=n_new), np.argmax(g0.log_joint(B), axis=1), k,
                                          0.5).sample_weights
    else:
        d = reps_weights(rng.normal(size=n_new), 0.5).sample_weights
    np.testing.assert_allclose(d.sum(), n_new, rtol=1e-12)
    new, counts, report = rwr_gmm_update(g0, n0, B, d, forgetting=forgetting, max_iter=50, tol=0.0)
    trace = np.asarray(report["objective"])
    assert len(trace) == report["n_iter"] + 1 and np.all(np.isfinite(trace))
    assert np.all(np.diff(trace) >= -1e-9 * np.abs(trace[1:])), np.diff(trace).min()
    np.testing.assert_allclose(trace[-1], prior_objective(new, g0, forgetting * n0, B, d), rtol=1e-10)
    np.testing.assert_allclose(counts.sum(), forgetting * n0.sum() + d.sum(), rtol=1e-10)
    np.testing.assert_allclose(new.weights.sum(), 1.0, atol=1e-12)
    np.linalg.cholesky(new.covariances)


def test_forgetting_moves_a_single_component_toward_the_new_data():
    rng = np.random.default_rng(6)
    A = rng.normal(size=(50, 2))
    _, n0, g0 = old_model_from(rng, A, 1)
    B = rng.normal(size=(10, 2)) + [6.0, -3.0]
    d = rng.uniform(0.5, 1.5, size=10)
    mu_B = d @ B / d.sum()
    dist = []
    for lam in (1.0, 0.5, 0.1, 0.01):
        new, counts, _ = rwr_gmm_update(g0, n0, B, d, forgetting=lam)
        # K = 1: every responsibility is 1, eq. (27) with N_k^0 -> lambda N_k^0 in closed form
        np.testing.assert_allclose(new.means[0], (lam * n0[0] * g0.means[0] + d.sum() * mu_B)
                                   / (lam * n0[0] + d.sum()), atol=1e-10)
        np.testing.assert_allclose(counts, lam * n0 + d.sum())
        dist.append(np.linalg.norm(new.means[0] - mu_B))
    assert np.all(np.diff(dist) < 0)


def test_forgetting_moves_every_component_toward_its_new_data():
    rng = np.random.default_rng(7)
    A = blobs(rng, [40, 40, 40], 2, spread=6.0)
    _, n0, g0 = old_model_from(rng, A, 3)
    B = g0.means[rng.integers(3, size=30)] + rng.normal(size=(30, 2)) + 1.5
    d = rng.uniform(0.5, 2.0, size=30)
    phi = d[:, None] * g0.responsibilities(B)
    mu_new = phi.T @ B / phi.sum(0)[:, None]  # the new samples' share, the same for every lambda at step 1
    dist = [np.linalg.norm(rwr_gmm_update(g0, n0, B, d, forgetting=lam, max_iter=1)[0].means - mu_new, axis=1)
            for lam in (1.0, 0.3, 0.05)]
    assert np.all(dist[1] < dist[0]) and np.all(dist[2] < dist[1])


def test_no_new_weight_leaves_the_model_unchanged():
    rng = np.random.default_rng(8)
    A = blobs(rng, [30, 30], 2)
    _, n0, g0 = old_model_from(rng, A, 2)
    B = rng.normal(size=(10, 2)) * 10
    for X, d in ((B, np.zeros(10)), (np.zeros((0, 2)), np.zeros(0))):
        new, counts, _ = rwr_gmm_update(g0, n0, X, d)
        np.testing.assert_allclose(new.weights, g0.weights, atol=1e-12)
        np.testing.assert_allclose(new.means, g0.means, atol=1e-12)
        np.testing.assert_allclose(new.covariances, g0.covariances, atol=1e-12)
        np.testing.assert_allclose(counts, n0)


def test_large_prior_counts_keep_the_old_model():
    rng = np.random.default_rng(9)
    A = blobs(rng, [30, 30], 2)
    _, n0, g0 = old_model_from(rng, A, 2)
    B = rng.normal(size=(10, 2)) + 20.0
    new, _, _ = rwr_gmm_update(g0, 1e9 * n0, B, np.ones(10))
    np.testing.assert_allclose(new.means, g0.means, atol=1e-6)
    np.testing.assert_allclose(new.covariances, g0.covariances, atol=1e-5)


@pytest.mark.parametrize("kwargs", [dict(forgetting=0.0), dict(forgetting=1.5), dict(d=-np.ones(5)),
                                    dict(d=np.ones(4)), dict(X=np.zeros((5, 3))), dict(prior_counts=-np.ones(2)),
                                    dict(X=np.full((5, 2), np.nan))])
def test_rwr_rejects_bad_input(kwargs):
    rng = np.random.default_rng(10)
    A = blobs(rng, [20, 20], 2)
    _, n0, g0 = old_model_from(rng, A, 2)
    args = dict(gmm=g0, prior_counts=n0, X=rng.normal(size=(5, 2)), d=np.ones(5))
    args.update(kwargs)
    with pytest.raises(DrgmmInputError):
        rwr_gmm_update(**args)


def test_all_zero_weight_update_raises():
    g0 = GMM([1.0], np.zeros((1, 2)), np.eye(2)[None])
    with pytest.raises(DrgmmInputError):
        rwr_gmm_update(g0, np.zeros(1), np.ones((3, 2)), np.zeros(3))


def test_zero_iterations_return_the_old_model_and_its_forgotten_counts():
    # the report counted the iterations with the loop variable, undefined when the loop does not run (NameError)
    rng = np.random.default_rng(12)
    A = blobs(rng, [20, 20], 2)
    _, n0, g0 = old_model_from(rng, A, 2)
    new, counts, report = rwr_gmm_update(g0, n0, rng.normal(size=(6, 2)), np.ones(6), forgetting=0.5, max_iter=0)
    assert report["n_iter"] == 0 and len(report["objective"]) == 1
    np.testing.assert_array_equal(counts, 0.5 * n0)
    np.testing.assert_array_equal(new.means, g0.means)
    assert new is not g0  # a new model: the old one is never modified
    _, _, one = rwr_gmm_update(g0, n0, rng.normal(size=(6, 2)), np.ones(6), max_iter=1)
    assert one["n_iter"] == 1 and len(one["objective"]) == 2


# ------------------------------------------------------------------------------------------- one REPS
def test_creps_with_only_a_constant_feature_is_reps_of_the_standardised_rewards():
    """C-REPS and REPS share the dual and the weights (policy_search.reps_dual, reps_probabilities): with phi = 1
    the baseline is a constant, which the weights do not depend on, and the two must give the same weights."""
    rng = np.random.default_rng(13)
    R = rng.normal(0, 3, 80) - 40.0
    c = creps_weights(R, np.ones((len(R), 1)), 0.7)
    r = reps_weights((R - R.mean()) / R.std(), 0.7)
    np.testing.assert_allclose(c.probabilities, r.sample_weights / len(R), rtol=2e-3)
    assert c.kl == pytest.approx(r.kl, rel=1e-3)
    assert c.eta == pytest.approx(r.eta, rel=2e-3)


def test_reps_dual_gradient_and_weights():
    rng = np.random.default_rng(14)
    a = rng.normal(size=30) * 5
    g, dg, p = ps.reps_dual(a, 2.0, 0.5, offset=1.5)
    n = len(a)
    assert g == pytest.approx(2.0 * 0.5 + 1.5 + 2.0 * np.log(np.mean(np.exp(a / 2.0))))
    h = 1e-6
    num = (ps.reps_dual(a, 2.0 + h, 0.5, 1.5)[0] - ps.reps_dual(a, 2.0 - h, 0.5, 1.5)[0]) / (2 * h)
    assert dg == pytest.approx(num, rel=1e-6)
    q, kl = ps.reps_probabilities(a, 2.0)
    np.testing.assert_allclose(p, q, rtol=1e-12)
    assert kl == pytest.approx(float(np.sum(q * np.log(n * q))))
    # invariant to a shift of the advantages (the max shift of REPS changes nothing)
    np.testing.assert_allclose(ps.reps_probabilities(a + 1e6, 2.0)[0], q, rtol=1e-6)


# ------------------------------------------------------------------------------- per-component REPS
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 4), frac=st.floats(0.05, 0.8))
def test_per_component_reps_is_reps_within_each_component(seed, k, frac):
    rng = np.random.default_rng(seed)
    n = 60
    comp = rng.integers(k, size=n)
    R = rng.normal(size=n) * rng.uniform(0.1, 10.0) + 5.0 * comp  # components of very different rewards
    eps = frac * np.log(max(2, np.bincount(comp).min()))
    res = ps.per_component_reps_weights(R, comp, k, eps)
    d = res.sample_weights
    assert np.all(np.isfinite(d)) and np.all(d >= 0)
    np.testing.assert_array_equal(res.counts, np.bincount(comp, minlength=k))
    for c in range(k):
        mine = comp == c
        if mine.sum() < 2:
            np.testing.assert_array_equal(d[mine], 1.0)
            continue
        # each component: mean weight 1 over its own rollouts, its own KL bound, the weights of REPS on its rewards
        np.testing.assert_allclose(d[mine].mean(), 1.0, rtol=1e-12)
        kl = kl_to_uniform(d[mine])
        assert kl <= eps * (1 + 1e-3) and res.kl[c] == pytest.approx(kl, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(d[mine], reps_weights(R[mine], eps).sample_weights, rtol=1e-12)
    # the whole set: KL(d / N || uniform) = sum_k n_k / N kl_k <= epsilon
    assert res.total_kl == pytest.approx(kl_to_uniform(d), rel=1e-9, abs=1e-12)
    assert res.total_kl <= eps * (1 + 1e-3)


def test_per_component_reps_ignores_the_other_components_rewards():
    rng = np.random.default_rng(20)
    comp = np.repeat([0, 1, 2], 15)
    R = rng.normal(size=45)
    d0 = ps.per_component_reps_weights(R, comp, 3, 0.5).sample_weights
    R2 = R.copy()
    R2[comp == 1] += 100.0  # component 1 far better: the global REPS moves the weight to it
    d = ps.per_component_reps_weights(R2, comp, 3, 0.5).sample_weights
    np.testing.assert_array_equal(d[comp != 1], d0[comp != 1])  # the others' weights: the same computation
    np.testing.assert_allclose(d[comp == 1], d0[comp == 1], rtol=1e-6)  # its own: shifted rewards, same REPS
    g = reps_weights(R2, 0.5).sample_weights
    assert g[comp != 1].sum() < 0.3 * np.sum(comp != 1)  # global REPS: the others lose most of their weight


def test_per_component_reps_leaves_a_lone_rollout_uncompared():
    comp = np.array([0, 0, 0, 1, 2, 2])
    res = ps.per_component_reps_weights(np.array([1.0, 2.0, 3.0, -50.0, 0.0, 0.0]), comp, 4, 0.5)
    np.testing.assert_array_equal(res.compared, [True, False, True, False])
    np.testing.assert_array_equal(res.counts, [3, 1, 2, 0])
    assert res.sample_weights[3] == 1.0 and np.isnan(res.eta[1]) and res.kl[1] == 0.0
    np.testing.assert_array_equal(res.sample_weights[4:], 1.0)  # equal rewards: uniform
    assert res.eta[2] == np.inf
    # min_rollouts = 4: no component compared, every weight 1
    np.testing.assert_array_equal(ps.per_component_reps_weights(np.arange(6.0), comp, 4, 0.5, 4).sample_weights,
                                  1.0)


@pytest.mark.parametrize("kwargs", [dict(components=np.array([0, 1, 3])), dict(components=np.array([0, -1, 1])),
                                    dict(components=np.array([0, 1])), dict(components=np.array([0.0, 1.0, 1.0])),
                                    dict(min_rollouts=0), dict(epsilon=0.0)])
def test_per_component_reps_rejects_bad_input(kwargs):
    args = dict(rewards=np.array([1.0, 2.0, 3.0]), components=np.array([0, 1, 1]), n_components=3, epsilon=0.5)
    args.update(kwargs)
    with pytest.raises(DrgmmInputError):
        ps.per_component_reps_weights(**args)


def _two_component_case(rng):
    """An old model of two far-apart components and 30 rollouts drawn from each; component 1's rewards all below
    component 0's."""
    g0 = GMM(np.array([0.5, 0.5]), np.array([[0.0, 0.0], [12.0, 0.0]]), np.stack([np.eye(2)] * 2))
    n0 = np.array([40.0, 40.0])
    comp = np.repeat([0, 1], 30)
    X = g0.means[comp] + rng.normal(size=(60, 2))
    # within each component the reward prefers rollouts to the right of its mean
    R = np.where(comp == 0, 0.0, -10.0) - np.sum((X - g0.means[comp] - [1.0, 0.0]) ** 2, axis=1)
    return g0, n0, X, R, comp


def test_per_component_keeps_the_mixing_weight_of_a_worse_component_global_starves_it():
    g0, n0, X, R, comp = _two_component_case(np.random.default_rng(21))
    glob, _, _ = rwr_gmm_update(g0, n0, X, reps_weights(R, 1.0).sample_weights, forgetting=0.8)
    pc, _, _ = rwr_gmm_update(g0, n0, X, ps.per_component_reps_weights(R, comp, 2, 1.0).sample_weights,
                              forgetting=0.8)
    # global REPS: component 1's rollouts lose their weight to component 0's, its mixing weight falls
    assert glob.weights[1] < 0.4
    # per component: each component's rollouts keep their total weight n_k = 30, the mixing weight stays 0.5
    assert pc.weights[1] == pytest.approx(0.5, abs=1e-6)
    # and the worse component still learns from its own best rollouts: its mean moves to the right
    assert pc.means[1, 0] > g0.means[1, 0] + 0.2


# ------------------------------------------------------------------- DrGmmModel.update(reps=...)
@pytest.fixture(scope="module")
def peg_model_and_rollouts():
    from drgmm_core import DrGmmModel
    from drgmm_core.tasks.peg import make_demos, make_task

    task = make_task(0)
    model = DrGmmModel(n_basis=task.n_basis, n_components=3, seed=0).fit(
        make_demos(task, 10, np.random.default_rng([0, 0])))
    rng = np.random.default_rng(30)
    S, _ = task.sample_contexts(40, rng)
    c = model.condition_batch(S)
    nu, comp = c.sample(rng, 1, "sample", "most_responsible")
    return model, S, nu[:, 0], comp[:, 0], rng.normal(size=40) - 0.5 * comp[:, 0]


def test_model_update_per_component_is_the_rwr_gmm_of_the_per_component_weights(peg_model_and_rollouts):
    model, S, V, comp, R = peg_model_and_rollouts
    new = model.update(S, V, R, forgetting=0.7, epsilon=0.4, reps="per_component", components=comp)
    K = model.gmm_.n_components
    d = ps.per_component_reps_weights(R, comp, K, 0.4).sample_weights
    gmm, counts, _ = rwr_gmm_update(model.gmm_, model.counts_, np.hstack([S, V]), d, 0.7,
                                    reg_covar=model.reg_vector_)
    np.testing.assert_allclose(new.gmm_.means, gmm.means, atol=1e-12)
    np.testing.assert_allclose(new.counts_, counts, atol=1e-12)
    lu = new.last_update_
    assert lu["reps"] == "per_component" and lu["rollouts_per_component"] == np.bincount(comp, minlength=K).tolist()
    assert lu["kl"] <= 0.4 * (1 + 1e-3) and max(lu["kl_components"]) <= 0.4 * (1 + 1e-3)
    assert new.provenance_["reps"] == "per_component"
    # the global default is Algorithm 1 as before, and differs
    glob = model.update(S, V, R, forgetting=0.7, epsilon=0.4)
    assert set(glob.last_update_) == {"eta", "kl", "n_iter", "mean_reward"} and "reps" not in glob.provenance_
    np.testing.assert_array_equal(glob.gmm_.means, model.update(S, V, R, forgetting=0.7, epsilon=0.4,
                                                                reps="global", components=comp).gmm_.means)
    assert not np.allclose(glob.gmm_.means, new.gmm_.means)


def test_model_update_credits_unknown_components_to_the_most_probable_one(peg_model_and_rollouts):
    model, S, V, comp, R = peg_model_and_rollouts
    x = np.hstack([S, V])
    post = np.argmax(model.gmm_.responsibilities(x), axis=1)
    given = model.update(S, V, R, reps="per_component", components=post)
    for unknown in (None, np.full(len(R), -1)):
        got = model.update(S, V, R, reps="per_component", components=unknown)
        np.testing.assert_array_equal(got.gmm_.means, given.gmm_.means)
    mixed = comp.copy()
    mixed[::2] = -1
    expect = np.where(mixed < 0, post, mixed)
    np.testing.assert_array_equal(model.update(S, V, R, reps="per_component", components=mixed).gmm_.means,
                                  model.update(S, V, R, reps="per_component", components=expect).gmm_.means)


@pytest.mark.parametrize("kwargs", [dict(reps="local"), dict(reps="per_component", components=np.zeros(3, int)),
                                    dict(reps="per_component", components=np.full(40, 7)),
                                    dict(reps="per_component", components=np.full(40, 0.5)),
                                    dict(reps="per_component", min_rollouts=0)])
def test_model_update_rejects_bad_reps_settings(peg_model_and_rollouts, kwargs):
    model, S, V, _, R = peg_model_and_rollouts
    with pytest.raises(DrgmmInputError):
        model.update(S, V, R, **kwargs)


def test_model_update_per_component_round_trips_through_the_model_file(peg_model_and_rollouts, tmp_path):
    from drgmm_core import DrGmmModel

    model, S, V, comp, R = peg_model_and_rollouts
    comp = comp.copy()
    comp[comp == comp.max()] = comp.max() - 1 if comp.max() > 0 else 0  # a component without rollouts: eta None
    new = model.update(S, V, R, reps="per_component", components=comp)
    new.save(tmp_path / "m.npz")
    assert DrGmmModel.load(tmp_path / "m.npz").last_update_ == new.last_update_
