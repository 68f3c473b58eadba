"""The simulated arm: runs each rollout's joint trajectory by forward kinematics in the ground-truth scene it was
planned for and scores it (:class:`drgmm_core.tasks.feeding.FeedingExecutor`) — the logic of ``executor_sim_node``,
without ROS.

* **Scene history.** The last ``history`` distinct ground-truth scenes are kept (:class:`SceneHistory`); a rollout
  runs in the newest one whose object positions are within ``scene_match_tolerance`` (m, max over the 6
  coordinates) of the rollout's context and whose choice (the food) equals the rollout's, i.e. the scene the
  rollout was planned for even when the simulator has moved on (tolerance 0: always the newest scene).
* **Deadlines.** A rollout without a matching scene waits ``scene_timeout`` s, then is dropped.
* **Pairing by content.** The trajectory a rollout carries is also sent to the arm; a trajectory whose content
  (joint names, times, positions: :func:`trajectory_key`) equals a rollout's received within ``pair_timeout`` s is
  that rollout's and is not executed twice. A trajectory without a rollout is scored in the newest scene after
  ``pair_timeout`` when ``score_bare_trajectories`` (no rollout id, so no reward: status and log only).

Every input method returns the :class:`Outcome` list of what happened (executed, scored, refused, dropped, ...);
the node turns each into its publications. Times are the caller's clock (seconds, monotonic).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..errors import DrgmmInputError
from ..robot.learner import Rollout
from ..robot.trajectory import Trajectory
from ..tasks.feeding import (CONTEXT_NAMES, FOODS, ExecutionResult, FeedingExecutor, RewardWeights,
                             Scene, scene_from_context)

N_OBJECT_COORDS = 6  # soup x, y, apple x, y, head x, y: the part of the context a scene is matched on
MAX_DONE_IDS = 100_000
MAX_ROLLOUT_KEYS = 10_000
MAX_BARE = 1_000


@dataclass(frozen=True)
class ExecutorSettings:
    """The run-time settings of the simulated arm (the node's parameters; module docstring)."""

    weights: RewardWeights = field(default_factory=RewardWeights)
    table_z: float = 0.0
    scene_match_tolerance: float = 0.03
    scene_timeout: float = 5.0
    pair_timeout: float = 1.0
    score_bare_trajectories: bool = True


@dataclass(frozen=True)
class Truth:
    """One ground-truth scene: its context ``values`` (7,), the :class:`Scene`, the food asked for, arrival time."""

    values: np.ndarray
    scene: Scene
    food: str
    received: float


@dataclass(frozen=True)
class Outcome:
    """What happened to an input.

    ``kind``: ``executed`` (a rollout: publish its reward), ``scored`` (a trajectory without a rollout),
    ``refused`` / ``dropped`` (a bad input, a rollout without a scene), ``repeated`` (a rollout id seen before),
    ``unscored`` (a bare trajectory and no ground truth yet). ``episode``: whether the episode ended (the node asks
    for the next scene: always after ``executed``, after a failed rollout when it is configured to).
    """

    kind: str
    message: str
    rollout_id: str | None = None
    result: ExecutionResult | None = None
    truth: Truth | None = None
    planned_food: str | None = None
    context_error: float = float("nan")
    episode: bool = False

    @property
    def failed(self) -> bool:
        return self.kind in ("refused", "dropped")


@dataclass
class _Job:
    rollout_id: str
    context: np.ndarray
    trajectory: Trajectory
    planned_food: str | None
    deadline: float


def trajectory_key(names: Sequence[str], times: np.ndarray, positions: np.ndarray) -> str:
    """Content key of a trajectory (joint names, times (T,), positions (T, n)), to recognise a rollout's."""
    h = hashlib.sha1()
    h.update("\0".join(names).encode())
    h.update(np.ascontiguousarray(times, float).tobytes())
    h.update(np.ascontiguousarray(positions, float).tobytes())
    return h.hexdigest()


def _key(traj: Trajectory) -> str:
    return trajectory_key(traj.joint_names, traj.times, traj.positions)


def context_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |difference| over the object coordinates of two feeding contexts (m)."""
    return float(np.max(np.abs(np.asarray(a)[:N_OBJECT_COORDS] - np.asarray(b)[:N_OBJECT_COORDS])))


class SceneHistory:
    """The last ``maxlen`` distinct ground-truth scenes, newest last."""

    def __init__(self, maxlen: int = 50) -> None:
        self.truths: deque[Truth] = deque(maxlen=int(maxlen))

    def __len__(self) -> int:
        return len(self.truths)

    @property
    def newest(self) -> Truth | None:
        return self.truths[-1] if self.truths else None

    def add(self, truth: Truth) -> bool:
        """Keep ``truth`` unless it repeats the newest scene; returns whether it was added."""
        if self.truths and np.array_equal(self.truths[-1].values, truth.values):
            return False
        self.truths.append(truth)
        return True

    def match(self, context: np.ndarray, tolerance: float) -> Truth | None:
        """The newest scene within ``tolerance`` of ``context`` with the same choice (tolerance <= 0, or a context
        without the object coordinates: the newest scene); None when there is none."""
        if not self.truths:
            return None
        if tolerance <= 0.0 or len(context) < N_OBJECT_COORDS:
            return self.truths[-1]
        for tr in reversed(self.truths):
            same_food = len(context) <= N_OBJECT_COORDS or len(tr.values) <= N_OBJECT_COORDS or \
                tr.values[N_OBJECT_COORDS] == context[N_OBJECT_COORDS]
            if same_food and context_distance(tr.values, context) <= tolerance:
                return tr  # the scene *and the food* the rollout was planned for
        return None

    def nearest_distance(self, context: np.ndarray) -> float | None:
        """Distance of ``context`` to the nearest kept scene (None without scenes or object coordinates)."""
        if not self.truths or len(context) < N_OBJECT_COORDS:
            return None
        return min(context_distance(tr.values, context) for tr in self.truths)


def _arrays(traj: Trajectory) -> tuple:
    """(joint_names, times, positions) of a trajectory, as :meth:`FeedingExecutor.checked` takes them."""
    return traj.joint_names, traj.times, traj.positions


def planned_food(context: np.ndarray) -> str | None:
    """The food a feeding context asks for (None when the context has no valid choice)."""
    if len(context) != len(CONTEXT_NAMES):
        return None
    return FOODS.get(int(round(float(context[-1]))))


class SimExecutor:
    """The simulated arm (module docstring).

    Parameters
    ----------
    feeding : FeedingExecutor
        The robot (with its tool) and the reward.
    settings : ExecutorSettings, optional
        Replace the attribute to change them at run time.
    history : int
        Ground-truth scenes kept for matching.

    Attributes
    ----------
    n_executed, n_refused : int
        Rollouts executed; inputs refused or dropped.
    """

    def __init__(self, feeding: FeedingExecutor, settings: ExecutorSettings | None = None,
                 history: int = 50) -> None:
        self.feeding = feeding
        self.settings = ExecutorSettings() if settings is None else settings
        self.history = SceneHistory(history)
        self.waiting: deque[_Job] = deque()
        self.bare: OrderedDict[str, tuple[float, Trajectory]] = OrderedDict()
        self.rollout_keys: OrderedDict[str, float] = OrderedDict()  # trajectory keys of received rollouts
        self.done_ids: OrderedDict[str, None] = OrderedDict()
        self.n_executed = 0
        self.n_refused = 0

    # ------------------------------------------------------------------ inputs
    def refuse(self, message: str, episode: bool = False, kind: str = "refused") -> Outcome:
        """Count a refused input and say so."""
        self.n_refused += 1
        return Outcome(kind, message, episode=episode)

    def add_truth(self, values: np.ndarray, now: float) -> list[Outcome]:
        """A ground-truth context (7,) of the simulator; then every waiting rollout it matches is executed."""
        values = np.asarray(values, float).reshape(-1)
        try:
            scene, food = scene_from_context(values, float(self.settings.table_z))
        except DrgmmInputError as exc:
            return [self.refuse(f"ground truth refused: {exc}")]
        self.history.add(Truth(values, scene, food, now))
        return self._run_waiting(now)

    def add_rollout(self, rollout: Rollout, now: float) -> list[Outcome]:
        """A rollout to execute (once per id) in the scene it was planned for."""
        rid = rollout.id
        if rid in self.done_ids:
            return [Outcome("repeated", f"rollout {rid} repeated: executed once already, ignored", rid)]
        try:
            if rollout.trajectory is None:
                raise DrgmmInputError("trajectory has no points")
            self.feeding.checked(*_arrays(rollout.trajectory))
        except DrgmmInputError as exc:
            return [self.refuse(f"rollout {rid} refused: {exc}", episode=True)]
        key = _key(rollout.trajectory)
        self.bare.pop(key, None)
        self.rollout_keys[key] = now
        _trim(self.rollout_keys, MAX_ROLLOUT_KEYS)
        self.done_ids[rid] = None
        _trim(self.done_ids, MAX_DONE_IDS)
        ctx = np.asarray(rollout.context, float).reshape(-1)
        self.waiting.append(_Job(rid, ctx, rollout.trajectory, planned_food(ctx),
                                 now + float(self.settings.scene_timeout)))
        return self._run_waiting(now)

    def add_trajectory(self, traj: Trajectory, now: float) -> list[Outcome]:
        """A trajectory sent to the arm: a rollout's (ignored) or a bare one (scored after ``pair_timeout``)."""
        try:
            self.feeding.checked(*_arrays(traj))
        except DrgmmInputError as exc:
            return [self.refuse(f"trajectory refused: {exc}")]
        key = _key(traj)
        if key not in self.rollout_keys:  # else a rollout's trajectory: executed with the rollout
            self.bare[key] = (now, traj)
            _trim(self.bare, MAX_BARE)
        return []

    def tick(self, now: float) -> list[Outcome]:
        """Deadlines and bare trajectories; forgets rollout keys older than the pairing window."""
        out = self._run_waiting(now) + self._score_bare(now)
        keep = max(2.0 * float(self.settings.pair_timeout), 1.0)
        while self.rollout_keys and now - next(iter(self.rollout_keys.values())) > keep:
            self.rollout_keys.popitem(last=False)
        return out

    # ------------------------------------------------------------------ execution
    def _run_waiting(self, now: float) -> list[Outcome]:
        out: list[Outcome] = []
        keep: deque[_Job] = deque()
        tol = float(self.settings.scene_match_tolerance)
        while self.waiting:
            job = self.waiting.popleft()
            truth = self.history.match(job.context, tol)
            if truth is not None:
                out.append(self._execute(job, truth))
            elif now >= job.deadline:
                out.append(self.refuse(f"rollout {job.rollout_id} dropped after {self.settings.scene_timeout} s: "
                                       f"{self._why_unmatched(job.context)}", episode=True, kind="dropped"))
            else:
                keep.append(job)
        self.waiting = keep
        return out

    def _why_unmatched(self, context: np.ndarray) -> str:
        if not len(self.history):
            return "no ground truth received"
        near = self.history.nearest_distance(context)
        return (f"no ground-truth scene within {self.settings.scene_match_tolerance} m of its context"
                + (f" (nearest {near:.3f} m)" if near is not None else ""))

    def _score(self, truth: Truth, traj: Trajectory) -> ExecutionResult:
        self.feeding.weights = self.settings.weights
        return self.feeding.execute(truth.scene, truth.food, traj.joint_names, traj.times, traj.positions)

    def _execute(self, job: _Job, truth: Truth) -> Outcome:
        try:
            res = self._score(truth, job.trajectory)
        except DrgmmInputError as exc:
            return self.refuse(f"rollout {job.rollout_id} refused: {exc}", episode=True)
        self.n_executed += 1
        err = context_distance(truth.values, job.context) if len(job.context) >= N_OBJECT_COORDS else float("nan")
        return Outcome("executed", f"rollout {job.rollout_id}: reward {res.reward:.4f}", job.rollout_id, res, truth,
                       job.planned_food, err, episode=True)

    def _score_bare(self, now: float) -> list[Outcome]:
        out: list[Outcome] = []
        while self.bare:
            key, (arrived, traj) = next(iter(self.bare.items()))
            if now - arrived < float(self.settings.pair_timeout):
                break
            self.bare.pop(key)
            if not self.settings.score_bare_trajectories:
                continue
            truth = self.history.newest
            if truth is None:
                out.append(Outcome("unscored", "trajectory without a rollout and no ground truth: not scored"))
                continue
            try:
                res = self._score(truth, traj)
            except DrgmmInputError as exc:
                out.append(self.refuse(f"trajectory refused: {exc}"))
                continue
            out.append(Outcome("scored", f"trajectory without a rollout: reward {res.reward:.4f} in the newest "
                               "scene (no reward published: no rollout id)", None, res, truth))
        return out


def _trim(d: OrderedDict, n: int) -> None:
    while len(d) > n:
        d.popitem(last=False)
