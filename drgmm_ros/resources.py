"""Files the nodes and the demo read, found the same way in a checkout, a wheel and a colcon install.

Lookup order of a params file ``<name>.yaml`` (:func:`params_file`):

1. ``ros2_ws/src/drgmm_bringup/config`` of the source tree this package runs from (a checkout, an editable
   install);
2. ``share/drgmm_bringup/config`` of an installed drgmm_bringup (ament index: a colcon install, a sourced
   workspace);
3. the package data ``drgmm_ros/config`` (a wheel).

A file found nowhere is an error naming the places looked at (:class:`drgmm_core.errors.DrgmmInputError`).
Nothing here imports rclpy.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from drgmm_core.errors import DrgmmInputError

SOURCE_TREE = Path(__file__).resolve().parents[1]
SOURCE_CONFIG = SOURCE_TREE / "ros2_ws" / "src" / "drgmm_bringup" / "config"
PACKAGE_CONFIG = Path(str(resources.files("drgmm_ros") / "config"))
BRINGUP = "drgmm_bringup"


def ament_prefixes() -> list[Path]:
    """The install prefixes on ``AMENT_PREFIX_PATH`` (in order, empty entries skipped)."""
    return [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def share_dir(package: str) -> Path | None:
    """``share/<package>`` of an installed ROS package (ament index), or None."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError, LookupError, OSError):  # OSError: AMENT_PREFIX_PATH not set
        return None


def config_dirs() -> list[Path]:
    """The folders :func:`params_file` looks in, in order (those that exist)."""
    out = [SOURCE_CONFIG]
    share = share_dir(BRINGUP)
    if share is not None:
        out.append(share / "config")
    out.append(PACKAGE_CONFIG)
    return [d for d in out if d.is_dir()]


def params_file(name: str) -> Path:
    """The params file ``<name>.yaml`` (``policy``, ``robot``, ...) of the node suite.

    Parameters
    ----------
    name : str
        File name without ``.yaml``.

    Returns
    -------
    Path
        The first existing file of the lookup order (module docstring).

    Raises
    ------
    DrgmmInputError
        When no folder of the lookup order holds it.
    """
    for d in config_dirs():
        f = d / f"{name}.yaml"
        if f.is_file():
            return f
    looked = [str(SOURCE_CONFIG), f"share/{BRINGUP}/config (ament index)", "drgmm_ros/config (package data)"]
    raise DrgmmInputError(f"params file {name}.yaml not found in {', '.join(looked)}: install drgmm_bringup "
                          "(colcon build) or run from the source tree")
