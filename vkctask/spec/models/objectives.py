"""Objective kinds of a stage: velocity norm (Tables I–III) and manipulability (Eq. 9)."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import (
    Field,
)

from vkctask.schema.base import _Model


class VelocityNormObjective(_Model):
    """Minimise the weighted squared velocity norm Σ w_j q̇_j² (Tables I–III)."""

    type: Literal["velocity_norm"] = Field(description="Objective kind.")
    weight: float = Field(default=1.0, ge=0, description="Overall weight (dimensionless).")
    joint_weights: dict[str, Annotated[float, Field(ge=0)]] = Field(
        default={},
        description=(
            "Per-joint weights (dimensionless, >= 0; default 1), joint names of the stage's "
            "variables, virtual joints included (a spherical joint weighs its 3 components)."
        ),
    )


class ManipulabilityObjective(_Model):
    """Maximise the manipulability γ_m = √det(J Jᵀ) of a chain through its gradient (Eq. 9)."""

    type: Literal["manipulability"] = Field(description="Objective kind.")
    chain: str = Field(
        min_length=1,
        description=(
            "Whose manipulability: an arm name, `vkc` (the virtual chain J^t_tv) or `extended` "
            "(base + VKC, the Jacobian C of Eq. 7)."
        ),
    )
    weight: float = Field(ge=0, description="Weight w_m of −w_m ∇γ_mᵀ q̇ (dimensionless).")


ObjectiveSpec = Annotated[
    Union[VelocityNormObjective, ManipulabilityObjective],  # noqa: UP007
    Field(discriminator="type"),
]
