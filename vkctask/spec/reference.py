"""The key-by-key reference of the spec language, generated from the models (``docs/spec.md``)."""

from __future__ import annotations

import json
import types
import typing
from typing import Any

import annotated_types
from pydantic import BaseModel, WithJsonSchema
from pydantic_core import PydanticUndefined

from vkctask.constraints.registry import kinds
from vkctask.spec import models as m

#: Sections of the reference: (heading, models in order).
SECTIONS: list[tuple[str, list[type[BaseModel]]]] = [
    ("Top level", [m.Spec]),
    ("robot", [m.RobotSpec, m.PlanarBaseSpec, m.ArmSpec]),
    (
        "vkc",
        [m.VkcSpec, m.PrismaticJointSpec, m.RevoluteJointSpec, m.SphericalJointSpec, m.PoseSpec],
    ),
    ("controller", [m.ControllerSpec, m.SolverSpec, m.StageSpec]),
    ("Objectives (`type`)", [m.VelocityNormObjective, m.ManipulabilityObjective]),
    ("Constraints (`type`)", [k.spec for k in kinds()]),
    (
        "Targets (a number, or `type`)",
        [m.ConstantTarget, m.SineTarget, m.RampTarget, m.PiecewiseLinearTarget],
    ),
    ("simulation", [m.SimulationSpec, m.MujocoSpec, m.MujocoObjectSpec]),
    (
        "Wrenches (`type`)",
        [
            m.ZeroWrench,
            m.ConstantWrench,
            m.SineWrench,
            m.StepWrench,
            m.RampWrench,
            m.CsvWrench,
            m.NoiseWrench,
            m.SumWrench,
        ],
    ),
    ("Obstacles (`type`)", [m.PointObstacle, m.CylinderObstacle]),
    (
        "output, expect and baseline",
        [m.OutputSpec, m.ExpectSpec, m.BaselineSpec, m.MetricTolerance],
    ),
    ("robot_io (`vkc serve`)", [m.RobotIoSpec, m.InputTopic, m.WrenchInput, m.CommandGroup]),
]

_UNIONS = {
    "ConstraintSpec": "constraint",
    "ObjectiveSpec": "objective",
    "WrenchSpec": "wrench",
    "ObstacleSpec": "obstacle",
    "VirtualJointSpec": "virtual joint",
}


def _type(ann: Any) -> str:
    meta: list[Any] = []
    while typing.get_origin(ann) is typing.Annotated:
        args = typing.get_args(ann)
        ann, meta = args[0], [*meta, *args[1:]]
    for item in meta:
        members = getattr(item, "members", None)
        if callable(members):  # the union of the registered kinds
            ann = typing.Union[tuple(members())]  # noqa: UP007
            break
    for item in meta:
        if isinstance(item, WithJsonSchema) and item.json_schema:
            n = item.json_schema.get("minItems")
            if n is not None:
                return f"[{n} numbers]"
    origin = typing.get_origin(ann)
    if origin is typing.Literal:
        return " \\| ".join(f"`{json.dumps(a)}`" for a in typing.get_args(ann))
    if origin is typing.Union or origin is types.UnionType:
        args = typing.get_args(ann)
        tagged = [a for a in args if isinstance(a, type) and issubclass(a, BaseModel)]
        if len(tagged) > 2 and all("type" in a.model_fields for a in tagged):
            tags = [typing.get_args(a.model_fields["type"].annotation)[0] for a in tagged]
            return "mapping with `type` one of " + ", ".join(f"`{t}`" for t in tags)
        return " \\| ".join(_type(a) for a in args)
    if origin is list:
        return f"list of {_type(typing.get_args(ann)[0])}"
    if origin is dict:
        return f"map name → {_type(typing.get_args(ann)[1])}"
    if ann is type(None):
        return "null"
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return f"[{ann.__name__}](#{ann.__name__.lower()})"
    return {float: "number", int: "integer", str: "string", bool: "boolean", Any: "any"}.get(
        ann, str(ann)
    )


def _bounds(field: Any) -> str:
    out = []
    for item in field.metadata:
        for attr, op in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤")):
            if isinstance(item, getattr(annotated_types, attr.capitalize())):
                out.append(f"{op} {getattr(item, attr)}")
        if isinstance(item, annotated_types.MinLen) and item.min_length > 1:
            out.append(f"≥ {item.min_length} entries")
    return ", ".join(out)


def _default(field: Any) -> str:
    if field.default_factory is not None:
        value = field.default_factory()
    elif field.default is PydanticUndefined:
        return "**required**"
    else:
        value = field.default
    if isinstance(value, BaseModel):
        value = value.model_dump(mode="json")
    return f"`{json.dumps(value, ensure_ascii=False)}`"


def _table(model: type[BaseModel]) -> str:
    if not model.__pydantic_fields_complete__:  # a forward reference (SumWrench's parts):
        model.model_rebuild()  # resolved when the model is built, deferred (schema/base.py)
    doc = " ".join((model.__doc__ or "").split("\n\n")[0].split())
    rows = [f"### {model.__name__}", "", doc, "", "| key | type | default | rule | meaning |"]
    rows.append("| --- | --- | --- | --- | --- |")
    for name, field in model.model_fields.items():
        key = field.alias or name
        desc = (field.description or "").replace("|", "\\|")
        rows.append(
            f"| `{key}` | {_type(field.annotation)} | {_default(field)} | {_bounds(field)} "
            f"| {desc} |"
        )
    return "\n".join(rows) + "\n"


def reference_markdown() -> str:
    """Markdown tables of every model's keys: type, default, rule and meaning with units."""
    parts = []
    for heading, group in SECTIONS:
        parts.append(f"## {heading}\n")
        parts.extend(_table(model) for model in group)
    return "\n".join(parts)


BEGIN = "<!-- BEGIN GENERATED REFERENCE (vkctask.spec.reference; do not edit by hand) -->"
END = "<!-- END GENERATED REFERENCE -->"


def render_doc(existing: str) -> str:
    """``existing`` (docs/spec.md) with the block between the markers regenerated."""
    head, _, rest = existing.partition(BEGIN)
    _, _, tail = rest.partition(END)
    return f"{head}{BEGIN}\n\n{reference_markdown()}\n{END}{tail}"
