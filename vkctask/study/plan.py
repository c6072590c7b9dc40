"""A study expanded into runs: each a spec, its ``--set`` overrides, its name and its seed.

Order: the grid (every combination of the axes' values, the last axis varying fastest), then
the explicit combinations; each repeated ``repeats`` times. The plan is a pure function of the
study, so a run's name and seed never depend on the executor, the number of workers or the
order runs finish in.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from vkctask.errors import SpecError, SpecIssue
from vkctask.study.labels import run_name, value_label
from vkctask.study.loader import LoadedStudy
from vkctask.study.models import BundleAxis, KeyAxis, ZipAxes


@dataclass(frozen=True)
class Cell:
    """One axis's value in one run: its column, label, spec (if it sets one) and overrides."""

    column: str
    label: str
    spec: Path | None
    overrides: tuple[str, ...]


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs to do one run (picklable, no open files)."""

    index: int
    name: str
    spec: str
    overrides: tuple[str, ...]
    cells: tuple[tuple[str, str], ...]
    repeat: int
    seed: int | None
    out_dir: str
    resume: bool = True

    @property
    def log_path(self) -> Path:
        """Where the run's MCAP log goes."""
        return Path(self.out_dir) / "runs" / f"{self.name}.mcap"

    @property
    def record_path(self) -> Path:
        """Where the run's metrics file goes."""
        return Path(self.out_dir) / "runs" / f"{self.name}.json"


@dataclass(frozen=True)
class Plan:
    """The runs of a study, the axis columns of its table and the metrics it tabulates."""

    name: str
    out_dir: Path
    columns: tuple[str, ...]
    metrics: tuple[str, ...]
    repeats: int
    tasks: tuple[RunTask, ...]

    def where(self, **labels: str) -> Plan:
        """The runs whose axis columns have the given labels (``plan.where(method="vkc")``).

        Raises :class:`KeyError` for a column the study does not have.
        """
        for col in labels:
            if col not in self.columns:
                raise KeyError(col)
        kept = [t for t in self.tasks if all(dict(t.cells).get(c) == v for c, v in labels.items())]
        tasks = tuple(replace(t, index=i) for i, t in enumerate(kept))
        return replace(self, tasks=tasks)

    def describe(self) -> dict[str, Any]:
        """What ``study.json`` records: enough to read the summary without the study file."""
        labels: dict[str, list[str]] = {c: [] for c in self.columns}
        for t in self.tasks:
            for c, v in t.cells:
                if v not in labels[c]:
                    labels[c].append(v)
        return {
            "name": self.name,
            "columns": list(self.columns),
            "labels": labels,
            "metrics": list(self.metrics),
            "repeats": self.repeats,
            "runs": len(self.tasks),
        }


def _override(path: str, value: Any) -> str:
    # JSON is YAML: the worker's spec loader parses the value back exactly.
    return f"{path}={json.dumps(value, ensure_ascii=False)}"


def _options(loaded: LoadedStudy, axis: KeyAxis | BundleAxis) -> list[Cell]:
    if isinstance(axis, KeyAxis):
        labels = axis.labels or [value_label(v) for v in axis.values]
        return [
            Cell(axis.column, lab, None, (_override(axis.path, v),))
            for v, lab in zip(axis.values, labels, strict=True)
        ]
    return [
        Cell(
            axis.column,
            b.label,
            loaded.resolve(b.spec) if b.spec else None,
            tuple(_override(k, v) for k, v in b.set.items()),
        )
        for b in axis.values
    ]


def _seed(cells: list[Cell], repeat: int, vary_with: list[str] | None, salt: int) -> int:
    """The run's seed: a hash of the overrides it varies with, its repeat and the salt."""
    used = [[c.column, c.label, list(c.overrides)] for c in cells]
    if vary_with is not None:
        used = [u for u in used if u[0] in vary_with]
    text = json.dumps({"cells": used, "repeat": repeat, "salt": salt}, sort_keys=True)
    return int(hashlib.sha256(text.encode()).hexdigest()[:8], 16) % (2**31)


def plan_study(loaded: LoadedStudy, out_dir: str | Path, *, resume: bool = True) -> Plan:
    """Expand ``loaded`` into its runs, writing to ``out_dir``.

    Raises :class:`SpecError` if two runs would get the same name (the same overrides twice).
    """
    study = loaded.study
    out = Path(out_dir).resolve()
    dims: list[list[list[Cell]]] = []
    columns: list[str] = []
    by_path: dict[str, str] = {}
    for entry in study.axes:
        axes = entry.zip if isinstance(entry, ZipAxes) else [entry]
        per_axis = [_options(loaded, a) for a in axes]
        dims.append([list(cells) for cells in zip(*per_axis, strict=True)])
        for a in axes:
            columns.append(a.column)
            if isinstance(a, KeyAxis):
                by_path[a.path] = a.column
    combos: list[list[Cell]] = []
    if dims or not study.combinations:
        combos = [[c for option in point for c in option] for point in itertools.product(*dims)]
    for combo in study.combinations:
        cells = []
        if combo.spec:
            if "spec" not in columns:
                columns.append("spec")
            cells.append(Cell("spec", Path(combo.spec).stem, loaded.resolve(combo.spec), ()))
        for path, value in combo.set.items():
            col = by_path.get(path, path)
            if col not in columns:
                columns.append(col)
            cells.append(Cell(col, value_label(value), None, (_override(path, value),)))
        combos.append(cells)
    base_spec = loaded.resolve(study.spec) if study.spec else None
    base = tuple(_override(k, v) for k, v in study.set.items())
    seed = study.seed
    tasks: list[RunTask] = []
    names: dict[str, int] = {}
    issues: list[SpecIssue] = []
    for cells in combos:
        spec = next((c.spec for c in reversed(cells) if c.spec is not None), base_spec)
        assert spec is not None  # the loader's checks guarantee a spec for every run
        for r in range(study.repeats):
            name = run_name([(c.column, c.label) for c in cells], r if study.repeats > 1 else None)
            if name in names:
                issues.append(
                    SpecIssue(
                        loaded.file,
                        "",
                        f"run {len(tasks) + 1} repeats run {names[name] + 1} ({name})",
                    )
                )
                continue
            names[name] = len(tasks)
            overrides = [*base, *(o for c in cells for o in c.overrides)]
            run_seed = None
            if seed is not None:
                run_seed = _seed(cells, r, seed.vary_with, seed.salt)
                overrides += [_override(p, run_seed) for p in seed.paths]
            overrides.append(_override("name", name))
            tasks.append(
                RunTask(
                    index=len(tasks),
                    name=name,
                    spec=str(spec),
                    overrides=tuple(overrides),
                    cells=tuple((c.column, c.label) for c in cells),
                    repeat=r,
                    seed=run_seed,
                    out_dir=str(out),
                    resume=resume,
                )
            )
    if issues:
        raise SpecError(issues)
    return Plan(loaded.name, out, tuple(columns), tuple(study.metrics), study.repeats, tuple(tasks))
