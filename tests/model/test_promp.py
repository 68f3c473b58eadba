"""ProMP (paper Sec. II): least-squares weights, trajectory distribution (eq. 3) and via-point conditioning,
each checked against an explicit construction from the stacked design matrix ``ProMP.design``."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drgmm_core import BasisSettings, DrgmmInputError, ProMP
from drgmm_core.model.promp import matrix_to_omega, omega_to_matrix, phase, segment_statistics
import numutil


def smooth_trajectory(rng, n_steps, d, n_waves=3, noise=0.02):
    return numutil.smooth_trajectory(rng, n_steps, d, n_waves, noise)


def random_spd(rng, n, scale=1.0, jitter=0.1):
    return numutil.random_spd(rng, n, scale, jitter)


def stacked(promp, n_steps, d):
    """The paper's stacked Psi^T for a trajectory of n_steps samples (rows (t, dof))."""
    return promp.design(phase(n_steps), d)


# ------------------------------------------------------------------------------------------- basis, layout
def test_basis_rows_are_normalised_and_nonnegative():
    b = BasisSettings(n_basis=8, width_factor=0.6, margin=0.1)
    Phi = b(np.linspace(0, 1, 57))
    assert Phi.shape == (57, 8)
    assert np.all(Phi >= 0)
    np.testing.assert_allclose(Phi.sum(axis=1), 1.0, atol=1e-14)
    # centres span [-margin, 1 + margin]
    np.testing.assert_allclose(b.centres[[0, -1]], [-0.1, 1.1])


def test_basis_far_phase_does_not_give_nan():
    # a phase far outside [0, 1]: every unnormalised kernel underflows, the normalised basis must not be 0/0
    Phi = BasisSettings(n_basis=5, width_factor=0.2)(np.array([-50.0, 80.0]))
    assert np.all(np.isfinite(Phi))
    np.testing.assert_allclose(Phi, [[1, 0, 0, 0, 0], [0, 0, 0, 0, 1]], atol=1e-12)


@pytest.mark.parametrize("kwargs", [dict(n_basis=0), dict(width_factor=0.0), dict(width_factor=-1.0)])
def test_basis_rejects_bad_settings(kwargs):
    with pytest.raises(DrgmmInputError):
        BasisSettings(**kwargs)


def test_phase_needs_two_samples():
    with pytest.raises(DrgmmInputError):
        phase(1)


def test_design_matches_trajectory_and_layout():
    rng = np.random.default_rng(0)
    d, n_f, n = 3, 6, 21
    promp = ProMP(n_basis=n_f)
    promp.n_dofs_ = d
    omega = rng.normal(size=d * n_f)
    H = stacked(promp, n, d)
    assert H.shape == (n * d, d * n_f)
    np.testing.assert_allclose(H @ omega, promp.trajectory(omega, n).reshape(-1), atol=1e-13)
    # DoF-major weight layout: DoF a of the trajectory only uses omega[a*N_f:(a+1)*N_f]
    Phi = promp.basis(phase(n))
    for a in range(d):
        np.testing.assert_allclose(promp.trajectory(omega, n)[:, a], Phi @ omega[a * n_f:(a + 1) * n_f],
                                   atol=1e-13)
    W = omega_to_matrix(omega, d)
    assert W.shape == (n_f, d)
    np.testing.assert_array_equal(matrix_to_omega(W), omega)


# ---------------------------------------------------------------------------------------- LS weights
@pytest.mark.parametrize("ridge", [0.0, 1e-3])
def test_fit_weights_equal_direct_lstsq_for_demos_of_different_lengths(ridge):
    rng = np.random.default_rng(1)
    d, n_f = 3, 7
    lengths = [15, 23, 40, 23, 31]
    trajs = [smooth_trajectory(rng, n, d) for n in lengths]
    promp = ProMP(n_basis=n_f, ridge=ridge, width_factor=0.8, margin=0.05).fit(trajs)
    assert promp.weights_.shape == (len(trajs), d * n_f)
    for j, y in enumerate(trajs):
        H = stacked(promp, len(y), d)
        # ridge LS as an ordinary LS on the design augmented with sqrt(ridge) I
        A = np.vstack([H, np.sqrt(ridge) * np.eye(d * n_f)])
        b = np.concatenate([y.reshape(-1), np.zeros(d * n_f)])
        expected = np.linalg.lstsq(A, b, rcond=None)[0]
        np.testing.assert_allclose(promp.weights_[j], expected, rtol=1e-7, atol=1e-8)


