"""0-dimensional persistent homology (paper Sec. III-A, Algorithm 2 step 4): the minimum-spanning-tree H0
barcode against gudhi's Rips persistence (the oracle) and scipy's single linkage, the size-filtered replay, and
the component count on data with a known answer."""

import gudhi
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import pdist, squareform

from drgmm_core import DrgmmInputError, PersistentHomologyCounter
from drgmm_core.model import homology
from drgmm_core.model.homology import _replay, h0_persistence, paper_l_max, scale_blocks


def gudhi_death_edges(rips):
    """The H0 death edges (i, j, length) by length of gudhi's persistence of the 1-skeleton of ``rips``."""
    st = rips.create_simplex_tree(max_dimension=1)
    st.compute_persistence(min_persistence=-1.0, persistence_dim_max=False)
    edges = [(*d, st.filtration(d)) for b, d in st.persistence_pairs() if len(b) == 1 and len(d) == 2]
    return np.array(sorted(edges, key=lambda e: e[2]), dtype=float).reshape(-1, 3)


def gudhi_h0(points, max_edge_length=np.inf):
    """The oracle: gudhi's Rips H0 of points, as (barcode (N, 2) longest first, death edges (n, 3) by length) --
    what the rule computed before the minimum spanning tree replaced it."""
    edges = gudhi_death_edges(gudhi.RipsComplex(points=np.array(points, dtype=float),
                                                max_edge_length=float(max_edge_length)))
    deaths = np.concatenate([edges[:, 2], np.full(len(points) - len(edges), np.inf)])
    return np.column_stack([np.zeros(len(points)), np.sort(deaths)[::-1]]), edges


def gudhi_merges(sq_dist, n_points, max_edge_length=np.inf):
    """The oracle of ``homology._merges`` (same arguments): gudhi's Rips H0 death edges on the distance matrix of
    the condensed squared distances ``sq_dist``."""
    return gudhi_death_edges(gudhi.RipsComplex(distance_matrix=squareform(np.sqrt(sq_dist)),
                                               max_edge_length=float(max_edge_length)))


def finite_deaths(barcode):
    d = barcode[:, 1]
    return np.sort(d[np.isfinite(d)])


def same_partition(a, b):
    """True when the labelings a and b define the same partition (up to renaming)."""
    a, b = np.asarray(a), np.asarray(b)
    pairs = set(zip(a.tolist(), b.tolist()))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


points_case = dict(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 40), dim=st.integers(1, 5))


@settings(max_examples=25, deadline=None)
@given(**points_case)
def test_h0_deaths_equal_gudhi_and_single_linkage(seed, n, dim):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, dim)) * rng.uniform(0.1, 10.0, size=dim)
    barcode, edges = h0_persistence(P)
    assert barcode.shape == (n, 2)
    np.testing.assert_array_equal(barcode[:, 0], 0.0)
    assert np.sum(np.isinf(barcode[:, 1])) == 1  # one immortal component
    oracle, _ = gudhi_h0(P)
    np.testing.assert_allclose(finite_deaths(barcode), finite_deaths(oracle), rtol=1e-12, atol=1e-12)
    heights = np.sort(linkage(P, "single")[:, 2])
    np.testing.assert_allclose(finite_deaths(barcode), heights, rtol=1e-12, atol=1e-12)
    # bars are reported longest first
    assert np.all(np.diff(barcode[:, 1]) <= 0)
    # the merges are sorted, and each joins two clusters at their single-linkage distance (brute force)
    assert edges.shape == (n - 1, 3)
    assert np.all(np.diff(edges[:, 2]) >= 0)
    label = np.arange(n)
    D = np.linalg.norm(P[:, None] - P[None], axis=2)
    for i, j, h in edges:
        a, b = label[int(i)], label[int(j)]
        assert a != b
        np.testing.assert_allclose(D[np.ix_(label == a, label == b)].min(), h, rtol=1e-12, atol=1e-12)
        label[label == b] = a


