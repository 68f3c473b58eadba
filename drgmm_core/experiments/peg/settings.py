"""The peg experiment's methods and every learning setting (declared once; the package docstring explains them)."""

from __future__ import annotations

from ...tasks.peg import FAMILY_DIM

METHODS = ("rwr_gmm_dr", "rwr_dr", "rwr_gmm", "creps_cma", "rwr_gmm_dr_pc")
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

#: Algorithm 2's settings of each RWR model (besides n_basis = N_f and the seed); K by persistent homology unless
#: given. No DR: M_f = d N_f and no EM refinement (Omega stays the orthonormal PCA basis, so nu is the ProMP weight
#: vector rotated; the EM of Omega is not identifiable when M_f exceeds the data's dimension and degenerates).
#: rwr_gmm_dr_mf4 (the DR study only): M_f fixed at the demonstrated family's dimension instead of eq. (30).
MODEL_SETTINGS = {"rwr_gmm_dr": {"rho": 0.98}, "rwr_dr": {"rho": 0.98, "n_components": 1},
                  "rwr_gmm": {"n_latent": "all", "dr_max_iter": 0},
                  "rwr_gmm_dr_mf4": {"n_latent": FAMILY_DIM}}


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
