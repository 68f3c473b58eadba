"""Latency of an Act goal across processes: plan-only goal sent -> result received, beside context -> trajectory.

Run:  .venv/bin/python benchmarks/bench_act.py [--n 200] [--model models/feeding.npz] [--domain 42]

Two ``policy_node`` processes (the console script) run at the same time, each in a namespace of its own, both with
the bring-up parameters (``ros2_ws/src/drgmm_bringup/config/robot.yaml`` then ``policy.yaml``: Panda, spoon frame,
100 waypoints, mean mode) and the shipped feeding model (``--model``):

* ``/act_bench/policy_node`` with ``act_on_context:=off``: this process sends it ``drgmm_interfaces/action/Act``
  goals with ``execute: false`` (plan only) and a context of a held-out feeding scene each, one goal at a time, and
  times the goal's ``send_goal_async`` to the arrival of its result (the goal request, the acceptance, the result
  request and the result: the whole action protocol);
* ``/ctx_bench/policy_node`` with ``act_on_context:=plan`` (the peer, what ``benchmarks/bench_policy.py`` measures
  as "across processes"): this process publishes each context on ``drgmm/context`` and times the arrival of the
  plan it produces on ``~/planned_trajectory`` (the message an executing request sends to the arm).

The two are measured in alternation (one goal, then one context, ...) after ``WARMUP`` untimed requests of each,
so that a burst of load from another process hits both sides of a pair; printed are p50 / p99 of each, the ratio
of the p50s, the median of the per-pair ratios, the fraction of the goals acted on and the no-action reasons
(a pair whose goal was not acted on is not timed). Held-out scenes: ``random_scene`` draws of
``default_rng(4242)``, the seed of ``drgmm_core.experiments.learning_demo.greedy_evaluation``, the food alternating.

Changes its process (``main``): BLAS on one thread (``drgmm_core.threads.configure_blas(1)``, inherited by the
children), ``ROS_DOMAIN_ID`` = ``--domain`` and loopback DDS (``drgmm_ros.env.configure``). Always exits 0.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_policy import configure_process, first_trajectory, get_model, spin_until  # noqa: E402

from drgmm_core.threads import blas_report  # noqa: E402

WARMUP = 10  # untimed requests of each kind
HELD_OUT_SEED = 4242
CONFIG = REPO / "ros2_ws" / "src" / "drgmm_bringup" / "config"
ACT_NS, CTX_NS = "/act_bench", "/ctx_bench"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="timed goals (and contexts) (default 200)")
    ap.add_argument("--model", help="model file (default: models/feeding.npz, else one fitted here)")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("DRGMM_BENCH_DOMAIN", "0")) or
                    (os.getpid() ^ int(time.time())) % 101 + 1,
                    help="ROS_DOMAIN_ID of the benchmark (default: a pseudo-random one in 1..101)")
    return ap.parse_args(argv)


def held_out_contexts(n: int) -> list[np.ndarray]:
    """``n`` contexts of held-out feeding scenes (``default_rng(HELD_OUT_SEED)``), the food alternating."""
    from drgmm_core.experiments.learning_demo import alternating_food
    from drgmm_core.tasks.feeding import random_scene

    rng = np.random.default_rng(HELD_OUT_SEED)
    return [random_scene(rng).context(alternating_food(i)) for i in range(n)]


def stats(ts: list[float]) -> str:
    """p50 and p99 of the durations ``ts`` (s) in ms, and their number."""
    a = 1e3 * np.asarray(ts, float)
    return f"p50 {np.median(a):6.2f} ms   p99 {np.percentile(a, 99):6.2f} ms   (n = {len(a)})"


def start_node(namespace: str, model_path: Path, act_on_context: bool, domain: int, log) -> subprocess.Popen:
    """``policy_node`` in ``namespace`` as its own process: the bring-up params files, ``model_path``,
    ``act_on_context``; loopback DDS in ``domain``, this process's environment (one BLAS thread); output to
    ``log``."""
    from drgmm_ros import env

    exe = Path(sys.executable).parent / "policy_node"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "drgmm_ros.policy_node"]
    child_env = env.loopback_env()
    child_env["ROS_DOMAIN_ID"] = str(domain)
    args = ["--ros-args", "-r", f"__ns:={namespace}", "--params-file", str(CONFIG / "robot.yaml"),
            "--params-file", str(CONFIG / "policy.yaml"), "-p", f"model_path:={model_path}",
            "-p", f"act_on_context:={'plan' if act_on_context else 'off'}"]
    return subprocess.Popen(cmd + args, env=child_env, stdout=log, stderr=subprocess.STDOUT)


def send_goal(probe, client, goal_msg, failed: Callable[[], str | None]) -> tuple[float, Any]:
    """Send one Act goal and wait for its result; returns the time from the send to the result's arrival (s) and
    the result (:class:`drgmm_core.robot.acting.ActResult`). RuntimeError when the goal is rejected or no answer
    comes within 30 s."""
    from drgmm_ros.conversions import act as act_conv

    done: list[float] = []
    t = time.perf_counter()
    sent = client.send_goal_async(goal_msg)
    spin_until(probe, sent.done, 30.0, failed, "no answer to the goal")
    handle = sent.result()
    if not handle.accepted:
        raise RuntimeError("goal rejected (node not active, or busy)")
    future = handle.get_result_async()
    future.add_done_callback(lambda f: done.append(time.perf_counter()))
    spin_until(probe, lambda: bool(done), 30.0, failed, "no result")
    return done[0] - t, act_conv.act_result_from_msg(future.result().result)


def publish_context(probe, pub, msg, arrivals: list[float], failed: Callable[[], str | None]) -> float:
    """Publish one context and wait for its trajectory; returns the time from the publish to the arrival (s)."""
    n0 = len(arrivals)
    t = time.perf_counter()
    pub.publish(msg)
    spin_until(probe, lambda: len(arrivals) > n0, 30.0, failed, "no trajectory")
    return arrivals[-1] - t


def goal_of(probe, c: np.ndarray):
    """The plan-only Act goal message of the context values ``c`` (feeding names, stamped now)."""
    from drgmm_core.robot.acting import ActGoal
    from drgmm_core.robot.context import Context
    from drgmm_core.tasks.feeding import CONTEXT_NAMES

    from drgmm_ros.conversions import act as act_conv

    stamp = probe.get_clock().now().nanoseconds * 1e-9
    return act_conv.act_goal_to_msg(ActGoal(Context(c, tuple(CONTEXT_NAMES), stamp), "", False))


def first_acted(probe, client, contexts: list[np.ndarray], failed: Callable[[], str | None]) -> np.ndarray:
    """The first context the Act node acts on (its goals untimed); RuntimeError when it acts on none."""
    for c in contexts:
        if send_goal(probe, client, goal_of(probe, c), failed)[1].acted:
            return c
    raise RuntimeError("the policy acted on none of the contexts")


def run_pairs(probe, client, pub, contexts: list[np.ndarray], arrivals: list[float],
              failed: Callable[[], str | None]) -> dict[str, Any]:
    """One goal, then one context, for each context (the first ``WARMUP`` untimed); returns the durations of the
    pairs whose goal was acted on (``act``, ``ctx``, s), the number of goals timed and the no-action reasons."""
    from drgmm_core.tasks.feeding import CONTEXT_NAMES

    from drgmm_ros.conversions import context as context_conv

    names = list(CONTEXT_NAMES)
    out: dict[str, Any] = {"act": [], "ctx": [], "goals": 0, "reasons": {}}
    for k, c in enumerate(list(contexts[:WARMUP]) + list(contexts)):
        dt_act, result = send_goal(probe, client, goal_of(probe, c), failed)
        if not result.acted:  # the context node would not act either: no trajectory to wait for
            if k >= WARMUP:
                out["goals"] += 1
                out["reasons"][result.reason] = out["reasons"].get(result.reason, 0) + 1
            continue
        dt_ctx = publish_context(probe, pub, context_conv.context_to_msg(c, names), arrivals, failed)
        if k >= WARMUP:
            out["goals"] += 1
            out["act"].append(dt_act)
            out["ctx"].append(dt_ctx)
    return out


def report(r: dict[str, Any]) -> None:
    """Print the table of one run of :func:`run_pairs`."""
    act, ctx = np.asarray(r["act"]), np.asarray(r["ctx"])
    n_acted = len(act)
    print(f"Act goal, plan only (sent -> result):  {stats(act)}")
    print(f"context topic -> trajectory (peer):    {stats(ctx)}")
    if n_acted:
        print(f"ratio of the p50s, Act / context:      {np.median(act) / np.median(ctx):.2f}")
        print(f"median of the per-pair ratios:         {np.median(act / ctx):.2f}")
        print(f"ratio of the p99s, Act / context:      {np.percentile(act, 99) / np.percentile(ctx, 99):.2f}")
    print(f"goals acted on: {n_acted}/{r['goals']} ({100 * n_acted / max(r['goals'], 1):.1f} %); "
          f"no-action reasons: {r['reasons'] or 'none'}")


def bench(model_path: Path, contexts: list[np.ndarray], domain: int, tmp: Path) -> None:
    """Start the two nodes, wait for them, measure (:func:`run_pairs`) and print; stops the nodes."""
    import rclpy
    from rclpy.action import ActionClient
    from trajectory_msgs.msg import JointTrajectory

    from drgmm_ros.conversions import act as act_conv, context as context_conv
    from drgmm_ros.node_utils import reliable_qos

    logs = {ns: open(tmp / f"policy_node{ns.replace('/', '_')}.log", "w") for ns in (ACT_NS, CTX_NS)}
    procs = {ACT_NS: start_node(ACT_NS, model_path, False, domain, logs[ACT_NS]),
             CTX_NS: start_node(CTX_NS, model_path, True, domain, logs[CTX_NS])}
    probe = rclpy.create_node("bench_act_probe")
    client = ActionClient(probe, act_conv.Act, f"{ACT_NS}/policy_node/act")
    arrivals: list[float] = []
    sub = probe.create_subscription(JointTrajectory, f"{CTX_NS}/policy_node/planned_trajectory",
                                    lambda m: arrivals.append(time.perf_counter()), reliable_qos())
    pub = probe.create_publisher(context_conv.Context, f"{CTX_NS}/drgmm/context", reliable_qos())

    def failed() -> str | None:
        dead = [ns for ns, p in procs.items() if p.poll() is not None]
        return f"policy_node {dead} exited (logs in {tmp})" if dead else None

    try:
        spin_until(probe, lambda: client.server_is_ready() and bool(pub.get_subscription_count()
                                                                     and sub.get_publisher_count()),
                   90.0, failed, "the policy nodes did not come up")
        first = first_acted(probe, client, contexts, failed)
        first_trajectory(probe, pub, context_conv.context_to_msg(first, []), arrivals, failed)
        report(run_pairs(probe, client, pub, contexts, arrivals, failed))
    except RuntimeError as exc:
        print(f"FAILED: {exc} (logs in {tmp})")
    finally:
        for p in procs.values():
            p.send_signal(2)
        for p in procs.values():
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
        client.destroy()
        probe.destroy_node()
        for f in logs.values():
            f.close()


def main(argv: list[str] | None = None) -> int:
    """Run the measurement (module docstring) and print it; always returns 0."""
    a = parse_args(argv)
    rclpy = configure_process(a.domain)

    tmp = Path(tempfile.mkdtemp(prefix="bench_act_"))
    model_path = get_model(a.model, tmp)
    print(f"Act latency across processes — model {model_path}, params {CONFIG.relative_to(REPO)}/robot.yaml + "
          f"policy.yaml, plan only (execute false), {a.n} held-out feeding scenes (seed {HELD_OUT_SEED})")
    print(f"BLAS on 1 thread (configure_blas(1)): "
          + ", ".join(f"{b['internal_api']} num_threads={b['num_threads']}" for b in blas_report())
          + f"; python {sys.version.split()[0]}, {os.cpu_count()} CPUs, load average "
          + " ".join(f"{x:.1f}" for x in os.getloadavg()) + f"; ROS_DOMAIN_ID={a.domain}")
    rclpy.init(args=["bench_act"])
    try:
        bench(model_path, held_out_contexts(a.n), a.domain, tmp)
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
