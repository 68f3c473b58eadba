"""Peg insertion in a movable hole (paper Sec. V-C, Figs. 6-7): Algorithm 2 on generated demonstrations, then
Algorithm 1 (REPS weights + iterative RWR-GMM) against three baselines and per-component REPS, 10 independent
learning trials; optionally the study of when DR learns faster.

The task, its demonstrations and its reward are :mod:`drgmm_core.tasks.peg` (its docstring defines them).

Learning (Algorithm 1): ``n_updates`` = 100 policy updates of ``n_samples`` = 100 rollouts; contexts drawn from the
context GMM; every method sees the same context sequence in a trial (common random numbers) and the same reward.

* ``rwr_gmm_dr`` (ours): DrGmmModel fitted by Algorithm 2 (M_f by eq. 30 with rho = 0.98, K by persistent
  homology). Samples from GMR with the support test (``Conditioned.sample``, the one GMR sampling path): component
  k ~ h_k(s) restricted to the components that support s, nu ~ N(mu_k(s), Sigma_k|s). A context that no component
  supports (the paper's policy has no action there) is given its most responsible component argmax_k h_k(s)
  (``UNSUPPORTED = "most_responsible"``): the task draws its contexts from a fixed distribution whose tails lie
  outside the model's chi-square support, every method must act on the same contexts for the comparison to be fair
  (C-REPS acts everywhere), and the curve is the mean reward of the contexts the task drew; dropping those rollouts
  (``"drop"``) would score and train the RWR methods on an easier, self-selected subset. Measured in
  docs/results.md, section C. Update: ``DrGmmModel.update`` = REPS weights (KL bound ``EPSILON`` = 1.0) + iterative
  RWR-GMM, lambda = 0.8. epsilon was chosen on task seeds 1 and 2 (4 trials each; never on the reported seed 0)
  from {0.5, 1, 2}: epsilon = 1 gave the best mean reward over the 100 updates for the three RWR methods and tied
  with 0.5 for C-REPS (final rewards of 0.5 and 1 within 0.05 of each other, 2 worse), so every method uses 1.
* ``rwr_dr``: the same with one component (n_components = 1).
* ``rwr_gmm``: Algorithm 2 without DR: n_latent = 20 = d N_f and no EM refinement of Omega (it stays the
  orthonormal PCA basis, so nu is the ProMP weight vector in rotated coordinates, i.e. the GMM is on [s; omega]);
  K by persistent homology on its own 22-D x. (The DR EM is not identifiable at M_f = d N_f: Omega's condition
  number grows without bound and eq. (31) becomes singular, so it is skipped.)
* ``creps_cma``: contextual REPS with covariance matrix adaptation (``CRepsCma``), a linear-Gaussian policy
  omega ~ N(M^T phi(s), sigma^2 C) in the full 20-D weight space, phi(s) = [1, s1, s2], initialised by weighted
  least squares on the demonstrations' ProMP weights; C-REPS weights (``policy_search.creps_weights``) with the
  quadratic value baseline V(s) = theta^T [1, s1, s2, s1^2, s1 s2, s2^2] (the dual solved by L-BFGS-B, same KL
  bound ``EPSILON``), weighted ML mean, CMA-ES rank-mu + rank-one (evolution path) covariance update and cumulative
  step-size adaptation.

* ``rwr_gmm_dr_pc``: ours with per-component REPS (``DrGmmModel.update(reps="per_component")``, each rollout
  credited to the component GMR drew it from; docs/derivations.md section 6b): the same initial model and the same
  policy-noise stream as ours (``SAME_AS``), so the two differ only by the REPS of the update.

``starved_components`` (results.json, per method): per trial the components whose final mixing weight is below
``STARVED`` = 0.02 (None for C-REPS, which has no mixture).

The DR study (``run(..., study="dr")``, ``drgmm experiment peg --study dr``, results.json key ``dr_study``): for
each level of ``STUDY_LEVELS`` the demonstrations get the weight jitter that puts about that fraction of their
weight variance outside the dominant 4-D subspace (``tasks.peg.with_outside_variance``; measured fraction
reported), and the arms ``STUDY_ARMS`` (DR by eq. 30, DR with M_f = 4, no DR; K = 4 in each) run Algorithm 1
with the experiment's settings and seeds (``run_dr_study``, ``study_statistics``).

Every trajectory is decoded by the one decoder, ``promp.decode``: ``DrGmmModel.decoder`` for the latents,
``PegTask.decoder`` (``promp.decoding_matrix``) for C-REPS's ProMP weights.

Curves: ``curve[u]`` is the mean reward of the ``n_samples`` rollouts drawn from the policy after u updates,
u = 0..n_updates (length n_updates + 1; u = 0 is the initial model, the rollouts at u < n_updates are also the
data of update u + 1, the last batch only evaluates the final policy). ``final_mean`` / ``final_ci``: mean over
trials of curve[n_updates] and the 95 % Student-t half-width. ``updates_to_90``: with our trial-mean curve c,
r0 = c[0] and rF = c[n_updates], the threshold is tau = r0 + 0.9 (rF - r0), i.e. 90 % of our reward improvement
closed on the reward axis (rewards are negative, so no ratios are taken); a method's updates_to_90 is the first u
with its trial-mean curve >= tau (the same absolute level for every method), None if never reached (or if our
method did not improve).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import t as student_t

from ..errors import DrgmmInputError
from ..model.demos import DemoSet
from ..model.drgmm import DrGmmModel
from ..model.policy_search import creps_weights
from ..model.promp import ProMP, decode, phase
from ..tasks.peg import (FAMILY_DIM, N_DOFS, PegTask, make_demos, make_task, peg_rewards, reward_terms,
                         variance_outside, with_outside_variance)

METHODS = ("rwr_gmm_dr", "rwr_dr", "rwr_gmm", "creps_cma", "rwr_gmm_dr_pc")
LABELS = {"rwr_gmm_dr": "RWR+GMM+DR (ours)", "rwr_dr": "RWR+DR (1 component)",
          "rwr_gmm": "RWR+GMM (no DR, 20-D)", "creps_cma": "C-REPS + CMA (20-D)",
          "rwr_gmm_dr_pc": "RWR+GMM+DR, per-component REPS"}
COLORS = {"rwr_gmm_dr": "tab:blue", "rwr_dr": "tab:orange", "rwr_gmm": "tab:green", "creps_cma": "tab:red",
          "rwr_gmm_dr_pc": "tab:purple"}
#: the REPS of each RWR method's update (``DrGmmModel.update(reps=...)``); the others use Algorithm 1's global one
REPS = {"rwr_gmm_dr_pc": "per_component"}
#: methods that share another's initial model and policy-noise stream (common random numbers: a paired comparison)
SAME_AS = {"rwr_gmm_dr_pc": "rwr_gmm_dr"}
STARVED = 0.02  # a component whose final mixing weight is below this is counted as starved

EPSILON = 1.0  # KL bound of REPS (RWR methods) and of C-REPS
FORGETTING = 0.8  # lambda of eq. (29)
RWR_MAX_ITER = 100  # iterations of the iterative RWR-GMM per update (it usually converges far earlier)
UNSUPPORTED = "most_responsible"  # what the RWR learners do with a context no component supports (docstring)
ON_UNSUPPORTED = ("most_responsible", "drop")

FULL = {"n_trials": 10, "n_updates": 100, "n_samples": 100}
QUICK = {"n_trials": 2, "n_updates": 15, "n_samples": 50}


# ================================================================================================ GMR sampling
def gmr_sample(model: DrGmmModel, S: np.ndarray, rng: np.random.Generator, unsupported: str = UNSUPPORTED
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One latent per context from p(nu | s) by the one GMR sampling path (``Conditioned.sample``, with the support
    test).

    Parameters
    ----------
    model : DrGmmModel
    S : ndarray, shape (N, n_s)
    rng : numpy.random.Generator
    unsupported : {"most_responsible", "drop"}
        A context without support gets its most responsible component, or no action (component -1, latent 0).

    Returns
    -------
    nu : ndarray, shape (N, M_f)
    components : int ndarray, shape (N,)
    supported : bool ndarray, shape (N,)
        Whether any component supports the context.
    """
    if unsupported not in ON_UNSUPPORTED:
        raise DrgmmInputError(f"unsupported must be one of {ON_UNSUPPORTED}, got {unsupported!r}")
    c = model.condition_batch(S)
    nu, comp = c.sample(rng, 1, "sample", "most_responsible" if unsupported == "most_responsible" else "none")
    return nu[:, 0], comp[:, 0], c.any_support


