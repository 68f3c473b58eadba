"""The peg-insertion task and experiment (paper Sec. V-C): the quick run end to end, the vectorised reward, the one
decoder, GMR sampling with the support test, C-REPS weights and the C-REPS + CMA policy update."""

import dataclasses
import json
from multiprocessing.reduction import ForkingPickler

import numpy as np
import pytest

from drgmm_core import reps_weights
from drgmm_core.errors import DrgmmInputError
from drgmm_core.experiments import confidence
from drgmm_core.experiments.peg import baseline, runner, settings
from drgmm_core.experiments.peg import statistics as peg_stats
from drgmm_core.model.policy_search import creps_weights
from drgmm_core.model.promp import BasisSettings, ProMP, decode, phase
from drgmm_core.tasks import peg as peg_task


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("peg_quick")
    res = runner.run(out, quick=True, seed=0, n_workers=2, progress=False)
    return out, res


@pytest.fixture(scope="module")
def task_and_models():
    task = peg_task.make_task(0)
    demos = peg_task.make_demos(task, 20, np.random.default_rng([0, 0]))
    return task, demos, runner.build_initial_models(task, demos, 0)


# ------------------------------------------------------------------------------------------- the quick run
def test_quick_run_writes_everything(quick_run):
    out, res = quick_run
    for name in ("fig6_learning_curves.png", "fig7_final_trajectories.png", "results.json", "summary.md"):
        assert (out / name).stat().st_size > 1000 if name.endswith(".png") else (out / name).exists()
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk == json.loads(json.dumps(res))
    assert set(on_disk) == {"n_trials", "n_updates", "n_samples", "n_latent", "n_components", "wall_seconds",
                            "methods"}
    assert (on_disk["n_trials"], on_disk["n_updates"], on_disk["n_samples"]) == (2, 15, 50)
    assert 1 <= on_disk["n_latent"] < 20 and on_disk["n_components"] >= 1
    assert on_disk["wall_seconds"] > 0  # recorded (what it takes on a loaded machine is no test's business)


def test_five_methods_with_curves_of_the_right_length_and_finite_ci(quick_run):
    _, res = quick_run
    assert set(res["methods"]) == {"rwr_gmm_dr", "rwr_dr", "rwr_gmm", "creps_cma", "rwr_gmm_dr_pc"}
    for m, v in res["methods"].items():
        assert set(v) == {"final_mean", "final_ci", "updates_to_90", "curve", "starved_components"}
        assert len(v["curve"]) == res["n_updates"] + 1
        assert np.all(np.isfinite(v["curve"])) and np.all(np.asarray(v["curve"]) < 0)
        assert np.isfinite(v["final_ci"]) and v["final_ci"] >= 0
        assert v["final_mean"] == pytest.approx(v["curve"][-1])
        assert v["updates_to_90"] is None or 0 <= v["updates_to_90"] <= res["n_updates"]


def test_starved_components_are_counted_per_trial_for_the_mixtures(quick_run):
    _, res = quick_run
    ms = res["methods"]
    assert ms["creps_cma"]["starved_components"] is None  # no mixture
    for m in ("rwr_gmm_dr", "rwr_dr", "rwr_gmm", "rwr_gmm_dr_pc"):
        st = ms[m]["starved_components"]
        assert len(st["per_trial"]) == res["n_trials"] and st["total"] == sum(st["per_trial"])
        assert st["mean"] == pytest.approx(st["total"] / res["n_trials"])
        assert all(0 <= v <= st["n_components"] for v in st["per_trial"])
    assert ms["rwr_dr"]["starved_components"]["n_components"] == 1
    assert ms["rwr_dr"]["starved_components"]["total"] == 0


def test_starved_components_counts_weights_below_the_threshold():
    trials = {0: {"final_weights": np.array([0.5, 0.019, 0.481])}, 1: {"final_weights": np.array([0.3, 0.3, 0.4])}}
    assert peg_stats.starved_components(trials) == {"per_trial": [1, 0], "total": 1, "mean": 0.5, "n_components": 3}
    assert peg_stats.starved_components({0: {"curve": np.zeros(3)}}) is None


