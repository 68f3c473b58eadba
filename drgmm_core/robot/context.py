"""The task context s of a request, as a robot observes it: the values, their names, when and in which frame.

:class:`Context` is what ``drgmm_interfaces/msg/Context`` carries (``drgmm_ros.conversions.context.context_to_msg`` /
``context_from_msg``): ``values`` (n,), ``names`` (empty = the model's own order), ``stamp`` (seconds on the
observer's clock, e.g. the camera image the context was measured in; 0 = not stamped) and ``frame_id`` (the frame
positions are expressed in, the robot's base frame). :meth:`Context.checked` is the one validation of a context
against the names a model expects: not empty, finite, one name per value, the expected length and names, put in the
expected order.

ROS-free and importing nothing heavy (numpy only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import DrgmmInputError


@dataclass(frozen=True, eq=False)
class Context:
    """One observed context.

    Parameters
    ----------
    values : array-like, shape (n,)
        The context values (stored as a read-only float array; not validated here: see :meth:`checked`).
    names : sequence of str, length n or 0
        The name of each value; empty = the values are in the model's context order.
    stamp : float
        When the context was observed, in seconds on the observer's (ROS) clock; 0 = not stamped.
    frame_id : str
        The frame the positions are expressed in ("" = not said).
    """

    values: np.ndarray
    names: tuple[str, ...] = ()
    stamp: float = 0.0
    frame_id: str = ""

    def __post_init__(self) -> None:
        try:
            v = np.array(self.values, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise DrgmmInputError(f"context values are not numbers ({exc})") from None
        v.setflags(write=False)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "stamp", float(self.stamp))
        object.__setattr__(self, "frame_id", str(self.frame_id))

    def __len__(self) -> int:
        return int(self.values.size)

    def checked(self, expected_names: Sequence[str] | None = None) -> "Context":
        """This context validated, in the expected order.

        Parameters
        ----------
        expected_names : sequence of str, optional
            The names the receiver (a model) expects, in its order. None: only the checks that need no model.

        Returns
        -------
        Context
            With ``values`` (n,) in the order of ``expected_names`` and ``names`` = ``expected_names`` when they are
            given (a context whose names are a permutation of them is reordered); else this context.

        Raises
        ------
        DrgmmInputError
            No values; NaN or infinite values; names given but not one per value, or repeated; with
            ``expected_names``: another number of values, or names that are not the expected ones.
        """
        v, names = self.values, list(self.names)
        if v.size == 0:
            raise DrgmmInputError("context has no values")
        if not np.all(np.isfinite(v)):
            bad = [names[i] if names and i < len(names) else str(i) for i in np.flatnonzero(~np.isfinite(v))]
            raise DrgmmInputError(f"context contains NaN or infinite values ({', '.join(bad)})")
        if names and len(names) != v.size:
            raise DrgmmInputError(f"context has {len(names)} names for {v.size} values")
        if len(set(names)) != len(names):
            raise DrgmmInputError(f"context names repeat: {names}")
        if expected_names is None:
            return self
        expected = [str(n) for n in expected_names]
        if v.size != len(expected):
            raise DrgmmInputError(f"context has {v.size} values, expected {len(expected)} ({', '.join(expected)})")
        if not names or names == expected:
            order = np.arange(v.size)
        elif set(names) == set(expected):
            where = {n: i for i, n in enumerate(names)}
            order = np.array([where[n] for n in expected])
        else:
            raise DrgmmInputError(f"context names {names} differ from the expected {expected}")
        return Context(v[order], tuple(expected), self.stamp, self.frame_id)
