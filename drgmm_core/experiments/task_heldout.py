"""The held-out evaluation of a task file's task: the mean policy of each model version on the same held-out
scenes, acted from the arm's home and scored by the file's reward (``drgmm demo --task FILE`` reports it; the peg
experiment's is this on the peg's own scenes). Core only: the policy's GMR and IK and the reward function, no
exploration noise and no scene-to-scene variance between versions.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

#: held-out scenes of a task file and their seed (the demo's episodes draw from the camera simulator's seed)
HELDOUT_SCENES = 50
HELDOUT_SEED = 4343


def home_state(robot: Any) -> Any:
    """The arm at ``robot``'s home (``q_home``), where the held-out actions start.

    Parameters
    ----------
    robot : RobotModel

    Returns
    -------
    JointState
    """
    from ..robot.trajectory import JointState

    return JointState(list(robot.joint_names), [float(q) for q in robot.q_home])


def task_policy(model: Any, robot: Any, settings: Any) -> Any:
    """The policy of ``model`` on ``robot`` as policy_node builds it by default (the home orientation as the
    pose vectors' reference, :class:`~drgmm_core.robot.kinematics.PoseReference`).

    Parameters
    ----------
    model : DrGmmModel
    robot : RobotModel
    settings : PolicySettings

    Returns
    -------
    Policy
    """
    from ..robot.kinematics import PoseReference
    from ..robot.policy import Policy

    return Policy(model, robot, settings, reference=PoseReference().matrix(robot))


def score_action(function: Any, task: Any, robot: Any, context: np.ndarray, action: Any,
                 settings: Any = None) -> Any:
    """The reward ``function`` gives the planned motion of ``action`` in the scene of the true ``context``.

    Parameters
    ----------
    function : callable
        The task's reward (:func:`~drgmm_core.sim.scoring.reward_function`).
    task : Task
    robot : RobotModel
    context : ndarray, shape (n_context,)
    action : Action
        An acted policy answer (``joint_names``, ``times`` (T,), ``positions`` (T, n)).
    settings : ExecutorSettings, optional

    Returns
    -------
    Score
    """
    from ..robot.trajectory import Trajectory
    from ..sim.executor import ExecutorSettings
    from ..sim.scoring import TrueScene, score

    motion = Trajectory(tuple(action.joint_names), action.times, action.positions, np.zeros_like(action.positions))
    settings = ExecutorSettings() if settings is None else settings
    return score(function, TrueScene(task, np.asarray(context, float), robot, settings), motion)


def heldout_contexts(task: Any, n_scenes: int = HELDOUT_SCENES, seed: int = HELDOUT_SEED,
                     table_z: float = 0.0) -> np.ndarray:
    """The true contexts of ``n_scenes`` scenes of the task file's ``scene`` section, drawn from
    ``default_rng(seed)``, each choice at its default (as the camera simulator's episodes have it).

    Parameters
    ----------
    task : Task
        A task with a ``scene`` section.
    n_scenes, seed : int
    table_z : float
        The table's height in the base frame (camera_sim_node's ``table_z``).

    Returns
    -------
    ndarray, shape (n_scenes, n_context)
    """
    from ..sim.task_scene import random_scene

    rng = np.random.default_rng(int(seed))
    return np.array([random_scene(task, rng, table_z).context() for _ in range(int(n_scenes))],
                    dtype=float).reshape(int(n_scenes), len(task.context_names))


def heldout_evaluation(models: Sequence[Any], task: Any, contexts: np.ndarray, robot: Any,
                       settings: Any = None) -> dict[str, Any]:
    """Each model version's mean policy on every held-out context, from ``robot``'s home, scored by the task's
    reward (:func:`drgmm_core.sim.scoring.reward_function`) on the planned motion.

    Parameters
    ----------
    models : sequence of DrGmmModel or path
        The versions in order (v0 first).
    task : Task
        A task with a ``reward``.
    contexts : ndarray, shape (n_scenes, n_context)
        The true contexts (:func:`heldout_contexts`).
    robot : RobotModel
        The robot the policy plans for and the reward scores (its tool frame the controlled one).
    settings : ExecutorSettings, optional
        What the reward reads of the executor (``table_z``, the reward's own settings); default the defaults.

    Returns
    -------
    dict
        ``n_scenes`` and per version (lists, one entry each): ``versions``, ``reward_mean`` (over the scenes acted
        on), ``reward_ci95`` (its 95 % half-width), ``no_action_rate``; ``terms`` and ``details``: name -> the mean
        of each reward term and of each numeric detail per version (NaN where none).
    """
    from ..model import DrGmmModel
    from ..robot.policy import PolicySettings
    from ..sim.scoring import reward_function
    from .learning_demo import finite_ci95

    contexts = np.asarray(contexts, dtype=float)
    if contexts.ndim != 2 or contexts.shape[1] != len(task.context_names):
        raise ValueError(f"held-out contexts of shape {contexts.shape} for task {task.name}'s "
                         f"{len(task.context_names)} entries")
    fn = reward_function(task)
    home = home_state(robot)
    out: dict[str, Any] = {"n_scenes": len(contexts), "versions": [], "reward_mean": [], "reward_ci95": [],
                           "no_action_rate": [], "terms": {}, "details": {}}
    for k, m in enumerate(models):
        model = m if isinstance(m, DrGmmModel) else DrGmmModel.load(m)
        policy = task_policy(model, robot, PolicySettings(mode="mean"))
        rewards, terms, details = np.full(len(contexts), np.nan), {}, {}
        for j, c in enumerate(contexts):
            act = policy.act(c, current=home)
            if not act.ok:
                continue
            s = score_action(fn, task, robot, c, act, settings)
            rewards[j] = s.reward
            for t in s.terms:
                terms.setdefault(t.name, []).append(t.value)
            for name, v in s.details.items():
                if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool):
                    details.setdefault(name, []).append(float(v))
        out["versions"].append(int(model.version_))
        acted = rewards[np.isfinite(rewards)]
        out["reward_mean"].append(float(acted.mean()) if len(acted) else float("nan"))
        out["reward_ci95"].append(finite_ci95(rewards))
        out["no_action_rate"].append(float(1.0 - len(acted) / len(contexts)) if len(contexts) else float("nan"))
        for key, got in (("terms", terms), ("details", details)):
            for name in dict.fromkeys([*out[key], *got]):  # the names in the order first met
                column = out[key].setdefault(name, [float("nan")] * k)
                column.append(float(np.mean(got[name])) if name in got else float("nan"))
    return out
