"""URDF parsing into a plain joint tree (lxml only; yourdfpy is the parse the tests compare with).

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


def _floats(elem: Any, attr: str, default: str, count: int, where: str) -> NDArray[np.float64]:
    """``count`` numbers of the attribute ``attr`` of ``elem`` (``default`` when absent)."""
    text = elem.get(attr, default)
    try:
        values = np.array([float(x) for x in text.split()], dtype=float)
    except ValueError:
        raise ModelError(f"{where}: {attr}={text!r} is not {count} numbers") from None
    if values.size != count:
        raise ModelError(f"{where}: {attr}={text!r} is not {count} numbers")
    return values


def _number(elem: Any, attr: str, where: str) -> float | None:
    """The attribute ``attr`` of ``elem`` as a float, ``None`` when absent."""
    text = elem.get(attr)
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        raise ModelError(f"{where}: {attr}={text!r} is not a number") from None


def _origin(elem: Any, where: str) -> NDArray[np.float64]:
    """The pose of an ``<origin xyz rpy>`` (identity when absent).

    URDF's ``rpy`` are fixed-axis roll, pitch, yaw: ``R = Rz(y) Ry(p) Rx(r)``, written out as
    yourdfpy (trimesh's ``euler_matrix(r, p, y, "sxyz")``) does, term by term, so both parses
    give the same bits (``tests/model/test_urdf.py`` compares them).
    """
    g = np.eye(4)
    if elem is None:
        return g
    g[:3, 3] = _floats(elem, "xyz", "0 0 0", 3, where)
    ai, aj, ak = _floats(elem, "rpy", "0 0 0", 3, where)
    si, sj, sk = np.sin(ai), np.sin(aj), np.sin(ak)
    ci, cj, ck = np.cos(ai), np.cos(aj), np.cos(ak)
    cc, cs = ci * ck, ci * sk
    sc, ss = si * ck, si * sk
    g[0, 0] = cj * ck
    g[0, 1] = sj * sc - cs
    g[0, 2] = sj * cc + ss
    g[1, 0] = cj * sk
    g[1, 1] = sj * ss + cc
    g[1, 2] = sj * cs - sc
    g[2, 0] = -sj
    g[2, 1] = cj * si
    g[2, 2] = cj * ci
    return g


def _inertial(elem: Any, where: str) -> UrdfInertial:
    """A link's ``<inertial>`` (absent mass 0, absent inertia zero, as before)."""
    mass_elem = elem.find("mass")
    mass = 0.0
    if mass_elem is not None:
        m = _number(mass_elem, "value", where)
        mass = 0.0 if m is None else m
    inertia = np.zeros((3, 3))
    ie = elem.find("inertia")
    if ie is not None:
        defaults = {"ixx": 1.0, "iyy": 1.0, "izz": 1.0}
        v = {}
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            x = _number(ie, key, where)
            v[key] = defaults.get(key, 0.0) if x is None else x
        inertia = np.array(
            [
                [v["ixx"], v["ixy"], v["ixz"]],
                [v["ixy"], v["iyy"], v["iyz"]],
                [v["ixz"], v["iyz"], v["izz"]],
            ],
            dtype=np.float64,
        )
    return UrdfInertial(mass=mass, inertia=inertia, origin=_origin(elem.find("origin"), where))


def load_urdf(source: str | Path, *, text: str | None = None) -> UrdfTree:
    """Parse a URDF file (or ``text``) without loading meshes.

    Supports revolute, continuous, prismatic, fixed and mimic joints; ``package://`` mesh
    references are ignored. Floating and planar joints raise :class:`ModelError` (a spec adds
    a planar base itself, see ``robot.planar_base``). The XML is read with lxml directly: the
    run path never imports yourdfpy (and, through it, trimesh and scipy.spatial; about
    0.5 s of start-up); the tests hold this parse equal to yourdfpy's on every shipped robot.
    """
    name = str(source)
    try:
        data = Path(source).read_bytes() if text is None else text.encode("utf-8")
    except FileNotFoundError as err:
        raise ModelError(f"URDF file not found: {name}") from err
    except OSError as err:
        raise ModelError(f"cannot read URDF {name}: {err.strerror or err}") from err
    root = _parse_xml(data, name)

    joints: dict[str, UrdfJoint] = {}
    parent_joint: dict[str, str] = {}
    for elem in root.findall("joint"):
        jname, jtype = elem.attrib["name"], elem.attrib["type"]
        where = f"URDF {name}:{elem.sourceline}: joint {jname!r}"
        if jtype not in SUPPORTED_TYPES:
            raise ModelError(
                f"URDF {name}: joint {jname!r} has type {jtype!r}; vkctask supports "
                f"{sorted(SUPPORTED_TYPES)} (use robot.planar_base for a mobile base)"
            )
        parent = elem.find("parent").get("link")
        child = elem.find("child").get("link")
        origin = _origin(elem.find("origin"), where)
        axis_elem = elem.find("axis")
        axis = (
            np.array([1.0, 0.0, 0.0])
            if axis_elem is None
            else _floats(axis_elem, "xyz", "1 0 0", 3, where)
        )
        if jtype in MOVABLE_TYPES:
            norm = float(np.linalg.norm(axis))
            if norm < 1e-12:
                raise ModelError(f"URDF {name}: joint {jname!r} has a zero axis")
            axis = axis / norm
        lim = elem.find("limit")
        lower, upper, vel = -np.inf, np.inf, np.inf
        if lim is not None:
            if jtype != "continuous":
                lo, up = _number(lim, "lower", where), _number(lim, "upper", where)
                lower = -np.inf if lo is None else lo
                upper = np.inf if up is None else up
            v = _number(lim, "velocity", where)
            if v is not None and v > 0:
                vel = v
        mimic = elem.find("mimic")
        mult = None if mimic is None else _number(mimic, "multiplier", where)
        off = None if mimic is None else _number(mimic, "offset", where)
        if child in parent_joint:
            raise ModelError(f"URDF {name}: link {child!r} has two parent joints")
        joints[jname] = UrdfJoint(
            name=jname,
            type=jtype,
            parent=parent,
            child=child,
            origin=origin,
            axis=axis,
            lower=lower,
            upper=upper,
            velocity=vel,
            mimic_joint=None if mimic is None else mimic.get("joint"),
            mimic_multiplier=1.0 if mult is None else mult,
            mimic_offset=0.0 if off is None else off,
        )
        parent_joint[child] = jname
    links: list[str] = []
    inertials: dict[str, UrdfInertial] = {}
    for elem in root.findall("link"):
        links.append(elem.attrib["name"])
        inertial = elem.find("inertial")
        if inertial is not None:
            where = f"URDF {name}:{inertial.sourceline}: link {elem.attrib['name']!r}"
            inertials[elem.attrib["name"]] = _inertial(inertial, where)
    roots = [link for link in links if link not in parent_joint]
    if len(roots) != 1:
        raise ModelError(f"URDF {name}: expected one root link, found {roots}")
    for j in joints.values():
        if j.mimic_joint is not None and j.mimic_joint not in joints:
            raise ModelError(f"URDF {name}: joint {j.name!r} mimics unknown {j.mimic_joint!r}")
    return UrdfTree(
        name=root.attrib["name"],
        root=roots[0],
        links=links,
        joints=joints,
        parent_joint=parent_joint,
        source=name,
        inertials=inertials,
    )
