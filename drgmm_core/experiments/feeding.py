"""The feeding experiment (paper Sec. V-B, Fig. 5): simulated kinesthetic teaching on a Panda and its evaluation.

The world (scene, ranges, geometry, food codes, context layout, tolerances, the spoon) is
:mod:`drgmm_core.tasks.feeding`; this module draws demonstrations in it, fits the model and evaluates it.

Demonstrations (what a person guiding the robot by hand does)
-------------------------------------------------------------
A demonstration is the pose of the spoon frame (``tasks.feeding.SPOON_OFFSET``: the bowl centre, x the spoon
direction, z the bowl normal) as a 6-DoF vector [x, y, z, r_x, r_y, r_z] (``robot.kinematics.pose_to_vector``:
position and rotation vector relative to the level, forward-pointing spoon), sampled on ``n_steps`` points. Key
poses, in order:

1. rest at the robot's home posture;
2. above the chosen plate, the spoon turned toward the plate (yaw = bearing of the plate from the base);
3. food-specific motion (the *food phase*): soup — dip tip-down (35 deg) behind the centre, scoop through the
   centre along the spoon direction while levelling it, lift; apple — tilt tip-down (45 deg) above the centre,
   stab down onto the apple, lift and level the spoon;
4. carry with the spoon level through a free via point to a point 0.10 m in front of the face (along its normal),
   the spoon turning toward the face;
5. approach the mouth along the face normal, stop there and hold.

Human-like variability: every key pose is jittered (position and angles, larger for free via points than for
contact points), the segment durations are warped (log-normal factors, renormalised: a different timing in every
demo), the poses between keys are a shape-preserving (PCHIP) interpolation, and a smooth random perturbation
(a few low-frequency sinusoids, zero at both ends) is added. Every demonstration is checked with the Panda IK
(every sample within 1 mm / 1 deg, joints inside their limits, joint speeds within the velocity limits when
the demonstration lasts ``DEMO_DURATION`` = 10 s, i.e. no jump between IK branches); an infeasible one is redrawn.

Contexts: s = [soup x, soup y, apple x, apple y, head x, head y, choice], choice 1 = soup, 2 = apple
(``tasks.feeding.CONTEXT_NAMES``, ``Scene.context``).

Evaluation (``evaluate``)
-------------------------
On new scenes (a seed distinct from the data seed), for each scene and food: condition the model, decode the
selected component's conditional mean, and check (distances in 3-D to the food point / mouth; the checks are
``tasks.feeding.feeding_checks``, the same the executor reports):

* food: the selected component's food (learned: the component's mean choice value) is the requested one;
* plate hit: during the food phase (phase in ``FOOD_PHASE``, the nominal window widened by the timing spread)
  the spoon passes within 2 cm of the chosen plate's food point;
* clear of the other plate: never within 8 cm of the other plate's food point;
* mouth hit: the last pose is within 2 cm of the mouth;
* IK: the Panda reaches every waypoint within 1 mm / 1 deg inside its joint limits (the joint speed at the
  demonstrations' pace is reported apart, ``ik_within_velocity_limits_rate``).

A trial without an action (context not supported) fails every check. Scenes with objects outside the ranges
measure how often the model answers "no action".
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.spatial.transform import Rotation

from ..model.demos import DemoSet
from ..model.reduction import n_latent_for_variance
from ..robot.ik import Clik, IKSettings
from ..robot.kinematics import PANDA_HOME, RobotModel, poses_to_vectors, split_pose_vectors
from ..tasks.feeding import (CONTEXT_NAMES, DEMO_DURATION, DOF_NAMES, FOOD_HEIGHT, FOOD_PHASE, FOODS, HEAD_RANGE,
                             N_STEPS, PLATE_RADIUS, PLATE_RANGE, PRE_MOUTH_DISTANCE, Scene, feeding_checks,
                             feeding_robot, food_name, out_of_range_scene, random_scene)


# ============================================================================ demonstrations
@dataclass
class _Key:
    t: float  # nominal phase
    p: np.ndarray  # position (3,)
    a: np.ndarray  # yaw, pitch (tip down > 0), roll (rad)
    sp: float  # position jitter std (m)
    sa: float  # angle jitter std (rad)


def _bearing(xy) -> float:
    return float(np.arctan2(xy[1], xy[0]))


def _key_poses(scene: Scene, food: str, robot: RobotModel) -> list[_Key]:
    deg = np.deg2rad
    home_p, home_R = robot.fk(PANDA_HOME)
    home_a = Rotation.from_matrix(home_R).as_euler("ZYX")
    plate = scene.food_point(food)
    yaw_p = _bearing(plate[:2])
    u = np.array([np.cos(yaw_p), np.sin(yaw_p), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    mouth, n = scene.mouth, scene.face_normal
    yaw_m = _bearing(-n[:2])
    pre = mouth + PRE_MOUTH_DISTANCE * n
    keys = [_Key(0.0, home_p, home_a, 0.0, 0.0), _Key(0.04, home_p, home_a, 0.003, deg(1))]
    if food == "soup":
        keys += [
            _Key(0.22, plate - 0.05 * u + 0.09 * up, np.array([yaw_p, deg(20), 0.0]), 0.012, deg(4)),
            _Key(0.30, plate - 0.04 * u + 0.004 * up, np.array([yaw_p, deg(35), 0.0]), 0.006, deg(4)),
            _Key(0.38, plate + 0.04 * u, np.array([yaw_p, deg(8), 0.0]), 0.006, deg(3)),
            _Key(0.48, plate + 0.05 * u + 0.12 * up, np.array([yaw_p, 0.0, 0.0]), 0.012, deg(3)),
        ]
    else:
        keys += [
            _Key(0.22, plate + 0.10 * up, np.array([yaw_p, deg(30), 0.0]), 0.012, deg(4)),
            _Key(0.30, plate + 0.045 * up, np.array([yaw_p, deg(45), 0.0]), 0.006, deg(4)),
            _Key(0.36, plate, np.array([yaw_p, deg(45), 0.0]), 0.006, deg(3)),
            _Key(0.40, plate + 0.005 * up, np.array([yaw_p, deg(45), 0.0]), 0.004, deg(2)),
            _Key(0.50, plate + 0.13 * up, np.array([yaw_p, deg(10), 0.0]), 0.012, deg(3)),
        ]
    lift = keys[-1].p
    via = 0.5 * (lift + pre)
    via[2] = max(lift[2], pre[2]) + 0.05
    keys += [
        _Key(0.64, via, np.array([0.5 * (yaw_p + yaw_m), 0.0, 0.0]), 0.03, deg(5)),
        _Key(0.78, pre, np.array([yaw_m, 0.0, 0.0]), 0.008, deg(3)),
        _Key(0.90, mouth, np.array([yaw_m, 0.0, 0.0]), 0.003, deg(2)),
        _Key(1.0, mouth, np.array([yaw_m, 0.0, 0.0]), 0.0, 0.0),
    ]
    return keys


def _warp_times(t: np.ndarray, rng: np.random.Generator, spread: float = 0.15) -> np.ndarray:
    dur = np.diff(t) * np.exp(spread * rng.standard_normal(len(t) - 1))
    return np.concatenate([[0.0], np.cumsum(dur) / dur.sum()])


def _smooth_noise(rng: np.random.Generator, z: np.ndarray, amp: float, n_waves: int = 4) -> np.ndarray:
    taper = np.sin(np.pi * z) ** 2
    out = np.zeros_like(z)
    for k in range(1, n_waves + 1):
        out += rng.normal(0.0, amp / np.sqrt(n_waves)) * np.sin(k * np.pi * z + rng.uniform(0, 2 * np.pi))
    return out * taper


def _draw_demonstration(scene: Scene, food: str, rng: np.random.Generator, n_steps: int,
                        robot: RobotModel) -> np.ndarray:
    keys = _key_poses(scene, food, robot)
    t = _warp_times(np.array([k.t for k in keys]), rng)
    P = np.stack([k.p + k.sp * rng.standard_normal(3) for k in keys])
    A = np.stack([k.a + k.sa * rng.standard_normal(3) for k in keys])
    # the mouth hold: the same pose at both of the last two keys; the home rest likewise
    P[-1], A[-1] = P[-2], A[-2]
    P[0] = P[1] = keys[0].p
    A[0] = A[1] = keys[0].a
    z = np.linspace(0.0, 1.0, n_steps)
    pos = PchipInterpolator(t, P, axis=0)(z)
    ang = PchipInterpolator(t, A, axis=0)(z)
    pos += np.stack([_smooth_noise(rng, z, 0.003) for _ in range(3)], axis=1)
    ang += np.stack([_smooth_noise(rng, z, np.deg2rad(1.5)) for _ in range(3)], axis=1)
    R = Rotation.from_euler("ZYX", ang).as_matrix()
    return poses_to_vectors([(p, r) for p, r in zip(pos, R)])


def demonstration(scene: Scene, food: str | int, rng: np.random.Generator, n_steps: int = N_STEPS,
                  robot: RobotModel | None = None, max_tries: int = 20, return_ik: bool = False):
    """One demonstration (n_steps, 6) of feeding ``food`` in ``scene``, feasible on the Panda: IK within 1 mm /
    1 deg and the joint limits at every sample, joint speeds within the velocity limits over ``DEMO_DURATION``
    (redrawn up to ``max_tries`` times; RuntimeError if never feasible). With ``return_ik`` also the IKResult.
    ``robot``: the feeding robot (built by ``feeding_robot()`` when not given: pass one to draw many).

    Parameters
    ----------
    scene : Scene
        The scene.
    food : str or int
        The food to feed.
    rng : Generator
        Random source.
    n_steps : int
        Samples of the demonstration.
    robot : RobotModel, optional
        The feeding robot.
    max_tries : int
        Draws before giving up.
    return_ik : bool
        Also return the IK result.

    Returns
    -------
    y : (n_steps, 6) array
    ik : IKResult
        Only with ``return_ik``.
    """
    f = food_name(food)
    robot = feeding_robot() if robot is None else robot
    clik = Clik(robot, IKSettings(extrapolate=False))  # judge the demonstration, not the warm start
    for _ in range(max_tries):
        y = _draw_demonstration(scene, f, rng, n_steps, robot)
        ik = clik.solve_path(*split_pose_vectors(y))
        if ik.success and robot.speed_ratio(ik.q, DEMO_DURATION) <= 1.0:
            return (y, ik) if return_ik else y
    raise RuntimeError(f"no IK-feasible {f} demonstration for {scene} in {max_tries} draws")


def mannequin_scene(scene: Scene, mouth_offset=(0.0, 0.0, 0.0)) -> Scene:
    """The scene the teacher actually fed: the mouth displaced by ``mouth_offset`` from where the context (the
    head tag and its offset, ``tasks.feeding.HEAD_OFFSET``) puts it.

    Parameters
    ----------
    scene : Scene
        The scene as perceived (its context is what the demonstration records).
    mouth_offset : (float, float, float)
        Metres, in the face's frame: to the face's left (the robot's right when it faces the robot), toward the
        robot (along ``Scene.face_normal``), up.

    Returns
    -------
    Scene
        ``scene`` with the mouth moved (plates unchanged).
    """
    left, toward, up = (float(v) for v in mouth_offset)
    n = scene.face_normal
    side = np.array([-n[1], n[0]])  # n rotated by +90 deg about z: the left of a face looking along n
    xy = np.asarray(scene.head_xy, float) + left * side + toward * n[:2]
    return Scene(scene.soup_xy, scene.apple_xy, (float(xy[0]), float(xy[1])), scene.table_z,
                 scene.mouth_height + up)


def make_feeding_demos(n_per_food: int = 20, seed: int = 0, n_steps: int = N_STEPS,
                       robot: RobotModel | None = None, mouth_offset=(0.0, 0.0, 0.0)) -> DemoSet:
    """n_per_food demonstrations of each food, each in its own random scene; labels 1 = soup, 2 = apple.

    Parameters
    ----------
    n_per_food : int
    seed : int
        The data seed (scenes, jitter, timing).
    n_steps : int
        Samples per demonstration.
    robot : RobotModel, optional
        The feeding robot (default: a new ``feeding_robot()``).
    mouth_offset : (float, float, float)
        A systematic teaching error (:func:`mannequin_scene`): the teacher fed a mouth this far from where the
        recorded context puts it. (0, 0, 0) (the default) draws the same demonstrations as before the option.

    Returns
    -------
    DemoSet
        Trajectories (n_steps, 6), contexts of the perceived scenes, labels.
    """
    rng = np.random.default_rng(seed)
    robot = feeding_robot() if robot is None else robot
    biased = any(float(v) != 0.0 for v in mouth_offset)
    trajs, ctx, labels = [], [], []
    for _ in range(int(n_per_food)):
        for code in (1, 2):
            while True:
                scene = random_scene(rng)
                taught = mannequin_scene(scene, mouth_offset) if biased else scene
                try:
                    y = demonstration(taught, code, rng, n_steps, robot)
                except RuntimeError:
                    continue  # a scene with no feasible demonstration: draw another scene
                break
            trajs.append(y)
            ctx.append(scene.context(code))
            labels.append(code)
    return DemoSet(trajs, np.array(ctx), DOF_NAMES, CONTEXT_NAMES, np.array(labels))


# ============================================================================ evaluation
def component_foods(model) -> dict[int, str]:
    """Food of each component learned from the data: its mean choice value rounded to the nearest food code.

    Parameters
    ----------
    model : DrGmmModel
        A fitted feeding model.

    Returns
    -------
    dict of int to str
    """
    ci = model.context_names_.index("choice") if "choice" in model.context_names_ else model.n_context_ - 1
    out = {}
    for k, mu in enumerate(model.gmm_.means[:, ci]):
        code = int(np.clip(np.round(mu), min(FOODS), max(FOODS)))
        out[k] = FOODS[code]
    return out


def trial_metrics(scene: Scene, food: str, y: np.ndarray, robot: RobotModel) -> dict[str, Any]:
    """The checks of one decoded trajectory y (T, 6) for ``food`` in ``scene``: the feeding checks of its spoon
    path (``plate_distance`` is their food distance) and the Panda IK's.

    Parameters
    ----------
    scene : Scene
        The scene.
    food : str
        The food requested.
    y : (T, 6) array
        Decoded pose trajectory.
    robot : RobotModel
        The feeding robot.

    Returns
    -------
    dict
    """
    checks = feeding_checks(scene, food, y[:, :3])
    ik = Clik(robot).solve_path(*split_pose_vectors(y), stop_on_failure=False)
    return {"ik_speed_ratio": robot.speed_ratio(ik.q, DEMO_DURATION), "plate_distance": checks.food_distance,
            "other_plate_distance": checks.other_plate_distance, "mouth_distance": checks.mouth_distance,
            "plate_hit": checks.plate_hit, "other_plate_clear": checks.other_plate_clear,
            "mouth_hit": checks.mouth_hit, "ik_success": ik.success,
            "ik_max_position_error": ik.max_position_error,
            "ik_max_orientation_error_deg": ik.max_orientation_error_deg,
            "ik_max_joint_step": ik.max_joint_step}


def evaluate(model, n_scenes: int = 50, seed: int = 1234, n_out_of_range: int | None = None,
             n_steps: int = N_STEPS, robot: RobotModel | None = None) -> dict[str, Any]:
    """The feeding experiment's evaluation on new scenes (see the module docstring).

    Parameters
    ----------
    model : DrGmmModel
        A model fitted on feeding demonstrations.
    n_scenes : int
        In-range evaluation scenes (each with both foods); half as many for the intermediate choice value.
    seed : int
        Evaluation seed (the out-of-range and intermediate-choice scenes use ``[seed, 1]`` and ``[seed, 2]``).
    n_out_of_range : int, optional
        Out-of-range scenes (default ``n_scenes``).
    n_steps : int
        Waypoints of the decoded trajectories.
    robot : RobotModel, optional
        The feeding robot (default: a new ``feeding_robot()``).

    Returns
    -------
    dict
        The rates, distances and diagnostics (``results.json``), and ``trials``: one record per scene and food.
    """
    robot = feeding_robot() if robot is None else robot
    rng = np.random.default_rng(seed)
    foods = component_foods(model)
    trials = []
    for i in range(int(n_scenes)):
        scene = random_scene(rng)
        trials += [_trial(model, i, scene, food, foods, n_steps, robot) for food in ("soup", "apple")]
    n_out = int(n_scenes) if n_out_of_range is None else int(n_out_of_range)
    outs = _out_of_range_trials(model, n_out, np.random.default_rng([seed, 1]))
    # intermediate (meaningless) choice values on the in-range scenes: 1.5 is neither food
    mid_rng = np.random.default_rng([seed, 2])
    mid = [not model.condition(np.r_[random_scene(mid_rng).context("soup")[:6], 1.5]).in_support
           for _ in range(max(int(n_scenes) // 2, 1))]
    res = _rates(model, trials, outs, mid, foods, n_scenes, seed)
    res["trials"] = trials
    return res


def _trial(model, i: int, scene: Scene, food: str, foods: dict[int, str], n_steps: int,
           robot: RobotModel) -> dict[str, Any]:
    """The record of one evaluation trial: scene index, food, support, selected component and the checks."""
    c = model.condition(scene.context(food))
    rec: dict[str, Any] = {"scene": i, "food": food, "in_support": bool(c.in_support), "component": c.component,
                           "component_food": None if c.component is None else foods[c.component]}
    rec["food_correct"] = rec["component_food"] == food
    # diagnostic: the most responsible component whatever the support test says
    best = int(np.argmax(c.responsibilities))
    rec["food_correct_ignoring_support"] = foods[best] == food
    if c.in_support:
        rec.update(trial_metrics(scene, food, model.trajectory(c.latent_mean, n_steps), robot))
    else:
        rec.update({"plate_hit": False, "other_plate_clear": False, "mouth_hit": False, "ik_success": False})
    return rec


def _out_of_range_trials(model, n_out: int, rng: np.random.Generator) -> list[dict[str, Any]]:
    """For each of ``n_out`` out-of-range scenes and both foods: how far out, and whether the model refuses."""
    outs = []
    for _ in range(n_out):
        scene = out_of_range_scene(rng)
        for food in ("soup", "apple"):
            c = model.condition(scene.context(food))
            outs.append({"distance_outside": scene.distance_outside(), "no_action": not c.in_support})
    return outs


def _rate(key: str, rows: list[dict[str, Any]]) -> float:
    return float(np.mean([bool(r[key]) for r in rows])) if rows else float("nan")


def _rates(model, trials: list[dict], outs: list[dict], mid: list[bool], foods: dict[int, str], n_scenes: int,
           seed: int) -> dict[str, Any]:
    """The evaluation's summary (every key of ``results.json`` that ``evaluate`` produces, in a fixed order)."""
    ok = [t for t in trials if t["in_support"]]
    res: dict[str, Any] = {
        "n_params": int(model.n_dofs_ * model.n_basis), "n_latent": int(model.n_latent_),
        "n_components": int(model.gmm_.n_components), "eval_scenes": int(n_scenes),
        "food_correct_rate": _rate("food_correct", trials), "plate_hit_rate": _rate("plate_hit", trials),
        "mouth_hit_rate": _rate("mouth_hit", trials), "ik_success_rate": _rate("ik_success", trials),
        "out_of_range_no_action_rate": _rate("no_action", outs),
        "other_plate_clear_rate": _rate("other_plate_clear", trials),
        "in_support_rate": _rate("in_support", trials),
        "all_checks_rate": float(np.mean([t["food_correct"] and t["plate_hit"] and t["mouth_hit"]
                                          and t["ik_success"] and t["other_plate_clear"] for t in trials])),
        "intermediate_choice_no_action_rate": float(np.mean(mid)),
        "food_correct_rate_ignoring_support": _rate("food_correct_ignoring_support", trials),
        "food_correct_rate_when_acting": _rate("food_correct", ok),
        "plate_hit_rate_when_acting": _rate("plate_hit", ok),
        "mouth_hit_rate_when_acting": _rate("mouth_hit", ok),
        "ik_success_rate_when_acting": _rate("ik_success", ok),
        "component_foods": {str(k): v for k, v in foods.items()},
        "component_choice_means": model.gmm_.means[:, model.n_context_ - 1].tolist(),
        "eval_seed": int(seed), "n_trials": len(trials), "n_out_of_range_trials": len(outs),
    }
    res["ik_within_velocity_limits_rate"] = float(np.mean(
        [t["ik_success"] and t["ik_speed_ratio"] <= 1.0 for t in trials]))
    for key in ("plate_distance", "other_plate_distance", "mouth_distance", "ik_max_position_error",
                "ik_max_orientation_error_deg", "ik_max_joint_step", "ik_speed_ratio"):
        v = np.array([t[key] for t in ok]) if ok else np.array([np.nan])
        res[f"{key}_median"] = float(np.median(v))
        res[f"{key}_max" if key != "other_plate_distance" else f"{key}_min"] = float(
            np.max(v) if key != "other_plate_distance" else np.min(v))
    for food in ("soup", "apple"):
        rows = [t for t in trials if t["food"] == food]
        res[f"{food}_plate_hit_rate"] = _rate("plate_hit", rows)
        res[f"{food}_mouth_hit_rate"] = _rate("mouth_hit", rows)
    # no-action rate by how far out the displaced object is
    bins = [(0.10, 0.20), (0.20, 0.30), (0.30, 0.40)]
    res["out_of_range_no_action_by_distance"] = {
        f"{a:.2f}-{b:.2f} m": _rate("no_action", [o for o in outs if a <= o["distance_outside"] < b])
        for a, b in bins}
    return res


# ============================================================================ figure
_COLOURS = MappingProxyType({"soup": "tab:orange", "apple": "tab:green"})
_LABEL_BOX = MappingProxyType({"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})


def plot_scene(model, scene: Scene, demos: DemoSet | None, path: str | Path, n_samples: int = 5, seed: int = 0,
               n_steps: int = N_STEPS) -> Path:
    """Fig. 5: (a) top view of a scene — plates, head and face direction, the conditioned mean spoon path of
    each food with a few samples of p(nu | s), and the training demonstrations (each from its own scene) in
    light colours; (b) spoon height over the phase; units are metres. Returns the written PNG's path.

    Parameters
    ----------
    model : DrGmmModel
        The fitted model.
    scene : Scene
        The scene drawn.
    demos : DemoSet or None
        The training demonstrations.
    path : str or Path
        The PNG to write.
    n_samples : int
        Samples per food.
    seed : int
        Seed of the samples.
    n_steps : int
        Samples per trajectory.

    Returns
    -------
    Path
    """
    from . import figures

    fig = figures.new_figure(figsize=(14, 6))
    ax, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.35, 1]})
    if demos is not None:
        _draw_demos(ax, ax2, demos)
    _draw_scene_top_view(ax, scene)
    _draw_model_paths(ax, ax2, model, scene, n_samples, seed, n_steps)
    _finish_top_view(ax)
    _finish_height_view(ax2, scene)
    s, m = scene, scene.mouth
    fig.suptitle(f"Feeding (Fig. 5): soup plate ({s.soup_xy[0]:.2f}, {s.soup_xy[1]:.2f}) m, apple plate "
                 f"({s.apple_xy[0]:.2f}, {s.apple_xy[1]:.2f}) m, mouth ({s.head_xy[0]:.2f}, {s.head_xy[1]:.2f}, "
                 f"{m[2]:.2f}) m", fontsize=11)
    return figures.save(fig, Path(path), dpi=110)


