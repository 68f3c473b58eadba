"""The objective DR-ProMP's EM maximises (docs/derivations.md, "The objective"): the weighted marginal
log-likelihood plus the prior on Sigma_y, -1/2 n_y psi tr(Sigma_y^-1) (n_y = sum_j d_j N_j, psi = ``ridge_y_``).
EM never decreases it (also under a strong prior, where the log-likelihood alone falls), the fit ends at a
stationary point of it, and the M-step that keeps Omega (the fall-back) never lowers it."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drgmm_core import BasisSettings, DRProMP
from drgmm_core.model.promp import segment_statistics
from drgmm_core.model.reduction import _Groups
import numutil


def _demos(rng, n_demos, multi_length, d=2):
    lengths = rng.integers(15, 40, size=n_demos) if multi_length else np.full(n_demos, 25)
    return [numutil.smooth_trajectory(rng, int(n), d) for n in lengths]


def stated_objective(model, trajs, w, **params):
    """The penalised log-likelihood written out here, of the model's parameters or of the ones given by name
    (omega, mu_nu, sigma_nu, sigma_y)."""
    m = DRProMP(model.basis)
    m.n_dofs_ = model.n_dofs_
    for name in ("omega", "mu_nu", "sigma_nu", "sigma_y"):
        setattr(m, name + "_", params.get(name, getattr(model, name + "_")))
    n_y = float(w @ np.array([len(t) for t in trajs]))
    return m.log_likelihood(trajs, w) - 0.5 * n_y * model.ridge_y_ * np.trace(np.linalg.inv(m.sigma_y_))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), multi_length=st.booleans(), n_latent=st.integers(1, 4),
       n_demos=st.integers(5, 14), reg=st.sampled_from([0.0, 1e-9, 1e-3, 1e-1]))
def test_em_never_decreases_the_objective(seed, multi_length, n_latent, n_demos, reg):
    rng = np.random.default_rng(seed)
    trajs = _demos(rng, n_demos, multi_length)
    w = rng.uniform(0.05, 5.0, size=n_demos)
    model = DRProMP(BasisSettings(5), n_latent=n_latent, max_iter=30, tol=-np.inf, reg_covar=reg).fit(trajs, w)
    obj = np.asarray(model.objective_)
    assert len(obj) == len(model.log_likelihood_) == 30 and np.all(np.isfinite(obj))
    assert np.all(np.diff(obj) >= -1e-11 * np.abs(obj[1:])), np.diff(obj).min()
    # the last M-step (not recorded) is no step down either
    assert model.log_likelihood(trajs, w, penalised=True) >= obj[-1] - 1e-11 * abs(obj[-1])
    if reg == 0.0:
        np.testing.assert_array_equal(obj, model.log_likelihood_)


def test_a_strong_prior_lowers_the_log_likelihood_but_never_the_objective():
    """The case the objective is for: the log-likelihood alone falls under the prior's ridge, the objective does
    not (so the monotonicity test above is of the objective, not of the log-likelihood)."""
    rng = np.random.default_rng(4)
    trajs = _demos(rng, 9, True)
    w = rng.uniform(0.05, 5.0, size=9)
    model = DRProMP(BasisSettings(5), n_latent=3, max_iter=30, tol=-np.inf, reg_covar=1e-1).fit(trajs, w)
    ll, obj = np.asarray(model.log_likelihood_), np.asarray(model.objective_)
    assert np.diff(ll).min() < -1e-6 * abs(ll[-1]), np.diff(ll).min()
    assert np.all(np.diff(obj) >= -1e-11 * np.abs(obj[1:]))


@pytest.mark.parametrize("multi_length", [False, True])
@pytest.mark.parametrize("reg", [1e-9, 1e-1])
def test_the_recorded_objective_is_the_stated_one(multi_length, reg):
    rng = np.random.default_rng(5)
    trajs = _demos(rng, 8, multi_length)
    w = rng.uniform(0.1, 3.0, size=8)
    model = DRProMP(BasisSettings(5), n_latent=2, max_iter=7, tol=-np.inf, reg_covar=reg).fit(trajs, w)
    assert model.ridge_y_ > 0
    np.testing.assert_allclose(model.log_likelihood(trajs, w, penalised=True), stated_objective(model, trajs, w),
                               rtol=1e-10)
    assert model.log_likelihood(trajs, w, penalised=True) < model.log_likelihood(trajs, w)


@pytest.mark.parametrize("multi_length", [False, True])
def test_the_fit_is_a_stationary_point_of_the_stated_objective(multi_length):
    """Converged under a strong prior, no small move of any parameter raises the stated objective: the M-step's
    MAP covariances and the recorded objective are of one and the same objective."""
    rng = np.random.default_rng(6)
    trajs = _demos(rng, 10, multi_length)
    w = rng.uniform(0.2, 3.0, size=10)
    model = DRProMP(BasisSettings(5), n_latent=2, max_iter=3000, tol=1e-15, reg_covar=1e-1).fit(trajs, w)
    base = stated_objective(model, trajs, w)
    eps = 1e-4
    for _ in range(6):
        moves = {"omega": rng.normal(size=model.omega_.shape), "mu_nu": rng.normal(size=model.mu_nu_.shape)}
        for name, S in (("sigma_nu", model.sigma_nu_), ("sigma_y", model.sigma_y_)):
            E = rng.normal(size=S.shape)
            moves[name] = (E + E.T) * np.sqrt(np.diag(S))[:, None] * np.sqrt(np.diag(S))[None, :]
        params = {"omega": model.omega_, "mu_nu": model.mu_nu_, "sigma_nu": model.sigma_nu_,
                  "sigma_y": model.sigma_y_}
        for name, E in moves.items():
            up = stated_objective(model, trajs, w, **{name: params[name] + eps * E})
            down = stated_objective(model, trajs, w, **{name: params[name] - eps * E})
            # a gradient g along E would make one side rise by eps |g|: both sides are at most rounding above
            assert max(up, down) <= base + 1e-9 * abs(base), (name, up - base, down - base)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), multi_length=st.booleans(), reg=st.sampled_from([0.0, 1e-3, 1e-1]))
def test_the_m_step_that_keeps_omega_never_lowers_the_objective(seed, multi_length, reg):
    """The fall-back's guarantee, from a random start (Omega orthonormal: the gauge Sigma_nu's floor is in)."""
    rng = np.random.default_rng(seed)
    trajs = _demos(rng, 8, multi_length)
    w = rng.uniform(0.1, 3.0, size=8)
    model = DRProMP(BasisSettings(5), n_latent=3, max_iter=1, reg_covar=reg).fit(trajs, w)  # floors, ridges
    model.omega_ = np.linalg.qr(rng.normal(size=model.omega_.shape))[0]
    model.mu_nu_ = rng.normal(size=3)
    model.sigma_nu_ = numutil.random_spd(rng, 3)
    model.sigma_y_ = numutil.random_spd(rng, 2, 0.05)
    stats = segment_statistics(model.basis, trajs)
    groups = _Groups(stats)
    before = stated_objective(model, trajs, w)
    omega = model.omega_.copy()
    model._m_step(stats, groups, model._e_step(stats, groups), w, update_omega=False)
    np.testing.assert_array_equal(model.omega_, omega)
    assert stated_objective(model, trajs, w) >= before - 1e-11 * abs(before)


def test_a_full_step_that_lowers_the_objective_is_replaced_by_the_one_that_keeps_omega(monkeypatch):
    """An Omega update that lowers the objective (here: forced, a scaled-down Omega) is not kept: the recorded
    objective still never decreases, and the steps taken instead kept Omega."""
    rng = np.random.default_rng(7)
    trajs = _demos(rng, 9, False)
    w = np.ones(9)
    honest = DRProMP._update_omega
    calls = {"bad": 0, "fallback": 0}

    def bad_update(self, *args):
        honest(self, *args)
        calls["bad"] += 1
        if calls["bad"] % 3 == 0:  # every third Omega step moved far off its maximiser
            self.omega_ = self.omega_ + 0.5 * rng.normal(size=self.omega_.shape)

    honest_fall_back = DRProMP._fall_back

    def counted_fall_back(self, *args):
        calls["fallback"] += 1
        return honest_fall_back(self, *args)

    monkeypatch.setattr(DRProMP, "_update_omega", bad_update)
    monkeypatch.setattr(DRProMP, "_fall_back", counted_fall_back)
    model = DRProMP(BasisSettings(5), n_latent=2, max_iter=20, tol=-np.inf, reg_covar=1e-3).fit(trajs, w)
    obj = np.asarray(model.objective_)
    assert calls["fallback"] >= 1 and model.n_fallbacks_ == calls["fallback"]
    assert np.all(np.diff(obj) >= -1e-11 * np.abs(obj[1:])), np.diff(obj).min()
    assert model.log_likelihood(trajs, w, penalised=True) >= obj[-1] - 1e-11 * abs(obj[-1])


#: where the fit stops in the fall-back tests: the first full step that gains less than PLATEAU * |J|. That is the
#: plateau: far above the rounding of J (a few ulps per demo's term, summed), so a full M-step that lowers J
#: before it is a wrong step, not rounding; below it a step of J may be rounding either way and a fall-back there
#: means nothing
PLATEAU = 1e-10


def _non_degenerate(seed, multi_length, n_demos):
    """Noisy demos, at least four more than latent directions: no covariance floor binds, Sigma_nu's ML is
    well inside the cone (with about M_f + 1 demos it creeps towards singular for thousands of steps)."""
    rng = np.random.default_rng(seed)
    trajs = _demos(rng, n_demos, multi_length)
    return trajs, rng.uniform(0.05, 5.0, size=n_demos)


def assert_no_fall_back_before_the_plateau(trajs, w, n_latent, reg):
    """Fit to the plateau: every full M-step taken (the fall-back replaces none) raised J. A fall-back is the only
    trace of a wrong full step: the Omega-keeping step it takes instead keeps ``objective_`` monotone."""
    model = DRProMP(BasisSettings(5), n_latent=n_latent, max_iter=2000, tol=PLATEAU, reg_covar=reg).fit(trajs, w)
    # every step the fit took before stopping gained at least PLATEAU * |J| (or it ran out of steps first)
    assert model.n_fallbacks_ == 0, (model.n_fallbacks_, model.n_iter_)
    return model


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), multi_length=st.booleans(), n_latent=st.integers(1, 4),
       extra=st.integers(4, 10), reg=st.sampled_from([0.0, 1e-9, 1e-3, 1e-1]))
def test_no_full_step_falls_back_before_the_plateau(seed, multi_length, n_latent, extra, reg):
    """Guards the full step itself (Omega, Sigma_y, Sigma_nu updates), which the monotonicity tests cannot."""
    trajs, w = _non_degenerate(seed, multi_length, n_latent + extra)
    assert_no_fall_back_before_the_plateau(trajs, w, n_latent, reg)


def _drop_the_posterior_term_of_sigma_y(self, stats, groups, post, d_j):
    """Sigma_y of the full step without the posterior-covariance term of eq. (39): the plain residual scatter."""
    d, n_f = self.n_dofs_, self.basis.n_basis
    term = sum(d_j[idx].sum() * np.einsum("afbg,fg->ab", (self.omega_ @ C @ self.omega_.T).reshape(d, n_f, d, n_f), G)
               for idx, C, G in zip(groups.index, post["covs"], groups.G))
    self.sigma_y_ = self.sigma_y_ - term / (d_j @ stats["n_steps"])


def _shift_omega(self, stats, groups, post, d_j):
    """Omega of the full step 0.1 % off its maximiser along a fixed direction."""
    shift = np.cos(np.arange(self.omega_.size)).reshape(self.omega_.shape)
    self.omega_ = self.omega_ + 1e-3 * np.sqrt(np.mean(self.omega_ ** 2)) * shift


@pytest.mark.parametrize("breakage", [_drop_the_posterior_term_of_sigma_y, _shift_omega], ids=["sigma_y", "omega"])
@pytest.mark.parametrize("seed, multi_length, n_latent, n_demos, reg", [(2, False, 3, 9, 1e-1), (1, True, 2, 7, 1e-3)])
def test_a_broken_full_m_step_is_caught_by_its_fall_backs_not_by_monotonicity(monkeypatch, breakage, seed,
                                                                               multi_length, n_latent, n_demos, reg):
    """A wrong full M-step (monkeypatched after the honest one; the fall-back's Omega-keeping step left honest):
    the recorded objective stays monotone, only the fall-back count shows it. Not every wrong step leaves one:
    one whose own fixed point J approaches from below never lowers J; the stationarity test above guards that."""
    trajs, w = _non_degenerate(seed, multi_length, n_demos)
    assert_no_fall_back_before_the_plateau(trajs, w, n_latent, reg)  # the honest step passes on this set
    honest = DRProMP._m_step

    def broken_m_step(self, stats, groups, post, d_j, update_omega=True):
        honest(self, stats, groups, post, d_j, update_omega=update_omega)
        if update_omega:
            breakage(self, stats, groups, post, d_j)

    monkeypatch.setattr(DRProMP, "_m_step", broken_m_step)
    with pytest.raises(AssertionError):
        assert_no_fall_back_before_the_plateau(trajs, w, n_latent, reg)
    model = DRProMP(BasisSettings(5), n_latent=n_latent, max_iter=2000, tol=PLATEAU, reg_covar=reg).fit(trajs, w)
    obj = np.asarray(model.objective_)
    assert model.n_fallbacks_ > 0
    assert np.all(np.diff(obj) >= -1e-11 * np.abs(obj[1:])), np.diff(obj).min()  # what monotonicity sees
