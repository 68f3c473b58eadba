"""The simulated arm's scoring: each executed motion (:class:`~drgmm_core.sim.recording.Execution`: the joint
positions the arm actually went through, with their times) is scored in the ground-truth scene its rollout was
planned for, with the reward function its task file names (:mod:`drgmm_core.sim.scoring`) —
the logic of ``executor_sim_node``, without ROS. Generic: what is one task's (its scene, its scoring, its reward's
weights) is reached through the task's reward function; every motion is checked against the robot that runs it
(:class:`~drgmm_core.robot.motion.MotionCheck`).

* **Scene history.** The last ``history`` distinct ground-truth scenes are kept (:class:`SceneHistory`); a rollout
  is scored in the newest one whose measured entries (the task's tag entries) are within ``scene_match_tolerance``
  (max over them) of the rollout's context and whose choices (feeding's food) equal the rollout's, i.e. the scene
  the rollout was planned for even when the simulator has moved on (tolerance 0: always the newest scene).
* **Pairing by content.** The trajectory a rollout carries is also sent to the arm (an action goal or a topic
  message); the execution whose trajectory has the same content (joint names, times, positions:
  :func:`~drgmm_core.sim.recording.trajectory_key`) is that rollout's, in either order: a rollout waits while its
  trajectory executes, an execution that ended waits ``pair_timeout`` s for its rollout.
* **What is scored.** A rollout's executed motion when its execution ended by itself (succeeded, completed, or
  aborted / stopped by a tolerance: the arm really moved so); an execution canceled, preempted or replaced by a new
  trajectory gets no reward (dropped). A rollout whose trajectory does not reach the arm within ``pair_timeout`` s
  is scored on its planned trajectory when ``score_unexecuted_rollouts`` (the status says so), else dropped.
* **Deadlines.** A rollout without a matching scene waits ``scene_timeout`` s from its arrival (and at least until
  its execution ended), then is dropped.
* **Executions without a rollout** (``ros2 action send_goal``, ``ros2 topic pub``) are scored in the newest scene
  ``pair_timeout`` s after they ended when ``score_bare_trajectories`` (no rollout id, so no reward: status and log
  only).

Every input method returns the :class:`Outcome` list of what happened (executed, scored, refused, dropped, ...);
the node turns each into its publications. Times are the caller's clock (seconds).
"""

from __future__ import annotations

from collections import OrderedDict, deque
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import DrgmmInputError
from ..robot.kinematics import RobotModel
from ..robot.learner import Rollout
from ..robot.motion import MotionCheck
from ..robot.trajectory import Trajectory
from ..settings import SettingsTable, setting, settings_class
from ..tasks.task_file import Task
from ..robot.joint_trajectory import ErrorCode
from .recording import Execution, trajectory_key
from .scoring import Score, TrueScene, reward_function, score

MAX_DONE_IDS = 100_000
MAX_KEYS = 10_000
#: how executions end that are scored: the arm moved so by itself (an abort by a tolerance is the motion's failure)
SCORED_STATUSES = ("succeeded", "completed", "aborted", "stopped")


@settings_class
class ExecutorSettings:
    """The run-time settings of the simulated arm's scoring: executor_sim_node's parameters of the same names.

    Attributes
    ----------
    reward : object or None
        The reward function's own settings (:func:`reward_settings`: feeding's ``RewardWeights``, from the node's
        ``w_<term>`` parameters); None: the function's defaults.
    """

    reward: Any = None
    table_z: float = setting(0.0, "Height of the table top in the robot base frame (camera_sim_node and "
                             "executor_sim_node must have the same).", range=(-1.0, 1.0), unit="m")
    scene_match_tolerance: float = setting(0.03, "Largest distance between a rollout's context and a ground-truth "
                                           "scene to score it there (max over the object coordinates); 0 = always "
                                           "the newest scene.", range=(0.0, 10.0), unit="m")
    scene_timeout: float = setting(5.0, "Seconds a rollout waits for a matching ground-truth scene before it is "
                                   "dropped.", range=(0.0, 3600.0), unit="s")
    pair_timeout: float = setting(1.0, "Seconds an execution that ended waits for its rollout, and a rollout for its "
                                  "trajectory to reach the arm.", range=(0.0, 3600.0), unit="s")
    score_bare_trajectories: bool = setting(True, "Score executions that come without a rollout (status and log "
                                            "only: there is no rollout id to reward).")
    score_unexecuted_rollouts: bool = setting(True, "Score a rollout whose trajectory never reached the arm on its "
                                              "planned trajectory (false: it is dropped).")


