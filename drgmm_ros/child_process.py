"""Processes that die with the process that started them: the nodes ``drgmm demo`` and ``drgmm teach-sim`` start,
and every process a test starts. Linux's parent-death signal is set in the child before it runs, so a tool that is
killed (SIGKILL, a crash, a closed terminal) leaves no node behind on its DDS domain to answer the next run; where
the signal does not exist the child is started as is.

Importing this module changes nothing global.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from typing import Any, Callable

PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _set_death_signal(sig: int, parent: int) -> Callable[[], None]:
    def in_child() -> None:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(sig))
        if os.getppid() != parent:  # the parent died before the signal was set
            os.kill(os.getpid(), int(sig))
    return in_child


def popen(cmd: Any, *, death_signal: int = signal.SIGTERM, **kwargs: Any) -> subprocess.Popen:
    """:class:`subprocess.Popen` of ``cmd`` whose process gets ``death_signal`` when this process ends (SIGTERM: a
    node shuts down as on a ``kill``, releasing its DDS resources; SIGKILL for a test's processes)."""
    if sys.platform.startswith("linux"):
        kwargs["preexec_fn"] = _set_death_signal(death_signal, os.getpid())
    return subprocess.Popen(cmd, **kwargs)
