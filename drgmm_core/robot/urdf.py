"""What a URDF describes, read from its text (ROS-free, :mod:`xml.etree`): the robot's name, its root link, its
links and joints. The one reader of a URDF's structure (the kinematics of the controlled chain are Pinocchio's:
:mod:`drgmm_core.robot.kinematics`).

:class:`LinkTransforms` is robot_state_publisher's computation: the pose of each joint's child link in its parent
link, the joint's origin composed with its motion (a rotation about the axis for ``revolute`` and ``continuous``,
a translation along it for ``prismatic``). ``fixed`` and ``planar`` joints are static (their origin, as
robot_state_publisher sends them on ``/tf_static``); ``floating`` joints are left out (their pose does not follow
from joint states). A ``<mimic>`` joint without a position of its own takes ``multiplier * position + offset`` of
the joint it mimics.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..errors import DrgmmInputError

#: URDF joint types that move (``fixed`` does not; ``floating`` and ``planar`` are not arm joints)
MOVABLE_TYPES = ("revolute", "continuous", "prismatic")
#: joint types whose child link is published once, at the joint's origin (robot_state_publisher's fixed segments)
STATIC_TYPES = ("fixed", "planar")


@dataclass(frozen=True)
class UrdfSummary:
    """The structure of a URDF.

    Attributes
    ----------
    name : str
        The ``<robot name>``.
    root : str
        The root link: the one link that is no joint's child (the robot's base frame, as robot_state_publisher
        publishes its TF tree).
    links : tuple of str
        Every link, in file order.
    joints : tuple of (str, str)
        Every joint's (name, type), in file order.
    """

    name: str
    root: str
    links: tuple[str, ...]
    joints: tuple[tuple[str, str], ...]

    @property
    def movable(self) -> tuple[str, ...]:
        """Names of the joints that move (:data:`MOVABLE_TYPES`)."""
        return tuple(n for n, t in self.joints if t in MOVABLE_TYPES)

    def has_frame(self, name: str) -> bool:
        """Whether ``name`` is a link or a joint of the URDF (Pinocchio makes a frame of each).

        Parameters
        ----------
        name : str

        Returns
        -------
        bool
        """
        return name in self.links or any(n == name for n, _ in self.joints)


def urdf_summary(xml: str) -> UrdfSummary:
    """Read a URDF's name, root link, links and joints.

    Parameters
    ----------
    xml : str
        The URDF's text (a ``robot_description``).

    Returns
    -------
    UrdfSummary

    Raises
    ------
    DrgmmInputError
        Not XML, no ``<robot>`` element, a link or joint without a name, a joint without parent or child, no link
        or more than one link that is no joint's child.
    """
    if not isinstance(xml, str) or not xml.strip():
        raise DrgmmInputError("the URDF is empty")
    try:
        root_el = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise DrgmmInputError(f"the URDF is not XML: {exc}") from None
    if root_el.tag != "robot":
        raise DrgmmInputError(f"the URDF's top element is <{root_el.tag}>, not <robot>")
    links = []
    for el in root_el.findall("link"):
        if not el.get("name"):
            raise DrgmmInputError("the URDF has a <link> without a name")
        links.append(el.get("name"))
    joints, children = [], set()
    for el in root_el.findall("joint"):
        name, kind = el.get("name"), el.get("type", "")
        parent, child = el.find("parent"), el.find("child")
        if not name or parent is None or child is None or not parent.get("link") or not child.get("link"):
            raise DrgmmInputError(f"the URDF's joint {name or '(no name)'} lacks a name, a parent or a child link")
        joints.append((name, kind))
        children.add(child.get("link"))
    roots = [ln for ln in links if ln not in children]
    if len(roots) != 1:
        raise DrgmmInputError(f"the URDF has {len(roots)} root links ({', '.join(roots) or 'none'}); a robot has "
                              "one")
    return UrdfSummary(root_el.get("name", ""), roots[0], tuple(links), tuple(joints))


def root_link(xml: str) -> str:
    """The root link of a URDF's text (:func:`urdf_summary`); DrgmmInputError when it has none or several.

    Parameters
    ----------
    xml : str
        The URDF's text.

    Returns
    -------
    str
    """
    return urdf_summary(xml).root


# ============================================================================ link transforms
@dataclass(frozen=True)
class UrdfJoint:
    """One joint of a URDF, as it places its child link in its parent link.

    Attributes
    ----------
    name, type, parent, child : str
        The joint's name and type, its parent and child links.
    origin : ndarray, shape (4, 4)
        The ``<origin xyz rpy>``: the joint frame in the parent link (R = Rz(yaw) Ry(pitch) Rx(roll)).
    axis : ndarray, shape (3,)
        The unit ``<axis xyz>`` in the joint frame (default x).
    mimic : tuple (str, float, float) or None
        ``<mimic joint multiplier offset>``: (joint, multiplier, offset).
    origin_tq : tuple
        The origin as (translation (x, y, z), unit quaternion (x, y, z, w)), plain floats.
    """

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    mimic: tuple[str, float, float] | None = None
    origin_tq: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))

    def transform_tq(self, position: float = 0.0) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """:meth:`transform` as (translation, unit quaternion (x, y, z, w)), in plain floats: what a
        ``TransformStamped`` carries, computed without a matrix (every joint state of a robot).

        Parameters
        ----------
        position : float
            The joint's position (rad or m; ignored by static joints).

        Returns
        -------
        translation : tuple of 3 floats
        quaternion : tuple of 4 floats
        """
        t, q = self.origin_tq
        if self.type in ("revolute", "continuous"):
            half = 0.5 * float(position)
            s = math.sin(half)
            ax, ay, az = self.axis
            return t, _qmul(q, (ax * s, ay * s, az * s, math.cos(half)))
        if self.type == "prismatic":
            d = self.axis * float(position)
            R = self.origin[:3, :3]
            return (t[0] + float(R[0] @ d), t[1] + float(R[1] @ d), t[2] + float(R[2] @ d)), q
        return t, q

    def motion(self, position: float) -> np.ndarray:
        """The pose of the child link in the joint frame at ``position``.

        Parameters
        ----------
        position : float
            Rad or m (static joints: ignored, the identity).

        Returns
        -------
        ndarray, shape (4, 4)
        """
        M = np.eye(4)
        if self.type in ("revolute", "continuous"):
            M[:3, :3] = _axis_angle(self.axis, float(position))
        elif self.type == "prismatic":
            M[:3, 3] = self.axis * float(position)
        return M

    def transform(self, position: float = 0.0) -> np.ndarray:
        """The pose of the child link in the parent link: the origin composed with the motion.

        Parameters
        ----------
        position : float
            Rad or m.

        Returns
        -------
        ndarray, shape (4, 4)
        """
        return self.origin @ self.motion(position)


def _qmul(a, b) -> tuple[float, float, float, float]:
    """The Hamilton product a b of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def _quaternion_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def _floats(text: str | None, n: int, default: tuple[float, ...], what: str) -> np.ndarray:
    if text is None or not text.strip():
        return np.array(default, float)
    try:
        v = np.array([float(t) for t in text.split()], float)
    except ValueError:
        v = np.array([])
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise DrgmmInputError(f"the URDF's {what} {text!r} is not {n} finite numbers")
    return v


