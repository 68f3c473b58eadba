"""The peg experiment on the robot, in the core: the peg scene on the Panda's table (:mod:`drgmm_core.tasks.peg`),
demonstrations by the simulated teacher recorded as teach_node records them, the fit ``drgmm fit`` makes, the
policy acting from the arm's home, the peg task file's reward (:mod:`drgmm_core.sim.scoring`) and the learner's
updates — the loop ``drgmm teach-sim --task peg`` and ``drgmm demo --task peg`` run over ROS, without ROS, to
measure the held-out mean policy's reward per model version over seeds.

``python -m drgmm_core.experiments.peg.robot --seeds 5 --episodes 100``: the study (docs/results.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np

#: held-out peg scenes and their seed (the teaching and the episodes draw from others)
HELDOUT_SCENES = 50
HELDOUT_SEED = 4343
#: demonstrations taught (the paper's 80: 20 per context component, here drawn from the mixture)
N_DEMOS = 80
#: seconds of one demonstration's motion, and its recorded points (teach-sim's N_STEPS)
DEMO_DURATION = 10.0
N_STEPS = 200
#: the demo's start model is mistaught, as feeding's (``feeding_mistaught``): its teacher stops the peg this far
#: (m) before the hole along the hole's axis, an error the learning removes (:func:`teach`'s ``short``)
MISTAUGHT_SHORT = 0.03
#: the learning settings of the peg loop, beside the demo's (:class:`~drgmm_core.experiments.learning_demo.
#: LearningSettings`): credit by episode (the terms' credit moves only the conditional means' parts each term
#: measured; the peg's goal and angle are both at the end, and the held-out reward fell with it), exploration 1.5
#: and epsilon 2 (the largest gains of a grid on seed 0: docs/results.md)
PEG_LEARNING = {"credit": "episode", "exploration": 1.5, "epsilon": 2.0}


def _robot():
    from ...tasks.feeding import feeding_robot

    return feeding_robot()


def scenes(n: int, seed: int) -> list:
    """``n`` peg scenes of the camera simulator's sequence for ``seed`` (:class:`~drgmm_core.tasks.peg.look.
    PegScenes`).

    Parameters
    ----------
    n, seed : int

    Returns
    -------
    list of PegScene
    """
    from ...tasks.peg.look import PegScenes

    kind, rng = PegScenes(), np.random.default_rng(int(seed))
    return [kind.random(rng, 0.0) for _ in range(int(n))]


def teach(n_demos: int = N_DEMOS, seed: int = 0, robot=None, short: float = 0.0):
    """The demonstrations the simulated teacher gives in ``n_demos`` scenes (the camera's sequence of ``seed``),
    recorded as teach_node records a joint path (the home orientation reference, ``N_STEPS`` points, the context
    component as label).

    Parameters
    ----------
    n_demos, seed : int
    robot : RobotModel, optional
    short : float
        The teacher stops this far (m) before the hole (:data:`MISTAUGHT_SHORT`: the demo's start).

    Returns
    -------
    DemoSet
    """
    from ...robot.kinematics import PoseReference
    from ...robot.teaching import TeachSettings, demo_set, demonstration
    from ...tasks.peg import teacher
    from ...tasks.task_file import load_task

    robot = _robot() if robot is None else robot
    names = load_task("peg").context_names
    ref = PoseReference().matrix(robot)
    rng = np.random.default_rng([int(seed), 10])
    peg = teacher.make_task(0)
    out = []
    for sc in scenes(n_demos, seed):
        _, ik = teacher.demonstration(sc, robot, rng, N_STEPS, peg, short=short)
        t = np.linspace(0.0, DEMO_DURATION, len(ik.q))
        out.append(demonstration(robot, t, ik.q, sc.context, names, label=teacher.component_of(peg, sc.context),
                                 settings=TeachSettings(n_steps=N_STEPS), reference=ref))
    return demo_set(out)


def fit(demos, n_basis: int = 10, rho: float = 0.998):
    """The model ``drgmm fit --rho 0.998`` makes of ``demos`` (its DTW time alignment, N_f 10; rho 0.98 keeps one
    latent dimension of the peg demonstrations, too few for the hole's place on the semicircle).

    Parameters
    ----------
    demos : DemoSet
    n_basis : int
    rho : float

    Returns
    -------
    DrGmmModel
    """
    from ...model import DrGmmModel
    from ...model.alignment import align_demos

    aligned, _ = align_demos(demos)
    return DrGmmModel(n_basis=n_basis, rho=rho).fit(aligned)


def heldout_evaluation(models: list, heldout: list, robot=None) -> dict[str, Any]:
    """The mean policy of each model version on the same held-out scenes, from the arm's home, scored by the peg
    reward (:func:`drgmm_core.experiments.task_heldout.heldout_evaluation` on the peg scenes).

    Parameters
    ----------
    models : list of DrGmmModel
    heldout : list of PegScene
    robot : RobotModel, optional

    Returns
    -------
    dict
        ``versions``, ``reward_mean``, ``reward_ci95``, ``goal_error_mm``, ``angle_error_deg``, ``no_action_rate``
        (lists, one entry per version), with the generic ``terms`` and ``details``.
    """
    from ...tasks.task_file import load_task
    from ..task_heldout import heldout_evaluation as evaluate

    robot = _robot() if robot is None else robot
    out = evaluate(models, load_task("peg"), np.array([sc.context for sc in heldout], float), robot)
    none = [float("nan")] * len(out["versions"])
    out["goal_error_mm"] = [1000 * v for v in out["details"].get("goal_error_m", none)]
    out["angle_error_deg"] = list(out["details"].get("angle_error_deg", none))
    return out


def peg_learning_settings():
    """The demo's learning settings with :data:`PEG_LEARNING`.

    Returns
    -------
    LearningSettings
    """
    import dataclasses

    from ..learning_demo import LearningSettings

    return dataclasses.replace(LearningSettings(), **PEG_LEARNING)


def simulate_learning(model, n_episodes: int, settings=None, seed: int = 0, robot=None) -> list:
    """The demo's learning loop (:func:`~drgmm_core.experiments.learning_demo.learning_loop`) on the peg scene in
    one process: per episode a scene of the camera's sequence (seed ``1000 seed + 1``), one sample-mode action from
    home, its peg reward; every ``batch_size`` rewarded rollouts one update with the learning settings.

    Parameters
    ----------
    model : DrGmmModel
    n_episodes : int
    settings : LearningSettings, optional
        Default :func:`peg_learning_settings`.
    seed : int
    robot : RobotModel, optional

    Returns
    -------
    list of DrGmmModel
        Every version, v0 first.
    """
    from ...sim.scoring import reward_function
    from ...tasks.task_file import load_task
    from ..learning_demo import learning_loop, sample_policy_settings
    from ..task_heldout import home_state, score_action, task_policy

    robot = _robot() if robot is None else robot
    st = peg_learning_settings() if settings is None else settings
    task = load_task("peg")
    fn = reward_function(task)
    policy_settings = sample_policy_settings(st, seed)

    def score(context: np.ndarray, action) -> tuple[float, dict]:
        s = score_action(fn, task, robot, context, action)
        return s.reward, s.terms

    contexts = [sc.context for sc in scenes(n_episodes, int(seed) * 1000 + 1)]
    return learning_loop(model, contexts, lambda m: task_policy(m, robot, policy_settings), score, st,
                         current=home_state(robot))


def main(argv: list[str] | None = None) -> int:
    """The study: one start model, ``--seeds`` learning runs of ``--episodes``, the held-out evaluation of every
    version of each run; JSON on stdout.

    Parameters
    ----------
    argv : list of str, optional
        The command line (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code (0).
    """
    p = argparse.ArgumentParser(prog="python -m drgmm_core.experiments.peg.robot")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--demos", type=int, default=N_DEMOS)
    a = p.parse_args(argv)
    robot = _robot()
    start = fit(teach(a.demos, 0, robot, short=MISTAUGHT_SHORT))
    held = scenes(HELDOUT_SCENES, HELDOUT_SEED)
    runs = []
    for sd in range(a.seeds):
        versions = simulate_learning(start, a.episodes, seed=sd, robot=robot)
        ev = heldout_evaluation(versions, held, robot)
        runs.append({"seed": sd, **ev})
        print(json.dumps({"seed": sd, "versions": ev["versions"], "reward_mean": ev["reward_mean"],
                          "reward_ci95": ev["reward_ci95"]}), file=sys.stderr)
    json.dump({"episodes": a.episodes, "demos": a.demos, "runs": runs}, sys.stdout, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
