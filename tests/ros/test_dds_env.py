"""Who sets the DDS environment: the plain entry points (what colcon installs, ``ros2 run drgmm_ros X``) change no
DDS variable; the venv's console scripts (drgmm_ros.venv_entry), make, and the simulated worlds of ``drgmm demo`` and
``drgmm teach-sim`` (on every install) fill in the loopback default where the user set nothing and keep what the
user set; a running node uses the profile and discovery range it is given.

No traffic beyond loopback: a process whose DDS variables are unset never initialises rclpy here (its ``rclpy.init``
is replaced by one that reports the environment and exits); every node that really starts has
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a profile whitelisting 127.0.0.1 — the packaged one, or a copy of it
with another port base (a marker: the node's sockets show which profile Fast DDS read).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from importlib.metadata import distribution
from pathlib import Path

import pytest

import rosutil
from rosutil import DEADLINE, ros_env, stop_node, wait_for

from drgmm_ros import env as ros_env_mod
from drgmm_ros.venv_entry import ENTRY_POINTS

#: the loopback switch deprecated since Jazzy (ROS_AUTOMATIC_DISCOVERY_RANGE replaces it): it must not be used, and
#: no entry point may set it; the name is built so that the literal appears nowhere in the repository
DEPRECATED_LOCALHOST_VAR = "ROS_" + "LOCALHOST_ONLY"
DDS_VARS = (*ros_env_mod.DDS_VARS, DEPRECATED_LOCALHOST_VAR)
VENV_BIN = Path(sys.executable).parent
#: the command line each entry point is run with (the drgmm tool: a ROS command)
ARGV = {name: [name] for name in ENTRY_POINTS}
ARGV["drgmm"] = ["drgmm", "context", "pub", "0.45", "-0.15", "0.45", "0.15", "0.75", "0.0", "1", "--once"]
#: Fast DDS's default port base and domain gain (RTPS well-known ports: base + gain * domain + offsets)
PORT_BASE, DOMAIN_GAIN = 7400, 250
#: the marker profile's port base: its domains' ports (up to 4400 + 250 * 102) stay below the kernel's ephemeral range
MARKER_PORT_BASE = 4400

# replaces rclpy.init: prints the DDS variables as the entry point left them, and exits before any participant
AT_INIT = textwrap.dedent(f"""
    import json, os, sys
    import rclpy

    def _report_and_exit(*args, **kwargs):
        print("AT_INIT " + json.dumps({{v: os.environ.get(v) for v in {DDS_VARS!r}}}), flush=True)
        os._exit(0)

    rclpy.init = _report_and_exit
