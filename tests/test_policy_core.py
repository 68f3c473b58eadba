"""drgmm_core.robot.policy: context -> GMR -> latent -> end-effector trajectory -> IK -> joint trajectory, or a clear
no-action reason. ROS-free.

The feeding model is made here as ``feeding.run`` makes it (20 demonstrations per food, seed 0, N_f = 15,
rho = RHO) into the session's tmp directory, shared with test_policy_node.py.
"""

from __future__ import annotations

import copy
import time
import warnings

import numpy as np
import pinocchio as pin
import pytest

from drgmm_core.experiments import feeding as F

from drgmm_core.tasks import feeding as W
from drgmm_core.errors import DrgmmInputError
from drgmm_core.model import DrGmmModel
from drgmm_core.robot.kinematics import (PANDA_ARM_JOINTS, PANDA_HOME, build_robot, rotation_vectors_to_matrices,
                                         tool_offset_se3)
from drgmm_core.robot.policy import REASONS, Action, NoAction, Policy, PolicySettings
from drgmm_core.tasks.feeding import SPOON_FRAME, SPOON_OFFSET, SPOON_TOOL_OFFSET, feeding_robot


def feeding_model_file(tmp_path_factory) -> str:
    """models/feeding.npz as feeding.run makes it, once per session (a file both test modules reuse)."""
    path = tmp_path_factory.getbasetemp() / "policy_feeding_model" / "feeding.npz"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        demos = F.make_feeding_demos(20, seed=0)
        DrGmmModel(n_basis=15, rho=F.RHO, seed=0).fit(demos).save(path)
    return str(path)


@pytest.fixture(scope="session")
def model_file(tmp_path_factory) -> str:
    return feeding_model_file(tmp_path_factory)


@pytest.fixture(scope="module")
def model(model_file) -> DrGmmModel:
    return DrGmmModel.load(model_file)


@pytest.fixture(scope="module")
def robot():
    return build_robot(tool_offset=SPOON_TOOL_OFFSET, tool_frame=SPOON_FRAME)


@pytest.fixture(scope="module")
def policy(model, robot) -> Policy:
    return Policy(model, robot)


@pytest.fixture(scope="module")
def contexts() -> np.ndarray:
    rng = np.random.default_rng(2024)
    return np.array([W.random_scene(rng).context(("soup", "apple")[i % 2]) for i in range(16)])


def _acting(policy: Policy, contexts: np.ndarray) -> list[tuple[np.ndarray, Action]]:
    out = []
    for s in contexts:
        a = policy.act(s)
        if a.ok:
            out.append((s, a))
    return out


# ------------------------------------------------------------------ pieces
def test_the_policy_decodes_with_the_model_decoder(model, robot, contexts):
    p = Policy(model, robot)
    assert not hasattr(p, "decoder") and not hasattr(p, "_decoders")  # no decoder of its own
    for n in (37, 100):
        p.settings = PolicySettings(n_waypoints=n)
        a = p.act(contexts[0])
        assert a.ok
        np.testing.assert_array_equal(a.poses, model.decoder(n) @ a.latent)
        np.testing.assert_allclose(a.poses, model.trajectory(a.latent, n), atol=1e-12)


def test_default_robot_is_the_feeding_robot(robot):
    panda = feeding_robot()
    assert robot.joint_names == list(PANDA_ARM_JOINTS)
    np.testing.assert_array_equal(robot.q_home, panda.q_home)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = panda.random_configuration(rng)
        np.testing.assert_allclose(robot.fk_matrix(q), panda.fk_matrix(q), atol=1e-12)
    np.testing.assert_allclose(tool_offset_se3(SPOON_TOOL_OFFSET).homogeneous, SPOON_OFFSET.homogeneous, atol=1e-15)


def test_settings_are_validated():
    for bad in ({"mode": "median"}, {"n_waypoints": 1}, {"duration": 0.0}, {"pos_tol": -1.0},
                {"max_iter": 2.5}, {"seed": -1}, {"duration": float("nan")}, {"max_speed_ratio": "fast"}):
        with pytest.raises(DrgmmInputError):
            PolicySettings(**bad)
    assert PolicySettings().replace(mode="sample").mode == "sample"


