"""Peg insertion in a movable hole (paper Sec. V-C), planar: the task and its demonstrations; its reward is
:mod:`.reward`. The learning experiment (Algorithm 1 against three baselines) is :mod:`drgmm_core.experiments.peg`.

Task
----
A planar 2-DoF ProMP (x, y), N_f = 10 Gaussians per DoF, trajectories of ``n_steps`` = 100 samples on the phase
z in [0, 1]. Context s = [s1; s2]: s1 is the angle of the goal point g(s1) = R [cos s1, sin s1] on the upper
semicircle of radius R = 1, s2 the desired arrival orientation of the peg into the hole at g (the hole axis is the
unit vector u(s2) = [cos s2, sin s2]). The context distribution is the paper's GMM: four equally weighted
components with means mu_s1 = [pi/6, 2pi/5, 13pi/20, 11pi/14], mu_s2 = mu_s1 + eps (eps ~ N(0, 0.1) per
component, drawn once per task seed) and covariances Sigma_s = 0.05 I.

Demonstrations (``make_demos``), ``n_per_component`` = 20 per context component, 80 in all: the context is drawn
from its component; the trajectory goes from the origin through a via-point, the mid-point of origin -> goal plus an
offset ``via_offsets[k]`` (+ N(0, 0.03^2)) along the left normal n(s1) = [-sin s1, cos s1] of that line, to a
perturbed end point g(s1) + N(0, 0.05^2 I); it is the quadratic in z through (0, 0), (0.5, via), (1, end), plus a
smooth jitter Phi N(0, 0.01^2 I) of the 20 ProMP weights (demonstrator variability outside that 4-D family, so that
the full weight space is not degenerate for the no-DR baselines) and N(0, 0.003^2) observation noise per sample. The
offsets alternate in sign, (-0.25, +0.25, -0.25, +0.25): neighbouring actions bulge to opposite sides, so the four
actions differ in shape as well as in goal region. The demonstrations are deliberately imperfect: their ProMP
reconstructions miss the goal and arrive off the hole axis (docs/core_figures.md gives by how much).

Variance outside the demonstrated family. The quadratic family (a via and an end point, 2-D each) spans a
``FAMILY_DIM`` = 4-D subspace of the 20 ProMP weights; the default jitter leaves a small fraction of the weights'
centred variance outside their dominant 4-D principal subspace (``variance_outside``; docs/core_figures.md). Noisy kinesthetic data have far more:
``with_outside_variance(task, fraction)`` returns the task whose jitter std gives about that fraction (the
DR study of :mod:`drgmm_core.experiments.peg`; the fraction reached is measured on the demonstrations drawn).

Reward (:mod:`.reward` ``peg_rewards``; all terms >= 0, reward = minus their weighted sum, larger is better, 0 is ideal):

    r = -( W_GOAL * ||y(1) - g(s1)||                   goal error (R = 1 units)
         + W_ANGLE * angle(v_end, u(s2))                arrival-angle error in rad, in [0, pi]
         + W_ACC * mean_t ||y''(z_t)||^2 )              acceleration (second differences / dz^2, phase units)

with W_GOAL = 10, W_ANGLE = 1, W_ACC = 0.01, and v_end = y(1) - y(1 - 0.05) the mean velocity over the last 5 % of
the phase (the last 5 samples), the peg's arrival direction. With these weights a 0.1 end-point error costs as
much as a 1 rad (57 deg) arrival error; a straight constant-speed path (y'' = 0) pays nothing for acceleration, a
demonstration little (docs/core_figures.md): the term only keeps the paths smooth.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ...errors import DrgmmInputError
from ...model.demos import DemoSet
from ...model.mixture import GMM
from ...model.promp import BasisSettings, decoding_matrix, phase

W_GOAL = 10.0
W_ANGLE = 1.0
W_ACC = 0.01
ARRIVAL_WINDOW = 0.05  # fraction of the phase over which the arrival velocity is averaged
N_DOFS = 2  # x, y
FAMILY_DIM = 4  # dimension of the demonstrated family in weight space: via point (2) + end point (2)
MU_S1 = (np.pi / 6, 2 * np.pi / 5, 13 * np.pi / 20, 11 * np.pi / 14)


@dataclass(frozen=True)
class PegTask:
    """The peg-insertion task (module docstring); ``make_task(seed)`` draws the eps of mu_s2.

    A value object: its fields never change, and the two derived quantities (the context mixture and the weight
    decoder) are computed once per task on first use (``functools.cached_property``; they are not fields, so they
    take no part in equality, hashing or ``repr``).

    Attributes
    ----------
    mu_s2 : tuple of float
        Mean arrival orientation of each context component.
    mu_s1 : tuple of float
        Mean goal angle of each context component.
    context_var : float
        Variance of each context component.
    radius : float
        R of the goal semicircle.
    n_steps : int
        Samples per trajectory.
    n_basis : int
        N_f per DoF.
    via_offsets : tuple of float
        Via-point offset of each component's demonstrations.
    via_offset_std, end_std, obs_noise, weight_jitter : float
        The demonstrations' noise (module docstring).
    w_goal, w_angle, w_acc : float
        The reward's weights.
    arrival_window : float
        Phase span of the arrival direction v_end.
    """

    mu_s2: tuple[float, ...]
    mu_s1: tuple[float, ...] = MU_S1
    context_var: float = 0.05
    radius: float = 1.0
    n_steps: int = 100
    n_basis: int = 10
    via_offsets: tuple[float, ...] = (-0.25, 0.25, -0.25, 0.25)
    via_offset_std: float = 0.03
    end_std: float = 0.05
    obs_noise: float = 0.003
    weight_jitter: float = 0.01
    w_goal: float = W_GOAL
    w_angle: float = W_ANGLE
    w_acc: float = W_ACC
    arrival_window: float = ARRIVAL_WINDOW

    @property
    def n_components(self) -> int:
        """Components of the context distribution (4)."""
        return len(self.mu_s1)

    @property
    def context_means(self) -> np.ndarray:
        """(K, 2): [mu_s1, mu_s2] of every context component."""
        return np.column_stack([self.mu_s1, self.mu_s2])

    def context_gmm(self) -> GMM:
        """A new GMM of the context distribution (equal weights, covariances ``context_var`` I).

        Returns
        -------
        GMM
        """
        k = self.n_components
        return GMM(np.full(k, 1.0 / k), self.context_means, np.tile(self.context_var * np.eye(2), (k, 1, 1)))

    @cached_property
    def _context_mixture(self) -> GMM:
        return self.context_gmm()

    def sample_contexts(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """n contexts from the context GMM and their components.

        Parameters
        ----------
        n : int
            Number of contexts.
        rng : Generator
            Random source.

        Returns
        -------
        S : ndarray, shape (n, 2)
        components : int ndarray, shape (n,)
        """
        return self._context_mixture.sample(int(n), rng)

    def goal(self, s1: np.ndarray) -> np.ndarray:
        """g(s1) = R [cos s1, sin s1]: (..., 2) for s1 of shape (...).

        Parameters
        ----------
        s1 : array_like
            Goal angles.

        Returns
        -------
        (..., 2) array
        """
        s1 = np.asarray(s1, float)
        return self.radius * np.stack([np.cos(s1), np.sin(s1)], axis=-1)

    @property
    def n_back(self) -> int:
        """Samples back from the end over which the arrival velocity is taken."""
        return max(1, int(round(self.arrival_window * (self.n_steps - 1))))

    @property
    def basis(self) -> BasisSettings:
        """The N_f normalised Gaussians per DoF."""
        return BasisSettings(self.n_basis)

    @cached_property
    def decoder(self) -> np.ndarray:
        """H (n_steps, 2, 2 N_f), read-only: ``promp.decode(task.decoder, W)`` maps ProMP weights W (N, 2 N_f)
        (DoF-major) to trajectories (N, n_steps, 2)."""
        return decoding_matrix(self.basis, N_DOFS, self.n_steps)


def make_task(seed: int = 0) -> PegTask:
    """The task of a seed: mu_s2 = mu_s1 + eps, eps ~ N(0, 0.1) per component (generator ``[seed, 7]``).

    Parameters
    ----------
    seed : int
        The task's seed.

    Returns
    -------
    PegTask
    """
    rng = np.random.default_rng([int(seed), 7])
    mu_s1 = np.array(MU_S1)
    eps = rng.normal(0.0, np.sqrt(0.1), len(mu_s1))
    return PegTask(mu_s2=tuple(float(v) for v in mu_s1 + eps))


def make_demos(task: PegTask, n_per_component: int = 20, rng: np.random.Generator | int | None = 0) -> DemoSet:
    """The initial demonstrations (module docstring).

    Parameters
    ----------
    task : PegTask
        The task.
    n_per_component : int
        Demonstrations per context component.
    rng : Generator, int or None
        Random source or seed.

    Returns
    -------
    DemoSet
        ``n_components * n_per_component`` trajectories (n_steps, 2), contexts (N, 2), labels = context component.
    """
    rng = np.random.default_rng(rng)
    z = phase(task.n_steps)[:, None]
    a, b = 4.0 * z * (1.0 - z), z * (2.0 * z - 1.0)  # quadratic Lagrange weights of the via and end points
    Phi = task.basis(phase(task.n_steps))
    trajs, ctx, labels = [], [], []
    for k in range(task.n_components):
        S = task.context_means[k] + np.sqrt(task.context_var) * rng.standard_normal((n_per_component, 2))
        for s in S:
            g = task.goal(s[0])
            end = g + task.end_std * rng.standard_normal(2)
            normal = np.array([-np.sin(s[0]), np.cos(s[0])])
            via = 0.5 * g + (task.via_offsets[k] + task.via_offset_std * rng.standard_normal()) * normal
            y = (a * via + b * end + Phi @ (task.weight_jitter * rng.standard_normal((task.n_basis, 2)))
                 + task.obs_noise * rng.standard_normal((task.n_steps, 2)))
            trajs.append(y)
            ctx.append(s)
            labels.append(k)
    return DemoSet(trajs, np.array(ctx), dof_names=["x", "y"], context_names=["goal_angle", "arrival_angle"],
                   labels=np.array(labels))


def variance_outside(weights: np.ndarray, n_dims: int = FAMILY_DIM) -> float:
    """Fraction of the centred variance of weight vectors outside their dominant ``n_dims``-D principal subspace.

    Parameters
    ----------
    weights : ndarray, shape (N, P)
        E.g. the demonstrations' ProMP weights.
    n_dims : int

    Returns
    -------
    float
        1 - (sum of the n_dims largest squared singular values) / (sum of all) of the centred weights.
    """
    W = np.asarray(weights, float)
    sv2 = np.linalg.svd(W - W.mean(axis=0), compute_uv=False) ** 2
    return float(1.0 - sv2[:n_dims].sum() / sv2.sum())


def with_outside_variance(task: PegTask, fraction: float, n_per_component: int = 20, seed: int = 0) -> PegTask:
    """The task with the weight jitter std sigma whose demonstrations keep about ``fraction`` of their weight
    variance outside the dominant ``FAMILY_DIM``-D subspace.

    The jitter adds N(0, sigma^2) to each of the P = 20 weights, independently of the family: with T0 and O0 the
    total and the outside centred variance (per demonstration) of jitter-free demonstrations, the fraction is
    f(sigma) = (O0 + (P - 4) sigma^2) / (T0 + P sigma^2), so sigma^2 = (f T0 - O0) / (P - 4 - P f). T0 and O0 are
    measured on ``n_per_component`` jitter-free demonstrations per component (generator ``[seed, 5]``).

    Parameters
    ----------
    task : PegTask
    fraction : float
        The target, in [O0 / T0, (P - 4) / P).
    n_per_component, seed : int

    Returns
    -------
    PegTask
        ``dataclasses.replace(task, weight_jitter=sigma)``.
    """
    from ...model.promp import ProMP

    base = dataclasses.replace(task, weight_jitter=0.0)
    W = ProMP(n_basis=task.n_basis).fit(make_demos(base, n_per_component, [int(seed), 5]).trajectories).weights_
    Wc = W - W.mean(axis=0)
    total = float(np.sum(Wc ** 2)) / len(W)
    outside = variance_outside(W) * total
    P = W.shape[1]
    if not outside / total <= fraction < (P - FAMILY_DIM) / P:
        raise DrgmmInputError(f"fraction {fraction} outside [{outside / total:.4f}, {(P - FAMILY_DIM) / P:.2f})")
    sigma2 = (fraction * total - outside) / (P - FAMILY_DIM - P * fraction)
    return dataclasses.replace(task, weight_jitter=float(np.sqrt(sigma2)))