@pytest.mark.parametrize("n, dim", [(300, 3), (800, 34)])
def test_h0_deaths_equal_gudhi_on_larger_sets(n, dim):
    rng = np.random.default_rng(n + dim)
    P = np.vstack([rng.normal(size=(n // 4, dim)) * rng.uniform(0.05, 1.0) + rng.normal(size=dim) * 5
                   for _ in range(4)])
    for bound in (np.inf, paper_l_max(P), 0.3):
        ours, _ = h0_persistence(P, bound)
        oracle, _ = gudhi_h0(P, bound)
        assert np.sum(np.isinf(ours[:, 1])) == np.sum(np.isinf(oracle[:, 1]))
        np.testing.assert_allclose(finite_deaths(ours), finite_deaths(oracle), rtol=1e-12, atol=1e-12)


def test_h0_deaths_equal_single_linkage_heights_with_clusters_and_duplicates():
    rng = np.random.default_rng(0)
    P = np.vstack([rng.normal(size=(15, 3)) * 0.1 + c for c in ([0, 0, 0], [5, 0, 0], [0, 8, 1])])
    P = np.vstack([P, P[:3]])  # exact duplicates: zero-length merges
    barcode, _ = h0_persistence(P)
    np.testing.assert_allclose(finite_deaths(barcode), np.sort(linkage(P, "single")[:, 2]), atol=1e-12)
    np.testing.assert_allclose(finite_deaths(barcode), finite_deaths(gudhi_h0(P)[0]), rtol=1e-12, atol=1e-12)
    assert np.sum(finite_deaths(barcode) == 0.0) >= 3


@settings(max_examples=25, deadline=None)
@given(**points_case, frac=st.floats(0.0, 1.0))
def test_bounded_filtration_keeps_the_merges_below_the_bound(seed, n, dim, frac):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, dim))
    heights = np.sort(linkage(P, "single")[:, 2])
    bound = frac * heights.max() * 1.01
    barcode, edges = h0_persistence(P, bound)
    kept = heights[heights <= bound]
    # a merge exactly at the bound is a floating point coin toss; avoid asserting on it
    if np.any(np.isclose(heights, bound, rtol=1e-9)):
        return
    np.testing.assert_allclose(finite_deaths(barcode), kept, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(finite_deaths(barcode), finite_deaths(gudhi_h0(P, bound)[0]), rtol=1e-12,
                               atol=1e-12)
    assert np.sum(np.isinf(barcode[:, 1])) == n - len(kept)
    assert len(edges) == len(kept)


@settings(max_examples=25, deadline=None)
@given(**points_case)
def test_replay_with_size_one_clusters_is_the_plain_h0_barcode(seed, n, dim):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, dim))
    barcode, edges = h0_persistence(P)
    bars, _ = _replay(n, edges, 1, np.inf)
    assert bars.shape == (n, 2)
    np.testing.assert_array_equal(bars[:, 0], 0.0)
    np.testing.assert_allclose(finite_deaths(bars), np.sort(linkage(P, "single")[:, 2]), rtol=1e-12)


def test_replay_min_cluster_size_bars_by_hand():
    # points on a line: {0, 1, 2} (gaps 1), then a gap of 10, {12, 12.5, 13}, then a lone point at 40
    x = np.array([0.0, 1.0, 2.0, 12.0, 12.5, 13.0, 40.0])[:, None]
    _, edges = h0_persistence(x)
    bars, _ = _replay(len(x), edges, 3, np.inf)
    # cluster A {0,1,2} is born at 1 (third point joins), B {12, 12.5, 13} at 0.5; they merge at 10:
    # the younger (A, born later) dies at 10; the lone point at 40 never forms a cluster
    assert bars.shape == (2, 2)
    np.testing.assert_allclose(bars[0], [0.5, np.inf])
    np.testing.assert_allclose(bars[1], [1.0, 10.0])


def test_scale_blocks_unit_total_variance_and_context_weight():
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.normal(size=(50, 2)) * [100.0, 3.0], rng.normal(size=(50, 4)) * 0.01])
    z = scale_blocks(x, 2, context_weight=7.0)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.sum(z[:, :2].var(axis=0)), 49.0, rtol=1e-12)
    np.testing.assert_allclose(np.sum(z[:, 2:].var(axis=0)), 1.0, rtol=1e-12)
    # scaling a block's units does not change the result
    x2 = x.copy()
    x2[:, :2] *= 1e3
    x2[:, 2:] *= 1e-2
    np.testing.assert_allclose(scale_blocks(x2, 2, 7.0), z, atol=1e-10)


