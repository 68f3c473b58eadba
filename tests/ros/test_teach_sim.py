"""`drgmm teach-sim`: camera_sim_node, perception_node and teach_node as processes over loopback DDS, the simulated
teacher in the command's process (drgmm_ros/teach_sim.py).

* a small run: every demonstration kept and saved, each with the context of its scene (the camera's first, then
  the layouts the teacher arranges: :func:`taught_scenes`) within the perception's accuracy and the requested food; each
  taught path is a feeding motion of its scene (it starts at the home pose, reaches the chosen plate in the food
  phase and ends at the mouth — the feeding checks of the spoon path);
* the human timing (ROS-free): pauses, durations and tremor as documented, the pauses read as rests;
* 40 demonstrations (the CLI's default seed) -> ``drgmm fit`` (its default DTW time alignment) -> the feeding
  evaluation: the model acts like the model of the generated demonstrations of the same scenes (the same support,
  the right food and the plate and mouth hits whenever it acts) and picks the right food in >= 98 % of new scenes;
  the fit without the alignment reaches the plate less often.
"""

from __future__ import annotations

import json
import subprocess
import sys

import rosutil  # noqa: F401,I001  (loopback DDS, this run's domain)
from rosutil import ros_env

import numpy as np
import pytest

from drgmm_core.model.demos import DemoSet
from drgmm_core.tasks.feeding import CONTEXT_NAMES, FOOD_CODES, feeding_checks, feeding_robot, random_scene

PERCEPTION_TOL = 0.005  # m: the perception's accuracy on the simulated scenes (docs: contexts within 5 mm)


def teach_sim(out, n: int, seed: int | None = None, timeout: float = 900.0, task: str | None = None) -> dict:
    cmd = [sys.executable, "-m", "drgmm_ros.cli", "teach-sim", "--demos", str(n), "--out", str(out), "--json"]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    if task is not None:
        cmd += ["--task", task]
    p = subprocess.run(cmd, capture_output=True, text=True, env=ros_env(), timeout=timeout)
    if p.returncode != 0:  # the demonstrations that were not kept, and why, rather than the summary's tail
        try:
            rows = [r for r in json.loads(p.stdout).get("rows", []) if not r.get("ok")]
        except ValueError:
            rows = p.stdout[-2000:]
        pytest.fail(f"teach-sim exited {p.returncode}; not kept: {rows}; stderr: {p.stderr[-3000:]}")
    return json.loads(p.stdout)


def taught_scenes(seed: int, n: int):
    """The scenes of a run of ``n`` demonstrations: the camera's first scene (``random_scene`` of the seed), then
    the layouts the teacher arranges (drgmm_ros.teach_sim.next_layout, its generator [seed, 11])."""
    from drgmm_ros.teach_sim import next_layout

    scenes = [random_scene(np.random.default_rng(seed))]
    rng = np.random.default_rng([seed, 11])
    while len(scenes) < n:
        scenes.append(next_layout(scenes, rng))
    return scenes


def test_human_timing_pauses_durations_and_tremor():
    from drgmm_core.robot.teaching import joint_speeds, trim_rests
    from drgmm_ros.teach_sim import DURATION_RANGE, PAUSE_RANGE, RATE, human_joint_path

    rng = np.random.default_rng(0)
    z = np.linspace(0.0, 1.0, 200)
    q = (3 * z**2 - 2 * z**3)[:, None] * np.linspace(0.5, 1.2, 7)[None, :]  # a joint motion at rest at both ends
    durations, speeds_mid = [], []
    for _ in range(20):
        t, Q, (m0, m1) = human_joint_path(q, rng)
        assert np.allclose(np.diff(t), 1.0 / RATE)
        assert PAUSE_RANGE[0] - 0.01 <= m0 <= PAUSE_RANGE[1] + 0.01
        assert PAUSE_RANGE[0] - 0.01 <= t[-1] - m1 <= PAUSE_RANGE[1] + 0.01
        assert DURATION_RANGE[0] - 0.01 <= m1 - m0 <= DURATION_RANGE[1] + 0.01
        durations.append(m1 - m0)
        # the tremor: about 0.5 mrad on each joint in the pauses, slow enough to read as rest (0.05 rad/s)
        pause = Q[t < m0]
        assert 1e-4 < np.std(pause - q[0], axis=0).mean() < 1e-3
        sp = joint_speeds(t, Q)
        assert sp[t < m0 - 0.1].max() < 0.05 and sp[t > m1 + 0.1].max() < 0.05
        tt, _ = trim_rests(t, Q, 0.05)
        assert m0 - 0.2 <= tt[0] and tt[-1] <= m1 + 0.2
        # the speed varies along the motion: the phase does not advance uniformly in time
        mid = (t > m0 + 0.2 * (m1 - m0)) & (t < m0 + 0.8 * (m1 - m0))
        speeds_mid.append(np.std(sp[mid]) / np.mean(sp[mid]))
    assert np.std(durations) > 0.5
    assert min(speeds_mid) > 0.0


