"""The names an ``expect:`` entry may use, and their checks against a spec.

A run logs *series* (one number per logged tick, see ``docs/run.md``): ``manipulability.<arm>``,
``constraint.<name>.violation``, ``joint.<name>.position``, ... An expectation names a series
and an *aggregate* (``constraint.height.violation.max``), a *count* (``ticks``,
``fallbacks``), or one of the runner's flat metrics, which are aliases of series aggregates
(``constraint.height.final_violation`` is ``constraint.height.violation.final``).

This module is the grammar (:func:`parse_metric`) and the catalogue of series a spec will log
(:func:`spec_series`), derived from the spec and its URDF without running it; the reader of a
log (:mod:`vkctask.expect.series`) produces the same names from the log itself.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vkctask.errors import SpecIssue
from vkctask.layout import layout
from vkctask.schema.base import did_you_mean
from vkctask.spec.models import PLANAR_BASE_JOINTS, WRENCH_AXES, ExpectSpec, Spec

if TYPE_CHECKING:
    from vkctask.spec.checks import Chains
    from vkctask.spec.source import SourceMap

#: Aggregates over the samples of a series in a window (``p<N>``: the N-th percentile).
AGGREGATES = ("max", "min", "mean", "final", "cv", "median")
_PERCENTILE = re.compile(r"p(\d{1,3})")
#: Counts over the control ticks of a window.
COUNTS = ("ticks", "fallbacks")
#: The runner's per-constraint flat metrics, as (series field, aggregate).
CONSTRAINT_ALIASES = {
    "max_violation": ("violation", "max"),
    "final_violation": ("violation", "final"),
    "max_slack_cost": ("slack_cost", "max"),
    "final_slack_cost": ("slack_cost", "final"),
}
#: Series fields of each constraint report (``/constraints``).
CONSTRAINT_FIELDS = ("violation", "slack_cost", "active")
#: Engines that log ``/physics`` (``simulation.engine``).
PHYSICS_ENGINES = ("mujoco",)
#: Components of a 3-vector series (``internal_force.x``).
_XYZ = ("x", "y", "z")
#: The series of a physics engine's ``/physics`` topic (``docs/physics.md``): the internal
#: wrench between the hands (norms, and components in the object frame), what the wrist
#: sensors told the controller against what the scenario applied, how well the joints tracked
#: their commands, where the object is.
PHYSICS_SERIES = (
    "internal_force",
    *(f"internal_force.{a}" for a in _XYZ),
    "internal_torque",
    *(f"internal_torque.{a}" for a in _XYZ),
    "sensing_error.force",
    "sensing_error.torque",
    "velocity_tracking_error",
    *(f"applied_wrench.{a}" for a in WRENCH_AXES),
    *(f"sensed_wrench.{a}" for a in WRENCH_AXES),
    *(f"object_position.{a}" for a in _XYZ),
)
#: The first word of every ``/physics`` series (routing a name to its topic).
PHYSICS_HEADS = frozenset(n.split(".", 1)[0] for n in PHYSICS_SERIES)


@dataclass(frozen=True)
class MetricName:
    """A parsed metric name: a count, or an aggregate of a series."""

    series: str | None
    aggregate: str
    #: The percentile of a ``p<N>`` aggregate.
    percentile: float | None = None

    @property
    def is_count(self) -> bool:
        """Whether the metric is a count (ticks, fallbacks), not a series aggregate."""
        return self.series is None

    @property
    def canonical(self) -> str:
        """The metric's canonical name."""
        return self.aggregate if self.series is None else f"{self.series}.{self.aggregate}"


def parse_aggregate(word: str) -> tuple[str, float | None] | None:
    """``(aggregate, percentile)`` for a valid aggregate word, else ``None``."""
    if word in AGGREGATES:
        return word, None
    m = _PERCENTILE.fullmatch(word)
    if m and 0 <= int(m.group(1)) <= 100:
        return word, float(m.group(1))
    return None


