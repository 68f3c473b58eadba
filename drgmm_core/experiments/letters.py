"""The letters pipeline (paper Sec. V-A): fit A-L, count components, regenerate letters, map h_k(s).

Run by ``drgmm experiment letters`` (``run_letters``). Falls back to a generated shape set when the real data are
absent (:func:`drgmm_core.experiments.datasets.default_letters_dir`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from .datasets import LETTERS, default_letters_dir, load_letters, make_shapes
from ..model.demos import DemoSet
from ..model.drgmm import DrGmmModel


def letter_rmse(model: DrGmmModel, demos: DemoSet) -> tuple[np.ndarray, list[int | None]]:
    """Per class k: RMSE of the conditioned mean (s = k) against the class's mean demo, relative to the
    bounding-box diagonal of that mean demo; and the component selected for each class.

    Parameters
    ----------
    model : DrGmmModel
        The fitted model.
    demos : DemoSet
        The letters.

    Returns
    -------
    rmse : (n_classes,) array
    components : list of int or None
    """
    classes = np.unique(demos.contexts[:, 0])
    rmse, comps = [], []
    for s in classes:
        idx = np.flatnonzero(demos.contexts[:, 0] == s)
        n = min(len(demos.trajectories[i]) for i in idx)
        ref = np.mean([_resample(demos.trajectories[i], n) for i in idx], axis=0)
        r = model.condition(np.array([s]))
        comps.append(r.component)
        if not r.in_support:
            rmse.append(float("inf"))
            continue
        y = model.trajectory(r.latent_mean, n)
        diag = float(np.linalg.norm(ref.max(axis=0) - ref.min(axis=0)))
        rmse.append(float(np.sqrt(np.mean(np.sum((y - ref) ** 2, axis=1))) / diag))
    return np.array(rmse), comps


def _resample(y: np.ndarray, n: int) -> np.ndarray:
    if len(y) == n:
        return y
    u, v = np.linspace(0, 1, len(y)), np.linspace(0, 1, n)
    return np.stack([np.interp(v, u, y[:, i]) for i in range(y.shape[1])], axis=1)


def run_letters(out_dir: Path, data_dir: str | Path | None = None, quick: bool = False, seed: int = 0
                ) -> dict[str, Any]:
    """The letters experiment: fit A-L, count components, regenerate each letter, map h_k(s).

    Parameters
    ----------
    out_dir : Path
        Where ``results.json``, ``summary.md``, the model and the figures (Figs. 2-4) are written.
    data_dir : str or Path, optional
        The 2Dletters folder (default :func:`~drgmm_core.experiments.datasets.default_letters_dir`); a generated
        shape set of 6 classes is used when it holds no ``A.mat``.
    quick : bool
        A coarser mixing grid and fewer samples per panel (what the tests run).
    seed : int
        Seed of the model fit, the shape set and the samples.

    Returns
    -------
    dict
        The contents of ``results.json`` plus ``text``, the printed summary.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    demos, source, names = _letters_or_shapes(data_dir, seed)
    t0 = time.perf_counter()
    model = DrGmmModel(n_basis=10, rho=0.98, seed=seed).fit(demos)
    fit_s = time.perf_counter() - t0
    model_path = out_dir / "letters_model.npz"
    model.save(model_path)
    rmse, comps = letter_rmse(model, demos)
    between = model.condition(np.array([6.5])) if demos.contexts.max() >= 7 else None
    res = {
        "source": source, "n_demos": demos.n_demos, "n_params": demos.n_dofs * model.n_basis,
        "n_latent": model.n_latent_, "explained_variance": model.dr_.explained_variance_,
        "n_components": model.gmm_.n_components, "component_rule": model.component_rule_,
        "rmse": rmse.tolist(), "components": comps, "fit_seconds": fit_s,
        "between_6_7": None if between is None else {
            "in_support": bool(between.in_support), "component": between.component,
            "weights": between.responsibilities.tolist()},
        "figures": _draw(model, demos, names, out_dir, quick, seed), "model": str(model_path),
    }
    (out_dir / "results.json").write_text(json.dumps(res, indent=2))
    real = names == list(LETTERS)
    res["text"] = _text(res, model, real, len(names))
    (out_dir / "summary.md").write_text(_summary(res, real))
    return res


