"""What an installed drgmm holds and does outside the checkout: the wheel's subpackages and package data (Fast DDS
profile, params files, shipped models), the installed package finding them, the entry point choosing the BLAS
threads, and importing the library changing nothing (environment, BLAS threads, no rclpy, no pyplot).

The colcon install is checked by tests/install/test_colcon_build.py, its setup.py by tests/install/test_dockerfile.py."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BRINGUP_CONFIG = REPO / "ros2_ws" / "src" / "drgmm_bringup" / "config"
MODELS = ("letters", "feeding", "feeding_mistaught", "peg", "peg_robot")
TASKS = ("feeding", "peg")  # the shipped task files (drgmm_core.tasks.task_file.shipped_tasks)
NODES = ("perception_node", "policy_node", "learner_node", "camera_sim_node", "executor_sim_node", "teach_node")


def repo_packages() -> set[str]:
    """Every package and subpackage of drgmm_core and drgmm_ros in the checkout."""
    return {".".join(p.parent.relative_to(REPO).parts) for top in ("drgmm_core", "drgmm_ros")
            for p in (REPO / top).rglob("__init__.py") if "__pycache__" not in p.parts}


def package_data() -> dict[str, Path]:
    """Wheel path -> checkout file of every data file an install must hold."""
    out = {"drgmm_ros/config/fastdds_localhost.xml": REPO / "drgmm_ros" / "config" / "fastdds_localhost.xml"}
    for f in sorted(BRINGUP_CONFIG.glob("*.yaml")):
        out[f"drgmm_ros/config/{f.name}"] = f
    for name in MODELS:
        out[f"drgmm_core/experiments/models/{name}.npz"] = REPO / "models" / f"{name}.npz"
    for name in TASKS:
        (f,) = [f for f in (REPO / "drgmm_core" / "tasks").glob(f"**/{name}.task.yaml")]
        out[f.relative_to(REPO).as_posix()] = f
    return out


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "-q", "-w", str(out)],
                       capture_output=True, text=True, timeout=600)
    if p.returncode != 0 and "No matching distribution found for setuptools" in p.stdout + p.stderr:
        pytest.skip("no setuptools for the isolated build (no package index)")
    assert p.returncode == 0, (p.stdout + p.stderr)[-3000:]
    (whl,) = out.glob("drgmm-*.whl")
    return whl


def test_wheel_holds_every_subpackage_and_the_package_data(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        packages = repo_packages()
        assert {"drgmm_core.model", "drgmm_core.robot", "drgmm_core.tasks", "drgmm_core.experiments",
                "drgmm_core.sim", "drgmm_ros"} <= packages
        missing = sorted(p for p in packages if p.replace(".", "/") + "/__init__.py" not in names)
        assert not missing, f"subpackages missing from the wheel: {missing}"
        for inside, source in package_data().items():
            assert inside in names, f"{inside} missing from the wheel"
            assert z.read(inside) == source.read_bytes(), f"{inside} is not {source}"  # the file, not a link
        entry_points = z.read("drgmm-0.1.0.dist-info/entry_points.txt").decode()
    for script in ("drgmm", *NODES):
        assert f"{script} = drgmm_ros." in entry_points, script


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed; its dependencies come from this venv's site-packages (a .pth line),
    not the checkout (this venv's editable install is not active there)."""
    env_dir = tmp_path_factory.mktemp("fresh") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True, timeout=120)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # addsitedir: this venv's own .pth files too (pinocchio's cmeel prefix); its editable drgmm finder comes after
    # the fresh site-packages, where the wheel's drgmm_core is found first
    (site / "deps.pth").write_text(f"import site; site.addsitedir({sysconfig.get_paths()['purelib']!r})\n")
    p = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q", str(wheel)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, (p.stdout + p.stderr)[-3000:]
    return env_dir


