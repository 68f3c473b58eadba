"""The names of ``action_msgs/GoalStatus`` codes, both ways: what the conversions, the action calls and the tools
print and compare.

Importing this module changes nothing global.
"""

from __future__ import annotations

from action_msgs.msg import GoalStatus

#: code -> name of every goal state
NAMES = {
    GoalStatus.STATUS_UNKNOWN: "unknown",
    GoalStatus.STATUS_ACCEPTED: "accepted",
    GoalStatus.STATUS_EXECUTING: "executing",
    GoalStatus.STATUS_CANCELING: "canceling",
    GoalStatus.STATUS_SUCCEEDED: "succeeded",
    GoalStatus.STATUS_CANCELED: "canceled",
    GoalStatus.STATUS_ABORTED: "aborted",
}
#: name -> code of the states a goal ends in (a result's status)
TERMINAL = {NAMES[c]: c for c in (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED,
                                  GoalStatus.STATUS_ABORTED)}


def status_name(code: int) -> str:
    """The name of a goal status code; the number as text for a code ``action_msgs`` does not define."""
    return NAMES.get(int(code), str(int(code)))


def terminal_name(status: int | str) -> str | None:
    """The name of a terminal state given by its code or its name; None when ``status`` is not a terminal one."""
    if isinstance(status, str):
        return status if status in TERMINAL else None
    try:
        name = NAMES.get(int(status))
    except (TypeError, ValueError):
        return None
    return name if name in TERMINAL else None
