"""``drgmm demo``: the whole feeding loop with learning, every node its own process over DDS on loopback.

    camera_sim_node --image--> perception_node --context--> [demo coordinator] <--Act goal / result--> policy_node
         ^                                                                               joint_states  ^  |
         | sim/next_episode                                                                            |  | FJT goal
         +------------------------ executor_sim_node (the simulated arm) ------------------------------+  |
                                       ^     | reward                        <----------------------------+
                                       |     v                                                          |
                                       |  learner_node <---------------------- rollout -----------------+
                                       +---- rollout         | drgmm/model (new version) --> policy_node reloads

The demo drives the policy as a real arm is driven: through its action. ``policy_node`` runs with
``act_on_context`` off (the perceived contexts only update its latest context) and ``controller_action`` the
simulated arm's ``FollowJointTrajectory`` action (:data:`ARM_ACTION`), so it plans from the arm's
``joint_states`` and sends the trajectory to the arm's controller. The perception node's context stream is
remapped to ``demo/context_stream``; per episode the coordinator (this process) takes one perceived context of the
scene, with the requested food (soup, apple in turn), and sends one ``drgmm_interfaces/action/Act`` goal (that
context, mode "" = the node's sample mode, execute) to ``/policy_node/act`` — the step a person or a task planner
would take on a real robot ("feed now") — and waits for its result (acted, or the no-action reason; the
controller's error code and string). The reward is the executor's, on ``drgmm/reward``, for the result's rollout
id. Per episode it records the perception error against the simulator's ground truth, the food the policy chose,
the reward and the controller's error; at the end it writes a learning-curve PNG and a summary
(:mod:`drgmm_core.experiments.learning_demo`), and stops every process cleanly (SIGINT, then waits).

The nodes get the params files of drgmm_bringup (:func:`drgmm_ros.resources.params_file`: the source tree, else
the installed share directory, else the package data; an error naming them when none has one): the task's robot
file (``robot.yaml`` or its ``robot.params``, :func:`drgmm_ros.bringup.sim_task`) for the policy and the executor
(the one tool definition), then each node's own file; every node ``task:=`` the task.

``--task peg`` (:func:`run_demo`'s ``task``): the peg scene instead (the camera, the perception and the simulated
arm's scoring on ``task:=peg``: the board with its tagged hole, the context [s1, s2], the peg reward), no food; the
start model, unless one is given, the fit of the simulated teacher's demonstrations (what ``drgmm teach-sim --task
peg`` then ``drgmm fit --rho 0.998`` give: :mod:`drgmm_core.experiments.peg.robot`), mistaught as feeding's start
is (the teacher stopping 3 cm before the hole: an error for the learning to remove), the learning settings
``PEG_LEARNING``'s, the held-out evaluation the peg reward of each version's mean policy.

``--task FILE``: a task file with a ``scene`` section and a ``reward`` (docs/tasks.md): the camera draws its scene,
the perception reads its context, the simulated arm scores with its reward; no food; the start model ``--model`` or
the file's ``model``; the learning settings the defaults of
:class:`~drgmm_core.experiments.learning_demo.LearningSettings`; the held-out evaluation the file's reward of each
version's mean policy on 50 scenes of the file's (:mod:`drgmm_core.experiments.task_heldout`). Peg's and a file's
perception error is each context entry's, in its unit.

Importing this module changes nothing; its command, ``drgmm demo`` (:mod:`drgmm_ros.cli.demo`), configures the
process: loopback DDS (:func:`drgmm_ros.env.configure`) and one BLAS thread.
"""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from drgmm_core.errors import DrgmmInputError
from drgmm_core.experiments.learning_demo import (LearningSettings, alternating_food, controller_error,
                                                  heldout_contexts, heldout_evaluation, write_report)
from drgmm_core.robot.learner import LearnerSettings
from drgmm_core.robot.policy_settings import PolicySettings
from drgmm_core.settings import yaml_value

from . import bringup, child_process, env
from .participant import Participant
from .resources import params_file

