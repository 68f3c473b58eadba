"""tools/node_docs.py: docs/nodes.md is the template with every node's parameter tables, and it is up to date."""

from __future__ import annotations

import ast
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
TOOL = REPO / "tools" / "node_docs.py"
NODES = ("policy_node", "perception_node", "context_node", "learner_node", "teach_node", "camera_sim_node",
         "executor_sim_node")


@pytest.fixture(scope="module")
def node_docs():
    spec = importlib.util.spec_from_file_location("node_docs", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_docs_nodes_md_is_the_generated_text() -> None:
    res = subprocess.run([sys.executable, str(TOOL), "--check"], cwd=REPO, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


def test_the_check_fails_on_a_stale_file(node_docs, tmp_path: Path, monkeypatch) -> None:
    stale = tmp_path / "nodes.md"
    stale.write_text(node_docs.render() + "an edit by hand\n", encoding="utf-8")
    monkeypatch.setattr(node_docs, "OUTPUT", stale)
    monkeypatch.setattr(node_docs, "ROOT", tmp_path)
    assert node_docs.main(["--check"]) == 1
    assert node_docs.main([]) == 0 and node_docs.main(["--check"]) == 0
    assert stale.read_text(encoding="utf-8") == node_docs.render()


def test_every_node_has_one_section_and_one_parameters_placeholder(node_docs) -> None:
    """One section per node, each with its params file's tables, and the robot's once."""
    template = node_docs.TEMPLATE.read_text(encoding="utf-8")
    sections = re.findall(r"^## (\w+)$", template, re.M)
    assert sections == list(NODES)
    files = [node.removesuffix("_node") + ".yaml" for node in NODES]
    assert node_docs.PLACEHOLDER.findall(template) == ["robot.yaml", *files]
    text = node_docs.render()
    assert "{{" not in text and text.count("### Parameters") == len(NODES) + 1  # and robot.yaml's


def test_an_unknown_node_in_the_template_is_an_error_naming_it(node_docs) -> None:
    with pytest.raises(KeyError, match="camera.yaml"):
        node_docs.render("{{parameters:camera.yaml}}\n")


@pytest.mark.parametrize("node", NODES)
def test_a_node_module_docstring_is_a_few_lines_pointing_to_docs_nodes_md(node: str) -> None:
    doc = ast.get_docstring(ast.parse((REPO / "drgmm_ros" / f"{node}.py").read_text(encoding="utf-8")))
    assert doc.startswith(f"{node}: ")
    assert "docs/nodes.md" in doc and len(doc.splitlines()) <= 10, doc
