"""Credit by reward terms (drgmm_core.model.credit, policy_search.rwr_credit_intercept_update, DrGmmModel.update
credit="terms"): which terms are credited with what, where they look, and the composite update's closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.model.credit import (EPISODE_TERM, RewardTerm, check_terms, credited_terms, feature_matrix,
                                     feature_rows, term_phase)
from drgmm_core.model.mixture import GMM
from drgmm_core.model.policy_search import (_credit_objective, rwr_credit_intercept_update, rwr_intercept_update,
                                            tempered_weights)

NS, M, K = 2, 4, 2


def _gmm(rng) -> GMM:
    covs = []
    for _ in range(K):
        B = rng.normal(size=(NS + M, NS + M))
        covs.append(B @ B.T + 0.5 * np.eye(NS + M))
    return GMM(np.array([0.4, 0.6]), rng.normal(size=(K, NS + M)) * 3, np.array(covs))


def _rollouts(g: GMM, rng, n: int = 12):
    comp = rng.integers(0, K, n)
    X = np.stack([rng.multivariate_normal(g.means[k], g.covariances[k]) for k in comp])
    return X, rng.uniform(0.1, 3.0, n), comp


def _resid(g, X, comp):
    cond = g.condition_batch(np.arange(NS), X[:, :NS])
    return X[:, NS:] - cond["means"][np.arange(len(X)), comp], cond


# ------------------------------------------------------------------ terms and their credit
def test_a_term_checks_its_interval_feature_and_value_and_round_trips_as_a_list():
    t = RewardTerm("mouth", -0.3, 4.0, 4.0, "position")
    assert RewardTerm.from_list(t.as_list()) == t
    assert RewardTerm.from_list(RewardTerm("smooth", -0.01).as_list()).end == math.inf
    for bad in (dict(name="", value=0.0), dict(name="a", value=math.nan), dict(name="a", value=0.0, start=-1.0),
                dict(name="a", value=0.0, start=2.0, end=1.0), dict(name="a", value=0.0, feature="speed")):
        with pytest.raises(DrgmmInputError):
            RewardTerm(**bad)


def test_terms_must_sum_to_the_reward_and_have_distinct_names():
    terms = [RewardTerm("a", -0.25), RewardTerm("b", -0.5)]
    assert check_terms(terms, -0.75) == tuple(terms)
    with pytest.raises(DrgmmInputError, match="sum"):
        check_terms(terms, -0.7)
    with pytest.raises(DrgmmInputError, match="repeat"):
        check_terms([RewardTerm("a", -0.25), RewardTerm("a", -0.5)], -0.75)


def test_term_phase_maps_times_to_the_decoded_motions_phase_and_an_approach_to_zero():
    times = 2.0 + np.linspace(0.0, 8.0, 81)  # a 2 s approach, then the motion's 81 points
    assert term_phase(RewardTerm("x", 0.0, 6.0, 6.0), times) == pytest.approx((0.5, 0.5))
    assert term_phase(RewardTerm("x", 0.0, 1.0, 10.0), times) == pytest.approx((0.0, 1.0))
    assert term_phase(RewardTerm("x", 0.0), times) == (0.0, 1.0)
    assert term_phase(RewardTerm("x", 0.0, 3.0, 3.0), np.zeros(0)) == (0.0, 1.0)  # unknown times: everywhere


def test_whole_motion_terms_are_added_to_each_local_term_and_constant_terms_are_not_credited():
    times = [np.linspace(0.0, 10.0, 11)] * 3
    terms = [[RewardTerm("food", f, 3.0, 3.0), RewardTerm("mouth", m, 10.0, 10.0, "position"),
              RewardTerm("smooth", s), RewardTerm("collision", 0.0, 5.0, 5.0)]
             for f, m, s in ((-0.1, -0.4, -0.01), (-0.2, -0.3, -0.02), (-0.15, -0.5, -0.03))]
    ct = credited_terms(terms, times)
    assert [c.name for c in ct] == ["food", "mouth"]  # smooth: the whole motion; collision: 0 everywhere
    assert np.allclose(ct[0].rewards, [-0.11, -0.22, -0.18]) and np.allclose(ct[1].rewards, [-0.41, -0.32, -0.53])
    assert np.allclose(ct[0].phases, 0.3) and np.allclose(ct[1].phases, 1.0) and ct[1].feature == "position"
    # no local term: one credited term, the whole reward over the whole motion
    whole = credited_terms([[RewardTerm("a", -1.0), RewardTerm("b", r)] for r in (-0.1, -0.2)], times[:2])
    assert [c.name for c in whole] == [EPISODE_TERM] and np.allclose(whole[0].rewards, [-1.1, -1.2])
    # a local term inside another's interval gets the other's value too
    nested = credited_terms([[RewardTerm("phase", p, 2.0, 6.0), RewardTerm("hit", h, 4.0, 4.0)]
                             for p, h in ((-1.0, -0.1), (-2.0, -0.3))], times[:2])
    assert np.allclose(nested[0].rewards, [-1.0, -2.0]) and np.allclose(nested[1].rewards, [-1.1, -2.3])


def test_credited_terms_refuse_missing_or_different_terms():
    times = [np.zeros(0)] * 2
    with pytest.raises(DrgmmInputError, match="differ"):
        credited_terms([[RewardTerm("a", 0.0)], [RewardTerm("b", 0.0)]], times)
    with pytest.raises(DrgmmInputError, match="none"):
        credited_terms([[], []], times)
    with pytest.raises(DrgmmInputError, match="features"):
        credited_terms([[RewardTerm("a", 0.0, 1, 1, "pose")], [RewardTerm("a", 1.0, 1, 1, "position")]], times)


def test_feature_rows_and_matrix():
    assert list(feature_rows("position", ["x", "y", "z", "rx", "ry", "rz"])) == [0, 1, 2]
    assert list(feature_rows("pose", ["x", "y"])) == [0, 1]
    with pytest.raises(DrgmmInputError):
        feature_rows("position", ["q1", "q2"])
    D = np.arange(3 * 5, dtype=float).reshape(1, 3, 5)  # a "decoder" constant in phase
    assert feature_matrix(lambda z: np.repeat(D, len(z), axis=0), (1.0, 1.0), np.array([0, 2])).shape == (2, 5)
    assert feature_matrix(lambda z: np.repeat(D, len(z), axis=0), (0.0, 0.5), np.array([1])).shape == (51, 5)


def test_tempered_weights_are_reps_at_the_given_temperature():
    R = np.array([-1.0, -0.5, -0.2, -2.0])
    d = tempered_weights(R, np.array([0.5]))
    assert d.mean() == pytest.approx(1.0) and np.allclose(d / d[0], np.exp((R - R[0]) / 0.5))
    dc = tempered_weights(R, np.array([0.5, np.inf]), np.array([0, 0, 1, 1]))
    assert np.allclose(dc[2:], 1.0) and dc[:2].mean() == pytest.approx(1.0) and dc[1] > dc[0]


# ------------------------------------------------------------------ the composite update
def test_one_term_over_the_whole_motion_is_the_intercept_update():
    rng = np.random.default_rng(0)
    g = _gmm(rng)
    X, d, comp = _rollouts(g, rng)
    n0 = np.array([5.0, 8.0])
    F = rng.normal(size=(7, M))  # full column rank: the term measured every direction
    a, ca, ra = rwr_credit_intercept_update(g, n0, NS, X, d, comp, [d], [[F] * len(X)], 0.7)
    b, cb, rb = rwr_intercept_update(g, n0, NS, X, d, comp, 0.7)
    assert np.allclose(ra["shift"], rb["shift"], atol=1e-10) and np.allclose(ca, cb)


def test_a_term_at_one_point_moves_that_point_by_its_weighted_shift_and_nothing_else_measured_away():
    """One term measuring y = F nu (2 of M rows): F delta is the weighted mean of F r_j over its share, and
    delta is the least S^-1-norm shift that does it (the conditional covariance carries the rest along)."""
    rng = np.random.default_rng(1)
    g = _gmm(rng)
    X, d, comp = _rollouts(g, rng, 20)
    n0 = np.array([4.0, 6.0])
    F = rng.normal(size=(2, M))
    w = rng.uniform(0.2, 2.0, len(X))
    new, counts, rep = rwr_credit_intercept_update(g, n0, NS, X, d, comp, [w], [[F] * len(X)], 1.0)
    resid, cond = _resid(g, X, comp)
    for k in range(K):
        m = comp == k
        target = (w[m] @ resid[m] @ F.T) / (n0[k] + w[m].sum())
        delta = rep["shift"][k]
        assert np.allclose(F @ delta, target, atol=1e-10)
        L = cond["chols"][k]
        S = L @ L.T
        assert np.allclose(delta, S @ F.T @ np.linalg.solve(F @ S @ F.T, F @ delta), atol=1e-10)
    assert np.allclose(counts, n0 + np.bincount(comp, weights=d, minlength=K))
    assert np.allclose(new.covariances, g.covariances) and np.allclose(new.means[:, :NS], g.means[:, :NS])


def test_the_closed_form_maximises_the_composite_objective():
    rng = np.random.default_rng(2)
    g = _gmm(rng)
    X, d, comp = _rollouts(g, rng, 16)
    n0 = np.array([3.0, 2.0])
    feats = [[rng.normal(size=(2, M)) for _ in X], [rng.normal(size=(1, M)) for _ in X]]
    ws = [rng.uniform(0.1, 2.0, len(X)) for _ in feats]
    _, _, rep = rwr_credit_intercept_update(g, n0, NS, X, d, comp, ws, feats, 0.5)
    assert rep["objective"][1] >= rep["objective"][0]
    resid, cond = _resid(g, X, comp)
    for k in range(K):
        L = cond["chols"][k]
        rows = np.flatnonzero(comp == k)
        proj = []
        for w, fs in zip(ws, feats):
            for j in rows:
                U, _, _ = np.linalg.svd((fs[j] @ L).T, full_matrices=False)
                proj.append((w[j], U @ U.T, np.linalg.solve(L, resid[j])))
        u = np.linalg.solve(L, rep["shift"][k])
        best = _credit_objective(proj, 0.5 * n0[k], u)
        for _ in range(10):
            assert _credit_objective(proj, 0.5 * n0[k], u + 0.05 * rng.normal(size=M)) < best


def test_the_composite_update_rejects_bad_input():
    rng = np.random.default_rng(3)
    g = _gmm(rng)
    X, d, comp = _rollouts(g, rng, 4)
    F = [[np.eye(M)] * 4]
    with pytest.raises(DrgmmInputError):
        rwr_credit_intercept_update(g, np.ones(K), NS, X, d, comp, [d[:3]], F)
    with pytest.raises(DrgmmInputError):
        rwr_credit_intercept_update(g, np.ones(K), NS, X, d, comp, [-d], F)
    with pytest.raises(DrgmmInputError):
        rwr_credit_intercept_update(g, np.ones(K), NS, X, d, comp, [d], F, forgetting=0.0)


# ------------------------------------------------------------------ DrGmmModel.update(credit="terms")
@pytest.fixture(scope="module")
def mistaught_batch():
    """The shipped mis-taught feeding model and one batch of 10 sampled, executed rollouts with their terms."""
    from drgmm_core.experiments.learning_demo import alternating_food
    from drgmm_core.experiments.shipped import path_of
    from drgmm_core.model import DrGmmModel
    from drgmm_core.robot.policy import Policy, PolicySettings
    from drgmm_core.tasks.feeding import FeedingExecutor, feeding_robot, random_scene

    model = DrGmmModel.load(path_of("feeding_mistaught"))
    robot = feeding_robot()
    ex, pol = FeedingExecutor(robot), Policy(model, robot, PolicySettings(mode="sample", seed=3))
    rng = np.random.default_rng(5)
    rows = []
    while len(rows) < 10:
        c = random_scene(rng).context(alternating_food(len(rows)))
        a = pol.act(c)
        if a.ok:
            res = ex.execute_context(c, a.joint_names, a.times, a.positions)
            rows.append((c, a.latent, res.reward, a.component, res.reward_terms(), a.times[a.motion_start:]))
    S, V, R, comp = (np.array(col) for col in list(zip(*rows))[:4])
    return model, S, V, R, comp, [r[4] for r in rows], [r[5] for r in rows]


def test_model_update_by_terms_moves_the_end_point_by_the_mouth_terms_credit(mistaught_batch):
    model, S, V, R, comp, terms, times = mistaught_batch
    new = model.update(S, V, R, forgetting=0.25, epsilon=1.0, components=comp, scope="conditional_mean",
                       credit="terms", terms=terms, motion_times=times)
    assert new.last_update_["credited_terms"][:2] == ["food", "mouth"]
    assert new.provenance_["credit"] == "terms" and new.version_ == model.version_ + 1
    for s in S[:3]:  # the mean motion's end moved; the updated model still acts
        before, after = (m.trajectory(m.condition(s).latent_mean) for m in (model, new))
        assert np.linalg.norm(after[-1, :3] - before[-1, :3]) > 1e-4
    # only whole-motion terms: the paper's update (credit by episode), exactly
    whole = [[RewardTerm(t.name, t.value) for t in ts] for ts in terms]
    a = model.update(S, V, R, forgetting=0.25, epsilon=1.0, components=comp, scope="conditional_mean",
                     credit="terms", terms=whole, motion_times=times)
    b = model.update(S, V, R, forgetting=0.25, epsilon=1.0, components=comp, scope="conditional_mean")
    assert np.allclose(a.gmm_.means, b.gmm_.means, atol=1e-10) and np.allclose(a.counts_, b.counts_)


def test_model_update_by_terms_refuses_what_it_cannot_credit(mistaught_batch):
    model, S, V, R, comp, terms, times = mistaught_batch
    kw = dict(components=comp, scope="conditional_mean", credit="terms", motion_times=times)
    with pytest.raises(DrgmmInputError, match="conditional_mean"):
        model.update(S, V, R, credit="terms", terms=terms)
    with pytest.raises(DrgmmInputError, match="terms of all"):
        model.update(S, V, R, **kw)
    with pytest.raises(DrgmmInputError, match="sum"):
        model.update(S, V, R + 0.1, terms=terms, **kw)
    with pytest.raises(DrgmmInputError, match="credit must be"):
        model.update(S, V, R, credit="steps")