def test_a_small_run_teaches_the_camera_scenes(tmp_path):
    n, seed = 6, 3
    out = tmp_path / "teach" / "demos.npz"
    res = teach_sim(out, n, seed)
    assert res["n_demos"] == n and res["saved"], res["save_message"]
    assert set(res["exit_codes"].values()) == {0}, res["exit_codes"]  # every node stopped cleanly on SIGINT
    assert all(r["ok"] for r in res["rows"]), [r["message"] for r in res["rows"]]
    ds = DemoSet.load(out)
    assert ds.n_demos == n and ds.dof_names == ["x", "y", "z", "rx", "ry", "rz"]
    assert ds.context_names == list(CONTEXT_NAMES)
    foods = [("soup", "apple")[k % 2] for k in range(n)]
    assert ds.labels.tolist() == [FOOD_CODES[f] for f in foods]
    robot = feeding_robot()
    home = robot.fk_vector(robot.q_home)
    for k, (scene, food) in enumerate(zip(taught_scenes(seed, n), foods)):
        truth = scene.context(food)
        # the perceived context of the scene (what the node snapshotted), with the requested food
        np.testing.assert_allclose(ds.contexts[k, :6], truth[:6], atol=PERCEPTION_TOL)
        assert ds.contexts[k, 6] == truth[6]
        y = ds.trajectories[k]
        assert y.shape == (200, 6)
        assert np.linalg.norm(y[0, :3] - home[:3]) < 0.01  # the motion starts at home (the rest trimmed)
        checks = feeding_checks(scene, food, y[:, :3])
        assert checks.plate_hit and checks.mouth_hit and checks.other_plate_clear, (k, food, checks)


def test_peg_is_taught_in_the_camera_scenes(tmp_path):
    """``--task peg``: each demonstration in the camera's next peg scene, its context [s1, s2] perceived within
    0.03 rad, labelled with its context component, the tool from the board's centre into the hole."""
    from drgmm_core.tasks.peg import teacher as peg_teacher
    from drgmm_core.tasks.peg.look import PegScenes

    n, seed = 3, 2
    out = tmp_path / "peg" / "demos.npz"
    res = teach_sim(out, n, seed, task="peg")
    assert res["task"] == "peg" and res["n_demos"] == n and res["saved"], res["save_message"]
    assert set(res["exit_codes"].values()) == {0}, res["exit_codes"]
    ds = DemoSet.load(out)
    assert ds.context_names == ["s1", "s2"] and ds.dof_names == ["x", "y", "z", "rx", "ry", "rz"]
    kind, rng = PegScenes(), np.random.default_rng(seed)
    scenes = [kind.random(rng, 0.0) for _ in range(n)]  # the camera's sequence of the seed
    peg = peg_teacher.make_task(0)
    for k, sc in enumerate(scenes):
        np.testing.assert_allclose(ds.contexts[k], sc.context, atol=0.03)
        assert ds.labels[k] == peg_teacher.component_of(peg, sc.context)
        y = ds.trajectories[k]
        assert np.linalg.norm(y[0, :3] - sc.start) < 0.01  # from the board's centre (the rest trimmed)
        assert np.linalg.norm(y[-1, :3] - sc.goal) < 0.04  # into the hole, as the teacher ends (not exactly)
        assert np.abs(y[:, 2] - sc.start[2]).max() < 0.005  # in the peg's plane


@pytest.fixture(scope="module")
def taught_40(tmp_path_factory):
    out = tmp_path_factory.mktemp("teach40") / "demos.npz"
    return out, teach_sim(out, 40, timeout=1200.0)


