"""Set-up of the test process and the suite's tiers.

Set-up: this run's DDS domain and loopback DDS for the participants the tests create in-process
(rosutil.configure_test_process), before any test module is imported; child processes get the same from
rosutil.ros_env.

Tiers, by the directory a test lives in (``tests/<package>/``): ``tests/ros`` holds the tests that start nodes or
other processes or talk over DDS (marked ``ros``), ``tests/install`` those that build or install the packages (``install``); a test
marked ``slow`` in its module takes minutes of one core. The pure tests are everything else:
``make test-fast`` (``-m "not ros and not install and not slow"``).

Parallel runs (pytest-xdist, ``make test``): each worker takes its own DDS domain (rosutil). With ``--dist loadgroup``
the tests of one ``ros`` or ``install`` module stay together on one worker (``xdist_group`` named for the module), so
that a module's expensive fixture (a node, a colcon build, a wheel, a set of taught demonstrations) is built once per
run, not once per worker; the pure tests are shared out one by one.
"""

from __future__ import annotations

import os
import random
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
#: directory under tests/ -> the marker of every test in it
TIERS = {"ros": "ros", "install": "install"}


def pytest_configure(config) -> None:
    # a test module may import another tier's (tests/ros/test_policy_node uses tests/robot/test_policy_core): every
    # tier's directory is importable, whichever tiers the run collects
    for tier in sorted(p for p in HERE.iterdir() if p.is_dir() and p.name.isidentifier() and p.name != "__pycache__"):
        if str(tier) not in sys.path:
            sys.path.append(str(tier))
    if "PYTEST_XDIST_WORKER" not in os.environ:  # the run's own process: one base domain that the workers share out
        os.environ.setdefault("DRGMM_TEST_DOMAIN", str(random.Random(os.getpid() ^ time.time_ns()).randrange(1, 102)))
    import rosutil

    rosutil.configure_test_process()


def pytest_sessionfinish(session, exitstatus) -> None:
    # the run's own process, once its workers are done: the shared memory its killed nodes left (rosutil)
    if "PYTEST_XDIST_WORKER" not in os.environ:
        import rosutil

        rosutil.clean_dead_shm()


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        try:
            parts = Path(item.fspath).resolve().relative_to(HERE).parts
        except ValueError:
            continue
        if parts[0] in TIERS:
            item.add_marker(getattr(pytest.mark, TIERS[parts[0]]))
            if item.get_closest_marker("xdist_group") is None:
                item.add_marker(pytest.mark.xdist_group("/".join(parts)))
