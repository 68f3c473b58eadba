"""The C-REPS + CMA baseline (``creps_cma``): a linear-Gaussian contextual policy in the full ProMP-weight space."""

from __future__ import annotations

from typing import Any

import numpy as np

from ...model.policy_search import creps_weights
from .settings import EPSILON


def quadratic_features(S: np.ndarray, centre: np.ndarray | None = None, scale: np.ndarray | None = None
                       ) -> np.ndarray:
    """[1, z1, z2, z1^2, z1 z2, z2^2] of the standardised contexts z = (s - centre) / scale: (N, 6).

    Parameters
    ----------
    S : (N, 2) array
        Contexts.
    centre, scale : (2,) array, optional
        Standardisation (default the contexts' mean and std).

    Returns
    -------
    (N, 6) array
    """
    S = np.atleast_2d(np.asarray(S, float))
    centre = S.mean(axis=0) if centre is None else centre
    scale = np.maximum(S.std(axis=0), 1e-12) if scale is None else scale
    Z = (S - centre) / scale
    iu = np.triu_indices(Z.shape[1])
    quad = (Z[:, :, None] * Z[:, None, :])[:, iu[0], iu[1]]
    return np.hstack([np.ones((len(Z), 1)), Z, quad])


class CRepsCma:
    """Contextual REPS with CMA-ES covariance adaptation (after Abdolmaleki et al., "Contextual covariance matrix
    adaptation evolutionary strategies", IJCAI 2017; the paper's ref. [5]).

    Policy: omega ~ N(M^T phi(s), sigma^2 C), phi(s) = [1, s] (linear context features), omega in R^n.
    Update from N rollouts (s_i, omega_i, R_i):

    1. C-REPS weights p_i (``creps_weights``, quadratic value baseline), mu_eff = 1 / sum p_i^2;
    2. mean: weighted ridge least squares M = argmin sum_i p_i ||omega_i - M^T phi_i||^2;
    3. the context-averaged mean shift delta = sum_i p_i (m_new(s_i) - m_old(s_i)) / sigma drives the evolution
       paths p_sigma (through C^-1/2) and p_c; sigma <- sigma exp(c_sigma / d_sigma (|p_sigma| / E|N(0, I)| - 1));
    4. C <- (1 - c_1 - c_mu) C + c_1 (p_c p_c^T + (1 - h_sigma) c_c (2 - c_c) C) + c_mu sum_i p_i y_i y_i^T with
       y_i = (omega_i - m_old(s_i)) / sigma (rank-mu around the old mean), the CMA-ES default rates for n and mu_eff.

    Parameters
    ----------
    M : (n_feat, n) array
        Initial mean map.
    cov : (n, n) array
        Initial covariance sigma^2 C.
    epsilon : float
        KL bound of C-REPS.
    ridge : float
        Ridge of the mean's least squares.
    """

    def __init__(self, M: np.ndarray, cov: np.ndarray, epsilon: float = EPSILON, ridge: float = 1e-8) -> None:
        self.M = np.asarray(M, float)  # (n_feat, n)
        cov = np.asarray(cov, float)
        n = cov.shape[0]
        self.n = n
        self.sigma = float(np.sqrt(np.trace(cov) / n))
        self.C = cov / self.sigma ** 2
        self.epsilon = float(epsilon)
        self.ridge = float(ridge)
        self.p_sigma = np.zeros(n)
        self.p_c = np.zeros(n)
        self.generation = 0
        self.chi_n = np.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n ** 2))

    @staticmethod
    def features(S: np.ndarray) -> np.ndarray:
        """phi(s) = [1, s] of each context.

        Parameters
        ----------
        S : (N, n_s) array
            Contexts.

        Returns
        -------
        (N, 1 + n_s) array
        """
        S = np.atleast_2d(np.asarray(S, float))
        return np.hstack([np.ones((len(S), 1)), S])

    @classmethod
    def from_demos(cls, contexts: np.ndarray, weights: np.ndarray, epsilon: float = EPSILON,
                   reg_covar: float = 1e-3) -> "CRepsCma":
        """Least-squares linear-Gaussian fit of the demonstrations' ProMP weights on phi(s); the residual covariance
        regularised like the DR-GMM (reg_covar times each dimension's variance on the diagonal).

        Parameters
        ----------
        contexts : (N, n_s) array
            The demonstrations' contexts.
        weights : (N, n) array
            Their ProMP weights.
        epsilon : float
            KL bound of C-REPS.
        reg_covar : float
            Relative diagonal regularisation.

        Returns
        -------
        CRepsCma
        """
        F = cls.features(contexts)
        M = np.linalg.lstsq(F, weights, rcond=None)[0]
        res = weights - F @ M
        cov = res.T @ res / len(res) + np.diag(reg_covar * np.maximum(weights.var(axis=0), 1e-12))
        return cls(M, cov, epsilon)

    @property
    def cov(self) -> np.ndarray:
        """The policy covariance sigma^2 C, (n, n)."""
        return self.sigma ** 2 * self.C

    def mean(self, S: np.ndarray) -> np.ndarray:
        """The policy mean M^T phi(s) of each context.

        Parameters
        ----------
        S : (N, n_s) array
            Contexts.

        Returns
        -------
        (N, n) array
        """
        return self.features(S) @ self.M

    def sample(self, S: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One omega ~ N(M^T phi(s), sigma^2 C) per context.

        Parameters
        ----------
        S : (N, n_s) array
            Contexts.
        rng : Generator
            Random source.

        Returns
        -------
        (N, n) array
        """
        L = np.linalg.cholesky(self.cov + 1e-12 * np.eye(self.n))
        return self.mean(S) + rng.standard_normal((len(S), self.n)) @ L.T

    def update(self, S: np.ndarray, W: np.ndarray, R: np.ndarray) -> dict[str, Any]:
        """One policy update from N rollouts (steps 1-4 above).

        Parameters
        ----------
        S : (N, n_s) array
            Contexts.
        W : (N, n) array
            The sampled weights omega_i.
        R : (N,) array
            Their rewards.

        Returns
        -------
        dict
            The update's report (eta, KL, mu_eff, sigma, ...).
        """
        S, W, R = np.atleast_2d(S), np.atleast_2d(W), np.asarray(R, float).reshape(-1)
        n = self.n
        rep = creps_weights(R, quadratic_features(S), self.epsilon)
        p = rep.probabilities
        mu_eff = 1.0 / np.sum(p ** 2)
        F = self.features(S)
        old_mean = F @ self.M
        A = F.T @ (p[:, None] * F) + self.ridge * np.eye(F.shape[1])
        M_new = np.linalg.solve(A, F.T @ (p[:, None] * W))
        new_mean = F @ M_new
        # CMA-ES default learning rates (Hansen's tutorial) for dimension n and mu_eff
        c_sigma = (mu_eff + 2) / (n + mu_eff + 5)
        d_sigma = 1 + 2 * max(0.0, np.sqrt((mu_eff - 1) / (n + 1)) - 1) + c_sigma
        c_c = (4 + mu_eff / n) / (n + 4 + 2 * mu_eff / n)
        c_1 = 2 / ((n + 1.3) ** 2 + mu_eff)
        c_mu = min(1 - c_1, 2 * (mu_eff - 2 + 1 / mu_eff) / ((n + 2) ** 2 + mu_eff))
        delta = p @ (new_mean - old_mean) / self.sigma
        evals, evecs = np.linalg.eigh(self.C)
        inv_sqrt = evecs @ np.diag(1.0 / np.sqrt(np.maximum(evals, 1e-20))) @ evecs.T
        self.generation += 1
        self.p_sigma = (1 - c_sigma) * self.p_sigma + np.sqrt(c_sigma * (2 - c_sigma) * mu_eff) * inv_sqrt @ delta
        norm_ps = float(np.linalg.norm(self.p_sigma))
        h_sigma = float(norm_ps / np.sqrt(1 - (1 - c_sigma) ** (2 * self.generation))
                        < (1.4 + 2 / (n + 1)) * self.chi_n)
        self.p_c = (1 - c_c) * self.p_c + h_sigma * np.sqrt(c_c * (2 - c_c) * mu_eff) * delta
        Y = (W - old_mean) / self.sigma
        rank_mu = (Y * p[:, None]).T @ Y
        C = ((1 - c_1 - c_mu) * self.C + c_1 * (np.outer(self.p_c, self.p_c) + (1 - h_sigma) * c_c * (2 - c_c)
                                                 * self.C) + c_mu * rank_mu)
        self.C = 0.5 * (C + C.T)
        self.sigma *= float(np.exp(c_sigma / d_sigma * (norm_ps / self.chi_n - 1)))
        self.M = M_new
        return {"eta": rep.eta, "kl": rep.kl, "mu_eff": float(mu_eff), "sigma": self.sigma,
                "feature_error": rep.feature_error}

