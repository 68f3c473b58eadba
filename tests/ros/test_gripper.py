"""The gripper over DDS (issue 20 item 4): the simulated arm (executor_sim_node with gripper_joint) serves
GripperCommand as Jazzy's GripperActionController does (reaching, stalling, preemption, cancel), its finger joint in
joint_states; a URDF without the finger joint means no gripper, said in one line; policy_node acts a model with the
gripper DoF through FollowJointTrajectory and GripperCommand, the hand closing and opening at the demonstrated phases
of the trajectory, and reports the gripper's outcome in the Act result (a close stalled on an object and aborted:
controller_failed); without gripper_action such a model is refused; teach_node records the finger joint as the
gripper DoF; the venv's GripperCommand is the wire type of Jazzy's."""

from __future__ import annotations

import rosutil  # noqa: I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, start_node, stop_node, wait_for

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState as JointStateMsg

from drgmm_core.robot.gripper import GripperGoal
from drgmm_ros.action_call import ActionCall
from drgmm_ros.conversions import gripper as gripper_conv, time as time_conv
from gripperutil import CLOSE, OPEN, gripper_model
from test_policy_node import ActPeer

FINGER = "panda_finger_joint1"
GRIPPER_ACTION = "/panda_hand_controller/gripper_cmd"
ARM_ACTION = "/panda_arm_controller/follow_joint_trajectory"
RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1000,
                      durability=DurabilityPolicy.VOLATILE)
DURATION, N_WAYPOINTS = 3.0, 60


def finger_of(msg) -> float | None:
    return msg.position[list(msg.name).index(FINGER)] if FINGER in msg.name else None


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("gripper") / "gripper.npz"
    gripper_model().save(path)
    return str(path)


@pytest.fixture(scope="module")
def nodes(model_file, tmp_path_factory):
    """The simulated arm with the Panda's finger joint and a policy with the gripper, both in /hand."""
    logs = tmp_path_factory.mktemp("gripper_logs")
    sim = start_node("executor_sim_node", "-r", "__ns:=/hand", "--params-file", str(CONFIG / "robot.yaml"),
                     "--params-file", str(CONFIG / "executor_sim.yaml"), "-p", f"gripper_joint:={FINGER}",
                     "-p", "gripper.allow_stalling:=true", log=logs / "executor.log")
    pol = start_node("policy_node", "-r", "__ns:=/hand", "--params-file", str(CONFIG / "robot.yaml"),
                     "-p", f"model_path:={model_file}", "-p", "act_on_context:=off",
                     "-p", f"controller_action:={ARM_ACTION}", "-p", f"gripper_action:={GRIPPER_ACTION}",
                     "-p", f"duration:={DURATION}", "-p", "max_duration:=20.0", "-p", f"n_waypoints:={N_WAYPOINTS}",
                     log=logs / "policy.log")
    peer = ActPeer("/hand")
    states: list = []
    peer.node.create_subscription(JointStateMsg, "/hand/joint_states", states.append, 100)
    gripper = ActionCall(peer.node, gripper_conv.GripperCommand, GRIPPER_ACTION, log=False)
    peer.owned.append(gripper)
    try:
        peer.wait(lambda: peer.client.server_is_ready() and gripper.server_is_ready() and states
                  or sim.poll() is not None or pol.poll() is not None, "the simulated arm, its gripper and the policy")
        assert sim.poll() is None and pol.poll() is None, (logs / "executor.log").read_text()
        yield peer, gripper, states, logs
    finally:
        codes = [stop_node(pol), stop_node(sim)]
        peer.close()
    assert codes == [0, 0]


def command(peer, gripper, position: float, max_effort: float = 5.0):
    """Send one GripperCommand goal and wait for its result: (status, GripperResult)."""
    handle = rosutil.send_goal(peer, gripper, gripper_conv.gripper_goal_to_msg(GripperGoal(position, max_effort)),
                               what="the gripper's acceptance")
    assert handle.accepted  # the controller accepts every goal
    r = rosutil.goal_result(peer, gripper, handle, what="the gripper's result")
    return r.status, gripper_conv.gripper_result_from_msg(r.result, r.status)


