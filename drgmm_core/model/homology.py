"""Number of GMM components by 0-dimensional persistent homology (paper Sec. III-A, Algorithm 2 step 4).

The rule (documented with its measurements in docs/homology.md):

1. Scale x = [s; nu] block-wise: each block is centred and divided by the square root of its total variance
   (trace of its covariance), so that neither the units of the context nor the dimension of the latent space
   decide the distances; then the context block is multiplied by a weight w (step 5 chooses it).
2. Read the H0 barcode of the Vietoris-Rips filtration of the scaled points, its 1-skeleton bounded by the
   paper's L_max = 1/2 sqrt(N_d max_i lambda_i) (lambda_i the eigenvalues of the covariance of the scaled x).
   Every H0 bar is born at 0 and dies at a single-linkage merge height, i.e. at an edge of the Euclidean minimum
   spanning tree, so the barcode is computed from that tree (scipy's single linkage, O(N_d^2) time and no
   simplex tree); the bound keeps the merges of height <= L_max. gudhi's Rips persistence gives the same deaths
   (tests/model/test_homology.py checks them to 1e-12); the weights of the scan (step 5) share the latent block's
   pairwise distances.
3. Size-filtered persistence: replay the H0 merges (the tree's edges by height) with a union-find. A cluster is
   *born* when it first holds ``min_cluster_size`` demonstrations and *dies* when it merges with an older
   cluster that is also that large (elder rule). Single outlier demonstrations never form a cluster, however
   late they merge.
4. K = 1 + the number of finite size-filtered bars above the largest *ratio* between consecutive sorted
   persistences, every persistence raised to the noise floor (the median H0 death: the typical distance between
   neighbouring demonstrations) and the floor appended as the last value, so that the cut below the shortest
   bar is a candidate too. K = 1 only without finite bars (no two clusters of ``min_cluster_size`` ever merge).
5. Context weight (``context_weight="auto"``, default): steps 1-4 run for w in (1, 3, 10, 30) and the most
   decisive count (the largest ratio of step 4) gives a first partition; then w is set to the ratio of the
   within-cluster spreads of the latent and the context blocks of that partition (each block at unit total
   variance; clipped to [1, 30]), so that a gap of one within-cluster spread counts the same in either block, and
   steps 1-4 run again, until the weight settles. A context that is constant within every cluster (the letters)
   takes the largest weight; a context that spreads as much as the motion within each action (the peg) takes w
   near 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.cluster.hierarchy import linkage
from scipy.spatial.distance import pdist

from ..errors import DrgmmInputError


@dataclass
class HomologyResult:
    """Result of the persistence analysis.

    Attributes
    ----------
    barcode : (N_d, 2) array
        H0 bars (birth, death) of the scaled x, longest first; the immortal bar has death inf.
    clusters : (n, 2) array
        Size-filtered bars (birth, death), longest first, death inf for the oldest cluster.
    n_components : int
        K.
    threshold : float
        A persistence value inside the chosen gap (bars above it count).
    labels : (N_d,) int array
        Cluster of every demonstration at the chosen filtration scale, 0..K-1.
    settings : dict
        The rule's settings; ``scan`` holds (w, K, decisiveness, noise floor) of every context weight
        analysed, in order: the scan's, then the balancing steps' (``context_weight`` is the one kept).
    filtration_scale : float
        The filtration value at which ``labels`` are cut.
    l_max : float
        The bound of the filtration (the paper's L_max, or inf).
    """

    barcode: np.ndarray
    clusters: np.ndarray
    n_components: int
    threshold: float
    filtration_scale: float
    labels: np.ndarray
    l_max: float
    settings: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The JSON-ready summary a model file records (the rule, K, threshold, scales and settings).

        Returns
        -------
        dict
        """
        return {
            "rule": "size-filtered H0 persistence, largest gap",
            "n_components": int(self.n_components),
            "threshold": float(self.threshold),
            "filtration_scale": float(self.filtration_scale),
            "l_max": float(self.l_max),
            **self.settings,
        }


def scale_blocks(x: np.ndarray, n_context: int, context_weight: float = 10.0) -> np.ndarray:
    """Centre x (N, n_s + M) and scale its context and latent blocks to unit total variance, then weight the
    context block by ``context_weight``.

    Parameters
    ----------
    x : (N, n_s + M) array
        Contexts then latents of each demonstration.
    n_context : int
        Number of context columns n_s.
    context_weight : float
        Weight of the context block after scaling.

    Returns
    -------
    (N, n_s + M) array
        The scaled points.
    """
    x = np.asarray(x, float)
    out = x - x.mean(axis=0)
    for sl, w in ((slice(0, n_context), context_weight), (slice(n_context, None), 1.0)):
        block = out[:, sl]
        if block.shape[1] == 0:
            continue
        total = float(np.sum(block.var(axis=0)))
        out[:, sl] = w * block / np.sqrt(total) if total > 0 else 0.0
    return out


def paper_l_max(x: np.ndarray) -> float:
    """The paper's L_max = 1/2 sqrt(N_d max_i lambda_i) of the points x (N, D).

    Parameters
    ----------
    x : (N, D) array
        The points.

    Returns
    -------
    float
    """
    lam = np.linalg.eigvalsh(np.atleast_2d(np.cov(np.asarray(x, float).T)))
    return 0.5 * float(np.sqrt(len(x) * max(lam.max(), 0.0)))


def _merges(sq_dist: np.ndarray, n_points: int, max_edge_length: float = np.inf) -> np.ndarray:
    """The H0 merges of N points from their condensed squared distances, by single linkage (a minimum spanning
    tree: Prim's algorithm in scipy, O(N^2) time, O(N) extra memory).

    Parameters
    ----------
    sq_dist : ndarray, shape (N (N - 1) / 2,)
        Condensed squared Euclidean distances (``pdist(points, "sqeuclidean")``); squaring does not change the
        tree, the heights are their square roots.
    n_points : int
        N.
    max_edge_length : float
        Merges above it are left out (the bounded filtration's 1-skeleton).

    Returns
    -------
    ndarray, shape (n_finite, 3)
        (i, j, height) by increasing height: i and j are points of the two clusters that merge at that height.
    """
    if n_points < 2:
        return np.zeros((0, 3))
    Z = linkage(sq_dist, "single")
    a, b = Z[:, 0].astype(np.intp), Z[:, 1].astype(np.intp)
    rep = np.arange(2 * n_points - 1)  # a point of every cluster of the tree: cluster n + k is merge k
    for k in range(n_points - 1):
        rep[n_points + k] = rep[a[k]]
    height = np.sqrt(Z[:, 2])
    keep = height <= max_edge_length  # heights are non-decreasing: a prefix
    return np.column_stack([rep[a[keep]], rep[b[keep]], height[keep]]).astype(float)


def _barcode(n_points: int, edges: np.ndarray) -> np.ndarray:
    """The H0 barcode (N, 2) of the merges ``edges`` (n_finite, 3): every bar born at 0, the deaths longest
    first, the N - n_finite surviving components immortal (death inf)."""
    deaths = np.concatenate([edges[:, 2], np.full(n_points - len(edges), np.inf)])
    return np.column_stack([np.zeros(n_points), np.sort(deaths)[::-1]])


def h0_persistence(points: np.ndarray, max_edge_length: float = np.inf
                   ) -> tuple[np.ndarray, np.ndarray]:
    """H0 persistence of the Rips filtration of points, from their Euclidean minimum spanning tree.

    Parameters
    ----------
    points : ndarray, shape (N, D)
    max_edge_length : float
        Bound of the Rips 1-skeleton (inf: unbounded).

    Returns
    -------
    barcode : ndarray, shape (N, 2)
        (birth, death), birth 0, deaths longest first; the components that survive the bound die at inf.
    edges : ndarray, shape (n_finite, 3)
        The finite deaths as merges (i, j, height) by increasing height, i and j points of the two merged
        clusters (the merges of single linkage).
    """
    p = np.asarray(points, dtype=float)
    p = p.reshape(len(p), -1)
    edges = _merges(pdist(p, "sqeuclidean"), len(p), float(max_edge_length))
    return _barcode(len(p), edges), edges


def _find(parent: list[int], i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


def _replay(n_points: int, edges: np.ndarray, min_cluster_size: int, end: float,
            threshold: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Replay the H0 merges with a union-find and the elder rule on clusters of >= min_cluster_size points.

    Returns the size-filtered bars (n, 2), longest first (the oldest cluster never dies; other survivors of a
    bounded filtration die at ``end``), and, when ``threshold`` is given, labels (N,): every point belongs to the
    first cluster of persistence > threshold that it is part of when that cluster dies (the oldest cluster takes
    the rest), numbered 0..K-1 by decreasing persistence.
    """
    parent = list(range(n_points))
    members = [[i] for i in range(n_points)]
    born: list[float | None] = [0.0 if min_cluster_size <= 1 else None] * n_points
    bars: list[tuple[float, float]] = []
    final = np.full(n_points, -1)
    chosen: list[tuple[float, list[int]]] = []  # (persistence, points) of every cluster kept

    def close(root: int, birth: float, death: float) -> None:
        bars.append((birth, death))
        if threshold is not None and death - birth > threshold:
            pts = [p for p in members[root] if final[p] < 0]
            final[pts] = len(chosen)
            chosen.append((death - birth, pts))

    for i, j, length in edges:
        a, b = _find(parent, int(i)), _find(parent, int(j))
        if a == b:
            continue
        ba, bb = born[a], born[b]
        if ba is not None and bb is not None:
            young, old = (a, b) if ba > bb else (b, a)
            close(young, born[young], float(length))
            new_birth = born[old]
        elif ba is not None or bb is not None:
            new_birth = ba if ba is not None else bb
        else:
            new_birth = float(length) if len(members[a]) + len(members[b]) >= min_cluster_size else None
        if len(members[a]) < len(members[b]):
            a, b = b, a
        parent[b] = a
        members[a].extend(members[b])
        members[b] = []
        born[a] = new_birth
    roots = sorted({_find(parent, i) for i in range(n_points)},
                   key=lambda r: (born[r] is None, born[r] if born[r] is not None else 0.0))
    for n, r in enumerate(roots):
        if born[r] is not None:
            close(r, born[r], np.inf if n == 0 else max(end, born[r]))
    out = np.array(bars, float).reshape(-1, 2)
    out = out[np.argsort(-(out[:, 1] - out[:, 0]), kind="stable")]
    if threshold is None:
        return out, final
    # number the kept clusters by decreasing persistence; the leftovers (never in a kept cluster) join the
    # oldest cluster, which is kept by construction
    order = np.argsort([-p for p, _ in chosen], kind="stable")
    relabel = np.empty(len(chosen), int)
    relabel[order] = np.arange(len(chosen))
    labels = np.where(final >= 0, relabel[np.maximum(final, 0)], 0)
    return out, labels


CONTEXT_WEIGHTS = (1.0, 3.0, 10.0, 30.0)
MAX_BALANCE_STEPS = 5  # re-weightings of step 5 (docs/homology.md: how many the study sets needed)


def noise_floor(edges: np.ndarray) -> float:
    """The persistence below which a cluster is noise: the median H0 death of the merges ``edges`` (n, 3), i.e.
    the typical distance between neighbouring demonstrations (0 without merges).

    Parameters
    ----------
    edges : (n, 3) array
        The merges (i, j, death) of the H0 filtration.

    Returns
    -------
    float
    """
    return float(np.median(edges[:, 2])) if len(edges) else 0.0


def _choose(pers: np.ndarray, floor: float) -> tuple[int, float, float]:
    """K, threshold and decisiveness from the finite persistences sorted in decreasing order.

    Every persistence is raised to the noise ``floor`` and the floor is appended (the cut below the shortest bar, when
    every finite bar is a real cluster). K = 1 + the number of bars above the largest ratio of consecutive values,
    decisiveness = the log of that ratio (0 when no bar stands above the floor: K = 2 then, the least decisive
    count; K = 1 only without finite bars, as before). A ratio, not a difference: the persistence of a cluster is a
    multiple of the noise, and clusters at uneven distances (two pairs of actions) must not make the longest bar the
    only one kept.
    """
    if len(pers) == 0:
        return 1, float("inf"), 0.0
    floor = max(floor, 1e-12 * float(pers[0]))  # most merges at 0 (duplicates): every positive bar stands out
    q = np.maximum(np.append(pers, floor), floor)
    gaps = np.log(q[:-1]) - np.log(q[1:])
    i = int(np.argmax(gaps))
    return i + 2, float(np.sqrt(q[i] * q[i + 1])), float(gaps[i])


def balance_weight(x: np.ndarray, n_context: int, labels: np.ndarray,
                   bounds: tuple[float, float] = (min(CONTEXT_WEIGHTS), max(CONTEXT_WEIGHTS))) -> float:
    """The context weight at which both blocks have the same within-cluster spread.

    Parameters
    ----------
    x : ndarray, shape (N, n_s + M)
        The joint points [s; nu].
    n_context : int
        n_s.
    labels : int ndarray, shape (N,)
        A partition of the points (cluster 0..K-1).
    bounds : (float, float)
        The weight is clipped to them (a context constant within every cluster has zero spread).

    Returns
    -------
    float
        sigma_nu / sigma_s, the root mean squared distances of the points to their cluster's mean in the latent
        and the context block of ``scale_blocks(x, n_context, 1)``, clipped to ``bounds``.
    """
    z = scale_blocks(x, n_context, 1.0)
    labels = np.asarray(labels, np.intp)
    counts = np.bincount(labels)
    means = np.zeros((len(counts), z.shape[1]))
    np.add.at(means, labels, z)
    r = z - means[labels] / np.maximum(counts[labels], 1)[:, None]
    ss_ctx, ss_lat = float(np.sum(r[:, :n_context] ** 2)), float(np.sum(r[:, n_context:] ** 2))
    w = np.sqrt(ss_lat / ss_ctx) if ss_ctx > 0 else np.inf
    return float(np.clip(w, *bounds))


class PersistentHomologyCounter:
    """Choose K by size-filtered 0-dimensional persistence of x = [s; nu] (see the module docstring).

    Parameters
    ----------
    min_cluster_size : int
        Demonstrations a cluster needs before it counts (default 3).
    context_weight : float or "auto"
        Weight of the unit-variance context block against the unit-variance latent block, or ``"auto"``
        (default): scan ``CONTEXT_WEIGHTS``, keep the most decisive count (largest ratio gap) as a first partition,
        then re-weight the blocks to equal within-cluster spreads (:func:`balance_weight`) and count again until
        the weight settles (at most ``MAX_BALANCE_STEPS`` times).
    bound_by_l_max : bool
        Bound the Rips 1-skeleton by the paper's L_max (default True).
    balance : bool
        With ``context_weight="auto"``: re-weight the scan's first partition to equal within-cluster spreads
        (default True; False keeps the scan's most decisive weight, for the study of docs/homology.md).

    Notes
    -----
    ``fit(x, n_context)`` takes x = [s; nu] of shape (N_d, n_s + M_f) and returns a :class:`HomologyResult`
    (K, the per-point cluster labels (N_d,), the barcode and the settings chosen); the counter itself learns no
    attributes.
    """

    def __init__(self, min_cluster_size: int = 3, context_weight: float | str = "auto",
                 bound_by_l_max: bool = True, balance: bool = True) -> None:
        if int(min_cluster_size) < 1:
            raise DrgmmInputError("min_cluster_size must be >= 1")
        if not (context_weight == "auto" or (isinstance(context_weight, (int, float)) and context_weight > 0)):
            raise DrgmmInputError(f"context_weight must be 'auto' or > 0, got {context_weight!r}")
        self.min_cluster_size = int(min_cluster_size)
        self.context_weight = context_weight if context_weight == "auto" else float(context_weight)
        self.bound_by_l_max = bool(bound_by_l_max)
        self.balance = bool(balance)

    def bound(self, z: np.ndarray) -> float:
        """The bound of the filtration of the scaled points z (N, D): L_max, or inf with ``bound_by_l_max=False``.

        Parameters
        ----------
        z : (N, D) array
            The scaled points.

        Returns
        -------
        float
        """
        return paper_l_max(z) if self.bound_by_l_max else np.inf

    def _analyse(self, z: np.ndarray, weight: float, m: int, edges: np.ndarray) -> dict:
        """Steps 3-4 on the points z (N, D) scaled with the context weight ``weight``, from their H0 merges
        ``edges`` (n_finite, 3) (:func:`_merges`, bounded by :meth:`bound`): the size-filtered bars, K, the labels."""
        l_max = paper_l_max(z)
        bars, _ = _replay(len(z), edges, m, l_max)
        finite = bars[np.isfinite(bars[:, 1])]
        floor = noise_floor(edges)
        k, threshold, score = _choose(np.sort(finite[:, 1] - finite[:, 0])[::-1], floor)
        labels = np.zeros(len(z), int) if k == 1 else _replay(len(z), edges, m, l_max, threshold)[1]
        return {"weight": float(weight), "l_max": l_max, "barcode": _barcode(len(z), edges), "bars": bars,
                "finite": finite, "floor": floor, "k": k, "threshold": threshold, "score": score,
                "labels": labels}

    def _scan(self, x: np.ndarray, n_context: int, weights: tuple[float, ...], m: int) -> list[dict]:
        """:meth:`_analyse` for every context weight, sharing the work: the latent block (the same at every
        weight) has its squared distances computed once; each weight adds those of its context block in one
        reused buffer (two condensed matrices, O(N^2) memory, whatever the number of weights)."""
        if len(weights) == 1:
            z = scale_blocks(x, n_context, weights[0])
            return [self._analyse(z, weights[0], m, _merges(pdist(z, "sqeuclidean"), len(z), self.bound(z)))]
        latent = None
        buf = None
        scans = []
        for w in weights:
            z = scale_blocks(x, n_context, w)
            if latent is None:
                latent = pdist(z[:, n_context:], "sqeuclidean")
                buf = np.empty_like(latent)
            pdist(z[:, :n_context], "sqeuclidean", out=buf)
            buf += latent
            scans.append(self._analyse(z, w, m, _merges(buf, len(z), self.bound(z))))
        return scans

    def _balance(self, x: np.ndarray, n_context: int, scans: list[dict], start: dict, m: int) -> list[dict]:
        """Step 5's re-weighting from the partition ``start``: the analyses at the balanced weights, in order, until
        the weight of the current partition is its own (within 1 %), a weight repeats, or ``MAX_BALANCE_STEPS``. A
        weight the scan analysed already is taken from ``scans``."""
        path = [start]
        for _ in range(MAX_BALANCE_STEPS):
            w = balance_weight(x, n_context, path[-1]["labels"])
            known = [r for r in path + scans if abs(np.log(w / r["weight"])) < 0.01]
            if known and any(known[0] is r for r in path):
                break  # a fixed point (the current weight) or a cycle
            path.append(known[0] if known else self._scan(x, n_context, (w,), m)[0])
        return path[1:]

    def fit(self, x: np.ndarray, n_context: int) -> HomologyResult:
        """Count the components of x.

        Parameters
        ----------
        x : ndarray, shape (N_d, D)
            The joint points [s; nu], context first.
        n_context : int
            n_s, the size of the context block.

        Returns
        -------
        HomologyResult
        """
        x = np.asarray(x, float)
        if x.ndim != 2 or len(x) < 2 or not np.all(np.isfinite(x)):
            raise DrgmmInputError("persistent homology needs at least 2 finite points (N, D)")
        m = min(self.min_cluster_size, len(x))
        one_block = n_context == 0 or n_context == x.shape[1]
        auto = self.context_weight == "auto" and not one_block
        weights = CONTEXT_WEIGHTS if auto else (1.0 if one_block else self.context_weight,)
        scans = self._scan(x, n_context, weights, m)
        best = max(scans, key=lambda r: r["score"])  # first (smallest weight) wins ties
        balanced = self._balance(x, n_context, scans, best, m) if auto and self.balance else []
        final = balanced[-1] if balanced else best
        finite, threshold = final["finite"], final["threshold"]
        kept = finite[(finite[:, 1] - finite[:, 0]) > threshold]
        scale = float(kept[:, 1].min()) if len(kept) else float("inf")
        return HomologyResult(
            barcode=final["barcode"], clusters=final["bars"], n_components=final["k"], threshold=threshold,
            filtration_scale=scale, labels=final["labels"], l_max=final["l_max"],
            settings={"min_cluster_size": m, "context_weight": final["weight"],
                      "context_weight_rule": str(self.context_weight),
                      "scan": [[r["weight"], int(r["k"]), r["score"], r["floor"]] for r in scans + balanced],
                      "scaling": "blocks to unit total variance, context block weighted"})
