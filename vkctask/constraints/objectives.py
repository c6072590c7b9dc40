"""Objective terms: weighted velocity norm and manipulability, Eq. (9)."""

from __future__ import annotations

import numpy as np

from vkctask.constraints.base import DualArm, ManipKey, Objective, TickContext
from vkctask.types import FloatArray, IntArray


class VelocityNorm(Objective):
    """``weight · Σ_j c_j u_j²`` over the stage's variables (Tables I–III: ‖q̇‖², ‖χ̇‖²)."""

    kind = "velocity_norm"

    def __init__(self, weight: float, per_joint: FloatArray) -> None:
        self.weight = float(weight)
        self.per_joint = np.asarray(per_joint, dtype=float)

    def quadratic_weights(self, nu: int) -> FloatArray:
        """Diagonal weights of the velocity norm (fixed at build time)."""
        return self.weight * self.per_joint


class Manipulability(Objective):
    """Maximise ``γ_m = √det(J Jᵀ)`` (Eq. (9)) through its gradient: the linear cost
    ``−w ∇γ_mᵀ u``.

    ``chain`` picks J: an arm name (``J^t_te_i`` over q_i, in the torso frame), ``"vkc"``
    (``J^t_tv`` over χ) or ``"extended"`` (``C = [J_bt, Ad_{g_bt} J^t_tv]`` over (q_s, χ), the
    extended serial chain of Sec. II-C(d)). The gradient is analytic: Appendix II, Lemma 1 for
    ``∂J/∂q`` and ``∂γ/∂q_i = ½ γ tr(μ⁻¹ ∂μ/∂q_i)``.
    """

    kind = "manipulability"

    def __init__(self, robot: DualArm, chain: str, weight: float) -> None:
        self.robot = robot
        self.chain = chain
        self.weight = float(weight)
        self._c = np.zeros(robot.nu)
        self.gamma = 0.0
        if chain in ("vkc", "extended"):
            if robot.chain is None:
                raise ValueError(f"manipulability of chain {chain!r} needs a VKC")
            self.index: IntArray = (
                robot.vkc_index
                if chain == "vkc"
                else np.concatenate([robot.base_index, robot.vkc_index])
            )
            self._key: ManipKey = chain
        else:
            self.arm = robot.arm(chain)
            self.arm_k = [a.name for a in robot.arms].index(chain)
            self.index = self.arm.index
            self._key = self.arm_k
        # every chain an objective reads is folded with the others once per tick
        robot.request_manipulability(self._key)
        idx = self.index
        contiguous = idx.size > 0 and bool(np.array_equal(idx, np.arange(idx[0], idx[-1] + 1)))
        self._dest: slice | IntArray = slice(int(idx[0]), int(idx[-1]) + 1) if contiguous else idx

    def update(self, ctx: TickContext) -> FloatArray:
        """The linear cost ``−w ∇γ_mᵀ`` over ``u`` for this tick (Eq. (9))."""
        # entries outside the chain's columns stay zero from construction
        self._c[self._dest] = self.linear(ctx)
        return self._c

    def linear(self, ctx: TickContext) -> FloatArray:
        """``−w ∇γ_m`` over :attr:`index` (the chain's columns) for this tick (Eq. (9)):
        :meth:`TickContext.manipulability`, all the objectives' chains in one fold.
        """
        gamma, grad = ctx.manipulability(self._key)
        self.gamma = gamma
        return -self.weight * grad
