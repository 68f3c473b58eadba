"""What importing a real robot's nodes, their plumbing and their conversions loads (issue 19 item 5, issue 20
item 9).

Each module is imported in a fresh interpreter and the test reads what that put in ``sys.modules``. A real robot's
nodes (policy, learner, teach, perception) and their plumbing load neither the simulator (``drgmm_core.sim``) nor a
shipped task's modules (``drgmm_core.tasks.<task>``; the generic task-file reader is not one); the nodes that do not
see (policy, learner, teach) and every conversion family but vision load no OpenCV either.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from drgmm_core.tasks.task_file import shipped_tasks
from rosutil import ros_env

OPENCV = ("cv2",)
SIMULATOR = ("drgmm_core.sim",)
#: a shipped task's package or module (feeding, peg, ...)
TASKS = tuple(f"drgmm_core.tasks.{name}" for name in sorted(shipped_tasks()))

#: the conversion families a node that does not see imports
BLIND_CONVERSIONS = ["drgmm_ros.conversions"] + [f"drgmm_ros.conversions.{family}" for family in (
    "interfaces", "time", "std", "context", "trajectory", "act", "learning", "geometry", "diagnostics")]
#: a real robot's nodes that do not see, and their plumbing (each also imported alone: what a node imports lazily
#: later is covered too)
BLIND_NODES = ["drgmm_ros.policy_node", "drgmm_ros.learner_node", "drgmm_ros.teach_node", "drgmm_ros.context_node",
               "drgmm_ros.controller_client", "drgmm_ros.model_reloader", "drgmm_ros.node_utils",
               "drgmm_ros.action_call", "drgmm_ros.participant", "drgmm_ros.tf", "drgmm_ros.robot_description"]


def loaded(module: str) -> set[str]:
    """The names in ``sys.modules`` after importing ``module`` in a fresh interpreter (the test's ROS environment)."""
    code = "import importlib, json, sys; importlib.import_module(sys.argv[1]); print(json.dumps(sorted(sys.modules)))"
    run = subprocess.run([sys.executable, "-c", code, module], env=ros_env(), capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, f"importing {module} failed:\n{run.stderr[-3000:]}"
    return set(json.loads(run.stdout.strip().splitlines()[-1]))


def among(modules: set[str], packages: tuple[str, ...]) -> list[str]:
    """The modules that are one of ``packages`` or inside one."""
    return sorted(m for m in modules if any(m == p or m.startswith(p + ".") for p in packages))


@pytest.mark.parametrize("module", BLIND_CONVERSIONS + BLIND_NODES)
def test_what_does_not_see_loads_no_opencv_simulator_or_task(module):
    mods = loaded(module)
    assert module in mods
    assert not among(mods, OPENCV + SIMULATOR + TASKS), f"{module} loads {among(mods, OPENCV + SIMULATOR + TASKS)}"


@pytest.mark.parametrize("module", ["drgmm_ros.perception_node", "drgmm_ros.conversions.vision"])
def test_what_sees_loads_opencv_but_no_simulator_or_task(module):
    mods = loaded(module)
    assert among(mods, OPENCV), f"{module} does not load OpenCV: this test's module names are out of date"
    assert not among(mods, SIMULATOR + TASKS), f"{module} loads {among(mods, SIMULATOR + TASKS)}"


def test_the_simulated_nodes_load_the_simulator_and_a_task():
    """The names this test looks for are the ones the simulator's and the tasks' modules have."""
    mods = loaded("drgmm_ros.camera_sim_node")
    assert among(mods, SIMULATOR) and among(mods, TASKS) and among(mods, OPENCV)
    assert "drgmm_core.sim.jtc.controller" in loaded("drgmm_ros.executor_sim_node")
