"""The crash-safe learner (Algorithm 1 bookkeeping): pairing, batching, journal replay (its SIGKILL test, a process:
tests/ros/test_learner_process.py)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from drgmm_core import DrgmmInputError
from drgmm_core.experiments.datasets import make_shapes
from drgmm_core.model.credit import RewardTerm
from drgmm_core.robot.learner import Journal, Learner, Rollout
from drgmm_core.model import DrGmmModel


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("learner") / "model.npz"
    DrGmmModel(n_basis=8, n_latent=4).fit(make_shapes(n_classes=2, demos_per_class=10, seed=3)).save(path)
    return path


def _rollouts(model: DrGmmModel, n: int, seed: int) -> list[tuple[Rollout, float]]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        s = np.array([float(rng.integers(1, 3))])
        smp = model.sample(s, 1, seed=int(rng.integers(1 << 30)))[0]
        out.append((Rollout(f"r{seed}-{i}", s, smp.latent, smp.component), float(-np.sum(smp.latent ** 2) * 1e-3)))
    return out


def test_update_every_batch_equals_the_core_update(model_file, tmp_path):
    model = DrGmmModel.load(model_file)
    learner = Learner(model_file, tmp_path, batch_size=6, forgetting=0.8, epsilon=0.5)
    data = _rollouts(model, 6, seed=1)
    # rewards first for half of them: pairing must not depend on arrival order
    for r, rew in data[:3]:
        learner.add_reward(r.id, rew)
    for r, _ in data:
        learner.add_rollout(r)
        assert learner.maybe_update() is None or r is data[-1][0]
    res = None
    for r, rew in data[3:]:
        learner.add_reward(r.id, rew)
        res = learner.maybe_update() or res
    assert res is not None and res.version == 1 and res.n_rollouts == 6
    expected = model.update(np.stack([r.context for r, _ in data]), np.stack([r.latent for r, _ in data]),
                            np.array([w for _, w in data]), forgetting=0.8, epsilon=0.5)
    loaded = DrGmmModel.load(res.path)
    np.testing.assert_allclose(loaded.gmm_.means, expected.gmm_.means, rtol=0, atol=1e-12)
    np.testing.assert_allclose(loaded.gmm_.covariances, expected.gmm_.covariances, rtol=0, atol=1e-12)
    np.testing.assert_allclose(loaded.counts_, expected.counts_, rtol=0, atol=1e-12)
    assert learner.pending == 0


def test_per_component_learner_credits_the_journaled_components_and_survives_a_restart(model_file, tmp_path):
    model = DrGmmModel.load(model_file)
    data = _rollouts(model, 12, seed=5)
    data[0] = (Rollout(data[0][0].id, data[0][0].context, data[0][0].latent, -1), data[0][1])  # component unknown
    learner = Learner(model_file, tmp_path, batch_size=12, reps="per_component")
    for r, rew in data[:-1]:
        learner.add_rollout(r)
        learner.add_reward(r.id, rew)
    learner.close()
    again = Learner(model_file, tmp_path, batch_size=12, reps="per_component")  # the components come from the journal
    again.add_rollout(data[-1][0])
    res = again.add_reward(data[-1][0].id, data[-1][1]) and again.maybe_update()
    S, V = np.stack([r.context for r, _ in data]), np.stack([r.latent for r, _ in data])
    R, comp = np.array([w for _, w in data]), np.array([r.component for r, _ in data])
    assert comp.min() == -1 and len(set(comp[1:])) == 2
    expected = model.update(S, V, R, forgetting=0.8, epsilon=0.5, reps="per_component", components=comp)
    loaded = DrGmmModel.load(res.path)
    np.testing.assert_allclose(loaded.gmm_.means, expected.gmm_.means, rtol=0, atol=1e-12)
    assert loaded.last_update_["reps"] == "per_component"
    glob = model.update(S, V, R, forgetting=0.8, epsilon=0.5)
    assert not np.allclose(loaded.gmm_.means, glob.gmm_.means)
    assert json.loads(again.save_snapshot()[1].read_text())["reps"] == "per_component"
    with pytest.raises(DrgmmInputError, match="reps"):
        Learner(model_file, tmp_path / "other", reps="componentwise")


def _with_terms(data, seed: int):
    """Each reward split into a term at one instant of the motion (position) and a whole-motion term, with the
    rollouts' motion times (a 1 s approach, then 20 points over 4 s)."""
    rng = np.random.default_rng(seed)
    times = 1.0 + np.linspace(0.0, 4.0, 20)
    out = []
    for r, rew in data:
        at = float(rng.uniform(1.0, 5.0))
        end = rew - 0.01 * at
        terms = (RewardTerm("end", end, at, at, "position"), RewardTerm("smooth", rew - end))
        out.append((Rollout(r.id, r.context, r.latent, r.component, motion_times=times), rew, terms))
    return out


