"""The run as a 3D scene: Foxglove ``foxglove.SceneUpdate`` messages for the log.

Pure functions from the robot tree, the spec and state arrays to JSON-ready messages (see
``docs/log.md``, "Scene"). Every entity is ``frame_locked`` to a ``/tf`` frame, so it moves with
the robot; the static topics carry one message at t = 0 (Foxglove's player backfills the last
message of each topic when seeking), the per-tick topics carry the whole of their content in
every message:

* ``/scene/robot`` (static): one entity per link, ``robot/<link>``, on the link's frame: its URDF
  visual (else collision) geometry as primitives, or a GLB model where a mesh file resolves;
  a link with no geometry gets a stick figure (a line to each child joint and a joint ball);
* ``/scene/world`` (static): the floor and every obstacle of ``simulation.obstacles``;
* ``/scene/object`` (static): the held object on the ``object`` frame, a bar from one tool
  frame to the other (``/tf`` carries ``object`` every tick, see :func:`object_poses`);
* ``/scene/wrench`` (per tick): the force and torque arrows of the wrench ``h_v`` at its frame;
* ``/scene/vkc`` (per tick, VKC method): the virtual chain as a line from F_t to F_v;
* ``/robot_description`` (static, ``std_msgs/String``): the URDF text, for Foxglove's URDF layer.

Geometry extraction (a plain XML read of the URDF) happens once at start-up, and trimesh is
imported only when the URDF names meshes; per-tick messages are built from arrays, for one tick
or a block of ticks. Floats are rounded to 0.01 mm (and 1e-5 for unit quaternions): plenty for
a picture, and the log stays small.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vkctask.log.template import JsonTemplate, Num, Raw
from vkctask.log.transforms import quaternion_from_rotation, rotation_from_quaternion
from vkctask.model.lie import rpy_to_matrix
from vkctask.urdf import UrdfTree

if TYPE_CHECKING:  # imported where the scene is built (the log's writer), not by every module
    # that imports this one: a run whose log a writer process writes imports this module (its
    # block recorder's names) but never reads a URDF's XML, a packaged schema or a mesh here
    import xml.etree.ElementTree as ET

F64 = NDArray[np.float64]
Message = dict[str, Any]
Rgba = tuple[float, float, float, float]

SCENE_SCHEMA_NAME = "foxglove.SceneUpdate"
STRING_SCHEMA_NAME = "std_msgs/String"
ROBOT_TOPIC = "/scene/robot"
WORLD_TOPIC = "/scene/world"
OBJECT_TOPIC = "/scene/object"
WRENCH_TOPIC = "/scene/wrench"
VKC_TOPIC = "/scene/vkc"
ROBOT_DESCRIPTION_TOPIC = "/robot_description"
#: The scene topics (all ``foxglove.SceneUpdate``), static ones first.
SCENE_TOPICS = (ROBOT_TOPIC, WORLD_TOPIC, OBJECT_TOPIC, WRENCH_TOPIC, VKC_TOPIC)
#: The ``/tf`` frame of the held object.
OBJECT_FRAME = "object"

#: ``std_msgs/String`` as a JSON Schema: the message Foxglove's URDF layer reads.
STRING_SCHEMA: dict[str, Any] = {
    "title": STRING_SCHEMA_NAME,
    "description": "A string (ROS std_msgs/String); on /robot_description, the URDF text.",
    "type": "object",
    "properties": {"data": {"type": "string"}},
    "required": ["data"],
}

LINK_COLOR: Rgba = (0.72, 0.74, 0.78, 1.0)
STICK_COLOR: Rgba = (0.25, 0.45, 0.85, 1.0)
FLOOR_COLOR: Rgba = (0.85, 0.85, 0.82, 1.0)
OBSTACLE_COLOR: Rgba = (0.85, 0.25, 0.2, 0.6)
OBJECT_COLOR: Rgba = (0.95, 0.7, 0.15, 0.9)
FORCE_COLOR: Rgba = (0.9, 0.35, 0.05, 1.0)
TORQUE_COLOR: Rgba = (0.55, 0.2, 0.8, 1.0)
VKC_COLOR: Rgba = (0.1, 0.75, 0.75, 1.0)

#: Length [m] of the longest force (and, separately, torque) arrow of a run.
ARROW_LENGTH = 0.3
#: Height [m] drawn for a cylinder obstacle (the model's cylinders are infinitely tall).
OBSTACLE_HEIGHT = 2.0
STICK_THICKNESS = 0.02
JOINT_BALL = 0.04
OBJECT_THICKNESS = 0.08
_DIGITS = 5
_MODEL_MEDIA_TYPE = "model/gltf-binary"
# glTF is y-up (glTF 2.0 spec, "Coordinate system and units"); URDF meshes are z-up. The GLB
# stores (x, z, −y) so that a viewer's y-up → z-up turn gives back the URDF's axes.
Z_UP_TO_Y_UP = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])


@cache
def scene_update_schema() -> dict[str, Any]:
    """Foxglove's ``foxglove.SceneUpdate`` JSON Schema, as published by foxglove-sdk
    (``schemas/jsonschema/SceneUpdate.json``, shipped verbatim in ``vkctask/log/foxglove``).
    """
    from importlib import resources

    text = resources.files("vkctask.log").joinpath("foxglove/SceneUpdate.json").read_text("utf-8")
    schema: dict[str, Any] = json.loads(text)
    return schema


# -- Foxglove message pieces -------------------------------------------------------------------


def _round(values: Any, digits: int = _DIGITS) -> list[Any]:
    out: list[Any] = np.round(np.asarray(values, dtype=float), digits).tolist()
    return out


def _stamp(t: float) -> dict[str, int]:
    ns = round(float(t) * 1e9)
    sec, nsec = divmod(ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _stamps(times: Sequence[float] | F64) -> list[bytes]:
    """The JSON of each :func:`_stamp` (``{"sec":…,"nsec":…}``; the same bytes as orjson of
    the dict, for times ≥ 0), for a block of ticks: ``round(t · 1e9)`` as ``rint`` of the same
    double product (both round half to even).
    """
    ns = np.rint(np.asarray(times, float).reshape(-1) * 1e9).astype(np.int64).tolist()
    return [b'{"sec":%d,"nsec":%d}' % divmod(x, 1_000_000_000) for x in ns]


def round_like_python(values: Any, digits: int) -> F64:
    """Python's ``round(x, digits)`` of each value, vectorised, bit for bit: Python rounds the
    exact binary value half to even, and returns the double nearest to that decimal, which
    ``rint(x · 10^digits) / 10^digits`` is (an integer divided by an exact power of ten is
    rounded once) wherever the product's own rounding cannot have moved it across a
    half-integer: more than two ulps from one. The others (there, huge or not finite) take
    Python's round. The block encoders' numbers are those of the per-message dicts, which
    round with Python's round (``tests/log/test_scene_encoded.py``).
    """
    x = np.array(values, dtype=float)
    scale = 10.0**digits
    with np.errstate(invalid="ignore", over="ignore"):
        y = x * scale
        out: F64 = np.rint(y) / scale
        off = np.abs(y - np.floor(y) - 0.5)
        ok = (off > 2.0 * np.spacing(np.abs(y))) & (np.abs(y) < 2.0**52)
    if not ok.all():
        flat, src = out.reshape(-1), x.reshape(-1)
        for i in np.flatnonzero(~ok.reshape(-1)).tolist():
            flat[i] = round(float(src[i]), digits)
    return out


def _vec(v: Any) -> dict[str, float]:
    x, y, z = _round(v)
    return {"x": x, "y": y, "z": z}


def _color(c: Sequence[float]) -> dict[str, float]:
    r, g, b, a = (round(float(x), 3) for x in c)
    return {"r": r, "g": g, "b": b, "a": a}


def _pose(g: F64 | None = None) -> dict[str, Any]:
    """A 4×4 pose as Foxglove's ``Pose`` (position, unit quaternion x, y, z, w)."""
    if g is None:
        g = np.eye(4)
    q = quaternion_from_rotation(*np.asarray(g[:3, :3], dtype=float).ravel().tolist())
    x, y, z, w = _round(q)
    return {"position": _vec(g[:3, 3]), "orientation": {"x": x, "y": y, "z": z, "w": w}}


