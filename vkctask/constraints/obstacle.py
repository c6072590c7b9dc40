"""Obstacle avoidance: Eq. (10)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field

from vkctask.constraints import rows_native
from vkctask.constraints.base import (
    BoundConstraint,
    Constraint,
    DualArm,
    NativeRows,
    PoseRead,
    RowBlock,
    TickBlock,
    TickContext,
)
from vkctask.constraints.kind import BuildEnv, Issue, Kind, Placement
from vkctask.errors import CompileError
from vkctask.schema.base import did_you_mean
from vkctask.schema.constraint import InequalityBase
from vkctask.types import FloatArray

#: Up to this many obstacles a tick fills the rows in floats, beyond it as arrays.
FEW = 8
_sum = np.add.reduce


class ObstacleConstraint(InequalityBase):
    """Keep a frame at least ``distance`` from obstacles: ‖t_wb − t_wo‖² ≥ d² (Eq. 10)."""

    type: Literal["obstacle"] = Field(description="Constraint kind.")
    frame: str | None = Field(
        default=None, description="Link kept away from the obstacles (default: the URDF root link)."
    )
    obstacles: list[str] | None = Field(
        default=None, description="Names from simulation.obstacles (default: all of them)."
    )
    distance: float = Field(gt=0, description="Minimum distance d (m).")


@dataclass(frozen=True)
class Obstacle:
    """A point obstacle (``radius = 0``, 3-D distance) or a vertical infinite cylinder
    (distance in the horizontal plane to its axis, minus the radius).
    """

    name: str
    center: FloatArray  # (3,) for a point; (x, y, 0) for a cylinder
    radius: float = 0.0
    vertical_cylinder: bool = False


class ObstacleAvoidance(NativeRows):
    """Eq. (10), with the sense of the print corrected for avoidance (docs/math.md).

    For each obstacle, ``γ_o = ‖P (t_wf − t_wo)‖²`` (``P`` = identity for a point, the
    horizontal projection for a vertical cylinder) must stay ``≥ γ_d = (r + d + m)²``, with
    ``d`` the clearance, ``r`` the cylinder radius and ``m`` the margin (metres). One row each:

        ``−∂γ_o/∂q u + ν ≤ k(γ_o − γ_d)``,  ``∂γ_o/∂q = 2 (t_wf − t_wo)ᵀ Pᵀ P Jt_wf``

    with ``Jt_wf`` the point Jacobian of the frame's origin in the world frame.
    """

    kernel = rows_native.ObstacleKernel
    kind = "obstacle"
    unit = "m"
    sense = "le"
    report_sense = "ge"

    def __init__(
        self,
        name: str,
        robot: DualArm,
        frame: str,
        obstacles: list[Obstacle],
        distance: float,
        gain: float = 1.0,
        margin: float = 0.0,
        slack_weight: float | None = None,
    ) -> None:
        joints = tuple(robot.model.path_joints(robot.model.root, frame))
        index = robot.model.indices(list(joints))
        super().__init__(
            name,
            len(obstacles),
            robot.nu,
            index,
            gain=gain,
            margin=margin,
            slack_weight=slack_weight,
        )
        self.robot = robot
        self.frame = frame
        self.obstacles = obstacles
        self.distance = float(distance)
        self.joints = joints
        self.index = index
        self._center = np.array([ob.center for ob in obstacles]).reshape(-1, 3)
        self._radius = np.array([ob.radius for ob in obstacles])
        # P: identity for a point, the horizontal projection for a vertical cylinder.
        self._planar = np.array([ob.vertical_cylinder for ob in obstacles], dtype=bool)
        self._planar_rows = np.flatnonzero(self._planar)
        #: γ_d = (r + d + m)² per obstacle, fixed at build
        self._gamma_d = (self._radius + self.distance + self.margin) ** 2
        #: a few obstacles are filled in floats (fewer small numpy calls), more as arrays
        self._few = [
            (cx, cy, cz, planar, gd)
            for (cx, cy, cz), planar, gd in zip(
                self._center.tolist(), self._planar.tolist(), self._gamma_d.tolist(), strict=True
            )
        ]
        self._keep = np.where(self._planar[:, None] & (np.arange(3) == 2), 0.0, 1.0)

    def _diffs(self, ctx: TickContext) -> FloatArray:
        """``P (t_wf − t_wo)`` per obstacle, (m, 3)."""
        t = ctx.relative_pose(self.frame)[:3, 3]
        diff: FloatArray = t - self._center
        if self._planar_rows.size:
            diff[self._planar_rows, 2] = 0.0
        return diff

    def fill_numpy(self, ctx: TickContext, out: RowBlock) -> None:
        """One row per obstacle: ``−∂γ_o/∂q`` and ``k(γ_o − γ_d)``, the rows ``−2 P(t − t_o)``
        times ``Jt`` in one matrix product (numpy: the reference and the fallback of the
        native fill).
        """
        if len(self._few) > FEW:
            jt = ctx.jacobian(self.frame, "point", self.joints, None)  # (3, n)
            diffs = ctx.relative_pose(self.frame)[:3, 3] - self._center  # (m, 3)
            diffs *= self._keep  # P: no vertical part for a cylinder
            np.matmul(diffs, jt, out=out.A)
            out.A *= -2.0  # a power of two: the same numbers as (−2 diff) @ Jt
            np.subtract(_sum(diffs * diffs, 1), self._gamma_d, out=out.b)
            out.b *= self.gain
            return
        # Jt = J_v − S(t) J_ω and rᵀ S(t) = −(t × r)ᵀ: row r of Jt is (r, t × r)ᵀ J, with J
        # the frame's spatial Jacobian (root frame); one product for all obstacles.
        jac = ctx.jacobian(self.frame, "spatial", self.joints, None)  # (6, n)
        tx, ty, tz = ctx.relative_pose(self.frame)[:3, 3].tolist()
        k = self.gain
        rows, rhs = [], []
        for cx, cy, cz, planar, gd in self._few:
            dx, dy, dz = tx - cx, ty - cy, 0.0 if planar else tz - cz
            rx, ry, rz = -2.0 * dx, -2.0 * dy, -2.0 * dz
            rows.append((rx, ry, rz, ty * rz - tz * ry, tz * rx - tx * rz, tx * ry - ty * rx))
            rhs.append(k * (dx * dx + dy * dy + dz * dz - gd))
        np.matmul(rows, jac, out=out.A)
        out.b[:] = rhs

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Clearance to each obstacle's surface (m) against the required distance (m)."""
        diffs = self._diffs(ctx)
        clearance = np.sqrt(np.einsum("ki,ki->k", diffs, diffs)) - self._radius
        return clearance, np.full(len(self.obstacles), self.distance)

    block_report = True

    def report_inputs(self, ctx: TickContext, u: FloatArray) -> FloatArray:
        """The frame's origin in the root frame (3,), memoised by the tick's rows."""
        out: FloatArray = ctx.relative_pose(self.frame)[:3, 3]
        return out

    def report_pose(self) -> PoseRead:
        """:meth:`report_inputs`: the frame's origin in the root frame."""
        return PoseRead(self.frame, None, (slice(0, 3), 3))

    def task_value_block(self, ticks: TickBlock) -> tuple[FloatArray, FloatArray]:
        """:meth:`task_value` of a block, from each tick's frame origin."""
        diffs = ticks.inputs[:, None, :] - self._center[None]
        diffs[:, self._planar, 2] = 0.0
        clearance = np.sqrt(np.einsum("bki,bki->bk", diffs, diffs)) - self._radius
        return clearance, np.full(clearance.shape, self.distance)


