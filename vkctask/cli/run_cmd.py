"""``vkc run SPEC [-o OUT.mcap] [--set K=V]... [--duration S] [--quiet] [--strict]``.

The command's options are declared here, for typer; what it does is
:func:`vkctask.cli.running.run_command`, which a plain command line also reaches without typer
(:mod:`vkctask.cli.fast`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vkctask.cli import app, running
from vkctask.cli.options import SetOption, SpecArgument
from vkctask.cli.running import (  # noqa: F401  (re-exported: the helpers' old home)
    PlainBar,
    RichBar,
    bar_drawn,
    print_summary,
    progress_bar,
    shortened_note,
)


@app.command("run")
def run(
    spec: SpecArgument,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Log path (default: the spec's output.log, else runs/NAME.mcap)."
        ),
    ] = None,
    sets: SetOption = None,
    duration: Annotated[
        float | None,
        typer.Option(
            "--duration",
            "-d",
            help=(
                "Simulated time in s instead of simulation.duration (> 0, at least one "
                "control tick). The spec is still judged by its own duration: a claim whose "
                "window lies beyond a shorter run is skipped (SKIP), one it only partly "
                "covers is evaluated on what ran ([partial]), a later phase it does not "
                "reach is reported (NOT REACHED)."
            ),
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or table.")] = False,
    strict: Annotated[
        bool, typer.Option("--strict", help="Stop at the first solver failure (exit 3).")
    ] = False,
) -> None:
    """Simulate a spec against its wrench scenario and log everything to MCAP.

    Prints a progress bar, then a summary (each constraint, closed-loop error, tick times).

    Exit codes:

    0 done, and every `expect:` assertion holds

    1 invalid spec or input, or a failed `expect:` assertion

    2 usage error · 3 solver failure under --strict · 130 interrupted (log finalized)
    """
    running.run_command(spec, out, sets, duration, quiet, strict)
