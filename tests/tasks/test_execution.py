"""The simulated execution of joint trajectories in the feeding scene, its reward and the one set of feeding checks
(drgmm_core.tasks.feeding.reward)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from drgmm_core.experiments import feeding as F
from drgmm_core.tasks import feeding as W
from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.kinematics import BatchForwardKinematics
from drgmm_core.tasks.feeding import FeedingExecutor, RewardWeights, scene_from_context
from feedingutil import feasible_joint_paths

DURATION = 10.0
N = 100


@pytest.fixture(scope="module")
def ex() -> FeedingExecutor:
    return FeedingExecutor()


@pytest.fixture(scope="module")
def demos(ex):
    """(scene, food, joint path (N, 7)) for two scenes and both foods, IK-feasible demonstrations."""
    return [(scene, food, q[food]) for scene, q in feasible_joint_paths(ex.robot, 11, n_steps=N) for food in q]


def _t(n=N, duration=DURATION):
    return np.linspace(0.0, duration, n)


def _shift(scene: W.Scene, food: str, d: float) -> W.Scene:
    """The plate of ``food`` moved by d sideways (perpendicular to its bearing from the base, across the scoop)."""
    key = f"{food}_xy"
    xy = np.asarray(getattr(scene, key))
    side = np.array([-xy[1], xy[0]]) / np.linalg.norm(xy)
    return dataclasses.replace(scene, **{key: tuple(xy + d * side)})


# ------------------------------------------------------------------------------------ kinematics
def test_batch_forward_kinematics_equals_pinocchio(ex):
    rng = np.random.default_rng(0)
    Q = np.stack([ex.robot.random_configuration(rng) for _ in range(40)])
    joints, tool = ex.fk(Q)
    m, d = ex.robot.model, ex.robot.data
    for t in range(len(Q)):
        np.testing.assert_allclose(tool[t], ex.robot.fk_matrix(Q[t]), atol=1e-12)
        pin.forwardKinematics(m, d, Q[t])
        for i in range(m.njoints):
            np.testing.assert_allclose(joints[t, i], d.oMi[i].homogeneous, atol=1e-12)
    assert ex.fk.vectorised
    slow_j, slow_tool = ex.fk._pinocchio(Q)  # the fallback of unsupported joint types agrees
    np.testing.assert_allclose(slow_tool, tool, atol=1e-12)
    np.testing.assert_allclose(slow_j, joints, atol=1e-12)


def test_fk_refuses_wrong_shapes(ex):
    with pytest.raises(DrgmmInputError):
        ex.fk(np.zeros((5, 6)))
    with pytest.raises(DrgmmInputError):
        BatchForwardKinematics(ex.robot)(np.zeros(7))


# ------------------------------------------------------------------------------------ the feeding checks
SCENE = W.Scene((0.45, 0.10), (0.50, -0.20), (0.78, 0.0))


def _far_path(n: int = 101) -> np.ndarray:
    """A path (n, 3) that stays at one point 30 cm above the table, far from both plates and the mouth."""
    return np.tile([0.30, 0.0, 0.30], (n, 1))


def test_feeding_checks_of_a_known_path():
    pos = _far_path()
    soup = SCENE.food_point("soup")
    pos[5] = soup  # phase 0.05: before the food phase, does not count
    pos[30] = soup + [0.0, 0.0, 0.01]  # phase 0.30: 1 cm above the food
    pos[-1] = SCENE.mouth + [0.005, 0.0, 0.0]
    c = W.feeding_checks(SCENE, "soup", pos)
    assert c.food == "soup"
    assert c.food_distance == pytest.approx(0.01) and c.plate_hit
    assert c.mouth_distance == pytest.approx(0.005) and c.mouth_hit
    closest = np.linalg.norm(pos[30] - SCENE.food_point("apple"))  # 1 cm above the soup, level with the apple
    assert c.other_plate_distance == pytest.approx(closest) and c.other_plate_clear
    # the other plate 5 cm away at any phase: not clear; the requested food 3 cm away: no hit
    pos[70] = SCENE.food_point("apple") + [0.0, 0.05, 0.0]
    pos[30] = soup + [0.03, 0.0, 0.0]
    c = W.feeding_checks(SCENE, 1, pos)
    assert c.other_plate_distance == pytest.approx(0.05) and not c.other_plate_clear
    assert c.food_distance == pytest.approx(0.03) and not c.plate_hit
    # the phase decides what counts as the food phase; extra columns (a rotation vector) are ignored
    z = np.linspace(0.0, 1.0, len(pos)) + 0.1
    assert W.feeding_checks(SCENE, "soup", np.hstack([pos, np.ones((len(pos), 3))]), z).food_distance == 0.0


def test_feeding_checks_of_a_path_without_food_phase_points():
    """A path with no point in the food phase (two points; or times that skip it) takes the food distance over
    the whole path (the experiment's check raised on an empty minimum, the executor's did this)."""
    pos = np.array([SCENE.food_point("apple"), SCENE.mouth])
    c = W.feeding_checks(SCENE, "apple", pos)
    assert c.food_distance == 0.0 and c.plate_hit and c.mouth_hit
    with pytest.raises(DrgmmInputError):
        W.feeding_checks(SCENE, "apple", pos, phase=[0.0, 0.5, 1.0])
    with pytest.raises(DrgmmInputError):
        W.feeding_checks(SCENE, "apple", pos[:, :2])
    with pytest.raises(DrgmmInputError):
        W.feeding_checks(SCENE, "bread", pos)


def test_executor_and_experiment_report_the_same_checks(ex, demos):
    """One set of feeding metrics: the executor's result carries feeding_checks of its spoon path, and the
    experiment's trial_metrics (on the spoon pose path of the same joint path) reports the same values."""
    from drgmm_core.robot.kinematics import poses_to_vectors

    for scene, food, Q in demos:
        r = ex.execute(scene, food, ex.joint_names, _t(), Q)
        c = W.feeding_checks(scene, food, r.spoon_path)
        for f in dataclasses.fields(c):
            assert getattr(r, f.name) == getattr(c, f.name), f.name
        assert r.summary()["other_plate_clear"] is c.other_plate_clear
        y = poses_to_vectors([ex.robot.fk(q) for q in Q])
        m = F.trial_metrics(scene, food, y, ex.robot)
        assert m["plate_distance"] == pytest.approx(c.food_distance, abs=1e-12)
        assert m["mouth_distance"] == pytest.approx(c.mouth_distance, abs=1e-12)
        assert m["other_plate_distance"] == pytest.approx(c.other_plate_distance, abs=1e-12)
        assert (m["plate_hit"], m["mouth_hit"], m["other_plate_clear"]) == (c.plate_hit, c.mouth_hit,
                                                                           c.other_plate_clear)


