"""One run of a study, as a worker process does it: load, run, write the metrics file.

:func:`run_task` never raises for a bad run: an invalid spec, an error during the run or
anything unexpected becomes a :class:`RunRecord` whose status and error say what happened,
so one failing run never stops a study. A run whose metrics file already records a finished
run of the same spec hash (and whose log exists) is not run again: its record is returned
with ``reused`` set.
"""

from __future__ import annotations

import json
import os
import signal
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from vkctask import __version__
from vkctask.errors import SpecError, VkcError
from vkctask.spec import load_spec
from vkctask.spec.digest import spec_hash
from vkctask.study.plan import RunTask

#: Statuses of a run that finished (its log and metrics are complete).
FINISHED = ("ok", "expect_failed")
#: Every status a record can have.
STATUSES = (*FINISHED, "invalid", "error", "interrupted")


@dataclass
class RunRecord:
    """What one run produced: the row of the summary, plus every metric it reported."""

    index: int
    name: str
    cells: dict[str, str]
    repeat: int
    seed: int | None
    status: str
    error: str
    wall_time: float
    spec_hash: str
    log: str
    metrics: dict[str, float] = field(default_factory=dict)
    expectations: list[dict[str, Any]] = field(default_factory=list)
    spec: str = ""
    overrides: list[str] = field(default_factory=list)
    traceback: str = ""
    reused: bool = False

    @property
    def finished(self) -> bool:
        """True if the run completed (whatever its expectations said)."""
        return self.status in FINISHED

    def to_json(self) -> dict[str, Any]:
        """The metrics file's content (``reused`` is not stored: it describes this call)."""
        data = asdict(self)
        data.pop("reused")
        data["vkctask_version"] = __version__
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunRecord:
        """A record read back from its metrics file."""
        keys = set(cls.__dataclass_fields__) - {"reused"}
        return cls(**{k: v for k, v in data.items() if k in keys})


def read_record(path: Path) -> RunRecord | None:
    """The record in the metrics file ``path``, or ``None`` if absent or unreadable."""
    try:
        return RunRecord.from_json(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError, TypeError):
        return None


def write_record(path: Path, record: RunRecord) -> None:
    """Write ``record`` atomically (a partial metrics file is never left behind)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(record.to_json(), indent=1, allow_nan=True), encoding="utf-8")
    os.replace(tmp, path)


class _WorkerStop:
    """A worker's Ctrl-C state; also the runner's :class:`~vkctask.sim.runner.StopRequest`.

    Ctrl-C reaches every process of the terminal's group. An idle worker only remembers it, so
    that a task already queued to it is not started; a busy one raises ``KeyboardInterrupt``
    while its run starts up (no log is open yet) and, once the run's log is open, asks the
    runner to stop after the current tick, which finalizes the log. The parent cancels the
    rest and shuts the workers down.
    """

    def __init__(self) -> None:
        self.stopping = False
        self.busy = False
        self.deferred = False

    def handle(self, signum: int, frame: Any) -> None:
        self.stopping = True
        if self.busy and not self.deferred:
            raise KeyboardInterrupt

    def begin(self) -> None:
        self.deferred = True

    def requested(self) -> bool:
        return self.stopping


_STOP = _WorkerStop()


def init_worker() -> None:
    """Initializer of a local worker process: Ctrl-C stops the run in progress and the rest."""
    signal.signal(signal.SIGINT, _STOP.handle)


def run_task(task: RunTask) -> RunRecord:
    """Do one run of a study (see the module docstring); never raises for a bad run."""
    if _STOP.stopping:
        return _interrupted(task, 0.0)
    _STOP.busy, _STOP.deferred = True, False
    try:
        return _run(task)
    finally:
        _STOP.busy = _STOP.deferred = False


def _interrupted(task: RunTask, wall_time: float) -> RunRecord:
    return RunRecord(
        index=task.index,
        name=task.name,
        cells=dict(task.cells),
        repeat=task.repeat,
        seed=task.seed,
        status="interrupted",
        error="interrupted",
        wall_time=wall_time,
        spec_hash="",
        log=str(task.log_path.relative_to(task.out_dir)),
        spec=task.spec,
        overrides=list(task.overrides),
    )


def _run(task: RunTask) -> RunRecord:
    from vkctask.sim.runner import RunInterrupted, run_spec

    t0 = time.perf_counter()
    log = task.log_path
    rel_log = str(log.relative_to(task.out_dir))
    record = RunRecord(
        index=task.index,
        name=task.name,
        cells=dict(task.cells),
        repeat=task.repeat,
        seed=task.seed,
        status="error",
        error="",
        wall_time=0.0,
        spec_hash="",
        log=rel_log,
        spec=task.spec,
        overrides=list(task.overrides),
    )
    try:
        spec = load_spec(task.spec, task.overrides)
        record.spec_hash = spec_hash(spec)
        if task.resume:
            old = read_record(task.record_path)
            if (
                old is not None
                and old.finished
                and old.spec_hash == record.spec_hash
                and log.is_file()
            ):
                old.index, old.reused = task.index, True
                return old
        log.parent.mkdir(parents=True, exist_ok=True)
        # In process: a study already runs one run per core (a writer process per run would
        # take turns with the other runs, and start an interpreter per run).
        result = run_spec(spec, log_path=log, stop=_STOP, log_process=False)
        record.metrics = result.summary.metrics
        record.expectations = [
            {"metric": e.metric, "ok": e.ok, "value": e.value, "message": e.message}
            for e in result.expectations
        ]
        failed = [e for e in result.expectations if not e.ok]
        record.status = "ok" if not failed else "expect_failed"
        record.error = "; ".join(f"expect {e.metric}: {e.message}" for e in failed)
    except SpecError as err:
        record.status = "invalid"
        record.error = "; ".join(i.format() for i in err.issues)
    except (KeyboardInterrupt, RunInterrupted):
        # No metrics file: a re-run does this run again.
        return _interrupted(task, time.perf_counter() - t0)
    except VkcError as err:
        record.status, record.error = "error", str(err)
    except Exception as err:  # one broken run must not stop the study; its row says why
        record.status, record.error = "error", f"{type(err).__name__}: {err}"
        record.traceback = traceback.format_exc()
    record.wall_time = time.perf_counter() - t0
    task.record_path.parent.mkdir(parents=True, exist_ok=True)
    write_record(task.record_path, record)
    return record
