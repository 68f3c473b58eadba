"""The generated ROS 2 interface packages of the venv (built by tools/build_interfaces.sh):
``drgmm_interfaces`` (field layouts, CDR round trips of every message, the SubmitReward service
and the Act action, a Reward sent over DDS from one process to another, an Act goal through
rclpy.action) and the venv-only ``control_msgs`` (fields, constants and type hashes of the
Jazzy FollowJointTrajectory, JointTolerance and JointComponentTolerance).

Every ROS process here runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and the
loopback-only Fast DDS profile drgmm_ros/config/fastdds_localhost.xml; waits are bounded by
deadlines, never fixed sleeps.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
FASTDDS_PROFILE = REPO / "drgmm_ros" / "config" / "fastdds_localhost.xml"

# The run's DDS domain and the loopback environment come from tests/rosutil.py, shared with every other ROS test
# (a second choice of domain here would split the pytest process from the nodes the other modules start).
import rosutil
from rosutil import ros_env  # noqa: E402

ROS_ENV = {k: v for k, v in ros_env().items() if k in (
    "ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE",
    "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION")}

try:
    import drgmm_interfaces.msg as dmsg
except ImportError as exc:  # pragma: no cover - a message that says what to run
    raise ImportError(
        f"drgmm_interfaces is not installed in this venv ({exc}); run: tools/build_interfaces.sh {sys.prefix}"
    ) from exc

from builtin_interfaces.msg import Duration, Time  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

# rosidl_generator_py imports lark-parser 0.12 on the first type-support load, which uses sre_parse.
pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

DEADLINE_S = 60.0  # generous upper bound for a loaded 2-core CI machine; usually < 2 s


def test_profile_is_loopback_only():
    text = FASTDDS_PROFILE.read_text()
    assert "<address>127.0.0.1</address>" in text
    assert "<useBuiltinTransports>false</useBuiltinTransports>" in text
    assert "<type>SHM</type>" in text


def test_field_layout():
    assert dmsg.Rollout.get_fields_and_field_types() == {
        "header": "std_msgs/Header",
        "id": "string",
        "context": "sequence<double>",
        "context_names": "sequence<string>",
        "component": "int32",
        "weights": "sequence<double>",
        "latent": "sequence<double>",
        "trajectory": "trajectory_msgs/JointTrajectory",
        "model_version": "uint32",
        "motion_start": "uint32",
    }
    assert dmsg.Reward.get_fields_and_field_types() == {
        "header": "std_msgs/Header",
        "rollout_id": "string",
        "reward": "double",
        "terms": "sequence<drgmm_interfaces/RewardTerm>",
    }
    assert dmsg.RewardTerm.get_fields_and_field_types() == {
        "name": "string", "value": "double", "start": "double", "end": "double", "feature": "string"}
    assert dmsg.ModelUpdate.get_fields_and_field_types() == {
        "header": "std_msgs/Header",
        "version": "uint32",
        "path": "string",
        "n_rollouts": "uint32",
        "mean_reward": "double",
        "sha256": "string",
        "size": "uint64",
        "data": "sequence<uint8>",
    }


def make_rollout() -> dmsg.Rollout:
    traj = JointTrajectory(joint_names=["shoulder", "elbow", "wrist"])
    traj.header.frame_id = "base_link"
    traj.header.stamp = Time(sec=12, nanosec=34)
    traj.points = [
        JointTrajectoryPoint(
            positions=[0.1 * k, -0.2 * k, 0.3 * k],
            velocities=[1.0, 2.0, 3.0],
            time_from_start=Duration(sec=k, nanosec=500_000_000),
        )
        for k in range(4)
    ]
    return dmsg.Rollout(
        header=Header(stamp=Time(sec=1_700_000_000, nanosec=123_456_789)),
        id="rollout-0042",
        context=[0.25, -1.5, 3.0],
        context_names=["goal_x", "goal_y", "obstacle_r"],
        component=2,
        weights=[0.2, 0.3, 0.5],
        latent=[-0.75, 0.125],
        trajectory=traj,
        model_version=7,
    )


def test_rollout_cdr_round_trip():
    msg = make_rollout()
    raw = serialize_message(msg)
    assert isinstance(raw, bytes) and len(raw) > 0
    back = deserialize_message(raw, dmsg.Rollout)
    assert back == msg
    assert list(back.context) == [0.25, -1.5, 3.0]
    assert list(back.context_names) == ["goal_x", "goal_y", "obstacle_r"]
    assert back.component == 2 and back.model_version == 7
    assert back.trajectory.joint_names == ["shoulder", "elbow", "wrist"]
    assert len(back.trajectory.points) == 4
    assert list(back.trajectory.points[3].positions) == pytest.approx([0.3, -0.6, 0.9])
    assert back.trajectory.points[3].time_from_start == Duration(sec=3, nanosec=500_000_000)
    assert back.header.stamp == Time(sec=1_700_000_000, nanosec=123_456_789) and back.header.frame_id == ""


def test_reward_and_model_update_round_trip():
    reward = dmsg.Reward(header=Header(stamp=Time(sec=5, nanosec=6)), rollout_id="rollout-0042", reward=-3.25)
    assert deserialize_message(serialize_message(reward), dmsg.Reward) == reward
    data = bytes(range(256)) * 300  # a model file's size: tens of kB
    update = dmsg.ModelUpdate(header=Header(stamp=Time(sec=9, nanosec=10)), version=8, path="/tmp/model-8.npz",
                              n_rollouts=64, mean_reward=1.5, sha256="ab" * 32, size=len(data), data=data)
    back = deserialize_message(serialize_message(update), dmsg.ModelUpdate)
    assert back == update and bytes(back.data) == data and back.size == len(data)


def test_context_layout_and_round_trip():
    assert dmsg.Context.get_fields_and_field_types() == {
        "header": "std_msgs/Header",
        "names": "sequence<string>",
        "values": "sequence<double>",
    }
    msg = dmsg.Context(names=["goal_x", "goal_y"], values=[0.25, -1.5])
    msg.header.stamp = Time(sec=5, nanosec=6)
    msg.header.frame_id = "panda_link0"
    back = deserialize_message(serialize_message(msg), dmsg.Context)
    assert back == msg and list(back.values) == [0.25, -1.5] and back.header.frame_id == "panda_link0"
    assert dmsg.Context().names == [] and len(dmsg.Context().values) == 0  # empty names = the model's order


def test_context_conversion_round_trip_checks_and_order():
    """context_to_msg / context_from_msg over drgmm_core.robot.context.Context: values, names, the exact stamp and
    the frame survive; the checks refuse what a model cannot take; named values are put in the expected order."""
    from drgmm_core.errors import DrgmmInputError
    from drgmm_core.robot.context import Context
    from drgmm_ros.conversions import context as context_conv

    c = Context([0.25, -1.5, 3.0], ("x", "y", "r"), stamp=1_700_000_000.25, frame_id="panda_link0")
    msg = deserialize_message(serialize_message(context_conv.context_to_msg(c)), dmsg.Context)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (1_700_000_000, 250_000_000,
                                                                                    "panda_link0")
    back = context_conv.context_from_msg(msg)
    assert back.values.tolist() == [0.25, -1.5, 3.0] and back.names == ("x", "y", "r")
    assert (back.stamp, back.frame_id) == (1_700_000_000.25, "panda_link0")
    stamp = Time(sec=1_700_000_123, nanosec=456_789_001)  # an image's stamp, kept to the nanosecond
    exact = context_conv.context_to_msg(c, stamp=stamp, frame_id="table")
    assert exact.header.stamp == stamp and exact.header.frame_id == "table"
    bare = context_conv.context_to_msg([1.0, 2.0])
    assert (list(bare.names), bare.header.stamp.sec, bare.header.frame_id) == ([], 0, "")

    # expected names: the model's order; a permutation is reordered, unnamed values are taken as they are
    shuffled = context_conv.context_to_msg([3.0, 0.25, -1.5], ["r", "x", "y"])
    ordered = context_conv.context_from_msg(shuffled, ["x", "y", "r"])
    assert ordered.values.tolist() == [0.25, -1.5, 3.0] and ordered.names == ("x", "y", "r")
    unnamed = context_conv.context_from_msg(context_conv.context_to_msg([3.0, 0.25, -1.5]), ["x", "y", "r"])
    assert unnamed.values.tolist() == [3.0, 0.25, -1.5] and unnamed.names == ("x", "y", "r")
    bad = {"no values": ([], [], None), "NaN or infinite values (y)": ([1.0, np.nan], ["x", "y"], None),
           "1 names for 2 values": ([1.0, 2.0], ["x"], None), "names repeat": ([1.0, 2.0], ["x", "x"], None),
           "has 2 values, expected 3": ([1.0, 2.0], [], ["x", "y", "r"]),
           "differ from the expected": ([1.0, 2.0, 3.0], ["x", "y", "z"], ["x", "y", "r"])}
    for needle, (values, names, expected) in bad.items():
        with pytest.raises(DrgmmInputError, match=re.escape(needle)):
            context_conv.context_from_msg(context_conv.context_to_msg(values, names), expected)
    # only converted
    raw = context_conv.context_from_msg(context_conv.context_to_msg([np.inf], ["a", "b"]), ["x"], check=False)
    assert raw.values.tolist() == [np.inf] and raw.names == ("a", "b")
    assert not raw.values.flags.writeable  # a Context is a value: its array cannot be changed under a reader


def test_submit_reward_service_layout_and_round_trip():
    import drgmm_interfaces.srv as srv
    assert srv.SubmitReward.Request.get_fields_and_field_types() == {
        "rollout_id": "string", "reward": "double", "terms": "sequence<drgmm_interfaces/RewardTerm>"}
    assert srv.SubmitReward.Response.get_fields_and_field_types() == {"accepted": "boolean", "message": "string"}
    req = srv.SubmitReward.Request(rollout_id="r-7", reward=-0.5)
    assert deserialize_message(serialize_message(req), srv.SubmitReward.Request) == req
    res = srv.SubmitReward.Response(accepted=True, message="ok")
    assert deserialize_message(serialize_message(res), srv.SubmitReward.Response) == res


def test_act_action_layout_and_round_trip():
    from drgmm_interfaces.action import Act

    assert Act.Goal.get_fields_and_field_types() == {
        "context": "drgmm_interfaces/Context", "mode": "string", "execute": "boolean"}
    assert Act.Result.get_fields_and_field_types() == {
        "acted": "boolean", "reason": "string", "message": "string", "rollout_id": "string", "component": "int32",
        "trajectory": "trajectory_msgs/JointTrajectory", "controller_error_code": "int32",
        "controller_error_string": "string", "feedback_count": "uint32"}
    assert Act.Feedback.get_fields_and_field_types() == {"stage": "string", "progress": "double",
                                                         "sequence": "uint32"}
    goal = Act.Goal(context=dmsg.Context(names=["x"], values=[1.0]), mode="sample", execute=True)
    assert deserialize_message(serialize_message(goal), Act.Goal) == goal
    result = Act.Result(acted=True, rollout_id="r-1", component=3, trajectory=make_rollout().trajectory,
                        controller_error_code=-4, controller_error_string="path tolerance violated",
                        feedback_count=7)
    back = deserialize_message(serialize_message(result), Act.Result)
    assert back == result and len(back.trajectory.points) == 4 and back.feedback_count == 7
    fb = Act.Feedback(stage="executing", progress=0.5, sequence=3)
    assert deserialize_message(serialize_message(fb), Act.Feedback) == fb
    # the wrapped messages rclpy.action sends: a goal request carries a UUID beside the goal
    assert set(Act.Impl.SendGoalService.Request.get_fields_and_field_types()) == {"goal_id", "goal"}


def test_act_goal_feedback_and_result_through_rclpy_action():
    """An ActionServer and an ActionClient of Act in one process, over loopback DDS."""
    from rclpy.action import ActionClient, ActionServer
    from rosutil import Participant

    from drgmm_interfaces.action import Act

    seen = []

    def execute(handle):
        seen.append((list(handle.request.context.values), handle.request.mode, handle.request.execute))
        handle.publish_feedback(Act.Feedback(stage="planning", progress=0.0))
        handle.succeed()
        return Act.Result(acted=True, rollout_id="r-9", component=1, message="planned")

    p = Participant(f"test_act_{os.getpid()}")
    try:
        ActionServer(p.node, Act, "act", execute)
        client = ActionClient(p.node, Act, "act")
        p.wait(lambda: client.server_is_ready(), "the Act server")
        feedback = []
        sent = client.send_goal_async(Act.Goal(context=dmsg.Context(values=[0.5, 0.25]), mode="mean"),
                                      feedback_callback=lambda m: feedback.append(m.feedback))
        p.wait(sent.done, "the goal's acceptance")
        assert sent.result().accepted
        got = sent.result().get_result_async()
        p.wait(got.done, "the result")
        res = got.result().result
        assert (res.acted, res.rollout_id, res.component, res.message) == (True, "r-9", 1, "planned")
        assert seen == [([0.5, 0.25], "mean", False)]
        p.wait(lambda: bool(feedback), "the feedback")
        assert (feedback[0].stage, feedback[0].progress) == ("planning", 0.0)
    finally:
        p.close()


def test_an_action_call_takes_every_feedback_the_result_counts():
    """drgmm_ros.action_call: the goal goes with the caller's own id; after the result the call waits for the
    feedback the result counts (published just before it), in the participant's executor."""
    from rclpy.action import ActionServer
    from rosutil import Participant

    from drgmm_interfaces.action import Act
    from drgmm_ros.action_call import ActionCall

    ids = []

    def execute(handle):
        ids.append(bytes(handle.goal_id.uuid))
        for k in range(1, 6):
            handle.publish_feedback(Act.Feedback(stage="executing", progress=k / 5, sequence=k))
        handle.succeed()
        return Act.Result(acted=True, rollout_id="r-5", feedback_count=5)

    p = Participant(f"test_act_call_{os.getpid()}")
    try:
        p.owned.append(ActionServer(p.node, Act, "act_call", execute))
        call = ActionCall(p.node, Act, "act_call")
        p.owned.append(call)
        out = p.run(call.call(Act.Goal(context=dmsg.Context(values=[0.5])), server_timeout=DEADLINE_S,
                              accept_timeout=DEADLINE_S, result_timeout=DEADLINE_S,
                              feedback_count=lambda r: r.feedback_count, feedback_timeout=DEADLINE_S))
        assert (out.outcome, out.status_name, out.accepted, out.result.rollout_id) == (
            "succeeded", "succeeded", True, "r-5")
        assert ids == [bytes(out.goal_id.uuid)]  # the caller's own id
        assert sorted(f.sequence for f in out.feedback) == [1, 2, 3, 4, 5]
    finally:
        p.close()


