"""``vkc check LOG [SPEC]``: expectations and baseline on an existing log, without re-running."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

import vkctask.cli.commands  # noqa: F401  (registers the commands)
from vkctask.cli import app
from vkctask.sim import run_spec
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()
CLAIMS = """
expect:
  - {metric: fallbacks, max: 0}
  - {metric: closed_loop.translation_error.max, after: 0.1, max: 1.0e-9}
  - {metric: twist_norm.right.p95, during: [0.1, 0.2], min: 0}
"""


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 0.3 s twoarm run with claims, and its spec file."""
    folder = tmp_path_factory.mktemp("check")
    text = (ROOT / "specs" / "twoarm_vkc.yaml").read_text(encoding="utf-8")
    text = text.replace("../robots", str(ROOT / "robots")).replace("duration: 5.0", "duration: 1")
    text = text.split("\nbaseline:")[0] + CLAIMS
    spec = folder / "claims.yaml"
    spec.write_text(text, encoding="utf-8")
    log = run_spec(load_spec(spec), log_path=folder / "run.mcap", duration=0.3, expect=False)
    return log.log_path, spec


def test_check_with_the_logs_own_spec(run: tuple[Path, Path]) -> None:
    log, _ = run
    res = runner.invoke(app, ["check", str(log)])
    assert res.exit_code == 1, res.output
    lines = res.output.splitlines()
    assert (
        lines[0] == "PASS fallbacks over the run: 0 (bound ≤ 0) [partial: only t < 0.3 s, "
        "the run was shortened from 1 s]"
    )
    assert lines[1].startswith("FAIL closed_loop.translation_error.max after 0.1 s: ")
    assert "> max 1e-09; worst sample" in lines[1] and "at t = 0.295 s" in lines[1]
    assert lines[1].endswith("[partial: only t < 0.3 s, the run was shortened from 1 s]")
    assert lines[2].startswith("PASS twist_norm.right.p95 during [0.1, 0.2] s: ")
    assert lines[-1] == "twoarm_vkc: 2 passed, 1 failed (2 on part of their window)"


def test_check_with_a_spec_overrides_and_its_baseline(run: tuple[Path, Path]) -> None:
    log, spec = run
    fixed = "expect[1].max=1.0e-3"
    res = runner.invoke(app, ["check", str(log), str(spec), "--set", fixed])
    assert res.exit_code == 0, res.output
    assert res.output.splitlines()[-1] == "twoarm_vkc: 3 passed (2 on part of their window)"
    base = f"baseline={{file: {spec.parent / 'b.json'}, duration: 0.3}}"
    res = runner.invoke(app, ["check", str(log), str(spec), "--set", fixed, "--set", base])
    assert res.exit_code == 1
    assert "  no baseline file; record it with pytest --vkc-update-baselines" in res.output
    assert res.output.splitlines()[-1].endswith("; baseline missing")


def test_an_unreadable_log_is_one_error_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_text("not a log")
    res = subprocess.run(
        [sys.executable, "-m", "vkctask", "check", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 1
    assert (
        res.stderr.strip()
        == f"error: {bad} is not an MCAP file (its first bytes are not the MCAP magic)"
    )
