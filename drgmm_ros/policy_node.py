"""policy_node: contexts in, joint trajectories out — a thin ROS shell on :mod:`drgmm_core.robot.policy`.

Topics (all remappable)
-----------------------
* subscribes ``/drgmm/context`` (``drgmm_interfaces/Context``, RELIABLE keep-last ``qos_depth``): the context
  values in the model's order; when the message names them the names must be the model's ``context_names``. One
  request per message, served in order.
* publishes ``/drgmm/joint_trajectory`` (``trajectory_msgs/JointTrajectory``, RELIABLE): joint names, positions,
  velocities and ``time_from_start`` of ``n_waypoints`` points over ``duration`` seconds; the header stamp is zero
  (a JointTrajectoryController starts it on receipt).
* publishes ``/drgmm/rollout`` (``drgmm_interfaces/Rollout``, RELIABLE): a unique id (uuid4), the context and its
  names, the selected component, the GMR weights h_k(s), the latent sample, the same trajectory and the model
  version — what the learner needs to learn from the reward of that id.
* publishes ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``, name ``/policy_node``) after every request (ok
  with the rollout id and the latency, or warn with the no-action reason) and every model (re)load (ok or error).
* subscribes ``/drgmm/model`` (``drgmm_interfaces/ModelUpdate``: version, path) twice, RELIABLE VOLATILE and
  RELIABLE TRANSIENT_LOCAL, so that it matches any reliable publisher and still gets a latched learner's last
  announcement at start-up; an announcement (version, path) already seen (one of the last 64) or equal to the
  current model is ignored (setting ``model_path`` always reloads). Announcements that arrive while a model loads
  are coalesced: only the newest is loaded next.

No action: an empty, NaN/inf, wrong-length or wrongly named context, a context out of the model's support, an end-
effector path the IK cannot follow (unreachable, or only outside the joint limits) or one too fast for the
velocity limits -> nothing on the trajectory and rollout topics, one log line (identical reasons are throttled to
one line per second) and a warn status whose values give the reason code (``drgmm_core.robot.policy.REASONS``). A
message that breaks anything else is logged as an error; the node never dies of a message.

Model reload: an announcement on ``/drgmm/model`` (or setting the ``model_path`` parameter) loads the new model in
a background thread, builds its policy (GMR cache, IK seeds) there and swaps it in with one assignment; requests
keep being served by the old model meanwhile, and each request uses one model from start to end. A model file
that cannot be read, or that does not fit the robot, is refused: the old model stays, an error line and an error
status say why.

Parameters (``ros2_ws/src/drgmm_bringup/config/policy.yaml``)
--------------------------------------------------------------
model_path (default: the shipped feeding model, :func:`default_model_path`), follow_model_updates, mode
(mean|sample), seed, duration, n_waypoints, the IK settings ik_pos_tol, ik_rot_tol, ik_max_iter,
ik_max_iter_first, ik_restarts, ik_damping, ik_max_step, ik_null_gain, max_speed_ratio, exploration (changeable at
run time); q_home, qos_depth and the robot (read-only): urdf_path, tip_frame, tool_frame, tool_offset,
joint_names, declared by :func:`drgmm_ros.node_utils.declare_robot` as executor_sim_node declares them
(drgmm_bringup's ``robot.yaml``). A bad value at start-up
-> one line on stderr and exit code 2; at run time -> the change is refused and the node goes on.
"""

from __future__ import annotations

import os
import threading
import time
import uuid
from collections import deque
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from drgmm_core.errors import DrgmmError, DrgmmInputError
from drgmm_core.model import DrGmmModel
from drgmm_core.robot.kinematics import PANDA_HOME
from drgmm_core.robot.learner import Rollout
from drgmm_core.robot.policy import MODES, SETTING_RANGES, Action, NoAction, Policy, PolicySettings

from . import conversions as conv
from .node_utils import StatusPublisher, ThrottledLog, declare, declare_robot, latched_qos, reliable_qos, run
from .resources import share_dir

NODE_NAME = "policy_node"
MODEL_FILE = Path("models") / "feeding.npz"
SHARE_PACKAGES = ("drgmm_ros", "drgmm_bringup")