# ================================================================================================ C-REPS + CMA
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


# ================================================================================================ trials
def _trial_rngs(seed: int, trial: int, method: str) -> tuple[np.random.Generator, np.random.Generator]:
    """Contexts: shared by every method of a trial; policy noise: per method, except that a method of
    :data:`SAME_AS` draws the stream of the method it varies (it starts from the same model, so its first batch is
    the same and the two differ only by the update)."""
    return (np.random.default_rng([int(seed), 1, int(trial)]),
            np.random.default_rng([int(seed), 2, int(trial), METHODS.index(SAME_AS.get(method, method))]))


def run_rwr_trial(model: DrGmmModel, task: PegTask, n_updates: int, n_samples: int, ctx_rng: np.random.Generator,
                  pol_rng: np.random.Generator, epsilon: float = EPSILON, forgetting: float = FORGETTING,
                  max_iter: int = RWR_MAX_ITER, unsupported: str = UNSUPPORTED, reps: str = "global"
                  ) -> dict[str, Any]:
    """Algorithm 1 with a DrGmmModel.

    Parameters
    ----------
    model : DrGmmModel
        The initial model (left untouched).
    task : PegTask
    n_updates, n_samples : int
    ctx_rng, pol_rng : numpy.random.Generator
        The contexts (shared by the methods of a trial) and the policy's draws.
    epsilon, forgetting, max_iter : float, float, int
        REPS KL bound, lambda of eq. (29), iterations of the iterative RWR-GMM.
    unsupported : {"most_responsible", "drop"}
        What a context without support gets (:func:`gmr_sample`); ``drop``: no rollout, so the curve and the update
        use the supported contexts only.
    reps : {"global", "per_component"}
        The REPS of the update (``DrGmmModel.update``); per_component credits each rollout to the component it
        was drawn from.

    Returns
    -------
    dict
        ``curve`` (n_updates + 1,), the final ``model``, the final reward ``terms``, the REPS ``kl`` per update,
        ``final_weights`` (K,) the final mixing weights, ``unsupported`` the fraction of contexts without support.
    """
    D = model.decoder(task.n_steps)
    curve = np.empty(n_updates + 1)
    kls = []
    n_unsupported = 0
    for u in range(n_updates + 1):
        S, _ = task.sample_contexts(n_samples, ctx_rng)
        nu, comp, sup = gmr_sample(model, S, pol_rng, unsupported)
        n_unsupported += int(np.sum(~sup))
        acted = comp >= 0
        S, nu = S[acted], nu[acted]
        Y = decode(D, nu)
        R = peg_rewards(Y, S, task)
        curve[u] = R.mean()
        if u < n_updates:
            model = model.update(S, nu, R, forgetting=forgetting, epsilon=epsilon, max_iter=max_iter, reps=reps,
                                 components=comp[acted])
            kls.append(model.last_update_["kl"])
    terms = {k: float(v.mean()) for k, v in reward_terms(Y, S, task).items()}
    return {"curve": curve, "model": model, "terms": terms, "kl": kls, "final_weights": model.gmm_.weights.copy(),
            "unsupported": n_unsupported / ((n_updates + 1) * n_samples)}


def run_creps_trial(policy: CRepsCma, task: PegTask, n_updates: int, n_samples: int,
                    ctx_rng: np.random.Generator, pol_rng: np.random.Generator) -> dict[str, Any]:
    """Algorithm 1's loop with the C-REPS + CMA policy (updated in place): ``curve``, ``model``, ``terms``, ``kl``
    as in :func:`run_rwr_trial`.

    Parameters
    ----------
    policy : CRepsCma
        The starting policy.
    task : PegTask
        The task.
    n_updates : int
        Policy updates.
    n_samples : int
        Rollouts per update.
    ctx_rng, pol_rng : Generator
        Random sources of the contexts and of the policy.

    Returns
    -------
    dict
    """
    curve = np.empty(n_updates + 1)
    kls = []
    for u in range(n_updates + 1):
        S, _ = task.sample_contexts(n_samples, ctx_rng)
        W = policy.sample(S, pol_rng)
        Y = decode(task.decoder, W)
        R = peg_rewards(Y, S, task)
        curve[u] = R.mean()
        if u < n_updates:
            kls.append(policy.update(S, W, R)["kl"])
    terms = {k: float(v.mean()) for k, v in reward_terms(Y, S, task).items()}
    return {"curve": curve, "model": policy, "terms": terms, "kl": kls}


def _run_one(job: tuple) -> tuple[Any, int, dict[str, Any], float]:
    """One trial: ``job`` = (key, method, trial, start model, task, seed, cfg); ``method`` (one of METHODS) sets
    the runner, the REPS and the policy-noise stream, ``key`` where :func:`run_jobs` files the result."""
    key, method, trial, start, task, seed, cfg = job
    t0 = time.perf_counter()
    ctx_rng, pol_rng = _trial_rngs(seed, trial, method)
    if method == "creps_cma":
        out = run_creps_trial(copy.deepcopy(start), task, cfg["n_updates"], cfg["n_samples"], ctx_rng, pol_rng)
    else:
        out = run_rwr_trial(start, task, cfg["n_updates"], cfg["n_samples"], ctx_rng, pol_rng,
                            epsilon=cfg["epsilon"], reps=REPS.get(method, "global"))
    if not (key == "rwr_gmm_dr" and trial == 0):
        out["model"] = None  # only ours, trial 0, is drawn in Fig. 7
    return key, trial, out, time.perf_counter() - t0


# ================================================================================================ statistics
def ci95(values: np.ndarray, axis: int = 0) -> np.ndarray:
    """Half-width of the 95 % Student-t confidence interval of the mean over ``axis``.

    Parameters
    ----------
    values : array_like
        The values.
    axis : int
        The trials' axis.

    Returns
    -------
    array
    """
    v = np.asarray(values, float)
    n = v.shape[axis]
    if n < 2:
        raise DrgmmInputError("a confidence interval needs at least 2 trials")
    return student_t.ppf(0.975, n - 1) * v.std(axis=axis, ddof=1) / np.sqrt(n)


