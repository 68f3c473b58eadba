"""The ROS tools of the ``drgmm`` command (context pub/echo, bag record/play/info) and drgmm_ros.bags.

Every tool runs as its own process and talks to this test process over DDS on loopback (rosutil: this run's
domain, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the loopback Fast DDS profile). Conditions are waited on with
deadlines, never fixed sleeps; the only timed pauses pace the messages of the timing check.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

# before rclpy: the loopback environment
import rosutil
from rosutil import (DEADLINE, REPO, SilentActionServer, ThreadedParticipant, drgmm_cmd, ros_env,  # noqa: I001
                     wait_for)

import rclpy  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from trajectory_msgs.msg import JointTrajectoryPoint  # noqa: E402

from drgmm_ros import bags  # noqa: E402
from drgmm_ros.teardown import run_bounded  # noqa: E402
from drgmm_core.robot.learner import Rollout  # noqa: E402
from drgmm_core.robot.trajectory import Trajectory  # noqa: E402
from drgmm_ros.conversions.context import Context, context_from_msg, context_to_msg  # noqa: E402
from drgmm_ros.conversions.learning import rollout_to_msg  # noqa: E402
from drgmm_ros.conversions.time import duration_to_msg, time_to_msg  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

TOPIC_PREFIX = f"/drgmm_test_tools_{os.getpid()}"


def start(*args: str | os.PathLike) -> subprocess.Popen:
    return rosutil.popen(drgmm_cmd(*args), env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, stdin=subprocess.DEVNULL)


def finish(p: subprocess.Popen, timeout: float = DEADLINE) -> tuple[int, str, str]:
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        raise AssertionError(f"{p.args} did not finish within {timeout:.0f} s: {out}\n{err}")
    return p.returncode, out, err


def run(*args: str | os.PathLike, timeout: float = DEADLINE) -> tuple[int, str, str]:
    return finish(start(*args), timeout)


def assert_one_line_error(rc: int, out: str, err: str, *needles: str) -> str:
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in err, err
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].startswith("drgmm: error: "), repr(err)
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def node():
    rclpy.init()
    n = rclpy.create_node(f"test_ros_tools_{os.getpid()}")
    yield n
    run_bounded(lambda: (n.destroy_node(), rclpy.try_shutdown()), "test_ros_tools node")


def spinner(node):
    return lambda: rclpy.spin_once(node, timeout_sec=0.02)


def make_rollout(i: int):
    traj = Trajectory.uniform(["j1", "j2"], [[0.1 * i, -0.2], [0.3, 0.4 + i], [0.5, 0.6]], 1.5)
    return rollout_to_msg(Rollout(id=f"r{i}", context=np.array([0.1 * i, -0.5, 2.0]),
                                  latent=np.array([1.0, -1.0 * i]), component=i % 3, model_version=i, context_names=("a", "b", "c"),
                                  responsibilities=np.array([0.2, 0.8]), trajectory=traj))


# ----------------------------------------------------------------------------------------------- context
def test_context_pub_once_reaches_a_subscriber(node):
    topic = f"{TOPIC_PREFIX}/ctx_pub"
    got = []
    node.create_subscription(Context, topic, got.append, 10)
    p = start("context", "pub", "0.25", "-1.5", "-2e-3", "3", "--names", "a,b,c,d", "--once", "--topic", topic,
              "--frame-id", "base")
    wait_for(lambda: bool(got) or p.poll() is not None, spin=spinner(node), what="the published context")
    rc, out, err = finish(p)
    assert rc == 0, err
    assert len(got) == 1
    c = context_from_msg(got[0], ["a", "b", "c", "d"])
    assert c.values.tolist() == [0.25, -1.5, -2e-3, 3.0] and c.names == ("a", "b", "c", "d")
    assert c.frame_id == "base" and c.stamp > 0  # stamped when sent
    assert topic in out


def test_context_pub_plan_prints_the_policys_plan_in_the_default_set_up(node, tmp_path):
    """The venv's default set-up (policy_node with robot.yaml and policy.yaml: act_on_context plan, no
    controller): ``context pub --once --plan`` gets the plan of its context (the node's status found by the
    context's stamp, the planned path's end) and exits 0; the plan is on ~/planned_trajectory, nothing goes to the
    arm's topic. A context out of the model's support: the no-action line, exit 1."""
    from trajectory_msgs.msg import JointTrajectory

    from rosutil import CONFIG, start_node, stop_node

    from drgmm_core.tasks import feeding as W

    ns = f"{TOPIC_PREFIX}_plan"
    log = tmp_path / "policy_node.log"
    proc = start_node("policy_node", "-r", f"__ns:={ns}", "--params-file", str(CONFIG / "robot.yaml"),
                      "--params-file", str(CONFIG / "policy.yaml"), log=log)
    plans, sent = [], []
    node.create_subscription(JointTrajectory, f"{ns}/policy_node/planned_trajectory", plans.append, 10)
    node.create_subscription(JointTrajectory, f"{ns}/drgmm/joint_trajectory", sent.append, 10)
    try:
        ctx = W.Scene((0.5, -0.15), (0.45, 0.15), (0.8, 0.0)).context("soup")
        rc, out, err = run("context", "pub", *[repr(float(v)) for v in ctx], "--once", "--plan", "-n", ns,
                           "--wait", str(DEADLINE))
        assert rc == 0, (out, err, log.read_text())
        line = out.splitlines()[-1]
        assert line.startswith(f"planned by {ns}/policy_node (not sent to the arm): 100 points over "), out
        assert "the tool's path ends at (" in line and f"on {ns}/policy_node/planned_trajectory" in line, line
        wait_for(lambda: bool(plans), spin=spinner(node), what="the plan")
        assert len(plans[-1].points) == 100 and not sent
        far = np.r_[ctx[:4], 2.0, 1.5, ctx[6]]  # the head 1 m behind the demonstrated range
        rc, out, err = run("context", "pub", *[repr(float(v)) for v in far], "--once", "--plan", "-n", ns)
        assert rc == 1 and f"{ns}/policy_node: no action (out_of_support)" in out, (out, err)
        rc, out, err = run("context", "pub", "1", "--rate", "5", "--plan")
        assert_one_line_error(rc, out, err, "--plan goes with --once")
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0, log.read_text()


def test_context_echo_prints_what_is_published(node):
    topic = f"{TOPIC_PREFIX}/ctx_echo"
    pub = node.create_publisher(Context, topic, 10)
    p = start("context", "echo", "--topic", topic, "--count", "1", "--json", "--timeout", str(DEADLINE))
    wait_for(lambda: pub.get_subscription_count() > 0 or p.poll() is not None, spin=spinner(node),
             what="the echo subscriber")
    pub.publish(context_to_msg([1.5, -0.25, 7.0], ["x", "y", "z"], time_to_msg(12.5), "table"))
    rc, out, err = finish(p)
    assert rc == 0, err
    assert [json.loads(line) for line in out.splitlines()] == [
        {"values": [1.5, -0.25, 7.0], "names": ["x", "y", "z"], "stamp": 12.5, "frame_id": "table"}]


def test_topic_names_resolve_in_the_tools_namespace(node, tmp_path):
    """The default topic drgmm/context is relative: -n NS and --ros-args -r __ns:=NS put it under NS, as a
    namespaced node's; bag record stores the resolved name."""
    ns_a, ns_b = f"{TOPIC_PREFIX}_a", f"{TOPIC_PREFIX}_b"
    got_a, got_b = [], []
    node.create_subscription(Context, f"{ns_a}/drgmm/context", got_a.append, 10)
    node.create_subscription(Context, f"{ns_b}/drgmm/context", got_b.append, 10)
    pubs = [start("context", "pub", "1", "--once", "-n", ns_a),
            start("context", "pub", "2", "--once", "--ros-args", "-r", f"__ns:={ns_b}")]
    wait_for(lambda: (got_a and got_b) or any(p.poll() not in (None, 0) for p in pubs), spin=spinner(node),
             what="the namespaced contexts")
    (rc_a, out_a, err_a), (rc_b, out_b, err_b) = finish(pubs[0]), finish(pubs[1])
    assert (rc_a, rc_b) == (0, 0), (err_a, err_b)
    assert [list(m.values) for m in got_a] == [[1.0]] and [list(m.values) for m in got_b] == [[2.0]]
    assert f"published on {ns_a}/drgmm/context" in out_a and f"{ns_b}/drgmm/context" in out_b

    pub = node.create_publisher(Context, f"{ns_a}/drgmm/recorded", 10)  # no other reader than the bag's
    rec = start("bag", "record", "drgmm/recorded", "-o", tmp_path / "bag", "--count", "1", "-n", ns_a,
                "--type", "drgmm_interfaces/msg/Context")
    wait_for(lambda: pub.get_subscription_count() > 0 or rec.poll() is not None, spin=spinner(node),
             what="the recorder's subscription")
    pub.publish(context_to_msg([3.0], []))
    rc, _, err = finish(rec)
    assert rc == 0, err
    assert list(bags.bag_info(tmp_path / "bag")["topics"]) == [f"{ns_a}/drgmm/recorded"]


