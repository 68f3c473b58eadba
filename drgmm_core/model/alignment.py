"""Time alignment of demonstrations before the ProMP fit: dynamic time warping (DTW) of every demonstration to
a reference of its context, refined iteratively, with smooth monotone time maps.

The ProMP (paper Sec. II, eq. 1) gives every demonstration the phase z_t = t / (N_t - 1) of its own samples, so a
feature that people teach at different speeds along the way (the scoop of a feeding motion), or a motion whose
still ends are trimmed a little earlier or later, lands at different phases in different demonstrations and the
mean trajectory blurs it. :class:`TimeAlignment` finds for every demonstration j a time map
tau_j: [0, 1] -> [0, 1] (its own phase at each phase of the aligned set), monotone, tau_j(0) = 0 and
tau_j(1) = 1, such that the warped demonstration Y_j(tau_j(z)) matches its reference, and returns the warped
demonstrations on ``n_steps`` phase points for the ProMP fit.

Algorithm (one :meth:`TimeAlignment.fit`)
-----------------------------------------
1. resample every demonstration linearly in phase to ``n_steps`` points (what the ProMP's phase does anyway);
   features: each DoF standardised over the set (weight 1 - ``velocity_share``) and its standardised phase
   velocity (weight ``velocity_share``);
2. the references: demonstrations of other contexts reach other places, so demonstration j is compared with the
   prediction of its features from its context s_j by a ridge regression of the *other* demonstrations
   (leave-one-out, so that it is not aligned to itself) on [1, encoded s]: a continuous context entry enters
   linearly, a label (a context entry that names a kind of scene: a letter, a food; :func:`label_columns`) by
   one indicator per value but the first, so that a demonstration is compared with those of its own label and
   never with a blend of neighbouring labels (docs/derivations.md, section 9); with fewer demonstrations than
   the design's columns + 3, or no contexts, the mean of the others;
3. DTW of every demonstration to its reference, :data:`DTW_CHUNK` at a time (vectorised over demonstrations and
   samples, one loop over the reference's samples): the path j(i) advances the demonstration by 0 .. ``max_step``
   samples per reference sample, each step other than 1 costing ``slope_penalty``, which keeps the path on the
   diagonal where the features do not tell (without it the paths chase the part of the trajectories the
   references cannot predict, and move from round to round);
4. the staircase path -> a smooth monotone map: its phase averaged over ``n_knots`` - 2 windows, end points
   pinned, a small share of the identity added (strictly increasing), a monotone cubic (PCHIP, scipy) through the
   knots;
5. the maps re-centred so that their mean is the identity (the model keeps the demonstrations' average timing);
   the references again from the warped demonstrations; back to 3 until no map moves more than ``tol`` in phase
   or ``max_iter`` rounds.

A large set (more than ``max_reference_demos``) runs the rounds on an evenly spread subset of that many (spread
over the labels), whose regression then gives the reference of every demonstration, each aligned to it once and
re-centred with the others: the references are means over many demonstrations and hardly change with more, while
the rounds' cost grows with the set.

The alignment changes only *when* along the phase each pose comes. A demo set carries no time (the poses are
resampled uniformly in time, :mod:`drgmm_core.robot.teaching`), so the execution duration is the policy's own
(``PolicySettings.duration`` with its timing profile), with or without alignment.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy import linalg
from scipy.interpolate import PchipInterpolator

from ..errors import DrgmmInputError
from .demos import DemoSet
from .promp import phase

#: fewest samples a demonstration needs to be aligned (a velocity and a path that can bend)
MIN_STEPS = 4
#: demonstrations per DTW call (its two arrays, the cells' products and the path costs, are DTW_CHUNK x dtw_steps^2
#: floats each)
DTW_CHUNK = 256


def check_trajectories(trajectories) -> list[np.ndarray]:
    """The demonstrations as float arrays, checked for alignment.

    Parameters
    ----------
    trajectories : sequence of array-like, each of shape (N_t_j, d)

    Returns
    -------
    list of ndarray, each of shape (N_t_j, d)

    Raises
    ------
    DrgmmInputError
        No demonstration, not 2-D, DoFs that differ, fewer than :data:`MIN_STEPS` samples, NaN or infinity.
    """
    trajs = [np.asarray(t, float) for t in trajectories]
    if not trajs:
        raise DrgmmInputError("time alignment needs at least one demonstration")
    d = trajs[0].shape[1] if trajs[0].ndim == 2 else None
    for j, t in enumerate(trajs):
        if t.ndim != 2 or t.shape[1] != d or d == 0:
            raise DrgmmInputError(f"demonstration {j} must be (N_t, {d}) to be aligned, got {t.shape}")
        if len(t) < MIN_STEPS:
            raise DrgmmInputError(f"demonstration {j} has {len(t)} samples; time alignment needs at least "
                                  f"{MIN_STEPS}")
        if not np.all(np.isfinite(t)):
            raise DrgmmInputError(f"demonstration {j} contains NaN or infinite values")
    return trajs


def warp(y: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """A demonstration at the phases ``tau`` of its own phase grid (linear interpolation between samples).

    Parameters
    ----------
    y : ndarray, shape (N_t, d)
        Samples at ``phase(N_t)``.
    tau : ndarray, shape (T,)
        Phases in [0, 1].

    Returns
    -------
    ndarray, shape (T, d)
    """
    return warp_batch([y], np.asarray(tau, float)[None])[0]


def warp_batch(trajectories: list[np.ndarray], tau: np.ndarray) -> np.ndarray:
    """:func:`warp` of every demonstration at its own phases, those of one length at once.

    Parameters
    ----------
    trajectories : list of ndarray, each of shape (N_t_j, d)
        Samples at ``phase(N_t_j)``.
    tau : ndarray, shape (N, T)
        Phases in [0, 1], one row per demonstration (a row broadcast to all, stride 0: computed once).

    Returns
    -------
    ndarray, shape (N, T, d)
    """
    lengths = np.array([len(y) for y in trajectories])
    d = trajectories[0].shape[1]
    shared = tau.strides[0] == 0 and len(tau) > 1  # np.broadcast_to of one row: the same phases for all
    out = np.empty(tau.shape + (d,))
    for n in np.unique(lengths):
        idx = np.flatnonzero(lengths == n)
        every = len(idx) == len(trajectories)
        group = trajectories if every else [trajectories[j] for j in idx]
        x = np.clip(tau[0] if shared else tau if every else tau[idx], 0.0, 1.0) * (n - 1)
        k = np.minimum(x.astype(int), n - 2)
        w = x - k
        if shared:  # the samples laid out (n, demonstrations x d): each phase's two neighbours are two rows
            Y = np.stack(group, axis=1).reshape(n, -1)
            res = Y[k] * (1.0 - w[:, None])
            res += Y[k + 1] * w[:, None]
            res = res.reshape(len(k), len(idx), d).transpose(1, 0, 2)
        else:  # each DoF of all demonstrations as one flat array, indexed by sample + n x demonstration
            Y = np.stack(group)
            k = k + (n * np.arange(len(idx)))[:, None]
            res = np.empty(k.shape + (d,))
            for c in range(d):
                y = np.ascontiguousarray(Y[..., c]).reshape(-1)
                r = y.take(k) * (1.0 - w)
                r += y.take(k + 1) * w
                res[..., c] = r
        if every:
            out[:] = res
        else:
            out[idx] = res
    return out


def dtw_paths(reference: np.ndarray, features: np.ndarray, max_step: int = 2,
              slope_penalty: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """DTW of every demonstration to its reference, all demonstrations at once.

    The path j(i) gives the demonstration's sample matched to reference sample i: j(0) = 0, j(T - 1) = T' - 1,
    j(i) - j(i - 1) in {0, ..., ``max_step``}; it minimises sum_i ||r_i - f_{j(i)}||^2 plus ``slope_penalty``
    for every step other than 1 (dynamic programming row by row: D[i, j] = c[i, j] + min_s (D[i-1, j-s] +
    penalty_s); of equal predecessors the smallest step).

    Parameters
    ----------
    reference : ndarray, shape (T, n) or (N, T, n)
        Reference features: one for all demonstrations, or one each.
    features : ndarray, shape (N, T', n)
        The demonstrations' features; T' <= max_step (T - 1) + 1.
    max_step : int
        Largest advance of the demonstration per reference sample, 1 .. 127 (>= 2 so that paths may bend both
        ways).
    slope_penalty : float
        Cost of a step other than 1 (>= 0), in the units of the squared feature distance.

    Returns
    -------
    paths : int ndarray, shape (N, T)
        j(i) of every demonstration, non-decreasing.
    costs : ndarray, shape (N,)
        The minimal path costs.
    """
    n, t_demo, _ = features.shape
    t_ref = reference.shape[-2]
    if not 1 <= max_step <= 127:
        raise DrgmmInputError(f"max_step must be in 1 .. 127, got {max_step}")
    if t_demo > max_step * (t_ref - 1) + 1:
        raise DrgmmInputError(f"a demonstration of {t_demo} samples cannot be warped onto {t_ref} reference "
                              f"samples with steps of at most {max_step}")
    penalty = np.full(max_step + 1, float(slope_penalty))
    penalty[1] = 0.0
    # the band of cells of row i that lie on some path from the start to the end: no path passes outside it
    # (a cell that cannot reach the end leads only to such cells), so only the band is computed
    rows_i = np.arange(t_ref)
    band_lo = np.maximum(0, t_demo - 1 - max_step * (t_ref - 1 - rows_i))
    band_hi = np.minimum(t_demo - 1, max_step * rows_i) + 1
    # -2 r_i . f_j of every cell by one matrix product (scaling by -2 is exact); the least path costs D are laid
    # out (T, T', N), the demonstrations last, so that a row's band is one contiguous block; each row's cells are
    # completed to c[i, j] = ||r_i - f_j||^2 = (||f_j||^2 + ||r_i||^2) - 2 r_i . f_j on its band as it is reached
    # (cells outside the bands are never read: below, no step reaches them; above, they are set to inf)
    prod = (-2.0 * reference) @ features.transpose(0, 2, 1)  # (N, T, T')
    sq_ref = np.sum(reference**2, axis=-1).reshape(-1, t_ref).T  # (T, 1 or N)
    sq_feat = np.ascontiguousarray(np.sum(features**2, axis=2).T)  # (T', N)
    D = np.empty((t_ref, t_demo, n))
    best = np.empty((t_demo, n))
    D[0, 0] = np.maximum(prod[:, 0, 0] + (sq_ref[0] + sq_feat[0]), 0.0)
    for i in range(1, t_ref):
        lo, hi, hi_prev = band_lo[i], band_hi[i], band_hi[i - 1]
        prev, w = D[i - 1], hi - lo
        prev[hi_prev:hi] = np.inf  # cells not reachable from the start
        # step s reaches sample j from j - s; the steps other than 1 share the penalty, added once to their least D
        # (rounding is monotone: min(a + p, b + p) = min(a, b) + p exactly)
        best[:w] = prev[lo:hi]  # step 0
        for s in range(2, max_step + 1):
            a = max(lo, s)
            if a < hi:
                np.minimum(best[a - lo:w], prev[a - s:hi - s], out=best[a - lo:w])
        if slope_penalty:
            best[:w] += slope_penalty
        a = max(lo, 1)
        if a < hi:
            np.minimum(best[a - lo:w], prev[a - 1:hi - 1], out=best[a - lo:w])
        row = D[i, lo:hi]
        np.add(sq_feat[lo:hi], sq_ref[i], out=row)
        row += prod[:, i, lo:hi].T
        np.maximum(row, 0.0, out=row)
        row += best[:w]
    # back from the end: at each row the predecessor of least D + penalty, the smallest step of equal ones (the
    # same comparisons as the forward pass, so the path is the one of its minimum)
    paths = np.empty((t_ref, n), int)
    paths[-1] = t_demo - 1
    flat, steps = D.reshape(-1), np.arange(max_step + 1)[:, None]
    cols = np.arange(n) - steps * n  # D[i, j - s, k] at flat[(i T' + j) N + cols[s, k]]
    for i in range(t_ref - 1, 0, -1):
        j = paths[i]
        idx = ((i - 1) * t_demo + j) * n + cols  # (max_step + 1, N)
        before = j < steps if j.min() < max_step else None  # steps from before the demonstration's first sample
        if before is not None:
            idx[before] = np.broadcast_to(np.arange(n), idx.shape)[before]  # read D[0, 0] there instead, then inf
        d = flat[idx]
        d += penalty[:, None]
        if before is not None:
            d[before] = np.inf
        paths[i - 1] = j - np.argmin(d, axis=0)
    return paths.T.copy(), D[-1, -1].copy()


def smooth_time_maps(paths: np.ndarray, n_demo_steps: int, n_knots: int = 12, identity_share: float = 0.02
                     ) -> np.ndarray:
    """Staircase DTW paths -> smooth, strictly increasing time maps with fixed end points.

    Parameters
    ----------
    paths : int ndarray, shape (N, T)
        j(i) from :func:`dtw_paths`.
    n_demo_steps : int
        T', the demonstrations' samples (the path's phase is j / (T' - 1)).
    n_knots : int
        Knots of the monotone cubic (>= 3): the path's mean phase over equal windows of the reference phase.
    identity_share : float
        Share of the identity blended in, in [0, 1): the map's slope is at least this.

    Returns
    -------
    tau : ndarray, shape (N, T)
        tau_j at the reference phases ``phase(T)``: tau_j(0) = 0, tau_j(1) = 1, strictly increasing.
    """
    n, t_ref = paths.shape
    z = phase(t_ref)
    raw = paths / (n_demo_steps - 1.0)
    edges = np.linspace(0, t_ref, n_knots - 1).round().astype(int)  # n_knots - 2 windows
    inner = [raw[:, a:b].mean(axis=1) for a, b in zip(edges[:-1], edges[1:])]
    knots_z = np.concatenate([[0.0], [z[a:b].mean() for a, b in zip(edges[:-1], edges[1:])], [1.0]])
    knots_tau = np.column_stack([np.zeros(n), *inner, np.ones(n)])
    knots_tau = (1.0 - identity_share) * knots_tau + identity_share * knots_z
    return PchipInterpolator(knots_z, knots_tau, axis=1)(z)


def interp_rows(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``np.interp(x, xp, f)`` of every row f of ``fp`` at once, by np.interp's own arithmetic (the same values:
    the row's end value outside [xp_0, xp_-1], f_j at x = xp_j, else slope (x - xp_j) + f_j).

    Parameters
    ----------
    x : ndarray, shape (M,)
        Where to interpolate.
    xp : ndarray, shape (T,)
        Increasing sample points (T >= 2).
    fp : ndarray, shape (N, T)
        The rows' values at ``xp``.

    Returns
    -------
    ndarray, shape (N, M)
    """
    t = len(xp)
    j = np.searchsorted(xp, x, side="right") - 1  # xp_j <= x < xp_j+1
    k = np.clip(j, 0, t - 2)
    out = (fp[:, k + 1] - fp[:, k]) / (xp[k + 1] - xp[k]) * (x - xp[k]) + fp[:, k]
    hit = (j >= 0) & (j < t - 1) & (xp[k] == x)
    out[:, hit] = fp[:, k[hit]]
    out[:, j < 0] = fp[:, :1]
    out[:, j >= t - 1] = fp[:, -1:]
    return out


