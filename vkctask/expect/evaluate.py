"""Evaluate ``expect:`` entries on the series of a run log.

Each :class:`~vkctask.spec.models.ExpectSpec` becomes an :class:`Outcome`: the measured value,
the bound it was held to, its window, and when the worst sample happened. A NaN fails every
bound.

A shortened run (``vkc run --duration``, ``pytest --vkc-duration``) covers only part of the
spec's simulated time. An entry whose window starts after the shortened run, or whose
aggregate is ``final`` while its window ends after it, is not evaluated (status
``"skipped"``); an entry whose window only overlaps the run is evaluated on the overlap and
marked ``partial``. Both say so in their message; neither is reported as a plain pass.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from vkctask.expect.series import LogSeries, Series
from vkctask.metrics import coefficient_of_variation, percentile
from vkctask.spec.models import ExpectSpec
from vkctask.spec.series import (
    MetricName,
    parse_metric,
    series_needed,
    unknown_metric_message,
)

Status = Literal["pass", "fail", "skipped"]


@dataclass(frozen=True)
class Window:
    """Closed time interval ``[start, end]`` [s]; ``end`` may be infinite."""

    start: float = 0.0
    end: float = math.inf

    @classmethod
    def of(cls, e: ExpectSpec) -> Window:
        """The window of an ``expect:`` entry (``during``, ``after`` or the whole run)."""
        if e.during is not None:
            return cls(float(e.during[0]), float(e.during[1]))
        if e.after is not None:
            return cls(float(e.after))
        return cls()

    @property
    def whole_run(self) -> bool:
        """Whether the window is the whole run."""
        return self.start == 0.0 and self.end == math.inf

    def mask(self, t: np.ndarray) -> np.ndarray:
        """Which log times ``t`` fall in the window."""
        eps = 1e-9  # log times are integer nanoseconds
        return (t >= self.start - eps) & (t <= self.end + eps)

    def describe(self) -> str:
        """The window in words, for messages."""
        if self.whole_run:
            return "over the run"
        if self.end == math.inf:
            return f"after {self.start:g} s"
        return f"during [{self.start:g}, {self.end:g}] s"


@dataclass(frozen=True)
class Outcome:
    """One expectation evaluated on a log."""

    metric: str
    window: Window
    status: Status
    value: float | None
    bound: str
    #: Time of the worst sample in the window (the one furthest towards or past the bound).
    worst_time: float | None
    #: Value of that sample.
    worst_value: float | None
    message: str
    #: Evaluated on the part of the window a shortened run covers.
    partial: bool = False

    @property
    def ok(self) -> bool:
        """Not failed (a skipped entry is reported, and is not a failure)."""
        return self.status != "fail"

    def line(self) -> str:
        """One human-readable line: status, metric, window, value, bound, worst sample."""
        mark = {"pass": "PASS", "fail": "FAIL", "skipped": "SKIP"}[self.status]
        return f"{mark} {self.metric} {self.window.describe()}: {self.message}"


def _bound_text(e: ExpectSpec) -> str:
    parts = []
    if e.min is not None:
        parts.append(f"≥ {e.min:g}")
    if e.max is not None:
        parts.append(f"≤ {e.max:g}")
    if e.approx is not None:
        parts.append(f"≈ {e.approx:g} (rel_tol {e.rel_tol:g}, abs_tol {e.abs_tol:g})")
    return " and ".join(parts)


def _violations(e: ExpectSpec, value: float) -> list[str]:
    out = []
    if e.min is not None and not value >= e.min:
        out.append(f"< min {e.min:g}")
    if e.max is not None and not value <= e.max:
        out.append(f"> max {e.max:g}")
    if e.approx is not None and not math.isclose(
        value, e.approx, rel_tol=e.rel_tol, abs_tol=e.abs_tol
    ):
        out.append(f"≠ {e.approx:g} (rel_tol {e.rel_tol:g}, abs_tol {e.abs_tol:g})")
    return out


def aggregate(name: MetricName, values: np.ndarray) -> float:
    """The aggregate ``name.aggregate`` of ``values`` (non-empty). NaN propagates, except in
    ``cv``: the spread of the finite values (:func:`vkctask.metrics.coefficient_of_variation`).
    """
    a = name.aggregate
    if a == "max":
        return float(np.max(values))
    if a == "min":
        return float(np.min(values))
    if a == "mean":
        return float(np.mean(values))
    if a == "final":
        return float(values[-1])
    if a == "cv":
        return coefficient_of_variation(values)
    # np.percentile's numbers, bit for bit, without its import of numpy.ma (~10 ms)
    if a == "median":
        return percentile(values, 50.0)
    assert name.percentile is not None, a
    return percentile(values, name.percentile)


def _worst(name: MetricName, e: ExpectSpec, value: float, v: np.ndarray) -> int:
    """Index of the sample that is worst for the claim: the first NaN; the sample the
    aggregate picks (max, min, final); else the extreme on the side of the bound.
    """
    nan = np.flatnonzero(np.isnan(v))
    if nan.size:
        return int(nan[0])
    a = name.aggregate
    if a == "final":
        return v.size - 1
    if a == "max":
        return int(np.argmax(v))
    if a == "min":
        return int(np.argmin(v))
    if a == "cv":
        return int(np.argmax(np.abs(v - v.mean())))
    if e.max is not None and value > e.max:
        return int(np.argmax(v))
    if e.min is not None and value < e.min:
        return int(np.argmin(v))
    if e.approx is not None:
        return int(np.argmax(np.abs(v - e.approx)))
    return int(np.argmax(v)) if e.max is not None else int(np.argmin(v))


def _skipped(e: ExpectSpec, w: Window, bound: str, why: str) -> Outcome:
    return Outcome(e.metric, w, "skipped", None, bound, None, None, f"not evaluated: {why}")


def evaluate_one(e: ExpectSpec, log: LogSeries, full_duration: float | None = None) -> Outcome:
    """Evaluate one expectation on ``log``, a run of a spec simulating ``full_duration`` s
    (default: the log's own duration, i.e. a run that was not shortened).
    """
    w = Window.of(e)
    bound = _bound_text(e)
    info = log.info
    end = info.ticks * info.dt  # the run covers [0, end)
    full = end if full_duration is None else max(full_duration, end)
    if w.start >= end - 1e-9:
        return _skipped(e, w, bound, f"the window starts after this {end:g} s run")
    partial = min(w.end, full) > end + 1e-9
    name = parse_metric(e.metric)
    if partial and name is not None and name.aggregate == "final":
        return _skipped(e, w, bound, f"the window ends after this {end:g} s run")
    if name is not None and name.is_count:
        out = _count(e, name, w, bound, log)
    else:
        series = log.get(name.series) if name is not None and name.series is not None else None
        if name is None or series is None:
            msg = unknown_metric_message(e.metric, log.names()) or f"no series for `{e.metric}`"
            return Outcome(e.metric, w, "fail", None, bound, None, None, msg)
        out = _evaluate_series(e, name, w, bound, series)
    if partial:
        note = f" [partial: only t < {end:g} s, the run was shortened from {full:g} s]"
        out = replace(out, partial=True, message=out.message + note)
    return out


def _evaluate_series(e: ExpectSpec, name: MetricName, w: Window, bound: str, s: Series) -> Outcome:
    m = w.mask(s.t)
    t, v = s.t[m], s.values[m]
    if v.size == 0:
        return Outcome(
            e.metric, w, "fail", None, bound, None, None, f"no logged sample of {name.series}"
        )
    value = aggregate(name, v)
    k = _worst(name, e, value, v)
    problems = _violations(e, value)
    status: Status = "fail" if problems else "pass"
    verdict = ", ".join(problems) if problems else f"(bound {bound})"
    if name.aggregate == "final":
        msg = f"{value:.6g} at t = {t[k]:.3f} s {verdict}"
    else:
        msg = f"{value:.6g} {verdict}; worst sample {v[k]:.6g} at t = {t[k]:.3f} s"
    return Outcome(e.metric, w, status, value, bound, float(t[k]), float(v[k]), msg)


def _count(e: ExpectSpec, name: MetricName, w: Window, bound: str, log: LogSeries) -> Outcome:
    info = log.info
    k = np.arange(info.ticks) * info.dt
    if name.aggregate == "ticks":
        value, at = float(np.count_nonzero(w.mask(k))), None
    else:
        falls = log.fallback_times()
        falls = falls[w.mask(falls)]
        value = float(falls.size)
        at = float(falls[0]) if falls.size else None
    problems = _violations(e, value)
    status: Status = "fail" if problems else "pass"
    verdict = ", ".join(problems) if problems else f"(bound {bound})"
    first = f"; first at t = {at:.3f} s" if at is not None else ""
    msg = f"{value:g} {verdict}{first}"
    return Outcome(e.metric, w, status, value, bound, at, None, msg)


def evaluate(
    expectations: Sequence[ExpectSpec], log: LogSeries, full_duration: float | None = None
) -> list[Outcome]:
    """Evaluate every expectation on ``log`` (see :func:`evaluate_one`), in order.

    The series the entries read are decoded first, in one streaming pass over the log
    (:meth:`LogSeries.load`): memory is those series, not the log.
    """
    log.load(series_needed(expectations))
    return [evaluate_one(e, log, full_duration) for e in expectations]