def test_field_types_are_checked_on_request():
    # Jazzy checks field types only with check_fields=True or ROS_PYTHON_CHECK_FIELDS=1.
    with pytest.raises(AssertionError):
        dmsg.Rollout(component="two", check_fields=True)
    with pytest.raises(AssertionError):
        dmsg.Rollout(model_version=-1, check_fields=True)
    with pytest.raises(AssertionError):
        dmsg.Reward(reward="high", check_fields=True)


N_REWARDS = 5

# Both sides: reliable, keep-all-5 QoS; each waits for the other with a deadline.
_COMMON = textwrap.dedent(
    """
    import json, sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    from builtin_interfaces.msg import Time
    from drgmm_interfaces.msg import Reward
    N, DEADLINE, TOPIC = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
    QOS = QoSProfile(depth=N, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
    end = time.monotonic() + DEADLINE
    rclpy.init()
    node = rclpy.create_node(sys.argv[4])
    """
)

SUBSCRIBER = _COMMON + textwrap.dedent(
    """
    got = []
    node.create_subscription(Reward, TOPIC, got.append, QOS)
    while len(got) < N and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    for m in got:
        print(json.dumps({"rollout_id": m.rollout_id, "reward": m.reward,
                          "sec": m.header.stamp.sec, "nanosec": m.header.stamp.nanosec}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    sys.exit(0 if len(got) >= N else 3)
    """
)

