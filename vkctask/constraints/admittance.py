"""Whole-body admittance: Eq. (7) (VKC), Eq. (6) (master-slave) and Eq. (5) (naive)."""

from __future__ import annotations

from typing import Literal

import numpy as np

from vkctask.constraints.base import Constraint, DualArm, FloatArray, TickContext
from vkctask.model.lie import adjoint


def admittance_twist(g_bv: FloatArray, damping: FloatArray, wrench: FloatArray) -> FloatArray:
    """Eq. (4): ``V^b_bv = Ad_{g_bv} D⁻¹ h_v``, the commanded spatial velocity of F_v.

    ``wrench`` is ``h_v = (f, τ)`` at F_v in F_v coordinates; ``damping`` the diagonal of D.
    """
    return adjoint(g_bv) @ (wrench / damping)


class Admittance(Constraint):
    """The admittance law as equality rows with slack.

    * ``through="vkc"`` — Eq. (7): ``C [q̇s; χ̇] = Ad_{g_bv} D⁻¹ h_v`` with the base-VKC Jacobian
      ``C = [J_bt, Ad_{g_bt} J^t_tv]`` (Sec. II-D).
    * ``through=<arm>`` — Eq. (6): ``B_i [q̇s; q̇i] = V^b_bv`` with ``B_i = [J_bt, Ad_{g_bt} J_i]``,
      which is the spatial Jacobian of the tool frame in F_b over (q_s, q_i).
    * ``through="arms"`` — Eq. (5): both ``B_1`` and ``B_2`` rows (12 rows; self-conflicting in
      general, which is the paper's point).
    """

    kind = "admittance"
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
        super().__init__(name, rows, robot.nu, slack_weight=slack_weight)
        self.robot = robot
        self.damping = np.asarray(damping, dtype=float)
        self.through = through
        self._arms = arms
        self._root = robot.model.root
        if through == "vkc" and robot.chain is None:
            raise ValueError("admittance through the VKC needs a VKC")
        self.support = np.concatenate(
            [robot.base_index, robot.vkc_index if through == "vkc" else np.zeros(0, np.int64)]
            + [a.index for a in arms]
        )

    def update(self, ctx: TickContext) -> None:
        r = self.robot
        v_des = admittance_twist(ctx.vkc_world_pose(), self.damping, ctx.wrench)
        self.A[:] = 0.0
        if self.through == "vkc":
            assert ctx.j_tv is not None
            self.A[:, r.base_index] = ctx.jacobian(r.torso, "spatial", r.base_joints, self._root)
            self.A[:, r.vkc_index] = ctx.vkc_in_base()
            self.b[:] = v_des
            return
        for k, arm in enumerate(self._arms):
            joints = r.base_joints + arm.joints
            jac = ctx.jacobian(arm.tip, "spatial", joints, self._root)
            rows = slice(6 * k, 6 * k + 6)
            self.A[rows, r.base_index] = jac[:, : len(r.base_joints)]
            self.A[rows, arm.index] = jac[:, len(r.base_joints) :]
            self.b[rows] = v_des