class ObstacleKind(Kind):
    """``type: obstacle``: Eq. (10) against named ``simulation.obstacles``."""

    name = "obstacle"
    spec = ObstacleConstraint
    unit = ObstacleAvoidance.unit

    def check(self, entry: ObstacleConstraint, where: Placement) -> Iterable[Issue]:
        """The obstacles exist; the base (the default frame) is moved where q̇s is solved."""
        names = list(where.obstacle_names)
        if entry.obstacles is None and not names:
            yield (), "no obstacles to avoid: simulation.obstacles is empty"
        for m, name in enumerate(entry.obstacles or []):
            if name not in names:
                listed = ", ".join(f"`{n}`" for n in names) if names else "none"
                yield (
                    ("obstacles", m),
                    f"unknown obstacle `{name}`; simulation.obstacles has "
                    f"{listed}{did_you_mean(name, names)}",
                )
        if entry.frame is None and not where.solves("base") and where.layout.uses_vkc:
            yield (), "obstacle avoidance of the base acts on q̇s: put it in stage 1"

    def links(self, entry: ObstacleConstraint) -> Iterable[tuple[str, str]]:
        """The frame kept away (when named)."""
        if entry.frame is not None:
            yield "frame", entry.frame

    def moving_links(self, entry: ObstacleConstraint) -> Iterable[tuple[str, str]]:
        """The frame kept away moves through the stage's variables."""
        if entry.frame is not None:
            yield "frame", entry.frame

    def build(self, entry: ObstacleConstraint, env: BuildEnv) -> list[Constraint | BoundConstraint]:
        """One row per obstacle."""
        name = entry.name or entry.type
        wanted = entry.obstacles
        obstacles = [
            _obstacle(o)
            for o in env.spec.simulation.obstacles
            if wanted is None or o.name in wanted
        ]
        if not obstacles:
            raise CompileError(f"constraint {name!r}: no obstacles (simulation.obstacles)")
        return [
            ObstacleAvoidance(
                name,
                env.robot,
                entry.frame or env.urdf_root,
                obstacles,
                entry.distance,
                entry.gain,
                entry.margin,
                entry.slack_weight,
            )
        ]


def _obstacle(o: Any) -> Obstacle:
    """The run-time obstacle of a ``simulation.obstacles`` entry (point or cylinder)."""
    if o.type == "point":
        return Obstacle(o.name, np.asarray(o.position, dtype=np.float64))
    cx, cy = o.center
    return Obstacle(o.name, np.array([cx, cy, 0.0]), float(o.radius), vertical_cylinder=True)
