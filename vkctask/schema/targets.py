"""Time-varying task targets γ_d(t) as the spec writes them (a number is a constant target).

These are the spec's models only; what a run evaluates is built from them once, at build
time (:mod:`vkctask.constraints.targets`).
"""

from __future__ import annotations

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


class SineTarget(_Model):
    """γ_d(t) = offset + amplitude · sin(2π · frequency · t + phase)."""

    type: Literal["sine"] = Field(description="Target kind.")
    offset: float = Field(default=0.0, description="Mean value (unit of the task).")
    amplitude: float = Field(description="Amplitude (unit of the task).")
    frequency: float = Field(ge=0, description="Frequency (Hz).")
    phase: float = Field(default=0.0, description="Phase (rad).")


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