def updates_to_90(ours: np.ndarray, curve: np.ndarray) -> int | None:
    """First update index u with curve[u] >= r0 + 0.9 (rF - r0), r0 / rF the first / last value of ``ours``
    (trial-mean curves); None if never reached or if ours did not improve.

    Parameters
    ----------
    ours : (n_updates + 1,) array
        Trial-mean curve of ours.
    curve : (n_updates + 1,) array
        Trial-mean curve of a method.

    Returns
    -------
    int or None
    """
    r0, rf = float(ours[0]), float(ours[-1])
    if not rf > r0:
        return None
    tau = r0 + 0.9 * (rf - r0)
    hit = np.flatnonzero(np.asarray(curve) >= tau)
    return int(hit[0]) if len(hit) else None


def ph_seed_study(n_seeds: int = 10, n_per_component: int = 20) -> list[dict[str, int]]:
    """M_f and K found by Algorithm 2 on the demonstrations of task seeds 0..n_seeds-1 (for the summary).

    Parameters
    ----------
    n_seeds : int
        Task seeds.
    n_per_component : int
        Demonstrations per context component.

    Returns
    -------
    list of dict
    """
    out = []
    for sd in range(n_seeds):
        task = make_task(sd)
        m = fit_model("rwr_gmm_dr", task, make_demos(task, n_per_component, np.random.default_rng([sd, 0])), sd)
        out.append({"seed": sd, "n_latent": int(m.n_latent_), "n_components": int(m.gmm_.n_components)})
    return out


# ================================================================================================ experiment
#: Algorithm 2's settings of each RWR model (besides n_basis = N_f and the seed); K by persistent homology unless
#: given. No DR: M_f = d N_f and no EM refinement (Omega stays the orthonormal PCA basis, so nu is the ProMP weight
#: vector rotated; the EM of Omega is not identifiable when M_f exceeds the data's dimension and degenerates).
#: rwr_gmm_dr_mf4 (the DR study only): M_f fixed at the demonstrated family's dimension instead of eq. (30).
MODEL_SETTINGS = {"rwr_gmm_dr": {"rho": 0.98}, "rwr_dr": {"rho": 0.98, "n_components": 1},
                  "rwr_gmm": {"n_latent": "all", "dr_max_iter": 0},
                  "rwr_gmm_dr_mf4": {"n_latent": FAMILY_DIM}}


def fit_model(name: str, task: PegTask, demos: DemoSet, seed: int = 0, **override: Any) -> DrGmmModel:
    """Algorithm 2 with the settings :data:`MODEL_SETTINGS` of ``name`` (``"all"`` latents = d N_f), updated by
    ``override`` (e.g. n_components).

    Parameters
    ----------
    name : str
        A key of :data:`MODEL_SETTINGS`.
    task : PegTask
        The task.
    demos : DemoSet
        The demonstrations.
    seed : int
        The model's seed.
    **override : Any
        Settings that replace the method's.

    Returns
    -------
    DrGmmModel
    """
    kw = dict(MODEL_SETTINGS[name], **override)
    if kw.get("n_latent") == "all":
        kw["n_latent"] = N_DOFS * task.n_basis
    return DrGmmModel(n_basis=task.n_basis, seed=seed, **kw).fit(demos)


def build_initial_models(task: PegTask, demos: DemoSet, seed: int = 0) -> dict[str, Any]:
    """Algorithm 2 for the RWR methods and the least-squares initialisation of C-REPS (rwr_gmm_dr_pc starts from
    ours, the same model).

    Parameters
    ----------
    task : PegTask
        The task.
    demos : DemoSet
        The demonstrations.
    seed : int
        The models' seed.

    Returns
    -------
    dict
        Method -> initial model.
    """
    ours, unimodal, full = (fit_model(m, task, demos, seed) for m in ("rwr_gmm_dr", "rwr_dr", "rwr_gmm"))
    W = ProMP(n_basis=task.n_basis).fit(demos.trajectories).weights_
    creps = CRepsCma.from_demos(demos.contexts, W)
    return {"rwr_gmm_dr": ours, "rwr_dr": unimodal, "rwr_gmm": full, "creps_cma": creps, "rwr_gmm_dr_pc": ours}


def run(out_dir: str | os.PathLike, quick: bool = False, seed: int = 0, n_workers: int = 2,
        epsilon: float = EPSILON, progress: bool = True, study: str | None = None) -> dict[str, Any]:
    """The whole experiment; writes fig6_learning_curves.png, fig7_final_trajectories.png, results.json,
    curves.npz (per-trial curves) and summary.md into ``out_dir``; returns the results.json dict.
    ``study``: None, or ``"dr"`` to run the DR study too (results.json key ``dr_study``).

    Parameters
    ----------
    out_dir : str or PathLike
        Output folder.
    quick : bool
        A smaller run.
    seed : int
        The task's and the trials' seed.
    n_workers : int
        Worker processes.
    epsilon : float
        REPS's KL bound.
    progress : bool
        Print progress.
    study : {None, "dr"}
        Also run the DR study.

    Returns
    -------
    dict
    """
    if study not in (None, "dr"):
        raise DrgmmInputError(f"unknown peg study {study!r} (the one study is 'dr')")
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = dict(QUICK if quick else FULL)
    cfg["epsilon"] = float(epsilon)
    if cfg["n_trials"] < 2:
        raise DrgmmInputError("the confidence intervals need at least 2 trials")
    task = make_task(seed)
    demos = make_demos(task, 20, np.random.default_rng([int(seed), 0]))
    starts = build_initial_models(task, demos, seed)
    ours0 = starts["rwr_gmm_dr"]
    jobs = [(m, m, tr, starts[m], task, seed, cfg) for tr in range(cfg["n_trials"]) for m in METHODS]
    results, job_seconds = run_jobs(jobs, n_workers, progress)
    curves = {m: np.stack([results[m][tr]["curve"] for tr in range(cfg["n_trials"])]) for m in METHODS}
    fig6 = plot_learning_curves(curves, out / "fig6_learning_curves.png", cfg)
    final_model = results["rwr_gmm_dr"][0]["model"]
    fig7 = plot_final_trajectories(final_model, task, out / "fig7_final_trajectories.png", seed)
    ph_study = ph_seed_study(10 if not quick else 3)
    wall = time.perf_counter() - t_start
    res = {"n_trials": cfg["n_trials"], "n_updates": cfg["n_updates"], "n_samples": cfg["n_samples"],
           "n_latent": int(ours0.n_latent_), "n_components": int(ours0.gmm_.n_components),
           "wall_seconds": float(wall), "methods": method_statistics(curves, results)}
    figs = [fig6, fig7]
    if study == "dr":
        res["dr_study"], study_curves = run_dr_study(task, seed, cfg, QUICK_STUDY_LEVELS if quick else STUDY_LEVELS,
                                                     n_workers, progress)
        figs.append(plot_dr_study(res["dr_study"], study_curves, out / "fig_dr_study.png"))
        np.savez(out / "dr_study_curves.npz", **{f"level{i}_{a}": c for (i, a), c in study_curves.items()})
    (out / "results.json").write_text(json.dumps(res, indent=2))
    np.savez(out / "curves.npz", **{m: curves[m] for m in METHODS})
    write_summary(out / "summary.md", RunRecord(res, curves, results, starts, demos, task, ph_study, cfg,
                                                job_seconds, n_workers, figs))
    return res