def test_policy_refuses_a_model_that_is_not_a_pose_model(model, robot):
    m = copy.copy(model)
    m.n_dofs_ = 3
    with pytest.raises(DrgmmInputError, match="6-DoF pose"):
        Policy(m, robot)


# ------------------------------------------------------------------ actions
def test_mean_actions_track_the_decoded_poses(policy, robot, contexts):
    acting = _acting(policy, contexts)
    assert len(acting) >= 12  # nearly every in-range feeding scene gets an action
    st = policy.settings
    for s, a in acting:
        assert a.positions.shape == (st.n_waypoints, robot.nq) == a.velocities.shape
        np.testing.assert_allclose(a.times, np.linspace(0, st.duration, st.n_waypoints))
        np.testing.assert_allclose(a.velocities, np.gradient(a.positions, a.times, axis=0))
        assert np.all(a.positions >= robot.lower) and np.all(a.positions <= robot.upper)
        c = policy.model.condition(s)
        assert a.component == c.component
        np.testing.assert_allclose(a.latent, c.latent_mean)
        np.testing.assert_allclose(a.responsibilities, c.responsibilities)
        np.testing.assert_allclose(a.poses, policy.model.trajectory(c.latent_mean, st.n_waypoints), atol=1e-12)
        for q, y in zip(a.positions, a.poses):  # every waypoint within the IK tolerances, checked by FK
            p, R = robot.fk(q)
            assert np.linalg.norm(p - y[:3]) <= st.pos_tol
            R_des = rotation_vectors_to_matrices(y[3:])[0]
            assert np.linalg.norm(pin.log3(R_des.T @ R)) <= st.rot_tol
        assert a.speed_ratio <= st.max_speed_ratio
        assert a.model_version == policy.model_version


def test_actions_are_deterministic_and_history_free(model, robot, contexts):
    p1, p2 = Policy(model, robot), Policy(model, robot)
    first = [p1.act(s) for s in contexts[:4]]
    again = [p2.act(s) for s in contexts[3::-1]][::-1]  # other order, other instance
    for a, b in zip(first, again):
        assert a.ok == b.ok
        if a.ok:
            np.testing.assert_array_equal(a.positions, b.positions)
            np.testing.assert_array_equal(a.velocities, b.velocities)


def test_batch_equals_single(policy, contexts):
    batch = policy.act_batch(np.vstack([contexts[:6], [[np.nan] * 7]]), start_index=0)
    assert batch[-1].reason == "nan_context"
    for i, (s, b) in enumerate(zip(contexts[:6], batch)):
        a = policy.act(s, index=i)
        assert a.ok == b.ok and a.index == b.index == i
        if a.ok:
            np.testing.assert_allclose(a.positions, b.positions, atol=1e-9)


def test_sample_mode_is_reproducible_by_index(model, robot, contexts):
    st = PolicySettings(mode="sample", seed=7)
    p1, p2 = Policy(model, robot, st), Policy(model, robot, st)
    s = contexts[0]
    a, b = p1.act(s, index=3), p2.act(s, index=3)
    assert a.ok and b.ok
    np.testing.assert_array_equal(a.latent, b.latent)
    np.testing.assert_array_equal(a.positions, b.positions)
    c = p1.act(s, index=4)
    assert not np.allclose(c.latent, a.latent)
    cond = model.condition(s)
    L = np.linalg.cholesky(cond.covariances[a.component])
    z = np.linalg.solve(L, a.latent - cond.means[a.component])
    np.testing.assert_allclose(z, np.random.default_rng([7, 3]).standard_normal(len(z)), atol=1e-8)
    # the draw is the GMR's one conditional-sampling formula, with the exploration scale
    half = Policy(model, robot, st.replace(exploration=0.5)).act(s, index=3)
    z3 = np.random.default_rng([7, 3]).standard_normal((1, len(z)))
    g = model.policy.condition(s[None])
    np.testing.assert_array_equal(half.latent, g.draw([0], [half.component], z3, 0.5)[0])
    # the internal counter: a replay of the same contexts gives the same samples
    p3, p4 = Policy(model, robot, st), Policy(model, robot, st)
    r3 = [p3.act(x) for x in contexts[:3]]
    r4 = [p4.act(x) for x in contexts[:3]]
    for x, y in zip(r3, r4):
        assert x.index == y.index and x.ok == y.ok
        if x.ok:
            np.testing.assert_array_equal(x.latent, y.latent)


