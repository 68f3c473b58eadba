"""The peg reward (:mod:`.task`'s docstring defines it): of planar trajectories (``reward_terms``,
``peg_rewards``), and of a motion of the robot's tool over the board (``peg_reward``, ``peg.task.yaml``'s reward
function: the tool's path in the board's frame, in semicircle radii, scored by the same terms).
"""

from __future__ import annotations

import dataclasses
import weakref
from typing import Any

import numpy as np

from ...model.credit import RewardTerm
from .task import PegTask, make_task

def reward_terms(Y: np.ndarray, S: np.ndarray, task: PegTask) -> dict[str, np.ndarray]:
    """The reward terms of N trajectories at once.

    Parameters
    ----------
    Y : ndarray, shape (N, T, 2)
    S : ndarray, shape (N, 2)
    task : PegTask

    Returns
    -------
    dict of ndarray, shape (N,)
        ``goal_error``, ``angle_error`` (rad) and ``acceleration`` (mean squared, phase units).
    """
    Y = np.asarray(Y, float)
    S = np.asarray(S, float)
    goal_err = np.linalg.norm(Y[:, -1] - task.goal(S[:, 0]), axis=1)
    v = Y[:, -1] - Y[:, -1 - task.n_back]
    cs, sn = np.cos(S[:, 1]), np.sin(S[:, 1])
    angle = np.abs(np.arctan2(v[:, 0] * sn - v[:, 1] * cs, v[:, 0] * cs + v[:, 1] * sn))
    dz = 1.0 / (Y.shape[1] - 1)
    acc = (Y[:, 2:] - 2.0 * Y[:, 1:-1] + Y[:, :-2]) / dz ** 2
    acc2 = np.mean(np.sum(acc ** 2, axis=2), axis=1)
    return {"goal_error": goal_err, "angle_error": angle, "acceleration": acc2}


def peg_rewards(Y: np.ndarray, S: np.ndarray, task: PegTask) -> np.ndarray:
    """r (N,) of N trajectories Y (N, T, 2) for contexts S (N, 2) (module docstring).

    Parameters
    ----------
    Y : (N, T, 2) array
        Trajectories.
    S : (N, 2) array
        Their contexts.
    task : PegTask
        The task.

    Returns
    -------
    (N,) array
    """
    t = reward_terms(Y, S, task)
    return -(task.w_goal * t["goal_error"] + task.w_angle * t["angle_error"] + task.w_acc * t["acceleration"])


def peg_reward_single(y: np.ndarray, s: np.ndarray, task: PegTask) -> float:
    """The reward of one trajectory (T, 2), written as a plain loop: the reference for ``peg_rewards``.

    Parameters
    ----------
    y : (T, 2) array
        A trajectory.
    s : (2,) array
        Its context.
    task : PegTask
        The task.

    Returns
    -------
    float
    """
    g = task.goal(float(s[0]))
    goal_err = float(np.hypot(y[-1, 0] - g[0], y[-1, 1] - g[1]))
    vx, vy = y[-1, 0] - y[-1 - task.n_back, 0], y[-1, 1] - y[-1 - task.n_back, 1]
    heading = np.arctan2(vy, vx)
    diff = (heading - float(s[1]) + np.pi) % (2 * np.pi) - np.pi
    if vx == 0.0 and vy == 0.0:
        diff = 0.0
    dz = 1.0 / (len(y) - 1)
    acc = 0.0
    for t in range(1, len(y) - 1):
        ax = (y[t + 1, 0] - 2 * y[t, 0] + y[t - 1, 0]) / dz ** 2
        ay = (y[t + 1, 1] - 2 * y[t, 1] + y[t - 1, 1]) / dz ** 2
        acc += ax * ax + ay * ay
    acc /= len(y) - 2
    return -(task.w_goal * goal_err + task.w_angle * abs(diff) + task.w_acc * acc)


# ============================================================================ the task file's reward
_FK: "weakref.WeakKeyDictionary[Any, Any]" = weakref.WeakKeyDictionary()
_TASK = make_task(0)  # the weights and the arrival window (the same in every seed's task)


def tool_path(robot: Any, motion: Any) -> np.ndarray:
    """The tool frame's positions (T, 3) along a joint motion (forward kinematics of ``robot``).

    Parameters
    ----------
    robot : RobotModel
    motion : Trajectory
        Joint names (any order), positions (T, n).

    Returns
    -------
    (T, 3) array
    """
    from ...robot.kinematics import BatchForwardKinematics

    fk = _FK.get(robot)
    if fk is None:
        fk = _FK[robot] = BatchForwardKinematics(robot)
    m = robot.model
    Q = np.zeros((len(motion.times), robot.nq))
    for j, name in enumerate(motion.joint_names):
        Q[:, int(m.joints[m.getJointId(name)].idx_q)] = np.asarray(motion.positions)[:, j]
    return fk(Q)[1][:, :3, 3]


#: weight of the tool's time-domain acceleration term of the robot's reward, per (m/s^2)^2 (a taught insertion
#: pays less than a thousandth, the policy's quick approach from home about 0.2)
W_TOOL_ACC = 1.0


def peg_reward(scene: Any, motion: Any) -> tuple[float, tuple[RewardTerm, ...], dict[str, Any]]:
    """Peg's reward function (``peg.task.yaml``'s ``reward``): the tool's path on the board, in the board's frame
    and in semicircle radii, scored by the planar task's goal and arrival-angle terms (``reward_terms``), and the
    tool's mean squared acceleration in time (m/s^2, the whole executed motion, its approach from where the arm was
    included: the planar term's phase units would make a short approach dominate).

    Parameters
    ----------
    scene : drgmm_core.sim.scoring.TrueScene
        The true context [s1, s2], the robot, the executor's settings (``table_z``).
    motion : Trajectory
        The executed motion.

    Returns
    -------
    reward : float
    terms : tuple of RewardTerm
        ``goal`` (at the end), ``angle`` (over the arrival window), ``acceleration`` (the whole motion), each minus
        its weighted value.
    details : dict
        ``goal_error_m`` (m), ``angle_error_deg``, ``height_error_m`` (the end's height off the peg's plane),
        ``tool_acceleration`` (mean squared, (m/s^2)^2).
    """
    from .scene import RADIUS, scene_from_context

    peg = scene_from_context(scene.values, float(scene.settings.table_z))
    P = tool_path(scene.robot, motion)
    Y = (peg.to_board(P[:, :2]) / RADIUS)[None]
    task = dataclasses.replace(_TASK, n_steps=len(P))
    t = {k: float(v[0]) for k, v in reward_terms(Y, peg.context[None], task).items()}
    times = np.asarray(motion.times, float) - float(motion.times[0])
    A = np.gradient(np.gradient(P, times, axis=0, edge_order=2), times, axis=0, edge_order=2)
    dt = np.gradient(times)
    acc = float(np.sum(dt / dt.sum() * np.sum(A ** 2, axis=1)))
    end = float(times[-1])
    arrive = float(times[-1 - task.n_back])
    terms = (RewardTerm("goal", -task.w_goal * t["goal_error"], end, end, "position"),
             RewardTerm("angle", -task.w_angle * t["angle_error"], arrive, end, "position"),
             RewardTerm("acceleration", -W_TOOL_ACC * acc, 0.0, end, "position"))
    details = {"goal_error_m": RADIUS * t["goal_error"], "angle_error_deg": float(np.degrees(t["angle_error"])),
               "height_error_m": float(P[-1, 2] - peg.goal[2]), "tool_acceleration": acc}
    return float(sum(term.value for term in terms)), terms, details