def run_installed(env_dir: Path, code: str, cwd: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DRGMM_LETTERS_DIR")}
    p = subprocess.run([str(env_dir / "bin" / "python"), "-c", code], capture_output=True, text=True, cwd=cwd,
                       env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


INSTALLED_CHECK = """
import importlib, json, sys
from importlib import resources
import drgmm_core, drgmm_ros
from drgmm_core.experiments import datasets, shipped
from drgmm_core.model import DrGmmModel
subpackages = {n: importlib.import_module(n).__file__ for n in sys.argv[1:] if n}
m = DrGmmModel.load(shipped.path_of("feeding"))
config = resources.files("drgmm_ros") / "config"
print(json.dumps({"core": drgmm_core.__file__, "models_dir": str(shipped.MODELS_DIR),
                  "models": {n: shipped.path_of(n).is_file() for n in shipped.NAMES},
                  "shipped": m.provenance_["shipped"], "config": sorted(p.name for p in config.iterdir()),
                  "letters": [str(p) for p in datasets.letters_dir_candidates()], "subpackages": subpackages}))
"""


def test_installed_wheel_finds_its_models_and_config(installed, tmp_path):
    packages = sorted(p for p in repo_packages() if p.startswith("drgmm_core"))  # drgmm_ros needs rclpy
    code = INSTALLED_CHECK.replace("sys.argv[1:]", repr(packages))
    out = run_installed(installed, code, tmp_path)
    site = Path(out["core"]).parents[1]
    assert REPO not in Path(out["core"]).parents, "the checkout was imported, not the installed wheel"
    assert Path(out["models_dir"]) == site / "drgmm_core" / "experiments" / "models"
    assert out["models"] == {n: True for n in MODELS} and out["shipped"] == "feeding"
    assert {"fastdds_localhost.xml", *(f.name for f in BRINGUP_CONFIG.glob("*.yaml"))} <= set(out["config"])
    assert all(site in Path(f).parents for f in out["subpackages"].values())
    # no checkout, no DRGMM_LETTERS_DIR: the letters are looked for beside the current directory only
    assert out["letters"] == [str(tmp_path.resolve().parent / "shared" / "data" / "2Dletters")]


def test_installed_console_script_runs_a_model_command(installed, tmp_path):
    site_model = run_installed(installed, "import json; from drgmm_core.experiments import shipped; "
                                          "print(json.dumps(str(shipped.path_of('peg'))))", tmp_path)
    p = subprocess.run([str(installed / "bin" / "drgmm"), "inspect", site_model, "--json"], capture_output=True,
                       text=True, cwd=tmp_path, timeout=300)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["n_components"] >= 1


# ----------------------------------------------------------------------------------------------- side effects
IMPORT_ALL = """
import importlib, json, os, pkgutil, sys
from threadpoolctl import threadpool_info
for lib in ("numpy", "scipy.linalg", "cv2", "pinocchio", "gudhi"):  # third-party imports may change the
    try:                                                           # environment (cv2 extends LD_LIBRARY_PATH):
        importlib.import_module(lib)                               # not drgmm's doing
    except ImportError:
        pass
before_env = dict(os.environ)
before_blas = sorted(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas")
import drgmm_core
names = sorted(m.name for m in pkgutil.walk_packages(drgmm_core.__path__, "drgmm_core."))
for name in names:
    if name != "drgmm_core.experiments.figures":
        importlib.import_module(name)
drawing = sorted(m for m in ("matplotlib", "tqdm") if m in sys.modules)
importlib.import_module("drgmm_core.experiments.figures")
print(json.dumps({"names": names, "env_changed": sorted(k for k in set(before_env) | set(os.environ)
                                                        if before_env.get(k) != os.environ.get(k)),
                  "blas_before": before_blas,
                  "blas_after": sorted(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"),
                  "drawing_before_figures": drawing, "rclpy": "rclpy" in sys.modules,
                  "pyplot": "matplotlib.pyplot" in sys.modules}))
"""


def test_importing_the_library_changes_nothing():
    env = dict(os.environ, OPENBLAS_NUM_THREADS="2", OMP_NUM_THREADS="2", MKL_NUM_THREADS="2")
    p = subprocess.run([sys.executable, "-c", IMPORT_ALL], capture_output=True, text=True, env=env, cwd=REPO,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert {"drgmm_core.model", "drgmm_core.robot", "drgmm_core.tasks", "drgmm_core.experiments"} <= set(out["names"])
    assert out["env_changed"] == []
    assert set(out["blas_after"]) == {2} and set(out["blas_before"]) == {2}  # nobody pinned the threads
    assert out["rclpy"] is False, "a drgmm_core module imports rclpy"
    assert out["drawing_before_figures"] == [], "matplotlib/tqdm imported where nothing is drawn"
    assert out["pyplot"] is False, "the figures use pyplot (global figure manager, backend)"


DRAW_ALL = """
import json, sys
from pathlib import Path
import numpy as np
import matplotlib
from drgmm_core import DrGmmModel
from drgmm_core.experiments import feeding, learning_demo, shipped
from drgmm_core.experiments.peg import report as peg_report, settings as peg_settings
from drgmm_core.tasks import peg as peg_task
from drgmm_core.tasks.feeding import random_scene
out = Path(sys.argv[1])
rows = [{"episode": i, "status": "ok", "reward": -1.0 + 0.1 * i, "model_version": i // 2} for i in range(6)]
written = [learning_demo.plot_learning_curve(rows, 2, out / "demo.png"),
           feeding.plot_scene(DrGmmModel.load(shipped.path_of("feeding")), random_scene(np.random.default_rng(0)),
                              None, out / "feeding.png", n_samples=1),
           peg_report.plot_learning_curves({m: np.zeros((2, 3)) for m in peg_settings.METHODS}, out / "curves.png",
                                           {"n_samples": 4, "n_trials": 2}),
           peg_report.plot_final_trajectories(DrGmmModel.load(shipped.path_of("peg")), peg_task.make_task(0),
                                              out / "final.png", per_component=1)]
print(json.dumps({"written": [Path(p).stat().st_size for p in written], "pyplot": "matplotlib.pyplot" in sys.modules,
                  "backend": matplotlib.rcParams["backend"]}))
"""


def test_drawing_the_experiment_figures_changes_no_matplotlib_state(tmp_path):
    # a user's backend choice (here svg) survives: the figures are drawn on Figure objects, without pyplot
    env = dict(os.environ, MPLBACKEND="svg")
    p = subprocess.run([sys.executable, "-c", DRAW_ALL, str(tmp_path)], capture_output=True, text=True, env=env,
                       cwd=REPO, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert len(out["written"]) == 4 and min(out["written"]) > 5_000
    assert out["pyplot"] is False, "an experiment figure is drawn with pyplot"
    assert out["backend"] == "svg", "drawing a figure switched the matplotlib backend"


CONFIGURE = """
import importlib.util, json, os, sys
import numpy
spec = importlib.util.spec_from_file_location("threads", sys.argv[1])
threads = importlib.util.module_from_spec(spec)
spec.loader.exec_module(threads)
assert "scipy" not in sys.modules
report = threads.configure_blas(1)
import scipy.linalg  # its own OpenBLAS, loaded after the call
print(json.dumps({"report": [r["num_threads"] for r in report],
                  "after": [r["num_threads"] for r in threads.blas_report()],
                  "env": [os.environ[v] for v in threads.BLAS_ENV_VARS]}))
"""


def test_configure_blas_sets_the_loaded_and_the_later_libraries():
    env = dict(os.environ, OPENBLAS_NUM_THREADS="2", OMP_NUM_THREADS="2", MKL_NUM_THREADS="2")
    p = subprocess.run([sys.executable, "-c", CONFIGURE, str(REPO / "drgmm_core" / "threads.py")],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["report"] and set(out["report"]) == {1}
    assert len(out["after"]) >= len(out["report"]) and set(out["after"]) == {1}
    assert out["env"] == ["1", "1", "1"]
    from drgmm_core.threads import configure_blas

    with pytest.raises(ValueError):
        configure_blas(0)


def test_letters_lookup_order(monkeypatch, tmp_path):
    from drgmm_core.experiments import datasets

    monkeypatch.setenv("DRGMM_LETTERS_DIR", str(tmp_path / "mine"))
    assert datasets.letters_dir_candidates() == [tmp_path / "mine"]
    assert datasets.default_letters_dir() == tmp_path / "mine"
    monkeypatch.delenv("DRGMM_LETTERS_DIR")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    cands = datasets.letters_dir_candidates()
    assert cands[0] == REPO.parent / "shared" / "data" / "2Dletters"  # beside the checkout, whatever the cwd
    assert cands[-1] == tmp_path / "shared" / "data" / "2Dletters"
    letters = tmp_path / "shared" / "data" / "2Dletters"
    letters.mkdir(parents=True)
    (letters / "A.mat").write_bytes(b"")
    assert datasets.default_letters_dir() == (cands[0] if (cands[0] / "A.mat").is_file() else letters)