def test_the_simulated_gripper_serves_gripper_command_and_publishes_the_finger_joint(nodes):
    peer, gripper, states, _ = nodes
    assert finger_of(states[-1]) == pytest.approx(0.04)  # starts open (the joint's upper limit)
    status, r = command(peer, gripper, 0.0, 7.0)
    assert status == GoalStatus.STATUS_SUCCEEDED and r.reached_goal and not r.stalled and r.effort == 7.0
    assert abs(r.position) < 0.01  # within goal_tolerance
    peer.wait(lambda: finger_of(states[-1]) == pytest.approx(0.0, abs=1e-9), "the fingers closed in joint_states")
    # a goal beyond the joint's limit is accepted; the fingers stop at the limit and stall (allow_stalling: success)
    status, r = command(peer, gripper, 0.1)
    assert status == GoalStatus.STATUS_SUCCEEDED and r.stalled and not r.reached_goal
    assert r.position == pytest.approx(0.04)


def test_a_new_goal_preempts_the_active_one_and_a_cancel_holds_the_fingers(nodes):
    peer, gripper, states, _ = nodes
    command(peer, gripper, 0.04)
    # a goal beyond the joint's limit ends only by a stall (stall_timeout): one to preempt, one to cancel
    first = rosutil.send_goal(peer, gripper, gripper_conv.gripper_goal_to_msg(GripperGoal(0.1)),
                              what="the first goal's acceptance")
    status, r = command(peer, gripper, 0.0)  # preempts it
    assert status == GoalStatus.STATUS_SUCCEEDED and r.reached_goal
    done = rosutil.goal_result(peer, gripper, first, what="the preempted goal's result")
    assert done.status == GoalStatus.STATUS_ABORTED
    pre = done.result
    assert not pre.reached_goal and not pre.stalled and pre.position == 0.0  # the empty result
    handle = rosutil.send_goal(peer, gripper, gripper_conv.gripper_goal_to_msg(GripperGoal(0.1)),  # beyond the limit
                               what="the goal's acceptance")
    peer.wait(lambda: finger_of(states[-1]) > 0.005, "the fingers opening")
    canceling = handle.cancel_goal_async()
    peer.wait(canceling.done, "the cancel's answer")
    done = rosutil.goal_result(peer, gripper, handle, what="the canceled goal's result")
    assert done.status == GoalStatus.STATUS_CANCELED
    held = finger_of(states[-1])
    n = len(states)
    peer.wait(lambda: len(states) > n + 20, "more joint states")
    assert finger_of(states[-1]) == pytest.approx(held, abs=1e-9)  # held (drgmm_core.sim.gripper: where)


def test_a_model_with_the_gripper_dof_closes_and_opens_the_hand_at_the_demonstrated_phases(nodes):
    peer, gripper, states, _ = nodes
    command(peer, gripper, 0.04)  # open, as the demonstrations start (the result comes within goal_tolerance)
    peer.wait(lambda: finger_of(states[-1]) == pytest.approx(0.04, abs=1e-9), "the fingers fully open")
    peer.handshake()
    status, res, feedback, raw = peer.act([0.1], names=["s"], execute=True)
    assert status == GoalStatus.STATUS_SUCCEEDED and res.acted, res
    assert "gripper" in res.message and "close at" in res.message and "open at" in res.message, res.message
    peer.wait(lambda: peer.rollout(res.rollout_id) is not None, "the rollout")
    start = time_conv.time_from_msg(peer.rollout(res.rollout_id).header.stamp)  # stamped at the arm's acceptance
    times = np.array([time_conv.duration_from_msg(p.time_from_start) for p in raw.trajectory.points])
    motion = times[len(times) - N_WAYPOINTS:]
    phase = lambda z: motion[int(round(z * (N_WAYPOINTS - 1)))]  # noqa: E731
    seen = [(rosutil.stamp_of(m), finger_of(m)) for m in states if rosutil.stamp_of(m) >= start]
    closing = next(t for t, q in seen if q < 0.039)
    closed = next(t for t, q in seen if t > closing and q < 1e-6)
    opening = next(t for t, q in seen if t > closed and q > 1e-3)
    # each command at its waypoint's time_from_start (the crossing is within a waypoint of the demonstrated phase),
    # give or take the timers of a loaded machine
    assert closing - start == pytest.approx(phase(CLOSE), abs=0.35)
    assert opening - start == pytest.approx(phase(OPEN), abs=0.35)
    assert closing - start < opening - start - 0.5


