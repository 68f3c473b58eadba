"""DDS environment of every process the project starts: loopback only unless the user chose otherwise.

``configure()`` must run before ``rclpy`` is imported (the RMW reads the environment when it loads):

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless already set (set it to ``SUBNET`` to go beyond one machine);
* ``FASTRTPS_DEFAULT_PROFILES_FILE`` and ``FASTDDS_DEFAULT_PROFILES_FILE`` to the packaged profile
  ``config/fastdds_localhost.xml`` (UDP whitelisted to 127.0.0.1, shared memory segments of 8 MiB for camera
  images, 250 ms discovery announcements) unless already set.
"""

from __future__ import annotations

import os
from pathlib import Path

PROFILE = Path(__file__).resolve().parent / "config" / "fastdds_localhost.xml"
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def loopback_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """A copy of ``base`` (default: os.environ) with the loopback DDS settings filled in."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for var in PROFILE_VARS:
        env.setdefault(var, str(PROFILE))
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return env


def configure() -> None:
    """Apply :func:`loopback_env` to this process (call before importing rclpy)."""
    env = loopback_env()
    for k, v in env.items():
        if os.environ.get(k) != v:
            os.environ[k] = v
