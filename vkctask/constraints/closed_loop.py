"""The closed-loop constraint of a fixed dual-arm grasp: Eqs. (2)–(3)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import numpy as np
from pydantic import Field

from vkctask.constraints.base import BoundConstraint, Constraint, DualArm, RowBlock, TickContext
from vkctask.constraints.kind import BuildEnv, Issue, Kind, Placement
from vkctask.model.lie import matrix_to_quat, skew
from vkctask.schema.constraint import ConstraintBase
from vkctask.types import FloatArray

#: The share of each arm joint's velocity limit the closed-loop feedback may ask for; the rest
#: is left for the task (coordination, height, ...).
SATURATION_FRACTION = 0.5


class ClosedLoopConstraint(ConstraintBase):
    """Hold the relative pose of tool frame 2 seen from tool frame 1 at its start value (2)–(3)."""

    type: Literal["closed_loop"] = Field(description="Constraint kind.")


def closed_loop_error(
    g_te1: FloatArray, g_te2: FloatArray, g_ref: FloatArray
) -> tuple[FloatArray, FloatArray, float]:
    """The errors of Eqs. (2)–(3) for tool poses in the torso frame.

    Returns ``(Δt, ε, η)``: the translation error ``R1ᵀ(t2 − t1) − t*`` and the quaternion
    (vector ε, scalar η ≥ 0) of ``R_err = R*ᵀ R1ᵀ R2`` (i.e. ``Q*⁻¹ ∗ Q_e1e2``), where
    ``g_ref = (t*, R*)`` is the relative pose ``g_e1e2`` to hold.
    """
    r1, t1 = g_te1[:3, :3], g_te1[:3, 3]
    r2, t2 = g_te2[:3, :3], g_te2[:3, 3]
    dt = r1.T @ (t2 - t1) - g_ref[:3, 3]
    quat = matrix_to_quat(g_ref[:3, :3].T @ r1.T @ r2)  # (x, y, z, w)
    if quat[3] < 0:
        quat = -quat
    return dt, quat[:3], float(quat[3])


class ClosedLoop(Constraint):
    """Eqs. (2)–(3): hold the relative pose of the two tool frames at its start value.

    Position-level equality rows with gain k over (q̇1, q̇2), with both tool poses in the torso
    frame (``J_i`` spatial, ``Jt_i`` point Jacobians in F_t, ``S(·)`` the skew matrix):

    * translation, ``p = R1ᵀ(t2 − t1)``: ``ṗ = R1ᵀ(Jt_2 q̇2 − Jt_1 q̇1 + S(t2 − t1) Jω_1 q̇1)``;
    * orientation, ``ε`` the vector part of the error quaternion of ``R_err = R*ᵀ R1ᵀ R2``, whose
      body angular velocity is ``R2ᵀ(ω2 − ω1)``: ``ε̇ = ½(η I + S(ε)) R2ᵀ (Jω_2 q̇2 − Jω_1 q̇1)``.

    Rows: ``[ṗ; ε̇] = −k [Δt; ε]``, the feedback saturated so that it never asks for more than
    the arms can do within their velocity limits (:meth:`_saturation`; it acts only on large
    errors, e.g. a start off the grasp or after a disturbance). This departs from the paper's
    print of (3), whose translation Jacobian is not dimensionally consistent (docs/math.md);
    both rows are checked against central finite differences in the tests.

    ``ref`` is the relative pose ``g*_{e1,e2}`` to hold: the grasp's at the start
    (:attr:`Grasp.relative <vkctask.constraints.base.Grasp>`).
    """

    kind = "closed_loop"
    unit = "m, rad"
    sense = "eq"

    def __init__(
        self,
        name: str,
        robot: DualArm,
        ref: FloatArray,
        gain: float = 1.0,
        slack_weight: float | None = None,
        *,
        saturate: bool = True,
    ) -> None:
        support = np.concatenate([a.index for a in robot.arms])
        super().__init__(name, 6, robot.nu, support, gain=gain, slack_weight=slack_weight)
        self.robot = robot
        self.ref = ref  # (4, 4) g*_{e1,e2}
        n1 = robot.arms[0].index.size
        self._a1, self._a2 = slice(0, n1), slice(n1, support.size)
        #: Feedback saturation (see :meth:`fill`): the joint speed it may ask of each arm joint.
        self.saturate = saturate
        vmax = SATURATION_FRACTION * np.asarray(robot.model.velocity_limit, float)[support]
        self._inv_vmax = np.where(np.isfinite(vmax) & (vmax > 0), 1.0 / vmax, 0.0)
        self._feedback = np.zeros(6)
        #: The factor (≤ 1) the last tick's feedback was scaled by.
        self.last_scale = 1.0

    def errors(self, ctx: TickContext) -> tuple[FloatArray, FloatArray, float]:
        """``(Δt, ε, η)`` of Eqs. (2)–(3) at this tick (see :func:`closed_loop_error`)."""
        return closed_loop_error(ctx.arm_pose(0), ctx.arm_pose(1), self.ref)

    def fill(self, ctx: TickContext, out: RowBlock) -> None:
        """Rows ``[ṗ; ε̇]`` over (q̇1, q̇2) and the right side ``−k [Δt; ε]``."""
        g1, g2 = ctx.arm_pose(0), ctx.arm_pose(1)
        dt, eps, eta = self.errors(ctx)
        r1, t1, r2, t2 = g1[:3, :3], g1[:3, 3], g2[:3, :3], g2[:3, 3]
        jt1, jt2 = ctx.arm_point_jacobian(0), ctx.arm_point_jacobian(1)  # (3, n_k)
        jw1, jw2 = ctx.arm_jacobian(0)[3:], ctx.arm_jacobian(1)[3:]  # (3, n_k)
        out.A[:3, self._a1] = r1.T @ (-jt1 + skew(t2 - t1) @ jw1)
        out.A[:3, self._a2] = r1.T @ jt2
        ex, ey, ez = eps.tolist()
        # ½(η I + S(ε)) R2ᵀ, the matrix written out (one array, the same numbers)
        e = 0.5 * np.array([[eta, -ez, ey], [ez, eta, -ex], [-ey, ex, eta]]) @ r2.T
        out.A[3:, self._a1] = -e @ jw1
        out.A[3:, self._a2] = e @ jw2
        fb = self._feedback
        fb[:3] = -self.gain * dt
        fb[3:] = -self.gain * eps
        self.last_scale = self._saturation(out.A, fb) if self.saturate else 1.0
        np.multiply(fb, self.last_scale, out=out.b)

    def _saturation(self, a: FloatArray, fb: FloatArray) -> float:
        """The factor ``s ≤ 1`` that keeps the feedback achievable within the arms' velocity
        limits: the least-norm joint motion for the rows, ``q̇* = Aᵀ(AAᵀ)⁻¹ s·fb``, stays within
        ``SATURATION_FRACTION`` of each joint's limit. Without it a large closed-loop error
        asks for more than the limits allow and makes the stage infeasible by itself.
        """
        if not fb.any() or not self._inv_vmax.any():
            return 1.0
        try:
            qstar = a.T @ np.linalg.solve(a @ a.T, fb)
        except np.linalg.LinAlgError:  # singular arms: the least-squares motion
            qstar = np.linalg.lstsq(a, fb, rcond=None)[0]
        need = float(np.max(np.abs(qstar) * self._inv_vmax))
        return 1.0 if need <= 1.0 else 1.0 / need

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Translation error norm (m) and rotation error angle (rad), against 0."""
        dt, eps, _ = self.errors(ctx)
        angle = 2.0 * float(np.arcsin(min(1.0, float(np.linalg.norm(eps)))))
        return np.array([float(np.linalg.norm(dt)), angle]), np.zeros(2)

    def report_slack(self, nu: FloatArray) -> FloatArray:
        """The slack norms of the translation rows and of the orientation rows."""
        return np.array([float(np.linalg.norm(nu[:3])), float(np.linalg.norm(nu[3:]))])


class ClosedLoopKind(Kind):
    """``type: closed_loop``: Eqs. (2)–(3), in a stage that solves the arms."""

    name = "closed_loop"
    spec = ClosedLoopConstraint
    unit = ClosedLoop.unit
    max_per_stage = 1

    def check(self, entry: ClosedLoopConstraint, where: Placement) -> Iterable[Issue]:
        """The rows act on (q̇1, q̇2) only."""
        if not where.solves_an_arm():
            yield (), "closed_loop acts on (q̇1, q̇2): put it in stage 2"

    def build(
        self, entry: ClosedLoopConstraint, env: BuildEnv
    ) -> list[Constraint | BoundConstraint]:
        """Six rows over both arms, holding the grasp's relative pose at the start."""
        return [
            ClosedLoop(
                entry.name or entry.type,
                env.robot,
                env.grasp.relative,
                entry.gain,
                entry.slack_weight,
            )
        ]
