"""Robot kinematics with Pinocchio (ROS-free): building the robot, forward kinematics (one configuration or a
batch) and the 6-DoF pose vector. The inverse kinematics is :mod:`drgmm_core.robot.ik`.

Robot
-----
``load_panda(tool)`` builds the Franka Emika Panda of example-robot-data (the 7 arm joints; the two finger
joints are locked at their neutral value), controlling the ``panda_hand_tcp`` frame (between the fingertips,
0.1034 m out of the flange) or a tool rigidly attached to it (the feeding task's spoon:
:func:`drgmm_core.tasks.feeding.feeding_robot`).

``RobotModel.from_urdf(path, frame, joint_names, tool_offset)`` does the same for any URDF (all joints not in
``joint_names`` are locked at the neutral configuration); ``build_robot`` builds it from the nodes' parameters
(the tool as ``tool_offset`` [x, y, z, roll, pitch, yaw]).

Pose parameterisation (the 6 DoFs of the movement primitives)
-------------------------------------------------------------
A pose (p, R) of the controlled frame in the robot base frame is the vector ``y = [p; r]`` (6,):

* ``p`` (3,) the position in metres, base frame;
* ``r`` (3,) the rotation vector (axis times angle, radians) of ``R_ref^T R``: the rotation *relative to a fixed
  reference orientation* ``R_ref``, expressed in the reference frame, ``R = R_ref exp([r]_x)``. The default
  ``R_ref`` is the identity, which for the spoon frame is "spoon level, pointing along +x, bowl up": a level
  spoon turned by a yaw psi is ``r = (0, 0, psi)``, a spoon tilted tip-down by theta is ``r = (0, theta, 0)``.

``exp([r]_x)`` is :func:`rotation_vectors_to_matrices` (vectorised Rodrigues), the one rotation-vector ->
matrix map of drgmm_core (pose vectors, the policy, the batch forward kinematics' joint rotations).
``log`` gives ``|r| <= pi``; a rotation through pi has two vectors (r and -r) and a path through it jumps by
2 pi in |r|. ``poses_to_vectors`` therefore *unwraps* along a trajectory: every rotation vector is replaced by
the equivalent one ``(|r| + 2 pi k) r/|r|`` (k integer) nearest to the previous sample, so consecutive vectors
differ by about the true rotation step and the 6 DoFs are continuous (the ProMP basis can fit them). Any vector,
unwrapped or not, maps back to the same pose (exp is 2 pi periodic along the axis).

The reference orientation
-------------------------
The wrap at |r| = pi is harmless along one path (unwrapped) but not across demonstrations: two demonstrations of
the same pose near pi from ``R_ref`` get vectors of opposite signs, and their mean is no pose of either (a 6-DoF
arm's tool pointing down is at pi from the identity). :class:`PoseReference` chooses ``R_ref``: ``home``, the
controlled frame's orientation at ``q_home`` (demonstrations start there, so taught orientations stay far from
pi; known before the first demonstration, so a demo set appended demonstration by demonstration keeps one
reference), or ``identity`` (the shipped feeding models'). Teaching records the reference in the demo set, the
fit copies it into the model's provenance (:func:`store_orientation_reference`), and the policy decodes with it
(:func:`stored_orientation_reference`; a model without one: identity) and refuses a model whose reference is not
its own ``orientation_reference``'s, so teaching and acting use the same one.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pinocchio as pin

from ..errors import DrgmmInputError
from ..model.demos import REFERENCE_KEY, checked_rotation
from ..settings import Setting, setting, settings_class

PANDA_ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
PANDA_TCP_FRAME = "panda_hand_tcp"
#: the SRDF ``default`` posture (hand pointing down in front of the robot)
PANDA_HOME = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])
PANDA_HOME.flags.writeable = False  # a constant: copy it to change it
#: the home configuration of the nodes that build the robot (policy_node's IK seed, the ``home`` reference of
#: policy_node and teach_node): declared once
Q_HOME = Setting("q_home", float, tuple(float(v) for v in PANDA_HOME), "Home configuration of robot.yaml's "
                 "joint_names (the IK seed; R_ref of orientation_reference home); the Panda default is ignored for "
                 "other robots (neutral configuration).", array=True, read_only=True)


#: how the reference orientation of the pose vectors is chosen (:class:`PoseReference`)
REFERENCE_MODES = ("home", "identity")
# REFERENCE_KEY (drgmm_core.model.demos): the demo set's array and the model's provenance key of the reference


# ============================================================================ URDF location
def example_robot_data_dir() -> Path:
    """The ``robots`` folder of example-robot-data: from its Python module when it has one (older releases),
    else the cmeel prefix of any ``site-packages`` on sys.path (the pip wheel), else /opt/openrobots.

    Returns
    -------
    Path
    """
    try:  # example-robot-data < 5 ships a Python module
        import example_robot_data  # type: ignore

        getter = getattr(example_robot_data, "getModelPath", None)
        if getter is not None:
            p = Path(getter("panda_description/urdf/panda.urdf"))
            if (p / "panda_description").is_dir():
                return p
            if (p / "robots" / "panda_description").is_dir():
                return p / "robots"
    except ImportError:
        pass
    candidates = [Path(p) / "cmeel.prefix" / "share" / "example-robot-data" / "robots" for p in sys.path if p]
    candidates += [Path(p) / "share" / "example-robot-data" / "robots"
                   for p in (sys.prefix, "/opt/openrobots", "/usr/local", "/usr")]
    for c in candidates:
        if (c / "panda_description").is_dir():
            return c
    raise FileNotFoundError("example-robot-data not found: install it (pip install example-robot-data) or pass "
                            "a URDF path to RobotModel.from_urdf")


def panda_urdf_path() -> Path:
    """The Panda URDF of example-robot-data.

    Returns
    -------
    Path
    """
    return example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"


# ============================================================================ rotations and pose vectors
def _as_rotation(x) -> np.ndarray:
    return np.asarray(x, float).reshape(3, 3)


def rotation_vectors_to_matrices(r: np.ndarray) -> np.ndarray:
    """exp([r]_x): rotation vectors (axis times angle) to rotation matrices, vectorised Rodrigues.

    Parameters
    ----------
    r : ndarray, shape (T, 3) or (3,)
        Rotation vectors (rad); any length (exp is 2 pi periodic along the axis).

    Returns
    -------
    ndarray, shape (T, 3, 3)
        R_t = I + a_t [r_t]_x + b_t [r_t]_x^2 with a = sin|r| / |r|, b = (1 - cos|r|) / |r|^2 (their Taylor
        series below |r| = 1e-4).
    """
    r = np.asarray(r, float).reshape(-1, 3)
    th2 = np.einsum("ij,ij->i", r, r)
    th = np.sqrt(th2)
    small = th < 1e-4
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    K = np.zeros((len(r), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
    R = a[:, None, None] * K + b[:, None, None] * (K @ K)
    R[:, 0, 0] += 1.0
    R[:, 1, 1] += 1.0
    R[:, 2, 2] += 1.0
    return R


def split_pose_vectors(Y: np.ndarray, reference: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pose vectors to positions and rotation matrices (the targets of :meth:`drgmm_core.robot.ik.Clik.solve_path`).

    Parameters
    ----------
    Y : ndarray, shape (T, 6) or (6,)
        [p; r] per pose.
    reference : ndarray, shape (3, 3), optional
        R_ref (default identity).

    Returns
    -------
    P : ndarray, shape (T, 3)
    R : ndarray, shape (T, 3, 3)
        R_t = R_ref exp([r_t]_x).
    """
    Y = np.asarray(Y, float).reshape(-1, 6)
    R = rotation_vectors_to_matrices(Y[:, 3:])
    if reference is not None:
        R = _as_rotation(reference) @ R
    return Y[:, :3].copy(), R