def test_credit_by_terms_journals_the_terms_and_motion_times_and_updates_as_the_core(model_file, tmp_path):
    model = DrGmmModel.load(model_file)
    data = _with_terms(_rollouts(model, 8, seed=7), seed=1)
    kw = dict(batch_size=8, forgetting=0.5, epsilon=1.0, scope="conditional_mean", credit="terms")
    learner = Learner(model_file, tmp_path, **kw)
    for r, rew, terms in data[:-1]:
        learner.add_rollout(r)
        learner.add_reward(r.id, rew, terms)
    learner.close()
    again = Learner(model_file, tmp_path, **kw)  # terms and motion times come back from the journal
    assert again.terms[data[0][0].id] == data[0][2]
    kept = again.rollouts[data[0][0].id].motion_times  # to the microsecond, as journaled
    np.testing.assert_array_equal(kept, np.round(data[0][0].motion_times, 6))
    assert np.abs(kept - data[0][0].motion_times).max() <= 5e-7
    r, rew, terms = data[-1]
    again.add_rollout(r)
    res = again.add_reward(r.id, rew, terms) and again.maybe_update()
    S, V = np.stack([d[0].context for d in data]), np.stack([d[0].latent for d in data])
    R, comp = np.array([d[1] for d in data]), np.array([d[0].component for d in data])
    expected = model.update(S, V, R, forgetting=0.5, epsilon=1.0, components=comp, scope="conditional_mean",
                            credit="terms", terms=[d[2] for d in data],
                            motion_times=[np.round(d[0].motion_times, 6) for d in data])
    loaded = DrGmmModel.load(res.path)
    np.testing.assert_allclose(loaded.gmm_.means, expected.gmm_.means, rtol=0, atol=1e-12)
    assert loaded.provenance_["credit"] == "terms" and not again.terms  # consumed
    episode = model.update(S, V, R, forgetting=0.5, epsilon=1.0, components=comp, scope="conditional_mean")
    assert not np.allclose(loaded.gmm_.means, episode.gmm_.means)
    assert json.loads(again.save_snapshot()[1].read_text())["credit"] == "terms"


def test_credit_by_terms_refuses_terms_that_do_not_sum_and_credits_a_bare_batch_by_episode(model_file, tmp_path):
    model = DrGmmModel.load(model_file)
    data = _with_terms(_rollouts(model, 4, seed=8), seed=2)
    learner = Learner(model_file, tmp_path, batch_size=4, scope="conditional_mean", credit="terms")
    r, rew, terms = data[0]
    with pytest.raises(DrgmmInputError, match=f"reward for {r.id}: reward terms sum"):
        learner.add_reward(r.id, rew + 0.5, terms)
    assert r.id not in learner.rewards and "terms" not in learner.journal.path.read_text()
    for i, (r, rew, terms) in enumerate(data):
        learner.add_rollout(r)
        learner.add_reward(r.id, rew, () if i == 0 else terms)  # one bare reward
    res = learner.maybe_update()
    assert "credit" not in DrGmmModel.load(res.path).provenance_  # by episode
    with pytest.raises(DrgmmInputError, match="conditional_mean"):
        Learner(model_file, tmp_path / "other", credit="terms")
    with pytest.raises(DrgmmInputError, match="credit"):
        Learner(model_file, tmp_path / "other", scope="conditional_mean", credit="steps")
    bad = Rollout("bad", r.context, r.latent, motion_times=np.array([0.0, 2.0, 1.0]))
    with pytest.raises(DrgmmInputError, match="motion times"):
        learner.add_rollout(bad)


def test_restart_replays_pending_data_and_the_current_version(model_file, tmp_path):
    model = DrGmmModel.load(model_file)
    learner = Learner(model_file, tmp_path, batch_size=4)
    data = _rollouts(model, 7, seed=2)
    for r, rew in data:
        learner.add_rollout(r)
        learner.add_reward(r.id, rew)
        learner.maybe_update()
    assert learner.version == 1 and learner.pending == 3
    learner.close()
    again = Learner(model_file, tmp_path, batch_size=4)
    assert again.version == 1 and again.pending == 3
    assert set(again.ready()) == {r.id for r, _ in data[4:]}


