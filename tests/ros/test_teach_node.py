"""teach_node over DDS (its own process, loopback, a domain of the run's own): a test participant plays the arm
(joint states of known joint paths — the feeding experiment's IK paths, at 100 Hz of stamps, with rests at both
ends) and the camera (contexts), and calls ~/start ~/stop ~/discard ~/save.

* the round trip: every pose of a kept demonstration (its ~/demonstration Path, stamped with the joint states'
  times, and the saved demo set) is the forward kinematics of the published joint state of that stamp within
  1 mm / 1 mrad, its context the published one; the still ends are trimmed, the motion kept;
* resampling: n_steps points uniform in time, the FK of the published path at those times;
* every refusal of the issue (success false and its reason), the node alive after bad messages;
* the save: atomic (a refused save leaves the file byte for byte), append to a compatible set, discard.

The arm is played faster than real time (the stamps, not the arrival, are the recorder's clock); the sensor-data
QoS may drop a message under load, which only thins the recorded path (each pose is matched by its stamp).
"""

from __future__ import annotations

import os
import time

import rosutil  # noqa: I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, Participant, start_node, stop_node, stamped_after, subscribe_statuses

import numpy as np
import pinocchio as pin
import pytest
import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from scipy.interpolate import CubicSpline

from drgmm_core.model.demos import DemoSet
from drgmm_core.robot.kinematics import PoseReference, build_robot, panda_urdf_path, split_pose_vectors
from drgmm_core.tasks.feeding import CONTEXT_NAMES, random_scene
from drgmm_ros.command_calls import CommandCalls
from drgmm_ros.conversions import context as context_conv, geometry as geometry_conv, time as time_conv

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

NODE = "/teach_node"
RATE = 100.0  # Hz of the joint states' stamps (the arm's rate)
SPEEDUP = 4.0  # published this many times faster than their stamps advance
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=100,
                      durability=DurabilityPolicy.VOLATILE)


def robot_of_robot_yaml():
    """The robot the node builds: the Panda URDF the test publishes on robot_description, robot.yaml's tip, joints
    and tool (the spoon)."""
    p = yaml.safe_load((CONFIG / "robot.yaml").read_text())["/**/*"]["ros__parameters"]
    return build_robot(p["urdf_path"] or None, p["tip_frame"], p["joint_names"], p["tool_offset"], p["tool_frame"])


PANDA_URDF = panda_urdf_path()
ROBOT = robot_of_robot_yaml()
TIP = yaml.safe_load((CONFIG / "robot.yaml").read_text())["/**/*"]["ros__parameters"]["tip_frame"]
JOINTS = list(ROBOT.joint_names)


def feeding_joint_path(seed: int, food: str = "soup", duration: float = 6.0):
    """(scene, context, q(t) spline over [0, duration]) of one feeding demonstration's IK joint path."""
    from drgmm_core.experiments.feeding import demonstration

    rng = np.random.default_rng(seed)
    scene = random_scene(rng)
    _, ik = demonstration(scene, food, rng, 100, ROBOT, return_ik=True)
    return scene, scene.context(food), CubicSpline(np.linspace(0.0, duration, len(ik.q)), ik.q, axis=0)


