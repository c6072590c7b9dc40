"""The wrench CSV file format (``simulation.wrench: {type: csv, path: ...}``).

One reader for both sides of a run: ``vkc validate`` (through the spec's cross-checks, so a
bad file is a located spec issue) and the simulation (:mod:`vkctask.sim.scenario`), so
validate accepts exactly the files a run accepts.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from vkctask.errors import ScenarioError
from vkctask.types import FloatArray


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def read_wrench_csv(path: Path) -> tuple[FloatArray, FloatArray]:
    """Read ``t, fx, fy, fz, tx, ty, tz`` rows (a header row is optional).

    Times must strictly increase; every value must be a finite number; there must be at least
    one row. Errors (:class:`ScenarioError`) name the file and line.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read wrench file ({err.strerror})") from err
    rows: list[list[float]] = []
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 7:
            raise ScenarioError(
                f"{path}:{lineno}: expected 7 columns (t, fx, fy, fz, tx, ty, tz), got {len(row)}"
            )
        try:
            values = [float(c) for c in row]
        except ValueError as err:
            if lineno == 1 and not any(_is_number(c) for c in row):
                continue  # a header row: names only
            raise ScenarioError(f"{path}:{lineno}: not a number: {err}") from err
        if not all(np.isfinite(values)):
            raise ScenarioError(f"{path}:{lineno}: NaN or infinite value in {row}")
        if rows and values[0] <= rows[-1][0]:
            raise ScenarioError(
                f"{path}:{lineno}: time {values[0]} does not increase (previous {rows[-1][0]})"
            )
        rows.append(values)
    if len(rows) < 1:
        raise ScenarioError(f"{path}: no wrench samples")
    data = np.asarray(rows)
    return data[:, 0], data[:, 1:]