@dataclass(frozen=True)
class Truth:
    """One ground-truth scene: its context ``values`` (n,), the choices it asks for, its arrival time.

    Attributes
    ----------
    values : (n,) array
        The true context, in the task's order.
    choices : dict of str to str
        Each choice's value name (feeding: ``{"food": "soup"}``).
    received : float
        Arrival time (s).
    """

    values: np.ndarray
    choices: dict
    received: float


@dataclass(frozen=True)
class Outcome:
    """What happened to an input.

    ``kind``: ``executed`` (a rollout: publish its reward), ``scored`` (an execution without a rollout),
    ``refused`` / ``dropped`` (a bad input, a rollout without a scene or whose execution was canceled),
    ``repeated`` (a rollout id seen before, or its trajectory executed again), ``unscored`` (an execution without
    a rollout and no ground truth yet). ``execution``: the executed motion scored (None: the planned trajectory
    was, or nothing). ``episode``: whether the episode ended (the node asks for the next scene: always after
    ``executed``, after a failed rollout when it is configured to).

    Attributes
    ----------
    kind : str
    message : str
        One line.
    rollout_id : str or None
    result : Score or None
        The score, when something was scored.
    truth : Truth or None
        The scene it was scored in.
    planned : dict of str to str
        The choices the rollout's context asked for (empty: none, or not valid codes).
    context_error : float
        Distance of the rollout's context to its scene over the measured entries (nan: none).
    episode : bool
    execution : Execution or None
    """

    kind: str
    message: str
    rollout_id: str | None = None
    result: Score | None = None
    truth: Truth | None = None
    planned: dict = field(default_factory=dict)
    context_error: float = float("nan")
    episode: bool = False
    execution: Execution | None = None

    @property
    def failed(self) -> bool:
        """Whether the input was refused or dropped."""
        return self.kind in ("refused", "dropped")


@dataclass
class _Job:
    rollout_id: str
    context: np.ndarray
    trajectory: Trajectory
    planned: dict
    key: str
    arrived: float
    deadline: float
    execution: Execution | None = None
    unexecuted: bool = False  # no execution came: the planned trajectory is scored


def _key(traj: Trajectory) -> str:
    return trajectory_key(traj.joint_names, traj.times, traj.positions)


def context_distance(a: np.ndarray, b: np.ndarray, measured: Sequence[int]) -> float:
    """Largest |difference| of two contexts over their measured entries (the task's tag entries).

    Parameters
    ----------
    a, b : (n,) array
        Contexts.
    measured : sequence of int
        The indices compared.

    Returns
    -------
    float
    """
    i = list(measured)
    return float(np.max(np.abs(np.asarray(a, float)[i] - np.asarray(b, float)[i]))) if i else 0.0