def test_per_component_method_starts_from_ours_with_the_same_random_numbers(quick_run):
    """rwr_gmm_dr_pc: ours' model and policy-noise stream, so the first batch is ours exactly; the updates differ."""
    _, res = quick_run
    a, b = res["methods"]["rwr_gmm_dr_pc"]["curve"], res["methods"]["rwr_gmm_dr"]["curve"]
    assert a[0] == b[0] and a[1:] != b[1:]
    ctx, pol = runner._trial_rngs(0, 1, "rwr_gmm_dr_pc")
    ctx0, pol0 = runner._trial_rngs(0, 1, "rwr_gmm_dr")
    assert np.array_equal(pol.random(5), pol0.random(5)) and np.array_equal(ctx.random(5), ctx0.random(5))
    assert not np.array_equal(runner._trial_rngs(0, 1, "rwr_gmm")[1].random(5), pol0.random(5))


def test_per_component_trial_credits_each_rollout_to_its_component(task_and_models, monkeypatch):
    task, _, models = task_and_models
    seen = []
    update = runner.DrGmmModel.update

    def spy(self, S, V, R, **kw):
        seen.append(kw)
        return update(self, S, V, R, **kw)

    monkeypatch.setattr(runner.DrGmmModel, "update", spy)
    rngs = runner._trial_rngs(0, 0, "rwr_gmm_dr_pc")
    out = runner.run_rwr_trial(models["rwr_gmm_dr"], task, 2, 40, *rngs, reps="per_component")
    assert [kw["reps"] for kw in seen] == ["per_component"] * 2
    assert all(len(kw["components"]) == 40 and kw["components"].min() >= 0 for kw in seen)
    assert out["model"].last_update_["reps"] == "per_component"
    assert sum(out["model"].last_update_["rollouts_per_component"]) == 40


def test_our_reward_improves_over_the_updates(quick_run):
    _, res = quick_run
    c = np.asarray(res["methods"]["rwr_gmm_dr"]["curve"])
    assert c[-1] > c[0] + 0.1
    assert c[-3:].mean() > c[:3].mean() + 0.1
    assert res["methods"]["rwr_gmm_dr"]["updates_to_90"] is not None


def test_summary_reports_the_model_and_the_claims(quick_run):
    out, res = quick_run
    text = (out / "summary.md").read_text()
    assert f"M_f = {res['n_latent']}" in text and f"K = {res['n_components']}" in text
    assert "The paper's claims" in text and "DR learns faster" in text
    assert "Per-component vs global REPS" in text and "5 methods" in text
    assert "When does DR learn faster" not in text  # the study only runs with study="dr"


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
    nu, comp, sup = runner.gmr_sample(ours, s, np.random.default_rng(3))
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
    nu, comp, sup = runner.gmr_sample(ours, S, np.random.default_rng(6))
    np.testing.assert_array_equal(sup, c.any_support)
    assert not sup[:20].any() and sup.mean() > 0.9
    rows = np.arange(len(S))
    assert c.in_support[rows[sup], comp[sup]].all()  # a supported context only draws supporting components
    np.testing.assert_array_equal(comp[~sup], c.most_responsible[~sup])
    assert np.all(np.isfinite(nu))
    # the same random numbers: every supported row draws the same latent whatever is done with the others
    nu_d, comp_d, _ = runner.gmr_sample(ours, S, np.random.default_rng(6), unsupported="drop")
    assert np.all(comp_d[~sup] == -1) and np.all(nu_d[~sup] == 0.0)
    np.testing.assert_array_equal(nu_d[sup], nu[sup])
    with pytest.raises(DrgmmInputError):
        runner.gmr_sample(ours, S, np.random.default_rng(6), unsupported="ignore")


def test_dropping_unsupported_rollouts_scores_fewer_contexts(task_and_models):
    task, _, models = task_and_models
    start = models["rwr_dr"]  # one component: the choice only matters through the support test
    task = dataclasses.replace(task, context_var=0.3)  # wider contexts: some fall outside the support
    kw = dict(n_updates=2, n_samples=60)
    rngs = runner._trial_rngs(0, 0, "rwr_dr")
    acted = runner.run_rwr_trial(start, task, ctx_rng=rngs[0], pol_rng=rngs[1], **kw)
    rngs = runner._trial_rngs(0, 0, "rwr_dr")
    dropped = runner.run_rwr_trial(start, task, ctx_rng=rngs[0], pol_rng=rngs[1], unsupported="drop", **kw)
    assert acted["unsupported"] > 0  # the task draws contexts outside the single component's support
    assert acted["curve"][0] != dropped["curve"][0]  # the first batch scores different rollouts
    assert acted["model"].version_ == dropped["model"].version_ == 2