def test_settings_change_takes_effect(model, robot, contexts):
    p = Policy(model, robot)
    p.settings = p.settings.replace(n_waypoints=40, duration=20.0)
    a = p.act(contexts[0])
    assert a.ok and a.positions.shape == (40, 7) and a.duration == 20.0


# ------------------------------------------------------------------ no action
def test_bad_contexts_give_reasons(policy, contexts):
    s = contexts[0]
    names = list(policy.context_names)
    cases = {
        "nan_context": (np.r_[s[:3], np.nan, s[4:]], None),
        "empty_context": ([], None),
        "wrong_length": (s[:5], None),
        "wrong_names": (s, names[::-1]),
        "out_of_support": (np.r_[2.5, s[1:]], None),  # the soup plate 2 m beyond the demonstrated range
    }
    for reason, (ctx, nm) in cases.items():
        r = policy.act(ctx, nm)
        assert isinstance(r, NoAction) and r.reason == reason, (reason, r)
        assert r.reason in REASONS and r.message and "\n" not in r.message
    assert policy.act([np.inf] * 7).reason == "nan_context"
    assert policy.act(["a"] * 7).reason == "nan_context"
    assert policy.act(np.r_[s[:6], 1.5]).reason == "out_of_support"  # neither soup nor apple
    assert policy.act(s, names).ok  # the right names are accepted
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # overflowing distances: out of support, quietly
        for huge in ([1e308] * 7, [-1e200] * 7, np.r_[s[:6], 1e300]):
            assert policy.act(huge).reason == "out_of_support"


def test_unreachable_robot_gives_ik_unreachable(model, contexts):
    arm3 = build_robot(joint_names=PANDA_ARM_JOINTS[:3])  # elbow and wrist locked: the spoon cannot follow
    p = Policy(model, arm3)
    r = p.act(contexts[0])
    assert isinstance(r, NoAction) and r.reason == "ik_unreachable"
    assert "waypoint" in r.message and "mm" in r.message


def test_joint_limits_are_reported(model, contexts):
    narrow = build_robot()
    narrow.lower = narrow.lower.copy()
    narrow.upper = narrow.upper.copy()
    narrow.lower[3], narrow.upper[3] = -2.37, -2.34  # the elbow held at its home angle: the plates are too low
    r = Policy(model, narrow).act(contexts[0])
    assert isinstance(r, NoAction) and r.reason == "joint_limits", r
    assert "outside the joint limits" in r.message


def test_too_fast_gives_velocity_limits(model, robot, contexts):
    p = Policy(model, robot, PolicySettings(duration=0.5))
    r = p.act(contexts[0])
    assert isinstance(r, NoAction) and r.reason == "velocity_limits"
    p.settings = PolicySettings(duration=0.5, max_speed_ratio=0.0)  # check off
    assert p.act(contexts[0]).ok


def test_speed_in_process(policy, contexts):
    """The core of a request (GMR + decode + IK of 100 Panda waypoints): a loose bound here (other processes share
    the machine); benchmarks/bench_policy.py measures it properly."""
    policy.act(contexts[0])
    ts = []
    for s in contexts:
        t = time.perf_counter()
        policy.act(s)
        ts.append(time.perf_counter() - t)
    assert np.median(ts) < 0.030, f"median {1e3 * np.median(ts):.1f} ms"


def test_first_waypoint_seed_is_cached(policy, model):
    assert policy.start_seeds.shape == (model.gmm_.n_components, 7)
    # the feeding demonstrations start at the home posture: the seeds are next to it
    assert np.max(np.abs(policy.start_seeds - PANDA_HOME)) < 0.1
