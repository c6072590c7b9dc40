"""URDF parsing into a plain joint tree (yourdfpy is used for parsing only, never for kinematics).

This is the lowest layer: both the spec cross-checks and the robot model read a URDF through
:func:`load_urdf`, so both agree on names, parents and joint types.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vkctask.errors import ModelError

MOVABLE_TYPES = frozenset({"revolute", "continuous", "prismatic"})
SUPPORTED_TYPES = MOVABLE_TYPES | {"fixed"}


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint. ``origin`` is the pose of the child frame in the parent frame at q = 0."""

    name: str
    type: str
    parent: str
    child: str
    origin: NDArray[np.float64]
    axis: NDArray[np.float64]
    lower: float = -np.inf
    upper: float = np.inf
    velocity: float = np.inf
    mimic_joint: str | None = None
    mimic_multiplier: float = 1.0
    mimic_offset: float = 0.0

    @property
    def movable(self) -> bool:
        """Whether the joint moves (revolute, continuous or prismatic)."""
        return self.type in MOVABLE_TYPES


@dataclass(frozen=True)
class UrdfInertial:
    """A link's ``<inertial>``: mass (kg), the inertia tensor (kg·m², 3×3, about the centre of
    mass, in the ``origin`` frame) and ``origin``, the pose of that frame in the link frame.
    """

    mass: float
    inertia: NDArray[np.float64]
    origin: NDArray[np.float64]


@dataclass(frozen=True)
class UrdfTree:
    """A URDF's kinematic tree: links, joints by name, and the parent joint of each child link.

    Frozen: parsed once per spec (:meth:`vkctask.spec.Spec.urdf_tree`) and passed on.
    """

    name: str
    root: str
    links: list[str]
    joints: dict[str, UrdfJoint]
    parent_joint: dict[str, str] = field(default_factory=dict)  # child link -> joint name
    source: str = ""
    inertials: dict[str, UrdfInertial] = field(default_factory=dict)  # links that have one

    def path_joints(self, ancestor: str, descendant: str) -> list[str]:
        """Joint names on the path ``ancestor → descendant`` (root-first order).

        Raises :class:`ModelError` when ``descendant`` does not descend from ``ancestor``.
        """
        for link in (ancestor, descendant):
            if link not in self.parent_joint and link != self.root:
                raise ModelError(f"unknown link {link!r} in URDF {self.source or self.name!r}")
        out: list[str] = []
        link = descendant
        while link != ancestor:
            jname = self.parent_joint.get(link)
            if jname is None:
                raise ModelError(f"link {descendant!r} does not descend from {ancestor!r}")
            out.append(jname)
            link = self.joints[jname].parent
        return out[::-1]

    def is_ancestor(self, ancestor: str, descendant: str) -> bool:
        """Whether link ``ancestor`` is on the path from the root to ``descendant``."""
        try:
            self.path_joints(ancestor, descendant)
        except ModelError:
            return False
        return True


def _parse_xml(data: bytes, name: str) -> Any:
    """The ``<robot>`` element of a URDF document, or one :class:`ModelError` line saying what
    is wrong: an empty file, not XML (with line and column), or another root element.
    """
    from lxml import etree

    if not data.strip():
        raise ModelError(f"URDF {name} is empty")
    parser = etree.XMLParser(remove_blank_text=True, resolve_entities=False, no_network=True)
    try:
        root = etree.fromstring(data, parser=parser)
    except etree.XMLSyntaxError as err:
        line, column = err.position
        reason = err.error_log.last_error.message if err.error_log else err.msg
        raise ModelError(
            f"URDF {name} is not well-formed XML: line {line}, column {column}: {reason}"
        ) from None
    except ValueError as err:  # e.g. an encoding declaration lxml cannot honour
        raise ModelError(f"URDF {name} is not XML: {err}") from None
    etree.strip_tags(root, etree.Comment)
    tag = etree.QName(root).localname if isinstance(root.tag, str) else str(root.tag)
    if tag != "robot":
        raise ModelError(f"URDF {name}: the root element is <{tag}>, expected <robot>")
    if "name" not in root.attrib:
        raise ModelError(f"URDF {name}: <robot> needs a name attribute")
    for elem in root:
        if elem.tag not in ("link", "joint"):
            continue
        where = f"URDF {name}:{elem.sourceline}: <{elem.tag}>"
        if "name" not in elem.attrib:
            raise ModelError(f"{where} needs a name attribute")
        if elem.tag == "joint":
            if "type" not in elem.attrib:
                raise ModelError(f"{where} {elem.attrib['name']!r} needs a type attribute")
            for part in ("parent", "child"):
                sub = elem.find(part)
                if sub is None or "link" not in sub.attrib:
                    raise ModelError(f'{where} {elem.attrib["name"]!r} needs <{part} link="..."/>')
    return root


