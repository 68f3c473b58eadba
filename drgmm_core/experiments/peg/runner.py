"""The peg experiment's runner: Algorithm 2's models, Algorithm 1's trials (ours and the baselines), the jobs on
worker processes, the experiment and the DR study."""

from __future__ import annotations

import copy
import json
import os
import sys
import time
from concurrent.futures import as_completed
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import DrgmmInputError
from ...model.demos import DemoSet
from ...model.drgmm import DrGmmModel
from ...model.promp import ProMP, decode
from ...tasks.peg import (N_DOFS, PegTask, make_demos, make_task, peg_rewards, reward_terms, variance_outside,
                          with_outside_variance)
from .baseline import CRepsCma
from .report import RunRecord, plot_dr_study, plot_final_trajectories, plot_learning_curves, write_summary
from .settings import (EPSILON, FORGETTING, FULL, METHODS, MODEL_SETTINGS, ON_UNSUPPORTED, QUICK,
                       QUICK_STUDY_LEVELS, REPS, RWR_MAX_ITER, SAME_AS, STUDY_ARMS, STUDY_K, STUDY_LABELS,
                       STUDY_LEVELS, STUDY_METHOD, UNSUPPORTED)
from .statistics import method_statistics, outside_span, study_statistics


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
        from ...threads import worker_pool

        with worker_pool(n_workers) as ex:
            for f in as_completed([ex.submit(_run_one, j) for j in jobs]):
                record(*f.result())
    else:
        for j in jobs:
            record(*_run_one(j))
    bar.close()
    return results, job_seconds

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
                     "outside_omega": {a: outside_span(W, models[a].dr_.omega_) for a in STUDY_ARMS},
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

