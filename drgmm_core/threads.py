"""BLAS threads of the process, chosen by the entry points.

The matrices of the core are small: one BLAS thread is never slower here (``make bench`` measures it), and several
processes of the node suite share the cores. Importing :mod:`drgmm_core` changes nothing: each entry point (the
``drgmm`` command, the nodes' ``main``, ``python -m drgmm_core.experiments.shipped``, the benchmarks) calls
:func:`configure_blas` once, and says so in its docstring.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Iterator

#: the environment variables the BLAS libraries (OpenBLAS, OpenMP builds, MKL) read when they are loaded
BLAS_ENV_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def configure_blas(n_threads: int = 1) -> list[dict]:
    """Run every BLAS library of this process on ``n_threads`` threads. For entry points only.

    Changes the process: sets ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` and ``MKL_NUM_THREADS`` to
    ``n_threads`` (read by the BLAS libraries loaded later, e.g. the OpenBLAS of scipy when ``scipy.linalg`` is first
    imported, and inherited by child processes), and limits the libraries already loaded (numpy's) with
    threadpoolctl, for the rest of the process.

    Parameters
    ----------
    n_threads : int
        Threads per BLAS library, >= 1.

    Returns
    -------
    list of dict
        :func:`blas_report` after the change: one entry per loaded BLAS library.
    """
    from threadpoolctl import threadpool_limits

    n = int(n_threads)
    if n < 1:
        raise ValueError(f"n_threads must be >= 1, got {n_threads}")
    for var in BLAS_ENV_VARS:
        os.environ[var] = str(n)
    threadpool_limits(limits=n, user_api="blas")  # applied now; kept (never restored) for the process
    return blas_report()


@contextmanager
def single_blas_thread() -> Iterator[dict]:
    """Limit the loaded BLAS libraries to one thread inside the block (threadpoolctl), restored after it.

    Yields
    ------
    dict
        ``{"blas": [(internal_api, num_threads), ...]}`` inside the limit, for reporting.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield {"blas": [(p["internal_api"], p["num_threads"]) for p in blas_report()]}


def blas_report() -> list[dict]:
    """The loaded BLAS libraries.

    Returns
    -------
    list of dict
        One dict per library with keys ``internal_api``, ``num_threads``, ``version``, ``architecture``.
    """
    from threadpoolctl import threadpool_info

    return [{k: p.get(k) for k in ("internal_api", "num_threads", "version", "architecture")}
            for p in threadpool_info() if p.get("user_api") == "blas"]


def worker_init() -> None:
    """The initializer of a :func:`worker_pool` process: one BLAS thread (the processes share the cores). A
    failure here is a real error (threadpoolctl is a dependency) and stops the run."""
    configure_blas(1)


def start_method() -> str:
    """How :func:`worker_pool` starts its processes: ``fork`` in a process that runs one thread (the fast way), else
    ``forkserver`` (or ``spawn`` where there is none). Forking a process with other threads copies locks they hold:
    a pool forked from a process with DDS threads (a test worker that ran a ROS test before) crashed in the child.

    Returns
    -------
    str
        A start method of :mod:`multiprocessing`.
    """
    import multiprocessing as mp

    methods = mp.get_all_start_methods()
    try:
        n_threads = len(os.listdir("/proc/self/task"))  # the OS threads, native ones included (Linux)
    except OSError:
        n_threads = 0  # unknown: never fork
    if "fork" in methods and n_threads == 1:
        return "fork"
    return "forkserver" if "forkserver" in methods else "spawn"


def worker_pool(n_workers: int):
    """A ``concurrent.futures.ProcessPoolExecutor`` of ``n_workers`` processes, each on one BLAS thread
    (:func:`worker_init`), started as :func:`start_method` says. The experiments' trials and the learning study's
    seeds run on it.

    Parameters
    ----------
    n_workers : int
        Number of processes.

    Returns
    -------
    ProcessPoolExecutor
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context(start_method())
    return ProcessPoolExecutor(max_workers=int(n_workers), mp_context=ctx, initializer=worker_init)
