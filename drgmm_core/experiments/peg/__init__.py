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

The package: :mod:`.settings` (the methods and every learning setting), :mod:`.baseline` (C-REPS + CMA),
:mod:`.runner` (models, trials, jobs, the experiment and the DR study), :mod:`.statistics` (the figures of merit),
:mod:`.report` (figures and summary.md); ``python -m drgmm_core.experiments.peg`` runs it (:mod:`.__main__`).
"""
