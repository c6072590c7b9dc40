"""``vkc plot`` and ``vkc info``: output, exit codes, error messages."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from conftest import MakeLog
from typer.testing import CliRunner

import vkctask.cli.info_cmd
import vkctask.cli.plot_cmd  # noqa: F401  (registers the commands on app)
from vkctask.cli import app
from vkctask.errors import LogError

runner = CliRunner()


def test_plot_writes_every_figure_and_prints_the_files(make_log: MakeLog, tmp_path: Path) -> None:
    path = make_log()
    result = runner.invoke(app, ["plot", str(path), "-o", str(tmp_path / "figs")])
    assert result.exit_code == 0, result.output
    written = sorted(line.split(" ", 1)[1] for line in result.stdout.splitlines())
    assert [Path(p).name for p in written] == sorted(
        f"run_{n}.png"
        for n in ("fig3", "fig4", "fig5", "constraints", "closed_loop", "solver", "scene")
    )
    assert all(Path(p).is_file() for p in written)


def test_plot_reports_missing_channels_and_exits_1(make_log: MakeLog, tmp_path: Path) -> None:
    path = make_log("partial.mcap", topics=("/vkc", "/constraints"))
    result = runner.invoke(
        app, ["plot", str(path), "-o", str(tmp_path), "--figure", "fig4,fig5", "-f", "svg"]
    )
    assert result.exit_code == 1
    assert result.stdout.strip() == f"wrote {tmp_path / 'partial_fig5.svg'}"
    assert "error: fig4 needs /metrics" in result.stderr
    assert "has no channel /metrics" in result.stderr


def test_plot_by_default_draws_what_the_log_supports(make_log: MakeLog, tmp_path: Path) -> None:
    """A master-slave run has no /vkc: fig5 is skipped with the reason, the rest is drawn
    (and a kinematic run has no /physics)."""
    topics = ("/joint_states", "/command", "/constraints", "/metrics", "/solver")
    path = make_log("ms.mcap", topics=topics)
    result = runner.invoke(app, ["plot", str(path), "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert len(result.stdout.splitlines()) == 5
    assert [line for line in result.stderr.splitlines() if line.startswith("skipped")] == [
        f"skipped: fig5 needs /vkc, /constraints: {path} has no channel /vkc "
        "(a run without a VKC: method master_slave or naive)",
        f"skipped: scene needs /tf: {path} has no channel /tf",
        f"skipped: physics needs /physics: {path} has no channel /physics "
        "(a run of the kinematic engine; simulation.engine mujoco writes it)",
    ]


def test_plot_fails_when_nothing_can_be_drawn(make_log: MakeLog, tmp_path: Path) -> None:
    path = make_log("bare.mcap", topics=("/joint_states",))
    result = runner.invoke(app, ["plot", str(path), "-o", str(tmp_path / "none")])
    assert result.exit_code == 1
    assert result.stdout == "" and len(result.stderr.splitlines()) == 8  # every figure
    assert all(line.startswith("error: ") for line in result.stderr.splitlines())
    assert not (tmp_path / "none").exists()


def test_plot_compare_and_usage_errors(make_log: MakeLog, tmp_path: Path) -> None:
    a, b = make_log("a.mcap"), make_log("b.mcap", spec_name="master_slave")
    result = runner.invoke(
        app, ["plot", str(a), "--compare", str(b), "-o", str(tmp_path), "--figure", "fig4"]
    )
    assert result.exit_code == 0, result.output
    assert result.stdout.strip().endswith("a_compare_fig4.png")
    result = runner.invoke(app, ["plot", str(a), str(b)])
    assert result.exit_code == 2 and "--compare" in result.output
    result = runner.invoke(app, ["plot", str(a), "--figure", "fig9"])
    assert result.exit_code == 2 and "unknown figure fig9" in result.output
    result = runner.invoke(app, ["plot", str(a), "--format", "jpg"])
    assert result.exit_code == 2


def test_plot_of_a_file_that_is_not_mcap(tmp_path: Path) -> None:
    """One error line (not one per figure), exit 1, no traceback."""
    bogus = tmp_path / "x.mcap"
    bogus.write_text("hello")
    proc = subprocess.run(
        [sys.executable, "-m", "vkctask", "plot", str(bogus), "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
        timeout=60,
    )
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [
        f"error: {bogus} is not an MCAP file (its first bytes are not the MCAP magic)"
    ]


def test_info_describes_the_log(make_log: MakeLog) -> None:
    path = make_log()
    result = runner.invoke(app, ["info", str(path)])
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "spec: synthetic_fig5 (hash deadbeef)" in out
    assert "recovered from truncation: no" in out
    assert "duration: 5.950 s" in out
    assert "/metrics" in out and "vkctask.Metrics" in out
    assert "foxglove.FrameTransforms" in out
    assert "spec.yaml (application/yaml, 16 bytes)" in out
    lines = [ln.split() for ln in out.splitlines() if ln.startswith("  /")]
    assert {ln[0]: (int(ln[1]), ln[2]) for ln in lines}["/events"] == (1, "vkctask.Event")


def test_info_json_and_truncated(make_log: MakeLog, tmp_path: Path) -> None:
    path = make_log(ticks=2000)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:200_000])
    result = runner.invoke(app, ["info", str(cut), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert info["truncated"] is True
    assert info["spec_name"] == "synthetic_fig5" and info["spec_hash"] == "deadbeef"
    assert 0 < info["topics"]["/metrics"]["messages"] < 2000
    assert info["attachments"] == {"spec.yaml": {"media_type": "application/yaml", "bytes": 16}}
    text = runner.invoke(app, ["info", str(cut)]).stdout
    assert "recovered from truncation: yes" in text


def test_info_of_a_bad_file_raises_log_error(tmp_path: Path) -> None:
    bogus = tmp_path / "x.mcap"
    bogus.write_text("hello")
    result = runner.invoke(app, ["info", str(bogus)])
    assert isinstance(result.exception, LogError)


def test_vkc_info_error_message_and_exit_code(tmp_path: Path) -> None:
    bogus = tmp_path / "x.mcap"
    bogus.write_text("hello")
    proc = subprocess.run(
        [sys.executable, "-m", "vkctask", "info", str(bogus)],
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
        timeout=60,
    )
    assert proc.returncode == 1
    assert (
        proc.stderr.strip()
        == f"error: {bogus} is not an MCAP file (its first bytes are not the MCAP magic)"
    )
