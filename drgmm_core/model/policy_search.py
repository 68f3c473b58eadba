"""Policy search: episodic REPS and contextual REPS weights, and the (iterative) reward-weighted responsibility GMM.

* ``reps_weights`` — rewards to relative sample weights d_j with a KL bound epsilon (paper ref. [15]).
* ``per_component_reps_weights`` — the same REPS solved once per mixture component over that component's own
  rollouts (each with the KL bound epsilon), so that a rollout is compared only with the rollouts of its own
  component; see docs/derivations.md, section 6b.
* ``creps_weights`` — contextual REPS: the same KL-bounded weights with a value baseline V(s) = theta^T phi(s)
  (used by the C-REPS + CMA baseline of the peg experiment). Both are one machinery: the max-shifted log-sum-exp
  dual ``reps_dual`` of the advantages a_j and the weights ``reps_probabilities`` from the optimal eta; REPS has
  a_j = R_j - max R and nothing else to optimise, C-REPS a_j = r_j - theta^T phi_j and the extra term
  theta^T mean(phi). See docs/derivations.md, section 5.
* ``rwr_gmm_update`` — eqs. (19)-(29): EM on new samples x_j with responsibilities phi_jk = d_j gamma_jk,
  keeping the old model as a prior of pseudo-counts lambda * N_k^0 (forgetting factor lambda, eq. 29).
  The covariance update pools the old sufficient statistics exactly (the paper's eq. 28 drops the term
  N_k^0 (mu_k^0 - mu_k)(mu_k^0 - mu_k)^T and writes N_k^N for N_k^0); see docs/derivations.md.
* ``rwr_intercept_update`` — the same weighted update restricted to the components' latent intercepts (their
  regressions, covariances, context marginals and weights kept), for batches too small to re-estimate a joint
  covariance; docs/derivations.md, section 6c.
* ``rwr_credit_intercept_update`` — the intercept update with each reward term credited to the part of the
  motion it measured (``credit="terms"``, :mod:`drgmm_core.model.credit`): the maximiser of a composite
  weighted likelihood, one factor per term over the rows of the trajectory it depends on; section 6d.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize
from scipy.special import logsumexp

from ..errors import DrgmmInputError
from .mixture import GMM, regularisation_vector, weighted_statistics

#: bounds of the temperature eta in the C-REPS dual (standardised rewards)
CREPS_ETA_BOUNDS = (1e-6, 1e6)


@dataclass
class RepsResult:
    """Episodic REPS weights.

    Attributes
    ----------
    sample_weights : ndarray, shape (N,)
        d_j = N p_j, mean 1 (they weigh like N samples against the old model's pseudo-counts).
    eta : float
        The temperature (inf when every reward is equal).
    kl : float
        KL(p || uniform) reached, <= epsilon.
    """

    sample_weights: np.ndarray
    eta: float
    kl: float


@dataclass
class ComponentRepsResult:
    """REPS weights computed per mixture component.

    Attributes
    ----------
    sample_weights : ndarray, shape (N,)
        d_j; over the rollouts of each component they have mean 1 (they sum to that component's rollout count n_k).
    components : int ndarray, shape (N,)
        k_j, the component of each rollout.
    counts : int ndarray, shape (K,)
        n_k, rollouts per component.
    compared : bool ndarray, shape (K,)
        Whether the component had ``min_rollouts`` or more rollouts and so had its own REPS; the rollouts of the
        others keep d_j = 1 (nothing to compare them with).
    eta : ndarray, shape (K,)
        Temperature per component (inf for equal rewards, nan where not compared).
    kl : ndarray, shape (K,)
        KL(p^k || uniform over the component's rollouts), each <= epsilon (0 where not compared).
    total_kl : float
        KL(d / N || uniform over all N) = sum_k (n_k / N) kl_k, <= epsilon.
    """

    sample_weights: np.ndarray
    components: np.ndarray
    counts: np.ndarray
    compared: np.ndarray
    eta: np.ndarray
    kl: np.ndarray
    total_kl: float


@dataclass
class CRepsResult:
    """Contextual REPS weights.

    Attributes
    ----------
    probabilities : ndarray, shape (N,)
        p_j, summing to 1.
    eta : float
        The temperature, in standardised reward units.
    theta : ndarray, shape (F,)
        Value-function parameters, V(s) = theta^T phi(s) (standardised reward units).
    kl : float
        KL(p || uniform).
    feature_error : float
        max |sum_j p_j phi_j - mean_j phi_j|, the violation of the feature constraint.
    """

    probabilities: np.ndarray
    eta: float
    theta: np.ndarray
    kl: float
    feature_error: float


def reps_dual(advantages: np.ndarray, eta: float, epsilon: float, offset: float = 0.0
              ) -> tuple[float, float, np.ndarray]:
    """The REPS dual g(eta) = eta epsilon + offset + eta log mean_j exp(a_j / eta) and its eta-derivative.

    Parameters
    ----------
    advantages : ndarray, shape (N,)
        a_j (R_j - max R for REPS, r_j - V(s_j) for C-REPS); any scale, evaluated by log-sum-exp.
    eta : float
        Temperature, > 0.
    epsilon : float
        KL bound.
    offset : float
        Added to g (C-REPS: theta^T mean(phi)).

    Returns
    -------
    g : float
    dg_deta : float
        epsilon + log mean_j exp(a_j / eta) - sum_j p_j a_j / eta.
    p : ndarray, shape (N,)
        p_j = exp(a_j / eta) / sum_l exp(a_l / eta).
    """
    a = advantages / eta
    lse = logsumexp(a)
    log_n = np.log(len(a))
    p = np.exp(a - lse)
    return float(eta * epsilon + offset + eta * (lse - log_n)), float(epsilon + lse - log_n - p @ a), p


def reps_probabilities(advantages: np.ndarray, eta: float) -> tuple[np.ndarray, float]:
    """The REPS weights at the temperature eta: p_j ∝ exp(a_j / eta), and KL(p || uniform).

    Parameters
    ----------
    advantages : ndarray, shape (N,)
    eta : float

    Returns
    -------
    p : ndarray, shape (N,)
        Summing to 1.
    kl : float
    """
    logw = advantages / eta
    logp = logw - logsumexp(logw)
    p = np.exp(logp)
    return p, float(np.sum(p * (logp + np.log(len(p)))))


def _check_rewards(R: np.ndarray, epsilon: float) -> None:
    if len(R) == 0:
        raise DrgmmInputError("REPS needs at least one reward")
    if not np.all(np.isfinite(R)):
        raise DrgmmInputError("rewards contain NaN or infinite values")
    if not epsilon > 0:
        raise DrgmmInputError(f"epsilon must be > 0, got {epsilon}")


def reps_weights(rewards: np.ndarray, epsilon: float = 0.5) -> RepsResult:
    """Episodic REPS: d_j ∝ exp((R_j - max R) / eta), eta minimising the dual :func:`reps_dual` of
    a = R - max R (max-shifted, stable; the constant max R of the dual is dropped).

    Parameters
    ----------
    rewards : ndarray, shape (N,)
    epsilon : float
        KL bound, > 0.

    Returns
    -------
    RepsResult
        ``sample_weights`` normalised to mean 1 (they sum to N).
    """
    R = np.asarray(rewards, float).reshape(-1)
    _check_rewards(R, epsilon)
    n = len(R)
    a = R - R.max()
    spread = float(np.max(np.abs(a)))
    if spread == 0.0:
        return RepsResult(np.ones(n), float("inf"), 0.0)
    lo, hi = np.log(spread * 1e-6), np.log(spread * 1e6)
    res = optimize.minimize_scalar(lambda log_eta: reps_dual(a, np.exp(log_eta), epsilon)[0], bounds=(lo, hi),
                                   method="bounded", options={"xatol": 1e-10})
    eta = float(np.exp(res.x))
    p, kl = reps_probabilities(a, eta)
    return RepsResult(p * n, eta, kl)


def tempered_weights(rewards: np.ndarray, eta: np.ndarray, components: np.ndarray | None = None) -> np.ndarray:
    """Weights d_j ∝ exp(R_j / eta) at a given temperature: one eta over all rollouts (mean 1 over them), or one per
    component (``components`` given: eta[k] for the rollouts of k, mean 1 over each component's; nan = that
    component was not compared: d_j = 1). An infinite eta gives 1.

    Parameters
    ----------
    rewards : ndarray, shape (N,)
    eta : ndarray, shape (1,) or (K,)
    components : int ndarray, shape (N,), optional

    Returns
    -------
    ndarray, shape (N,)
    """
    R = np.asarray(rewards, float).reshape(-1)
    eta = np.asarray(eta, float).reshape(-1)
    groups = [np.arange(len(R))] if components is None else [np.flatnonzero(np.asarray(components) == k)
                                                               for k in range(len(eta))]
    d = np.ones(len(R))
    for g, e in zip(groups, eta):
        if len(g) and np.isfinite(e) and e > 0:
            p, _ = reps_probabilities(R[g] - R[g].max(), float(e))
            d[g] = len(g) * p
    return d


def per_component_reps_weights(rewards: np.ndarray, components: np.ndarray, n_components: int,
                               epsilon: float = 0.5, min_rollouts: int = 2) -> ComponentRepsResult:
    """Per-component episodic REPS: for every component k, :func:`reps_weights` of the rewards of its own rollouts
    {j : k_j = k} with the KL bound epsilon, d_j = n_k p^k_j (docs/derivations.md, section 6b).

    This is REPS over all N rollouts with the component masses held at sum_{j in k} p_j = n_k / N and one KL bound
    per component: a component's weights never depend on another component's rewards, and every component's
    rollouts keep their total weight n_k, so the RWR-GMM mixing weights follow how often each component acted,
    not how well it did against the others.

    Parameters
    ----------
    rewards : ndarray, shape (N,)
    components : int ndarray, shape (N,)
        k_j in [0, n_components), the component each rollout is credited to.
    n_components : int
        K.
    epsilon : float
        KL bound of every component's REPS, > 0.
    min_rollouts : int
        A component with fewer rollouts is not compared (its rollouts keep d_j = 1), >= 1.

    Returns
    -------
    ComponentRepsResult
    """
    R = np.asarray(rewards, float).reshape(-1)
    _check_rewards(R, epsilon)
    c = np.asarray(components).reshape(-1)
    K = int(n_components)
    if len(c) != len(R) or not np.issubdtype(c.dtype, np.integer) or np.any((c < 0) | (c >= K)):
        raise DrgmmInputError(f"components must be {len(R)} integers in [0, {K})")
    if int(min_rollouts) < 1:
        raise DrgmmInputError(f"min_rollouts must be >= 1, got {min_rollouts}")
    counts = np.bincount(c, minlength=K)
    compared = counts >= int(min_rollouts)
    d, eta, kl = np.ones(len(R)), np.full(K, np.nan), np.zeros(K)
    for k in np.flatnonzero(compared):
        mine = c == k
        res = reps_weights(R[mine], epsilon)
        d[mine], eta[k], kl[k] = res.sample_weights, res.eta, res.kl
    return ComponentRepsResult(d, c.astype(int), counts, compared, eta, kl, float(counts @ kl / len(R)))


def creps_weights(rewards: np.ndarray, features: np.ndarray, epsilon: float = 1.0) -> CRepsResult:
    """Contextual (episodic) REPS: maximise E_p[R] s.t. KL(p || q) <= epsilon and the context feature
    expectations of p equal those of the samples.

    The dual, with the value function V(s) = theta^T phi(s), is :func:`reps_dual` of the advantages
    a_j = r_j - theta^T phi_j plus theta^T mean_j phi_j; it is minimised over (log eta, theta) by L-BFGS-B with its
    analytic gradient (d/dtheta = mean phi - sum_j p_j phi_j). Rewards are standardised first (the weights do not
    depend on the reward's offset and scale).

    Parameters
    ----------
    rewards : ndarray, shape (N,)
    features : ndarray, shape (N, F)
        phi(s_j) of the rollouts' contexts.
    epsilon : float
        KL bound, > 0.

    Returns
    -------
    CRepsResult
    """
    R = np.asarray(rewards, float).reshape(-1)
    F = np.asarray(features, float)
    if F.shape[0] != len(R) or not (np.all(np.isfinite(R)) and np.all(np.isfinite(F))):
        raise DrgmmInputError("C-REPS needs finite rewards and one feature row per reward")
    _check_rewards(R, epsilon)
    n = len(R)
    sd = R.std()
    if sd == 0:
        return CRepsResult(np.full(n, 1.0 / n), float("inf"), np.zeros(F.shape[1]), 0.0, 0.0)
    r = (R - R.mean()) / sd
    fbar = F.mean(axis=0)

    def dual(x: np.ndarray) -> tuple[float, np.ndarray]:
        eta, theta = np.exp(x[0]), x[1:]
        g, d_eta, p = reps_dual(r - F @ theta, eta, epsilon, theta @ fbar)
        return g, np.concatenate([[d_eta * eta], fbar - p @ F])  # chain rule for log eta

    res = optimize.minimize(dual, np.zeros(1 + F.shape[1]), jac=True, method="L-BFGS-B",
                            bounds=[tuple(np.log(CREPS_ETA_BOUNDS))] + [(None, None)] * F.shape[1],
                            options={"maxiter": 500, "gtol": 1e-9, "ftol": 1e-13})
    eta, theta = float(np.exp(res.x[0])), res.x[1:]
    p, kl = reps_probabilities(r - F @ theta, eta)
    return CRepsResult(p, eta, theta, kl, float(np.max(np.abs(p @ F - fbar))))


def _prior_term(gmm: GMM, prior: GMM, prior_counts: np.ndarray) -> float:
    """sum_k N_k^0 [log pi_k + log N(mu_k^0 | mu_k, Sigma_k) - 1/2 tr(Sigma_k^-1 Sigma_k^0)]: the old model's
    sufficient statistics as N_k^0 pseudo-samples (by the Cholesky factors; K (D, D) solves)."""
    val = 0.0
    for k in range(gmm.n_components):
        n0 = prior_counts[k]
        if n0 <= 0:
            continue
        L = gmm.chols[k]
        diff = np.linalg.solve(L, prior.means[k] - gmm.means[k])
        Li = np.linalg.solve(L, np.eye(len(L)))
        logdet = 2.0 * np.sum(np.log(np.diag(L)))
        val += n0 * (np.log(gmm.weights[k]) - 0.5 * (len(L) * np.log(2 * np.pi) + logdet + diff @ diff
                                                      + np.sum((Li @ prior.chols[k]) ** 2)))
    return float(val)


def prior_objective(gmm: GMM, prior: GMM, prior_counts: np.ndarray, X: np.ndarray, d: np.ndarray) -> float:
    """The objective the iterative RWR-GMM increases: the d-weighted log-likelihood of the new samples plus
    the log-density of the old model's sufficient statistics treated as N_k^0 pseudo-samples
    (sum_k N_k^0 [log pi_k + log N(mu_k^0 | mu_k, Sigma_k) - 1/2 tr(Sigma_k^-1 Sigma_k^0)]).

    Parameters
    ----------
    gmm : GMM
        The candidate model.
    prior : GMM
        The old model GMM^0.
    prior_counts : (K,) array
        Its counts N_k^0.
    X : (N, D) array
        New samples.
    d : (N,) array
        Their weights.

    Returns
    -------
    float
    """
    val = gmm.log_likelihood(X, d) if len(X) else 0.0
    return float(val + _prior_term(gmm, prior, prior_counts))


def _log_joint_and_norm(gmm: GMM, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """log pi_k N(x_j | mu_k, Sigma_k) (N, K) and its log-sum-exp over k (N, 1): the one pass over the samples
    that gives both the responsibilities and the log-likelihood of a model."""
    lj = gmm.log_joint(X)
    return lj, logsumexp(lj, axis=1, keepdims=True)


def rwr_gmm_update(gmm: GMM, prior_counts: np.ndarray, X: np.ndarray, d: np.ndarray,
                   forgetting: float = 1.0, max_iter: int = 100, tol: float = 1e-10,
                   reg_covar: float | np.ndarray = 0.0) -> tuple[GMM, np.ndarray, dict]:
    """Iterative RWR-GMM (eqs. 24-28, Algorithm 1 lines 8-10) with the forgetting factor of eq. (29).

    The old counts are multiplied by ``forgetting`` (lambda) before they act as pseudo-counts.

    Parameters
    ----------
    gmm : GMM
        The old model GMM^0 (also the starting point).
    prior_counts : (K,) array
        Its counts N_k^0.
    X : (N, D) array
        New samples x_j = [s_j; nu_j].
    d : (N,) array
        Their weights (REPS).
    forgetting : float
        lambda of eq. (29).
    max_iter : int
        Maximum number of iterations.
    tol : float
        Stop when the objective rises by less.
    reg_covar : float or (D,) array
        Added to the new samples' share of each covariance (so a pooled update adds it once).

    Returns
    -------
    gmm : GMM
        The new model.
    counts : (K,) array
        The new counts N_k.
    report : dict
        Iterations and the objective trace.
    """
    X = np.atleast_2d(np.asarray(X, float))
    d = np.asarray(d, float).reshape(-1)
    K, D = gmm.n_components, gmm.n_dims
    if X.shape[1] != D:
        raise DrgmmInputError(f"samples must have {D} dimensions, got {X.shape[1]}")
    if len(d) != len(X):
        raise DrgmmInputError(f"{len(X)} samples but {len(d)} weights")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(d))) or np.any(d < 0):
        raise DrgmmInputError("samples and weights must be finite, weights non-negative")
    if not 0.0 < forgetting <= 1.0:
        raise DrgmmInputError(f"forgetting must be in (0, 1], got {forgetting}")
    n0 = forgetting * np.asarray(prior_counts, float).reshape(K)
    if np.any(n0 < 0) or not np.all(np.isfinite(n0)):
        raise DrgmmInputError("prior counts must be finite and non-negative")
    reg = np.diag(regularisation_vector(reg_covar, D))
    prior = gmm
    cur = GMM(gmm.weights, gmm.means, gmm.covariances, reg_covar=gmm.reg_covar)
    # one pass over the samples per model: its log-joint gives the responsibilities of the next iteration and
    # the log-likelihood term of its objective (prior_objective, without computing it twice)
    lj, norm = _log_joint_and_norm(cur, X) if len(X) else (np.zeros((0, K)), np.zeros((0, 1)))
    trace = [float((d @ norm[:, 0] if len(X) else 0.0) + _prior_term(cur, prior, n0))]
    counts = n0.copy()
    n_iter = 0
    for _ in range(max_iter):
        n_iter += 1
        phi = np.exp(lj - norm) * d[:, None] if len(X) else np.zeros((0, K))  # eq. (24)
        nk_new, mu_new, S_new = weighted_statistics(X, phi) if len(X) else (np.zeros(K), prior.means, 0)
        counts = n0 + nk_new  # eq. (25)
        safe = np.where(counts > 0, counts, 1.0)
        means = (n0[:, None] * prior.means + nk_new[:, None] * mu_new) / safe[:, None]  # eq. (27)
        dm0 = prior.means - means
        dmn = mu_new - means
        covs = (n0[:, None, None] * (prior.covariances + np.einsum("ki,kj->kij", dm0, dm0))
                + nk_new[:, None, None] * (S_new + reg + np.einsum("ki,kj->kij", dmn, dmn))
                ) / safe[:, None, None]  # corrected eq. (28)
        empty = counts <= 0
        means[empty] = prior.means[empty]
        covs[empty] = prior.covariances[empty]
        if counts.sum() <= 0:
            raise DrgmmInputError("the update has no weight: all prior counts and sample weights are zero")
        new = GMM(counts, means, covs, reg_covar=gmm.reg_covar)  # eq. (26): pi_k = N_k / sum_l N_l
        if len(X):
            lj, norm = _log_joint_and_norm(new, X)
        trace.append(float((d @ norm[:, 0] if len(X) else 0.0) + _prior_term(new, prior, n0)))
        change = max(np.max(np.abs(new.means - cur.means)) / (1.0 + np.max(np.abs(cur.means))),
                     np.max(np.abs(new.weights - cur.weights)))
        cur = new
        if change < tol:
            break
    return cur, counts, {"n_iter": n_iter, "objective": trace}


def rwr_intercept_update(gmm: GMM, prior_counts: np.ndarray, n_context: int, X: np.ndarray, d: np.ndarray,
                         components: np.ndarray, forgetting: float = 1.0) -> tuple[GMM, np.ndarray, dict]:
    """The reward-weighted update of the conditional means only: each component's latent intercept moves, its
    regression on the context, its conditional covariance, its context marginal and the mixing weights stay
    (docs/derivations.md, section 6c; docs/learning.md says when and why).

    For component k with the old joint N(mu_k, Sigma_k) over x = [s; nu], the conditional mean is
    mu_k(s) = mu_k^nu + A_k (s - mu_k^s), A_k = Sigma_k^{nu s} (Sigma_k^{ss})^-1 (eq. 16). With the residuals
    r_j = nu_j - mu_k(s_j) of the rollouts drawn from k and the old intercept as lambda N_k^0 pseudo-observations,
    the d-weighted maximum-likelihood intercept shift under the fixed conditional covariance is

        delta_k = sum_{j in k} d_j r_j / (lambda N_k^0 + sum_{j in k} d_j),

    and mu_k^nu <- mu_k^nu + delta_k moves mu_k(s) by delta_k at every context. Counts: N_k = lambda N_k^0 +
    sum_{j in k} d_j (they set the next steps' share; the mixing weights are not re-estimated).

    Parameters
    ----------
    gmm : GMM
        The old model over D = n_context + M dimensions.
    prior_counts : ndarray, shape (K,)
        N_k^0.
    n_context : int
        n_s, the leading context dimensions of x.
    X : ndarray, shape (N, D)
        The rollouts x_j = [s_j; nu_j].
    d : ndarray, shape (N,)
        Their weights (REPS), >= 0.
    components : int ndarray, shape (N,)
        The component each rollout was drawn from, in [0, K).
    forgetting : float in (0, 1]
        lambda.

    Returns
    -------
    gmm : GMM
        The new model (same weights and covariances).
    counts : ndarray, shape (K,)
    report : dict
        ``n_iter`` (1: closed form), ``shift`` (K, M) the delta_k, ``objective`` [before, after] of the weighted
        log-likelihood of the residuals plus the pseudo-observations' term.
    """
    ns, n0, cond, resid, w = _intercept_batch(gmm, prior_counts, n_context, X, d, components, forgetting)
    mass = w.sum(axis=0)
    counts = n0 + mass
    safe = np.where(counts > 0, counts, 1.0)
    shift = (w.T @ resid) / safe[:, None]  # delta_k (K, M); 0 for a component without rollouts or weight
    new = _shifted(gmm, ns, shift)
    objective = [_intercept_objective(cond["chols"], resid, w, n0, np.zeros_like(shift)),
                 _intercept_objective(cond["chols"], resid, w, n0, shift)]
    return new, counts, {"n_iter": 1, "shift": shift, "objective": objective}


def _intercept_batch(gmm: GMM, prior_counts: np.ndarray, n_context: int, X: np.ndarray, d: np.ndarray,
                     components: np.ndarray, forgetting: float) -> tuple:
    """The checked inputs of an intercept update, as :func:`rwr_intercept_update` and
    :func:`rwr_credit_intercept_update` take them: n_s, the forgotten prior counts lambda N_k^0 (K,), the old
    model's conditionals at the rollouts' contexts (``GMM.condition_batch``), the residuals r_j = nu_j -
    mu_{c_j}(s_j) (N, M) and the weights placed in their components' columns w (N, K). DrgmmInputError on bad
    input."""
    X = np.atleast_2d(np.asarray(X, float))
    d = np.asarray(d, float).reshape(-1)
    c = np.asarray(components).reshape(-1)
    K, D = gmm.n_components, gmm.n_dims
    ns = int(n_context)
    if not 0 < ns < D or X.shape[1] != D:
        raise DrgmmInputError(f"samples must have {D} dimensions with 0 < n_context < {D}, got {X.shape}, {ns}")
    if not len(d) == len(c) == len(X):
        raise DrgmmInputError(f"{len(X)} samples, {len(d)} weights, {len(c)} components")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(d))) or np.any(d < 0):
        raise DrgmmInputError("samples and weights must be finite, weights non-negative")
    if not np.issubdtype(c.dtype, np.integer) or np.any((c < 0) | (c >= K)):
        raise DrgmmInputError(f"components must be integers in [0, {K})")
    if not 0.0 < forgetting <= 1.0:
        raise DrgmmInputError(f"forgetting must be in (0, 1], got {forgetting}")
    n0 = forgetting * np.asarray(prior_counts, float).reshape(K)
    cond = gmm.condition_batch(np.arange(ns), X[:, :ns])
    resid = X[:, ns:] - cond["means"][np.arange(len(X)), c]  # r_j against the component it came from
    w = np.zeros((len(X), K))
    w[np.arange(len(X)), c] = d
    return ns, n0, cond, resid, w


def _shifted(gmm: GMM, n_context: int, shift: np.ndarray) -> GMM:
    """The model with each component's latent mean moved by shift[k] (K, M); weights and covariances kept."""
    means = gmm.means.copy()
    means[:, n_context:] += shift
    return GMM(gmm.weights, means, gmm.covariances, reg_covar=gmm.reg_covar)


def _intercept_objective(chols: np.ndarray, resid: np.ndarray, w: np.ndarray, n0: np.ndarray,
                         shift: np.ndarray) -> float:
    """sum_k [sum_j w_jk log N(r_j | delta_k, S_k) + N_k^0 log N(0 | delta_k, S_k)] up to the delta-free terms
    (S_k the conditional covariance, by its Cholesky factor): what :func:`rwr_intercept_update` maximises."""
    val = 0.0
    for k in range(len(n0)):
        z = np.linalg.solve(chols[k], (resid - shift[k]).T)  # (M, N)
        z0 = np.linalg.solve(chols[k], shift[k])
        val -= 0.5 * (w[:, k] @ np.sum(z ** 2, axis=0) + n0[k] * z0 @ z0)
    return float(val)


def rwr_credit_intercept_update(gmm: GMM, prior_counts: np.ndarray, n_context: int, X: np.ndarray, d: np.ndarray,
                                components: np.ndarray, term_weights: list[np.ndarray],
                                features: list[list[np.ndarray]], forgetting: float = 1.0,
                                rank_tol: float = 1e-9) -> tuple[GMM, np.ndarray, dict]:
    """The conditional-mean update with each reward term credited to the part of the motion it measured
    (docs/derivations.md, section 6d).

    Term i of rollout j measured the trajectory's rows F_ij nu (its feature matrix, :func:`credit.feature_matrix`);
    its REPS weight is w_ij (from its credited reward). With the residuals r_j = nu_j - mu_k(s_j), the fixed
    conditional covariance S_k = L_k L_k^T and the old intercept as lambda N_k^0 pseudo-observations, the shift
    delta_k maximises the composite weighted log-likelihood

        sum_i sum_{j in k} w_ij log N(F_ij r_j | F_ij delta, F_ij S_k F_ij^T) + lambda N_k^0 log N(0 | delta, S_k).

    Whitened (delta = L_k u, r_j = L_k rho_j, P_ij the orthogonal projector onto the row space of F_ij L_k):

        u_k = (lambda N_k^0 I + sum_ij w_ij P_ij)^-1 sum_ij w_ij P_ij rho_j.

    A term measured on the whole motion (F of full column rank: P = I) with the episode's weights is
    :func:`rwr_intercept_update`. Directions no term measured do not move. Counts as there (from ``d``).

    Parameters
    ----------
    gmm, prior_counts, n_context, X, d, components, forgetting
        As :func:`rwr_intercept_update` (``d``: the episode REPS weights, for the counts only).
    term_weights : list of L arrays, shape (N,)
        w_ij, each term's REPS weights over the batch.
    features : list of L lists of N arrays, shape (m_ij, M)
        F_ij.
    rank_tol : float
        Singular values of F_ij L_k below ``rank_tol`` times the largest are dropped.

    Returns
    -------
    gmm : GMM
    counts : ndarray, shape (K,)
    report : dict
        ``n_iter`` (1), ``shift`` (K, M), ``objective`` [before, after] of the composite objective.
    """
    ns, n0, cond, resid, w = _intercept_batch(gmm, prior_counts, n_context, X, d, components, forgetting)
    c = np.asarray(components).reshape(-1)
    (N, K), M = w.shape, resid.shape[1]
    if len(term_weights) != len(features) or any(len(t) != N or len(f) != N for t, f in zip(term_weights, features)):
        raise DrgmmInputError(f"every term needs {N} weights and {N} feature matrices")
    W = np.asarray(term_weights, float)
    if not np.all(np.isfinite(W)) or np.any(W < 0):
        raise DrgmmInputError("term weights must be finite and non-negative")
    shift = np.zeros((K, M))
    before = after = 0.0
    for k in range(K):
        L = cond["chols"][k]
        rows = np.flatnonzero(c == k)
        if len(rows) == 0:
            continue
        rho = np.linalg.solve(L, resid[rows].T).T  # whitened residuals (n_k, M)
        A = n0[k] * np.eye(M)
        b = np.zeros(M)
        projectors = []
        for i in range(len(W)):
            for jj, j in enumerate(rows):
                U, sv, _ = np.linalg.svd((features[i][j] @ L).T, full_matrices=False)
                U = U[:, sv > rank_tol * max(sv.max(initial=0.0), 1e-300)]
                Pr = U @ U.T
                projectors.append((W[i, j], Pr, rho[jj]))
                A += W[i, j] * Pr
                b += W[i, j] * (Pr @ rho[jj])
        u = np.linalg.solve(A, b)
        shift[k] = L @ u
        before += _credit_objective(projectors, n0[k], np.zeros(M))
        after += _credit_objective(projectors, n0[k], u)
    return _shifted(gmm, ns, shift), n0 + w.sum(axis=0), {"n_iter": 1, "shift": shift, "objective": [before, after]}


def _credit_objective(projectors: list, n0: float, u: np.ndarray) -> float:
    """The whitened composite objective of :func:`rwr_credit_intercept_update` for one component, up to the
    u-free terms: -1/2 [sum w ||P (rho - u)||^2 + n0 ||u||^2]."""
    val = -0.5 * n0 * float(u @ u)
    for w, Pr, rho in projectors:
        e = Pr @ (rho - u)
        val -= 0.5 * w * float(e @ e)
    return val
