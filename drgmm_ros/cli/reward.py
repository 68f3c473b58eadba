"""``drgmm reward``: one rollout's reward (and its terms) to a learner node's ``~/submit_reward`` service."""

from __future__ import annotations

import argparse
import json
import math
from typing import TYPE_CHECKING

from .common import CliError, Ros, add_namespace

DEFAULT_LEARNER_NODE = "learner_node"
#: exit statuses of ``drgmm reward``: the learner journaled the reward; it refused it (the reason printed); errors 2
ACCEPTED, REFUSED = 0, 1

if TYPE_CHECKING:
    from drgmm_core.model.credit import RewardTerm


def add_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("rollout_id", help="the rollout's id, as the policy announced it (drgmm act prints it)")
    p.add_argument("value", nargs="?", type=float, default=None,
                   help="the reward (higher is better); default: the sum of the --term values")
    p.add_argument("--term", action="append", default=[], metavar="NAME=VALUE[@START[:END]][/FEATURE]",
                   help="one term of the reward (repeat it; the terms sum to the reward), measured at START s "
                        "from the trajectory's first point (START:END an interval, START: to the end; no @: the "
                        "whole motion), depending on FEATURE position|pose (default pose); e.g. "
                        "mouth=-0.03@9.8/position, smooth=-0.01")
    p.add_argument("--node", default=DEFAULT_LEARNER_NODE,
                   help="the learner node; its service is <node>/submit_reward, resolved in the namespace "
                        f"(default {DEFAULT_LEARNER_NODE})")
    p.add_argument("--wait", type=float, default=10.0,
                   help="deadline in seconds for the service to appear, and then for its answer")
    p.add_argument("--json", action="store_true", help="print one JSON object: accepted, message, the reward")
    add_namespace(p)
    p.set_defaults(func=cmd_reward)


def reward_term_from_spec(spec: str) -> "RewardTerm":
    """A reward term from its command-line form ``NAME=VALUE[@START[:END]][/FEATURE]``.

    No ``@``: the whole motion ([0, inf)); ``@T``: the instant T; ``@A:B``: the interval [A, B] s; ``@A:`` (or
    ``@A:inf``): from A to the end. FEATURE is ``position`` or ``pose`` (the default, as
    :class:`drgmm_core.model.credit.RewardTerm`'s).

    Raises
    ------
    CliError
        A spec that does not parse, or a term the core refuses (a non-finite value, an interval that is not
        0 <= start <= end, an unknown feature).
    """
    from drgmm_core.errors import DrgmmInputError
    from drgmm_core.model.credit import RewardTerm

    form = "expected NAME=VALUE[@START[:END]][/FEATURE]"
    text = spec.strip()
    rest, slash, feature = text.rpartition("/") if "/" in text else (text, "", "pose")
    name, eq, tail = rest.partition("=")
    if not eq or not name.strip():
        raise CliError(f"--term {spec!r}: {form}")
    value_text, at, interval = tail.partition("@")
    try:
        value = float(value_text)
        if not at:
            start, end = 0.0, math.inf
        elif ":" in interval:
            a, b = interval.split(":", 1)
            start, end = float(a), (math.inf if b.strip() == "" else float(b))
        else:
            start = end = float(interval)
    except ValueError:
        raise CliError(f"--term {spec!r}: {form} (numbers for VALUE, START and END)") from None
    try:
        return RewardTerm(name.strip(), value, start, end, feature.strip())
    except DrgmmInputError as exc:
        raise CliError(f"--term {spec!r}: {exc}") from None


def cmd_reward(a: argparse.Namespace) -> int:
    """``drgmm reward``: one ``drgmm_interfaces/srv/SubmitReward`` request to ``<node>/submit_reward``.

    Returns
    -------
    int
        :data:`ACCEPTED` (0) when the learner journaled the reward, :data:`REFUSED` (1) when it refused it (an
        unknown rollout, a second reward, terms that do not sum to it: its message says which); a CliError (exit 2)
        for a bad argument or no answer in time.
    """
    terms = [reward_term_from_spec(t) for t in a.term]
    if a.value is None and not terms:
        raise CliError("give the reward VALUE, or its terms (--term)")
    value = math.fsum(t.value for t in terms) if a.value is None else float(a.value)
    if not math.isfinite(value):
        raise CliError(f"the reward {value} is not finite")
    if not a.rollout_id.strip():
        raise CliError("empty rollout id")
    if not (math.isfinite(a.wait) and a.wait > 0):
        raise CliError(f"--wait must be > 0 s, got {a.wait}")
    try:
        from drgmm_interfaces.srv import SubmitReward
    except ImportError as exc:
        raise CliError(f"drgmm_interfaces is not available ({exc}): run `make venv`, or source the workspace") \
            from None
    from drgmm_core.robot.learner import Reward

    from ..conversions import learning as learning_conv

    with Ros(a.ros_args, "reward", a.namespace) as ros:
        name = ros.resolve(f"{a.node.strip().rstrip('/') or DEFAULT_LEARNER_NODE}/submit_reward")
        client = ros.node.create_client(SubmitReward, name)
        ros.wait_for(client.service_is_ready, a.wait, f"no SubmitReward service at {name} (is the learner node "
                     "running?)")
        msg = learning_conv.reward_to_msg(Reward(a.rollout_id.strip(), value, tuple(terms)))
        request = SubmitReward.Request(rollout_id=msg.rollout_id, reward=msg.reward, terms=msg.terms)
        future = client.call_async(request)
        ros.wait_for(future.done, a.wait, f"no answer from {name}")
        response = future.result()
    if a.json:
        print(json.dumps({"accepted": bool(response.accepted), "message": response.message,
                          "rollout_id": request.rollout_id, "reward": value,
                          "terms": [t.as_list() for t in terms]}), flush=True)
    else:
        print(("accepted: " if response.accepted else "refused: ") + response.message, flush=True)
    return ACCEPTED if response.accepted else REFUSED
