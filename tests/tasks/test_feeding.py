"""The feeding world's scenes and context layout (drgmm_core.tasks.feeding) and the feeding experiment (paper
Sec. V-B, drgmm_core.experiments.feeding): the simulated kinesthetic demonstrations (IK-feasible on the Panda,
human-like variability), and the quick end-to-end run with its evaluation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drgmm_core.experiments import feeding as F
from drgmm_core.tasks import feeding as W
from drgmm_core.model.demos import DemoSet
from drgmm_core.robot.ik import POS_TOL, ROT_TOL, Clik, IKSettings
from drgmm_core.robot.kinematics import PANDA_HOME, RobotModel, split_pose_vectors


@pytest.fixture(scope="module")
def robot():
    return W.feeding_robot()


@pytest.fixture(scope="module")
def demos(robot) -> DemoSet:
    return F.make_feeding_demos(n_per_food=20, seed=0, robot=robot)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("feeding")
    return out, F.run(out, quick=True, seed=0)


# ------------------------------------------------------------------------------------------ scenes
def test_random_scenes_respect_ranges_and_layout():
    rng = np.random.default_rng(0)
    for _ in range(200):
        s = W.random_scene(rng)
        assert s.in_ranges() and s.distance_outside() == 0.0
        soup, apple, head = map(np.asarray, (s.soup_xy, s.apple_xy, s.head_xy))
        assert np.linalg.norm(soup - apple) >= W.MIN_PLATE_SEPARATION
        assert min(np.linalg.norm(head - soup), np.linalg.norm(head - apple)) >= W.MIN_HEAD_CLEARANCE
        # the face looks horizontally at the robot base
        n = s.face_normal
        assert n[2] == 0.0 and np.isclose(np.linalg.norm(n), 1.0)
        assert np.dot(n[:2], -head) > 0.99 * np.linalg.norm(head)
        assert s.mouth[2] == pytest.approx(s.table_z + W.MOUTH_HEIGHT)


def test_out_of_range_scenes_are_outside():
    rng = np.random.default_rng(1)
    for _ in range(100):
        s = W.out_of_range_scene(rng)
        assert not s.in_ranges()
        assert 0.10 - 1e-12 <= s.distance_outside() <= 0.40 + 1e-12


def test_context_layout():
    s = W.Scene((0.4, 0.1), (0.5, -0.2), (0.75, 0.05))
    np.testing.assert_allclose(s.context("soup"), [0.4, 0.1, 0.5, -0.2, 0.75, 0.05, 1.0])
    np.testing.assert_allclose(s.context(2), [0.4, 0.1, 0.5, -0.2, 0.75, 0.05, 2.0])
    with pytest.raises(ValueError):
        s.context("cake")
    assert W.CONTEXT_NAMES == ("soup_x", "soup_y", "apple_x", "apple_y", "head_x", "head_y", "choice")
    assert dict(W.FOODS) == {1: "soup", 2: "apple"} and dict(W.FOOD_CODES) == {"soup": 1, "apple": 2}
    assert W.other_food("soup") == "apple" and W.other_food(2) == "soup"


def test_the_world_constants_cannot_be_changed_by_a_caller():
    """One feeding world for every module: its tables are read-only (a caller that edits them would change the
    world under every other module)."""
    for table in (W.FOODS, W.FOOD_CODES, W.RANGES, W.FOOD_HEIGHT, W.PLATE_RADIUS):
        with pytest.raises(TypeError):
            table["soup"] = 0.0
    with pytest.raises((TypeError, AttributeError)):
        W.CONTEXT_NAMES.append("spoon")  # type: ignore[attr-defined]


def test_the_experiment_keeps_no_robot_between_calls(robot):
    """No module-level robot in the experiment: a caller's robot is used, none is cached in the module."""
    F.make_feeding_demos(n_per_food=1, seed=3, robot=robot)
    F.make_feeding_demos(n_per_food=1, seed=3)
    assert not [k for k, v in vars(F).items() if isinstance(v, RobotModel)]
    assert not hasattr(F, "default_robot")


# ------------------------------------------------------------------------------------------ demonstrations
def test_demo_set_layout(demos):
    assert demos.n_demos == 40 and demos.n_dofs == 6 and demos.n_context == 7
    assert demos.dof_names == ["x", "y", "z", "rx", "ry", "rz"]
    assert demos.context_names == ["soup_x", "soup_y", "apple_x", "apple_y", "head_x", "head_y", "choice"]
    choice = demos.contexts[:, 6]
    assert sorted(set(choice.tolist())) == [1.0, 2.0]
    assert np.sum(choice == 1) == 20 and np.sum(choice == 2) == 20
    np.testing.assert_array_equal(demos.labels, choice.astype(int))
    for c in demos.contexts:  # every demo in its own, valid scene
        s = W.Scene(tuple(c[0:2]), tuple(c[2:4]), tuple(c[4:6]))
        assert s.in_ranges()
    assert len({tuple(c[:6]) for c in demos.contexts}) == 40


def test_demos_are_deterministic():
    a = F.make_feeding_demos(n_per_food=2, seed=7)
    b = F.make_feeding_demos(n_per_food=2, seed=7)
    for x, y in zip(a.trajectories, b.trajectories):
        np.testing.assert_array_equal(x, y)


def test_every_demo_is_ik_feasible_on_the_panda(demos, robot):
    for y in demos.trajectories:
        res = Clik(robot, IKSettings(extrapolate=False)).solve_path(*split_pose_vectors(y))  # as demonstration()
        assert res.success
        assert res.max_position_error < POS_TOL and res.max_orientation_error_deg < np.rad2deg(ROT_TOL)
        assert np.all(res.q >= robot.lower) and np.all(res.q <= robot.upper)
        assert robot.speed_ratio(res.q, W.DEMO_DURATION) <= 1.0  # no jumps: joint speeds within limits