PUBLISHER = _COMMON + textwrap.dedent(
    """
    pub = node.create_publisher(Reward, TOPIC, QOS)
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    if pub.get_subscription_count() == 0:
        print("no subscriber matched before the deadline", file=sys.stderr)
        sys.exit(4)
    for i in range(N):
        msg = Reward(rollout_id=f"r{i}", reward=0.5 * i - 1.0)
        msg.header.stamp = Time(sec=100 + i, nanosec=i)
        pub.publish(msg)
    # Reliable delivery: block until the subscriber acknowledged every sample (bounded).
    from rclpy.duration import Duration
    acked = pub.wait_for_all_acked(Duration(seconds=max(0.0, end - time.monotonic())))
    node.destroy_node()
    rclpy.shutdown()
    sys.exit(0 if acked else 5)
    """
)


def _spawn(code: str, topic: str, name: str) -> subprocess.Popen:
    env = dict(os.environ, **ROS_ENV)
    return rosutil.popen(
        [sys.executable, "-c", code, str(N_REWARDS), str(DEADLINE_S), topic, name],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )


def test_reward_pub_sub_between_two_processes():
    topic = f"/drgmm_test/reward_{os.getpid()}"
    sub = _spawn(SUBSCRIBER, topic, "test_reward_sub")
    pub = _spawn(PUBLISHER, topic, "test_reward_pub")
    try:
        pub_out, pub_err = pub.communicate(timeout=DEADLINE_S + 30)
        sub_out, sub_err = sub.communicate(timeout=DEADLINE_S + 30)
    finally:
        for p in (pub, sub):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert pub.returncode == 0, f"publisher exit {pub.returncode}\n{pub_out}\n{pub_err}"
    assert sub.returncode == 0, f"subscriber exit {sub.returncode}\n{sub_out}\n{sub_err}"
    got = [json.loads(line) for line in sub_out.splitlines() if line.startswith("{")]
    assert got == [
        {"rollout_id": f"r{i}", "reward": 0.5 * i - 1.0, "sec": 100 + i, "nanosec": i} for i in range(N_REWARDS)
    ]