def entity(
    t: float,
    frame_id: str,
    entity_id: str,
    *,
    metadata: dict[str, str] | None = None,
    **primitives: Any,
) -> Message:
    """A ``foxglove.SceneEntity`` locked to ``frame_id``, lifetime forever (0), with every
    primitive list present (the schema requires all of them).
    """
    out: Message = {
        "timestamp": _stamp(t),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": True,
        "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
        out[kind] = primitives.pop(kind, [])
    out["models"] = primitives.pop("models", [])
    if primitives:
        raise ValueError(f"unknown primitive lists {sorted(primitives)}")
    return out


def scene_update(entities: list[Message]) -> Message:
    """A ``foxglove.SceneUpdate`` adding (or replacing, by id) ``entities``."""
    return {"deletions": [], "entities": entities}


# -- geometry of the robot ---------------------------------------------------------------------


@dataclass(frozen=True)
class Shape:
    """One piece of a link's geometry, in the link frame.

    ``kind`` is ``box`` (``size`` = edge lengths), ``cylinder`` (``size`` = diameter, diameter,
    length along z), ``sphere`` (``size`` = diameters) or ``mesh`` (``model`` = GLB bytes with
    the URDF's scale applied, y-up as glTF requires; ``size`` = 1).
    """

    kind: str
    pose: F64
    size: tuple[float, float, float]
    color: Rgba = LINK_COLOR
    model: bytes | None = None

    def primitive(self) -> tuple[str, Message]:
        """The Foxglove primitive list this shape goes in, and the primitive."""
        base = {"pose": _pose(self.pose), "color": _color(self.color)}
        if self.kind == "box":
            return "cubes", {**base, "size": _vec(self.size)}
        if self.kind == "sphere":
            return "spheres", {**base, "size": _vec(self.size)}
        if self.kind == "cylinder":
            return "cylinders", {
                **base,
                "size": _vec(self.size),
                "bottom_scale": 1.0,
                "top_scale": 1.0,
            }
        assert self.model is not None
        import base64

        return "models", {
            **base,
            "scale": _vec(self.size),
            "override_color": False,
            "url": "",
            "media_type": _MODEL_MEDIA_TYPE,
            "data": base64.b64encode(self.model).decode("ascii"),
        }


@dataclass
class RobotGeometry:
    """Each link's shapes (links without any are absent), the mesh files that could not be
    loaded and the links that lost geometry with them.
    """

    shapes: dict[str, list[Shape]] = field(default_factory=dict)
    missing_meshes: list[str] = field(default_factory=list)
    incomplete_links: set[str] = field(default_factory=set)

    def sticks(self, link: str) -> bool:
        """Whether ``link`` is drawn as sticks.

        It is when it has nothing to draw and either the URDF has no geometry at all or the
        link's meshes did not load. (In a URDF with geometry, a link
        without any, such as a tool frame, is just a frame.)
        """
        return link not in self.shapes and (not self.shapes or link in self.incomplete_links)

    @property
    def warnings(self) -> list[str]:
        """One warning for all unresolved mesh files (empty when every mesh loaded)."""
        if not self.missing_meshes:
            return []
        n = len(self.missing_meshes)
        return [
            f"{n} mesh file{'s' if n > 1 else ''} of the URDF could not be loaded "
            f"({', '.join(self.missing_meshes[:3])}{', ...' if n > 3 else ''}); "
            "those links are drawn from their other geometry or as sticks"
        ]


def resolve_mesh(filename: str, base: Path) -> Path | None:
    """The file a URDF mesh reference names: relative to the URDF's directory, ``file://``,
    or ``package://NAME/rest`` searched as ``rest`` and ``NAME/rest`` in the URDF's directory
    and its parents. ``None`` when no such file exists.
    """
    name = filename
    if name.startswith("file://"):
        name = name[len("file://") :]
    candidates: list[Path] = []
    if name.startswith("package://"):
        package, _, rest = name[len("package://") :].partition("/")
        for folder in (base, *base.parents):
            candidates += [folder / rest, folder / package / rest]
            if folder.name == package:
                candidates.append(folder / rest)
    else:
        path = Path(name)
        candidates.append(path if path.is_absolute() else base / path)
    return next((c for c in candidates if c.is_file()), None)


def _glb(
    path: Path, scale: tuple[float, float, float], cache_: dict[Any, bytes | None]
) -> bytes | None:
    """The mesh file, scaled, as GLB bytes (y-up, see :data:`Z_UP_TO_Y_UP`), or ``None`` if it
    cannot be read.
    """
    key = (path, scale)
    if key in cache_:
        return cache_[key]
    import trimesh  # only a URDF with meshes pays for trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh")
        if len(getattr(mesh, "faces", ())) == 0:
            raise ValueError("no faces")
        mesh.apply_transform(np.diag([*scale, 1.0]))
        mesh.apply_transform(Z_UP_TO_Y_UP)
        data: bytes | None = mesh.export(file_obj=None, file_type="glb")
    except Exception:  # trimesh raises assorted errors for unreadable files
        data = None
    cache_[key] = data
    return data


def _floats(text: str | None, n: int, default: float = 0.0) -> tuple[float, ...]:
    values = [float(v) for v in (text or "").split()]
    if len(values) == 1 and n > 1:  # a uniform mesh scale
        values = values * n
    return tuple(values) if len(values) == n else (default,) * n


def _origin(element: ET.Element) -> F64:
    g = np.eye(4)
    origin = element.find("origin")
    if origin is not None:
        g[:3, :3] = rpy_to_matrix(_floats(origin.get("rpy"), 3))
        g[:3, 3] = _floats(origin.get("xyz"), 3)
    return g


def _rgba(material: ET.Element | None, named: dict[str, Rgba]) -> Rgba:
    if material is None:
        return LINK_COLOR
    color = material.find("color")
    if color is not None and color.get("rgba"):
        r, g, b, a = _floats(color.get("rgba"), 4, 1.0)
        return (r, g, b, a)
    return named.get(material.get("name", ""), LINK_COLOR)


def robot_geometry(urdf: str | Path, *, text: str | None = None) -> RobotGeometry:
    """Every link's geometry from the URDF's ``<visual>`` elements (a link without visuals uses
    its ``<collision>`` elements): boxes, cylinders and spheres as such, meshes as GLB models
    where the file resolves (:func:`resolve_mesh`). Unresolved meshes are listed in
    ``missing_meshes``; nothing raises for them. A plain XML read (the joint tree comes from
    :func:`vkctask.urdf.load_urdf`): trimesh is imported only when the URDF names a mesh.
    """
    import xml.etree.ElementTree as ET

    path = Path(urdf)
    source = text if text is not None else path.read_text(encoding="utf-8")
    root = ET.fromstring(source)
    named: dict[str, Rgba] = {}
    for material in root.findall("material"):
        if material.find("color") is not None:
            named[material.get("name", "")] = _rgba(material, {})
    out = RobotGeometry()
    glbs: dict[Any, bytes | None] = {}
    for link in root.findall("link"):
        name = link.get("name", "")
        elements = link.findall("visual") or link.findall("collision")
        shapes: list[Shape] = []
        for element in elements:
            pose = _origin(element)
            color = _rgba(element.find("material"), named)
            geom = element.find("geometry")
            if geom is None:
                continue
            if (box := geom.find("box")) is not None:
                bx, by, bz = _floats(box.get("size"), 3)
                shapes.append(Shape("box", pose, (bx, by, bz), color))
            elif (cyl := geom.find("cylinder")) is not None:
                d = 2.0 * float(cyl.get("radius", 0.0))
                length = float(cyl.get("length", 0.0))
                shapes.append(Shape("cylinder", pose, (d, d, length), color))
            elif (sphere := geom.find("sphere")) is not None:
                d = 2.0 * float(sphere.get("radius", 0.0))
                shapes.append(Shape("sphere", pose, (d, d, d), color))
            elif (mesh := geom.find("mesh")) is not None:
                filename = mesh.get("filename", "")
                sx, sy, sz = _floats(mesh.get("scale"), 3, 1.0)
                file = resolve_mesh(filename, path.parent) if filename else None
                data = _glb(file, (sx, sy, sz), glbs) if file is not None else None
                if data is None:
                    out.missing_meshes.append(filename)
                    out.incomplete_links.add(name)
                    continue
                shapes.append(Shape("mesh", pose, (1.0, 1.0, 1.0), color, data))
        if shapes:
            out.shapes[name] = shapes
    return out


def _stick_entity(t: float, tree: UrdfTree, link: str) -> Message:
    """A link with no geometry: a line from its origin to each child joint, and a joint ball."""
    points: list[dict[str, float]] = []
    for joint in tree.joints.values():
        if joint.parent == link and float(np.linalg.norm(joint.origin[:3, 3])) > 1e-6:
            points += [_vec((0.0, 0.0, 0.0)), _vec(joint.origin[:3, 3])]
    lines = []
    if points:
        lines.append(
            {
                "type": 2,  # LINE_LIST
                "pose": _pose(),
                "thickness": STICK_THICKNESS,
                "scale_invariant": False,
                "points": points,
                "color": _color(STICK_COLOR),
                "colors": [],
                "indices": [],
            }
        )
    ball = Shape("sphere", np.eye(4), (JOINT_BALL,) * 3, STICK_COLOR).primitive()[1]
    return entity(t, link, f"robot/{link}", lines=lines, spheres=[ball])


def robot_update(tree: UrdfTree, geometry: RobotGeometry, t: float = 0.0) -> Message:
    """``/scene/robot``: an entity ``robot/<link>`` on each link's frame that has geometry, or
    sticks (:meth:`RobotGeometry.sticks`).
    """
    entities = []
    for link in tree.links:
        shapes = geometry.shapes.get(link)
        if not shapes:
            if geometry.sticks(link):
                entities.append(_stick_entity(t, tree, link))
            continue
        lists: dict[str, Any] = {}
        for shape in shapes:
            kind, prim = shape.primitive()
            lists.setdefault(kind, []).append(prim)
        entities.append(entity(t, link, f"robot/{link}", **lists))
    return scene_update(entities)


# -- world, object -----------------------------------------------------------------------------


def world_update(obstacles: Sequence[Any], frame: str, t: float = 0.0) -> Message:
    """``/scene/world``: the floor (z = 0, under the robot and every obstacle) and the
    obstacles (cylinders drawn :data:`OBSTACLE_HEIGHT` tall, points as small balls).
    ``obstacles`` are the spec's ``simulation.obstacles`` (``type`` ``cylinder`` with ``name``,
    ``center``, ``radius``, or ``point`` with ``name``, ``position``).
    """
    xy = [np.zeros(2)]
    entities = []
    for obstacle in obstacles:
        g = np.eye(4)
        if obstacle.type == "cylinder":
            g[:3, 3] = (*obstacle.center, OBSTACLE_HEIGHT / 2)
            d = 2.0 * obstacle.radius
            prim = Shape("cylinder", g, (d, d, OBSTACLE_HEIGHT), OBSTACLE_COLOR).primitive()[1]
            entities.append(entity(t, frame, f"world/obstacle/{obstacle.name}", cylinders=[prim]))
            xy.append(np.asarray(obstacle.center) + obstacle.radius)
            xy.append(np.asarray(obstacle.center) - obstacle.radius)
        else:
            g[:3, 3] = obstacle.position
            prim = Shape("sphere", g, (0.1, 0.1, 0.1), OBSTACLE_COLOR).primitive()[1]
            entities.append(entity(t, frame, f"world/obstacle/{obstacle.name}", spheres=[prim]))
            xy.append(np.asarray(obstacle.position[:2]))
    pts = np.array(xy)
    lo, hi = pts.min(axis=0) - 1.5, pts.max(axis=0) + 1.5
    g = np.eye(4)
    g[:2, 3] = (lo + hi) / 2
    g[2, 3] = -0.005
    sx, sy = hi - lo
    floor = Shape("box", g, (float(sx), float(sy), 0.01), FLOOR_COLOR).primitive()[1]
    return scene_update([entity(t, frame, "world/floor", cubes=[floor]), *entities])


def object_update(offsets: Sequence[F64], t: float = 0.0) -> Message:
    """``/scene/object``: the held object on the ``object`` frame, a bar through both tool
    frames, :data:`OBJECT_THICKNESS` thick and reaching half that past each tool. ``offsets``
    are ``g_{v,e_i}`` at the start (where each tool sits on the object, the object frame being
    the tools' midpoint frame of Sec. II-B).
    """
    p1, p2 = (np.asarray(g, float)[:3, 3] for g in offsets)
    d = p2 - p1
    length = float(np.linalg.norm(d))
    g = np.eye(4)
    g[:3, 3] = (p1 + p2) / 2
    if length > 1e-6:
        g[:3, :3] = _rotation_x_to(d / length)
    # reaching half a thickness past each tool, so that it shows even when the tools almost meet
    size = (length + OBJECT_THICKNESS, OBJECT_THICKNESS, OBJECT_THICKNESS)
    prim = Shape("box", g, size, OBJECT_COLOR).primitive()[1]
    return scene_update([entity(t, OBJECT_FRAME, "object", cubes=[prim])])


def _rotation_x_to(u: F64) -> F64:
    """A rotation taking the x axis to the unit vector ``u``."""
    q = _quaternions_x_to(u[None, :])[0]
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _quaternions_x_to(u: F64) -> F64:
    """Unit quaternions (x, y, z, w) of the shortest rotations taking x to each row of ``u``
    (unit rows, or zero rows: identity). For ``u = −x``, a half turn about z.
    """
    n = u.shape[0]
    q = np.zeros((n, 4))
    q[:, 1] = -u[:, 2]  # x × u = (0, −u_z, u_y)
    q[:, 2] = u[:, 1]
    q[:, 3] = 1.0 + u[:, 0]
    norm = np.linalg.norm(q, axis=1)
    flip = norm < 1e-9
    q[flip] = (0.0, 0.0, 1.0, 0.0)
    norm[flip] = 1.0
    out: F64 = q / norm[:, None]
    return out


def _quaternions(r: F64) -> F64:
    """Unit quaternions (x, y, z, w), ``w ≥ 0``, of a stack of rotations ``(n, 3, 3)``
    (Shepperd's method, vectorised: the largest of the four squared components first).
    """
    n = r.shape[0]
    tr = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    cand = np.stack([r[:, 0, 0], r[:, 1, 1], r[:, 2, 2], tr], axis=1)  # 4x², 4y², 4z², 4w² − 1
    k = np.argmax(cand, axis=1)
    q = np.zeros((n, 4))
    for case in range(4):
        m = k == case
        if not m.any():
            continue
        a = r[m]
        if case == 3:
            s = 2.0 * np.sqrt(1.0 + tr[m])
            q[m] = np.stack(
                [
                    (a[:, 2, 1] - a[:, 1, 2]) / s,
                    (a[:, 0, 2] - a[:, 2, 0]) / s,
                    (a[:, 1, 0] - a[:, 0, 1]) / s,
                    0.25 * s,
                ],
                axis=1,
            )
            continue
        i, j, k2 = case, (case + 1) % 3, (case + 2) % 3
        s = 2.0 * np.sqrt(np.maximum(1.0 + a[:, i, i] - a[:, j, j] - a[:, k2, k2], 1e-300))
        col = np.zeros((int(m.sum()), 4))
        col[:, i] = 0.25 * s
        col[:, j] = (a[:, j, i] + a[:, i, j]) / s
        col[:, k2] = (a[:, k2, i] + a[:, i, k2]) / s
        col[:, 3] = (a[:, k2, j] - a[:, j, k2]) / s
        q[m] = col
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    out: F64 = q / np.linalg.norm(q, axis=1, keepdims=True)
    return out


def _rotations(q: F64) -> F64:
    """Rotation matrices ``(n, 3, 3)`` of unit quaternions ``(n, 4)`` (x, y, z, w)."""
    x, y, z, w = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def object_pose(g_e1: F64, g_e2: F64) -> F64:
    """:func:`object_poses` of one pair of 4×4 tool poses, with scalar quaternion math (the
    per-tick path: a few µs instead of the vectorised path's fixed cost).
    """
    r1 = g_e1[:3, :3]
    x, y, z, w = quaternion_from_rotation(*(r1.T @ g_e2[:3, :3]).ravel().tolist())  # w ≥ 0
    w += 1.0
    n = math.sqrt(x * x + y * y + z * z + w * w)
    half = np.array(rotation_from_quaternion((x / n, y / n, z / n, w / n)))
    out = np.eye(4)
    out[:3, :3] = r1 @ half
    out[:3, 3] = 0.5 * (g_e1[:3, 3] + g_e2[:3, 3])
    return out


def object_poses(g_e1: F64, g_e2: F64) -> F64:
    """The held object's frame for stacks of tool poses ``(n, 4, 4)`` (or one ``(4, 4)``): the
    midpoint frame of Sec. II-B, ``t = (t_1 + t_2)/2``, ``R = R_1 R_½`` with ``R_½`` the half
    rotation of ``R_1ᵀ R_2`` (as :func:`vkctask.model.vkc.midpoint_frame`, vectorised).
    """
    a, b = np.asarray(g_e1, float), np.asarray(g_e2, float)
    single = a.ndim == 2
    if single:
        a, b = a[None], b[None]
    r1 = a[:, :3, :3]
    rel = np.transpose(r1, (0, 2, 1)) @ b[:, :3, :3]
    q = _quaternions(rel)  # w ≥ 0: the half angle is at most a quarter turn
    q[:, 3] += 1.0
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    out = np.zeros_like(a)
    out[:, :3, :3] = r1 @ _rotations(q)
    out[:, :3, 3] = 0.5 * (a[:, :3, 3] + b[:, :3, 3])
    out[:, 3, 3] = 1.0
    return out[0] if single else out


# -- per-tick: wrench arrows, VKC line ---------------------------------------------------------

_IDENTITY_POSE: Message = {
    "position": {"x": 0.0, "y": 0.0, "z": 0.0},
    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
}


def _arrow(q: Sequence[float], length: float, color: dict[str, float]) -> Message:
    head = 0.3 * length if length < 0.2 else 0.06
    x, y, z, w = q
    return {
        "pose": {
            "position": {"x": 0.0, "y": 0.0, "z": 0.0},
            "orientation": {"x": x, "y": y, "z": z, "w": w},
        },
        "shaft_length": length - head,
        "shaft_diameter": 0.012,
        "head_length": head,
        "head_diameter": 0.03,
        "color": color,
    }


def _x_to(vx: float, vy: float, vz: float) -> tuple[float, tuple[float, float, float, float]]:
    """|v| and the unit quaternion of the shortest rotation taking x to v (identity for v = 0,
    a half turn about z for v along −x): the scalar twin of :func:`_quaternions_x_to`.
    """
    norm = math.sqrt(vx * vx + vy * vy + vz * vz)
    if norm == 0.0:
        return 0.0, (0.0, 0.0, 0.0, 1.0)
    ux, uy, uz = vx / norm, vy / norm, vz / norm
    qy, qz, qw = -uz, uy, 1.0 + ux
    qn = math.sqrt(qy * qy + qz * qz + qw * qw)
    if qn < 1e-9:
        return norm, (0.0, 0.0, 1.0, 0.0)
    return norm, (0.0, qy / qn, qz / qn, qw / qn)


@dataclass(frozen=True)
class WrenchArrows:
    """Arrows of the wrench ``h_v`` on ``frame``: force and torque, ``scale`` m per N and m per
    N·m (the longest arrow of a run is :data:`ARROW_LENGTH` long). The torque arrow is its axis
    (right-hand rule).
    """

    frame: str
    force_scale: float
    torque_scale: float

    @classmethod
    def for_samples(cls, frame: str, wrenches: F64) -> WrenchArrows:
        """Scales from every sample of a run's wrench ``(n, 6)``."""
        w = np.asarray(wrenches, float).reshape(-1, 6)
        fmax = float(np.nanmax(np.linalg.norm(w[:, :3], axis=1), initial=0.0))
        tmax = float(np.nanmax(np.linalg.norm(w[:, 3:], axis=1), initial=0.0))
        return cls(
            frame,
            ARROW_LENGTH / fmax if fmax > 0 else 0.1,
            ARROW_LENGTH / tmax if tmax > 0 else 0.1,
        )

    def _message(
        self,
        t: float,
        force: tuple[float, Sequence[float]],
        torque: tuple[float, Sequence[float]],
    ) -> Message:
        (fn, fq), (tn, tq) = force, torque
        arrows = [
            _arrow(fq, round(fn * self.force_scale, _DIGITS), _FORCE),
            _arrow(tq, round(tn * self.torque_scale, _DIGITS), _TORQUE),
        ]
        e = entity(t, self.frame, "wrench", metadata=self.metadata, arrows=arrows)
        return scene_update([e])

    @property
    def metadata(self) -> dict[str, str]:
        """The arrows' scales, as the entity's metadata."""
        return {
            "force_scale": f"{self.force_scale:.4g} m/N",
            "torque_scale": f"{self.torque_scale:.4g} m/(N·m)",
        }

    def _arrows(self, wrenches: F64) -> list[tuple[list[float], list[list[float]]]]:
        """Per arrow (force, torque): each tick's magnitude and quaternion, vectorised."""
        w = np.nan_to_num(np.asarray(wrenches, float).reshape(-1, 6))
        parts = []
        for cols in (slice(0, 3), slice(3, 6)):
            v = w[:, cols]
            norm = np.linalg.norm(v, axis=1)
            unit = np.divide(v, norm[:, None], out=np.zeros_like(v), where=norm[:, None] > 0)
            parts.append((norm.tolist(), _quaternions_x_to(unit).tolist()))
        return parts

    def updates(self, times: Sequence[float] | F64, wrenches: F64) -> list[Message]:
        """``/scene/wrench`` messages for a block of ticks: ``wrenches`` ``(n, 6)``, vectorised."""
        (fn, fq), (tn, tq) = self._arrows(wrenches)
        # the same messages as update(), tick by tick
        return [self._message(t, (fn[k], fq[k]), (tn[k], tq[k])) for k, t in enumerate(times)]

    def template(self) -> JsonTemplate:
        """The ``/scene/wrench`` message as a template (:meth:`encoded_updates`): the
        timestamp a raw slot, each arrow's quaternion and shaft and head lengths floats.
        """
        msg = self._message(0.0, (1.0, (0.0, 0.0, 0.0, 1.0)), (1.0, (0.0, 0.0, 0.0, 1.0)))
        e = msg["entities"][0]
        e["timestamp"] = Raw()
        for a in e["arrows"]:
            a["pose"]["orientation"] = {"x": Num(), "y": Num(), "z": Num(), "w": Num()}
            a["shaft_length"] = Num()
            a["head_length"] = Num()
        return JsonTemplate(msg)

    def encoded_updates(
        self,
        times: Sequence[float] | F64,
        wrenches: F64,
        template: JsonTemplate | None = None,
        stamps: Sequence[bytes] | None = None,
    ) -> list[bytes]:
        """:meth:`updates` encoded (the same bytes as orjson of each message), through
        :meth:`template` (pass it to build it once); ``stamps``: the times' stamps, if the
        caller has them (:func:`_stamps`).
        """
        arrows = self._arrows(wrenches)
        n = len(arrows[0][0])
        columns: list[F64] = []  # per arrow: its quaternion, shaft and head lengths
        scales = (self.force_scale, self.torque_scale)
        for (norms, quats), scale in zip(arrows, scales, strict=True):
            # the length as _arrow rounds it (Python's round of each, not numpy's), then the
            # head and shaft by the same IEEE operations as _arrow's
            length = round_like_python(np.array(norms, dtype=float) * scale, _DIGITS)
            head = np.where(length < 0.2, 0.3 * length, 0.06)
            columns += [np.array(quats, dtype=float).reshape(n, 4), (length - head)[:, None]]
            columns.append(head[:, None])
        tpl = template if template is not None else self.template()
        raw = list(stamps) if stamps is not None else _stamps(times)
        return tpl.encode(np.concatenate(columns, axis=1), [raw])

    def update(self, t: float, wrench: Any) -> Message:
        """The ``/scene/wrench`` message of one tick (plain floats: a few µs)."""
        fx, fy, fz, tx, ty, tz = (0.0 if not math.isfinite(x) else x for x in wrench.tolist())
        return self._message(t, _x_to(fx, fy, fz), _x_to(tx, ty, tz))


_FORCE = _color(FORCE_COLOR)
_TORQUE = _color(TORQUE_COLOR)
_VKC = _color(VKC_COLOR)


def vkc_update(parent: str, t: float, x: float, y: float, z: float) -> Message:
    """The ``/scene/vkc`` message of one tick: the virtual chain as a line from the VKC's parent
    frame F_t (``parent``) to F_v, whose origin in F_t is ``(x, y, z)``, and a ball at F_v.
    """
    x, y, z = round(float(x), _DIGITS), round(float(y), _DIGITS), round(float(z), _DIGITS)
    line = {
        "type": 0,  # LINE_STRIP
        "pose": _IDENTITY_POSE,
        "thickness": 0.008,
        "scale_invariant": False,
        "points": [_IDENTITY_POSE["position"], {"x": x, "y": y, "z": z}],
        "color": _VKC,
        "colors": [],
        "indices": [],
    }
    ball = {
        "pose": {
            "position": {"x": x, "y": y, "z": z},
            "orientation": _IDENTITY_POSE["orientation"],
        },
        "size": {"x": 0.03, "y": 0.03, "z": 0.03},
        "color": _VKC,
    }
    return scene_update([entity(t, parent, "vkc/chain", lines=[line], spheres=[ball])])


def vkc_updates(parent: str, times: Sequence[float], t_pv: F64) -> list[Message]:
    """:func:`vkc_update` for a block of ticks (``t_pv``: one F_v origin per row)."""
    pts = np.asarray(t_pv, float).reshape(-1, 3).tolist()
    return [vkc_update(parent, t, *pts[k]) for k, t in enumerate(times)]


def vkc_template(parent: str) -> JsonTemplate:
    """The ``/scene/vkc`` message as a template (:func:`vkc_encoded_updates`)."""
    msg = vkc_update(parent, 0.0, 0.0, 0.0, 0.0)
    e = msg["entities"][0]
    e["timestamp"] = Raw()
    e["spheres"][0]["pose"]["position"] = {"x": Num(), "y": Num(), "z": Num()}
    e["lines"][0]["points"][1] = {"x": Num(), "y": Num(), "z": Num()}
    return JsonTemplate(msg)


def vkc_encoded_updates(
    parent: str,
    times: Sequence[float] | F64,
    t_pv: F64,
    template: JsonTemplate | None = None,
    stamps: Sequence[bytes] | None = None,
) -> list[bytes]:
    """:func:`vkc_updates` encoded (the same bytes as orjson of each message); ``stamps``:
    the times' stamps, if the caller has them (:func:`_stamps`).
    """
    flat = np.asarray(t_pv, float).reshape(-1, 3)
    # Python's round of each coordinate (as vkc_update), for the sphere and the line's end
    pts = round_like_python(flat, _DIGITS)
    tpl = template if template is not None else vkc_template(parent)
    raw = list(stamps) if stamps is not None else _stamps(times)
    return tpl.encode(np.concatenate([pts, pts], axis=1), [raw])


# -- a run's scene -----------------------------------------------------------------------------


@dataclass
class RunScene:
    """What a run logs of the scene: the static messages (written once, at t = 0), the wrench
    arrows and the VKC line built per tick, and the warnings of the geometry extraction.
    """

    static: list[tuple[str, Message]]
    wrench: WrenchArrows
    vkc_parent: str | None
    warnings: list[str]

    def register(self, log: Any) -> None:
        """Register the scene topics on a :class:`vkctask.log.LogWriter`."""
        for topic in SCENE_TOPICS:
            log.register(topic, SCENE_SCHEMA_NAME, scene_update_schema())
        log.register(ROBOT_DESCRIPTION_TOPIC, STRING_SCHEMA_NAME, STRING_SCHEMA)

    def write_static(self, log: Any) -> None:
        """Write the static topics at t = 0."""
        for topic, message in self.static:
            log.write(topic, 0.0, message)


def build_run_scene(
    urdf: Path,
    tree: UrdfTree,
    *,
    obstacles: Sequence[Any],
    root: str,
    offsets: Sequence[F64],
    wrenches: F64,
    wrench_frame: str,
    vkc_parent: str | None,
) -> RunScene:
    """A run's scene, built once at start-up, from the URDF file (and its parsed ``tree``) and
    the spec's ``simulation.obstacles``. ``root`` is the fixed frame of ``/tf`` (``world``
    with a planar base), ``offsets`` the tools' ``g_{v,e_i}`` at the start, ``wrenches`` every
    sample of the run's wrench ``(n, 6)`` (for the arrow scale), ``vkc_parent`` the VKC's parent
    frame F_t (``None`` without a VKC: no ``/scene/vkc``).
    """
    text = Path(urdf).read_text(encoding="utf-8")
    geometry = robot_geometry(urdf, text=text)
    static: list[tuple[str, Message]] = [
        (ROBOT_DESCRIPTION_TOPIC, {"data": text}),
        (ROBOT_TOPIC, robot_update(tree, geometry)),
        (WORLD_TOPIC, world_update(obstacles, root)),
        (OBJECT_TOPIC, object_update(offsets)),
    ]
    arrows = WrenchArrows.for_samples(wrench_frame, wrenches)
    return RunScene(static, arrows, vkc_parent, geometry.warnings)
