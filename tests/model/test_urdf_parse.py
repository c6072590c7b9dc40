"""vkctask's own URDF parse (lxml) gives yourdfpy's numbers, bit for bit.

The run path parses URDFs without yourdfpy (which imports trimesh and scipy.spatial: about
half a second of start-up). yourdfpy stays the reference: on every shipped robot and every
URDF of example-robot-data, joints (type, parent, child, origin, axis, limits, mimic), links
and inertials must be equal, origins to the last bit.
"""

from __future__ import annotations

import contextlib
import sysconfig
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from vkctask.errors import ModelError
from vkctask.urdf import (
    MOVABLE_TYPES,
    SUPPORTED_TYPES,
    UrdfInertial,
    UrdfJoint,
    UrdfTree,
    _parse_xml,
    load_urdf,
)

ROOT = Path(__file__).resolve().parents[2]


def _erd_urdfs() -> list[Path]:
    """example-robot-data's URDFs (a dev dependency; installed under purelib/cmeel.prefix)."""
    share = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data"
    return sorted((share / "robots").glob("*/urdf/*.urdf"))


URDFS = sorted(ROOT.glob("robots/*/*.urdf")) + _erd_urdfs()


def yourdfpy_load_urdf(source: str | Path, *, text: str | None = None) -> UrdfTree:
    """The parse before this one, through yourdfpy (verbatim), the reference.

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


def _check(tree: UrdfTree, ref: UrdfTree) -> None:
    assert (tree.name, tree.root, tree.links, tree.source) == (
        ref.name,
        ref.root,
        ref.links,
        ref.source,
    )
    assert tree.parent_joint == ref.parent_joint
    assert list(tree.joints) == list(ref.joints)
    for name, j in tree.joints.items():
        r = ref.joints[name]
        for f in fields(UrdfJoint):
            a, b = getattr(j, f.name), getattr(r, f.name)
            if isinstance(a, np.ndarray):
                np.testing.assert_array_equal(a, b, err_msg=f"{name}.{f.name}")
                assert a.dtype == b.dtype
            else:
                assert a == b, (name, f.name)
    assert list(tree.inertials) == list(ref.inertials)
    for name, i in tree.inertials.items():
        r2 = ref.inertials[name]
        assert i.mass == r2.mass, name
        np.testing.assert_array_equal(i.inertia, r2.inertia, err_msg=name)
        np.testing.assert_array_equal(i.origin, r2.origin, err_msg=name)


@pytest.mark.parametrize("path", URDFS, ids=[p.stem for p in URDFS])
def test_the_lxml_parse_equals_yourdfpys(path: Path) -> None:
    try:
        ref = yourdfpy_load_urdf(path)
    except ModelError as err:  # a URDF both refuse (floating joints, ...): the same message
        with pytest.raises(ModelError) as got:
            load_urdf(path)
        assert str(got.value) == str(err)
        return
    _check(load_urdf(path), ref)


def test_enough_robots_are_compared() -> None:
    parsed = []
    for p in URDFS:
        with contextlib.suppress(ModelError):
            parsed.append(yourdfpy_load_urdf(p))
    assert len(parsed) >= 2
    if _erd_urdfs():
        assert len(parsed) >= 10, len(parsed)
        assert sum(len(t.inertials) for t in parsed) > 100
        assert any(j.mimic_joint for t in parsed for j in t.joints.values())


def test_a_malformed_number_names_the_joint(tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(
        '<robot name="r"><link name="a"/><link name="b"/>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        '<origin xyz="0 0 x"/><limit lower="-1" upper="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(ModelError, match=r"bad.urdf:1: joint 'j': xyz='0 0 x' is not 3 numbers"):
        load_urdf(path)