# ----------------------------------------------------------------------------------------------- conversions
def test_times_carry_a_fraction_that_rounds_to_a_whole_second():
    from drgmm_ros.conversions import time as time_conv

    for to_msg, from_msg in ((time_conv.duration_to_msg, time_conv.duration_from_msg),
                             (time_conv.time_to_msg, time_conv.time_from_msg)):
        m = to_msg(0.9999999999999999)
        assert (m.sec, m.nanosec) == (1, 0)  # was (0, 0): the second was dropped
        m = to_msg(2.0 - 1e-10)
        assert (m.sec, m.nanosec) == (2, 0)
        m = to_msg(3.25)
        assert (m.sec, m.nanosec) == (3, 250_000_000) and from_msg(m) == 3.25
        assert 0 <= to_msg(-0.5).nanosec < 1_000_000_000 and from_msg(to_msg(-0.5)) == -0.5
        m = to_msg(1_700_000_000.25)  # a stamp since the epoch: the fraction exactly (was 249999872 ns)
        assert (m.sec, m.nanosec) == (1_700_000_000, 250_000_000)


def test_trajectory_times_of_95_points_over_12_s_are_strictly_increasing():
    from drgmm_core.robot.trajectory import Trajectory
    from drgmm_ros.conversions import trajectory as trajectory_conv

    traj = Trajectory.uniform(["j1", "j2"], np.zeros((95, 2)), 12.0)
    msg = trajectory_conv.trajectory_to_msg(traj)
    t = [p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec for p in msg.points]
    assert all(b > a for a, b in zip(t, t[1:]))  # controllers reject a trajectory whose times go back
    back = trajectory_conv.trajectory_from_msg(msg)
    np.testing.assert_allclose(back.times, traj.times, rtol=0, atol=1e-9)


