"""What the nodes share (drgmm_ros.node_utils, .env, .resources): importing changes nothing, the entry points
set one BLAS thread and keep the DDS set-up they are given (tests/ros/test_dds_env.py: the venv's console scripts and
the loopback default); throttled logging; the params files found with a clear error; one tool definition that the
policy and the executor both read."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import rosutil  # noqa: I001,F401  (its helpers; tests/conftest.py set this run's domain and loopback DDS)
from rosutil import CONFIG, DEADLINE, ros_env

import numpy as np
import pytest
import yaml

from drgmm_core.errors import DrgmmInputError
from drgmm_ros import bringup

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

MODULES = ["drgmm_ros.node_utils", "drgmm_ros.conversions.act", "drgmm_ros.conversions.learning",
           "drgmm_ros.conversions.geometry", "drgmm_ros.conversions.vision", "drgmm_ros.conversions.diagnostics",
           "drgmm_ros.conversions.std", "drgmm_ros.env", "drgmm_ros.resources",
           "drgmm_ros.demo", "drgmm_ros.perception_node", "drgmm_ros.policy_node", "drgmm_ros.learner_node",
           "drgmm_ros.camera_sim_node", "drgmm_ros.executor_sim_node", "drgmm_core.sim",
           "drgmm_core.experiments.learning_demo", "drgmm_ros.venv_entry", "drgmm_ros.cli",
           "drgmm_ros.participant", "drgmm_ros.action_call", "drgmm_ros.bringup", "drgmm_ros.goal_status"]
WATCHED = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE",
           "RMW_IMPLEMENTATION", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _clean_env() -> dict[str, str]:
    env = ros_env()
    for k in WATCHED:
        env.pop(k, None)
    return env


def test_importing_the_node_modules_changes_no_environment_variable():
    # LD_LIBRARY_PATH is not ours: the venv's ROS wheels extend it for their shared libraries as they are imported
    code = textwrap.dedent(f"""
        import json, os, sys
        before = dict(os.environ)
        for m in {MODULES!r}:
            __import__(m)
        after = dict(os.environ)
        print(json.dumps({{k: [before.get(k), after.get(k)] for k in set(before) | set(after)
                          if before.get(k) != after.get(k) and k != "LD_LIBRARY_PATH"}}))
    """)
    p = subprocess.run([sys.executable, "-c", code], env=_clean_env(), capture_output=True, text=True,
                       timeout=DEADLINE)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout.strip().splitlines()[-1]) == {}


def test_a_node_entry_point_keeps_the_dds_set_up_it_is_given_and_sets_one_blas_thread(tmp_path):
    """node_utils.run (every node's main) changes no DDS variable: given a loopback set-up of the test's own (a copy
    of the packaged profile under another name, only FASTRTPS_... set), it initialises rclpy with exactly that."""
    from drgmm_ros import env as ros_env_mod

    profile = tmp_path / "own_profile.xml"
    profile.write_bytes(ros_env_mod.PROFILE.read_bytes())
    code = textwrap.dedent("""
        import json, os
        from drgmm_ros import env, node_utils
        seen = {}
        def factory():
            seen.update({k: os.environ.get(k) for k in (*env.DDS_VARS, "OPENBLAS_NUM_THREADS")})
            raise ValueError("stop here")
        rc = node_utils.run(factory, ["x"])
        print(json.dumps({"rc": rc, **seen}))
    """)
    given = dict(_clean_env(), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
    p = subprocess.run([sys.executable, "-c", code], env=given, capture_output=True, text=True, timeout=DEADLINE)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["rc"] == 2 and "stop here" in p.stderr  # a node that cannot start: one line, exit code 2
    assert out["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert out["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(profile)
    assert out["FASTDDS_DEFAULT_PROFILES_FILE"] is None  # not filled in by the node
    assert out["ROS_DOMAIN_ID"] == rosutil.DOMAIN and out["RMW_IMPLEMENTATION"] is None
    assert out["OPENBLAS_NUM_THREADS"] == "1"


def test_env_configure_keeps_the_users_choices(monkeypatch):
    from drgmm_ros import env

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    monkeypatch.delenv("RMW_IMPLEMENTATION", raising=False)
    e = env.loopback_env()
    assert e["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and "RMW_IMPLEMENTATION" not in e
    # nothing set (or set empty): the loopback default
    base = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "", "PATH": "/bin"}
    assert env.loopback_env(base) == {"PATH": "/bin", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                                      **{v: str(env.PROFILE) for v in env.PROFILE_VARS}}
    # one profile variable set: the user's profile for both (Fast DDS 2 and 3), never the packaged one
    for var in env.PROFILE_VARS:
        e = env.loopback_env({var: "/mine.xml"})
        assert {v: e[v] for v in env.PROFILE_VARS} == dict.fromkeys(env.PROFILE_VARS, "/mine.xml")
        assert "ROS_DOMAIN_ID" not in e
    both = {"FASTRTPS_DEFAULT_PROFILES_FILE": "/a.xml", "FASTDDS_DEFAULT_PROFILES_FILE": "/b.xml"}
    assert {v: env.loopback_env(both)[v] for v in env.PROFILE_VARS} == both


def test_env_describe_names_every_dds_variable():
    from drgmm_ros import env

    line = env.describe({"ROS_DOMAIN_ID": "7", "FASTRTPS_DEFAULT_PROFILES_FILE": "/p.xml",
                         "ROS_AUTOMATIC_DISCOVERY_RANGE": ""}, rmw="rmw_fastrtps_cpp")
    assert line == ("DDS set-up: ROS_DOMAIN_ID=7, ROS_AUTOMATIC_DISCOVERY_RANGE unset, ROS_STATIC_PEERS unset, "
                    "FASTRTPS_DEFAULT_PROFILES_FILE=/p.xml, FASTDDS_DEFAULT_PROFILES_FILE unset, RMW rmw_fastrtps_cpp")
    assert env.describe({}).endswith("no Fast DDS profile file, RMW default (RMW_IMPLEMENTATION unset)")


class _Logger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, text):
        self.lines.append(("info", text))

    def warning(self, text):
        self.lines.append(("warn", text))

    def error(self, text):
        self.lines.append(("error", text))


def test_throttled_log_says_how_many_lines_it_suppressed(monkeypatch):
    from drgmm_ros import node_utils

    now = [100.0]
    monkeypatch.setattr(node_utils.time, "monotonic", lambda: now[0])
    logger = _Logger()
    log = node_utils.ThrottledLog(logger, period=1.0, max_keys=2)
    assert log("a", "warn", "first")
    assert not log("a", "warn", "again") and not log("a", "warn", "again")
    assert log("b", "error", "other key")  # keys are throttled separately
    now[0] += 1.0
    assert log("a", "warn", "later")
    assert log("c", "info", "third key", period=0.0) and log("c", "info", "unthrottled", period=0.0)
    assert logger.lines == [("warn", "first"), ("error", "other key"),
                            ("warn", "later (2 similar lines suppressed)"), ("info", "third key"),
                            ("info", "unthrottled")]
    assert len(log._state) == 2  # the oldest keys are forgotten


def test_qos_profiles():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from drgmm_ros import node_utils as nu

    assert nu.reliable_qos(7).depth == 7 and nu.reliable_qos().reliability == ReliabilityPolicy.RELIABLE
    assert nu.latched_qos().durability == DurabilityPolicy.TRANSIENT_LOCAL and nu.latched_qos().depth == 1
    assert nu.sensor_qos().reliability == ReliabilityPolicy.BEST_EFFORT
    assert nu.sensor_qos() is not nu.sensor_qos()  # a fresh profile each time: nothing shared to mutate


def test_params_files_are_found_or_named_in_a_clear_error(monkeypatch, tmp_path):
    from drgmm_ros import resources

    for name in ("perception", "policy", "learner", "camera_sim", "executor_sim", "robot"):
        assert resources.params_file(name) == CONFIG / f"{name}.yaml"
    share = tmp_path / "share" / "drgmm_bringup"
    (share / "config").mkdir(parents=True)
    (share / "config" / "policy.yaml").write_text("policy_node: {ros__parameters: {}}\n")
    monkeypatch.setattr(resources, "SOURCE_CONFIG", tmp_path / "no_checkout")  # as in a colcon install ...
    monkeypatch.setattr(resources, "PACKAGE_CONFIG", tmp_path / "no_package_data")
    monkeypatch.setattr(resources, "share_dir", lambda pkg: share if pkg == "drgmm_bringup" else None)
    assert resources.params_file("policy") == share / "config" / "policy.yaml"
    wheel = tmp_path / "site-packages" / "drgmm_ros" / "config"  # ... or a wheel's package data
    wheel.mkdir(parents=True)
    (wheel / "learner.yaml").write_text("learner_node: {ros__parameters: {}}\n")
    monkeypatch.setattr(resources, "PACKAGE_CONFIG", wheel)
    assert resources.params_file("learner") == wheel / "learner.yaml"
    with pytest.raises(DrgmmInputError, match="robot.yaml not found.*drgmm_bringup"):
        resources.params_file("robot")


def _tool_fk(robot_yaml) -> dict:
    """FK of the tool frame at one configuration, as the policy node and the executor node each build the robot
    from ``robot_yaml`` (+ their own params file), in a child process."""
    args = ["x", "--ros-args", "--params-file", str(robot_yaml)]
    code = textwrap.dedent(f"""
        import json
        import numpy as np
        import rclpy
        from drgmm_ros.policy_node import PolicyNode
        from drgmm_ros.executor_sim_node import ExecutorSimNode
        q = np.array([0.1, -0.6, 0.2, -2.2, 0.1, 1.7, 0.6])
        out = {{}}
        for name, cls, own in (("policy", PolicyNode, {str(CONFIG / "policy.yaml")!r}),
                               ("executor", ExecutorSimNode, {str(CONFIG / "executor_sim.yaml")!r})):
            rclpy.init(args={args!r} + ["--params-file", own, "-p", "robot_description_timeout:=0.0"])
            n = cls()
            if name == "policy":
                n.trigger_configure()  # a managed node: it builds its robot when configured (no topic wait)
            robot = n.robot if name == "policy" else n.core.robot
            out[name] = {{"frame": robot.frame, "T": robot.fk_matrix(q).tolist()}}
            n.destroy_node()
            rclpy.shutdown()
        print(json.dumps(out))
    """)
    p = subprocess.run([sys.executable, "-c", code], env=ros_env(), capture_output=True, text=True,
                       timeout=3 * DEADLINE)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_one_tool_definition_the_policy_plans_and_the_executor_scores(tmp_path):
    from drgmm_core.tasks.feeding import feeding_robot

    shipped = _tool_fk(CONFIG / "robot.yaml")
    q = np.array([0.1, -0.6, 0.2, -2.2, 0.1, 1.7, 0.6])
    spoon = feeding_robot().fk_matrix(q)
    for who in ("policy", "executor"):
        assert shipped[who]["frame"] == "spoon"
        np.testing.assert_allclose(shipped[who]["T"], spoon, atol=1e-12)  # the feeding spoon by default
    # a longer, bent spoon given once, in robot.yaml: both nodes follow
    params = yaml.safe_load((CONFIG / "robot.yaml").read_text())
    params["/**/*"]["ros__parameters"].update(tool_offset=[0.2, 0.0, 0.03, 3.141592653589793, 0.3, 0.0],
                                            tool_frame="long_spoon")
    changed = tmp_path / "robot.yaml"
    changed.write_text(yaml.safe_dump(params))
    fk = _tool_fk(changed)
    assert fk["policy"]["frame"] == fk["executor"]["frame"] == "long_spoon"
    np.testing.assert_allclose(fk["policy"]["T"], fk["executor"]["T"], atol=1e-12)
    assert np.linalg.norm(np.asarray(fk["policy"]["T"])[:3, 3] - spoon[:3, 3]) > 0.05
    for f in ("policy.yaml", "executor_sim.yaml"):  # the tool is nowhere else
        own = yaml.safe_load((CONFIG / f).read_text())
        (params_of_node,) = own.values()
        assert not {"tool_offset", "spoon_length", "tip_frame", "urdf_path"} & set(params_of_node["ros__parameters"])


# ------------------------------------------------------------------------------------------- params files
#: params file -> (module, node class) of drgmm_ros
PARAMS_FILES = {"perception": ("perception_node", "PerceptionNode"), "policy": ("policy_node", "PolicyNode"),
                "learner": ("learner_node", "LearnerNode"), "camera_sim": ("camera_sim_node", "CameraSimNode"),
                "executor_sim": ("executor_sim_node", "ExecutorSimNode"), "teach": ("teach_node", "TeachNode")}
#: the params files of the nodes that also read robot.yaml (drgmm_ros.bringup, the launch file's and the demo's list)
USES_ROBOT = tuple(n.params_names[-1] for n in {*bringup.NODES, *bringup.TEACH_NODES}
                   if bringup.ROBOT_FILE in n.params_files)


@pytest.mark.parametrize("name", sorted(PARAMS_FILES))
def test_params_files_match_the_node_in_any_namespace_and_every_parameter_is_described(name, tmp_path):
    from rcl_interfaces.msg import ParameterType

    module, cls = PARAMS_FILES[name]
    path = CONFIG / f"{name}.yaml"
    assert list(yaml.safe_load(path.read_text())) == [f"/**/{module}"]  # a bare node name misses /arm1/<node>
    extra = ["--params-file", str(CONFIG / "robot.yaml")] if name in USES_ROBOT else []
    if name == "learner":
        from drgmm_core.experiments.shipped import path_of

        extra += ["-p", f"model_path:={path_of('feeding')}", "-p", f"out_dir:={tmp_path / 'learner'}"]
    params, desc = rosutil.describe_parameters(module, cls, path, f"/**/{module}", "-r", "__ns:=/arm1", *extra)
    assert set(params) <= set(desc)
    for pname, d in desc.items():
        assert d["description"].strip(), pname
        if d["type"] in (ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE):
            assert d["n_ranges"] == 1, f"{pname}: a numeric parameter without a range"


def test_robot_params_are_shared_by_every_node():
    assert list(yaml.safe_load((CONFIG / "robot.yaml").read_text())) == ["/**/*"]


def test_a_p_override_after_the_params_files_wins_over_both_files():
    """What `drgmm demo` and users do (robot.yaml, the node's file, then ``-p``): the override reaches the node,
    also for a value the node's own file sets, also under a namespace. (With robot.yaml keyed /** it did not: the
    demo's policy silently ran with policy.yaml's mode and exploration.)"""
    for ns in ("/", "/arm1"):
        _, desc = rosutil.describe_parameters(
            "policy_node", "PolicyNode", CONFIG / "robot.yaml", "/**/*", "--params-file", str(CONFIG / "policy.yaml"),
            "-r", f"__ns:={ns}", "-p", "mode:=sample", "-p", "exploration:=0.3", "-p", "tip_frame:=panda_link8")
        got = tuple(desc[k]["value"] for k in ("mode", "exploration", "tip_frame"))
        assert got == ("sample", 0.3, "panda_link8"), ns


def test_a_namespaced_node_reads_its_params_file(tmp_path):
    """A value of perception.yaml reaches /arm1/perception_node (a file keyed ``perception_node`` would not)."""
    params = yaml.safe_load((CONFIG / "perception.yaml").read_text())
    (key,) = params
    params[key]["ros__parameters"]["tag_size"] = 0.0512
    changed = tmp_path / "perception.yaml"
    changed.write_text(yaml.safe_dump(params))
    _, desc = rosutil.describe_parameters("perception_node", "PerceptionNode", changed, key, "-r", "__ns:=/arm1")
    assert desc["tag_size"]["value"] == 0.0512


# ------------------------------------------------------------------------------------------- status
def test_status_messages_name_the_node_and_carry_every_level():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from drgmm_ros.conversions import diagnostics as diagnostics_conv

    for level, code in (("ok", DiagnosticStatus.OK), ("warn", DiagnosticStatus.WARN),
                        ("error", DiagnosticStatus.ERROR), ("stale", DiagnosticStatus.STALE)):
        msg = diagnostics_conv.status_to_msg("/arm1/policy_node", level, "m", {"k": 1}, hardware_id="panda")
        (st,) = msg.status
        assert (st.level, st.name, st.hardware_id) == (code, "/arm1/policy_node", "panda")
        assert diagnostics_conv.statuses_from_msg(msg) == [("/arm1/policy_node", level, "m", {"k": "1"})]
    with pytest.raises(DrgmmInputError, match="level"):
        diagnostics_conv.status_to_msg("/n", "fine", "m")
    two = DiagnosticArray(status=[DiagnosticStatus(name="/a", level=DiagnosticStatus.OK),
                                  DiagnosticStatus(name="/b", level=b"\x07")])
    assert [(n, lv) for n, lv, _, _ in diagnostics_conv.statuses_from_msg(two)] == [("/a", "ok"), ("/b", "error")]
    assert diagnostics_conv.statuses_from_msg(DiagnosticArray()) == []


SIGNAL_WHILE_STARTING = """
import os, signal, sys
import rclpy.node
from drgmm_ros import node_utils
def factory():
    os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the node is still starting (e.g. replaying a journal)
    # (no sleep needed: the handler runs at this thread's next bytecode, inside the factory)
    n = rclpy.node.Node("slow_start_node")
    print("started", flush=True)
    return n
sys.exit(node_utils.run(factory, ["slow"]))
"""


def test_a_signal_while_the_node_is_starting_stops_it_cleanly_once_started():
    res = subprocess.run([sys.executable, "-c", SIGNAL_WHILE_STARTING], env=ros_env(), capture_output=True,
                         text=True, timeout=DEADLINE)
    assert res.returncode == 0 and "started" in res.stdout, res  # before: KeyboardInterrupt in the factory, exit 1
    assert "Traceback" not in res.stderr, res.stderr
