"""Policy search: episodic REPS weights and the (iterative) reward-weighted responsibility GMM.

* ``reps_weights`` — rewards to relative weights d_j with a KL bound epsilon (paper ref. [15]).
* ``rwr_gmm_update`` — eqs. (19)-(29): EM on new samples x_j with responsibilities phi_jk = d_j gamma_jk,
  keeping the old model as a prior of pseudo-counts lambda * N_k^0 (forgetting factor lambda, eq. 29).
  The covariance update pools the old sufficient statistics exactly (the paper's eq. 28 drops the term
  N_k^0 (mu_k^0 - mu_k)(mu_k^0 - mu_k)^T and writes N_k^N for N_k^0); see docs/derivations.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import logsumexp

from ..errors import DrgmmInputError
from .mixture import GMM, _as_reg, weighted_statistics


@dataclass
class RepsResult:
    """weights (N,) with mean 1, eta the temperature, kl the KL(p || uniform) reached."""

    weights: np.ndarray
    eta: float
    kl: float


def reps_weights(rewards: np.ndarray, epsilon: float = 0.5) -> RepsResult:
    """Episodic REPS: d_j ∝ exp((R_j - max R) / eta), eta minimising the dual
    g(eta) = eta * epsilon + eta * log mean_j exp((R_j - max R) / eta) + max R (max-shifted, stable).

    The weights are normalised to mean 1 (they sum to N), so that N new samples weigh like N demonstrations
    against the pseudo-counts of the old model.
    """
    R = np.asarray(rewards, float).reshape(-1)
    if len(R) == 0:
        raise DrgmmInputError("REPS needs at least one reward")
    if not np.all(np.isfinite(R)):
        raise DrgmmInputError("rewards contain NaN or infinite values")
    if not epsilon > 0:
        raise DrgmmInputError(f"epsilon must be > 0, got {epsilon}")
    n = len(R)
    a = R - R.max()
    spread = float(np.max(np.abs(a)))
    if spread == 0.0:
        return RepsResult(np.ones(n), float("inf"), 0.0)

    def dual(log_eta: float) -> float:
        eta = np.exp(log_eta)
        return eta * epsilon + eta * (logsumexp(a / eta) - np.log(n))

    lo, hi = np.log(spread * 1e-6), np.log(spread * 1e6)
    res = minimize_scalar(dual, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
    eta = float(np.exp(res.x))
    logw = a / eta
    logp = logw - logsumexp(logw)
    p = np.exp(logp)
    kl = float(np.sum(p * (logp + np.log(n))))
    return RepsResult(p * n, eta, kl)


def prior_objective(gmm: GMM, prior: GMM, prior_counts: np.ndarray, X: np.ndarray, d: np.ndarray) -> float:
    """The objective the iterative RWR-GMM increases: the d-weighted log-likelihood of the new samples plus
    the log-density of the old model's sufficient statistics treated as N_k^0 pseudo-samples
    (sum_k N_k^0 [log pi_k + log N(mu_k^0 | mu_k, Sigma_k) - 1/2 tr(Sigma_k^-1 Sigma_k^0)])."""
    val = gmm.log_likelihood(X, d) if len(X) else 0.0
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


def rwr_gmm_update(gmm: GMM, prior_counts: np.ndarray, X: np.ndarray, d: np.ndarray,
                   forgetting: float = 1.0, max_iter: int = 100, tol: float = 1e-10,
                   reg_covar: float | np.ndarray = 0.0) -> tuple[GMM, np.ndarray, dict]:
    """Iterative RWR-GMM (eqs. 24-28, Algorithm 1 lines 8-10) with the forgetting factor of eq. (29).

    gmm : the old model GMM^0 (also the starting point); prior_counts : N_k^0 (K,);
    X : (N, D) new samples x_j = [s_j; nu_j]; d : (N,) their weights (REPS).
    Returns the new GMM, the new counts N_k and a report (iterations, objective trace).
    The old counts are multiplied by ``forgetting`` (lambda) before they act as pseudo-counts.
    ``reg_covar`` is added to the new samples' share of each covariance (so a pooled update adds it once).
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
    reg = np.diag(_as_reg(reg_covar, D))
    prior = gmm
    cur = GMM(gmm.weights, gmm.means, gmm.covariances, reg_covar=gmm.reg_covar)
    trace = [prior_objective(cur, prior, n0, X, d)]
    counts = n0.copy()
    for it in range(max_iter):
        phi = cur.responsibilities(X) * d[:, None] if len(X) else np.zeros((0, K))  # eq. (24)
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
        trace.append(prior_objective(new, prior, n0, X, d))
        change = max(np.max(np.abs(new.means - cur.means)) / (1.0 + np.max(np.abs(cur.means))),
                     np.max(np.abs(new.weights - cur.weights)))
        cur = new
        if change < tol:
            break
    return cur, counts, {"n_iter": it + 1, "objective": trace}
