"""The peg experiment's figures of merit: updates to 90 %, starved components, the out-of-subspace variance, and the
per-method and DR-study statistics of results.json."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..confidence import ci95
from .settings import METHODS, STARVED


def updates_to_90(ours: np.ndarray, curve: np.ndarray) -> int | None:
    """First update index u with curve[u] >= r0 + 0.9 (rF - r0), r0 / rF the first / last value of ``ours``
    (trial-mean curves); None if never reached or if ours did not improve.

    Parameters
    ----------
    ours : (n_updates + 1,) array
        Trial-mean curve of ours.
    curve : (n_updates + 1,) array
        Trial-mean curve of a method.

    Returns
    -------
    int or None
    """
    r0, rf = float(ours[0]), float(ours[-1])
    if not rf > r0:
        return None
    tau = r0 + 0.9 * (rf - r0)
    hit = np.flatnonzero(np.asarray(curve) >= tau)
    return int(hit[0]) if len(hit) else None


def method_statistics(curves: dict[str, np.ndarray], results: dict[str, dict[int, dict]]
                      ) -> dict[str, dict[str, Any]]:
    """results.json's ``methods``: per method the final mean and CI, updates_to_90, the trial-mean curve (from the
    per-trial curves, method -> (n_trials, n_updates + 1)) and ``starved_components`` (from the trial results).

    Parameters
    ----------
    curves : dict of str to array
        Per-trial curves.
    results : dict
        Per-trial results.

    Returns
    -------
    dict
    """
    mean_curves = {m: curves[m].mean(axis=0) for m in METHODS}
    return {m: {"final_mean": float(mean_curves[m][-1]),
                "final_ci": float(ci95(curves[m][:, -1])),
                "updates_to_90": updates_to_90(mean_curves["rwr_gmm_dr"], mean_curves[m]),
                "curve": [float(v) for v in mean_curves[m]],
                "starved_components": starved_components(results[m])} for m in METHODS}


def starved_components(trials: dict[int, dict]) -> dict[str, Any] | None:
    """Components whose final mixing weight is below :data:`STARVED`: ``per_trial`` counts, their ``total`` and
    ``mean``, and ``n_components`` (K of each trial's model); None for a method without a mixture (C-REPS).

    Parameters
    ----------
    trials : dict of int to dict
        One method's trial results.

    Returns
    -------
    dict or None
    """
    if any("final_weights" not in r for r in trials.values()):
        return None
    w = [np.asarray(trials[tr]["final_weights"]) for tr in sorted(trials)]
    per = [int(np.sum(x < STARVED)) for x in w]
    return {"per_trial": per, "total": int(sum(per)), "mean": float(np.mean(per)), "n_components": len(w[0])}


def outside_span(W: np.ndarray, omega: np.ndarray) -> float:
    """Fraction of the centred variance of the weights outside the span of omega (what a DR subspace loses).

    Parameters
    ----------
    W : ndarray, shape (N, P)
        Weight vectors.
    omega : ndarray, shape (P, M)
        The subspace's basis (any full-rank columns).

    Returns
    -------
    float
    """
    Wc = W - W.mean(axis=0)
    Q, _ = np.linalg.qr(omega)
    return float(np.sum((Wc - Wc @ Q @ Q.T) ** 2) / np.sum(Wc ** 2))


def own_updates_to_90(curve: np.ndarray, tail: int = 5) -> int | None:
    """First u with curve[u] >= c0 + 0.9 (cF - c0), c0 = curve[0], cF = the mean of the last ``tail`` points (one
    trial's own gain); None when the curve did not improve.

    Parameters
    ----------
    curve : (n_updates + 1,) array
        One trial's curve.
    tail : int
        Points averaged for the final value.

    Returns
    -------
    int or None
    """
    c = np.asarray(curve, float)
    c0, cf = c[0], c[-min(tail, len(c) - 1):].mean()
    if not cf > c0:
        return None
    return int(np.flatnonzero(c >= c0 + 0.9 * (cf - c0))[0])


def _mean_ci(v: list | np.ndarray) -> dict[str, Any]:
    v = np.asarray([x for x in v if x is not None], float)
    return {"mean": float(v.mean()) if len(v) else None,
            "ci": float(ci95(v)) if len(v) >= 2 else None, "n": int(len(v))}


def study_statistics(curves: dict[str, np.ndarray], results: dict[str, dict[int, dict]]) -> dict[str, Any]:
    """One level of the DR study: per arm the initial and final reward, the per-trial updates to 90 % of its own
    gain and the mean reward over updates 1..n (mean, 95 % CI, n), and starved components; per DR arm the paired
    (by trial) differences to no DR and a verdict on "DR learns faster" (fewer updates to 90 %, CI excluding 0).

    Parameters
    ----------
    curves : dict of str to array
        Per-trial curves of each arm.
    results : dict
        Per-trial results of each arm.

    Returns
    -------
    dict
    """
    arms = {}
    u90 = {a: [own_updates_to_90(c) for c in curves[a]] for a in curves}
    for a, c in curves.items():
        arms[a] = {"initial": _mean_ci(c[:, 0]), "final": _mean_ci(c[:, -1]), "updates_to_90": _mean_ci(u90[a]),
                   "mean_over_updates": _mean_ci(c[:, 1:].mean(axis=1)),
                   "starved_components": starved_components(results[a])["total"]}
    ref = "rwr_gmm"
    paired = {}
    for a in (x for x in curves if x != ref):
        du = [x - y for x, y in zip(u90[a], u90[ref]) if x is not None and y is not None]
        d_u, d_all = _mean_ci(du), _mean_ci((curves[a][:, 1:] - curves[ref][:, 1:]).mean(axis=1))
        d_fin = _mean_ci(curves[a][:, -1] - curves[ref][:, -1])
        paired[a] = {"updates_to_90": d_u, "mean_over_updates": d_all, "final": d_fin,
                     "faster": _verdict(d_u, negative_is_better=True), "higher": _verdict(d_all),
                     "better_final": _verdict(d_fin)}
    return {"arms": arms, "paired_vs_no_dr": paired}


def _verdict(d: dict[str, Any], negative_is_better: bool = False) -> str:
    """"yes" / "no" when the paired mean's 95 % CI excludes 0 on the better / worse side, else "tie"."""
    if d["mean"] is None or d["ci"] is None:
        return "tie"
    m = -d["mean"] if negative_is_better else d["mean"]
    return "yes" if m - d["ci"] > 0 else "no" if m + d["ci"] < 0 else "tie"

