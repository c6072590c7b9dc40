"""``scene``: stills of the run's 3D scene at chosen times (matplotlib 3D, no Foxglove needed).

The still draws what the log holds, the way Foxglove's 3D panel would: every
``foxglove.SceneUpdate`` topic (entities accumulated by id, as a viewer keeps them) with each
entity placed by its frame's pose at that time, composed from ``/tf``. A log without
``/scene/robot`` (written before the scene existed) still gets a picture: its ``/tf`` tree as
sticks. One row per run, one column per time.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

from vkctask.errors import LogError
from vkctask.log import LogReader
from vkctask.log.transforms import rotation_from_quaternion
from vkctask.plot.data import Run

F64 = np.ndarray
_SCENE_SCHEMA = "foxglove.SceneUpdate"
#: Faces drawn at most per embedded model (a still, not a renderer).
MAX_MODEL_FACES = 3000


def _pose(p: dict[str, Any]) -> F64:
    g = np.eye(4)
    pos, q = p["position"], p["orientation"]
    g[:3, 3] = (pos["x"], pos["y"], pos["z"])
    quat = np.array([q["x"], q["y"], q["z"], q["w"]], dtype=float)
    norm = float(np.linalg.norm(quat))
    g[:3, :3] = rotation_from_quaternion((quat / norm).tolist() if norm > 0 else [0.0, 0, 0, 1])
    return g


def _transform(g: F64, pts: F64) -> F64:
    out: F64 = np.asarray(pts) @ g[:3, :3].T + g[:3, 3]
    return out


def frame_poses(tf: list[tuple[float, dict[str, Any]]], t: float) -> dict[str, F64]:
    """Pose of every ``/tf`` frame in the tree's root frame at time ``t``, from the latest
    transform of each child frame at or before ``t``.
    """
    latest: dict[str, tuple[str, F64]] = {}
    for time, msg in tf:
        if time > t + 1e-12:
            break
        for tr in msg["transforms"]:
            g = _pose({"position": tr["translation"], "orientation": tr["rotation"]})
            latest[tr["child_frame_id"]] = (tr["parent_frame_id"], g)
    poses: dict[str, F64] = {}

    def resolve(frame: str, depth: int = 0) -> F64:
        if frame in poses:
            return poses[frame]
        if frame not in latest or depth > 1000:
            poses[frame] = np.eye(4)  # a root
            return poses[frame]
        parent, g = latest[frame]
        poses[frame] = resolve(parent, depth + 1) @ g
        return poses[frame]

    for frame in list(latest):
        resolve(frame)
    return poses


def scene_entities(
    messages: list[tuple[float, dict[str, Any]]], t: float
) -> dict[str, dict[str, Any]]:
    """The entities of one SceneUpdate topic alive at ``t``: added or replaced by id, removed
    by deletions, as a viewer keeps them (lifetimes are not modelled: the scene's are 0).
    """
    alive: dict[str, dict[str, Any]] = {}
    for time, msg in messages:
        if time > t + 1e-12:
            break
        for d in msg.get("deletions", []):
            if d.get("type") == 1:
                alive.clear()
            else:
                alive.pop(d.get("id", ""), None)
        for e in msg.get("entities", []):
            alive[e["id"]] = e
    return alive


def _rgba(c: dict[str, float]) -> tuple[float, float, float, float]:
    return (c["r"], c["g"], c["b"], c["a"])


def _box(size: dict[str, float]) -> list[F64]:
    hx, hy, hz = size["x"] / 2, size["y"] / 2, size["z"] / 2
    c = np.array(
        [[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    )
    faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [c[list(f)] for f in faces]


def _cylinder(size: dict[str, float], bottom: float, top: float, n: int = 20) -> list[F64]:
    a = np.linspace(0, 2 * math.pi, n + 1)
    rx, ry, h = size["x"] / 2, size["y"] / 2, size["z"] / 2
    lo = np.stack([bottom * rx * np.cos(a), bottom * ry * np.sin(a), np.full_like(a, -h)], 1)
    hi = np.stack([top * rx * np.cos(a), top * ry * np.sin(a), np.full_like(a, h)], 1)
    sides = [np.array([lo[k], lo[k + 1], hi[k + 1], hi[k]]) for k in range(n)]
    return [*sides, lo[:-1], hi[:-1]]


def _sphere(size: dict[str, float], n: int = 8) -> list[F64]:
    u = np.linspace(0, 2 * math.pi, 2 * n + 1)
    v = np.linspace(0, math.pi, n + 1)
    r = np.array([size["x"], size["y"], size["z"]]) / 2

    def p(i: int, j: int) -> F64:
        out: F64 = r * np.array(
            [math.cos(u[i]) * math.sin(v[j]), math.sin(u[i]) * math.sin(v[j]), math.cos(v[j])]
        )
        return out

    return [
        np.array([p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)])
        for i in range(2 * n)
        for j in range(n)
    ]


def _model_faces(prim: dict[str, Any]) -> list[F64]:
    """Triangles of an embedded GLB model (y-up, as glTF; turned back to z-up)."""
    if not prim.get("data"):
        return []
    import trimesh  # only a scene with models pays for trimesh

    from vkctask.log.scene import Z_UP_TO_Y_UP

    try:
        mesh: Any = trimesh.load(
            io.BytesIO(base64.b64decode(prim["data"])), file_type="glb", force="mesh"
        )
        v = np.asarray(mesh.vertices) @ Z_UP_TO_Y_UP[:3, :3]  # (x, z, −y) → (x, y, z)
        f = np.asarray(mesh.faces)
    except Exception:  # an unreadable model is left out of the still
        return []
    if len(f) > MAX_MODEL_FACES:
        f = f[:: math.ceil(len(f) / MAX_MODEL_FACES)]
    s = prim.get("scale", {"x": 1.0, "y": 1.0, "z": 1.0})
    v = v * np.array([s["x"], s["y"], s["z"]])
    return [v[tri] for tri in f]


class _Canvas:
    """Collects a still's polygons, lines and texts in the root frame, then draws them."""

    def __init__(self) -> None:
        self.floor: list[F64] = []
        self.floor_colors: list[tuple[float, float, float, float]] = []
        self.polys: list[F64] = []
        self.colors: list[tuple[float, float, float, float]] = []
        self.lines: list[tuple[F64, tuple[float, float, float, float], float]] = []
        self.texts: list[tuple[F64, str, tuple[float, float, float, float]]] = []

    def add_polys(self, g: F64, polys: list[F64], color: tuple[float, ...]) -> None:
        for p in polys:
            self.polys.append(_transform(g, p))
            self.colors.append((color[0], color[1], color[2], color[3]))

    def add_entity(self, g_frame: F64, e: dict[str, Any]) -> None:
        if e["id"] == "world/floor":  # drawn first, under everything, and not framed
            for c in e.get("cubes", []):
                for p in _box(c["size"]):
                    self.floor.append(_transform(g_frame @ _pose(c["pose"]), p))
                    self.floor_colors.append(_rgba(c["color"]))
            return
        for c in e.get("cubes", []):
            self.add_polys(g_frame @ _pose(c["pose"]), _box(c["size"]), _rgba(c["color"]))
        for c in e.get("spheres", []):
            self.add_polys(g_frame @ _pose(c["pose"]), _sphere(c["size"]), _rgba(c["color"]))
        for c in e.get("cylinders", []):
            polys = _cylinder(c["size"], c["bottom_scale"], c["top_scale"])
            self.add_polys(g_frame @ _pose(c["pose"]), polys, _rgba(c["color"]))
        for m in e.get("models", []):
            self.add_polys(g_frame @ _pose(m["pose"]), _model_faces(m), _rgba(m["color"]))
        for tri in e.get("triangles", []):
            pts = np.array([[p["x"], p["y"], p["z"]] for p in tri["points"]])
            idx = tri["indices"] or list(range(len(pts)))
            faces = [pts[idx[k : k + 3]] for k in range(0, len(idx) - 2, 3)]
            self.add_polys(g_frame @ _pose(tri["pose"]), faces, _rgba(tri["color"]))
        for line in e.get("lines", []):
            pts = np.array([[p["x"], p["y"], p["z"]] for p in line["points"]]).reshape(-1, 3)
            if not len(pts):
                continue
            pts = _transform(g_frame @ _pose(line["pose"]), pts)
            if line["type"] == 2:
                segs = [pts[k : k + 2] for k in range(0, len(pts) - 1, 2)]
            else:
                closed = line["type"] == 1
                ring = np.vstack([pts, pts[:1]]) if closed else pts
                segs = [ring[k : k + 2] for k in range(len(ring) - 1)]
            for seg in segs:
                self.lines.append((seg, _rgba(line["color"]), 2.0))
        for a in e.get("arrows", []):
            length = a["shaft_length"] + a["head_length"]
            if length <= 0:
                continue
            g = g_frame @ _pose(a["pose"])
            shaft = _transform(g, np.array([[0.0, 0, 0], [a["shaft_length"], 0, 0]]))
            self.lines.append((shaft, _rgba(a["color"]), 3.0))
            cone = _cylinder(
                {"x": a["head_diameter"], "y": a["head_diameter"], "z": a["head_length"]},
                1.0,
                0.0,
                n=10,
            )
            g_head = g.copy()
            g_head[:3, :3] = g[:3, :3] @ np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])
            g_head[:3, 3] = _transform(
                g, np.array([a["shaft_length"] + a["head_length"] / 2, 0, 0])
            )
            self.add_polys(g_head, cone, _rgba(a["color"]))
        for text in e.get("texts", []):
            pos = (g_frame @ _pose(text["pose"]))[:3, 3]
            self.texts.append((pos, text["text"], _rgba(text["color"])))

    def _bounds(self) -> tuple[F64, F64]:
        """The view: everything but the floor, with a margin, down to z = 0."""
        pts = [*self.polys, *(seg for seg, _, _ in self.lines)]
        a = np.vstack(pts) if pts else np.zeros((1, 3))
        lo, hi = a.min(axis=0) - 0.1, a.max(axis=0) + 0.1
        lo[2] = min(lo[2], 0.0)
        return lo, hi

    def draw(self, ax: Axes3D) -> None:
        lo, hi = self._bounds()
        ax.computed_zorder = False  # the floor first; the rest sorted by depth among itself
        if self.floor:  # clipped to the view (mplot3d does not clip)
            flo, fhi = np.vstack(self.floor).min(axis=0), np.vstack(self.floor).max(axis=0)
            x0, y0 = np.maximum(lo[:2], flo[:2])
            x1, y1 = np.minimum(hi[:2], fhi[:2])
            z = fhi[2]
            rect = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
            ax.add_collection3d(
                Poly3DCollection([rect], facecolors=[self.floor_colors[0]]), autolim=False
            )
        if self.polys:
            edge = [(0.2 * r, 0.2 * g, 0.2 * b, 0.25 * a) for r, g, b, a in self.colors]
            ax.add_collection3d(
                Poly3DCollection(
                    self.polys, facecolors=self.colors, edgecolors=edge, linewidths=0.2
                ),
                autolim=False,
            )
        if self.lines:
            ax.add_collection3d(
                Line3DCollection(
                    [s for s, _, _ in self.lines],
                    colors=[c for _, c, _ in self.lines],
                    linewidths=[w for _, _, w in self.lines],
                ),
                autolim=False,
            )
        for pos, text, color in self.texts:
            ax.text(*pos, text, color=color[:3], fontsize="small")
        span = np.maximum(hi - lo, 1e-3)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(span.tolist()))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.view_init(elev=22, azim=-60)