# ----------------------------------------------------------------------------------------------- act
class FakeActServer(ThreadedParticipant):
    """A stand-in policy node: an Act server at ``name`` on a participant of its own (two threads: a goal that runs
    until canceled does not block the cancel request). The goal decides the answer: no values ->
    ``no_context``; a first value < 0 -> a motion that runs until canceled; else acted, with feedback and a
    three-point trajectory. ``reject`` refuses every goal (a busy policy).

    The feedback goes out on a writer of the test's own on the action's feedback topic (the client takes it as the
    server's): a goal's first feedback waits until that writer has matched the client's reader (a volatile topic
    loses what is sent before), and the result waits until the client's reader has acknowledged every feedback
    sent (feedback and result travel on different writers, so a result can otherwise overtake them)."""

    def __init__(self, name: str, reject: bool = False) -> None:
        from rclpy.action import ActionServer, CancelResponse, GoalResponse
        from rclpy.callback_groups import ReentrantCallbackGroup

        from drgmm_interfaces.action import Act

        super().__init__("fake_act")
        self.Act, self.goals, self.canceled = Act, [], []
        self.goal_ids: list[bytes] = []  # the uuid of every goal executed, in order
        self.ended: dict[bytes, bool] = {}  # goal uuid -> whether its cancel was requested, for the goals run to cancel
        self.server = ActionServer(
            self.node, Act, name, self._execute, callback_group=ReentrantCallbackGroup(),
            goal_callback=lambda goal: GoalResponse.REJECT if reject else GoalResponse.ACCEPT,
            cancel_callback=lambda handle: CancelResponse.ACCEPT)
        self.owned.append(self.server)
        self.feedback_pub = self.node.create_publisher(Act.Impl.FeedbackMessage, f"{name}/_action/feedback", 10)
        self.start()

    def _feedback(self, handle, stage: str, progress: float) -> None:
        """One feedback of ``handle``'s goal, once a client's feedback reader has matched."""
        wait_for(lambda: self.feedback_pub.get_subscription_count() > 0, what="the client's feedback reader")
        self.feedback_pub.publish(self.Act.Impl.FeedbackMessage(
            goal_id=handle.goal_id, feedback=self.Act.Feedback(stage=stage, progress=progress)))

    def _delivered(self) -> None:
        """Wait until the client's reader has acknowledged every feedback sent."""
        from rclpy.duration import Duration

        assert self.feedback_pub.wait_for_all_acked(Duration(seconds=DEADLINE)), "feedback not acknowledged"

    def _execute(self, handle):
        g = handle.request
        self.goal_ids.append(bytes(handle.goal_id.uuid))
        self.goals.append((list(g.context.values), list(g.context.names), g.context.header.stamp.sec, g.mode,
                           g.execute))
        Act = self.Act
        if len(g.context.values) == 0:
            handle.succeed()
            return Act.Result(acted=False, reason="no_context", message="no context received yet")
        self._feedback(handle, "planning", 0.0)
        if g.context.values[0] < 0:
            self._feedback(handle, "executing", 0.0)
            end = time.monotonic() + DEADLINE
            while not handle.is_cancel_requested and time.monotonic() < end:
                time.sleep(0.01)
            self.canceled.append(handle.is_cancel_requested)
            self.ended[bytes(handle.goal_id.uuid)] = handle.is_cancel_requested
            self._delivered()
            handle.canceled()
            return Act.Result(acted=False, reason="canceled", message="canceled during execution",
                              controller_error_code=-5, controller_error_string="canceled")
        for progress in (0.0, 0.5, 1.0) if g.execute else ():
            self._feedback(handle, "executing", progress)
        traj = Trajectory.uniform(["j1", "j2"], [[0.0, 0.1], [0.2, 0.3], [0.4, 0.5]], 1.0)
        self._delivered()
        handle.succeed()
        from drgmm_ros.conversions.trajectory import trajectory_to_msg

        return Act.Result(acted=True, rollout_id="r-1", component=2, message="planned" if not g.execute else "",
                          trajectory=trajectory_to_msg(traj))