def recentre(tau: np.ndarray) -> np.ndarray:
    """Time maps whose mean is the identity: tau_j o m^-1 with m the mean of the maps (the demonstrations'
    average timing is kept, not that of the first references).

    Parameters
    ----------
    tau : ndarray, shape (N, T)
        Strictly increasing maps at ``phase(T)`` with fixed end points.

    Returns
    -------
    ndarray, shape (N, T)
    """
    z = phase(tau.shape[1])
    m_inv = np.interp(z, tau.mean(axis=0), z)
    return interp_rows(m_inv, z, tau)


def label_columns(contexts: np.ndarray) -> np.ndarray:
    """Which context entries are labels: integer values only, each value shared by at least two demonstrations,
    and at least two values (a letter's index, a food's number; a measured place is never repeated exactly).

    Parameters
    ----------
    contexts : ndarray, shape (N, n_s)
        The demonstrations' contexts.

    Returns
    -------
    bool ndarray, shape (n_s,)
    """
    c = np.asarray(contexts, float).reshape(len(contexts), -1)
    out = np.zeros(c.shape[1], bool)
    for i, col in enumerate(c.T):
        values, counts = np.unique(col, return_counts=True)
        out[i] = bool(np.all(col == np.round(col)) and len(values) >= 2 and counts.min() >= 2)
    return out


