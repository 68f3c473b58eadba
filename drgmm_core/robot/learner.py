"""The learner of Algorithm 1 as a crash-safe state machine (ROS-free; the learner node is a thin shell on it).

Rollouts (context, latent, component, ...) and rewards (rollout id, reward) arrive in any order. Each is appended
to a journal (one JSON object per line, flushed and fsync'ed) *before* it counts, so whatever was acknowledged
survives a SIGKILL. Every ``batch_size`` rewarded rollouts, the learner runs one policy update (REPS +
iterative RWR-GMM, ``DrGmmModel.update``; ``reps="per_component"`` credits each rollout to the component that
produced it, -1 = unknown: the model's most probable one), writes the new model atomically as
``model_v{version}.npz``, and only then journals the update with the ids it consumed. On restart the journal is
replayed: pending rollouts and rewards come back; an update that was computed but not journaled is simply
computed again from the same data (deterministic, same version number, same file name).

With ``credit="terms"`` an update credits each reward term to the part of the motion it measured
(``DrGmmModel.update``, :mod:`drgmm_core.model.credit`): rewards then carry their terms and rollouts their motion
times (to the microsecond); a batch in which a reward has no terms is credited by episode (the model's
``provenance_`` names a credit by terms only where it was used).

Journal records: ``{"type": "rollout", "id", "context", "latent", "component", "model_version"[, "motion_times"]
[, "stamp"]}``, ``{"type": "reward", "rollout_id", "reward"[, "terms": [[name, value, start, end, feature], ...]]
[, "stamp"]}`` (stamp: when the policy made the rollout / the reward was made, s; absent when not stamped),
``{"type": "update", "version", "path", "consumed": [...], "sha256"}`` (sha256: of the model file written; a
restart refuses a file that differs from it).
A torn last line (a crash in the middle of a write) is dropped and cut off when the journal is reopened.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, NamedTuple

import numpy as np

from ..errors import DrgmmInputError, ModelFormatError
from ..model.credit import RewardTerm, check_terms
from ..model.drgmm import DrGmmModel, UpdateSettings
from ..settings import setting, settings_class, shared
from ..model.fileio import atomic_write_text
from .trajectory import Trajectory

#: the motion times are kept (journal and memory alike) to the microsecond
MOTION_TIME_DECIMALS = 6


class Journal:
    """Append-only JSON-lines file with fsync after every record.

    The journal is not held in memory: :meth:`replay` streams its records from the file (one line at a time),
    so opening and replaying a journal of any length needs the memory of one record.

    Parameters
    ----------
    path : str or PathLike
        The journal file (created with its folder if missing; a torn last line is cut).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._repair()
        self._fh = open(self.path, "a", encoding="utf-8")

    def _repair(self) -> None:
        """Cut a torn last line (everything after the last newline: a crash in the middle of a write), reading
        the file's end only."""
        if not self.path.exists():
            return
        with open(self.path, "r+b") as fh:
            size = fh.seek(0, os.SEEK_END)
            good_end, pos = 0, size
            while pos > 0:
                step = min(1 << 16, pos)
                pos -= step
                fh.seek(pos)
                k = fh.read(step).rfind(b"\n")
                if k >= 0:
                    good_end = pos + k + 1
                    break
            if good_end < size:
                fh.truncate(good_end)
                fh.flush()
                os.fsync(fh.fileno())

    def replay(self) -> Iterator[dict[str, Any]]:
        """The records in the order they were appended, read from the file as they are consumed (a damaged line,
        which fsync'ed appends should never leave, is skipped).

        Yields
        ------
        dict
            One record.
        """
        with open(self.path, "rb") as fh:
            for line in fh:
                if not line.strip():
                    continue
                try:
                    rec = json.loads(line)
                except ValueError:
                    continue
                if isinstance(rec, dict):
                    yield rec

    @property
    def records(self) -> list[dict[str, Any]]:
        """Every record, read from the file now (for tools and tests; the learner streams :meth:`replay`)."""
        return list(self.replay())

    def append(self, record: dict[str, Any]) -> None:
        """Append one record and fsync it.

        Parameters
        ----------
        record : dict
            JSON-serialisable (no NaN).
        """
        self._fh.write(json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        """Close the file."""
        self._fh.close()


@dataclass
class Rollout:
    """One execution of the policy, what the learner needs to learn from its reward.

    Parameters
    ----------
    id : str
        Unique id; the reward of the rollout names it.
    context : array (n_s,)
        The context s the policy acted in.
    latent : array (M,)
        The latent sample nu the trajectory was decoded from.
    component : int
        The GMM component k that produced it (-1: unknown).
    model_version : int
        Version of the model that acted.
    context_names : tuple of str
        Names of the context values (empty: the model's order, unchecked).
    responsibilities : array (K,) or (0,)
        The GMR responsibilities h_k(s) of the context (empty: not given).
    trajectory : Trajectory or None
        The joint trajectory that was sent to the arm (not journaled: the learner does not need it).
    motion_times : array (T,) or (0,)
        The times (s from the trajectory's first point) of the decoded motion's points, in phase order (empty:
        unknown); credit by terms maps the terms' times to the motion's phase with them.
    stamp : float
        When the policy made it (s, its message's header stamp; 0: not stamped).
    """

    id: str
    context: np.ndarray
    latent: np.ndarray
    component: int = -1
    model_version: int = 0
    context_names: tuple[str, ...] = ()
    responsibilities: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trajectory: Trajectory | None = field(default=None, repr=False)
    motion_times: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    stamp: float = 0.0


class Reward(NamedTuple):
    """The reward of one rollout (higher is better), optionally its terms (summing to it), and when it was made
    (``stamp``, s; 0: not stamped).

    Attributes
    ----------
    rollout_id : str
        The rollout rewarded.
    reward : float
        Its reward.
    terms : tuple of RewardTerm
        Its terms.
    stamp : float
        When it was made (s).
    """

    rollout_id: str
    reward: float
    terms: tuple[RewardTerm, ...] = ()
    stamp: float = 0.0


@dataclass
class UpdateResult:
    """A model version: ``version``, its file ``path`` (None: announced without one), the ``n_rollouts`` and their
    ``mean_reward`` that made it (0 and 0.0 for a start model), the ``model`` itself when it is at hand (None when
    read from a message), the file's ``sha256`` (hex) and ``size`` (bytes; "" and 0: not known), its bytes ``data``
    (b"": not at hand) and when it was announced (``stamp``, s; 0: not stamped).

    Attributes
    ----------
    version : int
    path : Path or None
    n_rollouts : int
    mean_reward : float
    model : DrGmmModel or None
    sha256 : str
    size : int
    data : bytes
    stamp : float
    """

    version: int
    path: Path | None
    n_rollouts: int
    mean_reward: float
    model: DrGmmModel | None = field(default=None, repr=False)
    sha256: str = ""
    size: int = 0
    data: bytes = field(default=b"", repr=False)
    stamp: float = 0.0


@settings_class(rules=UpdateSettings.TABLE.rules)
class LearnerSettings:
    """Settings of :class:`Learner` (``LearnerSettings.TABLE``): the batch size and the update's options
    (:class:`~drgmm_core.model.drgmm.UpdateSettings`' own declarations)."""

    batch_size: int = setting(10, "Rewarded rollouts per policy update.", range=(1, 100000))
    forgetting: float = shared(UpdateSettings, "forgetting")
    epsilon: float = shared(UpdateSettings, "epsilon")
    reps: str = shared(UpdateSettings, "reps")
    scope: str = shared(UpdateSettings, "scope")
    credit: str = shared(UpdateSettings, "credit")


_DEFAULTS = LearnerSettings()


class Learner:
    """Pairs rollouts with rewards and updates the model every ``batch_size`` rewarded rollouts.

    Parameters
    ----------
    model_path : path
        The starting model (version 0 unless the file says otherwise).
    out_dir : path
        Where the journal (``journal.jsonl``) and the versioned models ``model_v{N}.npz`` live; reusing it
        resumes after a restart.
    batch_size, forgetting, epsilon, reps, scope, credit
        :class:`LearnerSettings` (checked there): rewarded rollouts per update and the update's options.

    Attributes
    ----------
    model : DrGmmModel
        The current model; ``version`` its version, ``model_path`` its file.
    rollouts : dict of str to Rollout
        Journaled rollouts not used by an update yet, by id (context, latent, component, model_version).
    rewards : dict of str to float
        Journaled rewards not used by an update yet, by rollout id.
    terms : dict of str to tuple of RewardTerm
        Their terms, for the rewards that had terms.
    consumed : set of str
        Ids used by an update already (their rollouts and rewards are dropped from memory; the ids stay, so that
        a repeated id is still recognised).

    Notes
    -----
    Memory is what the learner keeps — the data waiting for an update and one id per consumed rollout — not the
    length of the run: the journal is streamed at start (:meth:`Journal.replay`), an update drops the rollouts
    and rewards it consumed.
    """

    def __init__(self, model_path: str | os.PathLike, out_dir: str | os.PathLike,
                 batch_size: int = _DEFAULTS.batch_size, forgetting: float = _DEFAULTS.forgetting,
                 epsilon: float = _DEFAULTS.epsilon, reps: str = _DEFAULTS.reps, scope: str = _DEFAULTS.scope,
                 credit: str = _DEFAULTS.credit) -> None:
        self.settings = LearnerSettings(batch_size=batch_size, forgetting=forgetting, epsilon=epsilon, reps=reps,
                                        scope=scope, credit=credit)
        self.reps = self.settings.reps
        self.scope = self.settings.scope
        self.credit = self.settings.credit
        self.batch_size = self.settings.batch_size
        self.forgetting = self.settings.forgetting
        self.epsilon = self.settings.epsilon
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.journal = Journal(self.out_dir / "journal.jsonl")
        self.rollouts: dict[str, Rollout] = {}
        self.rewards: dict[str, float] = {}
        self.terms: dict[str, tuple[RewardTerm, ...]] = {}
        self.consumed: set[str] = set()
        self._n_rollouts = 0  # journaled, consumed ones included
        self._n_rewards = 0
        self.model_path = Path(model_path)
        self.model = DrGmmModel.load(self.model_path)
        self._replay()

    # ------------------------------------------------------------------ state
    def _replay(self) -> None:
        """Rebuild the state from the journal in one streamed pass: an update record drops the rollouts and
        rewards it consumed (they precede it in the journal), so memory never holds more than the run's pending
        data."""
        last_update = None
        rollouts, rewards, consumed = self.rollouts, self.rewards, self.consumed
        for rec in self.journal.replay():
            kind = rec.get("type")
            if kind == "rollout":
                rid = rec["id"]
                if rid in rollouts or rid in consumed:
                    continue
                rollouts[rid] = Rollout(rid, np.asarray(rec["context"], float), np.asarray(rec["latent"], float),
                                        int(rec.get("component", -1)), int(rec.get("model_version", 0)),
                                        motion_times=np.asarray(rec.get("motion_times", []), float),
                                        stamp=float(rec.get("stamp", 0.0)))
                self._n_rollouts += 1
            elif kind == "reward":
                rid = rec["rollout_id"]
                if rid in rewards or rid in consumed:
                    continue
                rewards[rid] = float(rec["reward"])
                if rec.get("terms"):
                    self.terms[rid] = tuple(RewardTerm.from_list(t) for t in rec["terms"])
                self._n_rewards += 1
            elif kind == "update":
                ids = rec["consumed"]
                consumed.update(ids)
                for rid in ids:
                    rollouts.pop(rid, None)
                    rewards.pop(rid, None)
                    self.terms.pop(rid, None)
                self.model_path = Path(rec["path"])
                last_update = rec
        if last_update is not None:
            # the journal says this model is current: without it the learner would silently go on from an older
            # one (and write a different model under a version number already announced)
            if not self.model_path.exists():
                raise ModelFormatError(f"journal {self.journal.path}: the model of update v{last_update['version']}"
                                       f" ({self.model_path}) is missing; restore it or use a new out_dir")
            if last_update.get("sha256") and file_sha256(self.model_path) != last_update["sha256"]:
                raise ModelFormatError(f"journal {self.journal.path}: {self.model_path} is not the file of update "
                                       f"v{last_update['version']} (its sha256 differs from the journal's); restore "
                                       "it or use a new out_dir")
            self.model = DrGmmModel.load(self.model_path)
            if int(self.model.version_) != int(last_update["version"]):
                raise ModelFormatError(f"journal {self.journal.path}: {self.model_path} holds model version "
                                       f"{self.model.version_}, the journal expects v{last_update['version']}")

    @property
    def version(self) -> int:
        """Version of the current model."""
        return int(self.model.version_)

    def ready(self) -> list[str]:
        """Ids of rewarded rollouts not yet used by an update, in arrival order.

        Returns
        -------
        list of str
        """
        return [rid for rid in self.rollouts if rid in self.rewards and rid not in self.consumed]

    @property
    def pending(self) -> int:
        """Number of rewarded rollouts waiting for an update."""
        return len(self.ready())

    def current(self) -> UpdateResult:
        """The current model as an announcement: version, resolved path, the file's bytes and sha256 (read now)
        and, for an updated model, the rollouts and the mean reward of its last update (what its file says); 0 and
        0.0 for version 0.

        Returns
        -------
        UpdateResult
        """
        m = self.model
        n, mean = 0, 0.0
        if self.version > 0:
            n = int(m.provenance_.get("n_rollouts", 0))
            mean = float((getattr(m, "last_update_", None) or {}).get("mean_reward", 0.0))
        path = Path(self.model_path).resolve()
        data = path.read_bytes()
        return UpdateResult(self.version, path, n, mean if math.isfinite(mean) else 0.0, m, sha256_hex(data),
                            len(data), data)

    def counts(self) -> dict[str, int]:
        """Bookkeeping for a status: rollouts, rewards, unpaired of each, consumed, pending.

        Returns
        -------
        dict of str to int
        """
        return {"pending": self.pending, "rollouts": self._n_rollouts, "rewards": self._n_rewards,
                "unpaired_rollouts": sum(1 for r in self.rollouts if r not in self.rewards),
                "unpaired_rewards": sum(1 for r in self.rewards if r not in self.rollouts),
                "consumed": len(self.consumed)}

    # ------------------------------------------------------------------ input
    def check_rollout(self, rollout: Rollout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every check a rollout must pass against the current model.

        Parameters
        ----------
        rollout : Rollout

        Returns
        -------
        context : array (n_s,)
        latent : array (M,)
        motion_times : array (T,) or (0,)

        Raises
        ------
        DrgmmInputError
            Empty id; context or latent sizes other than the model's; NaN or infinite values; context names other
            than the model's (when given); a component that is not one of the model's K (or -1); weights that are
            neither empty nor K values, or not finite; motion times that are not finite and increasing.
        """
        m = self.model
        rid = rollout.id
        ctx = np.asarray(rollout.context, float).reshape(-1)
        lat = np.asarray(rollout.latent, float).reshape(-1)
        w = np.asarray(rollout.responsibilities, float).reshape(-1)
        if not rid:
            raise DrgmmInputError("rollout id is empty")
        if len(ctx) != m.n_context_ or len(lat) != m.n_latent_:
            raise DrgmmInputError(f"rollout {rid}: context/latent sizes {len(ctx)}/{len(lat)} do not match "
                                  f"the model ({m.n_context_}/{m.n_latent_})")
        if not (np.all(np.isfinite(ctx)) and np.all(np.isfinite(lat)) and np.all(np.isfinite(w))):
            raise DrgmmInputError(f"rollout {rid}: NaN or infinite values")
        names = list(rollout.context_names)
        if names and names != list(m.context_names_):
            raise DrgmmInputError(f"rollout {rid}: context names {names} differ from the model's "
                                  f"{list(m.context_names_)}")
        k = int(m.gmm_.n_components)
        if not -1 <= int(rollout.component) < k:
            raise DrgmmInputError(f"rollout {rid}: component {rollout.component} is not one of the model's {k} "
                                  "(or -1)")
        if len(w) not in (0, k):
            raise DrgmmInputError(f"rollout {rid}: {len(w)} responsibilities for {k} components")
        mt = np.asarray(rollout.motion_times, float).reshape(-1)
        if not np.all(np.isfinite(mt)) or np.any(np.diff(mt) <= 0):
            raise DrgmmInputError(f"rollout {rid}: motion times must be finite and strictly increasing")
        return ctx, lat, mt

    def add_rollout(self, rollout: Rollout) -> bool:
        """Validate (:meth:`check_rollout`) and journal a rollout (then it counts).

        Parameters
        ----------
        rollout : Rollout
            The rollout.

        Returns
        -------
        bool
            True when journaled; False when its id was known already, pending or used by an update (the first
            one is kept).
        """
        ctx, lat, mt = self.check_rollout(rollout)
        if rollout.id in self.rollouts or rollout.id in self.consumed:
            return False
        short = np.round(mt, MOTION_TIME_DECIMALS)  # microseconds: a third of the journal line, the same phases
        if np.all(np.diff(short) > 0):
            mt = short
        rec = {"type": "rollout", "id": rollout.id, "context": ctx.tolist(), "latent": lat.tolist(),
               "component": int(rollout.component), "model_version": int(rollout.model_version)}
        if len(mt):
            rec["motion_times"] = mt.tolist()
        stamp = _stamp(rollout.stamp)
        if stamp:
            rec["stamp"] = stamp
        self.journal.append(rec)
        self.rollouts[rollout.id] = Rollout(rollout.id, ctx, lat, int(rollout.component),
                                            int(rollout.model_version), motion_times=mt, stamp=stamp)
        self._n_rollouts += 1
        return True

    def add_reward(self, rollout_id: str, reward: float, terms=(), stamp: float = 0.0) -> bool:
        """Validate and journal a reward, its terms and its stamp (then it counts). It may arrive before its
        rollout.

        The terms (:class:`~drgmm_core.model.credit.RewardTerm`, optional) must sum to the reward; ``stamp`` (s,
        when the reward was made; 0 = not stamped) is journaled only.

        Parameters
        ----------
        rollout_id : str
            The rollout rewarded.
        reward : float
            Its reward (higher is better).
        terms : sequence of RewardTerm
            Its terms.
        stamp : float
            When it was made (s).

        Returns
        -------
        bool
            True when journaled; False when that rollout had a reward already, pending or used by an update (the
            first one is kept).
        """
        if not rollout_id:
            raise DrgmmInputError("reward without a rollout id")
        if not math.isfinite(float(reward)):
            raise DrgmmInputError(f"reward for {rollout_id} is not finite")
        try:
            terms = check_terms(terms, float(reward))
        except DrgmmInputError as exc:
            raise DrgmmInputError(f"reward for {rollout_id}: {exc}") from None
        if rollout_id in self.rewards or rollout_id in self.consumed:
            return False
        rec = {"type": "reward", "rollout_id": rollout_id, "reward": float(reward)}
        if terms:
            rec["terms"] = [t.as_list() for t in terms]
        if _stamp(stamp):
            rec["stamp"] = _stamp(stamp)
        self.journal.append(rec)
        self.rewards[rollout_id] = float(reward)
        if terms:
            self.terms[rollout_id] = terms
        self._n_rewards += 1
        return True

    def submit_reward(self, rollout_id: str, reward: float, terms=(), stamp: float = 0.0) -> str:
        """The strict :meth:`add_reward` of a caller that waits for an answer (the learner node's
        ``~/submit_reward`` service): the rollout must be known and not rewarded yet.

        Parameters
        ----------
        rollout_id : str
        reward : float
        terms : sequence of RewardTerm, optional
        stamp : float
            When it was made (s; 0: not stamped).

        Returns
        -------
        str
            One line saying what was journaled (the reward is on disk when this returns).

        Raises
        ------
        DrgmmInputError
            An empty id, a reward that is not finite or terms that do not sum to it (:meth:`add_reward`'s checks), an
            id no journaled rollout has,
            or a rollout that has a reward already (the first one is kept).
        """
        if not rollout_id:
            raise DrgmmInputError("reward without a rollout id")
        if rollout_id in self.rewards:
            raise DrgmmInputError(f"rollout {rollout_id} has a reward already ({self.rewards[rollout_id]:g}): the "
                                  "first one is kept")
        if rollout_id in self.consumed:
            raise DrgmmInputError(f"rollout {rollout_id} has a reward already, used by an update: the first one is "
                                  "kept")
        if not math.isfinite(float(reward)):
            raise DrgmmInputError(f"reward for {rollout_id} is not finite")
        if rollout_id not in self.rollouts:
            raise DrgmmInputError(f"unknown rollout id {rollout_id!r} (no such rollout received)")
        self.add_reward(rollout_id, reward, terms, stamp)
        return (f"reward {float(reward):g} for rollout {rollout_id} journaled; {self.pending} of {self.batch_size} "
                "rewarded rollouts pending")

    # ------------------------------------------------------------------ snapshot
    def save_snapshot(self) -> tuple[Path, Path]:
        """Write the current state where a person or a tool can take it, atomically (temporary file, fsync,
        rename): the current model as ``out_dir/model_current.npz`` and ``out_dir/learner_state.json`` (version,
        the versioned model file, the settings, :meth:`counts`, the ids pending an update and those waiting for
        their rollout or reward). The journal needs nothing: every record is fsync'ed as it is appended, and it
        stays what a restart replays (the snapshot is never read back).

        Returns
        -------
        model_file, state_file : Path
        """
        model_file = self.out_dir / "model_current.npz"
        self.model.save(model_file)  # atomic
        state = {"version": self.version, "model_path": str(Path(self.model_path).resolve()),
                 "journal": str(self.journal.path.resolve()), "batch_size": self.batch_size,
                 "forgetting": self.forgetting, "epsilon": self.epsilon, "reps": self.reps,
                 "scope": self.scope, "credit": self.credit, **self.counts(), "pending_ids": self.ready(),
                 "unrewarded_rollouts": [r for r in self.rollouts if r not in self.rewards],
                 "rewards_without_rollout": [r for r in self.rewards if r not in self.rollouts]}
        state_file = self.out_dir / "learner_state.json"
        atomic_write_text(state_file, json.dumps(state, indent=1, allow_nan=False) + "\n")
        return model_file, state_file

    # ------------------------------------------------------------------ update
    def maybe_update(self) -> UpdateResult | None:
        """Run one policy update when ``batch_size`` rewarded rollouts are waiting.

        Returns
        -------
        UpdateResult or None
            The new version, or None while fewer are waiting.
        """
        ids = self.ready()
        if len(ids) < self.batch_size:
            return None
        return self.update(ids[: self.batch_size])

    def update(self, ids: list[str]) -> UpdateResult:
        """One policy update on the rollouts ``ids`` (Algorithm 1): the new model is written atomically, journaled, and
        becomes the current one; the rollouts are consumed.

        Parameters
        ----------
        ids : list of str
            Rewarded rollouts not yet used.

        Returns
        -------
        UpdateResult
            The new version, with its file's bytes and checksum.
        """
        S = np.stack([self.rollouts[i].context for i in ids])
        V = np.stack([self.rollouts[i].latent for i in ids])
        R = np.array([self.rewards[i] for i in ids])
        comp = np.array([self.rollouts[i].component for i in ids], dtype=int)
        # credit by terms needs every reward's terms; a batch with a bare reward is credited by episode
        by_terms = self.credit == "terms" and all(i in self.terms for i in ids)
        new = self.model.update(S, V, R, forgetting=self.forgetting, epsilon=self.epsilon, reps=self.reps,
                                components=comp, scope=self.scope, credit="terms" if by_terms else "episode",
                                terms=[self.terms[i] for i in ids] if by_terms else None,
                                motion_times=[self.rollouts[i].motion_times for i in ids])
        path = (self.out_dir / f"model_v{new.version_}.npz").resolve()
        new.save(path)  # atomic: the old model stays readable until this one is complete
        data = path.read_bytes()  # what was written: announced with its checksum
        digest = sha256_hex(data)
        self.journal.append({"type": "update", "version": int(new.version_), "path": str(path),
                             "consumed": list(ids), "sha256": digest})
        self.consumed.update(ids)
        for rid in ids:  # their data is in the model now; the ids stay in consumed
            del self.rollouts[rid], self.rewards[rid]
            self.terms.pop(rid, None)
        self.model, self.model_path = new, path
        return UpdateResult(int(new.version_), path, len(ids), float(R.mean()), new, digest, len(data), data)

    def close(self) -> None:
        """Close the journal."""
        self.journal.close()


def sha256_hex(data: bytes) -> str:
    """The SHA-256 of ``data``, 64 lowercase hex digits.

    Parameters
    ----------
    data : bytes
        The bytes.

    Returns
    -------
    str
    """
    return hashlib.sha256(data).hexdigest()


def file_sha256(path: str | os.PathLike) -> str | None:
    """The SHA-256 (hex) of the file at ``path``; None when it cannot be read (missing, a directory, no
    permission).

    Parameters
    ----------
    path : str or PathLike
        The file.

    Returns
    -------
    str or None
    """
    try:
        return sha256_hex(Path(path).read_bytes())
    except OSError:
        return None


def _stamp(value: float) -> float:
    """A stamp to journal: finite seconds, to the nanosecond; 0.0 for none."""
    v = float(value)
    return round(v, 9) if math.isfinite(v) and v > 0 else 0.0
