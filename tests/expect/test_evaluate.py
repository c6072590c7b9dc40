"""``expect:`` entries evaluated on a log: windows, aggregates, worst sample, counts, skips."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from vkctask.expect import LogSeries, evaluate
from vkctask.expect.evaluate import Window
from vkctask.metrics import coefficient_of_variation
from vkctask.spec.models import ExpectSpec

MakeLog = Callable[..., LogSeries]
#: Violation of the height constraint at t = 0, 0.1, ..., 0.9: it decays, then holds.
DECAY = np.array([0.5, 0.4, 0.3, 0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0])


def expect(**kw: Any) -> ExpectSpec:
    return ExpectSpec.model_validate(kw)


def one(log: LogSeries, **kw: Any) -> Any:
    (out,) = evaluate([expect(**kw)], log)
    return out


def test_a_window_decides_what_is_held_to_the_bound(make_log: MakeLog) -> None:
    log = make_log(violation=DECAY)
    whole = one(log, metric="constraint.height.violation.max", max=1e-3)
    after = one(log, metric="constraint.height.violation.max", after=0.5, max=1e-3)
    assert whole.status == "fail" and whole.value == 0.5 and whole.worst_time == 0.0
    assert "0.5 > max 0.001" in whole.message and "at t = 0.000 s" in whole.message
    assert after.status == "pass" and after.value == 0.0
    assert after.window == Window(0.5) and after.line().startswith(
        "PASS constraint.height.violation.max after 0.5 s: 0"
    )


def test_during_is_closed_at_both_ends(make_log: MakeLog) -> None:
    log = make_log(violation=DECAY)
    mean = one(log, metric="constraint.height.violation.mean", during=[0.2, 0.4], min=0)
    assert mean.value == pytest.approx((0.3 + 0.2 + 0.1) / 3, rel=1e-12)
    first = one(log, metric="constraint.height.violation.max", during=[0.2, 0.4], max=1)
    assert first.value == 0.3 and first.worst_time == pytest.approx(0.2)
    last = one(log, metric="constraint.height.violation.final", during=[0.2, 0.4], max=1)
    assert last.value == pytest.approx(0.1) and last.worst_time == pytest.approx(0.4)


@pytest.mark.parametrize(
    ("aggregate", "reference"),
    [
        ("max", np.max),
        ("min", np.min),
        ("mean", np.mean),
        ("final", lambda v: v[-1]),
        ("median", np.median),
        ("p90", lambda v: np.percentile(v, 90)),
        ("p0", np.min),
        ("p100", np.max),
        ("cv", coefficient_of_variation),
    ],
)
def test_aggregates_match_numpy_on_the_window(
    make_log: MakeLog, aggregate: str, reference: Callable[[np.ndarray], float]
) -> None:
    gamma = np.array([1.0, 3.0, 2.0, 5.0, 4.0, 0.5, 2.5, 1.5, 3.5, 4.5])
    log = make_log(violation=DECAY, gamma=gamma)
    got = one(log, metric=f"dual_arm_manipulability.{aggregate}", after=0.3, min=-1)
    assert got.value == pytest.approx(float(reference(gamma[3:])), rel=1e-12)


def test_the_worst_sample_is_on_the_side_of_the_bound(make_log: MakeLog) -> None:
    gamma = np.array([1.0, 3.0, 2.0, 5.0, 4.0, 0.5, 2.5, 1.5, 3.5, 4.5])
    log = make_log(violation=DECAY, gamma=gamma)
    low = one(log, metric="dual_arm_manipulability.mean", min=3.0)
    high = one(log, metric="dual_arm_manipulability.mean", max=2.0)
    near = one(log, metric="dual_arm_manipulability.median", approx=2.75, rel_tol=0.01)
    assert low.status == "fail" and low.worst_time == pytest.approx(0.5)  # the minimum, 0.5
    assert high.status == "fail" and high.worst_time == pytest.approx(0.3)  # the maximum, 5
    assert near.status == "pass" and near.worst_value == 5.0  # furthest from 2.75


def test_a_nan_fails_every_bound_and_is_the_worst_sample(make_log: MakeLog) -> None:
    v = DECAY.copy()
    v[3] = math.nan
    log = make_log(violation=v)
    for kw in ({"max": 1.0}, {"min": -1.0}, {"approx": 0.0, "abs_tol": 1.0}):
        got = one(log, metric="constraint.height.violation.mean", **kw)
        assert got.status == "fail" and got.worst_time == pytest.approx(0.3), kw


def test_the_runners_flat_names_are_aliases_of_series_aggregates(make_log: MakeLog) -> None:
    log = make_log(violation=DECAY)
    pairs = [
        ("constraint.height.max_violation", "constraint.height.violation.max"),
        ("constraint.height.final_violation", "constraint.height.violation.final"),
        ("constraint.height.max_slack_cost", "constraint.height.slack_cost.max"),
        ("constraint.height.final_slack_cost", "constraint.height.slack_cost.final"),
    ]
    for alias, name in pairs:
        a, b = one(log, metric=alias, after=0.1, min=-1), one(log, metric=name, after=0.1, min=-1)
        assert a.value == b.value and a.worst_time == b.worst_time, alias


def test_counts_of_ticks_and_fallbacks_in_a_window(make_log: MakeLog) -> None:
    log = make_log(violation=DECAY, fallback_at=(2, 7))
    falls = one(log, metric="fallbacks", max=0)
    late = one(log, metric="fallbacks", after=0.5, max=1)
    ticks = one(log, metric="ticks", during=[0.2, 0.5], approx=4)
    assert falls.status == "fail" and falls.value == 2 and falls.worst_time == pytest.approx(0.2)
    assert "first at t = 0.200 s" in falls.message
    assert late.status == "pass" and late.value == 1 and late.worst_time == pytest.approx(0.7)
    assert ticks.status == "pass" and ticks.value == 4
    # Fallback ticks have no constraint reports: the series skips them.
    s = log.get("constraint.height.violation")
    assert s is not None and s.t.size == 8


def test_a_shortened_run_skips_or_partly_evaluates_what_it_does_not_cover(
    make_log: MakeLog,
) -> None:
    log = make_log(violation=DECAY)  # a 1 s run of a spec that simulates 3 s

    def run(**kw: Any) -> Any:
        (out,) = evaluate([expect(metric="constraint.height.violation.max", **kw)], log, 3.0)
        return out

    for kw in ({"after": 1.5}, {"during": [1.0, 2.0]}, {"after": 1.0}):
        got = run(max=1e-3, **kw)
        assert got.status == "skipped" and got.ok and got.value is None, kw
        assert "the window starts after this 1 s run" in got.message
    final = evaluate([expect(metric="constraint.height.violation.final", max=1)], log, 3.0)[0]
    assert final.status == "skipped" and "ends after this 1 s run" in final.message
    part = run(after=0.5, max=1e-3)
    assert part.status == "pass" and part.partial
    assert "[partial: only t < 1 s, the run was shortened from 3 s]" in part.message
    assert run(during=[0.5, 0.9], max=1e-3).partial is False  # inside the run: complete
    failed = run(max=1e-3)  # a partial window still fails on what it saw, and says partial
    assert failed.status == "fail" and failed.partial
    assert failed.message.endswith("[partial: only t < 1 s, the run was shortened from 3 s]")
    whole = evaluate([expect(metric="constraint.height.violation.final", max=1)], log)[0]
    assert whole.status == "pass" and not whole.partial  # the log is the whole run


def test_a_name_the_log_lacks_fails_with_a_suggestion(make_log: MakeLog) -> None:
    log = make_log(violation=DECAY)
    got = one(log, metric="constraint.hight.violation.max", max=1)
    assert got.status == "fail" and "did you mean `constraint.height.violation`" in got.message
