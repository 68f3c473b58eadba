"""Time alignment of demonstrations (drgmm_core/model/alignment.py): DTW to context-conditioned references with
smooth monotone time maps.

* time-warped copies of one motion are aligned back (their warps undone up to one common warp), the aligned set
  far tighter than the linear phase's;
* demonstrations that are already aligned are left as they are (the identity maps);
* the time maps are strictly increasing and keep the end points; the DTW paths are monotone staircases, and they
  and their costs are those of the recursion computed cell by cell (ties included); interp_rows is np.interp;
* the references follow the contexts: demonstrations of different places, one timing each, aligned by context;
* a label context (a class index) is a kind of scene, not a place: each demonstration is aligned within its label,
  so every class keeps its own mean motion (a ridge on the label's number blends classes and warps them); a label
  of two values (feeding's food) gives the linear design it replaces, so such sets align exactly as before;
* a set larger than ``max_reference_demos`` runs the rounds on an evenly spread subset and aligns every
  demonstration once to its references: a bounded number of DTWs, maps close to the full rounds';
* bad input (NaN, too few samples, mismatched DoFs, bad settings) gives DrgmmInputError with the reason;
* a DemoSet keeps its contexts, names and labels; the alignment of 40 demos x 200 steps x 6 DoFs is fast.
"""

from __future__ import annotations


import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.experiments.datasets import make_shapes
from drgmm_core.model import alignment
from drgmm_core.model.alignment import MIN_STEPS, TimeAlignment, align_demos, dtw_paths, label_columns, warp
from drgmm_core.model.demos import DemoSet
from drgmm_core.model.promp import phase

T = 150


def motion(u: np.ndarray) -> np.ndarray:
    """One 6-DoF motion over the phase u (peaks and slopes that tell the progress)."""
    return np.column_stack([np.sin(2 * np.pi * u), np.exp(-(((u - 0.4) / 0.06) ** 2)), u**2, np.cos(3 * u),
                            np.exp(-(((u - 0.7) / 0.08) ** 2)), u])


def random_warps(rng: np.random.Generator, n: int, amplitude: float, z: np.ndarray) -> list[np.ndarray]:
    """Monotone warps w_j(z) with w(0) = 0, w(1) = 1 (slopes within 1 +- 3 pi amplitude)."""
    out = []
    for _ in range(n):
        a = rng.uniform(-amplitude, amplitude, 2)
        out.append(z + a[0] * np.sin(np.pi * z) + a[1] * np.sin(2 * np.pi * z))
    return out


def spread(Y: np.ndarray) -> float:
    return float(np.abs(Y - Y.mean(axis=0)).max())


def test_time_warped_copies_are_aligned_back():
    z = phase(T)
    warps = random_warps(np.random.default_rng(1), 40, 0.06, z)
    demos = [motion(w) for w in warps]  # demo j shows the motion's phase w_j(z) at its own phase z
    # pose features and no slope penalty: exact copies (the phase velocity of a warped copy scales with the warp's
    # slope, so the default's velocity features and penalty trade accuracy for robustness on real demos)
    al = TimeAlignment(velocity_share=0.0, slope_penalty=0.0).fit(demos)
    # undone up to one common warp: w_j(tau_j(z)) is the same for every j, and that common warp is the identity
    # on average (the maps are re-centred)
    common = np.stack([np.interp(t, z, w) for t, w in zip(al.time_maps_, warps)])
    assert np.abs(common - common.mean(axis=0)).max() < 0.01  # one sample of the DTW grid
    assert np.abs(common.mean(axis=0) - z).max() < 0.02
    assert spread(al.aligned_) < 0.1 * spread(np.stack(demos))
    # the default settings still take most of the warps out
    default = TimeAlignment().fit(demos)
    common = np.stack([np.interp(t, z, w) for t, w in zip(default.time_maps_, warps)])
    warps_spread = np.abs(np.stack(warps) - z).max()
    assert np.abs(common - common.mean(axis=0)).max() < 0.5 * warps_spread
    assert spread(default.aligned_) < 0.4 * spread(np.stack(demos))


