"""Latency of the policy node: context -> published joint trajectory (Panda, 100 waypoints, mean mode).

Run:  .venv/bin/python benchmarks/bench_policy.py [--n 200] [--model models/feeding.npz] [--domain 42]

Three figures, each p50 / p90 over ``--n`` requests (random feeding scenes, both foods) after a warm-up:

1. core: ``drgmm_core.robot.policy.Policy.act`` (GMR + selection + decoding + IK + timing), with its breakdown;
   then the same requests from a current joint state (``current=JointState``: the IK seeded from it, an approach
   segment before the motion), and the ratio of the two p50s;
2. in-process: a ``PolicyNode`` in this process, its context callback called with a ``drgmm_interfaces/Context``;
   measured from the callback's entry to the return of the trajectory ``publish`` (the whole callback, with the
   rollout and status messages, is printed too);
3. across processes: ``policy_node`` as its own process (the console script), this process publishing each
   context and timing the arrival of the trajectory in its subscription callback (one request at a time), over
   DDS on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the project's Fast DDS profile) in a domain of its
   own (``--domain``, default: a random one in 1..101).

Targets (issue 4): in-process p50 <= 10 ms, across processes p50 <= 15 ms; the script prints PASS / FAIL lines and
always exits 0. Changes its process (``main``, the entry point): BLAS runs on one thread
(``drgmm_core.threads.configure_blas(1)``: the BLAS environment variables, inherited by the ``policy_node`` child,
and threadpoolctl for the libraries already loaded), ``ROS_DOMAIN_ID`` is ``--domain`` and DDS stays on loopback
(``drgmm_ros.env.configure``). The model is ``--model``, else the shipped ``models/feeding.npz``, else a feeding
model fitted here (as ``drgmm_core.experiments.feeding.run`` does) into a temporary directory.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from drgmm_core.threads import blas_report, configure_blas  # noqa: E402

TARGET_IN_PROCESS_MS = 10.0
TARGET_ACROSS_MS = 15.0
WARMUP = 10  # untimed requests before each measurement


def pct(ts) -> str:
    """p50 and p90 of the durations ``ts`` (seconds) in milliseconds, and their number."""
    a = 1e3 * np.asarray(ts, float)
    return f"p50 {np.median(a):6.2f} ms   p90 {np.percentile(a, 90):6.2f} ms   (n = {len(a)})"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="requests per measurement (default 200)")
    ap.add_argument("--model", help="model file (default: models/feeding.npz, else one fitted here)")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("DRGMM_BENCH_DOMAIN", "0")) or
                    random.Random(os.getpid() ^ int(time.time())).randrange(1, 102),
                    help="ROS_DOMAIN_ID of the benchmark (default: a random one in 1..101)")
    return ap.parse_args(argv)


def configure_process(domain: int):
    """What a benchmark entry point sets before ROS: one BLAS thread (drgmm_core.threads; inherited by the node
    processes it starts), its own DDS domain, loopback DDS (drgmm_ros.env); returns rclpy, imported after that."""
    configure_blas(1)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    from drgmm_ros import env

    env.configure()  # before rclpy
    import rclpy

    return rclpy


def get_model(arg: str | None, tmp: Path) -> Path:
    """The model file: ``arg``, else the shipped feeding model, else one fitted into ``tmp``."""
    if arg:
        return Path(arg).resolve()
    shipped = REPO / "models" / "feeding.npz"
    if shipped.is_file():
        return shipped
    from drgmm_core.experiments import feeding as F
    from drgmm_core.model import DrGmmModel

    print("models/feeding.npz not found: fitting the feeding model (20 demos per food, seed 0) ...", flush=True)
    path = tmp / "feeding.npz"
    DrGmmModel(n_basis=15, rho=F.RHO, seed=0).fit(F.make_feeding_demos(20, seed=0)).save(path)
    return path


def feeding_contexts(n: int) -> list[np.ndarray]:
    """``n`` contexts of random feeding scenes (``default_rng(0)``), the food alternating soup, apple."""
    from drgmm_core.experiments.learning_demo import alternating_food
    from drgmm_core.tasks.feeding import random_scene

    rng = np.random.default_rng(0)
    return [random_scene(rng).context(alternating_food(i)) for i in range(n)]


# ------------------------------------------------------------------------------------------------ 1. core
def bench_core(model_path: Path, contexts: list[np.ndarray], names: list[str]) -> tuple[list[float], list]:
    """Time ``Policy.act`` on each context, without and with a current joint state, and print the figures; returns
    the durations of the requests acted on without one (s) and the contexts acted on (the ones the node
    measurements use)."""
    from drgmm_core.model import DrGmmModel
    from drgmm_core.robot.policy import JointState, Policy
    from drgmm_core.tasks.feeding import feeding_robot

    robot = feeding_robot()
    policy = Policy(DrGmmModel.load(model_path), robot)
    for c in contexts[:WARMUP]:
        policy.act(c)
    print()
    ts = time_core(policy, contexts, names, None, "1. core Policy.act:                 ")
    here = JointState(robot.joint_names, robot.q_home + 0.2)  # the arm 0.2 rad from home in every joint
    with_state = time_core(policy, contexts, names, here, "   from a current joint state:      ")
    print(f"   ratio of the p50s, from a joint state / without: {np.median(with_state) / np.median(ts):.2f}")
    return ts, [c for c in contexts if policy.act(c).ok]


def time_core(policy, contexts: list[np.ndarray], names: list[str], current, label: str) -> list[float]:
    """Time ``policy.act(c, names, current=current)`` on each context; prints the figures with the breakdown and
    returns the durations (s) of the requests acted on."""
    ts, parts, no_action = [], {"condition_ms": [], "decode_ms": [], "ik_ms": [], "timing_ms": []}, {}
    for c in contexts:
        t = time.perf_counter()
        r = policy.act(c, names, current=current)
        dt = time.perf_counter() - t
        if r.ok:
            ts.append(dt)
            for k in parts:
                parts[k].append(r.timings[k])
        else:
            no_action[r.reason] = no_action.get(r.reason, 0) + 1
    print(f"{label}{pct(ts)}")
    print("   breakdown (median): " + ", ".join(f"{k[:-3]} {np.median(v):.2f} ms" for k, v in parts.items()))
    if no_action:
        print(f"   no action (not timed): {no_action}")
    return ts


# ------------------------------------------------------------------------------------------ 2. in-process node
def serve_now(node, msg):
    """The request a ``PolicyNode``'s context callback starts for ``msg`` (``act_on_context`` plan, the default),
    run to its end in this thread: the message conversion, then ``_serve`` (plan, trajectory message, its publish
    on ``~/planned_trajectory`` with the planned path, status, log line). A plan-only request never waits, so one
    ``send`` completes it."""
    from drgmm_core.robot.acting import ActGoal
    from drgmm_ros.conversions import context as context_conv

    coro = node._serve(ActGoal(context_conv.context_from_msg(msg, check=False), "", False), "bench", None)
    try:
        coro.send(None)
    except StopIteration as done:
        return done.value[0]
    coro.close()
    raise RuntimeError("the plan-only request waited")


def bench_in_process(msgs: list) -> list[float]:
    """Run the node's request for each context message in this process (a configured and activated
    ``PolicyNode``, rclpy initialised with the model parameter); prints the figures and returns the durations from
    the request's start to the trajectory publish (s)."""
    from drgmm_ros.policy_node import make_node

    node = make_node()  # autostart: configured and active
    pub_times: list[float] = []
    real_publish = node.plan_pub.publish

    def timed_publish(msg):
        real_publish(msg)
        pub_times.append(time.perf_counter())

    node.plan_pub.publish = timed_publish
    for m in msgs[:WARMUP]:
        serve_now(node, m)
    to_pub, whole = [], []
    for m in msgs:
        t = time.perf_counter()
        result = serve_now(node, m)
        t_end = time.perf_counter()
        if not result.acted:
            raise RuntimeError(f"the node did not act: {result.reason}: {result.message}")
        to_pub.append(pub_times[-1] - t)
        whole.append(t_end - t)
    print(f"2. in-process, to trajectory publish: {pct(to_pub)}")
    print(f"   whole request (+ planned path, status): {pct(whole)}")
    node.destroy_node()
    return to_pub


