"""Rewards as plugins (drgmm_core/sim/scoring.py): a task file's ``reward: module:function`` resolves to the function
the simulated arm scores with, every way it can fail is one line naming the key; the shipped feeding and peg rewards;
the simulated executor scores a user's task with the user's function."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.kinematics import PANDA_HOME
from drgmm_core.robot.learner import Rollout
from drgmm_core.robot.trajectory import Trajectory
from drgmm_core.sim.executor import ExecutorSettings, SimExecutor
from drgmm_core.sim.scoring import Score, TrueScene, reward_function, score
from drgmm_core.tasks import feeding as W
from drgmm_core.tasks.peg import scene as PS
from drgmm_core.tasks.peg.reward import peg_reward, tool_path
from drgmm_core.tasks.task_file import TaskFileError, load_task, task_from_yaml

JOINTS = [f"panda_joint{i}" for i in range(1, 8)]

USER_TASK = """
task: reach
tags:
  box: {size: 0.05}
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_y, tag: box, quantity: y}
reward: REWARD
"""

USER_MODULE = '''
import numpy as np

def reach(scene, motion):
    """Minus the distance of the last joint position's first coordinate to box_x (a toy: it reads the truth)."""
    miss = abs(float(motion.positions[-1, 0]) - scene.value("box_x"))
    return -miss, {"miss": -miss}

def three(a, b, c):
    return 0.0, {}

def bad_answer(scene, motion):
    return "good"

def raises(scene, motion):
    raise KeyError("no box")

def no_terms(scene, motion):
    return 1.0, [1, 2]

NOT_A_FUNCTION = 3
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_rewards.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "my_rewards"
    sys.modules.pop("my_rewards", None)


def user_task(spec: str, source: str = "mine.task.yaml"):
    return task_from_yaml(USER_TASK.replace("REWARD", spec), source)


def traj(q0=PANDA_HOME, n: int = 20, span: float = 0.2) -> Trajectory:
    Q = np.asarray(q0, float) + np.linspace(0.0, span, n)[:, None] * np.ones(7)
    return Trajectory.uniform(JOINTS, Q, 5.0)


def test_the_shipped_tasks_name_their_reward_functions():
    from drgmm_core.tasks.feeding.reward import feeding_reward

    assert reward_function(load_task("feeding")) is feeding_reward
    assert reward_function(load_task("peg")) is peg_reward


@pytest.mark.parametrize("spec, expect", [
    ("no_such_package.rewards:f", "mine.task.yaml: reward: 'no_such_package.rewards:f': module "
                                  "'no_such_package.rewards' does not import"),
    ("my_rewards:missing", "mine.task.yaml: reward: 'my_rewards:missing': my_rewards has no 'missing'"),
    ("my_rewards:NOT_A_FUNCTION", "mine.task.yaml: reward: 'my_rewards:NOT_A_FUNCTION': not a function (int)"),
    ("my_rewards:three", "mine.task.yaml: reward: 'my_rewards:three': not a function of (scene, motion) (its "
                         "signature: three(a, b, c))"),
])
def test_a_reward_that_does_not_resolve_is_one_line_naming_the_key(user_module, spec, expect):
    with pytest.raises(TaskFileError) as err:
        reward_function(user_task(spec))
    assert str(err.value).startswith(expect) and "\n" not in str(err.value)


def test_a_task_without_a_reward_cannot_be_scored():
    task = task_from_yaml(USER_TASK.replace("reward: REWARD", ""), "plain.task.yaml")
    with pytest.raises(TaskFileError, match=r"^plain.task.yaml: reward: none given"):
        reward_function(task)
    with pytest.raises(TaskFileError, match="reward: none given"):
        SimExecutor(W.feeding_robot(), task=task)


def test_a_reward_functions_bad_answers_refuse_the_motion_in_one_line(user_module):
    robot = W.FeedingExecutor().robot
    scene = TrueScene(user_task("my_rewards:reach"), np.array([0.3, 0.1]), robot, ExecutorSettings())
    for name, expect in (("bad_answer", "must return (reward, terms)"), ("raises", "reward my_rewards:raises: KeyError: 'no box'"),
                         ("no_terms", "the terms must be a mapping")):
        fn = reward_function(user_task(f"my_rewards:{name}"))
        with pytest.raises(DrgmmInputError) as err:
            score(fn, scene, traj())
        assert expect in str(err.value) and "\n" not in str(err.value)
    s = score(reward_function(user_task("my_rewards:reach")), scene, traj())
    assert isinstance(s, Score) and s.reward == pytest.approx(-abs(0.2 - 0.3))
    assert [(t.name, t.value) for t in s.reward_terms()] == [("miss", s.reward)]
    assert s.summary() == {"reward": s.reward, "term_miss": s.reward}