def test_an_update_lost_before_its_journal_entry_is_recomputed_identically(model_file, tmp_path):
    model = DrGmmModel.load(model_file)
    learner = Learner(model_file, tmp_path, batch_size=5)
    for r, rew in _rollouts(model, 5, seed=3):
        learner.add_rollout(r)
        learner.add_reward(r.id, rew)
    res = learner.maybe_update()
    first = DrGmmModel.load(res.path)
    learner.close()
    # simulate a crash after the model file was written but before the update was journaled
    lines = (tmp_path / "journal.jsonl").read_text().splitlines()
    assert '"type":"update"' in lines[-1]
    (tmp_path / "journal.jsonl").write_text("\n".join(lines[:-1]) + "\n")
    again = Learner(model_file, tmp_path, batch_size=5)
    assert again.version == 0 and again.pending == 5
    res2 = again.maybe_update()
    assert res2.version == 1 and res2.path == res.path
    np.testing.assert_array_equal(DrGmmModel.load(res2.path).gmm_.means, first.gmm_.means)


def test_torn_last_line_is_dropped_and_cut(tmp_path):
    j = Journal(tmp_path / "j.jsonl")
    j.append({"type": "reward", "rollout_id": "a", "reward": 1.0})
    j.close()
    with open(tmp_path / "j.jsonl", "a") as fh:
        fh.write('{"type": "reward", "rollout_id": "b", "rew')
    j2 = Journal(tmp_path / "j.jsonl")
    assert [r["rollout_id"] for r in j2.records] == ["a"]
    j2.append({"type": "reward", "rollout_id": "c", "reward": 2.0})
    j2.close()
    assert [r["rollout_id"] for r in Journal(tmp_path / "j.jsonl").records] == ["a", "c"]


def test_bad_input_is_refused_and_not_journaled(model_file, tmp_path):
    learner = Learner(model_file, tmp_path, batch_size=2)
    m = learner.model
    with pytest.raises(ValueError):
        learner.add_reward("x", float("nan"))
    with pytest.raises(ValueError):
        learner.add_rollout(Rollout("y", np.zeros(m.n_context_ + 1), np.zeros(m.n_latent_)))
    with pytest.raises(ValueError):
        learner.add_rollout(Rollout("z", np.zeros(m.n_context_), np.full(m.n_latent_, np.nan)))
    with pytest.raises(ValueError):
        learner.add_reward("", 1.0)
    assert learner.journal.records == []


# ------------------------------------------------------------------ every check of a rollout is the Learner's
def _good(model: DrGmmModel) -> Rollout:
    (r, _), = _rollouts(model, 1, seed=9)
    k = model.gmm_.n_components
    return Rollout(r.id, r.context, r.latent, r.component, 0, tuple(model.context_names_), np.full(k, 1.0 / k))


REFUSED = {
    "rollout id is empty": lambda r, k: dict(id=""),
    "context/latent sizes": lambda r, k: dict(context=np.r_[r.context, 0.0]),
    "NaN or infinite": lambda r, k: dict(latent=np.r_[r.latent[:-1], np.inf]),
    "NaN or infinite ": lambda r, k: dict(responsibilities=np.full(k, np.nan)),
    "differ from the model's": lambda r, k: dict(context_names=("not_the_name",)),
    "is not one of the model's": lambda r, k: dict(component=k),
    "responsibilities for": lambda r, k: dict(responsibilities=np.ones(k + 1) / (k + 1)),
}


@pytest.mark.parametrize("why", list(REFUSED))
def test_add_rollout_refuses_what_does_not_fit_the_model(model_file, tmp_path, why):
    import dataclasses

    from drgmm_core.errors import DrgmmInputError

    model = DrGmmModel.load(model_file)
    learner = Learner(model_file, tmp_path)
    good = _good(model)
    bad = dataclasses.replace(good, **REFUSED[why](good, model.gmm_.n_components))
    with pytest.raises(DrgmmInputError, match=why.strip()):
        learner.add_rollout(bad)
    assert learner.rollouts == {} and learner.journal.records == []  # nothing journaled
    assert learner.add_rollout(good) is True  # the learner goes on
    assert learner.add_rollout(good) is False  # a repeated id: the first one is kept, not journaled again
    assert len(learner.journal.records) == 1


def test_current_describes_the_model_in_use(model_file, tmp_path):
    model = DrGmmModel.load(model_file)
    learner = Learner(model_file, tmp_path, batch_size=3)
    start = learner.current()
    assert (start.version, start.n_rollouts, start.mean_reward) == (0, 0, 0.0)
    data = _rollouts(model, 3, seed=4)
    for r, rew in data:
        learner.add_rollout(r)
        learner.add_reward(r.id, rew)
    res = learner.maybe_update()
    now = learner.current()
    assert (now.version, now.path, now.n_rollouts) == (1, res.path, 3)
    assert now.mean_reward == pytest.approx(np.mean([w for _, w in data]))