def test_a_failing_worker_initialisation_is_not_silenced(monkeypatch):
    import threadpoolctl

    from drgmm_core.threads import worker_init

    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.setenv(var, "1")  # restored after the test

    def broken(*args, **kwargs):
        raise RuntimeError("no BLAS control")

    monkeypatch.setattr(threadpoolctl, "threadpool_limits", broken)
    with pytest.raises(RuntimeError, match="no BLAS control"):
        worker_init()


# ------------------------------------------------------------------------------------------- statistics
def test_updates_to_90_for_negative_rewards():
    ours = np.array([-2.0, -1.5, -1.1, -1.0])  # improvement 1.0, 90 % level -1.1
    assert peg_stats.updates_to_90(ours, ours) == 2
    assert peg_stats.updates_to_90(ours, np.array([-3.0, -1.05, -2.0, -2.0])) == 1
    assert peg_stats.updates_to_90(ours, np.array([-3.0, -2.0, -1.2, -1.15])) is None
    assert peg_stats.updates_to_90(np.array([-1.0, -1.5]), np.array([-1.0, -1.5])) is None  # no improvement


def test_ci95_is_the_student_t_half_width():
    v = np.array([1.0, 2.0, 3.0, 4.0])
    assert confidence.ci95(v) == pytest.approx(3.182446305 * np.std(v, ddof=1) / 2, rel=1e-6)


# ------------------------------------------------------------------------------------------- C-REPS + CMA
def _context_rewards(rng, n=100):
    S = rng.uniform(0.3, 2.7, (n, 2))
    R = -3.0 * (S[:, 0] - 1.5) ** 2 + 0.5 * S[:, 1] + rng.normal(0, 0.5, n)  # context-dependent offset + noise
    return S, R


@pytest.mark.parametrize("epsilon", [0.1, 0.5, 1.0, 2.0])
def test_creps_weights_satisfy_the_kl_bound_and_match_the_context_features(epsilon):
    rng = np.random.default_rng(4)
    S, R = _context_rewards(rng)
    F = baseline.quadratic_features(S)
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
    F = baseline.quadratic_features(S)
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
    target = baseline.CRepsCma.features(S) @ A_true  # the best omega for each context

    def reward(W):
        return -np.sum((W - target) ** 2, axis=1)

    pol = baseline.CRepsCma(np.zeros((3, n)), np.eye(n), epsilon=1.0)
    W = pol.sample(S, rng)
    R = reward(W)
    before = np.mean(np.sum((pol.mean(S) - target) ** 2, axis=1))
    info = pol.update(S, W, R)
    after = np.mean(np.sum((pol.mean(S) - target) ** 2, axis=1))
    assert after < before
    assert info["kl"] <= 1.0 + 1e-4
    # the new mean is the weighted least-squares fit: the weighted residuals are orthogonal to the features
    p = creps_weights(R, baseline.quadratic_features(S), 1.0).probabilities
    F = baseline.CRepsCma.features(S)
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


# ------------------------------------------------------------------------------------------- the DR study
def test_variance_outside_is_the_share_beyond_the_dominant_subspace():
    rng = np.random.default_rng(40)
    basis = np.linalg.qr(rng.normal(size=(20, 4)))[0]
    W = rng.normal(size=(200, 4)) * [3.0, 2.0, 1.5, 1.0] @ basis.T + 5.0  # rank 4 around an offset
    assert peg_task.variance_outside(W) == pytest.approx(0.0, abs=1e-12)
    noise = 0.1 * rng.normal(size=W.shape)
    Wn = W + noise
    Wc = Wn - Wn.mean(axis=0)
    sv2 = np.linalg.svd(Wc, compute_uv=False) ** 2
    assert peg_task.variance_outside(Wn) == pytest.approx(sv2[4:].sum() / sv2.sum(), rel=1e-9)
    assert peg_task.variance_outside(Wn, n_dims=20) == pytest.approx(0.0, abs=1e-12)


