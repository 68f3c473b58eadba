"""Latency of the policy node: context -> published joint trajectory (Panda, 100 waypoints, mean mode).

Run:  .venv/bin/python benchmarks/bench_policy.py [--n 200] [--model models/feeding.npz] [--domain 42]

Three figures, each p50 / p90 over ``--n`` requests (random feeding scenes, both foods) after a warm-up:

1. core: ``drgmm_core.robot.policy.Policy.act`` (GMR + selection + decoding + IK), with its breakdown;
2. in-process: a ``PolicyNode`` in this process, its context callback called with a ``Float64MultiArray``;
   measured from the callback's entry to the return of the trajectory ``publish`` (the whole callback, with the
   rollout and status messages, is printed too);
3. across processes: ``policy_node`` as its own process (the console script), this process publishing each
   context and timing the arrival of the trajectory in its subscription callback (one request at a time), over
   DDS on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the project's Fast DDS profile) in a domain of its
   own (``--domain``, default: a random one in 1..101).

Targets (issue 4): in-process p50 <= 10 ms, across processes p50 <= 15 ms. BLAS is pinned to one thread (the
environment variables before numpy is imported, and threadpoolctl); the script says so and always exits 0.
The model is ``--model``, else the shipped ``models/feeding.npz``, else a feeding model fitted here (as
``drgmm_core.experiments.feeding.run`` does) into a temporary directory.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import random  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

TARGET_IN_PROCESS_MS = 10.0
TARGET_ACROSS_MS = 15.0


def pct(ts) -> str:
    a = 1e3 * np.asarray(ts, float)
    return f"p50 {np.median(a):6.2f} ms   p90 {np.percentile(a, 90):6.2f} ms   (n = {len(a)})"


def get_model(arg: str | None, tmp: Path) -> Path:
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="requests per measurement (default 200)")
    ap.add_argument("--model", help="model file (default: models/feeding.npz, else one fitted here)")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("DRGMM_BENCH_DOMAIN", "0")) or
                    random.Random(os.getpid() ^ int(time.time())).randrange(1, 102),
                    help="ROS_DOMAIN_ID of the benchmark (default: a random one in 1..101)")
    a = ap.parse_args(argv)
    os.environ["ROS_DOMAIN_ID"] = str(a.domain)
    from drgmm_ros import env

    env.configure()  # loopback DDS, before rclpy

    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    from drgmm_core.model import DrGmmModel
    from drgmm_core.robot.policy import Policy
    from drgmm_core.tasks import feeding as W
    from drgmm_core.tasks.feeding import feeding_robot
    from drgmm_core.threads import blas_report
    from drgmm_ros import conversions as conv

    tmp = Path(tempfile.mkdtemp(prefix="bench_policy_"))
    model_path = get_model(a.model, tmp)
    rng = np.random.default_rng(0)
    contexts = [W.random_scene(rng).context(("soup", "apple")[i % 2]) for i in range(a.n)]
    names = list(W.CONTEXT_NAMES)
    blas = ", ".join(f"{b['internal_api']} num_threads={b['num_threads']}" for b in blas_report())
    print(f"policy node latency — model {model_path}, Panda (7 joints, spoon frame), 100 waypoints, mean mode")
    print(f"BLAS pinned to 1 thread: OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, threadpoolctl "
          f"limit 1 ({blas}); python {sys.version.split()[0]}, {os.cpu_count()} CPUs; ROS_DOMAIN_ID={a.domain}")
    results = {}
    with threadpool_limits(limits=1, user_api="blas"):
        # ------------------------------------------------------------ 1. core
        policy = Policy(DrGmmModel.load(model_path), feeding_robot())
        for c in contexts[:10]:
            policy.act(c)
        ts, parts, no_action = [], {"condition_ms": [], "decode_ms": [], "ik_ms": []}, {}
        for c in contexts:
            t = time.perf_counter()
            r = policy.act(c, names)
            dt = time.perf_counter() - t
            if r.ok:
                ts.append(dt)
                for k in parts:
                    parts[k].append(r.timings[k])
            else:
                no_action[r.reason] = no_action.get(r.reason, 0) + 1
        results["core"] = ts
        print(f"\n1. core Policy.act:              {pct(ts)}")
        print("   breakdown (median): " + ", ".join(f"{k[:-3]} {np.median(v):.2f} ms" for k, v in parts.items()))
        if no_action:
            print(f"   no action (not timed): {no_action}")
        ok_contexts = [c for c in contexts if policy.act(c).ok]

        # ------------------------------------------------------------ 2. in-process node
        rclpy.init(args=["bench_policy", "--ros-args", "-p", f"model_path:={model_path}"])
        from drgmm_ros.policy_node import PolicyNode

        node = PolicyNode()
        pub_times: list[float] = []
        real_publish = node.traj_pub.publish

        def timed_publish(msg):
            real_publish(msg)
            pub_times.append(time.perf_counter())

        node.traj_pub.publish = timed_publish
        msgs = [conv.context_to_msg(c, names) for c in ok_contexts]
        for m in msgs[:10]:
            node._on_context(m)
        to_pub, whole = [], []
        for m in msgs:
            t = time.perf_counter()
            node._on_context(m)
            t_end = time.perf_counter()
            to_pub.append(pub_times[-1] - t)
            whole.append(t_end - t)
        results["in_process"] = to_pub
        print(f"2. in-process, to trajectory publish: {pct(to_pub)}")
        print(f"   whole callback (+ rollout, status): {pct(whole)}")
        node.destroy_node()

        # ------------------------------------------------------------ 3. across processes
        exe = Path(sys.executable).parent / "policy_node"
        cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "drgmm_ros.policy_node"]
        child_env = env.loopback_env()
        child_env.update({"ROS_DOMAIN_ID": str(a.domain), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                          "MKL_NUM_THREADS": "1"})
        log = open(tmp / "policy_node.log", "w")
        proc = subprocess.Popen(cmd + ["--ros-args", "-p", f"model_path:={model_path}"], env=child_env,
                                stdout=log, stderr=subprocess.STDOUT)
        probe = rclpy.create_node("bench_policy_probe")
        qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10)
        arrivals: list[float] = []
        sub = probe.create_subscription(JointTrajectory, "/drgmm/joint_trajectory",
                                        lambda m: arrivals.append(time.perf_counter()), qos)
        pub = probe.create_publisher(Float64MultiArray, "/drgmm/context", qos)
        try:
            end = time.monotonic() + 60
            while not (pub.get_subscription_count() and sub.get_publisher_count()):
                if proc.poll() is not None or time.monotonic() > end:
                    raise RuntimeError(f"policy_node did not come up: {(tmp / 'policy_node.log').read_text()}")
                rclpy.spin_once(probe, timeout_sec=0.05)
            # the first trajectories can be lost while the node's writer has not yet matched our reader (the
            # reader side matches first): resend until one arrives, then let any late duplicate drain
            end = time.monotonic() + 60
            while not arrivals:
                if proc.poll() is not None or time.monotonic() > end:
                    raise RuntimeError(f"no trajectory: {(tmp / 'policy_node.log').read_text()}")
                pub.publish(msgs[0])
                t_resend = time.monotonic() + 1.0
                while not arrivals and time.monotonic() < t_resend:
                    rclpy.spin_once(probe, timeout_sec=0.05)
            quiet = time.monotonic() + 0.5
            while time.monotonic() < quiet:
                n0 = len(arrivals)
                rclpy.spin_once(probe, timeout_sec=0.05)
                if len(arrivals) > n0:
                    quiet = time.monotonic() + 0.5
            across = []
            for k, m in enumerate(msgs[:10] + msgs):
                n0 = len(arrivals)
                t = time.perf_counter()
                pub.publish(m)
                end = time.monotonic() + 10
                while len(arrivals) == n0:
                    if time.monotonic() > end:
                        raise RuntimeError("no trajectory within 10 s")
                    rclpy.spin_once(probe, timeout_sec=0.05)
                if k >= 10:
                    across.append(arrivals[-1] - t)
            results["across"] = across
            print(f"3. across processes (DDS loopback):   {pct(across)}")
        except RuntimeError as exc:
            print(f"3. across processes: FAILED ({exc})")
        finally:
            proc.send_signal(2)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
            probe.destroy_node()
            rclpy.try_shutdown()
            log.close()

    if "across" in results:
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        print(f"(policy_node's log: {tmp / 'policy_node.log'})")
    print()
    for key, target, label in (("in_process", TARGET_IN_PROCESS_MS, "in-process p50"),
                               ("across", TARGET_ACROSS_MS, "across processes p50")):
        if key in results:
            p50 = 1e3 * float(np.median(results[key]))
            print(f"{'PASS' if p50 <= target else 'FAIL'}  {label} {p50:.2f} ms <= {target:g} ms")
        else:
            print(f"FAIL  {label}: not measured")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
