"""Multimodal GMR p(nu | s) (paper Sec. III-B, eqs. 14-18), the chi-square support test and action selection."""

import gmr
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.stats import chi2

from drgmm_core import DrgmmInputError, GMM, GMRPolicy
import numutil


def random_spd(rng, n, scale=1.0, jitter=0.3):
    return numutil.random_spd(rng, n, scale, jitter)


def joint_gmm(rng, k=3, n_s=2, m=3, sep=6.0):
    """A GMM on x = [s; nu] with correlated context and latent blocks and separated context means."""
    means = np.column_stack([rng.normal(size=(k, n_s)) * sep, rng.normal(size=(k, m))])
    covs = np.stack([random_spd(rng, n_s + m) for _ in range(k)])
    return GMM(rng.uniform(0.3, 1.0, size=k), means, covs)


@pytest.fixture
def policy():
    rng = np.random.default_rng(0)
    return GMRPolicy(joint_gmm(rng), n_context=2)


def test_batched_conditioning_over_1000_contexts_equals_the_single_context_loop(policy):
    rng = np.random.default_rng(1)
    g = policy.gmm
    # contexts around every component and in between, some of them outside every support
    S = g.means[rng.integers(3, size=1000), :2] + 3.0 * rng.normal(size=(1000, 2))
    c = policy.condition(S)
    assert c.responsibilities.shape == (1000, 3) and c.means.shape == (1000, 3, 3) and c.covariances.shape == (3, 3, 3)
    radius2 = chi2.ppf(policy.support_level, 2)
    for b, s in enumerate(S):
        single = g.condition(np.arange(2), s)
        np.testing.assert_allclose(c.responsibilities[b], single.weights, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(c.means[b], single.means, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(c.covariances, single.covariances, rtol=1e-12, atol=1e-14)
        m2 = np.array([(s - m[:2]) @ np.linalg.solve(cv[:2, :2], s - m[:2])
                       for m, cv in zip(g.means, g.covariances)])
        np.testing.assert_allclose(c.mahalanobis2[b], m2, rtol=1e-9)
        support = m2 <= radius2
        np.testing.assert_array_equal(c.in_support[b], support)
        expected = int(np.argmax(np.where(support, single.weights, -1.0))) if support.any() else -1
        assert c.component[b] == expected
    assert 0 < c.any_support.sum() < 1000  # both cases occur


def test_policy_conditioning_equals_gmr(policy):
    rng = np.random.default_rng(2)
    g = policy.gmm
    ref = gmr.GMM(n_components=3, priors=g.weights, means=g.means, covariances=g.covariances)
    S = g.means[:, :2] + rng.normal(size=(3, 2))
    c = policy.condition(S)
    for b, s in enumerate(S):
        theirs = ref.condition(np.arange(2), s)
        np.testing.assert_allclose(c.responsibilities[b], theirs.priors, atol=1e-10)
        np.testing.assert_allclose(c.means[b], theirs.means, atol=1e-10)
        np.testing.assert_allclose(c.covariances, theirs.covariances, atol=1e-10)
    # the Cholesky factors handed out for sampling are those of the conditional covariances
    np.testing.assert_allclose(c.chols @ np.swapaxes(c.chols, 1, 2), c.covariances, atol=1e-12)


def test_one_dimensional_context_vector_is_accepted(policy):
    s = policy.gmm.means[0, :2]
    np.testing.assert_allclose(policy.condition(s).responsibilities, policy.condition(s[None]).responsibilities)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), log_distance=st.floats(3.0, 300.0),
       angle=st.floats(0.0, 2 * np.pi), n_context=st.integers(1, 3))
