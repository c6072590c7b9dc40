"""Coordination of the arms with the VKC: Eq. (8)."""

from __future__ import annotations

import numpy as np

from vkctask.constraints.base import Constraint, DualArm, FloatArray, TickContext
from vkctask.model.lie import inv_se3, log_se3


class Coordination(Constraint):
    """Eq. (8): ``J_i q̇_i = J^t_tv χ̇`` for both arms (12 equality rows, usually with slack).

    In the torso frame the two tool frames and F_v are one rigid body (fixed grasps), so their
    spatial velocities are equal. With ``gain k > 0`` the rows also pull each tool frame to
    where the VKC puts it, ``g*_{te_i} = g_tv(χ) g_{v e_i}(0)``:

        ``J_i q̇_i − J^t_tv χ̇ = k · log(g*_{te_i} g_{te_i}⁻¹)^∨``

    (a spatial error twist, so the drift between χ and the arms stays bounded); ``k = 0`` is
    the paper's form.
    """

    kind = "coordination"
    sense = "eq"

    def __init__(
        self, name: str, robot: DualArm, gain: float = 0.0, slack_weight: float | None = None
    ) -> None:
        super().__init__(name, 12, robot.nu, gain=gain, slack_weight=slack_weight)
        if robot.chain is None:
            raise ValueError("coordination needs a VKC")
        self.robot = robot
        self._error = np.zeros(12)
        self.support = np.concatenate([*(a.index for a in robot.arms), robot.vkc_index])

    def pose_errors(self, ctx: TickContext) -> FloatArray:
        """The two spatial error twists (12,) between the tool frames and their VKC targets."""
        assert ctx.g_tv is not None
        r = self.robot
        for k in range(2):
            g_te = ctx.arm_pose(k)
            g_star = ctx.g_tv @ r.offsets[k]
            self._error[6 * k : 6 * k + 6] = log_se3(g_star @ inv_se3(g_te))
        return self._error

    def update(self, ctx: TickContext) -> None:
        assert ctx.j_tv is not None
        r = self.robot
        self.A[:] = 0.0
        for k, arm in enumerate(r.arms):
            rows = slice(6 * k, 6 * k + 6)
            self.A[rows, arm.index] = ctx.arm_jacobian(k)
            self.A[rows, r.vkc_index] = -ctx.j_tv
        self.b[:] = self.gain * self.pose_errors(ctx) if self.gain > 0 else 0.0