# ------------------------------------------------------------------------------------ reward
def test_demonstrations_reach_food_and_mouth_and_score_high(ex, demos):
    for scene, food, Q in demos:
        r = ex.execute(scene, food, ex.joint_names, _t(), Q)
        assert r.plate_hit and r.mouth_hit and not r.collision, r.summary()
        assert r.limit_violation == 0.0
        assert np.isfinite(r.reward) and -0.3 < r.reward < 0.0
        assert r.reward == pytest.approx(sum(r.terms.values()), abs=1e-12)
        assert all(v <= 0.0 for v in r.terms.values())
        assert r.spoon_path.shape == (N, 3)
        np.testing.assert_allclose(r.spoon_path[-1], ex.robot.fk(Q[-1])[0], atol=1e-12)


def test_missing_the_food_or_the_mouth_scores_lower(ex, demos):
    for scene, food, Q in demos:
        good = ex.execute(scene, food, ex.joint_names, _t(), Q).reward
        # the chosen plate moved away under the same motion: monotone in the distance
        rewards = [ex.execute(_shift(scene, food, d), food, ex.joint_names, _t(), Q).reward
                   for d in (0.03, 0.06, 0.12)]
        assert good > rewards[0] > rewards[1] > rewards[2]
        # the head moved: the spoon ends away from the mouth
        moved = dataclasses.replace(scene, head_xy=(scene.head_xy[0], scene.head_xy[1] + 0.08))
        r = ex.execute(moved, food, ex.joint_names, _t(), Q)
        assert not r.mouth_hit and r.reward < good
        assert r.mouth_distance == pytest.approx(0.08, abs=0.01)
        # the motion of the other food: it misses the requested plate and dips into the other one
        other = "apple" if food == "soup" else "soup"
        r = ex.execute(scene, other, ex.joint_names, _t(), Q)
        assert not r.plate_hit and r.collision and r.collision_depth > 0.005
        assert r.terms["collision"] < 0 and r.reward < good - 1.0


