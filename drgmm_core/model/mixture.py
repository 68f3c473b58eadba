"""Gaussian Mixture Models with sample weights (paper Sec. III-A, eqs. 6-13) and their conditioning (eqs. 15-18).

Shapes: K components over D dimensions; ``weights`` (K,) = the mixing weights pi_k, ``means`` (K, D),
``covariances`` (K, D, D). Three kinds of weights are kept apart by name: the mixing weights pi_k (``weights``),
the responsibilities gamma_ik = p(k | x_i) (``responsibilities``; h_k(s) of eq. 18 are the responsibilities of the
context marginal, ``log_h`` of ``condition_batch``) and the sample weights d_i of the weighted EM
(``sample_weight``). ``mahalanobis2`` is the squared Mahalanobis distance everywhere.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg
from scipy.special import logsumexp

from ..errors import DrgmmInputError

LOG2PI = np.log(2.0 * np.pi)


def regularisation_vector(reg: float | np.ndarray, dim: int) -> np.ndarray:
    """``reg_covar`` as the (D,) vector added to the diagonal of a covariance; finite and non-negative.

    Parameters
    ----------
    reg : float or (D,) array
        The ``reg_covar`` setting.
    dim : int
        Dimension D.

    Returns
    -------
    (D,) array
    """
    r = np.broadcast_to(np.asarray(reg, float), (dim,)).copy()
    if np.any(r < 0) or not np.all(np.isfinite(r)):
        raise DrgmmInputError("reg_covar must be finite and non-negative")
    return r


def _logsumexp_rows(a: np.ndarray) -> np.ndarray:
    """log sum_k exp(a_ik) of every row, keepdims; plain numpy (scipy's logsumexp has a per-call overhead that
    dominates a cached GMR call: docs/core_figures.md). A row of only -inf gives -inf, as scipy does."""
    if len(a) <= 16:  # few rows: one ufunc reduction has the least overhead
        return np.logaddexp.reduce(a, axis=1, keepdims=True)
    m = a.max(axis=1, keepdims=True)  # many rows: shift by the max, 3x cheaper per element than logaddexp
    finite = np.isfinite(m)
    if finite.all():  # the usual case: every sum is >= 1
        return m + np.log(np.exp(a - m).sum(axis=1, keepdims=True))
    m = np.where(finite, m, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return m + np.log(np.exp(a - m).sum(axis=1, keepdims=True))


def cholesky_batch(covs: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors of (K, D, D) SPD matrices, with a clear error if one is not SPD.

    Parameters
    ----------
    covs : (K, D, D) array
        Symmetric positive definite matrices.

    Returns
    -------
    (K, D, D) array
        Lower-triangular factors L_k with L_k L_k^T = covs[k].
    """
    try:
        return np.linalg.cholesky(covs)
    except np.linalg.LinAlgError as exc:
        raise DrgmmInputError("a covariance matrix is not positive definite; raise reg_covar") from exc


def _whiten(X: np.ndarray, means: np.ndarray, chols: np.ndarray) -> np.ndarray:
    """L_k^-1 (x_i - mu_k) by triangular solves: X (N, D) -> (K, N, D)."""
    out = np.empty((len(means),) + X.shape)
    for k in range(len(means)):
        out[k] = linalg.solve_triangular(chols[k], (X - means[k]).T, lower=True, check_finite=False).T
    return out


def gaussian_log_pdf(X: np.ndarray, means: np.ndarray, chols: np.ndarray) -> np.ndarray:
    """log N(x_i | mu_k, L_k L_k^T) for every sample and component: X (N, D) -> (N, K).

    Parameters
    ----------
    X : (N, D) array
        Samples.
    means : (K, D) array
        Component means.
    chols : (K, D, D) array
        Lower Cholesky factors of the covariances.

    Returns
    -------
    (N, K) array
    """
    m2 = mahalanobis2(X, means, chols).T
    logdet = 2.0 * np.sum(np.log(np.diagonal(chols, axis1=1, axis2=2)), axis=1)
    return (-0.5 * (X.shape[1] * LOG2PI + logdet[:, None] + m2)).T