@pytest.fixture
def act_server():
    servers = []

    def make(name: str, reject: bool = False) -> FakeActServer:
        servers.append(FakeActServer(name, reject))
        return servers[-1]
    yield make
    for s in servers:
        s.close()


def test_act_sends_one_goal_and_prints_feedback_and_result(act_server):
    """The goal carries the context, its names and a stamp, the mode and execute; --json gives the result, its
    trajectory and the feedback; -n resolves <node>/act in the namespace; exit 0 when the policy acted."""
    ns = f"{TOPIC_PREFIX}_act"
    server = act_server(f"{ns}/policy_node/act")
    rc, out, err = run("act", "--context", "-0.0,1.5", "--names", "a,b", "--mode", "sample", "--json", "-n", ns)
    assert rc == 0, err
    res = json.loads(out)
    assert (res["accepted"], res["status"], res["acted"], res["rollout_id"], res["component"]) == (
        True, "succeeded", True, "r-1", 2)
    assert res["trajectory"]["joint_names"] == ["j1", "j2"] and res["trajectory"]["times"] == [0.0, 0.5, 1.0]
    assert res["trajectory"]["positions"][-1] == [0.4, 0.5]
    assert [f["stage"] for f in res["feedback"]] == ["planning", "executing", "executing", "executing"]
    assert res["feedback"][-1]["progress"] == 1.0
    values, names, stamp_sec, mode, execute = server.goals[-1]
    assert (values, names, mode, execute) == ([0.0, 1.5], ["a", "b"], "sample", True) and stamp_sec > 0

    rc, out, err = run("act", "--context", "0.5", "--dry-run", "--node", f"{ns}/policy_node")  # plan only
    assert rc == 0, err
    assert server.goals[-1][3:] == ("", False)  # the node's own mode, nothing executed
    assert f"goal accepted by {ns}/policy_node/act (plan only)" in out
    assert "feedback: planning 0 %" in out and "acted: rollout r-1, component 2, 3 points over 1 s" in out