def test_core_dataclasses_round_trip():
    from drgmm_core.errors import DrgmmInputError
    from drgmm_core.model.credit import RewardTerm
    from drgmm_core.robot.learner import Reward, Rollout, UpdateResult
    from drgmm_core.robot.trajectory import Trajectory
    from drgmm_ros.conversions import learning as learning_conv

    traj = Trajectory.uniform(["a", "b"], np.arange(8.0).reshape(4, 2), 1.5)
    r = Rollout("id-1", np.array([0.1, 0.2]), np.array([1.0, -1.0, 0.5]), 2, 7, ("x", "y"), np.array([0.3, 0.7]),
                traj)
    back = learning_conv.rollout_from_msg(deserialize_message(serialize_message(learning_conv.rollout_to_msg(r)),
                                                              dmsg.Rollout))
    assert (back.id, back.component, back.model_version, back.context_names) == ("id-1", 2, 7, ("x", "y"))
    for f in ("context", "latent", "responsibilities"):
        np.testing.assert_array_equal(getattr(back, f), getattr(r, f))
    assert back.trajectory.joint_names == ("a", "b")
    np.testing.assert_array_equal(back.trajectory.positions, traj.positions)
    assert learning_conv.reward_from_msg(learning_conv.reward_to_msg(Reward("id-1", -0.25))) == Reward("id-1", -0.25)
    u = learning_conv.model_update_from_msg(learning_conv.model_update_to_msg(
        UpdateResult(3, Path("/m/v3.npz"), 10, -1.5)))
    assert (u.version, u.path, u.n_rollouts, u.mean_reward, u.model) == (3, Path("/m/v3.npz"), 10, -1.5, None)
    empty = dmsg.Rollout(id="no-traj", context=[1.0], latent=[2.0])
    assert (learning_conv.rollout_from_msg(empty).trajectory is None
            and len(learning_conv.rollout_from_msg(empty).motion_times) == 0)
    # the motion is the trajectory's tail: its times travel as the index of its first point
    with_motion = Rollout("id-2", r.context, r.latent, 0, 1, trajectory=traj, motion_times=traj.times[1:])
    msg = learning_conv.rollout_to_msg(with_motion)
    assert msg.motion_start == 1
    np.testing.assert_array_equal(learning_conv.rollout_from_msg(msg).motion_times, traj.times[1:])
    msg.motion_start = 4
    with pytest.raises(DrgmmInputError, match="motion start"):
        learning_conv.rollout_from_msg(msg)
    with pytest.raises(DrgmmInputError, match="motion times"):
        learning_conv.rollout_to_msg(Rollout("id-3", r.context, r.latent, trajectory=traj, motion_times=np.arange(5.0)))
    # a reward's terms, infinite ends included; bad terms are refused with the reward's id
    terms = (RewardTerm("mouth", -0.2, 9.5, 9.5, "position"), RewardTerm("smooth", -0.05))
    wire = deserialize_message(serialize_message(learning_conv.reward_to_msg(Reward("id-1", -0.25, terms))),
                               dmsg.Reward)
    assert learning_conv.reward_from_msg(wire) == Reward("id-1", -0.25, terms)
    wire.terms[0].feature = "speed"
    with pytest.raises(DrgmmInputError, match="id-1"):
        learning_conv.reward_from_msg(wire)


