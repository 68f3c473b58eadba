"""Figures: the H0 barcode (Fig. 2), regenerated letters (Fig. 3) and the mixing proportions h_k(s) (Fig. 4).

Drawn on :class:`matplotlib.figure.Figure` objects (:func:`new_figure`) and written with :func:`save`: no pyplot,
so drawing changes no global matplotlib state (backend, open figures) and needs no display. matplotlib is imported
by this module only, which the experiments import when they draw.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure

from ..model.demos import DemoSet
from ..model.homology import HomologyResult


def new_figure(**kwargs: Any) -> Figure:
    """A figure not registered with pyplot (``kwargs`` as for :class:`matplotlib.figure.Figure`, e.g. figsize).

    Parameters
    ----------
    **kwargs : Any
        Figure keyword arguments.

    Returns
    -------
    Figure
    """
    return Figure(**kwargs)


def save(fig: Figure, path: Path, dpi: int = 110) -> Path:
    """Lay out ``fig`` (tight layout) and write it to ``path`` (format from the suffix); returns ``path``.

    Parameters
    ----------
    fig : Figure
        The figure.
    path : Path
        The file to write.
    dpi : int
        Resolution.

    Returns
    -------
    Path
    """
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    return Path(path)


def barcode(h: HomologyResult, path: Path, n_bars: int = 30) -> Path:
    """The n_bars longest H0 bars and the size-filtered clusters with the chosen cut.

    Parameters
    ----------
    h : HomologyResult
        The persistence analysis.
    path : Path
        The PNG to write.
    n_bars : int
        Bars drawn.

    Returns
    -------
    Path
    """
    fig = new_figure(figsize=(11, 5))
    ax, ax2 = fig.subplots(1, 2)
    bars = h.barcode[:n_bars]
    finite_max = float(np.max(h.barcode[np.isfinite(h.barcode[:, 1]), 1])) if np.any(
        np.isfinite(h.barcode[:, 1])) else 1.0
    right = 1.1 * finite_max
    for i, (b, d) in enumerate(bars):
        ax.plot([b, d if np.isfinite(d) else right], [i, i], color="tab:blue", lw=2)
        if not np.isfinite(d):
            ax.annotate("", xy=(right, i), xytext=(right * 0.97, i), arrowprops={"arrowstyle": "->"})
    if np.isfinite(h.filtration_scale):
        ax.axvline(h.filtration_scale, color="tab:red", ls="--", label=f"cut: K = {h.n_components}")
        ax.legend(loc="lower right")
    ax.invert_yaxis()
    ax.set_xlabel("filtration value (edge length in scaled [s; ν])")
    ax.set_ylabel("H0 bar (longest first)")
    ax.set_title(f"H0 barcode, {n_bars} longest of {len(h.barcode)} bars")
    cl = h.clusters
    pers = np.where(np.isfinite(cl[:, 1]), cl[:, 1] - cl[:, 0], np.nan)
    order = np.argsort(-np.nan_to_num(pers, nan=np.inf))
    for i, j in enumerate(order[:n_bars]):
        b, d = cl[j]
        kept = (not np.isfinite(d)) or (d - b > h.threshold)
        ax2.plot([b, d if np.isfinite(d) else right], [i, i], color="tab:green" if kept else "0.6", lw=2)
    ax2.invert_yaxis()
    ax2.set_xlabel("filtration value")
    ax2.set_ylabel("cluster (≥ %d demos), most persistent first" % h.settings.get("min_cluster_size", 3))
    ax2.set_title(f"size-filtered bars: {h.n_components} kept (green)")
    return save(fig, path)


def letters(model, demos: DemoSet, names: list[str], path: Path, n_samples: int = 5, seed: int = 0) -> Path:
    """One panel per class: the demos in red, samples conditioned on s = k in dashed black.

    Parameters
    ----------
    model : DrGmmModel
        The fitted model.
    demos : DemoSet
        The demonstrations.
    names : list of str
        Name of each class.
    path : Path
        The PNG to write.
    n_samples : int
        Samples per class.
    seed : int
        Seed of the samples.

    Returns
    -------
    Path
    """
    classes = np.unique(demos.contexts[:, 0])
    ncol = 4 if len(classes) > 6 else 3
    nrow = int(np.ceil(len(classes) / ncol))
    fig = new_figure(figsize=(3 * ncol, 3 * nrow))
    axes = fig.subplots(nrow, ncol, squeeze=False)
    for ax, s, name in zip(axes.ravel(), classes, names):
        for i in np.flatnonzero(demos.contexts[:, 0] == s):
            ax.plot(*demos.trajectories[i].T, color="tab:red", alpha=0.35, lw=1)
        samples = model.sample(np.array([s]), n_samples, seed=seed, n_steps=200)
        for smp in samples:
            ax.plot(*smp.trajectory.T, "k--", lw=1)
        ax.set_title(f"s = {s:g} ({name})" + ("" if samples else ": no action"))
        ax.set_aspect("equal", adjustable="datalim")
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(classes):]:
        ax.axis("off")
    fig.suptitle("Dataset (red) and samples conditioned on s (dashed black)")
    return save(fig, path)


def mixing(grid: np.ndarray, responsibilities: np.ndarray, in_support: np.ndarray, path: Path) -> Path:
    """h_k(s) over a grid of s, zero where component k does not support s (the paper's zero regions).

    Parameters
    ----------
    grid : ndarray, shape (G,)
        The contexts s.
    responsibilities : ndarray, shape (G, K)
        h_k(s) at each s.
    in_support : bool ndarray, shape (G, K)
        Whether component k supports s.
    path : Path
        The PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    fig = new_figure(figsize=(10, 3.8))
    ax = fig.subplots()
    shown = np.where(in_support, responsibilities, 0.0)
    cmap = colormaps["tab20"]
    for k in range(responsibilities.shape[1]):
        ax.plot(grid, shown[:, k], color=cmap(k % 20), lw=1.5, label=f"k = {k}")
    none = ~in_support.any(axis=1)
    ax.fill_between(grid, 0, 1.05, where=none, color="0.9", step="mid", label="no action")
    ax.set_xlabel("context s (letter index)")
    ax.set_ylabel("mixing proportion h_k(s)")
    ax.set_ylim(0, 1.05)
    ax.set_xlim(grid[0], grid[-1])
    ax.set_title("Mixing proportions of the conditioned GMM (zero outside each component's support)")
    ax.legend(ncol=7, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    return save(fig, path)