def _sticks(canvas: _Canvas, tf: list[tuple[float, dict[str, Any]]], poses: dict[str, F64]) -> None:
    pairs = {
        (tr["parent_frame_id"], tr["child_frame_id"]) for _, m in tf[:1] for tr in m["transforms"]
    }
    for parent, child in sorted(pairs):
        a, b = poses.get(parent), poses.get(child)
        if a is not None and b is not None:
            canvas.lines.append((np.array([a[:3, 3], b[:3, 3]]), (0.25, 0.45, 0.85, 1.0), 2.0))


def default_times(log: LogReader) -> list[float]:
    """Start, middle and end of the log."""
    t0, t1 = log.start_time, log.end_time
    return [t0, (t0 + t1) / 2, t1]


def scene(runs: Sequence[Run], at: Sequence[float] | None = None) -> tuple[Figure, list[str]]:
    """Stills of the scene at the times ``at`` [s] (default: start, middle, end of the first
    run): the robot, the held object, the obstacles, the wrench arrows and the VKC.
    """
    warnings: list[str] = []
    times = list(at) if at else default_times(runs[0].log)
    n, m = len(runs), len(times)
    fig = Figure(figsize=(4.6 * m, 4.4 * n + 0.4), layout="constrained")
    for i, run in enumerate(runs):
        log = run.log
        tf = log.messages("/tf")
        names = log.schema_names()
        topics = [tp for tp in names if names[tp] == _SCENE_SCHEMA and log.has_topic(tp)]
        if "/scene/robot" not in topics:
            warnings.append(
                f"{log.path} has no /scene/robot: the robot is drawn from /tf as sticks"
            )
        scenes = {tp: log.messages(tp) for tp in topics}
        for j, t in enumerate(times):
            t_draw = min(max(t, log.start_time), log.end_time)
            if abs(t_draw - t) > 0.01 + 1e-3 * log.duration:  # more than a tick or so
                warnings.append(
                    f"t = {t:g} s is outside {log.path.name} ({log.start_time:g} … "
                    f"{log.end_time:g} s): drawn at {t_draw:g} s"
                )
            poses = frame_poses(tf, t_draw)
            canvas = _Canvas()
            if "/scene/robot" not in topics:
                _sticks(canvas, tf, poses)
            for topic in topics:
                for e in scene_entities(scenes[topic], t_draw).values():
                    g = poses.get(e["frame_id"])
                    if g is None:
                        continue  # a frame /tf does not know yet
                    try:
                        canvas.add_entity(g, e)
                    except (KeyError, TypeError, ValueError) as err:
                        raise LogError(
                            f"{log.path}: {topic}: malformed entity {e.get('id')!r}: {err!r}"
                        ) from err
            ax = fig.add_subplot(n, m, i * m + j + 1, projection="3d")
            assert isinstance(ax, Axes3D)
            canvas.draw(ax)
            label = f"{run.label}: " if n > 1 else ""
            ax.set_title(f"{label}t = {t_draw:.2f} s", fontsize="medium")
    fig.suptitle("The run in 3D: robot, held object, obstacles, wrench h_v (force, torque) at F_v")
    return fig, warnings
