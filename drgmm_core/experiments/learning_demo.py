"""The evaluation and the report of ``drgmm demo`` (the feeding loop with learning over DDS, ``drgmm_ros.demo``),
ROS-free: the held-out evaluation of the mean policy before and after learning, the summary of the episodes, the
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

from ..tasks.feeding import FOODS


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


def greedy_evaluation(initial: Path, final: Path, n_scenes: int = 30, seed: int = 4242) -> dict[str, Any]:
    """Mean-policy reward of the initial and the final model on the same held-out scenes (core only, the same IK
    and reward as the nodes): the learning effect without exploration noise or scene-to-scene variance.

    Parameters
    ----------
    initial, final : path
        The model files before and after learning.
    n_scenes : int
        Held-out scenes (``random_scene`` draws of ``default_rng(seed)``), the food alternating soup, apple.
    seed : int

    Returns
    -------
    dict
        ``n_scenes``, ``seed``, and for ``initial`` and ``final``: ``model``, ``mean_reward`` (over the scenes
        acted on), ``no_action_rate``.
    """
    from ..model import DrGmmModel
    from ..robot.policy import Policy, PolicySettings
    from ..tasks.feeding import FeedingExecutor, feeding_robot, random_scene

    robot = feeding_robot()
    ex = FeedingExecutor(robot)
    rng = np.random.default_rng(seed)
    contexts = [random_scene(rng).context(alternating_food(i)) for i in range(n_scenes)]
    out: dict[str, Any] = {"n_scenes": n_scenes, "seed": seed}
    for name, path in (("initial", initial), ("final", final)):
        pol = Policy(DrGmmModel.load(path), robot, PolicySettings(mode="mean"))
        rewards = []
        for c in contexts:
            a = pol.act(c)
            rewards.append(ex.execute_context(c, a.joint_names, a.times, a.positions).reward if a.ok else np.nan)
        r = np.array(rewards)
        out[name] = {"model": str(path), "mean_reward": float(np.nanmean(r)),
                     "no_action_rate": float(np.mean(np.isnan(r)))}
    return out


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
    """(version, episode) of each episode whose model version differs from the previous acted episode's."""
    out, last = [], None
    for r in ok:
        v = r.get("model_version")
        if v is not None and v != last and last is not None:
            out.append((v, r["episode"]))
        last = v
    return out


def summarize(rows: list[dict], versions: list[int], codes: dict[str, int], wall: float, batch_size: int,
              greedy: dict[str, Any] | None = None) -> dict[str, Any]:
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
    greedy : dict, optional
        :func:`greedy_evaluation`'s result.
    """
    ok = [r for r in rows if r["status"] == "ok"]
    rewards = np.array([r["reward"] for r in ok])
    errs = np.array([r["context_error_m"] for r in rows if "context_error_m" in r])
    correct = np.mean([r["chosen_food"] == r["food"] for r in ok]) if ok else float("nan")
    return {
        "episodes": len(rows), "acted": len(ok), "food_correct_rate": float(correct),
        "controller_errors": sum(controller_error(r) for r in rows),
        "context_error_mm": {"median": float(np.median(errs) * 1000) if len(errs) else None,
                             "max": float(np.max(errs) * 1000) if len(errs) else None},
        "reward_first_batch": float(rewards[:batch_size].mean()) if len(rewards) else None,
        "reward_last_batch": float(rewards[-batch_size:].mean()) if len(rewards) else None,
        "model_versions": sorted(set(versions)), "wall_seconds": wall, "exit_codes": codes,
        "batch_mean_rewards": [float(rewards[i:i + batch_size].mean()) for i in range(0, len(rewards), batch_size)],
        "greedy_evaluation": greedy, "episodes_detail": rows,
    }


def summary_text(s: dict[str, Any], batch_size: int, paths: tuple[Path, Path]) -> str:
    """The summary as the few lines the demo prints; ``paths`` = (figure, summary JSON)."""
    g, cem = s["greedy_evaluation"], s["context_error_mm"]
    lines = [f"drgmm demo: {s['episodes']} episodes, {s['acted']} acted, right food {s['food_correct_rate']:.0%}, "
             f"{s['controller_errors']} controller error(s)",
             f"  perception error (max |xy - truth|): median {cem['median']:.1f} mm, max {cem['max']:.1f} mm"
             if cem["median"] is not None else "  no context perceived",
             f"  reward: first {batch_size} episodes {s['reward_first_batch']:.3f}, last {batch_size} "
             f"{s['reward_last_batch']:.3f}" if s["reward_first_batch"] is not None else "  no reward",
             f"  model versions announced by the learner: {s['model_versions']}",
             (f"  mean policy on {g['n_scenes']} held-out scenes: reward {g['initial']['mean_reward']:.3f} "
              f"(v0) -> {g['final']['mean_reward']:.3f} (v{max(s['model_versions'])}), no action "
              f"{g['initial']['no_action_rate']:.0%} -> {g['final']['no_action_rate']:.0%}")
             if g else "  no model update: no held-out evaluation",
             f"  {s['wall_seconds']:.0f} s; nodes stopped with exit codes {s['exit_codes']}",
             f"  learning curve: {paths[0]}; summary: {paths[1]}"]
    return "\n".join(lines)


def plot_learning_curve(rows: list[dict], batch_size: int, path: Path) -> Path:
    """The rewards of the acted episodes, their running mean over a batch and the model versions in use
    (PNG at ``path``)."""
    from . import figures

    ok = [r for r in rows if r["status"] == "ok"]
    fig = figures.new_figure(figsize=(8, 4))
    ax = fig.subplots()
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
    ax.set_title("drgmm demo: feeding with learning (dashed: a new model version in use)")
    ax.legend(loc="lower right")
    return figures.save(fig, path, dpi=110)


def write_report(rows: list[dict], versions: list[int], codes: dict[str, int], wall: float, out_dir: Path,
                 batch_size: int, greedy: dict[str, Any] | None = None) -> dict[str, Any]:
    """Figure (``learning_curve.png``), ``demo_summary.json`` and ``demo_summary.md`` in ``out_dir``; returns the
    summary with ``figure`` and ``text`` (the printed lines)."""
    out_dir = Path(out_dir)
    png = plot_learning_curve(rows, batch_size, out_dir / "learning_curve.png")
    summary = summarize(rows, versions, codes, wall, batch_size, greedy)
    summary["figure"] = str(png)
    (out_dir / "demo_summary.json").write_text(json.dumps(summary, indent=2))
    text = summary_text(summary, batch_size, (png, out_dir / "demo_summary.json"))
    (out_dir / "demo_summary.md").write_text(text + "\n")
    summary["text"] = text
    return summary