def test_each_term_says_when_it_was_measured_and_what_it_depends_on(ex, demos):
    """The reward terms for credit by terms: they sum to the reward; the food term at the closest approach (the
    spoon's distance to the food there is the food distance), the mouth term at the last point; the collision term
    (a maximum over every point), smoothness and limits over the whole trajectory."""
    t = 3.0 + _t()  # the trajectory's first point need not be at 0
    for scene, food, Q in demos[:2]:
        r = ex.execute(scene, food, ex.joint_names, t, Q)
        terms = {x.name: x for x in r.reward_terms()}
        assert set(terms) == set(r.terms) and sum(x.value for x in terms.values()) == pytest.approx(r.reward)
        assert terms["mouth"].start == terms["mouth"].end == pytest.approx(DURATION)
        assert terms["food"].start == terms["food"].end and 0.0 < terms["food"].start < DURATION
        i = int(round(terms["food"].start / DURATION * (N - 1)))
        assert np.linalg.norm(r.spoon_path[i] - scene.food_point(food)) == pytest.approx(r.food_distance)
        assert terms["food"].feature == terms["mouth"].feature == "position"
        assert (terms["smooth"].start, terms["smooth"].end) == (0.0, pytest.approx(DURATION))
        assert (terms["collision"].start, terms["collision"].end) == (0.0, pytest.approx(DURATION))


def test_smoothness_penalises_jerky_and_fast_motion(ex, demos):
    scene, food, Q = demos[0]
    base = ex.execute(scene, food, ex.joint_names, _t(), Q)
    noisy = ex.execute(scene, food, ex.joint_names, _t(),
                       Q + 0.003 * np.random.default_rng(1).standard_normal(Q.shape))
    assert noisy.smoothness > base.smoothness and noisy.terms["smooth"] < base.terms["smooth"]
    fast = ex.execute(scene, food, ex.joint_names, _t(duration=5.0), Q)
    assert fast.rms_acceleration == pytest.approx(4 * base.rms_acceleration, rel=1e-9)
    assert fast.rms_jerk == pytest.approx(8 * base.rms_jerk, rel=1e-9)
    # distances do not depend on the timing (same phase grid)
    assert fast.food_distance == pytest.approx(base.food_distance) and fast.mouth_distance == base.mouth_distance


def test_non_uniform_times_are_used(ex, demos):
    scene, food, Q = demos[1]
    z = np.linspace(0.0, 1.0, N)
    t = DURATION * (z + 0.05 * np.sin(2 * np.pi * z))  # still strictly increasing
    r = ex.execute(scene, food, ex.joint_names, t, Q)
    assert np.isfinite(r.reward) and r.smoothness != ex.execute(scene, food, ex.joint_names, _t(), Q).smoothness


def test_joint_limits_and_speed_limits_are_penalised(ex, demos):
    scene, food, Q = demos[0]
    base = ex.execute(scene, food, ex.joint_names, _t(), Q)
    Qb = Q.copy()
    Qb[40:60, 3] = ex.robot.upper[3] + 0.1  # joint 4 beyond its upper limit
    r = ex.execute(scene, food, ex.joint_names, _t(), Qb)
    assert r.limit_violation >= 0.1 and r.terms["limits"] < base.terms["limits"] == 0.0
    r = ex.execute(scene, food, ex.joint_names, _t(duration=0.5), Q)  # 20x too fast
    assert r.limit_violation > 0.0


