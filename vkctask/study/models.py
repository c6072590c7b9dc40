"""The study file: a base spec, axes of ``--set`` overrides, repeats over seeds, metrics.

A study is plain data (validated like a spec, with the same located errors); nothing here
runs anything. :mod:`vkctask.study.plan` expands a :class:`Study` into runs.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, model_validator
from pydantic_core import PydanticCustomError

#: Metrics tabulated when a study names none (flat metric names of ``docs/run.md``).
DEFAULT_METRICS = (
    "dual_arm_manipulability.cv",
    "dual_arm_manipulability.mean",
    "closed_loop.translation_error.max",
    "closed_loop.rotation_error.max",
    "fallbacks",
)

#: Columns every summary row has; an axis may not take one of these names.
RESERVED_COLUMNS = (
    "run",
    "repeat",
    "seed",
    "status",
    "error",
    "wall_time",
    "spec_hash",
    "log",
)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class Bundle(_Model):
    """One value of a bundle axis: a label, the overrides it applies, optionally its own spec."""

    label: str = Field(min_length=1, description="The value's name in run names and tables.")
    spec: str | None = Field(
        default=None,
        description="A spec file replacing the study's base spec for these runs "
        "(relative to the study file).",
    )
    set: dict[str, Any] = Field(
        default_factory=dict, description="Overrides `PATH: VALUE` in the `--set` path syntax."
    )


class KeyAxis(_Model):
    """One spec key and the values it takes, in the ``--set`` path syntax."""

    path: str = Field(
        min_length=1, description="Key path, e.g. `controller.stages[0].constraints[1].gain`."
    )
    values: list[Any] = Field(min_length=1, description="The values the key takes.")
    name: str | None = Field(
        default=None,
        min_length=1,
        description="Column name in tables and run names (default: the last key of `path`).",
    )
    labels: list[str] | None = Field(
        default=None,
        description="A short label per value for run names and tables (default: the value).",
    )

    @property
    def column(self) -> str:
        """The axis's column name."""
        if self.name:
            return self.name
        last = self.path.rsplit(".", 1)[-1]
        return last.split("[", 1)[0] or self.path


class BundleAxis(_Model):
    """An axis whose values each set several keys (a posture, a method with its stages)."""

    name: str = Field(min_length=1, description="Column name in tables and run names.")
    values: list[Bundle] = Field(min_length=1, description="The labelled values.")

    @property
    def column(self) -> str:
        """The axis's column name."""
        return self.name


def axis_kind(value: Any) -> str:
    """What a study axis value is, for messages."""
    if isinstance(value, dict):
        if "zip" in value:
            return "zip"
        if "path" in value:
            return "key"
    return "bundle"


SimpleAxis = Annotated[
    Annotated[KeyAxis, Tag("key")] | Annotated[BundleAxis, Tag("bundle")],
    Discriminator(axis_kind),
]


class ZipAxes(_Model):
    """Axes that advance together: one dimension of the grid (all of the same length)."""

    zip: list[SimpleAxis] = Field(min_length=2, description="The zipped axes.")

    @model_validator(mode="after")
    def _same_length(self) -> ZipAxes:
        lengths = [len(a.values) for a in self.zip]
        if len(set(lengths)) > 1:
            raise PydanticCustomError(
                "zip_length",
                "zipped axes must have the same number of values (got {lengths})",
                {"lengths": ", ".join(map(str, lengths))},
            )
        return self


AxisEntry = Annotated[
    Annotated[KeyAxis, Tag("key")]
    | Annotated[BundleAxis, Tag("bundle")]
    | Annotated[ZipAxes, Tag("zip")],
    Discriminator(axis_kind),
]


class Combination(_Model):
    """One explicit run: overrides (and optionally a spec), outside the grid."""

    spec: str | None = Field(
        default=None, description="A spec file for this run (relative to the study file)."
    )
    set: dict[str, Any] = Field(
        default_factory=dict, description="Overrides `PATH: VALUE` in the `--set` path syntax."
    )


class SeedSpec(_Model):
    """Where each run's derived seed goes, and what it derives from."""

    paths: list[str] = Field(
        min_length=1,
        description="Spec keys that receive the run's seed, e.g. `simulation.wrench.seed`.",
    )
    vary_with: list[str] | None = Field(
        default=None,
        description="Axis columns the seed derives from, besides the repeat (default: all; "
        "`[]` gives every condition the same seeds, for paired comparisons).",
    )
    salt: int = Field(default=0, description="Change it to draw another set of seeds.")


class Study(_Model):
    """A study: runs of one spec (or several) over axes of overrides."""

    version: Literal[1] = Field(default=1, description="Study file version; must be 1.")
    name: str | None = Field(
        default=None, min_length=1, description="Study name (default: the file's stem)."
    )
    description: str = Field(default="", description="Free text.")
    spec: str | None = Field(
        default=None, description="The base spec file (relative to the study file)."
    )
    set: dict[str, Any] = Field(
        default_factory=dict, description="Overrides applied to every run, before the axes'."
    )
    axes: list[AxisEntry] = Field(
        default_factory=list,
        description="The grid: every combination of the axes' values (the last varies fastest).",
    )
    combinations: list[Combination] = Field(
        default_factory=list, description="Explicit runs, after the grid's."
    )
    repeats: int = Field(default=1, ge=1, description="Runs per combination, each its own seed.")
    seed: SeedSpec | None = Field(default=None, description="Seeds of the repeats.")
    metrics: list[str] = Field(
        default_factory=lambda: list(DEFAULT_METRICS),
        min_length=1,
        description="Flat run metrics tabulated in the summary (all are kept per run).",
    )