def parse_metric(name: str) -> MetricName | None:
    """The :class:`MetricName` of ``name``, or ``None`` if it has no valid form.

    ``ticks``/``fallbacks`` are counts; ``constraint.<c>.max_violation`` (and the other
    :data:`CONSTRAINT_ALIASES`) are aliases; anything else is ``<series>.<aggregate>``. Whether
    the series exists is not decided here.
    """
    if name in COUNTS:
        return MetricName(None, name)
    head, dot, last = name.rpartition(".")
    if not dot or not head:
        return None
    if head.startswith("constraint.") and last in CONSTRAINT_ALIASES:
        field, agg = CONSTRAINT_ALIASES[last]
        return MetricName(f"{head}.{field}", agg)
    parsed = parse_aggregate(last)
    if parsed is None:
        return None
    return MetricName(head, parsed[0], parsed[1])


def series_needed(expectations: Sequence[ExpectSpec]) -> list[str]:
    """The series that evaluating ``expectations`` reads (``fallback`` for a count of
    fallbacks; none for a count of ticks or an unknown name).
    """
    out: dict[str, None] = {}
    for e in expectations:
        name = parse_metric(e.metric)
        if name is None:
            continue
        if name.is_count:
            if name.aggregate != "ticks":
                out["fallback"] = None
        elif name.series is not None:
            out[name.series] = None
    return list(out)


def metric_candidates(series: list[str]) -> list[str]:
    """Names to suggest from, for the series ``series``: each with each named aggregate."""
    out = list(COUNTS)
    for s in series:
        out += [f"{s}.{a}" for a in AGGREGATES]
    return out


def unknown_metric_message(name: str, series: list[str]) -> str | None:
    """Why ``name`` is not a metric of a run logging ``series`` (with a did-you-mean), or
    ``None`` if it is one.
    """
    parsed = parse_metric(name)
    known = set(series)
    if parsed is not None and (parsed.series is None or parsed.series in known):
        return None
    if name in known:
        return f"`{name}` is a series; name an aggregate too, e.g. `{name}.max`"
    head, _, last = name.rpartition(".")
    if "." not in name:
        hint = did_you_mean(name, COUNTS) or did_you_mean(name, series)
        if hint:
            return f"unknown metric `{name}`{hint}"
    if parsed is None and head in known:
        aggs = ", ".join([*AGGREGATES, "p<N>"])
        return f"unknown aggregate `{last}` of series `{head}`; one of {aggs}"
    if parsed is not None:
        hint = did_you_mean(parsed.series or "", series)
        if hint:
            return f"unknown series `{parsed.series}`{hint}"
    hint = did_you_mean(name, metric_candidates(series))
    return f"unknown metric `{name}`{hint} (see docs/run.md for the names)"


# ----------------------------------------------------------------------------- catalogue


def vkc_coordinates(spec: Spec) -> list[str]:
    """Names of the VKC's velocity coordinates (a spherical joint gives ``<name>_x/_y/_z``)."""
    if spec.vkc is None:
        return []
    out: list[str] = []
    for j in spec.vkc.joints:
        if j.type == "spherical":
            out += [f"{j.name}_x", f"{j.name}_y", f"{j.name}_z"]
        else:
            out.append(j.name)
    return out


def constraint_reports(spec: Spec, chains: Chains) -> list[str]:
    """Names of the constraint reports a run logs on ``/constraints``.

    Each spec constraint reports under its name; a ``velocity_limits`` constraint whose stage
    owns the whole planar base also reports ``<name>.base_twist`` (the base-frame twist limit,
    ``vkctask.compiler.build``).
    """
    out: list[str] = []
    base = set(PLANAR_BASE_JOINTS)
    for i, stage in enumerate(spec.controller.stages):
        owned = set(chains.stage_variables(spec.controller.method, i, spec.controller.master))
        for c in stage.constraints:
            assert c.name is not None  # named by Spec's defaults
            out.append(c.name)
            has_base = spec.robot.planar_base is not None and base <= set(chains.common)
            if c.type == "velocity_limits" and has_base and base <= owned:
                out.append(f"{c.name}.base_twist")
    return out