def pose_to_vector(pose, reference: np.ndarray | None = None) -> np.ndarray:
    """(p, R) tuple, pin.SE3 or 4x4 matrix -> y = [p; log3(R_ref^T R)] (6,).

    Parameters
    ----------
    pose : SE3, (4, 4) array or (p, R)
        The pose.
    reference : (3, 3) array, optional
        R_ref (default identity).

    Returns
    -------
    (6,) array
    """
    p, R = split_pose(pose)
    Rr = np.eye(3) if reference is None else _as_rotation(reference)
    return np.concatenate([p, pin.log3(Rr.T @ R)])


def vector_to_pose(y: np.ndarray, reference: np.ndarray | None = None, as_se3: bool = False):
    """y = [p; r] (6,) -> (p, R) with R = R_ref exp(r), or a pin.SE3 with ``as_se3``.

    Parameters
    ----------
    y : (6,) array
        Pose vector [p; r].
    reference : (3, 3) array, optional
        R_ref (default identity).
    as_se3 : bool
        Return a pin.SE3.

    Returns
    -------
    (p, R) or SE3
    """
    P, R = split_pose_vectors(np.asarray(y, float).reshape(6), reference)
    if as_se3:
        return pin.SE3(R[0], P[0])
    return P[0], R[0]


def unwrap_rotation_vectors(r: np.ndarray) -> np.ndarray:
    """(T, 3) rotation vectors -> the equivalent vectors (|r_t| + 2 pi k) r_t/|r_t| nearest to the previous one.

    Parameters
    ----------
    r : (T, 3) array
        Rotation vectors.

    Returns
    -------
    (T, 3) array
    """
    r = np.array(r, float).reshape(-1, 3)
    out = r.copy()
    for t in range(1, len(r)):
        prev = out[t - 1]
        theta = float(np.linalg.norm(r[t]))
        if theta > 1e-9:
            axis = r[t] / theta
        else:
            n_prev = float(np.linalg.norm(prev))
            if n_prev < 1e-9:
                continue
            axis, theta = prev / n_prev, 0.0
        # (theta + 2 pi k) axis closest to prev: k from the projection of prev on the axis
        k0 = np.round((float(axis @ prev) - theta) / (2 * np.pi))
        cands = [(theta + 2 * np.pi * k) * axis for k in (k0 - 1, k0, k0 + 1)]
        out[t] = min(cands, key=lambda c: float(np.sum((c - prev) ** 2)))
    return out


