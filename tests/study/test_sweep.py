"""Studies run for real: local processes and a Dask cluster give the same table; a failing run
is recorded and the others complete; a re-run skips what is finished; Ctrl-C keeps the rest."""

from __future__ import annotations

import csv
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

from vkctask.sim.runner import run_spec
from vkctask.spec import load_spec
from vkctask.study import (
    LocalExecutor,
    RunRecord,
    RunTask,
    StudyInterrupted,
    load_study,
    plan_study,
    read_record,
    run_study,
)
from vkctask.study.executors import DaskExecutor

#: Columns that differ between two executions of the same study (wall-clock time).
TIMING = ("wall_time",)


def _table(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(f)]


def test_a_failing_run_is_recorded_and_the_others_complete(
    small_study: Path, tmp_path: Path
) -> None:
    plan = plan_study(load_study(small_study), tmp_path / "out")
    result = run_study(plan, LocalExecutor(2))
    assert not result.ok
    assert result.counts == {"ok": 2, "invalid": 1}
    rows = _table(result.summary)
    assert [(r["run"], r["status"]) for r in rows] == [
        ("std=low", "ok"),
        ("std=high", "ok"),
        ("std=scalar", "invalid"),
    ]
    assert "simulation.wrench.std: must be a list (got 3)" in rows[2]["error"]
    for r in rows[:2]:
        assert (tmp_path / "out" / r["log"]).is_file()
        assert float(r["closed_loop.translation_error.max"]) >= 0.0
        assert r["fallbacks"] == "0.0"
    # The sweep's numbers are those of the same run done directly (nothing lost in transport).
    task = plan.tasks[1]
    direct = run_spec(load_spec(task.spec, task.overrides), log_path=tmp_path / "direct.mcap")
    record = read_record(task.record_path)
    assert record is not None

    def untimed(metrics: dict[str, float]) -> dict[str, str]:
        return {k: repr(v) for k, v in metrics.items() if not k.startswith("tick_time")}

    assert untimed(record.metrics) == untimed(direct.summary.metrics)
    assert rows[1]["seed"] == str(task.seed) and rows[0]["seed"] != rows[1]["seed"]
    # Each run's seed reached its spec: a different noise draw, so different numbers.
    assert rows[0]["chi_dot_norm.max"] != rows[1]["chi_dot_norm.max"]


def test_a_rerun_skips_finished_runs_and_reruns_changed_ones(
    small_study: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    first = run_study(plan_study(load_study(small_study), out), LocalExecutor(1))
    logs = sorted((out / "runs").glob("*.mcap"))
    stamps = [p.stat().st_mtime_ns for p in logs]
    table = _table(first.summary)

    again = run_study(plan_study(load_study(small_study), out), LocalExecutor(1))
    assert again.reused == 2  # the invalid run is checked again (it has no spec hash)
    assert [p.stat().st_mtime_ns for p in logs] == stamps
    assert _table(again.summary) == table

    # A changed base spec value changes every spec hash: the finished runs run again.
    text = small_study.read_text().replace("duration: 0.25", "duration: 0.3")
    small_study.write_text(text)
    changed = run_study(plan_study(load_study(small_study), out), LocalExecutor(1))
    assert changed.reused == 0 and changed.counts["ok"] == 2
    assert [r["spec_hash"] for r in _table(changed.summary)] != [r["spec_hash"] for r in table]


class _StopAfter:
    """A real local executor whose caller presses Ctrl-C after ``n`` results."""

    description = "interrupted"

    def __init__(self, n: int) -> None:
        self.inner = LocalExecutor(1)
        self.n = n

    def run(self, tasks: Sequence[RunTask]) -> Iterator[RunRecord]:
        for k, record in enumerate(self.inner.run(tasks)):
            if k == self.n:
                raise KeyboardInterrupt
            yield record

    def close(self) -> None:
        self.inner.close()


def test_ctrl_c_keeps_every_finished_run_and_writes_the_summary(
    small_study: Path, tmp_path: Path
) -> None:
    plan = plan_study(load_study(small_study), tmp_path / "out")
    with pytest.raises(StudyInterrupted) as err:
        run_study(plan, _StopAfter(1))
    # The run reported, and any that finished while the workers stopped, are in the summary.
    rows = _table(plan.out_dir / "summary.csv")
    names = [r["run"] for r in rows]
    assert err.value.result.done == len(rows) and names[0] == "std=low"
    assert names == [t.name for t in plan.tasks if t.record_path.is_file()]
    record = read_record(plan.tasks[0].record_path)
    assert record is not None and record.status == "ok"
    # The next sweep reuses the finished runs (the one reported, and any that finished while
    # the workers shut down) and does the rest.
    result = run_study(plan, LocalExecutor(1))
    assert result.reused >= 1 and result.done == 3 and result.counts["ok"] == 2


def test_dask_scheduler_and_two_workers_give_the_local_table(
    small_study: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # No queue beyond one task per worker: 2 in flight, so the third run is submitted as a
    # result comes back (the path that once dropped a task).
    monkeypatch.setattr("vkctask.study.executors.QUEUE_PER_WORKER", 0)
    try:
        from distributed import LocalCluster
    except ImportError:
        if os.environ.get("CI"):
            raise
        pytest.skip("the dask extra is not installed")
    local = run_study(plan_study(load_study(small_study), tmp_path / "local"), LocalExecutor(2))
    # A real scheduler and two single-threaded worker processes on loopback, stopped after.
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        dask = run_study(
            plan_study(load_study(small_study), tmp_path / "dask"),
            DaskExecutor(2, scheduler=address),
        )
    assert dask.counts == local.counts == {"ok": 2, "invalid": 1}
    assert _table(dask.summary) == _table(local.summary)
