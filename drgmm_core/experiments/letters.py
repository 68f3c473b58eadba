"""The letters pipeline (paper Sec. V-A): fit A-L, count components, regenerate letters, map h_k(s).

Used by ``drgmm demo`` (and ``make demo``). Falls back to a generated shape set when the real data are absent.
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
    bounding-box diagonal of that mean demo; and the component selected for each class."""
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
    from . import figures as plots

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ddir = Path(data_dir) if data_dir is not None else default_letters_dir()
    if (ddir / "A.mat").exists():
        demos = load_letters(ddir)
        source = f"2Dletters A-L from {ddir}"
        names = list(LETTERS)
    else:
        demos = make_shapes(n_classes=6, seed=seed)
        source = "generated shape set (no 2Dletters folder found)"
        names = [f"shape {i + 1}" for i in range(6)]
    t0 = time.perf_counter()
    model = DrGmmModel(n_basis=10, rho=0.98, seed=seed).fit(demos)
    fit_s = time.perf_counter() - t0
    model_path = out_dir / "letters_model.npz"
    model.save(model_path)
    rmse, comps = letter_rmse(model, demos)
    between = model.condition(np.array([6.5])) if demos.contexts.max() >= 7 else None
    grid = np.linspace(demos.contexts.min() - 0.5, demos.contexts.max() + 0.5, 601 if not quick else 201)
    cond = model.condition_batch(grid[:, None])
    figs = {
        "barcode": str(plots.barcode(model.homology_, out_dir / "fig2_barcode.png")),
        "letters": str(plots.letters(model, demos, names, out_dir / "fig3_letters.png",
                                     n_samples=3 if quick else 5, seed=seed)),
        "mixing": str(plots.mixing(grid, cond.responsibilities, cond.in_support, names,
                                   out_dir / "fig4_mixing.png")),
    }
    res = {
        "source": source, "n_demos": demos.n_demos, "n_params": demos.n_dofs * model.n_basis,
        "n_latent": model.n_latent_, "explained_variance": model.dr_.explained_variance_,
        "n_components": model.gmm_.n_components, "component_rule": model.component_rule_,
        "rmse": rmse.tolist(), "components": comps, "fit_seconds": fit_s,
        "between_6_7": None if between is None else {
            "in_support": bool(between.in_support), "component": between.component,
            "weights": between.responsibilities.tolist()},
        "figures": figs, "model": str(model_path),
    }
    (out_dir / "results.json").write_text(json.dumps(res, indent=2))
    real = names == list(LETTERS)
    lines = [
        f"letters pipeline on {source}",
        f"  demos: {demos.n_demos}, ProMP parameters: {res['n_params']} -> latent M_f = {model.n_latent_} "
        f"(rho = 0.98{'; the paper reports 14' if real else ''})",
        f"  components K = {res['n_components']} by {model.component_rule_} "
        f"({'the paper reports 12' if real else f'{len(names)} classes generated'})",
        f"  conditioned-mean RMSE / bounding-box diagonal: max {np.max(rmse):.3f}, mean {np.mean(rmse):.3f}",
    ]
    if between is not None:
        lines.append("  s = 6.5 (between F and G): " + (
            "no action (no component supports it)" if not between.in_support
            else f"component {between.component}"))
    lines.append(f"  fit took {fit_s:.2f} s; model: {model_path}")
    lines.append(f"  figures: {', '.join(figs.values())}")
    res["text"] = "\n".join(lines)
    (out_dir / "summary.md").write_text(_summary(res, real))
    return res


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
