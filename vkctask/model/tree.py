"""URDF tree → the frozen body table of the model: locked and fixed joints folded into constant
transforms, mimic chains resolved to their masters, the planar base added, links flattened in
depth-first order. Built once per model from the spec's URDF tree (parsed once per spec).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from vkctask.conventions import PLANAR_BASE_JOINTS, PLANAR_BASE_LINKS, WORLD_LINK
from vkctask.errors import ModelError
from vkctask.model.lie import skew
from vkctask.types import FloatArray as F64
from vkctask.urdf import UrdfJoint, UrdfTree


def unknown(kind: str, name: str, candidates: Iterable[str]) -> ModelError:
    """A :class:`ModelError` for an unknown name, with the closest candidates."""
    cands = list(candidates)
    close = difflib.get_close_matches(str(name), cands, n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    return ModelError(f"unknown {kind} {name!r}{hint}")


def local_motion(joint_type: str, axis: F64, value: float) -> F64:
    """``exp(ξ̂_local value)`` of a joint about/along its axis in its own frame."""
    out = np.eye(4)
    if joint_type == "prismatic":
        out[:3, 3] = axis * value
    else:
        k = skew(axis)
        out[:3, :3] = np.eye(3) + np.sin(value) * k + (1.0 - np.cos(value)) * (k @ k)
    return out


@dataclass(frozen=True)
class BodyTable:
    """The moving bodies (joint instances, mimic joints included) and links of a model.

    Body ``b`` has a name, whether it is prismatic, its parent body (−1: the root), its constant
    origin transform from the parent body's frame and its axis; ``master``/``mult``/``off``
    give its value ``mult · q[master] + off`` (itself, 1, 0 unless a mimic joint). Each link
    (in depth-first ``link_order``) is attached to a body (−1: the root) at a constant offset.
    """

    name: str
    planar_base: bool
    root: str
    locked: dict[str, float]
    b_name: list[str]
    b_prism: list[bool]
    b_parent: list[int]
    b_origin: list[F64]
    b_axis: list[F64]
    b_master: list[str]
    b_mult: list[float]
    b_off: list[float]
    link_order: list[str]
    link_body: dict[str, int]
    link_offset: dict[str, F64]
    link_parent: dict[str, str | None]


def body_table(
    tree: UrdfTree, planar_base: bool = False, locked: Mapping[str, float] | None = None
) -> BodyTable:
    """Flatten a URDF tree into a :class:`BodyTable` (raises :class:`ModelError`)."""
    locked = dict(locked or {})
    for jn in locked:
        j = tree.joints.get(jn)
        if j is None:
            raise unknown("locked joint", jn, tree.joints)
        if not j.movable:
            raise ModelError(f"cannot lock joint {jn!r}: it is {j.type}, not movable")
        if j.mimic_joint is not None:
            raise ModelError(f"cannot lock mimic joint {jn!r}; lock its master instead")
    locked_f = {k: float(v) for k, v in locked.items()}
    if planar_base:
        clash = [n for n in PLANAR_BASE_JOINTS if n in tree.joints]
        clash += [n for n in PLANAR_BASE_LINKS if n in tree.links]
        if clash:
            raise ModelError(
                f"URDF {tree.source or tree.name!r} already has {clash}; planar_base adds them"
            )

    # Resolve mimic chains to (ultimate master, multiplier, offset).
    def resolve(j: UrdfJoint) -> tuple[str, float, float]:
        mult, off, seen = 1.0, 0.0, {j.name}
        cur = j
        while cur.mimic_joint is not None:
            # q_j = mult q_cur + off and q_cur = m q_master + o
            off += mult * cur.mimic_offset
            mult *= cur.mimic_multiplier
            master = tree.joints[cur.mimic_joint]
            if master.name in seen:
                raise ModelError(f"mimic cycle through joint {j.name!r}")
            seen.add(master.name)
            if not master.movable:
                raise ModelError(f"joint {j.name!r} mimics non-movable joint {master.name!r}")
            cur = master
        return cur.name, mult, off

    children: dict[str, list[UrdfJoint]] = {}
    for j in tree.joints.values():
        children.setdefault(j.parent, []).append(j)

    # Moving bodies (joint instances). Body = (name, urdf type, parent body, origin, axis).
    b_name: list[str] = []
    b_prism: list[bool] = []
    b_parent: list[int] = []
    b_origin: list[F64] = []
    b_axis: list[F64] = []
    b_master: list[str] = []
    b_mult: list[float] = []
    b_off: list[float] = []
    link_body: dict[str, int] = {}
    link_offset: dict[str, F64] = {}
    link_parent: dict[str, str | None] = {}
    link_order: list[str] = []

    def add_body(name: str, prism: bool, parent: int, origin: F64, axis: F64) -> int:
        b_name.append(name)
        b_prism.append(prism)
        b_parent.append(parent)
        b_origin.append(origin)
        b_axis.append(axis)
        b_master.append(name)
        b_mult.append(1.0)
        b_off.append(0.0)
        return len(b_name) - 1

    root_body = -1
    if planar_base:
        ex, ey, ez = np.eye(3)
        link_order += list(PLANAR_BASE_LINKS)
        link_body[WORLD_LINK], link_offset[WORLD_LINK], link_parent[WORLD_LINK] = (
            -1,
            np.eye(4),
            None,
        )
        bx = add_body("base_x", True, -1, np.eye(4), ex)
        link_body["base_x_link"], link_offset["base_x_link"] = bx, np.eye(4)
        link_parent["base_x_link"] = WORLD_LINK
        by = add_body("base_y", True, bx, np.eye(4), ey)
        link_body["base_y_link"], link_offset["base_y_link"] = by, np.eye(4)
        link_parent["base_y_link"] = "base_x_link"
        root_body = add_body("base_theta", False, by, np.eye(4), ez)
        link_parent[tree.root] = "base_y_link"
    else:
        link_parent[tree.root] = None

    # Depth-first (preorder) over the URDF tree, children in declaration order; a joint's
    # body is created when its child link is visited, so q follows each branch in turn.
    link_order.append(tree.root)
    link_body[tree.root], link_offset[tree.root] = root_body, np.eye(4)
    stack: list[UrdfJoint] = list(reversed(children.get(tree.root, [])))
    while stack:
        j = stack.pop()
        body, offset = link_body[j.parent], link_offset[j.parent]
        link_parent[j.child] = j.parent
        master, mult, off = resolve(j) if j.movable else (j.name, 1.0, 0.0)
        if not j.movable or master in locked_f:
            value = mult * locked_f[master] + off if j.movable else 0.0
            fixed = offset @ j.origin
            if j.movable and value != 0.0:
                fixed = fixed @ local_motion(j.type, j.axis, value)
            child_body, child_offset = body, fixed
        else:
            child_body = add_body(j.name, j.type == "prismatic", body, offset @ j.origin, j.axis)
            b_master[child_body], b_mult[child_body], b_off[child_body] = master, mult, off
            child_offset = np.eye(4)
        link_order.append(j.child)
        link_body[j.child], link_offset[j.child] = child_body, child_offset
        stack.extend(reversed(children.get(j.child, [])))
    return BodyTable(
        name=tree.name,
        planar_base=planar_base,
        root=WORLD_LINK if planar_base else tree.root,
        locked=locked_f,
        b_name=b_name,
        b_prism=b_prism,
        b_parent=b_parent,
        b_origin=b_origin,
        b_axis=b_axis,
        b_master=b_master,
        b_mult=b_mult,
        b_off=b_off,
        link_order=link_order,
        link_body=link_body,
        link_offset=link_offset,
        link_parent=link_parent,
    )
