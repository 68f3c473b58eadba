"""The install of ros2_ws/README.md "Build", as far as this machine goes: the colcon build the Dockerfile runs (same
package list) against the venv's Jazzy wheels (no apt, no rosdep here; the venv holds the README's pip libraries),
once per module. It must install the node executables, the drgmm tool, the launch file and the params files, every
subpackage of drgmm_core and drgmm_ros and their package data (Fast DDS profile, params files, shipped models), and
the interfaces (messages, service, action) of drgmm_interfaces; control_msgs then comes from the underlay (the venv's
stand-in here, ros-jazzy-control-msgs on a full install). Run as the README runs them (``source install/setup.bash``,
then the executable ``ros2 run`` starts), the installed executables change no DDS variable, and the installed
perception_node turns one camera frame into a context."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import rosutil
from rosutil import DEADLINE, Participant, stop_node

REPO = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)
COLCON = VENV / "bin" / "colcon"
NODES = ["perception_node", "context_node", "policy_node", "learner_node", "camera_sim_node", "executor_sim_node",
         "teach_node"]


def _docker_packages() -> list[str]:
    text = (REPO / "Dockerfile").read_text()
    m = re.search(r"--packages-select((?:\s+[a-z_]+)+)", text)
    assert m, "the Dockerfile must build an explicit --packages-select list"
    return m.group(1).split()


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> tuple[Path, dict]:
    """The workspace built once for the module: (install base, the build's environment)."""
    if not COLCON.exists():
        pytest.skip("colcon is not installed in this venv (requirements-test.txt)")
    pkgs = _docker_packages()
    assert sorted(pkgs) == sorted(p.name for p in (REPO / "ros2_ws" / "src").iterdir() if (p / "package.xml").exists())
    base = tmp_path_factory.mktemp("colcon")
    env = dict(os.environ, AMENT_PREFIX_PATH=str(VENV), CMAKE_PREFIX_PATH=str(VENV),
               PATH=f"{VENV / 'bin'}:{os.environ.get('PATH', '')}")
    cmd = [str(COLCON), "--log-base", str(base / "log"), "build", "--packages-select", *pkgs,
           "--install-base", str(base / "install"), "--build-base", str(base / "build"),
           "--cmake-args", "-DBUILD_TESTING=OFF", f"-DCMAKE_PROJECT_INCLUDE={REPO / 'tools/cmake/venv_fixups.cmake'}",
           f"-DPython3_EXECUTABLE={sys.executable}", "-DPython3_FIND_VIRTUALENV=ONLY"]
    p = subprocess.run(cmd, cwd=REPO / "ros2_ws", env=env, capture_output=True, text=True, timeout=1800)
    assert p.returncode == 0, (p.stdout + p.stderr)[-3000:]
    shutil.rmtree(base / "build", ignore_errors=True)
    return base / "install", env


def sourced(inst: Path, env: dict, *cmd: str) -> list[str]:
    """``cmd`` run as after ``source install/setup.bash`` (the venv standing for /opt/ros/jazzy: its
    AMENT_PREFIX_PATH, PATH and site-packages), as the Dockerfile's ENTRYPOINT runs commands."""
    return ["bash", "-c", f'. "{inst}/setup.bash" && exec "$@"', "--", *cmd]


def executable(inst: Path, name: str) -> Path:
    """What ``ros2 run drgmm_ros NAME`` runs."""
    return inst / "drgmm_ros" / "lib" / "drgmm_ros" / name


def test_colcon_builds_what_the_dockerfile_builds(install):
    inst, env = install
    for exe in [*NODES, "drgmm"]:
        assert (inst / "drgmm_ros" / "lib" / "drgmm_ros" / exe).exists(), exe  # what `ros2 run drgmm_ros X` runs
    share = inst / "drgmm_bringup" / "share" / "drgmm_bringup"
    assert (share / "launch" / "drgmm.launch.py").exists()
    for name in ("perception", "policy", "learner", "camera_sim", "executor_sim", "teach"):
        assert (share / "config" / f"{name}.yaml").exists(), name
    assert (inst / "drgmm_ros" / "share" / "drgmm_ros" / "models" / "feeding.npz").exists()
    _check_installed_packages(inst / "drgmm_ros")
    iface = inst / "drgmm_interfaces" / "share" / "drgmm_interfaces"
    for f in ("msg/Rollout.msg", "msg/Context.msg", "srv/SubmitReward.srv", "action/Act.action"):
        assert (iface / f).exists(), f
    assert not (inst / "control_msgs").exists()  # not a workspace package: the underlay (here the venv) has it
    _check_interfaces_import(inst, env)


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


# ----------------------------------------------------------------------------------------------- running the install
def test_this_venv_holds_what_the_readme_installs_by_pip():
    """The libraries of ros2_ws/README.md's pip line are installed here (the venv stands for the Jazzy machine's
    site-packages in the tests below; its versions are the venv's, the README pins those for the system numpy)."""
    from importlib.metadata import PackageNotFoundError, distribution

    from test_install_names import pip_name, pip_specs

    names = [pip_name(s) for s in pip_specs()["ros2_ws/README.md"]]
    assert "zxing-cpp" in names and "example-robot-data" in names
    missing = []
    for n in names:
        try:
            distribution(n)
        except PackageNotFoundError:
            missing.append(n)
    assert not missing, f"not installed in this venv: {missing}"


def test_the_installed_executables_change_no_dds_variable(install, tmp_path):
    """Each executable of the install (its console-script file, which finds its entry point in the install's
    metadata) reaches rclpy.init with the DDS variables as the user left them: unset here (the harness of
    tests/ros/test_dds_env.py: rclpy.init reports and exits, no participant), and the code comes from the install."""
    from test_dds_env import AT_INIT, DDS_VARS, unset_env

    inst, env = install
    names = sorted(p.name for p in executable(inst, "x").parent.iterdir())
    assert names == sorted([*NODES, "drgmm"])
    base = dict(unset_env(), AMENT_PREFIX_PATH=str(VENV), PATH=env["PATH"])
    for name in names:
        argv = [name] if name != "drgmm" else ["drgmm", "context", "pub", *["0.5"] * 6, "1", "--once"]
        code = (AT_INIT + f"sys.argv = {argv!r}\n"
                "import drgmm_ros; print('FROM ' + drgmm_ros.__file__, flush=True)\n"
                f"import runpy; runpy.run_path({str(executable(inst, name))!r}, run_name='__main__')\n")
        p = subprocess.run(sourced(inst, env, sys.executable, "-c", code), env=base, capture_output=True, text=True,
                           timeout=DEADLINE, cwd=tmp_path)  # not the checkout: `python -c` imports from its cwd
        lines = p.stdout.splitlines()
        at_init = [json.loads(x[8:]) for x in lines if x.startswith("AT_INIT ")]
        assert p.returncode == 0 and len(at_init) == 1, (name, p.stdout[-1000:], p.stderr[-2000:])
        assert at_init[0] == dict.fromkeys(DDS_VARS), (name, at_init[0])
        (origin,) = [x[5:] for x in lines if x.startswith("FROM ")]
        assert Path(origin).is_relative_to(inst / "drgmm_ros"), origin


def test_the_installed_perception_node_gives_a_context_from_a_frame(install, tmp_path):
    """``ros2 run drgmm_ros perception_node`` with the installed params file (the camera pose from the
    T_table_cam fallback, base frame given: no TF, no robot here), given loopback DDS explicitly: a rendered frame
    of a QR-tagged scene comes back as the context of that scene, matched by the frame's stamp."""
    from drgmm_core.sim.camera import SIM_CAMERA_FRAME
    from drgmm_core.tasks.feeding import random_scene
    from drgmm_core.tasks.feeding import tags as FT
    from drgmm_ros.conversions import context as context_conv, time as time_conv, vision as vision_conv
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, Image

    inst, env = install
    cam = FT.feeding_camera()
    rng = np.random.default_rng(18)
    scene = random_scene(rng)
    image = vision_conv.image_to_msg(FT.render_feeding_scene(cam, scene, rng), "mono8", time_conv.time_to_msg(418.25),
                                     SIM_CAMERA_FRAME)
    info = vision_conv.camera_info_to_msg(cam, frame_id=SIM_CAMERA_FRAME)
    params = inst / "drgmm_bringup" / "share" / "drgmm_bringup" / "config" / "perception.yaml"
    T = ", ".join(repr(float(v)) for v in np.asarray(cam.T_table_cam, float).ravel())
    run_env = dict(rosutil.ros_env(), AMENT_PREFIX_PATH=str(VENV), PATH=env["PATH"])
    log = tmp_path / "perception.log"
    with open(log, "w") as out:
        proc = rosutil.popen(sourced(inst, env, str(executable(inst, "perception_node")), "--ros-args",
                                        "--params-file", str(params), "-p", "base_frame:=table",
                                        "-p", f"T_table_cam:=[{T}]", "-p", "food:=apple"),
                                env=run_env, stdout=out, stderr=subprocess.STDOUT, cwd=tmp_path)
    ros = Participant("colcon_perception_test")
    contexts = []
    try:
        reliable = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                              history=HistoryPolicy.KEEP_LAST, depth=10)
        ros.node.create_subscription(context_conv.Context, "/drgmm/context",
                                     lambda m: contexts.append(context_conv.context_from_msg(m)), reliable)
        image_pub = ros.node.create_publisher(Image, "/camera/image_raw", qos_profile_sensor_data)
        info_pub = ros.node.create_publisher(CameraInfo, "/camera/camera_info", qos_profile_sensor_data)
        ros.until(lambda: proc.poll() is not None or (image_pub.get_subscription_count() > 0
                                                      and info_pub.get_subscription_count() > 0
                                                      and ros.node.count_publishers("/drgmm/context") > 0),
                  "the installed perception_node's topics")
        assert proc.poll() is None, log.read_text()[-3000:]
        stamp = time_conv.time_from_msg(image.header.stamp)

        def arrived() -> bool:
            return any(c.stamp == stamp for c in contexts)

        for _ in range(20):  # best effort (sensor data): published again until the node has taken one
            info_pub.publish(info)
            image_pub.publish(image)
            try:
                ros.until(arrived, "the context of the frame", 3.0)
                break
            except AssertionError:
                assert proc.poll() is None, log.read_text()[-3000:]
        assert arrived(), log.read_text()[-3000:]
        c = next(c for c in contexts if c.stamp == stamp)
        assert c.frame_id == "table"
        np.testing.assert_allclose(c.values[:6], scene.context("apple")[:6], atol=0.005)
        assert c.values[6] == scene.context("apple")[6] == 2.0
        line = next(x for x in log.read_text().splitlines() if "DDS set-up:" in x)
        assert "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in line and f"ROS_DOMAIN_ID={rosutil.DOMAIN}" in line
    finally:
        ros.close()
        assert stop_node(proc) == 0, log.read_text()[-3000:]