def test_aligned_demonstrations_are_left_as_they_are():
    rng = np.random.default_rng(2)
    z = phase(T)
    # the same timing, other offsets: exactly the identity
    demos = [motion(z) + rng.normal(0, 0.05, 6) for _ in range(12)]
    al = TimeAlignment().fit(demos)
    np.testing.assert_allclose(al.time_maps_, np.tile(z, (12, 1)), atol=1e-12)
    np.testing.assert_allclose(al.aligned_, np.stack(demos), atol=1e-12)
    assert al.n_iter_ == 1
    # and amplitudes 10 % apart and a little noise (unknown to the references without contexts): within two
    # samples of the DTW grid (measured 1.6)
    demos = [d * rng.uniform(0.9, 1.1, 6) + rng.normal(0, 1e-3, (T, 6)) for d in demos]
    al = TimeAlignment().fit(demos)
    assert np.abs(al.time_maps_ - z).max() < 2.0 / (al.dtw_steps - 1)
    one = TimeAlignment().fit(demos[:1])  # a single demonstration: nothing to align it to
    np.testing.assert_allclose(one.aligned_[0], demos[0], atol=1e-12)


def test_time_maps_are_monotone_and_keep_the_end_points():
    z = phase(T)
    rng = np.random.default_rng(3)
    demos = [motion(w) + rng.normal(0, 0.05, (T, 6)) for w in random_warps(rng, 20, 0.08, z)]  # noisy
    al = TimeAlignment().fit(demos)
    assert al.time_maps_.shape == (20, T) and al.aligned_.shape == (20, T, 6)
    assert np.all(np.diff(al.time_maps_, axis=1) > 0)
    np.testing.assert_allclose(al.time_maps_[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(al.time_maps_[:, -1], 1.0, atol=1e-12)
    # end points of the demonstrations kept
    np.testing.assert_allclose(al.aligned_[:, 0], np.stack([d[0] for d in demos]), atol=1e-9)
    np.testing.assert_allclose(al.aligned_[:, -1], np.stack([d[-1] for d in demos]), atol=1e-9)
    s = al.summary()
    assert s["method"] == "dtw" and s["n_iter"] == al.n_iter_ and 0 < s["max_shift"] < 0.3


def test_dtw_paths_are_monotone_staircases_that_find_a_shift():
    z = phase(60)
    ref = motion(z)
    delayed = motion(np.clip(z - 0.1, 0, None))  # the same motion 6 samples later
    paths, costs = dtw_paths(ref, np.stack([ref, delayed]), max_step=2, slope_penalty=0.0)
    assert paths.shape == (2, 60) and costs.shape == (2,)
    np.testing.assert_array_equal(paths[0], np.arange(60))
    assert costs[0] == pytest.approx(0.0, abs=1e-9)
    steps = np.diff(paths, axis=1)
    assert paths[:, 0].tolist() == [0, 0] and paths[:, -1].tolist() == [59, 59]
    assert steps.min() >= 0 and steps.max() <= 2
    # in the middle the delayed demonstration is matched 6 samples later
    assert np.all(np.abs(paths[1, 15:45] - (np.arange(15, 45) + 6)) <= 1)


def test_interp_rows_is_np_interp_of_every_row():
    """Bit for bit, with points outside the samples, on them and between them."""
    rng = np.random.default_rng(3)
    xp = np.concatenate([[0.0], np.sort(rng.uniform(0, 1, 30)), [1.0]])
    x = np.concatenate([[-0.2, 0.0, 1.0, 1.3], xp[::4], rng.uniform(0, 1, 50)])
    fp = np.cumsum(rng.uniform(0, 1, (7, len(xp))), axis=1)
    np.testing.assert_array_equal(alignment.interp_rows(x, xp, fp), np.stack([np.interp(x, xp, f) for f in fp]))


def dtw_by_definition(ref: np.ndarray, feat: np.ndarray, max_step: int, penalty: float) -> tuple[list, float]:
    """One demonstration's DTW cell by cell, as dtw_paths' docstring defines it (of equal predecessors the
    smallest step)."""
    t_ref, t_demo = len(ref), len(feat)
    D = np.full((t_ref, t_demo), np.inf)
    back = np.zeros((t_ref, t_demo), int)
    D[0, 0] = np.sum((ref[0] - feat[0]) ** 2)
    for i in range(1, t_ref):
        for j in range(t_demo):
            options = [D[i - 1, j - s] + (0.0 if s == 1 else penalty) if j >= s else np.inf
                       for s in range(max_step + 1)]
            back[i, j] = int(np.argmin(options))
            D[i, j] = np.sum((ref[i] - feat[j]) ** 2) + options[back[i, j]]
    path = [t_demo - 1]
    for i in range(t_ref - 1, 0, -1):
        path.append(path[-1] - back[i, path[-1]])
    return path[::-1], D[-1, -1]


@pytest.mark.parametrize("seed", range(6))
def test_dtw_paths_are_the_least_cost_paths_of_the_definition(seed):
    """All demonstrations at once on the band of cells that lie on a path give each one's path and cost of the
    recursion cell by cell, also with equal predecessors (integer features), shared or own references, T' < T and
    T' > T."""
    rng = np.random.default_rng(seed)
    max_step, penalty = [(2, 1.0), (3, 0.0), (2, 0.5), (1, 0.0), (2, 0.0), (3, 2.0)][seed]
    t_ref = int(rng.integers(4, 25))
    t_demo = int(rng.integers(2, max_step * (t_ref - 1) + 2)) if max_step > 1 else t_ref
    feat = rng.normal(size=(5, t_demo, 3))
    ref = rng.normal(size=(5, t_ref, 3)) if seed % 2 else rng.normal(size=(t_ref, 3))
    if seed >= 3:  # many equal costs
        feat, ref = np.round(feat), np.round(ref)
    paths, costs = dtw_paths(ref, feat, max_step=max_step, slope_penalty=penalty)
    for k in range(5):
        path, cost = dtw_by_definition(ref if ref.ndim == 2 else ref[k], feat[k], max_step, penalty)
        assert paths[k].tolist() == path, (k, paths[k], path)
        assert costs[k] == pytest.approx(cost, rel=1e-12, abs=1e-12)


def test_references_follow_the_contexts():
    """Demonstrations of other places (the context), each with its own timing: aligned to the reference of their
    context they end up with one timing, where the mean of all would mislead the pose features."""
    z = phase(T)
    rng = np.random.default_rng(4)
    contexts = rng.uniform(-1, 1, (30, 2))
    warps = random_warps(rng, 30, 0.05, z)

    def placed(u, s):  # the motion scaled and shifted by the context
        return motion(u) * (1 + 0.5 * s[0]) + s[1]

    demos = [placed(w, s) for w, s in zip(warps, contexts)]
    al = TimeAlignment().fit(demos, contexts)
    common = np.stack([np.interp(t, z, w) for t, w in zip(al.time_maps_, warps)])
    assert np.abs(common - common.mean(axis=0)).max() < 0.5 * np.abs(np.stack(warps) - z).max()
    # new demonstrations aligned to the fitted references of their contexts
    new = al.transform([placed(w, s) for w, s in zip(warps[:3], contexts[:3])], contexts[:3])
    assert len(new) == 3 and new[0].shape == (T, 6)
    unaligned = spread(np.stack([motion(w) for w in warps[:3]]))
    back = [(y - s[1]) / (1 + 0.5 * s[0]) for y, s in zip(new, contexts[:3])]
    assert spread(np.stack(back)) < 0.5 * unaligned


def class_mean_errors(ds: DemoSet, aligned: np.ndarray) -> np.ndarray:
    """Per class: the time-indexed RMS distance of the aligned demonstrations' mean to the demonstrations' own
    mean, relative to the size (bounding-box diagonal) of that mean."""
    out = []
    for c in np.unique(ds.contexts[:, 0]):
        idx = np.flatnonzero(ds.contexts[:, 0] == c)
        ref = np.mean([ds.trajectories[i] for i in idx], axis=0)
        diag = np.linalg.norm(ref.max(axis=0) - ref.min(axis=0))
        out.append(np.sqrt(np.mean(np.sum((aligned[idx].mean(axis=0) - ref) ** 2, axis=1))) / diag)
    return np.array(out)


@pytest.mark.parametrize("seed", [0, 2])
def test_label_contexts_align_within_their_label(seed):
    """Stroke classes with the class index as context: aligned within its class, every class keeps its mean
    motion (within 10 % of its size); the ridge on the index as a number (labels=()) predicts blends of
    neighbouring classes and warps them."""
    ds = make_shapes(n_classes=8, demos_per_class=(8, 12), seed=seed)
    al = TimeAlignment().fit(ds.trajectories, ds.contexts)
    assert al.label_columns_.tolist() == [True] and al.summary()["label_entries"] == [0]
    own = class_mean_errors(ds, al.aligned_)
    blended = class_mean_errors(ds, TimeAlignment(labels=()).fit(ds.trajectories, ds.contexts).aligned_)
    assert own.max() < 0.10, own
    assert blended.max() > 1.5 * own.max(), (blended, own)
    # the two most warped demonstrations, aligned afterwards to the references of their classes, are warped as
    # in the fit; an unseen label is refused
    idx = np.argsort(np.abs(al.time_maps_ - phase(al.n_steps_)).max(axis=1))[-2:]
    raw = np.stack([ds.trajectories[i] for i in idx])
    back = np.stack(al.transform(list(raw), ds.contexts[idx]))
    assert np.abs(back - al.aligned_[idx]).max() < 0.3 * np.abs(raw - al.aligned_[idx]).max()
    with pytest.raises(DrgmmInputError, match="label of values"):
        al.transform(ds.trajectories[:1], np.array([[9.0]]))


def test_label_columns_are_repeated_integer_values():
    rng = np.random.default_rng(0)
    contexts = np.column_stack([rng.uniform(-1, 1, 12),  # a place
                                np.repeat([1, 2], 6),  # a choice of two (feeding's food)
                                np.repeat(np.arange(1, 5), 3),  # a class index
                                np.arange(12),  # integers, none repeated: a count, not a label
                                np.ones(12),  # one value: nothing to tell apart
                                np.repeat([0.5, 1.5], 6)])  # repeated, not integers
    assert label_columns(contexts).tolist() == [False, True, True, False, False, False]
    assert label_columns(np.zeros((5, 0))).tolist() == []


def test_a_two_valued_label_aligns_as_the_linear_design():
    """Feeding's context: places and a food of two values. The food's indicator is an affine copy of it, so the
    alignment is the one of the design that took the food as a number (what the taught feeding gains were
    measured with)."""
    z = phase(T)
    rng = np.random.default_rng(8)
    places = rng.uniform(-1, 1, (24, 2))
    food = np.repeat([1.0, 2.0], 12)
    contexts = np.column_stack([places, food])
    demos = [motion(w) * (1 + 0.3 * s[0]) + s[1] + (f - 1) * np.sin(np.pi * w)[:, None]
             for w, s, f in zip(random_warps(rng, 24, 0.05, z), places, food)]
    auto = TimeAlignment().fit(demos, contexts)
    linear = TimeAlignment(labels=()).fit(demos, contexts)
    assert auto.label_columns_.tolist() == [False, False, True] and not linear.label_columns_.any()
    np.testing.assert_allclose(auto.aligned_, linear.aligned_, atol=1e-9)
    assert np.abs(auto.time_maps_ - z).max() > 0.01  # it did align


def test_large_sets_align_once_to_the_references_of_a_subset(monkeypatch):
    ds = make_shapes(n_classes=4, demos_per_class=60, seed=1)
    full = TimeAlignment().fit(ds.trajectories, ds.contexts)
    counted = []
    real = alignment.dtw_paths

    def counting(reference, features, *args):
        counted.append(len(features))
        return real(reference, features, *args)

    monkeypatch.setattr(alignment, "dtw_paths", counting)
    part = TimeAlignment(max_reference_demos=60).fit(ds.trajectories, ds.contexts)
    assert part.aligned_.shape == full.aligned_.shape and part.costs_.shape == (240,)
    assert sum(counted) <= part.n_iter_ * 60 + 240  # the rounds on 60, then every demonstration once
    assert np.abs(part.time_maps_ - full.time_maps_).max() < 0.05
    assert class_mean_errors(ds, part.aligned_).max() < 0.10


def test_demo_sets_keep_their_contexts_names_and_labels():
    z = phase(80)
    rng = np.random.default_rng(5)
    trajs = [motion(w)[:, :3] for w in random_warps(rng, 8, 0.05, z)]
    trajs[3] = warp(trajs[3], phase(120))  # lengths may differ: all come out on the longest's samples
    ds = DemoSet(trajs, rng.uniform(0, 1, (8, 2)), ["x", "y", "z"], ["a", "b"], np.arange(8) % 2)
    aligned, al = align_demos(ds)
    assert aligned.n_demos == 8 and {len(t) for t in aligned.trajectories} == {120} and al.n_steps_ == 120
    np.testing.assert_array_equal(aligned.contexts, ds.contexts)
    assert aligned.dof_names == ds.dof_names and aligned.context_names == ds.context_names
    np.testing.assert_array_equal(aligned.labels, ds.labels)
    assert len(ds.trajectories[0]) == 80  # the input set is not changed


def test_forty_demos_of_200_steps_align_within_the_rounds_allowed():
    """Its cost is benchmarks/alignment_study.py's (a ratio against --align none): here, that the rounds stop."""
    z = phase(200)
    rng = np.random.default_rng(6)
    demos = [motion(w) + rng.normal(0, 0.01, (200, 6)) for w in random_warps(rng, 40, 0.05, z)]
    contexts = rng.uniform(0, 1, (40, 7))
    al = TimeAlignment().fit(demos, contexts)
    assert 1 <= al.n_iter_ <= TimeAlignment().max_iter
    assert al.aligned_.shape == (40, 200, 6)


@pytest.mark.parametrize("case, make, needle", [
    ("NaN", lambda y: [y, np.where(np.arange(len(y))[:, None] == 5, np.nan, y)], "NaN"),
    ("infinity", lambda y: [y, y + np.inf], "NaN or infinite"),
    ("too few samples", lambda y: [y, y[:MIN_STEPS - 1]], f"at least {MIN_STEPS}"),
    ("mismatched DoFs", lambda y: [y, y[:, :4]], "must be (N_t, 6)"),
    ("1-D", lambda y: [y[:, 0]], "must be (N_t"),
    ("none", lambda y: [], "at least one demonstration"),
])
def test_bad_demonstrations_are_refused_with_the_reason(case, make, needle):
    y = motion(phase(40))
    with pytest.raises(DrgmmInputError, match=None) as err:
        TimeAlignment().fit(make(y))
    assert needle in str(err.value), (case, str(err.value))


@pytest.mark.parametrize("kwargs, needle", [
    ({"n_steps": 2}, "n_steps"), ({"dtw_steps": 3}, "dtw_steps"), ({"max_step": 1}, "max_step"),
    ({"max_iter": 0}, "max_iter"), ({"n_knots": 2}, "n_knots"), ({"velocity_share": 1.5}, "velocity_share"),
    ({"slope_penalty": -1.0}, "slope_penalty"), ({"ridge": 0.0}, "ridge"), ({"labels": "all"}, "labels"),
    ({"max_reference_demos": 1}, "max_reference_demos"),
])
def test_bad_settings_are_refused(kwargs, needle):
    with pytest.raises(DrgmmInputError) as err:
        TimeAlignment(**kwargs)
    assert needle in str(err.value)


def test_bad_contexts_and_transform_input_are_refused():
    y = motion(phase(40))
    demos = [y, y * 1.1, y + 0.1, y - 0.1, y * 0.9]
    with pytest.raises(DrgmmInputError, match="contexts for 5"):
        TimeAlignment().fit(demos, np.zeros((4, 1)))
    with pytest.raises(DrgmmInputError, match="NaN"):
        TimeAlignment().fit(demos, np.full((5, 1), np.nan))
    with pytest.raises(DrgmmInputError, match="before fit"):
        TimeAlignment().transform(demos)
    al = TimeAlignment().fit(demos)
    with pytest.raises(DrgmmInputError, match="DoFs"):
        al.transform([y[:, :2]])
    with pytest.raises(DrgmmInputError, match="context entries"):
        TimeAlignment(labels=(1,)).fit(demos, np.zeros((5, 1)))
