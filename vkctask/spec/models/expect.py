"""``expect:``: regression assertions on run metrics."""

from __future__ import annotations

from pydantic import (
    Field,
    model_validator,
)
from pydantic_core import PydanticCustomError

from vkctask.schema.base import _Model


class ExpectSpec(_Model):
    """A regression assertion on a run metric (metric names are checked at run time)."""

    metric: str = Field(min_length=1, description="Metric name, as reported by the runner.")
    min: float | None = Field(default=None, description="Lower bound (unit of the metric).")
    max: float | None = Field(default=None, description="Upper bound (unit of the metric).")
    approx: float | None = Field(default=None, description="Expected value (unit of the metric).")
    rel_tol: float = Field(default=1e-6, ge=0, description="Relative tolerance of `approx`.")
    abs_tol: float = Field(default=0.0, ge=0, description="Absolute tolerance of `approx`.")

    @model_validator(mode="after")
    def _some_bound(self) -> ExpectSpec:
        if self.min is None and self.max is None and self.approx is None:
            raise PydanticCustomError(
                "expect_bound", "needs at least one of `min`, `max`, `approx`", {}
            )
        if self.min is not None and self.max is not None and self.min > self.max:
            raise PydanticCustomError(
                "expect_order", "min ({lo}) must be <= max ({hi})", {"lo": self.min, "hi": self.max}
            )
        return self
