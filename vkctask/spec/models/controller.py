"""``controller:``: method, rate, solver and the stages (objectives and constraints)."""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import Field, GetCoreSchemaHandler, field_validator
from pydantic_core import CoreSchema

from vkctask.constraints.registry import kinds
from vkctask.layout import MethodName
from vkctask.schema.base import _Model
from vkctask.schema.constraint import ConstraintBase
from vkctask.spec.models.objectives import ObjectiveSpec


class _RegisteredKinds:
    """Pydantic marker: validate as the union of the registered kinds' spec models,
    discriminated on ``type`` (read from the registry each time the schema is built).
    """

    def members(self) -> list[type[ConstraintBase]]:
        """The registered kinds' spec models (for messages that look up keys)."""
        return [k.spec for k in kinds()]

    def __get_pydantic_core_schema__(
        self, source: Any, handler: GetCoreSchemaHandler
    ) -> CoreSchema:
        specs = tuple(self.members())
        union = Annotated[Union[specs], Field(discriminator="type")]  # type: ignore[valid-type]  # noqa: UP007
        return handler.generate_schema(union)


#: One constraint entry: any registered kind's spec model (see :mod:`vkctask.constraints`).
ConstraintSpec = Annotated[ConstraintBase, _RegisteredKinds()]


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

    method: MethodName = Field(
        description=(
            "`vkc`: Algorithm 1 (two stages, Tables I–II); `master_slave`: Eq. (6) (Table III); "
            "`naive`: Eq. (5) (these two have one stage); `vkc_refine`: Algorithm 1 and a third "
            "stage over (q̇1, q̇2) that cannot worsen stage 2's task values (freeze rows); "
            "`master_slave_strict`: Table III read strictly, stage 1 over (q̇s, q̇1) with (6), "
            "stage 2 over the slave's q̇2 alone with (2)–(3)."
        )
    )
    rate_hz: float = Field(default=200.0, gt=0, description="Control rate (Hz).")
    master: str | None = Field(
        default=None,
        description=(
            "Master arm name, methods master_slave and master_slave_strict only (default: the "
            "first arm)."
        ),
    )
    solver: SolverSpec = Field(default_factory=SolverSpec, description="QP solver settings.")
    on_infeasible: Literal["stop", "relax"] = Field(
        default="stop",
        description=(
            "When a stage has no solution: `stop` commands zero velocity for that tick (the "
            "safe command); `relax` re-solves it with its hard rows as slack of weight 1e6 "
            "and goes on, the tick marked degraded in the log and the summary."
        ),
    )
    stages: list[StageSpec] = Field(
        description=(
            "vkc: exactly 2 (stage 1 over (q̇s, χ̇), stage 2 over (q̇1, q̇2)); master_slave and "
            "naive: exactly 1 over (q̇s, q̇1, q̇2); master_slave_strict: exactly 2 (over (q̇s, "
            "q̇1), then q̇2)."
        )
    )

    @field_validator("stages")
    @classmethod
    def _name_constraints(cls, stages: list[StageSpec]) -> list[StageSpec]:
        """Default constraint names, unique across the stages: the type, then type_2, ...

        Returns new stage models (the validated ones are frozen and left as they are).
        """
        explicit = {c.name for s in stages for c in s.constraints if c.name}
        counts: dict[str, int] = {}
        out: list[StageSpec] = []
        for stage in stages:
            named: list[ConstraintBase] = []
            for c in stage.constraints:
                counts[c.type] = counts.get(c.type, 0) + 1
                if c.name is None:
                    n = counts[c.type]
                    cand = c.type if n == 1 else f"{c.type}_{n}"
                    while cand in explicit:
                        n += 1
                        cand = f"{c.type}_{n}"
                    explicit.add(cand)
                    c = c.model_copy(update={"name": cand})
                named.append(c)
            changed = any(a is not b for a, b in zip(named, stage.constraints, strict=True))
            out.append(stage.model_copy(update={"constraints": named}) if changed else stage)
        return out