def test_rollouts_rewards_and_model_updates_carry_their_stamp_in_a_header():
    """The stamp of a Rollout, a Reward and an UpdateResult (s) is its message's header stamp, both ways (frame_id
    empty); a stamp given to the conversion wins; 0 = not stamped. A model update carries the file's bytes, sha256
    and size, and an announcement that cannot be used is refused on conversion."""
    from drgmm_core.errors import DrgmmInputError
    from drgmm_core.model.credit import RewardTerm
    from drgmm_core.robot.learner import Reward, Rollout, UpdateResult, sha256_hex
    from drgmm_ros.conversions import learning as learning_conv

    when, other = 1_700_000_000.25, Time(sec=1_700_000_001, nanosec=500)
    r = Rollout("id-1", np.array([0.1, 0.2]), np.array([1.0, -1.0]), 1, 2, stamp=when)
    msg = deserialize_message(serialize_message(learning_conv.rollout_to_msg(r)), dmsg.Rollout)
    assert (msg.header.stamp, msg.header.frame_id) == (Time(sec=1_700_000_000, nanosec=250_000_000), "")
    assert learning_conv.rollout_from_msg(msg).stamp == when
    assert learning_conv.rollout_to_msg(r, stamp=other).header.stamp == other
    assert learning_conv.rollout_to_msg(Rollout("id-2", r.context, r.latent)).header.stamp == Time()
    unstamped = learning_conv.rollout_to_msg(Rollout("id-2", r.context, r.latent))
    assert learning_conv.rollout_from_msg(unstamped).stamp == 0.0

    reward = Reward("id-1", -0.25, (RewardTerm("mouth", -0.25),), when)
    wire = deserialize_message(serialize_message(learning_conv.reward_to_msg(reward)), dmsg.Reward)
    assert (wire.header.stamp.sec, wire.header.stamp.nanosec, wire.header.frame_id) == (1_700_000_000,
                                                                                       250_000_000, "")
    assert learning_conv.reward_from_msg(wire) == reward
    assert learning_conv.reward_to_msg(reward, stamp=other).header.stamp == other
    import drgmm_interfaces.srv as srv  # a SubmitReward request has no header: not stamped
    assert learning_conv.reward_from_msg(srv.SubmitReward.Request(rollout_id="id-1", reward=-0.5)).stamp == 0.0

    data = bytes(range(256)) * 40
    update = UpdateResult(4, Path("/srv/learn/model_v4.npz"), 10, -1.5, None, sha256_hex(data), len(data), data,
                          when)
    wire = deserialize_message(serialize_message(learning_conv.model_update_to_msg(update)), dmsg.ModelUpdate)
    assert (wire.header.stamp.sec, wire.header.stamp.nanosec, wire.header.frame_id) == (1_700_000_000,
                                                                                       250_000_000, "")
    back = learning_conv.model_update_from_msg(wire)
    assert (back.version, back.path, back.n_rollouts, back.mean_reward, back.sha256, back.size, back.data,
            back.stamp) == (4, update.path, 10, -1.5, update.sha256, len(data), data, when)
    assert learning_conv.model_update_to_msg(update, stamp=other).header.stamp == other
    bytes_only = learning_conv.model_update_from_msg(learning_conv.model_update_to_msg(
        UpdateResult(4, None, 0, 0.0, None, update.sha256, len(data), data)))
    assert bytes_only.path is None and bytes_only.data == data
    bad = {"neither a path nor the model's bytes": dmsg.ModelUpdate(version=4),
           "without a sha256": dmsg.ModelUpdate(version=4, size=3, data=b"abc"),
           "3 bytes received, the announcement says 4": dmsg.ModelUpdate(version=4, sha256=sha256_hex(b"abc"),
                                                                          size=4, data=b"abc"),
           "not 64 lowercase hex digits": dmsg.ModelUpdate(version=4, path="/m.npz", sha256="xyz")}
    for needle, m in bad.items():
        with pytest.raises(DrgmmInputError, match=needle):
            learning_conv.model_update_from_msg(m)


