"""Any serial arm end to end through the nodes (issue 20 item 3): on the UR5 of example-robot-data (6 joints, its
tool pointing down at home) and on the Panda, joint states recorded by ``teach_node`` (two of them at once, one per
``dof_space``: pose vectors relative to the orientation reference ``home``, and joint positions), ``drgmm fit``,
then ``policy_node`` acting each model through the simulated controller (``executor_sim_node`` with that arm's
URDF and joints): the pose model through the IK, the joint-space model without it; the arm ends where the teacher
took it for that context. A policy whose ``orientation_reference`` is not the model's refuses it in one line."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import rosutil  # noqa: I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import DEADLINE, Participant, drgmm_cmd, ros_env, start_node, stop_node

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy

from drgmm_core.model import DemoSet, DrGmmModel
from drgmm_core.robot.kinematics import (PANDA_ARM_JOINTS, PANDA_HOME, PoseReference, build_robot,
                                         example_robot_data_dir, panda_urdf_path, rotation_angle,
                                         stored_orientation_reference)
from drgmm_ros.conversions import context as context_conv, time as time_conv

RATE = 50.0  # joint states per second of their stamps
SPEEDUP = 4.0  # published this many times faster than their stamps advance
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
CONTEXTS = np.linspace(-0.3, 0.3, 6)  # one demonstration per context value s
MOTION = 1.5  # seconds of each taught motion (stamps)

UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint")
ARMS = {
    # name: URDF, tip frame, joints, home (tool pointing down), the goal's offset from home for context s
    "ur5": (example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf", "tool0", UR5_JOINTS,
            np.array([0.0, -1.2, 1.6, -1.97, -1.5708, 0.0]),
            lambda s: np.array([s, -0.2, 0.3, -0.1, 0.1 * s, 0.5 * s])),
    "panda": (panda_urdf_path(), "panda_hand_tcp", PANDA_ARM_JOINTS, np.array(PANDA_HOME),
              lambda s: np.array([s, 0.2, 0.1 * s, 0.3, 0.0, -0.2, 0.5 * s])),
}
SPACES = ("pose", "joints")


def floats(values) -> str:
    """A list of floats as a ROS parameter value."""
    return "[" + ",".join(repr(float(v)) for v in values) + "]"


def robot_args(arm: str) -> list[str]:
    """The robot parameters every node of ``arm`` gets (no tool: the tip frame itself)."""
    urdf, tip, joints, home, _ = ARMS[arm]
    return ["-p", f"urdf_path:={urdf}", "-p", f"tip_frame:={tip}", "-p", f"joint_names:=[{','.join(joints)}]",
            "-p", "tool_offset:=[0.0,0.0,0.0,0.0,0.0,0.0]", "-p", f"q_home:={floats(home)}"]


def goal(arm: str, s: float) -> np.ndarray:
    return ARMS[arm][3] + ARMS[arm][4](s)


def joint_path(arm: str, s: float, noise: float = 0.005):
    """q(t), t in [0, MOTION]: from home to the goal of s on a minimum-jerk profile, the goal off by a teacher's
    noise (``noise`` rad per joint, seeded by s)."""
    rng = np.random.default_rng(int(round(1000 * (s + 1.0))))
    home, target = ARMS[arm][3], goal(arm, s) + rng.normal(scale=noise, size=len(ARMS[arm][2]))

    def q(t: float) -> np.ndarray:
        z = min(max(t / MOTION, 0.0), 1.0)
        return home + (10 * z**3 - 15 * z**4 + 6 * z**5) * (target - home)

    return q


class Teacher(Participant):
    """Plays the arm's joint states and the contexts to the teach nodes of ``ns``, calls their services; reads the
    simulated arm's joint states."""

    def __init__(self, ns: str, joints, procs: dict) -> None:
        super().__init__(f"any_arm_teacher_{ns.strip('/')}")
        self.procs = procs  # name -> (process, log): a node that died fails the wait at once
        from sensor_msgs.msg import JointState

        self.ns, self.joints, self.JointState = ns, list(joints), JointState
        self.js_pub = self.node.create_publisher(JointState, f"{ns}/teach/joint_states", 50)
        self.ctx_pub = self.node.create_publisher(context_conv.Context, f"{ns}/teach/context", RELIABLE)
        self.sim_states: list = []
        self.node.create_subscription(JointState, f"{ns}/joint_states", self.sim_states.append, 50)
        self.clients: dict = {}
        self.t = time.time()

    def call(self, node: str, service: str) -> tuple[bool, str]:
        """The node's answer to ``~/<service>``, sent once (the teach services are not idempotent): the reply, or
        the node's status of the call when DDS lost the reply (drgmm_ros.command_calls)."""
        from drgmm_ros.command_calls import CommandCalls

        name = f"{self.ns}/{node}"
        calls = self.clients.get(name) or self.clients.setdefault(
            name, CommandCalls(self.node, name, ("start", "stop", "save")))
        self.wait(lambda: calls.ready() or bool(self.died()), f"the services and a status of {name}")
        assert not self.died(), self.died()
        return calls.call(self, service, DEADLINE)

    def died(self) -> str:
        """The log tail of a node that exited ("" while all run)."""
        return "".join(log.read_text()[-2000:] for p, log in self.procs.values() if p.poll() is not None)

    def joint_state(self, q) -> None:
        self.t += 1.0 / RATE
        msg = self.JointState(name=self.joints, position=[float(v) for v in q])
        msg.header.stamp = time_conv.time_to_msg(self.t)
        self.js_pub.publish(msg)

    def play(self, qs) -> None:
        wall0 = time.monotonic()
        for k, q in enumerate(qs):
            self.joint_state(q)
            lag = wall0 + (k + 1) / (RATE * SPEEDUP) - time.monotonic()
            if lag > 0:  # paces the stimulus (an arm's publishing rate), not a wait for an answer
                time.sleep(lag)

    def teach(self, nodes, s: float, path) -> list[str]:
        """One demonstration in every node of ``nodes``: a fresh context, ~/start (again until every node started),
        the motion between rests, ~/stop; the answers of ~/stop."""
        started: set = set()

        def start() -> bool:
            self.play([path(0.0)] * 5)
            msg = context_conv.context_to_msg(np.array([s]), ["s"])
            msg.header.stamp = time_conv.time_to_msg(time.time())
            self.ctx_pub.publish(msg)
            self.spin()
            for n in nodes:
                if n not in started and self.call(n, "start")[0]:  # refused until the context is there
                    started.add(n)
            return started == set(nodes)

        self.wait(start, f"recordings to start in {nodes}")
        n = int(MOTION * RATE)
        self.play([path(0.0)] * 15 + [path(k / RATE) for k in range(n + 1)] + [path(MOTION)] * 15)
        return [self.call(node, "stop") for node in nodes]