def test_without_gripper_action_a_gripper_model_is_refused_and_nothing_moves(model_file, tmp_path):
    pol = start_node("policy_node", "-r", "__ns:=/nohand", "--params-file", str(CONFIG / "robot.yaml"),
                     "-p", f"model_path:={model_file}", "-p", "act_on_context:=off",
                     "-p", "controller_action:=/nohand_arm/follow_joint_trajectory", log=tmp_path / "policy.log")
    peer = ActPeer("/nohand")
    try:
        peer.node.create_timer(0.05, lambda: peer.publish_joint_state(*_home()))  # an arm at rest, while spun
        peer.handshake()
        status, res, _, _ = peer.act([0.1], names=["s"], execute=True)
        assert not res.acted and res.reason == "controller_unavailable" and "gripper_action" in res.message, res
        assert res.rollout_id == "" and not peer.rollouts
    finally:
        code = stop_node(pol)
        peer.close()
    assert code == 0


def _home():
    from drgmm_core.robot.kinematics import PANDA_ARM_JOINTS, PANDA_HOME

    return list(PANDA_ARM_JOINTS), list(PANDA_HOME), [0.0] * 7


def test_a_urdf_without_the_finger_joint_means_no_gripper_in_one_line(tmp_path):
    log = tmp_path / "executor.log"
    sim = start_node("executor_sim_node", "-r", "__ns:=/nofinger", "--params-file", str(CONFIG / "robot.yaml"),
                     "--params-file", str(CONFIG / "executor_sim.yaml"), "-p", "gripper_joint:=left_finger",
                     log=log)
    try:
        wait_for(lambda: "no gripper:" in log.read_text() or sim.poll() is not None, 60.0)
        text = log.read_text()
        assert sim.poll() is None, text  # the arm goes on without a gripper
        assert "robot 'panda' has no finger joint 'left_finger'" in text and "panda_finger_joint1" in text
    finally:
        code = stop_node(sim)
    assert code == 0


def test_teach_node_records_the_finger_joint_as_the_gripper_dof(tmp_path):
    from drgmm_core.model.demos import DemoSet
    from drgmm_core.robot.gripper import GRIPPER_DOF
    from drgmm_core.robot.kinematics import PANDA_HOME
    from drgmm_core.tasks.feeding import CONTEXT_NAMES
    from test_teach_node import JOINTS, Arm

    class HandArm(Arm):
        """The arm with its hand: a position (8,) is the robot's joints and the finger joint."""

        def joint_state(self, q, names=None, stamp=None):
            if names is None and len(q) == len(JOINTS) + 1:
                names = [*JOINTS, FINGER]
            super().joint_state(q, names, stamp)

    duration, home = 3.0, np.asarray(PANDA_HOME, float)

    def path(t: float) -> np.ndarray:  # the arm moves; the hand closes over [1, 2] s (ramps of 0.2 s)
        z = min(max(t / duration, 0.0), 1.0)
        q = home + (10 * z**3 - 15 * z**4 + 6 * z**5) * np.array([0.3, 0.2, 0.0, 0.2, 0.0, 0.1, 0.2])
        finger = 0.04 * (1.0 - np.clip((t - 1.0) / 0.2, 0, 1) + np.clip((t - 2.0) / 0.2, 0, 1))
        return np.r_[q, finger]

    out = tmp_path / "demos.npz"
    p = start_node("teach_node", "--params-file", str(CONFIG / "robot.yaml"), "--params-file",
                   str(CONFIG / "teach.yaml"), "-p", f"out_path:={out}", "-p", "max_joint_state_age:=0.0",
                   "-p", "robot_description_timeout:=600.0", "-p", f"gripper_joint:={FINGER}",
                   log=tmp_path / "teach.log")
    arm = HandArm()
    try:
        arm.wait_connected()
        arm.start([0.5, 0.1, 0.0, 0.6, 0.0, 0.5, 1.0], path(0.0))
        arm.play(path, duration)
        ok, msg = arm.call("stop")
        assert ok, msg
        ok, msg = arm.call("save")
        assert ok, msg
        ds = DemoSet.load(out)
        assert list(ds.dof_names)[-1] == GRIPPER_DOF and len(ds.dof_names) == 7
        g = ds.trajectories[0][:, -1]
        z = np.linspace(0.0, 1.0, len(g))
        # open at both ends, closed in the middle: the recorded finger joint, on the demonstration's clock
        assert g[0] == pytest.approx(0.04, abs=1e-3) and g[-1] == pytest.approx(0.04, abs=1e-3)
        assert np.all(g[(z > 0.42) & (z < 0.64)] < 1e-3)
        assert list(ds.context_names) == list(CONTEXT_NAMES)
    finally:
        arm.close()
        code = stop_node(p)
    assert code == 0