#: the start model: taught with a 4 cm error (drgmm_core.experiments.shipped.MISTAUGHT_OFFSET) that the learner
#: removes with the settings of drgmm_core.experiments.learning_demo.LearningSettings (docs/learning.md)
START_MODEL = "feeding_mistaught"
#: the simulated arm runs this many times faster than real time in the demo (a 10 s motion in a third of a second)
SIM_SPEED = 30.0
#: set when the coordinator's DDS teardown did not finish in time (see :mod:`drgmm_ros.teardown`)
TEARDOWN_HUNG = threading.Event()
ACT_ACTION = "/policy_node/act"  # the policy's Act action (the node's name kept: its params file uses it)
#: the simulated arm's FollowJointTrajectory action (executor_sim_node's ``controller_action`` default), the
#: policy's controller in the demo
ARM_ACTION = "/panda_arm_controller/follow_joint_trajectory"


def _node_cmd(executable: str) -> list[str]:
    exe = Path(sys.executable).parent / executable
    return [str(exe)] if exe.exists() else [sys.executable, "-m", f"drgmm_ros.{executable}"]


class Processes:
    """The node processes of a tool (the demo, teach-sim); stopped with SIGINT (then SIGKILL after a deadline) on
    exit, and sent SIGTERM by the kernel should the tool die first (:mod:`drgmm_ros.child_process`)."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, executable: str, ros_args: list[str]) -> None:
        log = open(self.log_dir / f"{name}.log", "w")
        cmd = _node_cmd(executable) + ["--ros-args", *ros_args]  # node names kept: the YAML files use them
        self.procs[name] = child_process.popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env.loopback_env())

    def check_alive(self) -> None:
        dead = {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}
        if dead:
            raise RuntimeError(f"node process(es) exited: {dead}; logs in {self.log_dir}")

    def stop(self, timeout: float = 10.0) -> dict[str, int]:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {}
        end = time.monotonic() + timeout
        for n, p in self.procs.items():
            try:
                p.wait(timeout=max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            codes[n] = p.returncode
        return codes


def _overrides(**values: Any) -> list[str]:
    """``-p name:=value`` arguments, each value as a params file writes it (ROS reads ``-p`` values as YAML)."""
    return [a for name, value in values.items() for a in ("-p", f"{name}:={yaml_value(value)}")]


def start_nodes(procs: Processes, model_path: Path, learn_dir: Path, batch_size: int, seed: int,
                learning: LearningSettings = LearningSettings(), task: str = "feeding",
                robot_file: Path | None = None) -> None:
    """The five nodes, with the demo's learning settings (``batch_size`` replaces ``learning``'s), the
    perception's context stream remapped and the policy acting on Act goals only, through the simulated arm's
    action; every node on ``task``, the policy and the arm with its robot file ``robot_file``."""
    st = dataclasses.replace(learning, batch_size=batch_size)
    policy = {name: getattr(st, name) for name in LearningSettings.TABLE.names if name in PolicySettings.TABLE}
    learner = {name: getattr(st, name) for name in LearningSettings.TABLE.names if name in LearnerSettings.TABLE}
    overrides = {  # beside each node's params files (drgmm_ros.bringup.NODES)
        "perception_node": ["-r", "drgmm/context:=demo/context_stream"],
        "policy_node": _overrides(model_path=str(model_path), mode="sample", seed=seed, act_on_context="off",
                                  controller_action=ARM_ACTION, **policy),
        "learner_node": _overrides(model_path=str(model_path), out_dir=str(learn_dir), **learner),
        "camera_sim_node": ["-p", f"seed:={seed}"],
        "executor_sim_node": ["-p", f"controller_action:={ARM_ACTION}", "-p", f"real_time_factor:={SIM_SPEED!r}"],
    }
    for name in overrides:
        overrides[name] += ["-p", f"task:={task}"]
    for spec in bringup.NODES:
        procs.start(spec.name, spec.executable,
                    [*bringup.params_args(spec.executable, robot_file), *overrides[spec.executable]])


class Coordinator(Participant):
    """The demo's own ROS participant: watches the perceived contexts, the ground truth, rollouts, rewards and
    model announcements, and sends one Act goal per episode to the policy; every wait checks that the node
    processes are alive."""

    frozen_exit_status = 2  # a teardown frozen with the GIL held: the demo's report is not written yet

    spin_period = 0.05

    def __init__(self, procs: Processes) -> None:
        from std_msgs.msg import Empty, String

        from .action_call import ActionCall

        from .conversions import act as act_conv, context as context_conv, learning as learning_conv, std as std_conv
        from .node_utils import latched_qos, reliable_qos

        super().__init__("drgmm_demo")
        self.label = "drgmm demo"
        self.procs = procs
        self.act_conv, self.context_conv = act_conv, context_conv
        self.learning_conv, self.std_conv = learning_conv, std_conv
        n = self.node
        self.stream = None  # the last perceived context (drgmm_core.robot.context.Context: values, stamp, ...)
        self.truth: np.ndarray | None = None
        self.n_stream = self.n_stream_at_scene = self.scene = 0  # scene: scene changes seen in the ground truth
        self.scene_stamp = 0.0  # the stamp of the current scene's first truth
        self.rollouts: dict[str, Any] = {}
        self.rewards: dict[str, float] = {}
        self.versions: list[int] = []
        reliable = reliable_qos(100)
        # a malformed message of another participant is skipped: not an episode's
        self.subscribe(context_conv.Context, "demo/context_stream", self._on_stream, 10)
        self.subscribe(context_conv.Context, "sim/context_truth", self._on_truth, 10)
        self.subscribe(learning_conv.Rollout, "drgmm/rollout", self._on_rollout, reliable)
        self.subscribe(learning_conv.Reward, "drgmm/reward", self._on_reward, reliable)
        # latched like the learner's publisher: the start model's announcement comes before the first episode, and a
        # volatile subscription that matched after it missed it (the summary then listed no v0)
        self.subscribe(learning_conv.ModelUpdate, "drgmm/model", self._on_model, latched_qos(10))
        self.act = ActionCall(n, act_conv.Act, ACT_ACTION)
        self.owned.append(self.act)
        self.next_pub = n.create_publisher(Empty, "sim/next_episode", 10)
        self.food_pub = n.create_publisher(String, "drgmm/food", reliable)

    # ------------------------------------------------------------------ inputs
    def _on_stream(self, msg) -> None:
        self.stream = self.context_conv.context_from_msg(msg)
        self.n_stream += 1

    def _on_truth(self, msg) -> None:
        truth = self.context_conv.context_from_msg(msg)
        new = truth.values
        if self.truth is None or np.max(np.abs(new[:6] - self.truth[:6])) > 1e-9:
            self.scene += 1
            self.n_stream_at_scene = self.n_stream
            # the simulator publishes a scene's first truth just after its first frame: a context stamped
            # at or after it was measured in this scene (a loaded perception may still deliver older frames)
            self.scene_stamp = truth.stamp
        self.truth = new

    def _on_rollout(self, msg) -> None:
        r = self.learning_conv.rollout_from_msg(msg)
        self.rollouts[r.id] = r

    def _on_reward(self, msg) -> None:
        rid, value = self.learning_conv.reward_from_msg(msg)[:2]
        self.rewards[rid] = value

    def _on_model(self, msg) -> None:
        self.versions.append(int(self.learning_conv.model_update_from_msg(msg).version))

    # ------------------------------------------------------------------ the loop
    def check(self) -> None:
        """A node process that exited ends the demo (RuntimeError naming it)."""
        self.procs.check_alive()

    def wait_ready(self, log_dir: Path) -> None:
        if not self.spin_until(lambda: self.stream is not None and self.truth is not None, 90.0):
            raise RuntimeError(f"no context from perception within 90 s; logs in {log_dir}")
        if not self.spin_until(lambda: self.act.server_is_ready() and self.food_pub.get_subscription_count() > 0
                               and self.node.count_publishers("/joint_states") > 0, 60.0):
            raise RuntimeError(f"no Act server at {ACT_ACTION}, or perception_node / the simulated arm never "
                               f"connected; logs in {log_dir}")

    def task_episode(self, ep: int, timeout: float, task: Any) -> dict[str, Any]:
        """An episode without a food (peg, a task file's): an Act goal with a context of this scene, its result and
        reward; then a new scene. The row's ``context_errors``: the perception's error of each entry of ``task``
        (the Task), in its unit (:func:`drgmm_core.tasks.context_errors.entry_errors`)."""
        from drgmm_core.tasks.context_errors import entry_errors

        n0 = max(self.n_stream, self.n_stream_at_scene)
        ok = self.spin_until(lambda: self.n_stream >= n0 + 3 and self.stream.stamp >= self.scene_stamp, timeout)
        scene = self.scene
        if not ok:
            row = {"episode": ep, "status": "no context"}
        else:
            sent, truth = self.stream, self.truth.copy()
            row = {"episode": ep, "context_errors": entry_errors(task, sent.values, truth)}
            row.update(self._act(sent, {}, timeout))
        if self.scene == scene:
            if row["status"] != "ok":
                self.next_pub.publish(self.std_conv.empty_to_msg())
            self.spin_until(lambda: self.scene > scene, timeout)
        return row

    def episode(self, ep: int, foods_of: dict[int, str], timeout: float) -> dict[str, Any]:
        """Ask for this episode's food, send an Act goal with a context of this scene, wait for its result and
        the reward of its rollout; then make sure the next episode gets a new scene. Returns the episode's row."""
        from drgmm_core.tasks.feeding import FOOD_CODES

        food = alternating_food(ep)
        self.food_pub.publish(self.std_conv.string_to_msg(food))
        n0 = max(self.n_stream, self.n_stream_at_scene)
        # a context of this scene, with this food: measured in a frame of this scene (stamped after its first
        # truth) and at least the third perception after the food was set (frames in flight from before belong
        # to the previous request)
        ok = self.spin_until(lambda: self.n_stream >= n0 + 3 and self.stream.stamp >= self.scene_stamp
                             and abs(self.stream.values[6] - FOOD_CODES[food]) < 1e-9, timeout)
        scene = self.scene
        if not ok:
            row = {"episode": ep, "food": food, "status": "no context"}
        else:
            sent, truth = self.stream, self.truth.copy()
            row = {"episode": ep, "food": food, "context_error_m": float(np.max(np.abs(sent.values[:6] - truth[:6])))}
            row.update(self._act(sent, foods_of, timeout))
        # the next episode needs a new scene: the executor asks for one after executing; after a no action the
        # coordinator does
        if self.scene == scene:
            if row["status"] != "ok":
                self.next_pub.publish(self.std_conv.empty_to_msg())
            self.spin_until(lambda: self.scene > scene, timeout)
        return row

    def _act(self, context: Any, foods_of: dict[int, str], timeout: float) -> dict[str, Any]:
        """One executing Act goal on ``context`` (as perceived: values, names, stamp, frame) in the node's mode;
        the row's fields of its outcome: status, the controller's error, and when acted the reward of its
        rollout, the component, the food it chose and the model version."""
        from drgmm_core.robot.acting import ActGoal

        # unanswered (it may be executing) or late: the goal is canceled before the next episode
        call = self.act.call(self.act_conv.act_goal_to_msg(ActGoal(context, "", True)), server_timeout=timeout,
                             accept_timeout=timeout, result_timeout=timeout, cancel_timeout=5.0)
        outcome = self.run(call)
        if outcome.outcome != outcome.status_name:  # no result
            return {"status": {"unavailable": "no Act server", "no_response": "no answer to the goal",
                               "rejected": "goal rejected"}.get(outcome.outcome, "no result")}
        res = self.act_conv.act_result_from_msg(outcome.result)
        out: dict[str, Any] = {"rollout_id": res.rollout_id, "controller_error_code": res.controller_error_code,
                               "controller_error_string": res.controller_error_string}
        if not res.acted:
            return {**out, "status": f"no action ({res.reason})"}
        rid = res.rollout_id
        if not self.spin_until(lambda: rid in self.rewards, timeout):
            return {**out, "status": "no reward"}
        ro = self.rollouts.get(rid)
        return {**out, "component": int(res.component), "chosen_food": foods_of.get(int(res.component), "?"),
                "reward": float(self.rewards[rid]), "model_version": int(ro.model_version) if ro is not None
                else None, "status": "ok"}

    def close(self) -> bool:
        """Close the participant within a deadline (:mod:`drgmm_ros.teardown`); a hung teardown sets
        :data:`TEARDOWN_HUNG`."""
        done = super().close()
        if not done:
            TEARDOWN_HUNG.set()
        return done


def run_demo(episodes: int = 30, out_dir: Path = Path("build/demo"), batch_size: int = 10, seed: int = 0,
             episode_timeout: float = 30.0, progress: bool = True, model: str | None = START_MODEL,
             task: str = "feeding") -> dict[str, Any]:
    """Run the demo (module docstring) of ``task`` (feeding, peg, a task file's path); returns the summary
    (:func:`drgmm_core.experiments.learning_demo.write_report`). ``model``: the start model, a shipped model's name
    or a model file (None: the task's default). The caller configures the process (``drgmm demo`` does)."""
    from tqdm import tqdm

    from drgmm_core.experiments.feeding import component_foods
    from drgmm_core.model import DrGmmModel

    config_dir = params_file(bringup.ROBOT_FILE.removesuffix(".yaml")).parent
    run = bringup.sim_task(task, "demo", ("scene", "reward"), config_dir)
    kind, task, declared = run.kind, run.arg, run.task
    out_dir = Path(out_dir)
    log_dir = out_dir / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    learn_dir = Path(tempfile.mkdtemp(prefix="learner_", dir=out_dir))
    learning = LearningSettings()
    foods_of: dict[int, str] = {}
    if kind == "peg":
        from drgmm_core.experiments.peg import robot as peg_robot

        learning = peg_robot.peg_learning_settings()
        model_path = start_model_path(model) if model else peg_start_model(out_dir / "peg_start.npz")
    elif kind == "file":
        from drgmm_core.tasks.resolve import model_file

        if not model and declared.model is None:
            raise DrgmmInputError(f"demo --task {task}: no start model (--model, or the task file's model)")
        model_path = start_model_path(model) if model else model_file(declared)
        if not model_path.is_file():
            raise DrgmmInputError(f"demo --task {task}: the task file's model {model_path} is not a file")
    else:
        model_path = start_model_path(model or START_MODEL)
        foods_of = component_foods(DrGmmModel.load(model_path))
    for spec in bringup.NODES:  # every params file is found before a process starts, or a clear error
        bringup.params_args(spec.executable, run.robot_file)
    procs = Processes(log_dir)
    coord = Coordinator(procs)
    rows: list[dict[str, Any]] = []
    t_start = time.monotonic()
    try:
        start_nodes(procs, model_path, learn_dir, batch_size, seed, learning, task, run.robot_file)
        coord.wait_ready(log_dir)
        bar = tqdm(range(episodes), desc="episodes", unit="ep", file=sys.stderr, disable=not progress)
        for ep in bar:
            if kind != "feeding":
                rows.append(coord.task_episode(ep, episode_timeout, declared))
                r = rows[-1]
                bar.set_postfix(status=r["status"], reward=f"{r['reward']:.2f}" if "reward" in r else "-")
                continue
            rows.append(coord.episode(ep, foods_of, episode_timeout))
            ctrl_err = sum(controller_error(r) for r in rows)
            if rows[-1]["status"] == "ok":
                bar.set_postfix(err_mm=f"{1000 * rows[-1]['context_error_m']:.1f}", food=rows[-1]["chosen_food"],
                                reward=f"{rows[-1]['reward']:.2f}", ctrl_err=ctrl_err)
            else:
                bar.set_postfix(status=rows[-1]["status"], ctrl_err=ctrl_err)
    finally:
        codes = procs.stop()
        coord.close()
    wall = time.monotonic() - t_start
    if kind != "feeding":
        from drgmm_core.tasks.context_errors import entry_units

        held = evaluate_peg_versions(model_path, learn_dir, coord.versions) if kind == "peg" else \
            evaluate_task_versions(declared, run.robot_file, model_path, learn_dir, coord.versions)
        return write_report(rows, coord.versions, codes, wall, out_dir, batch_size, held,
                            context_units=entry_units(declared))
    return write_report(rows, coord.versions, codes, wall, out_dir, batch_size,
                        evaluate_versions(model_path, learn_dir, coord.versions))


def peg_start_model(path: Path) -> Path:
    """The peg demo's default start model, written to ``path``: the fit of the simulated teacher's demonstrations,
    mistaught as feeding's start is (the teacher stops ``MISTAUGHT_SHORT`` before the hole:
    :func:`drgmm_core.experiments.peg.robot.teach`, :func:`~drgmm_core.experiments.peg.robot.fit`)."""
    from drgmm_core.experiments.peg import robot as peg_robot

    peg_robot.fit(peg_robot.teach(short=peg_robot.MISTAUGHT_SHORT)).save(path)
    return path


def evaluate_peg_versions(start: Path, learn_dir: Path, announced: list[int]) -> dict[str, Any] | None:
    """The peg held-out evaluation (:func:`drgmm_core.experiments.peg.robot.heldout_evaluation`) of the start model
    and of every version the learner announced and wrote; None without an update."""
    from drgmm_core.experiments.peg import robot as peg_robot
    from drgmm_core.model import DrGmmModel

    paths = version_paths(learn_dir, announced)
    if not paths:
        return None
    held = peg_robot.scenes(peg_robot.HELDOUT_SCENES, peg_robot.HELDOUT_SEED)
    return peg_robot.heldout_evaluation([DrGmmModel.load(p) for p in (start, *paths)], held)


def start_model_path(model: str) -> Path:
    """The file of the demo's start model: a shipped model's name (:data:`drgmm_core.experiments.shipped.NAMES`)
    or a path to a model file; DrgmmInputError when neither."""
    from drgmm_core.experiments.shipped import NAMES, path_of

    path = path_of(model) if model in NAMES else Path(model)
    if not path.is_file():
        raise DrgmmInputError(f"start model {model!r}: neither a shipped model ({', '.join(NAMES)}) nor a file")
    return path


def evaluate_versions(start: Path, learn_dir: Path, announced: list[int]) -> dict[str, Any] | None:
    """The held-out evaluation (:func:`drgmm_core.experiments.learning_demo.heldout_evaluation`) of the start
    model and of every version the learner announced and wrote (``model_v{N}.npz``); None without an update."""
    paths = version_paths(learn_dir, announced)
    return heldout_evaluation([start, *paths], heldout_contexts()) if paths else None


def evaluate_task_versions(task: Any, robot_file: Path, start: Path, learn_dir: Path,
                           announced: list[int]) -> dict[str, Any] | None:
    """A task file's held-out evaluation (:func:`drgmm_core.experiments.task_heldout.heldout_evaluation`: the
    file's reward of each version's mean policy on the file's held-out scenes, on the robot of its robot file) of
    the start model and of every version the learner announced and wrote; None without an update."""
    from drgmm_core.experiments import task_heldout

    paths = version_paths(learn_dir, announced)
    if not paths:
        return None
    robot = bringup.robot_from_params_file(robot_file)[0]
    return task_heldout.heldout_evaluation([start, *paths], task, task_heldout.heldout_contexts(task), robot)


def version_paths(learn_dir: Path, announced: list[int]) -> list[Path]:
    """The model files (``model_v{N}.npz``) the learner wrote in ``learn_dir`` of the versions it announced after
    the start (version 0), in order."""
    paths = [learn_dir / f"model_v{v}.npz" for v in sorted(set(announced)) if v > 0]
    return [p for p in paths if p.exists()]
