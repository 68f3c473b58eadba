"""A ROS process's teardown with a deadline (drgmm_ros.teardown): a DDS participant whose deletion deadlocks does
not keep a finished command, a stopped node or the demo from exiting."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

from rosutil import ros_env  # noqa: F401  (loopback environment for the child processes)
from rosutil import DEADLINE

from drgmm_ros.teardown import run_bounded


def test_a_teardown_that_finishes_returns_true():
    done = []
    assert run_bounded(lambda: done.append(1), "x", timeout=5.0) is True
    assert done == [1]


def test_a_teardown_that_fails_raises_its_error_in_the_callers_thread():
    def boom() -> None:
        raise RuntimeError("rcl says no")

    with pytest.raises(RuntimeError, match="rcl says no"):
        run_bounded(boom, "x", timeout=5.0)


def test_a_teardown_that_hangs_is_given_up_after_the_deadline_with_one_warning(capsys):
    release = threading.Event()
    t0 = time.monotonic()
    assert run_bounded(release.wait, "my_node", timeout=0.3) is False
    waited = time.monotonic() - t0
    release.set()
    assert 0.3 <= waited < 3.0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("my_node: warning: the DDS teardown did not finish within 0.3 s")


HANGING_TEARDOWN = """
import sys, threading
import rclpy.node
from drgmm_ros import teardown
teardown.TEARDOWN_TIMEOUT_S = 1.0
rclpy.node.Node.destroy_node = lambda self: threading.Event().wait()  # the deadlock, made certain
from drgmm_ros import cli
print("before", flush=True)
sys.exit(cli.main(sys.argv[1:]))
"""


def test_a_command_whose_teardown_hangs_still_exits_with_its_status_and_output():
    """`drgmm context echo` with destroy_node blocking forever: it reports its result (no message: status 2, one
    error line), warns once about the teardown and leaves within the deadline instead of hanging."""
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-c", HANGING_TEARDOWN, "context", "echo", "--topic", "/teardown_test",
                          "--count", "1", "--timeout", "0.5"], env=ros_env(), capture_output=True, text=True,
                         timeout=DEADLINE)
    took = time.monotonic() - t0
    assert res.returncode == 2, res
    assert "before" in res.stdout
    lines = res.stderr.strip().splitlines()
    assert any(line.startswith("drgmm: error: received 0 of 1 messages on /teardown_test") for line in lines), lines
    assert sum("warning: the DDS teardown did not finish within 1 s" in line for line in lines) == 1, lines
    assert took < DEADLINE / 2


HANGING_NODE = """
import os, signal, sys, threading
import rclpy.node
from drgmm_ros import node_utils, teardown
teardown.TEARDOWN_TIMEOUT_S = 1.0
rclpy.node.Node.destroy_node = lambda self: threading.Event().wait()
def factory():
    n = rclpy.node.Node("hanging_teardown_node")
    n.create_timer(0.2, lambda: os.kill(os.getpid(), signal.SIGTERM))  # asked to stop once spinning
    return n