class SceneHistory:
    """The last ``maxlen`` distinct ground-truth scenes of a task, newest last.

    Parameters
    ----------
    task : Task
        The task whose contexts they are: which entries are measured, which are choices.
    maxlen : int
        Scenes kept.
    """

    def __init__(self, task: Task, maxlen: int = 50) -> None:
        self.truths: deque[Truth] = deque(maxlen=int(maxlen))
        self.task = task
        self.measured = tuple(i for i, e in enumerate(self.task.entries) if e.choice is None)
        self.choice_index = tuple(i for i, e in enumerate(self.task.entries) if e.choice is not None)

    def __len__(self) -> int:
        return len(self.truths)

    @property
    def newest(self) -> Truth | None:
        """The newest scene (None: none yet)."""
        return self.truths[-1] if self.truths else None

    def add(self, truth: Truth) -> bool:
        """Keep ``truth`` unless it repeats the newest scene; returns whether it was added.

        Parameters
        ----------
        truth : Truth
            A ground-truth scene.

        Returns
        -------
        bool
        """
        if self.truths and np.array_equal(self.truths[-1].values, truth.values):
            return False
        self.truths.append(truth)
        return True

    def match(self, context: np.ndarray, tolerance: float) -> Truth | None:
        """The newest scene within ``tolerance`` of ``context`` with the same choices (tolerance <= 0, or a
        context of another length: the newest scene); None when there is none.

        Parameters
        ----------
        context : (n,) array
            A rollout's context.
        tolerance : float
            Largest distance over the measured entries.

        Returns
        -------
        Truth or None
        """
        if not self.truths:
            return None
        if tolerance <= 0.0 or len(context) != len(self.task.entries):
            return self.truths[-1]
        for tr in reversed(self.truths):
            same_choices = all(tr.values[i] == context[i] for i in self.choice_index)
            if same_choices and context_distance(tr.values, context, self.measured) <= tolerance:
                return tr  # the scene *and the choices* the rollout was planned for
        return None

    def nearest_distance(self, context: np.ndarray) -> float | None:
        """Distance of ``context`` to the nearest kept scene (None without scenes, or for another length).

        Parameters
        ----------
        context : (n,) array
            A rollout's context.

        Returns
        -------
        float or None
        """
        if not self.truths or len(context) != len(self.task.entries):
            return None
        return min(context_distance(tr.values, context, self.measured) for tr in self.truths)


def choices_of(task: Task, context: np.ndarray) -> dict[str, str]:
    """The choices a context asks for, by value name (empty when it has the wrong length or a code is none).

    Parameters
    ----------
    task : Task
    context : (n,) array

    Returns
    -------
    dict of str to str
    """
    if len(context) != len(task.entries):
        return {}
    out = {}
    for e, v in zip(task.entries, context):
        if e.choice is not None:
            names = [k for k, c in task.choices[e.choice].codes.items() if c == float(v)]
            if not names:
                return {}
            out[e.choice] = names[0]
    return out


def checked_truth(task: Task, values: np.ndarray) -> dict[str, str]:
    """A ground-truth context checked against its task: its length, finite values, each choice one of its codes.

    Parameters
    ----------
    task : Task
    values : (n,) array

    Returns
    -------
    dict of str to str
        The choices it asks for.
    """
    names = task.context_names
    if len(values) != len(names):
        raise DrgmmInputError(f"a {task.name} context has {len(names)} values ({', '.join(names)}), got "
                              f"{len(values)}")
    if not np.all(np.isfinite(values)):
        raise DrgmmInputError(f"{task.name} context contains NaN or infinite values")
    for e, v in zip(task.entries, values):
        if e.choice is not None and float(v) not in task.choices[e.choice].codes.values():
            codes = task.choices[e.choice].codes
            raise DrgmmInputError(f"{e.choice} choice must be "
                                  f"{' or '.join(f'{c:g} ({k})' for k, c in codes.items())}, got {v}")
    return choices_of(task, values)


def reward_table(function: Callable) -> SettingsTable:
    """The settings a reward function declares (its ``settings`` class's table; feeding's ``w_<term>`` weights):
    the simulated executor's parameters for that reward; empty for a function that declares none.

    Parameters
    ----------
    function : callable
        The reward function (:func:`~drgmm_core.sim.scoring.reward_function`).

    Returns
    -------
    SettingsTable
    """
    cls = getattr(function, "settings", None)
    return SettingsTable("reward", list(cls.TABLE) if cls is not None else [])