def test_demos_do_the_task(demos, robot):
    home = robot.fk(PANDA_HOME)[0]
    for y, c in zip(demos.trajectories, demos.contexts):
        s = W.Scene(tuple(c[0:2]), tuple(c[2:4]), tuple(c[4:6]))
        food = W.food_name(c[6])
        other = "apple" if food == "soup" else "soup"
        pos = y[:, :3]
        np.testing.assert_allclose(pos[0], home, atol=1e-9)  # starts at the robot's home posture
        assert np.linalg.norm(pos[-1] - s.mouth) < 0.015  # stops at the mouth
        assert np.min(np.linalg.norm(pos - s.food_point(food), axis=1)) < 0.03  # reaches the food
        assert np.min(np.linalg.norm(pos - s.food_point(other), axis=1)) > W.OTHER_PLATE_CLEARANCE
        # arrives along the face normal: the last 10 % of the path comes from the side of the robot
        approach = pos[-1] - pos[int(0.84 * len(pos))]
        if np.linalg.norm(approach) > 0.03:
            assert np.dot(approach / np.linalg.norm(approach), -s.face_normal) > 0.8
        # spoon level (bowl up) at the mouth: small tilt
        assert np.linalg.norm(y[-1, 3:5]) < np.deg2rad(10)
    rot = np.concatenate([y[:, 3:] for y in demos.trajectories])
    assert np.all(np.linalg.norm(rot, axis=1) < np.pi)  # far from the wrap, continuous


def test_demos_are_not_one_curve_plus_noise(demos):
    # the timing varies: the phase of the lowest point (the food contact) spreads over several percent
    z_low = [np.argmin(y[:, 2]) / (len(y) - 1) for y in demos.trajectories[::2]]  # soup demos
    assert np.std(z_low) > 0.01
    # the shapes differ beyond white noise: smooth, large differences between demos of the same food
    soups = [y for y, c in zip(demos.trajectories, demos.contexts) if c[6] == 1]
    d = np.linalg.norm(soups[0][:, :3] - soups[1][:, :3], axis=1)
    assert d.max() > 0.05
    assert np.max(np.abs(np.diff(soups[0][:, :3], 2, axis=0))) < 0.01  # smooth (no per-sample noise)


# ------------------------------------------------------------------------------------------ quick run
def test_quick_run_outputs(quick):
    out, r = quick
    for key in ("n_params", "n_latent", "n_components", "eval_scenes", "food_correct_rate", "plate_hit_rate",
                "mouth_hit_rate", "ik_success_rate", "out_of_range_no_action_rate"):
        assert key in r, key
    assert r["n_params"] == 90 and r["eval_scenes"] == 10
    assert 10 <= r["n_latent"] <= 40
    assert r["dim_x"] == 7 + r["n_latent"]
    assert r["n_components"] == 2
    assert (out / "fig5_feeding.png").stat().st_size > 20000
    saved = json.loads((out / "results.json").read_text())
    assert saved["n_latent"] == r["n_latent"]
    assert "| latent dimension M_f |" in (out / "summary.md").read_text()
    assert r["timings"]["demos_s"] + r["timings"]["fit_s"] + r["timings"]["evaluate_s"] < 60


def test_component_food_mapping_is_learned_from_the_data(quick, demos):
    from drgmm_core.model import DrGmmModel

    model = DrGmmModel.load(quick[0] / "feeding_model.npz")
    foods = F.component_foods(model)
    assert sorted(foods.values()) == ["apple", "soup"]
    nu = model.latents(demos.trajectories)
    comp = model.gmm_.predict(np.hstack([demos.contexts, nu]))
    for k, food in foods.items():
        assert np.all(demos.contexts[comp == k, 6] == W.FOOD_CODES[food])


def test_quick_run_when_the_model_acts(quick):
    """When the model acts (the context passes its support test) it picks the right food and its mean path hits
    the plate and the mouth and is feasible for the Panda. The model also refuses meaningless contexts."""
    r = quick[1]
    assert r["food_correct_rate_when_acting"] >= 0.98
    assert r["plate_hit_rate_when_acting"] >= 0.95
    assert r["mouth_hit_rate_when_acting"] >= 0.95
    assert r["ik_success_rate_when_acting"] >= 0.95
    assert r["other_plate_clear_rate"] >= 0.9
    assert r["in_support_rate"] >= 0.9
    assert r["food_correct_rate_ignoring_support"] >= 0.98
    assert r["intermediate_choice_no_action_rate"] >= 0.9
    assert r["out_of_range_no_action_by_distance"]["0.30-0.40 m"] > r["out_of_range_no_action_by_distance"][
        "0.10-0.20 m"]
    assert r["plate_distance_median"] < 0.015 and r["mouth_distance_median"] < 0.01


def test_quick_run_meets_the_strict_targets(quick):
    """The targets, strict: a trial without an action fails every check. (The model's chi2(0.999) support test,
    with 20 demos per component in a 7-D context, refuses about 1 % of in-range scenes: measured 0.8 % on 2000
    trials of a validation seed, so with these fixed seeds the quick run's 20 trials all act.)"""
    r = quick[1]
    assert r["in_support_rate"] == 1.0
    assert r["food_correct_rate"] >= 0.98
    assert r["plate_hit_rate"] >= 0.95
    assert r["mouth_hit_rate"] >= 0.95
    assert r["ik_success_rate"] >= 0.95
