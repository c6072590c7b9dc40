"""Joint velocity limits (URDF or spec, planar base and VKC) as bounds, and the planar base's
base-frame twist limits as rows.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from vkctask.constraints import rows_native
from vkctask.constraints.base import (
    BoundConstraint,
    Constraint,
    DualArm,
    NativeRows,
    RowBlock,
    TickBlock,
    TickContext,
)
from vkctask.constraints.kind import BuildEnv, Kind
from vkctask.conventions import PLANAR_BASE_JOINTS
from vkctask.schema.constraint import ConstraintBase, no_slack
from vkctask.types import FloatArray, IntArray


class VelocityLimitsConstraint(ConstraintBase):
    """Joint velocity bounds (URDF or robot.velocity_limits, planar base and VKC limits).

    Plain hard bounds: ``gain`` is not used and ``slack_weight`` is not allowed.
    """

    type: Literal["velocity_limits"] = Field(description="Constraint kind.")

    _hard = field_validator("slack_weight")(no_slack)
    scale: float = Field(
        default=1.0, gt=0, le=1, description="Fraction of each limit used, in (0, 1]."
    )


class VelocityLimits(BoundConstraint):
    """Joint velocity limits ``|q̇_j| ≤ s · v_j`` (URDF or spec), and the VKC's, as bounds."""

    kind = "velocity_limits"
    unit = "fraction of the limit"
    static = True  # the limits are fixed: a stage combines them once

    def __init__(
        self, name: str, robot: DualArm, scale: float = 1.0, vkc_limit: float | None = None
    ) -> None:
        super().__init__(name, robot.nu)
        v = scale * np.asarray(robot.model.velocity_limit, dtype=float)
        self.hi[: robot.nq] = v
        self.lo[: robot.nq] = -v
        if vkc_limit is not None:
            self.hi[robot.vkc_index] = scale * vkc_limit
            self.lo[robot.vkc_index] = -scale * vkc_limit

    def update(self, ctx: TickContext) -> None:
        """Constant bounds: nothing to do per tick."""

    def task_value(
        self, ctx: TickContext, u: FloatArray, columns: IntArray
    ) -> tuple[list[float], list[float], Literal["le", "ge"]]:
        """The largest ratio |u_j| / limit_j over the stage's bounded variables, against 1."""
        hi = self.hi[columns]
        bounded = np.isfinite(hi) & (hi > 0)
        ratio = np.abs(u[columns][bounded]) / hi[bounded]
        return [float(ratio.max()) if ratio.size else 0.0], [1.0], "le"

    block_report = True

    def task_value_block(
        self, ticks: TickBlock, columns: IntArray
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`task_value` of a block: the largest ratio to its limit per tick."""
        hi = self.hi[columns]
        bounded = np.isfinite(hi) & (hi > 0)
        ratio = np.abs(ticks.u[:, columns[bounded]]) / hi[bounded]
        nb = ticks.u.shape[0]
        return ratio.max(axis=1, initial=0.0)[:, None], np.ones((nb, 1))


class BaseTwistLimits(NativeRows):
    """Limits of the planar base's twist in the base frame (the PR2's base controller limits):
    ``|R(θ)ᵀ (ẋ, ẏ)|_∞ ≤ v`` (4 rows; the θ rate is a bound of :class:`VelocityLimits`).
    """

    kernel = rows_native.BaseTwistKernel
    kind = "velocity_limits"
    unit = "m/s"
    sense = "le"
    report_sense = "le"

    def __init__(
        self, name: str, robot: DualArm, linear: float, base_joints: tuple[str, str, str]
    ) -> None:
        index = robot.model.indices(list(base_joints))
        super().__init__(name, 4, robot.nu, index[:2])
        self.index = index
        self._theta = int(index[2])
        self.linear = float(linear)

    def fill_numpy(self, ctx: TickContext, out: RowBlock) -> None:
        """Rows ``±R(θ)ᵀ`` over (ẋ, ẏ), right side the limit (numpy: the reference and the
        fallback of the native fill).
        """
        th = float(ctx.q[self._theta])
        c, s = math.cos(th), math.sin(th)
        a = out.A  # [R(θ)ᵀ; −R(θ)ᵀ]
        a[0, 0], a[0, 1], a[1, 0], a[1, 1] = c, s, -s, c
        a[2, 0], a[2, 1], a[3, 0], a[3, 1] = -c, -s, s, -c
        out.b[:] = self.linear

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Base-frame translational speeds (m/s) against the limit."""
        th = float(ctx.q[self.index[2]])
        c, s = np.cos(th), np.sin(th)
        v = np.array([[c, s], [-s, c]]) @ u[self.support]
        return np.abs(v), np.full(2, self.linear)

    block_report = True

    def task_value_block(self, ticks: TickBlock) -> tuple[FloatArray, FloatArray]:
        """:meth:`task_value` of a block: both base-frame speeds per tick."""
        th = ticks.q[:, self.index[2]]
        c, s = np.cos(th), np.sin(th)
        ux, uy = ticks.u[:, self.support[0]], ticks.u[:, self.support[1]]
        v = np.stack([c * ux + s * uy, -s * ux + c * uy], axis=1)
        return np.abs(v), np.full(v.shape, self.linear)

    def report_slack(self, nu: FloatArray) -> FloatArray:
        """Per base-frame component, the larger slack of its two rows (``+v ≤`` and ``−v ≤``)."""
        return np.maximum(nu[:2], nu[2:])


class VelocityLimitsKind(Kind):
    """``type: velocity_limits``: bounds, plus the base twist rows when the stage moves the
    planar base.
    """

    name = "velocity_limits"
    spec = VelocityLimitsConstraint
    unit = VelocityLimits.unit
    max_per_stage = 1

    def build(
        self, entry: VelocityLimitsConstraint, env: BuildEnv
    ) -> list[Constraint | BoundConstraint]:
        """The bounds; the base-frame twist rows if the stage solves the planar base."""
        spec, robot, name = env.spec, env.robot, entry.name or entry.type
        vkc_limit = spec.vkc.velocity_limit if spec.vkc is not None else None
        out: list[Constraint | BoundConstraint] = [
            VelocityLimits(name, robot, entry.scale, vkc_limit)
        ]
        pb = spec.robot.planar_base
        model = robot.model
        if pb is not None and all(j in model.joint_names for j in PLANAR_BASE_JOINTS):
            base_cols = set(model.indices(list(PLANAR_BASE_JOINTS)).tolist())
            if base_cols <= set(env.columns.tolist()):
                out.append(
                    BaseTwistLimits(
                        f"{name}.base_twist",
                        robot,
                        entry.scale * pb.linear_velocity,
                        PLANAR_BASE_JOINTS,
                    )
                )
        return out