def poses_to_vectors(poses, reference: np.ndarray | None = None, unwrap: bool = True) -> np.ndarray:
    """A trajectory of poses (sequence of SE3 / (p, R) / 4x4, or an array (T, 4, 4)) -> (T, 6), continuous.

    Parameters
    ----------
    poses : sequence of poses or (T, 4, 4) array
        The trajectory.
    reference : (3, 3) array, optional
        R_ref (default identity).
    unwrap : bool
        Make the rotation vectors continuous (:func:`unwrap_rotation_vectors`).

    Returns
    -------
    (T, 6) array
    """
    Y = np.stack([pose_to_vector(p, reference) for p in _iter_poses(poses)])
    if unwrap:
        Y[:, 3:] = unwrap_rotation_vectors(Y[:, 3:])
    return Y


def vectors_to_poses(Y: np.ndarray, reference: np.ndarray | None = None) -> list[pin.SE3]:
    """Pose vectors (T, 6) -> T pin.SE3.

    Parameters
    ----------
    Y : (T, 6) array
        Pose vectors.
    reference : (3, 3) array, optional
        R_ref (default identity).

    Returns
    -------
    list of SE3
    """
    P, R = split_pose_vectors(Y, reference)
    return [pin.SE3(Rt, p) for p, Rt in zip(P, R)]


def split_pose(pose) -> tuple[np.ndarray, np.ndarray]:
    """(p, R) from a pin.SE3, a 4x4 matrix or a (p, R) pair.

    Parameters
    ----------
    pose : SE3, (4, 4) array or (p, R)
        The pose.

    Returns
    -------
    p : (3,) array
    R : (3, 3) array
    """
    if isinstance(pose, pin.SE3):
        return np.array(pose.translation, float), np.array(pose.rotation, float)
    if isinstance(pose, (tuple, list)) and len(pose) == 2:
        return np.asarray(pose[0], float).reshape(3), _as_rotation(pose[1])
    a = np.asarray(pose, float)
    if a.shape == (4, 4):
        return a[:3, 3].copy(), a[:3, :3].copy()
    raise DrgmmInputError(f"a pose must be a pin.SE3, a 4x4 matrix or (p, R); got shape {np.shape(pose)}")


