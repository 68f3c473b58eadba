"""The robot model from the latched ``robot_description`` topic (drgmm_ros.robot_description, drgmm_core.robot.urdf):
urdf_summary, the precedence of the sources, and as processes: a policy_node that takes a non-Panda URDF (the UR5 of
example-robot-data) from the topic and names it in its status, a URDF without ``joint_names`` (ERROR status, then
the next description), nothing on the topic (the Panda default, WARN, after the timeout), and the simulated arm
publishing its URDF for a policy started without robot parameters."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import rosutil  # noqa: I001  (before rclpy)
from rosutil import CONFIG, Participant, start_node, stop_node, subscribe_statuses

from drgmm_core.errors import DrgmmInputError  # noqa: E402
from drgmm_core.robot.kinematics import PANDA_ARM_JOINTS, panda_urdf_path  # noqa: E402
from drgmm_core.robot.urdf import root_link, urdf_summary  # noqa: E402
from drgmm_ros.robot_description import SOURCES, RobotSource, choose_source  # noqa: E402

PANDA = panda_urdf_path()
UR5 = PANDA.parents[2] / "ur_description" / "urdf" / "ur5_robot.urdf"
UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint")
ROBOT_YAML = ("--params-file", str(CONFIG / "robot.yaml"))

TWO_LINKS = """<robot name="two"><link name="base"/><link name="arm"/>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/></joint>
  <joint name="fixed_j" type="fixed"><parent link="arm"/><child link="tip"/></joint><link name="tip"/></robot>"""


# ------------------------------------------------------------------------------------------- the URDF itself
def test_urdf_summary_of_the_panda_and_the_ur5():
    panda = urdf_summary(PANDA.read_text())
    assert (panda.name, panda.root) == ("panda", "panda_link0")
    assert panda.movable[:7] == PANDA_ARM_JOINTS and set(panda.movable[7:]) == {"panda_finger_joint1",
                                                                                "panda_finger_joint2"}
    assert panda.has_frame("panda_hand_tcp") and panda.has_frame("panda_joint1") and not panda.has_frame("tool0")
    ur5 = urdf_summary(UR5.read_text())
    assert (ur5.name, ur5.root, ur5.movable) == ("ur5", "world", UR5_JOINTS)
    assert ur5.has_frame("tool0") and root_link(UR5.read_text()) == "world"
    two = urdf_summary(TWO_LINKS)
    assert two.links == ("base", "arm", "tip") and two.joints == (("j", "revolute"), ("fixed_j", "fixed"))
    assert two.movable == ("j",) and two.root == "base"


@pytest.mark.parametrize("text, words", [
    ("", "empty"), ("   ", "empty"), ("<robot", "not XML"), ("<sdf/>", "<sdf>"),
    ("<robot name='x'/>", "0 root links"),
    ("<robot><link name='a'/><link name='b'/></robot>", "2 root links (a, b)"),
    ("<robot><link name='a'/><joint name='j' type='fixed'><parent link='a'/></joint></robot>", "joint j lacks"),
    ("<robot><link/></robot>", "without a name"),
    # a loop: every link is some joint's child
    ("<robot><link name='a'/><link name='b'/><joint name='j1' type='fixed'><parent link='a'/><child link='b'/>"
     "</joint><joint name='j2' type='fixed'><parent link='b'/><child link='a'/></joint></robot>", "0 root links"),
])
def test_urdf_summary_refuses_what_is_no_robot(text, words):
    with pytest.raises(DrgmmInputError, match=re.escape(words)):
        urdf_summary(text)


# ------------------------------------------------------------------------------------------- the precedence
def _calls():
    calls = []
    return calls, lambda: calls.append(1) or "/the/panda.urdf"


def test_precedence_parameter_then_urdf_path_then_topic_then_the_panda_after_the_timeout():
    calls, panda = _calls()
    assert SOURCES == ("parameter", "urdf_path", "topic", "panda_default")
    assert choose_source("<robot/>", "/a.urdf", "<topic/>", True, panda) == RobotSource("parameter", xml="<robot/>")
    assert choose_source(" \n", "/a.urdf", "<topic/>", True, panda) == RobotSource("urdf_path", path="/a.urdf")
    assert choose_source("", "", "<topic/>", True, panda) == RobotSource("topic", xml="<topic/>")
    assert choose_source("", "", "<topic/>", False, panda) == RobotSource("topic", xml="<topic/>")
    assert not calls  # the Panda's path is looked up only when it is the source
    assert choose_source("", "", None, False, panda) is None  # keep waiting
    assert choose_source("", "", None, True, panda) == RobotSource("panda_default", path="/the/panda.urdf")
    assert calls == [1]


def test_a_source_reads_its_file_and_names_itself(tmp_path):
    src = RobotSource("urdf_path", path=str(UR5))
    assert src.summary().name == "ur5" and str(UR5) in src.describe()
    assert "robot_description topic" in RobotSource("topic", xml=TWO_LINKS).describe()
    assert "Panda of example-robot-data" in RobotSource("panda_default", path=str(PANDA)).describe()
    with pytest.raises(DrgmmInputError, match="no.such"):
        RobotSource("urdf_path", path=str(tmp_path / "no.such")).text()


# ------------------------------------------------------------------------------------------- processes
class Peer(Participant):
    """The test's ROS side under ``ns``: a latched ``robot_description`` publisher (what robot_state_publisher
    offers) and the statuses of ``ns``'s nodes."""

    def __init__(self, ns: str) -> None:
        super().__init__(f"robot_description_test{ns.replace('/', '_')}")
        self.ns = ns
        self.status: list = []
        # latched: a node that configures before this peer discovered it still shows its status (a fresh-clone
        # run missed the Panda default's 'configured', published 1.5 s after the node started)
        self.sub = subscribe_statuses(self.node, self.status, latched=True)
        self.pub = None

    def publish(self, xml: str) -> None:
        from drgmm_ros.robot_description import publish_description

        if self.pub is None:
            self.pub = publish_description(self.node, xml, f"{self.ns}/robot_description")
        else:
            from std_msgs.msg import String

            self.pub.publish(String(data=xml))

    def wait_status(self, node: str, pred, what: str) -> tuple[str, str, str, dict]:
        """The first status of ``{ns}/{node}`` for which ``pred(level, text, values)`` holds."""
        name = f"{self.ns}/{node}"

        def found():
            return next((st for st in self.status if st[0] == name and pred(*st[1:])), None)

        self.wait(lambda: found() is not None, f"{what} ({name})")
        return found()


