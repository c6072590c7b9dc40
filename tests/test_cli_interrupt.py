"""Ctrl-C at any moment of ``vkc run``: exit 130, one line on stderr, and the log finalized if
it was started. Start-up (imports, spec loading, controller build) exits at once; a running
simulation stops after the current tick and finalizes its log (see ``vkctask.launch``)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vkctask.launch import Interrupt
from vkctask.log import LogReader
from vkctask.sim import run_spec
from vkctask.sim.runner import RunInterrupted
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[1] / "specs"


def _start(out: Path, *extra: str) -> subprocess.Popen[bytes]:
    # The child must see SIGINT as a terminal would send it (not ignored, as a shell's
    # background job would have it).
    spec = str(SPECS / "twoarm_vkc.yaml")
    return subprocess.Popen(
        [sys.executable, "-m", "vkctask", "run", spec, "-o", str(out), "-d", "600", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "MPLBACKEND": "Agg"},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _interrupt_after(out: Path, delay: float, *extra: str) -> tuple[int, list[str]]:
    """SIGINT ``delay`` s after start; retried later if it hit the interpreter's own start-up
    (before any vkctask code runs, which no program can handle)."""
    for attempt in range(4):
        proc = _start(out, *extra)
        time.sleep(delay * (attempt + 1))
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        text = err.decode()
        if "Fatal Python error: init" not in text:
            return proc.returncode, text.splitlines()
    raise AssertionError("the interpreter never got past its start-up")


@pytest.mark.parametrize("delay", [0.5, 1.2])
def test_ctrl_c_during_start_up_exits_130_with_one_line(tmp_path: Path, delay: float) -> None:
    out = tmp_path / "run.mcap"
    code, lines = _interrupt_after(out, delay, "-q")
    assert code == 130, lines
    assert len(lines) == 1, lines
    assert lines[0].startswith("interrupted")
    if out.exists():  # the run had begun: its log is complete
        assert not LogReader(out).truncated


def test_ctrl_c_during_the_run_finalizes_the_log(tmp_path: Path) -> None:
    # With the progress bar (--quiet is tests/sim/test_runner.py's case).
    out = tmp_path / "run.mcap"
    proc = _start(out)
    deadline = time.monotonic() + 120
    while not (out.exists() and out.stat().st_size > 200_000):
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    lines = err.decode().splitlines()
    assert proc.returncode == 130
    assert len(lines) == 1 and lines[0].startswith("interrupted after "), lines
    assert lines[0].endswith(f"log written to {out}")
    log = LogReader(out)
    assert not log.truncated and log.topics()["/joint_states"] > 10


class _StopAfter:
    """A StopRequest that asks to stop after ``n`` polls (what a Ctrl-C does in a run)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.polls = 0
        self.begun = False

    def begin(self) -> None:
        self.begun = True

    def requested(self) -> bool:
        self.polls += 1
        return self.polls > self.n


def test_a_stop_request_ends_the_run_after_that_tick_with_a_complete_log(tmp_path: Path) -> None:
    spec = load_spec(SPECS / "twoarm_vkc.yaml")
    stop = _StopAfter(7)
    with pytest.raises(RunInterrupted) as info:
        run_spec(spec, log_path=tmp_path / "s.mcap", duration=1.0, stop=stop)
    assert stop.begun and info.value.ticks == 7
    log = LogReader(tmp_path / "s.mcap")
    assert not log.truncated
    assert log.topics()["/joint_states"] == 7


def test_an_ignored_sigint_stays_ignored() -> None:
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        state = Interrupt()
        assert not state.install() and not state.installed
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old)


def test_the_entry_point_installs_the_handler_before_importing_the_cli() -> None:
    code = (
        "import sys, signal, vkctask.launch as l\n"
        "assert 'typer' not in sys.modules and 'numpy' not in sys.modules\n"
        "l.INTERRUPT.install()\n"
        "print(signal.getsignal(signal.SIGINT) == l.INTERRUPT._handle)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


def test_raising_scope_restores_python_behaviour_for_code_that_cleans_up() -> None:
    """``vkc sweep`` shuts its workers down on KeyboardInterrupt: inside ``raising()`` the
    handler raises it (outside, it would exit the process at once)."""
    state = Interrupt()
    with state.raising(), pytest.raises(KeyboardInterrupt):
        state._handle(signal.SIGINT, None)
    assert state.requested()
