"""What every constraint kind's spec model shares (the kinds themselves are in
:mod:`vkctask.constraints`, one module each).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pydantic import (
    Field,
)
from pydantic_core import PydanticCustomError

from vkctask.schema.base import _Model


class ConstraintBase(_Model):
    """Fields every constraint kind shares: name, gain, slack weight.

    Each kind's model adds ``type: Literal["<kind>"]`` (the registry checks it).
    """

    if TYPE_CHECKING:
        type: str  # declared by each kind's model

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


class InequalityBase(ConstraintBase):
    """Fields every inequality kind shares: the margin m."""

    margin: float = Field(default=0.0, ge=0, description="Margin m of the inequality (m, or rad).")


def no_slack(weight: float | None) -> float | None:
    """Validator: a hard-bounds kind takes no ``slack_weight``."""
    if weight is not None:
        raise PydanticCustomError(
            "hard_bounds",
            "not allowed: this kind is enforced as hard bounds (q̇ = 0 always satisfies "
            "them); remove `slack_weight`",
            {},
        )
    return weight
