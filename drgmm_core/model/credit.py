"""Crediting a rollout's reward terms to the parts of the motion they depend on (ROS-free).

A reward is often a sum of terms, each measured on one part of the motion: the feeding reward's food distance at
the spoon's closest approach to the food, its mouth distance at the last point; its collision depth (the deepest
point anywhere) and smoothness over the whole motion. The paper's update weighs a whole rollout
by its whole reward, so the exploration that moved the end point is credited with the food term's noise too.
With ``credit="terms"`` (``DrGmmModel.update``) each term moves only the part of the trajectory it measured
(docs/derivations.md, section 6d; docs/learning.md says what it changes):

* a :class:`RewardTerm` names a term, its value, the interval of the trajectory it was measured on (seconds from
  the trajectory's first point; ``start == end``: one instant; the default ``[0, inf)``: the whole motion) and
  what of the motion it depends on (``"position"``: the DoFs named x, y, z; ``"pose"``: every DoF);
* :func:`term_phase` maps the interval to the decoded motion's phase with the rollout's motion times (the times of
  the decoded motion's points; an approach before them has phase 0);
* :func:`credited_terms` groups a batch's terms by name: a term measured on the whole motion in every rollout is a
  term of every part (it is added to each other term's reward and not credited alone); every other term is
  credited with its own value plus those of the terms whose interval contains its own; without such terms the
  batch has one credited term, the whole reward over the whole motion (the paper's update); a term with the
  same value in every rollout of the batch tells nothing and is not credited;
* :func:`feature_matrix` is the term's part of the decoder: the rows of ``y = D nu`` it measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..errors import DrgmmInputError

#: DrGmmModel.update's credit: the whole reward to the whole rollout (Algorithm 1), or each term to its part
CREDIT_MODES = ("episode", "terms")
#: what of the motion a reward term depends on
TERM_FEATURES = ("position", "pose")
#: the DoF names of the tool position (``"position"`` terms)
POSITION_DOFS = ("x", "y", "z")
#: the name of the one credited term of a batch without local terms
EPISODE_TERM = "episode"
#: relative tolerance of "the terms sum to the reward"
SUM_TOL = 1e-9


@dataclass(frozen=True)
class RewardTerm:
    """One term of a rollout's reward.

    Parameters
    ----------
    name : str
        The term (the same name in every rollout of a task).
    value : float
        Its share of the reward (the terms sum to the reward).
    start, end : float
        The interval of the trajectory it was measured on, seconds from the trajectory's first point
        (``start == end``: one instant; ``end = inf``: to the end).
    feature : {"position", "pose"}
        What it depends on: the tool position (the DoFs named x, y, z) or the whole pose (every DoF).
    """

    name: str
    value: float
    start: float = 0.0
    end: float = math.inf
    feature: str = "pose"

    def __post_init__(self) -> None:
        if not self.name:
            raise DrgmmInputError("a reward term needs a name")
        if not math.isfinite(self.value):
            raise DrgmmInputError(f"reward term {self.name!r} is not finite")
        if not (math.isfinite(self.start) and self.start >= 0.0) or math.isnan(self.end) or self.end < self.start:
            raise DrgmmInputError(f"reward term {self.name!r}: its interval [{self.start}, {self.end}] s is not "
                                  "0 <= start <= end")
        if self.feature not in TERM_FEATURES:
            raise DrgmmInputError(f"reward term {self.name!r}: feature must be one of {TERM_FEATURES}, got "
                                  f"{self.feature!r}")

    def as_list(self) -> list:
        """[name, value, start, end (None for inf), feature]: the journal's form.

        Returns
        -------
        list
            ``[name, value, start, end, feature]``.
        """
        return [self.name, float(self.value), float(self.start), None if math.isinf(self.end) else float(self.end),
                self.feature]

    @classmethod
    def from_list(cls, row: Sequence) -> "RewardTerm":
        """A term from its journal form (:meth:`as_list`).

        Parameters
        ----------
        row : sequence
            ``[name, value, start, end, feature]``; an ``end`` of None is inf.

        Returns
        -------
        RewardTerm
        """
        name, value, start, end, feature = row
        return cls(str(name), float(value), float(start), math.inf if end is None else float(end), str(feature))


def check_terms(terms: Sequence[RewardTerm], reward: float) -> tuple[RewardTerm, ...]:
    """The terms of one reward, checked: distinct names, and they sum to ``reward`` (relative 1e-9).

    Parameters
    ----------
    terms : sequence of RewardTerm
        The terms a reward is made of.
    reward : float
        The reward they must sum to.

    Returns
    -------
    tuple of RewardTerm
        The terms, unchanged.

    Raises
    ------
    DrgmmInputError
    """
    terms = tuple(terms)
    names = [t.name for t in terms]
    if len(set(names)) != len(names):
        raise DrgmmInputError(f"reward terms repeat a name: {names}")
    if terms:
        total = math.fsum(t.value for t in terms)
        if abs(total - reward) > SUM_TOL * max(1.0, abs(reward)):
            raise DrgmmInputError(f"reward terms sum to {total:.12g}, the reward is {reward:.12g}")
    return terms


def term_phase(term: RewardTerm, motion_times: np.ndarray) -> tuple[float, float]:
    """The phase interval [lo, hi] in [0, 1] of the decoded motion that ``term`` was measured on.

    Parameters
    ----------
    term : RewardTerm
    motion_times : ndarray, shape (T,)
        Times (s from the trajectory's first point) of the decoded motion's T points, in phase order
        (``phase(T)``); empty: unknown, the term covers the whole motion.

    Returns
    -------
    (lo, hi) : floats
        Times before the motion map to 0, after it to 1.
    """
    t = np.asarray(motion_times, float).reshape(-1)
    if len(t) < 2:
        return 0.0, 1.0
    z = np.linspace(0.0, 1.0, len(t))
    lo = float(np.interp(term.start, t, z))
    hi = 1.0 if math.isinf(term.end) else float(np.interp(term.end, t, z))
    return lo, hi


@dataclass
class CreditedTerm:
    """One credited term of a batch of N rollouts.

    Attributes
    ----------
    name : str
    rewards : ndarray, shape (N,)
        Its credit: its value plus those of the terms whose interval contains its own (in every rollout).
    phases : ndarray, shape (N, 2)
        Its phase interval in each rollout.
    feature : str
    """

    name: str
    rewards: np.ndarray
    phases: np.ndarray
    feature: str


def _is_whole(lo: float, hi: float) -> bool:
    return lo <= 0.0 and hi >= 1.0


def credited_terms(terms: Sequence[Sequence[RewardTerm]], motion_times: Sequence[np.ndarray]) -> list[CreditedTerm]:
    """The credited terms of a batch (the rules are the module docstring's).

    Parameters
    ----------
    terms : sequence of N sequences of RewardTerm
        Every rollout's terms, the same names in each (any order).
    motion_times : sequence of N arrays
        Each rollout's motion times (:func:`term_phase`).

    Returns
    -------
    list of CreditedTerm
        In the order of the first rollout's terms; one ``"episode"`` term when no term is local; empty when no
        local term varies over the batch.

    Raises
    ------
    DrgmmInputError
        Rollouts without terms, or with different term names, or a term whose feature differs between rollouts.
    """
    n = len(terms)
    if n == 0 or len(motion_times) != n:
        raise DrgmmInputError(f"{n} rollouts' terms for {len(motion_times)} motion times")
    names = [t.name for t in terms[0]]
    if not names:
        raise DrgmmInputError("credit by terms needs every rollout's reward terms (a rollout has none)")
    rows = []
    for j, ts in enumerate(terms):
        by_name = {t.name: t for t in ts}
        if sorted(by_name) != sorted(names) or len(by_name) != len(ts):
            raise DrgmmInputError(f"rollout {j}'s reward terms {sorted(by_name)} differ from the batch's "
                                  f"{sorted(names)}")
        rows.append([by_name[nm] for nm in names])
    for i, nm in enumerate(names):
        if len({r[i].feature for r in rows}) > 1:
            raise DrgmmInputError(f"reward term {nm!r} depends on different features in different rollouts")
    values = np.array([[t.value for t in r] for r in rows])  # (N, L)
    phases = np.array([[term_phase(t, mt) for t in r] for r, mt in zip(rows, motion_times)])  # (N, L, 2)
    whole = np.array([[_is_whole(*p) for p in r] for r in phases])  # (N, L)
    local = ~whole.all(axis=0)
    if not local.any():
        return [CreditedTerm(EPISODE_TERM, values.sum(axis=1), np.tile([0.0, 1.0], (n, 1)), "pose")]
    out = []
    for i in np.flatnonzero(local):
        lo, hi = phases[:, i, 0], phases[:, i, 1]
        if np.ptp(values[:, i]) == 0.0:
            continue  # the same in every rollout: it cannot tell the rollouts apart where it measured
        contains = (phases[:, :, 0] <= lo[:, None]) & (phases[:, :, 1] >= hi[:, None])  # (N, L), i itself too
        out.append(CreditedTerm(names[i], np.sum(values * contains, axis=1), phases[:, i].copy(), rows[0][i].feature))
    return out


def feature_rows(feature: str, dof_names: Sequence[str]) -> np.ndarray:
    """The DoF indices a feature depends on (``"position"``: the DoFs named x, y, z; ``"pose"``: all).

    Parameters
    ----------
    feature : {"position", "pose"}
        What the term depends on.
    dof_names : sequence of str
        The model's DoF names.

    Returns
    -------
    (n,) int array
        Indices into the DoFs.
    """
    if feature == "pose":
        return np.arange(len(dof_names))
    idx = [i for i, n in enumerate(dof_names) if n in POSITION_DOFS]
    if not idx:
        raise DrgmmInputError(f"a position term needs DoFs named {POSITION_DOFS}; the model's are {list(dof_names)}")
    return np.array(idx)


def feature_matrix(decode_at: Callable[[np.ndarray], np.ndarray], phases: tuple[float, float], dofs: np.ndarray,
                   n_grid: int = 100) -> np.ndarray:
    """The rows of the latent decoder a term measured: y(z)[dofs] = F nu for the phases z of its interval.

    Parameters
    ----------
    decode_at : callable
        z (P,) -> D (P, d, M): the model's latent decoder at phases z.
    phases : (lo, hi)
        The interval; an instant when hi - lo < 1e-9.
    dofs : int ndarray
        The DoFs the term depends on.
    n_grid : int
        An interval is sampled at its ends and the points of ``linspace(0, 1, n_grid)`` inside it.

    Returns
    -------
    F : ndarray, shape (P * len(dofs), M)
    """
    lo, hi = float(phases[0]), float(phases[1])
    if hi - lo < 1e-9:
        z = np.array([lo])
    else:
        g = np.linspace(0.0, 1.0, int(n_grid))
        z = np.concatenate([[lo], g[(g > lo) & (g < hi)], [hi]])
    D = decode_at(z)[:, dofs, :]
    return D.reshape(-1, D.shape[-1])
