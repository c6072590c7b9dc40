"""The closed-loop constraint of a fixed dual-arm grasp: Eqs. (2)–(3)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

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
from vkctask.model.chain import lapack
from vkctask.model.lie import (
    matrix_to_quat,
    quaternion_from_rotation,
    quaternions_from_rotations,
    skew3,
)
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


class ClosedLoop(NativeRows):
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

    kernel = rows_native.ClosedLoopKernel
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
        #: R*ᵀ and t* of :attr:`ref` (written in place: a bound native fill reads them)
        self._ref_rt: FloatArray = np.zeros((3, 3))
        self._ref_t: FloatArray = np.zeros(3)
        self.ref = ref  # (4, 4) g*_{e1,e2}
        n1 = robot.arms[0].index.size
        #: (−1 on arm 1's columns, +1 on arm 2's): both arms' Jacobians side by side, signed,
        #: are the rows' columns (see :meth:`fill`).
        self._sign = np.concatenate([-np.ones(n1), np.ones(support.size - n1)])
        #: Feedback saturation (see :meth:`fill`): the joint speed it may ask of each arm joint.
        self.saturate = saturate
        vmax = SATURATION_FRACTION * np.asarray(robot.model.velocity_limit, float)[support]
        self._inv_vmax = np.where(np.isfinite(vmax) & (vmax > 0), 1.0 / vmax, 0.0)
        self._limited = bool(self._inv_vmax.any())
        self._last_scale = 1.0
        self._scale_box: FloatArray | None = None  # where the last native fill put its scale

    @property
    def last_scale(self) -> float:
        """The factor (≤ 1) the last tick's feedback was scaled by."""
        box = self._scale_box
        return self._last_scale if box is None else float(box[0])

    @property
    def ref(self) -> FloatArray:
        """The relative pose ``g*_{e1,e2}`` (4×4) the rows hold."""
        return self._ref

    @ref.setter
    def ref(self, value: FloatArray) -> None:
        self._ref = np.asarray(value, dtype=float)
        self._ref_rt[...] = self._ref[:3, :3].T
        self._ref_t[...] = self._ref[:3, 3]

    def errors(self, ctx: TickContext) -> tuple[FloatArray, FloatArray, float]:
        """``(Δt, ε, η)`` of Eqs. (2)–(3) at this tick (:func:`closed_loop_error`, the same
        numbers from the tick's relative pose ``g_{e1,e2}``; the tests hold the two equal).
        """
        dt, x, y, z, w = self._errors(ctx)
        return dt, np.array((x, y, z)), w

    def _errors(self, ctx: TickContext) -> tuple[FloatArray, float, float, float, float]:
        """``Δt = t_{e1,e2} − t*`` and the quaternion ``(x, y, z, w ≥ 0)`` of ``R*ᵀ R_{e1,e2}``."""
        g12 = ctx.tools_relative()  # = R1ᵀ(t2 − t1), R1ᵀ R2
        x, y, z, w = quaternion_from_rotation(*self._ref_rt.dot(g12[:3, :3]).ravel().tolist())
        return g12[:3, 3] - self._ref_t, x, y, z, w

    def fill_numpy(self, ctx: TickContext, out: RowBlock) -> None:
        """Rows ``[ṗ; ε̇]`` over (q̇1, q̇2) and the right side ``−k [Δt; ε]`` (numpy: the
        reference and the fallback of the native fill).

        With ``Jt_k = J_v,k − S(t_k) J_ω,k`` the translation rows of the class docstring
        collapse to ``R1ᵀ (J_v − S(t2) J_ω)`` over ``(−J_1, J_2)`` side by side (arm 1's
        ``−Jt_1 + S(t2 − t1) Jω_1 = −(J_v,1 − S(t2) J_ω,1)``), the orientation rows to
        ``½(η I + S(ε)) R2ᵀ J_ω`` over the same columns: no point Jacobian, four products.
        """
        arms = ctx.arms
        g2 = arms.pose[1]
        dt, ex, ey, ez, eta = self._errors(ctx)
        jac = arms.both if arms.both is not None else np.concatenate(arms.jacobian, axis=1)
        js = jac * self._sign  # (−J_1, J_2)
        jw = js[3:]
        a = out.A
        a[:3] = arms.pose[0][:3, :3].T.dot(js[:3] - skew3(*g2[:3, 3].tolist()).dot(jw))
        # ½(η I + S(ε)) R2ᵀ, the matrix written out
        e = skew3(0.5 * ex, 0.5 * ey, 0.5 * ez)
        e[0, 0] = e[1, 1] = e[2, 2] = 0.5 * eta
        a[3:] = e.dot(g2[:3, :3].T).dot(jw)
        b = out.b
        b[:3] = dt
        b[3:] = (ex, ey, ez)
        # the feedback −k [Δt; ε], scaled (saturation is linear in it: computed on [Δt; ε])
        scale = self._saturation(a, b, abs(self.gain)) if self.saturate else 1.0
        self._last_scale, self._scale_box = scale, None
        b *= -self.gain * scale

    def _saturation(self, a: FloatArray, err: FloatArray, gain: float = 1.0) -> float:
        """The factor ``s ≤ 1`` that keeps the feedback ``fb = gain · err`` achievable within
        the arms' velocity limits: the least-norm joint motion for the rows,
        ``q̇* = Aᵀ(AAᵀ)⁻¹ s·fb``, stays within ``SATURATION_FRACTION`` of each joint's limit.
        Without it a large closed-loop error asks for more than the limits allow and makes
        the stage infeasible by itself.

        ``AAᵀ`` (6×6, positive definite while the arms are not singular) is factored and
        solved by one LAPACK ``dposv``; a singular one falls back to the least-squares motion.
        """
        if not self._limited:
            return 1.0
        _, x, info = lapack().dposv(a.dot(a.T), err)
        # singular arms: the least-squares motion
        qstar = a.T.dot(x) if info == 0 else np.linalg.lstsq(a, err, rcond=None)[0]
        ratios = (qstar * self._inv_vmax).tolist()  # max |q̇*_j| / v_j in floats
        need = gain * max(max(ratios), -min(ratios))
        return 1.0 if need <= 1.0 else 1.0 / need

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Translation error norm (m) and rotation error angle (rad), against 0."""
        dt, eps, _ = self.errors(ctx)
        angle = 2.0 * float(np.arcsin(min(1.0, float(np.linalg.norm(eps)))))
        return np.array([float(np.linalg.norm(dt)), angle]), np.zeros(2)

    block_report = True

    def report_inputs(self, ctx: TickContext, u: FloatArray) -> FloatArray:
        """The tick's relative pose ``g_{e1,e2}``, its top 3 × 4 rows (12,)."""
        r = self.robot
        g12 = ctx.relative_pose(r.arms[1].tip, r.arms[0].tip)
        return g12[:3].ravel()

    def report_pose(self) -> PoseRead:
        """:meth:`report_inputs`: the top 3 × 4 rows of ``g_{e1,e2}``."""
        r = self.robot
        return PoseRead(r.arms[1].tip, r.arms[0].tip, slice(0, 3))

    def task_value_block(self, ticks: TickBlock) -> tuple[FloatArray, FloatArray]:
        """:meth:`task_value` of a block, from each tick's ``g_{e1,e2}`` (the quaternion of
        ``R*ᵀ R_{e1,e2}`` by :func:`~vkctask.model.lie.quaternions_from_rotations`, the same
        Shepperd branches as the tick's).
        """
        nb = ticks.inputs.shape[0]
        g12 = ticks.inputs.reshape(nb, 3, 4)
        dt = g12[:, :, 3] - self._ref_t
        quat = quaternions_from_rotations(self._ref_rt @ g12[:, :, :3])
        eps = np.sqrt((quat[:, :3] ** 2).sum(axis=1))
        angle = 2.0 * np.arcsin(np.minimum(1.0, eps))
        return np.stack([np.sqrt((dt**2).sum(axis=1)), angle], axis=1), np.zeros((nb, 2))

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