def test_contexts_far_out_of_support_never_give_nan(seed, log_distance, angle, n_context):
    rng = np.random.default_rng(seed)
    g = joint_gmm(rng, k=3, n_s=n_context, m=2)
    pol = GMRPolicy(g, n_context=n_context)
    direction = np.zeros(n_context)
    direction[0] = np.cos(angle)
    if n_context > 1:
        direction[1] = np.sin(angle)
    if n_context > 2:
        direction[2] = 0.5
    direction /= np.linalg.norm(direction)
    s = g.means[0, :n_context] + 10.0 ** log_distance * direction
    c = pol.condition(s)
    assert np.all(np.isfinite(c.responsibilities))
    np.testing.assert_allclose(c.responsibilities.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(c.responsibilities >= 0)
    assert not c.in_support.any()
    np.testing.assert_array_equal(c.component, [-1])
    np.testing.assert_array_equal(pol.select(s, mode="max"), [-1])
    np.testing.assert_array_equal(pol.select(s, mode="sample", rng=0), [-1])
    nu, comps = pol.sample(s, n=4, rng=0)
    assert np.all(comps == -1)
    np.testing.assert_array_equal(nu, 0.0)


def test_contexts_far_out_of_support_in_a_batch_with_supported_ones(policy):
    g = policy.gmm
    S = np.vstack([g.means[:, :2], [[1e200, -1e200], [1e6, 0.0], [-1e300, 3.0]]])
    c = policy.condition(S)
    assert np.all(np.isfinite(c.responsibilities))
    np.testing.assert_allclose(c.responsibilities.sum(axis=1), 1.0)
    np.testing.assert_array_equal(c.component[3:], -1)
    assert np.all(c.component[:3] >= 0)
    assert not c.in_support[3:].any()


def overlapping_policy():
    """Component 0: narrow, heavy; component 1: very broad, light; component 2: elsewhere.

    At s = (4, 0) component 0 is out of support (Mahalanobis^2 16 > chi2(0.999, 2) = 13.8) yet has almost all
    of h(s); only component 1 supports s. At s = (0.5, 0) both 0 and 1 support it."""
    cov0 = np.diag([1.0, 1.0, 0.2])
    cov1 = np.diag([1e4, 1e4, 0.5])
    cov2 = np.diag([0.5, 0.5, 0.3])
    means = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [50.0, 50.0, 3.0]])
    return GMRPolicy(GMM([0.99, 0.01, 0.5], means, np.stack([cov0, cov1, cov2])), n_context=2)


def test_select_only_returns_supporting_components():
    pol = overlapping_policy()
    s_out0 = np.array([4.0, 0.0])
    c = pol.condition(s_out0)
    np.testing.assert_array_equal(c.in_support[0], [False, True, False])
    assert c.responsibilities[0, 0] > 0.99  # the most responsible component does not support s
    assert pol.select(s_out0, mode="max")[0] == 1
    draws = pol.select(np.repeat(s_out0[None], 2000, axis=0), mode="sample", rng=3)
    np.testing.assert_array_equal(draws, 1)
    # where two components support s, both are drawn, in proportion to h restricted to the supporters
    s_both = np.array([0.5, 0.0])
    c = pol.condition(s_both)
    np.testing.assert_array_equal(c.in_support[0], [True, True, False])
    draws = pol.select(np.repeat(s_both[None], 20000, axis=0), mode="sample", rng=4)
    assert set(np.unique(draws).tolist()) <= {0, 1}
    p1 = c.responsibilities[0, 1] / (c.responsibilities[0, 0] + c.responsibilities[0, 1])
    freq1 = np.mean(draws == 1)
    assert abs(freq1 - p1) < 5 * np.sqrt(p1 * (1 - p1) / len(draws)) + 1e-3


def test_select_sample_on_random_contexts_stays_in_support(policy):
    rng = np.random.default_rng(5)
    S = policy.gmm.means[rng.integers(3, size=500), :2] + 3.0 * rng.normal(size=(500, 2))
    c = policy.condition(S)
    for trial in range(5):
        draws = policy.select(S, mode="sample", rng=trial)
        supported = draws >= 0
        np.testing.assert_array_equal(supported, c.any_support)
        assert np.all(c.in_support[np.flatnonzero(supported), draws[supported]])


def test_select_rejects_unknown_mode(policy):
    with pytest.raises(DrgmmInputError):
        policy.select(np.zeros(2), mode="mean")


def test_sample_mean_approaches_the_conditional_mean():
    pol = overlapping_policy()
    # one supporting component: the samples follow N(mu_1(s), Sigma_1); n draws for one context
    s = np.array([4.0, 0.0])
    c = pol.condition(s)
    n = 4000
    nu, comps = pol.sample(s, n=n, rng=7)
    assert nu.shape == (1, n, 1) and comps.shape == (1, n)
    np.testing.assert_array_equal(comps, 1)
    se = np.sqrt(c.covariances[1, 0, 0] / n)
    assert abs(nu[0].mean() - c.means[0, 1, 0]) < 5 * se
    np.testing.assert_allclose(nu[0].var(), c.covariances[1, 0, 0], rtol=0.15)
    # two supporting components: the mixture mean of the supporters; one draw for each of n copies of s
    s = np.array([0.5, 0.0])
    c = pol.condition(s)
    h = np.where(c.in_support[0], c.responsibilities[0], 0.0)
    h /= h.sum()
    mean = h @ c.means[0, :, 0]
    var = h @ (c.covariances[:, 0, 0] + (c.means[0, :, 0] - mean) ** 2)
    n = 40000
    nu, comps = pol.sample(np.repeat(s[None], n, axis=0), n=1, rng=8)
    assert nu.shape == (n, 1, 1)
    assert abs(nu[:, 0, 0].mean() - mean) < 5 * np.sqrt(var / n)
    np.testing.assert_allclose(nu[:, 0, 0].var(), var, rtol=0.05)