def reward_settings(function: Callable, values: Mapping[str, Any] | Callable[[str], Any]) -> Any:
    """The settings a reward function declares, built from ``values``: its ``settings`` attribute, a settings class
    (:func:`~drgmm_core.settings.settings_class`; feeding's ``RewardWeights``), filled from ``values`` by its
    table's names (the simulated executor's parameters of those names); None for a function that declares none.

    Parameters
    ----------
    function : callable
        The reward function (:func:`~drgmm_core.sim.scoring.reward_function`).
    values : mapping of str to Any, or callable
        Name -> value (a callable: ``values(name)``).

    Returns
    -------
    object or None
    """
    cls = getattr(function, "settings", None)
    if cls is None:
        return None
    get = values if callable(values) else values.__getitem__
    return cls(**{name: get(name) for name in cls.TABLE.names})


def _arrays(traj: Trajectory) -> tuple:
    """(joint_names, times, positions) of a trajectory, as :meth:`MotionCheck.checked` takes them."""
    return traj.joint_names, traj.times, traj.positions


def describe(execution: Execution) -> str:
    """One line on an execution: source, how it ended, how many cycles over how long.

    Parameters
    ----------
    execution : Execution
        An ended execution.

    Returns
    -------
    str
    """
    m = execution.motion
    span = f"{len(m.times)} samples over {m.duration:.2f} s" if m is not None else "no samples"
    code = f", error {execution.error_code}" if execution.error_code else ""
    return f"{execution.source} trajectory {execution.status}{code}, {span}"


def _unscorable(execution: Execution) -> str | None:
    """Why an execution gets no reward (None: it is scored)."""
    if execution.motion is None:
        return "its execution ran no control cycle: no reward"
    preempted = execution.status == "aborted" and execution.error_code == ErrorCode.INVALID_GOAL
    if execution.status not in SCORED_STATUSES or preempted:
        return f"its execution was {'preempted' if preempted else execution.status}: no reward"
    return None