def run_jobs(jobs: list[tuple], n_workers: int, progress: bool = True
             ) -> tuple[dict[Any, dict[int, dict]], list[float]]:
    """Every (key, method, trial, ...) job (:func:`_run_one`), on ``n_workers`` processes (one BLAS thread each) or
    in this process.

    Parameters
    ----------
    jobs : list of tuple
        The jobs.
    n_workers : int
        Worker processes (<= 1: this process).
    progress : bool
        Print progress.

    Returns
    -------
    results : dict
        key -> trial -> the trial runner's dict (key = the method in the main experiment).
    job_seconds : list of float
        Seconds per job, in completion order.
    """
    from tqdm import tqdm

    results: dict[Any, dict[int, dict]] = {j[0]: {} for j in jobs}
    job_seconds = []
    bar = tqdm(total=len(jobs), desc="peg trials", unit="trial", file=sys.stderr, disable=not progress)

    def record(key: Any, tr: int, res: dict, sec: float) -> None:
        results[key][tr] = res
        job_seconds.append(sec)
        bar.update(1)

    if n_workers > 1:
        from ..threads import worker_pool

        with worker_pool(n_workers) as ex:
            for f in as_completed([ex.submit(_run_one, j) for j in jobs]):
                record(*f.result())
    else:
        for j in jobs:
            record(*_run_one(j))
    bar.close()
    return results, job_seconds


def method_statistics(curves: dict[str, np.ndarray], results: dict[str, dict[int, dict]]
                      ) -> dict[str, dict[str, Any]]:
    """results.json's ``methods``: per method the final mean and CI, updates_to_90, the trial-mean curve (from the
    per-trial curves, method -> (n_trials, n_updates + 1)) and ``starved_components`` (from the trial results).

    Parameters
    ----------
    curves : dict of str to array
        Per-trial curves.
    results : dict
        Per-trial results.

    Returns
    -------
    dict
    """
    mean_curves = {m: curves[m].mean(axis=0) for m in METHODS}
    return {m: {"final_mean": float(mean_curves[m][-1]),
                "final_ci": float(ci95(curves[m][:, -1])),
                "updates_to_90": updates_to_90(mean_curves["rwr_gmm_dr"], mean_curves[m]),
                "curve": [float(v) for v in mean_curves[m]],
                "starved_components": starved_components(results[m])} for m in METHODS}


def starved_components(trials: dict[int, dict]) -> dict[str, Any] | None:
    """Components whose final mixing weight is below :data:`STARVED`: ``per_trial`` counts, their ``total`` and
    ``mean``, and ``n_components`` (K of each trial's model); None for a method without a mixture (C-REPS).

    Parameters
    ----------
    trials : dict of int to dict
        One method's trial results.

    Returns
    -------
    dict or None
    """
    if any("final_weights" not in r for r in trials.values()):
        return None
    w = [np.asarray(trials[tr]["final_weights"]) for tr in sorted(trials)]
    per = [int(np.sum(x < STARVED)) for x in w]
    return {"per_trial": per, "total": int(sum(per)), "mean": float(np.mean(per)), "n_components": len(w[0])}


# ================================================================================================ DR study
#: nominal fractions of the demonstrations' weight variance outside the dominant 4-D subspace (None: the
#: experiment's own demonstrations, 0.29 %); the fraction reached is measured and reported
STUDY_LEVELS = (None, 0.01, 0.03, 0.1, 0.3)
QUICK_STUDY_LEVELS = (None, 0.1)
STUDY_ARMS = ("rwr_gmm_dr", "rwr_gmm_dr_mf4", "rwr_gmm")
STUDY_LABELS = {"rwr_gmm_dr": "DR, M_f by eq. (30), rho = 0.98", "rwr_gmm_dr_mf4": f"DR, M_f = {FAMILY_DIM}",
                "rwr_gmm": "no DR (20-D)"}
#: K of every arm of the study: the task's 4 actions, so that the arms differ by the dimension only (persistent
#: homology's K depends on the noise level and the space: with the rule of f0d58e9 it fell to 2 at 2.5 % and 1 at
#: 25 % out-of-subspace variance, which then decided the comparison; docs/results.md, section C)
STUDY_K = 4
STUDY_METHOD = {"rwr_gmm_dr": "rwr_gmm_dr", "rwr_gmm_dr_mf4": "rwr_gmm_dr", "rwr_gmm": "rwr_gmm"}


def run_dr_study(task: PegTask, seed: int, cfg: dict, levels: tuple = STUDY_LEVELS, n_workers: int = 2,
                 progress: bool = True) -> tuple[dict[str, Any], dict]:
    """When does DR learn faster? Per level of out-of-subspace variance (:func:`tasks.peg.with_outside_variance`),
    demonstrations drawn as in the experiment (generator ``[seed, 0]``), the three arms :data:`STUDY_ARMS` fitted
    by Algorithm 2 with K = :data:`STUDY_K` and run by Algorithm 1 with the experiment's ``cfg``, contexts and
    seeds.

    Parameters
    ----------
    task : PegTask
        The task.
    seed : int
        The seed.
    cfg : dict
        The experiment's settings.
    levels : tuple of float
        Out-of-subspace variance levels.
    n_workers : int
        Worker processes.
    progress : bool
        Print progress.

    Returns
    -------
    study : dict
        results.json's ``dr_study`` (:func:`study_statistics` per level).
    curves : dict
        (level index, arm) -> (n_trials, n_updates + 1), for the figure.
    """
    t0 = time.perf_counter()
    jobs, info = [], []
    for i, level in enumerate(levels):
        lt = task if level is None else with_outside_variance(task, level, seed=seed)
        demos = make_demos(lt, 20, np.random.default_rng([int(seed), 0]))
        W = ProMP(n_basis=task.n_basis).fit(demos.trajectories).weights_
        models = {a: fit_model(a, lt, demos, seed, n_components=STUDY_K) for a in STUDY_ARMS}
        info.append({"nominal": level, "weight_jitter": lt.weight_jitter, "measured": variance_outside(W),
                     "outside_omega": {a: _outside_span(W, models[a].dr_.omega_) for a in STUDY_ARMS},
                     "models": {a: {"n_latent": int(m.n_latent_), "n_components": int(m.gmm_.n_components)}
                                for a, m in models.items()}})
        jobs += [((i, a), STUDY_METHOD[a], tr, models[a], lt, seed, cfg) for tr in range(cfg["n_trials"])
                 for a in STUDY_ARMS]
    results, _ = run_jobs(jobs, n_workers, progress)
    curves = {k: np.stack([results[k][tr]["curve"] for tr in range(cfg["n_trials"])]) for k in results}
    out = {"arms": {a: STUDY_LABELS[a] for a in STUDY_ARMS}, "reference": "rwr_gmm",
           "levels": [dict(inf, **study_statistics({a: curves[(i, a)] for a in STUDY_ARMS},
                                                   {a: results[(i, a)] for a in STUDY_ARMS}))
                      for i, inf in enumerate(info)]}
    out["wall_seconds"] = float(time.perf_counter() - t0)
    return out, curves


