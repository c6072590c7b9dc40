"""End-effector height: Eq. (11)."""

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
    TickContext,
)
from vkctask.constraints.kind import BuildEnv, Kind
from vkctask.constraints.targets import Constant, Target, target_of
from vkctask.schema.constraint import InequalityBase
from vkctask.schema.targets import TargetSpec
from vkctask.types import FloatArray

AXES = {"x": 0, "y": 1, "z": 2}


class HeightConstraint(InequalityBase):
    """Bound the height of a frame's origin along an axis of a reference frame (Eq. 11)."""

    type: Literal["height"] = Field(description="Constraint kind.")
    frame: str = Field(min_length=1, description="Link whose origin is constrained.")
    reference: str | None = Field(
        default=None,
        description=(
            "Link whose axes measure the height (default: the root, i.e. `world` with a planar "
            "base, else the URDF root link)."
        ),
    )
    axis: Literal["x", "y", "z"] = Field(default="z", description="Axis of the reference frame.")
    sense: Literal["<=", ">="] = Field(
        default="<=", description="Keep the height below or above target."
    )
    target: TargetSpec = Field(
        description="Target height γ_dh (m): a number or a typed time-varying target."
    )


class Height(NativeRows):
    """Eq. (11): a frame's origin coordinate along an axis of a reference frame, ``≤`` or ``≥``
    a target ``γ_d(t)``.

    ``γ_h = e_aᵀ t_{ref,frame}``, ``∂γ_h/∂q = e_aᵀ Jt`` with ``Jt`` the point Jacobian of the
    frame's origin in the reference frame (the paper's print copies the squared-distance
    gradient of (10); docs/math.md). One inequality row, Sec. IV-D with the time feed-forward:

        ``±∂γ/∂q u + ν ≤ −k(±(γ − γ_d) + m) ± γ̇_d``   (``+`` for ``≤``, ``−`` for ``≥``)

    ``target`` is a run-time target (:func:`vkctask.constraints.targets.target_of`, built
    once from the spec's model), so a tick does arithmetic only.
    """

    kernel = rows_native.HeightKernel
    kind = "height"
    unit = "m"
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
        model = robot.model
        joints = tuple(
            model.path_joints(reference, frame)
            if model.is_ancestor(reference, frame)
            else model.joint_names
        )
        index = model.indices(list(joints))
        super().__init__(
            name, 1, robot.nu, index, gain=gain, margin=margin, slack_weight=slack_weight
        )
        self.robot = robot
        self.joints = joints
        self.index = index
        self.frame = frame
        self.reference = reference
        self.axis = AXES[axis]
        self.sign = 1.0 if sense == "<=" else -1.0
        self.report_sense = "le" if sense == "<=" else "ge"
        self.target = target

    def height(self, ctx: TickContext) -> float:
        """``γ_h = e_aᵀ t_{ref,frame}`` at this tick (m)."""
        return float(ctx.relative_pose(self.frame, self.reference)[self.axis, 3])

    def fill_numpy(self, ctx: TickContext, out: RowBlock) -> None:
        """One row ``±e_aᵀ Jt`` and its right side with the target's feed-forward (numpy: the
        reference and the fallback of the native fill).

        With ``J`` the spatial Jacobian in the reference frame and ``t = t_{ref,frame}``,
        ``Jt = J_v − S(t) J_ω`` and ``e_aᵀ S(t) = −(t × e_a)ᵀ``, so the row is the 6-vector
        ``±(e_a, t × e_a)`` times ``J``: one product, no point Jacobian.
        """
        g = ctx.relative_pose(self.frame, self.reference)
        jac = ctx.jacobian(self.frame, "spatial", self.joints, self.reference)  # (6, n)
        t = g[:3, 3].tolist()
        a, s = self.axis, self.sign
        b, c = (a + 1) % 3, (a + 2) % 3  # t × e_a has t_c at b and −t_b at c
        w = [0.0] * 6
        w[a] = s
        w[3 + b] = s * t[c]
        w[3 + c] = -s * t[b]
        out.A[0] = np.dot(w, jac)
        gd, rate = self.target.value(ctx.t), self.target.rate(ctx.t)
        out.b[0] = -self.gain * (s * (t[a] - gd) + self.margin) + s * rate

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Height (m) against the target (m)."""
        return np.array([self.height(ctx)]), np.array([self.target.value(ctx.t)])

    def value_pose(self) -> PoseRead:
        """:meth:`task_value`'s value: the frame's origin along the axis of the reference."""
        return PoseRead(self.frame, self.reference, (self.axis, slice(3, 4)))

    def task_bound(self, t: float) -> FloatArray:
        """:meth:`task_value`'s bound: the target at ``t``."""
        return np.array([self.target.value(t)])

    def task_bound_static(self) -> FloatArray | None:
        """The bound of a constant target (the same number :meth:`task_bound` gives)."""
        return np.array([self.target.value(0.0)]) if isinstance(self.target, Constant) else None


class HeightKind(Kind):
    """``type: height``: Eq. (11) on any link, in the stage that moves it."""

    name = "height"
    spec = HeightConstraint
    unit = Height.unit

    def links(self, entry: HeightConstraint) -> Iterable[tuple[str, str]]:
        """The constrained frame and the reference frame."""
        yield "frame", entry.frame
        if entry.reference is not None:
            yield "reference", entry.reference

    def moving_links(self, entry: HeightConstraint) -> Iterable[tuple[str, str]]:
        """The constrained frame moves through the stage's variables."""
        yield "frame", entry.frame

    def build(self, entry: HeightConstraint, env: BuildEnv) -> list[Constraint | BoundConstraint]:
        """One inequality row."""
        return [
            Height(
                entry.name or entry.type,
                env.robot,
                entry.frame,
                entry.reference or env.robot.model.root,
                entry.axis,
                entry.sense,
                target_of(entry.target),
                entry.gain,
                entry.margin,
                entry.slack_weight,
            )
        ]
