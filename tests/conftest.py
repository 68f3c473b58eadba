"""Set-up of the test process: this run's DDS domain and loopback DDS for the participants the tests create
in-process (rosutil.configure_test_process), before any test module is imported. Child processes get the same from
rosutil.ros_env."""

from __future__ import annotations


def pytest_configure(config) -> None:
    import rosutil

    rosutil.configure_test_process()