def test_forty_taught_demonstrations_fit_a_model_that_feeds_like_the_generated_one(taught_40, tmp_path):
    from drgmm_core.experiments.feeding import demonstration, evaluate
    from drgmm_core.model import DrGmmModel

    out, res = taught_40
    assert res["n_demos"] == 40, res["save_message"]
    model_path = tmp_path / "model.npz"
    p = subprocess.run([sys.executable, "-m", "drgmm_ros.cli", "fit", str(out), "-o", str(model_path),
                        "--n-basis", "15", "--rho", "0.998", "--json"], capture_output=True, text=True,
                       env=ros_env(), timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    fit = json.loads(p.stdout)
    assert fit["n_components"] == 2 and fit["n_demos"] == 40
    model = DrGmmModel.load(model_path)
    assert model.provenance_["time_alignment"]["method"] == "dtw"  # drgmm fit's default
    taught = evaluate(model, n_scenes=50)
    unaligned = evaluate(DrGmmModel(n_basis=15, rho=0.998).fit(DemoSet.load(out)), n_scenes=50)
    # the generated demonstrations of the same scenes and foods (the experiment's, without the teaching)
    robot = feeding_robot()
    rng = np.random.default_rng([0, 10])
    scenes = taught_scenes(0, 40)
    foods = [("soup", "apple")[k % 2] for k in range(40)]
    gen = DemoSet([demonstration(s, f, rng, 200, robot) for s, f in zip(scenes, foods)],
                  np.stack([s.context(f) for s, f in zip(scenes, foods)]), ["x", "y", "z", "rx", "ry", "rz"],
                  list(CONTEXT_NAMES), np.array([FOOD_CODES[f] for f in foods]))
    generated = evaluate(DrGmmModel(n_basis=15, rho=0.998).fit(gen), n_scenes=50)
    keys = ("food_correct_rate", "in_support_rate", "plate_hit_rate", "mouth_hit_rate", "food_correct_rate_when_acting",
            "plate_hit_rate_when_acting", "mouth_hit_rate_when_acting")
    print("taught   ", {k: taught[k] for k in keys})
    print("unaligned", {k: unaligned[k] for k in keys})
    print("generated", {k: generated[k] for k in keys})
    assert taught["n_components"] == 2
    # the target: the right food in >= 98 % of new scenes (the teacher spreads the layouts; the camera's
    # sequence as it came gave 0.93 at this seed, the support test saying no action in the gaps)
    assert taught["food_correct_rate"] >= 0.98
    # whenever it acts: the right food, the plate and the mouth, as the generated model
    assert taught["food_correct_rate_when_acting"] >= 0.98
    # the plate: measured 1.00 with the DTW time alignment (the generated demonstrations of the same scenes 1.00);
    # without it 0.92-0.93: the human timing and the rests trimmed at varying phases blur the scoop
    assert taught["plate_hit_rate_when_acting"] >= 0.97
    assert taught["plate_hit_rate_when_acting"] >= unaligned["plate_hit_rate_when_acting"]
    assert taught["mouth_hit_rate_when_acting"] >= 0.95
    # and it acts on the new scenes the generated model acts on (the support of 20 demonstrations per food)
    assert taught["in_support_rate"] >= generated["in_support_rate"] - 0.03
    assert taught["food_correct_rate"] >= generated["food_correct_rate"] - 0.03


def test_a_lost_reply_of_teach_node_is_read_from_its_status(tmp_path):
    """teach-sim's calls of teach_node's services are not idempotent, so each is sent once: when DDS loses the reply
    (here: the reply never reaches the call's future) the answer is the node's status of that call, which names
    the service and the call's number; the next call is told apart by its number."""
    from rclpy.task import Future
    from rosutil import DEADLINE

    from drgmm_ros.bringup import ROBOT_FILE, params_args, robot_from_params_file
    from drgmm_ros.demo import Processes
    from drgmm_ros.resources import params_file
    from drgmm_ros.teach_sim import Teacher

    robot_file = params_file(ROBOT_FILE.removesuffix(".yaml"))
    _, urdf_xml = robot_from_params_file(robot_file)
    procs = Processes(tmp_path)
    procs.start("teach_node", "teach_node", [*params_args("teach_node", robot_file), "-p", "task:=feeding"])
    teacher = Teacher(procs, tmp_path, urdf_xml)
    try:
        teacher.wait_for(lambda: teacher.teach_robot is not None, DEADLINE, "teach_node's robot")
        real = teacher.commands.clients["stop"]

        class LostReplies:  # the request reaches the node; its reply never comes back
            def service_is_ready(self) -> bool:
                return real.service_is_ready()

            def call_async(self, request) -> Future:
                real.call_async(request)
                return Future()

            def remove_pending_request(self, _future) -> None:
                pass

        teacher.commands.clients["stop"] = LostReplies()
        assert teacher.trigger("stop", timeout=DEADLINE) == (False, teacher.commands.answers[("stop", 1)][1])
        ok, message = teacher.commands.answers[("stop", 1)]
        assert not ok and "refused" in message  # nothing is recording
        assert teacher.trigger("stop", timeout=DEADLINE)[0] is False and ("stop", 2) in teacher.commands.answers
        teacher.commands.clients["stop"] = real
        ok, message = teacher.trigger("stop", timeout=DEADLINE)  # the reply this time
        assert not ok and "refused" in message and teacher.commands.calls["stop"] == 3
        teacher.wait_for(lambda: ("stop", 3) in teacher.commands.answers, DEADLINE, "the third call's status")
    finally:
        codes = procs.stop()
        teacher.close()
    assert codes == {"teach_node": 0}, (tmp_path / "teach_node.log").read_text()