def _iter_poses(poses) -> Iterable:
    if isinstance(poses, np.ndarray) and poses.ndim == 3 and poses.shape[1:] == (4, 4):
        return list(poses)
    return list(poses)


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix, robust near 0 and pi.

    Parameters
    ----------
    R : (3, 3) array
        Rotation matrix.

    Returns
    -------
    float
    """
    return float(np.linalg.norm(pin.log3(_as_rotation(R))))


# ============================================================================ continuous joints
#: Pinocchio's continuous (revolute unbounded) joints, stored as (cos, sin), and the revolute joint of the same axis
_UNBOUNDED = {"JointModelRUBX": "JointModelRX", "JointModelRUBY": "JointModelRY", "JointModelRUBZ": "JointModelRZ",
              "JointModelRevoluteUnboundedUnaligned": "JointModelRevoluteUnaligned"}


def _joint_axis(model: pin.Model, joint: int) -> np.ndarray:
    """The unit rotation axis of a 1-DoF revolute joint in its own frame (its local Jacobian's angular column)."""
    data = model.createData()
    J = pin.computeJointJacobian(model, data, pin.neutral(model), joint)
    axis = np.array(np.asarray(J, float).reshape(6, model.nv)[3:, model.joints[joint].idx_v])
    return axis / np.linalg.norm(axis)


def angle_model(model: pin.Model) -> pin.Model:
    """The same kinematic tree with every continuous joint made an unlimited revolute joint of the same axis.

    Pinocchio stores a continuous joint's configuration as (cos, sin) (nq = 2, nv = 1); the revolute joint with
    infinite position limits has the same motion and takes the angle itself, so every configuration of the
    returned model is a vector of nv angles (the public API of :class:`RobotModel`). Inertias, velocity and effort
    limits and frames (same ids) are kept.

    Parameters
    ----------
    model : pinocchio.Model
        A model whose joints are revolute, prismatic or continuous.

    Returns
    -------
    pinocchio.Model
        nq == nv; ``model`` itself when it has no continuous joint.
    """
    kinds = [model.joints[i].shortname() for i in range(1, model.njoints)]
    if not any(k in _UNBOUNDED for k in kinds):
        return model
    out = pin.Model()
    out.name = model.name
    for i, kind in enumerate(kinds, start=1):
        j = model.joints[i]
        qs, vs = slice(j.idx_q, j.idx_q + j.nq), slice(j.idx_v, j.idx_v + j.nv)
        lo, hi = np.array(model.lowerPositionLimit[qs]), np.array(model.upperPositionLimit[qs])
        if kind in _UNBOUNDED:
            if kind == "JointModelRevoluteUnboundedUnaligned":
                jm = pin.JointModelRevoluteUnaligned(_joint_axis(model, i))
            else:
                jm = getattr(pin, _UNBOUNDED[kind])()
            lo, hi = np.array([-np.inf]), np.array([np.inf])
        else:
            jm = j
        jid = out.addJoint(int(model.parents[i]), jm, model.jointPlacements[i], model.names[i],
                           np.array(model.effortLimit[vs]), np.array(model.velocityLimit[vs]), lo, hi)
        out.appendBodyToJoint(jid, model.inertias[i], pin.SE3.Identity())
    for f in list(model.frames)[1:]:  # frame 0 is the universe in both
        out.addFrame(pin.Frame(f), False)
    return out


# ============================================================================ the reference orientation
@settings_class
class PoseReference:
    """The reference orientation R_ref of the pose vectors (module docstring; ``PoseReference.TABLE``)."""

    orientation_reference: str = setting("home", "Reference orientation R_ref of the taught pose vectors: home = "
                                         "the controlled frame's orientation at q_home (keeps taught tools away "
                                         "from the rotation vector's wrap at pi), identity = the base frame's "
                                         "(the shipped feeding models'). Teaching and acting must use the same: "
                                         "the policy refuses a model taught with another.",
                                         choices=REFERENCE_MODES, read_only=True)

    def matrix(self, robot: "RobotModel") -> np.ndarray:
        """R_ref for ``robot``.

        Parameters
        ----------
        robot : RobotModel
            Its controlled frame and ``q_home``.

        Returns
        -------
        ndarray, shape (3, 3)
        """
        if self.orientation_reference == "identity":
            return np.eye(3)
        return robot.fk(robot.q_home)[1]


def mean_orientation(R: np.ndarray) -> np.ndarray:
    """The mean of rotations (scipy's chordal L2 mean): a reference for a fixed set of demonstrations.

    Parameters
    ----------
    R : ndarray, shape (N, 3, 3)

    Returns
    -------
    ndarray, shape (3, 3)
    """
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, float).reshape(-1, 3, 3)).mean().as_matrix()


def store_orientation_reference(provenance: dict, reference: np.ndarray) -> dict:
    """A model's provenance with the reference orientation it was taught with (:data:`REFERENCE_KEY`).

    Parameters
    ----------
    provenance : dict
        A model's ``provenance_`` (not changed).
    reference : ndarray, shape (3, 3)
        A rotation matrix.

    Returns
    -------
    dict
        A copy with the 9 floats, row-major.
    """
    R = checked_rotation(reference, "the reference orientation")
    return dict(provenance, **{REFERENCE_KEY: [float(v) for v in R.reshape(-1)]})


