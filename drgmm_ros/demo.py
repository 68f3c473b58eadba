"""``drgmm demo``: the whole feeding loop with learning, every node its own process over DDS on loopback.

    camera_sim_node --image--> perception_node --context--> [demo coordinator] --context--> policy_node
         ^                                                                                   |
         |  /sim/next_episode                                               rollout + trajectory
         +------------------------- executor_sim_node <------------------------------------+
                                          | reward                                          |
                                          v                                                 v
                                     learner_node <------------------------------------ rollout
                                          | /drgmm/model (new version) --> policy_node reloads

The perception node's context stream is remapped to ``/demo/context_stream``; the coordinator (this process)
forwards one context per episode to ``/drgmm/context`` — the step a person or a task planner would take on a real
robot ("feed now") — and alternates the requested food (soup, apple). Per episode it records the perception
error against the simulator's ground truth, the food the policy chose and the reward; at the end it writes a
learning-curve PNG and a summary, and stops every process cleanly (SIGINT, then waits).
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import env

env.configure()

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "ros2_ws" / "src" / "drgmm_bringup" / "config"
FOODS = ("soup", "apple")
# Learning settings of the demo (docs/results.md, "Learning on the robot"): on the feeding task the demonstrations
# are already good, and full-width samples of the 27-D conditional (exploration 1) are much worse than the mean,
# so RWR on them drags the mean policy down; a third of the width, lambda = 0.95 and epsilon = 0.5 improve it.
EXPLORATION = 0.3
FORGETTING = 0.95
EPSILON = 0.5


def _node_cmd(executable: str) -> list[str]:
    exe = Path(sys.executable).parent / executable
    return [str(exe)] if exe.exists() else [sys.executable, "-m", f"drgmm_ros.{executable}"]


def _params(name: str) -> list[str]:
    f = CONFIG / f"{name}.yaml"
    return ["--params-file", str(f)] if f.exists() else []


class Processes:
    """The node processes of the demo; stopped with SIGINT (then SIGKILL after a deadline) on exit."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, executable: str, ros_args: list[str]) -> None:
        log = open(self.log_dir / f"{name}.log", "w")
        cmd = _node_cmd(executable) + ["--ros-args", *ros_args]  # node names kept: the YAML files use them
        self.procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env.loopback_env())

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