def mahalanobis2(X: np.ndarray, means: np.ndarray, chols: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distance of every sample to every component: (N, K).

    Parameters
    ----------
    X : (N, D) array
        Samples.
    means : (K, D) array
        Component means.
    chols : (K, D, D) array
        Lower Cholesky factors of the covariances.

    Returns
    -------
    (N, K) array
    """
    sol = _whiten(X, means, chols)
    return np.einsum("knd,knd->kn", sol, sol).T


def safe_cholesky(covs: np.ndarray) -> np.ndarray:
    """Cholesky factors of (K, D, D) matrices that are SPD up to round-off (jitter added only if needed).

    Parameters
    ----------
    covs : (K, D, D) array
        Matrices that are SPD up to round-off.

    Returns
    -------
    (K, D, D) array
        Lower-triangular factors.
    """
    try:
        return np.linalg.cholesky(covs)
    except np.linalg.LinAlgError:
        scale = np.maximum(np.trace(covs, axis1=1, axis2=2) / covs.shape[1], 1e-300)
        return np.linalg.cholesky(covs + 1e-10 * scale[:, None, None] * np.eye(covs.shape[1])[None])


def weighted_statistics(X: np.ndarray, resp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zeroth, first and centred second moments of the data under (already weighted) responsibilities.

    resp (N, K), e.g. d_j * gamma_jk (eq. 19). Returns N_k (K,), mu_k (K, D), S_k (K, D, D) with
    S_k = sum_j resp_jk (x_j - mu_k)(x_j - mu_k)^T / N_k (eqs. 9, 10, 12; 20, 21, 23).

    Parameters
    ----------
    X : (N, D) array
        Samples.
    resp : (N, K) array
        Weighted responsibilities.

    Returns
    -------
    nk : (K,) array
    means : (K, D) array
    covs : (K, D, D) array
    """
    nk = resp.sum(axis=0)
    safe = np.where(nk > 0, nk, 1.0)
    means = (resp.T @ X) / safe[:, None]
    diff = X[None, :, :] - means[:, None, :]
    covs = np.einsum("nk,kni,knj->kij", resp, diff, diff) / safe[:, None, None]
    return nk, means, covs


class GMM:
    """A Gaussian mixture: a fitted model or one given by its parameters.

    ``GMM(weights, means, covariances)`` builds a model; ``GMM(n_components=K).fit(X)`` learns one by EM.

    Parameters
    ----------
    weights : ndarray, shape (K,), optional
        Mixing weights pi_k, non-negative, not all zero; divided by their sum unless ``normalize=False``.
    means : ndarray, shape (K, D), optional
    covariances : ndarray, shape (K, D, D), optional
        Symmetric positive definite (symmetrised as 0.5 (C + C^T)).
    n_components : int, optional
        K for ``fit`` with the k-means++ initialisation.
    reg_covar : float or ndarray, shape (D,)
        Added to the diagonal of every covariance after each M-step.
    max_iter, tol : int, float
        EM stops when the weighted mean log-likelihood gains less than ``tol``, or after ``max_iter`` M-steps.
    random_state : int, optional
        Seed of the k-means++ initialisation.
    normalize : bool
        False: take ``weights`` exactly as given (they must already sum to 1 within 1e-9), e.g. when reading a
        model file, so that a save -> load round trip is bit-exact (``w / w.sum()`` is not idempotent).

    Attributes
    ----------
    weights : ndarray, shape (K,)
        pi_k, summing to 1.
    means : ndarray, shape (K, D)
    covariances : ndarray, shape (K, D, D)
    n_components : int
    chols : ndarray, shape (K, D, D)
        Lower Cholesky factors of ``covariances``.
    log_likelihood_ : list of float
        After ``fit``: the weighted log-likelihood before each M-step and at the end.
    n_iter_ : int
    converged_ : bool
    """

    def __init__(self, weights: np.ndarray | None = None, means: np.ndarray | None = None,
                 covariances: np.ndarray | None = None, *, n_components: int | None = None,
                 reg_covar: float | np.ndarray = 1e-6, max_iter: int = 200, tol: float = 1e-8,
                 random_state: int | None = 0, normalize: bool = True) -> None:
        self.reg_covar = reg_covar
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.random_state = random_state
        self.n_components = n_components
        self._chols: np.ndarray | None = None
        self._cond_cache: dict[tuple[int, ...], dict[str, np.ndarray]] = {}
        if means is not None:
            self.set_parameters(weights, means, covariances, normalize=normalize)
        elif weights is not None or covariances is not None:
            raise DrgmmInputError("GMM needs weights, means and covariances together")

    # ----------------------------------------------------------- parameters
    def set_parameters(self, weights: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                       normalize: bool = True) -> None:
        """Replace the parameters (shapes as in the class docstring); ``normalize=False`` keeps ``weights``
        bit-exact and requires them to sum to 1 within 1e-9. Invalidates the cached factors.

        Parameters
        ----------
        weights : (K,) array
            Mixture weights pi_k.
        means : (K, D) array
            Component means mu_k.
        covariances : (K, D, D) array
            Component covariances Sigma_k.
        normalize : bool
            Scale ``weights`` to sum to one.
        """
        means = np.atleast_2d(np.asarray(means, float))
        k, dim = means.shape
        weights = np.asarray(weights, float).reshape(-1)
        covariances = np.asarray(covariances, float).reshape(k, dim, dim)
        if weights.shape != (k,):
            raise DrgmmInputError(f"weights must have shape ({k},), got {weights.shape}")
        for name, arr in (("weights", weights), ("means", means), ("covariances", covariances)):
            if not np.all(np.isfinite(arr)):
                raise DrgmmInputError(f"GMM {name} contain NaN or infinite values")
        if np.any(weights < 0) or weights.sum() <= 0:
            raise DrgmmInputError("GMM weights must be non-negative and not all zero")
        if not normalize and abs(weights.sum() - 1.0) > 1e-9:
            raise DrgmmInputError(f"GMM weights must sum to 1 (they sum to {weights.sum()!r})")
        self.weights = weights / weights.sum() if normalize else weights.copy()
        self.means = means
        self.covariances = 0.5 * (covariances + np.swapaxes(covariances, 1, 2))
        self.n_components = k
        self._chols = cholesky_batch(self.covariances)
        self._cond_cache = {}

    @property
    def n_dims(self) -> int:
        """Dimension D of the samples."""
        return self.means.shape[1]

    @property
    def chols(self) -> np.ndarray:
        """Lower Cholesky factors of the covariances, (K, D, D), computed once per parameter set."""
        if self._chols is None:
            self._chols = cholesky_batch(self.covariances)
        return self._chols

    # ----------------------------------------------------------- densities
    def _check_X(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, float))
        if X.shape[1] != self.n_dims:
            raise DrgmmInputError(f"expected {self.n_dims} dimensions, got {X.shape[1]}")
        if not np.all(np.isfinite(X)):
            raise DrgmmInputError("input contains NaN or infinite values")
        return X

    def log_joint(self, X: np.ndarray) -> np.ndarray:
        """log pi_k + log N(x_i | mu_k, Sigma_k): (N, K).

        Parameters
        ----------
        X : (N, D) array
            Samples.

        Returns
        -------
        (N, K) array
        """
        X = self._check_X(X)
        with np.errstate(divide="ignore"):
            return np.log(self.weights)[None, :] + gaussian_log_pdf(X, self.means, self.chols)

    def score_samples(self, X: np.ndarray) -> np.ndarray:
        """log p(x_i), eq. (6): (N,).

        Parameters
        ----------
        X : (N, D) array
            Samples.

        Returns
        -------
        (N,) array
        """
        return logsumexp(self.log_joint(X), axis=1)

    def responsibilities(self, X: np.ndarray) -> np.ndarray:
        """gamma(z_ik), eq. (8), by log-sum-exp: (N, K).

        Parameters
        ----------
        X : (N, D) array
            Samples.

        Returns
        -------
        (N, K) array
            Rows sum to one.
        """
        lj = self.log_joint(X)
        return np.exp(lj - logsumexp(lj, axis=1, keepdims=True))

    def log_likelihood(self, X: np.ndarray, sample_weight: np.ndarray | None = None) -> float:
        """Eq. (13), weighted: sum_i d_i log p(x_i).

        Parameters
        ----------
        X : (N, D) array
            Samples.
        sample_weight : (N,) array, optional
            The weights d_i (default all one).

        Returns
        -------
        float
        """
        ll = self.score_samples(X)
        return float(ll.sum() if sample_weight is None else np.asarray(sample_weight, float) @ ll)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Most probable component of each sample (argmax of :meth:`log_joint`).

        Parameters
        ----------
        X : (N, D) array
            Samples.

        Returns
        -------
        (N,) int array
        """
        return np.argmax(self.log_joint(X), axis=1)

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """n samples and their component labels: (n, D), (n,).

        Parameters
        ----------
        n : int
            Number of samples.
        rng : Generator, int or None
            Random source or seed.

        Returns
        -------
        X : (n, D) array
        labels : (n,) int array
        """
        rng = np.random.default_rng(rng)
        labels = rng.choice(self.n_components, size=n, p=self.weights)
        z = rng.standard_normal((n, self.n_dims))
        X = self.means[labels] + np.einsum("nij,nj->ni", self.chols[labels], z)
        return X, labels

    # ----------------------------------------------------------------- EM
    def _m_step(self, X: np.ndarray, resp: np.ndarray, reg: np.ndarray) -> None:
        nk, means, covs = weighted_statistics(X, resp)
        empty = nk <= 1e-12 * max(nk.sum(), 1e-300)
        if np.any(empty):  # an empty component keeps its old parameters with zero weight
            means[empty] = self.means[empty]
            covs[empty] = self.covariances[empty] - np.diag(reg)[None]
        covs = covs + np.diag(reg)[None]
        self.set_parameters(np.maximum(nk, 0.0), means, covs)

    def init_from_labels(self, X: np.ndarray, labels: np.ndarray, sample_weight: np.ndarray | None = None
                         ) -> "GMM":
        """Initial parameters from a hard partition (labels 0..K-1).

        Parameters
        ----------
        X : (N, D) array
            Samples.
        labels : (N,) int array
            Cluster of each sample, 0..K-1, none empty.
        sample_weight : (N,) array, optional
            Sample weights (default all one).

        Returns
        -------
        GMM
            self.
        """
        X = np.atleast_2d(np.asarray(X, float))
        labels = np.asarray(labels, int)
        k = int(labels.max()) + 1
        w = np.ones(len(X)) if sample_weight is None else np.asarray(sample_weight, float)
        resp = np.zeros((len(X), k))
        resp[np.arange(len(X)), labels] = w
        nk, means, covs = weighted_statistics(X, resp)
        if np.any(nk <= 0):
            raise DrgmmInputError("every initial cluster needs at least one sample of positive weight")
        reg = regularisation_vector(self.reg_covar, X.shape[1])
        self.set_parameters(nk, means, covs + np.diag(reg)[None])
        return self

    def fit(self, X: np.ndarray, sample_weight: np.ndarray | None = None, init: str | np.ndarray = "kmeans++",
            ) -> "GMM":
        """Weighted EM (eqs. 8-13 with d_i multiplying the responsibilities, eq. 19).

        After fitting: ``log_likelihood_`` (list, weighted LL before each M-step and at the end),
        ``n_iter_``, ``converged_``.

        Parameters
        ----------
        X : (N, D) array
            Samples.
        sample_weight : (N,) array, optional
            The weights d_i (default all one).
        init : {"kmeans++", "given"} or (N,) int array
            ``"kmeans++"`` (seeded), ``"given"`` (start from the current parameters) or the labels of a partition.

        Returns
        -------
        GMM
            self, fitted.
        """
        X = np.atleast_2d(np.asarray(X, float))
        if not np.all(np.isfinite(X)):
            raise DrgmmInputError("training data contain NaN or infinite values")
        n, dim = X.shape
        w = np.ones(n) if sample_weight is None else np.asarray(sample_weight, float).reshape(-1)
        if w.shape != (n,) or np.any(~np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise DrgmmInputError("sample_weight must be finite, non-negative, not all zero, one per sample")
        reg = regularisation_vector(self.reg_covar, dim)
        if isinstance(init, str) and init == "given":
            if getattr(self, "means", None) is None:
                raise DrgmmInputError("init='given' needs initial parameters")
        elif isinstance(init, str) and init == "kmeans++":
            k = self.n_components
            if k is None or not 1 <= k <= n:
                raise DrgmmInputError(f"n_components must be in [1, {n}], got {k}")
            self.init_from_labels(X, kmeans_labels(X, k, w, self.random_state), w)
        else:
            self.init_from_labels(X, np.asarray(init), w)
        self.log_likelihood_ = []
        self.converged_ = False
        wsum = w.sum()
        for _ in range(self.max_iter):
            lj = self.log_joint(X)
            lse = logsumexp(lj, axis=1, keepdims=True)
            self.log_likelihood_.append(float(w @ lse[:, 0]))
            if len(self.log_likelihood_) > 1 and \
                    (self.log_likelihood_[-1] - self.log_likelihood_[-2]) / wsum < self.tol:
                self.converged_ = True
                break
            resp = np.exp(lj - lse) * w[:, None]  # phi_ik = d_i gamma_ik
            self._m_step(X, resp, reg)
        else:
            self.log_likelihood_.append(self.log_likelihood(X, w))
        self.n_iter_ = len(self.log_likelihood_) - 1
        return self

    # ------------------------------------------------------- conditioning
    def _conditioner(self, idx: tuple[int, ...]) -> dict[str, np.ndarray]:
        """Per-component regression matrices for conditioning on dims ``idx`` (cached per index set)."""
        c = self._cond_cache.get(idx)
        if c is not None:
            return c
        i_in = np.asarray(idx, int)
        i_out = np.setdiff1d(np.arange(self.n_dims), i_in)
        S_ss = self.covariances[:, i_in][:, :, i_in]
        S_os = self.covariances[:, i_out][:, :, i_in]
        S_oo = self.covariances[:, i_out][:, :, i_out]
        L = cholesky_batch(S_ss)
        eye = np.eye(len(i_in))
        L_inv = np.stack([linalg.solve_triangular(Lk, eye, lower=True) for Lk in L])  # (K, n_in, n_in)
        T = L_inv @ np.swapaxes(S_os, 1, 2)  # L^-1 S_so, (K, n_in, n_out)
        A = np.swapaxes(np.swapaxes(L_inv, 1, 2) @ T, 1, 2)  # S_os S_ss^-1, eq. (16), (K, n_out, n_in)
        cond_cov = S_oo - np.swapaxes(T, 1, 2) @ T  # eq. (17)
        cond_cov = 0.5 * (cond_cov + np.swapaxes(cond_cov, 1, 2))
        k, n_out, n_in = A.shape
        mu_in, mu_out = self.means[:, i_in], self.means[:, i_out]
        logdet = 2.0 * np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)), axis=1)
        # [L_k^-1; A_k] of all components stacked, so that a batch of contexts is one GEMM (condition_batch)
        W_flat = np.vstack([L_inv.reshape(k * n_in, n_in), A.reshape(k * n_out, n_in)])
        W_offset = np.concatenate([-np.einsum("kij,kj->ki", L_inv, mu_in).reshape(-1),
                                   (mu_out - np.einsum("koi,ki->ko", A, mu_in)).reshape(-1)])
        c = {
            "W_flat": W_flat, "W_offset": W_offset, "W_aug": np.hstack([W_flat, W_offset[:, None]]),
            "log_norm": -0.5 * (len(i_in) * LOG2PI + logdet),  # log-normalisers of the input marginals
            "in": i_in, "out": i_out, "L_inv": L_inv, "A": A, "cond_cov": cond_cov,
            "mu_in": mu_in, "mu_out": mu_out,
            "logdet": logdet,
            "cond_chol": safe_cholesky(cond_cov),
        }
        self._cond_cache[idx] = c
        return c

    def condition_batch(self, indices: np.ndarray, values: np.ndarray) -> dict[str, np.ndarray]:
        """Eqs. (15)-(18) for B contexts at once.

        Parameters
        ----------
        indices : int array, shape (n_in,)
            The conditioning dimensions (distinct).
        values : ndarray, shape (B, n_in)

        Returns
        -------
        dict
            ``log_h`` (B, K): log h_k(s), the log responsibilities of the input marginal (eq. 18, log-sum-exp
            normalised, never NaN); ``mahalanobis2`` (B, K): squared Mahalanobis distances of the values to each
            component's input marginal; ``means`` (B, K, n_out) (eq. 16); ``covariances`` (K, n_out, n_out)
            (eq. 17, independent of the values) and ``chols`` (K, n_out, n_out) their lower Cholesky factors;
            ``out`` (n_out,) the output dimensions; ``log_joint`` (B, K) log pi_k N(s | mu_k^s, Sigma_k^s).
        """
        idx = tuple(map(int, np.atleast_1d(indices).tolist()))
        c = self._cond_cache.get(idx)
        if c is None:  # an index set is validated once, when its conditioner is built
            if len(set(idx)) != len(idx) or min(idx) < 0 or max(idx) >= self.n_dims:
                raise DrgmmInputError(f"condition indices must be distinct and in [0, {self.n_dims})")
            c = self._conditioner(idx)
        V = np.atleast_2d(np.asarray(values, float))
        if V.shape[1] != len(idx):
            raise DrgmmInputError(f"expected {len(idx)} conditioning values, got {V.shape[1]}")
        if not np.isfinite(V).all():
            raise DrgmmInputError("conditioning values contain NaN or infinite values")
        n_b, (k, n_out, n_in) = len(V), c["A"].shape
        # one GEMM for all components: L_k^-1 (s - mu_k) = L_k^-1 s - L_k^-1 mu_k, and eq. (16)
        # mu_o + A_k (s - mu_s) = A_k s + (mu_o - A_k mu_s)
        if n_b <= 16:
            Z = V @ c["W_flat"].T
            Z += c["W_offset"]
        else:  # the offset as a column of ones in the GEMM: saves a pass over the (B, K (n_in + n_out)) result
            Z = np.hstack([V, np.ones((n_b, 1))]) @ c["W_aug"].T
        sol = Z[:, :k * n_in].reshape(n_b, k, n_in)  # (B, K, n_in)
        means = Z[:, k * n_in:].reshape(n_b, k, n_out)  # (B, K, n_out)
        m2 = np.einsum("bki,bki->bk", sol, sol)
        with np.errstate(divide="ignore"):
            log_joint = np.log(self.weights) + c["log_norm"] - 0.5 * m2
        norm = _logsumexp_rows(log_joint)
        with np.errstate(invalid="ignore"):
            log_h = log_joint - norm  # eq. (18)
        lost = ~np.isfinite(norm[:, 0])
        if lost.any():  # far from every component the Mahalanobis distances overflow and every density is 0:
            # the nearest components (all of them if every distance is inf) share h_k(s), never NaN
            m = np.where(np.isnan(m2[lost]), np.inf, m2[lost])
            near = (m == m.min(axis=1, keepdims=True)) & (self.weights > 0)[None]
            log_h[lost] = np.where(near, -np.log(near.sum(axis=1, keepdims=True)), -np.inf)
        return {"log_h": log_h, "mahalanobis2": m2, "means": means, "covariances": c["cond_cov"],
                "chols": c["cond_chol"], "out": c["out"], "log_joint": log_joint}

    def condition(self, indices: np.ndarray, values: np.ndarray) -> "GMM":
        """The conditional mixture p(x_out | x_in = values), every mode kept (eq. 15).

        Parameters
        ----------
        indices : (D_in,) int array
            The conditioning coordinates.
        values : (D_in,) array
            Their values.

        Returns
        -------
        GMM
            The conditional mixture over the other coordinates.
        """
        r = self.condition_batch(indices, np.asarray(values, float).reshape(1, -1))
        out = GMM(reg_covar=self.reg_covar, max_iter=self.max_iter, tol=self.tol, random_state=self.random_state)
        # the conditional parameters come checked and factored from the cached conditioner: no second validation
        # and Cholesky (most of a call's time otherwise)
        out.weights, out.means = np.exp(r["log_h"][0]), r["means"][0]
        out.covariances, out._chols = r["covariances"].view(), r["chols"].view()
        out.covariances.flags.writeable = out._chols.flags.writeable = False  # views of the cache: read only
        out.n_components = len(out.weights)
        return out


def kmeans_labels(X: np.ndarray, k: int, sample_weight: np.ndarray | None = None,
                  random_state: int | None = 0, n_iter: int = 50) -> np.ndarray:
    """Weighted k-means++ seeding followed by Lloyd iterations; returns labels (N,) in 0..k-1, none empty.

    Parameters
    ----------
    X : (N, D) array
        Samples.
    k : int
        Number of clusters.
    sample_weight : (N,) array, optional
        Sample weights (default all one).
    random_state : int or None
        Seed of the seeding.
    n_iter : int
        Maximum number of Lloyd iterations.

    Returns
    -------
    (N,) int array
    """
    rng = np.random.default_rng(random_state)
    n = len(X)
    w = np.ones(n) if sample_weight is None else np.asarray(sample_weight, float)
    first = rng.choice(n, p=w / w.sum())
    centres = [X[first]]
    d2 = np.sum((X - centres[0]) ** 2, axis=1)
    for _ in range(1, k):
        p = w * d2
        nxt = rng.choice(n, p=p / p.sum()) if p.sum() > 0 else rng.choice(n)
        centres.append(X[nxt])
        d2 = np.minimum(d2, np.sum((X - X[nxt]) ** 2, axis=1))
    C = np.array(centres)
    labels = np.full(n, -1)
    for _ in range(n_iter):
        dist = np.sum((X[:, None, :] - C[None]) ** 2, axis=2)
        new = np.argmin(dist, axis=1)
        for j in range(k):  # an empty cluster takes the point farthest from its centre
            if not np.any(new == j):
                far = np.argmax(dist[np.arange(n), new] * w)
                new[far] = j
        if np.array_equal(new, labels):
            break
        labels = new
        for j in range(k):
            m = labels == j
            C[j] = np.average(X[m], axis=0, weights=w[m]) if w[m].sum() > 0 else X[m].mean(axis=0)
    return labels
