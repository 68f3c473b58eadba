"""The peg experiment on the robot in the core (drgmm_core/experiments/peg/robot.py): the simulated teacher's 80
demonstrations (mistaught: the teacher stops 3 cm before the hole) fitted as ``drgmm fit --rho 0.998`` does, then
100 episodes of learning with the peg reward: the held-out mean policy's reward rises with separated 95 %
intervals (one seed here; the study's five: ``python -m drgmm_core.experiments.peg.robot --seeds 5``,
docs/results.md)."""

from __future__ import annotations

import pytest

from drgmm_core.experiments.peg import robot as R


@pytest.mark.slow
def test_learning_raises_the_held_out_peg_reward_with_separated_intervals():
    robot = R._robot()
    demos = R.teach(R.N_DEMOS, 0, robot, short=R.MISTAUGHT_SHORT)  # the demo's mistaught start
    assert demos.n_demos == R.N_DEMOS and demos.dof_names == ["x", "y", "z", "rx", "ry", "rz"]
    start = R.fit(demos)
    versions = R.simulate_learning(start, 100, seed=1, robot=robot)
    assert len(versions) >= 9  # an update per batch of 10 rewarded episodes (the policy acted on each)
    ev = R.heldout_evaluation([versions[0], versions[-1]], R.scenes(R.HELDOUT_SCENES, R.HELDOUT_SEED), robot)
    (m0, m1), (c0, c1) = ev["reward_mean"], ev["reward_ci95"]
    assert m1 - c1 > m0 + c0, ev
    assert ev["goal_error_mm"][1] < ev["goal_error_mm"][0]
    assert ev["no_action_rate"][0] == 0.0 and ev["no_action_rate"][1] <= 0.05  # a rare scene past the joint limits
