"""Multimodal Gaussian Mixture Regression p(nu | s) (paper Sec. III-B, eqs. 14-18) and action selection.

The support rule: a context s is *in support* of component k when its squared Mahalanobis distance to the
component's context marginal N(mu_k^s, Sigma_k^s) is at most the chi-square quantile ``chi2.ppf(level, n_s)``
(default level 0.999). When no component supports s there is no action: the responsibilities h_k(s) are still
reported (computed by log-sum-exp, never NaN), the selected component is None (-1 in arrays). This is the paper's
Fig. 4 zero regions made explicit.

Sampling (:meth:`Conditioned.sample`, the one GMR sampling path): the component of a supported context is drawn from
h_k(s) restricted to the components that support it, then nu = mu_k(s) + L_k z (:meth:`Conditioned.draw`). A
caller that must act on every context (a learning loop whose task draws contexts outside the model's support) asks
for ``unsupported="most_responsible"``: such a context then gets its most responsible component argmax_k h_k(s),
the component eq. (18) would select. Every context consumes the same random numbers whether or not it is supported,
so the draws of one context never depend on the support of another (common random numbers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from ..errors import DrgmmInputError
from .mixture import GMM

UNSUPPORTED = ("none", "most_responsible")


@dataclass(frozen=True)
class Conditioned:
    """p(nu | s) for B contexts (eqs. 15-18) with the support test.

    Attributes
    ----------
    responsibilities : ndarray, shape (B, K)
        h_k(s), eq. (18); rows sum to 1.
    means : ndarray, shape (B, K, M)
        mu_k(s), eq. (16).
    covariances : ndarray, shape (K, M, M)
        Sigma_k|s, eq. (17) (independent of s).
    chols : ndarray, shape (K, M, M)
        Lower Cholesky factors of ``covariances``.
    in_support : bool ndarray, shape (B, K)
        Whether component k supports context b (module docstring).
    mahalanobis2 : ndarray, shape (B, K)
        Squared Mahalanobis distance of s to each component's context marginal.
    component : int ndarray, shape (B,)
        The most responsible supporting component, -1 where no component supports the context (no action).
    """

    responsibilities: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    chols: np.ndarray
    in_support: np.ndarray
    mahalanobis2: np.ndarray
    component: np.ndarray

    @property
    def any_support(self) -> np.ndarray:
        """(B,) bool: whether any component supports the context."""
        return self.in_support.any(axis=1)

    @property
    def most_responsible(self) -> np.ndarray:
        """(B,) int: argmax_k h_k(s) over every component, supported or not."""
        return np.argmax(self.responsibilities, axis=1)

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

    def choose(self, rng: np.random.Generator, n: int = 1, mode: str = "sample",
               unsupported: str = "none") -> np.ndarray:
        """Components for n draws per context.

        Parameters
        ----------
        rng : numpy.random.Generator
            Consumes (B, n) uniforms in ``sample`` mode, none in ``max`` mode.
        n : int
            Draws per context.
        mode : {"sample", "max"}
            ``sample``: drawn from h_k(s) restricted to the supporting components; ``max``: the most responsible
            supporting component.
        unsupported : {"none", "most_responsible"}
            What a context without support gets: -1 (no action, the paper's policy) or ``most_responsible``.

        Returns
        -------
        int ndarray, shape (B, n)
        """
        if unsupported not in UNSUPPORTED:
            raise DrgmmInputError(f"unsupported must be one of {UNSUPPORTED}, got {unsupported!r}")
        if mode == "sample":
            comps = _sample_components(self, rng, int(n))
        elif mode == "max":
            comps = np.repeat(self.component[:, None], int(n), axis=1)
        else:
            raise DrgmmInputError("mode must be 'sample' or 'max'")
        if unsupported == "most_responsible":
            comps = np.where(comps >= 0, comps, self.most_responsible[:, None])
        return comps

    def sample(self, rng: np.random.Generator, n: int = 1, mode: str = "sample", unsupported: str = "none"
               ) -> tuple[np.ndarray, np.ndarray]:
        """n latents per context from p(nu | s): components by :meth:`choose`, latents by :meth:`draw`.

        Parameters
        ----------
        rng : numpy.random.Generator
            Consumes the uniforms of :meth:`choose`, then (B, n, M) standard normals.
        n, mode, unsupported
            As in :meth:`choose`.

        Returns
        -------
        nu : ndarray, shape (B, n, M)
            NaN-free; zeros where the component is -1.
        components : int ndarray, shape (B, n)
            -1 = no action.
        """
        comps = self.choose(rng, n, mode, unsupported)
        B, _, M = self.means.shape
        z = rng.standard_normal((B, int(n), M))
        rows = np.repeat(np.arange(B), int(n))
        nu = self.draw(rows, np.maximum(comps, 0).reshape(-1), z.reshape(-1, M)).reshape(B, int(n), M)
        nu[comps < 0] = 0.0
        return nu, comps


class GMRPolicy:
    """GMR over a joint GMM on x = [s; nu] with the context in the first ``n_context`` dimensions.

    Parameters
    ----------
    gmm : GMM
        The joint model over D = n_s + M dimensions.
    n_context : int
        n_s, 0 < n_s < D.
    support_level : float
        Chi-square level of the support test (module docstring), in (0, 1).

    Attributes
    ----------
    support_radius2 : float
        ``chi2.ppf(support_level, n_context)``: the largest squared Mahalanobis distance in support.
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
        """Condition on B contexts in one batched pass.

        Parameters
        ----------
        contexts : ndarray, shape (B, n_s) or (n_s,)

        Returns
        -------
        Conditioned
        """
        S = np.atleast_2d(np.asarray(contexts, float))
        if S.shape[1] != self.n_context:
            raise DrgmmInputError(f"context must have {self.n_context} values, got {S.shape[1]}")
        r = self.gmm.condition_batch(self._idx, S)
        in_support = r["mahalanobis2"] <= self.support_radius2
        # most responsible component among those that support the context
        masked = np.where(in_support, r["log_h"], -np.inf)
        comp = np.where(in_support.any(axis=1), np.argmax(masked, axis=1), -1)
        return Conditioned(responsibilities=np.exp(r["log_h"]), means=r["means"], covariances=r["covariances"],
                           chols=r["chols"], in_support=in_support, mahalanobis2=r["mahalanobis2"],
                           component=comp)

    def select(self, contexts: np.ndarray, mode: str = "max", rng: np.random.Generator | int | None = None
               ) -> np.ndarray:
        """Component per context (B,): ``max`` (most responsible supporting one) or ``sample`` (drawn from h_k(s)
        restricted to the supporting components); -1 where there is no action.

        Parameters
        ----------
        contexts : (B, n_s) array
            Contexts.
        mode : {"max", "sample"}
            How the component is chosen.
        rng : Generator, int or None
            Random source for ``sample``.

        Returns
        -------
        (B,) int array
        """
        return self.condition(contexts).choose(np.random.default_rng(rng), 1, mode)[:, 0]

    def sample(self, contexts: np.ndarray, n: int = 1, rng: np.random.Generator | int | None = None,
               component: str = "sample", unsupported: str = "none") -> tuple[np.ndarray, np.ndarray]:
        """n latent samples per context from p(nu | s) (:meth:`Conditioned.sample`).

        Parameters
        ----------
        contexts : ndarray, shape (B, n_s) or (n_s,)
        n : int
        rng : Generator, int or None
        component : {"sample", "max"}
        unsupported : {"none", "most_responsible"}

        Returns
        -------
        nu : ndarray, shape (B, n, M)
            Zeros where there is no action.
        components : int ndarray, shape (B, n)
            -1 = no action.
        """
        return self.condition(contexts).sample(np.random.default_rng(rng), n, component, unsupported)


def _sample_components(c: Conditioned, rng: np.random.Generator, n: int) -> np.ndarray:
    """Components drawn from h_k(s) restricted to the supporting components: (B, n); -1 = no action. Uses (B, n)
    uniforms whatever the support."""
    w = np.where(c.in_support, c.responsibilities, 0.0)
    cdf = np.cumsum(w, axis=1)  # (B, K)
    tot = cdf[:, -1:]
    u = rng.random((len(w), n))
    out = np.minimum((u[:, :, None] * tot[:, :, None] > cdf[:, None, :]).sum(axis=2), w.shape[1] - 1)
    out[tot[:, 0] <= 0] = -1
    # supported contexts whose responsibilities underflowed to 0: the most responsible supporter
    under = c.any_support & (tot[:, 0] <= 0)
    out[under] = c.component[under, None]
    return out
