"""Task targets γ_d(t) at run time (Sec. IV-D.2), built once from the spec's target models.

The spec's targets (:mod:`vkctask.schema.targets`) are pydantic models: what a user writes.
:func:`target_of` turns one into a plain frozen object with float fields when a constraint is
built, so a tick evaluates a few floating-point operations and never reads a pydantic model.
Each kind gives ``value(t) = γ_d(t)`` and ``rate(t) = ∂γ_d/∂t``, the time feed-forward of
the row (Sec. IV-D); the rates are checked against central finite differences in the tests.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from vkctask.schema.targets import (
    ConstantTarget,
    PiecewiseLinearTarget,
    RampTarget,
    SineTarget,
    TargetSpec,
)


class Target(Protocol):
    """A constant or time-varying target γ_d(t) (Sec. IV-D.2)."""

    def value(self, t: float) -> float:
        """γ_d(t)."""
        ...

    def rate(self, t: float) -> float:
        """∂γ_d/∂t at t."""
        ...


@dataclass(frozen=True, slots=True)
class Constant:
    """γ_d(t) = level."""

    level: float

    def value(self, t: float) -> float:
        """γ_d(t)."""
        return self.level

    def rate(self, t: float) -> float:
        """∂γ_d/∂t = 0."""
        return 0.0


@dataclass(frozen=True, slots=True)
class Sine:
    """γ_d(t) = offset + amplitude · sin(ω t + phase), ω = 2π · frequency."""

    offset: float
    amplitude: float
    omega: float  # rad/s
    phase: float

    def value(self, t: float) -> float:
        """γ_d(t)."""
        return self.offset + self.amplitude * math.sin(self.omega * t + self.phase)

    def rate(self, t: float) -> float:
        """∂γ_d/∂t = amplitude · ω · cos(ω t + phase)."""
        return self.amplitude * self.omega * math.cos(self.omega * t + self.phase)


@dataclass(frozen=True, slots=True)
class Ramp:
    """``start`` until ``t_start``, linear to ``end`` at ``t_end``, then ``end``."""

    start: float
    end: float
    t_start: float
    t_end: float
    slope: float  # (end − start) / (t_end − t_start)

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
        """∂γ_d/∂t: the slope on ``[t_start, t_end)``, else 0."""
        return self.slope if self.t_start <= t < self.t_end else 0.0


@dataclass(frozen=True, slots=True)
class PiecewiseLinear:
    """Linear interpolation through ``(times[i], values[i])``, constant outside them."""

    times: tuple[float, ...]  # strictly increasing
    values: tuple[float, ...]
    slopes: tuple[float, ...]  # one per segment

    def _segment(self, t: float) -> int | None:
        """The segment ``i`` with ``times[i] <= t < times[i + 1]`` (``None`` outside)."""
        i = bisect_right(self.times, t) - 1
        return i if 0 <= i < len(self.slopes) else None

    def value(self, t: float) -> float:
        """γ_d(t)."""
        ts, vs = self.times, self.values
        if t <= ts[0]:
            return vs[0]
        if t >= ts[-1]:
            return vs[-1]
        i = self._segment(t)
        assert i is not None
        return vs[i] + (vs[i + 1] - vs[i]) * (t - ts[i]) / (ts[i + 1] - ts[i])

    def rate(self, t: float) -> float:
        """∂γ_d/∂t: the slope of the segment holding ``t``, 0 outside the points."""
        i = self._segment(t)
        return 0.0 if i is None else self.slopes[i]


def _constant(s: ConstantTarget) -> Target:
    return Constant(float(s.level))


def _sine(s: SineTarget) -> Target:
    return Sine(float(s.offset), float(s.amplitude), 2 * math.pi * s.frequency, float(s.phase))


def _ramp(s: RampTarget) -> Target:
    slope = (s.end - s.start) / (s.t_end - s.t_start)
    return Ramp(float(s.start), float(s.end), float(s.t_start), float(s.t_end), slope)


def _piecewise(s: PiecewiseLinearTarget) -> Target:
    ts = tuple(float(p[0]) for p in s.points)
    vs = tuple(float(p[1]) for p in s.points)
    slopes = tuple((vs[i + 1] - vs[i]) / (ts[i + 1] - ts[i]) for i in range(len(ts) - 1))
    return PiecewiseLinear(ts, vs, slopes)


_BUILDERS: dict[str, Callable[[Any], Target]] = {
    "constant": _constant,
    "sine": _sine,
    "ramp": _ramp,
    "piecewise_linear": _piecewise,
}


def target_of(spec: TargetSpec) -> Target:
    """The run-time target of a spec's target model (built once, at build time)."""
    return _BUILDERS[spec.type](spec)