def test_paper_l_max_formula():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(30, 3)) @ rng.normal(size=(3, 3))
    lam = np.linalg.eigvalsh(np.cov(x.T))
    np.testing.assert_allclose(paper_l_max(x), 0.5 * np.sqrt(30 * lam.max()))


def clustered(rng, n_clusters, per_cluster, n_context=1, n_latent=3, sep=10.0):
    ctx = np.repeat(np.arange(n_clusters, dtype=float), per_cluster)[:, None] * sep
    ctx = np.tile(ctx, (1, n_context)) + 0.1 * rng.normal(size=(len(ctx), n_context))
    lat_centres = rng.normal(size=(n_clusters, n_latent)) * 3
    lat = np.repeat(lat_centres, per_cluster, axis=0) + 0.3 * rng.normal(size=(len(ctx), n_latent))
    labels = np.repeat(np.arange(n_clusters), per_cluster)
    return np.column_stack([ctx, lat]), labels


@pytest.mark.parametrize("n_clusters", [2, 3, 5, 8])
def test_counter_finds_the_planted_number_of_actions_and_their_demos(n_clusters):
    rng = np.random.default_rng(3 + n_clusters)
    x, truth = clustered(rng, n_clusters, 12)
    res = PersistentHomologyCounter().fit(x, n_context=1)
    assert res.n_components == n_clusters
    assert res.labels.shape == (len(x),)
    assert set(res.labels.tolist()) == set(range(n_clusters))
    assert same_partition(res.labels, truth)
    # the immortal bar of the raw barcode and the size-filtered one
    assert np.isinf(res.barcode[0, 1]) and np.isinf(res.clusters[0, 1])
    assert res.to_dict()["n_components"] == n_clusters


def test_labels_match_single_linkage_cut_at_the_filtration_scale():
    rng = np.random.default_rng(20)
    x, _ = clustered(rng, 4, 10)
    res = PersistentHomologyCounter(min_cluster_size=1, bound_by_l_max=False).fit(x, n_context=1)
    assert res.n_components == 4
    z = scale_blocks(x, 1, res.settings["context_weight"])
    cut = fcluster(linkage(z, "single"), t=res.n_components, criterion="maxclust")
    assert same_partition(res.labels, cut)


def test_single_outliers_do_not_become_components():
    rng = np.random.default_rng(4)
    x, _ = clustered(rng, 3, 15)
    # two lone demonstrations far from everything (in context and latent)
    outliers = np.array([[60.0, 30.0, 30.0, 30.0], [-45.0, -30.0, 20.0, -25.0]])
    res = PersistentHomologyCounter(min_cluster_size=3).fit(np.vstack([x, outliers]), n_context=1)
    assert res.n_components == 3
    assert set(res.labels[-2:].tolist()) <= set(range(3))
    # size filter: with min_cluster_size=1 every demonstration is a bar of its own (the plain H0 barcode)
    res1 = PersistentHomologyCounter(min_cluster_size=1, bound_by_l_max=False).fit(np.vstack([x, outliers]), 1)
    assert len(res1.clusters) == len(x) + 2
    np.testing.assert_array_equal(res1.clusters[:, 0], 0.0)
    assert np.all(res.clusters[:, 0] > 0)  # a cluster of >= 3 distinct demos is born at a positive scale


def test_too_few_demos_for_two_clusters_give_one_component():
    # K = 1 when no two clusters of >= min_cluster_size demonstrations can ever merge (docs/homology.md)
    rng = np.random.default_rng(21)
    x = rng.normal(size=(5, 3))
    res = PersistentHomologyCounter(min_cluster_size=3).fit(x, n_context=1)
    assert res.n_components == 1
    np.testing.assert_array_equal(res.labels, 0)


def test_h0_persistence_of_a_zero_stride_column_view():
    # v[:, None] has strides (8, 0); gudhi used to read such an array as N copies of one point (all deaths 0)
    v = np.array([0.0, 1.0, 2.0, 12.0, 12.5, 13.0, 40.0])
    barcode, _ = h0_persistence(v[:, None])
    np.testing.assert_allclose(finite_deaths(barcode), [0.5, 0.5, 1.0, 1.0, 10.0, 27.0])
    np.testing.assert_allclose(finite_deaths(barcode), np.sort(linkage(v[:, None], "single")[:, 2]))


