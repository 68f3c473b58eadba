"""Datasets: the real 2-D letters A-L (pbdlib, the paper's ref. [16]) and generated shape sets.

``load_letters`` reads the 2Dletters folder (one MATLAB file per letter, ``demos[i].pos`` 2 x 200); the data are
not shipped with drgmm, :func:`default_letters_dir` says where they are looked for.
``make_shapes`` generates a demo set of 2-D strokes of several classes, with human-like variability (time
warping, amplitude and offset jitter, smooth noise, occasional outlier demos); it stands in for the letters where
the real data are absent and is the held-out family on which the component-count rule is tested.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..model.demos import DemoSet
from ..errors import DrgmmInputError

LETTERS = "ABCDEFGHIJKL"
#: the environment variable that names the 2Dletters folder
LETTERS_ENV = "DRGMM_LETTERS_DIR"
_LETTERS_SUBDIR = Path("shared") / "data" / "2Dletters"


def letters_dir_candidates() -> list[Path]:
    """The folders :func:`default_letters_dir` looks in, in order.

    Returns
    -------
    list of Path
        ``$DRGMM_LETTERS_DIR`` alone when it is set; else ``../shared/data/2Dletters`` beside the source checkout
        drgmm_core runs from (when it runs from one: a wheel or colcon install has none), then
        ``../shared/data/2Dletters`` of the current directory.
    """
    env = os.environ.get(LETTERS_ENV)
    if env:
        return [Path(env)]
    out = []
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").is_file() and (root / "drgmm_core").is_dir():
        out.append(root.parent / _LETTERS_SUBDIR)
    out.append(Path.cwd().resolve().parent / _LETTERS_SUBDIR)
    return list(dict.fromkeys(out))


def default_letters_dir() -> Path:
    """The 2Dletters folder: the first of :func:`letters_dir_candidates` that holds ``A.mat``, else the first
    candidate (so that an error names where the data are expected).

    Returns
    -------
    Path
    """
    candidates = letters_dir_candidates()
    return next((d for d in candidates if (d / "A.mat").is_file()), candidates[0])


def load_letters(directory: str | os.PathLike | None = None, letters: str = LETTERS) -> DemoSet:
    """Letters as a DemoSet: context s = index of the letter in ``letters`` (1-based), label = index - 1.

    Parameters
    ----------
    directory : str or PathLike, optional
        The 2Dletters folder (default :func:`default_letters_dir`).
    letters : str
        The letters to load, one ``<letter>.mat`` each.

    Returns
    -------
    DemoSet
    """
    from scipy.io import loadmat

    directory = Path(directory) if directory is not None else default_letters_dir()
    trajs, ctx, labels = [], [], []
    for k, letter in enumerate(letters):
        f = directory / f"{letter}.mat"
        if not f.exists():
            raise DrgmmInputError(f"letters: {f} not found (the 2Dletters folder: --data DIR or ${LETTERS_ENV})")
        demos = np.atleast_1d(loadmat(f, squeeze_me=True, struct_as_record=False)["demos"])
        for d in demos:
            trajs.append(np.asarray(d.pos, float).T)
            ctx.append(k + 1)
            labels.append(k)
    return DemoSet(trajs, np.array(ctx, float)[:, None], ["x", "y"], ["letter"], np.array(labels))


def _smooth_noise(rng: np.random.Generator, n: int, scale: float, n_knots: int = 6) -> np.ndarray:
    knots = rng.normal(0.0, scale, n_knots)
    return np.interp(np.linspace(0, 1, n), np.linspace(0, 1, n_knots), knots)


def make_shapes(n_classes: int = 5, demos_per_class: int | tuple[int, int] = (8, 14), n_steps: int = 200,
                seed: int = 0, outlier_rate: float = 0.05, variable_length: bool = False,
                context: str = "class") -> DemoSet:
    """A generated set of 2-D stroke classes.

    context ``"class"``: s = class index 1..n_classes (the letters' setting). ``"position"``: s = a 2-D start
    position drawn uniformly in [-1, 1]^2 for every demo, whatever its class, and the stroke is translated by
    5 s: several actions share one context range and only the latent block tells them apart.

    Every class is a random smooth closed-or-open curve (a few random Fourier terms); demos of a class differ by a
    monotone time warp, scale (±8 %), offset, rotation (±5°) and smooth noise; a fraction ``outlier_rate`` of the
    demos is drawn with triple variability (sloppy demonstrations).

    Parameters
    ----------
    n_classes : int
        Number of stroke classes.
    demos_per_class : int or (int, int)
        Demonstrations per class, or the range they are drawn from.
    n_steps : int
        Samples per demonstration (the mean length with ``variable_length``).
    seed : int
        Random seed.
    outlier_rate : float
        Fraction of sloppy demonstrations.
    variable_length : bool
        Demonstrations of different lengths.
    context : {"class", "position"}
        What s is: the class index, or a start position the stroke is translated by.

    Returns
    -------
    DemoSet
    """
    if n_classes < 1:
        raise DrgmmInputError("n_classes must be >= 1")
    rng = np.random.default_rng(seed)
    trajs, ctx, labels = [], [], []
    for c in range(n_classes):
        n_harm = 3
        a = rng.normal(0, 1, (2, n_harm)) / np.arange(1, n_harm + 1)
        b = rng.normal(0, 1, (2, n_harm)) / np.arange(1, n_harm + 1)
        lo, hi = (demos_per_class, demos_per_class) if np.isscalar(demos_per_class) else demos_per_class
        for _ in range(int(rng.integers(lo, hi + 1))):
            sloppy = 3.0 if rng.random() < outlier_rate else 1.0
            n = int(rng.integers(int(0.7 * n_steps), int(1.3 * n_steps))) if variable_length else n_steps
            u = np.linspace(0, 1, n)
            warp = u + sloppy * 0.05 * np.sin(np.pi * u) * rng.normal()
            warp = np.clip(np.maximum.accumulate(warp), 0, 1)
            h = np.arange(1, n_harm + 1)
            phase_ = 2 * np.pi * warp[:, None] * h[None]
            xy = np.stack([np.sin(phase_) @ a[i] + np.cos(phase_) @ b[i] for i in range(2)], axis=1)
            ang = np.deg2rad(sloppy * rng.normal(0, 5))
            rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
            xy = (1 + sloppy * 0.08 * rng.normal()) * xy @ rot.T + sloppy * rng.normal(0, 0.05, 2)
            xy += np.stack([_smooth_noise(rng, n, sloppy * 0.03) for _ in range(2)], axis=1)
            if context == "position":
                start = rng.uniform(-1.0, 1.0, 2)
                trajs.append(5.0 * (xy + start))
                ctx.append(start)
            else:
                trajs.append(5.0 * xy)
                ctx.append([c + 1])
            labels.append(c)
    if context not in ("class", "position"):
        raise DrgmmInputError(f"context must be 'class' or 'position', got {context!r}")
    names = ["class"] if context == "class" else ["start_x", "start_y"]
    return DemoSet(trajs, np.array(ctx, float), ["x", "y"], names, np.array(labels))