""")


def unset_env(**given: str) -> dict[str, str]:
    """This run's child environment without any DDS variable (as on a machine where the user set none), plus
    ``given``."""
    e = ros_env()
    for v in DDS_VARS:
        e.pop(v, None)
    e.update(given)
    return e


def env_at_init(code: str, env: dict[str, str], argv: list[str]) -> dict[str, str | None]:
    """The DDS variables when ``code`` (an entry point's call) reaches rclpy.init."""
    full = AT_INIT + f"sys.argv = {argv!r}\n" + code
    p = subprocess.run([sys.executable, "-c", full], env=env, capture_output=True, text=True, timeout=DEADLINE)
    lines = [x for x in p.stdout.splitlines() if x.startswith("AT_INIT ")]
    assert p.returncode == 0 and len(lines) == 1, f"rclpy.init not reached: {p.stdout[-1000:]}{p.stderr[-2000:]}"
    return json.loads(lines[0][len("AT_INIT "):])


def plain_call(name: str) -> str:
    module, func = ENTRY_POINTS[name].split(":")
    return f"import {module} as m\nm.{func}()\n"


# ----------------------------------------------------------------------------------------------- the entry points
@pytest.mark.parametrize("name", sorted(ENTRY_POINTS))
def test_a_plain_entry_point_changes_no_dds_variable(name):
    seen = env_at_init(plain_call(name), unset_env(), ARGV[name])
    assert seen == dict.fromkeys(DDS_VARS), seen  # the Jazzy defaults (domain 0, subnet) rule, as for any node
    given = {"ROS_DOMAIN_ID": rosutil.DOMAIN, "ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF",
             "FASTDDS_DEFAULT_PROFILES_FILE": "/nonexistent/own.xml", "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    seen = env_at_init(plain_call(name), unset_env(**given), ARGV[name])
    assert seen == {**dict.fromkeys(DDS_VARS), **given}, seen


@pytest.mark.parametrize("name", sorted(ENTRY_POINTS))
def test_a_venv_console_script_fills_in_loopback_where_unset_and_keeps_the_rest(name):
    """The script file of the venv (.venv/bin/NAME, as `make venv` installs it) run as it is."""
    script = VENV_BIN / name
    assert script.is_file(), f"{script}: run `make venv` (pip install -e .)"
    run = f"import runpy\nrunpy.run_path({str(script)!r}, run_name='__main__')\n"
    profile = str(ros_env_mod.PROFILE)
    seen = env_at_init(run, unset_env(), ARGV[name])
    assert seen == {**dict.fromkeys(DDS_VARS), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                    "FASTRTPS_DEFAULT_PROFILES_FILE": profile, "FASTDDS_DEFAULT_PROFILES_FILE": profile}, seen
    # the user's range and profile are kept; a profile given in one variable is the profile of both
    given = {"ROS_DOMAIN_ID": rosutil.DOMAIN, "ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF",
             "FASTDDS_DEFAULT_PROFILES_FILE": "/nonexistent/own.xml"}
    seen = env_at_init(run, unset_env(**given), ARGV[name])
    assert seen == {**dict.fromkeys(DDS_VARS), **given, "FASTRTPS_DEFAULT_PROFILES_FILE": "/nonexistent/own.xml"}


@pytest.mark.parametrize("command, module, func", [("demo", "drgmm_ros.demo", "run_demo"),
                                                   ("teach-sim", "drgmm_ros.teach_sim", "run_teach_sim")])
def test_the_simulated_worlds_of_the_drgmm_tool_stay_on_loopback_on_every_install(command, module, func, tmp_path):
    """The plain ``drgmm demo`` / ``drgmm teach-sim`` (what colcon installs) fill in loopback for the world they start
    where the user set nothing, and keep what the user set (the world's start is replaced: nothing starts)."""
    code = (f"import json, os, {module} as w\n"
            f"def start(*a, **k):\n"
            f"    print('AT_INIT ' + json.dumps({{v: os.environ.get(v) for v in {DDS_VARS!r}}}), flush=True)\n"
            f"    os._exit(0)\n"
            f"w.{func} = start\n"
            "from drgmm_ros import cli\ncli.main(sys.argv[1:])\n")
    argv = ["drgmm", command, "--out", str(tmp_path / "out")]
    profile = str(ros_env_mod.PROFILE)
    assert env_at_init(code, unset_env(), argv) == {
        **dict.fromkeys(DDS_VARS), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "FASTRTPS_DEFAULT_PROFILES_FILE": profile, "FASTDDS_DEFAULT_PROFILES_FILE": profile}
    given = {"ROS_DOMAIN_ID": rosutil.DOMAIN, "ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF",
             "FASTRTPS_DEFAULT_PROFILES_FILE": "/nonexistent/own.xml"}
    assert env_at_init(code, unset_env(**given), argv) == {
        **dict.fromkeys(DDS_VARS), **given, "FASTDDS_DEFAULT_PROFILES_FILE": "/nonexistent/own.xml"}


def test_the_venv_console_scripts_are_the_venv_entry_points():
    scripts = {ep.name: ep.value for ep in distribution("drgmm").entry_points if ep.group == "console_scripts"}
    assert scripts == {name: f"drgmm_ros.venv_entry:{name}" for name in ENTRY_POINTS}


def test_the_check_sees_a_script_that_changes_the_environment():
    """The harness itself: an entry point that sets a DDS variable before rclpy.init is seen doing it."""
    code = "import os\nos.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'\nimport rclpy\nrclpy.init()\n"
    seen = env_at_init(code, unset_env(), ["x"])
    assert seen["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def make_dds_env(env: dict[str, str]) -> dict[str, str]:
    p = subprocess.run(["make", "-s", "-C", str(rosutil.REPO), "dds-env"], env=env, capture_output=True, text=True,
                       timeout=DEADLINE)
    assert p.returncode == 0, p.stderr
    return dict(line.split("=", 1) for line in p.stdout.split())


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_make_gives_what_it_starts_the_loopback_default_where_unset():
    profile = str(ros_env_mod.PROFILE)
    assert make_dds_env(unset_env()) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                                         "FASTRTPS_DEFAULT_PROFILES_FILE": profile,
                                         "FASTDDS_DEFAULT_PROFILES_FILE": profile}
    given = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF", "FASTDDS_DEFAULT_PROFILES_FILE": "/nonexistent/own.xml"}
    assert make_dds_env(unset_env(**given)) == {**given, "FASTRTPS_DEFAULT_PROFILES_FILE": "/nonexistent/own.xml"}
    # make and the venv's entry points agree
    for e in (unset_env(), unset_env(**given), unset_env(FASTRTPS_DEFAULT_PROFILES_FILE="")):
        want = ros_env_mod.loopback_env(e)
        assert make_dds_env(e) == {k: want[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", *ros_env_mod.PROFILE_VARS)}


# ----------------------------------------------------------------------------------------------- running nodes
def marker_profile(tmp_path: Path) -> Path:
    """The packaged loopback profile with another port base: the marker of a node that read this file."""
    text = ros_env_mod.PROFILE.read_text()
    head = '<participant profile_name="drgmm_localhost_participant" is_default_profile="true">\n      <rtps>'
    assert text.count(head) == 1
    text = text.replace(head, head.replace("drgmm_localhost_participant", "drgmm_test_marker")
                        + f"\n        <port>\n          <portBase>{MARKER_PORT_BASE}</portBase>\n        </port>")
    out = tmp_path / "marker_profile.xml"
    out.write_text(text)
    return out


def udp_ports(pid: int) -> list[tuple[str, int]]:
    """(local IPv4 address, port) of every UDP socket the process holds."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            m = re.fullmatch(r"socket:\[(\d+)\]", os.readlink(f"/proc/{pid}/fd/{fd}"))
        except OSError:
            continue
        if m:
            inodes.add(m.group(1))
    out = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        f = line.split()
        if f[9] in inodes:
            addr, port = f[1].split(":")
            out.append((".".join(str(b) for b in reversed(bytes.fromhex(addr))), int(port, 16)))
    return out


def ephemeral_ports() -> range:
    """The kernel's ephemeral port range: where a socket bound to port 0 gets its port."""
    low, high = map(int, Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split())
    return range(low, high + 1)


def domain_ports(port_base: int) -> list[int]:
    """The well-known RTPS ports of this run's domain at ``port_base``, without the kernel's ephemeral ones: Fast DDS
    binds its sending sockets to port 0 (on 0.0.0.0 and the host's address too; it sends only to the whitelisted
    loopback), and the kernel's port for one can fall in a domain's range (a flake tally saw 0.0.0.0:40393 in domain
    91's range of the marker base 17400 of then)."""
    d, ephemeral = int(rosutil.DOMAIN), ephemeral_ports()
    return [p for p in range(port_base + DOMAIN_GAIN * d, port_base + DOMAIN_GAIN * (d + 1)) if p not in ephemeral]


@pytest.mark.parametrize("how", ["plain", "venv", "venv-unset"])
def test_a_running_node_uses_the_dds_set_up_it_is_given(how, tmp_path):
    """perception_node started (plain entry point or venv script) with a range and a marker profile of the test's
    own keeps them: its start-up line names them and its DDS sockets are on 127.0.0.1 at the marker's ports; the
    venv script with nothing set runs on the packaged loopback profile."""
    if how == "venv-unset":
        env, profile, base = unset_env(ROS_DOMAIN_ID=rosutil.DOMAIN), ros_env_mod.PROFILE, PORT_BASE
    else:
        profile, base = marker_profile(tmp_path), MARKER_PORT_BASE
        env = unset_env(ROS_DOMAIN_ID=rosutil.DOMAIN, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                        FASTRTPS_DEFAULT_PROFILES_FILE=str(profile), FASTDDS_DEFAULT_PROFILES_FILE=str(profile))
    cmd = [sys.executable, "-m", "drgmm_ros.perception_node"] if how == "plain" else [str(VENV_BIN / "perception_node")]
    log = tmp_path / "node.log"
    with open(log, "w") as out:
        proc = rosutil.popen([*cmd, "--ros-args", "-r", "__node:=dds_env_probe"], env=env, stdout=out,
                                stderr=subprocess.STDOUT)
    try:
        wait_for(lambda: "DDS set-up:" in log.read_text() or proc.poll() is not None, what="the start-up line")
        assert proc.poll() is None, log.read_text()[-2000:]
        (line,) = [x for x in log.read_text().splitlines() if "DDS set-up:" in x]
        assert "[dds_env_probe]" in line and f"ROS_DOMAIN_ID={rosutil.DOMAIN}," in line
        assert "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST," in line and "ROS_STATIC_PEERS unset" in line
        assert f"FASTRTPS_DEFAULT_PROFILES_FILE={profile}," in line and f"FASTDDS_DEFAULT_PROFILES_FILE={profile}," in line
        assert line.endswith("RMW rmw_fastrtps_cpp")
        ports = udp_ports(proc.pid)
        ours = [(a, p) for a, p in ports if p in domain_ports(base)]
        assert ours and all(a == "127.0.0.1" for a, _ in ours), ports  # unicast discovery and user traffic
        other = MARKER_PORT_BASE if base == PORT_BASE else PORT_BASE
        assert not [p for _, p in ports if p in domain_ports(other)], ports
    finally:
        assert stop_node(proc) == 0, log.read_text()[-2000:]
