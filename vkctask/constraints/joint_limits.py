"""Joint position limits (the "joint limit constraints" of Tables I–III), as hard bounds."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from vkctask.constraints import rows_native
from vkctask.constraints.base import (
    BoundConstraint,
    Constraint,
    DualArm,
    TickBlock,
    TickContext,
)
from vkctask.constraints.kind import BuildEnv, Kind
from vkctask.schema.constraint import InequalityBase, no_slack
from vkctask.types import FloatArray, IntArray


class JointLimitsConstraint(InequalityBase):
    """Joint position limits of the stage's variables (γ = q), URDF limits. Hard bounds,
    clamped so that q̇ = 0 is always feasible: ``slack_weight`` is not allowed.
    """

    type: Literal["joint_limits"] = Field(description="Constraint kind.")

    _hard = field_validator("slack_weight")(no_slack)


class JointLimits(BoundConstraint):
    """Position limits in the row form of Sec. IV-D with ``γ = q`` (per joint, hard bounds).

        ``−k((q − q_min) − m) ≤ q̇ ≤ −k((q − q_max) + m)``

    Joints without limits (continuous, virtual) are unbounded. The controller clamps every
    bound so that ``q̇ = 0`` stays feasible (a joint past its limit is allowed back, not forced).
    """

    kind = "joint_limits"
    unit = "rad or m"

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
        self._stack()

    def restrict(self, columns: IntArray) -> None:
        """Update only the limited joints among ``columns``; none left: the bounds are static."""
        cols = set(np.asarray(columns).tolist())
        keep_lo = [k for k, j in enumerate(self._lo_idx.tolist()) if j in cols]
        keep_hi = [k for k, j in enumerate(self._hi_idx.tolist()) if j in cols]
        self._lo_idx, self._lower_f = self._lo_idx[keep_lo], self._lower_f[keep_lo]
        self._hi_idx, self._upper_f = self._hi_idx[keep_hi], self._upper_f[keep_hi]
        self.static = not (self._lo_idx.size or self._hi_idx.size)
        self._stack()

    def _stack(self) -> None:
        """When the same joints have both limits (URDF limits do), both bounds are computed as
        one (2, n) array: ``(q − [q_min; q_max]) − [m; −m]``, times ``−k``.
        """
        self._same = bool(np.array_equal(self._lo_idx, self._hi_idx))
        self._limits = np.stack([self._lower_f, self._upper_f]) if self._same else None
        self._margins = np.array([[self.margin], [-self.margin]])
        self._both = np.zeros((2, self._lo_idx.size))

    def bind_stage(
        self,
        columns: IntArray,
        static: tuple[FloatArray, FloatArray],
        out: tuple[FloatArray, FloatArray],
    ) -> rows_native.JointLimitsKernel | None:
        """For a stage over ``columns`` whose only per-tick bound this is: the native kernel
        (``rows_joint_limits``) that writes :attr:`lo`, :attr:`hi` and the stage's bounds
        ``out`` (combined with its ``static`` ones, clamped around 0) in one call, or ``None``
        (the stage combines :meth:`update`'s bounds itself).
        """
        return rows_native.bind_bounds(self, columns, static, out)

    def update(self, ctx: TickContext) -> None:
        """Write this tick's bounds ``lo``, ``hi`` from ``q`` (no allocation)."""
        q = ctx.q
        k, m = self.gain, self.margin
        if self._limits is not None:  # the same numbers as below, both sides at once
            both = self._both
            np.subtract(q[self._lo_idx], self._limits, out=both)
            both -= self._margins  # x − (−m) is x + m exactly
            both *= -k
            self.lo[self._lo_idx] = both[0]
            self.hi[self._hi_idx] = both[1]
            return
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

    block_report = True

    def task_value_block(
        self, ticks: TickBlock, columns: IntArray
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`task_value` of a block: the smallest finite distance to a limit per tick."""
        cols = columns[columns < self._nq]
        q = ticks.q[:, cols]
        with np.errstate(invalid="ignore"):
            dist = np.minimum(q - self._lower[cols], self._upper[cols] - q)
        dist = np.where(np.isfinite(dist), dist, np.inf)
        return dist.min(axis=1, initial=np.inf)[:, None], np.zeros((q.shape[0], 1))


class JointLimitsKind(Kind):
    """``type: joint_limits``: per-variable bounds of the stage's joints."""

    name = "joint_limits"
    spec = JointLimitsConstraint
    unit = JointLimits.unit
    max_per_stage = 1

    def build(
        self, entry: JointLimitsConstraint, env: BuildEnv
    ) -> list[Constraint | BoundConstraint]:
        """Bounds on every joint (the stage takes its own columns)."""
        return [JointLimits(entry.name or entry.type, env.robot, entry.gain, entry.margin)]