def _draw_demos(ax, ax2, demos: DemoSet) -> None:
    """The training demonstrations, light: top view on ``ax``, height over the phase on ``ax2``."""
    for y, s in zip(demos.trajectories, demos.contexts):
        f = food_name(s[-1])
        ax.plot(y[:, 0], y[:, 1], color=_COLOURS[f], alpha=0.18, lw=0.8)
        ax2.plot(np.linspace(0, 1, len(y)), y[:, 2], color=_COLOURS[f], alpha=0.18, lw=0.8)


def _draw_scene_top_view(ax, scene: Scene) -> None:
    """Plates, head with its face direction, robot base and the range boxes, seen from above."""
    from matplotlib.patches import Circle, Rectangle

    for f in ("soup", "apple"):
        xy = scene.plate_xy(f)
        ax.add_patch(Circle(xy, PLATE_RADIUS[f], fc=_COLOURS[f], ec="k", alpha=0.25, lw=1.2))
        ax.plot(*xy, "+", color="k", ms=10)
        ax.annotate(f"{f} plate", (xy[0], xy[1] + PLATE_RADIUS[f] + 0.015), ha="center", va="bottom",
                    fontsize=10, bbox=dict(_LABEL_BOX))
    m, nrm = scene.mouth, scene.face_normal
    ax.add_patch(Circle(m[:2] - 0.09 * nrm[:2], 0.09, fc="0.85", ec="k", lw=1.2))
    ax.plot(m[0], m[1], "o", color="tab:red", ms=7, label="mouth")
    ax.annotate("", xy=m[:2] + 0.12 * nrm[:2], xytext=m[:2],
                arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 1.5})
    ax.annotate("head\n(arrow: face direction)", (m[0] - 0.09 * nrm[0], m[1] - 0.09 * nrm[1] + 0.1),
                ha="center", va="bottom", fontsize=9, bbox=dict(_LABEL_BOX))
    ax.plot(0, 0, "ks", ms=9, label="robot base")
    (px0, px1), (py0, py1) = PLATE_RANGE
    ax.add_patch(Rectangle((px0, py0), px1 - px0, py1 - py0, fill=False, ls=":", ec="0.4",
                           label="plate range"))
    (hx0, hx1), (hy0, hy1) = HEAD_RANGE
    ax.add_patch(Rectangle((hx0, hy0), hx1 - hx0, hy1 - hy0, fill=False, ls="--", ec="0.4",
                           label="head range"))


