"""Rooms that show what they hold (issue 20 item 9): the nodes of a real robot — policy, perception, context,
learner, teach — and the plumbing they import load neither the simulators (``drgmm_core.sim``) nor a task's own
modules (``drgmm_core.tasks.<task>``: its scene, look, demonstrations, teacher, reward); a task reaches them as a
file, through the generic ``drgmm_core.tasks.task_file`` and ``.resolve``.

Checked twice:

* in a fresh interpreter per node: import the node's module, run what every node runs at start without DDS (its
  robot parameters' table, each shipped task resolved with its model), list ``sys.modules``;
* on the sources' import graph from each node module: every import of a drgmm_ros module counts, also one inside a
  function (the node calls it: a lazy import is an import all the same); of a drgmm_core module its module-level
  imports (a core function's lazy import runs only when it is called: the first check runs what the nodes call).

Each check is also shown an offender and must name it.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
#: the nodes a real robot runs (the simulators, camera_sim_node and executor_sim_node, are the others)
REAL_NODES = ("policy_node", "perception_node", "learner_node", "teach_node", "context_node")
#: the packages whose import graph is followed
OWN = ("drgmm_core", "drgmm_ros")


def task_packages(root: Path = REPO) -> tuple[str, ...]:
    """The tasks' own packages: ``drgmm_core.tasks.<name>`` for each subfolder of drgmm_core/tasks that is one."""
    tasks = root / "drgmm_core" / "tasks"
    return tuple(f"drgmm_core.tasks.{p.name}" for p in sorted(tasks.iterdir()) if (p / "__init__.py").is_file())


def forbidden(module: str, tasks: tuple[str, ...]) -> bool:
    """Whether a real robot's node may not load ``module``: the simulators or a task's own package."""
    return any(module == top or module.startswith(top + ".") for top in ("drgmm_core.sim", *tasks))


# ----------------------------------------------------------------------------------------------- run time
PROBE = """
import importlib, json, sys
importlib.import_module(sys.argv[1])
from drgmm_ros.node_utils import robot_settings
from drgmm_core.tasks.resolve import resolve_task
from drgmm_core.tasks.task_file import shipped_tasks
robot_settings()
for name in shipped_tasks():
    assert resolve_task(name).model.is_file(), name
print(json.dumps(sorted(sys.modules)))
"""