def fit(demos: Path, out: Path) -> dict:
    p = subprocess.run(drgmm_cmd("fit", demos, "-o", out, "--n-basis", "6", "--rho", "0.999", "--n-components", "1",
                                 "--align", "none", "--json"), capture_output=True, text=True, env=ros_env(),
                       timeout=10 * DEADLINE)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout)


def act(ns: str, s: float) -> dict:
    p = subprocess.run(drgmm_cmd("act", "-n", ns, "--context", repr(float(s)), "--names", "s", "--wait",
                                 repr(DEADLINE), "--timeout", repr(3 * DEADLINE), "--json"),
                       capture_output=True, text=True, env=ros_env(), timeout=5 * DEADLINE)
    assert p.returncode == 0, (p.stdout[-2000:], p.stderr[-2000:])
    return json.loads(p.stdout)


@pytest.fixture(scope="module", params=sorted(ARMS))
def taught(request, tmp_path_factory):
    """The arm's demonstrations taught to two teach nodes at once (pose and joints), each set fitted."""
    arm = request.param
    tmp = tmp_path_factory.mktemp(f"any_arm_{arm}")
    ns = f"/{arm}"
    procs = {space: start_node("teach_node", "-r", f"__ns:={ns}/{space}", "-r", f"joint_states:={ns}/teach/"
                               "joint_states", "-r", f"drgmm/context:={ns}/teach/context", *robot_args(arm),
                               "-p", f"dof_space:={space}", "-p", f"out_path:={tmp / space}.npz",
                               "-p", "min_duration:=0.5", "-p", "n_steps:=50", "-p", "max_joint_state_age:=0.0",
                               log=tmp / f"teach_{space}.log") for space in SPACES}
    teacher = Teacher(ns, ARMS[arm][2], {space: (p, tmp / f"teach_{space}.log") for space, p in procs.items()})
    try:
        nodes = [f"{space}/teach_node" for space in SPACES]
        for s in CONTEXTS:
            for ok, msg in teacher.teach(nodes, float(s), joint_path(arm, float(s))):
                assert ok, msg
        for node in nodes:
            ok, msg = teacher.call(node, "save")
            assert ok and f"{len(CONTEXTS)} in the file" in msg, msg
    finally:
        codes = {space: stop_node(p) for space, p in procs.items()}
    assert codes == {"pose": 0, "joints": 0}, [(tmp / f"teach_{s}.log").read_text()[-2000:] for s in SPACES]
    fits = {space: fit(tmp / f"{space}.npz", tmp / f"{space}_model.npz") for space in SPACES}
    yield {"arm": arm, "ns": ns, "tmp": tmp, "teacher": teacher, "fits": fits}
    teacher.close()


