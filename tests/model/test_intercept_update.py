"""The reward-weighted update of the conditional means (policy_search.rwr_intercept_update, DrGmmModel.update
scope="conditional_mean"): the closed form maximises its objective, moves every context's conditional mean by the
same shift, and leaves the rest of the model alone."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.model.mixture import GMM
from drgmm_core.model.policy_search import _intercept_objective, rwr_intercept_update

NS, M, K = 2, 3, 2


def _gmm(rng) -> GMM:
    means = rng.normal(size=(K, NS + M)) * 3
    covs = []
    for _ in range(K):
        B = rng.normal(size=(NS + M, NS + M))
        covs.append(B @ B.T + 0.5 * np.eye(NS + M))
    return GMM(np.array([0.4, 0.6]), means, np.array(covs))


def _rollouts(g: GMM, rng, n: int = 12):
    comp = rng.integers(0, K, n)
    X = np.stack([rng.multivariate_normal(g.means[k], g.covariances[k]) for k in comp])
    return X, rng.uniform(0.1, 3.0, n), comp


def test_the_closed_form_maximises_the_objective_and_shifts_every_conditional_mean():
    rng = np.random.default_rng(0)
    g = _gmm(rng)
    X, d, comp = _rollouts(g, rng)
    n0 = np.array([5.0, 8.0])
    new, counts, rep = rwr_intercept_update(g, n0, NS, X, d, comp, forgetting=0.7)
    assert rep["objective"][1] >= rep["objective"][0]
    cond = g.condition_batch(np.arange(NS), X[:, :NS])
    resid = X[:, NS:] - cond["means"][np.arange(len(X)), comp]
    w = np.zeros((len(X), K))
    w[np.arange(len(X)), comp] = d
    best = _intercept_objective(cond["chols"], resid, w, 0.7 * n0, rep["shift"])
    for _ in range(20):  # any other shift is worse
        assert _intercept_objective(cond["chols"], resid, w, 0.7 * n0,
                                    rep["shift"] + 0.05 * rng.normal(size=rep["shift"].shape)) < best
    S = rng.normal(size=(5, NS)) * 4
    before, after = (m.condition_batch(np.arange(NS), S) for m in (g, new))
    assert np.allclose(after["means"] - before["means"], rep["shift"][None], atol=1e-10)
    assert np.allclose(after["covariances"], before["covariances"])
    assert np.allclose(new.weights, g.weights) and np.allclose(new.covariances, g.covariances)
    assert np.allclose(new.means[:, :NS], g.means[:, :NS])  # the context marginals stay
    assert np.allclose(counts, 0.7 * n0 + w.sum(axis=0))


def test_a_constant_offset_is_learned_in_proportion_to_the_new_rollouts_share():
    rng = np.random.default_rng(1)
    g = _gmm(rng)
    S = rng.normal(size=(6, NS))
    mu = g.condition_batch(np.arange(NS), S)["means"][:, 0]
    offset = np.array([1.0, -2.0, 0.5])
    X = np.hstack([S, mu + offset])
    new, _, rep = rwr_intercept_update(g, np.array([4.0, 4.0]), NS, X, np.ones(6), np.zeros(6, int))
    assert np.allclose(rep["shift"][0], offset * 6 / (4 + 6)) and np.allclose(rep["shift"][1], 0.0)
    assert np.allclose(new.means[1], g.means[1])  # a component without rollouts is unchanged


def test_bad_input_is_refused():
    rng = np.random.default_rng(2)
    g = _gmm(rng)
    X, d, comp = _rollouts(g, rng, 4)
    for args in ((X, d, comp + K), (X, d, comp.astype(float)), (X, -d, comp), (X[:, :3], d, comp),
                 (X, d[:2], comp)):
        with pytest.raises(DrgmmInputError):
            rwr_intercept_update(g, np.ones(K), NS, *args)
    with pytest.raises(DrgmmInputError):
        rwr_intercept_update(g, np.ones(K), NS, X, d, comp, forgetting=0.0)


def test_drgmm_model_update_with_the_conditional_mean_scope():
    from drgmm_core.experiments.shipped import path_of
    from drgmm_core.model import DrGmmModel

    m = DrGmmModel.load(path_of("feeding"))
    rng = np.random.default_rng(3)
    S = np.repeat(m.gmm_.means[:1, :m.n_context_], 6, axis=0)
    V = m.gmm_.means[0, m.n_context_:] + 0.01 * rng.normal(size=(6, m.n_latent_))
    R = rng.normal(size=6)
    new = m.update(S, V, R, forgetting=0.9, epsilon=1.0, scope="conditional_mean", components=np.zeros(6, int))
    assert new.version_ == m.version_ + 1 and new.provenance_["scope"] == "conditional_mean"
    assert np.allclose(new.gmm_.covariances, m.gmm_.covariances) and np.allclose(new.gmm_.weights, m.gmm_.weights)
    assert not np.allclose(new.gmm_.means[0], m.gmm_.means[0]) and np.allclose(new.gmm_.means[1], m.gmm_.means[1])
    same = m.update(S, V, R, forgetting=0.9, epsilon=1.0, scope="conditional_mean")  # credited by the posterior
    assert np.allclose(same.gmm_.means, new.gmm_.means)
    with pytest.raises(DrgmmInputError, match="scope"):
        m.update(S, V, R, scope="everything")


def test_the_learner_updates_with_the_conditional_mean_scope(tmp_path):
    from drgmm_core.experiments.shipped import path_of
    from drgmm_core.model import DrGmmModel
    from drgmm_core.robot.learner import Learner, Rollout

    model = DrGmmModel.load(path_of("feeding"))
    rng = np.random.default_rng(4)
    lr = Learner(path_of("feeding"), tmp_path, batch_size=4, forgetting=0.5, epsilon=1.0, scope="conditional_mean")
    S = np.repeat(model.gmm_.means[1:, :model.n_context_], 4, axis=0)
    V = model.gmm_.means[1, model.n_context_:] + 0.01 * rng.normal(size=(4, model.n_latent_))
    R = rng.normal(size=4)
    for j in range(4):
        lr.add_rollout(Rollout(f"r{j}", S[j], V[j], 1))
        lr.add_reward(f"r{j}", float(R[j]))
    res = lr.maybe_update()
    expected = model.update(S, V, R, forgetting=0.5, epsilon=1.0, scope="conditional_mean", components=np.ones(4, int))
    assert np.allclose(DrGmmModel.load(res.path).gmm_.means, expected.gmm_.means, atol=1e-12)
    assert DrGmmModel.load(res.path).provenance_["scope"] == "conditional_mean"
    with pytest.raises(DrgmmInputError, match="scope"):
        Learner(path_of("feeding"), tmp_path / "other", scope="all")
