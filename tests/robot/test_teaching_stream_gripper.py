"""demonstrations_from_stream with the finger joint (``drgmm demos from-bag --gripper-joint``): the opening is each
demonstration's last DoF as :func:`teaching.demonstration` records it, and a grasp made while the arm is still is
part of the motion, as teach_node's trimming keeps it."""

import numpy as np
import pytest

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.context import Context
from drgmm_core.robot.gripper import GRIPPER_DOF
from drgmm_core.robot.kinematics import PANDA_HOME, build_robot
from drgmm_core.robot.teaching import TeachSettings, demonstration, demonstrations_from_stream

RATE = 100.0


@pytest.fixture(scope="module")
def robot():
    return build_robot()


def stream():
    """1 s at rest, 2 s of arm motion, the arm still while the hand closes (0.04 -> 0.01 m in 0.3 s: 0.1 m/s, the
    Panda hand's speed, above rest_velocity; the finger's speed counts in the joint speed's norm), 1.7 s at rest."""
    t = np.arange(0.0, 5.0, 1.0 / RATE)
    u = np.clip(t - 1.0, 0.0, 2.0) / 2.0
    Q = PANDA_HOME + np.outer(0.5 * (1 - np.cos(np.pi * u)), np.linspace(0.1, 0.4, 7))
    g = 0.04 - 0.03 * np.clip((t - 3.0) / 0.3, 0.0, 1.0)
    return t, Q, g


def test_the_grasp_at_rest_is_kept_with_the_opening(robot):
    t, Q, g = stream()
    ctx = [(0.0, Context(np.array([0.3]), ("s",)))]
    settings = TeachSettings(gripper_joint="panda_finger_joint1")
    demos, skipped = demonstrations_from_stream(robot, t, Q, ctx, settings, gripper=g)
    assert skipped == [] and len(demos) == 1
    d = demos[0]
    assert d.dof_names[-1] == GRIPPER_DOF and d.dofs.shape[1] == 7
    assert d.gripper[0] == pytest.approx(0.04) and d.gripper[-1] == pytest.approx(0.01, abs=2e-3)
    assert d.duration > 2.2  # the arm's 2 s and the closing after it
    # the same as teach_node's demonstration of the whole recording
    live = demonstration(robot, t, Q, [0.3], ("s",), settings=settings, gripper=g)
    np.testing.assert_allclose(d.dofs, live.dofs, atol=1e-12)
    # without the finger joint the motion ends with the arm's
    (plain,), _ = demonstrations_from_stream(robot, t, Q, ctx, TeachSettings())
    assert plain.gripper is None and plain.duration < 2.2


def test_a_gripper_of_the_wrong_length_or_not_finite_is_one_error(robot):
    t, Q, g = stream()
    ctx = [(0.0, Context(np.array([0.3]), ("s",)))]
    for bad in (g[:-1], np.where(t > 4.0, np.nan, g)):
        with pytest.raises(DrgmmInputError, match="gripper opening needs one finite value per joint state"):
            demonstrations_from_stream(robot, t, Q, ctx, gripper=bad)
