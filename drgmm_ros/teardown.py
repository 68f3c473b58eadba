"""A ROS process's teardown with a deadline.

Destroying the last node of a context deletes its Fast DDS participant, and with the Jazzy wheels that can deadlock
(the participant's listener removed while a discovery thread is inside one of its callbacks; docs/teardown.md has
the traces). A process that is exiting loses nothing by not waiting for it: its output is written, and the other
processes drop its entities when its lease runs out.

:func:`run_bounded` runs the teardown on a helper thread and gives up after a deadline; the caller then leaves with
:func:`exit_now` (``os._exit``: the interpreter's own finalisation would wait on the same participant). That works
while the interpreter can run. rclpy keeps the GIL inside the deletion, which then freezes every Python thread:
:func:`exit_deadline` arms a C library timer that ends the process with a given status without the GIL, armed by a
process's entry point once its result is known.

Importing this module changes nothing global and imports no ROS.
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading
from typing import Callable, NoReturn

#: how long a teardown may take before the process leaves without it (s); a healthy one takes milliseconds
TEARDOWN_TIMEOUT_S = 10.0


def run_bounded(steps: Callable[[], None], what: str, timeout: float | None = None) -> bool:
    """Run ``steps`` (destroy the node, shut rclpy down) on a daemon thread and wait at most ``timeout`` s
    (default :data:`TEARDOWN_TIMEOUT_S`).

    Returns
    -------
    bool
        True when it finished (an exception it raised is re-raised here); False when it did not finish in time,
        after a one-line warning on stderr naming ``what``. The thread is left blocked: the caller should leave
        with :func:`exit_now`.
    """
    timeout = TEARDOWN_TIMEOUT_S if timeout is None else float(timeout)
    failed: list[BaseException] = []

    def body() -> None:
        try:
            steps()
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
            failed.append(exc)

    t = threading.Thread(target=body, name=f"teardown:{what}", daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive():
        print(f"{what}: warning: the DDS teardown did not finish within {timeout:g} s (a Fast DDS participant "
              "deadlock on deletion); leaving without it", file=sys.stderr, flush=True)
        return False
    if failed:
        raise failed[0]
    return True


def exit_now(code: int) -> NoReturn:
    """Flush stdout and stderr, then end the process with ``code`` at once (no interpreter finalisation)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(int(code))


# ------------------------------------------------------------ a deadline that needs no GIL (Linux, glibc)
class _SigevThread(ctypes.Structure):
    _fields_ = [("function", ctypes.c_void_p), ("attribute", ctypes.c_void_p)]


class _SigevUnion(ctypes.Union):
    _fields_ = [("pad", ctypes.c_int * 12), ("tid", ctypes.c_int), ("thread", _SigevThread)]


class _Sigevent(ctypes.Structure):
    """glibc's ``struct sigevent`` (64 bytes on 64-bit Linux)."""

    _fields_ = [("value", ctypes.c_void_p), ("signo", ctypes.c_int), ("notify", ctypes.c_int), ("un", _SigevUnion)]


class _Timespec(ctypes.Structure):
    _fields_ = [("sec", ctypes.c_long), ("nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("interval", _Timespec), ("value", _Timespec)]


_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1
_timer: list[ctypes.c_void_p] = []  # the armed timer (at most one)
_timer_lock = threading.Lock()


def exit_deadline(code: int, timeout: float) -> bool:
    """End this process with status ``code`` if it is still running ``timeout`` seconds from now, whatever holds it
    (a DDS call blocked with the GIL held, the interpreter's finalisation). A second call replaces the first.

    The C library's timer (``timer_create`` with ``SIGEV_THREAD``) calls ``_exit(code)`` on a thread it starts, so
    it needs no Python. Only for a process's entry point, once its result is known: the timer ends the process even
    if the caller went on to other work. Buffered output is flushed first.

    Returns
    -------
    bool
        True when armed; False where the C library offers no such timer (not Linux/glibc): then nothing is armed.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        create, settime, delete = libc.timer_create, libc.timer_settime, libc.timer_delete
        exit_fn = ctypes.cast(libc._exit, ctypes.c_void_p).value
    except (AttributeError, OSError):
        return False
    create.argtypes = [ctypes.c_int, ctypes.POINTER(_Sigevent), ctypes.POINTER(ctypes.c_void_p)]
    settime.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(_Itimerspec), ctypes.c_void_p]
    delete.argtypes = [ctypes.c_void_p]
    with _timer_lock:
        cancel_exit_deadline()
        ev = _Sigevent()
        ev.value = int(code) & 0xFF  # sigval: its int member, the status _exit receives
        ev.notify = _SIGEV_THREAD
        ev.un.thread.function = exit_fn
        timer = ctypes.c_void_p()
        if create(_CLOCK_MONOTONIC, ctypes.byref(ev), ctypes.byref(timer)) != 0:
            return False
        t = max(float(timeout), 1e-3)
        spec = _Itimerspec(value=_Timespec(int(t), int((t - int(t)) * 1e9)))
        if settime(timer, 0, ctypes.byref(spec), None) != 0:
            delete(timer)
            return False
        _timer.append(timer)
    return True


def cancel_exit_deadline() -> None:
    """Disarm the deadline of :func:`exit_deadline`, if one is armed."""
    while _timer:
        ctypes.CDLL(None).timer_delete(_timer.pop())
