"""DDS environment of every process the project starts: loopback only unless the user chose otherwise.

:func:`configure` changes this process's environment; only entry points call it (the nodes' ``main``, the
``drgmm`` command, the demo's ``main``), before ``rclpy.init`` (the RMW reads these variables when it initialises).
Importing this module changes nothing. Two variables, each only when the user has not set it:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (set it to ``SUBNET`` to go beyond one machine);
* ``FASTRTPS_DEFAULT_PROFILES_FILE`` and ``FASTDDS_DEFAULT_PROFILES_FILE`` to the packaged profile
  ``config/fastdds_localhost.xml`` (UDP whitelisted to 127.0.0.1, shared memory segments of 8 MiB for camera
  images, 250 ms discovery announcements).

``RMW_IMPLEMENTATION`` is left as it is: rcl checks it when rclpy is imported, so an entry point could not change it
for its own process anyway, and the choice of RMW is the user's. The profile applies to Fast DDS (``rmw_fastrtps_cpp``,
the Jazzy default); with another RMW, ``ROS_AUTOMATIC_DISCOVERY_RANGE`` alone keeps discovery on this machine.
"""

from __future__ import annotations

import os
from pathlib import Path

PROFILE = Path(__file__).resolve().parent / "config" / "fastdds_localhost.xml"
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def loopback_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """A copy of ``base`` (default: os.environ) with the loopback DDS settings filled in (for child processes)."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for var in PROFILE_VARS:
        env.setdefault(var, str(PROFILE))
    return env


def configure() -> None:
    """Apply :func:`loopback_env` to this process. For entry points only, before ``rclpy.init``."""
    for k, v in loopback_env().items():
        if os.environ.get(k) != v:
            os.environ[k] = v