def test_gripper_command_is_the_wire_type_of_jazzy():
    """The venv's GripperCommand (tools/venv_interfaces/control_msgs) has control_msgs 5.8.0's fields; the message's
    RIHS01 hash is the real one (the same value another ROS 2 client library asserts for control_msgs/GripperCommand;
    comments are not hashed)."""
    import json
    import sys
    from pathlib import Path

    from control_msgs.msg import GripperCommand as GripperCommandMsg

    G = gripper_conv.GripperCommand
    assert GripperCommandMsg.get_fields_and_field_types() == {"position": "double", "max_effort": "double"}
    assert G.Goal.get_fields_and_field_types() == {"command": "control_msgs/GripperCommand"}
    fields = {"position": "double", "effort": "double", "stalled": "boolean", "reached_goal": "boolean"}
    assert G.Result.get_fields_and_field_types() == fields and G.Feedback.get_fields_and_field_types() == fields
    desc = json.loads((Path(sys.prefix) / "share" / "control_msgs" / "msg" / "GripperCommand.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in desc["type_hashes"]}
    assert hashes["control_msgs/msg/GripperCommand"] == \
        "RIHS01_57eb8f326c9889ca8bb34ead82cc94cc09bf6bc5c3b6c09546dca3a00b589890"
    r = gripper_conv.gripper_result_from_msg(gripper_conv.gripper_result_to_msg(
        gripper_conv.gripper_result_from_msg(G.Result(position=0.01, effort=2.0, stalled=True), "aborted")),
        GoalStatus.STATUS_ABORTED)
    assert (r.status, r.position, r.effort, r.stalled, r.reached_goal) == ("aborted", 0.01, 2.0, True, False)
    g = gripper_conv.gripper_goal_from_msg(gripper_conv.gripper_goal_to_msg(GripperGoal(0.02, 3.0)))
    assert (g.position, g.max_effort) == (0.02, 3.0)


def test_an_object_in_the_hand_stalls_the_close_and_the_request_says_so(model_file, tmp_path):
    """The fingers close on an object (gripper.stop) and stall; without allow_stalling the controller aborts that
    command, and the request, whose arm motion succeeded, is controller_failed with the gripper's outcome."""
    sim = start_node("executor_sim_node", "-r", "__ns:=/grasp", "--params-file", str(CONFIG / "robot.yaml"),
                     "--params-file", str(CONFIG / "executor_sim.yaml"), "-p", f"gripper_joint:={FINGER}",
                     "-p", "gripper_action:=hand/gripper_cmd", "-p", "controller_action:=arm/follow_joint_trajectory",
                     "-p", "gripper.stop:=0.02", "-p", "gripper.stall_timeout:=0.3", log=tmp_path / "executor.log")
    pol = start_node("policy_node", "-r", "__ns:=/grasp", "--params-file", str(CONFIG / "robot.yaml"),
                     "-p", f"model_path:={model_file}", "-p", "act_on_context:=off",
                     "-p", "controller_action:=arm/follow_joint_trajectory", "-p", "gripper_action:=hand/gripper_cmd",
                     "-p", f"duration:={DURATION}", "-p", "max_duration:=20.0", "-p", f"n_waypoints:={N_WAYPOINTS}",
                     log=tmp_path / "policy.log")
    peer = ActPeer("/grasp")
    states: list = []
    peer.node.create_subscription(JointStateMsg, "/grasp/joint_states", states.append, 100)
    try:
        peer.wait(lambda: peer.client.server_is_ready() and states or sim.poll() is not None
                  or pol.poll() is not None, "the simulated arm and the policy")
        assert sim.poll() is None and pol.poll() is None, (tmp_path / "executor.log").read_text()
        peer.handshake()
        status, res, _, _ = peer.act([0.0], names=["s"], execute=True)
        assert status == GoalStatus.STATUS_ABORTED and not res.acted and res.reason == "controller_failed", res
        assert "executed by" in res.message, res.message  # the arm's motion itself succeeded
        assert "close at" in res.message and "aborted at 0.02 (stalled)" in res.message, res.message
        assert res.rollout_id  # the motion ran: its rollout went out
        assert min(finger_of(m) for m in states if FINGER in m.name) == pytest.approx(0.02, abs=1e-9)
    finally:
        codes = [stop_node(pol), stop_node(sim)]
        peer.close()
    assert codes == [0, 0]
