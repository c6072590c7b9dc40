"""`vkc sweep` end to end, the one-line form: a table, a failed run's row, exit 1; then
`vkc plot DIR` draws the study."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

from tests.study.conftest import TWOARM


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
