"""``drgmm_interfaces/Context`` <-> :class:`drgmm_core.robot.context.Context`.

A context message (``drgmm/context``, ``sim/context_truth``) carries ``values``, ``names`` (empty = the model's
order, as ``ros2 topic pub drgmm/context drgmm_interfaces/msg/Context "{values: [...]}"`` sends), the header's stamp
(when it was observed) and frame_id (the frame of its positions).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time

from drgmm_core.robot import context as ctxcore

from .interfaces import Context, require_interfaces
from .time import time_from_msg, time_to_msg


def context_to_msg(context, names: Sequence[str] = (), stamp: Time | None = None, frame_id: str | None = None):
    """A context as a ``drgmm_interfaces/Context`` (not validated: a receiver's checks see what was sent).

    Parameters
    ----------
    context : drgmm_core.robot.context.Context or array-like (n,)
        The context, or its values.
    names : sequence of str
        With values only: their names (empty = the model's order).
    stamp : builtin_interfaces/Time, optional
        The header stamp (e.g. the camera image's, exactly); default: the Context's ``stamp`` (zero when it has
        none, or for bare values).
    frame_id : str, optional
        The header frame_id; default: the Context's ``frame_id`` ("" for bare values).

    Returns
    -------
    drgmm_interfaces/Context
    """
    require_interfaces()
    c = context if isinstance(context, ctxcore.Context) else ctxcore.Context(context, tuple(names))
    msg = Context(names=list(c.names), values=c.values.tolist())
    if stamp is not None:
        msg.header.stamp = stamp
    elif c.stamp:
        msg.header.stamp = time_to_msg(c.stamp)
    msg.header.frame_id = c.frame_id if frame_id is None else frame_id
    return msg


def context_from_msg(msg, expected_names: Sequence[str] | None = None, check: bool = True) -> ctxcore.Context:
    """The :class:`drgmm_core.robot.context.Context` of a message: values (n,), names, stamp (s), frame_id.

    Parameters
    ----------
    msg : drgmm_interfaces/Context
    expected_names : sequence of str, optional
        The receiver's context names: the values must match them (by name when the message names them; reordered
        to this order), :meth:`~drgmm_core.robot.context.Context.checked`.
    check : bool
        False: the conversion only, nothing checked (the policy checks the values itself, to answer with a
        no-action reason code).

    Returns
    -------
    drgmm_core.robot.context.Context

    Raises
    ------
    DrgmmInputError
        With ``check``: an empty context, NaN/inf, names not one per value, or not the expected ones.
    """
    c = ctxcore.Context(np.asarray(msg.values, float), tuple(msg.names), time_from_msg(msg.header.stamp),
                        msg.header.frame_id)
    return c.checked(expected_names) if check else c