# ---------------------------------------------------------------------------------------- 3. across processes
def start_policy_node(model_path: Path, domain: int, log) -> subprocess.Popen:
    """``policy_node`` (the console script, else ``python -m``) as its own process: loopback DDS, ``domain``, this
    process's environment (one BLAS thread), output to the open file ``log``."""
    from drgmm_ros import env

    exe = Path(sys.executable).parent / "policy_node"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "drgmm_ros.policy_node"]
    child_env = env.loopback_env()
    child_env["ROS_DOMAIN_ID"] = str(domain)
    return subprocess.Popen(cmd + ["--ros-args", "-p", f"model_path:={model_path}"], env=child_env, stdout=log,
                            stderr=subprocess.STDOUT)


def spin_until(probe, done: Callable[[], bool], timeout: float, failed: Callable[[], str | None],
               what: str) -> None:
    """Spin ``probe`` until ``done()``; RuntimeError after ``timeout`` s or when ``failed()`` returns a reason."""
    import rclpy

    end = time.monotonic() + timeout
    while not done():
        reason = failed()
        if reason is not None or time.monotonic() > end:
            raise RuntimeError(f"{what}: {reason or f'not within {timeout:g} s'}")
        rclpy.spin_once(probe, timeout_sec=0.05)


def first_trajectory(probe, pub, msg, arrivals: list[float], failed: Callable[[], str | None]) -> None:
    """Resend ``msg`` until a trajectory arrives, then let any late duplicate drain (0.5 s without arrivals).

    The first trajectories can be lost while the node's writer has not yet matched our reader (the reader side
    matches first)."""
    import rclpy

    end = time.monotonic() + 60
    while not arrivals:
        if failed() is not None or time.monotonic() > end:
            raise RuntimeError(f"no trajectory: {failed() or 'not within 60 s'}")
        pub.publish(msg)
        t_resend = time.monotonic() + 1.0
        while not arrivals and time.monotonic() < t_resend:
            rclpy.spin_once(probe, timeout_sec=0.05)
    quiet = time.monotonic() + 0.5
    while time.monotonic() < quiet:
        n0 = len(arrivals)
        rclpy.spin_once(probe, timeout_sec=0.05)
        if len(arrivals) > n0:
            quiet = time.monotonic() + 0.5


