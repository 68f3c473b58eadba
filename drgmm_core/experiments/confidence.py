"""Confidence intervals of a mean over independent trials or seeds."""

from __future__ import annotations

import numpy as np
from scipy.stats import t as student_t

from ..errors import DrgmmInputError


def ci95(values: np.ndarray, axis: int = 0) -> np.ndarray:
    """Half-width of the 95 % Student-t confidence interval of the mean over ``axis``.

    Parameters
    ----------
    values : array_like
        The values.
    axis : int
        The trials' axis.

    Returns
    -------
    array
    """
    v = np.asarray(values, float)
    n = v.shape[axis]
    if n < 2:
        raise DrgmmInputError("a confidence interval needs at least 2 trials")
    return student_t.ppf(0.975, n - 1) * v.std(axis=axis, ddof=1) / np.sqrt(n)