def test_count_is_invariant_to_the_units_of_the_blocks():
    rng = np.random.default_rng(5)
    x, _ = clustered(rng, 4, 10, n_context=2, n_latent=5)
    a = PersistentHomologyCounter().fit(x, n_context=2)
    x2 = x.copy()
    x2[:, :2] = 1e4 * x2[:, :2] + 3.0
    x2[:, 2:] *= 1e-3
    b = PersistentHomologyCounter().fit(x2, n_context=2)
    assert a.n_components == b.n_components == 4
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_allclose(a.threshold, b.threshold, rtol=1e-8)


@pytest.mark.parametrize("bad", [np.zeros((1, 3)), np.full((5, 2), np.nan), np.zeros(5)])
def test_counter_rejects_bad_input(bad):
    with pytest.raises(DrgmmInputError):
        PersistentHomologyCounter().fit(bad, n_context=1)


@pytest.mark.parametrize("kwargs", [dict(min_cluster_size=0), dict(context_weight=0.0)])
def test_counter_rejects_bad_settings(kwargs):
    with pytest.raises(DrgmmInputError):
        PersistentHomologyCounter(**kwargs)


def test_pdist_sanity_of_the_merge_heights():
    # the Rips 1-skeleton uses Euclidean distances: the largest death is at most the largest pairwise distance
    rng = np.random.default_rng(6)
    P = rng.normal(size=(20, 4))
    barcode, _ = h0_persistence(P)
    assert finite_deaths(barcode).max() <= pdist(P).max()
    # and the smallest death is the closest pair
    np.testing.assert_allclose(finite_deaths(barcode).min(), pdist(P).min(), rtol=1e-12)


def _reaching_like(rng, n, n_context=7, n_latent=27):
    """Points shaped like the benchmark's [s; nu]: a uniform goal, a choice, latents affine in the goal plus a
    per-choice offset and noise."""
    goal = rng.uniform(-1, 1, (n, n_context - 1))
    choice = rng.integers(1, 3, n)
    A = rng.normal(size=(n_context - 1, n_latent))
    offset = rng.normal(size=(2, n_latent)) * 3
    nu = goal @ A + offset[choice - 1] + 0.2 * rng.normal(size=(n, n_latent))
    return np.column_stack([goal, choice, nu])


@pytest.mark.parametrize("case", ["clusters", "reaching", "shared", "duplicates"])
def test_counter_equals_the_gudhi_rule(case, monkeypatch):
    # the whole rule (the context-weight scan and balance, the size filter, the cut, the labels) on our merges and
    # on gudhi's
    rng = np.random.default_rng(7)
    if case == "clusters":
        x, n_ctx = clustered(rng, 5, 30, n_context=2, n_latent=6)[0], 2
    elif case == "reaching":
        x, n_ctx = _reaching_like(rng, 400), 7
    elif case == "shared":
        s = rng.uniform(0, 1, (200, 2))
        mode = rng.integers(0, 2, 200)
        x = np.column_stack([s, 3 * (2 * mode - 1) + 0.3 * rng.normal(size=200), s @ rng.normal(size=(2, 3))])
        n_ctx = 2
    else:
        x, _ = clustered(rng, 3, 20)
        x, n_ctx = np.vstack([x, x[:7], x[30:33]]), 1
    res = PersistentHomologyCounter().fit(x, n_ctx)
    monkeypatch.setattr(homology, "_merges", gudhi_merges)
    oracle = PersistentHomologyCounter().fit(x, n_ctx)
    assert res.n_components == oracle.n_components
    assert res.settings["context_weight"] == pytest.approx(oracle.settings["context_weight"], rel=1e-10)
    assert [r[:2] for r in res.settings["scan"]] == [r[:2] for r in oracle.settings["scan"]]  # (w, K) of each
    np.testing.assert_allclose(np.array(res.settings["scan"])[:, 2:], np.array(oracle.settings["scan"])[:, 2:],
                               rtol=1e-10)  # decisiveness and noise floor of each weight
    np.testing.assert_allclose(res.threshold, oracle.threshold, rtol=1e-10)
    assert same_partition(res.labels, oracle.labels)
    np.testing.assert_allclose(finite_deaths(res.barcode), finite_deaths(oracle.barcode), rtol=1e-10, atol=1e-12)