@pytest.fixture
def peer(request):
    p = Peer(request.param)
    yield p
    p.close()


def _policy(ns: str, log: Path, *args: str):
    return start_node("policy_node", "-r", f"__ns:={ns}", *ROBOT_YAML, *args, log=log)


def _stopped(proc, log: Path) -> None:
    code = stop_node(proc)
    assert code == 0, log.read_text()[-3000:]


@pytest.mark.parametrize("peer", ["/rd_topic"], indirect=True)
def test_robot_policy_takes_a_non_panda_urdf_from_the_latched_topic_and_names_it(peer, tmp_path):
    """No robot_description / urdf_path parameter: the UR5 the test offers on the latched topic (published before
    the node starts, as robot_state_publisher's) is the policy's robot; configured and active statuses name it.
    A different description later is kept out with a WARN status."""
    peer.publish(UR5.read_text())
    log = tmp_path / "policy_node.log"
    proc = _policy(peer.ns, log, "-p", "tip_frame:=tool0", "-p", f"joint_names:=[{','.join(UR5_JOINTS)}]",
                   "-p", "robot_description_timeout:=600.0")
    try:
        level, text, values = peer.wait_status("policy_node", lambda lv, t, v: v.get("event") == "configured",
                                               "the configured status")[1:]
        assert level == "ok", text
        assert (values["robot_source"], values["robot_name"], values["robot_root"], values["robot_tip"]) == (
            "topic", "ur5", "world", "tool0")
        assert values["robot_joints"] == ",".join(UR5_JOINTS)
        assert "robot ur5 from the robot_description topic: root world, tip tool0" in text
        ready = peer.wait_status("policy_node", lambda lv, t, v: v.get("event") == "ready", "the active status")
        assert ready[1] == "ok" and ready[3]["robot_name"] == "ur5"
        peer.publish(PANDA.read_text())
        level, text, _ = peer.wait_status("policy_node", lambda lv, t, v: v.get("event") ==
                                          "robot_description_changed", "the changed description's status")[1:]
        assert level == "warn" and "robot panda" in text and "keeps robot ur5" in text
    finally:
        _stopped(proc, log)