def fk_errors(q: np.ndarray, pose: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation error rad) between the FK of q and a pose vector."""
    p, R = ROBOT.fk(q)
    P, Rv = split_pose_vectors(pose)
    return float(np.linalg.norm(p - P[0])), float(np.linalg.norm(pin.log3(R.T @ Rv[0])))


class Arm(Participant):
    """The test's participant: the arm's joint states, the contexts, the teach node's services and outputs."""

    def __init__(self) -> None:
        super().__init__(f"teach_test_{os.getpid()}")
        from sensor_msgs.msg import JointState
        from nav_msgs.msg import Path as PathMsg

        from drgmm_ros.robot_description import publish_description

        self.JointState = JointState
        self.js_pub = self.node.create_publisher(JointState, "/joint_states", 50)
        self.ctx_pub = self.node.create_publisher(context_conv.Context, "/drgmm/context", RELIABLE)
        self.paths: list = []
        self.path_sub = self.node.create_subscription(PathMsg, f"{NODE}/demonstration", self.paths.append, LATCHED)
        self.status: list = []
        self.status_sub = subscribe_statuses(self.node, self.status, NODE)
        self.clients: dict = {}
        self.commands = CommandCalls(self.node, NODE, ("start", "stop", "discard", "save"))
        self.t = time.time()  # the stamps' clock (s): advances RATE per sample, faster than the wall clock
        self.published: dict[int, np.ndarray] = {}  # stamp (ns) -> positions, of every published joint state
        # the arm's URDF, latched as robot_state_publisher offers it: the node's robot (robot.yaml sets none)
        self.description_pub = publish_description(self.node, PANDA_URDF.read_text(), "/robot_description")

    def wait_connected(self) -> None:
        self.wait(lambda: self.js_pub.get_subscription_count() >= 1 and self.ctx_pub.get_subscription_count() >= 1
                  and self.path_sub.get_publisher_count() >= 1 and self.status_sub.get_publisher_count() >= 1,
                  "the teach node's endpoints")
        self.wait(lambda: any(st[3].get("robot_source") for st in self.status),
                  "the teach node's robot (the URDF this arm publishes on robot_description)")

    # ------------------------------------------------------------------ services and parameters
    def call(self, service: str) -> tuple[bool, str]:
        """The node's answer to ``~/<service>``, sent once (not idempotent): its reply, or its status of the call
        when DDS lost the reply (drgmm_ros.command_calls)."""
        ok, message = self.commands.call(self, service, rosutil.DEADLINE)
        assert "\n" not in message and message.strip()
        return ok, message

    def set_params(self, **values) -> None:
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        name = f"{NODE}/set_parameters"
        client = self.clients.get(name) or self.clients.setdefault(name, self.node.create_client(SetParameters,
                                                                                                 name))
        self.wait(client.service_is_ready, name)
        future = client.call_async(SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                                     for k, v in values.items()]))
        self.wait(future.done, f"the answer of {name}")
        assert all(r.successful for r in future.result().results), future.result().results

    # ------------------------------------------------------------------ the arm and the camera
    def joint_state(self, q, names=None, stamp: float | None = None) -> None:
        """Publish one joint state (stamp: the next sample's time by default)."""
        if stamp is None:
            self.t += 1.0 / RATE
            stamp = self.t
        msg = self.JointState(name=list(names or JOINTS), position=[float(v) for v in q])
        msg.header.stamp = time_conv.time_to_msg(stamp)
        self.js_pub.publish(msg)
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if names is None:
            self.published[ns] = np.asarray(q, float)

    def play(self, path, duration: float, rest_before: float = 1.0, rest_after: float = 1.0) -> dict:
        """Publish q(t) for t in [0, duration] at RATE with rests (q(0), q(duration)) before and after, SPEEDUP
        times faster than the stamps; returns the stamps (s) of the motion's start and end."""
        n_rest0, n_move, n_rest1 = int(rest_before * RATE), int(round(duration * RATE)) + 1, int(rest_after * RATE)
        qs = [path(0.0)] * n_rest0 + [path(k / RATE) for k in range(n_move)] + [path(duration)] * n_rest1
        out = {}
        wall0 = time.monotonic()
        for k, q in enumerate(qs):
            if k == n_rest0:
                out["start"] = self.t + 1.0 / RATE
            self.joint_state(q)
            if k == n_rest0 + n_move - 1:
                out["end"] = self.t
            lag = wall0 + (k + 1) / (RATE * SPEEDUP) - time.monotonic()
            if lag > 0:  # paces the stimulus (an arm's publishing rate), not a wait for an answer
                time.sleep(lag)
        return out

    def hold(self, q, seconds: float = 0.1, names=None) -> None:
        """Publish q for ``seconds`` of stamps, paced at RATE * SPEEDUP as an arm publishes (the sleep paces the
        stimulus; nothing waits on it)."""
        for _ in range(int(seconds * RATE)):
            self.joint_state(q, names)
            time.sleep(1.0 / (RATE * SPEEDUP))

    def context(self, values, stamp: float | None = None, names=CONTEXT_NAMES) -> None:
        msg = context_conv.context_to_msg(np.asarray(values, float), names)
        msg.header.stamp = time_conv.time_to_msg(time.time() if stamp is None else stamp)
        self.ctx_pub.publish(msg)

    def start(self, values, q) -> str:
        """~/start with a fresh context of ``values``, the arm still at ``q``: the context is published again
        until the node has it (a refusal changes nothing, so the call is repeated); returns the answer."""
        self.hold(q)
        answers = []

        def attempt() -> bool:
            self.context(values)
            for _ in range(5):
                self.spin()
            answers.append(self.call("start"))
            return answers[-1][0]

        try:
            self.wait(attempt, "a recording to start")
        except AssertionError as exc:
            raise AssertionError(f"{exc}; the last answer: {answers[-1] if answers else None}") from None
        return answers[-1][1]


