"""A ROS process's teardown with a deadline.

Destroying the last node of a context deletes its Fast DDS participant, and that can deadlock: with
``rmw_fastrtps_cpp`` 8.4.3 / Fast DDS 2.14.5 (the Jazzy wheels), ``destroy_participant`` clears the participant's
listener and waits for the listener callbacks in flight to return, while a discovery thread, in such a callback
(another process's writer leaving the graph at that moment), waits on a lock the destroying thread holds. Measured
here: 1 of 10 ``drgmm context echo`` processes that ended as the player it listened to exited hung there, every
message already printed (gdb: the main thread in ``DomainParticipant::set_listener``, a UDP receive thread in
``onWriterDiscovery``, still so 40 s later).

A process that is exiting loses nothing by not waiting for that: its output is written, and the other processes
drop its entities when its lease runs out. :func:`run_bounded` runs the teardown on a helper thread and gives up
after a deadline; the caller then leaves with :func:`exit_now` (``os._exit``: the interpreter's own finalisation
would wait on the same participant).

Importing this module changes nothing global and imports no ROS.
"""

from __future__ import annotations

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
