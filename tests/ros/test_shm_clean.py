"""rosutil.clean_dead_shm: the shared memory a killed node leaves in /dev/shm is removed at the end of a run, a live
participant's is kept."""

from __future__ import annotations

import os
import subprocess
import sys

import rosutil  # noqa: F401,I001  (tests/conftest.py set this run's domain and loopback DDS)
from rosutil import DEADLINE, Participant, clean_dead_shm, popen, ros_env, shm_files_of, wait_for

PROBE = "import rclpy, time; rclpy.init(); node = rclpy.create_node('shm_probe'); time.sleep(600)"


def test_a_killed_nodes_shared_memory_is_removed_and_a_live_ones_kept():
    peer = Participant(f"shm_clean_test_{os.getpid()}")
    try:
        mine = {f for f in shm_files_of(os.getpid()) if "port" not in f.name}  # this live participant's segments
        assert mine, "this process's participant maps no Fast DDS segment (no shared-memory transport?)"
        probe = popen([sys.executable, "-c", PROBE], env=ros_env(), stdout=subprocess.DEVNULL)
        try:
            wait_for(lambda: any("port" not in f.name for f in shm_files_of(probe.pid)), DEADLINE,
                     what="the probe's participant's segment")
            theirs = {f for f in shm_files_of(probe.pid) if "port" not in f.name} - mine
        finally:
            probe.kill()
            probe.wait()
        assert theirs and all(f.exists() for f in theirs), theirs  # what Fast DDS leaves of a killed process
        report = clean_dead_shm()
        assert "zombie segments cleaned" in report, report
        assert not any(f.exists() for f in theirs), (theirs, report)
        assert all(f.exists() for f in mine), (mine, report)
    finally:
        peer.close()
