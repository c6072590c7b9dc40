"""``vkc sweep STUDY|SPEC [-o DIR] [--grid PATH=[...]]... [-j N] [--executor local|dask]``."""

from __future__ import annotations

import os
import sys
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from vkctask.cli import EXIT_INTERRUPTED, EXIT_INVALID, app
from vkctask.cli.options import SetOption

if TYPE_CHECKING:
    from vkctask.study import Plan, StudyResult

#: Rows of the summary printed at the end (the CSV has them all).
MAX_ROWS = 40


class ExecutorKind(StrEnum):
    """Where the runs execute."""

    local = "local"
    dask = "dask"


def _fmt(value: str) -> str:
    try:
        x = float(value)
    except ValueError:
        return value
    return f"{x:.4g}"


def print_table(console: Console, plan: Plan, result: StudyResult) -> None:
    """The summary as a table (its first rows), then one line per failed run."""
    from vkctask.study import read_summary

    table = Table(title=f"{plan.name}: {result.done} of {result.total} runs")
    cols = [*plan.columns, *(["repeat"] if plan.repeats > 1 else []), "status", "wall_time"]
    for c in cols:
        table.add_column(c, no_wrap=True)
    for m in plan.metrics:
        table.add_column(m, justify="right")
    failed: list[str] = []
    for n, row in enumerate(read_summary(result.summary)):
        if row["status"] not in ("ok",):
            failed.append(f"{row['run']}: {row['status']}: {row['error']}")
        if n < MAX_ROWS:
            status = row["status"]
            style = "green" if status == "ok" else "red"
            cells = [row[c] for c in cols]
            cells[len(cols) - 2] = f"[{style}]{status}[/]"
            table.add_row(*cells, *(_fmt(row[m]) for m in plan.metrics))
    console.print(table)
    if result.done > MAX_ROWS:
        console.print(f"… {result.done - MAX_ROWS} more rows in {result.summary}")
    for line in failed[:10]:
        console.print(f"[red]{line}[/]", markup=True, highlight=False)
    if len(failed) > 10:
        console.print(f"… {len(failed) - 10} more failed runs (see {result.summary})")
    reused = f", {result.reused} reused from an earlier sweep" if result.reused else ""
    console.print(f"summary: {result.summary}{reused}")


def _select(plan: Plan, where: list[str]) -> Plan:
    labels = {}
    for text in where:
        col, sep, label = text.partition("=")
        if not sep:
            raise typer.BadParameter(f"expected COLUMN=LABEL, got {text!r}", param_hint="--where")
        labels[col.strip()] = label.strip()
    try:
        selected = plan.where(**labels)
    except KeyError as err:
        raise typer.BadParameter(
            f"no axis {err.args[0]!r} (the study's axes: {', '.join(plan.columns) or 'none'})",
            param_hint="--where",
        ) from None
    if not selected.tasks:
        raise typer.BadParameter(f"no run has {', '.join(where)}", param_hint="--where")
    return selected