def test_act_no_action_rejection_and_errors(act_server):
    """Exit 1 for a no-action answer and for a refused goal; 2 (one line) without a server or with bad options."""
    ns = f"{TOPIC_PREFIX}_act_no"
    server = act_server(f"{ns}/policy_node/act")
    act_server(f"{ns}/busy/act", reject=True)
    rc, out, err = run("act", "-n", ns)  # no context: the policy's latest, which it has not got
    assert rc == 1, err
    assert server.goals[-1][:2] == ([], []) and "no action (no_context): no context received yet" in out
    rc, out, err = run("act", "--context", "1", "--node", "busy", "-n", ns, "--json")
    assert rc == 1, err
    assert json.loads(out) == {"accepted": False, "status": "rejected", "acted": False, "reason": "rejected",
                               "message": f"goal rejected by {ns}/busy/act (another goal is running, or the node is "
                                          "not active)", "feedback": []}
    cases = [(("act", "--node", f"{ns}/nobody", "--wait", "0.5"), ("no Act server at", f"{ns}/nobody/act")),
             (("act", "--names", "a"), ("--names needs --context",)),
             (("act", "--context", "1,2", "--names", "a"), ("--names has 1 names for 2 values",)),
             (("act", "--context", "1,x"), ("'x' is not a number",)),
             (("act", "--context", "1", "--timeout", "0"), ("--timeout must be > 0",))]
    with ThreadPoolExecutor(3) as pool:
        results = list(pool.map(lambda case: run(*case[0]), cases))
    for (args, needles), result in zip(cases, results):
        assert_one_line_error(*result, *needles)


def test_act_cancels_its_goal_on_ctrl_c_and_on_timeout(act_server):
    """Ctrl-C while the motion runs cancels the goal at the server (exit 130); so does --timeout (exit 2)."""
    import threading

    ns = f"{TOPIC_PREFIX}_act_cancel"
    server = act_server(f"{ns}/policy_node/act")
    p = start("act", "--context", "-1", "-n", ns)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(p.stdout.readline, "")), daemon=True)
    reader.start()
    wait_for(lambda: any("feedback: executing" in line for line in lines) or p.poll() is not None,
             what="the CLI waiting for the result of an executing goal")
    first = server.goal_ids[-1]  # the goal executing
    p.send_signal(2)
    p.wait(DEADLINE)
    reader.join(DEADLINE)
    assert p.returncode == 130, (lines, p.stderr.read())
    wait_for(lambda: first in server.ended, what="the cancel request of the goal at the server")
    assert server.ended[first] is True
    rc, out, err = run("act", "--context", "-1", "-n", ns, "--timeout", "0.5")
    assert_one_line_error(rc, out, err, "no result from", "within 0.5 s: the goal was canceled")
    wait_for(lambda: server.goal_ids[-1] != first, what="the second goal at the server")
    second = server.goal_ids[-1]
    wait_for(lambda: second in server.ended, what="the cancel request of the second goal")
    assert server.ended[second] is True and server.goal_ids == [first, second]


