"""The Jazzy install path names only what exists: the apt packages of the Dockerfile and ros2_ws/README.md, every
dependency of every package.xml, checked against tools/jazzy_names.json (Jazzy's released packages and the rosdep
keys that resolve on Ubuntu noble, written by tools/rosdistro_names.py from a ros/rosdistro snapshot); every ROS
package the code imports is declared by the package that installs the code; the pip lines cover every other
third-party import. Each check is also fed a bad name and must refuse it."""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from functools import lru_cache
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NAMES = REPO / "tools" / "jazzy_names.json"
WS_SRC = REPO / "ros2_ws" / "src"
DOCKERFILE = REPO / "Dockerfile"
WS_README = REPO / "ros2_ws" / "README.md"
DEP_TAGS = ("depend", "build_depend", "build_export_depend", "buildtool_depend", "buildtool_export_depend",
            "exec_depend", "test_depend", "doc_depend")
#: the Python code each workspace package installs (drgmm_ros: the repository's packages, by its symlinks)
INSTALLED_CODE = {"drgmm_ros": [REPO / "drgmm_ros", REPO / "drgmm_core"],
                  "drgmm_bringup": [WS_SRC / "drgmm_bringup" / "launch"]}
#: the Python packages of each workspace package's own code (its imports of them are no dependencies)
OWN = {"drgmm_ros": {"drgmm_ros", "drgmm_core"}, "drgmm_bringup": set()}
#: pip packages the code needs by path, not by import: the Panda's URDF (drgmm_core.robot.kinematics)
DATA_PACKAGES = ("example-robot-data",)
#: Python modules whose ROS package has another name (geometry2's tf2_ros_py installs the module tf2_ros)
MODULE_PACKAGES = {"tf2_ros": "tf2_ros_py"}
#: the launch files of each workspace package (the packages their Node actions run must be declared)
LAUNCH_FILES = {"drgmm_bringup": sorted((WS_SRC / "drgmm_bringup" / "launch").glob("*.launch.py"))}


# ----------------------------------------------------------------------------------------------- the facts
@lru_cache(maxsize=1)
def facts() -> dict:
    return json.loads(NAMES.read_text())


def jazzy_packages() -> set[str]:
    return set(facts()["jazzy_packages"])


def jazzy_apt() -> set[str]:
    """The apt packages of Jazzy's releases (ros-jazzy-<name with _ as ->)."""
    return {"ros-jazzy-" + n.replace("_", "-") for n in jazzy_packages()}


def rosdep_apt(keys=None) -> set[str]:
    """The apt packages the noble rosdep keys (all, or ``keys``) resolve to."""
    rules = facts()["noble_rosdep"]
    return {p for k, (inst, *pkgs) in rules.items() if inst == "apt" and (keys is None or k in keys) for p in pkgs}


def workspace_packages() -> set[str]:
    return {ET.parse(x).getroot().findtext("name").strip() for x in WS_SRC.glob("*/package.xml")}


def canonical(dist: str) -> str:
    return re.sub(r"[-_.]+", "-", dist).lower()


# ----------------------------------------------------------------------------------------------- the sources
def shell_commands(text: str) -> list[str]:
    """Shell lines of a Dockerfile or of the README's sh blocks, continuation lines joined, comments dropped."""
    out, cur = [], ""
    for raw in text.splitlines():
        line = raw.split(" #", 1)[0] if not raw.lstrip().startswith("#") else ""
        if line.rstrip().endswith("\\"):
            cur += line.rstrip()[:-1] + " "
            continue
        out.append(cur + line)
        cur = ""
    return [c for c in out if c.strip()]


def readme_shell(path: Path = WS_README) -> str:
    return "\n".join(re.findall(r"```sh\n(.*?)```", path.read_text(), re.S))


def install_args(commands: list[str], verb: str) -> list[list[str]]:
    """The package arguments of every ``<verb> install`` (``apt-get``, ``pip3``) in the commands."""
    out = []
    for c in commands:
        for m in re.finditer(rf"\b{re.escape(verb)} install\b(.*?)(?:&&|;|\||$)", c):
            toks, args, skip = m.group(1).split(), [], False
            for t in toks:
                if skip:
                    skip = False
                elif t in ("--constraint", "-c", "-r", "--requirement", "-o"):
                    skip = True
                elif not t.startswith("-"):
                    args.append(t)
            out.append(args)
    return out


def apt_names() -> dict[str, list[str]]:
    return {"Dockerfile": [n for a in install_args(shell_commands(DOCKERFILE.read_text()), "apt-get") for n in a],
            "ros2_ws/README.md": [n for a in install_args(shell_commands(readme_shell()), "apt-get") for n in a]}


