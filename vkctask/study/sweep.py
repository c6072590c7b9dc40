"""Running a planned study: tasks to an executor, records to the summary, Ctrl-C handled.

:func:`run_study` writes ``study.json`` (what the summary's columns are), streams one
``summary.csv`` row per finished run, and at the end, also after Ctrl-C, rewrites the summary
in plan order from the runs' metrics files. Nothing is kept in memory per run beyond one
status byte.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from vkctask.errors import VkcError
from vkctask.study.executors import Executor
from vkctask.study.plan import Plan
from vkctask.study.summary import SUMMARY_NAME, SummaryWriter, rewrite_in_order
from vkctask.study.worker import RunRecord, read_record

STUDY_NAME = "study.json"


@dataclass
class StudyResult:
    """What a study did: counts per status, how many runs were reused, where it wrote."""

    out_dir: Path
    summary: Path
    total: int
    counts: Counter[str] = field(default_factory=Counter)
    reused: int = 0
    interrupted: bool = False

    @property
    def done(self) -> int:
        """Runs with a row in the summary."""
        return sum(n for s, n in self.counts.items() if s != "interrupted")

    @property
    def ok(self) -> bool:
        """Every run finished and passed its expectations."""
        return not self.interrupted and self.counts.get("ok", 0) == self.total


class StudyInterrupted(VkcError):
    """The study was interrupted; finished runs and the summary are on disk."""

    def __init__(self, result: StudyResult) -> None:
        self.result = result
        super().__init__(
            f"interrupted after {result.done} of {result.total} runs; "
            f"summary written to {result.summary}"
        )


def run_study(
    plan: Plan,
    executor: Executor,
    *,
    on_record: Callable[[RunRecord], None] | None = None,
) -> StudyResult:
    """Run every task of ``plan`` on ``executor`` (which is closed at the end).

    Calls ``on_record`` (in this process) as each run finishes. Raises
    :class:`StudyInterrupted` after writing the summary if interrupted (Ctrl-C).
    """
    out = plan.out_dir
    (out / "runs").mkdir(parents=True, exist_ok=True)
    (out / STUDY_NAME).write_text(json.dumps(plan.describe(), indent=1) + "\n", encoding="utf-8")
    result = StudyResult(out, out / SUMMARY_NAME, len(plan.tasks))
    done = bytearray(len(plan.tasks))
    writer = SummaryWriter(result.summary, plan.columns, plan.metrics)
    try:
        for record in executor.run(plan.tasks):
            result.counts[record.status] += 1
            result.reused += record.reused
            if record.status != "interrupted":
                done[record.index] = 1
                writer.append(record)
            if on_record is not None:
                on_record(record)
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        try:
            executor.close()
        except KeyboardInterrupt:
            result.interrupted = True
        writer.close()
        records = (read_record(t.record_path) for t in plan.tasks if done[t.index])
        rewrite_in_order(
            result.summary, plan.columns, plan.metrics, (r for r in records if r is not None)
        )
    result.interrupted |= result.counts.get("interrupted", 0) > 0
    if result.interrupted:
        raise StudyInterrupted(result)
    return result
