"""The peg-insertion task and experiment (paper Sec. V-C): the quick run end to end, the vectorised reward, the one
decoder, GMR sampling with the support test, C-REPS weights and the C-REPS + CMA policy update."""

import dataclasses
import json
import time
from multiprocessing.reduction import ForkingPickler

import numpy as np
import pytest

from drgmm_core import reps_weights
from drgmm_core.experiments import peg
from drgmm_core.model.policy_search import creps_weights
from drgmm_core.model.promp import BasisSettings, decode, phase
from drgmm_core.tasks import peg as peg_task


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("peg_quick")
    t0 = time.perf_counter()
    res = peg.run(out, quick=True, seed=0, n_workers=2, progress=False)
    return out, res, time.perf_counter() - t0


@pytest.fixture(scope="module")
def task_and_models():
    task = peg_task.make_task(0)
    demos = peg_task.make_demos(task, 20, np.random.default_rng([0, 0]))
    return task, demos, peg.build_initial_models(task, demos, 0)


# ------------------------------------------------------------------------------------------- the quick run
def test_quick_run_is_quick_and_writes_everything(quick_run):
    out, res, seconds = quick_run
    assert seconds < 60
    for name in ("fig6_learning_curves.png", "fig7_final_trajectories.png", "results.json", "summary.md"):
        assert (out / name).stat().st_size > 1000 if name.endswith(".png") else (out / name).exists()
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk == json.loads(json.dumps(res))
    assert set(on_disk) == {"n_trials", "n_updates", "n_samples", "n_latent", "n_components", "wall_seconds",
                            "methods"}
    assert (on_disk["n_trials"], on_disk["n_updates"], on_disk["n_samples"]) == (2, 15, 50)
    assert 1 <= on_disk["n_latent"] < 20 and on_disk["n_components"] >= 1
    assert 0 < on_disk["wall_seconds"] < 60


def test_four_methods_with_curves_of_the_right_length_and_finite_ci(quick_run):
    _, res, _ = quick_run
    assert set(res["methods"]) == {"rwr_gmm_dr", "rwr_dr", "rwr_gmm", "creps_cma"}
    for m, v in res["methods"].items():
        assert set(v) == {"final_mean", "final_ci", "updates_to_90", "curve"}
        assert len(v["curve"]) == res["n_updates"] + 1
        assert np.all(np.isfinite(v["curve"])) and np.all(np.asarray(v["curve"]) < 0)
        assert np.isfinite(v["final_ci"]) and v["final_ci"] >= 0
        assert v["final_mean"] == pytest.approx(v["curve"][-1])
        assert v["updates_to_90"] is None or 0 <= v["updates_to_90"] <= res["n_updates"]


def test_our_reward_improves_over_the_updates(quick_run):
    _, res, _ = quick_run
    c = np.asarray(res["methods"]["rwr_gmm_dr"]["curve"])
    assert c[-1] > c[0] + 0.1
    assert c[-3:].mean() > c[:3].mean() + 0.1
    assert res["methods"]["rwr_gmm_dr"]["updates_to_90"] is not None


def test_summary_reports_the_model_and_the_claims(quick_run):
    out, res, _ = quick_run
    text = (out / "summary.md").read_text()
    assert f"M_f = {res['n_latent']}" in text and f"K = {res['n_components']}" in text
    assert "The paper's claims" in text and "DR learns faster" in text


# ------------------------------------------------------------------------------------------- task and reward
def test_rewards_vectorised_equal_a_per_sample_loop(task_and_models):
    task, _, _ = task_and_models
    rng = np.random.default_rng(1)
    n = 40
    S, _ = task.sample_contexts(n, rng)
    W = rng.normal(0, 0.5, (n, 20))
    W[0] = 0.0  # a trajectory that never moves: zero arrival velocity
    Y = decode(task.decoder, W)
    S[1, 1] += 2 * np.pi  # orientations are angles: a full turn changes nothing
    vec = peg_task.peg_rewards(Y, S, task)
    loop = np.array([peg_task.peg_reward_single(Y[i], S[i], task) for i in range(n)])
    np.testing.assert_allclose(vec, loop, rtol=1e-10, atol=1e-10)


