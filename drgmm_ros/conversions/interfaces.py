"""Whether the project's own interfaces (drgmm_interfaces: Context, Rollout, Reward, ModelUpdate, the Act action)
are built, and the one-line error that says what to run when they are not."""

from __future__ import annotations

try:  # built into the venv by `make venv`, or by colcon on a full install
    from drgmm_interfaces.action import Act
    from drgmm_interfaces.msg import Context, ModelUpdate, Reward, Rollout
    from drgmm_interfaces.msg import RewardTerm as RewardTermMsg
except ImportError:  # pragma: no cover - only the nodes that need them fail, with a clear message
    Act = Context = ModelUpdate = Reward = Rollout = RewardTermMsg = None


INTERFACES_MISSING = "drgmm_interfaces is not built: run `make venv` (or colcon build on a full install)"


def interfaces_available() -> bool:
    """Whether the project's messages (Context, Rollout, Reward, ModelUpdate) can be imported."""
    return Rollout is not None


def require_interfaces() -> None:
    """Raise ImportError (one line saying what to run) when the project's messages are not built."""
    if Rollout is None:
        raise ImportError(INTERFACES_MISSING)