def pip_specs() -> dict[str, list[str]]:
    return {"Dockerfile": [n for a in install_args(shell_commands(DOCKERFILE.read_text()), "pip3") for n in a],
            "ros2_ws/README.md": [n for a in install_args(shell_commands(readme_shell()), "pip3") for n in a]}


def pip_name(spec: str) -> str:
    return canonical(re.split(r"[=<>!~;\[ ]", spec.strip("'\""), maxsplit=1)[0])


def manifest_deps(xml: Path) -> list[str]:
    root = ET.parse(xml).getroot()
    return [e.text.strip() for tag in DEP_TAGS for e in root.findall(tag)]


def code_imports(paths: list[Path]) -> dict[str, bool]:
    """Top-level absolute imports of the Python files under ``paths`` -> whether every one is optional (inside a
    ``try`` that catches ImportError, or under an ``if`` on ``sys.version_info``)."""
    out: dict[str, bool] = {}

    def visit(node: ast.AST, guarded: bool) -> None:
        for child in ast.iter_child_nodes(node):
            g = guarded
            if isinstance(node, ast.Try) and child in node.body:
                g = guarded or any(_catches_import_error(h) for h in node.handlers)
            if isinstance(node, ast.If) and child is not node.test and "version_info" in ast.unparse(node.test):
                g = True
            names = []
            if isinstance(child, ast.Import):
                names = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom) and child.level == 0 and child.module:
                names = [child.module]
            for n in names:
                top = n.split(".")[0]
                out[top] = out.get(top, True) and g
            visit(child, g)

    for p in paths:
        for f in (sorted(p.rglob("*.py")) if p.is_dir() else [p]):
            if "__pycache__" not in f.parts:
                visit(ast.parse(f.read_text(), str(f)), False)
    return out


def launch_node_packages(files: list[Path]) -> set[str]:
    """The ``package=`` string constants of the calls in the launch files (``Node(package="rviz2", ...)``)."""
    out = set()
    for f in files:
        for call in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(call, ast.Call):
                out.update(k.value.value for k in call.keywords if k.arg == "package"
                           and isinstance(k.value, ast.Constant) and isinstance(k.value.value, str))
    return out


def _catches_import_error(h: ast.ExceptHandler) -> bool:
    names = [h.type] if not isinstance(h.type, ast.Tuple) else list(h.type.elts)
    return h.type is None or any(isinstance(n, ast.Name) and n.id in ("ImportError", "ModuleNotFoundError",
                                                                      "Exception") for n in names)


# ----------------------------------------------------------------------------------------------- the checks
def apt_problems(names: list[str]) -> list[str]:
    """Apt names that are no Jazzy package and no package a noble rosdep key resolves to."""
    known = jazzy_apt() | rosdep_apt()
    return [f"{n}: no Jazzy package and no apt package of a rosdep key on noble" for n in names if n not in known]


def manifest_problems(deps: list[str]) -> list[str]:
    """Dependencies that are no Jazzy package, no noble rosdep key and no workspace package."""
    known = jazzy_packages() | set(facts()["noble_rosdep"]) | workspace_packages()
    return [f"{d}: no Jazzy package, no rosdep key resolving on noble, no package of ros2_ws/src" for d in deps
            if d not in known]


def ros_import_problems(package: str, imports: dict[str, bool], declared: list[str], own: set[str]) -> list[str]:
    """ROS packages (Jazzy's or the workspace's) that ``package``'s code imports but its package.xml lacks."""
    ros = jazzy_packages() | workspace_packages()
    out = []
    for top in sorted(imports):
        pkg = MODULE_PACKAGES.get(top, top)
        if pkg in ros and top not in own and pkg not in declared:
            out.append(f"{package}: imports {top} but its package.xml does not declare {pkg}")
    return out


def launch_problems(package: str, run: set[str], declared: list[str]) -> list[str]:
    """ROS packages whose executables ``package``'s launch files run but its package.xml does not declare."""
    return [f"{package}: its launch files run {p} but its package.xml does not declare it" for p in sorted(run)
            if p not in declared and p != package]