def test_act_codes_are_constants_of_the_interface():
    """Act's reasons, modes and stages are the interface's constants, exactly the core's (none missing, none
    extra), each named after its value."""
    from drgmm_core.robot.acting import GOAL_MODES, STAGES
    from drgmm_core.robot.policy import REASONS
    from drgmm_interfaces.action import Act

    for cls, prefix, core in ((Act.Result, "REASON_", set(REASONS)), (Act.Goal, "MODE_", set(GOAL_MODES)),
                              (Act.Feedback, "STAGE_", set(STAGES))):
        consts = {k: v for k, v in _constants(cls).items() if k.startswith(prefix)}
        assert set(consts.values()) == core and len(consts) == len(core), (prefix, consts, core)
        for k, v in consts.items():
            assert k == prefix + (v.upper() or "DEFAULT"), (k, v)
        assert set(_constants(cls)) == set(consts)  # no constant of another kind
    assert Act.Goal.MODE_DEFAULT == "" and Act.Feedback.STAGE_EXECUTING == "executing"


# ----------------------------------------------------------------------------------------------- control_msgs
# The venv's control_msgs (tools/venv_interfaces/control_msgs) must be the wire type of ros-jazzy-control-msgs, so
# that a real joint_trajectory_controller accepts our goals. These are the RIHS01 type hashes of the real
# definitions: control_msgs tag 5.8.0 (commit f901df2662f22a39a06aa04a85a34602c47e3cc0, the tip of the jazzy branch;
# the three files are unchanged from 5.0.0 to 6.x), built with the Jazzy rosidl wheels of requirements-ros-build.txt.
JAZZY_CONTROL_MSGS_HASHES = {
    "msg/JointTolerance": "RIHS01_c254f9cece0f3b733017b6990fd46d1326e25242d6b8844398c97d9a88e7d648",
    "msg/JointComponentTolerance": "RIHS01_739ea7566931944d33830fa10f1bf5e7a7fbdc3172bce7a7eaac642bd6e3ffa4",
    "action/FollowJointTrajectory": "RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6",
    "action/FollowJointTrajectory_Goal": "RIHS01_8a9060704b269608f5a340934cc26e66869dd14bdac29e2e7fd9ec8b9882d205",
    "action/FollowJointTrajectory_Result": "RIHS01_8002e99ed2c14c6faa522f2a93c26d744c5982f254f9e98ff9c6f19789bdb220",
    "action/FollowJointTrajectory_Feedback": "RIHS01_3fd0aaecf71725121ae1ff7f01098a5e0da581e672be18a6b2c286cb43d96b49",
    "action/FollowJointTrajectory_FeedbackMessage":
        "RIHS01_80398fcb9674a79081a9906e2ccf0c804dd7cb15e22e362e606ee87186beab71",
    "action/FollowJointTrajectory_SendGoal": "RIHS01_b13789dddc325a7a962825c45e28c77d37237ec129dd0c34dc5994562938c57f",
    "action/FollowJointTrajectory_SendGoal_Request":
        "RIHS01_179c93691f1f6d1d115881ff88c3917b7cc6eac2ba4bf56766cc7c4389e19ef1",
    "action/FollowJointTrajectory_SendGoal_Response":
        "RIHS01_e6a48ba740ae254500129a877f0b071be8663a115da1a539b74599cc97921fbf",
    "action/FollowJointTrajectory_SendGoal_Event":
        "RIHS01_906dd566308db02673c73c654f69bdd84738589629c1bc2841ddb49059ed1c6f",
    "action/FollowJointTrajectory_GetResult": "RIHS01_e3ceb38e3e1867c8dc0f46014df26e90eb93422f27e9e97f936e07f94be4bc8b",
    "action/FollowJointTrajectory_GetResult_Request":
        "RIHS01_ecf7ea8463d3beec7084bca75216d0b01b87b6e1e4e09679bb26093041efcbe9",
    "action/FollowJointTrajectory_GetResult_Response":
        "RIHS01_08eefbaa146ce02ba45898d5e99160afd6c4c54a30d159aee0f2ca6035b1580f",
    "action/FollowJointTrajectory_GetResult_Event":
        "RIHS01_43161a489e52daaa5bbc2fa74f73f1804d099574fcf8f819170807d75472662a",
}


def _constants(msg_class) -> dict:
    """The constants of a generated message class (its metaclass holds them)."""
    return dict(type(msg_class).__prepare__("_", ()))


def test_control_msgs_type_hashes_are_those_of_jazzy():
    share = Path(sys.prefix) / "share" / "control_msgs"
    hashes = {}
    for name in ("msg/JointTolerance", "msg/JointComponentTolerance", "action/FollowJointTrajectory"):
        desc = json.loads((share / f"{name}.json").read_text())
        hashes.update({h["type_name"].removeprefix("control_msgs/"): h["hash_string"]
                       for h in desc["type_hashes"] if h["type_name"].startswith("control_msgs/")})
    assert hashes == JAZZY_CONTROL_MSGS_HASHES