def test_a_version_is_announced_with_its_file_and_checksum_and_a_changed_file_is_refused(model_file, tmp_path):
    """An update and current() carry the model file's bytes, size and sha256 (the journal keeps the sha256); a
    restart refuses a current model file whose sha256 is not the journal's. Stamps of rollouts and rewards are
    journaled and replayed."""
    import hashlib

    from drgmm_core.errors import ModelFormatError
    from drgmm_core.robot.learner import sha256_hex

    model = DrGmmModel.load(model_file)
    learner = Learner(model_file, tmp_path, batch_size=3)
    start = learner.current()
    assert start.data == Path(model_file).read_bytes() and start.size == len(start.data)
    assert start.sha256 == sha256_hex(start.data) == hashlib.sha256(start.data).hexdigest()
    data = _rollouts(model, 4, seed=6)
    for k, (r, rew) in enumerate(data):
        learner.add_rollout(Rollout(r.id, r.context, r.latent, r.component, stamp=1_700_000_000.5 + k))
        learner.add_reward(r.id, rew, stamp=1_700_000_100.25 + k)
    res = learner.maybe_update()
    file = Path(res.path).read_bytes()
    assert (res.data, res.size, res.sha256) == (file, len(file), sha256_hex(file))
    now = learner.current()
    assert (now.version, now.sha256, now.size, now.data) == (1, res.sha256, res.size, file)
    records = [json.loads(line) for line in (tmp_path / "journal.jsonl").read_text().splitlines()]
    assert [r["sha256"] for r in records if r["type"] == "update"] == [res.sha256]
    assert [r["stamp"] for r in records if r["type"] == "rollout"] == [1_700_000_000.5 + k for k in range(4)]
    assert [r["stamp"] for r in records if r["type"] == "reward"] == [1_700_000_100.25 + k for k in range(4)]
    learner.close()
    again = Learner(model_file, tmp_path, batch_size=3)  # the unused rollout's stamp is replayed
    assert again.rollouts[data[3][0].id].stamp == 1_700_000_003.5 and again.current().sha256 == res.sha256
    again.close()
    other = DrGmmModel.load(res.path)
    other.gmm_.means[0, 0] += 1e-3  # another file of the same version: not the one the journal names
    other.save(res.path)
    with pytest.raises(ModelFormatError, match="sha256 differs from the journal's"):
        Learner(model_file, tmp_path, batch_size=3)


def test_memory_holds_the_pending_data_not_the_run(model_file, tmp_path):
    # an update drops the data it consumed, live and on replay; a consumed id is still refused when repeated
    model = DrGmmModel.load(model_file)
    learner = Learner(model_file, tmp_path, batch_size=4)
    data = _rollouts(model, 10, seed=11)
    for r, rew in data:
        learner.add_rollout(r)
        learner.add_reward(r.id, rew)
        learner.maybe_update()
    assert learner.version == 2 and set(learner.rollouts) == set(learner.rewards) == {r.id for r, _ in data[8:]}
    assert learner.counts() == {"pending": 2, "rollouts": 10, "rewards": 10, "unpaired_rollouts": 0,
                                "unpaired_rewards": 0, "consumed": 8}
    first, reward = data[0]
    assert learner.add_rollout(first) is False and learner.add_reward(first.id, reward) is False
    from drgmm_core.errors import DrgmmInputError

    with pytest.raises(DrgmmInputError, match="used by an update"):
        learner.submit_reward(first.id, reward)
    n_lines = len(learner.journal.records)
    learner.close()
    again = Learner(model_file, tmp_path, batch_size=4)
    assert set(again.rollouts) == set(again.rewards) == {r.id for r, _ in data[8:]}
    assert again.counts() == learner.counts() and len(again.consumed) == 8
    assert len(again.journal.records) == n_lines  # nothing journaled for the refused repeats


def test_replay_of_a_long_run_keeps_every_reward(model_file, tmp_path):
    # the records of a 20 000-reward run (benchmarks/bench_growth.py:write_run; the benchmark times 100 000)
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from bench_growth import write_run

    ids = write_run(tmp_path, model_file, 20_000, batch_size=10)
    learner = Learner(model_file, tmp_path, batch_size=10)
    assert learner.version == 1999 and learner.pending == 10
    assert set(ids) == learner.consumed | set(learner.ready())
    assert len(learner.rollouts) == len(learner.rewards) == 10  # the consumed data is not in memory
    assert learner.counts()["rewards"] == 20_000
