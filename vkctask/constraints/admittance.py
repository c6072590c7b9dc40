"""Whole-body admittance: Eq. (7) (VKC), Eq. (6) (master-slave) and Eq. (5) (naive)."""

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
    RowBlock,
    TickContext,
)
from vkctask.constraints.kind import BuildEnv, Issue, Kind, Placement
from vkctask.schema.base import Pos6
from vkctask.schema.constraint import ConstraintBase
from vkctask.types import FloatArray


class AdmittanceConstraint(ConstraintBase):
    """Follow the admittance law (4) V = D⁻¹ h_v: Eq. (7) (vkc), (6) (master_slave), (5) (naive).

    A velocity-level task: ``gain`` is not used (kept for uniformity).
    """

    type: Literal["admittance"] = Field(description="Constraint kind.")
    damping: Pos6 = Field(
        description="Diagonal of D: 3 translational (N·s/m) then 3 rotational (N·m·s/rad), > 0."
    )


def admittance_twist(g_bv: FloatArray, damping: FloatArray, wrench: FloatArray) -> FloatArray:
    """Eq. (4): ``V^b_bv = Ad_{g_bv} D⁻¹ h_v``, the commanded spatial velocity of F_v.

    ``wrench`` is ``h_v = (f, τ)`` at F_v in F_v coordinates; ``damping`` the diagonal of D.
    With ``x = D⁻¹ h_v = (v, ω)`` and ``Ad_g = [[R, S(t) R], [0, R]]`` the product is written
    out, ``(R v + t × R ω, R ω)``, in floats (no 6×6 matrix and no small arrays per tick).
    """
    x0, x1, x2, x3, x4, x5 = (wrench / damping).tolist()
    (r00, r01, r02, tx), (r10, r11, r12, ty), (r20, r21, r22, tz) = g_bv[:3].tolist()
    w0 = r00 * x3 + r01 * x4 + r02 * x5
    w1 = r10 * x3 + r11 * x4 + r12 * x5
    w2 = r20 * x3 + r21 * x4 + r22 * x5
    return np.array(
        (
            r00 * x0 + r01 * x1 + r02 * x2 + (ty * w2 - tz * w1),
            r10 * x0 + r11 * x1 + r12 * x2 + (tz * w0 - tx * w2),
            r20 * x0 + r21 * x1 + r22 * x2 + (tx * w1 - ty * w0),
            w0,
            w1,
            w2,
        )
    )


class Admittance(NativeRows):
    """The admittance law as equality rows with slack.

    * ``through="vkc"`` — Eq. (7): ``C [q̇s; χ̇] = Ad_{g_bv} D⁻¹ h_v`` with the base-VKC Jacobian
      ``C = [J_bt, Ad_{g_bt} J^t_tv]`` (Sec. II-D).
    * ``through=<arm>`` — Eq. (6): ``B_i [q̇s; q̇i] = V^b_bv`` with ``B_i = [J_bt, Ad_{g_bt} J_i]``,
      which is the spatial Jacobian of the tool frame in F_b over (q_s, q_i).
    * ``through="arms"`` — Eq. (5): both ``B_1`` and ``B_2`` rows (12 rows; self-conflicting in
      general, which is the paper's point).
    """

    kernel = rows_native.AdmittanceKernel
    kind = "admittance"
    unit = "m/s, rad/s"
    sense = "eq"

    def __init__(
        self,
        name: str,
        robot: DualArm,
        damping: FloatArray,
        through: Literal["vkc", "arms"] | str = "vkc",
        slack_weight: float | None = None,
    ) -> None:
        arms = (
            list(robot.arms)
            if through == "arms"
            else ([] if through == "vkc" else [robot.arm(through)])
        )
        rows = 6 if through != "arms" else 12
        if through == "vkc" and robot.chain is None:
            raise ValueError("admittance through the VKC needs a VKC")
        support = np.concatenate(
            [robot.base_index, robot.vkc_index if through == "vkc" else np.zeros(0, np.int64)]
            + [a.index for a in arms]
        )
        super().__init__(name, rows, robot.nu, support, slack_weight=slack_weight)
        self.robot = robot
        self.damping = np.asarray(damping, dtype=float)
        self.through = through
        self._arms = arms
        self._root = robot.model.root
        nb = robot.base_index.size
        self._nb = nb
        # Where each arm's columns sit in the block (after the base's).
        offsets = np.cumsum([nb] + [a.index.size for a in arms])
        self._arm_cols = [
            slice(int(o), int(o) + a.index.size) for o, a in zip(offsets, arms, strict=False)
        ]

    def kernel_type(self) -> type[rows_native.RowsKernel]:
        """Eq. (7)'s binding through the VKC, Eqs. (6)/(5)'s through the arms."""
        return (
            rows_native.AdmittanceKernel
            if self.through == "vkc"
            else rows_native.AdmittanceArmsKernel
        )

    def fill_numpy(self, ctx: TickContext, out: RowBlock) -> None:
        """Rows ``C`` (or ``B_i``) over (base, χ or arms) and the commanded twist of F_v
        (numpy: the reference and the fallback of the native fill).
        """
        r = self.robot
        v_des = admittance_twist(ctx.vkc_world_pose(), self.damping, ctx.wrench)
        nb = self._nb
        if self.through == "vkc":
            # C = [J_bt, Ad_{g_bt} J^t_tv] over (base, χ): the block itself
            out.A[...] = ctx.extended
            out.b[:] = v_des
            return
        for k, arm in enumerate(self._arms):
            joints = r.base_joints + arm.joints
            jac = ctx.jacobian(arm.tip, "spatial", joints, self._root)  # (6, nb + n_k)
            rows = slice(6 * k, 6 * k + 6)
            out.A[rows, :nb] = jac[:, :nb]
            out.A[rows, self._arm_cols[k]] = jac[:, nb:]
            out.b[rows] = v_des


class AdmittanceKind(Kind):
    """``type: admittance``: the wrench → motion task, through the layout's route to F_v."""

    name = "admittance"
    spec = AdmittanceConstraint
    unit = Admittance.unit
    per_spec = (
        1,
        "needs exactly one `admittance` constraint (got {n}): it turns the wrench into motion",
    )

    def check(self, entry: AdmittanceConstraint, where: Placement) -> Iterable[Issue]:
        """Through the VKC (Eq. (7)) the task is over (q̇s, χ̇): it belongs where χ̇ is solved."""
        if where.layout.admittance == "vkc" and not where.solves("vkc"):
            yield (), "admittance (7) belongs in stage 1 of method vkc"

    def build(
        self, entry: AdmittanceConstraint, env: BuildEnv
    ) -> list[Constraint | BoundConstraint]:
        """Rows through the VKC, the master arm or both arms (the layout's ``admittance``)."""
        route = env.layout.admittance
        through = {"vkc": "vkc", "arms": "arms"}.get(route, env.spec.controller.master or "")
        name = entry.name or entry.type
        return [Admittance(name, env.robot, np.asarray(entry.damping), through, entry.slack_weight)]