def test_act_cancels_a_goal_whose_acceptance_never_arrives():
    """A goal the server never answers within --wait (its reply lost, it may be executing): exit 2 with one line,
    and a cancel request for that goal's id at the server."""
    from drgmm_interfaces.action import Act

    ns = f"{TOPIC_PREFIX}_act_silent"
    server = SilentActionServer(Act, f"{ns}/policy_node/act")
    try:
        rc, out, err = run("act", "--context", "1", "-n", ns, "--wait", "3")
        assert_one_line_error(rc, out, err, "no answer to the goal from", "within 3 s; asked it to cancel")
        assert len(server.goal_ids) == 1
        wait_for(lambda: server.goal_ids[0] in server.cancel_ids, what="the cancel of the unanswered goal")
        assert server.goal_ids[0].hex() in err
    finally:
        server.close()


def test_act_against_the_policy_node(tmp_path):
    """drgmm act and the real policy_node (managed, Act server, no arm): a plan-only goal gets the core's
    trajectory; a goal without a context while none was received is no_context; one out of the model's support is
    out_of_support (exit 1)."""
    from rosutil import start_node, stop_node

    from drgmm_core.model import DrGmmModel
    from drgmm_core.robot.policy import Policy, PolicySettings
    from drgmm_core.tasks import feeding as W
    from drgmm_ros.policy_node import default_model_path

    ns = f"{TOPIC_PREFIX}_policy"
    log = tmp_path / "policy_node.log"
    proc = start_node("policy_node", "-r", f"__ns:={ns}", "-p", "act_on_context:=off", log=log)
    try:
        ctx = W.random_scene(np.random.default_rng(3)).context("soup")
        rc, out, err = run("act", "--context", ",".join(repr(float(v)) for v in ctx), "--names",
                           ",".join(W.CONTEXT_NAMES), "--dry-run", "--json", "-n", ns, "--wait", str(DEADLINE))
        assert rc == 0, (out, err, log.read_text())
        res = json.loads(out)
        expected = Policy(DrGmmModel.load(default_model_path()), W.feeding_robot(), PolicySettings()).act(ctx, None, 0)
        assert res["acted"] and res["status"] == "succeeded" and res["component"] == expected.component
        assert res["trajectory"]["joint_names"] == list(expected.joint_names)
        np.testing.assert_allclose(res["trajectory"]["positions"], expected.positions, rtol=0, atol=1e-9)
        assert res["controller_error_code"] == 0 and [f["stage"] for f in res["feedback"]][:1] == ["planning"]

        rc, out, err = run("act", "--dry-run", "-n", ns)
        assert (rc, "no action (no_context)" in out) == (1, True), (out, err)
        far = np.r_[ctx[:4], 2.0, 1.5, ctx[6]]  # the head 1 m behind the demonstrated range
        rc, out, err = run("act", "--context", ",".join(repr(float(v)) for v in far), "--dry-run", "-n", ns)
        assert (rc, "no action (out_of_support)" in out) == (1, True), (out, err)
        assert proc.poll() is None
    finally:
        assert stop_node(proc) == 0, log.read_text()