def test_joint_order_does_not_matter(ex, demos):
    scene, food, Q = demos[2]
    perm = np.random.default_rng(3).permutation(7)
    names = [ex.joint_names[i] for i in perm]
    a = ex.execute(scene, food, ex.joint_names, _t(), Q)
    b = ex.execute(scene, food, names, _t(), Q[:, perm])
    assert a.reward == b.reward


def test_weights_scale_their_terms(ex, demos):
    scene, food, Q = demos[3]
    a = ex.execute(scene, food, ex.joint_names, _t(), Q)
    ex2 = FeedingExecutor(ex.robot, RewardWeights(w_food=20.0, w_mouth=0.0))
    b = ex2.execute(scene, food, ex.joint_names, _t(), Q)
    assert b.terms["food"] == pytest.approx(2 * a.terms["food"]) and b.terms["mouth"] == 0.0
    assert b.terms["smooth"] == a.terms["smooth"]
    with pytest.raises(DrgmmInputError, match=r"w_food=-1.0 is outside \[0, 1e\+06\]"):
        RewardWeights(w_food=-1.0)
    with pytest.raises(DrgmmInputError, match="w_smooth must be finite"):
        RewardWeights(w_smooth=float("nan"))


def test_random_trajectories_give_finite_rewards(ex):
    rng = np.random.default_rng(4)
    for _ in range(20):
        scene = W.random_scene(rng)
        q0, q1 = ex.robot.random_configuration(rng), ex.robot.random_configuration(rng)
        s = np.linspace(0, 1, 50)[:, None]
        Q = q0 + (q1 - q0) * (3 * s ** 2 - 2 * s ** 3)
        r = ex.execute(scene, ("soup", "apple")[int(rng.integers(2))], ex.joint_names, _t(50), Q)
        assert np.isfinite(r.reward) and r.reward <= 0.0


def test_bad_trajectories_are_refused(ex, demos):
    scene, food, Q = demos[0]
    names, t = ex.joint_names, _t()
    bad_names = [names[:-1] + ["panda_finger_joint1"], names[:-1], names[:-1] + [names[0]], [n.upper() for n in names]]
    for nm in bad_names:
        with pytest.raises(DrgmmInputError):
            ex.execute(scene, food, nm, t, Q[:, : len(nm)])
    for bad in (np.nan, np.inf):
        Qb = Q.copy()
        Qb[5, 2] = bad
        with pytest.raises(DrgmmInputError, match="NaN"):
            ex.execute(scene, food, names, t, Qb)
    with pytest.raises(DrgmmInputError, match="waypoints"):
        ex.execute(scene, food, names, t[:3], Q[:3])
    with pytest.raises(DrgmmInputError, match="increasing"):
        ex.execute(scene, food, names, np.zeros(N), Q)
    with pytest.raises(DrgmmInputError):
        ex.execute(scene, food, names, t[:-1], Q)
    with pytest.raises(DrgmmInputError):
        ex.execute(scene, food, names, t, Q[:, :6])
    with pytest.raises(DrgmmInputError):
        ex.execute(scene, "bread", names, t, Q)


def test_scene_from_context_round_trip_and_refusals(ex, demos):
    scene, food, Q = demos[0]
    s2, f2 = scene_from_context(scene.context(food))
    assert (s2, f2) == (scene, food)
    r = ex.execute_context(scene.context(food), ex.joint_names, _t(), Q)
    assert r.reward == ex.execute(scene, food, ex.joint_names, _t(), Q).reward
    c = scene.context(food)
    for bad in (c[:6], np.r_[c, 1.0], np.r_[c[:6], 3.0], np.r_[c[:6], 1.5], np.r_[np.nan, c[1:]],
                np.r_[c[:4], 0.0, 0.0, 1.0]):
        with pytest.raises(DrgmmInputError):
            scene_from_context(bad)
