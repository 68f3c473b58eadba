"""Multimodal Gaussian Mixture Regression p(nu | s) (paper Sec. III-B, eqs. 14-18) and action selection.

The support rule: a context s is *in support* of component k when its squared Mahalanobis distance to the
component's context marginal N(mu_k^s, Sigma_k^s) is at most the chi-square quantile ``chi2.ppf(level, n_s)``
(default level 0.999). When no component supports s there is no action: the mixing proportions h_k(s) are still
reported (computed by log-sum-exp, never NaN), the selected component is None. This is the paper's Fig. 4
zero regions made explicit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from ..errors import DrgmmInputError
from .mixture import GMM


@dataclass
class Conditioned:
    """p(nu | s) for B contexts: weights (B, K) = h_k(s), means (B, K, M), covariances (K, M, M),
    in_support (B, K) bool, maha (B, K), component (B,) int (-1 = no action)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    chols: np.ndarray
    in_support: np.ndarray
    maha: np.ndarray
    component: np.ndarray

    @property
    def any_support(self) -> np.ndarray:
        return self.in_support.any(axis=1)

    def draw(self, rows: np.ndarray, components: np.ndarray, z: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """Latents from the conditional components: nu_i = mu_k(s_r) + scale L_k z_i (eqs. 17-18; L_k the
        Cholesky factor of Sigma_k|s, which does not depend on s).

        Parameters
        ----------
        rows : int array, shape (N,)
            Context row r_i of each draw.
        components : int array, shape (N,)
            Component k_i of each draw (>= 0: choose it with the support test first).
        z : ndarray, shape (N, M)
            Standard normal draws.
        scale : float
            Exploration scale (1: the model's own conditional distribution).

        Returns
        -------
        ndarray, shape (N, M)
        """
        r = np.asarray(rows, int).reshape(-1)
        k = np.asarray(components, int).reshape(-1)
        z = np.asarray(z, float).reshape(len(k), -1)
        return self.means[r, k] + scale * np.einsum("nij,nj->ni", self.chols[k], z)


class GMRPolicy:
    """GMR over a joint GMM on x = [s; nu] with the context in the first ``n_context`` dimensions.

    Parameters
    ----------
    support_level : chi-square level of the support test (see module docstring).
    """

    def __init__(self, gmm: GMM, n_context: int, support_level: float = 0.999) -> None:
        if not 0 < n_context < gmm.n_dims:
            raise DrgmmInputError(f"n_context must be in (0, {gmm.n_dims}), got {n_context}")
        if not 0.0 < support_level < 1.0:
            raise DrgmmInputError("support_level must be in (0, 1)")
        self.gmm = gmm
        self.n_context = int(n_context)
        self.support_level = float(support_level)
        self.support_radius2 = float(chi2.ppf(support_level, n_context))
        self._idx = np.arange(n_context)

    def condition(self, contexts: np.ndarray) -> Conditioned:
        """Condition on B contexts (B, n_s) (or one (n_s,)) in one batched pass."""
        S = np.atleast_2d(np.asarray(contexts, float))
        if S.shape[1] != self.n_context:
            raise DrgmmInputError(f"context must have {self.n_context} values, got {S.shape[1]}")
        r = self.gmm.condition_batch(self._idx, S)
        in_support = r["maha"] <= self.support_radius2
        # most responsible component among those that support the context
        masked = np.where(in_support, r["log_h"], -np.inf)
        comp = np.where(in_support.any(axis=1), np.argmax(masked, axis=1), -1)
        c = self.gmm._cond_cache[tuple(int(i) for i in self._idx)]
        return Conditioned(weights=np.exp(r["log_h"]), means=r["means"], covariances=r["covariances"],
                           chols=c["cond_chol"], in_support=in_support, maha=r["maha"], component=comp)

    def select(self, contexts: np.ndarray, mode: str = "max", rng: np.random.Generator | int | None = None
               ) -> np.ndarray:
        """Component per context: ``max`` (most responsible) or ``sample`` (drawn from h_k(s) restricted to
        the supporting components); -1 where there is no action."""
        c = self.condition(contexts)
        if mode == "max":
            return c.component
        if mode != "sample":
            raise DrgmmInputError("mode must be 'max' or 'sample'")
        return _sample_components(c, np.random.default_rng(rng))

    def sample(self, contexts: np.ndarray, n: int = 1, rng: np.random.Generator | int | None = None,
               component: str = "sample") -> tuple[np.ndarray, np.ndarray]:
        """n latent samples per context from p(nu | s): (B, n, M) and components (B, n); NaN-free, rows of
        unsupported contexts are NaN-free zeros with component -1."""
        rng = np.random.default_rng(rng)
        c = self.condition(contexts)
        B, K, M = c.means.shape
        if component == "sample":
            comps = _sample_components(c, rng, n)  # (B, n)
        elif component == "max":
            comps = np.repeat(c.component[:, None], n, axis=1)
        else:
            raise DrgmmInputError("component must be 'sample' or 'max'")
        z = rng.standard_normal((B, n, M))
        rows = np.repeat(np.arange(B), n)
        nu = c.draw(rows, np.maximum(comps, 0).reshape(-1), z.reshape(B * n, M)).reshape(B, n, M)
        nu[comps < 0] = 0.0
        return nu, comps


def _sample_components(c: Conditioned, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Components drawn from h_k(s) restricted to the supporting components: (B,) or (B, n); -1 = no action."""
    w = np.where(c.in_support, c.weights, 0.0)
    tot = w.sum(axis=1)
    draws = 1 if n is None else int(n)
    out = np.full((len(w), draws), -1)
    ok = tot > 0
    if np.any(ok):
        cdf = np.cumsum(w[ok] / tot[ok, None], axis=1)  # (b, K)
        u = rng.random((int(ok.sum()), draws))
        out[ok] = np.minimum((u[:, :, None] > cdf[:, None, :]).sum(axis=2), w.shape[1] - 1)
    # supported contexts whose weights underflowed to 0: fall back to the most responsible supporter
    under = c.any_support & ~ok
    out[under] = c.component[under, None]
    return out[:, 0] if n is None else out