def test_weight_decoding_is_the_promp_layout(task_and_models):
    task, _, models = task_and_models
    rng = np.random.default_rng(2)
    w = rng.normal(size=20)
    Phi = BasisSettings(10)(phase(task.n_steps))
    expected = np.column_stack([Phi @ w[:10], Phi @ w[10:]])
    np.testing.assert_allclose(decode(task.decoder, w), expected, atol=1e-12)
    ours = models["rwr_gmm_dr"]
    nu = rng.normal(size=(3, ours.n_latent_))
    # the latent decoder is the weight decoder times Omega: decoding nu is decoding omega = Omega nu
    np.testing.assert_allclose(decode(ours.decoder(task.n_steps), nu), decode(task.decoder, nu @ ours.dr_.omega_.T),
                               atol=1e-12)


def test_the_task_is_a_value_whose_derived_arrays_cannot_be_changed(task_and_models):
    task, _, _ = task_and_models
    assert [f.name for f in dataclasses.fields(peg_task.PegTask)][0] == "mu_s2"
    assert not any(f.name.startswith("_") for f in dataclasses.fields(peg_task.PegTask))  # no hidden state
    H = task.decoder
    assert task.decoder is H  # computed once
    with pytest.raises(ValueError):
        H[0, 0, 0] = 1.0  # read-only: a caller cannot corrupt the task's decoder for everyone else
    with pytest.raises(dataclasses.FrozenInstanceError):
        task.n_steps = 3
    fresh = peg_task.make_task(0)
    assert fresh == task and hash(fresh) == hash(task)  # derived arrays take no part in equality
    # the trial jobs send the task to worker processes, serialised as multiprocessing does it
    clone = ForkingPickler.loads(ForkingPickler.dumps(task))
    assert clone == task
    np.testing.assert_array_equal(clone.decoder, H)
    S1, c1 = task.sample_contexts(50, np.random.default_rng(4))
    S2, c2 = task.context_gmm().sample(50, np.random.default_rng(4))
    np.testing.assert_array_equal(S1, S2)
    np.testing.assert_array_equal(c1, c2)


