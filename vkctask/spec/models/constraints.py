"""Constraint kinds of a stage, discriminated on ``type``; shared fields in a base."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import (
    Field,
    field_validator,
)
from pydantic_core import PydanticCustomError

from vkctask.spec.models.base import Pos6, _Model
from vkctask.spec.models.targets import TargetSpec


class _ConstraintBase(_Model):
    name: str | None = Field(
        default=None,
        description=(
            "Constraint name, unique across stages (default: the type, then type_2, type_3, ... "
            "for repeats within the spec)."
        ),
    )
    gain: float = Field(default=1.0, gt=0, description="Convergence rate k (1/s).")
    slack_weight: float | None = Field(
        default=None,
        ge=0,
        description="Slack weight w of the cost w ν² (absent: a hard constraint).",
    )


class _InequalityBase(_ConstraintBase):
    margin: float = Field(default=0.0, ge=0, description="Margin m of the inequality (m, or rad).")


class AdmittanceConstraint(_ConstraintBase):
    """Follow the admittance law (4) V = D⁻¹ h_v: Eq. (7) (vkc), (6) (master_slave), (5) (naive).

    A velocity-level task: ``gain`` is not used (kept for uniformity).
    """

    type: Literal["admittance"] = Field(description="Constraint kind.")
    damping: Pos6 = Field(
        description="Diagonal of D: 3 translational (N·s/m) then 3 rotational (N·m·s/rad), > 0."
    )


class CoordinationConstraint(_ConstraintBase):
    """Both arms follow the virtual end-effector: J_i q̇_i = J^t_tv χ̇ (Eq. 8), vkc stage 2 only."""

    type: Literal["coordination"] = Field(description="Constraint kind.")
    gain: float = Field(
        default=0.0,
        ge=0,
        description="Gain k on the tool-frame/VKC pose error (1/s); 0 is the paper's form.",
    )


class ClosedLoopConstraint(_ConstraintBase):
    """Hold the relative pose of tool frame 2 seen from tool frame 1 at its start value (2)–(3)."""

    type: Literal["closed_loop"] = Field(description="Constraint kind.")


class HeightConstraint(_InequalityBase):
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


class ObstacleConstraint(_InequalityBase):
    """Keep a frame at least ``distance`` from obstacles: ‖t_wb − t_wo‖² ≥ d² (Eq. 10)."""

    type: Literal["obstacle"] = Field(description="Constraint kind.")
    frame: str | None = Field(
        default=None, description="Link kept away from the obstacles (default: the URDF root link)."
    )
    obstacles: list[str] | None = Field(
        default=None, description="Names from simulation.obstacles (default: all of them)."
    )
    distance: float = Field(gt=0, description="Minimum distance d (m).")


def _no_slack(weight: float | None) -> float | None:
    if weight is not None:
        raise PydanticCustomError(
            "hard_bounds",
            "not allowed: this kind is enforced as hard bounds (q̇ = 0 always satisfies "
            "them); remove `slack_weight`",
            {},
        )
    return weight


class JointLimitsConstraint(_InequalityBase):
    """Joint position limits of the stage's variables (γ = q), URDF limits. Hard bounds,
    clamped so that q̇ = 0 is always feasible: ``slack_weight`` is not allowed."""

    type: Literal["joint_limits"] = Field(description="Constraint kind.")

    _hard = field_validator("slack_weight")(_no_slack)


class VelocityLimitsConstraint(_ConstraintBase):
    """Joint velocity bounds (URDF or robot.velocity_limits, planar base and VKC limits).

    Plain hard bounds: ``gain`` is not used and ``slack_weight`` is not allowed.
    """

    type: Literal["velocity_limits"] = Field(description="Constraint kind.")

    _hard = field_validator("slack_weight")(_no_slack)
    scale: float = Field(
        default=1.0, gt=0, le=1, description="Fraction of each limit used, in (0, 1]."
    )


ConstraintSpec = Annotated[
    Union[  # noqa: UP007
        AdmittanceConstraint,
        CoordinationConstraint,
        ClosedLoopConstraint,
        HeightConstraint,
        ObstacleConstraint,
        JointLimitsConstraint,
        VelocityLimitsConstraint,
    ],
    Field(discriminator="type"),
]
