"""Probabilistic Movement Primitives (paper Sec. II).

Weight layout: for d DoFs and N_f basis functions per DoF, ``omega`` has length d*N_f and is DoF-major,
``omega = [w_1; ...; w_d]`` with ``w_i`` the N_f weights of DoF i. With Phi (N_t, N_f) the normalised basis
evaluated on the phase grid, a trajectory is ``Y = Phi @ W`` with ``W = omega.reshape(d, N_f).T`` (N_f, d);
this is eq. (1) with Psi_t = I_d (x) Phi_t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from ..errors import DrgmmInputError


@dataclass(frozen=True)
class BasisSettings:
    """Normalised Gaussian basis over the phase z in [0, 1].

    ``n_basis`` centres are spread uniformly over ``[-margin, 1 + margin]``; every kernel has the width
    ``width_factor`` times the centre spacing (standard deviation).

    Attributes
    ----------
    n_basis : int
        Number of basis functions N_f.
    width_factor : float
        Kernel width over centre spacing.
    margin : float
        How far the centres reach beyond [0, 1].
    """

    n_basis: int = 10
    width_factor: float = 1.0
    margin: float = 0.0

    def __post_init__(self) -> None:
        if int(self.n_basis) < 1:
            raise DrgmmInputError(f"n_basis must be >= 1, got {self.n_basis}")
        if not self.width_factor > 0:
            raise DrgmmInputError(f"width_factor must be > 0, got {self.width_factor}")

    @property
    def centres(self) -> np.ndarray:
        """The (n_basis,) kernel centres."""
        return np.linspace(-self.margin, 1.0 + self.margin, self.n_basis)

    @property
    def width(self) -> float:
        """The kernels' standard deviation."""
        span = 1.0 + 2.0 * self.margin
        spacing = span / max(self.n_basis - 1, 1)
        return self.width_factor * spacing

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Phi(z): (len(z), n_basis), rows sum to one."""
        z = np.asarray(z, dtype=float).reshape(-1)
        logb = -0.5 * ((z[:, None] - self.centres[None, :]) / self.width) ** 2
        logb -= logb.max(axis=1, keepdims=True)  # normalised basis: shift-invariant, never 0/0
        b = np.exp(logb)
        return b / b.sum(axis=1, keepdims=True)


def phase(n_steps: int) -> np.ndarray:
    """Phase grid of a trajectory of n_steps samples: z_t = t / (n_steps - 1).

    Parameters
    ----------
    n_steps : int
        Number of samples (>= 2).

    Returns
    -------
    (n_steps,) array
    """
    if n_steps < 2:
        raise DrgmmInputError(f"a trajectory needs at least 2 samples, got {n_steps}")
    return np.linspace(0.0, 1.0, n_steps)


def omega_to_matrix(omega: np.ndarray, n_dofs: int) -> np.ndarray:
    """(..., d*N_f) -> (..., N_f, d).

    Parameters
    ----------
    omega : (..., d*N_f) array
        Stacked weights, DoF-major.
    n_dofs : int
        d.

    Returns
    -------
    (..., N_f, d) array
    """
    omega = np.asarray(omega)
    n_basis = omega.shape[-1] // n_dofs
    return np.swapaxes(omega.reshape(omega.shape[:-1] + (n_dofs, n_basis)), -1, -2)


def observation_matrices(basis: "BasisSettings", n_dofs: int, z: np.ndarray) -> np.ndarray:
    """The ProMP observation matrices Psi_t^T of eq. (4) at the phases z.

    Parameters
    ----------
    basis : BasisSettings
        The N_f normalised Gaussians per DoF.
    n_dofs : int
        d, the number of degrees of freedom.
    z : ndarray, shape (T,)
        Phases.

    Returns
    -------
    H : ndarray, shape (T, d, d N_f)
        y_t = H[t] @ omega for a DoF-major weight vector omega (``matrix_to_omega``): the block-diagonal
        Psi_t^T = I_d (x) Phi_t^T. Read-only. Stored coefficient-major (``H.reshape(T * d, -1).T`` is
        C-contiguous), so that :func:`decode` of N weight vectors is one (N, d N_f) @ (d N_f, T d) product.
    """
    Phi = basis(z)  # (T, N_f)
    d = int(n_dofs)
    T = len(Phi)
    # element [(b, f), (t, a)] = delta_ab Phi_tf, then viewed as (T, d, d N_f)
    flat = np.einsum("ab,tf->bfta", np.eye(d), Phi).reshape(d * basis.n_basis, T * d)
    H = flat.T.reshape(T, d, d * basis.n_basis)
    H.flags.writeable = False
    return H


def decoding_matrix(basis: "BasisSettings", n_dofs: int, n_steps: int) -> np.ndarray:
    """The ProMP observation matrices of eq. (4) on the phase grid ``phase(n_steps)``.

    Parameters
    ----------
    basis : BasisSettings
        The N_f normalised Gaussians per DoF.
    n_dofs : int
        d, the number of degrees of freedom.
    n_steps : int
        T, the number of phase points.

    Returns
    -------
    H : ndarray, shape (T, d, d N_f)
        See :func:`observation_matrices`.
    """
    return observation_matrices(basis, n_dofs, phase(int(n_steps)))


def latent_decoding_matrix(H: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The decoder of the latent weights: y_t = H[t] Omega nu = D[t] @ nu (eq. 4 with omega = Omega nu).

    Parameters
    ----------
    H : ndarray, shape (T, d, d N_f)
        Observation matrices (:func:`decoding_matrix`).
    omega : ndarray, shape (d N_f, M_f)
        The DR basis Omega.

    Returns
    -------
    D : ndarray, shape (T, d, M_f)
        Read-only, stored latent-major like ``H`` (``D.reshape(T * d, M_f).T`` is C-contiguous).
    """
    T, d, n = H.shape
    flat = np.asarray(omega, float).T @ H.reshape(T * d, n).T  # (M_f, T d)
    D = flat.T.reshape(T, d, flat.shape[0])
    D.flags.writeable = False
    return D


