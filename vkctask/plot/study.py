"""Figures of a study: a metric against one axis, one line per value of another.

:func:`plot_study` reads a study folder (``study.json``, ``summary.csv``, and the runs'
metrics files for metrics the table does not have) and writes one figure per metric. The
x axis is one axis column (numeric if all its labels are numbers, else its values in study
order); each line is one value of the ``by`` column; every other axis with several values
gets its own panel, so nothing is silently averaged. Repeats (seeds) of a point are drawn as
their mean with a band from their minimum to their maximum. ``compare`` overlays other
studies' lines (dashed, labelled with the study's name). Only finished runs are drawn; the
others are counted in a warning.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from vkctask.errors import VkcError
from vkctask.plot.render import FORMATS, PlotResult
from vkctask.study.labels import file_safe
from vkctask.study.summary import SUMMARY_NAME, read_summary
from vkctask.study.sweep import STUDY_NAME
from vkctask.study.worker import FINISHED, read_record

_STYLES = ("-", "--", ":", "-.")


@dataclass
class StudyData:
    """One study folder's finished rows and the order of its axes' labels."""

    path: Path
    name: str
    columns: list[str]
    labels: dict[str, list[str]]
    metrics: list[str]
    rows: list[dict[str, str]] = field(default_factory=list)
    unfinished: int = 0


def is_study_dir(path: str | os.PathLike[str]) -> bool:
    """True if ``path`` is a folder written by ``vkc sweep``."""
    p = Path(path)
    return p.is_dir() and (p / STUDY_NAME).is_file() and (p / SUMMARY_NAME).is_file()


def read_study(path: str | os.PathLike[str]) -> StudyData:
    """The finished rows of the study folder ``path``; raises :class:`VkcError` if it is not one."""
    p = Path(path)
    if not is_study_dir(p):
        raise VkcError(f"{p} is not a study folder (no {STUDY_NAME} and {SUMMARY_NAME})")
    try:
        meta = json.loads((p / STUDY_NAME).read_text(encoding="utf-8"))
        data = StudyData(p, meta["name"], meta["columns"], meta["labels"], meta["metrics"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise VkcError(f"{p / STUDY_NAME} is unreadable: {err}") from None
    for row in read_summary(p / SUMMARY_NAME):
        if row.get("status") in FINISHED:
            data.rows.append(row)
        else:
            data.unfinished += 1
    return data


def study_logs(path: str | os.PathLike[str]) -> list[Path]:
    """The logs of the finished runs of a study folder, in table order (for ``--compare``)."""
    data = read_study(path)
    return [data.path / row["log"] for row in data.rows if (data.path / row["log"]).is_file()]


def _value(study: StudyData, row: dict[str, str], metric: str) -> float:
    text = row.get(metric)
    if text is None:  # not tabulated: every metric is in the run's metrics file
        record = read_record(study.path / Path(row["log"]).with_suffix(".json"))
        value = record.metrics.get(metric) if record is not None else None
        return math.nan if value is None else float(value)
    try:
        return float(text) if text else math.nan
    except ValueError:
        return math.nan


def _varying(study: StudyData) -> list[str]:
    return [c for c in study.columns if len({r.get(c, "") for r in study.rows}) > 1]


def _numeric(labels: Sequence[str]) -> bool:
    try:
        [float(v) for v in labels]
    except ValueError:
        return False
    return True


def _known_metric(study: StudyData, metric: str) -> bool:
    if metric in study.metrics or not study.rows:
        return True
    row = study.rows[0]
    record = read_record(study.path / Path(row["log"]).with_suffix(".json"))
    return record is not None and metric in record.metrics


def build_study_figure(
    studies: Sequence[StudyData],
    metric: str,
    x: str,
    by: str | None,
    panels: Sequence[str],
    where: Mapping[str, str],
) -> Figure:
    """One metric of ``studies`` against ``x``, a line per ``by`` value, a panel per
    combination of the ``panels`` columns' values.
    """
    first = studies[0]
    xlabels = list(first.labels.get(x, []))
    for s in studies[1:]:
        xlabels += [v for v in s.labels.get(x, []) if v not in xlabels]
    numeric = _numeric(xlabels)
    pos = {v: (float(v) if numeric else float(i)) for i, v in enumerate(xlabels)}
    panel_keys = list(
        itertools.product(*[[v for v in first.labels.get(c, []) if v] for c in panels])
    ) or [()]
    ncols = min(3, len(panel_keys))
    nrows = math.ceil(len(panel_keys) / ncols)
    fig = Figure(figsize=(5.0 * ncols, 3.6 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, sharey=True)
    for k, key in enumerate(panel_keys):
        ax = axes[k // ncols][k % ncols]
        fixed = dict(zip(panels, key, strict=True))
        for si, study in enumerate(studies):
            rows = [
                r
                for r in study.rows
                if all(r.get(c) == v for c, v in {**where, **fixed}.items()) and r.get(x) in pos
            ]
            groups = first.labels.get(by, []) if by else [""]
            seen_groups = [g for g in groups if any(r.get(by or "", "") == g for r in rows)]
            seen_groups += sorted({r.get(by or "", "") for r in rows} - set(seen_groups))
            for gi, group in enumerate(seen_groups):
                pts: dict[float, list[float]] = {}
                for r in rows:
                    if by is None or r.get(by) == group:
                        v = _value(study, r, metric)
                        if math.isfinite(v):
                            pts.setdefault(pos[r[x]], []).append(v)
                if not pts:
                    continue
                xs = sorted(pts)
                mean = np.array([np.mean(pts[p]) for p in xs])
                label = f"{by}={group}" if by else metric
                if len(studies) > 1:
                    label = f"{study.name}: {label}"
                (line,) = ax.plot(
                    xs, mean, _STYLES[si % len(_STYLES)], marker="o", label=label, color=f"C{gi}"
                )
                if any(len(pts[p]) > 1 for p in xs):
                    lo = [min(pts[p]) for p in xs]
                    hi = [max(pts[p]) for p in xs]
                    ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
        if not numeric:
            ax.set_xticks([pos[v] for v in xlabels], xlabels)
        ax.set_xlabel(x)
        ax.set_ylabel(metric)
        title = ", ".join(f"{c}={v}" for c, v in fixed.items())
        if title:
            ax.set_title(title)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    for k in range(len(panel_keys), nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    fig.suptitle(f"{first.name}: {metric}")
    return fig


def plot_study(
    study_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
    *,
    metrics: Sequence[str] | None = None,
    x: str | None = None,
    by: str | None = None,
    where: Mapping[str, str] | None = None,
    formats: Sequence[str] = ("png",),
    compare: Sequence[str | os.PathLike[str]] = (),
    dpi: int = 120,
) -> PlotResult:
    """Write one figure per metric of the study in ``study_dir`` (see the module docstring).

    ``x`` defaults to the first axis with several values, ``by`` to the next; ``where`` fixes
    axis values (``{"posture": "home"}``). Files are ``<study>_<metric>.<format>`` in
    ``out_dir`` (default: ``plots/`` in the study folder). Raises :class:`VkcError` for a
    folder that is not a study or an axis it does not have.
    """
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise VkcError(f"unknown format {', '.join(bad)}; choose from {', '.join(FORMATS)}")
    studies = [read_study(study_dir), *(read_study(c) for c in compare)]
    first = studies[0]
    where = dict(where or {})
    for col in [c for c in (x, by, *where) if c is not None]:
        if col not in first.columns:
            axes = ", ".join(first.columns) or "none"
            raise VkcError(f"{first.path} has no axis `{col}` (its axes: {axes})")
    varying = [c for c in _varying(first) if c not in where]
    if x is None:
        if not varying:
            raise VkcError(f"{first.path}: no axis has several values to plot against")
        x = varying[0]
    if by is None:
        rest = [c for c in varying if c != x]
        by = rest[0] if rest else None
    panels = [c for c in varying if c not in (x, by)]
    result = PlotResult()
    warn = [f"{s.path}: {s.unfinished} unfinished run(s) left out" for s in studies if s.unfinished]
    out = Path(out_dir) if out_dir is not None else first.path / "plots"
    for metric in metrics or first.metrics:
        if not _known_metric(first, metric):
            result.errors[metric] = f"{metric}: no such metric in {first.path}'s runs"
            continue
        fig = build_study_figure(studies, metric, x, by, panels, where)
        out.mkdir(parents=True, exist_ok=True)
        files = []
        for fmt in formats:
            path = out / f"{file_safe(first.name)}_{file_safe(metric)}.{fmt}"
            try:
                fig.savefig(path, format=fmt, dpi=dpi)
            except OSError as err:
                result.errors[metric] = f"{metric}: cannot write {path}: {err.strerror or err}"
                break
            files.append(path)
        if metric not in result.errors:
            result.written[metric] = files
            if warn:
                result.warnings[metric] = warn
    return result
