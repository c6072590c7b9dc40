"""Writing figures from run logs (see :mod:`vkctask.plot`).

:func:`plot_log` writes the figures of one log (or several overlaid with ``compare``) and
returns a :class:`PlotResult`: the files written and, per figure, why it was not drawn (a
channel the figure needs that the log lacks, e.g. ``/vkc`` in a master-slave run). By
default every figure the log supports is drawn and the others are *skipped* with the
reason; a figure asked for by name that cannot be drawn is an *error*, and so is a log from
which no figure at all can be drawn. One figure's failure never stops the others.
:func:`build_figures` returns the matplotlib figures themselves (used by the tests).
Nothing here prints; matplotlib is used without pyplot, so no display and no global state
are involved.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from matplotlib.figure import Figure

from vkctask.errors import LogError, VkcError
from vkctask.log import LogReader
from vkctask.plot.data import Run, make_runs
from vkctask.plot.figures import FIGURES, mark_phases

FORMATS = ("png", "svg", "pdf")
#: Why a run log may lack a channel (said when a figure is skipped or fails for it).
_WHY_ABSENT = {
    "/vkc": " (a run without a VKC: method master_slave or naive)",
    "/physics": " (a run of the kinematic engine; simulation.engine mujoco writes it)",
}


@dataclass
class PlotResult:
    """What :func:`plot_log` did: files per figure; per figure not drawn, the error (asked
    for by name) or the reason it was skipped (default set); warnings per figure.
    """

    written: dict[str, list[Path]] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    warnings: dict[str, list[str]] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True if every requested figure was written (skipped defaults are fine)."""
        return not self.errors


def _check_names(names: Sequence[str] | None) -> list[str]:
    if not names:
        return list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise VkcError(f"unknown figure {', '.join(unknown)}; choose from {', '.join(FIGURES)}")
    return list(dict.fromkeys(names))


def build_figures(
    runs: Sequence[Run], names: Sequence[str] | None = None, *, at: Sequence[float] | None = None
) -> tuple[dict[str, Figure], dict[str, str], dict[str, list[str]]]:
    """Build the figures ``names`` (default: all) for ``runs``; stills (``scene``) at the times
    ``at`` [s] (default: start, middle and end of the run).

    Returns the figures, the error message of each figure that could not be built (it names
    the missing channel and the log), and the warnings of each built figure.
    """
    figures: dict[str, Figure] = {}
    errors: dict[str, str] = {}
    warnings: dict[str, list[str]] = {}
    for name in _check_names(names):
        spec = FIGURES[name]
        missing = [
            f"{run.log.path} has no channel {topic}" + _WHY_ABSENT.get(topic, "")
            for run in runs
            for topic in spec.needs
            if not run.log.has_topic(topic)
        ]
        if missing:
            errors[name] = f"{name} needs {', '.join(spec.needs)}: " + "; ".join(missing)
            continue
        try:
            fig, warns = spec.build_at(runs, at) if spec.build_at else spec.build(runs)
            mark_phases(fig, runs)
        except LogError as err:
            errors[name] = f"{name}: {err}"
            continue
        figures[name] = fig
        if warns:
            warnings[name] = warns
    return figures, errors, warnings


def plot_log(
    log: str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
    *,
    formats: Sequence[str] = ("png",),
    figures: Sequence[str] | None = None,
    compare: Sequence[str | os.PathLike[str]] = (),
    dpi: int = 120,
    at: Sequence[float] | None = None,
) -> PlotResult:
    """Write the figures of ``log`` (overlaid with the runs of ``compare``) to ``out_dir``.

    Files are named ``<log stem>_<figure>.<format>`` (``<log stem>_compare_<figure>...`` when
    comparing); ``out_dir`` defaults to ``plots/`` beside the log and is created if needed.
    A log that cannot be opened (not MCAP, missing) raises :class:`LogError`: no figure can
    be drawn, so it is one error, not one per figure. ``at`` are the times [s] of the
    ``scene`` stills.
    """
    names = _check_names(figures)
    explicit = bool(figures)
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise VkcError(f"unknown format {', '.join(bad)}; choose from {', '.join(FORMATS)}")
    result = PlotResult()
    paths = [Path(log), *(Path(p) for p in compare)]
    readers = [LogReader(p) for p in paths]
    runs = make_runs(readers)
    out = Path(out_dir) if out_dir is not None else paths[0].parent / "plots"
    stem = paths[0].stem + ("_compare" if compare else "")
    built, failed, result.warnings = build_figures(runs, names, at=at)
    if explicit or not built:  # asked for by name, or nothing at all can be drawn
        result.errors = failed
    else:
        result.skipped = failed
    if built:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise VkcError(f"cannot create {out}: {err.strerror or err}") from err
    for name, fig in built.items():
        files = []
        for fmt in formats:
            path = out / f"{stem}_{name}.{fmt}"
            try:
                fig.savefig(path, format=fmt, dpi=dpi)
            except OSError as err:
                result.errors[name] = f"{name}: cannot write {path}: {err.strerror or err}"
                break
            files.append(path)
        if name not in result.errors:
            result.written[name] = files
    return result
