"""Time-varying task targets γ_d(t) (a number is a constant target)."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

from pydantic import (
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
)
from pydantic_core import PydanticCustomError

from vkctask.schema.base import Vec2, _Model


class ConstantTarget(_Model):
    """γ_d(t) = value."""

    model_config = ConfigDict(serialize_by_alias=True, validate_by_name=False)

    type: Literal["constant"] = Field(description="Target kind.")
    level: float = Field(alias="value", description="Target value (unit of the task, e.g. m).")

    def value(self, t: float) -> float:
        """γ_d(t)."""
        return self.level

    def rate(self, t: float) -> float:
        """∂γ_d/∂t at t (1/s times the task unit)."""
        return 0.0


class SineTarget(_Model):
    """γ_d(t) = offset + amplitude · sin(2π · frequency · t + phase)."""

    type: Literal["sine"] = Field(description="Target kind.")
    offset: float = Field(default=0.0, description="Mean value (unit of the task).")
    amplitude: float = Field(description="Amplitude (unit of the task).")
    frequency: float = Field(ge=0, description="Frequency (Hz).")
    phase: float = Field(default=0.0, description="Phase (rad).")

    def value(self, t: float) -> float:
        """γ_d(t)."""
        return self.offset + self.amplitude * math.sin(
            2 * math.pi * self.frequency * t + self.phase
        )

    def rate(self, t: float) -> float:
        """∂γ_d/∂t at t (1/s times the task unit)."""
        w = 2 * math.pi * self.frequency
        return self.amplitude * w * math.cos(w * t + self.phase)


class RampTarget(_Model):
    """``start`` until ``t_start``, linear to ``end`` at ``t_end``, then ``end``."""

    type: Literal["ramp"] = Field(description="Target kind.")
    start: float = Field(description="Value before t_start (unit of the task).")
    end: float = Field(description="Value after t_end (unit of the task).")
    t_start: float = Field(description="Time the ramp starts (s).")
    t_end: float = Field(description="Time the ramp ends (s), > t_start.")

    @field_validator("t_end")
    @classmethod
    def _after_start(cls, t_end: float, info: ValidationInfo) -> float:
        t_start = info.data.get("t_start")
        if t_start is not None and t_end <= t_start:
            raise PydanticCustomError(
                "ramp_order", "must be > t_start = {t0} (got {t1})", {"t0": t_start, "t1": t_end}
            )
        return t_end

    def value(self, t: float) -> float:
        """γ_d(t)."""
        if t <= self.t_start:
            return self.start
        if t >= self.t_end:
            return self.end
        return self.start + (self.end - self.start) * (t - self.t_start) / (
            self.t_end - self.t_start
        )

    def rate(self, t: float) -> float:
        """∂γ_d/∂t at t (1/s times the task unit)."""
        if self.t_start <= t < self.t_end:
            return (self.end - self.start) / (self.t_end - self.t_start)
        return 0.0


class PiecewiseLinearTarget(_Model):
    """Linear interpolation through ``points`` [t, value], held constant outside them."""

    type: Literal["piecewise_linear"] = Field(description="Target kind.")
    points: list[Vec2] = Field(
        min_length=2,
        description="At least two [t (s), value] pairs with t strictly increasing.",
    )

    @field_validator("points")
    @classmethod
    def _increasing(cls, points: list[list[float]]) -> list[list[float]]:
        for i in range(1, len(points)):
            if points[i][0] <= points[i - 1][0]:
                raise PydanticCustomError(
                    "points_order",
                    "times must increase strictly (point {i} has t = {t} after {prev})",
                    {"i": i, "t": points[i][0], "prev": points[i - 1][0]},
                )
        return points

    def _segment(self, t: float) -> int | None:
        for i in range(len(self.points) - 1):
            if self.points[i][0] <= t < self.points[i + 1][0]:
                return i
        return None

    def value(self, t: float) -> float:
        """γ_d(t)."""
        pts = self.points
        if t <= pts[0][0]:
            return pts[0][1]
        if t >= pts[-1][0]:
            return pts[-1][1]
        i = self._segment(t)
        assert i is not None
        (t0, v0), (t1, v1) = pts[i], pts[i + 1]
        return v0 + (v1 - v0) * (t - t0) / (t1 - t0)

    def rate(self, t: float) -> float:
        """∂γ_d/∂t at t (1/s times the task unit)."""
        i = self._segment(t)
        if i is None:
            return 0.0
        (t0, v0), (t1, v1) = self.points[i], self.points[i + 1]
        return (v1 - v0) / (t1 - t0)


def _number_to_constant(v: Any) -> Any:
    if isinstance(v, int | float) and not isinstance(v, bool):
        return {"type": "constant", "value": float(v)}
    return v


_TargetUnion = Annotated[
    Union[ConstantTarget, SineTarget, RampTarget, PiecewiseLinearTarget],  # noqa: UP007
    Field(discriminator="type"),
]
TargetSpec = Annotated[
    _TargetUnion,
    BeforeValidator(_number_to_constant, json_schema_input_type=Union[float, _TargetUnion]),  # noqa: UP007
]