def decode(D: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """The one coefficient -> trajectory map: y_t = D[t] @ c for every coefficient vector (eq. 4).

    Parameters
    ----------
    D : ndarray, shape (T, d, M)
        A decoder: :func:`decoding_matrix` (c = the ProMP weights omega) or :func:`latent_decoding_matrix`
        (c = the latent weights nu).
    coefficients : ndarray, shape (..., M)

    Returns
    -------
    Y : ndarray, shape (..., T, d)
    """
    c = np.asarray(coefficients, float)
    T, d, m = D.shape
    if c.shape[-1] != m:
        raise DrgmmInputError(f"the decoder takes {m} coefficients, got {c.shape[-1]}")
    return (c.reshape(-1, m) @ D.reshape(T * d, m).T).reshape(c.shape[:-1] + (T, d))


def matrix_to_omega(w: np.ndarray) -> np.ndarray:
    """(..., N_f, d) -> (..., d*N_f).

    Parameters
    ----------
    w : (..., N_f, d) array
        Weights, one column per DoF.

    Returns
    -------
    (..., d*N_f) array
    """
    w = np.asarray(w)
    return np.swapaxes(w, -1, -2).reshape(w.shape[:-2] + (-1,))


def segment_statistics(basis: BasisSettings, trajectories: list[np.ndarray]) -> dict[str, np.ndarray]:
    """Per-demo sufficient statistics of the linear-Gaussian ProMP model.

    Returns ``G`` (N_d, N_f, N_f) = Phi_j^T Phi_j, ``PhiTY`` (N_d, N_f, d), ``YTY`` (N_d, d, d) and
    ``n_steps`` (N_d,). Every demo is mapped to the phase [0, 1] by its own length.

    Parameters
    ----------
    basis : BasisSettings
        The basis.
    trajectories : list of (N_t_j, d) arrays
        The demonstrations.

    Returns
    -------
    dict of str to array
    """
    n_demos = len(trajectories)
    n_f = basis.n_basis
    d = trajectories[0].shape[1]
    G = np.empty((n_demos, n_f, n_f))
    PhiTY = np.empty((n_demos, n_f, d))
    YTY = np.empty((n_demos, d, d))
    n_steps = np.array([len(y) for y in trajectories])
    for length in np.unique(n_steps):
        idx = np.flatnonzero(n_steps == length)
        Phi = basis(phase(int(length)))
        Ys = np.stack([trajectories[i] for i in idx])  # (n, T, d)
        G[idx] = Phi.T @ Phi
        PhiTY[idx] = np.einsum("tf,ntd->nfd", Phi, Ys)
        YTY[idx] = np.einsum("nta,ntb->nab", Ys, Ys)
    return {"G": G, "PhiTY": PhiTY, "YTY": YTY, "n_steps": n_steps}


class ProMP:
    """A ProMP: basis, least-squares weights of the demos, and the Gaussian weight distribution (eq. 2).

    Parameters
    ----------
    n_basis : int
        N_f, Gaussians per DoF.
    ridge : float
        Ridge factor of the per-demo weight least squares.
    reg_covar : float
        Added to the diagonal of Sigma_omega.
    width_factor, margin : float
        The basis (:class:`BasisSettings`).

    Attributes
    ----------
    basis : BasisSettings
    n_dofs_ : int
        d, after ``fit``.
    weights_ : ndarray, shape (N_d, d N_f)
        The least-squares weight vector omega_j of every demonstration (DoF-major).
    mean_ : ndarray, shape (d N_f,)
        mu_omega, the (sample-weighted) mean of ``weights_``.
    cov_ : ndarray, shape (d N_f, d N_f)
        Sigma_omega, their (sample-weighted) covariance plus ``reg_covar`` I.
    """

    def __init__(self, n_basis: int = 10, ridge: float = 1e-8, reg_covar: float = 1e-8,
                 width_factor: float = 1.0, margin: float = 0.0) -> None:
        self.basis = BasisSettings(int(n_basis), float(width_factor), float(margin))
        self.ridge = float(ridge)
        self.reg_covar = float(reg_covar)

    @property
    def n_basis(self) -> int:
        """Number of basis functions N_f."""
        return self.basis.n_basis

    def weights_from_stats(self, G: np.ndarray, PhiTY: np.ndarray) -> np.ndarray:
        """Ridge LS weights of every demo in one batched solve: (N_d, d*N_f).

        Parameters
        ----------
        G : (N_d, N_f, N_f) array
            Phi_j^T Phi_j of each demonstration.
        PhiTY : (N_d, N_f, d) array
            Phi_j^T Y_j of each demonstration.

        Returns
        -------
        (N_d, d*N_f) array
        """
        n_f = G.shape[-1]
        A = G + self.ridge * np.eye(n_f)
        W = np.linalg.solve(A, PhiTY)  # batched over demos, all DoFs at once
        return matrix_to_omega(W)

    def fit(self, trajectories: list[np.ndarray], sample_weight: np.ndarray | None = None) -> "ProMP":
        """Fit the weights of each demo (list of (N_t_j, d) arrays) and their (weighted) Gaussian.

        Parameters
        ----------
        trajectories : list of (N_t_j, d) arrays
            The demonstrations.
        sample_weight : (N_d,) array, optional
            Weights of the Gaussian (default all one).

        Returns
        -------
        ProMP
            self, fitted.
        """
        stats = segment_statistics(self.basis, trajectories)
        self.n_dofs_ = trajectories[0].shape[1]
        self.weights_ = self.weights_from_stats(stats["G"], stats["PhiTY"])
        w = np.ones(len(trajectories)) if sample_weight is None else np.asarray(sample_weight, float)
        w = w / w.sum()
        self.mean_ = w @ self.weights_
        diff = self.weights_ - self.mean_
        self.cov_ = (diff * w[:, None]).T @ diff + self.reg_covar * np.eye(diff.shape[1])
        return self

    def design(self, z: np.ndarray, n_dofs: int | None = None) -> np.ndarray:
        """Stacked Psi^T for the phases z: (len(z)*d, d*N_f), rows ordered (t, dof).

        Parameters
        ----------
        z : (T,) array
            Phases.
        n_dofs : int, optional
            d (default the fitted one).

        Returns
        -------
        (T*d, d*N_f) array
        """
        d = self.n_dofs_ if n_dofs is None else n_dofs
        z = np.asarray(z, float).reshape(-1)
        return observation_matrices(self.basis, d, z).reshape(len(z) * d, d * self.n_basis)

    def trajectory(self, omega: np.ndarray, n_steps: int = 100) -> np.ndarray:
        """y_t = Psi_t^T omega on the phase grid ``phase(n_steps)``.

        Parameters
        ----------
        omega : ndarray, shape (..., d N_f)
        n_steps : int

        Returns
        -------
        ndarray, shape (..., n_steps, d)
        """
        return decode(decoding_matrix(self.basis, self.n_dofs_, n_steps), omega)

    def trajectory_distribution(self, n_steps: int = 100, sigma_y: np.ndarray | None = None,
                                mean: np.ndarray | None = None, cov: np.ndarray | None = None
                                ) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (3): mean (n_steps, d) and covariance (n_steps, d, d) of y_t = Psi_t^T omega + eps_y.

        Parameters
        ----------
        n_steps : int
            Samples T of the phase grid.
        sigma_y : (d, d) array, optional
            Observation noise added to every step.
        mean, cov : array, optional
            A weight distribution other than the fitted one.

        Returns
        -------
        mean : (T, d) array
        covs : (T, d, d) array
        """
        mean = self.mean_ if mean is None else mean
        cov = self.cov_ if cov is None else cov
        d = self.n_dofs_
        Phi = self.basis(phase(n_steps))
        mu = decode(decoding_matrix(self.basis, d, n_steps), mean)
        C = cov.reshape(d, self.n_basis, d, self.n_basis)
        covs = np.einsum("ti,aibj,tj->tab", Phi, C, Phi)
        if sigma_y is not None:
            covs = covs + sigma_y
        return mu, covs

    def condition(self, z: np.ndarray, y: np.ndarray, sigma_obs: float | np.ndarray = 1e-8,
                  dofs: np.ndarray | None = None, mean: np.ndarray | None = None,
                  cov: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Condition the weight distribution on via-points (standard ProMP operation).

        Parameters
        ----------
        z : (n,) array
            Phases of the via-points.
        y : (n, k) array
            Desired values of the DoFs ``dofs``.
        sigma_obs : float or (n*k, n*k) array
            Observation covariance.
        dofs : (k,) int array, optional
            The DoFs observed (default all d).
        mean, cov : array, optional
            A weight distribution other than the fitted one.

        Returns
        -------
        mean : (d*N_f,) array
        cov : (d*N_f, d*N_f) array
            The conditioned distribution of omega.
        """
        mean = self.mean_ if mean is None else mean
        cov = self.cov_ if cov is None else cov
        z = np.atleast_1d(np.asarray(z, float))
        d = self.n_dofs_
        dofs = np.arange(d) if dofs is None else np.asarray(dofs, int)
        y = np.asarray(y, float).reshape(len(z), len(dofs))
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(z))):
            raise DrgmmInputError("via-point contains NaN or infinite values")
        H = self.design(z, d).reshape(len(z), d, -1)[:, dofs, :].reshape(len(z) * len(dofs), -1)
        S = np.atleast_2d(sigma_obs) * (np.eye(H.shape[0]) if np.ndim(sigma_obs) == 0 else 1.0)
        S = S + H @ cov @ H.T
        cf = linalg.cho_factor(S)
        K = linalg.cho_solve(cf, H @ cov).T  # Sigma H^T S^-1
        new_mean = mean + K @ (y.reshape(-1) - H @ mean)
        new_cov = cov - K @ H @ cov
        return new_mean, 0.5 * (new_cov + new_cov.T)