@pytest.mark.parametrize("peer", ["/rd_bad"], indirect=True)
def test_robot_urdf_without_the_joint_names_is_an_error_then_the_next_description_is_used(peer, tmp_path):
    """The UR5 on the topic, the Panda's joint_names (robot.yaml): ERROR status naming the missing joints, the
    node up and unconfigured (no Panda fallback); the Panda published next configures it."""
    peer.publish(UR5.read_text())
    log = tmp_path / "policy_node.log"
    proc = _policy(peer.ns, log, "-p", "robot_description_timeout:=600.0")
    try:
        level, text, values = peer.wait_status("policy_node", lambda lv, t, v: v.get("event") == "configure_failed",
                                               "the configure failure")[1:]
        assert level == "error" and values["robot_source"] == "topic", text
        assert "robot from the robot_description topic: joint_names" in text and "'ur5'" in text
        assert "panda_joint1" in text and "shoulder_pan_joint" in text  # the missing joints and the URDF's
        assert proc.poll() is None
        assert not any(st[3].get("event") == "configured" for st in peer.status)
        peer.publish(PANDA.read_text())
        level, text, values = peer.wait_status("policy_node", lambda lv, t, v: v.get("event") == "configured",
                                               "the configured status")[1:]
        assert level == "ok" and (values["robot_source"], values["robot_name"]) == ("topic", "panda"), text
        peer.wait_status("policy_node", lambda lv, t, v: v.get("event") == "ready", "the active status")
    finally:
        _stopped(proc, log)
    assert "configure failed: robot from the robot_description topic" in log.read_text()


@pytest.mark.parametrize("peer", ["/rd_none"], indirect=True)
def test_robot_nothing_on_the_topic_is_the_panda_default_with_a_warn_after_the_timeout(peer, tmp_path):
    log = tmp_path / "policy_node.log"
    proc = _policy(peer.ns, log, "-p", "robot_description_timeout:=1.5")
    try:
        level, text, values = peer.wait_status("policy_node", lambda lv, t, v: v.get("event") == "configured",
                                               "the configured status")[1:]
        assert level == "warn", text
        assert (values["robot_source"], values["robot_name"], values["robot_root"]) == (
            "panda_default", "panda", "panda_link0")
        assert "Panda of example-robot-data" in text and "no robot_description and no urdf_path came" in text
        ready = peer.wait_status("policy_node", lambda lv, t, v: v.get("event") == "ready", "the active status")
        assert ready[1] == "warn" and "Panda default" in ready[2]
    finally:
        _stopped(proc, log)
    lines = [ln for ln in log.read_text().splitlines() if "Panda of example-robot-data" in ln]
    assert any("WARN" in ln and ln.split("]: ", 1)[-1].startswith("configured:") for ln in lines), lines
    assert "waiting up to 1.5 s for the robot's URDF on /rd_none/robot_description" in log.read_text()


@pytest.mark.parametrize("peer", ["/rd_sim"], indirect=True)
def test_robot_the_simulated_arm_publishes_its_urdf_for_a_policy_without_robot_parameters(peer, tmp_path):
    """executor_sim_node stands for robot_state_publisher: its URDF is latched on robot_description (a late
    subscriber gets it) and the policy beside it, given no robot parameter, takes its robot from there."""
    from std_msgs.msg import String

    from drgmm_ros.robot_description import description_qos

    logs = [tmp_path / "executor_sim_node.log", tmp_path / "policy_node.log"]
    sim = start_node("executor_sim_node", "-r", f"__ns:={peer.ns}", *ROBOT_YAML, "--params-file",
                     str(CONFIG / "executor_sim.yaml"), log=logs[0])
    pol = None
    try:
        got: list = []
        peer.node.create_subscription(String, f"{peer.ns}/robot_description", got.append, description_qos())
        peer.wait(lambda: bool(got), "the latched description")
        assert got[0].data == PANDA.read_text()
        # its ready status went out at start, before this test's reader may have matched: its log line says it
        # (written once the robot is built, which may come after the description's publication: waited for)
        def said_lines() -> list[str]:
            return [ln for ln in logs[0].read_text().splitlines() if "scoring on simulating robot panda" in ln]

        peer.wait(lambda: bool(said_lines()), "the simulated arm's 'scoring on' log line")
        said = said_lines()
        assert said and f"published on {peer.ns}/robot_description" in said[0], logs[0].read_text()[-2000:]
        pol = _policy(peer.ns, logs[1], "-p", "robot_description_timeout:=600.0")
        level, text, values = peer.wait_status("policy_node", lambda lv, t, v: v.get("event") == "configured",
                                               "the policy's configured status")[1:]
        assert level == "ok" and (values["robot_source"], values["robot_name"]) == ("topic", "panda"), text
    finally:
        codes = [stop_node(p) for p in (pol, sim) if p is not None]
    assert codes == [0] * len(codes), [lg.read_text()[-2000:] for lg in logs if lg.exists()]


