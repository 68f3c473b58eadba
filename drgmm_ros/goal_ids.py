"""Action goals sent with the sender's own goal id, so that a goal whose acceptance never arrived can still be
canceled.

DDS matches a service's request and reply topics independently: a server can receive a request and answer before
its reply writer has matched the client, and that reply is lost (on a busy machine, right after discovery). For an
action goal this leaves the client not knowing whether the server accepted it, while the server may be executing
it. A client that chose the goal id (``ActionClient.send_goal_async(goal_uuid=...)``) can cancel that goal by id
on the action's ``<action>/_action/cancel_goal`` service (``action_msgs/srv/CancelGoal``): the request arrives
even when replies are lost, and a server that never accepted the goal refuses an unknown id harmlessly.

Importing this module changes nothing global.
"""

from __future__ import annotations

import uuid

from action_msgs.msg import GoalInfo
from action_msgs.srv import CancelGoal
from rclpy.client import Client
from rclpy.node import Node
from rclpy.task import Future
from unique_identifier_msgs.msg import UUID


def new_goal_id() -> UUID:
    """A random goal id (uuid4) for ``send_goal_async(goal_uuid=...)``."""
    return UUID(uuid=list(uuid.uuid4().bytes))


def goal_id_hex(goal_id: UUID) -> str:
    """The id as 32 hex digits (for log lines)."""
    return bytes(goal_id.uuid).hex()


def cancel_client(node: Node, action_name: str) -> Client:
    """A client of the action's cancel service, named as the action resolves (create it with the action client,
    so that it is discovered by the time it is needed)."""
    return node.create_client(CancelGoal, f"{action_name}/_action/cancel_goal")


def cancel_by_id(client: Client, goal_id: UUID) -> Future:
    """Ask the server to cancel the goal ``goal_id`` (only that one: the request's stamp is zero); the future is the
    server's answer, which may be lost too."""
    return client.call_async(CancelGoal.Request(goal_info=GoalInfo(goal_id=goal_id)))