def _outside_span(W: np.ndarray, omega: np.ndarray) -> float:
    """Fraction of the centred variance of W (N, P) outside span(omega) (P, M)."""
    Wc = W - W.mean(axis=0)
    Q, _ = np.linalg.qr(omega)
    return float(np.sum((Wc - Wc @ Q @ Q.T) ** 2) / np.sum(Wc ** 2))


def own_updates_to_90(curve: np.ndarray, tail: int = 5) -> int | None:
    """First u with curve[u] >= c0 + 0.9 (cF - c0), c0 = curve[0], cF = the mean of the last ``tail`` points (one
    trial's own gain); None when the curve did not improve.

    Parameters
    ----------
    curve : (n_updates + 1,) array
        One trial's curve.
    tail : int
        Points averaged for the final value.

    Returns
    -------
    int or None
    """
    c = np.asarray(curve, float)
    c0, cf = c[0], c[-min(tail, len(c) - 1):].mean()
    if not cf > c0:
        return None
    return int(np.flatnonzero(c >= c0 + 0.9 * (cf - c0))[0])


def _mean_ci(v: list | np.ndarray) -> dict[str, Any]:
    v = np.asarray([x for x in v if x is not None], float)
    return {"mean": float(v.mean()) if len(v) else None,
            "ci": float(ci95(v)) if len(v) >= 2 else None, "n": int(len(v))}


def study_statistics(curves: dict[str, np.ndarray], results: dict[str, dict[int, dict]]) -> dict[str, Any]:
    """One level of the DR study: per arm the initial and final reward, the per-trial updates to 90 % of its own
    gain and the mean reward over updates 1..n (mean, 95 % CI, n), and starved components; per DR arm the paired
    (by trial) differences to no DR and a verdict on "DR learns faster" (fewer updates to 90 %, CI excluding 0).

    Parameters
    ----------
    curves : dict of str to array
        Per-trial curves of each arm.
    results : dict
        Per-trial results of each arm.

    Returns
    -------
    dict
    """
    arms = {}
    u90 = {a: [own_updates_to_90(c) for c in curves[a]] for a in curves}
    for a, c in curves.items():
        arms[a] = {"initial": _mean_ci(c[:, 0]), "final": _mean_ci(c[:, -1]), "updates_to_90": _mean_ci(u90[a]),
                   "mean_over_updates": _mean_ci(c[:, 1:].mean(axis=1)),
                   "starved_components": starved_components(results[a])["total"]}
    ref = "rwr_gmm"
    paired = {}
    for a in (x for x in curves if x != ref):
        du = [x - y for x, y in zip(u90[a], u90[ref]) if x is not None and y is not None]
        d_u, d_all = _mean_ci(du), _mean_ci((curves[a][:, 1:] - curves[ref][:, 1:]).mean(axis=1))
        d_fin = _mean_ci(curves[a][:, -1] - curves[ref][:, -1])
        paired[a] = {"updates_to_90": d_u, "mean_over_updates": d_all, "final": d_fin,
                     "faster": _verdict(d_u, negative_is_better=True), "higher": _verdict(d_all),
                     "better_final": _verdict(d_fin)}
    return {"arms": arms, "paired_vs_no_dr": paired}


def _verdict(d: dict[str, Any], negative_is_better: bool = False) -> str:
    """"yes" / "no" when the paired mean's 95 % CI excludes 0 on the better / worse side, else "tie"."""
    if d["mean"] is None or d["ci"] is None:
        return "tie"
    m = -d["mean"] if negative_is_better else d["mean"]
    return "yes" if m - d["ci"] > 0 else "no" if m + d["ci"] < 0 else "tie"


# ================================================================================================ figures
def plot_learning_curves(curves: dict[str, np.ndarray], path: Path, cfg: dict) -> Path:
    """Fig. 6: per method the trial-mean reward over the policy updates with its 95 % CI band (``curves``: method
    -> (n_trials, n_updates + 1); ``cfg``: the run's settings, for ``n_samples`` and ``n_trials``). Returns the
    written PNG's path.

    Parameters
    ----------
    curves : dict of str to array
        Per-trial curves.
    path : Path
        The PNG to write.
    cfg : dict
        The run's settings.

    Returns
    -------
    Path
    """
    from . import figures

    fig = figures.new_figure(figsize=(8, 5))
    ax = fig.subplots()
    for m in METHODS:
        c = curves[m]
        mu, hw = c.mean(axis=0), ci95(c)
        x = np.arange(len(mu))
        ax.plot(x, mu, color=COLORS[m], lw=2, label=LABELS[m])
        ax.fill_between(x, mu - hw, mu + hw, color=COLORS[m], alpha=0.2, lw=0)
    ax.set_xlabel("policy update")
    ax.set_ylabel(f"mean reward of the {cfg['n_samples']} rollouts")
    ax.set_title(f"Peg insertion: learning curves, mean and 95 % CI over {cfg['n_trials']} trials")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_xlim(0, len(mu) - 1)
    return figures.save(fig, path, dpi=120)


def plot_dr_study(st: dict, curves: dict, path: Path) -> Path:
    """The DR study: final reward, updates to 90 % of the own gain and the paired mean difference to no DR over
    all updates, each against the measured out-of-subspace variance (mean and 95 % CI per arm), and the learning
    curves at the largest level. Returns the written PNG's path.

    Parameters
    ----------
    st : dict
        The study's statistics.
    curves : dict
        Per-level, per-arm curves.
    path : Path
        The PNG to write.

    Returns
    -------
    Path
    """
    from . import figures

    fig = figures.new_figure(figsize=(15, 4.2))
    axes = fig.subplots(1, 4)
    x = np.array([100 * lv["measured"] for lv in st["levels"]])
    colors = {"rwr_gmm_dr": COLORS["rwr_gmm_dr"], "rwr_gmm_dr_mf4": "tab:cyan", "rwr_gmm": COLORS["rwr_gmm"]}
    panels = [("final", "final reward"), ("updates_to_90", "updates to 90 % of own gain")]
    for ax, (key, title) in zip(axes[:2], panels):
        for a in STUDY_ARMS:
            ys = [lv["arms"][a][key] for lv in st["levels"]]
            ax.errorbar(x, [y["mean"] if y["mean"] is not None else np.nan for y in ys],
                        yerr=[y["ci"] or 0.0 for y in ys], color=colors[a], marker="o", capsize=3,
                        label=STUDY_LABELS[a])
        ax.set_title(title)
    for a in STUDY_ARMS[:-1]:
        ys = [lv["paired_vs_no_dr"][a]["mean_over_updates"] for lv in st["levels"]]
        axes[2].errorbar(x, [y["mean"] for y in ys], yerr=[y["ci"] or 0.0 for y in ys], color=colors[a],
                         marker="o", capsize=3, label=STUDY_LABELS[a])
    axes[2].axhline(0.0, color="0.5", lw=1)
    axes[2].set_title("mean reward over updates: DR − no DR")
    for ax in axes[:3]:
        ax.set_xscale("log")
        ax.set_xlabel("measured variance outside the 4-D subspace [%]")
        ax.grid(alpha=0.3)
    last = len(st["levels"]) - 1
    for a in STUDY_ARMS:
        c = curves[(last, a)]
        axes[3].plot(c.mean(axis=0), color=colors[a], lw=2, label=STUDY_LABELS[a])
    axes[3].set_title(f"learning curves at {x[-1]:.1f} % outside")
    axes[3].set_xlabel("policy update")
    axes[3].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return figures.save(fig, path, dpi=110)