def test_sample_mean_with_a_multivariate_latent(policy):
    g = policy.gmm
    s = g.means[1, :2] + 0.2
    c = policy.condition(s)
    k = c.component[0]
    assert k >= 0
    n = 30000
    nu, comps = policy.sample(np.repeat(s[None], n, axis=0), n=1, rng=9, component="max")
    np.testing.assert_array_equal(comps, k)
    se = np.sqrt(np.diag(c.covariances[k]) / n)
    assert np.all(np.abs(nu[:, 0].mean(axis=0) - c.means[0, k]) < 5 * se)
    np.testing.assert_allclose(np.cov(nu[:, 0].T), c.covariances[k], atol=0.05 * np.abs(c.covariances[k]).max())


@pytest.mark.parametrize("n_context", [0, 5, 7])
def test_policy_rejects_bad_n_context(n_context):
    g = joint_gmm(np.random.default_rng(10))  # 5 dimensions
    with pytest.raises(DrgmmInputError):
        GMRPolicy(g, n_context=n_context)


@pytest.mark.parametrize("level", [0.0, 1.0, 1.5])
def test_policy_rejects_bad_support_level(level):
    with pytest.raises(DrgmmInputError):
        GMRPolicy(joint_gmm(np.random.default_rng(11)), n_context=2, support_level=level)


def test_condition_rejects_wrong_context_size_and_nan(policy):
    with pytest.raises(DrgmmInputError):
        policy.condition(np.zeros(3))
    with pytest.raises(DrgmmInputError):
        policy.condition(np.array([np.nan, 0.0]))


def test_support_level_widens_the_support(policy):
    rng = np.random.default_rng(12)
    S = policy.gmm.means[rng.integers(3, size=300), :2] + 4.0 * rng.normal(size=(300, 2))
    narrow = GMRPolicy(policy.gmm, 2, support_level=0.9).condition(S).in_support
    wide = GMRPolicy(policy.gmm, 2, support_level=0.99999).condition(S).in_support
    assert np.all(wide[narrow])
    assert wide.sum() > narrow.sum()


# ------------------------------------------------------------------------------------------- one sampling path
def test_a_context_draws_the_same_latent_whatever_the_support_of_the_others():
    """Conditioned.sample uses (B, n) uniforms and (B, n, M) normals whatever the support: the draws of one context
    never shift with the support of another (before, unsupported rows consumed no uniform)."""
    policy = GMRPolicy(joint_gmm(np.random.default_rng(30)), n_context=2)
    S = policy.gmm.means[:, :2][np.arange(40) % 3] + 0.1
    far = S.copy()
    far[::2] = 1e3  # every other context out of support
    nu_a, k_a = policy.sample(S, n=3, rng=5)
    nu_b, k_b = policy.sample(far, n=3, rng=5)
    assert np.all(k_b[::2] == -1) and np.all(k_a >= 0)
    np.testing.assert_array_equal(nu_a[1::2], nu_b[1::2])
    np.testing.assert_array_equal(k_a[1::2], k_b[1::2])


def test_unsupported_contexts_can_be_given_their_most_responsible_component():
    policy = GMRPolicy(joint_gmm(np.random.default_rng(31)), n_context=2)
    S = np.array([[1e3, 1e3], [-1e3, 5.0]])
    c = policy.condition(S)
    assert not c.any_support.any()
    nu, comps = c.sample(np.random.default_rng(1), 4, unsupported="most_responsible")
    np.testing.assert_array_equal(comps, np.repeat(c.most_responsible[:, None], 4, axis=1))
    assert np.all(np.isfinite(nu)) and np.all(nu != 0.0)
    none, k = c.sample(np.random.default_rng(1), 4)
    assert np.all(k == -1) and np.all(none == 0.0)
    with pytest.raises(DrgmmInputError):
        c.sample(np.random.default_rng(1), 1, unsupported="nearest")
