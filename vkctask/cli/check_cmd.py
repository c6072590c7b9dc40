"""``vkc check LOG [SPEC] [--set PATH=VALUE]...``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from vkctask.cli import EXIT_INVALID, app
from vkctask.cli.options import SetOption, load_spec_from_cli


@app.command("check")
def check(
    log: Annotated[
        Path, typer.Argument(metavar="LOG", help="The run log (.mcap).", show_default=False)
    ],
    spec: Annotated[
        Path | None,
        typer.Argument(
            metavar="[SPEC]",
            help="The spec whose expect: and baseline: to check (default: the log's own spec).",
            show_default=False,
        ),
    ] = None,
    sets: SetOption = None,
) -> None:
    """Check a run log against a spec's `expect:` entries and baseline, without re-running.

    Without SPEC, the spec attached to the log (the resolved spec of the run) gives the
    expectations; the baseline is compared only when SPEC is given (its path is relative to
    the spec file). One line per expectation: PASS, FAIL or SKIP (its window lies beyond a
    shortened run; one whose window only overlaps it is marked partial), the value, the
    bound and when the worst sample happened.

    A `vkc serve` session log is checked over the session: windows count from its first
    tick, and a baseline does not apply to it (the note says so).

    Exit codes: 0 every expectation holds and the baseline matches · 1 a claim failed, the
    baseline drifted, or invalid input · 2 usage error
    """
    from vkctask.expect import check_log

    loaded = load_spec_from_cli(spec, sets) if spec is not None else None
    result = check_log(log, loaded)
    if not result.outcomes and result.baseline is None:
        typer.echo(f"{result.spec_name}: no expect: entries and no baseline to check")
    for line in result.lines():
        typer.echo(line)
    failed = len(result.failed) + (0 if result.baseline is None or result.baseline.ok else 1)
    n = len(result.outcomes)
    summary = f"{result.spec_name}: {n - len(result.failed) - len(result.skipped)} passed"
    summary += f", {len(result.failed)} failed" if result.failed else ""
    summary += f", {len(result.skipped)} not evaluated" if result.skipped else ""
    summary += f" ({len(result.partial)} on part of their window)" if result.partial else ""
    if result.baseline is not None:
        summary += f"; baseline {result.baseline.status.replace('_', ' ')}"
    typer.echo(summary)
    if failed:
        sys.exit(EXIT_INVALID)
