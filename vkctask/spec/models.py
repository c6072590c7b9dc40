"""The spec language: pydantic v2 models of a ``version: 1`` YAML spec.

Every model forbids unknown keys, every field has a description with its unit, and every
default lives here (nowhere else). Kinds are discriminated unions on ``type``. Structural rules
local to one mapping are validated here; rules spanning sections and the URDF cross-checks are
in :mod:`vkctask.spec.checks` and run only once the structure is valid.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

#: Joints the virtual planar base adds above the URDF root (``robot.planar_base``).
PLANAR_BASE_JOINTS = ("base_x", "base_y", "base_theta")
#: The root link the model adds with ``robot.planar_base``.
WORLD_LINK = "world"
#: The order of the six wrench/twist components.
WRENCH_AXES = ("fx", "fy", "fz", "tx", "ty", "tz")


class _Model(BaseModel):
    model_config = ConfigDict(
        extra="forbid", strict=True, allow_inf_nan=False, validate_default=False
    )


def _vector_check(
    n: int, *, nonzero: bool = False, positive: bool = False, nonneg: bool = False
) -> AfterValidator:
    """Validator: exactly ``n`` entries, with an optional sign rule."""

    def check(v: list[float]) -> list[float]:
        if len(v) != n:
            raise PydanticCustomError(
                "vector_length",
                "must have exactly {n} entries (got {got})",
                {"n": n, "got": len(v)},
            )
        if nonzero and all(x == 0 for x in v):
            raise PydanticCustomError("vector_zero", "must not be the zero vector", {})
        if positive and any(x <= 0 for x in v):
            bad = [x for x in v if x <= 0]
            raise PydanticCustomError(
                "vector_positive", "every entry must be > 0 (got {bad})", {"bad": bad}
            )
        if nonneg and any(x < 0 for x in v):
            bad = [x for x in v if x < 0]
            raise PydanticCustomError(
                "vector_nonneg", "every entry must be >= 0 (got {bad})", {"bad": bad}
            )
        return v

    return AfterValidator(check)


def _vector_schema(n: int, *, positive: bool = False, nonneg: bool = False) -> WithJsonSchema:
    """JSON Schema of a vector of ``n`` numbers."""
    item: dict[str, Any] = {"type": "number"}
    if positive:
        item["exclusiveMinimum"] = 0
    elif nonneg:
        item["minimum"] = 0
    return WithJsonSchema({"type": "array", "items": item, "minItems": n, "maxItems": n})


Vec2 = Annotated[list[float], _vector_check(2), _vector_schema(2)]
Vec3 = Annotated[list[float], _vector_check(3), _vector_schema(3)]
Axis3 = Annotated[list[float], _vector_check(3, nonzero=True), _vector_schema(3)]
Vec6 = Annotated[list[float], _vector_check(6), _vector_schema(6)]
Pos6 = Annotated[list[float], _vector_check(6, positive=True), _vector_schema(6, positive=True)]
NonNeg6 = Annotated[list[float], _vector_check(6, nonneg=True), _vector_schema(6, nonneg=True)]
_ZEROS6 = [0.0] * 6


# ----------------------------------------------------------------------------- robot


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
        description="Initial position of joints, joint name → position (rad or m); others 0.",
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


# ----------------------------------------------------------------------------- VKC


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


# ----------------------------------------------------------------------------- targets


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


# ----------------------------------------------------------------------------- objectives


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


# ----------------------------------------------------------------------------- constraints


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


class StageSpec(_Model):
    """One QP: its objective terms and constraints."""

    name: str = Field(min_length=1, description="Stage name, unique.")
    objectives: list[ObjectiveSpec] = Field(default=[], description="Objective terms (summed).")
    constraints: list[ConstraintSpec] = Field(
        default=[], description="Constraints, typed on `type`."
    )


class SolverSpec(_Model):
    """The QP solver."""

    name: Literal["daqp", "osqp", "clarabel"] = Field(default="daqp", description="QP solver.")
    options: dict[str, Any] = Field(default={}, description="Options passed to the solver as is.")
    path: Literal["fast", "reference"] = Field(
        default="fast",
        description=(
            "`fast`: affine parameter map + persistent solver; `reference`: cvxpy Problem.solve."
        ),
    )


class ControllerSpec(_Model):
    """The controller: method, rate, solver and its stages."""

    method: Literal["vkc", "master_slave", "naive"] = Field(
        description=(
            "`vkc`: Algorithm 1 (two stages, Tables I–II); `master_slave`: Eq. (6) (Table III); "
            "`naive`: Eq. (5). The last two have one stage."
        )
    )
    rate_hz: float = Field(default=200.0, gt=0, description="Control rate (Hz).")
    master: str | None = Field(
        default=None,
        description="Master arm name, method master_slave only (default: the first arm).",
    )
    solver: SolverSpec = Field(default_factory=SolverSpec, description="QP solver settings.")
    stages: list[StageSpec] = Field(
        description=(
            "vkc: exactly 2 (stage 1 over (q̇s, χ̇), stage 2 over (q̇1, q̇2)); master_slave and "
            "naive: exactly 1 over (q̇s, q̇1, q̇2)."
        )
    )


# ----------------------------------------------------------------------------- simulation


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


class OutputSpec(_Model):
    """Where the run log goes."""

    log: str | None = Field(
        default=None,
        description="MCAP log path, relative to the current directory (default runs/<name>.mcap).",
    )
    decimation: int = Field(default=1, ge=1, description="Log every n-th control tick.")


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


# ----------------------------------------------------------------------------- spec


class Spec(_Model):
    """A complete vkctask spec (``version: 1``)."""

    version: Literal[1] = Field(description="Spec language version; must be 1.")
    name: str = Field(
        default="spec", min_length=1, description="Run name (default: the spec file's stem)."
    )
    description: str = Field(default="", description="Free text.")
    robot: RobotSpec = Field(description="The robot.")
    vkc: VkcSpec | None = Field(
        default=None, description="The virtual kinematic chain (required by method vkc)."
    )
    controller: ControllerSpec = Field(description="The controller.")
    simulation: SimulationSpec = Field(
        description="The simulated scenario: duration, wrench, obstacles."
    )
    output: OutputSpec = Field(default_factory=OutputSpec, description="Log output.")
    expect: list[ExpectSpec] = Field(
        default=[], description="Regression assertions on run metrics."
    )

    _source: Path | None = PrivateAttr(None)

    @model_validator(mode="before")
    @classmethod
    def _default_name(cls, data: Any, info: ValidationInfo) -> Any:
        ctx = info.context or {}
        if isinstance(data, dict) and "name" not in data and ctx.get("source") is not None:
            data = {**data, "name": Path(ctx["source"]).stem or "spec"}
        return data

    @model_validator(mode="after")
    def _derive_defaults(self) -> Spec:
        # Constraint names: the type, then type_2, type_3, ... by occurrence in the spec.
        explicit = {c.name for s in self.controller.stages for c in s.constraints if c.name}
        counts: dict[str, int] = {}
        for stage in self.controller.stages:
            for c in stage.constraints:
                counts[c.type] = counts.get(c.type, 0) + 1
                if c.name is None:
                    n = counts[c.type]
                    cand = c.type if n == 1 else f"{c.type}_{n}"
                    while cand in explicit:
                        n += 1
                        cand = f"{c.type}_{n}"
                    c.name = cand
                    explicit.add(cand)
        if self.controller.method == "master_slave" and self.controller.master is None:
            self.controller.master = self.robot.arms[0].name
        if self.vkc is not None and self.vkc.parent is None:
            self.vkc.parent = self.robot.torso
        if self.output.log is None:
            self.output.log = f"runs/{self.name}.mcap"
        return self

    @property
    def source(self) -> Path | None:
        """The spec file this was loaded from (``None`` for text without a file)."""
        return self._source

    def resolve(self, path_str: str) -> Path:
        """Resolve a path written in the spec relative to the spec file's folder."""
        p = Path(path_str)
        if p.is_absolute():
            return p
        base = self._source.parent if self._source is not None else Path.cwd()
        return Path(os.path.normpath(base / p))

    @property
    def urdf_path(self) -> Path:
        """The URDF file, resolved relative to the spec file."""
        return self.resolve(self.robot.urdf)

    @property
    def log_path(self) -> Path:
        """The log file (relative paths are relative to the current directory)."""
        return Path(self.output.log or f"runs/{self.name}.mcap")


SumWrench.model_rebuild()
Spec.model_rebuild()