def test_tasks_do_not_import_experiments():
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(peg_task))
    modules = [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    modules += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert modules and not any("experiments" in m for m in modules)


def test_a_straight_insertion_along_the_hole_axis_is_nearly_perfect(task_and_models):
    task, _, _ = task_and_models
    s = np.array([[1.0, 1.0]])
    z = phase(task.n_steps)[:, None]
    y = (z * task.goal(1.0))[None]
    assert peg_task.peg_rewards(y, s, task)[0] == pytest.approx(0.0, abs=1e-9)
    t = peg_task.reward_terms(y, np.array([[1.0, 1.0 + 0.3]]), task)
    assert t["angle_error"][0] == pytest.approx(0.3)


def test_demonstrations_follow_the_paper(task_and_models):
    task, demos, models = task_and_models
    assert demos.n_demos == 80 and demos.n_dofs == 2 and demos.n_context == 2
    np.testing.assert_allclose(task.mu_s1, [np.pi / 6, 2 * np.pi / 5, 13 * np.pi / 20, 11 * np.pi / 14])
    for k in range(4):  # contexts around their component means, covariance 0.05 I
        c = demos.contexts[demos.labels == k]
        assert np.all(np.abs(c.mean(axis=0) - task.context_means[k]) < 0.25)
    Y = np.stack(demos.trajectories)
    assert np.all(np.abs(Y[:, 0]) < 0.02)  # they start at the origin
    goal_err = np.linalg.norm(Y[:, -1] - task.goal(demos.contexts[:, 0]), axis=1)
    assert 0.02 < goal_err.mean() < 0.15  # perturbed end points
    assert models["rwr_gmm_dr"].n_latent_ < 20 and models["rwr_gmm"].n_latent_ == 20
    assert models["rwr_dr"].gmm_.n_components == 1


def test_gmr_sampling_draws_the_component_from_h_and_nu_from_its_conditional(task_and_models):
    task, _, models = task_and_models
    ours = models["rwr_gmm_dr"]
    s = np.tile(task.context_means[2], (4000, 1))
    nu, comp, sup = peg.gmr_sample(ours, s, np.random.default_rng(3))
    c = ours.condition_batch(s[:1])
    h = np.where(c.in_support[0], c.responsibilities[0], 0.0)  # h_k(s) restricted to the supporting components
    assert c.in_support[0].sum() >= 2
    h = h / h.sum()
    freq = np.bincount(comp, minlength=len(h)) / len(comp)
    np.testing.assert_allclose(freq, h, atol=0.03)
    k = int(np.argmax(h))
    sel = nu[comp == k]
    np.testing.assert_allclose(sel.mean(axis=0), c.means[0, k], atol=4 * np.sqrt(np.diag(c.covariances[k])).max()
                               / np.sqrt(len(sel)) + 1e-9)
    np.testing.assert_allclose(np.cov(sel.T), c.covariances[k], atol=0.15 * np.abs(c.covariances[k]).max())
    assert sup.all()


def test_gmr_sampling_applies_the_support_test(task_and_models):
    """The peg learner samples by the one GMR path (Conditioned.sample): only supporting components are drawn;
    a context no component supports gets its most responsible component (or no action with "drop")."""
    task, _, models = task_and_models
    ours = models["rwr_gmm_dr"]
    S, _ = task.sample_contexts(4000, np.random.default_rng(5))
    S[:20] += np.array([3.0, -3.0])  # far outside every component
    c = ours.condition_batch(S)
    nu, comp, sup = peg.gmr_sample(ours, S, np.random.default_rng(6))
    np.testing.assert_array_equal(sup, c.any_support)
    assert not sup[:20].any() and sup.mean() > 0.9
    rows = np.arange(len(S))
    assert c.in_support[rows[sup], comp[sup]].all()  # a supported context only draws supporting components
    np.testing.assert_array_equal(comp[~sup], c.most_responsible[~sup])
    assert np.all(np.isfinite(nu))
    # the same random numbers: every supported row draws the same latent whatever is done with the others
    nu_d, comp_d, _ = peg.gmr_sample(ours, S, np.random.default_rng(6), unsupported="drop")
    assert np.all(comp_d[~sup] == -1) and np.all(nu_d[~sup] == 0.0)
    np.testing.assert_array_equal(nu_d[sup], nu[sup])
    with pytest.raises(peg.DrgmmInputError):
        peg.gmr_sample(ours, S, np.random.default_rng(6), unsupported="ignore")


def test_dropping_unsupported_rollouts_scores_fewer_contexts(task_and_models):
    task, _, models = task_and_models
    start = models["rwr_dr"]  # one component: the choice only matters through the support test
    task = dataclasses.replace(task, context_var=0.3)  # wider contexts: some fall outside the support
    kw = dict(n_updates=2, n_samples=60)
    rngs = peg._trial_rngs(0, 0, "rwr_dr")
    acted = peg.run_rwr_trial(start, task, ctx_rng=rngs[0], pol_rng=rngs[1], **kw)
    rngs = peg._trial_rngs(0, 0, "rwr_dr")
    dropped = peg.run_rwr_trial(start, task, ctx_rng=rngs[0], pol_rng=rngs[1], unsupported="drop", **kw)
    assert acted["unsupported"] > 0  # the task draws contexts outside the single component's support
    assert acted["curve"][0] != dropped["curve"][0]  # the first batch scores different rollouts
    assert acted["model"].version_ == dropped["model"].version_ == 2


def test_a_failing_worker_initialisation_is_not_silenced(monkeypatch):
    import threadpoolctl

    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.setenv(var, "1")  # restored after the test

    def broken(*args, **kwargs):
        raise RuntimeError("no BLAS control")

    monkeypatch.setattr(threadpoolctl, "threadpool_limits", broken)
    with pytest.raises(RuntimeError, match="no BLAS control"):
        peg._worker_init()


# ------------------------------------------------------------------------------------------- statistics
def test_updates_to_90_for_negative_rewards():
    ours = np.array([-2.0, -1.5, -1.1, -1.0])  # improvement 1.0, 90 % level -1.1
    assert peg.updates_to_90(ours, ours) == 2
    assert peg.updates_to_90(ours, np.array([-3.0, -1.05, -2.0, -2.0])) == 1
    assert peg.updates_to_90(ours, np.array([-3.0, -2.0, -1.2, -1.15])) is None
    assert peg.updates_to_90(np.array([-1.0, -1.5]), np.array([-1.0, -1.5])) is None  # no improvement


def test_ci95_is_the_student_t_half_width():
    v = np.array([1.0, 2.0, 3.0, 4.0])
    assert peg.ci95(v) == pytest.approx(3.182446305 * np.std(v, ddof=1) / 2, rel=1e-6)


# ------------------------------------------------------------------------------------------- C-REPS + CMA
def _context_rewards(rng, n=100):
    S = rng.uniform(0.3, 2.7, (n, 2))
    R = -3.0 * (S[:, 0] - 1.5) ** 2 + 0.5 * S[:, 1] + rng.normal(0, 0.5, n)  # context-dependent offset + noise
    return S, R


@pytest.mark.parametrize("epsilon", [0.1, 0.5, 1.0, 2.0])
def test_creps_weights_satisfy_the_kl_bound_and_match_the_context_features(epsilon):
    rng = np.random.default_rng(4)
    S, R = _context_rewards(rng)
    F = peg.quadratic_features(S)
    w = creps_weights(R, F, epsilon)
    assert np.all(w.probabilities >= 0) and w.probabilities.sum() == pytest.approx(1.0)
    kl = float(np.sum(w.probabilities * np.log(len(R) * w.probabilities)))
    assert kl == pytest.approx(w.kl)
    assert kl <= epsilon + 1e-4
    assert kl >= 0.9 * epsilon  # the bound is active: rewards vary
    assert w.feature_error < 1e-3  # the weighted context features equal the sampled ones
    np.testing.assert_allclose(w.probabilities @ F, F.mean(axis=0), atol=1e-3)


def test_creps_baseline_removes_the_context_dependent_part_of_the_reward():
    rng = np.random.default_rng(5)
    S, _ = _context_rewards(rng)
    F = peg.quadratic_features(S)
    R = 10.0 * F @ rng.normal(size=F.shape[1])  # purely context-dependent: no action is better than another
    w = creps_weights(R, F, 0.5)
    np.testing.assert_allclose(w.probabilities, 1.0 / len(R), atol=1e-3)
    plain = reps_weights(R, 0.5)  # REPS without a baseline prefers the easy contexts
    assert plain.sample_weights.max() / plain.sample_weights.mean() > 3


def test_creps_cma_update_moves_the_mean_toward_high_reward_samples():
    rng = np.random.default_rng(6)
    n = 20
    S = rng.uniform(0.3, 2.7, (100, 2))
    A_true = rng.normal(size=(3, n))
    target = peg.CRepsCma.features(S) @ A_true  # the best omega for each context

    def reward(W):
        return -np.sum((W - target) ** 2, axis=1)

    pol = peg.CRepsCma(np.zeros((3, n)), np.eye(n), epsilon=1.0)
    W = pol.sample(S, rng)
    R = reward(W)
    before = np.mean(np.sum((pol.mean(S) - target) ** 2, axis=1))
    info = pol.update(S, W, R)
    after = np.mean(np.sum((pol.mean(S) - target) ** 2, axis=1))
    assert after < before
    assert info["kl"] <= 1.0 + 1e-4
    # the new mean is the weighted least-squares fit: the weighted residuals are orthogonal to the features
    p = creps_weights(R, peg.quadratic_features(S), 1.0).probabilities
    F = peg.CRepsCma.features(S)
    np.testing.assert_allclose(F.T @ (p[:, None] * (W - pol.mean(S))), 0.0, atol=1e-6)
    # repeated updates converge toward the target and keep a symmetric positive definite covariance
    for _ in range(60):
        W = pol.sample(S, rng)
        pol.update(S, W, reward(W))
    assert np.mean(np.sum((pol.mean(S) - target) ** 2, axis=1)) < 0.05 * before
    np.testing.assert_allclose(pol.C, pol.C.T)
    assert np.all(np.linalg.eigvalsh(pol.cov) > 0)


def test_creps_is_initialised_from_the_demonstrations(task_and_models):
    task, demos, models = task_and_models
    pol = models["creps_cma"]
    assert pol.M.shape == (3, 20) and pol.cov.shape == (20, 20)
    Y = decode(task.decoder, pol.mean(demos.contexts))
    goal_err = np.linalg.norm(Y[:, -1] - task.goal(demos.contexts[:, 0]), axis=1)
    assert goal_err.mean() < 0.3  # a linear fit over the whole semicircle: rough, but aimed at the goals
