"""Options of the mujoco engine (``simulation.engine: mujoco``): the held object, the servos,
the physics rate and the force-torque sensing. Used by :mod:`vkctask.sim.engines.mujoco`.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from vkctask.schema.base import _Model, _vector_check, _vector_schema


class MujocoObjectSpec(_Model):
    """The object the hands hold in the mujoco engine: a solid box centred at F_v."""

    mass: float = Field(default=1.0, gt=0, description="Mass (kg).")
    size: Annotated[
        list[float], _vector_check(3, positive=True), _vector_schema(3, positive=True)
    ] = Field(
        default=[0.2, 0.2, 0.2],
        description="Edge lengths along F_v's x, y, z (m); sets the inertia of a solid box.",
    )


class MujocoSpec(_Model):
    """Options of the mujoco engine (`simulation.engine: mujoco`)."""

    physics_rate_hz: float = Field(
        default=1000.0,
        gt=0,
        description="Physics rate (Hz), a whole multiple of controller.rate_hz.",
    )
    gain: float = Field(
        default=100.0,
        gt=0,
        description="Velocity servo gain k of the URDF's joints, τ = k (q̇_cmd − q̇) "
        "(N·m·s/rad, or N·s/m for a prismatic joint).",
    )
    base_gain: float = Field(
        default=5000.0,
        gt=0,
        description="Velocity servo gain of the planar base joints (N·s/m, N·m·s/rad).",
    )
    gains: dict[str, Annotated[float, Field(gt=0)]] = Field(
        default={}, description="Per-joint servo gains by joint name (override gain/base_gain)."
    )
    payload_feedforward: bool = Field(
        default=True,
        description="Add the joint torques with which each hand carries half the object's "
        "known weight (J_iᵀ (−m g / 2), from the measured configuration each tick); without "
        "it (and without integral_time) a held object sinks at τ_load / k.",
    )
    integral_time: float | None = Field(
        default=None,
        gt=0,
        description="Integral time T_i (s) for PI velocity servos, τ = k (q̇_cmd − q̇) + "
        "(k / T_i) ∫ (q̇_cmd − q̇) dt; null: pure velocity servos. In the closed chain of a "
        "two-hand grasp any inconsistency of the arms' commands integrates into internal "
        "force (up to windup_limit).",
    )
    windup_limit: float = Field(
        default=0.05,
        gt=0,
        description="Anti-windup: |∫ (q̇_cmd − q̇) dt| is clamped to this at every control tick "
        "(rad, or m), which bounds what a persistent disagreement can build up.",
    )
    grasp_time_constant: float = Field(
        default=0.02,
        gt=0,
        description="Compliance of the welded grasp: time constant (s) of the critically damped "
        "spring-damper MuJoCo makes of each weld (its solref); smaller is stiffer, at least two "
        "physics steps. A stiffer grasp turns the same geometric disagreement into more "
        "internal force.",
    )
    settle_time: float = Field(
        default=0.5,
        ge=0,
        description="Physics time (s) run before t = 0 under zero commands, so the object "
        "starts at rest in the hands.",
    )
    object: MujocoObjectSpec = Field(
        default_factory=MujocoObjectSpec, description="The held object."
    )
    sensor_cutoff_hz: float = Field(
        default=0.5,
        gt=0,
        description="Cut-off frequency (Hz) of the first-order low-pass filter on the sensed "
        "wrench. The sensors also feel the object's inertia −m a, which the admittance law "
        "feeds back: stable while m / (D τ) stays below about 0.2, τ = 1 / (2π f_c), D the "
        "admittance damping.",
    )
    compensate_weight: bool = Field(
        default=True,
        description="Subtract the object's known weight from the sensed wrench, as a real "
        "force-torque pipeline does (false: the controller feels the weight).",
    )
