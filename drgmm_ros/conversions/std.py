"""``std_msgs`` String and Empty (events and one-line texts)."""

from __future__ import annotations

from std_msgs.msg import Empty, String

from drgmm_core.errors import DrgmmInputError


def string_to_msg(text: str) -> String:
    return String(data=text)


def string_from_msg(msg: String) -> str:
    return msg.data


def empty_to_msg() -> Empty:
    """``std_msgs/Empty`` (an event without data, e.g. ``sim/next_episode``)."""
    return Empty()


def empty_from_msg(msg: Empty) -> None:
    if not isinstance(msg, Empty):
        raise DrgmmInputError(f"expected std_msgs/Empty, got {type(msg).__name__}")
    return None
