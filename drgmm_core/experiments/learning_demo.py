"""The evaluation and the report of ``drgmm demo`` (the feeding loop with learning over DDS, ``drgmm_ros.demo``),
ROS-free: the held-out evaluation of every model version's mean policy, the demo's learning loop in one process
(:func:`simulate_learning`, its settings :class:`LearningSettings`), the summary of the episodes, the
learning-curve figure.

An episode row (one per episode of the demo) is a dict: ``episode``, ``food`` (asked for), ``status`` ("ok", "no
context", "goal rejected", "no answer to the goal", "no result", "no action (<reason>)", "no reward") and, when a
context was perceived, ``context_error_m`` (max |x, y - ground truth| over the objects); when the Act goal got a
result, ``rollout_id`` ("" when nothing was sent to the arm) and the arm controller's ``controller_error_code`` /
``controller_error_string`` (0 = SUCCESSFUL, the string its note; 0 / "" when nothing was sent); when the policy acted, ``component``,
``chosen_food`` (the food of the component), ``reward`` and ``model_version``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..robot.learner import LearnerSettings
from ..robot.policy_settings import PolicySettings
from ..settings import settings_class, shared
from ..tasks.feeding import FOODS
from .confidence import ci95

#: held-out scenes of the demo's evaluation and their seed
HELDOUT_SCENES = 30
HELDOUT_SEED = 4242


def alternating_food(i: int) -> str:
    """The food asked for in demo episode ``i`` and on held-out scene ``i``: the foods of the feeding world
    (:data:`drgmm_core.tasks.feeding.FOODS`) in code order, in turn (soup, apple, soup, ...).

    Parameters
    ----------
    i : int
        Episode or scene index, >= 0.

    Returns
    -------
    str
        The food's name.
    """
    codes = sorted(FOODS)
    return FOODS[codes[int(i) % len(codes)]]


def heldout_contexts(n_scenes: int = HELDOUT_SCENES, seed: int = HELDOUT_SEED) -> np.ndarray:
    """The held-out contexts (n_scenes, 7): ``random_scene`` draws of ``default_rng(seed)``, the food alternating
    (:func:`alternating_food`). The demo's episodes draw their scenes from another seed (the camera simulator's).

    Parameters
    ----------
    n_scenes : int
        Number of scenes.
    seed : int
        Their seed.

    Returns
    -------
    (n_scenes, 7) array
    """
    from ..tasks.feeding import random_scene

    rng = np.random.default_rng(seed)
    return np.array([random_scene(rng).context(alternating_food(i)) for i in range(int(n_scenes))])


def finite_ci95(values: np.ndarray) -> float:
    """The 95 % Student-t half-width of the mean of the finite ``values`` (:func:`.confidence.ci95`; NaN with fewer
    than two).

    Parameters
    ----------
    values : array_like
        The values.

    Returns
    -------
    float
    """
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return float(ci95(v)) if len(v) >= 2 else float("nan")


def heldout_evaluation(models: list, contexts: np.ndarray, robot=None) -> dict[str, Any]:
    """The mean policy of each model version on the same held-out scenes (core only: the policy's GMR and IK, the
    executor's reward), without exploration noise or scene-to-scene variance between versions.

    Parameters
    ----------
    models : list of DrGmmModel or path
        The versions in order (v0 first).
    contexts : ndarray, shape (n_scenes, 7)
        Held-out feeding contexts (:func:`heldout_contexts`).
    robot : RobotModel, optional
        The feeding robot (default ``feeding_robot()``).

    Returns
    -------
    dict
        ``n_scenes`` and per version (lists, one entry each): ``versions``, ``reward_mean`` (over the scenes
        acted on), ``reward_ci95`` (its 95 % half-width), ``mouth_error_mm`` (mean distance of the last spoon
        point to the mouth), ``mouth_error_ci95_mm``, ``no_action_rate``.
    """
    from ..model import DrGmmModel
    from ..robot.policy import Policy, PolicySettings
    from ..tasks.feeding import FeedingExecutor, feeding_robot

    robot = feeding_robot() if robot is None else robot
    ex = FeedingExecutor(robot)
    keys = ("versions", "reward_mean", "reward_ci95", "mouth_error_mm", "mouth_error_ci95_mm", "no_action_rate")
    out: dict[str, Any] = {"n_scenes": int(len(contexts)), **{k: [] for k in keys}}
    for m in models:
        model = m if isinstance(m, DrGmmModel) else DrGmmModel.load(m)
        pol = Policy(model, robot, PolicySettings(mode="mean"))
        reward, mouth = np.full(len(contexts), np.nan), np.full(len(contexts), np.nan)
        for j, c in enumerate(contexts):
            a = pol.act(c)
            if a.ok:
                res = ex.execute_context(c, a.joint_names, a.times, a.positions)
                reward[j], mouth[j] = res.reward, 1000.0 * res.mouth_distance
        acted = np.isfinite(reward)
        row = (int(model.version_), _mean(reward), finite_ci95(reward), _mean(mouth),
               finite_ci95(mouth), float(1.0 - acted.mean()))
        for k, v in zip(keys, row):
            out[k].append(v)
    return out


def _mean(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else float("nan")


@settings_class(rules=LearnerSettings.TABLE.rules)
class LearningSettings:
    """The learning loop's settings (``LearningSettings.TABLE``: the policy's and the learner's own declarations,
    with the demo's defaults; ``drgmm demo`` passes them to its nodes by these names). docs/learning.md derives
    the defaults: a batch of 10 holds ~5 rollouts per component, fewer than the 34 dimensions of [context;
    latent], so an update moves the components' conditional means only and may take a large share of the new
    rollouts (forgetting 0.25: the share tends to 1 - lambda); the exploration is the model's own width (an
    update's step is proportional to it); epsilon 1 as in the peg experiment; each reward term moves the part of
    the motion it measured (the food term's noise does not move the end point).
    """

    exploration: float = shared(PolicySettings, "exploration")
    batch_size: int = shared(LearnerSettings, "batch_size")
    forgetting: float = shared(LearnerSettings, "forgetting", default=0.25)
    epsilon: float = shared(LearnerSettings, "epsilon", default=1.0)
    reps: str = shared(LearnerSettings, "reps")
    scope: str = shared(LearnerSettings, "scope", default="conditional_mean")
    max_draws: int = shared(PolicySettings, "max_draws")
    credit: str = shared(LearnerSettings, "credit", default="terms")
    smooth_iterations: int = shared(PolicySettings, "smooth_iterations")


def simulate_learning(model, n_episodes: int, settings: LearningSettings = LearningSettings(), seed: int = 0,
                      robot=None) -> list:
    """The demo's learning loop in one process (no ROS, no camera: the true contexts): per episode a random
    scene, the food alternating, one sample-mode action, its reward; every ``batch_size`` rewarded rollouts one
    update (``DrGmmModel.update``, Algorithm 1 lines 7-11).

    Parameters
    ----------
    model : DrGmmModel
        The starting model (v0).
    n_episodes : int
    settings : LearningSettings
    seed : int
        Scenes (``default_rng([seed, 1])``) and the policy's draws.
    robot : RobotModel, optional

    Returns
    -------
    list of DrGmmModel
        Every version, v0 first.
    """
    from ..robot.policy import Policy
    from ..tasks.feeding import FeedingExecutor, feeding_robot, random_scene

    robot = feeding_robot() if robot is None else robot
    ex = FeedingExecutor(robot)
    rng = np.random.default_rng([int(seed), 1])
    policy_settings = sample_policy_settings(settings, seed)

    def score(c: np.ndarray, a) -> tuple[float, dict]:
        res = ex.execute_context(c, a.joint_names, a.times, a.positions)
        return res.reward, res.reward_terms()

    contexts = (random_scene(rng).context(alternating_food(ep)) for ep in range(int(n_episodes)))
    return learning_loop(model, contexts, lambda m: Policy(m, robot, policy_settings), score, settings)


def sample_policy_settings(settings: LearningSettings, seed: int = 0) -> PolicySettings:
    """The policy of a learning loop: sample mode, with the loop's exploration, draws and smoothing.

    Parameters
    ----------
    settings : LearningSettings
    seed : int
        The policy's draws.

    Returns
    -------
    PolicySettings
    """
    return PolicySettings(mode="sample", exploration=settings.exploration, seed=int(seed),
                          max_draws=settings.max_draws, smooth_iterations=settings.smooth_iterations)


def learning_loop(model, contexts, make_policy, score, settings: LearningSettings, current=None) -> list:
    """The learning loop of any task in one process: per context one action, its reward; every ``batch_size``
    rewarded rollouts one update (``DrGmmModel.update``, Algorithm 1 lines 7-11) and a policy of the new version.

    Parameters
    ----------
    model : DrGmmModel
        The starting model (v0).
    contexts : iterable of (n_s,) arrays
        One per episode, in order (episode i acts with request index i).
    make_policy : callable
        DrGmmModel -> Policy, for v0 and every new version.
    score : callable
        (context, Action) -> (reward, reward terms) of the action's rollout.
    settings : LearningSettings
    current : JointState, optional
        The arm's state every action starts from (default: the policy's own start).

    Returns
    -------
    list of DrGmmModel
        Every version, v0 first.
    """
    st = settings
    versions, batch = [model], []
    pol = make_policy(model)
    for ep, c in enumerate(contexts):
        a = pol.act(c, index=ep, current=current)
        if not a.ok:
            continue
        reward, terms = score(c, a)
        batch.append((c, a.latent, reward, a.component, terms, a.times[a.motion_start:]))
        if len(batch) == st.batch_size:
            S, V, R, comp, terms_, times = zip(*batch)
            versions.append(versions[-1].update(np.array(S), np.array(V), np.array(R), forgetting=st.forgetting,
                                                epsilon=st.epsilon, reps=st.reps, components=np.array(comp),
                                                scope=st.scope, credit=st.credit, terms=list(terms_),
                                                motion_times=list(times)))
            pol = make_policy(versions[-1])
            batch = []
    return versions


def _learn_and_evaluate(job: tuple) -> dict[str, Any]:
    """One seed of :func:`learning_runs`: (start, n_episodes, settings, seed, contexts) -> the held-out evaluation
    of its first and last version."""
    start, n_episodes, settings, seed, contexts = job
    versions = simulate_learning(start, n_episodes, settings, seed=seed)
    return heldout_evaluation([versions[0], versions[-1]], contexts)


def learning_runs(start, n_episodes: int, settings: LearningSettings, seeds, contexts: np.ndarray | None = None,
                  n_workers: int = 2) -> list[dict[str, Any]]:
    """:func:`simulate_learning` for each seed, then :func:`heldout_evaluation` of its first and last version;
    the seeds on ``n_workers`` processes (one BLAS thread each; 1: in this process).

    Parameters
    ----------
    start : DrGmmModel
    n_episodes : int
    settings : LearningSettings
    seeds : sequence of int
    contexts : ndarray, shape (n_scenes, 7), optional
        Held-out scenes (default :func:`heldout_contexts`).
    n_workers : int

    Returns
    -------
    list of dict
        One held-out evaluation per seed, in the order of ``seeds`` (each with two versions: v0 and the last).
    """
    contexts = heldout_contexts() if contexts is None else contexts
    jobs = [(start, int(n_episodes), settings, int(sd), contexts) for sd in seeds]
    if n_workers <= 1 or len(jobs) <= 1:
        return [_learn_and_evaluate(j) for j in jobs]
    from ..threads import worker_pool

    with worker_pool(n_workers) as ex:
        return list(ex.map(_learn_and_evaluate, jobs))


def controller_error(row: dict) -> bool:
    """Whether an episode went wrong at the arm's controller: a non-zero ``controller_error_code`` (0 is
    FollowJointTrajectory's SUCCESSFUL; its error string is then the controller's note, e.g. "goal reached"), or a
    no action for a ``controller_*`` reason (unavailable, rejected, failed: :data:`drgmm_core.robot.policy.
    REASONS`).

    Parameters
    ----------
    row : dict
        An episode row (module docstring).

    Returns
    -------
    bool
    """
    return bool(row.get("controller_error_code", 0)) or row["status"].startswith("no action (controller_")


def update_episodes(ok: list[dict]) -> list[tuple[int, int]]:
    """(version, episode) of each episode whose model version differs from the previous acted episode's.

    Parameters
    ----------
    ok : list of dict
        The acted episodes' rows, in order.

    Returns
    -------
    list of (int, int)
    """
    out, last = [], None
    for r in ok:
        v = r.get("model_version")
        if v is not None and v != last and last is not None:
            out.append((v, r["episode"]))
        last = v
    return out


def summarize(rows: list[dict], versions: list[int], codes: dict[str, int], wall: float, batch_size: int,
              heldout: dict[str, Any] | None = None, context_units: dict[str, str] | None = None) -> dict[str, Any]:
    """The demo's summary (``demo_summary.json`` without ``figure`` and ``text``).

    Parameters
    ----------
    rows : list of dict
        The episode rows (module docstring).
    versions : list of int
        Model versions announced by the learner.
    codes : dict of str to int
        Exit codes of the node processes.
    wall : float
        Seconds the demo took.
    batch_size : int
        Rollouts per update (the reward is reported per batch).
    heldout : dict, optional
        :func:`heldout_evaluation` of every model version.
    context_units : dict of str to str, optional
        A task's entries and their units (:func:`drgmm_core.tasks.context_errors.entry_units`): the rows'
        ``context_errors`` are summarised entry by entry (peg, a task file's).

    Returns
    -------
    dict
    """
    from ..tasks.context_errors import entry_error_summary

    ok = [r for r in rows if r["status"] == "ok"]
    rewards = np.array([r["reward"] for r in ok])
    errs = np.array([r["context_error_m"] for r in rows if "context_error_m" in r])
    fed = [r for r in ok if "food" in r]  # a task without a food (peg) has no right food
    correct = np.mean([r["chosen_food"] == r["food"] for r in fed]) if fed else float("nan")
    return {
        "episodes": len(rows), "acted": len(ok), "food_correct_rate": float(correct),
        "controller_errors": sum(controller_error(r) for r in rows),
        "context_error_mm": {"median": float(np.median(errs) * 1000) if len(errs) else None,
                             "max": float(np.max(errs) * 1000) if len(errs) else None},
        "context_errors": None if context_units is None else  # each entry in its unit (peg, a task file)
        entry_error_summary(context_units, [r["context_errors"] for r in rows if "context_errors" in r]),
        "reward_first_batch": float(rewards[:batch_size].mean()) if len(rewards) else None,
        "reward_last_batch": float(rewards[-batch_size:].mean()) if len(rewards) else None,
        "model_versions": sorted(set(versions)), "wall_seconds": wall, "exit_codes": codes,
        "batch_mean_rewards": [float(rewards[i:i + batch_size].mean()) for i in range(0, len(rewards), batch_size)],
        "heldout": heldout, "episodes_detail": rows,
    }


def summary_text(s: dict[str, Any], batch_size: int, paths: tuple[Path, Path]) -> str:
    """The summary as the few lines the demo prints; ``paths`` = (figure, summary JSON).

    Parameters
    ----------
    s : dict
        :func:`summarize`'s summary.
    batch_size : int
        Rollouts per update.
    paths : (Path, Path)
        The figure and the summary JSON.

    Returns
    -------
    str
    """
    h, cem, ce = s["heldout"], s["context_error_mm"], s.get("context_errors")
    food = f"right food {s['food_correct_rate']:.0%}, " if np.isfinite(s["food_correct_rate"]) else ""
    lines = [f"drgmm demo: {s['episodes']} episodes, {s['acted']} acted, {food}"
             f"{s['controller_errors']} controller error(s)",
             f"  perception error (max |xy - truth|): median {cem['median']:.1f} mm, max {cem['max']:.1f} mm"
             if cem["median"] is not None else
             f"  perception error (|context - truth| per entry): median {_entry_line(ce, 'median')}; max "
             f"{_entry_line(ce, 'max')}" if ce and all(e["max"] is not None for e in ce.values())
             else "  no context perceived",
             f"  reward: first {batch_size} episodes {s['reward_first_batch']:.3f}, last {batch_size} "
             f"{s['reward_last_batch']:.3f}" if s["reward_first_batch"] is not None else "  no reward",
             f"  model versions announced by the learner: {s['model_versions']}",
             heldout_line(h) if h and len(h["versions"]) > 1 else
             "  no held-out evaluation: the learner wrote no model file of its versions" if s["model_versions"] else
             "  no model update: no held-out evaluation",
             f"  {s['wall_seconds']:.0f} s; nodes stopped with exit codes {s['exit_codes']}",
             f"  learning curve: {paths[0]}; summary: {paths[1]}"]
    return "\n".join(lines)


def _entry_line(errors: dict[str, dict[str, Any]], stat: str) -> str:
    """``s1 0.0040 rad, s2 0.0100 rad``: one statistic of each entry's errors, with its unit."""
    from ..tasks.context_errors import format_entry_errors

    return format_entry_errors({n: e[stat] for n, e in errors.items()}, {n: e["unit"] for n, e in errors.items()})


def heldout_line(h: dict[str, Any]) -> str:
    """The summary's line of the held-out evaluation: first and last version's reward (95 % CI) and mouth error.

    Parameters
    ----------
    h : dict
        The summary's held-out evaluation.

    Returns
    -------
    str
    """
    label, key = _heldout_error(h)

    def at(i: int) -> str:
        error = f", {label} {h[key][i]:.1f} mm" if key else ""
        return f"{h['reward_mean'][i]:.3f} +- {h['reward_ci95'][i]:.3f} (v{h['versions'][i]}{error})"

    return (f"  mean policy on {h['n_scenes']} held-out scenes: reward {at(0)} -> {at(-1)}, no action "
            f"{h['no_action_rate'][0]:.0%} -> {h['no_action_rate'][-1]:.0%}")


def _heldout_error(h: dict[str, Any]) -> tuple[str, str | None]:
    """(label, key) of a held-out evaluation's error in mm: feeding's mouth error, peg's goal error; a task
    file's has none (key None)."""
    for label, key in (("mouth", "mouth_error_mm"), ("goal", "goal_error_mm")):
        if key in h:
            return label, key
    return "", None


def plot_learning_curve(rows: list[dict], batch_size: int, path: Path,
                        heldout: dict[str, Any] | None = None) -> Path:
    """The rewards of the acted episodes, their running mean over a batch and the model versions in use; below,
    with ``heldout``, the mean policy's held-out reward of each version with its 95 % band and the mouth error
    (mm) on a second axis (PNG at ``path``).

    Parameters
    ----------
    rows : list of dict
        The episode rows.
    batch_size : int
        Rollouts per update.
    path : Path
        The PNG to write.
    heldout : dict, optional
        The held-out evaluation.

    Returns
    -------
    Path
    """
    from . import figures

    ok = [r for r in rows if r["status"] == "ok"]
    fig = figures.new_figure(figsize=(8, 7 if heldout else 4))
    ax, ax_h = fig.subplots(2, 1) if heldout else (fig.subplots(), None)
    if ok:
        ep = np.array([r["episode"] for r in ok])
        rewards = np.array([r["reward"] for r in ok])
        ax.plot(ep, rewards, "o", ms=4, label="episode reward")
        w = min(batch_size, len(rewards))
        if w >= 2:
            ax.plot(ep[w - 1:], np.convolve(rewards, np.ones(w) / w, mode="valid"), "-", label=f"mean of last {w}")
        for v, e in update_episodes(ok):
            ax.axvline(e, color="0.8", ls="--", lw=1)
            ax.text(e, ax.get_ylim()[1], f" v{v}", fontsize=7, va="top")
    ax.set_xlabel("episode")
    ax.set_ylabel("reward (higher is better)")
    ax.set_title("drgmm demo: acting with learning (dashed: a new model version in use)")
    ax.legend(loc="lower right")
    if ax_h is not None:
        _plot_heldout(ax_h, heldout)
    return figures.save(fig, path, dpi=110)


def _plot_heldout(ax, h: dict[str, Any]) -> None:
    v = np.array(h["versions"])
    mean, ci = np.array(h["reward_mean"]), np.array(h["reward_ci95"])
    ax.plot(v, mean, "o-", color="tab:blue", label="held-out reward (mean policy)")
    ax.fill_between(v, mean - ci, mean + ci, color="tab:blue", alpha=0.2, label="95 % CI")
    ax.set_xlabel("model version")
    ax.set_ylabel("held-out reward")
    ax.set_title(f"the mean policy of each version on {h['n_scenes']} held-out scenes")
    label, key = _heldout_error(h)
    if key is None:
        ax.legend(loc="upper left", fontsize=8)
        return
    ax2 = ax.twinx()
    ax2.plot(v, h[key], "s--", color="tab:red", label=f"{label} error (mm)")
    ax2.set_ylabel(f"{label} error (mm)", color="tab:red")
    lines = ax.get_legend_handles_labels()[0] + ax2.get_legend_handles_labels()[0]
    ax.legend(lines, [ln.get_label() for ln in lines], loc="upper left", fontsize=8)


def write_report(rows: list[dict], versions: list[int], codes: dict[str, int], wall: float, out_dir: Path,
                 batch_size: int, heldout: dict[str, Any] | None = None,
                 context_units: dict[str, str] | None = None) -> dict[str, Any]:
    """Figure (``learning_curve.png``), ``demo_summary.json`` and ``demo_summary.md`` in ``out_dir``; returns the
    summary with ``figure`` and ``text`` (the printed lines).

    Parameters
    ----------
    rows : list of dict
        The episode rows.
    versions : list of int
        Model versions announced.
    codes : dict of str to int
        Exit codes of the node processes.
    wall : float
        Seconds the demo took.
    out_dir : Path
        Output folder.
    batch_size : int
        Rollouts per update.
    heldout : dict, optional
        The held-out evaluation.
    context_units : dict of str to str, optional
        As :func:`summarize`'s.

    Returns
    -------
    dict
    """
    out_dir = Path(out_dir)
    png = plot_learning_curve(rows, batch_size, out_dir / "learning_curve.png", heldout)
    summary = summarize(rows, versions, codes, wall, batch_size, heldout, context_units)
    summary["figure"] = str(png)
    (out_dir / "demo_summary.json").write_text(json.dumps(summary, indent=2))
    text = summary_text(summary, batch_size, (png, out_dir / "demo_summary.json"))
    (out_dir / "demo_summary.md").write_text(text + "\n")
    summary["text"] = text
    return summary
