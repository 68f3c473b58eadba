"""learner_node: learns from experience (Algorithm 1) — a thin ROS shell on :class:`drgmm_core.robot.learner.Learner`.

Topics
------
* subscribes ``/drgmm/rollout`` (``drgmm_interfaces/Rollout``) and ``/drgmm/reward`` (``drgmm_interfaces/Reward``),
  RELIABLE, keep-last ``qos_depth`` (1000: nothing is dropped while an update runs; the publishers must be RELIABLE
  too). Rollouts and rewards are paired by id and may arrive in any order.
* publishes ``/drgmm/model`` (``drgmm_interfaces/ModelUpdate``: version, path, n_rollouts, mean_reward), RELIABLE +
  TRANSIENT_LOCAL depth 1: the current model is announced at start (after the journal replay) and after every
  update; a late subscriber with transient-local durability still gets the latest announcement.
* publishes ``/drgmm/learner/ack`` (``std_msgs/String`` "rollout <id>" / "reward <id>",
  ``conversions.learner_ack_to_msg``), RELIABLE + TRANSIENT_LOCAL keep-last ``qos_depth``. **Acknowledgement**: an
  ack is published only after the record is in the journal and fsync'ed (or was already there: a repeated id is
  acknowledged again). A reward that was acknowledged survives a SIGKILL of the node at any later moment.
* publishes ``/drgmm/status`` (``diagnostic_msgs/DiagnosticArray``, name ``learner_node``) every
  ``status_period`` s and after every update or refused message; values: version, pending (rewarded rollouts not yet
  used), rollouts, rewards, unpaired_rollouts, unpaired_rewards, consumed, batch_size, model_path, journal,
  bad_inputs, last_bad_input, updating.

Every ``batch_size`` rewarded rollouts the node runs one policy update (REPS weights with KL bound ``epsilon`` +
iterative RWR-GMM with ``forgetting``: ``DrGmmModel.update``), writes ``out_dir/model_v{version}.npz`` atomically,
journals the update and announces it. On restart with the same ``out_dir`` the journal is replayed: pending data
come back, the latest model is loaded, and a batch that was complete but not yet used is updated at once.

Bad messages (empty id, NaN/inf, context or latent sizes that do not match the model, context names other than the
model's, a component or weights size that does not fit the model, non-finite rewards) are refused: one log line,
a ``warn`` status naming the problem, nothing journaled, no ack; the node stays up.

Parameters (``ros2_ws/src/drgmm_bringup/config/learner.yaml``): model_path, out_dir, batch_size, forgetting,
epsilon, qos_depth, status_period, update_delay. All are read-only at run time (the journal replay recomputes an
interrupted update with the settings it was started with); a value outside its range stops the node at start with
one line on stderr and exit code 2, as does an unreadable model file.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from drgmm_ros.node_utils import declare, run  # first: loopback DDS env before rclpy

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from drgmm_core.errors import DrgmmInputError  # noqa: E402
from drgmm_core.robot.learner import Learner, Rollout  # noqa: E402
from drgmm_ros import conversions as conv  # noqa: E402

NODE_NAME = "learner_node"
DEFAULT_OUT_DIR = "~/.ros/drgmm_learner"


class LearnerNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        if conv.Rollout is None:
            raise ImportError("drgmm_interfaces is not built: run `make venv` (or colcon build on a full install)")
        model_path = declare(self, "model_path", "", "Start model (.npz written by `drgmm fit` / DrGmmModel.save); "
                             "used when out_dir holds no newer model.", read_only=True)
        out_dir = declare(self, "out_dir", DEFAULT_OUT_DIR, "Directory of the journal (journal.jsonl) and of the "
                          "versioned models model_v{N}.npz; reuse it to resume after a restart.", read_only=True)
        batch_size = declare(self, "batch_size", 10, "Rewarded rollouts per policy update.", lo=1, hi=100000,
                             read_only=True)
        forgetting = declare(self, "forgetting", 0.8, "Factor (0, 1] on the old model's counts in the RWR-GMM "
                             "update (1 = never forget the demonstrations).", lo=0.0, hi=1.0, read_only=True)
        epsilon = declare(self, "epsilon", 0.5, "KL bound of the REPS weights (larger = greedier updates).",
                          lo=1e-6, hi=100.0, read_only=True)
        depth = declare(self, "qos_depth", 1000, "Keep-last depth of the rollout/reward subscriptions and of the "
                        "ack publisher (RELIABLE).", lo=1, hi=1000000, read_only=True)
        period = declare(self, "status_period", 1.0, "Seconds between periodic status messages.", lo=0.05,
                         hi=3600.0, read_only=True)
        self.update_delay = float(declare(
            self, "update_delay", 0.0, "Seconds between a batch becoming complete and its update (0 in normal use; "
            "fault-injection tests use it to kill the node with a complete, acknowledged, unused batch).",
            lo=0.0, hi=3600.0, read_only=True))
        if not model_path:
            raise DrgmmInputError("parameter model_path is required (the start model .npz)")
        out = Path(os.path.expanduser(out_dir))
        self.learner = Learner(model_path, out, batch_size=batch_size, forgetting=forgetting, epsilon=epsilon)
        self.bad_inputs = 0
        self.last_bad_input = ""
        self.last_update_error = ""
        self._update_timer = None

        reliable = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                              depth=int(depth), durability=DurabilityPolicy.VOLATILE)
        latched = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                             depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        acks = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                          depth=int(depth), durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.model_pub = self.create_publisher(conv.ModelUpdate, "/drgmm/model", latched)
        self.ack_pub = self.create_publisher(String, "/drgmm/learner/ack", acks)
        self.status_pub = self.create_publisher(DiagnosticArray, "/drgmm/status", 10)
        self.create_subscription(conv.Rollout, "/drgmm/rollout", self._on_rollout, reliable)
        self.create_subscription(conv.Reward, "/drgmm/reward", self._on_reward, reliable)
        self.create_timer(float(period), self._periodic_status)

        lr = self.learner
        self.get_logger().info(
            f"model v{lr.version} ({lr.model_path}), journal {lr.journal.path}: {len(lr.rollouts)} rollouts, "
            f"{len(lr.rewards)} rewards replayed, {lr.pending} pending; batch_size={lr.batch_size}, "
            f"forgetting={lr.forgetting}, epsilon={lr.epsilon}")
        self._announce()
        self._schedule_update()
        self._publish_status("ok", "started")

    # ------------------------------------------------------------------ inputs
    def _on_rollout(self, msg) -> None:
        try:
            d = conv.rollout_from_msg(msg)
            self._check_rollout(d)
            rid = d["id"]
            known = self.learner.rollouts.get(rid)
            if known is not None:
                same = np.array_equal(known.context, d["context"]) and np.array_equal(known.latent, d["latent"])
                self.get_logger().info(f"rollout {rid} repeated{'' if same else ' with different data'}: "
                                       "the first one is kept")
            self.learner.add_rollout(Rollout(rid, d["context"], d["latent"], d["component"], d["model_version"]))
        except DrgmmInputError as exc:
            self._refuse("rollout", exc)
            return
        except Exception as exc:  # never let a callback take the node down
            self._refuse("rollout", exc, level="error")
            return
        self._ack("rollout", rid)
        self._schedule_update()

    def _check_rollout(self, d: dict) -> None:
        m = self.learner.model
        rid = d["id"]
        names = d["context_names"]
        if names and list(names) != list(m.context_names_):
            raise DrgmmInputError(f"rollout {rid}: context names {names} differ from the model's "
                                  f"{list(m.context_names_)}")
        k = int(m.gmm_.n_components)
        if not -1 <= d["component"] < k:
            raise DrgmmInputError(f"rollout {rid}: component {d['component']} is not one of the model's {k} "
                                  "(or -1)")
        if len(d["weights"]) not in (0, k):
            raise DrgmmInputError(f"rollout {rid}: {len(d['weights'])} weights for {k} components")

    def _on_reward(self, msg) -> None:
        try:
            rid, value = conv.reward_from_msg(msg)
            old = self.learner.rewards.get(rid)
            if old is not None:
                self.get_logger().info(f"reward for {rid} repeated ({value} after {old}): the first one is kept")
            self.learner.add_reward(rid, value)
        except DrgmmInputError as exc:
            self._refuse("reward", exc)
            return
        except Exception as exc:
            self._refuse("reward", exc, level="error")
            return
        self._ack("reward", rid)
        self._schedule_update()

    def _ack(self, kind: str, rid: str) -> None:
        self.ack_pub.publish(conv.learner_ack_to_msg(kind, rid))

    def _refuse(self, kind: str, exc: Exception, level: str = "warn") -> None:
        self.bad_inputs += 1
        text = f"{kind} refused: {exc}" if isinstance(exc, DrgmmInputError) else \
            f"{kind} refused: {type(exc).__name__}: {exc}"
        self.last_bad_input = text
        (self.get_logger().warning if level == "warn" else self.get_logger().error)(text)
        self._publish_status(level, text)

    # ------------------------------------------------------------------ updates
    def _schedule_update(self) -> None:
        if self.learner.pending < self.learner.batch_size:
            return
        if self.update_delay <= 0.0:
            self._run_updates()
        elif self._update_timer is None:
            self.get_logger().info(f"batch complete: update in {self.update_delay:g} s (update_delay)")
            self._update_timer = self.create_timer(self.update_delay, self._delayed_update)

    def _delayed_update(self) -> None:
        timer, self._update_timer = self._update_timer, None
        if timer is not None:
            timer.cancel()
            self.destroy_timer(timer)
        self._run_updates()

    def _run_updates(self) -> None:
        while self.learner.pending >= self.learner.batch_size:
            try:
                res = self.learner.maybe_update()
            except Exception as exc:  # a numerical failure: keep the data, report, retry with the next input
                self.last_update_error = f"update failed: {type(exc).__name__}: {exc}"
                self.get_logger().error(self.last_update_error)
                self._publish_status("error", self.last_update_error)
                return
            if res is None:
                return
            self.last_update_error = ""
            self.get_logger().info(f"model v{res.version} written to {res.path} ({res.n_rollouts} rollouts, "
                                   f"mean reward {res.mean_reward:.4g})")
            self._announce(res.n_rollouts, res.mean_reward)
            self._publish_status("ok", f"model v{res.version} from {res.n_rollouts} rollouts")

    def _announce(self, n_rollouts: int | None = None, mean_reward: float | None = None) -> None:
        lr = self.learner
        m = lr.model
        if n_rollouts is None:  # the model we start with: what its file says about its last update
            last = getattr(m, "last_update_", None) or {}
            n_rollouts = int(m.provenance_.get("n_rollouts", 0)) if lr.version > 0 else 0
            mean_reward = float(last.get("mean_reward", 0.0)) if lr.version > 0 else 0.0
        mean = float(mean_reward) if mean_reward is not None and math.isfinite(mean_reward) else 0.0
        self.model_pub.publish(conv.model_update_to_msg(lr.version, str(Path(lr.model_path).resolve()),
                                                        int(n_rollouts), mean,
                                                        stamp=self.get_clock().now().to_msg()))

    # ------------------------------------------------------------------ status
    def _values(self) -> dict:
        lr = self.learner
        rewarded = set(lr.rewards)
        return {"version": lr.version, "pending": lr.pending, "rollouts": len(lr.rollouts),
                "rewards": len(lr.rewards), "unpaired_rollouts": sum(1 for r in lr.rollouts if r not in rewarded),
                "unpaired_rewards": sum(1 for r in lr.rewards if r not in lr.rollouts),
                "consumed": len(lr.consumed), "batch_size": lr.batch_size, "model_path": str(lr.model_path),
                "journal": str(lr.journal.path), "bad_inputs": self.bad_inputs,
                "last_bad_input": self.last_bad_input, "updating": self._update_timer is not None}

    def _publish_status(self, level: str, message: str) -> None:
        self.status_pub.publish(conv.status_to_msg(NODE_NAME, level, message, self._values(),
                                                   stamp=self.get_clock().now().to_msg()))

    def _periodic_status(self) -> None:
        lr = self.learner
        if self.last_update_error:
            self._publish_status("error", self.last_update_error)
        else:
            self._publish_status("ok", f"model v{lr.version}, {lr.pending} pending of {lr.batch_size}")

    def destroy_node(self) -> None:
        try:
            self.learner.close()
        except Exception:
            pass
        super().destroy_node()


def main(argv=None) -> int:
    return run(LearnerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