def _draw_model_paths(ax, ax2, model, scene: Scene, n_samples: int, seed: int, n_steps: int) -> None:
    """For each food: the conditioned mean spoon path and ``n_samples`` samples of p(nu | s) (or "no action")."""
    z = np.linspace(0, 1, n_steps)
    for f in ("soup", "apple"):
        col = _COLOURS[f]
        c = model.condition(scene.context(f))
        if not c.in_support:
            ax.plot([], [], color=col, label=f"{f}: no action")
            continue
        y = model.trajectory(c.latent_mean, n_steps)
        for k, smp in enumerate(model.sample(scene.context(f), n_samples, seed=seed, n_steps=n_steps,
                                             component="max")):
            ax.plot(smp.trajectory[:, 0], smp.trajectory[:, 1], "--", color=col, lw=0.9,
                    label=f"{f}: samples of p(ν|s)" if k == 0 else None)
            ax2.plot(z, smp.trajectory[:, 2], "--", color=col, lw=0.9)
        ax.plot(y[:, 0], y[:, 1], color=col, lw=2.8, label=f"{f}: conditioned mean (comp. {c.component})")
        ax.plot(y[-1, 0], y[-1, 1], "o", mfc="none", mec=col, ms=10)
        ax2.plot(z, y[:, 2], color=col, lw=2.8, label=f"{f}: conditioned mean")


