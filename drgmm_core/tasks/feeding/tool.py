"""The feeding tool: the spoon the Panda holds, and the feeding robot (the Panda controlling the spoon frame).

The one definition of the tool: the experiments and the executor take it through :func:`feeding_robot`; the nodes'
default ``tool_offset`` / ``tool_frame`` parameters are its values, written out (``drgmm_ros.node_utils``: a real
robot's node imports no task module; tests/install/test_layers.py checks they are ``SPOON_TOOL_OFFSET``,
``SPOON_FRAME``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from ...robot.kinematics import RobotModel, load_panda

#: distance from the Panda TCP to the spoon-bowl centre along the spoon (m)
SPOON_LENGTH = 0.12
#: angle of the spoon below the TCP x axis, toward the TCP z (approach) axis (rad)
SPOON_ANGLE = 0.0


def spoon_offset(length: float = SPOON_LENGTH, angle: float = SPOON_ANGLE) -> pin.SE3:
    """TCP -> spoon frame. In TCP coordinates: spoon x = (cos a, 0, sin a), spoon y = (0, -1, 0), spoon z =
    (sin a, 0, -cos a) (the bowl normal), origin ``length`` along spoon x.

    The spoon is rigidly held by the hand: its frame is the ``panda_hand_tcp`` frame (between the fingertips,
    0.1034 m out of the flange) composed with this placement. Origin: the centre of the spoon bowl, the point
    that touches the food and the mouth. Axes: spoon x (the direction the spoon points) = TCP x turned by
    ``angle`` toward TCP z (0 by default: the handle lies straight across the fingers, horizontal when the hand
    points down), spoon z (the bowl normal) = -TCP z turned alike (*up* when the hand points down), spoon y =
    z cross x (= -TCP y). So with the Panda in its SRDF ``default`` posture (hand pointing down) the spoon frame
    is aligned with the base frame: the spoon is level, points along +x and its bowl faces up. (A bent spoon,
    ``angle`` > 0, was tried: it brings the wrist closer to the base and makes plates near the robot
    unreachable.)

    Parameters
    ----------
    length : float
        TCP to bowl centre (m).
    angle : float
        Bend of the spoon toward the TCP z axis (rad).

    Returns
    -------
    pinocchio.SE3
        The spoon frame in the TCP frame.
    """
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, 0.0, s], [0.0, -1.0, 0.0], [s, 0.0, -c]])
    return pin.SE3(R, length * R[:, 0])


SPOON_OFFSET = spoon_offset()
#: the spoon as the ``tool_offset`` parameter of the nodes (policy, executor): [x, y, z, roll, pitch, yaw] of the
#: spoon frame in the Panda TCP frame (m, rad); the one definition of the tool every node reads
SPOON_TOOL_OFFSET = (*(float(v) for v in SPOON_OFFSET.translation),
                     *(float(v) for v in pin.rpy.matrixToRpy(SPOON_OFFSET.rotation)))
#: the name of the controlled frame the spoon adds to the robot model
SPOON_FRAME = "spoon"


def feeding_robot(urdf_path: str | Path | None = None) -> RobotModel:
    """The feeding robot: the Panda arm (7 joints, fingers locked) controlling the ``spoon`` frame.

    Parameters
    ----------
    urdf_path : str or Path, optional
        The Panda URDF (default: the one of ``example-robot-data``).

    Returns
    -------
    RobotModel
        A new model (loading takes tens of milliseconds: build it once and pass it around).
    """
    return load_panda(SPOON_OFFSET, urdf_path, tool_frame=SPOON_FRAME)
