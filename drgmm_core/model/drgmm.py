"""DrGmmModel: Algorithm 2 (build the model from demonstrations) and one step of Algorithm 1 (learn from
experience), with GMR-based action selection and the model file format.

Joint variable x = [s; nu] (context first), as in eq. (14).
"""

from __future__ import annotations

import copy
import datetime as _dt
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import __version__
from .demos import REFERENCE_KEY, DemoSet
from ..errors import DrgmmInputError, ModelFormatError
from ..settings import requires, setting, settings_class
from .fileio import atomic_write_npz, read_npz
from .homology import HomologyResult, PersistentHomologyCounter
from .mixture import GMM
from .credit import CREDIT_MODES, RewardTerm, check_terms, credited_terms, feature_matrix, feature_rows
from .policy_search import (per_component_reps_weights, reps_weights, rwr_credit_intercept_update, rwr_gmm_update,
                            rwr_intercept_update, tempered_weights)
from .promp import (BasisSettings, decode, decoding_matrix, latent_decoding_matrix, observation_matrices,
                    segment_statistics)
from .reduction import DRProMP
from .regression import Conditioned, GMRPolicy

MODEL_KIND = "drgmm-model"
#: the REPS variants of :meth:`DrGmmModel.update`: one REPS over all rollouts (Algorithm 1) or one per component
REPS_MODES = ("global", "per_component")
#: what DrGmmModel.update re-estimates: the whole joint GMM (Algorithm 1) or the conditional means only
UPDATE_SCOPES = ("joint", "conditional_mean")
FORMAT_VERSION = 1


@settings_class(rules=[requires("credit", "terms", "scope", "conditional_mean")])
class UpdateSettings:
    """The options of one policy update, :meth:`DrGmmModel.update` (``UpdateSettings.TABLE``; the learner's and the
    ``drgmm update`` options are these)."""

    forgetting: float = setting(0.8, "Factor on the old model's counts in the RWR-GMM update, lambda of eq. (29) "
                                "(1: never forget the demonstrations).", range=(0.0, 1.0), closed="right")
    epsilon: float = setting(0.5, "KL bound of the REPS weights (larger: greedier updates).", range=(0.0, 100.0),
                             closed="right")
    max_iter: int = setting(100, "Iterations of the iterative RWR-GMM.", range=(1, 10000))
    reps: str = setting("global", "REPS of the update: global = one over the batch (Algorithm 1), per_component = "
                        "one per mixture component over the rollouts it produced (a component's rollouts are "
                        "compared among themselves; docs/derivations.md 6b).", choices=REPS_MODES)
    min_rollouts: int = setting(2, "per_component only: a component with fewer rollouts is not compared (its "
                                "rollouts keep weight 1).", range=(1, 1000000))
    scope: str = setting("joint", "What an update re-estimates: joint = every component's weight, mean and "
                         "covariance over [context; latent] (Algorithm 1), conditional_mean = only the components' "
                         "latent intercepts (batches smaller than the joint dimension; docs/learning.md).",
                         choices=UPDATE_SCOPES)
    credit: str = setting("episode", "How rewards are credited: episode = each rollout by its whole reward "
                          "(Algorithm 1), terms = each reward term to the part of the motion it measured (needs "
                          "scope conditional_mean and rewards that carry their terms; docs/learning.md).",
                          choices=CREDIT_MODES)


@dataclass
class ConditionResult:
    """The GMR answer for one context (eqs. 15-18 and the support test of :mod:`.regression`).

    Attributes
    ----------
    responsibilities : ndarray, shape (K,)
        h_k(s), eq. (18).
    in_support : bool
        Whether any component supports the context.
    component : int or None
        The most responsible supporting component; None = no action.
    latent_mean : ndarray, shape (M_f,) or None
        mu_k(s) of ``component``; None when not in support.
    means : ndarray, shape (K, M_f)
        mu_k(s) of every component.
    covariances : ndarray, shape (K, M_f, M_f)
        Sigma_k|s.
    support : bool ndarray, shape (K,)
        Which components support the context.
    mahalanobis2 : ndarray, shape (K,)
        Squared Mahalanobis distances of the context to the components' context marginals.
    """

    responsibilities: np.ndarray
    in_support: bool
    component: int | None
    latent_mean: np.ndarray | None
    means: np.ndarray
    covariances: np.ndarray
    support: np.ndarray
    mahalanobis2: np.ndarray