def test_control_msgs_fields_and_constants():
    from control_msgs.action import FollowJointTrajectory as FJT
    from control_msgs.msg import JointComponentTolerance, JointTolerance

    assert JointTolerance.get_fields_and_field_types() == {
        "name": "string", "position": "double", "velocity": "double", "acceleration": "double"}
    assert _constants(JointTolerance) == {}
    assert JointComponentTolerance.get_fields_and_field_types() == {
        "joint_name": "string", "component": "uint16", "position": "double", "velocity": "double",
        "acceleration": "double"}
    assert _constants(JointComponentTolerance) == {
        "X_AXIS": 1, "Y_AXIS": 2, "Z_AXIS": 3, "TRANSLATION": 4, "ROTATION": 5}
    assert FJT.Goal.get_fields_and_field_types() == {
        "trajectory": "trajectory_msgs/JointTrajectory",
        "multi_dof_trajectory": "trajectory_msgs/MultiDOFJointTrajectory",
        "path_tolerance": "sequence<control_msgs/JointTolerance>",
        "component_path_tolerance": "sequence<control_msgs/JointComponentTolerance>",
        "goal_tolerance": "sequence<control_msgs/JointTolerance>",
        "component_goal_tolerance": "sequence<control_msgs/JointComponentTolerance>",
        "goal_time_tolerance": "builtin_interfaces/Duration"}
    assert FJT.Result.get_fields_and_field_types() == {"error_code": "int32", "error_string": "string"}
    assert _constants(FJT.Result) == {
        "SUCCESSFUL": 0, "INVALID_GOAL": -1, "INVALID_JOINTS": -2, "OLD_HEADER_TIMESTAMP": -3,
        "PATH_TOLERANCE_VIOLATED": -4, "GOAL_TOLERANCE_VIOLATED": -5}
    assert FJT.Result.PATH_TOLERANCE_VIOLATED == -4
    pt = "trajectory_msgs/JointTrajectoryPoint"
    mpt = "trajectory_msgs/MultiDOFJointTrajectoryPoint"
    assert FJT.Feedback.get_fields_and_field_types() == {
        "header": "std_msgs/Header", "joint_names": "sequence<string>", "desired": pt, "actual": pt, "error": pt,
        "multi_dof_joint_names": "sequence<string>", "multi_dof_desired": mpt, "multi_dof_actual": mpt,
        "multi_dof_error": mpt}


def test_control_msgs_round_trip():
    from control_msgs.action import FollowJointTrajectory as FJT
    from control_msgs.msg import JointComponentTolerance, JointTolerance

    goal = FJT.Goal(trajectory=make_rollout().trajectory,
                    path_tolerance=[JointTolerance(name="elbow", position=0.05, velocity=-1.0)],
                    component_goal_tolerance=[JointComponentTolerance(
                        joint_name="base", component=JointComponentTolerance.TRANSLATION, position=0.01)],
                    goal_time_tolerance=Duration(sec=0, nanosec=500_000_000))
    back = deserialize_message(serialize_message(goal), FJT.Goal)
    assert back == goal and back.path_tolerance[0].velocity == -1.0 and len(back.trajectory.points) == 4
    res = FJT.Result(error_code=FJT.Result.INVALID_JOINTS, error_string="joints do not match")
    assert deserialize_message(serialize_message(res), FJT.Result) == res
    fb = FJT.Feedback(joint_names=["elbow"])
    fb.actual.positions = [0.5]
    assert deserialize_message(serialize_message(fb), FJT.Feedback) == fb


def test_follow_joint_trajectory_server_announces_the_jazzy_type_hash():
    """What a real controller's client sees in the graph: the feedback topic of our action server carries the
    Jazzy type hash (the hash DDS discovery compares)."""
    from control_msgs.action import FollowJointTrajectory as FJT
    from rclpy.action import ActionServer
    from rosutil import Participant

    name = f"drgmm_test_ctl_{os.getpid()}/follow_joint_trajectory"
    p = Participant(f"test_fjt_{os.getpid()}")
    try:
        ActionServer(p.node, FJT, name, lambda handle: FJT.Result())
        topic = f"/{name}/_action/feedback"
        p.wait(lambda: bool(p.node.get_publishers_info_by_topic(topic)), "the feedback publisher in the graph")
        (info,) = p.node.get_publishers_info_by_topic(topic)
        assert info.topic_type == "control_msgs/action/FollowJointTrajectory_FeedbackMessage"
        assert str(info.topic_type_hash) == JAZZY_CONTROL_MSGS_HASHES["action/FollowJointTrajectory_FeedbackMessage"]
    finally:
        p.close()