def pip_problems(imports: dict[str, bool], pip: list[str], declared: list[str], own: set[str],
                 dists: dict[str, list[str]]) -> list[str]:
    """Third-party imports (no stdlib, no ROS package, not the package's own) that neither a pip name nor a declared
    rosdep key's apt library (python3-<distribution>) provides; optional imports of no installed distribution are
    left out."""
    ros = jazzy_packages() | workspace_packages()
    pip_names = {pip_name(s) for s in pip}
    apt = rosdep_apt(set(declared))
    out = []
    for top, optional in sorted(imports.items()):
        if top in sys.stdlib_module_names or MODULE_PACKAGES.get(top, top) in ros or top in own or \
                top == "__future__":
            continue
        found = dists.get(top)
        if not found:
            if not optional:
                out.append(f"{top}: imported, but no distribution of this venv provides it")
            continue
        if not any(canonical(d) in pip_names or f"python3-{d.lower()}" in apt or f"python3-{canonical(d)}" in apt
                   for d in found):
            out.append(f"{top} ({', '.join(found)}): in no pip line and no declared rosdep key")
    return out


def superfluous_pip(pip: list[str], imports: dict[str, bool], dists: dict[str, list[str]],
                    requires=None) -> list[str]:
    """Pip names that no import of the code needs: neither the distribution of an imported module, nor a
    :data:`DATA_PACKAGES` one, nor a requirement (transitively, as this venv's metadata states it) of those."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import requires as metadata_requires

    requires = requires or metadata_requires
    needed = {canonical(d) for top in imports for d in dists.get(top, [])} | {canonical(d) for d in DATA_PACKAGES}
    todo = list(needed)
    while todo:
        try:
            reqs = requires(todo.pop()) or []
        except PackageNotFoundError:
            continue
        for r in reqs:
            if "extra ==" in r:
                continue
            n = pip_name(r)
            if n not in needed:
                needed.add(n)
                todo.append(n)
    return [f"{pip_name(s)}: no import of the code needs it" for s in pip if pip_name(s) not in needed]


# ----------------------------------------------------------------------------------------------- the tests
def test_the_names_file_is_a_jazzy_noble_snapshot():
    f = facts()
    assert re.fullmatch(r"[0-9a-f]{40}", f["rosdistro_commit"])
    assert f["distribution"] == "jazzy" and f["platform"] == "ubuntu:noble"
    assert f["jazzy_packages"] == sorted(set(f["jazzy_packages"])) and len(f["jazzy_packages"]) > 1000
    assert {"rclpy", "control_msgs", "pinocchio", "ros2launch"} <= jazzy_packages()
    assert "example_robot_data" not in jazzy_packages() and "example-robot-data" not in f["noble_rosdep"]
    assert f["noble_rosdep"]["python3-numpy"] == ["apt", "python3-numpy"]


def test_every_apt_name_exists_on_jazzy_noble():
    names = apt_names()
    assert names["Dockerfile"] and names["ros2_ws/README.md"]
    for where, pkgs in names.items():
        assert apt_problems(pkgs) == [], where
    assert "ros-jazzy-example-robot-data" not in {n for p in names.values() for n in p}


def test_the_apt_check_refuses_a_name_that_does_not_exist():
    bad = ["ros-jazzy-example-robot-data", "python3-threadpoolctl", "ros-humble-rclpy"]
    assert [p.split(":")[0] for p in apt_problems(["ros-jazzy-rclpy", "python3-scipy", *bad])] == bad


def test_every_package_xml_dependency_resolves():
    for xml in sorted(WS_SRC.glob("*/package.xml")):
        deps = manifest_deps(xml)
        assert deps, xml
        assert manifest_problems(deps) == [], xml
        root = ET.parse(xml).getroot()
        for tag in DEP_TAGS:  # one declaration per name and kind
            names = [e.text.strip() for e in root.findall(tag)]
            assert len(names) == len(set(names)), (xml, tag, sorted({n for n in names if names.count(n) > 1}))


def test_the_manifest_check_refuses_a_name_that_does_not_resolve():
    assert [p.split(":")[0] for p in manifest_problems(["rclpy", "python3-numpy", "drgmm_interfaces",
                                                        "example-robot-data", "python3-threadpoolctl"])] == \
        ["example-robot-data", "python3-threadpoolctl"]


def test_every_ros_package_the_code_imports_is_declared():
    for pkg, paths in INSTALLED_CODE.items():
        declared = manifest_deps(WS_SRC / pkg / "package.xml")
        imports = code_imports(paths)
        assert {"rclpy"} <= set(imports) if pkg == "drgmm_ros" else {"launch_ros", "ament_index_python"} <= set(imports)
        assert ros_import_problems(pkg, imports, declared, OWN[pkg]) == [], pkg


def test_the_import_check_refuses_an_undeclared_ros_package():
    declared = manifest_deps(WS_SRC / "drgmm_ros" / "package.xml")
    imports = {"rclpy": False, "numpy": False, "drgmm_core": False, "tf2_ros": True}
    without = [d for d in declared if d not in ("rclpy", "tf2_ros_py")]
    assert ros_import_problems("drgmm_ros", imports, without, {"drgmm_core"}) == [
        "drgmm_ros: imports rclpy but its package.xml does not declare rclpy",
        "drgmm_ros: imports tf2_ros but its package.xml does not declare tf2_ros_py"]
    # the C++ package of the same name is not the module's
    assert ros_import_problems("drgmm_ros", {"tf2_ros": True}, [*without, "tf2_ros"], set()) != []


def test_the_import_scan_finds_guarded_and_nested_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import sys\nimport numpy\ntry:\n    import tf2_ros\nexcept ImportError:\n    pass\n"
                 "def g():\n    from control_msgs.action import X\n"
                 "if sys.version_info >= (3, 14):\n    from compression import zstd\nelse:\n"
                 "    from backports import zstd\n")
    assert code_imports([f]) == {"sys": False, "numpy": False, "tf2_ros": True, "control_msgs": False,
                                 "compression": True, "backports": True}


def test_every_package_a_launch_file_runs_is_declared():
    for pkg, files in LAUNCH_FILES.items():
        assert files, pkg
        run = launch_node_packages(files)
        assert "drgmm_ros" in run
        assert launch_problems(pkg, run, manifest_deps(WS_SRC / pkg / "package.xml")) == [], pkg
    assert launch_problems("drgmm_bringup", {"rviz2", "drgmm_ros"}, ["drgmm_ros"]) == [
        "drgmm_bringup: its launch files run rviz2 but its package.xml does not declare it"]


def test_the_pip_lines_cover_every_other_third_party_import():
    specs = pip_specs()
    assert specs["Dockerfile"] and specs["ros2_ws/README.md"]
    dists = packages_distributions()
    for pkg, paths in INSTALLED_CODE.items():
        declared = manifest_deps(WS_SRC / pkg / "package.xml")
        for where, pip in specs.items():
            assert pip_problems(code_imports(paths), pip, declared, OWN[pkg], dists) == [], (pkg, where)
    imports = {k: v for paths in INSTALLED_CODE.values() for k, v in code_imports(paths).items()}
    for where, pip in specs.items():
        assert set(DATA_PACKAGES) <= {pip_name(s) for s in pip}, where
        assert "numpy" not in {pip_name(s) for s in pip}, where  # the system numpy of rclpy's messages stays
        assert superfluous_pip(pip, imports, dists) == [], where


def test_the_superfluous_pip_check_refuses_a_name_nothing_needs():
    reqs = {"rosbags": ["lz4", "numpy", "ruamel.yaml; extra == 'x'"], "lz4": []}
    pip = ["rosbags==1", "lz4==2", "gudhi==3", "ruamel.yaml==4"]
    assert superfluous_pip(pip, {"rosbags": False}, {"rosbags": ["rosbags"]}, lambda d: reqs.get(d, [])) == [
        "gudhi: no import of the code needs it", "ruamel-yaml: no import of the code needs it"]


def test_the_pip_check_refuses_an_uncovered_import():
    declared = manifest_deps(WS_SRC / "drgmm_ros" / "package.xml")
    dists = packages_distributions()
    imports = {"numpy": False, "zxingcpp": False, "cv2": False, "json": False, "nothing_provides_this": False,
               "optional_missing": True}
    pip = ["opencv-python-headless==4.11.0.86"]
    assert pip_problems(imports, pip, declared, set(), dists) == [
        "nothing_provides_this: imported, but no distribution of this venv provides it",
        "zxingcpp (zxing-cpp): in no pip line and no declared rosdep key"]
    # numpy is covered by its declared rosdep key only
    assert pip_problems({"numpy": False}, pip, [d for d in declared if d != "python3-numpy"], set(), dists) == [
        "numpy (numpy): in no pip line and no declared rosdep key"]


def test_the_readme_installs_what_the_dockerfile_installs():
    apt, pip = apt_names(), pip_specs()
    assert sorted(apt["ros2_ws/README.md"]) == sorted(apt["Dockerfile"])
    assert sorted(pip["ros2_ws/README.md"]) == sorted(pip["Dockerfile"])
    text = readme_shell()
    assert re.search(r"rosdep install --from-paths src --ignore-src", text), "the README installs with rosdep"
    assert re.search(r"rosdep install --from-paths \S+ --ignore-src", DOCKERFILE.read_text())


def test_the_dockerfile_gives_rosdep_every_package_xml():
    copied = set(re.findall(r"^COPY (ros2_ws/src/\w+/package\.xml) ", DOCKERFILE.read_text(), re.M))
    assert copied == {str(x.relative_to(REPO)) for x in WS_SRC.glob("*/package.xml")}


def test_the_script_regenerates_the_committed_file(tmp_path):
    src = os.environ.get("DRGMM_ROSDISTRO")
    if not src:
        pytest.skip("no ros/rosdistro clone at hand: set DRGMM_ROSDISTRO to one (a checkout or a bare git dir)")
    out = tmp_path / "names.json"
    p = subprocess.run([sys.executable, str(REPO / "tools" / "rosdistro_names.py"), src, "-o", str(out),
                        "--commit", facts()["rosdistro_commit"]], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert out.read_text() == NAMES.read_text()


ROSDISTRO_FIXTURE = {
    "jazzy/distribution.yaml": """\
