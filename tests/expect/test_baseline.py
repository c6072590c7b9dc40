"""Baselines: record, compare with per-metric tolerances, trajectories, and what is reported."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vkctask.expect import LogSeries
from vkctask.expect.baseline import (
    BaselineError,
    compare,
    read_baseline,
    record,
    tolerance,
    write_baseline,
)
from vkctask.spec.models import BaselineSpec

MakeLog = Callable[..., LogSeries]
DECAY = np.array([0.5, 0.4, 0.3, 0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0])


def cfg(**kw: Any) -> BaselineSpec:
    return BaselineSpec.model_validate({"file": "b.json", **kw})


def test_recorded_metrics_are_the_aggregates_of_the_deterministic_series(
    make_log: MakeLog,
) -> None:
    rec = record(make_log(violation=DECAY), cfg(), 1.0)
    m = rec.metrics
    assert m["constraint.height.violation.max"] == 0.5
    assert m["constraint.height.violation.mean"] == pytest.approx(DECAY.mean())
    assert m["joint.j1.position.final"] == pytest.approx(0.9)
    assert m["ticks"] == 10 and m["fallbacks"] == 0
    assert "dual_arm_manipulability.cv" in m
    assert not [k for k in m if k.startswith(("tick_time", "solver."))]  # wall-clock: never


def test_a_baseline_covers_the_first_seconds_only(make_log: MakeLog) -> None:
    rec = record(make_log(violation=DECAY), cfg(), 0.3)
    assert rec.metrics["ticks"] == 3  # t = 0, 0.1, 0.2
    assert rec.metrics["constraint.height.violation.final"] == pytest.approx(0.3)


def test_an_identical_run_matches(make_log: MakeLog, tmp_path: Path) -> None:
    c, path = cfg(trajectories=True), tmp_path / "b.json"
    write_baseline(path, record(make_log(violation=DECAY), c, 1.0))
    comparison, _ = compare(make_log(violation=DECAY), c, path, 1.0)
    assert comparison.status == "match" and comparison.ok and comparison.differences == []
    assert comparison.compared == 67  # 16 series × 4 aggregates, one cv, two counts


def test_drift_is_caught_and_each_difference_listed(make_log: MakeLog, tmp_path: Path) -> None:
    c, path = cfg(), tmp_path / "b.json"
    write_baseline(path, record(make_log(violation=DECAY), c, 1.0))
    drifted = DECAY.copy()
    drifted[4] = 0.1 + 1e-4  # a 0.1 % change of one sample
    comparison, got = compare(make_log(violation=drifted), c, path, 1.0)
    assert comparison.status == "drift" and not comparison.ok
    names = [d.split(":")[0] for d in comparison.differences]
    assert "constraint.height.violation.mean" in names
    assert "constraint.height.violation.max" not in names  # the max did not move
    line = next(
        d for d in comparison.differences if d.startswith("constraint.height.violation.mean")
    )
    assert "vs baseline" in line and "tolerance rel 1e-05" in line
    assert got is not None and got.metrics["constraint.height.violation.mean"] != pytest.approx(
        DECAY.mean(), rel=1e-9
    )


def test_per_metric_tolerances_first_matching_pattern_wins(
    make_log: MakeLog, tmp_path: Path
) -> None:
    c = cfg(
        tolerances={
            "constraint.*.violation.mean": {"rel_tol": 1e-2},
            "constraint.*": {"abs_tol": 1.0},
        }
    )
    assert tolerance("constraint.height.violation.mean", c) == (1e-2, 1e-9)
    assert tolerance("constraint.height.slack_cost.max", c) == (1e-5, 1.0)
    assert tolerance("ticks", c) == (1e-5, 1e-9)
    path = tmp_path / "b.json"
    write_baseline(path, record(make_log(violation=DECAY), c, 1.0))
    drifted = DECAY.copy()
    drifted[4] = 0.1 + 1e-4
    comparison, _ = compare(make_log(violation=drifted), c, path, 1.0)
    assert comparison.status == "match", comparison.differences


def test_excluded_metrics_are_neither_recorded_nor_compared(make_log: MakeLog) -> None:
    rec = record(make_log(violation=DECAY), cfg(exclude=["joint.*", "*.cv"]), 1.0)
    assert not [k for k in rec.metrics if k.startswith("joint.") or k.endswith(".cv")]


def test_trajectory_drift_names_the_joint_and_the_time(make_log: MakeLog, tmp_path: Path) -> None:
    c, path = cfg(trajectories=True, trajectory_step=0.2, exclude=["joint.*"]), tmp_path / "b.json"
    rec = record(make_log(violation=DECAY), c, 1.0)
    assert rec.trajectories is not None
    assert rec.trajectories["t"] == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8])
    data = rec.to_json()
    data["trajectories"]["joints"]["j2"][3] += 1e-3  # as if the baseline had another path
    path.write_text(json.dumps(data))
    comparison, _ = compare(make_log(violation=DECAY), c, path, 1.0)
    assert comparison.status == "drift"
    (line,) = comparison.differences
    assert line.startswith("joint j2 position") and "t = 0.600 s" in line and "> 1e-06" in line


def test_a_missing_baseline_is_a_failure_that_says_how_to_record_it(
    make_log: MakeLog, tmp_path: Path
) -> None:
    comparison, got = compare(make_log(violation=DECAY), cfg(), tmp_path / "none.json", 1.0)
    assert comparison.status == "missing" and not comparison.ok and got is not None
    assert "--vkc-update-baselines" in comparison.differences[0]


def test_a_run_shorter_than_the_baseline_is_not_compared(make_log: MakeLog, tmp_path: Path) -> None:
    comparison, got = compare(make_log(violation=DECAY), cfg(duration=2.0), tmp_path / "b.json", 5)
    assert comparison.status == "not_compared" and got is None
    assert "the run covers 1 s, the baseline the first 2 s" in comparison.notes[0]


def test_a_baseline_of_another_duration_is_a_difference(make_log: MakeLog, tmp_path: Path) -> None:
    path = tmp_path / "b.json"
    write_baseline(path, record(make_log(violation=DECAY), cfg(), 0.5))
    comparison, _ = compare(make_log(violation=DECAY), cfg(), path, 1.0)
    assert comparison.status == "drift" and "covers 0.5 s" in comparison.differences[0]


def test_nan_is_stored_as_null_and_matches_nan(make_log: MakeLog, tmp_path: Path) -> None:
    v = DECAY.copy()
    v[2] = np.nan
    path = tmp_path / "b.json"
    write_baseline(path, record(make_log(violation=v), cfg(), 1.0))
    assert json.loads(path.read_text())["metrics"]["constraint.height.violation.max"] is None
    comparison, _ = compare(make_log(violation=v), cfg(), path, 1.0)
    assert comparison.status == "match"


def test_a_file_that_is_not_a_baseline_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "b.json"
    path.write_text('{"metrics": {}}')
    with pytest.raises(BaselineError, match="not a vkctask baseline"):
        read_baseline(path)
    path.write_text("{")
    with pytest.raises(BaselineError, match="not JSON"):
        read_baseline(path)