def time_requests(probe, pub, msgs: list, arrivals: list[float], failed: Callable[[], str | None]) -> list[float]:
    """Publish each message (after ``WARMUP`` untimed ones) and wait for its trajectory; returns the durations
    from the publish to the arrival in the subscription callback (s)."""
    across = []
    for k, m in enumerate(msgs[:WARMUP] + msgs):
        n0 = len(arrivals)
        t = time.perf_counter()
        pub.publish(m)
        spin_until(probe, lambda: len(arrivals) > n0, 10.0, failed, "no trajectory")
        if k >= WARMUP:
            across.append(arrivals[-1] - t)
    return across


def bench_across(model_path: Path, msgs: list, domain: int, log_path: Path) -> list[float] | None:
    """Time context -> trajectory against a ``policy_node`` process; prints the figures and returns the durations
    (s), or None when the node did not answer (the reason is printed; its log is ``log_path``)."""
    import rclpy
    from trajectory_msgs.msg import JointTrajectory

    from drgmm_ros.conversions import context as context_conv
    from drgmm_ros.node_utils import reliable_qos

    log = open(log_path, "w")
    proc = start_policy_node(model_path, domain, log)
    probe = rclpy.create_node("bench_policy_probe")
    arrivals: list[float] = []
    sub = probe.create_subscription(JointTrajectory, "/policy_node/planned_trajectory",
                                    lambda m: arrivals.append(time.perf_counter()), reliable_qos())
    pub = probe.create_publisher(context_conv.Context, "/drgmm/context", reliable_qos())

    def failed() -> str | None:
        return None if proc.poll() is None else f"policy_node exited: {log_path.read_text()}"

    try:
        spin_until(probe, lambda: bool(pub.get_subscription_count() and sub.get_publisher_count()), 60.0, failed,
                   "policy_node did not come up")
        first_trajectory(probe, pub, msgs[0], arrivals, failed)
        across = time_requests(probe, pub, msgs, arrivals, failed)
        print(f"3. across processes (DDS loopback):   {pct(across)}")
        return across
    except RuntimeError as exc:
        print(f"3. across processes: FAILED ({exc})")
        return None
    finally:
        proc.send_signal(2)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
        probe.destroy_node()
        log.close()


# ------------------------------------------------------------------------------------------------------ main
def report_targets(results: dict[str, Any]) -> None:
    """The PASS / FAIL lines of the targets."""
    print()
    for key, target, label in (("in_process", TARGET_IN_PROCESS_MS, "in-process p50"),
                               ("across", TARGET_ACROSS_MS, "across processes p50")):
        if results.get(key) is not None:
            p50 = 1e3 * float(np.median(results[key]))
            print(f"{'PASS' if p50 <= target else 'FAIL'}  {label} {p50:.2f} ms <= {target:g} ms")
        else:
            print(f"FAIL  {label}: not measured")


def main(argv: list[str] | None = None) -> int:
    """Run the three measurements (module docstring) and print them; always returns 0."""
    a = parse_args(argv)
    rclpy = configure_process(a.domain)

    from drgmm_core.tasks.feeding import CONTEXT_NAMES
    from drgmm_ros.conversions import context as context_conv

    tmp = Path(tempfile.mkdtemp(prefix="bench_policy_"))
    model_path = get_model(a.model, tmp)
    names = list(CONTEXT_NAMES)
    print(f"policy node latency — model {model_path}, Panda (7 joints, spoon frame), 100 waypoints, mean mode")
    print(f"BLAS on 1 thread (configure_blas(1)): OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, "
          + ", ".join(f"{b['internal_api']} num_threads={b['num_threads']}" for b in blas_report())
          + f"; python {sys.version.split()[0]}, {os.cpu_count()} CPUs; ROS_DOMAIN_ID={a.domain}")
    results: dict[str, Any] = {}
    results["core"], ok_contexts = bench_core(model_path, feeding_contexts(a.n), names)
    msgs = [context_conv.context_to_msg(c, names) for c in ok_contexts]
    rclpy.init(args=["bench_policy", "--ros-args", "-p", f"model_path:={model_path}"])
    try:
        results["in_process"] = bench_in_process(msgs)
        results["across"] = bench_across(model_path, msgs, a.domain, tmp / "policy_node.log")
    finally:
        rclpy.try_shutdown()
    if results["across"] is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        print(f"(policy_node's log: {tmp / 'policy_node.log'})")
    report_targets(results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