# ----------------------------------------------------------------------------------------------- bags
def test_record_then_play_keeps_messages_order_and_timing(node, tmp_path):
    t_ctx, t_roll = f"{TOPIC_PREFIX}/rec_ctx", f"{TOPIC_PREFIX}/rec_rollout"
    rollout_cls = type(make_rollout(0))
    qos = QoSProfile(depth=50)
    pub_ctx = node.create_publisher(Context, t_ctx, qos)
    pub_roll = node.create_publisher(rollout_cls, t_roll, qos)
    n, gap = 5, 0.1
    sent = []
    for i in range(n):
        sent.append((t_ctx, context_to_msg([i, -0.5 * i, 1e-3], ["a", "b", "c"], time_to_msg(i), "table")))
        sent.append((t_roll, make_rollout(i)))

    bag = tmp_path / "roundtrip"
    rec = start("bag", "record", t_ctx, t_roll, "-o", bag, "--count", str(len(sent)))
    wait_for(lambda: (pub_ctx.get_subscription_count() > 0 and pub_roll.get_subscription_count() > 0)
             or rec.poll() is not None, spin=spinner(node), what="the recorder's subscriptions")
    t0 = time.monotonic()
    for k, (topic, msg) in enumerate(sent):  # paced stimulus: one message every `gap` seconds
        while time.monotonic() < t0 + k * gap:
            rclpy.spin_once(node, timeout_sec=0.005)
        (pub_ctx if topic == t_ctx else pub_roll).publish(msg)
    rc, out, err = finish(rec)
    assert rc == 0, err
    assert f"recorded {len(sent)} messages" in out

    recorded = bags.read_bag(bag)
    assert [(t, m) for t, m, _ in recorded] == sent
    stamps = [ts for _, _, ts in recorded]
    span = (stamps[-1] - stamps[0]) * 1e-9
    assert abs(span - gap * (len(sent) - 1)) < 0.25, span
    info = bags.bag_info(bag)
    assert info["storage"] == "mcap"
    assert {t: d["type"] for t, d in info["topics"].items()} == {
        t_ctx: "drgmm_interfaces/msg/Context", t_roll: "drgmm_interfaces/msg/Rollout"}

    # play at twice the speed into fresh subscribers on remapped topics
    got = []
    t_ctx2, t_roll2 = t_ctx + "_played", t_roll + "_played"
    node.create_subscription(Context, t_ctx2, lambda m: got.append((t_ctx, m, time.monotonic())), qos)
    node.create_subscription(rollout_cls, t_roll2, lambda m: got.append((t_roll, m, time.monotonic())), qos)
    play = start("bag", "play", bag, "--rate", "2", "--wait-for-subscribers",
                 "--remap", f"{t_ctx}:={t_ctx2}", "--remap", f"{t_roll}:={t_roll2}")

    def all_played() -> bool:  # every sent message, by its content (each one differs)
        return all(any(t == ts and m == ms for t, m, _ in got) for ts, ms in sent)

    wait_for(lambda: all_played() or play.poll() is not None, spin=spinner(node), what="the played messages")
    wait_for(all_played, timeout=5.0, spin=spinner(node), what="the last played messages")
    rc, out, err = finish(play)
    assert rc == 0, err
    assert f"played {len(sent)} messages" in out
    # DDS orders a writer's samples, not two writers' against each other, and one executor turn may take both
    # topics' samples in its own order: each topic keeps its order, and every message arrives on the recorded
    # schedule at twice the speed (which places the two topics' messages against each other within the tolerance)
    for topic in (t_ctx, t_roll):
        assert [m for t, m, _ in got if t == topic] == [m for t, m in sent if t == topic]
    first = min(g[2] for g in got)
    late = []
    for topic in (t_ctx, t_roll):
        due = [(ts - stamps[0]) * 1e-9 / 2 for t, _, ts in recorded if t == topic]
        arrived = [a - first for t, _, a in got if t == topic]
        late += [(topic, round(a, 3), round(d, 3)) for a, d in zip(arrived, due) if abs(a - d) > 0.25]
    assert not late, late
    played_span = max(g[2] for g in got) - first
    assert abs(played_span - span / 2) < 0.25, (played_span, span)


@pytest.mark.parametrize("storage", bags.STORAGES)
def test_play_delivers_every_message_to_a_subscriber_already_running(node, tmp_path, storage):
    """A subscriber process that runs before the player starts gets 8 of 8 contexts: by default the player waits
    until its publisher matched the subscribers in the graph. Without the wait (``--wait 0``, what play did before),
    6 runs delivered 8, 3, 8, 8, 8, 0 of the 8 from mcap and 8, 8, 0, 0, 2, 8 from sqlite3; with it 12 of 12 runs
    delivered 8."""
    for k in range(3):
        topic = f"{TOPIC_PREFIX}/play_{storage}_{k}"
        values = [[float(i), -1.0] for i in range(8)]
        bag = bags.write_bag(tmp_path / f"contexts_{storage}_{k}", [
            (topic, context_to_msg(v, ["a", "b"], time_to_msg(1000.0 + 0.02 * i)), 1_000_000_000_000 + 20_000_000 * i)
            for i, v in enumerate(values)], storage=storage)
        echo = start("context", "echo", "--topic", topic, "--count", "8", "--timeout", str(DEADLINE), "--json")
        wait_for(lambda: node.count_subscribers(topic) > 0 or echo.poll() is not None, spin=spinner(node),
                 what="the subscriber process")
        rc, out, err = run("bag", "play", bag)
        assert rc == 0, err
        assert "played 8 messages" in out
        rc, out, err = finish(echo)
        assert rc == 0, err
        got = [json.loads(line) for line in out.splitlines()]
        assert [g["values"] for g in got] == values and all(g["names"] == ["a", "b"] for g in got)