def stored_orientation_reference(provenance: dict) -> np.ndarray:
    """The reference orientation a model's provenance holds; the identity when it holds none.

    Parameters
    ----------
    provenance : dict
        A model's ``provenance_``.

    Returns
    -------
    ndarray, shape (3, 3)

    Raises
    ------
    DrgmmInputError
        A stored value that is not 9 numbers of a rotation matrix.
    """
    value = provenance.get(REFERENCE_KEY) if isinstance(provenance, dict) else None
    if value is None:
        return np.eye(3)
    return checked_rotation(value, f"the model's {REFERENCE_KEY}")


# ============================================================================ robot model
class RobotModel:
    """Kinematics of a serial arm for one controlled frame (the IK is :class:`drgmm_core.robot.ik.Clik`).

    Parameters
    ----------
    model : pinocchio.Model
        Only the controlled joints, revolute, prismatic or continuous; ``from_urdf`` reduces a full URDF. A
        continuous joint is made a revolute joint without position limits (:func:`angle_model`): every joint
        vector holds one value per joint, a continuous joint's angle unbounded.
    frame : str
        Name of the controlled frame (already in the model).
    q_home : ndarray, shape (n,), optional
        A default configuration (the IK's warm start), default the neutral one; clipped to the limits.
    joint_names : sequence of str, optional
        Names of the n joints (default: the model's joint names).

    Attributes
    ----------
    nq : int
        n, the number of joints.
    lower, upper, velocity_limit : ndarray, shape (n,)
        The URDF's joint position limits (rad or m; -inf and inf for a continuous joint) and velocity limits.
    unbounded : ndarray of bool, shape (n,)
        The joints without position limits (continuous).
    q_home : ndarray, shape (n,)
    frame_id : int
        Pinocchio id of the controlled frame.
    data : pinocchio.Data
        Scratch data of the ``fk*`` methods (not thread-safe).
    """

    def __init__(self, model: pin.Model, frame: str, q_home: np.ndarray | None = None,
                 joint_names: Sequence[str] | None = None) -> None:
        if not model.existFrame(frame):
            raise DrgmmInputError(f"frame {frame!r} is not in the model")
        model = angle_model(model)
        if model.nq != model.nv or any(model.joints[i].nv != 1 for i in range(1, model.njoints)):
            raise DrgmmInputError("RobotModel handles revolute, continuous and prismatic joints only")
        self.model = model
        self.data = model.createData()
        self.frame = frame
        self.frame_id = model.getFrameId(frame)
        self.lower = np.array(model.lowerPositionLimit, float)
        self.upper = np.array(model.upperPositionLimit, float)
        self.velocity_limit = np.array(model.velocityLimit, float)
        self.unbounded = ~(np.isfinite(self.lower) & np.isfinite(self.upper))
        self.joint_names = list(joint_names) if joint_names is not None else [
            model.names[i] for i in range(1, model.njoints)]
        q = pin.neutral(model) if q_home is None else np.asarray(q_home, float)
        self.q_home = np.clip(q, self.lower, self.upper)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_urdf(cls, urdf_path: str | Path, frame: str, joint_names: Sequence[str] | None = None,
                  tool_offset: pin.SE3 | np.ndarray | None = None, tool_frame: str = "tool",
                  q_home: np.ndarray | None = None, urdf_xml: str | None = None) -> "RobotModel":
        """Build from any URDF: keep ``joint_names`` (default: every non-fixed joint), lock the others at the
        neutral configuration; control ``frame`` or, with ``tool_offset`` (SE3 or 4x4 of the tool in ``frame``),
        a new frame ``tool_frame`` rigidly attached to it. ``urdf_xml``: the URDF's text itself (what
        robot_state_publisher's ``robot_description`` holds), read instead of the file; ``urdf_path`` then only
        names it in messages.

        Parameters
        ----------
        urdf_path : str or Path
            The URDF file (or only its name, with ``urdf_xml``).
        frame : str
            The controlled frame.
        joint_names : sequence of str, optional
            Joints kept (default every non-fixed one).
        tool_offset : SE3 or (4, 4) array, optional
            Tool in ``frame``.
        tool_frame : str
            Name of the tool's frame.
        q_home : (n,) array, optional
            Home configuration.
        urdf_xml : str, optional
            The URDF's text.

        Returns
        -------
        RobotModel
        """
        full = pin.buildModelFromXML(urdf_xml) if urdf_xml else pin.buildModelFromUrdf(str(urdf_path))
        if joint_names is not None:
            missing = [j for j in joint_names if not full.existJointName(j)]
            if missing:
                raise DrgmmInputError(f"joints not in {urdf_path}: {missing}")
            keep = {full.getJointId(j) for j in joint_names}
            lock = [i for i in range(1, full.njoints) if i not in keep]
            model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        else:
            model = full
        if not model.existFrame(frame):
            raise DrgmmInputError(f"frame {frame!r} is not in {urdf_path}")
        name = frame
        if tool_offset is not None:
            off = tool_offset if isinstance(tool_offset, pin.SE3) else pin.SE3(np.asarray(tool_offset, float))
            parent = model.frames[model.getFrameId(frame)]
            model.addFrame(pin.Frame(tool_frame, parent.parentJoint, model.getFrameId(frame),
                                     parent.placement * off, pin.FrameType.OP_FRAME))
            name = tool_frame
        return cls(model, name, q_home, joint_names)

    # ------------------------------------------------------------------ kinematics
    @property
    def nq(self) -> int:
        """Number of joints n kept."""
        return self.model.nq

    def check_q(self, q: np.ndarray) -> np.ndarray:
        """q as a float vector (n,); DrgmmInputError for another length.

        Parameters
        ----------
        q : (n,) array_like
            Joint positions.

        Returns
        -------
        (n,) array
        """
        q = np.asarray(q, float).reshape(-1)
        if q.shape != (self.nq,):
            raise DrgmmInputError(f"q must have {self.nq} values, got {q.shape}")
        return q

    def fk_se3(self, q: np.ndarray) -> pin.SE3:
        """Pose of the controlled frame in the base frame, as a pin.SE3 (a copy).

        Parameters
        ----------
        q : (n,) array
            Joint positions.

        Returns
        -------
        SE3
        """
        q = self.check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        M = self.data.oMf[self.frame_id]
        return pin.SE3(np.array(M.rotation), np.array(M.translation))  # a copy, not a view into data

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and rotation (3, 3) of the controlled frame in the base frame.

        Parameters
        ----------
        q : (n,) array
            Joint positions.

        Returns
        -------
        p : (3,) array
        R : (3, 3) array
        """
        M = self.fk_se3(q)
        return np.array(M.translation), np.array(M.rotation)

    def fk_matrix(self, q: np.ndarray) -> np.ndarray:
        """Homogeneous 4x4 of the controlled frame.

        Parameters
        ----------
        q : (n,) array
            Joint positions.

        Returns
        -------
        (4, 4) array
        """
        return self.fk_se3(q).homogeneous

    def fk_vector(self, q: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        """Pose vector (:func:`pose_to_vector`) of the controlled frame.

        Parameters
        ----------
        q : (n,) array
            Joint positions.
        reference : (3, 3) array, optional
            R_ref (default identity).

        Returns
        -------
        (6,) array
        """
        return pose_to_vector(self.fk_se3(q), reference)

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether ``q`` is within the joint position limits.

        Parameters
        ----------
        q : (n,) array
            Joint positions.
        tol : float
            Slack on each limit.

        Returns
        -------
        bool
        """
        q = np.asarray(q, float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def speed_ratio(self, Q: np.ndarray, duration: float) -> float:
        """Largest |dq/dt| / velocity limit of a joint path Q (T, nq) sampled uniformly over ``duration`` s
        (> 1: the path is too fast for the robot, or it jumps between IK branches).

        Parameters
        ----------
        Q : (T, n) array
            Joint path.
        duration : float
            Its duration (s).

        Returns
        -------
        float
        """
        Q = np.asarray(Q, float)
        if len(Q) < 2:
            return 0.0
        v = np.abs(np.diff(Q, axis=0)) * (len(Q) - 1) / float(duration)
        lim = np.where(self.velocity_limit > 0, self.velocity_limit, np.inf)
        return float(np.max(v / lim))

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """A configuration uniform in the limits shrunk by ``margin``.

        Parameters
        ----------
        rng : numpy.random.Generator
            Draws ``rng.random(n)``.
        margin : float
            Distance (rad or m) kept from each limit, at most half the joint's range; a joint without limits is
            drawn in [-pi, pi].

        Returns
        -------
        ndarray, shape (n,)
        """
        lower = np.where(self.unbounded, -np.pi, self.lower)
        upper = np.where(self.unbounded, np.pi, self.upper)
        m = np.where(self.unbounded, 0.0, np.minimum(float(margin), 0.5 * (upper - lower)))
        lo, hi = lower + m, upper - m
        return lo + rng.random(self.nq) * (hi - lo)


def load_panda(tool: pin.SE3 | np.ndarray | None = None, urdf_path: str | Path | None = None,
               tool_frame: str = "tool") -> RobotModel:
    """The Panda arm (7 joints, fingers locked) controlling the ``panda_hand_tcp`` frame, or with ``tool`` (the
    placement of a tool in the TCP frame, SE3 or 4x4) a new frame ``tool_frame`` rigidly attached to it.

    Parameters
    ----------
    tool : SE3 or (4, 4) array, optional
        Tool placement in the TCP frame.
    urdf_path : str or Path, optional
        Another Panda URDF (default :func:`panda_urdf_path`).
    tool_frame : str
        Name of the tool's frame.

    Returns
    -------
    RobotModel
    """
    path = panda_urdf_path() if urdf_path is None else Path(urdf_path)
    return RobotModel.from_urdf(path, PANDA_TCP_FRAME, PANDA_ARM_JOINTS, tool_offset=tool, tool_frame=tool_frame,
                                q_home=PANDA_HOME)


# ============================================================================ the robot from parameters
#: no tool: control the tip frame itself
NO_TOOL = (0.0,) * 6


def tool_offset_se3(xyzrpy: Sequence[float]) -> pin.SE3:
    """A tool placement from the nodes' ``tool_offset`` parameter.

    Parameters
    ----------
    xyzrpy : sequence of 6 floats
        [x, y, z, roll, pitch, yaw] (m, rad) of the tool in the tip frame.

    Returns
    -------
    pin.SE3
        R = Rz(yaw) Ry(pitch) Rx(roll), translation (x, y, z).
    """
    v = np.asarray(xyzrpy, float).reshape(-1)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise DrgmmInputError(f"a tool offset is 6 finite values [x, y, z, roll, pitch, yaw], got {list(v)}")
    return pin.SE3(pin.rpy.rpyToMatrix(float(v[3]), float(v[4]), float(v[5])), v[:3].copy())


def build_robot(urdf_path: str | None = None, tip_frame: str = PANDA_TCP_FRAME,
                joint_names: Sequence[str] = PANDA_ARM_JOINTS, tool_offset: Sequence[float] = NO_TOOL,
                tool_frame: str = "tool", q_home: Sequence[float] | None = PANDA_HOME,
                urdf_xml: str = "") -> RobotModel:
    """The controlled robot from the nodes' parameters.

    Parameters
    ----------
    urdf_path : str, optional
        None or "": the Panda of example-robot-data.
    tip_frame : str
        Frame of the URDF the tool is attached to.
    joint_names : sequence of str
        The joints to control (the others are locked at the neutral configuration).
    tool_offset : sequence of 6 floats
        [x, y, z, roll, pitch, yaw] of the tool in ``tip_frame``; all zeros: control ``tip_frame`` itself.
    tool_frame : str
        Name of the tool frame added to the model.
    q_home : sequence of floats, optional
        Home configuration of ``joint_names``; the Panda default is ignored (neutral configuration) when its
        length is not the number of joints.
    urdf_xml : str, optional
        The URDF's text (a ``robot_description`` parameter); when given it is used and ``urdf_path`` is not read.

    Returns
    -------
    RobotModel

    Raises
    ------
    DrgmmInputError
        A missing URDF, unknown joints or frame, a bad tool offset or q_home, a URDF pinocchio cannot parse.
    """
    path = "robot_description" if urdf_xml else panda_urdf_path() if not urdf_path else urdf_path
    if not urdf_xml and not Path(path).is_file():  # before pinocchio, whose parser prints its own lines
        raise DrgmmInputError(f"URDF {path}: no such file")
    joints = list(joint_names)
    if not joints:
        raise DrgmmInputError("joint_names is empty")
    off = np.asarray(tool_offset, float).reshape(-1)
    se3 = None if off.shape == (6,) and not off.any() else tool_offset_se3(off)
    home = None if q_home is None else np.asarray(q_home, float).reshape(-1)
    if home is not None and home.shape != (len(joints),):
        if home.shape == PANDA_HOME.shape and np.array_equal(home, PANDA_HOME):
            home = None
        else:
            raise DrgmmInputError(f"q_home has {home.size} values for {len(joints)} joints")
    try:
        return RobotModel.from_urdf(path, tip_frame, joints, tool_offset=se3, tool_frame=tool_frame, q_home=home,
                                    urdf_xml=urdf_xml or None)
    except DrgmmInputError:
        raise
    except (OSError, ValueError, RuntimeError) as exc:  # pinocchio's URDF parser errors
        raise DrgmmInputError(f"cannot build the robot from {path}: {str(exc).strip().splitlines()[0]}") from None


# ============================================================================ batch forward kinematics
_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def _joint_kind(joint) -> tuple[str, np.ndarray] | None:
    """('R' | 'P', unit axis) of a 1-DoF pinocchio joint model, None when not supported by the batch FK."""
    name = joint.shortname()
    for prefix, kind in (("JointModelR", "R"), ("JointModelP", "P")):
        if name.startswith(prefix):
            rest = name[len(prefix):]
            if rest in _AXES:
                return kind, _AXES[rest]
            if rest in ("evoluteUnaligned", "rismaticUnaligned"):
                axis = np.asarray(joint.extract().axis, float).reshape(3)
                return kind, axis / np.linalg.norm(axis)
    return None


class BatchForwardKinematics:
    """Forward kinematics of a :class:`RobotModel` for many configurations at once.

    Revolute and prismatic joints (aligned or not) are computed in numpy, one batched product per joint (a
    joint rotation is :func:`rotation_vectors_to_matrices` of angle times axis); a model with any other joint
    type falls back to pinocchio, configuration by configuration (with ``robot.data``).

    Parameters
    ----------
    robot : RobotModel
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        m = robot.model
        self.parents = [int(m.parents[i]) for i in range(m.njoints)]
        self.placements = [np.array(m.jointPlacements[i].homogeneous) for i in range(m.njoints)]
        self.idx_q = [int(m.joints[i].idx_q) for i in range(m.njoints)]
        kinds = [_joint_kind(m.joints[i]) for i in range(1, m.njoints)]
        self.vectorised = all(k is not None for k in kinds)
        self.kinds = [None, *kinds]
        frame = m.frames[robot.frame_id]
        self.frame_joint = int(frame.parentJoint)
        self.frame_placement = np.array(frame.placement.homogeneous)

    def __call__(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World placements of every joint and of the controlled frame.

        Parameters
        ----------
        Q : ndarray, shape (T, n)

        Returns
        -------
        joints : ndarray, shape (T, njoints, 4, 4)
            Index 0 is the universe (identity).
        frame : ndarray, shape (T, 4, 4)
            The controlled frame.
        """
        Q = np.asarray(Q, float)
        if Q.ndim != 2 or Q.shape[1] != self.robot.nq:
            raise DrgmmInputError(f"configurations must be (T, {self.robot.nq}), got {Q.shape}")
        if not self.vectorised:
            return self._pinocchio(Q)
        T = len(Q)
        n = len(self.parents)
        out = np.empty((T, n, 4, 4))
        out[:, 0] = np.eye(4)
        for i in range(1, n):
            kind, axis = self.kinds[i]
            J = np.tile(np.eye(4), (T, 1, 1))
            q = Q[:, self.idx_q[i]]
            if kind == "R":
                J[:, :3, :3] = rotation_vectors_to_matrices(q[:, None] * axis)
            else:
                J[:, :3, 3] = q[:, None] * axis
            out[:, i] = out[:, self.parents[i]] @ (self.placements[i] @ J)
        return out, out[:, self.frame_joint] @ self.frame_placement

    def _pinocchio(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m, d = self.robot.model, self.robot.data
        T, n = len(Q), len(self.parents)
        out = np.empty((T, n, 4, 4))
        tool = np.empty((T, 4, 4))
        for t in range(T):
            pin.forwardKinematics(m, d, Q[t])
            pin.updateFramePlacement(m, d, self.robot.frame_id)
            for i in range(n):
                out[t, i] = d.oMi[i].homogeneous
            tool[t] = d.oMf[self.robot.frame_id].homogeneous
        return out, tool
