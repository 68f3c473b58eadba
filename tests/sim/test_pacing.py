"""drgmm_core.sim.pacing.Pacer: the fixed-period steps a wall clock owes a simulation at a real-time factor."""

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.sim.pacing import Pacer


def test_punctual_calls_get_the_real_time_factor_per_period():
    p = Pacer(100.0, 20.0)
    counts = [p.due(0.01 * k) for k in range(101)]
    assert counts[0] == 1  # the first call starts the clock
    assert counts[1:] == [20] * 100
    assert p.steps == 1 + 2000 and p.forgiven == 0


def test_fractional_factors_average_out():
    p = Pacer(100.0, 2.5)
    counts = [p.due(0.01 * k) for k in range(1, 401)]
    assert set(counts[1:]) <= {2, 3}
    assert abs(p.steps - (1 + 2.5 * 399)) <= 1


def test_late_calls_catch_up_so_the_simulated_clock_keeps_the_wall_clock():
    """Timer calls that fire late and irregularly (as on a loaded machine) still get every owed step: after 10 s
    of wall time the simulated clock has run 10 s x the factor."""
    rng = np.random.default_rng(0)
    p = Pacer(100.0, 20.0)
    wall, steps = 0.0, 0
    while wall < 10.0:
        steps += p.due(wall)
        wall += 0.01 + rng.exponential(0.01)  # every period late, 10 ms on average
    steps += p.due(10.0)
    assert p.forgiven == 0
    assert abs(steps - 20.0 * 100.0 * 10.0) <= 1
    # a counter of steps per call (the old rule) would have run half of them
    assert steps > 1.8 * 20 * (10.0 / 0.02)


def test_a_long_stall_is_forgiven_beyond_max_lag():
    p = Pacer(100.0, 20.0, max_lag=0.1)
    p.due(0.0)
    assert p.due(5.0) == 200  # 0.1 s of wall time at 2000 steps per second, not 5 s of them
    assert p.forgiven == 5.0 * 2000 - 200
    assert p.due(5.01) == 20  # then on pace again


def test_the_clock_never_runs_backwards():
    p = Pacer(100.0)
    p.due(1.0)
    assert p.due(0.5) == 0
    assert p.due(1.01) == 1


@pytest.mark.parametrize("kwargs", [dict(rate=0.0), dict(rate=float("nan")), dict(real_time_factor=-1.0),
                                    dict(max_lag=-0.1), dict(max_lag=float("inf"))])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(DrgmmInputError):
        Pacer(**{"rate": 100.0, **kwargs})
