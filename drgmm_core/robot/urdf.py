"""What a URDF describes, read from its text (ROS-free, :mod:`xml.etree`): the robot's name, its root link, its
links and joints. The one reader of a URDF's structure (the kinematics are Pinocchio's:
:mod:`drgmm_core.robot.kinematics`)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

from ..errors import DrgmmInputError

#: URDF joint types that move (``fixed`` does not; ``floating`` and ``planar`` are not arm joints)
MOVABLE_TYPES = ("revolute", "continuous", "prismatic")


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
        """Whether ``name`` is a link or a joint of the URDF (Pinocchio makes a frame of each)."""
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
    """The root link of a URDF's text (:func:`urdf_summary`); DrgmmInputError when it has none or several."""
    return urdf_summary(xml).root
