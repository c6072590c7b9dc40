"""``simulation:``: duration, the wrench scenario h_v(t) and the obstacles."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import (
    Field,
    ValidationInfo,
    field_validator,
)
from pydantic_core import PydanticCustomError

from vkctask.schema.base import _ZEROS6, NonNeg6, Vec2, Vec3, Vec6, _Model
from vkctask.spec.models.mujoco import MujocoSpec

#: The order of the six wrench/twist components.
WRENCH_AXES = ("fx", "fy", "fz", "tx", "ty", "tz")


class ZeroWrench(_Model):
    """No wrench."""

    type: Literal["zero"] = Field(description="Wrench kind.")


class ConstantWrench(_Model):
    """A constant wrench."""

    type: Literal["constant"] = Field(description="Wrench kind.")
    value: Vec6 = Field(description="Wrench (fx, fy, fz in N; tx, ty, tz in N·m).")


class SineWrench(_Model):
    """offset + amplitude · sin(2π · frequency · t + phase), per component."""

    type: Literal["sine"] = Field(description="Wrench kind.")
    amplitude: Vec6 = Field(description="Amplitude per component (N, N·m).")
    frequency: NonNeg6 = Field(description="Frequency per component (Hz, >= 0).")
    phase: Vec6 = Field(default=list(_ZEROS6), description="Phase per component (rad).")
    offset: Vec6 = Field(default=list(_ZEROS6), description="Offset per component (N, N·m).")


class StepWrench(_Model):
    """``before`` until ``time``, then ``value``."""

    type: Literal["step"] = Field(description="Wrench kind.")
    value: Vec6 = Field(description="Wrench after the step (N, N·m).")
    time: float = Field(ge=0, description="Step time (s).")
    before: Vec6 = Field(default=list(_ZEROS6), description="Wrench before the step (N, N·m).")


class RampWrench(_Model):
    """``start`` until ``t_start``, linear to ``end`` at ``t_end``, then ``end``."""

    type: Literal["ramp"] = Field(description="Wrench kind.")
    start: Vec6 = Field(description="Wrench before t_start (N, N·m).")
    end: Vec6 = Field(description="Wrench after t_end (N, N·m).")
    t_start: float = Field(ge=0, description="Time the ramp starts (s).")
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


class CsvWrench(_Model):
    """A wrench read from a CSV file, linearly interpolated in time."""

    type: Literal["csv"] = Field(description="Wrench kind.")
    path: str = Field(
        min_length=1,
        description=(
            "CSV file relative to the spec file; columns t (s), fx, fy, fz (N), tx, ty, tz (N·m); "
            "header row optional."
        ),
    )


class NoiseWrench(_Model):
    """Zero-mean Gaussian noise per component, reproducible from ``seed``."""

    type: Literal["noise"] = Field(description="Wrench kind.")
    std: NonNeg6 = Field(description="Standard deviation per component (N, N·m), >= 0.")
    seed: int = Field(default=0, description="Random seed.")


class SumWrench(_Model):
    """The sum of several wrenches."""

    type: Literal["sum"] = Field(description="Wrench kind.")
    parts: list[WrenchSpec] = Field(min_length=1, description="Wrenches added together.")


WrenchSpec = Annotated[
    Union[  # noqa: UP007
        ZeroWrench,
        ConstantWrench,
        SineWrench,
        StepWrench,
        RampWrench,
        CsvWrench,
        NoiseWrench,
        SumWrench,
    ],
    Field(discriminator="type"),
]


class PointObstacle(_Model):
    """A point obstacle."""

    type: Literal["point"] = Field(description="Obstacle kind.")
    name: str = Field(min_length=1, description="Obstacle name, unique.")
    position: Vec3 = Field(description="Position in the world frame (m).")


class CylinderObstacle(_Model):
    """A vertical, infinitely tall cylinder (distance measured in the horizontal plane)."""

    type: Literal["cylinder"] = Field(description="Obstacle kind.")
    name: str = Field(min_length=1, description="Obstacle name, unique.")
    center: Vec2 = Field(description="Axis position (x, y) in the world frame (m).")
    radius: float = Field(gt=0, description="Radius (m).")


ObstacleSpec = Annotated[
    Union[PointObstacle, CylinderObstacle],  # noqa: UP007
    Field(discriminator="type"),
]


class SimulationSpec(_Model):
    """The simulated scenario."""

    duration: float = Field(gt=0, description="Simulated time (s).")
    wrench: WrenchSpec = Field(
        default_factory=lambda: ZeroWrench(type="zero"),
        description="Wrench h_v at F_v (fx, fy, fz in N; tx, ty, tz in N·m), typed on `type`.",
    )
    obstacles: list[ObstacleSpec] = Field(default=[], description="Obstacles, typed on `type`.")
    engine: Literal["kinematic", "mujoco"] = Field(
        default="kinematic",
        description="What executes the commands: `kinematic` integrates them exactly; "
        "`mujoco` simulates physics (extra vkctask[mujoco]) with a welded grasp.",
    )
    mujoco: MujocoSpec = Field(
        default_factory=MujocoSpec, description="Options of the mujoco engine."
    )
