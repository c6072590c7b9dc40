"""The ``expect:`` assertions of a spec, checked against a run's flat metrics."""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

from vkctask.spec.models import Spec


@dataclass
class ExpectResult:
    """One ``expect:`` assertion checked against the run's metrics."""

    metric: str
    ok: bool
    value: float | None
    message: str


def check_expectations(spec: Spec, metrics: dict[str, float]) -> list[ExpectResult]:
    """Evaluate the spec's ``expect:`` entries against a run's metrics."""
    results: list[ExpectResult] = []
    for e in spec.expect:
        value = metrics.get(e.metric)
        if value is None:
            close = difflib.get_close_matches(e.metric, list(metrics), n=1)
            hint = f"; did you mean `{close[0]}`?" if close else ""
            results.append(ExpectResult(e.metric, False, None, f"unknown metric{hint}"))
            continue
        problems = []
        if e.min is not None and not value >= e.min:
            problems.append(f"< min {e.min:g}")
        if e.max is not None and not value <= e.max:
            problems.append(f"> max {e.max:g}")
        if e.approx is not None and not math.isclose(
            value, e.approx, rel_tol=e.rel_tol, abs_tol=e.abs_tol
        ):
            problems.append(f"≠ {e.approx:g} (rel_tol {e.rel_tol:g}, abs_tol {e.abs_tol:g})")
        msg = f"{value:.6g} " + ("ok" if not problems else ", ".join(problems))
        results.append(ExpectResult(e.metric, not problems, value, msg))
    return results