def test_play_clock_drives_a_node_that_uses_sim_time(tmp_path):
    """--clock publishes /clock from the bag's timestamps: a use_sim_time node's clock reads the bag's time."""
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from rosutil import Participant

    topic = f"{TOPIC_PREFIX}/clocked"
    t0 = 1_700_000_000_000_000_000
    contexts = [context_to_msg([float(i)]) for i in range(8)]
    bag = bags.write_bag(tmp_path / "clocked", [(topic, c, t0 + 100_000_000 * i) for i, c in enumerate(contexts)])
    p = Participant(f"sim_time_{os.getpid()}")
    try:
        p.node.set_parameters([Parameter("use_sim_time", value=True)])
        clocks, received = [], []  # received: (the context, the node's clock when it arrived)
        p.node.create_subscription(Clock, "/clock", lambda m: clocks.append(conv_time(m.clock)), 10)
        p.node.create_subscription(Context, topic, lambda m: received.append(
            (m, p.node.get_clock().now().nanoseconds)), 10)

        def all_played() -> bool:  # each of the 8 contexts, by its value
            return all(any(m == c for m, _ in received) for c in contexts)
        assert p.node.get_clock().now().nanoseconds == 0  # no /clock yet
        play = start("bag", "play", bag, "--clock", "50", "--rate", "2")
        p.wait(lambda: all_played() or play.poll() is not None, "the played messages")
        rc, out, err = finish(play)
        assert rc == 0, err
        p.wait(all_played, "the last played messages")
        assert [m for m, _ in received] == contexts  # once each, in order
        got = [t for _, t in received]
        assert clocks == sorted(clocks) and clocks[0] >= t0 and clocks[-1] == t0 + 700_000_000, clocks
        assert len(clocks) >= 15  # 50 Hz over the 0.35 s the bag lasts at rate 2, and one per message
        assert t0 <= got[0] and got[-1] <= t0 + 700_000_000  # the node's clock is the bag's
        assert p.node.get_clock().now().nanoseconds == t0 + 700_000_000
    finally:
        p.close()


def conv_time(t) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