def test_weights_from_stats_equal_lstsq_with_default_tiny_ridge():
    rng = np.random.default_rng(2)
    d, n_f = 2, 5
    trajs = [smooth_trajectory(rng, n, d) for n in (12, 30, 18)]
    promp = ProMP(n_basis=n_f)  # ridge 1e-8
    stats = segment_statistics(promp.basis, trajs)
    W = promp.weights_from_stats(stats["G"], stats["PhiTY"])
    for j, y in enumerate(trajs):
        H = stacked(promp, len(y), d)
        A = np.vstack([H, np.sqrt(promp.ridge) * np.eye(d * n_f)])
        b = np.concatenate([y.reshape(-1), np.zeros(d * n_f)])
        np.testing.assert_allclose(W[j], np.linalg.lstsq(A, b, rcond=None)[0], rtol=1e-7, atol=1e-8)


def test_segment_statistics_equal_explicit_products():
    rng = np.random.default_rng(3)
    basis = BasisSettings(4)
    trajs = [smooth_trajectory(rng, n, 2) for n in (9, 14, 9)]
    stats = segment_statistics(basis, trajs)
    for j, y in enumerate(trajs):
        Phi = basis(phase(len(y)))
        np.testing.assert_allclose(stats["G"][j], Phi.T @ Phi, atol=1e-13)
        np.testing.assert_allclose(stats["PhiTY"][j], Phi.T @ y, atol=1e-13)
        np.testing.assert_allclose(stats["YTY"][j], y.T @ y, atol=1e-12)
    np.testing.assert_array_equal(stats["n_steps"], [9, 14, 9])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.integers(1, 3), n_f=st.integers(2, 8), n_steps=st.integers(2, 60))
def test_trajectory_in_the_span_of_the_basis_is_recovered_exactly(seed, d, n_f, n_steps):
    rng = np.random.default_rng(seed)
    n_steps = max(n_steps, 3 * n_f)  # enough samples for a well-posed LS
    promp = ProMP(n_basis=n_f, ridge=0.0, width_factor=0.7)
    promp.n_dofs_ = d
    omega = rng.normal(size=d * n_f)
    y = promp.trajectory(omega, n_steps)
    fitted = ProMP(n_basis=n_f, ridge=0.0, width_factor=0.7).fit([y, 2 * y])
    np.testing.assert_allclose(fitted.weights_[0], omega, atol=1e-6 * (1 + np.abs(omega).max()))
    np.testing.assert_allclose(fitted.weights_[1], 2 * omega, atol=2e-6 * (1 + np.abs(omega).max()))


def test_fit_distribution_is_the_weighted_sample_mean_and_covariance():
    rng = np.random.default_rng(4)
    trajs = [smooth_trajectory(rng, n, 2) for n in (20, 25, 30, 35, 40, 22)]
    w = rng.uniform(0.2, 3.0, size=len(trajs))
    promp = ProMP(n_basis=5, reg_covar=1e-6).fit(trajs, sample_weight=w)
    om = promp.weights_
    mean = np.average(om, axis=0, weights=w)
    cov = np.cov(om.T, aweights=w, bias=True) + 1e-6 * np.eye(om.shape[1])
    np.testing.assert_allclose(promp.mean_, mean, atol=1e-12)
    np.testing.assert_allclose(promp.cov_, cov, atol=1e-12)
    unweighted = ProMP(n_basis=5, reg_covar=0.0).fit(trajs)
    np.testing.assert_allclose(unweighted.cov_, np.cov(om.T, bias=True), atol=1e-12)


# ----------------------------------------------------------------------------- trajectory distribution
def test_trajectory_distribution_equals_explicit_eq3():
    rng = np.random.default_rng(5)
    d, n_f, n = 3, 6, 17
    promp = ProMP(n_basis=n_f, width_factor=0.9)
    promp.n_dofs_ = d
    mean = rng.normal(size=d * n_f)
    cov = random_spd(rng, d * n_f)  # full: correlations across DoFs
    sigma_y = random_spd(rng, d, 0.1)
    mu, covs = promp.trajectory_distribution(n, sigma_y=sigma_y, mean=mean, cov=cov)
    H = stacked(promp, n, d)
    np.testing.assert_allclose(mu, (H @ mean).reshape(n, d), atol=1e-12)
    for t in range(n):
        Ht = H[t * d:(t + 1) * d]
        np.testing.assert_allclose(covs[t], sigma_y + Ht @ cov @ Ht.T, atol=1e-12)
    # without sigma_y only the weight term remains
    _, covs0 = promp.trajectory_distribution(n, mean=mean, cov=cov)
    np.testing.assert_allclose(covs0, covs - sigma_y, atol=1e-12)


