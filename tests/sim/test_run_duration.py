"""``vkc run --duration S``: a run shorter (or longer) than the spec's ``simulation.duration``.

The spec keeps its own duration, and with it the strict load-time checks of its file (every
``expect:`` window and every phase inside the run). The command-line duration only sets how
long this run simulates; what a shorter run does not cover is reported, as under
``pytest --vkc-duration``: a claim whose window lies beyond it is skipped, one it partly covers
is evaluated on what ran and marked partial, a later phase it never reaches is NOT REACHED.
``vkc check`` of such a log reports the same. Every shipped spec runs this way (the
before-stop smoke test runs each with ``--duration 0.5``, then plots it).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

import vkctask.cli.commands  # noqa: F401  (registers the commands)
from vkctask.cli import app
from vkctask.errors import SpecError
from vkctask.expect import check_log, spec_from_log, unreached_phases
from vkctask.expect.series import LogSeries
from vkctask.log import LogReader
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
SPECS = sorted((ROOT / "specs").glob("*.yaml"))
FIG5 = ROOT / "specs" / "pr2_fig5.yaml"
SWITCH = ROOT / "specs" / "pr2_fig4_switch.yaml"
TWOARM = ROOT / "specs" / "twoarm_vkc.yaml"
WIDE = {"COLUMNS": "250"}  # rich wraps at 80 columns when not on a terminal
runner = CliRunner()


def _vkc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vkctask", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_every_shipped_spec_runs_shortened_and_its_log_checks(path: Path, tmp_path: Path) -> None:
    out = tmp_path / "short.mcap"
    res = runner.invoke(app, ["run", str(path), "--duration", "0.1", "-q", "-o", str(out)])
    assert res.exit_code == 0, res.output
    spec = load_spec(path)
    log = LogSeries.open(str(out))
    assert log.info.ticks == round(0.1 * spec.controller.rate_hz)
    # The log carries the spec as written (its own duration), so vkc check judges the same.
    assert spec_from_log(log).simulation.duration == spec.simulation.duration
    checked = runner.invoke(app, ["check", str(out)])
    assert checked.exit_code == 0, checked.output


@pytest.fixture(scope="module")
def fig5_short(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """``vkc run specs/pr2_fig5.yaml --duration 0.5`` (the paper's 20 s run, its claims on
    ``after: 5``) and what it printed."""
    out = tmp_path_factory.mktemp("fig5") / "fig5.mcap"
    res = runner.invoke(app, ["run", str(FIG5), "--duration", "0.5", "-o", str(out)], env=WIDE)
    assert res.exit_code == 0, res.output
    return out, res.output


def test_fig5_shortened_skips_the_late_claims_and_marks_the_partial_ones(
    fig5_short: tuple[Path, str],
) -> None:
    out, text = fig5_short
    assert "pr2_fig5: vkc, 100 ticks, 0.5 s of 20 s simulated" in text
    spec = load_spec(FIG5)
    late = [e for e in spec.expect if e.after is not None and e.after >= 0.5]
    assert late  # the spec's own claims on the settled run (after: 5)
    lines = text.splitlines()
    for e in late:
        skip = [ln for ln in lines if ln.startswith(f"expect {e.metric} after {e.after:g} s: ")]
        assert skip and "skip not evaluated: the window starts after this 0.5 s run" in skip[0]
    partial = [ln for ln in lines if ln.startswith("expect ") and ": pass " in ln]
    assert partial  # whole-run claims: evaluated on the 0.5 s, and said so (not markup)
    for ln in partial:
        assert ln.endswith("[partial: only t < 0.5 s, the run was shortened from 20 s]"), ln
    assert out.exists() and not LogReader(out).truncated


def test_vkc_check_reports_the_shortened_log_the_same_way(fig5_short: tuple[Path, str]) -> None:
    out, _ = fig5_short
    res = runner.invoke(app, ["check", str(out)])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    spec = load_spec(FIG5)
    skipped = [ln for ln in lines if ln.startswith("SKIP ")]
    n_late = sum(e.after is not None and e.after >= 0.5 for e in spec.expect)
    assert len(skipped) >= n_late
    assert all("not evaluated: the window" in ln for ln in skipped)
    n = len(spec.expect)
    passed = n - len(skipped)
    partly = f"({passed} on part of their window)"
    assert lines[-1] == f"pr2_fig5: {passed} passed, {len(skipped)} not evaluated {partly}"


def test_quiet_says_in_one_line_what_the_shortened_run_left_out(tmp_path: Path) -> None:
    out = tmp_path / "q.mcap"
    res = runner.invoke(app, ["run", str(FIG5), "-d", "0.1", "-q", "-o", str(out)])
    assert res.exit_code == 0, res.output
    spec = load_spec(FIG5)
    result = check_log(out)
    assert res.stdout.strip() == str(out)
    assert res.stderr.strip() == (
        f"note: --duration ran 0.1 s of the spec's 20 s: {len(result.skipped)} claim(s) not "
        f"evaluated, {len(result.partial)} evaluated on part of their window"
    )
    assert len(result.skipped) + len(result.partial) == len(spec.expect)


def test_a_phase_after_the_end_is_reported_not_reached(tmp_path: Path) -> None:
    out = tmp_path / "switch.mcap"
    res = runner.invoke(app, ["run", str(SWITCH), "-d", "0.5", "-o", str(out)], env=WIDE)
    assert res.exit_code == 0, res.output
    line = "NOT REACHED phase master_slave (from t = 10 s): the run ends at 0.5 s"
    assert line in res.output.splitlines()
    quiet = runner.invoke(app, ["run", str(SWITCH), "-d", "0.5", "-q", "-o", str(out)])
    note = quiet.stderr.strip()  # the spec's own claims over the run are partly evaluated too
    assert note.startswith("note: --duration ran 0.5 s of the spec's 20 s: "), note
    assert note.endswith("1 phase(s) not reached"), note
    checked = runner.invoke(app, ["check", str(out)])
    assert checked.exit_code == 0 and line in checked.output.splitlines()
    # The log holds one phase only: no switch event.
    events = [m for _, m in LogReader(out).messages("/events") if m["kind"] == "phase"]
    assert [e["message"] for e in events] == ["phase vkc: vkc from t = 0 s"]


def test_a_phase_is_reached_iff_its_switch_tick_is_a_tick_of_the_run() -> None:
    spec = load_spec(SWITCH)  # master_slave from 10 s, at 200 Hz: switch at tick 2000
    assert [p.name for p in unreached_phases(spec, 2000, 200.0)] == ["master_slave"]
    assert unreached_phases(spec, 2001, 200.0) == []
    (p,) = unreached_phases(spec, 100, 200.0)
    assert (p.start, p.run_end) == (10.0, 0.5)
    assert unreached_phases(load_spec(FIG5), 1, 200.0) == []  # no later phase


def test_a_claim_failing_on_a_partial_window_fails_and_says_partial(tmp_path: Path) -> None:
    claim = "expect=[{metric: ticks, min: 1000}]"  # 20 ticks in 0.1 s
    res = runner.invoke(
        app, ["run", str(TWOARM), "-d", "0.1", "-q", "-o", str(tmp_path / "f.mcap"), "-s", claim]
    )
    assert res.exit_code == 1
    (fail,) = [ln for ln in res.stderr.splitlines() if ln.startswith("expect ")]
    assert fail.startswith("expect ticks over the run: FAIL 20 < min 1000")
    assert fail.endswith("[partial: only t < 0.1 s, the run was shortened from 5 s]")


def test_a_longer_run_than_the_spec_is_not_partial(tmp_path: Path) -> None:
    out = tmp_path / "long.mcap"
    sets = ["-s", "simulation.duration=0.05", "-s", "expect=[{metric: ticks, approx: 40}]"]
    res = runner.invoke(app, ["run", str(TWOARM), "-d", "0.2", "-q", "-o", str(out), *sets])
    assert res.exit_code == 0, res.output
    assert res.stderr == ""
    (o,) = check_log(out).outcomes
    assert o.status == "pass" and o.value == 40 and not o.partial


def test_the_spec_files_own_duration_keeps_the_strict_checks() -> None:
    res = runner.invoke(app, ["run", str(FIG5), "--set", "simulation.duration=0.5", "-q"])
    assert isinstance(res.exception, SpecError)
    spec = load_spec(FIG5)
    want = {f"expect[{i}].after" for i, e in enumerate(spec.expect) if e.after is not None}
    assert want and {i.path for i in res.exception.issues} == want
    assert all("starts at or after the end of the run" in i.message for i in res.exception.issues)
    switch = runner.invoke(app, ["validate", str(SWITCH), "--set", "simulation.duration=0.5"])
    assert isinstance(switch.exception, SpecError)
    (issue,) = switch.exception.issues
    assert issue.path == "phases[0].start" and "before the end of the run" in issue.message


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("0", "must be a finite time > 0 s (got 0)"),
        ("-2", "must be a finite time > 0 s (got -2)"),
        ("nan", "must be a finite time > 0 s (got nan)"),
        ("0.001", "must cover at least one control tick of 1/rate_hz = 0.005 s (got 0.001 s)"),
    ],
)
def test_a_duration_on_the_command_line_obeys_the_spec_rules(
    value: str, message: str, tmp_path: Path
) -> None:
    out = tmp_path / "x.mcap"
    proc = _vkc("run", str(FIG5), "-q", "--duration", value, "-o", str(out))
    assert proc.returncode == 1
    assert proc.stderr.splitlines() == [f"<--duration {float(value):g}>: {message}"]
    assert not out.exists()


def test_a_bad_duration_is_reported_with_the_spec_errors(tmp_path: Path) -> None:
    proc = _vkc("run", str(FIG5), "-q", "-d", "0", "-s", "controller.rate_hz=-1")
    assert proc.returncode == 1
    lines = proc.stderr.splitlines()
    assert lines[-1] == "<--duration 0>: must be a finite time > 0 s (got 0)"
    assert any("controller.rate_hz" in ln for ln in lines[:-1]), lines
