"""``robot:``: the URDF, the planar base, the torso, the two arms, locked and initial joints."""

from __future__ import annotations

from typing import Annotated

from pydantic import (
    Field,
    field_validator,
)
from pydantic_core import PydanticCustomError

from vkctask.schema.base import _Model


class PlanarBaseSpec(_Model):
    """A virtual planar base ``base_x``, ``base_y``, ``base_theta`` added above the URDF root."""

    linear_velocity: float = Field(
        default=1.0,
        gt=0,
        description="Limit of each base-frame translational velocity component (m/s).",
    )
    angular_velocity: float = Field(
        default=2.0, gt=0, description="Limit of the base's yaw rate (rad/s)."
    )


class ArmSpec(_Model):
    """One arm: the joints on the URDF path torso → ``tip``."""

    name: str = Field(
        min_length=1, description="Arm name, used by `controller.master` and objectives."
    )
    tip: str = Field(min_length=1, description="Tool frame (URDF link) at the end of the arm.")


class RobotSpec(_Model):
    """The robot: URDF, common chain, torso, two arms, locked joints, initial configuration."""

    urdf: str = Field(min_length=1, description="Path of the URDF file, relative to the spec file.")
    planar_base: PlanarBaseSpec | None = Field(
        default=None,
        description=(
            "Add a virtual planar base (joints base_x, base_y in m, base_theta in rad) above the "
            "URDF root link, under a new root link `world`. `{}` takes the default limits."
        ),
    )
    common_joints: list[str] | None = Field(
        default=None,
        description=(
            "Optional explicit list of the URDF joints of the common serial chain; must equal "
            "the movable, unlocked joints on the path root → torso (a consistency check)."
        ),
    )
    torso: str = Field(min_length=1, description="The branching link F_t (URDF link name).")
    arms: list[ArmSpec] = Field(description="Exactly two arms; the first is arm 1 in the paper.")
    locked: dict[str, float] = Field(
        default={}, description="Joints held fixed, joint name → position (rad or m)."
    )
    initial: dict[str, float] = Field(
        default={},
        description=(
            "Initial position of joints, joint name → position (rad or m); others 0. A joint on "
            "neither the torso's nor an arm's path (a head, a gripper) is held at this position: "
            "not controlled, not in q, never commanded."
        ),
    )
    velocity_limits: dict[str, Annotated[float, Field(gt=0)]] = Field(
        default={},
        description="Velocity-limit overrides, joint name → limit (rad/s or m/s, > 0).",
    )

    @field_validator("arms")
    @classmethod
    def _two_arms(cls, arms: list[ArmSpec]) -> list[ArmSpec]:
        if len(arms) != 2:
            raise PydanticCustomError(
                "arm_count", "must list exactly 2 arms (got {n})", {"n": len(arms)}
            )
        if arms[0].name == arms[1].name:
            raise PydanticCustomError(
                "arm_names", "arm names must differ (both are `{name}`)", {"name": arms[0].name}
            )
        return arms