class SimExecutor:
    """The simulated arm's scoring (module docstring).

    Parameters
    ----------
    robot : RobotModel
        The robot that executes the motions (with its tool: the frame the policy controls): every rollout's
        trajectory and executed motion is checked against it, and the reward function is given it.
    task : Task
        The task: its context and the reward function it names (:func:`~drgmm_core.sim.scoring.reward_function`;
        a TaskFileError line when it does not resolve).
    settings : ExecutorSettings, optional
        Replace the attribute to change them at run time.
    history : int
        Ground-truth scenes kept for matching.

    Attributes
    ----------
    n_executed, n_refused : int
        Rollouts scored; inputs refused or dropped.
    """

    def __init__(self, robot: RobotModel, task: Task, settings: ExecutorSettings | None = None,
                 history: int = 50) -> None:
        self.robot = robot
        self.motions = MotionCheck(robot)
        self.settings = ExecutorSettings() if settings is None else settings
        self.task = task
        self.reward = reward_function(self.task)
        self.history = SceneHistory(self.task, history)
        self.waiting: deque[_Job] = deque()
        self.running: OrderedDict[str, float] = OrderedDict()  # keys of the trajectories executing now
        self.ended: OrderedDict[str, tuple[float, Execution]] = OrderedDict()  # executions waiting for a rollout
        self.scored_keys: OrderedDict[str, str] = OrderedDict()  # trajectory key -> id of the rollout it scored
        self.done_ids: OrderedDict[str, None] = OrderedDict()
        self.n_executed = 0
        self.n_refused = 0

    # ------------------------------------------------------------------ inputs
    def refuse(self, message: str, episode: bool = False, kind: str = "refused") -> Outcome:
        """Count a refused input and say so.

        Parameters
        ----------
        message : str
            One line.
        episode : bool
            Whether the episode ends.
        kind : str
            The outcome's kind.

        Returns
        -------
        Outcome
        """
        self.n_refused += 1
        return Outcome(kind, message, episode=episode)

    def add_truth(self, values: np.ndarray, now: float) -> list[Outcome]:
        """A ground-truth context (n,) of the simulator; then every waiting rollout it completes is scored.

        Parameters
        ----------
        values : (n,) array
            The ground-truth context.
        now : float
            The clock's time (s).

        Returns
        -------
        list of Outcome
        """
        values = np.asarray(values, float).reshape(-1)
        try:
            choices = checked_truth(self.task, values)
        except DrgmmInputError as exc:
            return [self.refuse(f"ground truth refused: {exc}")]
        self.history.add(Truth(values, choices, now))
        return self._run_waiting(now)

    def add_rollout(self, rollout: Rollout, now: float) -> list[Outcome]:
        """A rollout to score (once per id) on its trajectory's execution, in the scene it was planned for.

        Parameters
        ----------
        rollout : Rollout
            The rollout.
        now : float
            The clock's time (s).

        Returns
        -------
        list of Outcome
        """
        rid = rollout.id
        if rid in self.done_ids:
            return [Outcome("repeated", f"rollout {rid} repeated: scored once already, ignored", rid)]
        try:
            if rollout.trajectory is None:
                raise DrgmmInputError("trajectory has no points")
            self.motions.checked(*_arrays(rollout.trajectory))
        except DrgmmInputError as exc:
            return [self.refuse(f"rollout {rid} refused: {exc}", episode=True)]
        self.done_ids[rid] = None
        _trim(self.done_ids, MAX_DONE_IDS)
        ctx = np.asarray(rollout.context, float).reshape(-1)
        self.waiting.append(_Job(rid, ctx, rollout.trajectory, choices_of(self.task, ctx), _key(rollout.trajectory), now,
                                 now + float(self.settings.scene_timeout)))
        return self._run_waiting(now)

    def started(self, key: str | None, now: float) -> None:
        """The arm started executing a trajectory of content ``key`` (a rollout of that key waits for its end).

        Parameters
        ----------
        key : str or None
            :func:`~drgmm_core.sim.recording.trajectory_key` of the trajectory.
        now : float
            The clock's time (s).
        """
        if key is not None:
            self.running[key] = now
            _trim(self.running, MAX_KEYS)

    def add_execution(self, execution: Execution, now: float) -> list[Outcome]:
        """An execution ended: it goes to its rollout (waiting or still to come), or is scored bare later.

        Parameters
        ----------
        execution : Execution
            The ended execution.
        now : float
            The clock's time (s).

        Returns
        -------
        list of Outcome
        """
        key = execution.key
        if key is not None:
            self.running.pop(key, None)
        if key is not None and key in self.scored_keys:
            return [Outcome("repeated", f"{describe(execution)}: the trajectory of rollout {self.scored_keys[key]}, "
                            "already scored, not scored again", self.scored_keys[key])]
        self.ended[key or f"<no key {now}>"] = (now, execution)
        _trim(self.ended, MAX_KEYS)
        return self._run_waiting(now)

    def tick(self, now: float) -> list[Outcome]:
        """Deadlines, executions without a rollout, rollouts whose trajectory never reached the arm.

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        list of Outcome
        """
        return self._run_waiting(now) + self._score_bare(now)

    # ------------------------------------------------------------------ pairing and scoring
    def _pair(self, job: _Job, now: float) -> bool:
        """Give ``job`` its execution (or decide it has none); False while it must wait for one."""
        if job.execution is not None or job.unexecuted:
            return True
        if job.key in self.ended:
            job.execution = self.ended.pop(job.key)[1]
            return True
        if job.key in self.running:
            return False
        if now - job.arrived >= float(self.settings.pair_timeout):
            job.unexecuted = True
            return True
        return False

    def _run_waiting(self, now: float) -> list[Outcome]:
        out: list[Outcome] = []
        keep: deque[_Job] = deque()
        tol = float(self.settings.scene_match_tolerance)
        while self.waiting:
            job = self.waiting.popleft()
            if not self._pair(job, now):
                keep.append(job)
                continue
            why = self._not_scored(job)
            truth = self.history.match(job.context, tol) if why is None else None
            if why is not None:
                out.append(self.refuse(f"rollout {job.rollout_id} dropped: {why}", episode=True, kind="dropped"))
            elif truth is not None:
                out.append(self._execute(job, truth))
            elif now >= job.deadline:
                out.append(self.refuse(f"rollout {job.rollout_id} dropped after {self.settings.scene_timeout} s: "
                                       f"{self._why_unmatched(job.context)}", episode=True, kind="dropped"))
            else:
                keep.append(job)
        self.waiting = keep
        return out

    def _not_scored(self, job: _Job) -> str | None:
        if job.unexecuted and not self.settings.score_unexecuted_rollouts:
            return f"its trajectory did not reach the arm within {self.settings.pair_timeout} s"
        return _unscorable(job.execution) if job.execution is not None else None

    def _why_unmatched(self, context: np.ndarray) -> str:
        if not len(self.history):
            return "no ground truth received"
        near = self.history.nearest_distance(context)
        return (f"no ground-truth scene within {self.settings.scene_match_tolerance} m of its context"
                + (f" (nearest {near:.3f} m)" if near is not None else ""))

    def true_scene(self, truth: Truth) -> TrueScene:
        """The scene a reward function is given for ``truth``.

        Parameters
        ----------
        truth : Truth

        Returns
        -------
        TrueScene
        """
        return TrueScene(self.task, truth.values, self.robot, self.settings)

    def _score(self, truth: Truth, traj: Trajectory) -> Score:
        self.motions.checked(*_arrays(traj))
        return score(self.reward, self.true_scene(truth), traj)

    def _execute(self, job: _Job, truth: Truth) -> Outcome:
        exe = job.execution
        motion = exe.motion if exe is not None else job.trajectory
        what = describe(exe) if exe is not None else "planned trajectory: it did not reach the arm"
        try:
            res = self._score(truth, motion)
        except DrgmmInputError as exc:
            return self.refuse(f"rollout {job.rollout_id} refused: {exc} ({what})", episode=True)
        self.n_executed += 1
        self.scored_keys[job.key] = job.rollout_id
        _trim(self.scored_keys, MAX_KEYS)
        err = context_distance(truth.values, job.context, self.history.measured) \
            if len(job.context) == len(truth.values) else float("nan")
        return Outcome("executed", f"rollout {job.rollout_id}: reward {res.reward:.4f} ({what})", job.rollout_id,
                       res, truth, job.planned, err, episode=True, execution=exe)

    def _score_bare(self, now: float) -> list[Outcome]:
        out: list[Outcome] = []
        while self.ended:
            key, (ended, exe) = next(iter(self.ended.items()))
            if now - ended < float(self.settings.pair_timeout):
                break
            self.ended.pop(key)
            if not self.settings.score_bare_trajectories or _unscorable(exe) is not None:
                continue
            truth = self.history.newest
            if truth is None:
                out.append(Outcome("unscored", f"{describe(exe)} without a rollout and no ground truth: not scored",
                                   execution=exe))
                continue
            try:
                res = self._score(truth, exe.motion)
            except DrgmmInputError as exc:
                out.append(self.refuse(f"execution without a rollout refused: {exc} ({describe(exe)})"))
                continue
            out.append(Outcome("scored", f"{describe(exe)} without a rollout: reward {res.reward:.4f} in the "
                               "newest scene (no reward published: no rollout id)", None, res, truth,
                               execution=exe))
        return out


def _trim(d: OrderedDict, n: int) -> None:
    while len(d) > n:
        d.popitem(last=False)
