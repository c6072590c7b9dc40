"""``vkc:``: the virtual kinematic chain χ (Sec. II-B) and its virtual joints."""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import (
    Field,
    field_validator,
)
from pydantic_core import PydanticCustomError

from vkctask.schema.base import Axis3, Vec3, _Model


class PrismaticJointSpec(_Model):
    """A virtual prismatic joint translating along ``axis`` (in the frame before it)."""

    type: Literal["prismatic"] = Field(description="Joint kind.")
    name: str = Field(min_length=1, description="Virtual joint name (unique among all joints).")
    axis: Axis3 = Field(description="Translation axis, 3 numbers, not zero (normalised).")


class RevoluteJointSpec(_Model):
    """A virtual revolute joint rotating about ``axis`` through ``point``."""

    type: Literal["revolute"] = Field(description="Joint kind.")
    name: str = Field(min_length=1, description="Virtual joint name (unique among all joints).")
    axis: Axis3 = Field(description="Rotation axis, 3 numbers, not zero (normalised).")
    point: Vec3 | None = Field(
        default=None,
        description=(
            "A point on the axis in the VKC parent frame (m); default: the initial virtual "
            "end-effector origin."
        ),
    )


class SphericalJointSpec(_Model):
    """A virtual ball joint (3 rotational DOF, integrated on SO(3), no gimbal lock)."""

    type: Literal["spherical"] = Field(description="Joint kind.")
    name: str = Field(min_length=1, description="Virtual joint name (unique among all joints).")


VirtualJointSpec = Annotated[
    Union[PrismaticJointSpec, RevoluteJointSpec, SphericalJointSpec],  # noqa: UP007
    Field(discriminator="type"),
]


class PoseSpec(_Model):
    """A pose in a parent frame: translation then roll-pitch-yaw (URDF convention)."""

    xyz: Vec3 = Field(description="Translation (m).")
    rpy: Vec3 = Field(
        default=[0.0, 0.0, 0.0], description="Roll, pitch, yaw (rad), URDF convention."
    )


class VkcSpec(_Model):
    """The virtual kinematic chain χ from the parent link F_t to the virtual end-effector F_v."""

    parent: str | None = Field(
        default=None, description="Link the VKC starts from (default: robot.torso)."
    )
    joints: list[VirtualJointSpec] = Field(
        min_length=1, description="Virtual joints, parent first (at most one spherical)."
    )
    anchor: Literal["midpoint"] | PoseSpec = Field(
        default="midpoint",
        description=(
            "Initial pose of F_v: `midpoint` (Sec. II-B: midway between the tool frames, "
            "half the relative rotation) or a pose {xyz, rpy} in the parent frame."
        ),
    )
    velocity_limit: float | None = Field(
        default=None,
        gt=0,
        description="Limit of each virtual coordinate's velocity (m/s or rad/s).",
    )

    @field_validator("joints")
    @classmethod
    def _one_spherical(cls, joints: list[Any]) -> list[Any]:
        n = sum(isinstance(j, SphericalJointSpec) for j in joints)
        if n > 1:
            raise PydanticCustomError(
                "spherical_count", "at most one spherical joint (got {n})", {"n": n}
            )
        return joints

    @property
    def nv(self) -> int:
        """Number of virtual velocity coordinates (a spherical joint counts 3)."""
        return sum(3 if isinstance(j, SphericalJointSpec) else 1 for j in self.joints)
