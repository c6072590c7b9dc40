"""What ``vkc run`` does once its command line is read (:func:`run_command`), without typer:
the typer command (:mod:`vkctask.cli.run_cmd`) and a plain command line read without typer
(:mod:`vkctask.cli.fast`) both call it, so both print and exit alike.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vkctask.cli.output import EXIT_INTERRUPTED, EXIT_INVALID, echo
from vkctask.cli.spec_load import load_spec_from_cli

if TYPE_CHECKING:
    from rich.console import Console

    from vkctask.sim.runner import RunResult

# rich is imported where it prints: the progress bar once the first tick is done, and only
# where it is drawn (a terminal: PlainBar elsewhere); the summary table's modules while the
# writer finishes the file after the last tick (run_spec's prepare). `vkc run --quiet` never
# loads it, and no run waits for it to start.


def _fmt(x: float) -> str:
    return f"{x:.3g}" if x != 0 else "0"


def _span(result: RunResult, full: float | None) -> str:
    """``0.5 s`` simulated, or ``0.5 s of 20 s`` when ``--duration`` shortened the run."""
    got = result.summary.sim_duration
    return f"{got:g} s" + (f" of {full:g} s" if full is not None and got < full - 1e-9 else "")


def shortened_note(result: RunResult, full: float) -> str | None:
    """One line on what a shortened run left out (claims not or partly evaluated, phases
    not reached), or ``None`` when it left out nothing.
    """
    skipped = sum(e.status == "skipped" for e in result.expectations)
    partial = sum(e.partial for e in result.expectations)
    parts = [f"{skipped} claim(s) not evaluated"] if skipped else []
    parts += [f"{partial} evaluated on part of their window"] if partial else []
    parts += [f"{len(result.unreached)} phase(s) not reached"] if result.unreached else []
    if not parts:
        return None
    got = result.summary.sim_duration
    return f"note: --duration ran {got:g} s of the spec's {full:g} s: {', '.join(parts)}"


def print_summary(console: Console, result: RunResult, full: float | None = None) -> None:
    """The end-of-run table: each constraint, the closed loop, slack costs, tick times;
    ``full`` is the spec's ``simulation.duration`` (for a run shortened by ``--duration``).
    """
    from rich.markup import escape
    from rich.table import Table

    from vkctask.metrics import median, percentile

    s = result.summary
    title = f"{s.name}: {s.method}, {s.ticks} ticks, {_span(result, full)} simulated"
    table = Table(title=title)
    width = max([len("constraint"), *(len(c.name) for c in s.constraints)])
    table.add_column("constraint", min_width=width, no_wrap=True)
    table.add_column("stage", no_wrap=True)
    for col in ("satisfied", "worst violation", "final slack cost"):
        table.add_column(col, justify="right")
    for cs in s.constraints:
        ok = "[green]yes[/]" if cs.satisfied else "[red]no[/]"
        table.add_row(cs.name, cs.stage, ok, _fmt(cs.max_violation), _fmt(cs.final_slack_cost))
    console.print(table)
    m = s.metrics
    tt = np.asarray(s.tick_times) * 1e6 if len(s.tick_times) else np.zeros(1)
    lines = [
        "closed-loop error (max): "
        f"{_fmt(m.get('closed_loop.translation_error.max', 0.0))} m, "
        f"{_fmt(m.get('closed_loop.rotation_error.max', 0.0))} rad",
        f"dual-arm manipulability (12): mean {_fmt(m.get('dual_arm_manipulability.mean', 0.0))}, "
        f"CV {_fmt(m.get('dual_arm_manipulability.cv', 0.0))}",
        f"tick time: median {median(tt):.0f} µs, p99 {percentile(tt, 99):.0f} µs; "
        f"wall {s.wall_time:.2f} s = start-up {s.startup_time:.2f} + control "
        f"{s.control_time:.2f} + {s.engine} engine {s.engine_time:.2f} + logging "
        f"{s.logging_time:.2f} "
        f"({s.sim_duration / max(s.wall_time, 1e-9):.1f}× real time)",
    ]
    if s.fallbacks:
        lines.append(f"[yellow]{s.fallbacks} solver fallback(s); first at {s.first_fallback}[/]")
    if s.degraded:
        lines.append(
            f"[yellow]{s.degraded} degraded tick(s) (relaxed: hard rows as slack); "
            f"first at {s.first_degraded}[/]"
        )
    for line in lines:
        console.print(line)
    marks = {"pass": "[green]pass[/]", "fail": "[red]FAIL[/]", "skipped": "[yellow]skip[/]"}
    for e in result.expectations:
        # The message is text, not markup: "[partial: ...]" must show.
        what = escape(f"expect {e.metric} {e.window.describe()}:")
        console.print(f"{what} {marks[e.status]} {escape(e.message)}")
    for p in result.unreached:
        console.print(f"[yellow]{escape(p.line())}[/]")
    console.print(f"log: {result.log_path}")


#: The environment variables by which rich decides that a console that is not a terminal is
#: one anyway (or a terminal that is not interactive): where any is set, rich draws the bar.
_RICH_TERMINAL_ENV = (
    "FORCE_COLOR",
    "TTY_COMPATIBLE",
    "TTY_INTERACTIVE",
    "DATABRICKS_RUNTIME_VERSION",
)


def bar_drawn() -> bool:
    """Whether rich would draw the run's progress bar on stdout: stdout is a terminal, rich's
    environment may say it is one (:data:`_RICH_TERMINAL_ENV`), or this is IPython (rich
    detects Jupyter through it). Elsewhere (a pipe, a file: every benchmark, script and test)
    rich's bar draws nothing and prints one empty line each time it stops, which
    :class:`PlainBar` prints without importing rich.
    """
    import builtins

    if any(key in os.environ for key in _RICH_TERMINAL_ENV) or hasattr(builtins, "get_ipython"):
        return True
    isatty = getattr(sys.stdout, "isatty", None)
    try:
        return bool(isatty()) if isatty is not None else False
    except ValueError:  # a closed stream: not a terminal (rich's answer too)
        return False


class PlainBar:
    """The progress bar where rich draws none (:func:`bar_drawn`): what rich's transient
    ``Progress`` prints on a console that is not interactive, one empty line at each
    :meth:`stop`, without importing rich (rich's bar costs the run ~30-60 ms of CPU at its first
    tick, its import and its refresh thread; ``tests/cli/test_run_progress.py`` holds the two
    outputs equal).
    """

    def show(self, k: int, n: int, sim: float) -> None:
        """Nothing is drawn."""

    def stop(self) -> None:
        """Rich's ``Progress.stop`` on a console that is not interactive: an empty line."""
        sys.stdout.write("\n")
        sys.stdout.flush()


