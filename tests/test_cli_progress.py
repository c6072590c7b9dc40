"""``vkc run``'s progress bar: rich's where rich draws it (a terminal, or rich's environment
saying so), elsewhere its plain equivalent, which prints what rich's prints there (one empty
line per stop) without importing rich."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vkctask.cli import running as run_cmd

SPEC = Path(__file__).resolve().parents[1] / "specs" / "pr2_fig5.yaml"


def _plain_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for key in run_cmd._RICH_TERMINAL_ENV:
        monkeypatch.delenv(key, raising=False)


def _drive(bar: run_cmd.RichBar | run_cmd.PlainBar, stops: int) -> None:
    for k in (1, 50, 100):
        bar.show(k, 100, k * 0.005)
    for _ in range(stops):
        bar.stop()


@pytest.mark.parametrize("stops", [1, 2])  # an interrupted run stops the bar twice
def test_the_plain_bar_prints_what_richs_bar_prints_on_a_pipe_or_file(
    monkeypatch: pytest.MonkeyPatch, stops: int
) -> None:
    _plain_env(monkeypatch)
    printed = []
    for make in (lambda: run_cmd.RichBar("pr2_fig5"), run_cmd.PlainBar):
        out = io.StringIO()
        monkeypatch.setattr(sys, "stdout", out)
        assert not run_cmd.bar_drawn()
        _drive(make(), stops)
        monkeypatch.undo()
        _plain_env(monkeypatch)
        printed.append(out.getvalue())
    assert printed[0] == printed[1] == "\n" * stops


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_rich_draws_the_bar_on_a_terminal_or_where_its_environment_says_so(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    _plain_env(monkeypatch)
    monkeypatch.setattr(sys, "stdout", io.StringIO())
    assert not run_cmd.bar_drawn()
    assert isinstance(run_cmd.progress_bar("x"), run_cmd.PlainBar)
    for key in run_cmd._RICH_TERMINAL_ENV:
        monkeypatch.setenv(key, "1")
        assert run_cmd.bar_drawn(), key
        monkeypatch.delenv(key)
    monkeypatch.setattr(sys, "stdout", _Terminal())
    assert run_cmd.bar_drawn()


def test_a_run_printing_to_a_pipe_shows_its_summary_without_richs_progress_bar(
    tmp_path: Path,
) -> None:
    """The output is rich's summary table after the bar's empty line; rich's progress module
    is never imported, the table's modules are (while the writer finishes the file)."""
    env = {k: v for k, v in os.environ.items() if k not in run_cmd._RICH_TERMINAL_ENV}
    env["VKCTASK_CACHE_DIR"] = str(tmp_path / "cache")
    code = (
        "import sys\n"
        f"sys.argv = ['vkc', 'run', {str(SPEC)!r}, '-d', '0.05', '-o', "
        f"{str(tmp_path / 'r.mcap')!r}]\n"
        "from vkctask.launch import run\n"
        "try:\n"
        "    run()\n"
        "except SystemExit:\n"
        "    pass\n"
        "print('loaded:', [m in sys.modules for m in ('rich.progress', 'rich.table')])\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    assert out.stdout.startswith("\n")
    assert "pr2_fig5: vkc, 10 ticks, 0.05 s of 20 s simulated" in out.stdout
    assert "log: " in out.stdout and "r.mcap" in out.stdout  # rich wraps a long path
    assert out.stdout.strip().splitlines()[-1] == "loaded: [False, True]"
