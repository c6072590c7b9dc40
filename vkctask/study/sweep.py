"""Running a planned study: tasks to an executor, records to the summary, Ctrl-C handled.

:func:`run_study` writes ``study.json`` (what the summary's columns are), streams one
``summary.csv`` row per finished run, and at the end, also after Ctrl-C, rewrites the summary
in plan order from the runs' metrics files. Nothing is kept in memory per run beyond one
status byte.
"""

from __future__ import annotations

import json
import signal
import threading
import time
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
    #: Runs with a row in the summary.
    done: int = 0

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


def _written_since(path: Path, since: float) -> bool:
    try:
        return path.stat().st_mtime >= since
    except OSError:
        return False


def _ignore_sigint() -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_study(
    plan: Plan,
    executor: Executor,
    *,
    on_record: Callable[[RunRecord], None] | None = None,
) -> StudyResult:
    """Run every task of ``plan`` on ``executor`` (which is closed at the end).

    Calls ``on_record`` (in this process) as each run finishes. Raises
    :class:`StudyInterrupted` after writing the summary if interrupted (Ctrl-C); further
    Ctrl-Cs during that clean-up are ignored, and the previous handler is restored after it.
    """
    handler = signal.getsignal(signal.SIGINT)
    try:
        return _run_study(plan, executor, on_record)
    finally:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, handler)


def _run_study(
    plan: Plan, executor: Executor, on_record: Callable[[RunRecord], None] | None
) -> StudyResult:
    out = plan.out_dir
    (out / "runs").mkdir(parents=True, exist_ok=True)
    (out / STUDY_NAME).write_text(json.dumps(plan.describe(), indent=1) + "\n", encoding="utf-8")
    result = StudyResult(out, out / SUMMARY_NAME, len(plan.tasks))
    done = bytearray(len(plan.tasks))
    started = time.time()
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
        _ignore_sigint()  # a second Ctrl-C must not cut the clean-up short
    finally:
        try:
            executor.close()
        except KeyboardInterrupt:
            result.interrupted = True
            _ignore_sigint()
        writer.close()
        # Plan order; with the runs reported, those that finished while the workers stopped.
        records = (
            read_record(t.record_path)
            for t in plan.tasks
            if done[t.index] or _written_since(t.record_path, started)
        )
        result.done = rewrite_in_order(
            result.summary, plan.columns, plan.metrics, (r for r in records if r is not None)
        )
    result.interrupted |= result.counts.get("interrupted", 0) > 0
    if result.interrupted:
        raise StudyInterrupted(result)
    return result
