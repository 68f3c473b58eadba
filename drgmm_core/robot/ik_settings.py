"""The settings of the CLIK (:mod:`drgmm_core.robot.ik`), declared once (:mod:`drgmm_core.settings`); a module of
their own so that what only reads or checks them (the policy's settings, the command line) loads no Pinocchio."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from ..settings import setting, settings_class

#: acceptance of a waypoint: position (m) and orientation (rad) error
POS_TOL = 1e-3
ROT_TOL = math.radians(1.0)


@settings_class
class IKSettings:
    """Settings of :class:`Clik` (one :class:`~drgmm_core.settings.SettingsTable`, ``IKSettings.TABLE``)."""

    pos_tol: float = setting(POS_TOL, "IK acceptance: largest position error of a waypoint (the iteration aims "
                             "at a tenth).", range=(1e-6, 0.1), unit="m")
    rot_tol: float = setting(ROT_TOL, "IK acceptance: largest orientation error of a waypoint (the iteration "
                             "aims at a tenth).", range=(1e-6, 0.5), unit="rad")
    max_iter: int = setting(20, "IK iterations of a warm-started waypoint.", range=(1, 1000))
    max_iter_first: int = setting(200, "IK iterations of the first waypoint, of each of its restarts and of a "
                                  "retried waypoint.", range=(1, 10000))
    n_restarts: int = setting(8, "Random restarts of the first waypoint when its starts do not reach it.",
                              range=(0, 100))
    damping: float = setting(1e-6, "Levenberg-Marquardt damping lambda^2 of the IK (its floor).", range=(0.0, 1.0))
    max_step: float = setting(0.25, "Largest joint change of one IK step.", range=(1e-3, 3.2), unit="rad")
    null_gain: float = setting(0.05, "Gain of the joint-limit avoidance in the null space of the pose task "
                               "(0: none).", range=(0.0, 1.0))
    seed: int = setting(0, "Seed of the random restarts.", range=(0, 2**31 - 1))
    extrapolate: bool = setting(True, "Warm-start waypoint t from 2 q_{t-1} - q_{t-2} (true) or from q_{t-1} "
                                "(false).")

    def replace(self, **changes: Any) -> "IKSettings":
        """A copy with ``changes`` applied (:func:`dataclasses.replace`).

        Parameters
        ----------
        **changes : Any
            Fields and their new values.

        Returns
        -------
        IKSettings
        """
        return replace(self, **changes)
