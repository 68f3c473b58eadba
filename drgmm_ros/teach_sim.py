"""``drgmm teach-sim``: simulated kinesthetic teaching over ROS 2 — what a person teaching the real arm does,
played by a simulated teacher, recorded by the real ``teach_node``.

    camera_sim_node --image--> perception_node --drgmm/context--> teach_node <--joint_states-- [teacher]
         ^  sim/arrange, drgmm/food                                   ^  ~/start ~/stop ~/save      |
         +---------------------------------------------------------- [teacher] ---------------------+

Every node is its own process over DDS on loopback (as ``drgmm demo`` runs them); the teacher is this process. Per
demonstration it

1. asks for the food (soup, apple in turn: ``drgmm/food``, which the camera and the perception follow) and the
   ``label`` of the teach node (the food code, as the generated demo sets label them);
2. waits for the perceived context of the camera's scene with that food (the third perception after the scene or
   the food changed);
3. moves the simulated arm — ``joint_states`` (``sensor_msgs/JointState``) at :data:`RATE` Hz of stamps — from home
   along a feeding demonstration of that scene (:func:`drgmm_core.experiments.feeding.demonstration`: the key poses
   of the food, jittered, through the Panda IK to a joint path) with human timing (:func:`human_joint_path`: a
   duration of 8-12 s, a speed that varies along the motion, pauses of 0.5-1.5 s before and after, a tremor of
   about 0.5 mrad), calling ``~/start`` in the pause before and ``~/stop`` in the pause after;
4. brings the arm back home (not recorded) and arranges the next scene (``sim/arrange``: of
   :data:`ARRANGE_CANDIDATES` random layouts the one farthest from those taught, :func:`next_layout`, as a person
   spreads the demonstrations over the workspace).

A refused demonstration (e.g. a context that aged while the machine was busy) is taught again in the same scene.

``--task peg``: the camera draws the peg board (``camera_sim_node task:=peg``), the perception reads [s1, s2] from
the peg task file, and per demonstration the teacher labels it with the context component its habit comes from,
guides the tool from the board's centre into the hole (:func:`drgmm_core.tasks.peg.teacher.demonstration`) with the
same human timing, and asks the camera for the next scene of its sequence (``sim/next_episode``).

``--task FILE`` (a task file with ``scene`` and ``teach`` sections, docs/tasks.md): the camera draws the file's
scene, the perception reads its context, and per demonstration the teacher recovers the scene from the camera's
truth and moves the tool from home to the declared target (:func:`drgmm_core.sim.teacher.demonstration`) with the
same human timing (its ``teach.duration`` when given), then asks for the next scene (``sim/next_episode``).
Finally ``~/save`` writes the demo set (``--out``, replaced). The teacher stands for the arm: it publishes the arm's
URDF on ``robot_description`` (latched, as robot_state_publisher does), which teach_node takes its robot from. The
teacher runs faster than real time (:data:`SPEEDUP`): the joint states' stamps, not their arrival, are the
recorder's clock, so the demonstrations keep their human timing. Then
``drgmm fit DEMOS.npz -o MODEL.npz --n-basis 15 --rho 0.998`` gives the feeding model and
``policy_node -p model_path:=MODEL.npz`` acts with it (README, "Teach your own model").

The nodes get the params files of drgmm_bringup (:func:`drgmm_ros.resources.params_file`): the task's robot file
(:func:`drgmm_ros.bringup.sim_task`: ``robot.yaml`` or the task's ``robot.params``, frames checked) then
``teach.yaml`` for teach_node (the one tool definition, the policy's), ``camera_sim.yaml``, ``perception.yaml``;
every node ``task:=`` the task. The teacher's arm (its IK, its ``robot_description``) is that robot file's.
Their logs go to ``<out's directory>/logs``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from drgmm_core.errors import DrgmmInputError
from drgmm_core.tasks.context_errors import entry_error_summary, entry_errors, entry_units, format_entry_errors

from .participant import Participant

#: Hz of the simulated arm's joint states (their stamps)
RATE = 100.0
#: the teacher publishes this many times faster than its stamps advance (40 demonstrations in a few minutes)
SPEEDUP = 5.0
#: frames per second of the simulated camera during teaching (the context is needed once per demonstration)
CAMERA_RATE = 5.0
#: points of each taught demonstration (the generated feeding demonstrations' N_STEPS)
N_STEPS = 200
TEACH_NODE = "/teach_node"
DURATION_RANGE = (8.0, 12.0)  # s of motion of one demonstration
PAUSE_RANGE = (0.5, 1.5)  # s still before and after it
TREMOR = 5e-4  # rad: standard deviation of the tremor of each joint
# amplitude range of each of the two sinusoids of the phase speed (1 = nominal). Measured without ROS (the same
# pipeline, camera scenes of seed 1, N_f = 15, rho = 0.998, 50 new scenes): plate hits 0.97 at a constant speed,
# 0.95 with (0.02, 0.10), 0.92 with (0.05, 0.15), 0.87 with (0.05, 0.25) -- the ProMP of phase-normalised
# demonstrations has no time alignment, so timing variability blurs the conditional mean's scoop or stab (these are
# unaligned fits: with `drgmm fit`'s default --align dtw, drgmm_core.model.alignment, the model taught at seed 0
# reaches the plate in 1.00 of new scenes, tests/ros/test_teach_sim.py)
SPEED_VARIATION = (0.02, 0.10)
RETURN_DURATION = 2.0  # s to bring the arm back home between demonstrations (not recorded)
#: a person arranging the plates and the head for each new demonstration looks for a layout unlike those already
#: taught: of this many random layouts, the farthest from every taught one (coordinates scaled by their ranges).
#: Measured without ROS (40 demonstrations, N_f = 15, rho = 0.998, 50 new scenes): the camera's scene sequence as it
#: comes gave right food 0.93 (seed 0; the misses are the support test's no action where the 40 scenes left gaps),
#: the farthest of 4 layouts 1.00, 0.99, 1.00 (seeds 0, 1, 2)
ARRANGE_CANDIDATES = 4


# ============================================================================ the teacher's motion (ROS-free)
def human_joint_path(q_phase: np.ndarray, rng: np.random.Generator, rate: float = RATE,
                     duration_range: tuple[float, float] = DURATION_RANGE
                     ) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """A joint path over the phase played with human timing.

    Parameters
    ----------
    q_phase : ndarray, shape (N, n)
        The demonstration's joint path on a uniform phase grid 0..1 (its IK solution).
    rng : numpy Generator
    rate : float
        Hz of the samples.
    duration_range : (float, float)
        Seconds the motion lasts (one uniform draw in it).

    Returns
    -------
    times : ndarray, shape (T,)
        Seconds from 0, 1 / rate apart.
    positions : ndarray, shape (T, n)
        The still start (a pause of :data:`PAUSE_RANGE` s), the motion over a duration of ``duration_range``
        s whose speed varies along the way (the phase advances at 1 + two slow sinusoids of random amplitudes in
        :data:`SPEED_VARIATION`, frequencies and phases), the still end (another pause); a tremor on every joint
        throughout (a sum of three 1-3 Hz sinusoids, :data:`TREMOR` rad standard deviation: its joint speed stays
        well below a rest_velocity of 0.05 rad/s, so the pauses read as rests).
    (motion_start, motion_end) : (float, float)
        Seconds of the motion's start and end in ``times``.
    """
    from scipy.interpolate import PchipInterpolator

    Q = np.asarray(q_phase, float)
    duration = rng.uniform(*duration_range)
    p0, p1 = rng.uniform(*PAUSE_RANGE), rng.uniform(*PAUSE_RANGE)
    n_move = int(round(duration * rate)) + 1
    u = np.linspace(0.0, 1.0, n_move)
    speed = np.ones(n_move)
    for _ in range(2):
        amplitude = rng.uniform(*SPEED_VARIATION)  # (the draws in this order: the runs measured in the README)
        speed += amplitude * np.sin(2 * np.pi * rng.uniform(0.3, 1.5) * u + rng.uniform(0, 2 * np.pi))
    z = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]))])
    z /= z[-1]
    motion = PchipInterpolator(np.linspace(0.0, 1.0, len(Q)), Q, axis=0)(z)
    n0, n1 = int(round(p0 * rate)), int(round(p1 * rate))
    positions = np.concatenate([np.repeat(Q[:1], n0, axis=0), motion, np.repeat(Q[-1:], n1, axis=0)])
    times = np.arange(len(positions)) / rate
    tremor = np.zeros_like(positions)
    for _ in range(3):
        f = rng.uniform(1.0, 3.0, size=Q.shape[1])
        ph = rng.uniform(0.0, 2 * np.pi, size=Q.shape[1])
        tremor += np.sin(2 * np.pi * f[None, :] * times[:, None] + ph[None, :])
    positions = positions + TREMOR * np.sqrt(2.0 / 3.0) * tremor
    return times, positions, (n0 / rate, (n0 + n_move - 1) / rate)


def layout_key(scene) -> np.ndarray:
    """The six object coordinates of a scene, each divided by the width of its range (soup, apple, head xy)."""
    from drgmm_core.tasks.feeding import RANGES

    widths = np.array([hi - lo for k in ("soup", "apple", "head") for lo, hi in RANGES[k]])
    return np.concatenate([scene.soup_xy, scene.apple_xy, scene.head_xy]) / widths


def next_layout(taught: list, rng: np.random.Generator, n_candidates: int = ARRANGE_CANDIDATES):
    """The layout (a Scene) a person arranges next: of ``n_candidates`` random valid layouts
    (:func:`drgmm_core.tasks.feeding.random_scene`), the one whose nearest taught layout (``taught``: scenes) is
    farthest (:func:`layout_key` distances); the first when nothing was taught."""
    from drgmm_core.tasks.feeding import random_scene

    candidates = [random_scene(rng) for _ in range(int(n_candidates))]
    if not taught:
        return candidates[0]
    T = np.array([layout_key(t) for t in taught])
    gaps = [float(np.min(np.linalg.norm(T - layout_key(c), axis=1))) for c in candidates]
    return candidates[int(np.argmax(gaps))]


def return_path(q_from: np.ndarray, q_to: np.ndarray, rate: float = RATE,
                duration: float = RETURN_DURATION) -> np.ndarray:
    """(T, n) a smooth (quintic, at rest at both ends) joint path from ``q_from`` to ``q_to``."""
    from drgmm_core.sim.teacher import minimum_jerk

    w = minimum_jerk(max(int(round(duration * rate)), 2))
    return np.asarray(q_from, float)[None, :] + w[:, None] * (np.asarray(q_to, float) - np.asarray(q_from, float))


# ============================================================================ over ROS
class Teacher(Participant):
    """The teacher's ROS participant: perceived contexts and the scene's truth in; joint states, the food, the
    next-episode trigger and the teach node's services out. Every wait checks that the node processes are alive
    and fails with a RuntimeError that points to their logs."""

    frozen_exit_status = 2  # a teardown frozen with the GIL held: the demo set is saved, the summary not printed

    def __init__(self, procs, log_dir: Path, urdf_xml: str) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Empty, String

        from .command_calls import CommandCalls
        from .conversions import context as context_conv, std as std_conv, time as time_conv
        from .node_utils import reliable_qos
        from .robot_description import publish_description

        super().__init__("drgmm_teacher")
        self.label = "drgmm teach-sim"
        self.procs, self.log_dir = procs, log_dir
        self.context_conv = context_conv
        self.std_conv, self.time_conv = std_conv, time_conv
        self.JointState = JointState
        n = self.node
        self.stream = None  # the last perceived context (drgmm_core.robot.context.Context)
        self.stream_wall = 0.0
        self.truth: np.ndarray | None = None
        self.n_stream = self.n_stream_at_scene = self.scene = 0
        n.create_subscription(context_conv.Context, "drgmm/context", self._on_stream, 10)
        n.create_subscription(context_conv.Context, "sim/context_truth", self._on_truth, 10)
        self.js_pub = n.create_publisher(JointState, "joint_states", 50)
        self.next_pub = n.create_publisher(Empty, "sim/next_episode", 10)
        self.arrange_pub = n.create_publisher(context_conv.Context, "sim/arrange", 10)
        self.food_pub = n.create_publisher(String, "drgmm/food", reliable_qos(10))
        self.commands = CommandCalls(n, TEACH_NODE, ("start", "stop", "save"))  # each sent once, see trigger
        from rcl_interfaces.srv import SetParameters

        self.SetParameters = SetParameters
        self.param_client = n.create_client(SetParameters, f"{TEACH_NODE}/set_parameters")
        self.stamp = time.time()  # the arm's clock (s): RATE samples per second of stamps
        self.q = None  # where the simulated arm is
        # the arm's URDF, latched on robot_description as robot_state_publisher publishes it beside a real arm
        self.description_pub = publish_description(n, urdf_xml)

    # ------------------------------------------------------------------ inputs
    def _on_stream(self, msg) -> None:
        try:
            self.stream = self.context_conv.context_from_msg(msg)
        except DrgmmInputError:
            return
        self.stream_wall = time.monotonic()
        self.n_stream += 1

    def stream_age(self) -> float:
        """Age (s) of the last perceived context: from its stamp (the image it was measured in), else its
        arrival."""
        if self.stream is not None and self.stream.stamp > 0:
            return time.time() - self.stream.stamp
        return time.monotonic() - self.stream_wall

    @property
    def teach_robot(self) -> dict | None:
        """teach_node's latest status values once they name its robot (``robot_source``), else None."""
        values = self.commands.values
        return values if values is not None and "robot_source" in values else None

    def _on_truth(self, msg) -> None:
        try:
            new = self.context_conv.context_from_msg(msg).values
        except DrgmmInputError:
            return
        if self.truth is None or np.max(np.abs(new[:6] - self.truth[:6])) > 1e-9:
            self.scene += 1
            self.n_stream_at_scene = self.n_stream
        self.truth = np.array(new)

    # ------------------------------------------------------------------ waiting, calling
    def check(self) -> None:
        self.procs.check_alive()

    def timed_out(self, what: str, timeout: float) -> Exception:
        return RuntimeError(f"timed out after {timeout:.0f} s waiting for {what}; logs in {self.log_dir}")

    def wait_for(self, pred: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin until ``pred`` holds; a RuntimeError after ``timeout`` s."""
        self.wait(pred, what, timeout)

    def hold_until(self, pred: Callable[[], bool], q: np.ndarray, names: list[str], timeout: float,
                   what: str) -> None:
        """:meth:`wait_for` ``pred`` with the arm held still at ``q``: a tenth of a second of joint states between
        spins of at most a tenth of a second."""
        end = time.monotonic() + timeout
        hold = np.repeat(np.asarray(q, float)[None, :], max(1, int(round(0.1 * RATE))), axis=0)
        while not self.spin_until(pred, min(0.1, max(0.0, end - time.monotonic()))):
            if time.monotonic() >= end:
                raise self.timed_out(what, timeout)
            self.publish(hold, names)

    def trigger(self, service: str, timeout: float = 60.0) -> tuple[bool, str]:
        """Call teach_node's ``~/<service>`` (start, stop, save) once: (success, message), from the reply or, when
        DDS lost it, from the node's status of that call (:class:`drgmm_ros.command_calls.CommandCalls`)."""
        return self.commands.call(self, service, timeout)

    def set_label(self, label: int, timeout: float = 60.0) -> None:
        from rclpy.parameter import Parameter

        req = self.SetParameters.Request(parameters=[Parameter("label", value=int(label)).to_parameter_msg()])
        res = self.call(self.param_client, req, timeout=timeout, what=f"the answer of {TEACH_NODE}/set_parameters")
        if not all(r.successful for r in res.results):
            raise RuntimeError(f"teach_node refused label {label}: {res.results}")

    def wait_ready(self, timeout: float = 120.0, food: bool = True) -> None:
        """Wait for the nodes: a context and a truth, teach_node's services and robot, the food's subscribers (the
        camera and, with ``food``, the perception)."""
        self.wait_for(lambda: self.stream is not None and self.truth is not None, timeout,
                        "a context from perception_node and the camera's truth")
        self.wait_for(lambda: self.js_pub.get_subscription_count() > 0 and all(
            c.service_is_ready() for c in self.commands.clients.values())
            and self.food_pub.get_subscription_count() >= (2 if food else 1),
            timeout, "teach_node, camera_sim_node and perception_node to connect")
        self.wait_for(lambda: self.teach_robot is not None, timeout,
                        "teach_node's robot (from the URDF this teacher publishes on robot_description)")

    # ------------------------------------------------------------------ the arm
    def publish(self, positions: np.ndarray, names: list[str], spin_every: int = 10) -> None:
        """Publish the rows of ``positions`` as joint states, one per 1/RATE s of stamps, SPEEDUP times faster than
        real time."""
        wall0 = time.monotonic()
        for k, q in enumerate(positions):
            self.stamp += 1.0 / RATE
            msg = self.JointState(name=names, position=[float(v) for v in q])
            msg.header.stamp = self.time_conv.time_to_msg(self.stamp)
            self.js_pub.publish(msg)
            self.q = np.asarray(q, float)
            if k % spin_every == 0:
                self.spin(0.0)
            lag = wall0 + (k + 1) / (RATE * SPEEDUP) - time.monotonic()
            if lag > 0:
                time.sleep(lag)


def start_nodes(procs, out: Path, seed: int, task: str = "feeding", robot_file: Path | None = None) -> None:
    """camera_sim_node (scene sequence of ``seed``, :data:`CAMERA_RATE` fps), perception_node, teach_node (the
    task's robot file ``robot_file`` + teach.yaml, ``out_path`` = ``out`` replaced, :data:`N_STEPS` points); every
    one on ``task``."""
    from . import bringup

    on_task = ["-p", f"task:={task}"]
    overrides = {"camera_sim_node": ["-p", f"seed:={seed}", "-p", f"rate:={CAMERA_RATE!r}", *on_task],
                 "perception_node": on_task,
                 "teach_node": ["-p", f"out_path:={out}", "-p", "append:=false", "-p", f"n_steps:={N_STEPS}",
                                *on_task]}
    for spec in bringup.TEACH_NODES:
        procs.start(spec.name, spec.executable,
                    [*bringup.params_args(spec.executable, robot_file), *overrides[spec.executable]])


def named_path(robot, q: np.ndarray) -> np.ndarray:
    """(N, n) the columns of ``robot.joint_names`` of a joint path ``q`` (N, nq) in the model's order (an IK
    solution's), so that joint states name each value's joint."""
    from drgmm_core.robot.motion import MotionCheck

    index = MotionCheck(robot).q_index
    return np.asarray(q, float)[:, [index[name] for name in robot.joint_names]]


def perceived_truth(teacher: Teacher, what: str, index: int, timeout: float, also=lambda: True) -> np.ndarray:
    """The camera's truth of the current scene (a copy) once the perception has sent three contexts of it and
    ``also()`` holds; ``what`` names the wait in its timeout message."""
    n0 = max(teacher.n_stream, teacher.n_stream_at_scene)
    teacher.wait_for(lambda: teacher.n_stream >= n0 + 3 and teacher.truth is not None and also(), timeout,
                     f"a perceived {what} (demonstration {index + 1})")
    return teacher.truth.copy()


def teach_one(teacher: Teacher, index: int, food: str, robot, rng: np.random.Generator, timeout: float,
              max_tries: int = 3) -> dict[str, Any]:
    """Teach demonstration ``index`` (food ``food``) in the camera's current scene; returns its row."""
    from drgmm_core.experiments.feeding import demonstration
    from drgmm_core.tasks.feeding import FOOD_CODES, scene_from_context

    names = list(robot.joint_names)
    code = FOOD_CODES[food]
    teacher.food_pub.publish(teacher.std_conv.string_to_msg(food))
    teacher.set_label(code)
    truth = perceived_truth(teacher, f"context with {food}", index, timeout,
                            lambda: abs(teacher.stream.values[6] - code) < 1e-9 and abs(teacher.truth[6] - code) < 1e-9)
    scene, _ = scene_from_context(truth)  # the person sees where the plates and the head are
    _, ik = demonstration(scene, food, rng, N_STEPS, robot, return_ik=True)
    row = {"demo": index + 1, "food": food, "truth": truth.tolist(),
           **record_motion(teacher, named_path(robot, ik.q), names, rng, timeout, max_tries)}
    row["context_error_m"] = float(np.max(np.abs(np.asarray(row["context"])[:6] - truth[:6])))
    return row


def teach_one_peg(teacher: Teacher, index: int, robot, rng: np.random.Generator, timeout: float,
                  max_tries: int = 3) -> dict[str, Any]:
    """Teach peg demonstration ``index`` in the camera's current scene (labelled with its context component);
    returns its row."""
    from drgmm_core.tasks.peg import teacher as peg_teacher
    from drgmm_core.tasks.peg.scene import scene_from_context
    from drgmm_core.tasks.task_file import load_task

    names = list(robot.joint_names)
    truth = perceived_truth(teacher, "peg context", index, timeout)
    scene = scene_from_context(truth)  # the person sees where the hole is and how it turns
    peg = peg_teacher.make_task(0)
    label = peg_teacher.component_of(peg, truth)
    teacher.set_label(label)
    _, ik = peg_teacher.demonstration(scene, robot, rng, N_STEPS, peg)
    row = {"demo": index + 1, "label": label, "truth": truth.tolist(),
           **record_motion(teacher, named_path(robot, ik.q), names, rng, timeout, max_tries)}
    # s1 and s2 are angles: an axis read across +-pi is a small error (entry_errors wraps it)
    row["context_error_rad"] = max(entry_errors(load_task("peg"), row["context"], truth).values())
    return row


def teach_one_task(teacher: Teacher, index: int, task, robot, rng: np.random.Generator, timeout: float,
                   max_tries: int = 3) -> dict[str, Any]:
    """Teach demonstration ``index`` of a task file's ``teach`` section in the camera's current scene (no label);
    returns its row."""
    from drgmm_core.sim import teacher as sim_teacher
    from drgmm_core.sim.task_scene import scene_from_context

    names = list(robot.joint_names)
    truth = perceived_truth(teacher, f"{task.name} context", index, timeout)
    scene = scene_from_context(task, truth)  # the person sees where the tags are (camera_sim_node's table_z 0)
    _, ik = sim_teacher.demonstration(task, scene, robot, rng, N_STEPS)
    row = {"demo": index + 1, "truth": truth.tolist(),
           **record_motion(teacher, named_path(robot, ik.q), names, rng, timeout, max_tries,
                           task.teach.duration or DURATION_RANGE)}
    row["context_errors"] = entry_errors(task, row["context"], truth)
    return row


def record_motion(teacher: Teacher, q_phase: np.ndarray, names: list[str], rng: np.random.Generator,
                  timeout: float, max_tries: int = 3, duration_range: tuple[float, float] = DURATION_RANGE
                  ) -> dict[str, Any]:
    """One demonstration's recording: the arm to the motion's start (not recorded), ``~/start`` on a fresh
    perception, the motion with human timing (:func:`human_joint_path`), ``~/stop``; again (a new timing) when
    teach_node refuses it, up to ``max_tries`` times. Returns the row's fields: attempts, ok, message, context (the
    perceived one at the start), duration_s, pauses_s."""
    out: dict[str, Any] = {}
    for attempt in range(max_tries):
        times, Q, (m0, m1) = human_joint_path(q_phase, rng, duration_range=duration_range)
        if teacher.q is not None:  # back home (or to this demonstration's start), not recorded
            teacher.publish(return_path(teacher.q, Q[0]), names)
        teacher.publish(np.repeat(Q[:1], int(round(0.3 * RATE)), axis=0), names)  # ~/start 0.3 s into the pause
        # a context observed in the last half second, by its stamp as teach_node measures it (the node takes the
        # latest one, max_context_age old at most): a context that arrives late on a loaded machine is not fresh;
        # meanwhile the arm is held still and its joint states keep coming, as a real arm's do (teach_node's
        # ~/start wants one within max_joint_state_age)
        teacher.hold_until(lambda: teacher.stream_age() < 0.5, Q[0], names, timeout, "a fresh perception")
        perceived = np.array(teacher.stream.values)
        ok, msg = teacher.trigger("start")
        if ok:
            teacher.publish(Q, names)
            ok, msg = teacher.trigger("stop")
        out = {"attempts": attempt + 1, "ok": ok, "message": msg, "context": perceived.tolist(),
               "duration_s": float(m1 - m0), "pauses_s": [float(m0), float(times[-1] - m1)]}
        if ok:
            break
    return out


def run_teach_sim(n_demos: int = 40, out: Path = Path("build/teach/demos.npz"), seed: int = 0,
                  timeout: float = 120.0, progress: bool = True, task: str = "feeding") -> dict[str, Any]:
    """Teach ``n_demos`` demonstrations (module docstring) of ``task`` (feeding, peg, or a task file with scene and
    teach sections) into ``out``; returns the summary: n_demos (kept and saved), rows (one per demonstration), the
    save's message, wall seconds, the nodes' exit codes. The caller configures the process (:func:`cmd_teach_sim`
    does)."""
    from tqdm import tqdm

    from .bringup import ROBOT_FILE, robot_from_params_file, sim_task
    from .demo import Processes
    from .resources import params_file

    taught = sim_task(task, "teach-sim", ("scene", "teach"), params_file(ROBOT_FILE.removesuffix(".yaml")).parent)
    kind, task, declared = taught.kind, taught.arg, taught.task

    out = Path(out).resolve()
    log_dir = out.parent / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    from .bringup import TEACH_NODES, params_args

    for spec in TEACH_NODES:  # every params file found before a process starts
        params_args(spec.executable, taught.robot_file)
    robot, urdf_xml = robot_from_params_file(taught.robot_file)  # the arm the nodes are given
    rng = np.random.default_rng([seed, 10])
    layout_rng = np.random.default_rng([seed, 11])  # the layouts the teacher arranges
    procs = Processes(log_dir)
    teacher = Teacher(procs, log_dir, urdf_xml)
    rows: list[dict[str, Any]] = []
    t0 = time.monotonic()
    saved = (False, "not saved")
    try:
        start_nodes(procs, out, seed, task, taught.robot_file)
        teacher.wait_ready(timeout, food=kind == "feeding")
        bar = tqdm(range(n_demos), desc="demonstrations", unit="demo", file=sys.stderr, disable=not progress)
        for i in bar:
            if kind != "feeding":
                if kind == "peg":
                    rows.append(teach_one_peg(teacher, i, robot, rng, timeout))
                    bar.set_postfix(kept=sum(r["ok"] for r in rows), err_rad=f"{rows[-1]['context_error_rad']:.3f}")
                else:
                    rows.append(teach_one_task(teacher, i, declared, robot, rng, timeout))
                    bar.set_postfix(kept=sum(r["ok"] for r in rows),
                                    err=format_entry_errors(rows[-1]["context_errors"], entry_units(declared)))
                if i + 1 < n_demos:  # the camera's next scene
                    scene = teacher.scene
                    teacher.next_pub.publish(teacher.std_conv.empty_to_msg())
                    teacher.wait_for(lambda: teacher.scene > scene, timeout, "the next scene")
                continue
            rows.append(teach_one(teacher, i, ("soup", "apple")[i % 2], robot, rng, timeout))
            bar.set_postfix(kept=sum(r["ok"] for r in rows), err_mm=f"{1000 * rows[-1]['context_error_m']:.1f}")
            if i + 1 < n_demos:  # the next scene: the teacher arranges one unlike those taught
                from drgmm_core.tasks.feeding import CONTEXT_NAMES, scene_from_context

                taught = [scene_from_context(np.asarray(r["truth"]))[0] for r in rows if r["ok"]]
                layout = next_layout(taught, layout_rng)
                scene = teacher.scene
                teacher.arrange_pub.publish(teacher.context_conv.context_to_msg(layout.context(1), CONTEXT_NAMES))
                teacher.wait_for(lambda: teacher.scene > scene, timeout, "the arranged scene")
        saved = teacher.trigger("save")
    finally:
        codes = procs.stop()
        teacher.close()
    kept = sum(r["ok"] for r in rows)
    res = {"task": task, "kind": kind, "n_demos": kept if saved[0] else 0, "requested": n_demos, "out": str(out),
           "saved": saved[0], "save_message": saved[1], "wall_s": time.monotonic() - t0, "exit_codes": codes,
           "rows": rows}
    if kind == "file":  # a task file's entries each in its own unit (metres and radians never in one max)
        res["context_errors"] = entry_error_summary(entry_units(declared),
                                                    [r["context_errors"] for r in rows if r["ok"]])
        return res
    unit = {"peg": "_rad", "feeding": "_m"}[kind]
    errs = [r[f"context_error{unit}"] for r in rows if r["ok"]]
    res[f"context_error_max{unit}"] = max(errs) if errs else None
    res[f"context_error_median{unit}"] = float(np.median(errs)) if errs else None
    return res


def cmd_teach_sim(args: argparse.Namespace) -> int:
    """``drgmm teach-sim`` (args: demos, out, seed, json): run the simulated teaching, print the summary (JSON with
    ``--json``); 0 when every demonstration was kept and saved, 1 otherwise."""
    from . import env

    env.configure()
    task = str(getattr(args, "task", "feeding"))
    res = run_teach_sim(int(args.demos), Path(args.out), int(args.seed), progress=not args.json, task=task)
    if args.json:
        print(json.dumps(res, indent=1))
    elif res["kind"] == "file":
        units = {n: e["unit"] for n, e in res["context_errors"].items()}
        for r in res["rows"]:
            within = format_entry_errors(r["context_errors"], units)
            print(f"demo {r['demo']} {r['message']} (perceived within {within})")
        worst = {n: e["max"] or 0.0 for n, e in res["context_errors"].items()}
        print(f"{res['save_message']} ({res['wall_s']:.0f} s; contexts within {format_entry_errors(worst, units)} "
              "of the scenes)")
        if res["saved"]:
            print(f"next: drgmm fit {res['out']} -o model.npz")
    elif res["kind"] == "peg":
        for r in res["rows"]:
            print(f"component {r['label']} {r['message']} (perceived within {r['context_error_rad']:.4f} rad)")
        print(f"{res['save_message']} ({res['wall_s']:.0f} s; contexts within "
              f"{res['context_error_max_rad'] or 0:.4f} rad of the scenes)")
        if res["saved"]:
            print(f"next: drgmm fit {res['out']} -o peg_model.npz")
    else:
        for r in res["rows"]:
            print(f"{r['food']:5s} {r['message']} (perceived within {1000 * r['context_error_m']:.1f} mm)")
        med, worst = res["context_error_median_m"], res["context_error_max_m"]
        print(f"{res['save_message']} ({res['wall_s']:.0f} s; contexts within {1000 * (worst or 0):.1f} mm of the "
              f"scenes, median {1000 * (med or 0):.2f} mm)")
        if res["saved"]:
            print(f"next: drgmm fit {res['out']} -o model.npz --n-basis 15 --rho 0.998")
    return 0 if res["saved"] and res["n_demos"] == res["requested"] else 1