class RichBar:
    """The run's progress bar drawn by rich, started (transient: it disappears when stopped)."""

    def __init__(self, name: str) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[sim]:>7.2f} s simulated"),
            TextColumn("{task.fields[rate]:>8.0f} ticks/s"),
            TimeElapsedColumn(),
            console=Console(stderr=False, highlight=False),
            transient=True,
        )
        task = self.bar.add_task(name, total=1, sim=0.0, rate=0.0)
        self.bar.start()
        self.bar.start_task(task)

    def show(self, k: int, n: int, sim: float) -> None:
        """``k`` of ``n`` ticks done, ``sim`` s simulated."""
        task = self.bar.task_ids[0]
        elapsed = self.bar.tasks[0].elapsed or 1e-9
        self.bar.update(task, completed=k, total=n, sim=sim, rate=k / elapsed)

    def stop(self) -> None:
        """Stop it (stopping twice is harmless)."""
        self.bar.stop()


def progress_bar(name: str) -> RichBar | PlainBar:
    """The run's progress bar: rich's where it is drawn (:func:`bar_drawn`), else its plain
    equivalent.
    """
    return RichBar(name) if bar_drawn() else PlainBar()


def _prepare_summary() -> None:
    """The modules :func:`print_summary` prints with, imported while the run's writer finishes
    the file (``run_spec``'s ``prepare``).
    """
    import rich.console
    import rich.markup
    import rich.table  # noqa: F401


def run_command(
    spec: Path,
    out: Path | None,
    sets: list[str] | None,
    duration: float | None,
    quiet: bool,
    strict: bool,
) -> None:
    """``vkc run``: the command's arguments as typer passes them (see
    :func:`vkctask.cli.run_cmd.run` for their meaning and the exit codes).
    """
    from vkctask.launch import FINISH, INTERRUPT, RunStop
    from vkctask.sim.runner import RunInterrupted, run_spec  # cvxpy only when running

    loaded = load_spec_from_cli(spec, sets, duration=duration)
    progress_cb = None
    bar: RichBar | PlainBar | None = None
    if not quiet:
        dt = 1.0 / loaded.controller.rate_hz

        def progress_cb(k: int, n: int) -> None:
            # Made and started after the first tick (when Ctrl-C no longer exits at once),
            # stopped after the run.
            nonlocal bar
            if bar is None:
                bar = progress_bar(loaded.name)
            bar.show(k, n, k * dt)

    # Ctrl-C (when the launcher's handler is installed) and the start-up's collector pause
    stop = RunStop(INTERRUPT)
    try:
        with INTERRUPT.run_scope():
            result = run_spec(
                loaded,
                log_path=out,
                duration=duration,
                strict=strict,
                progress=progress_cb,
                stop=stop,
                prepare=None if quiet else _prepare_summary,
            )
    except RunInterrupted as err:
        FINISH.allow()  # the log is finalized, the writer process ended
        if bar is not None:
            bar.stop()  # before printing (stopping twice is harmless)
        echo(f"interrupted after {err.ticks} ticks; log written to {err.log_path}", err=True)
        sys.exit(EXIT_INTERRUPTED)
    finally:
        if bar is not None:
            bar.stop()
    # The log is finalized and its writer process ended: once its output is out, the process
    # may end without the interpreter's teardown (vkctask.launch.finish).
    FINISH.allow()
    if INTERRUPT.requested():  # pressed while the log was being finalized: the run is complete
        echo(f"interrupted; the run was complete, log written to {result.log_path}", err=True)
        sys.exit(EXIT_INTERRUPTED)
    for warning in result.warnings:
        echo(f"warning: {warning}", err=True)
    full = loaded.simulation.duration
    if quiet:
        failed = [e for e in result.expectations if not e.ok]
        for e in failed:
            echo(f"expect {e.metric} {e.window.describe()}: FAIL {e.message}", err=True)
        note = shortened_note(result, full)
        if note is not None:
            echo(note, err=True)
        echo(str(result.log_path))
    else:
        from rich.console import Console

        print_summary(Console(stderr=False, highlight=False), result, full)
    if not result.ok:
        sys.exit(EXIT_INVALID)
