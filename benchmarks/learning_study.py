"""How fast the demo's learner removes a teacher's systematic error (issue 11): the demo's loop in one process.

Run:  .venv/bin/python benchmarks/learning_study.py [--offset 0.04] [--seeds 5] [--episodes 100]   (defaults: the demo's)
          [--exploration 1] [--batch-size 10] [--forgetting 0.25] [--epsilon 1] [--reps global|per_component]
          [--scope conditional_mean|joint] [--max-draws 5] [--credit episode|terms] [--rho R]
          [--smooth-iterations 0] [--json OUT]
      .venv/bin/python benchmarks/learning_study.py --diagnose   (the start model's reward terms, spread and floor)

The start model is Algorithm 2 on 40 feeding demonstrations taught with the mannequin's mouth ``--offset`` metres
to the side of where the head tag puts it (``experiments.feeding.make_feeding_demos(mouth_offset=...)``); each
seed runs ``learning_demo.simulate_learning`` (the demo's episodes without ROS and camera: sample-mode actions,
the executor's reward, ``DrGmmModel.update`` every batch) and evaluates every version's mean policy on the same 30
held-out scenes (``learning_demo.heldout_evaluation``). Printed per version: the held-out reward and mouth error,
mean over seeds with the 95 % Student-t half-width over seeds, and the no-action rate; then the first and last
version's per-seed CIs (over scenes) and whether they separate. docs/learning.md reports what this measured.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def start_model(offset: float, rho: float | None = None):
    """Algorithm 2 on the 40 feeding demonstrations of a teacher ``offset`` m to the side (the shipped models'
    settings; ``rho`` None: theirs)."""
    from drgmm_core.experiments.feeding import RHO, make_feeding_demos
    from drgmm_core.model import DrGmmModel

    return DrGmmModel(n_basis=15, rho=RHO if rho is None else rho, seed=0).fit(
        make_feeding_demos(20, seed=0, mouth_offset=(offset, 0, 0)))


def study(offset: float, seeds: int, episodes: int, settings, rho: float | None = None) -> dict:
    from drgmm_core.experiments.learning_demo import heldout_contexts, heldout_evaluation, simulate_learning
    from drgmm_core.tasks.feeding import feeding_robot

    robot = feeding_robot()
    start = start_model(offset, rho)
    print(f"start model: M_f = {start.n_latent_}, K = {start.gmm_.n_components}", flush=True)
    contexts = heldout_contexts()
    runs = []
    for sd in range(seeds):
        t0 = time.perf_counter()
        versions = simulate_learning(start, episodes, settings, seed=sd, robot=robot)
        h = heldout_evaluation(versions, contexts, robot)
        h["seconds"] = time.perf_counter() - t0
        runs.append(h)
        print(f"seed {sd}: {len(versions) - 1} updates, mouth {h['mouth_error_mm'][0]:.1f} -> "
              f"{h['mouth_error_mm'][-1]:.1f} mm, reward {h['reward_mean'][0]:.3f} -> {h['reward_mean'][-1]:.3f} "
              f"({h['seconds']:.1f} s)", flush=True)
    return {"offset": offset, "episodes": episodes, "rho": rho, "n_latent": int(start.n_latent_),
            "settings": vars(settings), "runs": runs}


def diagnose(offset: float, rho: float | None = None, n_scenes: int = 60, seed: int = 0) -> None:
    """What limits the learning, on the start model (docs/learning.md): the reward's terms for one full-width draw
    per scene against the mean policy; the scenes' share of the reward's spread; the draws' spread of the spoon's
    end along the error; the floor of a constant end-point shift per component on the held-out scenes."""
    from drgmm_core.experiments.learning_demo import heldout_contexts
    from drgmm_core.robot.policy import Policy, PolicySettings
    from drgmm_core.tasks.feeding import FeedingExecutor, feeding_robot, scene_from_context

    robot = feeding_robot()
    ex = FeedingExecutor(robot)
    start = start_model(offset, rho)
    mean = Policy(start, robot, PolicySettings(mode="mean"))
    draw = Policy(start, robot, PolicySettings(mode="sample", seed=seed))
    contexts = heldout_contexts(n_scenes)

    def run(a, c):
        return ex.execute_context(c, a.joint_names, a.times, a.positions) if a.ok else None

    mean_actions = [mean.act(c) for c in contexts]
    means = [run(a, c) for a, c in zip(mean_actions, contexts)]
    draws = [[run(draw.act(c, index=100 * i + j), c) for j in range(6)] for i, c in enumerate(contexts)]
    print(f"reward terms over {n_scenes} held-out scenes (mean +- std): one draw per scene | the mean policy")
    for term in means[0].terms:
        d = np.array([row[0].terms[term] for row in draws if row[0] is not None])
        m = np.array([r.terms[term] for r in means if r is not None])
        print(f"  {term:10s} {d.mean():7.3f} +- {d.std():.3f} | {m.mean():7.3f} +- {m.std():.3f}")
    within = np.mean([np.std([r.reward for r in row if r is not None]) for row in draws])
    between = np.std([r.reward for r in means if r is not None])
    print(f"reward spread: the mean policy's between scenes {between:.3f}, 6 draws' within a scene {within:.3f}")
    errors: dict[int, list] = {}
    for c, r, a in zip(contexts, means, mean_actions):
        if r is not None:
            errors.setdefault(a.component, []).append(r.spoon_path[-1] - scene_from_context(c)[0].mouth)
    for i, c in enumerate(contexts[:4]):
        if means[i] is None:
            continue
        ends = np.array([r.spoon_path[-1] for r in (run(draw.act(c, index=10_000 + 40 * i + j), c)
                                                     for j in range(40)) if r is not None])
        e = means[i].spoon_path[-1] - scene_from_context(c)[0].mouth
        u = e / np.linalg.norm(e)
        cov = np.cov(ends.T)
        axes = np.sqrt(np.linalg.eigvalsh(cov))[::-1]
        print(f"scene {i}: the draws' end spread along the error {1000 * np.sqrt(u @ cov @ u):.1f} mm, principal "
              f"axes {', '.join(f'{1000 * v:.1f}' for v in axes)} mm")
    floor = []
    for k, v in sorted(errors.items()):
        v = 1000 * np.array(v)
        res = np.linalg.norm(v - v.mean(axis=0), axis=1)
        floor += list(res)
        print(f"component {k}: mean error vector {np.round(v.mean(axis=0), 1)} mm over {len(v)} scenes; without "
              f"it {res.mean():.1f} mm (max {res.max():.1f})")
    print(f"floor of a constant end-point shift per component: {np.mean(floor):.1f} mm")


def report(res: dict) -> None:
    from drgmm_core.experiments.confidence import ci95

    runs = res["runs"]
    n = min(len(r["versions"]) for r in runs)
    print(f"\nheld-out mean policy over {len(runs)} seeds (mean +- 95 % CI over seeds):")
    for v in range(n):
        rew = np.array([r["reward_mean"][v] for r in runs])
        mouth = np.array([r["mouth_error_mm"][v] for r in runs])
        noact = np.mean([r["no_action_rate"][v] for r in runs])
        ci = (ci95(rew), ci95(mouth)) if len(runs) > 1 else (np.nan, np.nan)
        print(f"  v{v:<3d} reward {rew.mean():7.3f} +- {ci[0]:.3f}   mouth {mouth.mean():5.1f} +- {ci[1]:4.1f} mm"
              f"   no action {noact:.0%}")
    sep = [r["reward_mean"][-1] - r["reward_ci95"][-1] > r["reward_mean"][0] + r["reward_ci95"][0] for r in runs]
    halved = [r["mouth_error_mm"][-1] <= 0.5 * r["mouth_error_mm"][0] for r in runs]
    print(f"final above first with separate 95 % CIs (over scenes): {sum(sep)}/{len(runs)} seeds; "
          f"mouth error halved: {sum(halved)}/{len(runs)} seeds")


def main(argv: list[str] | None = None) -> int:
    from drgmm_core.experiments.learning_demo import LearningSettings
    from drgmm_core.model.credit import CREDIT_MODES
    from drgmm_core.model.drgmm import REPS_MODES, UPDATE_SCOPES
    from drgmm_core.threads import configure_blas

    d = LearningSettings()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--offset", type=float, default=0.04)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--exploration", type=float, default=d.exploration)
    ap.add_argument("--batch-size", type=int, default=d.batch_size)
    ap.add_argument("--forgetting", type=float, default=d.forgetting)
    ap.add_argument("--epsilon", type=float, default=d.epsilon)
    ap.add_argument("--reps", default=d.reps, choices=REPS_MODES)
    ap.add_argument("--scope", default=d.scope, choices=UPDATE_SCOPES)
    ap.add_argument("--max-draws", type=int, default=d.max_draws)
    ap.add_argument("--credit", default=d.credit, choices=CREDIT_MODES)
    ap.add_argument("--smooth-iterations", type=int, default=d.smooth_iterations,
                    help="the policy's self-motion smoothing of stretched paths (0: none)")
    ap.add_argument("--rho", type=float, help="variance kept by the DR of the start model (default: the shipped "
                    "feeding models', 0.998)")
    ap.add_argument("--json", help="write the per-seed, per-version figures here")
    ap.add_argument("--diagnose", action="store_true", help="print what limits the learning on the start model "
                    "(reward terms, spread, the intercept update's floor) instead of learning")
    a = ap.parse_args(argv)
    configure_blas(1)
    if a.diagnose:
        diagnose(a.offset, a.rho)
        return 0
    st = LearningSettings(a.exploration, a.batch_size, a.forgetting, a.epsilon, a.reps, a.scope, a.max_draws, a.credit,
                           a.smooth_iterations)
    res = study(a.offset, a.seeds, a.episodes, st, a.rho)
    report(res)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