def plot_final_trajectories(model: DrGmmModel, task: PegTask, path: Path, seed: int = 0, per_component: int = 5,
                            peg_length: float = 0.15) -> Path:
    """Conditioned-mean trajectories of the final model of ours (trial 0) for contexts drawn from each context
    component, coloured by the GMM component selected (largest h_k(s)); the peg (thick segment) along the arrival
    direction at the end point, the hole axis u(s2) (thin black) at the goal, the goal semicircle dashed (Fig. 7).
    Returns the written PNG's path.

    Parameters
    ----------
    model : DrGmmModel
        The final model.
    task : PegTask
        The task.
    path : Path
        The PNG to write.
    seed : int
        Seed of the contexts.
    per_component : int
        Contexts per context component.
    peg_length : float
        Length of the drawn peg.

    Returns
    -------
    Path
    """
    from matplotlib import colormaps

    from . import figures

    rng = np.random.default_rng([int(seed), 3])
    S = np.concatenate([task.context_means[k] + np.sqrt(task.context_var) * rng.standard_normal((per_component, 2))
                        for k in range(task.n_components)])
    c = model.condition_batch(S)
    comp = c.most_responsible
    Y = decode(model.decoder(task.n_steps), c.means[np.arange(len(S)), comp])
    terms = reward_terms(Y, S, task)
    cmap = colormaps["tab10"]
    fig = figures.new_figure(figsize=(13, 6.2))
    ax, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.3, 1]})
    th = np.linspace(0, np.pi, 200)
    ax.plot(task.radius * np.cos(th), task.radius * np.sin(th), color="0.6", ls="--", lw=1, label="goal semicircle")
    z = phase(task.n_steps)
    for i in range(len(S)):
        col = cmap(comp[i] % 10)
        ax.plot(Y[i, :, 0], Y[i, :, 1], color=col, lw=1.5)
        end = Y[i, -1]
        v = end - Y[i, -1 - task.n_back]
        v = v / max(np.linalg.norm(v), 1e-12)
        ax.plot([end[0] - peg_length * v[0], end[0]], [end[1] - peg_length * v[1], end[1]], color=col, lw=5,
                solid_capstyle="butt")
        g = task.goal(S[i, 0])
        u = np.array([np.cos(S[i, 1]), np.sin(S[i, 1])])
        ax.plot([g[0] - 0.6 * peg_length * u[0], g[0] + 0.6 * peg_length * u[0]],
                [g[1] - 0.6 * peg_length * u[1], g[1] + 0.6 * peg_length * u[1]], color="k", lw=1)
        ax.plot(*g, "k.", ms=4)
        ax2.plot(z, Y[i, :, 0], color=col, lw=1.2)
        ax2.plot(z, Y[i, :, 1], color=col, lw=1.2, ls="--")
    for k in sorted(set(comp.tolist())):
        ax.plot([], [], color=cmap(k % 10), lw=3, label=f"component {k}")
    ax.plot([], [], color="k", lw=1, label="hole axis u(s2) at the goal")
    ax.plot([], [], color="0.3", lw=5, label="peg (arrival direction)")
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_xlim(-1.35, 1.35)
    ax.set_ylim(-0.15, 1.35)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=8, ncol=3, frameon=False)
    ax.set_title(f"Final policy (ours, trial 0): goal error {terms['goal_error'].mean():.3f}, "
                 f"arrival error {np.degrees(terms['angle_error']).mean():.1f} deg", fontsize=10)
    ax2.plot([], [], color="0.3", lw=1.2, label="x(z)")
    ax2.plot([], [], color="0.3", lw=1.2, ls="--", label="y(z)")
    ax2.set_xlabel("phase z")
    ax2.set_ylabel("position")
    ax2.set_title("x and y components")
    ax2.legend(loc="upper left", fontsize=8)
    ax2.grid(alpha=0.3)
    return figures.save(fig, path, dpi=120)


# ================================================================================================ summary
@dataclass(frozen=True)
class RunRecord:
    """What ``summary.md`` is written from: the results.json dict ``res``, the per-trial ``curves`` (method ->
    (n_trials, n_updates + 1)), the per-trial ``results`` (method -> trial -> dict of the trial runner), the initial
    models ``starts``, the demonstrations, the task, the PH ``study`` over task seeds, the configuration, the
    per-trial seconds, the number of worker processes and the figure paths.

    Attributes
    ----------
    res, curves, results, starts : dict
    demos : DemoSet
    task : PegTask
    study : list
    cfg : dict
    job_seconds : list of float
    n_workers : int
    figs : list of Path
    """

    res: dict
    curves: dict
    results: dict
    starts: dict
    demos: DemoSet
    task: PegTask
    study: list
    cfg: dict
    job_seconds: list
    n_workers: int
    figs: list


def write_summary(path: Path, rec: RunRecord) -> Path:
    """summary.md: the model, the settings, the results table (Fig. 6), the mixture health and the paper's claims.

    Parameters
    ----------
    path : Path
        The file to write.
    rec : RunRecord
        The run.

    Returns
    -------
    Path
    """
    outside = _variance_outside(rec)
    lines = ["# Peg insertion in a movable hole (paper Sec. V-C, Figs. 6-7)", "", _run_line(rec), ""]
    lines += _model_section(rec, outside) + _settings_section(rec) + _results_table(rec) + _mixture_health(rec)
    ours, full = rec.starts["rwr_gmm_dr"], rec.starts["rwr_gmm"]
    claims = _claims(rec.res["methods"], rec.curves, outside, int(ours.n_latent_), int(full.n_latent_),
                     int(ours.n_context_))
    lines += ["## The paper's claims", ""] + claims + [""]
    if "dr_study" in rec.res:
        lines += _dr_study_section(rec.res["dr_study"])
    lines += ["Figures: " + ", ".join(Path(f).name for f in rec.figs) + "; per-trial curves in curves.npz.", ""]
    path.write_text("\n".join(lines))
    return path


def _variance_outside(rec: RunRecord) -> float:
    """Fraction of the demonstrations' centred ProMP-weight variance outside span(Omega) of our model."""
    W = ProMP(n_basis=rec.task.n_basis).fit(rec.demos.trajectories).weights_
    return _outside_span(W, rec.starts["rwr_gmm_dr"].dr_.omega_)


def _run_line(rec: RunRecord) -> str:
    res = rec.res
    return (f"Run: {res['n_trials']} trials x {res['n_updates']} policy updates x {res['n_samples']} rollouts, "
            f"{len(METHODS)} methods, {rec.n_workers} worker process(es), 1 BLAS thread each; wall time "
            f"{res['wall_seconds']:.1f} s (sum of per-trial times {sum(rec.job_seconds):.1f} s). Modules: "
            "drgmm_core/tasks/peg.py (its docstring defines the task and the reward) and "
            "drgmm_core/experiments/peg.py (the methods and every learning setting).")


