"""Demonstration sets: trajectories with their contexts, and the demo-set ``.npz`` file format.

File format (fixed public surface): ``trajectories`` float (N_d, N_t, d) **or** ``points`` (sum N_t, d) +
``lengths`` (N_d,); ``contexts`` float (N_d, n_s); optional ``dof_names``, ``context_names`` (string arrays),
``labels`` (N_d,) ints and ``orientation_reference`` (9 floats, row-major: the rotation R_ref the pose vectors of a
taught set are relative to, :mod:`drgmm_core.robot.kinematics`; a fitted model stores it in its provenance under the
same key, for the policy to decode with and check against its own).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import DrgmmInputError, ModelFormatError
from .fileio import atomic_write_npz, read_npz

#: the demo set's array and the model's provenance key that hold the reference orientation (9 floats, row-major)
REFERENCE_KEY = "orientation_reference"


@dataclass
class DemoSet:
    """Demonstrations with their contexts (validated on construction).

    Parameters
    ----------
    trajectories : list of ndarray, each of shape (N_t_j, d)
        The demonstrated trajectories (lengths may differ), at least 2 samples each, finite.
    contexts : ndarray, shape (N_d, n_s) or (N_d,)
        The context of every demonstration (a 1-D array is one context value each).
    dof_names : list of str, optional
        d names (default ``y0, y1, ...``).
    context_names : list of str, optional
        n_s names (default ``s0, s1, ...``).
    labels : int ndarray, shape (N_d,), optional
        A known grouping (e.g. the demonstrated action), for reports; never used for fitting.
    orientation_reference : ndarray, shape (3, 3), optional
        The rotation R_ref the rotation vectors of a set of pose vectors are relative to (a taught set's); None:
        not recorded (a joint-space set, or a set made without teaching).

    Attributes
    ----------
    n_demos, n_dofs, n_context : int
        N_d, d, n_s.
    """

    trajectories: list[np.ndarray]
    contexts: np.ndarray
    dof_names: list[str] = field(default_factory=list)
    context_names: list[str] = field(default_factory=list)
    labels: np.ndarray | None = None
    orientation_reference: np.ndarray | None = None

    def __post_init__(self) -> None:
        if len(self.trajectories) == 0:
            raise DrgmmInputError("a demo set needs at least one demonstration")
        trajs = [np.asarray(t, float) for t in self.trajectories]
        d = trajs[0].shape[1] if trajs[0].ndim == 2 else -1
        for j, t in enumerate(trajs):
            if t.ndim != 2 or t.shape[1] != d:
                raise DrgmmInputError(f"demonstration {j} must be (N_t, {d}), got {t.shape}")
            if len(t) < 2:
                raise DrgmmInputError(f"demonstration {j} has {len(t)} samples; at least 2 are needed")
            if not np.all(np.isfinite(t)):
                raise DrgmmInputError(f"demonstration {j} contains NaN or infinite values")
        self.trajectories = trajs
        c = np.asarray(self.contexts, float)
        if c.ndim == 1:
            c = c[:, None]
        if c.ndim != 2 or len(c) != len(trajs):
            raise DrgmmInputError(f"contexts must be (N_d={len(trajs)}, n_s), got {np.shape(self.contexts)}")
        if not np.all(np.isfinite(c)):
            raise DrgmmInputError("contexts contain NaN or infinite values")
        self.contexts = c
        self.dof_names = list(self.dof_names) or [f"y{i}" for i in range(d)]
        self.context_names = list(self.context_names) or [f"s{i}" for i in range(c.shape[1])]
        if len(self.dof_names) != d:
            raise DrgmmInputError(f"{len(self.dof_names)} dof_names for {d} DoFs")
        if len(self.context_names) != c.shape[1]:
            raise DrgmmInputError(f"{len(self.context_names)} context_names for {c.shape[1]} context values")
        if self.labels is not None:
            self.labels = np.asarray(self.labels, int).reshape(-1)
            if len(self.labels) != len(trajs):
                raise DrgmmInputError("labels must have one entry per demonstration")
        if self.orientation_reference is not None:
            self.orientation_reference = checked_rotation(self.orientation_reference, "orientation_reference")

    @property
    def n_demos(self) -> int:
        """Number of demonstrations N_d."""
        return len(self.trajectories)

    @property
    def n_dofs(self) -> int:
        """Number of DoFs d of each trajectory."""
        return self.trajectories[0].shape[1]

    @property
    def n_context(self) -> int:
        """Number of context coordinates n_s."""
        return self.contexts.shape[1]

    def save(self, path: str | os.PathLike) -> None:
        """Write the set to ``path`` as a safe ``.npz`` (atomically); :meth:`load` reads it back.

        Parameters
        ----------
        path : str or PathLike
            The file to write.
        """
        lengths = np.array([len(t) for t in self.trajectories])
        arrays: dict[str, np.ndarray] = {"contexts": self.contexts, "dof_names": np.array(self.dof_names),
                                         "context_names": np.array(self.context_names)}
        if np.all(lengths == lengths[0]):
            arrays["trajectories"] = np.stack(self.trajectories)
        else:
            arrays["points"] = np.concatenate(self.trajectories)
            arrays["lengths"] = lengths
        if self.labels is not None:
            arrays["labels"] = self.labels
        if self.orientation_reference is not None:
            arrays[REFERENCE_KEY] = self.orientation_reference.reshape(-1)
        atomic_write_npz(path, arrays, {"kind": "drgmm-demos", "format_version": 1})

    @classmethod
    def load(cls, path: str | os.PathLike) -> "DemoSet":
        """Read a set written by :meth:`save`; a malformed file raises :class:`~drgmm_core.errors.ModelFormatError`.

        Parameters
        ----------
        path : str or PathLike
            The ``.npz`` file.

        Returns
        -------
        DemoSet
        """
        arrays, _ = read_npz(path, "demo set")
        where = f"demo set {path}"
        if "contexts" not in arrays:
            raise ModelFormatError(f"{where}: missing array 'contexts'")
        if "trajectories" in arrays:
            t = arrays["trajectories"]
            if t.ndim != 3:
                raise ModelFormatError(f"{where}: 'trajectories' must be (N_d, N_t, d), got {t.shape}")
            trajs = list(t.astype(float))
        elif "points" in arrays and "lengths" in arrays:
            p, lengths = arrays["points"], arrays["lengths"]
            if p.ndim != 2 or lengths.ndim != 1 or np.any(lengths < 1) or lengths.sum() != len(p):
                raise ModelFormatError(f"{where}: 'lengths' must sum to the rows of 'points'")
            trajs = np.split(p.astype(float), np.cumsum(lengths)[:-1])
        else:
            raise ModelFormatError(f"{where}: needs 'trajectories' or 'points' + 'lengths'")
        for key in ("dof_names", "context_names"):
            if key in arrays and arrays[key].dtype.kind not in "US":
                raise ModelFormatError(f"{where}: '{key}' must be a string array")
        try:
            return cls(trajs, arrays["contexts"],
                       [str(x) for x in arrays.get("dof_names", [])],
                       [str(x) for x in arrays.get("context_names", [])],
                       arrays.get("labels"), arrays.get(REFERENCE_KEY))
        except DrgmmInputError as exc:
            raise DrgmmInputError(f"{where}: {exc}") from None


def checked_rotation(value, what: str) -> np.ndarray:
    """``value`` as a rotation matrix, else a one-line error naming ``what``.

    Parameters
    ----------
    value : array-like, 9 numbers
    what : str
        What the value is, for the message.

    Returns
    -------
    ndarray, shape (3, 3)

    Raises
    ------
    DrgmmInputError
        Not 9 finite numbers of a proper rotation matrix.
    """
    try:
        R = np.asarray(value, float).reshape(3, 3)
    except (TypeError, ValueError):
        raise DrgmmInputError(f"{what} is not 9 numbers of a rotation matrix") from None
    if not np.all(np.isfinite(R)) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise DrgmmInputError(f"{what} is not a rotation matrix")
    return R
