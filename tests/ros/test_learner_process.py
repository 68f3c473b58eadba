"""The crash-safe learner as a process: a learner killed (SIGKILL) at any moment loses no acknowledged reward
(tests/robot/test_learner.py tests it in this process)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

from drgmm_core.robot.learner import Learner

import rosutil
from test_learner import model_file  # noqa: F401  (the fixture)


WORKER = textwrap.dedent("""
    import sys, numpy as np
    from drgmm_core.robot.learner import Learner, Rollout
    model_path, out, seed = sys.argv[1], sys.argv[2], int(sys.argv[3])
    learner = Learner(model_path, out, batch_size=5)
    rng = np.random.default_rng(seed)
    m = learner.model
    i = 0
    while True:
        rid = f"{seed}-{i}"
        s = np.array([float(rng.integers(1, 3))])
        smp = m.sample(s, 1, seed=i)[0]
        learner.add_rollout(Rollout(rid, s, smp.latent, smp.component))
        learner.add_reward(rid, float(-np.sum(smp.latent ** 2) * 1e-3))
        print("ack", rid, flush=True)
        learner.maybe_update()
        i += 1
""")


def test_sigkill_at_any_moment_loses_no_acknowledged_reward(model_file, tmp_path):
    acked: set[str] = set()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    for round_, kill_at in enumerate([7, 13, 21, 9]):
        p = rosutil.popen([sys.executable, "-c", WORKER, str(model_file), str(tmp_path), str(round_)],
                             stdout=subprocess.PIPE, text=True, env=env)
        deadline = time.monotonic() + 60
        # kill right after the kill_at-th acknowledgement: the worker is then about to update (batch of 5), is in
        # the middle of one, or is journaling the next rollout, depending on where the count falls
        for _ in range(kill_at):
            line = p.stdout.readline()
            assert line.startswith("ack"), line
            acked.add(line.split()[1])
            assert time.monotonic() < deadline
        os.kill(p.pid, signal.SIGKILL)
        out, _ = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
        acked.update(line.split()[1] for line in out.splitlines() if line.startswith("ack "))
        learner = Learner(model_file, tmp_path, batch_size=5)  # must open whatever the kill left
        known = (set(learner.rollouts) & set(learner.rewards)) | learner.consumed
        assert acked <= known, sorted(acked - known)[:5]
        assert learner.model.gmm_.n_components >= 1  # the current model file loads
        learner.close()
    final = Learner(model_file, tmp_path, batch_size=5)
    assert final.version >= 1  # updates did happen between the kills
    consumed_or_pending = final.consumed | set(final.ready())
    assert acked <= consumed_or_pending