def _model_section(rec: RunRecord, outside: float) -> list[str]:
    res, task, demos, starts, study = rec.res, rec.task, rec.demos, rec.starts, rec.study
    ours, full = starts["rwr_gmm_dr"], starts["rwr_gmm"]
    h = ours.homology_
    purity = [np.bincount(demos.labels[h.labels == c], minlength=task.n_components).tolist()
              for c in range(h.n_components)] if h is not None else []
    return [
        "## Model (Algorithm 2)",
        "",
        f"{demos.n_demos} demonstrations ({demos.n_demos // task.n_components} per context component), "
        f"N_f = {task.n_basis} per DoF (20 ProMP weights). rho = 0.98 gives **M_f = {res['n_latent']}** "
        f"(explained {ours.dr_.explained_variance_:.3f}); persistent homology gives **K = {res['n_components']}** "
        f"(context weight {h.settings.get('context_weight') if h else 'n/a'}; scan (w, K, decisiveness): "
        f"{[[w, k, round(sc, 3)] for w, k, sc, *_ in h.settings.get('scan', [])] if h else 'n/a'}). "
        "The paper reports M_f = 4 and K = 4. "
        f"Demonstrations per PH cluster by true context component: {purity}.",
        "",
        "Robustness over task seeds (each seed draws its own eps of mu_s2 and its own demonstrations): "
        + ", ".join(f"seed {r['seed']}: M_f = {r['n_latent']}, K = {r['n_components']}" for r in study) + ". "
        f"K = 4 in {sum(r['n_components'] == 4 for r in study)} of {len(study)} seeds. The context components "
        "overlap (std 0.22 rad against 0.73-0.85 rad between the mu_s1), so the actions are told apart mainly by "
        "the latent block; where PH finds fewer components its context-weight scan picked a context-led weight, "
        "under which neighbouring actions chain together.",
        "",
        f"The demonstrations' 20 ProMP weights keep {100 * outside:.2f} % of their (centred) variance outside "
        f"the {ours.n_latent_}-D DR subspace (span of Omega): the demonstrated family (a quadratic through a via "
        "and an end point, plus a small weight jitter) is essentially 4-dimensional.",
        "",
        f"Baselines: rwr_dr = the same DR (M_f = {starts['rwr_dr'].n_latent_}) with K = 1; rwr_gmm = no DR "
        f"(n_latent = {full.n_latent_}, the GMM on [s; omega] up to a rotation), K = {full.gmm_.n_components} by PH "
        "on its own 22-D x; creps_cma = linear-Gaussian policy on [1, s1, s2] in the 20-D weight space, initialised "
        "by least squares on the demonstrations' ProMP weights.",
        "",
    ]


def _settings_section(rec: RunRecord) -> list[str]:
    task, cfg, trials = rec.task, rec.cfg, range(rec.cfg["n_trials"])
    kl_max = {m: (float(max(max(rec.results[m][tr]["kl"]) for tr in trials)) if cfg["n_updates"] else float("nan"))
              for m in METHODS}
    return [
        "## Reward and settings",
        "",
        f"r = -({task.w_goal:g} * goal error + {task.w_angle:g} * arrival-angle error [rad] + {task.w_acc:g} * "
        f"mean squared acceleration); arrival direction = y(1) - y(1 - {task.arrival_window:g}). REPS / C-REPS KL "
        f"bound epsilon = {cfg['epsilon']:g}, forgetting lambda = {FORGETTING:g}, iterative RWR-GMM up to "
        f"{RWR_MAX_ITER} iterations per update. Largest KL(p || uniform) over all updates: "
        + ", ".join(f"{m} {kl_max[m]:.4f}" for m in METHODS) + ".",
        "",
    ]


def _results_table(rec: RunRecord) -> list[str]:
    ms, trials = rec.res["methods"], range(rec.cfg["n_trials"])
    terms = {m: {k: float(np.mean([rec.results[m][tr]["terms"][k] for tr in trials]))
                 for k in ("goal_error", "angle_error", "acceleration")} for m in METHODS}
    lines = ["## Results (Fig. 6)", "",
             "| method | initial reward | final reward (mean ± 95 % CI) | updates to 90 % | final goal error | "
             "final arrival error [deg] | final mean sq. acceleration |",
             "|---|---|---|---|---|---|---|"]
    for m in METHODS:
        u90 = ms[m]["updates_to_90"]
        lines.append(f"| {LABELS[m]} | {rec.curves[m][:, 0].mean():.3f} | {ms[m]['final_mean']:.3f} ± "
                     f"{ms[m]['final_ci']:.3f} | {u90 if u90 is not None else 'never'} | "
                     f"{terms[m]['goal_error']:.3f} | {np.degrees(terms[m]['angle_error']):.1f} | "
                     f"{terms[m]['acceleration']:.2f} |")
    return lines + ["", "Rewards are negative (0 is a perfect insertion). *updates to 90 %*: the first update at "
                    "which the method's trial-mean reward reaches r0 + 0.9 (rF - r0), r0 and rF being our method's "
                    "initial and final trial-mean rewards (one absolute level for every method). The final terms "
                    "are the means over the last batch of rollouts (exploration included).", ""]


def _mixture_health(rec: RunRecord) -> list[str]:
    trials = range(rec.cfg["n_trials"])
    lines = ["## Mixture health", ""]
    for m in ("rwr_gmm_dr", "rwr_gmm_dr_pc", "rwr_gmm"):
        w = np.stack([rec.results[m][tr]["final_weights"] for tr in trials])
        lines.append(f"- {LABELS[m]}: final mixing weights per trial {np.round(w, 2).tolist()}; components below "
                     f"0.02 at the end: {int(np.sum(w < 0.02))} of {w.size}.")
    unsup = {m: float(np.mean([rec.results[m][tr]["unsupported"] for tr in trials]))
             for m in ("rwr_gmm_dr", "rwr_dr", "rwr_gmm", "rwr_gmm_dr_pc")}
    lines.append("- Contexts outside every component's chi-square support (given their most responsible "
                 "component): " + ", ".join(f"{m} {100 * v:.1f} %" for m, v in unsup.items()) + ".")
    lines += _per_component_lines(rec)
    return lines + ["", "The REPS weights of Algorithm 1 compare rollouts across contexts (there is no context "
                    "baseline), so an action whose contexts are harder than the others' (e.g. a larger offset eps "
                    "between its goal angle and its hole orientation) receives less weight at every update; with "
                    "lambda = 0.8 its count N_k decays and the mixture can starve it (rich get richer). Its contexts "
                    "are then served by the neighbouring component's linear conditional. The per-component REPS "
                    "(rwr_gmm_dr_pc, docs/derivations.md section 6b) compares each component's rollouts among "
                    "themselves and keeps their total weight, so N_k follows how often the component acts.", ""]