# ROS parameter -> PolicySettings field (the run-time changeable part)
SETTING_PARAMS = {
    "mode": "mode", "seed": "seed", "duration": "duration", "n_waypoints": "n_waypoints",
    "ik_pos_tol": "pos_tol", "ik_rot_tol": "rot_tol", "ik_max_iter": "max_iter",
    "ik_max_iter_first": "max_iter_first", "ik_restarts": "n_restarts", "ik_damping": "damping",
    "ik_max_step": "max_step", "ik_null_gain": "null_gain", "max_speed_ratio": "max_speed_ratio",
    "exploration": "exploration",
}
SETTING_HELP = {
    "mode": "Action selection: the conditional mean of the selected component, or one sample of it.",
    "seed": "Seed of the sample-mode draws (request i uses default_rng([seed, i])) and of the IK restarts.",
    "duration": "Seconds from the first to the last point of the joint trajectory.",
    "n_waypoints": "Points of the trajectory (phase grid of the movement primitive).",
    "ik_pos_tol": "IK acceptance: largest position error of a waypoint (m).",
    "ik_rot_tol": "IK acceptance: largest orientation error of a waypoint (rad).",
    "ik_max_iter": "IK iterations per waypoint (each warm-started from the previous solutions).",
    "ik_max_iter_first": "IK iterations of the first waypoint and of a retried waypoint.",
    "ik_restarts": "Random restarts of the first waypoint when the cached seeds do not reach it.",
    "ik_damping": "Levenberg-Marquardt damping lambda^2 of the IK (its lower bound).",
    "ik_max_step": "Largest joint change of one IK step (rad).",
    "ik_null_gain": "Gain of the joint-limit avoidance in the null space of the pose task (0 = none).",
    "max_speed_ratio": "Largest joint speed allowed, as a fraction of the URDF velocity limits (0 = no check).",
    "exploration": "Sample mode: scale of the conditional standard deviation of the draws (1 = the model's own "
                   "distribution, as in the paper; smaller = less exploration noise).",
}


# ============================================================================ defaults
def default_model_path() -> Path:
    """The shipped feeding model: the package data of :mod:`drgmm_core.experiments.shipped` (the checkout's
    ``models/feeding.npz``, a wheel's or a colcon install's copy), else ``share/<drgmm_ros|drgmm_bringup>/models/
    feeding.npz`` of an installed ROS package (ament index), else the package-data path (so that the error names
    where the file is expected)."""
    from drgmm_core.experiments.shipped import path_of

    packaged = path_of("feeding").resolve()
    if packaged.is_file():
        return packaged
    for share in (share_dir(pkg) for pkg in SHARE_PACKAGES):
        if share is not None and (share / MODEL_FILE).is_file():
            return share / MODEL_FILE
    return packaged


def declare_settings(node: Node) -> PolicySettings:
    """Declare the run-time changeable policy settings (:data:`SETTING_PARAMS`, ranges of
    :data:`drgmm_core.robot.policy.SETTING_RANGES`); returns them."""
    d = PolicySettings()
    values: dict[str, Any] = {}
    for name, field_name in SETTING_PARAMS.items():
        default = getattr(d, field_name)
        if name == "mode":
            values[field_name] = declare(node, name, default, SETTING_HELP[name], choices=MODES)
            continue
        lo, hi = SETTING_RANGES[field_name]
        if isinstance(default, int):
            lo, hi = int(lo), int(hi)
        values[field_name] = declare(node, name, default, SETTING_HELP[name], lo=lo, hi=hi)
    return PolicySettings(**values)


