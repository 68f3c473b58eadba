"""``drgmm demos from-bag``: a bag recorded while teaching (sensor_msgs/JointState + drgmm_interfaces/Context, written
here with ``rosbags`` itself, mcap and sqlite3) becomes a demo set: one demonstration per motion between rests, each
with the latest context before it starts, its poses the forward kinematics of the published joint states; bad
inputs give one-line errors. The joint paths are the feeding experiment's (its pose paths through the Panda IK)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from rosutil import DEADLINE, drgmm_cmd, ros_env  # noqa: I001  (before rclpy: loopback environment)
from test_ros_tools import assert_one_line_error  # noqa: E402  (the CLI's one-line error, checked once)

from drgmm_core.experiments.feeding import demonstration as feeding_demonstration
from drgmm_core.model.demos import DemoSet
from drgmm_core.robot.kinematics import PANDA_ARM_JOINTS, PANDA_HOME, PoseReference, build_robot, split_pose_vectors
from drgmm_core.robot.teaching import POSE_DOF_NAMES, pose_vectors
from drgmm_core.tasks.feeding import (CONTEXT_NAMES, DEMO_DURATION, SPOON_FRAME, SPOON_TOOL_OFFSET, feeding_robot,
                                      random_scene)
from drgmm_ros import bags

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

JS_TYPE, CTX_TYPE = "sensor_msgs/msg/JointState", "drgmm_interfaces/msg/Context"
RATE = 100.0  # Hz of the joint states
T0 = 1_700_000_000.0  # s, the bag's first time
#: extra joints the arm's driver publishes (ignored: not the robot's controlled joints)
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


def run(*args) -> tuple[int, str, str]:
    p = subprocess.run(drgmm_cmd(*args), env=ros_env(), capture_output=True, text=True, stdin=subprocess.DEVNULL,
                       timeout=3 * DEADLINE)
    return p.returncode, p.stdout, p.stderr


# ----------------------------------------------------------------------------------------------- the taught stream
@pytest.fixture(scope="module")
def robot():
    """The robot of robot.yaml (the command's default): the Panda with the spoon."""
    return build_robot(tool_offset=SPOON_TOOL_OFFSET, tool_frame=SPOON_FRAME)


@pytest.fixture(scope="module")
def taught():
    return teaching_session(returns=False)


@pytest.fixture(scope="module")
def taught_with_returns():
    return teaching_session(returns=True)


def teaching_session(returns: bool) -> dict:
    """A teaching session: three feeding demonstrations (the IK joint paths of generated pose paths, published at
    100 Hz over DEMO_DURATION), each after 1.5 s at rest at home, followed by 1.5 s at rest at the mouth, then the
    recording paused (3 s without joint states) while the teacher brings the arm back home and the next scene is
    laid out (``returns``: the arm brought back in 4 s while recording, then 1.5 s at rest). Contexts come at 2 Hz:
    the scene's, from the rest before each demonstration on; in the middle of each motion one context of another
    scene (a perception glitch) that must not be the motion's.

    Returns a dict: ``js`` [(t, positions (7,))], ``ctx`` [(t, values (7,))], ``motions`` [(t_start, t_end, Q)]
    with Q the published joint path of the motion, ``contexts`` the expected context of each motion."""
    rng = np.random.default_rng(7)
    frobot = feeding_robot()
    js, ctx, motions, expected = [], [], [], []
    t = T0
    for k, food in enumerate((1, 2, 1)):
        scene = random_scene(rng)
        _, ik = feeding_demonstration(scene, food, rng, 200, frobot, return_ik=True)
        z = np.linspace(0.0, 1.0, len(ik.q))
        n = int(DEMO_DURATION * RATE)
        zz = np.linspace(0.0, 1.0, n)
        Q = np.stack([np.interp(zz, z, ik.q[:, j]) for j in range(7)], axis=1)
        c = scene.context(food)
        rest0 = [(t + i / RATE, Q[0]) for i in range(int(1.5 * RATE))]
        ctx += [(t + 0.25 + 0.5 * i, c) for i in range(3)]  # the rest before the motion
        t_move = t + 1.5
        move = [(t_move + i / RATE, Q[i]) for i in range(n)]
        glitch = random_scene(rng).context(food)
        ctx += [(t_move + 0.3 * DEMO_DURATION, glitch)]
        t_end = t_move + (n - 1) / RATE
        rest1 = [(t_end + (i + 1) / RATE, Q[-1]) for i in range(int(1.5 * RATE))]
        js += rest0 + move + rest1
        motions.append((t_move, t_end, Q))
        expected.append(c)
        if returns:
            back = Q[::-1][np.linspace(0, n - 1, int(4.0 * RATE)).astype(int)]
            t_back = rest1[-1][0] + 1.0 / RATE
            js += [(t_back + i / RATE, q) for i, q in enumerate(back)]
            t_home = js[-1][0] + 1.0 / RATE
            js += [(t_home + i / RATE, Q[0]) for i in range(int(1.5 * RATE))]
            t = js[-1][0] + 1.0 / RATE
        else:
            t = rest1[-1][0] + 3.0  # the recording paused
    return {"js": js, "ctx": ctx, "motions": motions, "contexts": expected}


def write_taught_bag(path: Path, taught: dict, storage: str, js_topic: str = "/joint_states",
                     ctx_topic: str | None = "/drgmm/context", corrupt: dict | None = None,
                     fingers: np.ndarray | None = None) -> Path:
    """The session as a rosbag2 bag written with rosbags' own Writer and CDR serializer (no rclpy); the joint states
    stamped with their time and also naming the fingers (at ``fingers[i]`` each, one per joint state, else 0.04:
    the hand open and still); ``corrupt``: {index: positions} of joint states to replace (e.g. NaN)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = bags.typestore([JS_TYPE, CTX_TYPE])
    Time, Header = store.types["builtin_interfaces/msg/Time"], store.types["std_msgs/msg/Header"]
    JointState, Context = store.types[JS_TYPE], store.types[CTX_TYPE]

    def header(t: float) -> object:
        sec = int(np.floor(t))
        return Header(stamp=Time(sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000), frame_id="")

    events = [(t, 0, i, q) for i, (t, q) in enumerate(taught["js"])]
    if ctx_topic is not None:
        events += [(t, 1, i, c) for i, (t, c) in enumerate(taught["ctx"])]
    events.sort(key=lambda e: (e[0], e[1]))
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=bags.BAG_VERSION, storage_plugin=plugin) as w:
        cj = w.add_connection(js_topic, JS_TYPE, typestore=store)
        cc = w.add_connection(ctx_topic, CTX_TYPE, typestore=store) if ctx_topic is not None else None
        for t, kind, i, v in events:
            if kind == 0:
                q = np.asarray(corrupt.get(i, v) if corrupt else v, float)
                f = 0.04 if fingers is None else float(fingers[i])
                msg = JointState(header=header(t), name=[*PANDA_ARM_JOINTS, *FINGERS],
                                 position=np.r_[q, f, f], velocity=np.array([], float),
                                 effort=np.array([], float))
                w.write(cj, int(round(t * 1e9)) + 1_000_000, store.serialize_cdr(msg, JS_TYPE))  # received 1 ms later
            else:
                msg = Context(header=header(t), names=list(CONTEXT_NAMES), values=np.asarray(v, float))
                w.write(cc, int(round(t * 1e9)), store.serialize_cdr(msg, CTX_TYPE))
    return path


def fk_frames(robot, Q: np.ndarray) -> np.ndarray:
    return np.stack([robot.fk_matrix(q) for q in Q])


def motion_offset(rep: dict, t_move: float) -> int:
    """Index in the motion's published samples of a demonstration's first sample (its ``start`` in the JSON: s
    from the first joint state, which is at T0)."""
    return int(round((T0 + rep["start"] - t_move) * RATE))


# ----------------------------------------------------------------------------------------------- conversion
@pytest.mark.parametrize("storage", bags.STORAGES)
def test_from_bag_one_demo_per_motion(tmp_path, taught, robot, storage):
    bag = write_taught_bag(tmp_path / f"teach_{storage}", taught, storage)
    out = tmp_path / "demos.npz"
    rc, stdout, err = run("demos", "from-bag", bag, "-o", out, "--json")
    assert rc == 0, err
    res = json.loads(stdout)
    ds = DemoSet.load(out)
    assert res["n_demos"] == ds.n_demos == len(taught["motions"]) == 3
    assert ds.dof_names == list(POSE_DOF_NAMES) and ds.context_names == list(CONTEXT_NAMES)
    np.testing.assert_array_equal(ds.labels, [-1, -1, -1])
    ref = PoseReference().matrix(robot)  # the policy's default reference, home: recorded in the set
    np.testing.assert_allclose(ds.orientation_reference, ref, atol=1e-12)
    for j, ((t_move, t_end, Q), c, traj, rep) in enumerate(zip(taught["motions"], taught["contexts"],
                                                                 ds.trajectories, res["demos"])):
        # the context published before the motion, not the glitch during it
        np.testing.assert_array_equal(ds.contexts[j], c)
        assert rep["context"] == list(c)
        # the poses are the FK of the published joint states, sample for sample (n_steps 0), within 1 mm / 1 mrad
        frames = fk_frames(robot, Q)
        o = motion_offset(rep, t_move)
        assert 0 <= o and o + len(traj) <= len(Q)
        P, R = split_pose_vectors(traj, ref)
        np.testing.assert_allclose(P, frames[o:o + len(traj), :3, 3], atol=1e-3)
        dR = np.einsum("tji,tjk->tik", R, frames[o:o + len(traj), :3, :3])
        angle = np.arccos(np.clip((np.trace(dR, axis1=1, axis2=2) - 1) / 2, -1, 1))
        assert angle.max() < 1e-3
        np.testing.assert_allclose(traj, pose_vectors(robot, Q[o:o + len(traj)], ref), atol=1e-9)
        # the still ends trimmed: the demonstration covers the motion (within the speed window), not the rests
        assert rep["samples"] == len(traj) and len(traj) < len(Q) + 10
        assert abs(rep["duration"] - (len(traj) - 1) / RATE) < 1e-6
        assert 0.6 * (t_end - t_move) < rep["duration"] <= (t_end - t_move) + 0.1
    assert res["skipped"] == [] and res["bad_messages"] == {"joint state": 0, "context": 0}


def test_from_bag_resamples_appends_and_labels(tmp_path, taught, robot):
    bag = write_taught_bag(tmp_path / "teach", taught, "mcap")
    out = tmp_path / "demos.npz"
    rc, stdout, err = run("demos", "from-bag", bag, "-o", out, "--n-steps", "50", "--label", "2")
    assert rc == 0, err
    lines = stdout.strip().splitlines()
    assert len(lines) == 4 and lines[0].startswith("demo 0: 50 samples, ") and "context [" in lines[0]
    assert lines[-1] == f"3 demonstrations -> {out}"
    ds = DemoSet.load(out)
    assert [len(t) for t in ds.trajectories] == [50, 50, 50]
    np.testing.assert_array_equal(ds.labels, [2, 2, 2])
    # the resampled ends are FK of published states near the motion's ends
    for (_, _, Q), traj in zip(taught["motions"], ds.trajectories):
        frames = fk_frames(robot, Q)
        for y in (traj[0], traj[-1]):
            assert np.linalg.norm(frames[:, :3, 3] - y[:3], axis=1).min() < 1e-3
    rc, stdout, err = run("demos", "from-bag", bag, "-o", out, "--append", "--json")
    assert rc == 0, err
    assert json.loads(stdout)["n_demos_in_file"] == 6 and DemoSet.load(out).n_demos == 6
    # a stricter min_duration drops every motion: an error, the file untouched
    before = out.read_bytes()
    rc, stdout, err = run("demos", "from-bag", bag, "-o", out, "--min-duration", "30")
    assert_one_line_error(rc, stdout, err, "no motion between rests of at least 30 s")
    assert out.read_bytes() == before


def test_from_bag_skip_returns(tmp_path, taught_with_returns):
    """Bringing the arm back while recording is a motion too; --skip-returns drops the motions that end where the
    first one started."""
    bag = write_taught_bag(tmp_path / "teach", taught_with_returns, "mcap")
    out = tmp_path / "demos.npz"
    rc, stdout, err = run("demos", "from-bag", bag, "-o", out, "--json")
    assert rc == 0, err
    assert json.loads(stdout)["n_demos"] == 6  # 3 demonstrations, each followed by its return
    rc, stdout, err = run("demos", "from-bag", bag, "-o", out, "--json", "--skip-returns")
    assert rc == 0, err
    res = json.loads(stdout)
    assert res["n_demos"] == 3 and len(res["skipped"]) == 3 and all("return" in x for x in res["skipped"])
    np.testing.assert_array_equal(DemoSet.load(out).contexts, np.stack(taught_with_returns["contexts"]))
    assert "a return to the start" in err


def test_from_bag_robot_options(tmp_path, taught, robot):
    """--tool-offset all zeros: the poses of the TCP (tip_frame itself), not the spoon's, relative to its
    orientation at q_home (pointing down: at pi from the identity, where the rotation vector wraps) or, with
    --orientation-reference identity, to the base frame; --dof-space joints: the joint positions."""
    bag = write_taught_bag(tmp_path / "teach", taught, "sqlite3")
    out = tmp_path / "tcp.npz"
    rc, stdout, err = run("demos", "from-bag", bag, "-o", out, "--tool-offset", "0", "0", "0", "0", "0", "0",
                          "--tip-frame", "panda_hand_tcp", "--json")
    assert rc == 0, err
    tcp = build_robot()
    traj = DemoSet.load(out).trajectories[0]
    t_move, _, Q = taught["motions"][0]
    o = motion_offset(json.loads(stdout)["demos"][0], t_move)
    ref = PoseReference().matrix(tcp)
    np.testing.assert_allclose(traj, pose_vectors(tcp, Q[o:o + len(traj)], ref), atol=1e-9)
    assert np.abs(traj[:, 3:]).max() < 1.0  # far from the wrap
    rc, _, err = run("demos", "from-bag", bag, "-o", out, "--tool-offset", "0", "0", "0", "0", "0", "0",
                     "--tip-frame", "panda_hand_tcp", "--orientation-reference", "identity")
    assert rc == 0, err
    ds = DemoSet.load(out)
    np.testing.assert_array_equal(ds.orientation_reference, np.eye(3))
    np.testing.assert_allclose(ds.trajectories[0], pose_vectors(tcp, Q[o:o + len(traj)]), atol=1e-9)
    q_home = PANDA_HOME + 0.2  # --q-home: the home the reference is taken at (the policy's q_home)
    rc, _, err = run("demos", "from-bag", bag, "-o", out, "--tool-offset", "0", "0", "0", "0", "0", "0",
                     "--tip-frame", "panda_hand_tcp", "--q-home", *(repr(float(v)) for v in q_home))
    assert rc == 0, err
    np.testing.assert_allclose(DemoSet.load(out).orientation_reference, tcp.fk(q_home)[1], atol=1e-9)
    rc, _, err = run("demos", "from-bag", bag, "-o", out, "--dof-space", "joints")
    assert rc == 0, err
    ds = DemoSet.load(out)
    assert ds.dof_names == list(PANDA_ARM_JOINTS) and ds.orientation_reference is None
    np.testing.assert_allclose(ds.trajectories[0], Q[o:o + len(traj)], atol=1e-9)
    rc, _, err = run("demos", "from-bag", bag, "-o", out, "--orientation-reference", "mean")  # argparse's usage error
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "invalid choice: 'mean'" in err, err
    rc, out_, err = run("demos", "from-bag", bag, "-o", out, "--tip-frame", "no_such_frame")
    assert_one_line_error(rc, out_, err, "no_such_frame")


def closing_hand(taught: dict) -> np.ndarray:
    """The finger joint of every joint state of ``taught``: open (0.04 m) until 60 % of each motion, closing to
    0.01 m (an object in the hand) by its end, at rest closed after it, opened again before the next motion."""
    t = np.array([ts for ts, _ in taught["js"]])
    f = np.full(len(t), 0.04)
    for t_move, t_end, _ in taught["motions"]:
        a, b = t_move + 0.6 * (t_end - t_move), t_end
        f = np.where((t >= a) & (t <= b), 0.04 - 0.03 * (t - a) / (b - a), f)
        f = np.where((t > b) & (t <= b + 1.5 + 1e-9), 0.01, f)  # the rest after the motion, the object held
    return f


def test_from_bag_records_the_finger_joint_as_teach_node_does(tmp_path, taught, robot):
    """--gripper-joint (TeachSettings' gripper_joint, teach_node's parameter of that name): the finger joint's
    position becomes the last DoF, gripper; each demonstration is the one teach_node makes of the same joint states
    (teaching.demonstration with the opening) when the teacher starts and stops it in the rests around the motion."""
    from drgmm_core.robot.gripper import GRIPPER_DOF
    from drgmm_core.robot.teaching import TeachSettings, demonstration

    fingers = closing_hand(taught)
    bag = write_taught_bag(tmp_path / "teach", taught, "mcap", fingers=fingers)
    out, plain = tmp_path / "hand.npz", tmp_path / "plain.npz"
    rc, stdout, err = run("demos", "from-bag", bag, "-o", out, "--gripper-joint", FINGERS[0], "--json")
    assert rc == 0, err
    res = json.loads(stdout)
    ds = DemoSet.load(out)
    assert ds.n_demos == 3 and ds.dof_names == [*POSE_DOF_NAMES, GRIPPER_DOF]
    rc, _, err = run("demos", "from-bag", bag, "-o", plain)  # the same bag without the option: no gripper DoF
    assert rc == 0, err
    without = DemoSet.load(plain)
    assert without.dof_names == list(POSE_DOF_NAMES)
    t_js = np.array([ts for ts, _ in taught["js"]])
    Q_js = np.stack([q for _, q in taught["js"]])
    settings = TeachSettings(gripper_joint=FINGERS[0])
    ref = PoseReference().matrix(robot)
    for j, ((t_move, t_end, Q), c, traj, rep) in enumerate(zip(taught["motions"], taught["contexts"],
                                                                 ds.trajectories, res["demos"])):
        o = motion_offset(rep, t_move)
        g = traj[:, -1]
        # the opening is the published finger position, sample for sample: open, then closing to 0.01 m
        np.testing.assert_allclose(g, fingers[np.searchsorted(t_js, t_move) + o:][:len(traj)], atol=1e-12)
        assert g[0] == pytest.approx(0.04) and g[-1] < 0.02 and np.all(np.diff(g) <= 1e-12)
        np.testing.assert_allclose(traj[:, :6], without.trajectories[j], atol=1e-12)  # the arm's DoFs unchanged
        # teach_node's demonstration of the recording from ~/start (in the rest before) to ~/stop (in the rest
        # after): the same samples, the same DoFs
        live = (t_js >= t_move - 1.0) & (t_js <= t_end + 1.0)
        demo = demonstration(robot, t_js[live], Q_js[live], c, CONTEXT_NAMES, -1, settings, ref,
                             gripper=fingers[live])
        assert demo.dof_names == tuple(ds.dof_names)
        np.testing.assert_allclose(traj, demo.dofs, atol=1e-12)
    # a finger joint the bag's joint states do not name: one line
    rc, stdout, err = run("demos", "from-bag", bag, "-o", tmp_path / "x.npz", "--gripper-joint", "no_finger")
    assert_one_line_error(rc, stdout, err, "no_finger")


def test_from_bag_skips_bad_messages(tmp_path, taught):
    """A NaN joint state and one with a stamp going backwards are skipped with a warning; the demos are kept."""
    i_nan = len(taught["js"]) // 2
    nan = np.full(7, np.nan)
    bag = write_taught_bag(tmp_path / "teach", taught, "mcap", corrupt={i_nan: nan})
    out = tmp_path / "demos.npz"
    rc, stdout, err = run("demos", "from-bag", bag, "-o", out, "--json")
    assert rc == 0, err
    res = json.loads(stdout)
    assert res["n_demos"] == 3 and res["bad_messages"]["joint state"] == 1
    assert "warning: joint state at" in err and "NaN" in err


def test_from_bag_errors(tmp_path, taught):
    no_ctx = write_taught_bag(tmp_path / "no_context", taught, "mcap", ctx_topic=None)
    other = write_taught_bag(tmp_path / "other_topic", taught, "sqlite3", js_topic="/arm1/joint_states")
    empty = bags.write_bag(tmp_path / "empty", [], types={"/joint_states": JS_TYPE, "/drgmm/context": CTX_TYPE})
    (tmp_path / "not_a_bag").mkdir()
    out = tmp_path / "demos.npz"
    cases = [
        ((no_ctx,), ("topic /drgmm/context is not in bag", "/joint_states")),
        ((other,), ("topic /joint_states is not in bag", "/arm1/joint_states")),
        ((empty,), ("has no joint states on /joint_states",)),
        ((tmp_path / "no_such_bag",), ("no bag at",)),
        ((tmp_path / "not_a_bag",), ("not a rosbag2 bag",)),
        ((other, "--joint-states", "/arm1/joint_states", "--context", "/drgmm/joint_states"),
         ("/drgmm/joint_states is not in bag",)),
        ((other, "--joint-states", "/drgmm/context"), ("topic /drgmm/context", "drgmm_interfaces/msg/Context, not "
                                                       "sensor_msgs/msg/JointState")),
        ((no_ctx, "--context", "joint_states"), ("topic /joint_states", "sensor_msgs/msg/JointState, not "
                                                 "drgmm_interfaces/msg/Context")),
        ((no_ctx, "--rest-velocity", "0"), ("rest_velocity=0.0 is outside (0, 100]",)),
        ((no_ctx, "--n-steps", "1"), ("n_steps must be 0",)),
    ]
    for args, needles in cases:
        rc, stdout, err = run("demos", "from-bag", *args, "-o", out)
        assert_one_line_error(rc, stdout, err, *needles)
    assert not out.exists()
    # the topics of the other bag found with --joint-states: converted
    rc, stdout, err = run("demos", "from-bag", other, "-o", out, "--joint-states", "/arm1/joint_states")
    assert rc == 0, err
    assert DemoSet.load(out).n_demos == 3


def test_teach_sim_is_registered():
    """``drgmm teach-sim`` parses its options (the command itself is drgmm_ros.teach_sim's, tested in
    test_teach_sim.py)."""
    from drgmm_ros.cli import build_parser

    a = build_parser().parse_args(["teach-sim"])
    assert (a.demos, a.out, a.seed, a.json) == (40, "build/teach/demos.npz", 0, False)
    a = build_parser().parse_args(["teach-sim", "--demos", "3", "--out", "x.npz", "--seed", "5", "--json"])
    assert (a.demos, a.out, a.seed, a.json) == (3, "x.npz", 5, True)
    rc, stdout, err = run("teach-sim", "--demos", "0")
    assert_one_line_error(rc, stdout, err, "--demos must be >= 1")
