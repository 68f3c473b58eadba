"""drgmm_core.threads.worker_pool: forked only from a process of one thread; from a threaded process (a test worker
that ran a ROS test: DDS threads) its processes are started by a fork server, and the jobs still run."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

from drgmm_core.threads import start_method, worker_pool


def _square(x: int) -> int:
    return x * x


def _run(code: str) -> str:
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.dirname(__file__), *sys.path])))
    assert res.returncode == 0, res.stderr
    return res.stdout.strip()


def test_a_process_of_one_thread_forks():
    assert _run("from drgmm_core.threads import start_method; print(start_method())") == "fork"


def test_a_process_with_a_native_thread_does_not_fork_and_its_pool_works():
    """A thread of another library (here a Python thread: the OS sees it as DDS's) makes the pool use the fork
    server; the jobs give their results."""
    out = _run("""
        import threading, time
        from drgmm_core.threads import start_method, worker_pool
        from test_worker_pool import _square
        stop = threading.Event(); threading.Thread(target=stop.wait, daemon=True).start()
        with worker_pool(2) as ex:
            print(start_method(), list(ex.map(_square, range(5))))
        stop.set()
    """)
    assert out == "forkserver [0, 1, 4, 9, 16]"


def test_the_pool_runs_in_this_process_as_it_is():
    with worker_pool(2) as ex:
        assert list(ex.map(_square, range(4))) == [0, 1, 4, 9]
    assert start_method() in ("fork", "forkserver")
