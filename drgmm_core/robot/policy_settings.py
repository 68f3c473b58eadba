"""The settings of the on-robot policy (:mod:`drgmm_core.robot.policy`), declared once (:mod:`drgmm_core.settings`):
the IK knobs are :class:`~drgmm_core.robot.ik_settings.IKSettings`' own rows. A module of its own so that what only
reads or checks them (the command line, the demo, the learning loop's settings) loads no Pinocchio."""

from __future__ import annotations

from dataclasses import field, replace
from typing import Any

from ..settings import setting, settings_class, shared
from .ik_settings import IKSettings

MODES = ("mean", "sample")

#: the IK settings a PolicySettings sets (its ``seed`` is the policy's; ``extrapolate`` stays on)
IK_SETTINGS = ("pos_tol", "rot_tol", "max_iter", "max_iter_first", "n_restarts", "damping", "max_step", "null_gain")


@settings_class
class PolicySettings:
    """Settings of :class:`Policy` (one :class:`~drgmm_core.settings.SettingsTable`, ``PolicySettings.TABLE``;
    the IK knobs are :class:`~drgmm_core.robot.ik.IKSettings`' own declarations).

    Attributes
    ----------
    ik : IKSettings
        The IK part of these settings (``seed`` included), what :class:`Policy` passes to its :class:`Clik`.
    """

    mode: str = setting("mean", "Action selection: the conditional mean of the selected component, or one draw "
                        "from it.", choices=MODES)
    seed: int = setting(0, "Seed of the sample-mode draws (request i uses default_rng([seed, i])) and of the IK "
                        "restarts.", range=(0, 2**31 - 1))
    duration: float = setting(10.0, "Seconds from the first to the last point of the decoded motion when the "
                              "limits allow it (the approach not included).", range=(0.01, 3600.0), unit="s")
    n_waypoints: int = setting(100, "Points of the decoded motion (phase grid of the movement primitive).",
                               range=(2, 10000))
    pos_tol: float = shared(IKSettings, "pos_tol")
    rot_tol: float = shared(IKSettings, "rot_tol")
    max_iter: int = shared(IKSettings, "max_iter")
    max_iter_first: int = shared(IKSettings, "max_iter_first")
    n_restarts: int = shared(IKSettings, "n_restarts")
    damping: float = shared(IKSettings, "damping")
    max_step: float = shared(IKSettings, "max_step")
    null_gain: float = shared(IKSettings, "null_gain")
    max_speed_ratio: float = setting(1.0, "Largest joint speed as a fraction of the URDF velocity limits (0: no "
                                     "velocity limit).", range=(0.0, 100.0))
    max_acceleration: float | tuple[float, ...] = setting(
        5.0, "Largest joint acceleration on the curve the controller interpolates, one value for every joint or "
        "one per joint of the robot (0: no limit). URDFs carry no acceleration limits; the default is two thirds "
        "of the smallest of the Panda's.", range=(0.0, 1000.0), unit="rad/s^2", per_joint=True)
    max_duration: float = setting(30.0, "Longest duration a motion is stretched to when the limits need more "
                                  "than duration; beyond it the request is refused (velocity_limits / "
                                  "acceleration_limits; at or below duration: never stretched).",
                                  range=(0.0, 3600.0), unit="s")
    ramp: float = setting(0.1, "Fraction of the motion's duration spent accelerating, and again decelerating.",
                          range=(0.01, 0.5))
    exploration: float = setting(1.0, "Sample mode: scale of the conditional standard deviation of the draws "
                                 "(1: the model's own distribution, as in the paper; smaller: less noise).",
                                 range=(0.0, 10.0))
    max_draws: int = setting(1, "Sample mode: draws tried per request; a draw the robot cannot run (IK, joint, "
                             "velocity or acceleration limits) is followed by the next one, default_rng([seed, "
                             "index, k]) for draw k >= 1 (1: answer the first draw).", range=(1, 100))
    smooth_iterations: int = setting(8, "Linearisations of the self-motion smoothing of a joint path that the "
                                     "limits would stretch past duration (every waypoint moved along the arm's "
                                     "null space, the pose kept; 0: never smoothed).", range=(0, 100))
    ik: IKSettings = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "ik", IKSettings(seed=self.seed, **{name: getattr(self, name)
                                                                     for name in IK_SETTINGS}))

    def replace(self, **changes: Any) -> "PolicySettings":
        """A copy with ``changes`` applied (:func:`dataclasses.replace`).

        Parameters
        ----------
        **changes : Any
            Fields and their new values.

        Returns
        -------
        PolicySettings
        """
        return replace(self, **changes)