def spec_series(spec: Spec, chains: Chains) -> list[str]:
    """Every series a run of ``spec`` logs (the names :mod:`vkctask.expect.series` reads)."""
    arms = [a.name for a in spec.robot.arms]
    out = [f"manipulability.{a}" for a in arms] + [f"twist_norm.{a}" for a in arms]
    out += [
        "dual_arm_manipulability",
        "closed_loop.translation_error",
        "closed_loop.rotation_error",
        "twist_difference_norm",
        "manipulability_gap",
        "dual_arm_ratio",
        "tool_velocity_difference_norm",
    ]
    if spec.vkc is not None and any(
        layout(ps.controller.method).uses_vkc for _, _, ps in spec.phase_specs()
    ):
        out += ["vkc_drift.translation", "vkc_drift.rotation"]
    joints = list(chains.common) + [j for _, js in chains.arms for j in js]
    for j in joints:
        out += [f"joint.{j}.position", f"joint.{j}.velocity"]
    if spec.vkc is not None and layout(spec.controller.method).uses_vkc:
        out.append("chi_dot_norm")
        out += [f"vkc.{v}.velocity" for v in vkc_coordinates(spec)]
    out += [f"wrench.{a}" for a in WRENCH_AXES]
    # every phase's constraints and stages (a later phase logs its own under the same topics)
    phases = [ps for _, _, ps in spec.phase_specs()]
    names = list(dict.fromkeys(n for ps in phases for n in constraint_reports(ps, chains)))
    for name in names:
        out += [f"constraint.{name}.{f}" for f in CONSTRAINT_FIELDS]
    out += ["tick_time", "fallback"]
    stages = list(dict.fromkeys(st.name for ps in phases for st in ps.controller.stages))
    for stage_name in stages:
        out += [f"solver.{stage_name}.solve_time", f"solver.{stage_name}.iterations"]
    if spec.simulation.engine in PHYSICS_ENGINES:
        out += PHYSICS_SERIES
    return out


def logged_times(spec: Spec, duration: float | None = None) -> tuple[float, float, int]:
    """``(dt, logged dt, ticks)`` of a run of ``duration`` s (default: the spec's)."""
    dt = 1.0 / spec.controller.rate_hz
    d = spec.simulation.duration if duration is None else duration
    return dt, dt * spec.output.decimation, round(d / dt)


def window_issue(e: ExpectSpec, spec: Spec) -> str | None:
    """Why ``e``'s window does not fit the spec's simulated time, or ``None``."""
    dt, _, n = logged_times(spec)
    duration = spec.simulation.duration
    dec = spec.output.decimation
    if e.after is not None:
        lo, hi, what = e.after, math.inf, f"`after: {e.after:g}`"
        if e.after >= duration:
            return (
                f"{what} starts at or after the end of the run (simulation.duration {duration:g} s)"
            )
    elif e.during is not None:
        lo, hi = e.during
        what = f"`during: [{lo:g}, {hi:g}]`"
        if hi > duration + 1e-12:
            return f"{what} ends after the run (simulation.duration {duration:g} s)"
    else:
        return None
    # The logged ticks are k·dt for k = 0, dec, 2·dec, ... < n.
    k0 = max(0, math.ceil(lo / dt - 1e-9))
    k0 += (-k0) % dec
    if k0 > n - 1 or k0 * dt > hi + 1e-12:
        return f"{what} holds no logged tick (one every {dt * dec:g} s)"
    return None


def window_issues(spec: Spec, smap: SourceMap) -> list[SpecIssue]:
    """Issues of the ``expect:`` windows that do not fit the spec's simulated time."""
    issues: list[SpecIssue] = []
    for i, e in enumerate(spec.expect):
        msg = window_issue(e, spec)
        if msg is not None:
            key = "after" if e.after is not None else "during"
            issues.append(smap.issue(("expect", i, key), msg))
    return issues


def name_issues(spec: Spec, smap: SourceMap, chains: Chains) -> list[SpecIssue]:
    """Issues of the ``expect:`` metric names the run will not log (with a did-you-mean)."""
    issues: list[SpecIssue] = []
    series = spec_series(spec, chains)
    for i, e in enumerate(spec.expect):
        msg = unknown_metric_message(e.metric, series)
        if msg is not None and spec.simulation.engine not in PHYSICS_ENGINES:
            msg = _physics_hint(e.metric, spec.simulation.engine) or msg
        if msg is not None:
            issues.append(smap.issue(("expect", i, "metric"), msg))
    return issues


def _physics_hint(metric: str, engine: str) -> str | None:
    """Why a ``/physics`` metric is unknown to a spec whose engine logs no physics."""
    parsed = parse_metric(metric)
    name = metric if parsed is None or parsed.series is None else parsed.series
    if name not in PHYSICS_SERIES:
        return None
    engines = " or ".join(PHYSICS_ENGINES)
    return (
        f"`{name}` is logged only by a physics engine (simulation.engine: {engines}); "
        f"this spec runs the {engine} engine"
    )