@dataclass
class Sample:
    """One draw nu ~ p(nu | s): its component k, the latent (M_f,) and its trajectory (T, d).

    Attributes
    ----------
    component : int
        The GMM component k the draw came from.
    latent : (M_f,) array
        The latent weights nu.
    trajectory : (T, d) array
        The decoded trajectory.
    """

    component: int
    latent: np.ndarray
    trajectory: np.ndarray


class DrGmmModel:
    """GMM over x = [context s; latent ProMP weights nu] with DR-ProMP decoding (Algorithms 1 and 2).

    Parameters
    ----------
    n_basis : int
        N_f Gaussians per DoF.
    rho : float
        Fraction of the squared singular values kept by eq. (30) when ``n_latent`` is None.
    n_latent : int, optional
        A fixed M_f.
    n_components : int or "auto"
        K, or ``"auto"``: persistent homology (:class:`PersistentHomologyCounter`).
    seed : int
        k-means++ seed (used when K is fixed).
    reg_covar : float
        GMM covariance regularisation, relative to the variance of each dimension of x.
    support_level : float
        Chi-square level of the GMR support test.
    min_cluster_size : int
        Persistent homology: demonstrations a cluster needs.
    context_weight : float or "auto"
        Persistent homology: weight of the context block.
    width_factor : float
        Basis width in centre spacings.
    dr_max_iter, gmm_max_iter : int
        EM iterations of the DR-ProMP and of the GMM.

    Attributes
    ----------
    basis_ : BasisSettings
    dr_ : DRProMP
        The reduction; ``dr_.omega_`` (d N_f, M_f) is Omega.
    gmm_ : GMM
        The joint mixture over [s; nu], D = n_s + M_f; ``gmm_.weights`` are the mixing weights pi_k.
    counts_ : ndarray, shape (K,)
        N_k, the (reward-weighted) sample counts of the components (pseudo-counts of Algorithm 1).
    n_context_, n_dofs_, n_latent_ : int
        n_s, d, M_f.
    dof_names_, context_names_ : list of str
    context_min_, context_max_ : ndarray, shape (n_s,)
        The range of the contexts seen (demonstrations and rollouts).
    reg_vector_ : ndarray, shape (D,)
        The absolute covariance regularisation.
    homology_ : HomologyResult or None
        The persistent-homology result when K was chosen by it.
    component_rule_ : str
        ``"persistent-homology"`` or ``"fixed"``.
    training_x_ : ndarray, shape (N_d, D)
        The demonstrations' [s; nu].
    version_ : int
        0 after ``fit``, + 1 per ``update``.
    provenance_ : dict
    last_update_ : dict
        After ``update``: REPS eta and KL, RWR iterations, mean reward.
    """

    def __init__(self, n_basis: int = 10, rho: float = 0.98, n_latent: int | None = None,
                 n_components: int | str = "auto", seed: int = 0, reg_covar: float = 1e-3,
                 support_level: float = 0.999, min_cluster_size: int = 3, context_weight: float | str = "auto",
                 width_factor: float = 1.0, dr_max_iter: int = 100, gmm_max_iter: int = 200) -> None:
        self.n_basis = int(n_basis)
        self.rho = float(rho)
        self.n_latent = None if n_latent is None else int(n_latent)
        if not (n_components == "auto" or (isinstance(n_components, (int, np.integer)) and n_components >= 1)):
            raise DrgmmInputError(f"n_components must be 'auto' or an integer >= 1, got {n_components!r}")
        self.n_components = n_components if n_components == "auto" else int(n_components)
        self.seed = int(seed)
        self.reg_covar = float(reg_covar)
        self.support_level = float(support_level)
        self.min_cluster_size = int(min_cluster_size)
        self.context_weight = context_weight if context_weight == "auto" else float(context_weight)
        self.width_factor = float(width_factor)
        self.dr_max_iter = int(dr_max_iter)
        self.gmm_max_iter = int(gmm_max_iter)
        self.version_ = 0
        self._decoders: dict[int, np.ndarray] = {}

    # ================================================================= Algorithm 2
    def fit(self, demos: DemoSet) -> "DrGmmModel":
        """Algorithm 2: PCA -> EM for Omega -> nu_j (eq. 31) -> persistent homology -> GMM on [s; nu].

        Parameters
        ----------
        demos : DemoSet
            The demonstrations and their contexts.

        Returns
        -------
        DrGmmModel
            self, fitted.
        """
        if not isinstance(demos, DemoSet):
            raise DrgmmInputError("fit expects a DemoSet")
        self.basis_ = BasisSettings(self.n_basis, self.width_factor)
        stats = segment_statistics(self.basis_, demos.trajectories)
        self.dr_ = DRProMP(self.basis_, n_latent=self.n_latent, rho=self.rho, max_iter=self.dr_max_iter)
        self.dr_.fit(demos.trajectories, stats=stats)
        self._decoders = {}
        nu = self.dr_.latents_
        x = np.hstack([demos.contexts, nu])
        self.n_context_ = demos.n_context
        self.n_dofs_ = demos.n_dofs
        self.dof_names_ = list(demos.dof_names)
        self.context_names_ = list(demos.context_names)
        self.context_min_ = demos.contexts.min(axis=0)
        self.context_max_ = demos.contexts.max(axis=0)
        self.n_demos_ = demos.n_demos
        self.reg_vector_ = self.reg_covar * np.maximum(x.var(axis=0), 1e-12)
        self.homology_: HomologyResult | None = None
        if self.n_components == "auto":
            self.homology_ = PersistentHomologyCounter(self.min_cluster_size, self.context_weight).fit(
                x, self.n_context_)
            k = self.homology_.n_components
            init: Any = self.homology_.labels
            rule = "persistent-homology"
        else:
            k = int(self.n_components)
            if k > len(x):
                raise DrgmmInputError(f"n_components={k} exceeds the {len(x)} demonstrations")
            init = "kmeans++"
            rule = "fixed"
        gmm = GMM(n_components=k, reg_covar=self.reg_vector_, max_iter=self.gmm_max_iter,
                  random_state=self.seed)
        gmm.fit(x, init=init)
        self.gmm_ = gmm
        self.component_rule_ = rule
        self.counts_ = gmm.responsibilities(x).sum(axis=0)  # N_k^0 of Algorithm 1
        self.training_x_ = x
        self.provenance_ = {"created": _now(), "drgmm_version": __version__, "source": "fit",
                            "n_demos": demos.n_demos}
        if demos.orientation_reference is not None:  # what the policy decodes the pose vectors with
            self.provenance_[REFERENCE_KEY] = [float(v) for v in demos.orientation_reference.reshape(-1)]
        self.version_ = 0
        self._policy = None
        return self

    # ============================================================ using the model
    @property
    def policy(self) -> GMRPolicy:
        """The GMR policy p(nu | s) of the fitted mixture (built once, then cached)."""
        if getattr(self, "_policy", None) is None:
            self._policy = GMRPolicy(self.gmm_, self.n_context_, self.support_level)
        return self._policy

    @property
    def n_latent_(self) -> int:
        """Latent dimension M_f (columns of Omega)."""
        return self.dr_.omega_.shape[1]

    def _check_context(self, context: np.ndarray) -> np.ndarray:
        s = np.asarray(context, float)
        if s.ndim == 0:
            s = s.reshape(1)
        if s.shape[-1] != self.n_context_:
            raise DrgmmInputError(f"context must have {self.n_context_} values "
                                  f"({', '.join(self.context_names_)}), got {s.shape[-1]}")
        if not np.all(np.isfinite(s)):
            raise DrgmmInputError("context contains NaN or infinite values")
        return s

    def condition(self, context: np.ndarray) -> ConditionResult:
        """GMR on one context: eqs. (15)-(18) plus the support test.

        Parameters
        ----------
        context : ndarray, shape (n_s,)

        Returns
        -------
        ConditionResult
        """
        s = self._check_context(context).reshape(1, -1)
        c = self.policy.condition(s)
        comp = int(c.component[0])
        return ConditionResult(responsibilities=c.responsibilities[0], in_support=comp >= 0,
                               component=comp if comp >= 0 else None,
                               latent_mean=c.means[0, comp] if comp >= 0 else None, means=c.means[0],
                               covariances=c.covariances, support=c.in_support[0],
                               mahalanobis2=c.mahalanobis2[0])

    def condition_batch(self, contexts: np.ndarray) -> Conditioned:
        """Batched GMR (``GMRPolicy.condition``).

        Parameters
        ----------
        contexts : ndarray, shape (B, n_s)

        Returns
        -------
        Conditioned
            Responsibilities (B, K), conditional means (B, K, M_f), the support test; ``Conditioned.sample`` draws.
        """
        return self.policy.condition(self._check_context(contexts).reshape(-1, self.n_context_))

    def sample(self, context: np.ndarray, n: int = 1, seed: int | None = None, n_steps: int = 100,
               component: str = "sample") -> list[Sample]:
        """n samples nu ~ p(nu | s) with their trajectories (``Conditioned.sample``).

        Parameters
        ----------
        context : ndarray, shape (n_s,)
        n : int
            Draws, >= 1.
        seed : int, optional
        n_steps : int
            T of the trajectories.
        component : {"sample", "max"}
            Draw the component from h_k(s) (restricted to the supporting ones) or take the most responsible one.

        Returns
        -------
        list of Sample
            Empty when the context has no action.
        """
        s = self._check_context(context).reshape(1, -1)
        if n < 1:
            raise DrgmmInputError("n must be >= 1")
        nu, comps = self.policy.sample(s, n, seed, component)
        out = []
        for i in range(n):
            if comps[0, i] < 0:
                continue
            out.append(Sample(int(comps[0, i]), nu[0, i], self.trajectory(nu[0, i], n_steps)))
        return out

    def decoder(self, n_steps: int = 100) -> np.ndarray:
        """The one latent -> trajectory map: y_t = D[t] @ nu (eq. 4 with omega = Omega nu).

        Parameters
        ----------
        n_steps : int
            T, phase points ``phase(n_steps)``.

        Returns
        -------
        D : ndarray, shape (T, d, M_f)
            Read-only, cached per ``n_steps`` (the model's Omega never changes after ``fit`` / ``load``);
            ``promp.decode(D, nu)`` decodes a batch (:func:`promp.latent_decoding_matrix`).
        """
        n = int(n_steps)
        D = self._decoders.get(n)
        if D is None:
            D = latent_decoding_matrix(decoding_matrix(self.basis_, self.n_dofs_, n), self.dr_.omega_)
            self._decoders[n] = D
        return D

    def trajectory(self, latent: np.ndarray, n_steps: int = 100) -> np.ndarray:
        """y_t = Psi_t^T Omega nu (eq. 4) on a phase grid.

        Parameters
        ----------
        latent : ndarray, shape (..., M_f)
        n_steps : int

        Returns
        -------
        ndarray, shape (..., n_steps, d)
        """
        nu = np.asarray(latent, float)
        if nu.shape[-1] != self.n_latent_:
            raise DrgmmInputError(f"latent must have {self.n_latent_} values, got {nu.shape[-1]}")
        return decode(self.decoder(n_steps), nu)

    def latents(self, trajectories: list[np.ndarray]) -> np.ndarray:
        """Latent weights of trajectories by eq. (31): (N, M_f).

        Parameters
        ----------
        trajectories : list of (N_j, d) arrays
            The trajectories.

        Returns
        -------
        (N, M_f) array
            Their latent weights nu.
        """
        return self.dr_.latents(trajectories)

    # ============================================================ Algorithm 1 step
    def update(self, contexts: np.ndarray, latents: np.ndarray, rewards: np.ndarray, forgetting: float = 0.8,
               epsilon: float = 0.5, max_iter: int = 100, reps: str = "global",
               components: np.ndarray | None = None, min_rollouts: int = 2, scope: str = "joint",
               credit: str = "episode", terms: list[list[RewardTerm]] | None = None,
               motion_times: list[np.ndarray] | None = None) -> "DrGmmModel":
        """One policy update (Algorithm 1, lines 7-11): REPS sample weights d_j from the rewards, then the iterative
        RWR-GMM with the old model as prior (counts multiplied by ``forgetting``).

        Parameters
        ----------
        contexts : ndarray, shape (N, n_s)
        latents : ndarray, shape (N, M_f)
            The nu_j of the rollouts.
        rewards : ndarray, shape (N,)
        forgetting, epsilon, max_iter, reps, min_rollouts, scope, credit
            The update's options, declared and checked by :class:`UpdateSettings`. per_component REPS:
            :func:`per_component_reps_weights`; scope conditional_mean:
            :func:`~drgmm_core.model.policy_search.rwr_intercept_update`; credit by terms:
            :func:`~drgmm_core.model.policy_search.rwr_credit_intercept_update` at the REPS temperature of the
            whole reward, the counts growing as with the episode's weights (docs/derivations.md 6b, 6d).
        components : int ndarray, shape (N,), optional
            per_component or conditional_mean: the component each rollout was drawn from; -1 (or None for all) =
            unknown, then the old model's most probable component given x_j = [s_j; nu_j].
        terms : list of N lists of RewardTerm, optional
            terms only: every rollout's reward terms (summing to its reward, the same names in each).
        motion_times : list of N arrays, optional
            terms only: each rollout's motion times (s from the trajectory's first point of the decoded motion's
            points, :func:`~drgmm_core.model.credit.term_phase`); None or an empty array: unknown, its terms cover
            the whole motion.

        Returns
        -------
        DrGmmModel
            A new model with version + 1 and ``last_update_``; this one is left untouched.
        """
        opts = UpdateSettings(forgetting=forgetting, epsilon=epsilon, max_iter=max_iter, reps=reps,
                              min_rollouts=min_rollouts, scope=scope, credit=credit)
        forgetting, epsilon, max_iter, reps = opts.forgetting, opts.epsilon, opts.max_iter, opts.reps
        min_rollouts, scope, credit = opts.min_rollouts, opts.scope, opts.credit
        S, V, R = self._check_rollouts(contexts, latents, rewards)
        x = np.hstack([S, V])
        # the rollouts' components, once, where an option credits them (the posterior fills in the unknown ones)
        comp = self._rollout_components(x, components) if reps == "per_component" or scope != "joint" else None
        d, info = self._reps_weights(R, epsilon, reps, comp, min_rollouts)
        if scope == "joint":
            gmm, counts, report = rwr_gmm_update(self.gmm_, self.counts_, x, d, forgetting,
                                                 max_iter=max_iter, reg_covar=self.reg_vector_)
        elif credit == "terms":
            gmm, counts, report = self._credit_update(x, d, R, comp, info["eta"], terms, motion_times, forgetting)
            info["credited_terms"] = report["credited_terms"]
        else:
            gmm, counts, report = rwr_intercept_update(self.gmm_, self.counts_, self.n_context_, x, d, comp,
                                                       forgetting)
        new = copy.copy(self)
        new.gmm_ = gmm
        new.counts_ = counts
        new._policy = None
        new.version_ = self.version_ + 1
        new.context_min_ = np.minimum(self.context_min_, S.min(axis=0))
        new.context_max_ = np.maximum(self.context_max_, S.max(axis=0))
        new.provenance_ = dict(self.provenance_, updated=_now(), source="update", n_rollouts=int(len(R)),
                               forgetting=float(forgetting), epsilon=float(epsilon),
                               **({} if reps == "global" else {"reps": reps}),
                               **({} if scope == "joint" else {"scope": scope}),
                               **({} if credit == "episode" else {"credit": credit}))
        new.last_update_ = dict(info, n_iter=report["n_iter"], mean_reward=float(R.mean()))
        return new

    def _credit_update(self, x: np.ndarray, d: np.ndarray, R: np.ndarray, comp: np.ndarray, eta, terms,
                       motion_times, forgetting: float) -> tuple[GMM, np.ndarray, dict]:
        """:meth:`update` with credit by terms: the credited terms, their weights at the whole reward's REPS
        temperature ``eta`` (one, or one per component), their feature matrices, the composite intercept update;
        the report adds ``credited_terms`` (their names)."""
        n = len(R)
        if terms is None or len(terms) != n:
            raise DrgmmInputError(f"credit by terms needs the reward terms of all {n} rollouts")
        times = [np.zeros(0)] * n if motion_times is None else list(motion_times)
        credited = credited_terms([check_terms(ts, float(r)) for ts, r in zip(terms, R)], times)
        eta = np.asarray([np.inf if e is None else e for e in np.atleast_1d(eta)], float)

        def decode_at(z: np.ndarray) -> np.ndarray:
            return latent_decoding_matrix(observation_matrices(self.basis_, self.n_dofs_, z), self.dr_.omega_)

        weights = [tempered_weights(ct.rewards, eta, None if len(eta) == 1 else comp) for ct in credited]
        feats = []
        for ct in credited:
            rows = feature_rows(ct.feature, self.dof_names_)
            feats.append([feature_matrix(decode_at, tuple(p), rows) for p in ct.phases])
        gmm, counts, rep = rwr_credit_intercept_update(self.gmm_, self.counts_, self.n_context_, x, d, comp,
                                                       weights, feats, forgetting)
        rep["credited_terms"] = [ct.name for ct in credited]
        return gmm, counts, rep

    def _check_rollouts(self, contexts: np.ndarray, latents: np.ndarray, rewards: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rollouts of :meth:`update` as arrays S (N, n_s), V (N, M_f), R (N,), checked against the model."""
        S = np.atleast_2d(np.asarray(contexts, float))
        V = np.atleast_2d(np.asarray(latents, float))
        R = np.asarray(rewards, float).reshape(-1)
        if S.shape[1] != self.n_context_:
            raise DrgmmInputError(f"rollout contexts must have {self.n_context_} columns, got {S.shape[1]}")
        if V.shape[1] != self.n_latent_:
            raise DrgmmInputError(f"rollout latents must have {self.n_latent_} columns, got {V.shape[1]}")
        if not len(S) == len(V) == len(R):
            raise DrgmmInputError(f"rollouts disagree in length: {len(S)} contexts, {len(V)} latents, "
                                  f"{len(R)} rewards")
        for name, a in (("contexts", S), ("latents", V), ("rewards", R)):
            if not np.all(np.isfinite(a)):
                raise DrgmmInputError(f"rollout {name} contain NaN or infinite values")
        return S, V, R

    def _rollout_components(self, x: np.ndarray, components: np.ndarray | None) -> np.ndarray:
        """The component of each rollout (N,): the given one, or for -1 (all when None) the old model's most
        probable component given x_j = [s_j; nu_j]."""
        K = self.gmm_.n_components
        c = np.full(len(x), -1) if components is None else np.asarray(components).reshape(-1)
        if len(c) != len(x) or not np.issubdtype(c.dtype, np.integer) or np.any((c < -1) | (c >= K)):
            raise DrgmmInputError(f"components must be {len(x)} integers in [-1, {K})")
        unknown = c < 0
        if np.any(unknown):  # the old model's posterior over the components given x_j
            c = c.copy()
            c[unknown] = np.argmax(self.gmm_.log_joint(x[unknown]), axis=1)
        return c

    def _reps_weights(self, R: np.ndarray, epsilon: float, reps: str, components: np.ndarray | None,
                      min_rollouts: int) -> tuple[np.ndarray, dict[str, Any]]:
        """The sample weights d (N,) of :meth:`update` and what ``last_update_`` reports about them
        (``components``: the rollouts' resolved components, for per_component)."""
        if reps == "global":
            res = reps_weights(R, epsilon)
            return res.sample_weights, {"eta": res.eta, "kl": res.kl}  # the keys of Algorithm 1's update
        res = per_component_reps_weights(R, components, self.gmm_.n_components, epsilon, min_rollouts)
        return res.sample_weights, {
            "reps": reps, "eta": [None if np.isnan(e) else float(e) for e in res.eta], "kl": res.total_kl,
            "kl_components": res.kl.tolist(), "rollouts_per_component": res.counts.tolist(),
            "compared_components": res.compared.tolist()}

    # ============================================================ file format
    def save(self, path: str | os.PathLike) -> None:
        """One ``.npz`` of arrays plus a JSON metadata entry, written atomically.

        Parameters
        ----------
        path : str or PathLike
            The model file to write.
        """
        self._require_fitted()
        arrays = {
            "omega": self.dr_.omega_, "mu_nu": self.dr_.mu_nu_, "sigma_nu": self.dr_.sigma_nu_,
            "sigma_y": self.dr_.sigma_y_, "singular_values": self.dr_.singular_values_,
            "dr_log_likelihood": np.asarray(self.dr_.log_likelihood_),
            "dr_floor_y": np.asarray(self.dr_.floor_y_), "dr_floor_nu": np.asarray(self.dr_.floor_nu_),
            "gmm_weights": self.gmm_.weights, "gmm_means": self.gmm_.means,
            "gmm_covariances": self.gmm_.covariances, "counts": self.counts_,
            "reg_vector": self.reg_vector_, "context_min": self.context_min_, "context_max": self.context_max_,
            "training_x": self.training_x_,
        }
        if self.dr_.ridge_y_ is not None:  # (None: loaded from a file written before the prior was saved)
            arrays["dr_ridge_y"] = np.asarray(self.dr_.ridge_y_)
        if self.homology_ is not None:
            arrays["barcode"] = self.homology_.barcode
            arrays["ph_clusters"] = self.homology_.clusters
            arrays["ph_labels"] = self.homology_.labels
        meta = {
            "kind": MODEL_KIND, "format_version": FORMAT_VERSION, "version": int(self.version_),
            "settings": self.get_params(),
            "dims": {"n_dofs": self.n_dofs_, "n_basis": self.n_basis, "n_latent": self.n_latent_,
                     "n_context": self.n_context_, "n_components": self.gmm_.n_components},
            "dof_names": self.dof_names_, "context_names": self.context_names_,
            "basis": {"n_basis": self.basis_.n_basis, "width_factor": self.basis_.width_factor,
                      "margin": self.basis_.margin},
            "explained_variance": self.dr_.explained_variance_,
            "component_rule": self.component_rule_,
            "homology": self.homology_.to_dict() if self.homology_ is not None else None,
            "provenance": self.provenance_, "n_demos": self.n_demos_,
            "last_update": getattr(self, "last_update_", None),
        }
        atomic_write_npz(path, arrays, meta)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "DrGmmModel":
        """Read a model file written by :meth:`save`, checking its kind, format version and arrays.

        Parameters
        ----------
        path : str or PathLike
            The model file.

        Returns
        -------
        DrGmmModel
            The fitted model.
        """
        arrays, meta = read_npz(path, "model")
        where = f"model {path}"
        kind = meta.get("kind")
        if kind != MODEL_KIND:
            raise ModelFormatError(f"{where}: not a drgmm model (kind={kind!r})")
        ver = meta.get("format_version")
        if not isinstance(ver, int):
            raise ModelFormatError(f"{where}: corrupt metadata (format_version={ver!r})")
        if ver > FORMAT_VERSION:
            raise ModelFormatError(f"{where}: format version {ver} is newer than this drgmm supports "
                                   f"({FORMAT_VERSION}); upgrade drgmm")
        need = ["omega", "mu_nu", "sigma_nu", "sigma_y", "gmm_weights", "gmm_means", "gmm_covariances",
                "counts", "reg_vector", "context_min", "context_max"]
        missing = [k for k in need if k not in arrays]
        if missing:
            raise ModelFormatError(f"{where}: missing arrays {', '.join(missing)}")
        try:
            settings = dict(meta["settings"])
            m = cls(**settings)
            basis = meta["basis"]
            m.basis_ = BasisSettings(int(basis["n_basis"]), float(basis["width_factor"]), float(basis["margin"]))
            dims = meta["dims"]
            m.n_dofs_, m.n_context_ = int(dims["n_dofs"]), int(dims["n_context"])
            m.dof_names_, m.context_names_ = list(meta["dof_names"]), list(meta["context_names"])
            m.dr_ = dr = _dr_from_arrays(m, arrays, meta)
            if dr.omega_.shape != (m.n_dofs_ * m.basis_.n_basis, int(dims["n_latent"])):
                raise ModelFormatError(f"{where}: omega has shape {dr.omega_.shape}, metadata disagrees")
            m.reg_vector_ = arrays["reg_vector"].astype(float)
            # the stored parameters exactly (no renormalisation), so that a save -> load round trip is exact
            m.gmm_ = GMM(arrays["gmm_weights"], arrays["gmm_means"], arrays["gmm_covariances"],
                         reg_covar=m.reg_vector_, max_iter=m.gmm_max_iter, random_state=m.seed, normalize=False)
            if m.gmm_.n_dims != m.n_context_ + dr.n_latent_:
                raise ModelFormatError(f"{where}: GMM dimension {m.gmm_.n_dims} != n_context + n_latent")
            m.counts_ = arrays["counts"].astype(float)
            m.context_min_, m.context_max_ = arrays["context_min"], arrays["context_max"]
            m.training_x_ = arrays.get("training_x", np.zeros((0, m.gmm_.n_dims)))
            m.component_rule_ = meta["component_rule"]
            m.n_demos_ = int(meta.get("n_demos", 0))
            m.provenance_ = dict(meta.get("provenance", {}))
            m.version_ = int(meta.get("version", 0))
            if meta.get("last_update") is not None:
                m.last_update_ = meta["last_update"]
            m.homology_ = _homology_from_arrays(arrays, meta)
            m._policy = None
        except ModelFormatError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFormatError(f"{where}: inconsistent contents ({type(exc).__name__}: {exc})") from None
        return m

    # ============================================================ misc
    def get_params(self) -> dict[str, Any]:
        """The constructor's settings (what a model file records).

        Returns
        -------
        dict
        """
        return {"n_basis": self.n_basis, "rho": self.rho, "n_latent": self.n_latent,
                "n_components": self.n_components, "seed": self.seed, "reg_covar": self.reg_covar,
                "support_level": self.support_level, "min_cluster_size": self.min_cluster_size,
                "context_weight": self.context_weight, "width_factor": self.width_factor,
                "dr_max_iter": self.dr_max_iter, "gmm_max_iter": self.gmm_max_iter}

    def _require_fitted(self) -> None:
        if not hasattr(self, "gmm_"):
            raise DrgmmInputError("the model is not fitted")

    def summary(self) -> dict[str, Any]:
        """The fields of ``drgmm inspect``.

        Returns
        -------
        dict
            JSON-ready fields: sizes, names, context range, explained variance, component rule, weights, counts.
        """
        self._require_fitted()
        return {
            "format_version": FORMAT_VERSION, "version": int(self.version_), "n_dofs": self.n_dofs_,
            "n_basis": self.n_basis, "n_params": self.n_dofs_ * self.n_basis, "n_latent": self.n_latent_,
            "n_context": self.n_context_, "n_components": self.gmm_.n_components,
            "dof_names": self.dof_names_, "context_names": self.context_names_,
            "context_min": self.context_min_.tolist(), "context_max": self.context_max_.tolist(),
            "explained_variance": self.dr_.explained_variance_, "component_rule": self.component_rule_,
            "weights": self.gmm_.weights.tolist(), "counts": self.counts_.tolist(),
            "provenance": self.provenance_, "support_level": self.support_level,
        }


def _dr_from_arrays(m: DrGmmModel, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> DRProMP:
    """The fitted DRProMP of a model file (``m`` has its settings, basis and dimensions already)."""
    dr = DRProMP(m.basis_, n_latent=m.n_latent, rho=m.rho)
    dr.n_dofs_ = m.n_dofs_
    dr.omega_, dr.mu_nu_ = arrays["omega"].astype(float), arrays["mu_nu"].astype(float)
    dr.sigma_nu_, dr.sigma_y_ = arrays["sigma_nu"].astype(float), arrays["sigma_y"].astype(float)
    dr.singular_values_ = arrays.get("singular_values", np.zeros(0))
    dr.log_likelihood_ = list(arrays.get("dr_log_likelihood", np.zeros(0)))
    # the fit's prior and floors; a file from before they were saved does not know its prior (None: a penalised
    # log-likelihood of it raises rather than silently leaving the prior out)
    dr.ridge_y_ = float(arrays["dr_ridge_y"]) if "dr_ridge_y" in arrays else None
    dr.floor_y_ = float(arrays.get("dr_floor_y", 0.0))
    dr.floor_nu_ = float(arrays.get("dr_floor_nu", 0.0))
    dr.explained_variance_ = float(meta["explained_variance"])
    dr.n_latent_ = dr.omega_.shape[1]
    return dr


def _homology_from_arrays(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> HomologyResult | None:
    """The persistent-homology result of a model file, None when K was fixed."""
    h = meta.get("homology")
    if h is None or "barcode" not in arrays:
        return None
    return HomologyResult(
        barcode=arrays["barcode"], clusters=arrays["ph_clusters"], n_components=int(h["n_components"]),
        threshold=float(h["threshold"]), filtration_scale=float(h["filtration_scale"]), labels=arrays["ph_labels"],
        l_max=float(h["l_max"]),
        settings={k: h[k] for k in ("min_cluster_size", "context_weight", "context_weight_rule", "scan", "scaling")
                  if k in h})


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