@app.command("sweep")
def sweep(
    target: Annotated[
        Path,
        typer.Argument(
            metavar="STUDY|SPEC",
            help="A study file (studies/*.yaml), or a spec to sweep with --grid/--zip.",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", metavar="DIR", help="Study folder (default: sweeps/NAME)."),
    ] = None,
    grids: Annotated[
        list[str] | None,
        typer.Option(
            "--grid",
            "-g",
            metavar="PATH=[V1,...]",
            help="An axis of the grid, e.g. --grid 'simulation.duration=[5,10]'. Repeatable; "
            "the runs are every combination.",
            show_default=False,
        ),
    ] = None,
    zips: Annotated[
        list[str] | None,
        typer.Option(
            "--zip",
            metavar="PATH=[V1,...]",
            help="Axes that advance together (one grid dimension); repeatable.",
            show_default=False,
        ),
    ] = None,
    sets: SetOption = None,
    repeats: Annotated[
        int | None,
        typer.Option("--repeats", "-r", min=1, help="Runs per combination, each its own seed."),
    ] = None,
    seed_paths: Annotated[
        list[str] | None,
        typer.Option(
            "--seed-path",
            metavar="PATH",
            help="Spec key receiving each run's derived seed, e.g. simulation.wrench.seed.",
            show_default=False,
        ),
    ] = None,
    metrics: Annotated[
        list[str] | None,
        typer.Option(
            "--metric",
            "-m",
            metavar="NAME",
            help="A metric to tabulate (repeatable); default: the study's.",
            show_default=False,
        ),
    ] = None,
    where: Annotated[
        list[str] | None,
        typer.Option(
            "--where",
            "-w",
            metavar="COLUMN=LABEL",
            help="Run only the runs with this axis value, e.g. --where method=vkc; repeatable.",
            show_default=False,
        ),
    ] = None,
    jobs: Annotated[
        int | None,
        typer.Option("--jobs", "-j", min=1, help="Worker processes (default: the cores)."),
    ] = None,
    executor: Annotated[
        ExecutorKind,
        typer.Option("--executor", "-e", help="local processes, or a local Dask cluster."),
    ] = ExecutorKind.local,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            metavar="ADDRESS",
            help="A running Dask scheduler (tcp://HOST:PORT); implies --executor dask.",
            show_default=False,
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Run again even the runs already finished.")
    ] = False,
    list_only: Annotated[
        bool, typer.Option("--list", help="Print the runs (name and overrides); run nothing.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or table.")] = False,
) -> None:
    """Run a study: many runs of a spec over axes of overrides, on local processes or Dask.

    Writes DIR/runs/NAME.mcap and NAME.json per run (NAME from its overrides), DIR/summary.csv
    (one row per run, streamed as runs finish) and DIR/study.json. A re-run skips the runs
    whose metrics file records the same spec hash. Plot with `vkc plot DIR`.

    Exit codes:

    0 every run finished and passed its `expect:` checks

    1 invalid study, or some run invalid, failed or with a failed `expect:`

    2 usage error · 130 interrupted (finished runs and the summary are kept)
    """
    from vkctask.study import (
        CliOptions,
        StudyInterrupted,
        is_study_file,
        load_study,
        make_executor,
        plan_study,
        run_study,
        study_from_spec,
    )

    cli = CliOptions(
        grids=grids or (),
        zips=zips or (),
        sets=sets or (),
        repeats=repeats,
        seed_paths=seed_paths or (),
        metrics=metrics or (),
    )
    if is_study_file(target):
        loaded = load_study(target, cli)
    else:
        from vkctask.spec import load_spec

        load_spec(target, list(sets or ()))  # a bad spec is reported as a spec, with its own lines
        loaded = study_from_spec(target, cli)
    plan = plan_study(loaded, out or Path("sweeps") / loaded.name, resume=not force)
    if where:
        plan = _select(plan, where)
    console = Console(highlight=False)
    if list_only:
        for task in plan.tasks:
            typer.echo(f"{task.name}\t{' '.join(task.overrides)}")
        return
    workers = jobs or os.cpu_count() or 1
    bar: Progress | None = None
    on_record = None
    counts = {"ok": 0, "bad": 0}
    if not quiet:
        bar = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("[green]{task.fields[ok]} ok[/] [red]{task.fields[bad]} failed[/]"),
            TimeElapsedColumn(),
            console=console,
            transient=True,
        )
        bar_id = bar.add_task(plan.name, total=len(plan.tasks), ok=0, bad=0)

        def on_record(record: object) -> None:
            status = getattr(record, "status", "")
            counts["ok" if status == "ok" else "bad"] += status != "interrupted"
            assert bar is not None
            bar.update(bar_id, advance=1, ok=counts["ok"], bad=counts["bad"])

    from vkctask.launch import INTERRUPT

    # From here Ctrl-C is a KeyboardInterrupt (the launcher's ``raising`` scope; its immediate
    # exit again afterwards) that this code handles: while the executor starts, what was
    # started is stopped (DaskExecutor closes its cluster); during the study, run_study stops
    # the workers, keeps every finished run and writes the summary.
    with INTERRUPT.raising():
        try:
            ex = make_executor(executor.value, workers, scheduler)
        except KeyboardInterrupt:
            typer.echo("interrupted before any run started", err=True)
            sys.exit(EXIT_INTERRUPTED)
        try:
            if bar is not None:
                bar.update(bar_id, description=f"{plan.name} ({ex.description})")
                with bar:
                    result = run_study(plan, ex, on_record=on_record)
            else:
                result = run_study(plan, ex)
        except StudyInterrupted as err:
            typer.echo(str(err), err=True)
            sys.exit(EXIT_INTERRUPTED)
        except KeyboardInterrupt:  # after the executor started, before run_study took over
            ex.close()
            typer.echo("interrupted before any run started", err=True)
            sys.exit(EXIT_INTERRUPTED)
    if quiet:
        bad = result.total - result.counts.get("ok", 0)
        if bad:
            typer.echo(f"{bad} of {result.total} runs not ok (see {result.summary})", err=True)
        typer.echo(str(result.summary))
    else:
        print_table(console, plan, result)
    if not result.ok:
        sys.exit(EXIT_INVALID)
