"""A task's discrete choices on a node: each one a parameter of its name (validated against its values) that its
topic (``std_msgs/String``), when the task file gives one, sets too. Used by every node that publishes a task's
context (perception_node, context_node)."""

from __future__ import annotations

from typing import Callable

from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from drgmm_core.errors import DrgmmInputError
from drgmm_core.settings import Setting, SettingsTable
from drgmm_core.tasks.task_file import Task

from .conversions import std as std_conv
from .node_utils import declare_table


def choice_settings(task: Task) -> SettingsTable:
    """A task's choices as settings: one per choice, its values the allowed ones (the parameters
    :class:`TaskChoices` declares, and the rows the params file of a node that publishes the task's context has)."""
    return SettingsTable(f"{task.name} choices", [
        Setting(c.name, str, c.default, f"The task's choice {c.name} (its context value: "
                + ", ".join(f"{k} = {v:g}" for k, v in c.codes.items()) + ")"
                + (f"; also set by {c.topic}." if c.topic else "."), choices=tuple(c.codes))
        for c in task.choices.values()])


class TaskChoices:
    """Declare the choices of ``task`` as parameters of ``node`` and subscribe their topics.

    Parameters
    ----------
    node : rclpy Node
        Its other parameters must be declared already (a choice may not take one's name).
    task : Task
    on_ignored : callable(kind, message)
        Called with a one-line warning when a topic's value is refused.

    Attributes
    ----------
    allowed : dict of str to tuple of str
        Choice name -> its values (for :func:`drgmm_ros.node_utils.choices_guard`).
    """

    def __init__(self, node: Node, task: Task, on_ignored: Callable[[str, str], None]) -> None:
        self.node, self.task, self.on_ignored = node, task, on_ignored
        for c in task.choices.values():
            if node.has_parameter(c.name):
                raise DrgmmInputError(f"task {task.name}: its choice {c.name!r} is a parameter of "
                                      f"{node.get_name()}")
        declare_table(node, choice_settings(task))
        self.allowed = {c.name: tuple(c.codes) for c in task.choices.values()}
        for c in task.choices.values():
            if c.topic:
                node.create_subscription(String, c.topic, lambda msg, name=c.name: self._on_msg(name, msg), 10)

    def values(self) -> dict[str, str]:
        """The choices as set now (name -> value)."""
        return {c: self.node.get_parameter(c).value for c in self.task.choices}

    def _on_msg(self, name: str, msg: String) -> None:
        value = std_conv.string_from_msg(msg).strip()
        if value == self.node.get_parameter(name).value:
            return
        result = self.node.set_parameters([Parameter(name, value=value)])[0]
        if not result.successful:
            self.on_ignored(name, f"{self.task.choices[name].topic}: {value!r} ignored: {result.reason}")
