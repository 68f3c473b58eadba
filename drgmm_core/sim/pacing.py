"""How many fixed-period simulation steps are due on the wall clock: :class:`Pacer`.

A simulator that runs ``real_time_factor`` simulated seconds per wall-clock second, in steps of one fixed period
(so that what it records has no timer jitter), is driven by a timer that can fire late on a loaded machine. Counting
a fixed number of steps per timer call would then slow the simulated clock with every late call. The pacer instead
counts the steps the wall clock owes since the start, as a physics simulator keeping its real-time factor does: a
late call runs the steps it missed (each still one period), so the simulated clock keeps pace with the wall clock.
When the simulation cannot keep up for longer than ``max_lag`` wall seconds (the process was stopped, the machine is
saturated), the excess is forgiven: the simulation slows there rather than run a long burst.

ROS-free, standard library only.
"""

from __future__ import annotations

import math

from ..errors import DrgmmInputError


class Pacer:
    """Steps due at a real-time factor on a wall clock.

    Parameters
    ----------
    rate : float
        Simulation steps per simulated second (> 0), e.g. a controller's ``update_rate``.
    real_time_factor : float, default 1
        Simulated seconds per wall-clock second (> 0).
    max_lag : float, default 0.1
        Wall seconds of missed steps made up at most (>= 0); older ones are forgiven.

    Attributes
    ----------
    steps : int
        Steps handed out so far (:meth:`due`).
    forgiven : int
        Steps forgiven because the simulation lagged more than ``max_lag``.
    """

    def __init__(self, rate: float, real_time_factor: float = 1.0, max_lag: float = 0.1) -> None:
        for name, value in (("rate", rate), ("real_time_factor", real_time_factor)):
            if not (math.isfinite(value) and value > 0.0):
                raise DrgmmInputError(f"pacer {name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(max_lag) and max_lag >= 0.0):
            raise DrgmmInputError(f"pacer max_lag must be finite and >= 0, got {max_lag!r}")
        self.steps_per_second = float(rate) * float(real_time_factor)  # steps per wall second
        self.max_steps_behind = max(int(math.ceil(max_lag * self.steps_per_second)), 1)  # made up per call at most
        self.steps = 0
        self.forgiven = 0
        self._start: float | None = None

    def due(self, wall: float) -> int:
        """Steps to run now, at wall-clock time ``wall`` (s, non-decreasing over calls; the first call starts the
        clock and is owed one step's worth, as a timer's first period): every step the wall clock owes since the
        start, less those handed out and forgiven; at most ``max_lag`` worth (at least one step).

        Parameters
        ----------
        wall : float
            Wall-clock time (s).

        Returns
        -------
        int
        """
        if self._start is None:
            self._start = float(wall) - 1.0 / self.steps_per_second
        owed = int(math.floor((float(wall) - self._start) * self.steps_per_second + 1e-9))
        n = owed - self.steps - self.forgiven
        if n > self.max_steps_behind:
            self.forgiven += n - self.max_steps_behind
            n = self.max_steps_behind
        n = max(n, 0)
        self.steps += n
        return n