def rollout(rid, context, names, t):
    return Rollout(rid, np.asarray(context, float), np.zeros(3), 0, 0, tuple(names), np.ones(2) / 2, t)


def test_the_simulated_executor_scores_a_users_task_with_its_function(user_module):
    task = user_task("my_rewards:reach")
    sim = SimExecutor(W.feeding_robot(), task, ExecutorSettings(pair_timeout=0.0))
    assert sim.add_truth(np.array([0.35, 0.1]), 0.0) == []
    (o,) = sim.add_rollout(rollout("r", [0.351, 0.1], task.context_names, traj()), 0.0)
    assert o.kind == "executed" and o.result.reward == pytest.approx(-0.15) and o.context_error == pytest.approx(1e-3)
    # a context 0.55 m from every scene waits for its own (tolerance 0.03 over the measured entries)
    assert sim.add_rollout(rollout("far", [0.9, 0.1], task.context_names, traj(span=0.1)), 0.0) == []
    (bad,) = sim.add_truth(np.array([0.35, math.nan]), 0.1)
    assert bad.kind == "refused" and "reach context contains NaN" in bad.message


def test_the_feeding_plugin_gives_the_feeding_executors_reward():
    ex = W.FeedingExecutor()
    rng = np.random.default_rng(2)
    task = load_task("feeding")
    fn = reward_function(task)
    for food in ("soup", "apple"):
        scene = W.random_scene(rng)
        t = traj()
        res = ex.execute(scene, food, t.joint_names, t.times, t.positions)
        s = score(fn, TrueScene(task, scene.context(food), ex.robot, ExecutorSettings()), t)
        assert s.reward == res.reward and s.reward_terms() == res.reward_terms()
        assert s.summary() == {**res.summary(), "reward": res.reward}


def peg_motion(peg: PS.PegScene, ex: W.FeedingExecutor, end=None, n: int = 60) -> tuple[Trajectory, np.ndarray]:
    """A straight tool path from the board's centre to ``end`` (default the hole) in the peg's plane, by IK."""
    from drgmm_core.robot.ik import Clik
    from drgmm_core.robot.kinematics import BatchForwardKinematics

    end = peg.goal if end is None else np.asarray(end, float)
    z = np.linspace(0.0, 1.0, n)
    s = 3 * z ** 2 - 2 * z ** 3  # rest to rest
    P = peg.start + s[:, None] * (end - peg.start)
    R_home = BatchForwardKinematics(ex.robot)(np.asarray(PANDA_HOME, float)[None])[1][0, :3, :3]
    path = Clik(ex.robot).solve_path(P, np.tile(R_home, (n, 1, 1)), np.asarray(PANDA_HOME, float))
    assert path.failed_at is None
    Q = path.q
    return Trajectory.uniform(JOINTS, np.array(Q), 6.0), P


def test_the_peg_reward_scores_the_tools_path_on_the_board():
    ex = W.FeedingExecutor()
    task = load_task("peg")
    peg = PS.PegScene(1.0, 1.0)
    truth = TrueScene(task, peg.context, ex.robot, ExecutorSettings())
    t, P = peg_motion(peg, ex)
    assert np.abs(tool_path(ex.robot, t) - P).max() < 2e-3  # the IK reached the path
    s = score(reward_function(task), truth, t)
    d = s.details
    assert d["goal_error_m"] < 3e-3 and abs(d["height_error_m"]) < 3e-3
    assert d["angle_error_deg"] < 1.0  # a straight path from the centre arrives along s1 = s2
    assert [x.name for x in s.terms] == ["goal", "angle", "acceleration"] and all(x.value <= 0 for x in s.terms)
    assert s.reward == pytest.approx(sum(x.value for x in s.terms))
    miss, _ = peg_motion(peg, ex, end=peg.goal + np.array([0.03, 0.0, 0.0]))
    sm = score(reward_function(task), truth, miss)
    assert sm.details["goal_error_m"] == pytest.approx(0.03, abs=3e-3)
    assert sm.reward < s.reward - 10 * 0.02 / PS.RADIUS  # 3 cm off costs w_goal * 0.03 / R, less the IK's slack
    turned = TrueScene(task, np.array([1.0, 1.0 + 0.5]), ex.robot, ExecutorSettings())
    assert score(reward_function(task), turned, t).details["angle_error_deg"] == pytest.approx(28.6, abs=1.0)
