"""``diagnostic_msgs/DiagnosticArray`` (what every node publishes on ``/diagnostics``) <-> (name, level, message,
values) statuses."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from drgmm_core.errors import DrgmmInputError


#: the status levels of ``diagnostic_msgs/DiagnosticStatus``: ok, warn, error, and stale (the node's input stopped
#: arriving: what it reports is out of date)
LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR,
          "stale": DiagnosticStatus.STALE}


def status_to_msg(name: str, level: str, message: str, values: dict | None = None, stamp: Time | None = None,
                  hardware_id: str = "drgmm") -> DiagnosticArray:
    """One ``DiagnosticStatus`` in a ``DiagnosticArray`` (what a node publishes on ``/diagnostics``).

    Parameters
    ----------
    name : str
        The status's name: the publishing node's fully qualified name (``/arm1/policy_node``).
    level : str
        A key of :data:`LEVELS` (ok | warn | error | stale).
    message : str
        One line.
    values : dict, optional
        Key/value pairs, stringified.
    stamp : builtin_interfaces/Time, optional
        The array's header stamp.
    hardware_id : str
        What the status is about (the robot, the camera, ``drgmm`` for the software).

    Returns
    -------
    diagnostic_msgs/DiagnosticArray
    """
    if level not in LEVELS:
        raise DrgmmInputError(f"status level {level!r} is not one of {list(LEVELS)}")
    arr = DiagnosticArray()
    if stamp is not None:
        arr.header.stamp = stamp
    st = DiagnosticStatus(level=LEVELS[level], name=name, message=message, hardware_id=hardware_id)
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    arr.status = [st]
    return arr


def statuses_from_msg(msg: DiagnosticArray) -> list[tuple[str, str, str, dict]]:
    """Every status of a ``DiagnosticArray`` (``/diagnostics`` carries arrays of any publisher, of any length).

    Returns
    -------
    list of (name, level, message, values)
        ``level`` a key of :data:`LEVELS` (an unknown level reads as error), ``values`` {key: value} strings.
    """
    names = {v: k for k, v in LEVELS.items()}
    return [(st.name, names.get(st.level, "error"), st.message, {kv.key: kv.value for kv in st.values})
            for st in msg.status]
