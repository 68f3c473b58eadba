"""The colcon build of ros2_ws that the Dockerfile runs (same package list), here against the venv's Jazzy wheels:
it must build and install the five node executables, the drgmm tool, the launch file and the params files, every
subpackage of drgmm_core and drgmm_ros and their package data (Fast DDS profile, params files, shipped models), and
the interfaces (messages, service, action) of drgmm_interfaces; control_msgs then comes from the underlay (the venv's
stand-in here, ros-jazzy-control-msgs on a full install)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)
COLCON = VENV / "bin" / "colcon"
NODES = ["perception_node", "policy_node", "learner_node", "camera_sim_node", "executor_sim_node", "teach_node"]


def _docker_packages() -> list[str]:
    text = (REPO / "Dockerfile").read_text()
    m = re.search(r"--packages-select((?:\s+[a-z_]+)+)", text)
    assert m, "the Dockerfile must build an explicit --packages-select list"
    return m.group(1).split()


@pytest.mark.skipif(not COLCON.exists(), reason="colcon is not installed in this venv (requirements-test.txt)")
def test_colcon_builds_what_the_dockerfile_builds(tmp_path):
    pkgs = _docker_packages()
    assert sorted(pkgs) == sorted(p.name for p in (REPO / "ros2_ws" / "src").iterdir() if (p / "package.xml").exists())
    env = dict(os.environ, AMENT_PREFIX_PATH=str(VENV), CMAKE_PREFIX_PATH=str(VENV),
               PATH=f"{VENV / 'bin'}:{os.environ.get('PATH', '')}")
    cmd = [str(COLCON), "--log-base", str(tmp_path / "log"), "build", "--packages-select", *pkgs,
           "--install-base", str(tmp_path / "install"), "--build-base", str(tmp_path / "build"),
           "--cmake-args", "-DBUILD_TESTING=OFF", f"-DCMAKE_PROJECT_INCLUDE={REPO / 'tools/cmake/venv_fixups.cmake'}",
           f"-DPython3_EXECUTABLE={sys.executable}", "-DPython3_FIND_VIRTUALENV=ONLY"]
    p = subprocess.run(cmd, cwd=REPO / "ros2_ws", env=env, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, (p.stdout + p.stderr)[-3000:]
    inst = tmp_path / "install"
    for exe in [*NODES, "drgmm"]:
        assert (inst / "drgmm_ros" / "lib" / "drgmm_ros" / exe).exists(), exe  # what `ros2 run drgmm_ros X` runs
    share = inst / "drgmm_bringup" / "share" / "drgmm_bringup"
    assert (share / "launch" / "feeding.launch.py").exists()
    for name in ("perception", "policy", "learner", "camera_sim", "executor_sim", "teach"):
        assert (share / "config" / f"{name}.yaml").exists(), name
    assert (inst / "drgmm_ros" / "share" / "drgmm_ros" / "models" / "feeding.npz").exists()
    _check_installed_packages(inst / "drgmm_ros")
    iface = inst / "drgmm_interfaces" / "share" / "drgmm_interfaces"
    for f in ("msg/Rollout.msg", "msg/Context.msg", "srv/SubmitReward.srv", "action/Act.action"):
        assert (iface / f).exists(), f
    assert not (inst / "control_msgs").exists()  # not a workspace package: the underlay (here the venv) has it
    _check_interfaces_import(inst, env)
    shutil.rmtree(tmp_path / "build", ignore_errors=True)


def _check_interfaces_import(inst: Path, env: dict) -> None:
    """With the workspace install over the venv (as `source install/setup.bash` over /opt/ros/jazzy), the Act action
    comes from the install and control_msgs from the underlay, and both work together."""
    (site,) = (inst / "drgmm_interfaces").glob("lib/python3*/site-packages")
    code = ("import drgmm_interfaces.action as a, control_msgs.action as c, ament_index_python as ai\n"
            "from rclpy.serialization import serialize_message as s\n"
            "s(a.Act.Result(acted=True)); s(c.FollowJointTrajectory.Goal())\n"
            "print(a.__file__); print(c.__file__); print(ai.get_package_prefix('control_msgs'))")
    run_env = dict(env, PYTHONPATH=str(site), AMENT_PREFIX_PATH=f"{inst / 'drgmm_interfaces'}:{VENV}",
                   LD_LIBRARY_PATH=f"{inst / 'drgmm_interfaces' / 'lib'}:{env.get('LD_LIBRARY_PATH', '')}")
    p = subprocess.run([sys.executable, "-c", code], env=run_env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    act_file, control_file, control_prefix = p.stdout.split()[-3:]
    assert Path(act_file).is_relative_to(inst), act_file
    assert Path(control_file).is_relative_to(VENV) and Path(control_prefix) == VENV, (control_file, control_prefix)


def _check_installed_packages(prefix: Path) -> None:
    """Every package of the checkout and the package data, as real files, in the install's site-packages."""
    (site,) = prefix.glob("lib/python3*/site-packages")
    packages = {".".join(p.parent.relative_to(REPO).parts) for top in ("drgmm_core", "drgmm_ros")
                for p in (REPO / top).rglob("__init__.py") if "__pycache__" not in p.parts}
    assert {"drgmm_core.model", "drgmm_core.robot", "drgmm_core.tasks", "drgmm_core.experiments",
            "drgmm_core.sim"} <= packages
    missing = sorted(p for p in packages if not (site / p.replace(".", "/") / "__init__.py").is_file())
    assert not missing, f"subpackages missing from the colcon install: {missing}"
    data = {site / "drgmm_ros" / "config" / "fastdds_localhost.xml": REPO / "drgmm_ros/config/fastdds_localhost.xml"}
    for f in (REPO / "ros2_ws" / "src" / "drgmm_bringup" / "config").glob("*.yaml"):
        data[site / "drgmm_ros" / "config" / f.name] = f
    for name in ("letters", "feeding", "peg"):
        data[site / "drgmm_core" / "experiments" / "models" / f"{name}.npz"] = REPO / "models" / f"{name}.npz"
    for installed, source in data.items():
        assert installed.is_file() and not installed.is_symlink(), installed
        assert installed.read_bytes() == source.read_bytes(), installed