def _origin(el, joint: str) -> tuple[np.ndarray, tuple]:
    """(the 4 x 4 origin, (translation, quaternion)) of a joint's ``<origin>``."""
    xyz = _floats(None if el is None else el.get("xyz"), 3, (0.0, 0.0, 0.0), f"joint {joint} origin xyz")
    roll, pitch, yaw = (float(v) for v in _floats(None if el is None else el.get("rpy"), 3, (0.0, 0.0, 0.0),
                                                  f"joint {joint} origin rpy"))
    X = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(roll), -np.sin(roll)], [0.0, np.sin(roll), np.cos(roll)]])
    Y = np.array([[np.cos(pitch), 0.0, np.sin(pitch)], [0.0, 1.0, 0.0], [-np.sin(pitch), 0.0, np.cos(pitch)]])
    Z = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = Z @ Y @ X
    T[:3, 3] = xyz
    return T, (tuple(float(v) for v in xyz), _quaternion_rpy(roll, pitch, yaw))


def urdf_joints(xml: str) -> tuple[UrdfJoint, ...]:
    """Every joint of a URDF with its origin, axis and mimic, in file order.

    Parameters
    ----------
    xml : str
        The URDF's text.

    Returns
    -------
    tuple of UrdfJoint

    Raises
    ------
    DrgmmInputError
        What :func:`urdf_summary` refuses; an unknown joint type, an origin or axis that is not 3 finite numbers,
        a zero axis, a mimic of a joint the URDF does not have.
    """
    urdf_summary(xml)  # the structure's checks
    out = []
    for el in ET.fromstring(xml).findall("joint"):
        name, kind = el.get("name"), el.get("type", "")
        if kind not in MOVABLE_TYPES + STATIC_TYPES + ("floating",):
            raise DrgmmInputError(f"the URDF's joint {name} has the unknown type {kind!r}")
        axis_el = el.find("axis")
        axis = _floats(None if axis_el is None else axis_el.get("xyz"), 3, (1.0, 0.0, 0.0), f"joint {name} axis")
        norm = float(np.linalg.norm(axis))
        if kind in MOVABLE_TYPES and norm < 1e-12:
            raise DrgmmInputError(f"the URDF's joint {name} has a zero axis")
        mimic_el = el.find("mimic")
        mimic = None
        if mimic_el is not None and kind in MOVABLE_TYPES:
            mult = _floats(mimic_el.get("multiplier"), 1, (1.0,), f"joint {name} mimic multiplier")[0]
            off = _floats(mimic_el.get("offset"), 1, (0.0,), f"joint {name} mimic offset")[0]
            mimic = (str(mimic_el.get("joint", "")), float(mult), float(off))
        origin, origin_tq = _origin(el.find("origin"), name)
        out.append(UrdfJoint(name, kind, el.find("parent").get("link"), el.find("child").get("link"), origin,
                             axis / norm if norm > 0 else axis, mimic, origin_tq))
    names = {j.name for j in out}
    for j in out:
        if j.mimic is not None and j.mimic[0] not in names:
            raise DrgmmInputError(f"the URDF's joint {j.name} mimics {j.mimic[0]!r}, which it does not have")
    return tuple(out)


