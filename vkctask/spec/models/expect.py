"""``expect:`` and ``baseline:``: claims about a run, and a recorded baseline to compare with.

Names and windows are checked against the spec at load time by :mod:`vkctask.spec.series`;
the claims are evaluated on the run's log by :mod:`vkctask.expect`.
"""

from __future__ import annotations

from pydantic import (
    Field,
    model_validator,
)
from pydantic_core import PydanticCustomError

from vkctask.schema.base import Vec2, _Model


class ExpectSpec(_Model):
    """A claim about a run: an aggregate of a logged series, over the run or a time window.

    ``metric`` is ``<series>.<aggregate>`` (``constraint.height.violation.max``), a count
    (``ticks``, ``fallbacks``) or one of the runner's flat metrics
    (``constraint.height.final_violation``); ``docs/run.md`` lists them.
    """

    metric: str = Field(
        min_length=1,
        description=(
            "`<series>.<aggregate>` (aggregates max, min, mean, final, cv, median, p<N>), "
            "`ticks`, `fallbacks`, or a flat run metric (docs/run.md)."
        ),
    )
    during: Vec2 | None = Field(
        default=None,
        description="Evaluate on the logged ticks with t0 <= t <= t1 only (s); default: the run.",
    )
    after: float | None = Field(
        default=None, ge=0, description="Evaluate on the logged ticks with t >= after only (s)."
    )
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
        if self.during is not None and self.after is not None:
            raise PydanticCustomError(
                "expect_window", "give one window, `during: [t0, t1]` or `after: t`, not both", {}
            )
        if self.during is not None and not 0 <= self.during[0] < self.during[1]:
            raise PydanticCustomError(
                "expect_during",
                "`during: [t0, t1]` needs 0 <= t0 < t1 (got [{a}, {b}])",
                {"a": self.during[0], "b": self.during[1]},
            )
        return self


class MetricTolerance(_Model):
    """The tolerance of the baseline metrics whose names match a pattern."""

    rel_tol: float | None = Field(
        default=None, ge=0, description="Relative tolerance (default: the baseline's)."
    )
    abs_tol: float | None = Field(
        default=None, ge=0, description="Absolute tolerance (default: the baseline's)."
    )


class BaselineSpec(_Model):
    """A recorded baseline of the run's metrics (and optionally joint trajectories).

    Compared by ``vkc check LOG SPEC`` and the pytest plugin; written only by
    ``pytest --vkc-update-baselines``, which prints what changed.
    """

    file: str = Field(min_length=1, description="Baseline JSON file, relative to the spec file.")
    duration: float | None = Field(
        default=None,
        gt=0,
        description=(
            "Compare the first `duration` s of the run (ticks with t < duration), so a longer "
            "run compares too (s; default: simulation.duration)."
        ),
    )
    rel_tol: float = Field(default=1e-5, ge=0, description="Default relative tolerance.")
    abs_tol: float = Field(default=1e-9, ge=0, description="Default absolute tolerance.")
    tolerances: dict[str, MetricTolerance] = Field(
        default={},
        description=(
            "Per-metric tolerances: metric name or glob pattern (`constraint.*.slack_cost.*`) "
            "→ {rel_tol, abs_tol}; the first matching pattern wins."
        ),
    )
    exclude: list[str] = Field(
        default=[],
        description=(
            "Metric names or glob patterns left out (tick_time and solver.* never recorded)."
        ),
    )
    trajectories: bool = Field(
        default=False, description="Also record and compare the joint positions over time."
    )
    trajectory_step: float = Field(
        default=0.1, gt=0, description="Time between recorded trajectory samples (s)."
    )
    trajectory_tol: float = Field(
        default=1e-6, ge=0, description="Tolerance of the joint positions (rad or m)."
    )