def loaded_modules(module: str) -> list[str]:
    """The modules a fresh interpreter holds after importing ``module`` and running the nodes' start-up calls."""
    p = subprocess.run([sys.executable, "-c", PROBE, module], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("node", REAL_NODES)
def test_a_real_robots_node_loads_no_simulator_and_no_task_module(node):
    tasks = task_packages()
    assert {"drgmm_core.tasks.feeding", "drgmm_core.tasks.peg"} <= set(tasks)
    loaded = loaded_modules(f"drgmm_ros.{node}")
    assert f"drgmm_ros.{node}" in loaded and "drgmm_core.tasks.resolve" in loaded
    assert [m for m in loaded if forbidden(m, tasks)] == []


def test_the_run_time_check_names_a_simulator_node_s_imports():
    """executor_sim_node is a simulator: the same probe finds drgmm_core.sim in it."""
    loaded = loaded_modules("drgmm_ros.executor_sim_node")
    assert "drgmm_core.sim.executor" in [m for m in loaded if forbidden(m, task_packages())]


# ----------------------------------------------------------------------------------------------- the sources
def module_file(root: Path, name: str) -> Path | None:
    """The source file of module ``name`` under ``root`` (a package's ``__init__.py``), None when not there."""
    p = root.joinpath(*name.split("."))
    if (p / "__init__.py").is_file():
        return p / "__init__.py"
    return p.with_suffix(".py") if p.with_suffix(".py").is_file() else None


def imports_of(root: Path, name: str) -> list[tuple[str, int]]:
    """(module, line) of the own modules ``name`` imports, with the packages on the way (importing ``a.b.c`` runs
    ``a`` and ``a.b``); all of them for a drgmm_ros module, the module-level ones for the others."""
    path = module_file(root, name)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    everywhere = name.split(".")[0] == "drgmm_ros"
    found: list[tuple[str, int]] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) and not everywhere:
                continue
            if isinstance(child, ast.Import):
                found.extend((a.name, child.lineno) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    parts = package.split(".")[:len(package.split(".")) - child.level + 1]
                    base = ".".join(parts + ([child.module] if child.module else []))
                found.append((base, child.lineno))
                found.extend((f"{base}.{a.name}", child.lineno) for a in child.names
                             if module_file(root, f"{base}.{a.name}") is not None)
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8"), str(path)))
    out = []
    for mod, line in found:
        parts = mod.split(".")
        if parts[0] in OWN:
            out.extend((".".join(parts[:i]), line) for i in range(1, len(parts) + 1)
                       if module_file(root, ".".join(parts[:i])) is not None)
    return out


def import_chains(root: Path, start: str, tasks: tuple[str, ...], bad=forbidden) -> list[str]:
    """Each module the graph from ``start`` reaches that ``bad(module, tasks)`` refuses (default
    :func:`forbidden`), with the chain of imports that reaches it."""
    parent: dict[str, tuple[str, int] | None] = {start: None}
    todo = [start]
    while todo:
        mod = todo.pop()
        for dep, line in imports_of(root, mod):
            if dep not in parent:
                parent[dep] = (mod, line)
                todo.append(dep)
    out = []
    for mod in sorted(m for m in parent if bad(m, tasks)):
        chain, cur = [mod], mod
        while parent[cur] is not None:
            cur, line = parent[cur]
            chain.append(f"{cur}:{line}")
        out.append(" <- ".join(chain))
    return out


@pytest.mark.parametrize("node", REAL_NODES)
def test_no_import_of_a_real_robots_node_reaches_a_simulator_or_a_task_module(node):
    assert import_chains(REPO, f"drgmm_ros.{node}", task_packages()) == []


def test_the_simulated_arm_s_scorer_is_generic():
    """drgmm_core.sim.executor imports no task's package: a task's scoring is reached through its reward
    function (the task file's module:function); the robot's check is drgmm_core.robot.motion."""
    def task_module(module, tasks):
        return any(module == t or module.startswith(t + ".") for t in tasks)

    assert import_chains(REPO, "drgmm_core.sim.executor", task_packages(), task_module) == []
    source = (REPO / "drgmm_core" / "sim" / "executor.py").read_text()
    assert "FeedingExecutor" not in source


def test_the_source_check_names_a_lazy_import_of_the_plumbing(tmp_path):
    """A drgmm_ros helper importing a task module inside a function is found, with its chain; the same import inside
    a drgmm_core function is not followed, a module-level one is."""
    for folder in ("drgmm_ros", "drgmm_core", "drgmm_core/tasks", "drgmm_core/tasks/box", "drgmm_core/sim"):
        (tmp_path / folder).mkdir(parents=True, exist_ok=True)
        (tmp_path / folder / "__init__.py").write_text("")
    (tmp_path / "drgmm_core" / "tasks" / "task_file.py").write_text("")
    (tmp_path / "drgmm_core" / "sim" / "camera.py").write_text("")
    (tmp_path / "drgmm_ros" / "helper.py").write_text("def spoon():\n    from drgmm_core.tasks.box import SPOON\n")
    (tmp_path / "drgmm_ros" / "a_node.py").write_text("from . import helper\nfrom drgmm_core.tasks import task_file\n")
    (tmp_path / "drgmm_core" / "core.py").write_text("def later():\n    from .sim import camera\n")
    (tmp_path / "drgmm_ros" / "b_node.py").write_text("from drgmm_core import core\n")
    tasks = task_packages(tmp_path)
    assert tasks == ("drgmm_core.tasks.box",)
    assert import_chains(tmp_path, "drgmm_ros.a_node", tasks) == [
        "drgmm_core.tasks.box <- drgmm_ros.helper:2 <- drgmm_ros.a_node:1"]
    assert import_chains(tmp_path, "drgmm_ros.b_node", tasks) == []
    (tmp_path / "drgmm_core" / "core.py").write_text("from .sim import camera\n")
    assert import_chains(tmp_path, "drgmm_ros.b_node", tasks) == [
        "drgmm_core.sim <- drgmm_core.core:1 <- drgmm_ros.b_node:1",
        "drgmm_core.sim.camera <- drgmm_core.core:1 <- drgmm_ros.b_node:1"]


def test_the_nodes_default_tool_is_the_spoon_written_out():
    """The plumbing's default tool (drgmm_ros.node_utils, values: it imports no task module) is the feeding spoon
    of drgmm_core.tasks.feeding.tool, to the last bit, and so is robot.yaml's."""
    import numpy as np
    import yaml

    from drgmm_core.tasks.feeding import SPOON_FRAME, SPOON_TOOL_OFFSET
    from drgmm_ros import node_utils

    table = node_utils.robot_settings()
    assert table["tool_frame"].default == node_utils.DEFAULT_TOOL_FRAME == SPOON_FRAME
    assert np.array_equal(table["tool_offset"].default, SPOON_TOOL_OFFSET)
    assert tuple(table["tool_offset"].default) == node_utils.DEFAULT_TOOL_OFFSET
    shipped = yaml.safe_load((REPO / "ros2_ws" / "src" / "drgmm_bringup" / "config" / "robot.yaml").read_text())
    params = shipped["/**/*"]["ros__parameters"]
    assert params["tool_frame"] == SPOON_FRAME and np.array_equal(params["tool_offset"], SPOON_TOOL_OFFSET)