%YAML 1.1
---
release_platforms:
  ubuntu: [noble]
repositories:
  geometry2:
    release:
      packages: [tf2, tf2_ros_py]
      version: 0.36.0-1
  rclpy:
    release:
      version: 7.1.6-1
  only_source:
    source: {type: git, url: https://example.invalid/x.git, version: main}
  no_version:
    release: {packages: [ghost]}
type: distribution
version: 2
""",
    "rosdep/base.yaml": """\
cmake:
  ubuntu: [cmake]
python3-numpy:
  debian: [python3-numpy]
  ubuntu: [python3-numpy]
""",
    "rosdep/python.yaml": """\
python3-numpy:
  ubuntu: [not-the-first-definition]
python3-by-codename:
  ubuntu:
    jammy: [python3-old]
    noble: [python3-new, python3-new-extra]
python3-wildcard:
  ubuntu:
    '*': [python3-any]
    focal: null
python3-gone-on-noble:
  ubuntu:
    jammy: [python3-x]
    noble: null
python3-pip-only:
  ubuntu:
    pip:
      packages: [some-wheel]
python3-codename-pip:
  ubuntu:
    noble:
      pip:
        packages: [wheel-a, wheel-b]
python3-debian-only:
  debian: [python3-d]
""",
    "rosdep/ruby.yaml": "ruby:\n  ubuntu: [ruby]\n",
}


def test_the_script_reads_a_rosdistro_snapshot_as_rosdep_resolves_it(tmp_path):
    """tools/rosdistro_names.py on a small rosdistro of the test's own (a git repository), from its checkout and
    from a bare clone: released packages only; rosdep keys resolved for noble (a list, a codename, the wildcard, an
    installer key, null = unavailable; the first rule file defining a key wins)."""
    repo = tmp_path / "rosdistro"
    for rel, text in ROSDISTRO_FIXTURE.items():
        (repo / rel).parent.mkdir(parents=True, exist_ok=True)
        (repo / rel).write_text(text)
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-c", "init.defaultBranch=main"]
    for cmd in (["init", "-q", str(repo)], ["-C", str(repo), "add", "-A"], ["-C", str(repo), "commit", "-qm", "s"],
                ["clone", "-q", "--bare", str(repo), str(tmp_path / "bare.git")]):
        subprocess.run([*git, *cmd], check=True, capture_output=True, timeout=60)
    commit = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True,
                            check=True).stdout.strip()
    expected = {"distribution": "jazzy", "platform": "ubuntu:noble", "rosdistro_commit": commit,
                "jazzy_packages": ["rclpy", "tf2", "tf2_ros_py"],
                "noble_rosdep": {"cmake": ["apt", "cmake"], "python3-by-codename": ["apt", "python3-new",
                                                                                    "python3-new-extra"],
                                 "python3-codename-pip": ["pip", "wheel-a", "wheel-b"],
                                 "python3-numpy": ["apt", "python3-numpy"],
                                 "python3-pip-only": ["pip", "some-wheel"], "python3-wildcard": ["apt", "python3-any"],
                                 "ruby": ["apt", "ruby"]}}
    for src in (repo, tmp_path / "bare.git"):
        out = tmp_path / f"{src.name}.json"
        p = subprocess.run([sys.executable, str(REPO / "tools" / "rosdistro_names.py"), str(src), "-o", str(out)],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 0, p.stderr
        assert json.loads(out.read_text()) == expected, src


def test_the_script_refuses_a_directory_that_is_no_rosdistro_clone(tmp_path):
    p = subprocess.run([sys.executable, str(REPO / "tools" / "rosdistro_names.py"), str(tmp_path), "-o",
                        str(tmp_path / "x.json")], capture_output=True, text=True, timeout=60)
    assert p.returncode != 0 and len(p.stderr.strip().splitlines()) == 1 and "rosdistro" in p.stderr
    assert not (tmp_path / "x.json").exists()
