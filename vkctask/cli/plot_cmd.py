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


@app.command("plot")
def plot(
    logs: Annotated[
        list[Path],
        typer.Argument(
            metavar="LOG",
            help="The run log (.mcap). More logs after it are overlaid like --compare.",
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
            metavar="LOG",
            help=(
                "Another run log to overlay (e.g. master_slave against vkc); repeatable. "
                "Legends name each run by its spec name, else its file name."
            ),
            show_default=False,
        ),
    ] = None,
) -> None:
    """Write the paper's figures and dashboards from a run log.

    Figures: fig3 (‖J_i q̇_i‖, Fig. 3), fig4 (γ_m (9) and γ_dm (12), Fig. 4), fig5 (χ̇, slack
    costs, height (11), obstacle distance (10), Fig. 5), constraints, closed_loop, solver.

    Prints each file written. By default every figure the log supports is written and each
    other one is reported on stderr as skipped, with the reason (a master-slave run has no
    /vkc for fig5); exit 0. A figure asked for with --figure that cannot be drawn is an
    error, and so is a log from which nothing can be drawn: exit 1.
    """
    if len(logs) > 1 and not compare:
        raise typer.BadParameter("give one LOG, or overlay others with --compare", param_hint="LOG")
    from vkctask.plot import plot_log  # matplotlib only when plotting

    names = _figure_names(figures)
    result = plot_log(
        logs[0],
        out,
        formats=[f.value for f in (formats or [Format.png])],
        figures=names,
        compare=[*logs[1:], *(compare or [])],
    )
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
