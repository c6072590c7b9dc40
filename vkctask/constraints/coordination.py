"""Coordination of the arms with the VKC: Eq. (8)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import numpy as np
from numpy.lib.stride_tricks import as_strided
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
from vkctask.model.lie import inv_se3, log_se3
from vkctask.schema.constraint import ConstraintBase
from vkctask.types import FloatArray


class CoordinationConstraint(ConstraintBase):
    """Both arms follow the virtual end-effector: J_i q̇_i = J^t_tv χ̇ (Eq. 8), vkc stage 2 only."""

    type: Literal["coordination"] = Field(description="Constraint kind.")
    gain: float = Field(
        default=0.0,
        ge=0,
        description="Gain k on the tool-frame/VKC pose error (1/s); 0 is the paper's form.",
    )


class Coordination(NativeRows):
    """Eq. (8): ``J_i q̇_i = J^t_tv χ̇`` for both arms (12 equality rows, usually with slack).

    In the torso frame the two tool frames and F_v are one rigid body (fixed grasps), so their
    spatial velocities are equal. With ``gain k > 0`` the rows also pull each tool frame to
    where the VKC puts it, ``g*_{te_i} = g_tv(χ) g_{v e_i}(0)``:

        ``J_i q̇_i − J^t_tv χ̇ = k · log(g*_{te_i} g_{te_i}⁻¹)^∨``

    (a spatial error twist, so the drift between χ and the arms stays bounded); ``k = 0`` is
    the paper's form. ``offsets[i]`` is ``g_{v e_i}(0)``, the grasp's at the start
    (:attr:`Grasp.offsets <vkctask.constraints.base.Grasp>`).
    """

    kernel = rows_native.CoordinationKernel
    kind = "coordination"
    unit = "m/s, rad/s"
    sense = "eq"

    def __init__(
        self,
        name: str,
        robot: DualArm,
        offsets: tuple[FloatArray, FloatArray],
        gain: float = 0.0,
        slack_weight: float | None = None,
    ) -> None:
        if robot.chain is None:
            raise ValueError("coordination needs a VKC")
        support = np.concatenate([*(a.index for a in robot.arms), robot.vkc_index])
        super().__init__(name, 12, robot.nu, support, gain=gain, slack_weight=slack_weight)
        self.robot = robot
        self.offsets = offsets  # (4, 4) each: g_{v e_i}(0)
        self._error = np.zeros(12)
        n1, n2 = (a.index.size for a in robot.arms)
        self._cols = (slice(0, n1), slice(n1, n1 + n2))
        self._vkc = slice(n1 + n2, support.size)
        self._views: tuple[FloatArray, FloatArray] | None = None

    def pose_errors(self, ctx: TickContext) -> FloatArray:
        """The two spatial error twists (12,) between the tool frames and their VKC targets."""
        assert ctx.g_tv is not None
        for k in range(2):
            g_te = ctx.arm_pose(k)
            g_star = ctx.g_tv @ self.offsets[k]
            self._error[6 * k : 6 * k + 6] = log_se3(g_star @ inv_se3(g_te))
        return self._error

    def bind(self, block: RowBlock) -> None:
        """Bind ``block`` and lay out, once, two strided views of its rows: both arms' diagonal
        blocks as one (2, 6, n) array and both rows' VKC columns as one (2, 6, nv) array
        (arms of equal size; else the rows are written arm by arm).
        """
        super().bind(block)
        n1, n2 = (c.stop - c.start for c in self._cols)
        self._views = None
        if n1 == n2:
            a = block.A
            s0, s1 = a.strides
            arms = as_strided(a, shape=(2, 6, n1), strides=(6 * s0 + n1 * s1, s0, s1))
            nv = self.support.size - n1 - n2
            vkc = as_strided(a[:, self._vkc], shape=(2, 6, nv), strides=(6 * s0, s0, s1))
            self._views = (arms, vkc)

    def fill_numpy(self, ctx: TickContext, out: RowBlock) -> None:
        """Rows ``[J_i, −J^t_tv]`` per arm over (q̇_i, χ̇); right side ``k`` times the errors
        (numpy: the reference and the fallback of the native fill).
        """
        assert ctx.j_tv is not None
        both = ctx.arms.both
        views = self._views if out is self.block else None
        if views is not None and both is not None:
            # both arms' J (side by side in `both`) into their diagonal blocks, −J^t_tv twice
            arms, vkc = views
            arms[...] = both.reshape(6, 2, -1).transpose(1, 0, 2)
            np.negative(ctx.j_tv, out=vkc)
        else:
            for k in range(2):
                rows = slice(6 * k, 6 * k + 6)
                out.A[rows, self._cols[k]] = ctx.arm_jacobian(k)  # (6, n_k)
                np.negative(ctx.j_tv, out=out.A[rows, self._vkc])  # (6, nv)
        out.b[:] = self.gain * self.pose_errors(ctx) if self.gain > 0 else 0.0


class CoordinationKind(Kind):
    """``type: coordination``: Eq. (8), in the stage that solves the arms after χ̇ is decided."""

    name = "coordination"
    spec = CoordinationConstraint
    unit = Coordination.unit
    max_per_stage = 1

    def check(self, entry: CoordinationConstraint, where: Placement) -> Iterable[Issue]:
        """The arms follow a VKC decided by an earlier stage."""
        if not (where.solves("arms") and where.decided("vkc")):
            yield (), "coordination (8) is only for stage 2 of method vkc"

    def build(
        self, entry: CoordinationConstraint, env: BuildEnv
    ) -> list[Constraint | BoundConstraint]:
        """The 12 rows of both arms, following the grasp's offsets on F_v."""
        return [
            Coordination(
                entry.name or entry.type,
                env.robot,
                env.grasp.offsets,
                entry.gain,
                entry.slack_weight,
            )
        ]