def run_demo(episodes: int = 30, out_dir: Path = Path("build/demo"), batch_size: int = 10, seed: int = 0,
             episode_timeout: float = 30.0, progress: bool = True) -> dict[str, Any]:
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Empty, Float64MultiArray, String
    from tqdm import tqdm

    from drgmm_core.experiments.feeding import component_foods
    from drgmm_core.model import DrGmmModel
    from drgmm_core.experiments.shipped import path_of
    from drgmm_core.robot.vision import FOODS as FOOD_CODES

    from .conversions import Reward, Rollout, ModelUpdate, empty_to_msg, status_from_msg, string_to_msg

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log_dir = out_dir / "logs"
    log_dir.mkdir(exist_ok=True)
    learn_dir = Path(tempfile.mkdtemp(prefix="learner_", dir=out_dir))
    model_path = path_of("feeding")
    foods_of = component_foods(DrGmmModel.load(model_path))

    procs = Processes(log_dir)
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
    rclpy.init()
    node = Node("drgmm_demo")
    state: dict[str, Any] = {"stream": None, "stream_t": 0.0, "truth": None, "truth_t": 0.0, "rollouts": {},
                             "rewards": {}, "versions": [], "no_action": []}

    state["n_stream"] = 0
    state["scene"] = 0  # counts scene changes seen in the ground truth

    def on_stream(msg: Float64MultiArray) -> None:
        state["stream"], state["stream_t"] = np.asarray(msg.data, float), time.monotonic()
        state["n_stream"] += 1

    def on_truth(msg: Float64MultiArray) -> None:
        new = np.asarray(msg.data, float)
        old = state["truth"]
        if old is None or np.max(np.abs(new[:6] - old[:6])) > 1e-9:
            state["scene"] += 1
            state["n_stream_at_scene"] = state["n_stream"]
        state["truth"], state["truth_t"] = new, time.monotonic()

    node.create_subscription(Float64MultiArray, "/demo/context_stream", on_stream, 10)
    node.create_subscription(Float64MultiArray, "/sim/context_truth", on_truth, 10)
    node.create_subscription(Rollout, "/drgmm/rollout", lambda m: state["rollouts"].__setitem__(m.id, m), reliable)
    node.create_subscription(Reward, "/drgmm/reward", lambda m: state["rewards"].__setitem__(m.rollout_id, m.reward),
                             reliable)
    node.create_subscription(ModelUpdate, "/drgmm/model", lambda m: state["versions"].append(int(m.version)),
                             reliable)
    def on_status(msg: DiagnosticArray) -> None:
        try:
            name, _level, text, values = status_from_msg(msg)
        except (IndexError, KeyError):
            return
        if name == "policy_node" and values.get("event") == "no_action":
            state["no_action"].append((time.monotonic(), values.get("reason", "?"), text))

    node.create_subscription(DiagnosticArray, "/drgmm/status", on_status, reliable)
    ctx_pub = node.create_publisher(Float64MultiArray, "/drgmm/context", reliable)
    next_pub = node.create_publisher(Empty, "/sim/next_episode", 10)
    food_pub = node.create_publisher(String, "/drgmm/food", reliable)

    def spin_until(pred, timeout: float, what: str) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            if pred():
                return True
            procs.check_alive()
        return False

    rows: list[dict[str, Any]] = []
    t_start = time.monotonic()
    try:
        procs.start("camera_sim", "camera_sim_node", [*_params("camera_sim"), "-p", f"seed:={seed}"])
        procs.start("perception", "perception_node", [*_params("perception"),
                                                      "-r", "/drgmm/context:=/demo/context_stream"])
        procs.start("policy", "policy_node", [*_params("policy"), "-p", f"model_path:={model_path}",
                                              "-p", "mode:=sample", "-p", f"exploration:={EXPLORATION}",
                                              "-p", f"seed:={seed}"])
        procs.start("executor", "executor_sim_node", _params("executor_sim"))
        procs.start("learner", "learner_node", [*_params("learner"), "-p", f"model_path:={model_path}",
                                                "-p", f"out_dir:={learn_dir}", "-p", f"batch_size:={batch_size}",
                                                "-p", f"forgetting:={FORGETTING}", "-p", f"epsilon:={EPSILON}"])
        if not spin_until(lambda: state["stream"] is not None and state["truth"] is not None, 90.0,
                          "the first perceived context"):
            raise RuntimeError(f"no context from perception within 90 s; logs in {log_dir}")
        if not spin_until(lambda: ctx_pub.get_subscription_count() > 0 and food_pub.get_subscription_count() > 0,
                          60.0, "the policy and perception subscriptions"):
            raise RuntimeError(f"policy_node / perception_node never subscribed; logs in {log_dir}")
        bar = tqdm(range(episodes), desc="episodes", unit="ep", file=sys.stderr, disable=not progress)
        for ep in bar:
            food = FOODS[ep % 2]
            food_pub.publish(string_to_msg(food))
            n0 = max(state["n_stream"], state.get("n_stream_at_scene", 0))
            # a context of this scene, with this food: the third perception after the food was set (frames in
            # flight from before belong to the previous request)
            ok = spin_until(lambda: state["n_stream"] >= n0 + 3
                            and abs(state["stream"][6] - FOOD_CODES[food]) < 1e-9, episode_timeout, "context")
            scene = state["scene"]
            if not ok:
                rows.append({"episode": ep, "food": food, "status": "no context"})
            else:
                ctx, truth = state["stream"].copy(), state["truth"].copy()
                err = float(np.max(np.abs(ctx[:6] - truth[:6])))
                before = set(state["rewards"])
                t_pub = time.monotonic()
                ctx_pub.publish(Float64MultiArray(layout=_layout(), data=ctx.tolist()))
                spin_until(lambda: len(set(state["rewards"]) - before) > 0
                           or any(t > t_pub for t, _, _ in state["no_action"]), episode_timeout, "reward")
                new_ids = sorted(set(state["rewards"]) - before)
                if new_ids:
                    ro = state["rollouts"].get(new_ids[0])
                    comp = int(ro.component) if ro is not None else -1
                    rows.append({"episode": ep, "food": food, "context_error_m": err, "component": comp,
                                 "chosen_food": foods_of.get(comp, "?"), "reward": float(state["rewards"][new_ids[0]]),
                                 "model_version": int(ro.model_version) if ro is not None else None, "status": "ok"})
                    bar.set_postfix(err_mm=f"{1000 * err:.1f}", food=rows[-1]["chosen_food"],
                                    reward=f"{rows[-1]['reward']:.2f}")
                else:
                    refused = [r for t, r, _ in state["no_action"] if t > t_pub]
                    rows.append({"episode": ep, "food": food, "context_error_m": err,
                                 "status": f"no action ({refused[0]})" if refused else "no reward"})
            # the next episode needs a new scene: the executor asks for one after executing; after a no action
            # the coordinator does
            if state["scene"] == scene:
                if rows[-1]["status"] != "ok":
                    next_pub.publish(empty_to_msg())
                spin_until(lambda: state["scene"] > scene, episode_timeout, "next scene")
    finally:
        codes = procs.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    wall = time.monotonic() - t_start
    versions = sorted(set(state["versions"]))
    final = learn_dir / f"model_v{versions[-1]}.npz" if versions else None
    greedy = greedy_evaluation(model_path, final) if final is not None and final.exists() else None
    return _report(rows, state["versions"], codes, wall, out_dir, batch_size, greedy)