def test_trajectory_distribution_defaults_to_fitted_parameters():
    rng = np.random.default_rng(6)
    trajs = [smooth_trajectory(rng, 30, 2) for _ in range(8)]
    promp = ProMP(n_basis=6).fit(trajs)
    mu, covs = promp.trajectory_distribution(30)
    H = stacked(promp, 30, 2)
    np.testing.assert_allclose(mu, (H @ promp.mean_).reshape(30, 2), atol=1e-12)
    np.testing.assert_allclose(covs[7], H[14:16] @ promp.cov_ @ H[14:16].T, atol=1e-12)


# ------------------------------------------------------------------------------------------ conditioning
def explicit_condition(mean, cov, H, S, y):
    gain = cov @ H.T @ np.linalg.inv(S + H @ cov @ H.T)
    return mean + gain @ (y - H @ mean), cov - gain @ H @ cov


def test_condition_all_dofs_equals_gaussian_conditioning_formula():
    rng = np.random.default_rng(7)
    d, n_f = 2, 7
    trajs = [smooth_trajectory(rng, 40, d) for _ in range(15)]
    promp = ProMP(n_basis=n_f).fit(trajs)
    z = np.array([0.3, 0.85])
    y = rng.normal(size=(2, d))
    sigma_obs = 1e-2
    new_mean, new_cov = promp.condition(z, y, sigma_obs=sigma_obs)
    H = promp.design(z, d)
    m_exp, c_exp = explicit_condition(promp.mean_, promp.cov_, H, sigma_obs * np.eye(len(H)), y.reshape(-1))
    np.testing.assert_allclose(new_mean, m_exp, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(new_cov, c_exp, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(new_cov, new_cov.T, atol=0)


def test_condition_subset_of_dofs_with_full_observation_covariance():
    rng = np.random.default_rng(8)
    d, n_f = 3, 5
    promp = ProMP(n_basis=n_f)
    promp.n_dofs_ = d
    mean = rng.normal(size=d * n_f)
    cov = random_spd(rng, d * n_f)
    z = np.array([0.1, 0.5, 0.9])
    dofs = np.array([2, 0])
    y = rng.normal(size=(3, 2))
    S = random_spd(rng, 6, 0.05)
    new_mean, new_cov = promp.condition(z, y, sigma_obs=S, dofs=dofs, mean=mean, cov=cov)
    H_full = promp.design(z, d).reshape(3, d, -1)
    H = H_full[:, dofs, :].reshape(6, -1)
    m_exp, c_exp = explicit_condition(mean, cov, H, S, y.reshape(-1))
    np.testing.assert_allclose(new_mean, m_exp, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(new_cov, c_exp, rtol=1e-7, atol=1e-10)


def test_conditioned_mean_passes_through_the_via_point_with_tiny_sigma_obs():
    rng = np.random.default_rng(9)
    d, n = 2, 51
    trajs = [smooth_trajectory(rng, n, d) for _ in range(12)]
    promp = ProMP(n_basis=8, reg_covar=1e-6).fit(trajs)
    t_via = 20
    z = phase(n)[t_via]
    y_via = promp.trajectory(promp.mean_, n)[t_via] + np.array([0.7, -0.4])  # away from the prior mean
    new_mean, new_cov = promp.condition(z, y_via, sigma_obs=1e-10)
    traj = promp.trajectory(new_mean, n)
    np.testing.assert_allclose(traj[t_via], y_via, atol=1e-5)
    # and the conditioned trajectory variance at the via-point collapses
    _, covs = promp.trajectory_distribution(n, mean=new_mean, cov=new_cov)
    assert np.max(np.abs(covs[t_via])) < 1e-6
    _, covs_prior = promp.trajectory_distribution(n)
    assert np.trace(covs_prior[t_via]) > 1e3 * np.trace(covs[t_via])


def test_condition_with_huge_sigma_obs_barely_moves_the_prior():
    rng = np.random.default_rng(10)
    trajs = [smooth_trajectory(rng, 30, 2) for _ in range(10)]
    promp = ProMP(n_basis=6).fit(trajs)
    new_mean, new_cov = promp.condition(0.5, np.array([5.0, 5.0]), sigma_obs=1e8)
    np.testing.assert_allclose(new_mean, promp.mean_, atol=1e-6)
    np.testing.assert_allclose(new_cov, promp.cov_, atol=1e-6)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_condition_rejects_non_finite_via_points(bad):
    rng = np.random.default_rng(11)
    promp = ProMP(n_basis=4).fit([smooth_trajectory(rng, 20, 2) for _ in range(5)])
    with pytest.raises(DrgmmInputError):
        promp.condition(0.5, np.array([bad, 0.0]))
    with pytest.raises(DrgmmInputError):
        promp.condition(bad, np.array([0.0, 0.0]))