def test_teaching_records_the_poses_about_home_and_the_joints(taught):
    arm, tmp = taught["arm"], taught["tmp"]
    urdf, tip, joints, home, _ = ARMS[arm]
    robot = build_robot(str(urdf), tip, joints, [0.0] * 6, q_home=home)
    ref = PoseReference().matrix(robot)
    pose, joint = DemoSet.load(tmp / "pose.npz"), DemoSet.load(tmp / "joints.npz")
    assert pose.dof_names == ["x", "y", "z", "rx", "ry", "rz"] and joint.dof_names == list(joints)
    np.testing.assert_allclose(pose.orientation_reference, ref, atol=1e-9)
    assert joint.orientation_reference is None
    if arm == "ur5":  # the tool points down at home: at pi from the identity, where the rotation vector wraps
        assert rotation_angle(ref) == pytest.approx(np.pi, abs=0.01)
    # about home the taught orientations stay small and nearby demonstrations have nearby vectors
    r = np.stack([t[:, 3:] for t in pose.trajectories])
    assert np.abs(r).max() < 1.0
    assert np.abs(np.diff(r[:, -1], axis=0)).max() < 0.3
    for s, q in zip(CONTEXTS, joint.trajectories):  # the joints as published, from home to the goal of s
        np.testing.assert_allclose(q[[0, -1]], [home, goal(arm, s)], atol=0.02)
    model = DrGmmModel.load(tmp / "pose_model.npz")
    np.testing.assert_allclose(stored_orientation_reference(model.provenance_), ref, atol=1e-9)
    assert taught["fits"]["joints"]["n_dofs"] == len(joints) and taught["fits"]["pose"]["n_dofs"] == 6


@pytest.fixture(scope="module")
def acting(taught):
    """The simulated arm of the taught robot and one policy node per model, executing through its controller."""
    arm, ns, tmp = taught["arm"], taught["ns"], taught["tmp"]
    action = f"{ns}/arm_controller/follow_joint_trajectory"
    home = ARMS[arm][3]
    sim = start_node("executor_sim_node", "-r", f"__ns:={ns}", *robot_args(arm), "-p", f"controller_action:={action}",
                     "-p", f"initial_positions:={floats(home)}", "-p", "publish_tf:=false",
                     log=tmp / "sim.log")
    policies = {space: start_node(
        "policy_node", "-r", f"__ns:={ns}/{space}", "-r", f"joint_states:={ns}/joint_states", *robot_args(arm),
        "-p", f"model_path:={tmp / space}_model.npz", "-p", f"controller_action:={action}",
        "-p", "act_on_context:=off", "-p", "duration:=2.0", "-p", "max_duration:=20.0",
        "-p", "follow_model_updates:=false",
        "-p", f"controller_wait:={DEADLINE!r}",  # a loaded machine may take seconds to match the arm's endpoints
        log=tmp / f"policy_{space}.log") for space in SPACES}
    taught["teacher"].procs = {"sim": (sim, tmp / "sim.log"), **{space: (p, tmp / f"policy_{space}.log")
                                                                for space, p in policies.items()}}
    try:
        yield {**taught, "sim": sim, "policies": policies}
    finally:
        codes = [stop_node(p) for p in (*policies.values(), sim)]
    assert codes == [0, 0, 0], [(tmp / f).read_text()[-2000:] for f in ("policy_pose.log", "policy_joints.log",
                                                                        "sim.log")]


@pytest.mark.parametrize("space", SPACES)
def test_the_policy_acts_the_taught_model_through_the_simulated_controller(acting, space):
    arm, ns, teacher = acting["arm"], acting["ns"], acting["teacher"]
    urdf, tip, joints, home, _ = ARMS[arm]
    robot = build_robot(str(urdf), tip, joints, [0.0] * 6, q_home=home)
    s = 0.1
    out = act(f"{ns}/{space}", s)
    assert out["acted"] and out["controller_error_code"] == 0, out
    last = np.asarray(out["trajectory"]["positions"][-1])
    target = goal(arm, s)
    if space == "joints":  # decoded joint by joint: no IK, the taught path's end
        np.testing.assert_allclose(last, target, atol=0.03)
    p, R = robot.fk(last)
    p_goal, R_goal = robot.fk(target)
    assert np.linalg.norm(p - p_goal) < 0.02 and rotation_angle(R.T @ R_goal) < np.deg2rad(3.0)
    # the simulated arm is there: its joint states after the motion
    def at_the_end() -> bool:
        if not teacher.sim_states:
            return False
        state = dict(zip(teacher.sim_states[-1].name, teacher.sim_states[-1].position))
        return np.allclose([state[j] for j in joints], last, atol=0.02)

    teacher.wait(at_the_end, "the simulated arm at the trajectory's end")


@pytest.mark.parametrize("taught", ["ur5"], indirect=True)  # one arm: the refusal is the policy's
def test_a_policy_with_another_orientation_reference_refuses_the_pose_model(taught):
    arm, ns, tmp = taught["arm"], taught["ns"], taught["tmp"]
    log = tmp / "policy_identity.log"
    p = start_node("policy_node", "-r", f"__ns:={ns}/identity", *robot_args(arm), "-p",
                   f"model_path:={tmp / 'pose_model.npz'}", "-p", "orientation_reference:=identity", log=log)
    try:
        p.wait(timeout=3 * DEADLINE)
    finally:
        stop_node(p)
    text = log.read_text()
    assert p.returncode != 0 and "the model was taught with another orientation reference, 180.0 deg from the " \
        "policy's" in text, text[-2000:]
