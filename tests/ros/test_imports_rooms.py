"""A real robot's nodes import no simulator: the policy node and its controller client speak
``FollowJointTrajectory`` through drgmm_core.robot.joint_trajectory, never drgmm_core.sim (issue 20 item 9).

Each import runs in a fresh interpreter, so that what another test imported cannot hide or fake a module.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

PROBE = "import importlib, json, sys; importlib.import_module(sys.argv[1]); print(json.dumps(sorted(sys.modules)))"


def modules_loaded_by(module: str) -> list[str]:
    """Every module in sys.modules after importing ``module`` in a fresh interpreter."""
    done = subprocess.run([sys.executable, "-c", PROBE, module], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ))
    assert done.returncode == 0, f"importing {module} failed:\n{done.stderr}"
    return json.loads(done.stdout.strip().splitlines()[-1])


def simulator_modules(modules: list[str]) -> list[str]:
    return [m for m in modules if m == "drgmm_core.sim" or m.startswith("drgmm_core.sim.")]


@pytest.mark.parametrize("module", ["drgmm_ros.policy_node", "drgmm_ros.controller_client"])
def test_robot_side_nodes_load_no_simulator(module):
    loaded = modules_loaded_by(module)
    assert module in loaded
    assert simulator_modules(loaded) == []


def test_the_probe_sees_the_simulator_where_it_is_imported():
    """The check above can fail: the simulated arm's node does load drgmm_core.sim (its controller)."""
    loaded = simulator_modules(modules_loaded_by("drgmm_ros.executor_sim_node"))
    assert "drgmm_core.sim.jtc.controller" in loaded
