"""The policy with a gripper DoF (drgmm_core.robot.policy + drgmm_core.robot.gripper): the arm's DoFs are executed
as without it, the decoded opening comes with the action, and its crossings give the gripper's commands at the
demonstrated phases."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.robot.gripper import GripperSettings, gripper_switches
from drgmm_core.robot.kinematics import PANDA_ARM_JOINTS, load_panda
from gripperutil import CLOSE, OPEN, gripper_model


@pytest.fixture(scope="module")
def model():
    return gripper_model()


def test_a_model_with_the_gripper_dof_acts_the_arm_and_decodes_the_opening(model):
    from drgmm_core.robot.policy import Policy

    policy = Policy(model, load_panda())
    assert policy.joint_space and policy.gripper_index == 7
    a = policy.act([0.1])
    assert a.ok, a.message
    assert a.joint_names == list(PANDA_ARM_JOINTS) and a.positions.shape[1] == 7
    z = np.linspace(0.0, 1.0, len(a.gripper))
    assert len(a.gripper) == len(a.times) - a.motion_start
    assert a.gripper[0] > 0.035 and a.gripper[np.searchsorted(z, 0.5)] < 0.005 and a.gripper[-1] > 0.035
    s = gripper_switches(a.times[a.motion_start:], a.gripper, GripperSettings())
    assert [x.closing for x in s] == [True, False]
    assert [x.waypoint / (len(z) - 1) for x in s] == pytest.approx([CLOSE, OPEN], abs=0.03)
    assert s[0].position == 0.0 and s[1].position == 0.04


def test_a_model_without_the_gripper_dof_has_no_opening():
    from drgmm_core.robot.policy import Policy
    from drgmm_core.experiments import shipped

    from drgmm_core.model import DrGmmModel
    policy = Policy(DrGmmModel.load(shipped.path_of("feeding")), load_panda())
    assert policy.gripper_index is None


def test_a_pose_model_with_the_gripper_dof_goes_through_the_ik_and_decodes_the_opening():
    from drgmm_core.robot.policy import Policy
    from gripperutil import gripper_pose_model

    policy = Policy(gripper_pose_model(), load_panda())
    assert not policy.joint_space and policy.gripper_index == 6
    a = policy.act([-0.1])
    assert a.ok, a.message
    assert a.ik_iterations > 0 and a.poses.shape[1] == 6 and a.positions.shape[1] == 7
    s = gripper_switches(a.times[a.motion_start:], a.gripper)
    assert [x.closing for x in s] == [True, False]
    assert [x.waypoint / (len(a.gripper) - 1) for x in s] == pytest.approx([CLOSE, OPEN], abs=0.03)
