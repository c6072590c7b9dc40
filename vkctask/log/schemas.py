"""Schemas of the log topics: JSON Schemas (MCAP schema encoding ``jsonschema``, messages
``json``), and ``/tf`` in protobuf.

Every vkctask topic has a schema named ``vkctask.<Name>``; ``/tf`` uses Foxglove's own
``foxglove.FrameTransforms``, so that Foxglove's 3D panel shows the robot's frames: its
messages are protobuf with Foxglove's published descriptors as the schema
(:mod:`vkctask.log.protobuf`); :data:`FRAME_TRANSFORMS`, Foxglove's JSON Schema of the same
message, describes the dict ``/tf`` is written from and read back as (and what logs written
before the change hold). JSON has no NaN or infinity: the writer stores a non-finite float
as ``null``, which is why every float field of the vkctask schemas admits ``null``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

JsonSchema = dict[str, Any]

#: A float that may be ``null`` (a NaN or infinity written by the controller).
_NUMBER: JsonSchema = {"type": ["number", "null"]}
_NUMBERS: JsonSchema = {"type": "array", "items": _NUMBER}
_STRINGS: JsonSchema = {"type": "array", "items": {"type": "string"}}
_NULLABLE_STRING: JsonSchema = {"type": ["string", "null"]}
_VECTOR3: JsonSchema = {"type": "array", "items": _NUMBER, "minItems": 3, "maxItems": 3}


def _object(
    title: str,
    description: str,
    properties: dict[str, JsonSchema],
    optional: dict[str, JsonSchema] | None = None,
) -> JsonSchema:
    """An object schema: every key of ``properties`` required, those of ``optional`` not."""
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": {**properties, **(optional or {})},
        "required": list(properties),
    }


JOINT_STATE: JsonSchema = _object(
    "vkctask.JointState",
    "Robot joint positions [rad or m] and velocities [rad/s or m/s], in RobotModel order.",
    {"name": _STRINGS, "position": _NUMBERS, "velocity": _NUMBERS},
)

VIRTUAL_CHAIN: JsonSchema = _object(
    "vkctask.VirtualChain",
    "Virtual kinematic chain χ and χ̇. 'name' has one entry per velocity coordinate; "
    "'position' holds the scalar joints, then the spherical joint's quaternion x, y, z, w.",
    {"name": _STRINGS, "position": _NUMBERS, "velocity": _NUMBERS},
)

WRENCH: JsonSchema = _object(
    "vkctask.Wrench",
    "Wrench h_v fed to the admittance law (4): force [N] and torque [N·m] in 'frame'.",
    {"frame": {"type": "string"}, "force": _VECTOR3, "torque": _VECTOR3},
)

COMMAND: JsonSchema = _object(
    "vkctask.Command",
    "Joint velocity command of one tick; 'fallback' is true when a stage failed and a safe "
    "command (with 'reason') was sent instead.",
    {
        "name": _STRINGS,
        "velocity": _NUMBERS,
        "fallback": {"type": "boolean"},
        "reason": _NULLABLE_STRING,
    },
)

CONSTRAINT: JsonSchema = _object(
    "vkctask.Constraint",
    "One constraint row group (Sec. IV-D). 'value' and 'bound' are in the task's natural units "
    "(obstacle distance in m, height in m, joint position in rad or m); 'margin' is in the same "
    "units; 'slack' is ν and 'slack_cost' is w‖ν‖² (the objective term); 'violation' ≥ 0 is "
    "how far 'value' is on the wrong side of 'bound'.",
    {
        "name": {"type": "string"},
        "stage": {"type": "string"},
        "kind": {"type": "string"},
        "sense": {"type": "string", "enum": ["eq", "le", "ge"]},
        "value": _NUMBERS,
        "bound": _NUMBERS,
        "margin": _NUMBER,
        "slack": _NUMBERS,
        "slack_cost": _NUMBER,
        "active": {"type": "boolean"},
        "violation": _NUMBER,
    },
)

CONSTRAINTS: JsonSchema = _object(
    "vkctask.Constraints",
    "Every constraint of every stage at one tick.",
    {"constraints": {"type": "array", "items": CONSTRAINT}},
)

_PER_ARM: JsonSchema = {"type": "object", "additionalProperties": _NUMBER}

METRICS: JsonSchema = _object(
    "vkctask.Metrics",
    "Run metrics: manipulability γ_m of each arm (9), dual-arm manipulability (12), "
    "closed-loop error of (2)-(3) (translation [m], rotation angle [rad]), ‖J_i q̇_i‖ of each "
    "arm and ‖J_1 q̇_1 − J_2 q̇_2‖ (Fig. 3); |γ_1 − γ_2|/(γ_1 + γ_2), γ_dm/min(γ_1, γ_2), the "
    "tool origins' velocity difference ‖ṫ_1 − ṫ_2‖ [m/s] and, with a VKC, the larger drift of "
    "a tool frame from where the VKC puts it (translation [m], rotation angle [rad]).",
    {
        "manipulability": _PER_ARM,
        "dual_arm_manipulability": _NUMBER,
        "closed_loop_translation_error": _NUMBER,
        "closed_loop_rotation_error": _NUMBER,
        "twist_norm": _PER_ARM,
        "twist_difference_norm": _NUMBER,
    },
    optional={  # the paper's evidence (docs/results.md); logs of older versions lack them
        "manipulability_gap": _NUMBER,
        "dual_arm_ratio": _NUMBER,
        "tool_velocity_difference_norm": _NUMBER,
        "vkc_drift": {
            "type": "object",
            "properties": {"translation": _NUMBER, "rotation": _NUMBER},
            "required": ["translation", "rotation"],
        },
    },
)

SOLVER_STATS: JsonSchema = _object(
    "vkctask.SolverStats",
    "Solver statistics of one tick (Algorithm 1); times in seconds.",
    {
        "stages": {
            "type": "array",
            "items": _object(
                "vkctask.StageStats",
                "One QP stage of one tick.",
                {
                    "name": {"type": "string"},
                    "status": {"type": "string"},
                    "iterations": {"type": ["integer", "null"]},
                    "solve_time": _NUMBER,
                    "total_time": _NUMBER,
                },
            ),
        },
        "tick_time": _NUMBER,
        "fallback": {"type": "boolean"},
        "reason": _NULLABLE_STRING,
    },
)

_QUATERNION: JsonSchema = {"type": "array", "items": _NUMBER, "minItems": 4, "maxItems": 4}

PHYSICS: JsonSchema = _object(
    "vkctask.Physics",
    "What the mujoco engine measured at one tick. Internal wrench between the hands (from the "
    "weld constraint forces; object frame) [N, N·m] and its norms; the scenario's wrench "
    "applied to the object and the sensed wrench given to the controller (wrist force-torque "
    "sensors, weight compensated, filtered), both at the object frame in its coordinates; "
    "commanded and measured joint velocities (RobotModel order); the object's pose in the "
    "world (position [m], quaternion x, y, z, w).",
    {
        "internal_force": _VECTOR3,
        "internal_torque": _VECTOR3,
        "internal_force_norm": _NUMBER,
        "internal_torque_norm": _NUMBER,
        "applied_force": _VECTOR3,
        "applied_torque": _VECTOR3,
        "sensed_force": _VECTOR3,
        "sensed_torque": _VECTOR3,
        "name": _STRINGS,
        "velocity_commanded": _NUMBERS,
        "velocity_measured": _NUMBERS,
        "object_position": _VECTOR3,
        "object_orientation": _QUATERNION,
    },
)

EVENT: JsonSchema = _object(
    "vkctask.Event",
    "Something that happened during a run (a stage failure, a scenario switch, ...).",
    {"kind": {"type": "string"}, "stage": _NULLABLE_STRING, "message": {"type": "string"}},
)


def _foxglove_number(description: str) -> JsonSchema:
    return {"type": "number", "description": description}


#: Foxglove's ``foxglove.FrameTransforms`` JSON Schema, as generated by foxglove-sdk
#: (``schemas/jsonschema/FrameTransforms.json``). Keep it identical to upstream.
FRAME_TRANSFORMS: JsonSchema = {
    "title": "foxglove.FrameTransforms",
    "description": "An array of FrameTransform messages",
    "$comment": "Generated by https://github.com/foxglove/foxglove-sdk",
    "type": "object",
    "properties": {
        "transforms": {
            "type": "array",
            "items": {
                "title": "foxglove.FrameTransform",
                "description": "A transform between two reference frames in 3D space",
                "type": "object",
                "properties": {
                    "timestamp": {
                        "type": "object",
                        "title": "time",
                        "properties": {
                            "sec": {"type": "integer", "minimum": 0},
                            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
                        },
                        "description": "Timestamp of transform",
                    },
                    "parent_frame_id": {
                        "type": "string",
                        "description": "Name of the parent frame",
                    },
                    "child_frame_id": {
                        "type": "string",
                        "description": "Name of the child frame",
                    },
                    "translation": {
                        "title": "foxglove.Vector3",
                        "description": "Translation component of the transform",
                        "type": "object",
                        "properties": {
                            "x": _foxglove_number("x coordinate length"),
                            "y": _foxglove_number("y coordinate length"),
                            "z": _foxglove_number("z coordinate length"),
                        },
                    },
                    "rotation": {
                        "title": "foxglove.Quaternion",
                        "description": "Rotation component of the transform",
                        "type": "object",
                        "properties": {
                            "x": _foxglove_number("x value"),
                            "y": _foxglove_number("y value"),
                            "z": _foxglove_number("z value"),
                            "w": _foxglove_number("w value"),
                        },
                    },
                },
            },
            "description": "Array of transforms",
        }
    },
}


@dataclass(frozen=True)
class TopicSpec:
    """A topic of the log: its MCAP schema name, its JSON Schema, and its top-level keys.

    ``required`` is the set of top-level keys :meth:`vkctask.log.LogWriter.write` checks on
    every message (a cheap structural check; full JSON Schema validation is left to tests).
    """

    topic: str
    schema_name: str
    schema: JsonSchema
    required: frozenset[str] = field(default_factory=frozenset)
    #: The channel's MCAP message encoding: ``json`` (the schema record is the JSON Schema),
    #: or ``protobuf`` (``/tf``: the schema record is Foxglove's FileDescriptorSet,
    #: :mod:`vkctask.log.protobuf`; :attr:`schema` then describes the dict a message is
    #: written from and read back as).
    message_encoding: str = "json"

    @property
    def schema_encoding(self) -> str:
        """The MCAP schema encoding: ``jsonschema`` or ``protobuf``."""
        return "protobuf" if self.message_encoding == "protobuf" else "jsonschema"

    @property
    def schema_bytes(self) -> bytes:
        """The schema as the bytes stored in the MCAP Schema record."""
        if self.message_encoding == "protobuf":
            from vkctask.log.protobuf import descriptor

            return descriptor()
        return json.dumps(self.schema, ensure_ascii=False, separators=(",", ":")).encode()


def topic_spec(topic: str, schema_name: str, schema: Mapping[str, Any]) -> TopicSpec:
    """A :class:`TopicSpec` whose ``required`` keys are the schema's ``required`` list."""
    schema = dict(schema)
    return TopicSpec(topic, schema_name, schema, frozenset(schema.get("required", ())))


#: The vkctask log topics, by topic name.
TOPICS: dict[str, TopicSpec] = {
    spec.topic: spec
    for spec in (
        topic_spec("/joint_states", "vkctask.JointState", JOINT_STATE),
        topic_spec("/vkc", "vkctask.VirtualChain", VIRTUAL_CHAIN),
        topic_spec("/wrench", "vkctask.Wrench", WRENCH),
        topic_spec("/command", "vkctask.Command", COMMAND),
        topic_spec("/constraints", "vkctask.Constraints", CONSTRAINTS),
        topic_spec("/metrics", "vkctask.Metrics", METRICS),
        topic_spec("/solver", "vkctask.SolverStats", SOLVER_STATS),
        topic_spec("/events", "vkctask.Event", EVENT),
        topic_spec("/physics", "vkctask.Physics", PHYSICS),
        TopicSpec(
            "/tf",
            "foxglove.FrameTransforms",
            FRAME_TRANSFORMS,
            frozenset({"transforms"}),
            message_encoding="protobuf",
        ),
    )
}
