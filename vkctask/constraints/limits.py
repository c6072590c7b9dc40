"""Joint position limits and velocity limits (the "joint limit constraints" of Tables I–III)."""

from __future__ import annotations

from typing import Literal

import numpy as np

from vkctask.constraints.base import (
    BoundConstraint,
    Constraint,
    DualArm,
    FloatArray,
    IntArray,
    TickContext,
)


class JointLimits(BoundConstraint):
    """Position limits in the row form of Sec. IV-D with ``γ = q`` (per joint, hard bounds):

        ``−k((q − q_min) − m) ≤ q̇ ≤ −k((q − q_max) + m)``

    Joints without limits (continuous, virtual) are unbounded. The controller clamps every
    bound so that ``q̇ = 0`` stays feasible (a joint past its limit is allowed back, not forced).
    """

    kind = "joint_limits"

    def __init__(self, name: str, robot: DualArm, gain: float = 1.0, margin: float = 0.0) -> None:
        super().__init__(name, robot.nu)
        self.robot = robot
        self.gain = float(gain)
        self.margin = float(margin)
        nq = robot.nq
        self._lower = np.asarray(robot.model.lower, dtype=float)
        self._upper = np.asarray(robot.model.upper, dtype=float)
        self._nq = nq
        # Unlimited joints: a finite stand-in at build time, so a tick needs no masks; the
        # stage replaces anything beyond its own "unbounded" value.
        self._lo_idx = np.flatnonzero(np.isfinite(self._lower))
        self._hi_idx = np.flatnonzero(np.isfinite(self._upper))
        self._lower_f = self._lower[self._lo_idx]
        self._upper_f = self._upper[self._hi_idx]

    def update(self, ctx: TickContext) -> None:
        q = ctx.q
        k, m = self.gain, self.margin
        self.lo[self._lo_idx] = -k * ((q[self._lo_idx] - self._lower_f) - m)
        self.hi[self._hi_idx] = -k * ((q[self._hi_idx] - self._upper_f) + m)

    def task_value(
        self, ctx: TickContext, u: FloatArray, columns: IntArray
    ) -> tuple[list[float], list[float], Literal["le", "ge"]]:
        """The smallest distance of a stage joint to its nearer limit (rad or m) against 0."""
        cols = columns[columns < self._nq]
        q = ctx.q[cols]
        with np.errstate(invalid="ignore"):
            dist = np.minimum(q - self._lower[cols], self._upper[cols] - q)
        dist = dist[np.isfinite(dist)]
        return [float(dist.min()) if dist.size else float("inf")], [0.0], "ge"


class VelocityLimits(BoundConstraint):
    """Joint velocity limits ``|q̇_j| ≤ s · v_j`` (URDF or spec), and the VKC's, as bounds."""

    kind = "velocity_limits"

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


class BaseTwistLimits(Constraint):
    """Limits of the planar base's twist in the base frame (the PR2's base controller limits):
    ``|R(θ)ᵀ (ẋ, ẏ)|_∞ ≤ v`` (4 rows; the θ rate is a bound of :class:`VelocityLimits`)."""

    kind = "velocity_limits"
    sense = "le"
    report_sense = "le"

    def __init__(
        self, name: str, robot: DualArm, linear: float, base_joints: tuple[str, str, str]
    ) -> None:
        super().__init__(name, 4, robot.nu)
        self.index = robot.model.indices(list(base_joints))
        self.support = self.index[:2]
        self.linear = float(linear)
        self.b[:] = self.linear

    def update(self, ctx: TickContext) -> None:
        th = float(ctx.q[self.index[2]])
        c, s = np.cos(th), np.sin(th)
        rt = np.array([[c, s], [-s, c]])  # R(θ)ᵀ
        self.A[:] = 0.0
        self.A[:2, self.index[:2]] = rt
        self.A[2:, self.index[:2]] = -rt

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        v = self.A[:2] @ u
        return np.abs(v), np.full(2, self.linear)
