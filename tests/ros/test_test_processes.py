"""The processes a test starts die with it (tests/rosutil.popen): a run that is interrupted or crashes leaves no
node behind on its DDS domain (one left by an interrupted run once answered the next run's learner tests)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

PARENT = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, sys.argv[1])
    import rosutil
    child = rosutil.popen([sys.executable, "-c", "import time; time.sleep(120)"])
    print(child.pid, flush=True)
    time.sleep(120)
""")


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def _dies_with(starter: subprocess.Popen, child: int) -> bool:
    """SIGKILL ``starter``, then whether its ``child`` (a pid) is gone within 30 s."""
    os.kill(starter.pid, signal.SIGKILL)
    starter.wait(timeout=30)
    deadline = time.monotonic() + 30
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not _alive(child)


def test_a_process_a_test_started_dies_when_the_test_process_is_killed():
    tests_dir = str(Path(__file__).resolve().parents[1])
    parent = subprocess.Popen([sys.executable, "-c", PARENT, tests_dir], stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert _alive(child)
        assert _dies_with(parent, child), "the test's child outlived it"
    finally:
        if parent.poll() is None:
            parent.kill()



TOOL = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from drgmm_ros.demo import Processes
    procs = Processes(Path(sys.argv[1]))
    procs.start("teach_node", "teach_node", ["-p", "task:=feeding"])
    print(procs.procs["teach_node"].pid, flush=True)
    time.sleep(120)
""")


def test_a_node_a_tool_started_ends_when_the_tool_is_killed(tmp_path):
    """drgmm demo's and teach-sim's nodes (drgmm_ros.demo.Processes) end when the tool is killed: nothing is left
    on the DDS domain."""
    from rosutil import ros_env

    tool = subprocess.Popen([sys.executable, "-c", TOOL, str(tmp_path)], stdout=subprocess.PIPE, text=True,
                            env=ros_env())
    try:
        node = int(tool.stdout.readline())
        log = tmp_path / "teach_node.log"
        deadline = time.monotonic() + 60
        while "DDS set-up" not in (log.read_text() if log.exists() else "") and time.monotonic() < deadline:
            time.sleep(0.1)
        assert "DDS set-up" in log.read_text() and _alive(node), log.read_text()
        assert _dies_with(tool, node), "the tool's node outlived it"
        assert "Traceback" not in log.read_text(), log.read_text()
    finally:
        if tool.poll() is None:
            tool.kill()


CHILD = textwrap.dedent("""
    import signal, sys, time
    from pathlib import Path
    signal.signal(signal.SIGTERM, lambda *_: (Path(sys.argv[1]).write_text("SIGTERM"), sys.exit(0)))
    Path(sys.argv[1] + ".up").write_text("")
    time.sleep(120)
""")

STARTER = textwrap.dedent("""
    import sys, time
    from drgmm_ros import child_process
    child = child_process.popen([sys.executable, "-c", sys.argv[1], sys.argv[2]])
    print(child.pid, flush=True)
    time.sleep(120)
""")


def test_a_tools_child_gets_sigterm_when_the_tool_dies(tmp_path):
    """drgmm_ros.child_process.popen's default death signal is SIGTERM, which a node handles as a kill (its
    shutdown runs); the tests' popen sends SIGKILL (above)."""
    mark = tmp_path / "mark"
    starter = subprocess.Popen([sys.executable, "-c", STARTER, CHILD, str(mark)], stdout=subprocess.PIPE, text=True)
    try:
        child = int(starter.stdout.readline())
        deadline = time.monotonic() + 30
        while not Path(f"{mark}.up").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _dies_with(starter, child) and mark.read_text() == "SIGTERM"
    finally:
        if starter.poll() is None:
            starter.kill()
