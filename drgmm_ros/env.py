"""The DDS set-up: loopback for what this repository starts itself in its venv, the user's everywhere else.

On a Jazzy install (colcon, the Docker image) no node changes the DDS configuration: ``ROS_DOMAIN_ID``,
``ROS_AUTOMATIC_DISCOVERY_RANGE``, the Fast DDS profile files and ``RMW_IMPLEMENTATION`` are the user's, as for any
ROS node. The loopback default is applied only by

* the venv's console scripts (:mod:`drgmm_ros.venv_entry`: ``.venv/bin/policy_node``, ``.venv/bin/drgmm`` ...),
  which call :func:`configure` before the plain ``main`` that colcon installs;
* ``drgmm demo`` and ``drgmm teach-sim`` on every install: they start a simulated world of their own, whose
  processes get :func:`loopback_env`;
* ``make`` (its exports) and the tests (``tests/rosutil.py``).

:func:`configure` fills in what the user has not set (an empty value counts as unset):
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, and the two profile variables ``FASTRTPS_DEFAULT_PROFILES_FILE`` /
``FASTDDS_DEFAULT_PROFILES_FILE`` — both the user's profile when the user set one of them (Fast DDS 2 reads the
first, 3 the second: one profile for either), else the packaged ``config/fastdds_localhost.xml`` (UDP whitelisted
to 127.0.0.1, shared-memory segments of 8 MiB for camera images, 250 ms discovery announcements).
``ROS_DOMAIN_ID`` and ``RMW_IMPLEMENTATION`` are never set (rcl reads the RMW's when rclpy is imported).
:func:`describe` is the line every node logs at start. Importing this module changes nothing.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

PROFILE = Path(__file__).resolve().parent / "config" / "fastdds_localhost.xml"
#: Fast DDS 2.x (Jazzy) reads the first, Fast DDS 3 the second
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
#: every variable of the DDS set-up that :func:`describe` reports
DDS_VARS = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", *PROFILE_VARS,
            "RMW_IMPLEMENTATION")


def loopback_env(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """A copy of ``base`` (default: os.environ) with the loopback DDS settings filled in where unset (the module's
    docstring says which).

    Parameters
    ----------
    base : mapping, optional
        The environment to start from.

    Returns
    -------
    dict
        The environment for a child process of a simulated world (the demo's, the tests').
    """
    env = dict(os.environ if base is None else base)
    if not env.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    given = [env[v] for v in PROFILE_VARS if env.get(v)]
    for var in PROFILE_VARS:
        if not env.get(var):
            env[var] = given[0] if given else str(PROFILE)
    return env


def configure() -> None:
    """Apply :func:`loopback_env` to this process: for the venv's entry points and the demo only, before
    ``rclpy.init`` (the RMW reads these variables when it initialises)."""
    for k, v in loopback_env().items():
        if os.environ.get(k) != v:
            os.environ[k] = v


def describe(environ: Mapping[str, str] | None = None, rmw: str | None = None) -> str:
    """One line saying what DDS set-up a process runs with (unset values named as such).

    Parameters
    ----------
    environ : mapping, optional
        The environment (default: os.environ).
    rmw : str, optional
        The RMW in use (``rclpy.get_rmw_implementation_identifier()``); default ``RMW_IMPLEMENTATION``.

    Returns
    -------
    str
        E.g. ``DDS set-up: ROS_DOMAIN_ID=11, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, ROS_STATIC_PEERS unset,
        FASTRTPS_DEFAULT_PROFILES_FILE=/p.xml, FASTDDS_DEFAULT_PROFILES_FILE unset, RMW rmw_fastrtps_cpp``.
    """
    e = os.environ if environ is None else environ
    parts = [f"{v}={e[v]}" if e.get(v) else f"{v} unset" for v in DDS_VARS[:-1]]
    if not any(e.get(v) for v in PROFILE_VARS):
        parts.append("no Fast DDS profile file")
    parts.append(f"RMW {rmw or e.get('RMW_IMPLEMENTATION') or 'default (RMW_IMPLEMENTATION unset)'}")
    return "DDS set-up: " + ", ".join(parts)