def load_urdf(source: str | Path, *, text: str | None = None) -> UrdfTree:
    """Parse a URDF file (or ``text``) without loading meshes.

    Supports revolute, continuous, prismatic, fixed and mimic joints; ``package://`` mesh
    references are ignored. Floating and planar joints raise :class:`ModelError` (a spec adds
    a planar base itself, see ``robot.planar_base``).
    """
    import yourdfpy

    name = str(source)
    try:
        data = Path(source).read_bytes() if text is None else text.encode("utf-8")
    except FileNotFoundError as err:
        raise ModelError(f"URDF file not found: {name}") from err
    except OSError as err:
        raise ModelError(f"cannot read URDF {name}: {err.strerror or err}") from err
    root = _parse_xml(data, name)
    try:
        robot = yourdfpy.URDF(
            robot=yourdfpy.URDF._parse_robot(xml_element=root),
            build_scene_graph=False,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        ).robot
    except KeyError as err:  # yourdfpy reads required attributes as dict keys
        raise ModelError(f"URDF {name}: an element lacks its required attribute {err}") from err
    except Exception as err:  # yourdfpy raises assorted value errors
        raise ModelError(f"URDF {name}: {err}") from err

    joints: dict[str, UrdfJoint] = {}
    parent_joint: dict[str, str] = {}
    for j in robot.joints:
        if j.type not in SUPPORTED_TYPES:
            raise ModelError(
                f"URDF {name}: joint {j.name!r} has type {j.type!r}; vkctask supports "
                f"{sorted(SUPPORTED_TYPES)} (use robot.planar_base for a mobile base)"
            )
        origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)
        axis = np.array([1.0, 0.0, 0.0]) if j.axis is None else np.asarray(j.axis, dtype=float)
        if j.type in MOVABLE_TYPES:
            norm = float(np.linalg.norm(axis))
            if norm < 1e-12:
                raise ModelError(f"URDF {name}: joint {j.name!r} has a zero axis")
            axis = axis / norm
        lim = j.limit
        lower, upper, vel = -np.inf, np.inf, np.inf
        if lim is not None:
            if j.type != "continuous":
                lower = -np.inf if lim.lower is None else float(lim.lower)
                upper = np.inf if lim.upper is None else float(lim.upper)
            if lim.velocity is not None and lim.velocity > 0:
                vel = float(lim.velocity)
        mimic = j.mimic
        if j.child in parent_joint:
            raise ModelError(f"URDF {name}: link {j.child!r} has two parent joints")
        joints[j.name] = UrdfJoint(
            name=j.name,
            type=j.type,
            parent=j.parent,
            child=j.child,
            origin=origin,
            axis=axis,
            lower=lower,
            upper=upper,
            velocity=vel,
            mimic_joint=None if mimic is None else mimic.joint,
            mimic_multiplier=1.0 if mimic is None or mimic.multiplier is None else mimic.multiplier,
            mimic_offset=0.0 if mimic is None or mimic.offset is None else mimic.offset,
        )
        parent_joint[j.child] = j.name
    links = [link.name for link in robot.links]
    inertials: dict[str, UrdfInertial] = {}
    for link in robot.links:
        i = link.inertial
        if i is None:
            continue
        inertials[link.name] = UrdfInertial(
            mass=0.0 if i.mass is None else float(i.mass),
            inertia=np.zeros((3, 3)) if i.inertia is None else np.asarray(i.inertia, float),
            origin=np.eye(4) if i.origin is None else np.asarray(i.origin, dtype=float),
        )
    roots = [link for link in links if link not in parent_joint]
    if len(roots) != 1:
        raise ModelError(f"URDF {name}: expected one root link, found {roots}")
    for j in joints.values():
        if j.mimic_joint is not None and j.mimic_joint not in joints:
            raise ModelError(f"URDF {name}: joint {j.name!r} mimics unknown {j.mimic_joint!r}")
    return UrdfTree(
        name=robot.name,
        root=roots[0],
        links=links,
        joints=joints,
        parent_joint=parent_joint,
        source=name,
        inertials=inertials,
    )