def _letters_or_shapes(data_dir: str | Path | None, seed: int) -> tuple[DemoSet, str, list[str]]:
    ddir = Path(data_dir) if data_dir is not None else default_letters_dir()
    if (ddir / "A.mat").exists():
        return load_letters(ddir), f"2Dletters A-L from {ddir}", list(LETTERS)
    return (make_shapes(n_classes=6, seed=seed), "generated shape set (no 2Dletters folder found)",
            [f"shape {i + 1}" for i in range(6)])


def _draw(model: DrGmmModel, demos: DemoSet, names: list[str], out_dir: Path, quick: bool, seed: int
          ) -> dict[str, str]:
    from . import figures as plots

    grid = np.linspace(demos.contexts.min() - 0.5, demos.contexts.max() + 0.5, 601 if not quick else 201)
    cond = model.condition_batch(grid[:, None])
    return {
        "barcode": str(plots.barcode(model.homology_, out_dir / "fig2_barcode.png")),
        "letters": str(plots.letters(model, demos, names, out_dir / "fig3_letters.png",
                                     n_samples=3 if quick else 5, seed=seed)),
        "mixing": str(plots.mixing(grid, cond.responsibilities, cond.in_support, out_dir / "fig4_mixing.png")),
    }


def _text(res: dict[str, Any], model: DrGmmModel, real: bool, n_classes: int) -> str:
    rmse = np.array(res["rmse"])
    between = res["between_6_7"]
    lines = [
        f"letters pipeline on {res['source']}",
        f"  demos: {res['n_demos']}, ProMP parameters: {res['n_params']} -> latent M_f = {model.n_latent_} "
        f"(rho = 0.98{'; the paper reports 14' if real else ''})",
        f"  components K = {res['n_components']} by {model.component_rule_} "
        f"({'the paper reports 12' if real else f'{n_classes} classes generated'})",
        f"  conditioned-mean RMSE / bounding-box diagonal: max {np.max(rmse):.3f}, mean {np.mean(rmse):.3f}",
    ]
    if between is not None:
        lines.append("  s = 6.5 (between F and G): " + (
            "no action (no component supports it)" if not between["in_support"]
            else f"component {between['component']}"))
    lines.append(f"  fit took {res['fit_seconds']:.2f} s; model: {res['model']}")
    lines.append(f"  figures: {', '.join(res['figures'].values())}")
    return "\n".join(lines)


def _summary(res: dict[str, Any], real: bool) -> str:
    rows = "\n".join(f"| {i + 1} | {r:.4f} | {c} |" for i, (r, c) in enumerate(zip(res["rmse"], res["components"])))
    paper = "M_f = 14, K = 12" if real else "n/a (generated data)"
    between = res["between_6_7"]
    return f"""# Letters experiment (paper Sec. V-A)

Data: {res['source']}, {res['n_demos']} demonstrations, N_f = 10 per DoF ({res['n_params']} ProMP parameters), rho = 0.98.

| quantity | ours | paper |
|---|---|---|
| latent dimension M_f | {res['n_latent']} | {'14' if real else 'n/a'} |
| components K ({res['component_rule']}) | {res['n_components']} | {'12' if real else 'n/a'} |
| explained variance at M_f | {res['explained_variance']:.4f} | 0.98 (target) |

Paper: {paper}. RMSE of the conditioned mean (s = k) against letter k's mean demo, relative to its bounding-box
diagonal:

| s | RMSE / diagonal | component |
|---|---|---|
{rows}

s = 6.5: {('no action' if between and not between['in_support'] else between)}.
Figures: {', '.join(Path(f).name for f in res['figures'].values())}.
"""