def _finish_top_view(ax) -> None:
    ax.plot([], [], color="0.5", alpha=0.5, lw=0.8, label="training demos, each in its own scene")
    ax.set_xlabel("x (m), forward from the robot base")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.set_xlim(-0.3, 0.95)
    ax.set_ylim(-0.45, 0.45)
    ax.grid(alpha=0.3)
    ax.set_title("(a) top view: scene and spoon paths (bowl centre)")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.95)


def _finish_height_view(ax2, scene: Scene) -> None:
    for f in ("soup", "apple"):
        ax2.axhline(scene.table_z + FOOD_HEIGHT[f], color=_COLOURS[f], ls=":", lw=1.2,
                    label=f"{f} food height")
    ax2.axhline(scene.mouth[2], color="tab:red", ls=":", lw=1.2, label="mouth height")
    ax2.axvspan(*FOOD_PHASE, color="0.9", zorder=0, label="food phase (evaluation)")
    ax2.set_xlabel("phase z (0 = start, 1 = end)")
    ax2.set_ylabel("spoon height above the robot base (m)")
    ax2.set_title("(b) spoon height")
    ax2.grid(alpha=0.3)
    ax2.legend(loc="upper right", fontsize=8, framealpha=0.9)


# ============================================================================ pipeline
#: eq. (30) level. At the letters' 0.98 these demonstrations give M_f = 13 (reported as n_latent_at_rho_0.98);
#: 0.998 keeps 99.8 % of the squared singular values and gives a latent size close to the paper's 27.
RHO = 0.998


