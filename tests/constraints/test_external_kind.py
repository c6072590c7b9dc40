"""A constraint kind registered from outside the package is part of the spec language, the
checks, the compiler and the reports: one module (here, this test), one ``register`` call.

The kind is a posture task on one joint, ``q̇_j + ν = −k (q_j − q*)``, with slack.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Literal

import numpy as np
import pytest
import yaml
from pydantic import Field

from vkctask.constraints.base import BoundConstraint, Constraint, DualArm, RowBlock, TickContext
from vkctask.constraints.kind import BuildEnv, Issue, Kind, Placement
from vkctask.constraints.registry import register, unregister
from vkctask.controller import Controller
from vkctask.errors import SpecError
from vkctask.schema.constraint import ConstraintBase
from vkctask.spec import parse_spec_text
from vkctask.types import FloatArray

SPEC = Path(__file__).resolve().parents[2] / "specs" / "pr2_fig5.yaml"


class PostureConstraint(ConstraintBase):
    """Drive one joint to a target position (an example kind from outside the package)."""

    type: Literal["posture"] = Field(description="Constraint kind.")
    joint: str = Field(min_length=1, description="Joint name.")
    target: float = Field(description="Target position (rad or m).")


class Posture(Constraint):
    """One equality row ``e_jᵀ u = −k (q_j − q*)`` over the joint's column."""

    kind = "posture"
    unit = "rad"
    sense = "eq"

    def __init__(
        self,
        name: str,
        robot: DualArm,
        joint: str,
        target: float,
        gain: float,
        slack_weight: float | None,
    ) -> None:
        col = robot.model.indices([joint])
        super().__init__(name, 1, robot.nu, col, gain=gain, slack_weight=slack_weight)
        self.col = int(col[0])
        self.target = target

    def fill(self, ctx: TickContext, out: RowBlock) -> None:
        out.A[0, 0] = 1.0
        out.b[0] = -self.gain * (ctx.q[self.col] - self.target)

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        return np.array([ctx.q[self.col]]), np.array([self.target])


class PostureKind(Kind):
    name = "posture"
    spec = PostureConstraint
    unit = "rad"

    def check(self, entry: PostureConstraint, where: Placement) -> Iterable[Issue]:
        if not where.solves("arms"):
            yield ("joint",), "posture of an arm joint belongs in a stage that solves the arms"

    def build(self, entry: PostureConstraint, env: BuildEnv) -> list[Constraint | BoundConstraint]:
        return [
            Posture(
                entry.name or entry.type,
                env.robot,
                entry.joint,
                entry.target,
                entry.gain,
                entry.slack_weight,
            )
        ]


@pytest.fixture
def posture_kind() -> Iterator[PostureKind]:
    kind = register(PostureKind())
    yield kind
    unregister(kind.name)


def _spec_text(stage: int) -> str:
    data = yaml.safe_load(SPEC.read_text())
    data["controller"]["stages"][stage]["constraints"].append(
        {
            "type": "posture",
            "joint": "r_elbow_flex_joint",
            "target": -0.6,
            "gain": 2.0,
            "slack_weight": 10.0,
        }
    )
    data["expect"] = []
    return yaml.safe_dump(data)


def test_a_registered_kind_validates_builds_runs_and_reports(posture_kind: PostureKind) -> None:
    spec = parse_spec_text(_spec_text(1), source=SPEC)
    c = Controller.from_spec(spec)
    state = c.initial_state()
    j = c.model.index("r_elbow_flex_joint")
    q0 = state.q[j]
    for k in range(100):
        cmd = c.step(state, np.zeros(6), k * c.dt)
        assert cmd.ok, cmd.reason
        state = c.integrate(state, cmd)
    assert abs(state.q[j] - (-0.6)) < 0.5 * abs(q0 - (-0.6))  # pulled toward the target
    (report,) = [r for r in c.last_reports() if r.kind == "posture"]
    assert c.last_context is not None
    assert report.stage == "qp2" and report.value == [c.last_context.q[j]]


def test_a_registered_kind_checks_its_place(posture_kind: PostureKind) -> None:
    with pytest.raises(SpecError) as info:
        parse_spec_text(_spec_text(0), source=SPEC)
    assert "belongs in a stage that solves the arms" in str(info.value)


def test_an_unregistered_kind_is_an_unknown_type() -> None:
    with pytest.raises(SpecError) as info:
        parse_spec_text(_spec_text(1), source=SPEC)
    assert "posture" in str(info.value)