def _dr_study_section(st: dict) -> list[str]:
    """summary.md's table of the DR study (``drgmm experiment peg --study dr``)."""
    def f(d: dict, digits: int = 3) -> str:
        if d["mean"] is None:
            return "n/a"
        return f"{d['mean']:.{digits}f}" + (f" ± {d['ci']:.{digits}f}" if d["ci"] is not None else "")

    lines = ["## When does DR learn faster? (--study dr)", "",
             f"Wall time {st['wall_seconds']:.1f} s. Per level: the demonstrations' weight variance outside their "
             "dominant 4-D subspace (nominal / measured), per arm M_f and K (4 in every arm), the final reward, the "
             "updates to 90 % "
             "of the arm's own gain (per trial, mean ± 95 % CI) and the paired difference to no DR of the mean "
             "reward over all updates.", "",
             "| outside variance (nominal / measured) | arm | M_f, K | initial reward | final reward | updates to "
             "90 % | mean over updates − no DR | fewer updates to 90 %? | higher over the updates? |",
             "|---|---|---|---|---|---|---|---|---|"]
    for lv in st["levels"]:
        nom = "experiment's" if lv["nominal"] is None else f"{100 * lv['nominal']:g} %"
        for a, v in lv["arms"].items():
            p = lv["paired_vs_no_dr"].get(a)
            mk = lv["models"][a]
            lines.append(f"| {nom} / {100 * lv['measured']:.2f} % | {STUDY_LABELS[a]} | {mk['n_latent']}, "
                         f"{mk['n_components']} | {f(v['initial'])} | {f(v['final'])} | {f(v['updates_to_90'], 1)} "
                         f"| {f(p['mean_over_updates']) if p else '–'} | {p['faster'] if p else '–'} "
                         f"| {p['higher'] if p else '–'} |")
    return lines + ["", "The two verdicts compare each DR arm with no DR, paired by trial: yes / no when the "
                    "difference (of the updates to 90 % of the own gain; of the mean reward over updates 1..n) has "
                    "a 95 % CI on the better / worse side of 0, else tie. Fewer updates to 90 % of a smaller gain "
                    "is no faster learning: read it with the final reward.", ""]


def _per_component_lines(rec: RunRecord) -> list[str]:
    """The per-component REPS against Algorithm 1's global one: paired final and all-update differences."""
    a, b = rec.curves["rwr_gmm_dr_pc"], rec.curves["rwr_gmm_dr"]
    fin, allu = a[:, -1] - b[:, -1], (a[:, 1:] - b[:, 1:]).mean(axis=1)
    st = {m: rec.res["methods"][m]["starved_components"] for m in ("rwr_gmm_dr", "rwr_gmm_dr_pc")}
    return [f"- Per-component vs global REPS (same model, same contexts and policy noise), paired by trial: final "
            f"reward {fin.mean():+.3f} ± {ci95(fin):.3f}, mean over all updates {allu.mean():+.3f} ± "
            f"{ci95(allu):.3f}; starved components (final weight < {STARVED:g}): global {st['rwr_gmm_dr']['total']}, "
            f"per-component {st['rwr_gmm_dr_pc']['total']} of {st['rwr_gmm_dr']['n_components'] * len(a)}."]


def _claims(ms: dict, curves: dict, outside: float, m_dr: int, m_full: int, n_s: int) -> list[str]:
    f = {m: ms[m]["final_mean"] for m in METHODS}
    ci = {m: ms[m]["final_ci"] for m in METHODS}

    def beats(a: str, b: str) -> str:
        if f[a] - ci[a] > f[b] + ci[b]:
            return "yes (CIs separate)"
        if f[a] > f[b]:
            return "higher mean, CIs overlap"
        return "no"

    out = ["1. *A multimodal model is preferable* (final reward): "
           f"ours vs RWR+DR: {beats('rwr_gmm_dr', 'rwr_dr')}; ours vs C-REPS: {beats('rwr_gmm_dr', 'creps_cma')}; "
           f"RWR+GMM vs RWR+DR: {beats('rwr_gmm', 'rwr_dr')}; RWR+GMM vs C-REPS: {beats('rwr_gmm', 'creps_cma')}."]
    u_ours, u_full = ms["rwr_gmm_dr"]["updates_to_90"], ms["rwr_gmm"]["updates_to_90"]
    early = min(10, curves["rwr_gmm_dr"].shape[1] - 1)
    e_ours, e_full = curves["rwr_gmm_dr"][:, early].mean(), curves["rwr_gmm"][:, early].mean()
    # paired by trial (both methods see the same contexts): mean over updates 1..n of ours - no-DR
    diff = (curves["rwr_gmm_dr"][:, 1:] - curves["rwr_gmm"][:, 1:]).mean(axis=1)
    d_mean, d_ci = float(diff.mean()), float(ci95(diff))
    faster = u_ours is not None and (u_full is None or u_ours < u_full) and d_mean - d_ci > 0
    out.append(f"2. *DR learns faster*: updates to reach 90 % of our improvement: ours {u_ours}, RWR+GMM without "
               f"DR {u_full if u_full is not None else 'never'}; mean reward after {early} updates: ours {e_ours:.3f},"
               f" RWR+GMM {e_full:.3f}; mean over all updates of (ours - RWR+GMM), paired by trial: "
               f"{d_mean:+.3f} ± {d_ci:.3f}. "
               + ("Holds." if faster else
                  "Not reproduced: the curves of DR and no-DR coincide within their confidence bands."
                  if abs(d_mean) <= d_ci else
                  "Not reproduced: the model without DR learns faster." if d_mean < 0 else
                  "Partly: DR is ahead on average but reaches the 90 % level later.")
               + ("" if faster else
                  f" Why: the demonstrations keep only {100 * outside:.2f} % of their weight variance outside the DR "
                  f"subspace, so the no-DR mixture explores almost nothing in its {m_full - m_dr} extra dimensions "
                  "and the two models make nearly the same rollouts; the speed of Algorithm 1 is then set by the "
                  "REPS weighting (which compares rollouts across contexts) and lambda, not by the dimension. DR "
                  "still makes each "
                  f"update cheaper ({n_s + m_dr}-D instead of {n_s + m_full}-D mixture)."))
    i_ours, i_full = curves["rwr_gmm_dr"][:, 0].mean(), curves["rwr_gmm"][:, 0].mean()
    out.append(f"3. *DR may start lower* (smaller model): initial reward ours {i_ours:.3f}, RWR+GMM {i_full:.3f}: "
               + ("DR starts lower here too." if i_ours < i_full else
                  "DR does not start lower here (the DR subspace loses nothing the reward needs)."))
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line: run the peg experiment.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default sys.argv).

    Returns
    -------
    int
        Exit status.
    """
    ap = argparse.ArgumentParser(description="peg-insertion experiment (paper Sec. V-C, Figs. 6-7)")
    ap.add_argument("--out", default="build/peg")
    ap.add_argument("--quick", action="store_true", help="2 trials x 15 updates x 50 samples")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    res = run(args.out, quick=args.quick, seed=args.seed, n_workers=args.workers)
    print(json.dumps({k: v for k, v in res.items() if k != "methods"}))
    for m, v in res["methods"].items():
        print(f"{m:11s} final {v['final_mean']:.3f} ± {v['final_ci']:.3f}  updates_to_90 {v['updates_to_90']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
