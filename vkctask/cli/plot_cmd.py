"""``vkc plot LOG [-o DIR] [--format F]... [--figure NAME]... [--compare LOG]...``."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from vkctask.cli import EXIT_INVALID, app
from vkctask.plot.catalog import FIGURE_DESCRIPTIONS as FIGURES


class Format(StrEnum):
    """Output file formats."""

    png = "png"
    svg = "svg"
    pdf = "pdf"


_FIGURE_HELP = "; ".join(f"{name}: {description}" for name, description in FIGURES.items())


def _figure_names(values: list[str] | None) -> list[str] | None:
    if not values:
        return None
    names = [n.strip() for v in values for n in v.split(",") if n.strip()]
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise typer.BadParameter(
            f"unknown figure {', '.join(unknown)} (choose from {', '.join(FIGURES)})",
            param_hint="--figure",
        )
    return names


def _times(value: str | None) -> list[float] | None:
    if value is None:
        return None
    try:
        times = [float(v) for v in value.split(",") if v.strip()]
    except ValueError:
        raise typer.BadParameter(
            f"{value!r} is not a comma-separated list of times in s (e.g. 0,10,20)",
            param_hint="--at",
        ) from None
    if not times or any(not t >= 0 or t == float("inf") for t in times):
        raise typer.BadParameter(
            f"{value!r}: give finite times ≥ 0 in s, comma-separated (e.g. 0,10,20)",
            param_hint="--at",
        )
    return times


@app.command("plot")
def plot(
    logs: Annotated[
        list[Path],
        typer.Argument(
            metavar="LOG|DIR",
            help="The run log (.mcap), or a study folder written by `vkc sweep`. More after it "
            "are overlaid like --compare.",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--out",
            metavar="DIR",
            help="Directory for the figures (created if needed). Default: plots/ beside LOG.",
            show_default=False,
        ),
    ] = None,
    formats: Annotated[
        list[Format] | None,
        typer.Option("--format", "-f", help="File format; repeatable. Default: png."),
    ] = None,
    figures: Annotated[
        list[str] | None,
        typer.Option(
            "--figure",
            metavar="NAME",
            help=f"Figure to write; repeatable or comma-separated. Default: all. {_FIGURE_HELP}.",
            show_default=False,
        ),
    ] = None,
    compare: Annotated[
        list[Path] | None,
        typer.Option(
            "--compare",
            metavar="LOG|DIR",
            help=(
                "Another run log to overlay (e.g. master_slave against vkc); repeatable. "
                "A study folder adds all its finished runs (with a study: another study). "
                "Legends name each run by its spec name, else its file name."
            ),
            show_default=False,
        ),
    ] = None,
    metrics: Annotated[
        list[str] | None,
        typer.Option(
            "--metric",
            "-m",
            metavar="NAME",
            help="Study plots: a metric to draw (repeatable). Default: the study's metrics.",
            show_default=False,
        ),
    ] = None,
    x: Annotated[
        str | None,
        typer.Option(
            "--x",
            metavar="AXIS",
            help="Study plots: the axis on x (default: the first with several values).",
            show_default=False,
        ),
    ] = None,
    by: Annotated[
        str | None,
        typer.Option(
            "--by",
            metavar="AXIS",
            help="Study plots: one line per value of this axis (default: the next axis); "
            "other varying axes get a panel each.",
            show_default=False,
        ),
    ] = None,
    where: Annotated[
        list[str] | None,
        typer.Option(
            "--where",
            "-w",
            metavar="AXIS=LABEL",
            help="Study plots: only runs with this axis value; repeatable.",
            show_default=False,
        ),
    ] = None,
    at: Annotated[
        str | None,
        typer.Option(
            "--at",
            metavar="T,T,...",
            help=(
                "Times in s of the scene stills, comma-separated (e.g. 0,10,20). "
                "Default: start, middle and end of the run."
            ),
            show_default=False,
        ),
    ] = None,
) -> None:
    """Write the paper's figures and dashboards from a run log.

    Figures: fig3 (‖J_i q̇_i‖, Fig. 3), fig4 (γ_m (9) and γ_dm (12), Fig. 4), fig5 (χ̇, slack
    costs, height (11), obstacle distance (10), Fig. 5), constraints, closed_loop, solver,
    scene (the robot, the held object, the obstacles and the wrench in 3D at the times --at),
    and for logs of the mujoco engine physics (internal force between the hands, sensed vs
    applied wrench, joint tracking).

    With a study folder (`vkc sweep -o DIR`): one figure per metric against an axis (--x),
    one line per value of another (--by), a panel per value of any other varying axis;
    repeats are drawn as their mean and a min-max band.

    Prints each file written. By default every figure the log supports is written and each
    other one is reported on stderr as skipped, with the reason (a master-slave run has no
    /vkc for fig5); exit 0. A figure asked for with --figure that cannot be drawn is an
    error, and so is a log from which nothing can be drawn: exit 1.
    """
    if len(logs) > 1 and not compare:
        raise typer.BadParameter("give one LOG, or overlay others with --compare", param_hint="LOG")
    from vkctask.plot import plot_log  # matplotlib only when plotting
    from vkctask.plot.study import is_study_dir, plot_study, study_logs

    others = [*logs[1:], *(compare or [])]
    fmts = [f.value for f in (formats or [Format.png])]
    if is_study_dir(logs[0]):
        filters = {}
        for text in where or []:
            col, sep, label = text.partition("=")
            if not sep:
                raise typer.BadParameter(f"expected AXIS=LABEL, got {text!r}", param_hint="--where")
            filters[col.strip()] = label.strip()
        result = plot_study(
            logs[0], out, metrics=metrics, x=x, by=by, where=filters, formats=fmts, compare=others
        )
    else:
        names = _figure_names(figures)
        times = _times(at)
        expanded = [p for o in others for p in (study_logs(o) if is_study_dir(o) else [o])]
        result = plot_log(logs[0], out, formats=fmts, figures=names, compare=expanded, at=times)
    for files in result.written.values():
        for path in files:
            typer.echo(f"wrote {path}")
    for reason in result.skipped.values():
        typer.echo(f"skipped: {reason}", err=True)
    for name, warns in result.warnings.items():
        for warning in warns:
            typer.echo(f"warning: {name}: {warning}", err=True)
    for message in result.errors.values():
        typer.echo(f"error: {message}", err=True)
    if result.errors:
        raise typer.Exit(EXIT_INVALID)
