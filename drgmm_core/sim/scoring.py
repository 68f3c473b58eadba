"""Rewards as plugins: the simulated arm scores an executed motion with the reward function its task file names.

A task file's ``reward: module:function`` names a function ``reward(scene, motion)`` that takes the true scene
(:class:`TrueScene`: the ground-truth context the simulator published, the robot that moved, the executor's
settings) and the executed motion (a :class:`~drgmm_core.robot.trajectory.Trajectory`: joint names, times,
positions) and returns ``(reward, terms)``: the reward (a finite float, larger is better) and its terms (a mapping
name -> value, or a sequence of :class:`~drgmm_core.model.credit.RewardTerm` with the interval each was measured
on); an optional third item, a mapping of plain values, goes to the executor's status. ``feeding`` and ``peg`` ship
theirs (:func:`drgmm_core.tasks.feeding.reward.feeding_reward`, :func:`drgmm_core.tasks.peg.reward.peg_reward`);
:func:`reach_reward` is the generic one of a task file with a ``teach`` section.

A user's own evaluator (a real arm, a script) does not use this: it publishes ``drgmm/reward`` or calls
``submit_reward``.
"""

from __future__ import annotations

import importlib
import inspect
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from ..errors import DrgmmInputError, error_line
from ..model.credit import RewardTerm
from ..tasks.task_file import Task, TaskFileError

#: a reward plugin: ``reward(scene, motion) -> (reward, terms)`` or ``(reward, terms, details)``
RewardFunction = Callable[..., tuple]


@dataclass(frozen=True)
class TrueScene:
    """The ground truth a motion is scored in.

    Attributes
    ----------
    task : Task
        The task (its context names, choices).
    values : ndarray, shape (n,)
        The true context, in the task's order.
    robot : RobotModel
        The robot that executed the motion (its tool frame is the one the policy controls).
    settings : Any
        The executor's settings (:class:`~drgmm_core.sim.executor.ExecutorSettings`: ``table_z``, the weights).
    """

    task: Task
    values: np.ndarray = field(repr=False)
    robot: Any = field(repr=False)
    settings: Any = field(repr=False)

    def value(self, name: str) -> float:
        """The true value of context entry ``name``.

        Parameters
        ----------
        name : str

        Returns
        -------
        float
        """
        return float(self.values[self.task.context_names.index(name)])


@dataclass(frozen=True)
class Score:
    """A reward function's answer, checked.

    Attributes
    ----------
    reward : float
    terms : tuple of RewardTerm
    details : mapping of str to Any
        Plain values for the status (the function's third item; empty without one).
    """

    reward: float
    terms: tuple[RewardTerm, ...]
    details: Mapping[str, Any] = field(default_factory=dict)

    def reward_terms(self) -> tuple[RewardTerm, ...]:
        """The terms as the learner takes them.

        Returns
        -------
        tuple of RewardTerm
        """
        return self.terms

    def summary(self) -> dict[str, Any]:
        """The reward, each term as ``term_<name>`` and the details, as plain values (status and logs).

        Returns
        -------
        dict
        """
        return {"reward": self.reward, **{f"term_{t.name}": t.value for t in self.terms}, **dict(self.details)}


