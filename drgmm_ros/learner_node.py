"""learner_node: learns from experience (the paper's Algorithm 1), journaling every rollout and reward.

A thin ROS shell on :class:`drgmm_core.robot.learner.Learner`: rollouts and rewards paired by id, a policy update
every ``batch_size`` rewarded rollouts, each new model written and announced.

Topics, services, actions, parameters: ``docs/nodes.md``.
"""

from __future__ import annotations

import os
from typing import Sequence
from pathlib import Path

import numpy as np
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from drgmm_core.errors import DrgmmInputError, error_line
from drgmm_core.settings import Setting, SettingsTable
from drgmm_core.robot.learner import Learner, LearnerSettings
from drgmm_core.tasks.resolve import TASK, resolve_task

from .conversions import interfaces as interfaces_conv, learning as learning_conv
from .node_utils import StatusPublisher, declare_table, latched_qos, reliable_qos, run

NODE_NAME = "learner_node"
DEFAULT_OUT_DIR = "~/.ros/drgmm_learner"

#: the node's parameters (all read-only: edit and restart), the Learner's settings among them
PARAMETERS = SettingsTable(NODE_NAME, [
    TASK,
    Setting("model_path", str, "", "Start model (.npz written by `drgmm fit` / DrGmmModel.save); required unless "
            "the task names one (then its default). A newer model in out_dir wins on restart.", read_only=True),
    Setting("out_dir", str, DEFAULT_OUT_DIR, "Directory of the journal (journal.jsonl) and of the versioned models "
            "model_v{N}.npz; reuse it to resume after a restart. Policies need not see it: each version is "
            "announced on drgmm/model with the file's bytes and sha256 (and this path, for policies that share "
            "this filesystem).", read_only=True),
    *LearnerSettings.TABLE.read_only(),
    Setting("qos_depth", int, 1000, "Keep-last depth of the RELIABLE rollout/reward subscriptions and of the ack "
            "publisher.", range=(1, 1000000), read_only=True),
    Setting("status_period", float, 1.0, "Seconds between periodic status messages on /diagnostics.",
            range=(0.05, 3600.0), unit="s", read_only=True),
    Setting("update_delay", float, 0.0, "Seconds between a batch becoming complete and its update (0 in normal "
            "use; fault-injection tests use it to kill the node with a complete, acknowledged, unused batch).",
            range=(0.0, 3600.0), unit="s", read_only=True),
    Setting("rollout_topics", str, ("drgmm/rollout",), "Topics of the rollouts to learn from (relative: in the "
            "node's namespace); one learner serving several robots lists each one's, e.g. /arm1/drgmm/rollout.",
            array=True, read_only=True),
    Setting("reward_topics", str, ("drgmm/reward",), "Topics of the rewards of those rollouts (one per robot, "
            "beside the ~/submit_reward service).", array=True, read_only=True),
], LearnerSettings.TABLE.rules)


class LearnerNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        interfaces_conv.require_interfaces()
        values = declare_table(self, PARAMETERS)
        model_path, out_dir, depth = values["model_path"], values["out_dir"], values["qos_depth"]
        period, rollout_topics, reward_topics = (values["status_period"], values["rollout_topics"],
                                                 values["reward_topics"])
        self.update_delay = values["update_delay"]
        learning = {name: values[name] for name in LearnerSettings.TABLE.names}
        self.task = resolve_task(values["task"])  # its model is model_path's default; its context is checked
        model_path = self.task.model_path(model_path) or ""
        if not model_path:
            raise DrgmmInputError("parameter model_path is required (the start model .npz; or a task naming one)")
        rollout_topics, reward_topics = _topics("rollout_topics", rollout_topics), _topics("reward_topics",
                                                                                           reward_topics)
        out = Path(os.path.expanduser(out_dir))
        self.learner = Learner(model_path, out, **learning)
        self.task.check_model(self.learner.model, self.learner.model_path)
        self.bad_inputs = 0
        self.last_bad_input = ""
        self.last_update_error = ""
        self._update_timer = None
        self.announced: tuple[int, str, int] = (-1, "", 0)  # the last announcement's version, sha256, size

        reliable = reliable_qos(int(depth))
        self.model_pub = self.create_publisher(learning_conv.ModelUpdate, "drgmm/model", latched_qos())
        self.ack_pub = self.create_publisher(String, "~/ack", latched_qos(int(depth)))
        self.status = StatusPublisher(self)
        for topic in rollout_topics:
            self.create_subscription(learning_conv.Rollout, topic, self._on_rollout, reliable)
        for topic in reward_topics:
            self.create_subscription(learning_conv.Reward, topic, self._on_reward, reliable)
        from drgmm_interfaces.srv import SubmitReward

        self.create_service(SubmitReward, "~/submit_reward", self._on_submit_reward)
        self.create_service(Trigger, "~/save", self._on_save)
        self.create_timer(float(period), self._periodic_status)

        lr = self.learner
        self.get_logger().info(
            f"model v{lr.version} ({lr.model_path}), journal {lr.journal.path}: {lr.counts()['rollouts']} rollouts, "
            f"{lr.counts()['rewards']} rewards replayed, {lr.pending} pending; batch_size={lr.batch_size}, "
            f"forgetting={lr.forgetting}, epsilon={lr.epsilon}, reps={lr.reps}, scope={lr.scope}, credit={lr.credit}")
        self._announce()
        self._schedule_update()
        self._publish_status("ok", "started")

    # ------------------------------------------------------------------ inputs
    def _on_rollout(self, msg) -> None:
        try:
            rollout = learning_conv.rollout_from_msg(msg)
            rid = rollout.id
            known = self.learner.rollouts.get(rid)
            if not self.learner.add_rollout(rollout):  # every check is the Learner's
                if known is None:  # consumed: its data is in the model, no longer in memory
                    self.get_logger().info(f"rollout {rid} repeated (used by an update already): the first one "
                                           "is kept")
                else:
                    same = np.array_equal(known.context, rollout.context) and np.array_equal(known.latent,
                                                                                             rollout.latent)
                    self.get_logger().info(f"rollout {rid} repeated{'' if same else ' with different data'}: "
                                           "the first one is kept")
        except DrgmmInputError as exc:
            self._refuse("rollout", exc)
            return
        except Exception as exc:  # never let a callback take the node down
            self._refuse("rollout", exc, level="error")
            return
        self._ack("rollout", rid)
        self._schedule_update()

    def _on_reward(self, msg) -> None:
        try:
            rid, value, terms, stamp = learning_conv.reward_from_msg(msg)
            old = self.learner.rewards.get(rid)
            if not self.learner.add_reward(rid, value, terms, stamp):
                first = "one used by an update already" if old is None else old
                self.get_logger().info(f"reward for {rid} repeated ({value} after {first}): the first one is kept")
        except DrgmmInputError as exc:
            self._refuse("reward", exc)
            return
        except Exception as exc:
            self._refuse("reward", exc, level="error")
            return
        self._ack("reward", rid)
        self._schedule_update()

    def _on_submit_reward(self, request, response):
        """``~/submit_reward``: the reward topic's checks (:func:`conversions.learning.reward_from_msg`) and
        journaling, plus a known, not yet rewarded rollout; accepted = journaled and fsync'ed."""
        try:
            rid, value, terms, _ = learning_conv.reward_from_msg(request)  # a request has no header: stamped on arrival
            response.message = self.learner.submit_reward(rid, value, terms, self._now())
        except DrgmmInputError as exc:
            self._refuse("reward", exc)
            response.accepted, response.message = False, str(exc)
            return response
        except Exception as exc:  # never let a request take the node down
            self._refuse("reward", exc, level="error")
            response.accepted, response.message = False, error_line(exc)
            return response
        response.accepted = True
        self.get_logger().info(f"~/submit_reward: {response.message}")
        self._ack("reward", rid)
        self._schedule_update()
        return response

    def _on_save(self, request, response):
        """``~/save``: the current model and a state summary, atomically (:meth:`Learner.save_snapshot`)."""
        try:
            model_file, state_file = self.learner.save_snapshot()
        except Exception as exc:  # a full disk, a removed out_dir: say it, stay up
            response.success, response.message = False, f"save failed: {error_line(exc)}"
            self.get_logger().error(response.message)
            return response
        lr = self.learner
        response.success = True
        response.message = (f"saved model v{lr.version} to {model_file} and the learner state ({lr.pending} pending, "
                            f"{lr.counts()['rollouts']} rollouts, {lr.counts()['rewards']} rewards) to {state_file}; "
                            f"the journal "
                            f"{lr.journal.path} is on disk already (fsync per record) and is what a restart replays")
        self.get_logger().info(response.message)
        return response

    def _ack(self, kind: str, rid: str) -> None:
        self.ack_pub.publish(learning_conv.learner_ack_to_msg(kind, rid))

    def _refuse(self, kind: str, exc: Exception, level: str = "warn") -> None:
        self.bad_inputs += 1
        text = f"{kind} refused: {exc}" if isinstance(exc, DrgmmInputError) else \
            f"{kind} refused: {error_line(exc)}"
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
                self.last_update_error = f"update failed: {error_line(exc)}"
                self.get_logger().error(self.last_update_error)
                self._publish_status("error", self.last_update_error)
                return
            if res is None:
                return
            self.last_update_error = ""
            self.get_logger().info(f"model v{res.version} written to {res.path} ({res.n_rollouts} rollouts, "
                                   f"mean reward {res.mean_reward:.4g})")
            self._announce(res)
            self._publish_status("ok", f"model v{res.version} from {res.n_rollouts} rollouts")

    def _announce(self, update=None) -> None:
        """Announce ``update`` (default: the current model, as its file describes its last update), the model
        file's bytes and checksum with it."""
        update = update or self.learner.current()
        self.model_pub.publish(learning_conv.model_update_to_msg(update, stamp=self.get_clock().now().to_msg()))
        self.announced = (update.version, update.sha256, update.size)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ status
    def _values(self) -> dict:
        lr = self.learner
        version, sha, size = self.announced
        return {"version": lr.version, **lr.counts(), "batch_size": lr.batch_size, "model_path": str(lr.model_path),
                "announced_version": version, "model_sha256": sha, "model_bytes": size,
                "journal": str(lr.journal.path), "bad_inputs": self.bad_inputs,
                "last_bad_input": self.last_bad_input, "updating": self._update_timer is not None}

    def _publish_status(self, level: str, message: str) -> None:
        self.status.publish(level, message, self._values())

    def _periodic_status(self) -> None:
        lr = self.learner
        if self.last_update_error:
            self._publish_status("error", self.last_update_error)
        else:
            self._publish_status("ok", f"model v{lr.version}, {lr.pending} pending of {lr.batch_size}")

    def destroy_node(self) -> None:
        try:
            self.learner.close()
        except OSError as exc:  # the journal's file: every record was fsync'ed already, say it and go on
            self.get_logger().error(f"journal not closed cleanly: {exc}")
        super().destroy_node()


def _topics(name: str, values: Sequence[str]) -> list[str]:
    """The distinct non-empty topic names of parameter ``name``, in order; a DrgmmInputError when there is none."""
    out = list(dict.fromkeys(str(v).strip() for v in values if str(v).strip()))
    if not out:
        raise DrgmmInputError(f"parameter {name} needs at least one topic name")
    return out


def main(argv=None) -> int:
    """``learner_node`` entry point: one BLAS thread, DDS as given (:func:`drgmm_ros.node_utils.run`)."""
    return run(LearnerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
