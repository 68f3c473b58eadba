"""Linear dimensionality reduction of the ProMP weight space (paper Sec. II-A, eq. 30 and Appendix).

Model (eqs. 4, 32, 35): for demo j with N_j samples, Y^j = H_j Omega nu_j + eps, nu_j ~ N(mu_nu, Sigma_nu),
eps ~ N(0, I_{N_j} (x) Sigma_y), H_j the stacked Psi_t^T. Omega is (d*N_f, M_f).

The EM never forms the (N_j d) x (N_j d) matrix Gamma of the paper's E-step. By the Woodbury identity the posterior
of nu_j is Gaussian with precision ``P_j = Sigma_nu^-1 + Omega^T (Sigma_y^-1 (x) G_j) Omega`` (M_f x M_f), where
``G_j = Phi_j^T Phi_j``; every quantity needs only the per-demo statistics Phi_j^T Phi_j, Phi_j^T Y_j and Y_j^T Y_j.
The derivation (and the paper's typos it corrects) is in docs/derivations.md.

The fit maximises a penalised log-likelihood: the weighted marginal log-likelihood plus a conjugate
(inverse-Wishart kernel) prior on Sigma_y whose MAP estimate is the ML one plus a ridge fixed once per fit, with
Sigma_y and Sigma_nu held above a floor ``Sigma >= tau * scale * I`` (``scale`` the data's mean square) that keeps
degenerate sets (noise-free demos in the span of the basis, identical demos, a constant DoF, fewer demos than M_f)
defined. EM never decreases it (docs/derivations.md, "The objective" and "Covariance floor"). A set with nothing to
model (every sample zero) is a :class:`~drgmm_core.errors.DrgmmInputError`.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from ..errors import DrgmmInputError
from .promp import BasisSettings, matrix_to_omega, omega_to_matrix, segment_statistics

LOG2PI = np.log(2.0 * np.pi)
#: relative covariance floor: eigenvalues of Sigma_y (Sigma_nu) at least FLOOR times the mean square of a sample
#: (a ProMP weight): far above the rounding of the residual statistics, below any measured set's residual
FLOOR = 1e-10


def n_latent_for_variance(singular_values: np.ndarray, rho: float) -> int:
    """Eq. (30): the smallest M_f whose first singular values hold a fraction rho of sum(sigma^2).

    Parameters
    ----------
    singular_values : (n,) array
        Singular values, largest first.
    rho : float
        Fraction of variance to keep, in (0, 1].

    Returns
    -------
    int
    """
    if not 0.0 < rho <= 1.0:
        raise DrgmmInputError(f"rho must be in (0, 1], got {rho}")
    energy = np.cumsum(np.asarray(singular_values, float) ** 2)
    if energy[-1] <= 0:
        return 1
    return int(min(np.searchsorted(energy / energy[-1], rho - 1e-12) + 1, len(energy)))


def floor_eigenvalues(S: np.ndarray, floor: float) -> np.ndarray:
    """The covariance nearest the maximum-likelihood S subject to ``Sigma >= floor * I``: eigenvalues clipped.

    Maximising ``-log|Sigma| - tr(Sigma^-1 S)`` over ``Sigma >= floor I`` keeps S's eigenvectors and replaces each
    eigenvalue s by max(s, floor) (docs/derivations.md, "Covariance floor"); S is returned unchanged (the same
    array) when its eigenvalues are all at least ``floor``.

    Parameters
    ----------
    S : (n, n) array
        Symmetric estimate.
    floor : float
        The smallest eigenvalue allowed; 0: no floor (S returned as it is).

    Returns
    -------
    (n, n) array
    """
    if not floor > 0:
        return S
    lam, V = np.linalg.eigh(S)
    if lam[0] >= floor:
        return S
    C = (V * np.maximum(lam, floor)) @ V.T
    return 0.5 * (C + C.T)


def _chol_inv_logdet(P: np.ndarray) -> tuple[np.ndarray, float]:
    """Inverse and log-determinant of an SPD matrix through its Cholesky factor."""
    c = linalg.cho_factor(P, lower=True)
    inv = linalg.cho_solve(c, np.eye(len(P)))
    return 0.5 * (inv + inv.T), 2.0 * float(np.sum(np.log(np.diag(c[0]))))


class _Groups:
    """Demos grouped by length: demos of one length share G = Phi^T Phi."""

    def __init__(self, stats: dict[str, np.ndarray]) -> None:
        n = stats["n_steps"]
        self.lengths = np.unique(n)
        self.index = [np.flatnonzero(n == length) for length in self.lengths]
        self.G = [stats["G"][idx[0]] for idx in self.index]


class DRProMP:
    """DR-ProMP: PCA initialisation (eq. 30) refined by the weighted EM of the Appendix.

    Parameters
    ----------
    basis : BasisSettings
        The N_f Gaussians per DoF.
    n_latent : int, optional
        M_f; if None it is chosen by ``rho`` (eq. 30). Either way at most the numerical rank of the demos' weights.
    rho : float
        Fraction of the squared singular values kept.
    max_iter, tol : int, float
        EM stops when the objective (the penalised log-likelihood) gains less than ``tol * |objective|``.
    reg_covar : float
        Strength of the prior on Sigma_y: its ridge is ``reg_covar`` times the mean diagonal of the initial (PCA)
        estimate of Sigma_y, fixed for the whole fit; 0: no prior (maximum likelihood under the floor).
    ridge : float
        Ridge factor of the per-demo least-squares weights of the PCA.

    Attributes
    ----------
    omega_ : ndarray, shape (d N_f, M_f)
        Omega, orthonormal after the PCA, refined by the EM.
    mu_nu_ : ndarray, shape (M_f,)
    sigma_nu_ : ndarray, shape (M_f, M_f)
    sigma_y_ : ndarray, shape (d, d)
    singular_values_ : ndarray, shape (min(N_d, d N_f),)
    explained_variance_ : float
        Fraction of the squared singular values kept.
    n_latent_, n_dofs_, n_iter_ : int
    log_likelihood_ : list of float
        One per EM iteration: the weighted marginal LL of the parameters entering it.
    objective_ : list of float
        One per EM iteration: ``log_likelihood_`` plus the log prior, the quantity EM never decreases.
    n_fallbacks_ : int
        How many full M-steps (the last one, checked, included) lowered the objective and were replaced by the
        one that keeps Omega: 0 on a non-degenerate set stopped before rounding (a non-zero count there means a
        wrong full step, which the monotone ``objective_`` would hide).
    ridge_y_ : float or None
        The ridge the prior adds to the maximum-likelihood Sigma_y in every M-step (None: unknown, a model file
        that did not record it).
    latents_ : ndarray, shape (N_d, M_f)
        The demonstrations' nu_j by eq. (31).
    floor_y_, floor_nu_ : float
        The smallest eigenvalues Sigma_y and Sigma_nu may take (FLOOR times the data's mean square).
    """

    #: the covariance floors and the prior's ridge (set by :meth:`fit` from the data; 0 for parameters set by
    #: hand: no floor, no prior)
    floor_y_ = 0.0
    floor_nu_ = 0.0
    ridge_y_ = 0.0

    def __init__(self, basis: BasisSettings, n_latent: int | None = None, rho: float = 0.98,
                 max_iter: int = 100, tol: float = 1e-7, reg_covar: float = 1e-9, ridge: float = 1e-8) -> None:
        self.basis = basis
        self.n_latent = n_latent
        self.rho = float(rho)
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.reg_covar = float(reg_covar)
        self.ridge = float(ridge)

    # ------------------------------------------------------------------ fitting
    def fit(self, trajectories: list[np.ndarray], sample_weight: np.ndarray | None = None,
            stats: dict[str, np.ndarray] | None = None) -> "DRProMP":
        """trajectories: list of (N_j, d) arrays; sample_weight: (N_d,) the d_j of the weighted EM.

        Parameters
        ----------
        trajectories : list of (N_j, d) arrays
            The demonstrations.
        sample_weight : (N_d,) array, optional
            The d_j (default all one).
        stats : dict, optional
            Their :func:`~drgmm_core.model.promp.segment_statistics`, if already computed.

        Returns
        -------
        DRProMP
            self, fitted.
        """
        stats = segment_statistics(self.basis, trajectories) if stats is None else stats
        n_demos = len(stats["n_steps"])
        self.n_dofs_ = stats["PhiTY"].shape[-1]
        d_j = np.ones(n_demos) if sample_weight is None else np.asarray(sample_weight, float)
        if d_j.shape != (n_demos,) or np.any(~np.isfinite(d_j)) or np.any(d_j < 0) or d_j.sum() <= 0:
            raise DrgmmInputError("sample_weight must be finite, non-negative, not all zero, one per demo")
        self._set_floors(stats, d_j)
        self._init_pca(stats, d_j)
        groups = _Groups(stats)
        self.log_likelihood_, self.objective_ = [], []
        self.n_fallbacks_ = 0
        last = None  # the parameters entering the last M-step and their posterior
        for it in range(self.max_iter + 1):
            post = self._e_step(stats, groups)
            obj = self._objective(post, stats, d_j)
            if last is not None and obj < self.objective_[-1]:  # instead, the M-step that keeps Omega
                post = self._fall_back(stats, groups, d_j, *last)
                self.n_fallbacks_ += 1
                obj = self._objective(post, stats, d_j)
            if it == self.max_iter:  # the last M-step checked, not recorded
                break
            self.log_likelihood_.append(float(d_j @ post["loglik"]))
            self.objective_.append(obj)
            if len(self.objective_) > 1 and obj - self.objective_[-2] < self.tol * abs(obj):
                break
            last = (self._parameters(), post)
            self._m_step(stats, groups, post, d_j)
        self.n_iter_ = len(self.log_likelihood_)
        self.latents_ = self.latents_from_stats(stats)
        return self

    def _objective(self, post: dict[str, object], stats: dict[str, np.ndarray], d_j: np.ndarray) -> float:
        """The penalised log-likelihood of the parameters ``post`` was computed from (docs/derivations.md)."""
        log_prior = -0.5 * (d_j @ stats["n_steps"]) * self.ridge_y_ * post["tr_inv_y"]
        return float(d_j @ post["loglik"]) + log_prior

    def _parameters(self) -> tuple[np.ndarray, ...]:
        return self.omega_, self.mu_nu_, self.sigma_nu_, self.sigma_y_

    def _fall_back(self, stats: dict[str, np.ndarray], groups: _Groups, d_j: np.ndarray,
                   params: tuple[np.ndarray, ...], post: dict[str, object]) -> dict[str, object]:
        """Replace a full M-step that lowered the objective by the one that keeps Omega; its new posterior.

        Only Sigma_nu's floor, stated in Omega's orthonormal gauge, can make the full step lower it (on a
        degenerate set); the M-step with Omega held is an exact conditional maximisation, never below.
        """
        self.omega_, self.mu_nu_, self.sigma_nu_, self.sigma_y_ = params
        self._m_step(stats, groups, post, d_j, update_omega=False)
        return self._e_step(stats, groups)

    def _set_floors(self, stats: dict[str, np.ndarray], d_j: np.ndarray) -> None:
        """The floors of Sigma_y and Sigma_nu: FLOOR times the weighted mean square of a sample (of a weight)."""
        per_sample = np.einsum("n,naa->", d_j, stats["YTY"]) / (d_j @ stats["n_steps"]) / self.n_dofs_
        if not per_sample > 0:
            raise DrgmmInputError("every sample of every demonstration is zero: there is no motion to model "
                                  "(check the recorded DoFs)")
        self.floor_y_ = FLOOR * per_sample

    def _init_pca(self, stats: dict[str, np.ndarray], d_j: np.ndarray) -> None:
        """Algorithm 2, step 1: PCA of the demos' LS weight vectors gives M_f and theta_0.

        The SVD is of the (weighted) weight matrix itself, not centred: the model y = Psi^T Omega nu has no
        offset, so the mean weight vector must lie in span(Omega); the first singular direction carries it.
        """
        n_f = self.basis.n_basis
        W = np.linalg.solve(stats["G"] + self.ridge * np.eye(n_f), stats["PhiTY"])
        omegas = matrix_to_omega(W)  # (N_d, d*N_f)
        w = d_j / d_j.sum()
        _, sv, vt = np.linalg.svd(np.sqrt(w)[:, None] * omegas, full_matrices=False)
        self.singular_values_ = sv
        self.floor_nu_ = FLOOR * max(float(np.sum(sv ** 2)) / omegas.shape[1], self.floor_y_)
        m = self.n_latent if self.n_latent is not None else n_latent_for_variance(sv, self.rho)
        m = int(m)
        if not 1 <= m <= omegas.shape[1]:
            raise DrgmmInputError(f"n_latent must be in [1, {omegas.shape[1]}], got {m}")
        # a direction whose mean square sigma_i^2 is below Sigma_nu's floor is one no demonstration varies along
        # beyond it: unidentifiable (its column of Omega fitted to rounding), so M_f stops before it
        rank = max(1, int(np.sum(sv ** 2 > self.floor_nu_)))
        m = min(m, rank)
        self.n_latent_ = m
        self.explained_variance_ = float(np.sum(sv[:m] ** 2) / np.sum(sv ** 2)) if np.sum(sv ** 2) > 0 else 1.0
        self.omega_ = vt[:m].T.copy()
        nu = omegas @ self.omega_
        self.mu_nu_ = w @ nu
        diff = nu - self.mu_nu_
        S_nu = (diff * w[:, None]).T @ diff
        Wm = omega_to_matrix(nu @ self.omega_.T, self.n_dofs_)
        S_y = self._residual_scatter(stats, Wm, d_j) / (d_j @ stats["n_steps"])
        # the prior on Sigma_y: a ridge fixed from its initial estimate (reg_covar times its mean diagonal)
        self.ridge_y_ = self.reg_covar * max(float(np.trace(S_y)) / len(S_y), 0.0)
        self.sigma_nu_ = self._regularise(S_nu, 0.0, self.floor_nu_)
        self.sigma_y_ = self._regularise(S_y, self.ridge_y_, self.floor_y_)

    @staticmethod
    def _regularise(S: np.ndarray, ridge: float, floor: float) -> np.ndarray:
        """The MAP covariance under the floor: symmetrise, add the prior's ``ridge``, hold eigenvalues at ``floor``."""
        S = 0.5 * (S + S.T)
        return floor_eigenvalues(S + ridge * np.eye(len(S)), floor)

    @staticmethod
    def _residual_scatter(stats: dict[str, np.ndarray], Wm: np.ndarray, d_j: np.ndarray) -> np.ndarray:
        """sum_j d_j sum_t (y_t - Phi_t^T W_j)(y_t - Phi_t^T W_j)^T from the statistics; Wm (N_d, N_f, d)."""
        YtPW = np.einsum("nfa,nfb->nab", stats["PhiTY"], Wm)
        WGW = np.swapaxes(Wm, 1, 2) @ (stats["G"] @ Wm)  # W^T G W (matmul: a 3-operand einsum is much slower)
        E = stats["YTY"] - YtPW - np.swapaxes(YtPW, 1, 2) + WGW
        return np.einsum("n,nab->ab", d_j, E)

    def _e_step(self, stats: dict[str, np.ndarray], groups: _Groups) -> dict[str, object]:
        """Posterior N(mu_j, Sigma_j) of every nu_j and the marginal log-likelihood of every demo."""
        d = self.n_dofs_
        om = self.omega_
        Sy_inv, logdet_y = _chol_inv_logdet(self.sigma_y_)
        Snu_inv, logdet_nu = _chol_inv_logdet(self.sigma_nu_)
        n_demos = len(stats["n_steps"])
        m = om.shape[1]
        mu = np.empty((n_demos, m))
        loglik = np.empty(n_demos)
        covs = []
        W_mu = omega_to_matrix(om @ self.mu_nu_, d)  # mean trajectory weights (N_f, d)
        for idx, G in zip(groups.index, groups.G):
            A = np.kron(Sy_inv, G)  # sum_t Psi_t Sigma_y^-1 Psi_t^T, (d N_f)^2
            OA = om.T @ A
            P = Snu_inv + OA @ om  # Woodbury: posterior precision, M_f x M_f
            P_inv, logdet_P = _chol_inv_logdet(P)
            covs.append(P_inv)
            b = matrix_to_omega(stats["PhiTY"][idx] @ Sy_inv)  # H^T R^-1 Y^j, (n, d N_f)
            rhs = Snu_inv @ self.mu_nu_ + b @ om
            mu[idx] = rhs @ P_inv
            # log N(Y^j | H Omega mu_nu, Gamma) with Gamma^-1 and |Gamma| by Woodbury / determinant lemma
            R = stats["PhiTY"][idx] - G @ W_mu  # Phi^T (Y - Phi W_mu), (n, N_f, d)
            YPW = np.swapaxes(stats["PhiTY"][idx], 1, 2) @ W_mu  # Y^T Phi W_mu, (n, d, d); matmul, not einsum
            EtE = stats["YTY"][idx] - YPW - np.swapaxes(YPW, 1, 2) + W_mu.T @ G @ W_mu
            quad = np.einsum("ab,nba->n", Sy_inv, EtE)
            u = matrix_to_omega(R @ Sy_inv) @ om
            quad -= np.sum((u @ P_inv) * u, axis=1)  # u_j^T P^-1 u_j
            n_t = stats["n_steps"][idx]
            loglik[idx] = -0.5 * (n_t * d * LOG2PI + n_t * logdet_y + logdet_nu + logdet_P + quad)
        return {"mu": mu, "covs": covs, "loglik": loglik, "tr_inv_y": float(np.trace(Sy_inv))}

    def _m_step(self, stats: dict[str, np.ndarray], groups: _Groups, post: dict[str, object],
                d_j: np.ndarray, update_omega: bool = True) -> None:
        """The M-step: mu_nu, Omega (unless ``update_omega`` is False), the MAP Sigma_y, then Sigma_nu in Omega's
        orthonormal gauge, each the exact maximiser given the ones before (docs/derivations.md)."""
        d = self.n_dofs_
        n_f = self.basis.n_basis
        mu = post["mu"]
        covs = post["covs"]
        D = d_j.sum()
        w_group = [d_j[idx].sum() for idx in groups.index]
        # eq. (36)
        self.mu_nu_ = d_j @ mu / D
        # corrected eq. (36b): mean of the posteriors about mu_nu (the paper writes mu_omega)
        diff = mu - self.mu_nu_
        S_nu = ((diff * d_j[:, None]).T @ diff + sum(wg * C for wg, C in zip(w_group, covs))) / D
        if update_omega:
            self._update_omega(stats, groups, post, d_j)
        # corrected eq. (39): mean squared residual plus the posterior covariance term, per sample
        Wm = omega_to_matrix(mu @ self.omega_.T, d)
        scatter_y = self._residual_scatter(stats, Wm, d_j)
        for wg, C, G in zip(w_group, covs, groups.G):
            OCO = (self.omega_ @ C @ self.omega_.T).reshape(d, n_f, d, n_f)
            scatter_y += wg * np.einsum("afbg,fg->ab", OCO, G)
        self.sigma_y_ = self._regularise(scatter_y / (d_j @ stats["n_steps"]), self.ridge_y_, self.floor_y_)
        if update_omega:
            S_nu = self._orthonormalise(S_nu)
        self.sigma_nu_ = self._regularise(S_nu, 0.0, self.floor_nu_)

    def _update_omega(self, stats: dict[str, np.ndarray], groups: _Groups, post: dict[str, object],
                      d_j: np.ndarray) -> None:
        """Omega maximising the expected complete-data log-likelihood (it does not involve Sigma_y)."""
        d = self.n_dofs_
        n_f = self.basis.n_basis
        mu = post["mu"]
        covs = post["covs"]
        w_group = [d_j[idx].sum() for idx in groups.index]
        # corrected eq. (37): sum_g G_g Omega_a S_g = sum_j d_j Phi_j^T y_a^j mu_j^T for every DoF a, where
        # S_g = sum_{j in g} d_j (Sigma_j + mu_j mu_j^T). Sigma_y cancels; one small Kronecker solve.
        phity = stats["PhiTY"].reshape(len(mu), -1)  # (N_d, N_f d)
        rhs = (phity.T @ (d_j[:, None] * mu)).reshape(n_f, d, -1).transpose(1, 0, 2)  # (d, N_f, M)
        S = [(d_j[idx, None] * mu[idx]).T @ mu[idx] + wg * C
             for idx, wg, C in zip(groups.index, w_group, covs)]
        m = mu.shape[1]
        if len(groups.G) == 1:
            G = groups.G[0]
            X = np.linalg.solve(G, rhs)  # (d, N_f, M)
            X = np.linalg.solve(S[0], np.swapaxes(X, 1, 2)).swapaxes(1, 2)  # right-multiply by S^-1
        else:
            K = sum(np.kron(Sg, Gg) for Sg, Gg in zip(S, groups.G))  # column-major vec(G X S)
            B = rhs.transpose(2, 1, 0).reshape(m * n_f, d)
            X = linalg.solve(K, B, assume_a="pos").reshape(m, n_f, d).transpose(2, 1, 0)
        self.omega_ = X.reshape(d * n_f, m)  # DoF-major rows

    def _orthonormalise(self, S_nu: np.ndarray) -> np.ndarray:
        """Re-parametrise so that Omega has orthonormal columns: Omega = Q R, Omega <- Q, nu <- R nu; returns the
        latent scatter ``S_nu`` in the new gauge, R S_nu R^T, for the M-step of Sigma_nu there.

        The model only sees Omega nu, so (Omega A^-1, A mu_nu, A Sigma_nu A^T) has the same likelihood for any
        invertible A; left free, EM lets Omega drift towards ill-conditioning (cond ~1e13 when M_f reaches the
        weight dimension). Fixing the gauge after every M-step changes no likelihood, keeps the latent solve of
        eq. (31) well conditioned and puts nu in the units of the ProMP weights.
        """
        Q, R = np.linalg.qr(self.omega_)
        sign = np.where(np.diag(R) < 0, -1.0, 1.0)  # unique factors: positive diagonal of R
        Q, R = Q * sign, R * sign[:, None]
        self.omega_ = Q
        self.mu_nu_ = R @ self.mu_nu_
        # the floor holds in this gauge, where Sigma_nu is the weight-space covariance on span(Omega);
        # an R near singular (latent directions the demos never vary along) would otherwise carry it below the floor
        return R @ S_nu @ R.T

    # --------------------------------------------------------------- using it
    def latents_from_stats(self, stats: dict[str, np.ndarray]) -> np.ndarray:
        """Eq. (31): least-squares nu_j with Y^j = H_j Omega nu_j: (N_d, M_f).

        Parameters
        ----------
        stats : dict
            :func:`~drgmm_core.model.promp.segment_statistics` of the trajectories.

        Returns
        -------
        (N_d, M_f) array
        """
        d = self.n_dofs_
        out = np.empty((len(stats["n_steps"]), self.omega_.shape[1]))
        for idx, G in zip(_Groups(stats).index, _Groups(stats).G):
            A = self.omega_.T @ np.kron(np.eye(d), G) @ self.omega_
            b = matrix_to_omega(stats["PhiTY"][idx]) @ self.omega_
            out[idx] = linalg.solve(A, b.T, assume_a="pos").T
        return out

    def latents(self, trajectories: list[np.ndarray]) -> np.ndarray:
        """Eq. (31) for new trajectories (list of (N_j, d)): (N, M_f).

        Parameters
        ----------
        trajectories : list of (N_j, d) arrays
            The trajectories.

        Returns
        -------
        (N, M_f) array
        """
        return self.latents_from_stats(segment_statistics(self.basis, trajectories))

    def omega_from_latent(self, nu: np.ndarray) -> np.ndarray:
        """omega = Omega nu: (..., d*N_f).

        Parameters
        ----------
        nu : (..., M_f) array
            Latent weights.

        Returns
        -------
        (..., d*N_f) array
        """
        return np.asarray(nu) @ self.omega_.T

    def log_likelihood(self, trajectories: list[np.ndarray], sample_weight: np.ndarray | None = None,
                       penalised: bool = False) -> float:
        """Weighted marginal log-likelihood sum_j d_j log p(Y^j | theta); ``penalised``: plus the log prior on
        Sigma_y, the objective EM maximises (``objective_``).

        Parameters
        ----------
        trajectories : list of (N_j, d) arrays
            The trajectories.
        sample_weight : (N,) array, optional
            The d_j (default all one).
        penalised : bool
            Add the prior's log (docs/derivations.md, "The objective").

        Returns
        -------
        float
        """
        if penalised and self.ridge_y_ is None:
            raise DrgmmInputError("the prior on Sigma_y is unknown (a model file saved without it): "
                                  "only penalised=False is defined")
        stats = segment_statistics(self.basis, trajectories)
        d_j = np.ones(len(trajectories)) if sample_weight is None else np.asarray(sample_weight, float)
        post = self._e_step(stats, _Groups(stats))
        return self._objective(post, stats, d_j) if penalised else float(d_j @ post["loglik"])