# ============================================================================ node
class PolicyNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        conv.require_interfaces()
        self.model_path = declare(self, "model_path", str(default_model_path()),
                                  "Model file (.npz of DrGmmModel.save); empty = the shipped feeding model. Setting "
                                  "it at run time loads that model in the background.")
        self.follow_updates = declare(self, "follow_model_updates", True,
                                      "Reload the model announced on /drgmm/model (the learner's new versions).")
        self.settings = declare_settings(self)
        q_home = declare(self, "q_home", [float(v) for v in PANDA_HOME],
                         "Home configuration (IK seed) of joint_names; the Panda default is ignored for other "
                         "robots (neutral configuration).", read_only=True)
        depth = declare(self, "qos_depth", 100, "Keep-last depth of the RELIABLE context subscription and of the "
                        "publishers.", lo=1, hi=100000, read_only=True)
        self.robot = declare_robot(self, q_home)  # the robot and tool parameters every node shares
        path = self._resolve(self.model_path)
        self.policy = Policy(DrGmmModel.load(path), self.robot, self.settings)  # raises: one line, exit 2
        self.policy_path = str(path)

        self.requests = 0
        self.published = 0
        self.no_actions: dict[str, int] = {}
        self._log = ThrottledLog(self.get_logger(), period=1.0)
        self._lock = threading.Lock()
        self._pending: tuple[str, int | None] | None = None
        self._seen: deque[tuple[str, int | None]] = deque(maxlen=64)  # announcements already handled
        self._loader: threading.Thread | None = None

        reliable = reliable_qos(int(depth))
        self.traj_pub = self.create_publisher(JointTrajectory, "drgmm/joint_trajectory", reliable)
        self.rollout_pub = self.create_publisher(conv.Rollout, "drgmm/rollout", reliable)
        self.status = StatusPublisher(self, depth=int(depth))
        self.create_subscription(conv.Context, "drgmm/context", self._on_context, reliable)
        self.create_subscription(conv.ModelUpdate, "drgmm/model", self._on_model, reliable)
        self.create_subscription(conv.ModelUpdate, "drgmm/model", self._on_model, latched_qos())
        self.add_on_set_parameters_callback(self._check_params)
        self.add_post_set_parameters_callback(self._apply_params)

        p = self.policy
        msg = (f"ready: model v{p.model_version} ({self.policy_path}), {p.model.gmm_.n_components} components, "
               f"context {', '.join(p.context_names)}; robot frame {self.robot.frame} of "
               f"{', '.join(self.robot.joint_names)}; mode={self.settings.mode}, {self.settings.n_waypoints} "
               f"waypoints over {self.settings.duration:g} s")
        self.get_logger().info(msg)
        self._status("ok", msg, {"event": "ready", "model_version": p.model_version, "model_path": self.policy_path})

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _resolve(path: str) -> Path:
        return Path(os.path.expanduser(path)).resolve() if path else default_model_path()

    def _status(self, level: str, message: str, values: dict | None = None) -> None:
        self.status.publish(level, message, values)

    # ------------------------------------------------------------------ requests
    def _on_context(self, msg) -> None:
        t0 = time.perf_counter()
        index = self.requests
        self.requests += 1
        try:
            policy = self.policy  # one model for the whole request, whatever a reload does meanwhile
            ctx = conv.context_from_msg(msg, check=False)  # the policy checks it, with a reason code
            result = policy.act(ctx.values, ctx.names, index)
            if isinstance(result, Action):
                self._publish_action(result, policy, t0)
            else:
                self._refuse(result)
        except Exception as exc:  # never let a message take the node down
            self._log("exception", "error", f"request {index} failed: {type(exc).__name__}: {exc}")
            self._status("error", f"request {index} failed: {type(exc).__name__}: {exc}",
                         {"event": "no_action", "reason": "internal_error", "index": index})

    def _publish_action(self, a: Action, policy: Policy, t0: float) -> None:
        traj = conv.trajectory_to_msg(a)  # the Action's joint names, times, positions, velocities
        self.traj_pub.publish(traj)
        t_pub = time.perf_counter()
        rid = str(uuid.uuid4())
        rollout = Rollout(rid, a.context, a.latent, a.component, a.model_version, tuple(policy.context_names),
                          a.responsibilities)
        self.rollout_pub.publish(conv.rollout_to_msg(rollout, stamp=self.get_clock().now().to_msg(),
                                                     trajectory_msg=traj))
        self.published += 1
        latency = 1e3 * (t_pub - t0)
        self._status("ok", f"trajectory {rid}: component {a.component}, {len(a.times)} points over "
                     f"{a.duration:g} s", {
                         "event": "action", "index": a.index, "rollout_id": rid, "component": a.component,
                         "model_version": a.model_version, "latency_ms": f"{latency:.3f}",
                         "ik_ms": f"{a.timings.get('ik_ms', 0.0):.3f}",
                         "max_position_error": f"{a.max_position_error:.3g}",
                         "max_orientation_error": f"{a.max_orientation_error:.3g}",
                         "speed_ratio": f"{a.speed_ratio:.3f}"})

    def _refuse(self, r: NoAction) -> None:
        self.no_actions[r.reason] = self.no_actions.get(r.reason, 0) + 1
        self._log(r.reason, "warn", f"no action for request {r.index} ({r.reason}): {r.message}")
        self._status("warn", f"no action ({r.reason}): {r.message}",
                     {"event": "no_action", "reason": r.reason, "index": r.index,
                      "model_version": self.policy.model_version})

    # ------------------------------------------------------------------ model reload
    def _on_model(self, msg) -> None:
        try:
            update = conv.model_update_from_msg(msg)
            version, path = update.version, str(update.path)
            if not self.follow_updates:
                self.get_logger().info(f"model update v{version} ({path}) ignored: follow_model_updates is false")
                return
            self.request_reload(path, version)
        except DrgmmInputError as exc:
            self.get_logger().warn(f"model update refused: {exc}")
            self._status("warn", f"model update refused: {exc}", {"event": "model_refused"})
        except Exception as exc:  # pragma: no cover
            self.get_logger().error(f"model update failed: {type(exc).__name__}: {exc}")

    def request_reload(self, path: str, version: int | None = None) -> None:
        """Load ``path`` in the background (the latest request wins if several arrive during a load)."""
        job = (str(self._resolve(path)), version)
        with self._lock:
            if version is not None:
                if job in self._seen or job == (self.policy_path, self.policy.model_version):
                    return  # the same announcement again (both subscriptions, or a repeated latched message)
                self._seen.append(job)
            self._pending = job
            if self._loader is None or not self._loader.is_alive():
                self._loader = threading.Thread(target=self._load_loop, name="policy_model_loader", daemon=True)
                self._loader.start()

    def _load_loop(self) -> None:
        while True:
            with self._lock:
                job, self._pending = self._pending, None
                if job is None:
                    return
            path, version = job
            old = self.policy
            try:
                model = DrGmmModel.load(path)
                new = Policy(model, self.robot, self.settings)
            except Exception as exc:  # a bad file, or anything else: the same answer, never a dead thread
                why = str(exc) if isinstance(exc, (DrgmmError, OSError)) else f"{type(exc).__name__}: {exc}"
                text = (f"model {'v' + str(version) + ' ' if version is not None else ''}from {path} refused, "
                        f"keeping model v{old.model_version} ({self.policy_path}): {why}")
                self.get_logger().error(text)
                self._status("error", text, {"event": "model_refused", "path": path,
                                             "model_version": old.model_version})
                continue
            new.settings = self.settings
            with self._lock:
                self.policy, self.policy_path = new, path  # the swap: one assignment, seen by the next request
            if version is not None and version != new.model_version:
                self.get_logger().warn(f"model {path} announced as v{version} holds v{new.model_version}")
            text = (f"model v{new.model_version} loaded from {path} ({model.gmm_.n_components} components); "
                    f"was v{old.model_version}")
            self.get_logger().info(text)
            self._status("ok", text, {"event": "model_loaded", "model_version": new.model_version, "path": path})

    # ------------------------------------------------------------------ parameters
    def _settings_with(self, params: list) -> PolicySettings:
        changes = {SETTING_PARAMS[p.name]: p.value for p in params if p.name in SETTING_PARAMS}
        return self.settings.replace(**changes) if changes else self.settings

    def _check_params(self, params: list) -> SetParametersResult:
        try:
            for p in params:
                if p.name == "mode" and p.value not in MODES:
                    raise DrgmmInputError(f"mode must be one of {list(MODES)}, got {p.value!r}")
                if p.name == "model_path" and not isinstance(p.value, str):
                    raise DrgmmInputError("model_path must be a string")
            self._settings_with(params)
        except (DrgmmInputError, TypeError) as exc:
            self.get_logger().warn(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_params(self, params: list) -> None:
        self.settings = self._settings_with(params)
        self.policy.settings = self.settings
        for p in params:
            if p.name == "model_path":
                self.model_path = p.value
                self.request_reload(p.value)
            elif p.name == "follow_model_updates":
                self.follow_updates = bool(p.value)


def main(argv: list[str] | None = None) -> int:
    """``policy_node`` entry point: loopback DDS and one BLAS thread (:func:`drgmm_ros.node_utils.run`)."""
    return run(PolicyNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
