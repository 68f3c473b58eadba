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
from drgmm_core.robot.policy import REASONS, Action, JointState, NoAction, Policy, PolicySettings
from drgmm_core.robot.timing import sample_interpolant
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


def dense_peaks(a: Action, per_segment: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Largest |qdot| and |qddot| (n,) on the curve a joint_trajectory_controller runs through the action's points
    (quintic segments), sampled ``per_segment`` times in every segment."""
    t = np.unique(np.concatenate([np.linspace(x, y, per_segment + 1) for x, y in zip(a.times[:-1], a.times[1:])]))
    _, qd, qdd = sample_interpolant(a.times, a.positions, a.velocities, a.accelerations, t)
    return np.abs(qd).max(0), np.abs(qdd).max(0)


def assert_controller_ready(a: Action, robot, st: PolicySettings) -> None:
    """What a joint_trajectory_controller needs and the limits: times from 0 strictly increasing, at rest at the
    end, every joint within max_speed_ratio x its velocity limit and max_acceleration between the points."""
    assert a.times[0] == 0.0 and np.all(np.diff(a.times) > 0)
    assert a.positions.shape == a.velocities.shape == a.accelerations.shape == (len(a.times), robot.nq)
    np.testing.assert_array_equal(a.velocities[-1], 0.0)
    np.testing.assert_array_equal(a.accelerations[-1], 0.0)
    pv, pa = dense_peaks(a)
    assert np.all(pv <= st.max_speed_ratio * robot.velocity_limit * (1 + 1e-3)), pv / robot.velocity_limit
    assert np.all(pa <= np.asarray(st.max_acceleration) * (1 + 1e-3)), pa
    assert a.speed_ratio == pytest.approx(np.max(pv / robot.velocity_limit), rel=1e-3)
    assert a.acceleration_ratio == pytest.approx(np.max(pa / st.max_acceleration), rel=1e-3)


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
                {"max_iter": 2.5}, {"seed": -1}, {"duration": float("nan")}, {"max_speed_ratio": "fast"},
                {"max_acceleration": -1.0}, {"max_acceleration": "fast"}, {"max_duration": -1.0}, {"ramp": 0.0},
                {"ramp": 0.75}):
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
        assert a.positions.shape == (st.n_waypoints, robot.nq) and a.motion_start == 0  # no joint state: no approach
        assert st.duration <= a.duration <= st.max_duration
        np.testing.assert_array_equal(a.velocities[0], 0.0)  # starts at rest too
        assert_controller_ready(a, robot, st)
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
        assert a.model_version == policy.model_version
    assert any(a.duration == st.duration for _, a in acting)  # most keep the nominal duration


def test_actions_are_deterministic_and_history_free(model, robot, contexts):
    p1, p2 = Policy(model, robot), Policy(model, robot)
    first = [p1.act(s) for s in contexts[:4]]
    again = [p2.act(s) for s in contexts[3::-1]][::-1]  # other order, other instance
    for a, b in zip(first, again):
        assert a.ok == b.ok
        if a.ok:
            np.testing.assert_array_equal(a.positions, b.positions)
            np.testing.assert_array_equal(a.velocities, b.velocities)
            np.testing.assert_array_equal(a.accelerations, b.accelerations)
            np.testing.assert_array_equal(a.times, b.times)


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


def test_too_fast_is_slowed_down_up_to_max_duration(model, robot, contexts):
    st = PolicySettings(duration=0.5)
    a = Policy(model, robot, st).act(contexts[0])
    assert a.ok and 0.5 < a.duration <= st.max_duration  # stretched to meet the limits, not refused
    assert_controller_ready(a, robot, st)
    assert max(a.speed_ratio, a.acceleration_ratio) == pytest.approx(1.0, abs=1e-3)  # no slower than needed
    # no stretching allowed: refused, with the limit that binds
    p = Policy(model, robot, PolicySettings(duration=0.5, max_duration=0.0, max_acceleration=0.0))
    r = p.act(contexts[0])
    assert isinstance(r, NoAction) and r.reason == "velocity_limits", r
    assert "needs" in r.message and "URDF velocity limit" in r.message and r.details["needed"] > 0.5
    p.settings = PolicySettings(duration=0.5, max_duration=0.0)
    r = p.act(contexts[0])
    assert isinstance(r, NoAction) and r.reason == "acceleration_limits", r
    assert "max_acceleration" in r.message and r.reason in REASONS
    p.settings = PolicySettings(duration=0.5, max_duration=0.0, max_speed_ratio=0.0, max_acceleration=0.0)
    assert p.act(contexts[0]).duration == 0.5  # both checks off


def test_max_duration_bounds_the_stretch(model, robot, contexts):
    need = Policy(model, robot, PolicySettings(duration=1.0, max_duration=3600.0)).act(contexts[0]).duration
    r = Policy(model, robot, PolicySettings(duration=1.0, max_duration=0.9 * need)).act(contexts[0])
    assert isinstance(r, NoAction) and r.reason in ("velocity_limits", "acceleration_limits")
    assert r.details["needed"] == pytest.approx(need) and r.details["allowed"] == pytest.approx(0.9 * need)
    assert Policy(model, robot, PolicySettings(duration=1.0, max_duration=need * 1.001)).act(contexts[0]).ok


def test_per_joint_max_acceleration(model, robot, contexts):
    acc = (5.0, 5.0, 5.0, 5.0, 1.0, 5.0, 5.0)  # a slow wrist
    st = PolicySettings(max_acceleration=acc, smooth_iterations=0)
    assert st.max_acceleration == acc
    a = Policy(model, robot, st).act(contexts[0])
    b = Policy(model, robot, st.replace(max_acceleration=5.0)).act(contexts[0])
    assert a.ok and a.duration > b.duration  # the same path, stretched for the slow wrist
    assert_controller_ready(a, robot, st)
    # smoothed in the self-motion, the other joints take over the wrist's motion and the path fits in less time
    c = Policy(model, robot, st.replace(smooth_iterations=8)).act(contexts[0])
    assert c.ok and c.duration < a.duration
    assert_controller_ready(c, robot, st)
    for bad in ((5.0, -1.0), (5.0, float("nan")), ("a",), ()):
        with pytest.raises(DrgmmInputError):
            PolicySettings(max_acceleration=bad)
    p = Policy(model, robot)
    with pytest.raises(DrgmmInputError, match="3 values for 7 joints"):
        p.settings = PolicySettings(max_acceleration=(1.0, 2.0, 3.0))


def test_a_request_costs_about_one_ik_step_per_waypoint(model, robot, contexts):
    """What makes a request fast, counted rather than timed (timings on a shared machine are noise;
    benchmarks/bench_policy.py measures the milliseconds against its peers): the first waypoint starts from the
    cached seed of its component and every later one from the extrapolation of the two before, so a request of 100
    Panda waypoints takes about one damped least-squares step per waypoint (99 to 108 on these 16 contexts; the
    smoothing of a path the limits would stretch, off here, adds its own CLIK passes)."""
    policy = Policy(model, robot, PolicySettings(smooth_iterations=0))
    n = policy.settings.n_waypoints
    steps = []
    for s in contexts:
        a = policy.act(s)
        assert isinstance(a, Action), a
        steps.append(a.ik_iterations)
    assert max(steps) <= 1.2 * n, steps
    assert np.median(steps) <= 1.05 * n, steps


def test_first_waypoint_seed_is_cached(policy, model):
    assert policy.start_seeds.shape == (model.gmm_.n_components, 7)
    # the feeding demonstrations start at the home posture: the seeds are next to it
    assert np.max(np.abs(policy.start_seeds - PANDA_HOME)) < 0.1


# ------------------------------------------------------------------ from the arm's current joint state
def _self_motion(policy: Policy, q: np.ndarray, step: float) -> np.ndarray:
    """Another IK solution of the pose of q: a step along the Jacobian's null space (the Panda's self-motion),
    brought back onto the pose by the IK."""
    J = policy.ik.jacobian(q)
    null = np.linalg.svd(J)[2][-1]
    target = pin.SE3(*reversed(policy.robot.fk(q)))
    q2, ep, er, _ = policy.ik.solve_point(target, q + step * null, 200, policy.settings.ik)
    assert ep < 1e-4 and er < 1e-4
    return q2


def test_trajectory_starts_at_the_current_state(policy, robot, contexts):
    st = policy.settings
    a0 = policy.act(contexts[0])
    q_now = robot.q_home + np.array([0.2, -0.1, 0.1, 0.15, -0.1, 0.1, 0.2])
    a = policy.act(contexts[0], current=JointState(robot.joint_names, q_now))
    assert a.ok and a.motion_start >= 1
    assert a.times[0] == 0.0
    np.testing.assert_array_equal(a.positions[0], q_now)  # the current state at time 0
    np.testing.assert_array_equal(a.velocities[0], 0.0)
    assert_controller_ready(a, robot, st)
    k = a.motion_start  # the approach arrives at the motion's first waypoint at rest
    np.testing.assert_array_equal(a.velocities[k], 0.0)
    np.testing.assert_array_equal(a.accelerations[k], 0.0)
    assert a.approach_duration >= st.duration / (st.n_waypoints - 1)
    assert a.positions.shape[0] == k + st.n_waypoints
    assert st.duration <= a.duration - a.approach_duration <= st.max_duration
    np.testing.assert_allclose(a.poses, a0.poses)
    for q, y in zip(a.positions[k:], a.poses):  # the motion tracks the decoded poses
        assert np.linalg.norm(robot.fk(q)[0] - y[:3]) <= st.pos_tol


def test_a_far_current_state_gives_a_longer_approach(policy, robot, contexts):
    near = policy.act(contexts[0], current=JointState(robot.joint_names, policy.act(contexts[0]).positions[0]))
    far = policy.act(contexts[0], current=JointState(robot.joint_names, robot.q_home + 0.6))
    assert near.ok and far.ok
    assert far.approach_duration > 3 * near.approach_duration
    assert near.approach_duration == pytest.approx(policy.settings.duration / (policy.settings.n_waypoints - 1))
    assert_controller_ready(far, robot, policy.settings)


def test_ik_is_seeded_from_the_current_configuration(policy, robot, contexts):
    """From another IK solution of the first pose (a self-motion of the seed's), the path starts there: the IK
    started from the current configuration, not from the cached seed."""
    a = policy.act(contexts[0])
    q_other = _self_motion(policy, a.positions[0], 0.4)
    assert np.max(np.abs(q_other - a.positions[0])) > 0.1
    b = policy.act(contexts[0], current=JointState(robot.joint_names, q_other))
    assert b.ok
    np.testing.assert_allclose(b.positions[b.motion_start], q_other, atol=1e-3)
    assert b.approach_duration == pytest.approx(policy.settings.duration / (policy.settings.n_waypoints - 1))


def test_joint_state_names_in_any_order_with_extra_joints(policy, robot, contexts):
    q_now = robot.q_home + 0.1
    a = policy.act(contexts[1], current=JointState(robot.joint_names, q_now, np.zeros(7)))
    order = [6, 2, 0, 5, 1, 3, 4]
    names = ["panda_finger_joint1"] + [robot.joint_names[i] for i in order] + ["panda_finger_joint2"]
    b = policy.act(contexts[1], current=JointState(names, np.r_[0.04, q_now[order], 0.04]))
    assert a.ok and b.ok
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.times, b.times)


def test_a_moving_arm_starts_with_its_velocity(policy, robot, contexts):
    v = np.array([0.2, 0.0, -0.1, 0.0, 0.1, 0.0, 0.0])
    a = policy.act(contexts[0], current=JointState(robot.joint_names, robot.q_home, v))
    assert a.ok
    np.testing.assert_array_equal(a.velocities[0], v)
    assert_controller_ready(a, robot, policy.settings)
    r = policy.act(contexts[0], current=JointState(robot.joint_names, robot.q_home, 3 * robot.velocity_limit))
    assert isinstance(r, NoAction) and r.reason == "velocity_limits" and "already moves faster" in r.message


def test_bad_joint_states_give_no_joint_state(policy, robot, contexts):
    names, q = robot.joint_names, robot.q_home
    cases = {
        "lacks panda_joint4": JointState(names[:3] + names[4:], np.r_[q[:3], q[4:]]),
        "NaN or infinite": JointState(names, np.r_[q[:2], np.nan, q[3:]]),
        "infinite values": JointState(names, q, np.r_[np.inf, np.zeros(6)]),
        "7 names, 6 positions": JointState(names, q[:6]),
        "not a joint state": object(),
    }
    for words, js in cases.items():
        r = policy.act(contexts[0], current=js)
        assert isinstance(r, NoAction) and r.reason == "no_joint_state", (words, r)
        assert words in r.message and "\n" not in r.message
        np.testing.assert_array_equal(r.context, contexts[0])
    assert "no_joint_state" in REASONS and "acceleration_limits" in REASONS
    assert policy.act([np.nan] * 7, current=object()).reason == "nan_context"  # the context is checked first


def test_acting_from_a_joint_state_is_deterministic(model, robot, contexts):
    js = JointState(robot.joint_names, robot.q_home + 0.3)
    p1, p2 = Policy(model, robot), Policy(model, robot)
    p1.act(contexts[2])  # an earlier request changes nothing
    a, b = p1.act(contexts[0], current=js), p2.act(contexts[0], current=js)
    for f in ("times", "positions", "velocities", "accelerations"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    batch = p1.act_batch(contexts[:3], start_index=0, current=js)
    for i, x in enumerate(batch):
        y = p2.act(contexts[i], index=i, current=js)
        assert x.ok == y.ok
        if x.ok:  # the batched GMR rounds differently (as in test_batch_equals_single)
            np.testing.assert_allclose(x.positions, y.positions, atol=1e-9)
    assert p1.act_batch(contexts[:1], current=object())[0].reason == "no_joint_state"


def test_sample_mode_draws_again_when_the_robot_cannot_run_a_draw(model, robot, contexts):
    """max_draws: a draw the robot cannot run (here: too fast for a tight acceleration limit at wide exploration)
    is followed by draw k = 1, 2, ... (default_rng([seed, index, k])); the first runnable one is the answer."""
    st = PolicySettings(mode="sample", seed=5, exploration=3.0, max_acceleration=2.0, max_duration=12.0)
    once, more = Policy(model, robot, st), Policy(model, robot, st.replace(max_draws=20))
    failed = [i for i in range(40) if not once.act(contexts[i % len(contexts)], index=i).ok]
    assert failed, "no draw failed: the test needs an infeasible first draw"
    i = failed[0]
    s = contexts[i % len(contexts)]
    a = more.act(s, index=i)
    assert a.ok, a
    cond = model.condition(s)
    L = np.linalg.cholesky(cond.covariances[a.component])
    z = np.linalg.solve(L, a.latent - cond.means[a.component]) / 3.0
    k = next(k for k in range(1, 20) if np.allclose(z, np.random.default_rng([5, i, k]).standard_normal(len(z)),
                                                   atol=1e-6))
    for j in range(1, k):  # the earlier draws are the ones the robot could not run
        bad = Policy(model, robot, st)._run_draw(s, model.policy.condition(s[None]), 0, a.component, i, j,
                                                  time.perf_counter(), None)
        assert not bad.ok
    # the first draw unchanged: max_draws 1 answers as before, and a runnable first draw is kept
    ok = next(j for j in range(40) if j not in failed)
    np.testing.assert_array_equal(once.act(contexts[ok % len(contexts)], index=ok).latent,
                                  more.act(contexts[ok % len(contexts)], index=ok).latent)
    # none runnable: the last draw's refusal, saying how many were tried
    never = Policy(model, robot, st.replace(max_acceleration=0.01, max_duration=10.0, max_draws=3)).act(s, index=i)
    assert isinstance(never, NoAction) and never.details["draws"] == 3
    # the mean mode draws nothing
    assert Policy(model, robot, PolicySettings(max_draws=5)).act(s).ok


# ------------------------------------------------------------------ self-motion smoothing of a stretched path
def test_paths_the_limits_would_stretch_are_smoothed_in_the_self_motion(model, robot):
    """Sample mode on 40 scenes: without the smoothing 3 draws are refused (acceleration_limits: a joint ran into
    its limit and the others took over within a few waypoints) and 7 stretched past the nominal 10 s; with it
    (the default) every one of them acts, within the limits, on the same poses, and none needs more time than
    before; the paths that fit already are not touched."""
    rng = np.random.default_rng(2024)
    C = np.array([W.random_scene(rng).context(("soup", "apple")[i % 2]) for i in range(40)])
    off = Policy(model, robot, PolicySettings(mode="sample", smooth_iterations=0))
    on = Policy(model, robot, PolicySettings(mode="sample"))
    assert on.settings.smooth_iterations > 0
    refused, stretched = 0, 0
    for i, s in enumerate(C):
        a, b = off.act(s, index=i), on.act(s, index=i)
        if not a.ok and a.reason != "acceleration_limits":
            assert not b.ok and b.reason == a.reason  # IK and support refusals are not the smoothing's
            continue
        if a.ok and a.times[-1] <= on.settings.duration + 1e-9:
            assert "smooth_ms" not in b.timings
            np.testing.assert_array_equal(b.positions, a.positions)
            continue
        refused += not a.ok
        stretched += a.ok
        assert b.ok, (i, b.reason, b.message)
        assert "smooth_ms" in b.timings and b.max_position_error <= on.settings.pos_tol
        assert b.max_orientation_error <= on.settings.rot_tol
        assert_controller_ready(b, robot, on.settings)
        if a.ok:  # the same decoded motion, in no more time
            np.testing.assert_array_equal(b.poses, a.poses)
            assert b.times[-1] <= a.times[-1] + 1e-9
    assert refused >= 2 and stretched >= 4, (refused, stretched)
