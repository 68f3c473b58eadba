"""Random test data shared by the numerical tests."""

from __future__ import annotations

import numpy as np


def smooth_trajectory(rng: np.random.Generator, n_steps: int, d: int, n_waves: int = 3, noise: float = 0.05
                      ) -> np.ndarray:
    """A smooth random (n_steps, d) trajectory: a few sine waves per DoF plus white noise."""
    t = np.linspace(0.0, 1.0, n_steps)[:, None]
    amp = rng.normal(size=(n_waves, d))
    shift = rng.uniform(0.0, 2 * np.pi, size=(n_waves, d))
    y = sum(amp[i] * np.sin((i + 1) * np.pi * t + shift[i]) for i in range(n_waves))
    return y + noise * rng.normal(size=y.shape)


def random_spd(rng: np.random.Generator, n: int, scale: float = 1.0, jitter: float = 0.2) -> np.ndarray:
    """A random symmetric positive-definite (n, n) matrix, eigenvalues bounded below by scale * jitter."""
    a = rng.normal(size=(n, n))
    return scale * (a @ a.T / n + jitter * np.eye(n))