@dataclass(frozen=True)
class LinkTransform:
    """The pose of one link in its parent link, as a ``TransformStamped`` carries it.

    Attributes
    ----------
    parent, child : str
        The links.
    translation : tuple of 3 floats
        (x, y, z) of ``child`` in ``parent``.
    quaternion : tuple of 4 floats
        The unit quaternion (x, y, z, w) of its rotation.
    joint : str
        The joint that places it.
    """

    parent: str
    child: str
    translation: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    joint: str

    @property
    def matrix(self) -> np.ndarray:
        """The pose as a 4 x 4 matrix."""
        from .frames import matrix_from_tq

        return matrix_from_tq(self.translation, self.quaternion)


class LinkTransforms:
    """The transforms robot_state_publisher publishes for a URDF (module docstring).

    Parameters
    ----------
    xml : str
        The URDF's text.

    Attributes
    ----------
    root : str
        The root link.
    static : tuple of UrdfJoint
        The ``fixed`` and ``planar`` joints (:meth:`static_transforms`).
    moving : tuple of UrdfJoint
        The ``revolute``, ``continuous`` and ``prismatic`` joints (:meth:`moving_transforms`).
    skipped : tuple of str
        The ``floating`` joints (no transform).
    """

    def __init__(self, xml: str) -> None:
        joints = urdf_joints(xml)
        self.root = urdf_summary(xml).root
        self.static = tuple(j for j in joints if j.type in STATIC_TYPES)
        self.moving = tuple(j for j in joints if j.type in MOVABLE_TYPES)
        self.skipped = tuple(j.name for j in joints if j.type == "floating")

    def static_transforms(self) -> list[LinkTransform]:
        """The child link of every static joint in its parent, at the joint's origin.

        Returns
        -------
        list of LinkTransform
        """
        return [LinkTransform(j.parent, j.child, *j.origin_tq, j.name) for j in self.static]

    def positions(self, positions: Mapping[str, float], default: float | None = None) -> dict[str, float]:
        """The position of every moving joint that has one.

        Parameters
        ----------
        positions : mapping of str to float
            Positions by joint name (a joint state's).
        default : float, optional
            The position of a joint that has none (None: it has none).

        Returns
        -------
        dict of str to float
            Given, else the mimic's (``multiplier * position + offset`` of the joint it mimics, when that one has
            a position), else ``default``.
        """
        given = {str(k): float(v) for k, v in positions.items()}
        out = {j.name: given[j.name] for j in self.moving if j.name in given}
        if default is not None:
            out.update({j.name: float(default) for j in self.moving if j.name not in out and j.mimic is None})
        for j in self.moving:
            if j.name not in out and j.mimic is not None:
                src, mult, off = j.mimic
                base = given.get(src, out.get(src, default))
                if base is not None:
                    out[j.name] = mult * float(base) + off
                elif default is not None:
                    out[j.name] = float(default)
        return out

    def moving_transforms(self, positions: Mapping[str, float], default: float | None = None
                          ) -> list[LinkTransform]:
        """The child link of every moving joint in its parent at its position (:meth:`positions`).

        Parameters
        ----------
        positions : mapping of str to float
            Positions by joint name.
        default : float, optional
            The position of a joint without one (a joint locked there); None: such a joint is left out
            (robot_state_publisher's rule for joints its joint states do not name).

        Returns
        -------
        list of LinkTransform

        Raises
        ------
        DrgmmInputError
            A position that is not finite.
        """
        q = self.positions(positions, default)
        bad = [n for n, v in q.items() if not np.isfinite(v)]
        if bad:
            raise DrgmmInputError(f"joint positions of {', '.join(bad)} are not finite")
        return [LinkTransform(j.parent, j.child, *j.transform_tq(q[j.name]), j.name) for j in self.moving
                if j.name in q]
