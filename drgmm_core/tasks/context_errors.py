"""A perceived context's error against the true one, entry by entry in each entry's own unit: metres and radians
are never put in one maximum (``drgmm teach-sim`` and ``drgmm demo`` on a task file report these)."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

#: the unit of each quantity a task file's context entry measures (a choice's code has none)
QUANTITY_UNITS = {"x": "m", "y": "m", "z": "m", "distance": "m",
                  "yaw": "rad", "roll": "rad", "pitch": "rad", "angle_about": "rad"}


def entry_units(task: Any) -> dict[str, str]:
    """Each context entry's unit by its name.

    Parameters
    ----------
    task : Task

    Returns
    -------
    dict of str to str
        ``m``, ``rad``, or '' (a choice's code), in the task's order.
    """
    return {e.name: QUANTITY_UNITS.get(e.quantity, "") for e in task.entries}


def entry_errors(task: Any, context: Sequence[float], truth: Sequence[float]) -> dict[str, float]:
    """Each entry's error |perceived - truth| by its name, in its own unit; an angle's wrapped to [0, pi] (a yaw
    read as -pi + e of a true pi - e is 2 e off, not 2 pi - 2 e).

    Parameters
    ----------
    task : Task
    context, truth : array_like, shape (n,)
        The perceived and the true context, in the task's order.

    Returns
    -------
    dict of str to float
    """
    diff = np.abs(np.asarray(context, dtype=float) - np.asarray(truth, dtype=float))
    units = entry_units(task)
    if diff.shape != (len(units),):
        raise ValueError(f"a context of {diff.size} value(s) for task {task.name}'s {len(units)} entries")
    return {name: float(np.pi - abs(np.pi - d % (2 * np.pi)) if units[name] == "rad" else d)
            for name, d in zip(units, diff)}


def entry_error_summary(units: Mapping[str, str], errors: Sequence[Mapping[str, float]]
                        ) -> dict[str, dict[str, Any]]:
    """The median and the maximum of each entry's errors over contexts.

    Parameters
    ----------
    units : mapping of str to str
        Each entry's unit by its name (:func:`entry_units`), in the task's order.
    errors : sequence of dict
        :func:`entry_errors` of each context.

    Returns
    -------
    dict of str to dict
        ``{name: {"unit", "max", "median"}}`` (None for both without a context).
    """
    out: dict[str, dict[str, Any]] = {}
    for name, unit in units.items():
        errs = [e[name] for e in errors]
        out[name] = {"unit": unit, "max": float(max(errs)) if errs else None,
                     "median": float(np.median(errs)) if errs else None}
    return out


def format_entry_errors(errors: Mapping[str, float], units: Mapping[str, str]) -> str:
    """``box_x 0.0012 m, box_yaw 0.0100 rad``.

    Parameters
    ----------
    errors : mapping of str to float
    units : mapping of str to str

    Returns
    -------
    str
    """
    return ", ".join(f"{n} {v:.4f}{' ' + units[n] if units[n] else ''}" for n, v in errors.items())
