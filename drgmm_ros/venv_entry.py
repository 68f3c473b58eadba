"""The venv's console scripts (``[project.scripts]`` of pyproject.toml): the loopback DDS set-up of this
repository's venv (:func:`drgmm_ros.env.configure`, where the user has not set it), then the plain entry point.

The colcon install's executables (``ros2 run drgmm_ros policy_node``, setup.py) are the plain entry points of
:data:`ENTRY_POINTS`: they take the user's ROS environment as it is.
"""

from __future__ import annotations

from importlib import import_module
from typing import Callable

from . import env

#: console script -> its plain entry point (what setup.py installs for colcon; tests/install/test_dockerfile.py keeps the
#: two lists equal)
ENTRY_POINTS = {name: f"drgmm_ros.{name}:main" for name in (
    "perception_node", "context_node", "policy_node", "learner_node", "camera_sim_node", "executor_sim_node",
    "teach_node")}
ENTRY_POINTS["drgmm"] = "drgmm_ros.cli:main"


def _venv(name: str) -> Callable[[], int]:
    module, func = ENTRY_POINTS[name].split(":")

    def entry() -> int:
        env.configure()
        return getattr(import_module(module), func)()

    entry.__name__ = entry.__qualname__ = name
    entry.__doc__ = f"``.venv/bin/{name}``: loopback DDS where unset, then ``{ENTRY_POINTS[name]}``."
    return entry


perception_node = _venv("perception_node")
context_node = _venv("context_node")
policy_node = _venv("policy_node")
learner_node = _venv("learner_node")
camera_sim_node = _venv("camera_sim_node")
executor_sim_node = _venv("executor_sim_node")
teach_node = _venv("teach_node")
drgmm = _venv("drgmm")
