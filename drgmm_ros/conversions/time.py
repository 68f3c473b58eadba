"""``builtin_interfaces`` Time and Duration <-> seconds (float) and stamps in integer nanoseconds.

:func:`seconds_to_sec_nanosec` is the one split of seconds into the (sec, nanosec) of both messages.
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Duration, Time


def seconds_to_sec_nanosec(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) with 0 <= nanosec < 1e9 of ``seconds`` rounded to the nearest nanosecond (a fraction that
    rounds up to a whole second carries into ``sec``: 0.9999999999999999 s -> (1, 0)). The whole seconds are split
    off first (exactly), so a stamp since the epoch keeps its fraction: 1.7e9 s x 1e9 would round to 256 ns."""
    whole = math.floor(float(seconds))
    carry, nanosec = divmod(int(round((float(seconds) - whole) * 1e9)), 1_000_000_000)
    return int(whole) + carry, int(nanosec)


def duration_to_msg(seconds: float) -> Duration:
    sec, nanosec = seconds_to_sec_nanosec(seconds)
    return Duration(sec=sec, nanosec=nanosec)


def duration_from_msg(msg: Duration) -> float:
    return float(msg.sec) + 1e-9 * float(msg.nanosec)


def time_to_msg(seconds: float) -> Time:
    sec, nanosec = seconds_to_sec_nanosec(seconds)
    return Time(sec=sec, nanosec=nanosec)


def time_from_msg(msg: Time) -> float:
    return float(msg.sec) + 1e-9 * float(msg.nanosec)


def stamp_to_ns(msg: Time) -> int:
    """A stamp in integer nanoseconds (the time of :class:`drgmm_core.robot.frames.TransformTree`)."""
    return int(msg.sec) * 1_000_000_000 + int(msg.nanosec)