def greedy_evaluation(initial: Path, final: Path, n_scenes: int = 30, seed: int = 4242) -> dict[str, Any]:
    """Mean-policy reward of the initial and the final model on the same held-out scenes (core only, the same
    IK and reward as the nodes): the learning effect without exploration noise or scene-to-scene variance."""
    from drgmm_core.tasks.feeding import FeedingExecutor
    from drgmm_core.tasks.feeding import random_scene
    from drgmm_core.model import DrGmmModel
    from drgmm_core.robot.policy import Policy, PolicySettings
    from drgmm_core.tasks.feeding import feeding_robot

    robot = feeding_robot()
    ex = FeedingExecutor(robot)
    rng = np.random.default_rng(seed)
    contexts = [random_scene(rng).context(FOODS[i % 2]) for i in range(n_scenes)]
    out: dict[str, Any] = {"n_scenes": n_scenes, "seed": seed}
    for name, path in (("initial", initial), ("final", final)):
        pol = Policy(DrGmmModel.load(path), robot, PolicySettings(mode="mean"))
        rewards = []
        for c in contexts:
            a = pol.act(c)
            rewards.append(ex.execute_context(c, a.joint_names, a.times, a.positions).reward if a.ok else np.nan)
        r = np.array(rewards)
        out[name] = {"model": str(path), "mean_reward": float(np.nanmean(r)), "no_action_rate": float(np.mean(np.isnan(r)))}
    return out


def _layout():
    from std_msgs.msg import MultiArrayDimension, MultiArrayLayout

    from drgmm_core.robot.vision import CONTEXT_NAMES

    return MultiArrayLayout(dim=[MultiArrayDimension(label=",".join(CONTEXT_NAMES), size=7, stride=7)])