@pytest.fixture(scope="module")
def node(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("teach")
    log = tmp / "teach_node.log"
    p = start_node("teach_node", "--params-file", str(CONFIG / "robot.yaml"), "--params-file",
                   str(CONFIG / "teach.yaml"), "-p", f"out_path:={tmp / 'demos.npz'}", "-p", "status_period:=0.5",
                   "-p", "max_joint_state_age:=0.0",  # any age: a loaded machine may take seconds per call
                   "-p", "robot_description_timeout:=600.0",  # the robot comes from the topic (the Arm's)
                   log=log)
    yield {"proc": p, "tmp": tmp, "log": log}
    code = stop_node(p)
    assert code == 0, log.read_text()[-3000:]


@pytest.fixture(scope="module")
def arm(node):
    a = Arm()
    a.wait_connected()
    yield a
    a.close()


@pytest.fixture(scope="module")
def paths():
    return [feeding_joint_path(seed, food) for seed, food in ((3, "soup"), (4, "apple"), (5, "soup"))]


def teach(arm: Arm, scene_ctx, path, duration: float = 6.0, **play_kw) -> tuple[bool, str, dict]:
    """One demonstration: a fresh context, ~/start, the path played, ~/stop."""
    arm.start(scene_ctx, path(0.0))
    span = arm.play(path, duration, **play_kw)
    ok, msg = arm.call("stop")
    return ok, msg, span


def refused(result, *words: str) -> str:
    ok, msg = result[:2]
    assert not ok, msg
    assert msg.startswith("refused:"), msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


# ----------------------------------------------------------------------------------------------- tests
def test_refusals_before_any_input(arm, node):
    refused(arm.call("start"), "no context")
    refused(arm.call("stop"), "stop without start")
    refused(arm.call("discard"), "no demonstration")
    refused(arm.call("save"), "nothing to save")
    arm.context(random_scene(np.random.default_rng(0)).context("soup"))
    # the context arrives (the refusal changes from "no context" to "no joint states")
    arm.wait(lambda: "no joint states" in arm.call("start")[1], "the context to reach the node")
    msg = refused(arm.call("start"), "no joint states")
    assert "panda_joint1" in msg
    arm.wait(lambda: any(st[1] == "warn" and "no joint states" in st[2] for st in arm.status),
             "a warn status of the refusal")
    assert not (node["tmp"] / "demos.npz").exists()


def test_robot_from_the_latched_topic_named_in_the_status(arm):
    """robot.yaml gives no URDF: the node's robot is the one the arm offers on robot_description, and its statuses
    say so (source, name, root, tip, tool, joints)."""
    def periodic():
        return [st[1:] for st in arm.status if st[2].startswith("idle:")]

    arm.wait(lambda: bool(periodic()), "a periodic status")
    level, text, values = periodic()[-1]
    assert level == "ok", text  # the robot of the topic: no Panda-default warning
    assert {k: values[k] for k in ("robot_source", "robot_name", "robot_root", "robot_tip", "robot_tool")} == {
        "robot_source": "topic", "robot_name": "panda", "robot_root": "panda_link0", "robot_tip": TIP,
        "robot_tool": ROBOT.frame}
    assert values["robot_joints"] == ",".join(JOINTS) and values["robot_error"] == ""
    ready = [st for st in arm.status if st[3].get("event") == "ready"]  # sent once: seen when matched by then
    assert all("robot panda from the robot_description topic" in st[2] for st in ready), ready


def test_round_trip_poses_are_the_fk_of_the_published_joint_states(arm, paths):
    scene, ctx, path = paths[0]
    arm.set_params(label=1)
    before = arm.t  # the path's stamp (its first pose's) is a joint state's published after this
    ok, msg, span = teach(arm, ctx, path)
    assert ok, msg
    assert msg.startswith("demo 1: ") and "samples" in msg and "label 1" in msg, msg
    arm.wait(lambda: stamped_after(arm.paths, before) is not None, "the ~/demonstration path")
    shown = stamped_after(arm.paths, before)
    times, poses = geometry_conv.pose_path_from_msg(shown)
    # base_frame "" (teach.yaml): the root link of the URDF the robot came from, the frame FK gives the poses in
    assert shown.header.frame_id == "panda_link0" == ROBOT.model.frames[1].name
    assert f"{len(poses)} samples" in msg
    assert len(poses) > 0.5 * 6.0 * RATE  # at most the motion, most of it received
    # every pose is the FK of the joint state published with its stamp
    worst_p = worst_r = 0.0
    for t, y in zip(times, poses):
        ns = int(round(t * 1e9))
        key = min(arm.published, key=lambda k: abs(k - ns)) if ns not in arm.published else ns
        assert abs(key - ns) < 2000, "a pose whose stamp is no published joint state's"
        e_p, e_r = fk_errors(arm.published[key], y)
        worst_p, worst_r = max(worst_p, e_p), max(worst_r, e_r)
    assert worst_p < 1e-3 and worst_r < 1e-3, (worst_p, worst_r)
    # the still ends are trimmed (nothing of the rests before and after), the motion is kept: the samples where
    # the published joint speed is clearly above rest_velocity (0.05 rad/s) lie inside the kept span
    assert span["start"] - 0.1 <= times[0] and times[-1] <= span["end"] + 0.1
    tt = np.arange(0.0, 6.0, 0.01)
    speed = np.linalg.norm(path(tt, 1), axis=1)
    fast = span["start"] + tt[speed > 0.2]
    assert times[0] <= fast[0] + 1e-6 and fast[-1] - 1e-6 <= times[-1]
    arm.set_params(label=-1)


def test_resampled_to_n_steps_points_uniform_in_time(arm, paths):
    _, ctx, path = paths[1]
    arm.set_params(n_steps=50)
    try:
        before = arm.t
        ok, msg, span = teach(arm, ctx, path)
        assert ok, msg
        assert msg.startswith("demo 2: 50 samples"), msg
        arm.wait(lambda: stamped_after(arm.paths, before) is not None, "the ~/demonstration path")
        times, poses = geometry_conv.pose_path_from_msg(stamped_after(arm.paths, before))
        assert len(poses) == 50
        np.testing.assert_allclose(np.diff(times), (times[-1] - times[0]) / 49, atol=1e-6)
        errors = np.array([fk_errors(path(np.clip(t - span["start"], 0.0, 6.0)), y) for t, y in zip(times, poses)])
        # a resampled point interpolates the joint states the node received: where the sensor-data QoS dropped
        # some under load (a CI run lost enough for 2.8 mrad once), the interpolation spans the gap
        close = np.all(errors < 1e-3, axis=1)
        assert close.sum() >= 45 and np.all(errors < 5e-3), errors[~close]
    finally:
        arm.set_params(n_steps=0)


def test_every_refusal_while_teaching(arm, paths):
    _, ctx, path = paths[2]
    q0 = path(0.0)
    # a recording already running; then a demonstration shorter than min_duration (0.5 s of motion from the
    # middle of the path, min_duration 1 s)
    seg = lambda t: path(2.0 + t)  # noqa: E731
    arm.start(ctx, seg(0.0))
    refused(arm.call("start"), "already running")
    arm.play(seg, 0.5, rest_before=0.3, rest_after=0.3)
    refused(arm.call("stop"), "shorter than min_duration")
    refused(arm.call("stop"), "stop without start")  # the refused stop ended the recording
    # no fresh context: the latest one is 5 s old (max_context_age 1 s)
    arm.hold(q0)
    arm.context(ctx, stamp=time.time() - 5.0)
    arm.wait(lambda: "no fresh context" in arm.call("start")[1], "the stale context to reach the node")
    # NaN in a joint state while recording
    arm.start(ctx, q0)
    arm.hold(q0)
    arm.joint_state(np.r_[q0[:3], np.nan, q0[4:]])
    arm.hold(q0)
    refused(arm.call("stop"), "NaN")
    # stamps going backwards
    arm.start(ctx, q0)
    arm.hold(q0)
    arm.joint_state(q0, stamp=arm.t - 1.0)
    arm.hold(q0)
    refused(arm.call("stop"), "backwards")
    # missing joints: the recording's joint states lack panda_joint7
    arm.start(ctx, q0)
    arm.hold(q0[:6], names=JOINTS[:6])
    refused(arm.call("stop"), "lacks joints", "panda_joint7")
    # context names other than the kept demonstrations'
    arm.hold(q0)
    arm.context(ctx[:6], names=CONTEXT_NAMES[:6])
    arm.wait(lambda: "context names" in arm.call("start")[1], "the renamed context to reach the node")
    # bad messages: a ragged joint state, a context with NaN; the node stays up and answers
    def count(key: str) -> int:
        return max([int(st[3].get(key, 0)) for st in arm.status] or [0])

    n_js, n_ctx = count("bad_joint_states"), count("bad_contexts")
    arm.js_pub.publish(arm.JointState(name=JOINTS, position=[0.0] * 3))
    arm.ctx_pub.publish(context_conv.context_to_msg(np.full(7, np.nan), CONTEXT_NAMES))
    arm.wait(lambda: count("bad_joint_states") > n_js and count("bad_contexts") > n_ctx,
             "the refused messages counted in the status")
    refused(arm.call("stop"), "stop without start")
    ok, msg = arm.call("discard")  # only the two good demonstrations were kept: the second one goes
    assert ok and msg.startswith("demo 2 discarded, 1 kept"), msg


def test_save_atomic_append_and_discard(arm, node, paths):
    out = node["tmp"] / "demos.npz"
    _, ctx, path = paths[1]
    ok, msg, _ = teach(arm, ctx, path)
    assert ok and msg.startswith("demo 2: "), msg
    ok, msg = arm.call("save")
    assert ok and str(out) in msg and "2 in the file" in msg, msg
    ds = DemoSet.load(out)
    assert ds.n_demos == 2 and ds.dof_names == ["x", "y", "z", "rx", "ry", "rz"]
    assert ds.context_names == list(CONTEXT_NAMES)
    np.testing.assert_array_equal(ds.contexts, np.stack([paths[0][1], paths[1][1]]))  # the published contexts
    assert ds.labels.tolist() == [1, -1]
    # the poses are relative to the policy's default reference (orientation_reference home: the spoon at q_home)
    np.testing.assert_allclose(ds.orientation_reference, PoseReference().matrix(ROBOT), atol=1e-12)
    _, last_poses = geometry_conv.pose_path_from_msg(arm.paths[-1], ds.orientation_reference)
    np.testing.assert_allclose(ds.trajectories[1], last_poses, atol=1e-8)
    # nothing new: with append there is nothing to add
    arm.set_params(append=True)
    refused(arm.call("save"), "nothing to save")
    # a discarded demonstration already saved: said so; a save without append rewrites the file without it
    ok, msg = arm.call("discard")
    assert ok and "already in" in msg, msg
    arm.set_params(append=False)
    ok, msg = arm.call("save")
    assert ok and "1 in the file" in msg, msg
    assert DemoSet.load(out).n_demos == 1
    # a refused save leaves the file byte for byte: appending to a set with other context names, to a file that is
    # no demo set, or to a set of poses about another orientation reference
    other = node["tmp"] / "other.npz"
    DemoSet([np.zeros((5, 6))], np.zeros((1, 2)), ["x", "y", "z", "rx", "ry", "rz"], ["a", "b"]).save(other)
    junk = node["tmp"] / "junk.npz"
    junk.write_bytes(b"not a zip file")
    arm.set_params(append=True)
    legacy = node["tmp"] / "legacy.npz"  # poses about the identity, saved before sets recorded their reference
    DemoSet([np.ones((7, 6))], np.zeros((1, 7)), ["x", "y", "z", "rx", "ry", "rz"], list(CONTEXT_NAMES)).save(legacy)
    for target, word in ((other, "cannot append"), (junk, str(junk)), (legacy, "another orientation reference")):
        before = target.read_bytes()
        arm.set_params(out_path=str(target))
        refused(arm.call("save"), "not saved", word)
        assert target.read_bytes() == before
    # appending to a compatible set: its demonstrations first, then the node's
    base = node["tmp"] / "base.npz"
    DemoSet([np.ones((7, 6)), 2 * np.ones((9, 6))], np.zeros((2, 7)), ["x", "y", "z", "rx", "ry", "rz"],
            list(CONTEXT_NAMES), np.array([5, 6]), PoseReference().matrix(ROBOT)).save(base)
    arm.set_params(out_path=str(base))
    ok, msg = arm.call("save")
    assert ok and "appended" in msg and "3 in the file" in msg, msg
    ds = DemoSet.load(base)
    assert ds.n_demos == 3 and ds.labels.tolist() == [5, 6, 1]
    np.testing.assert_array_equal(ds.trajectories[1], 2 * np.ones((9, 6)))
    np.testing.assert_array_equal(ds.contexts[2], paths[0][1])
    arm.set_params(append=False, out_path=str(out))
    assert node["proc"].poll() is None


def test_start_refused_when_the_joint_states_stopped(arm, paths):
    """max_joint_state_age (the tests run with 0, any age): the joint states stopped coming -> refused."""
    q0 = paths[0][2](0.0)
    arm.hold(q0)  # the node has joint states of every joint (the module's other tests need not run first)
    arm.context(paths[0][1])
    arm.set_params(max_joint_state_age=0.5)
    try:
        def refused_as_stale() -> bool:
            arm.context(paths[0][1])
            ok, msg = arm.call("start")
            if ok:  # the last joint states were still fresh: end that recording (refused: it did not move)
                arm.call("stop")
            elif "no joint states of panda_joint" in msg:  # the held joint states have not reached the node yet
                arm.hold(q0)
            return not ok and "no joint states of every robot joint in the last 0.5 s" in msg

        arm.wait(refused_as_stale, "the refusal of stale joint states")
    finally:
        arm.set_params(max_joint_state_age=0.0)


@pytest.mark.parametrize("overrides, word", [
    (["n_steps:=1"], "n_steps"), (["urdf_path:=/nonexistent/arm.urdf"], "/nonexistent/arm.urdf"),
    (["orientation_reference:=mean"], "orientation_reference"), (["dof_space:=cartesian"], "dof_space"),
    ([f"urdf_path:={PANDA_URDF}", "tip_frame:=no_such_frame"], "no_such_frame"),
    ([f"urdf_path:={PANDA_URDF.parents[2] / 'ur_description' / 'urdf' / 'ur5_robot.urdf'}"], "panda_joint1")])
def test_a_bad_parameter_stops_the_node_with_one_line(tmp_path, overrides, word):
    """A value of the parameters that cannot work (also a URDF of urdf_path without joint_names) stops the node."""
    log = tmp_path / "teach_node.log"
    p = start_node("teach_node", "--params-file", str(CONFIG / "robot.yaml"), "--params-file",
                   str(CONFIG / "teach.yaml"), *[a for o in overrides for a in ("-p", o)], log=log)
    try:
        p.wait(timeout=rosutil.DEADLINE)
    finally:
        stop_node(p)
    text = log.read_text()
    assert p.returncode == 2, text[-2000:]
    errors = [line for line in text.splitlines() if "error" in line]
    assert len(errors) == 1 and word in errors[0], text[-2000:]