def test_the_generator_sets_the_variance_outside_the_family(task_and_models):
    task = task_and_models[0]
    measured = []
    for f in (0.01, 0.1, 0.3):
        t = peg_task.with_outside_variance(task, f)
        assert t.weight_jitter > task.weight_jitter and dataclasses.replace(t, weight_jitter=0.01) == task
        d = peg_task.make_demos(t, 20, np.random.default_rng([0, 0]))
        measured.append(peg_task.variance_outside(ProMP(n_basis=10).fit(d.trajectories).weights_))
        assert 0.6 * f < measured[-1] < 1.2 * f  # the closed-form calibration is approximate; the study measures
    assert measured == sorted(measured)
    with pytest.raises(DrgmmInputError):
        peg_task.with_outside_variance(task, 0.9)


def test_dr_study_quick_levels_arms_and_paired_statistics(task_and_models):
    task = task_and_models[0]
    cfg = {"n_trials": 2, "n_updates": 4, "n_samples": 20, "epsilon": settings.EPSILON}
    st, curves = runner.run_dr_study(task, 0, cfg, (None, 0.1), n_workers=1, progress=False)
    assert json.loads(json.dumps(st)) == st  # results.json material
    lv0, lv1 = st["levels"]
    assert lv0["nominal"] is None and lv0["weight_jitter"] == task.weight_jitter
    assert lv0["measured"] == pytest.approx(0.0029, abs=5e-4) and lv1["measured"] > 10 * lv0["measured"]
    assert lv0["models"]["rwr_gmm"]["n_latent"] == 20 and lv0["models"]["rwr_gmm_dr_mf4"]["n_latent"] == 4
    for lv in st["levels"]:
        assert set(lv["arms"]) == set(settings.STUDY_ARMS)
        assert set(lv["paired_vs_no_dr"]) == {"rwr_gmm_dr", "rwr_gmm_dr_mf4"}
        for a, v in lv["arms"].items():
            c = curves[(st["levels"].index(lv), a)]
            assert c.shape == (2, 5)
            assert v["final"]["mean"] == pytest.approx(c[:, -1].mean()) and v["final"]["n"] == 2
        p = lv["paired_vs_no_dr"]["rwr_gmm_dr"]
        assert p["faster"] in ("yes", "no", "tie")
        diff = (curves[(st["levels"].index(lv), "rwr_gmm_dr")][:, 1:]
                - curves[(st["levels"].index(lv), "rwr_gmm")][:, 1:]).mean(axis=1)
        assert p["mean_over_updates"]["mean"] == pytest.approx(diff.mean())
    assert all(m["n_components"] == settings.STUDY_K for lv in st["levels"] for m in lv["models"].values())
    # the level None: the experiment's demonstrations, contexts and seeds, the arm's model with K = 4
    start = runner.fit_model("rwr_gmm_dr", task, task_and_models[1], 0, n_components=settings.STUDY_K)
    ref = runner.run_rwr_trial(start, task, 4, 20, *runner._trial_rngs(0, 1, "rwr_gmm_dr"))["curve"]
    np.testing.assert_array_equal(curves[(0, "rwr_gmm_dr")][1], ref)


def test_own_updates_to_90_and_verdicts():
    assert peg_stats.own_updates_to_90(np.array([-2.0, -1.5, -1.05, -1.0, -1.0, -1.0, -1.0, -1.0])) == 2
    assert peg_stats.own_updates_to_90(np.array([-1.0, -1.2, -1.5])) is None
    assert peg_stats._verdict({"mean": -5.0, "ci": 2.0, "n": 10}, negative_is_better=True) == "yes"
    assert peg_stats._verdict({"mean": 5.0, "ci": 2.0, "n": 10}, negative_is_better=True) == "no"
    assert peg_stats._verdict({"mean": 1.0, "ci": 2.0, "n": 10}) == "tie"
    assert peg_stats._verdict({"mean": None, "ci": None, "n": 0}) == "tie"
