"""End-effector height: Eq. (11)."""

from __future__ import annotations

from typing import Literal, Protocol

import numpy as np

from vkctask.constraints.base import Constraint, DualArm, FloatArray, TickContext

AXES = {"x": 0, "y": 1, "z": 2}


class Target(Protocol):
    """A constant or time-varying target γ_d(t) (Sec. IV-D.2)."""

    def value(self, t: float) -> float: ...

    def rate(self, t: float) -> float: ...


class Height(Constraint):
    """Eq. (11): a frame's origin coordinate along an axis of a reference frame, ``≤`` or ``≥``
    a target ``γ_d(t)``.

    ``γ_h = e_aᵀ t_{ref,frame}``, ``∂γ_h/∂q = e_aᵀ Jt`` with ``Jt`` the point Jacobian of the
    frame's origin in the reference frame (the paper's print copies the squared-distance
    gradient of (10); docs/math.md). One inequality row, Sec. IV-D with the time feed-forward:

        ``±∂γ/∂q u + ν ≤ −k(±(γ − γ_d) + m) ± γ̇_d``   (``+`` for ``≤``, ``−`` for ``≥``)
    """

    kind = "height"
    sense = "le"

    def __init__(
        self,
        name: str,
        robot: DualArm,
        frame: str,
        reference: str,
        axis: Literal["x", "y", "z"],
        sense: Literal["<=", ">="],
        target: Target,
        gain: float = 1.0,
        margin: float = 0.0,
        slack_weight: float | None = None,
    ) -> None:
        super().__init__(name, 1, robot.nu, gain=gain, margin=margin, slack_weight=slack_weight)
        self.robot = robot
        self.frame = frame
        self.reference = reference
        self.axis = AXES[axis]
        self.sign = 1.0 if sense == "<=" else -1.0
        self.report_sense = "le" if sense == "<=" else "ge"
        self.target = target
        model = robot.model
        self.joints = tuple(
            model.path_joints(reference, frame)
            if model.is_ancestor(reference, frame)
            else model.joint_names
        )
        self.index = robot.model.indices(list(self.joints))
        self.support = self.index
        self.gamma = 0.0

    def update(self, ctx: TickContext) -> None:
        g = ctx.relative_pose(self.frame, self.reference)
        jt = ctx.jacobian(self.frame, "point", self.joints, self.reference)
        self.gamma = float(g[self.axis, 3])
        s = self.sign
        self.A[:] = 0.0
        self.A[0, self.index] = s * jt[self.axis]
        gd, rate = self.target.value(ctx.t), self.target.rate(ctx.t)
        self.b[0] = -self.gain * (s * (self.gamma - gd) + self.margin) + s * rate

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Height (m) against the target (m)."""
        return np.array([self.gamma]), np.array([self.target.value(ctx.t)])