@pytest.mark.parametrize("peer", ["/rd_teach"], indirect=True)
def test_robot_teach_node_refuses_a_urdf_without_its_joints_then_takes_the_next(peer, tmp_path):
    """teach_node: the UR5 on the topic (the Panda's joint_names) -> ERROR status, ~/start refused saying why; the
    Panda published next is its robot (ready status naming it)."""
    from std_srvs.srv import Trigger

    peer.publish(UR5.read_text())
    log = tmp_path / "teach_node.log"
    proc = start_node("teach_node", "-r", f"__ns:={peer.ns}", *ROBOT_YAML, "--params-file",
                      str(CONFIG / "teach.yaml"), "-p", f"out_path:={tmp_path / 'demos.npz'}",
                      "-p", "robot_description_timeout:=600.0", log=log)
    try:
        level, text, values = peer.wait_status("teach_node", lambda lv, t, v: v.get("event") == "robot_refused",
                                               "the refusal of the UR5")[1:]
        assert level == "error" and values["robot_source"] == "topic", text
        assert "joint_names" in text and "'ur5'" in text
        client = peer.node.create_client(Trigger, f"{peer.ns}/teach_node/start")
        answer = rosutil.call(client, Trigger.Request(), spin=peer.spin)  # refused: asking again changes nothing
        assert not answer.success and "refused: no robot: robot from the robot_description topic" in answer.message
        peer.publish(PANDA.read_text())
        level, text, values = peer.wait_status("teach_node", lambda lv, t, v: v.get("event") == "ready",
                                               "the ready status")[1:]
        assert level == "ok" and (values["robot_source"], values["robot_name"]) == ("topic", "panda"), text
    finally:
        _stopped(proc, log)


@pytest.mark.parametrize("peer", ["/rd_exec"], indirect=True)
def test_robot_executor_sim_node_as_a_consumer_of_the_topic(peer, tmp_path):
    """executor_sim_node with publish_robot_description false takes the URDF as the policy does: the UR5 (no Panda
    joints) -> ERROR status, trajectories refused; the Panda next -> ready, from the topic."""
    from trajectory_msgs.msg import JointTrajectory

    from drgmm_ros.node_utils import reliable_qos

    peer.publish(UR5.read_text())
    log = tmp_path / "executor_sim_node.log"
    proc = start_node("executor_sim_node", "-r", f"__ns:={peer.ns}", *ROBOT_YAML, "--params-file",
                      str(CONFIG / "executor_sim.yaml"), "-p", "publish_robot_description:=false",
                      "-p", "robot_description_timeout:=600.0", log=log)
    try:
        level, text, values = peer.wait_status("executor_sim_node", lambda lv, t, v: v.get("event") ==
                                               "robot_refused", "the refusal of the UR5")[1:]
        assert level == "error" and values["robot_source"] == "topic" and "'ur5'" in text, text
        pub = peer.node.create_publisher(JointTrajectory, f"{peer.ns}/drgmm/joint_trajectory", reliable_qos())
        peer.wait(lambda: pub.get_subscription_count() > 0, "the arm's trajectory subscription")
        pub.publish(JointTrajectory(joint_names=list(PANDA_ARM_JOINTS)))
        level, text, _ = peer.wait_status("executor_sim_node", lambda lv, t, v: v.get("event") == "no_robot",
                                          "the refused trajectory")[1:]
        assert level == "error" and "trajectory refused: no robot" in text
        peer.publish(PANDA.read_text())
        level, text, values = peer.wait_status("executor_sim_node", lambda lv, t, v: v.get("event") == "ready",
                                               "the ready status")[1:]
        assert level == "ok" and (values["robot_source"], values["robot_name"]) == ("topic", "panda"), text
    finally:
        _stopped(proc, log)


def test_robot_a_parameter_urdf_without_the_joint_names_stops_the_policy_with_one_line(tmp_path):
    """The override is the user's explicit choice: a urdf_path without joint_names is a start-up error (exit 2, one
    line naming the source and the missing joints), not a wait for the topic nor the Panda."""
    log = tmp_path / "policy_node.log"
    proc = _policy("/rd_param", log, "-p", f"urdf_path:={UR5}")
    try:
        proc.wait(timeout=rosutil.DEADLINE)
    finally:
        stop_node(proc)
    lines = [ln for ln in log.read_text().splitlines() if ln.strip()]
    assert proc.returncode == 2, lines
    assert len(lines) == 1 and f"robot from urdf_path {UR5}: joint_names" in lines[0] and "'ur5'" in lines[0], lines