def _report(rows: list[dict], versions: list[int], codes: dict[str, int], wall: float, out_dir: Path,
            batch_size: int, greedy: dict[str, Any] | None = None) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    rewards = np.array([r["reward"] for r in ok])
    errs = np.array([r["context_error_m"] for r in rows if "context_error_m" in r])
    correct = np.mean([r["chosen_food"] == r["food"] for r in ok]) if ok else float("nan")
    fig, ax = plt.subplots(figsize=(8, 4))
    if len(ok):
        ep = np.array([r["episode"] for r in ok])
        ax.plot(ep, rewards, "o", ms=4, label="episode reward")
        w = min(batch_size, len(rewards))
        if w >= 2:
            ax.plot(ep[w - 1:], np.convolve(rewards, np.ones(w) / w, mode="valid"), "-", label=f"mean of last {w}")
        for v, e in _update_episodes(ok):
            ax.axvline(e, color="0.8", ls="--", lw=1)
            ax.text(e, ax.get_ylim()[1], f" v{v}", fontsize=7, va="top")
    ax.set_xlabel("episode")
    ax.set_ylabel("reward (higher is better)")
    ax.set_title("drgmm demo: feeding with learning (dashed: a new model version in use)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    png = out_dir / "learning_curve.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    summary = {
        "episodes": len(rows), "acted": len(ok), "food_correct_rate": float(correct),
        "context_error_mm": {"median": float(np.median(errs) * 1000) if len(errs) else None,
                             "max": float(np.max(errs) * 1000) if len(errs) else None},
        "reward_first_batch": float(rewards[:batch_size].mean()) if len(rewards) else None,
        "reward_last_batch": float(rewards[-batch_size:].mean()) if len(rewards) else None,
        "model_versions": sorted(set(versions)), "wall_seconds": wall, "exit_codes": codes,
        "batch_mean_rewards": [float(rewards[i:i + batch_size].mean()) for i in range(0, len(rewards), batch_size)],
        "greedy_evaluation": greedy, "figure": str(png), "episodes_detail": rows,
    }
    (out_dir / "demo_summary.json").write_text(json.dumps(summary, indent=2))
    lines = [f"drgmm demo: {len(rows)} episodes, {len(ok)} acted, right food {correct:.0%}",
             f"  perception error (max |xy - truth|): median {summary['context_error_mm']['median']:.1f} mm, "
             f"max {summary['context_error_mm']['max']:.1f} mm" if len(errs) else "  no context perceived",
             f"  reward: first {batch_size} episodes {summary['reward_first_batch']:.3f}, last {batch_size} "
             f"{summary['reward_last_batch']:.3f}" if len(rewards) else "  no reward",
             f"  model versions announced by the learner: {summary['model_versions']}",
             (f"  mean policy on {greedy['n_scenes']} held-out scenes: reward {greedy['initial']['mean_reward']:.3f} "
              f"(v0) -> {greedy['final']['mean_reward']:.3f} (v{max(versions)}), no action "
              f"{greedy['initial']['no_action_rate']:.0%} -> {greedy['final']['no_action_rate']:.0%}")
             if greedy else "  no model update: no held-out evaluation",
             f"  {wall:.0f} s; nodes stopped with exit codes {codes}",
             f"  learning curve: {png}; summary: {out_dir / 'demo_summary.json'}"]
    (out_dir / "demo_summary.md").write_text("\n".join(lines) + "\n")
    summary["text"] = "\n".join(lines)
    return summary


def _update_episodes(ok: list[dict]) -> list[tuple[int, int]]:
    out, last = [], None
    for r in ok:
        v = r.get("model_version")
        if v is not None and v != last and last is not None:
            out.append((v, r["episode"]))
        last = v
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="drgmm demo", description="the feeding loop with learning, over DDS")
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--out", default="build/demo")
    ap.add_argument("--batch-size", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    res = run_demo(a.episodes, Path(a.out), a.batch_size, a.seed)
    print(res["text"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
