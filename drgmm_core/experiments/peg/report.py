"""The peg experiment's report: Figs. 6 and 7, the DR study's figure and summary.md."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...model.demos import DemoSet
from ...model.drgmm import DrGmmModel
from ...model.promp import ProMP, decode, phase
from ...tasks.peg import PegTask, reward_terms
from ..confidence import ci95
from .settings import FORGETTING, METHODS, RWR_MAX_ITER, STARVED, STUDY_ARMS, STUDY_LABELS
from .statistics import outside_span

LABELS = {"rwr_gmm_dr": "RWR+GMM+DR (ours)", "rwr_dr": "RWR+DR (1 component)",
          "rwr_gmm": "RWR+GMM (no DR, 20-D)", "creps_cma": "C-REPS + CMA (20-D)",
          "rwr_gmm_dr_pc": "RWR+GMM+DR, per-component REPS"}
COLORS = {"rwr_gmm_dr": "tab:blue", "rwr_dr": "tab:orange", "rwr_gmm": "tab:green", "creps_cma": "tab:red",
          "rwr_gmm_dr_pc": "tab:purple"}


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
    from .. import figures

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
    from .. import figures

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

    from .. import figures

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
    return outside_span(W, rec.starts["rwr_gmm_dr"].dr_.omega_)


def _run_line(rec: RunRecord) -> str:
    res = rec.res
    return (f"Run: {res['n_trials']} trials x {res['n_updates']} policy updates x {res['n_samples']} rollouts, "
            f"{len(METHODS)} methods, {rec.n_workers} worker process(es), 1 BLAS thread each; wall time "
            f"{res['wall_seconds']:.1f} s (sum of per-trial times {sum(rec.job_seconds):.1f} s). Modules: "
            "drgmm_core/tasks/peg.py (its docstring defines the task and the reward) and "
            "drgmm_core/experiments/peg/settings.py (the methods and every learning setting).")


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