def reward_function(task: Task) -> RewardFunction:
    """The reward function ``task.reward`` names, imported.

    Parameters
    ----------
    task : Task

    Returns
    -------
    callable
        ``reward(scene, motion)``.

    Raises
    ------
    TaskFileError
        One line naming the file and the key: no reward, a module or name that does not import, not a function
        of (scene, motion).
    """
    where = f"{task.source}: reward"
    if not task.reward:
        raise TaskFileError(f"{where}: none given (module:function) - the simulated arm needs it to score")
    module, _, name = task.reward.partition(":")
    try:
        obj: Any = importlib.import_module(module)
    except Exception as exc:  # noqa: BLE001 - any failure to import is the file's mistake, in one line
        raise TaskFileError(f"{where}: {task.reward!r}: module {module!r} does not import: {error_line(exc)}") \
            from None
    for part in name.split("."):
        if not hasattr(obj, part):
            raise TaskFileError(f"{where}: {task.reward!r}: {module} has no {name!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise TaskFileError(f"{where}: {task.reward!r}: not a function ({type(obj).__name__})")
    try:
        inspect.signature(obj).bind(None, None)
    except TypeError:
        raise TaskFileError(f"{where}: {task.reward!r}: not a function of (scene, motion) "
                            f"(its signature: {name}{inspect.signature(obj)})") from None
    except ValueError:  # no signature to read (a builtin): let the call say
        pass
    return obj


def end_position(robot: Any, motion: Any) -> np.ndarray:
    """The controlled frame's position (3,) at a joint motion's last sample (forward kinematics of ``robot``).

    Parameters
    ----------
    robot : RobotModel
    motion : Trajectory
        Joint names (any order, the robot's among them), positions (T, n).

    Returns
    -------
    ndarray, shape (3,)
    """
    from ..robot.motion import MotionCheck

    names = list(motion.joint_names)
    missing = [j for j in robot.joint_names if j not in names]
    if missing:
        raise DrgmmInputError(f"the motion lacks joint(s) {', '.join(missing)} of the robot")
    last = np.asarray(motion.positions, float)[-1]
    mine = list(robot.joint_names)  # fk takes the model's q order, which these may list otherwise
    q = MotionCheck(robot).joint_matrix(mine, last[[names.index(j) for j in mine]][None, :])[0]
    return robot.fk(q)[0]


def reach_reward(scene: TrueScene, motion: Any) -> tuple[float, dict[str, float], dict[str, Any]]:
    """The generic reward of a task file's ``teach`` section: minus the distance (m) of the tool at the motion's
    end to the declared target (``teach.target``: its tag's pose, recovered from the true context, applied to its
    offset).

    Parameters
    ----------
    scene : TrueScene
        The true context, the robot (its tool frame), the executor's settings (``table_z``).
    motion : Trajectory
        The executed motion.

    Returns
    -------
    reward : float
    terms : dict of str to float
        ``miss``: the reward itself (one term).
    details : dict
        ``miss_m`` and ``miss_x``, ``miss_y``, ``miss_z`` (the end less the target, base frame, m), ``target``.
    """
    from .task_scene import scene_from_context, target_point

    truth = scene_from_context(scene.task, scene.values, float(scene.settings.table_z))
    target = target_point(scene.task, truth.poses)
    error = end_position(scene.robot, motion) - target
    miss = float(np.linalg.norm(error))
    details = {"miss_m": miss, **{f"miss_{a}": float(e) for a, e in zip("xyz", error)},
               "target": [round(float(v), 6) for v in target]}
    return -miss, {"miss": -miss}, details


def score(function: RewardFunction, scene: TrueScene, motion: Any) -> Score:
    """Call a reward function and check its answer.

    Parameters
    ----------
    function : callable
        ``reward(scene, motion)``.
    scene : TrueScene
    motion : Trajectory
        The executed motion.

    Returns
    -------
    Score

    Raises
    ------
    DrgmmInputError
        One line: the function raised, or answered something else than ``(reward, terms[, details])``.
    """
    what = f"{getattr(function, '__module__', '?')}:{getattr(function, '__qualname__', repr(function))}"
    try:
        out = function(scene, motion)
    except Exception as exc:  # noqa: BLE001 - a plugin's failure refuses the motion, never the node
        raise DrgmmInputError(f"reward {what}: {error_line(exc)}") from None
    if not isinstance(out, tuple) or len(out) not in (2, 3):
        raise DrgmmInputError(f"reward {what} must return (reward, terms) or (reward, terms, details), got "
                              f"{type(out).__name__}")
    reward, terms_in = out[0], out[1]
    details = out[2] if len(out) == 3 else {}
    if isinstance(reward, bool) or not isinstance(reward, (int, float, np.floating, np.integer)) or \
            not math.isfinite(float(reward)):
        raise DrgmmInputError(f"reward {what}: the reward must be a finite number, got {reward!r}")
    if isinstance(terms_in, Mapping):
        terms = tuple(RewardTerm(str(k), float(v)) for k, v in terms_in.items())
    elif all(isinstance(t, RewardTerm) for t in terms_in):
        terms = tuple(terms_in)
    else:
        raise DrgmmInputError(f"reward {what}: the terms must be a mapping name -> value or RewardTerms")
    if not isinstance(details, Mapping):
        raise DrgmmInputError(f"reward {what}: the details must be a mapping, got {type(details).__name__}")
    return Score(float(reward), terms, dict(details))