def run(out_dir: str | Path, quick: bool = False, seed: int = 0, eval_seed: int = 1234,
        rho: float = RHO) -> dict[str, Any]:
    """Demos (seed) -> DrGmmModel(n_basis=15, rho) -> evaluation on new scenes (eval_seed) -> fig5, results.json,
    summary.md in out_dir.

    Parameters
    ----------
    out_dir : str or Path
        Output folder.
    quick : bool
        A smaller run.
    seed : int
        Seed of the demonstrations.
    eval_seed : int
        Seed of the evaluation scenes.
    rho : float
        Variance kept by the reduction (eq. 30).

    Returns
    -------
    dict
        What results.json holds.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from ..model.drgmm import DrGmmModel

    robot = feeding_robot()
    timings = {}
    t0 = time.perf_counter()
    demos = make_feeding_demos(20, seed=seed, robot=robot)
    timings["demos_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = DrGmmModel(n_basis=15, rho=rho, seed=seed).fit(demos)
    timings["fit_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    n_scenes = 10 if quick else 50
    res = evaluate(model, n_scenes=n_scenes, seed=eval_seed, robot=robot)
    timings["evaluate_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    fig_scene = random_scene(np.random.default_rng([eval_seed, 3]))
    fig = plot_scene(model, fig_scene, demos, out / "fig5_feeding.png", seed=seed)
    timings["plot_s"] = time.perf_counter() - t0
    model_path = out / "feeding_model.npz"
    model.save(model_path)
    trials = res.pop("trials")
    res.update({
        "experiment": "feeding", "quick": bool(quick), "data_seed": int(seed), "rho": float(rho),
        "n_basis": 15, "n_dofs": 6, "n_demos": demos.n_demos, "n_context": demos.n_context,
        "explained_variance": float(model.dr_.explained_variance_), "component_rule": model.component_rule_,
        "n_latent_at_rho_0.98": int(n_latent_for_variance(model.dr_.singular_values_, 0.98)),
        "dim_x": int(demos.n_context + model.n_latent_), "timings": timings,
        "figure": str(fig), "model": str(model_path),
        "paper": {"n_params": 90, "n_latent": 27, "dim_x": 34, "n_demos": 40},
    })
    (out / "results.json").write_text(json.dumps(res, indent=2))
    (out / "trials.json").write_text(json.dumps(trials, indent=1, default=_json_default))
    (out / "summary.md").write_text(_summary(res))
    return res


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o))


def _summary(r: dict[str, Any]) -> str:
    t = r["timings"]
    return f"""# Feeding experiment (paper Sec. V-B)