sys.exit(node_utils.run(factory, ["hanging"]))
"""


def test_a_node_whose_teardown_hangs_still_stops_when_asked():
    res = subprocess.run([sys.executable, "-c", HANGING_NODE], env=ros_env(), capture_output=True, text=True,
                         timeout=DEADLINE)
    assert res.returncode == 0, res
    assert "/hanging_teardown_node: warning: the DDS teardown did not finish within 1 s" in res.stderr


# A deadlock that holds the GIL: ctypes.PyDLL calls C without releasing it, as rclpy deletes a participant.
GIL_HELD_SLEEP = "ctypes.PyDLL(None).sleep(3600)"


def _python(code: str, *args: str) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-c", code, *args], env=ros_env(), capture_output=True, text=True,
                         timeout=DEADLINE)
    return res, time.monotonic() - t0


def test_exit_deadline_ends_a_process_whose_interpreter_is_frozen_with_the_status_armed():
    res, took = _python(f"import ctypes\nfrom drgmm_ros.teardown import exit_deadline\n"
                        f"print(exit_deadline(7, 0.5), flush=True)\n{GIL_HELD_SLEEP}\nprint('not reached')")
    assert (res.returncode, res.stdout.split()) == (7, ["True"]), res
    assert took < DEADLINE / 2


def test_exit_deadline_rearmed_takes_the_last_status_and_cancelled_fires_never():
    res, _ = _python("import time\nfrom drgmm_ros.teardown import exit_deadline\n"
                     "exit_deadline(7, 0.3); exit_deadline(5, 0.8); time.sleep(3); print('not reached')")
    assert res.returncode == 5 and "not reached" not in res.stdout, res
    res, _ = _python("import time\nfrom drgmm_ros.teardown import cancel_exit_deadline, exit_deadline\n"
                     "exit_deadline(7, 0.3); cancel_exit_deadline(); time.sleep(1.0); print('still here')")
    assert (res.returncode, res.stdout.strip()) == (0, "still here"), res


FROZEN_FINALISATION = f"""
import atexit, ctypes, sys
from drgmm_ros import teardown
teardown.TEARDOWN_TIMEOUT_S = 1.0
atexit.register(lambda: {GIL_HELD_SLEEP})  # the participant deleted in the finalisation, deadlocked
from drgmm_ros import cli
sys.exit(cli.main(sys.argv[1:]))
"""


def test_a_command_whose_finalisation_freezes_the_interpreter_exits_with_its_status():
    """What the flake tally saw once: `drgmm bag play` printed its result and never exited (its participant's
    deletion, after main returned, deadlocked with the GIL held, so no Python deadline could run)."""
    res, took = _python(FROZEN_FINALISATION, "context", "echo", "--topic", "/teardown_final", "--count", "1",
                        "--timeout", "0.5")
    assert res.returncode == 2, res
    assert any(line.startswith("drgmm: error: received 0 of 1 messages") for line in res.stderr.splitlines()), res
    assert took < DEADLINE / 2


FROZEN_TEARDOWN = f"""
import ctypes, sys
import rclpy.node
from drgmm_ros import teardown
teardown.TEARDOWN_TIMEOUT_S = 1.0
rclpy.node.Node.destroy_node = lambda self: {GIL_HELD_SLEEP}
from drgmm_ros import cli
sys.exit(cli.main(sys.argv[1:]))
"""


def test_a_command_whose_teardown_freezes_the_interpreter_exits_with_its_status():
    res, took = _python(FROZEN_TEARDOWN, "context", "echo", "--topic", "/teardown_frozen", "--count", "1",
                        "--timeout", "0.5")
    assert res.returncode == 2, res
    assert any(line.startswith("drgmm: error: received 0 of 1 messages") for line in res.stderr.splitlines()), res
    assert took < DEADLINE / 2


FROZEN_NODE = HANGING_NODE.replace("threading.Event().wait()", GIL_HELD_SLEEP).replace(
    "import os, signal, sys, threading", "import ctypes, os, signal, sys, threading")


def test_a_node_whose_teardown_freezes_the_interpreter_still_stops_with_status_0():
    assert GIL_HELD_SLEEP in FROZEN_NODE
    res, took = _python(FROZEN_NODE)
    assert res.returncode == 0, res
    assert took < DEADLINE / 2


def test_a_participant_that_closes_leaves_no_deadline_behind():
    """The demo closes its coordinator and then writes its report: a close that returned disarms the deadline."""
    res, _ = _python("import time\nfrom drgmm_ros import teardown\nteardown.TEARDOWN_TIMEOUT_S = 0.5\n"
                     "from drgmm_ros.participant import Participant\n"
                     "p = Participant('closes_cleanly'); p.frozen_exit_status = 2\n"
                     "print(p.close(), flush=True); time.sleep(2.0); print('report written')")
    assert (res.returncode, res.stdout.split()) == (0, ["True", "report", "written"]), res
