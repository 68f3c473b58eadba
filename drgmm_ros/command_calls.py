"""Calls of a node's ``std_srvs/Trigger`` commands that are not idempotent (teach_node's ``~/start``, ``~/stop``,
``~/save``): each is sent once, and its answer is the reply or, when DDS lost the reply, the node's status of that
call.

A server can answer before its reply writer has matched the client (discovery is not symmetric), and that reply is
dropped; a command sent again would act twice (a second ``~/stop`` is refused, the first one's demonstration kept
without the caller knowing). A node whose every command answer is also a status naming the service and the call's
number (``service``, ``call``, and ``<service>_calls`` counts in each of its statuses, as teach_node publishes) lets
the caller read that answer on ``/diagnostics`` instead. The numbers assume this caller is the node's only one.

Importing this module changes nothing global.
"""

from __future__ import annotations

from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_srvs.srv import Trigger

from .conversions import diagnostics as diagnostics_conv
from .node_utils import STATUS_TOPIC, latched_qos


class CommandCalls:
    """The ``services`` of node ``server`` (its fully qualified name, ``/teach_node`` or ``/arm1/teach_node``)
    called from ``node``. ``calls`` the node's calls of each service as its statuses count them; ``answers``
    (service, call number) -> (success, message) read from its statuses; ``values`` its latest status's values
    (None before one came)."""

    def __init__(self, node: Node, server: str, services: Sequence[str]) -> None:
        self.server = server
        self.clients = {s: node.create_client(Trigger, f"{server}/{s}") for s in services}
        self.calls: dict[str, int] = {}
        self.answers: dict[tuple[str, int], tuple[bool, str]] = {}
        self.values: dict[str, str] | None = None
        # latched as the statuses are: the node's last ones (its call counts) come at once
        node.create_subscription(DiagnosticArray, STATUS_TOPIC, self._on_status, latched_qos(50))

    def _on_status(self, msg: DiagnosticArray) -> None:
        for name, level, text, values in diagnostics_conv.statuses_from_msg(msg):
            if name != self.server:
                continue
            self.values = values
            for key, value in values.items():
                if key.endswith("_calls") and value.isdigit():
                    service = key.removesuffix("_calls")
                    self.calls[service] = max(self.calls.get(service, 0), int(value))
            if "service" in values and values.get("call", "").isdigit():
                self.answers[(values["service"], int(values["call"]))] = (level == "ok", text)

    def ready(self) -> bool:
        """Every service is there and a status of the node came (it counts the calls so far)."""
        return self.values is not None and all(c.service_is_ready() for c in self.clients.values())

    def call(self, participant: Any, service: str, timeout: float) -> tuple[bool, str]:
        """Call ``~/<service>`` once, spinning ``participant`` (its ``wait(predicate, what, timeout)``): (success,
        message) from the reply, else from the node's status of this call; the participant's timeout error after
        ``timeout`` s without either."""
        client, what = self.clients[service], f"the answer of {self.server}/{service}"
        participant.wait(lambda: self.ready(), f"the service {self.server}/{service} and a status of the node",
                         timeout)
        number = self.calls.get(service, 0) + 1
        sent = client.call_async(Trigger.Request())
        try:
            participant.wait(lambda: sent.done() or (service, number) in self.answers, what, timeout)
        finally:
            if not sent.done():
                client.remove_pending_request(sent)
        self.calls[service] = max(self.calls.get(service, 0), number)
        if sent.done():
            return bool(sent.result().success), str(sent.result().message)
        return self.answers[(service, number)]