@pytest.mark.parametrize("storage", bags.STORAGES)
def test_bag_written_by_drgmm_ros_is_a_rosbag2_bag(tmp_path, storage):
    from rosbags.rosbag2 import Reader
    from ruamel.yaml import YAML

    roll = make_rollout(4)
    msgs = [("/drgmm/context", context_to_msg([0.1, -0.2], ["p", "q"]), 1_000_000_000),
            ("/drgmm/rollout", roll, 1_250_000_000),
            ("/drgmm/context", context_to_msg([0.3, 0.4], ["p", "q"]), 1_500_000_000)]
    path = bags.write_bag(tmp_path / f"bag_{storage}", msgs, storage=storage)

    meta = YAML(typ="safe").load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == storage and meta["message_count"] == 3
    files = [path / f for f in meta["relative_file_paths"]]
    assert files and all(f.is_file() for f in files)
    share = Path(sys.prefix) / "share"
    for entry in meta["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        assert tm["serialization_format"] == "cdr"
        pkg, kind, name = tm["type"].split("/")
        generated = json.loads((share / pkg / kind / f"{name}.json").read_text())
        assert tm["type_description_hash"] in [h["hash_string"] for h in generated["type_hashes"]]

    store = bags.typestore(["drgmm_interfaces/msg/Context", "drgmm_interfaces/msg/Rollout"])
    with Reader(path) as reader:
        assert reader.message_count == 3
        assert {c.topic: c.msgtype for c in reader.connections} == {
            "/drgmm/context": "drgmm_interfaces/msg/Context", "/drgmm/rollout": "drgmm_interfaces/msg/Rollout"}
        assert all(c.msgdef.data for c in reader.connections)  # the definitions travel with the bag
        read = [(c.topic, t, store.deserialize_cdr(d, c.msgtype)) for c, t, d in reader.messages()]
    assert [(t, ts) for t, ts, _ in read] == [(t, ts) for t, _, ts in msgs]
    assert read[0][2].values.tolist() == [0.1, -0.2] and read[0][2].names == ["p", "q"]
    r = read[1][2]
    assert (r.id, r.component, r.model_version, list(r.context_names)) == ("r4", 1, 4, ["a", "b", "c"])
    assert r.latent.tolist() == [1.0, -4.0]
    assert r.trajectory.joint_names == ["j1", "j2"]
    assert [p.positions.tolist() for p in r.trajectory.points] == [list(p.positions) for p in roll.trajectory.points]
    assert (r.trajectory.points[-1].time_from_start.sec, r.trajectory.points[-1].time_from_start.nanosec) == (1, 5e8)
    # and back through rclpy: the same messages
    assert [(t, m) for t, m, _ in bags.read_bag(path)] == [(t, m) for t, m, _ in msgs]


def test_serialize_gives_the_bytes_dds_carries():
    p = JointTrajectoryPoint(positions=[1.0], time_from_start=duration_to_msg(0.5))
    data = bags.serialize(p)
    store = bags.typestore(["trajectory_msgs/msg/JointTrajectoryPoint"])
    back = store.deserialize_cdr(data, "trajectory_msgs/msg/JointTrajectoryPoint")  # strict about the length
    assert back.positions.tolist() == [1.0] and back.time_from_start.nanosec == 500_000_000
    assert bags.deserialize(data, "trajectory_msgs/msg/JointTrajectoryPoint") == p


# ----------------------------------------------------------------------------------------------- errors
def test_error_lines(tmp_path):
    (tmp_path / "not_a_bag").mkdir()
    bags.write_bag(tmp_path / "exists", [], types={"/a": "std_msgs/msg/String"})
    one = bags.write_bag(tmp_path / "one", [("/a", String(data="x"), 1)])
    topic = f"{TOPIC_PREFIX}/nobody_publishes_this"
    unknown = tmp_path / "unknown_type"
    cases = [
        (("bag", "play", tmp_path / "no_such_bag"), ("no bag at",)),
        (("bag", "play", tmp_path / "not_a_bag"), ("not a rosbag2 bag",)),
        (("bag", "info", tmp_path / "no_such_bag"), ("no bag at",)),
        (("bag", "play", tmp_path / "exists", "--topics", "/b"), ("/b", "not in bag")),
        (("bag", "play", tmp_path / "exists", "--rate", "0"), ("--rate",)),
        (("bag", "play", tmp_path / "exists", "--wait", "-1"), ("--wait must be >= 0",)),
        (("bag", "play", tmp_path / "exists", "--clock", "0"), ("--clock must be a positive rate",)),
        (("bag", "play", one, "--wait-for-subscribers", "--wait", "0.5"),
         ("no subscriber on /a within 0.5 s",)),
        (("bag", "record", topic, "-o", unknown, "--discovery-timeout", "1"),
         ("unknown type of topic", topic, "--type")),
        (("bag", "record", topic, "-o", tmp_path / "b2", "--type", "nope_msgs/msg/Nothing"),
         ("nope_msgs/msg/Nothing", "not installed")),
        (("bag", "record", topic, "-o", tmp_path / "exists", "--type", "std_msgs/msg/String"), ("exists already",)),
        (("context", "pub", "0.5", "abc", "--once"), ("'abc' is not a number",)),
        (("context", "pub", "0.5", "nan", "--once"), ("not finite",)),
        (("context", "pub", "1", "2", "--names", "a", "--once"), ("--names",)),
        (("context", "pub", "1", "--once", "--wait", "0.5", "--topic", topic + "_pub"), ("no subscriber on", topic)),
        (("context", "echo", "--topic", topic + "_echo", "--count", "1", "--timeout", "0.5"), ("received 0 of 1",)),
    ]
    with ThreadPoolExecutor(4) as pool:  # independent processes (distinct topics); the machine may have 2 cores
        results = list(pool.map(lambda case: run(*case[0]), cases))
    for (args, needles), result in zip(cases, results):
        assert_one_line_error(*result, *needles)
    assert not unknown.exists() and not (tmp_path / "b2").exists()


def test_model_commands_run_without_rclpy(tmp_path):
    """drgmm_ros.cli keeps the ROS-free commands working where rclpy cannot be imported."""
    from drgmm_core.experiments.datasets import make_shapes

    demos = tmp_path / "demos.npz"
    make_shapes(n_classes=2, demos_per_class=(6, 8), seed=0).save(demos)
    code = ("import sys; sys.modules['rclpy'] = None; from drgmm_ros.cli import main; "
            "sys.exit(main(sys.argv[1:]))")

    def no_ros(*args):
        p = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                           env=ros_env(), timeout=DEADLINE, cwd=REPO)
        return p.returncode, p.stdout, p.stderr

    rc, out, err = no_ros("fit", demos, "-o", tmp_path / "m.npz", "--json")
    assert rc == 0, err
    assert json.loads(out)["n_demos"] > 0
    rc, out, err = no_ros("inspect", tmp_path / "m.npz", "--json")
    assert rc == 0 and json.loads(out)
    assert_one_line_error(*no_ros("context", "pub", "1", "--once"), "rclpy")
