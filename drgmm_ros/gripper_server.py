"""The simulated arm's gripper: a ``control_msgs/action/GripperCommand`` server on
:class:`drgmm_core.sim.gripper.SimulatedGripperController` (Jazzy's GripperActionController, ``docs/gripper.md``),
run by the simulated arm's control cycle (``executor_sim_node``), its finger joint in the arm's joint_states.

:data:`PARAMETERS` are the node's gripper parameters (off while ``gripper_joint`` is empty); the finger joint's
limits and speed come from the robot's URDF, and a URDF without that joint means no gripper (refused in one line).

Importing this module changes nothing global.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.gripper import GripperResult, finger_joint
from drgmm_core.settings import Setting, SettingsTable
from drgmm_core.sim.gripper import GripperControllerSettings, SimulatedGripperController

from .conversions import gripper as gripper_conv

_DEFAULT = GripperControllerSettings("-")
GRIPPER_ACTION = "/panda_hand_controller/gripper_cmd"

#: the simulated gripper's parameters (read-only, as a configured controller's; GripperActionController's names)
PARAMETERS = SettingsTable("gripper", [
    Setting("gripper_joint", str, "", "The simulated gripper's finger joint (e.g. panda_finger_joint1), a joint of "
            "the URDF with limits; empty = no gripper. Its position joins joint_states.", read_only=True),
    Setting("gripper_action", str, GRIPPER_ACTION, "Name of the GripperCommand action server.", read_only=True),
    Setting("gripper.goal_tolerance", float, _DEFAULT.goal_tolerance, "GripperActionController goal_tolerance: "
            "|command - position| below it ends a goal succeeded, reached_goal.", range=(0.0, 10.0),
            read_only=True),
    Setting("gripper.max_effort", float, _DEFAULT.max_effort, "GripperActionController max_effort: the effort "
            "limit it holds with after a cancel.", range=(0.0, 1e6), unit="N", read_only=True),
    Setting("gripper.allow_stalling", bool, _DEFAULT.allow_stalling, "GripperActionController allow_stalling: a "
            "stalled goal succeeds (true) or is aborted (false).", read_only=True),
    Setting("gripper.stall_velocity_threshold", float, _DEFAULT.stall_velocity_threshold, "Finger speed above "
            "which the fingers count as moving.", range=(0.0, 100.0), read_only=True),
    Setting("gripper.stall_timeout", float, _DEFAULT.stall_timeout, "Seconds without movement before a goal "
            "stalls.", range=(0.0, 3600.0), unit="s", read_only=True),
    Setting("gripper.action_monitor_rate", float, _DEFAULT.action_monitor_rate, "Rate at which a goal's result "
            "is sent.", range=(0.1, 1000.0), unit="Hz", read_only=True),
    Setting("gripper.initial_position", float, -1.0, "Where the fingers start; -1 = the joint's upper limit "
            "(open).", range=(-1.0, 10.0), read_only=True),
    Setting("gripper.stop", float, _DEFAULT.stop, "A simulated object between the fingers: a position they "
            "cannot close past (at or below the joint's lower limit: none).", range=(0.0, 10.0), read_only=True),
])


@dataclasses.dataclass
class _Goal:
    handle: Any
    result: GripperResult | None = None


class GripperServer:
    """The GripperCommand server of ``node`` (its gripper :data:`PARAMETERS` declared) on the finger joint of the
    URDF ``urdf``, at the control cycles' ``update_rate``; DrgmmInputError when the URDF has no such joint."""

    def __init__(self, node: Node, urdf: str, update_rate: float) -> None:
        get = lambda name: node.get_parameter(name).value  # noqa: E731
        joint = finger_joint(urdf, str(get("gripper_joint")))
        settings = GripperControllerSettings(
            joint.name, **{f: get(f"gripper.{f}") for f in ("goal_tolerance", "max_effort", "allow_stalling",
                                                             "stall_velocity_threshold", "stall_timeout",
                                                             "action_monitor_rate", "stop")},
            update_rate=float(update_rate), lower=joint.lower, upper=joint.upper,
            max_velocity=joint.velocity if joint.velocity > 0 else _DEFAULT.max_velocity)
        start = float(get("gripper.initial_position"))
        self.core = SimulatedGripperController(settings, joint.upper if start < 0 else start)
        self.node, self.joint = node, joint.name
        self._goal: _Goal | None = None
        self._now = 0.0
        self.action = ActionServer(node, gripper_conv.GripperCommand, str(get("gripper_action")),
                                   execute_callback=self._execute,
                                   goal_callback=lambda _request: GoalResponse.ACCEPT,
                                   cancel_callback=lambda _handle: CancelResponse.ACCEPT)
        node.get_logger().info(f"simulated gripper {joint.name} [{joint.lower:g}, {joint.upper:g}], GripperCommand "
                               f"server {str(get('gripper_action'))!r}")

    def cycle(self, now: float) -> None:
        """One control cycle at ``now`` (the arm's clock): a cancel request, the controller's step, its result."""
        self._now = now
        goal = self._goal
        if goal is not None and goal.result is None and goal.handle.is_cancel_requested:
            goal.result = self.core.cancel(now)
        result = self.core.step(now)
        if result is not None and goal is not None and goal.result is None:
            goal.result = result

    def add_to(self, msg) -> None:
        """Append the finger joint's position and velocity to a ``sensor_msgs/JointState`` of the arm (one message
        for all joints, as joint_state_broadcaster publishes them)."""
        msg.name.append(self.joint)
        msg.position.append(float(self.core.position))
        if len(msg.velocity):
            msg.velocity.append(float(self.core.velocity))

    async def _execute(self, handle):
        preempted = self.core.accept(gripper_conv.gripper_goal_from_msg(handle.request), self._now)
        mine, previous = _Goal(handle), self._goal
        self._goal = mine
        if previous is not None and previous.result is None:
            previous.result = preempted or GripperResult("aborted", time=self._now)
        while mine.result is None:  # the control cycles set it (result, cancel, preemption)
            await _Turn()
        result = mine.result
        {"succeeded": handle.succeed, "canceled": handle.canceled}.get(result.status, handle.abort)()
        if self._goal is mine:
            self._goal = None
        self.node.get_logger().info(f"gripper goal {result.describe()}")
        return gripper_conv.gripper_result_to_msg(result)

    def destroy(self) -> None:
        """Destroy the action server."""
        self.action.destroy()


class _Turn:
    """Awaiting it gives the executor one turn (the control timer wakes the task every cycle)."""

    def __await__(self):
        yield


def start(node: Node, urdf: str, update_rate: float, status) -> GripperServer | None:
    """The node's gripper when its ``gripper_joint`` is set (None when empty); a URDF without that joint: no
    gripper, said in one ERROR line and status (``status``: the node's StatusPublisher)."""
    if not str(node.get_parameter("gripper_joint").value):
        return None
    try:
        return GripperServer(node, urdf, update_rate)
    except DrgmmInputError as exc:
        node.get_logger().error(f"no gripper: {exc}")
        status.publish("error", f"no gripper: {exc}", {"event": "gripper_refused"})
        return None
