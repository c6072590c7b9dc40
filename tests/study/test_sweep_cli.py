"""`vkc sweep` end to end, the one-line form: a table, a failed run's row, exit 1; then
`vkc plot DIR` draws the study."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.study.conftest import TWOARM
from vkctask.log import LogReader


def _vkc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vkctask", *args], capture_output=True, text=True, timeout=300
    )


def test_one_line_sweep_then_plot(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    grid = ["--grid", "controller.rate_hz=[100, 200, -5]", "--set", "simulation.duration=0.2"]
    listed = _vkc("sweep", str(TWOARM), *grid, "--list", "-o", str(out))
    assert listed.returncode == 0, listed.stderr
    assert [line.split("\t")[0] for line in listed.stdout.splitlines()] == [
        "rate_hz=100",
        "rate_hz=200",
        "rate_hz=-5",
    ]
    assert not out.exists()

    proc = _vkc("sweep", str(TWOARM), *grid, "-j", "2", "-o", str(out), "-m", "chi_dot_norm.max")
    assert proc.returncode == 1, proc.stderr  # one run is invalid
    assert "Traceback" not in proc.stderr
    assert "twoarm_vkc_sweep: 3 of 3 runs" in proc.stdout
    assert "rate_hz=-5: invalid:" in proc.stdout
    with (out / "summary.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["rate_hz"], r["status"]) for r in rows] == [
        ("100", "ok"),
        ("200", "ok"),
        ("-5", "invalid"),
    ]
    assert float(rows[0]["chi_dot_norm.max"]) > 0

    plot = _vkc("plot", str(out), "-o", str(tmp_path / "plots"))
    assert plot.returncode == 0, plot.stderr
    assert (tmp_path / "plots" / "twoarm_vkc_sweep_chi_dot_norm.max.png").is_file()
    assert "1 unfinished run(s) left out" in plot.stderr


def test_ctrl_c_stops_the_sweep_keeps_finished_runs_and_a_rerun_continues(tmp_path: Path) -> None:
    """A real Ctrl-C (SIGINT to the process group, as a terminal sends it) during a sweep."""
    out = tmp_path / "sweep"
    args = [
        sys.executable,
        "-m",
        "vkctask",
        "sweep",
        str(TWOARM),
        "--grid",
        # long enough that runs are still under way 0.3 s after the first one finished: with
        # the native tick a 1.5 s run ends in well under a second, and the whole sweep could end
        # before the Ctrl-C (exit by SIGINT's default action, -2, after the handler is gone)
        "simulation.duration=[1.0, 4.0, 4.5, 5.0, 5.5, 6.0]",
        "-j",
        "2",
        "-q",
        "-o",
        str(out),
    ]

    def default_sigint() -> None:  # a background job of a non-interactive shell ignores it
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(
        args,
        start_new_session=True,
        preexec_fn=default_sigint,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 240
        while not list((out / "runs").glob("*.json")) and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.3)  # the next runs are under way
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert "interrupted after" in err
    with (out / "summary.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    finished = sorted(p.stem for p in (out / "runs").glob("*.json"))
    assert 1 <= len(rows) < 6
    assert sorted(r["run"] for r in rows) == finished
    assert all(r["status"] == "ok" for r in rows)
    for log in (out / "runs").glob("*.mcap"):  # finished and interrupted runs' logs read
        topics = LogReader(log).topics()  # an interrupted run may stop before its first tick
        if log.stem in finished:
            assert topics.get("/joint_states", 0) > 0, (log, topics)

    again = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    with (out / "summary.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == ["ok"] * 6