def encode_contexts(contexts: np.ndarray, levels: list) -> np.ndarray:
    """Contexts as regression inputs: a continuous entry as it is, a label by one 0/1 indicator per value but its
    first (for a label of two values, an affine copy of the entry: the linear design it replaces).

    Parameters
    ----------
    contexts : ndarray, shape (N, n_s)
        The contexts.
    levels : list of (None or ndarray)
        Per entry, None for a continuous one, else the label's values (sorted, as fitted).

    Returns
    -------
    ndarray, shape (N, q)
        q = the continuous entries + sum over labels of (values - 1).

    Raises
    ------
    DrgmmInputError
        A label value that the fit did not see.
    """
    c = np.asarray(contexts, float).reshape(len(contexts), -1)
    cols = []
    for i, lv in enumerate(levels):
        if lv is None:
            cols.append(c[:, i:i + 1])
            continue
        unseen = ~np.isin(c[:, i], lv)
        if np.any(unseen):
            raise DrgmmInputError(f"context entry {i} is a label of values {lv.tolist()}; got "
                                  f"{c[unseen, i][0]:g}")
        cols.append((c[:, i:i + 1] == lv[None, 1:]).astype(float))
    return np.concatenate(cols, axis=1) if cols else np.zeros((len(c), 0))


def context_design(contexts: np.ndarray, offset: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """[1, standardised context] rows: (N, 1 + n_s).

    Parameters
    ----------
    contexts : (N, n_s) array
        The contexts s.
    offset, scale : (n_s,) array
        What is subtracted from each context coordinate and what it is then divided by.

    Returns
    -------
    (N, 1 + n_s) array
        A column of ones, then the standardised contexts.
    """
    return np.column_stack([np.ones(len(contexts)), (contexts - offset) / scale])


def ridge_references(X: np.ndarray, F: np.ndarray, ridge: float) -> tuple[np.ndarray, np.ndarray]:
    """Context-conditioned references: the ridge regression of the features on the contexts, each demonstration
    predicted without itself (leave-one-out, closed form e_j / (1 - h_jj)).

    Parameters
    ----------
    X : ndarray, shape (N, p)
        :func:`context_design` rows.
    F : ndarray, shape (N, T, n)
        The (aligned) demonstrations' features.
    ridge : float
        lambda of (X^T X + lambda I) B = X^T F.

    Returns
    -------
    references : ndarray, shape (N, T, n)
        The leave-one-out prediction of every demonstration's features from the others and its context.
    B : ndarray, shape (p, T, n)
        The coefficients of all demonstrations (the reference of a new context x is ``x @ B``).
    """
    n, p = X.shape
    cf = linalg.cho_factor(X.T @ X + ridge * np.eye(p))
    B = linalg.cho_solve(cf, X.T @ F.reshape(n, -1))
    h = np.einsum("np,pn->n", X, linalg.cho_solve(cf, X.T))  # leverages h_jj < 1
    flat = F.reshape(n, -1)
    loo = flat - (flat - X @ B) / (1.0 - h)[:, None]
    return loo.reshape(F.shape), B.reshape((p,) + F.shape[1:])


def _standardisation(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation of each column of (N, T, k) values over N and T; a column that hardly varies
    (below 1e-6 of the largest) gets that floor, so that it weighs nothing instead of its rounding noise."""
    std = values.std(axis=(0, 1))
    return values.mean(axis=(0, 1)), np.maximum(std, 1e-6 * std.max() + 1e-300)


class TimeAlignment:
    """DTW time alignment of demonstrations to context-conditioned references (module docstring: the algorithm).

    Parameters
    ----------
    n_steps : int, optional
        Samples of the aligned demonstrations (default: the longest demonstration's).
    max_iter : int
        Rounds of align -> new references (>= 1).
    tol : float
        Stop when no time map moves more than this in phase.
    max_step : int
        Largest advance of a demonstration per reference sample (>= 2): locally at most this much slower than
        the reference.
    slope_penalty : float
        Cost of a DTW step other than 1, in squared standardised feature units (>= 0).
    velocity_share : float
        Weight of the phase velocity features, in [0, 1]; the pose features weigh 1 - ``velocity_share``.
    n_knots : int
        Knots of each smooth time map (>= 3).
    ridge : float
        Ridge factor (times N_d) of the regression of the features on the contexts.
    dtw_steps : int
        Samples of the grid the DTW runs on (>= :data:`MIN_STEPS`; at most ``n_steps``): the time maps are smooth,
        so a coarser grid than the output's loses nothing and costs (dtw_steps)^2 instead of (n_steps)^2.
    labels : "auto" or sequence of int
        The context entries that are labels (module docstring, step 2): ``"auto"`` finds them
        (:func:`label_columns`); a sequence names them (empty: every entry continuous).
    max_reference_demos : int
        Most demonstrations the rounds run on (>= 2); a larger set is aligned once to their references (module
        docstring).

    Attributes
    ----------
    n_steps_, n_dofs_ : int
    time_maps_ : ndarray, shape (N_d, n_steps_)
        tau_j at ``phase(n_steps_)``: the phase of demonstration j matched to each reference phase.
    aligned_ : ndarray, shape (N_d, n_steps_, d)
        Y_j(tau_j(z)).
    reference_ : ndarray, shape (n_steps_, d)
        The mean of the aligned demonstrations.
    costs_ : ndarray, shape (N_d,)
        The DTW path costs of the last round.
    n_iter_ : int
        Rounds run.
    label_columns_ : bool ndarray, shape (n_s,)
        Which context entries were taken as labels.

    Notes
    -----
    The defaults (``velocity_share`` 0.5, ``slope_penalty`` 1) were chosen on the feeding demonstrations; the
    measurements behind them are in docs/core_figures.md. Pose features alone (``velocity_share`` 0) chase the
    places of other scenes; with no penalty the maps can change much from round to round. For exact time-warped
    copies of one motion, pose features and no penalty recover the warps (the phase velocity of a warped copy
    scales with the warp's slope).
    """

    def __init__(self, n_steps: int | None = None, max_iter: int = 10, tol: float = 5e-3, max_step: int = 2,
                 slope_penalty: float = 1.0, velocity_share: float = 0.5, n_knots: int = 12,
                 ridge: float = 1e-2, dtw_steps: int = 100, labels: str | tuple = "auto",
                 max_reference_demos: int = 500) -> None:
        self.n_steps = None if n_steps is None else int(n_steps)
        self.max_iter, self.tol, self.max_step = int(max_iter), float(tol), int(max_step)
        self.slope_penalty, self.velocity_share = float(slope_penalty), float(velocity_share)
        self.n_knots, self.ridge, self.dtw_steps = int(n_knots), float(ridge), int(dtw_steps)
        self.labels = labels if isinstance(labels, str) else tuple(int(i) for i in labels)
        self.max_reference_demos = int(max_reference_demos)
        if self.labels != "auto" and isinstance(self.labels, str):
            raise DrgmmInputError(f"labels must be 'auto' or a sequence of context entries, got {labels!r}")
        if self.max_reference_demos < 2:
            raise DrgmmInputError(f"max_reference_demos must be >= 2, got {max_reference_demos}")
        if min(self.n_steps or MIN_STEPS, self.dtw_steps) < MIN_STEPS:
            raise DrgmmInputError(f"n_steps and dtw_steps must be >= {MIN_STEPS}, got {n_steps}, {dtw_steps}")
        if self.max_iter < 1 or not 2 <= self.max_step <= 127 or self.n_knots < 3:
            raise DrgmmInputError(f"max_iter >= 1, max_step in 2 .. 127 and n_knots >= 3 needed, got "
                                  f"{self.max_iter}, {self.max_step}, {self.n_knots}")
        if not (self.tol >= 0 and self.slope_penalty >= 0 and 0 <= self.velocity_share <= 1 and self.ridge > 0):
            raise DrgmmInputError(f"tol >= 0, slope_penalty >= 0, velocity_share in [0, 1] and ridge > 0 needed, "
                                  f"got {self.tol}, {self.slope_penalty}, {self.velocity_share}, {self.ridge}")

    def get_params(self) -> dict:
        """The settings (what a model file records).

        Returns
        -------
        dict
            The constructor's keyword arguments.
        """
        return {"n_steps": self.n_steps, "max_iter": self.max_iter, "tol": self.tol, "max_step": self.max_step,
                "slope_penalty": self.slope_penalty, "velocity_share": self.velocity_share,
                "n_knots": self.n_knots, "ridge": self.ridge, "dtw_steps": self.dtw_steps,
                "labels": self.labels if isinstance(self.labels, str) else list(self.labels),
                "max_reference_demos": self.max_reference_demos}

    def _features(self, Y: np.ndarray) -> np.ndarray:
        """(N, T, d) -> (N, T, 2 d): standardised poses and standardised phase velocities, weighted."""
        vel = np.gradient(Y, axis=1) * (Y.shape[1] - 1)
        w = self.velocity_share
        return np.concatenate([(1.0 - w) * (Y - self._offset) / self._scale,
                               w * (vel - self._voffset) / self._vscale], axis=2)

    def _maps(self, references: np.ndarray, trajs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Smooth DTW time maps of ``trajs`` to the reference features, on the DTW grid: (N, G), costs (N,); the
        DTW in chunks of :data:`DTW_CHUNK` demonstrations (each path is its own: the chunks bound the memory)."""
        g = len(self._grid)
        features = self._features(warp_batch(trajs, np.broadcast_to(self._grid, (len(trajs), g))))
        taus, costs = [], []
        for a in range(0, len(trajs), DTW_CHUNK):
            ref = references if references.ndim == 2 else references[a:a + DTW_CHUNK]
            paths, c = dtw_paths(ref, features[a:a + DTW_CHUNK], self.max_step, self.slope_penalty)
            taus.append(smooth_time_maps(paths, g, self.n_knots))
            costs.append(c)
        return np.concatenate(taus), np.concatenate(costs)

    def _warp_all(self, trajs: list[np.ndarray], tau: np.ndarray, n_steps: int) -> np.ndarray:
        """Y_j(tau_j(z)) on ``n_steps`` phase points, tau on the DTW grid: (N, n_steps, d)."""
        z = phase(n_steps)
        return warp_batch(trajs, interp_rows(z, self._grid, tau))

    def _prepare(self, trajs: list[np.ndarray], contexts) -> tuple[np.ndarray, np.ndarray]:
        """Scales of the features, the labels and the context design; returns the linearly resampled demos and
        X."""
        n = len(trajs)
        c = np.zeros((n, 0)) if contexts is None else np.asarray(contexts, float).reshape(n, -1)
        if not np.all(np.isfinite(c)):
            raise DrgmmInputError("contexts contain NaN or infinite values")
        if self.labels == "auto":
            self.label_columns_ = label_columns(c)
        else:
            if any(not 0 <= i < c.shape[1] for i in self.labels):
                raise DrgmmInputError(f"labels {list(self.labels)} name context entries the {c.shape[1]} of the "
                                      "contexts do not have")
            self.label_columns_ = np.isin(np.arange(c.shape[1]), self.labels)
        self._n_context = c.shape[1]
        self._levels = [np.unique(c[:, i]) if self.label_columns_[i] else None for i in range(c.shape[1])]
        e = encode_contexts(c, self._levels)
        Y = warp_batch(trajs, np.broadcast_to(self._grid, (n, len(self._grid))))
        self._offset, self._scale = _standardisation(Y)
        self._voffset, self._vscale = _standardisation(np.gradient(Y, axis=1) * (len(self._grid) - 1))
        # fewer demonstrations than the regression needs: the mean of the others is every reference
        self._use_contexts = n >= e.shape[1] + 4
        e = e if self._use_contexts else e[:, :0]
        self._c_offset, self._c_scale = e.mean(axis=0), np.maximum(e.std(axis=0), 1e-9)
        return Y, context_design(e, self._c_offset, self._c_scale)

    def _design(self, contexts, n: int) -> np.ndarray:
        """The fitted context design of ``n`` new contexts."""
        c = np.zeros((n, 0)) if self._n_context == 0 else np.asarray(contexts, float).reshape(n, self._n_context)
        e = encode_contexts(c, self._levels) if self._use_contexts else np.zeros((n, 0))
        return context_design(e, self._c_offset, self._c_scale)

    def _reference_set(self, contexts, n: int) -> np.ndarray:
        """The demonstrations the rounds run on: all, or ``max_reference_demos`` evenly spread over the set ordered
        by label (each label keeps its share)."""
        m = self.max_reference_demos
        if n <= m:
            return np.arange(n)
        c = np.zeros((n, 0)) if contexts is None else np.asarray(contexts, float).reshape(n, -1)
        keys = c[:, self.label_columns_]
        order = np.lexsort(keys.T[::-1]) if keys.shape[1] else np.arange(n)
        return np.sort(order[np.floor(np.arange(m) * (n / m)).astype(int)])

    def fit(self, trajectories, contexts=None) -> "TimeAlignment":
        """Align the demonstrations.

        Parameters
        ----------
        trajectories : sequence of ndarray, each of shape (N_t_j, d)
        contexts : ndarray, shape (N_d, n_s), optional
            Their contexts (the references are conditioned on them); none: the mean of the others.

        Returns
        -------
        TimeAlignment
            self, fitted.
        """
        trajs = check_trajectories(trajectories)
        if contexts is not None and len(np.asarray(contexts)) != len(trajs):
            raise DrgmmInputError(f"{len(np.asarray(contexts))} contexts for {len(trajs)} demonstrations")
        self.n_steps_ = self.n_steps or max(len(t) for t in trajs)
        self.n_dofs_ = trajs[0].shape[1]
        self._grid = phase(min(self.n_steps_, self.dtw_steps))
        aligned, X_all = self._prepare(trajs, contexts)
        ref = self._reference_set(contexts, len(trajs))
        sub, X, aligned = [trajs[j] for j in ref], X_all[ref], aligned[ref]
        tau = np.tile(self._grid, (len(sub), 1))
        self.costs_, self.n_iter_ = np.zeros(len(sub)), 0
        for self.n_iter_ in range(1, self.max_iter + 1) if len(sub) > 1 else ():
            references, _ = ridge_references(X, self._features(aligned), self.ridge * len(sub))
            new, self.costs_ = self._maps(references, sub)
            new = recentre(new)
            aligned = self._warp_all(sub, new, len(self._grid))
            moved, tau = np.abs(new - tau).max(), new
            if moved < self.tol:
                break
        _, self._coef = ridge_references(X, self._features(aligned), self.ridge * len(sub))
        if len(sub) < len(trajs):  # every demonstration to the references of the rounds, once
            tau, self.costs_ = self._maps(np.einsum("np,ptf->ntf", X_all, self._coef), trajs)
            tau = recentre(tau)
        z = phase(self.n_steps_)
        self.time_maps_ = interp_rows(z, self._grid, tau)
        self.aligned_ = self._warp_all(trajs, tau, self.n_steps_)
        self.reference_ = self.aligned_.mean(axis=0)
        return self

    def transform(self, trajectories, contexts=None) -> list[np.ndarray]:
        """New demonstrations aligned to the fitted references of their contexts.

        Parameters
        ----------
        trajectories : sequence of ndarray, each of shape (N_t_j, d_fit)
        contexts : ndarray, shape (N, n_s), optional
            Needed when the fit used contexts; a label's value must be one the fit saw.

        Returns
        -------
        list of ndarray, each of shape (n_steps_, d)
        """
        if not hasattr(self, "time_maps_"):
            raise DrgmmInputError("TimeAlignment.transform before fit")
        trajs = check_trajectories(trajectories)
        if trajs[0].shape[1] != self.n_dofs_:
            raise DrgmmInputError(f"demonstrations of {trajs[0].shape[1]} DoFs for an alignment fitted on "
                                  f"{self.n_dofs_}")
        references = np.einsum("np,ptf->ntf", self._design(contexts, len(trajs)), self._coef)
        tau, _ = self._maps(references, trajs)
        return list(self._warp_all(trajs, tau, self.n_steps_))

    def summary(self) -> dict:
        """What a model file records of the alignment: ``method`` "dtw", the settings, the rounds run and the
        largest shift of a time map from the identity (phase).

        Returns
        -------
        dict
            JSON-ready settings and, once fitted, ``n_iter``, ``max_shift`` and ``label_entries`` (the context
            entries taken as labels).
        """
        out = {"method": "dtw", **self.get_params()}
        if hasattr(self, "time_maps_"):
            shift = np.abs(self.time_maps_ - phase(self.n_steps_)).max()
            out.update({"n_iter": int(self.n_iter_), "max_shift": float(shift),
                        "label_entries": [int(i) for i in np.flatnonzero(self.label_columns_)]})
        return out

    def fit_transform(self, trajectories, contexts=None) -> list[np.ndarray]:
        """:meth:`fit`, then the aligned demonstrations: list of (n_steps_, d) arrays.

        Parameters
        ----------
        trajectories : sequence of (N_t_j, d) arrays
            The demonstrations.
        contexts : (N_d, n_s) array, optional
            Their contexts, as in :meth:`fit`.

        Returns
        -------
        list of (n_steps_, d) arrays
            The aligned demonstrations.
        """
        return list(self.fit(trajectories, contexts).aligned_)


def align_demos(demos: DemoSet, alignment: TimeAlignment | None = None) -> tuple[DemoSet, TimeAlignment]:
    """A demo set with its trajectories time-aligned (contexts, names and labels kept).

    Parameters
    ----------
    demos : DemoSet
    alignment : TimeAlignment, optional
        The settings (default ``TimeAlignment()``); fitted here, on the demonstrations and their contexts.

    Returns
    -------
    aligned : DemoSet
        Every trajectory on ``alignment.n_steps_`` samples.
    alignment : TimeAlignment
        Fitted (``time_maps_``, ``reference_``).
    """
    alignment = TimeAlignment() if alignment is None else alignment
    aligned = alignment.fit_transform(demos.trajectories, demos.contexts)
    return replace(demos, trajectories=aligned), alignment
