"""The root of a spec (``version: 1``): its sections, derived defaults and resolved paths."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    Field,
    PrivateAttr,
    ValidationInfo,
    field_validator,
    model_validator,
)

from vkctask.layout import layout
from vkctask.schema.base import _Model
from vkctask.spec.models.controller import ControllerSpec
from vkctask.spec.models.expect import BaselineSpec, ExpectSpec
from vkctask.spec.models.robot import RobotSpec
from vkctask.spec.models.robot_io import RobotIoSpec
from vkctask.spec.models.simulation import SimulationSpec
from vkctask.spec.models.vkc import VkcSpec
from vkctask.urdf import UrdfTree, load_urdf


def default_log(name: str) -> str:
    """The default log path of a spec named ``name`` (the one place it is written)."""
    return f"runs/{name}.mcap"


class OutputSpec(_Model):
    """Where the run log goes."""

    log: str | None = Field(
        default=None,
        description="MCAP log path, relative to the current directory (default runs/<name>.mcap).",
    )
    decimation: int = Field(default=1, ge=1, description="Log every n-th control tick.")


class PhaseSpec(_Model):
    """A later phase of a run: from ``start`` on, another controller configuration drives the
    same robot (the state carries across; the switch is marked on ``/events``).
    """

    name: str | None = Field(
        default=None,
        min_length=1,
        description="Phase name (default: its method; the first phase is named by its method).",
    )
    start: float = Field(gt=0, description="Start time of the phase (s), after the previous one.")
    controller: ControllerSpec = Field(
        description="The controller from `start` on (same rate as `controller`)."
    )


def _with_master(controller: ControllerSpec, info: ValidationInfo) -> ControllerSpec:
    """``controller`` with method master_slave's default master, the spec's first arm."""
    robot = info.data.get("robot")
    if (
        layout(controller.method).admittance != "master"
        or controller.master is not None
        or robot is None
    ):
        return controller
    return controller.model_copy(update={"master": robot.arms[0].name})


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
    phases: list[PhaseSpec] = Field(
        default=[],
        description=(
            "Later phases of the run, in time order: `controller` drives from t = 0, each phase "
            "from its `start` on (e.g. `vkc` until 10 s, then `master_slave`; paper Fig. 4)."
        ),
    )
    output: OutputSpec = Field(
        default_factory=OutputSpec, validate_default=True, description="Log output."
    )
    robot_io: RobotIoSpec = Field(default_factory=RobotIoSpec, description="vkc serve topics.")
    expect: list[ExpectSpec] = Field(
        default=[],
        description="Claims about the run, checked by vkc run, vkc check and the pytest plugin.",
    )
    baseline: BaselineSpec | None = Field(
        default=None, description="A recorded baseline of the run to compare with."
    )

    _source: Path | None = PrivateAttr(None)
    _urdf: tuple[Path, UrdfTree] | None = PrivateAttr(None)

    @model_validator(mode="before")
    @classmethod
    def _default_name(cls, data: Any, info: ValidationInfo) -> Any:
        ctx = info.context or {}
        if isinstance(data, dict) and "name" not in data and ctx.get("source") is not None:
            data = {**data, "name": Path(ctx["source"]).stem or "spec"}
        return data

    # Values derived from other sections are filled in here, during validation, by validators
    # that return new (frozen) models: fields are validated in declaration order, so
    # ``info.data`` holds the sections above (``name``, ``robot``) when they are valid.
    @field_validator("vkc")
    @classmethod
    def _default_parent(cls, vkc: VkcSpec | None, info: ValidationInfo) -> VkcSpec | None:
        robot = info.data.get("robot")
        if vkc is None or vkc.parent is not None or robot is None:
            return vkc
        return vkc.model_copy(update={"parent": robot.torso})

    @field_validator("controller")
    @classmethod
    def _default_master(cls, controller: ControllerSpec, info: ValidationInfo) -> ControllerSpec:
        return _with_master(controller, info)

    @field_validator("phases")
    @classmethod
    def _default_phases(cls, phases: list[PhaseSpec], info: ValidationInfo) -> list[PhaseSpec]:
        out = []
        for phase in phases:
            controller = _with_master(phase.controller, info)
            name = phase.name if phase.name is not None else controller.method
            if controller is not phase.controller or name != phase.name:
                phase = phase.model_copy(update={"name": name, "controller": controller})
            out.append(phase)
        return out

    @field_validator("output")
    @classmethod
    def _default_log(cls, output: OutputSpec, info: ValidationInfo) -> OutputSpec:
        if output.log is not None:
            return output
        return output.model_copy(update={"log": default_log(info.data.get("name", "spec"))})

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

    def urdf_tree(self) -> UrdfTree:
        """The spec's URDF as a frozen joint tree, parsed once per spec and passed on (the spec
        checks, the model, the log's ``/tf`` tree all use this one). Raises
        :class:`~vkctask.errors.ModelError` when it cannot be read.
        """
        path = self.urdf_path
        if self._urdf is None or self._urdf[0] != path:
            self._urdf = (path, load_urdf(path))
        return self._urdf[1]

    def phase_specs(self) -> list[tuple[str, float, Spec]]:
        """``(name, start [s], spec)`` of each phase in time order; each ``spec`` is this one
        with that phase's controller (and no phases), sharing this spec's parsed URDF.
        """
        out: list[tuple[str, float, Spec]] = [(self.phase0_name, 0.0, self)]
        for phase in self.phases:
            derived = self.model_copy(update={"controller": phase.controller, "phases": []})
            derived._source, derived._urdf = self._source, self._urdf
            out.append((phase.name or phase.controller.method, phase.start, derived))
        return out

    @property
    def phase0_name(self) -> str:
        """The first phase's name: its method, or ``<method>_0`` when a later phase shares it."""
        method = self.controller.method
        later = {p.name for p in self.phases}
        return f"{method}_0" if method in later else method

    @property
    def log_path(self) -> Path:
        """The log file (relative paths are relative to the current directory)."""
        return Path(self.output.log or default_log(self.name))