Simulated kinesthetic teaching on a Panda (Pinocchio IK): {r['n_demos']} demonstrations (20 soup, 20 apple, data
seed {r['data_seed']}), 6-DoF spoon pose, N_f = 15 Gaussians per DoF, rho = {r['rho']}.
Evaluation on {r['eval_scenes']} new scenes x 2 foods (seed {r['eval_seed']}).

| quantity | ours | paper |
|---|---|---|
| ProMP parameters d N_f | {r['n_params']} | 90 |
| latent dimension M_f | {r['n_latent']} (explained {r['explained_variance']:.4f}) | 27 |
| dim x = dim s + M_f | {r['dim_x']} | 34 |
| components K ({r['component_rule']}) | {r['n_components']} | 2 foods |

| check (per scene and food) | rate |
|---|---|
| selected component is the requested food | {r['food_correct_rate']:.3f} |
| passes within 2 cm of the chosen plate in the food phase | {r['plate_hit_rate']:.3f} |
| stays 8 cm clear of the other plate | {r['other_plate_clear_rate']:.3f} |
| ends within 2 cm of the mouth | {r['mouth_hit_rate']:.3f} |
| Panda IK within 1 mm / 1 deg and limits at every waypoint | {r['ik_success_rate']:.3f} |
| all checks | {r['all_checks_rate']:.3f} |
| out-of-range scenes answered "no action" | {r['out_of_range_no_action_rate']:.3f} |
| choice = 1.5 answered "no action" | {r['intermediate_choice_no_action_rate']:.3f} |

Distances (median / worst): plate {100 * r['plate_distance_median']:.2f} / {100 * r['plate_distance_max']:.2f} cm,
mouth {100 * r['mouth_distance_median']:.2f} / {100 * r['mouth_distance_max']:.2f} cm, other plate (closest)
{100 * r['other_plate_distance_min']:.1f} cm. No action by distance outside the ranges:
{', '.join(f'{k}: {v:.2f}' for k, v in r['out_of_range_no_action_by_distance'].items())}.

Timings: demos {t['demos_s']:.1f} s, fit {t['fit_s']:.1f} s, evaluation {t['evaluate_s']:.1f} s,
figure {t['plot_s']:.1f} s. Figure: {r['figure']}.
"""


def main(argv: list[str] | None = None) -> int:
    """Command line: run the feeding experiment and print its summary.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default sys.argv).

    Returns
    -------
    int
        Exit status.
    """
    p = argparse.ArgumentParser(prog="python -m drgmm_core.experiments.feeding", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="build/feeding")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    r = run(a.out, quick=a.quick, seed=a.seed)
    print((Path(a.out) / "summary.md").read_text())
    return 0 if r else 1


if __name__ == "__main__":
    raise SystemExit(main())
