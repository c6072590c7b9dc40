"""The study's summary table: ``summary.csv``, one row per run, streamed as runs finish.

Columns: ``run``, the axis columns, ``repeat``, ``seed``, ``status``, ``error``, ``wall_time``
(s), ``spec_hash``, ``log`` (relative to the study folder), then the tabulated metrics. Rows
are appended and flushed as runs finish, so an interrupted study leaves every finished row on
disk and memory does not grow with the number of runs; when the study ends (or is
interrupted) the file is rewritten in plan order from the runs' metrics files, one at a time.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from vkctask.errors import VkcError
from vkctask.study.worker import RunRecord

SUMMARY_NAME = "summary.csv"


def header(columns: Iterable[str], metrics: Iterable[str]) -> list[str]:
    """The summary's column names."""
    return [
        "run",
        *columns,
        "repeat",
        "seed",
        "status",
        "error",
        "wall_time",
        "spec_hash",
        "log",
        *metrics,
    ]


def _num(x: float | None) -> str:
    if x is None:
        return ""
    return repr(float(x)) if math.isfinite(x) else str(float(x))


def row(record: RunRecord, columns: Iterable[str], metrics: Iterable[str]) -> list[str]:
    """One record as a row of :func:`header`'s columns."""
    return [
        record.name,
        *(record.cells.get(c, "") for c in columns),
        str(record.repeat),
        "" if record.seed is None else str(record.seed),
        record.status,
        record.error,
        f"{record.wall_time:.3f}",
        record.spec_hash,
        record.log,
        *(_num(record.metrics.get(m)) for m in metrics),
    ]


class SummaryWriter:
    """Appends one flushed row per finished run to ``summary.csv``."""

    def __init__(self, path: Path, columns: Iterable[str], metrics: Iterable[str]) -> None:
        self.path = path
        self.columns = list(columns)
        self.metrics = list(metrics)
        self._file: IO[str] | None = path.open("w", newline="", encoding="utf-8")
        self._csv = csv.writer(self._file)
        self._csv.writerow(header(self.columns, self.metrics))
        self._file.flush()

    def append(self, record: RunRecord) -> None:
        """Write ``record``'s row and flush it to disk."""
        assert self._file is not None
        self._csv.writerow(row(record, self.columns, self.metrics))
        self._file.flush()

    def close(self) -> None:
        """Close the file (rows already written stay)."""
        if self._file is not None:
            self._file.close()
            self._file = None


def rewrite_in_order(
    path: Path, columns: Iterable[str], metrics: Iterable[str], records: Iterable[RunRecord]
) -> int:
    """Rewrite ``path`` atomically with ``records``'s rows (given in plan order); returns the
    number of rows written.
    """
    cols, mets = list(columns), list(metrics)
    n = 0
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header(cols, mets))
        for r in records:
            w.writerow(row(r, cols, mets))
            n += 1
    os.replace(tmp, path)
    return n


def read_summary(path: Path) -> Iterator[dict[str, str]]:
    """The rows of a ``summary.csv``, one mapping per run (read lazily)."""
    try:
        f = path.open(newline="", encoding="utf-8")
    except OSError as err:
        raise VkcError(f"cannot read {path}: {err.strerror or type(err).__name__}") from None
    with f:
        yield from csv.DictReader(f)
