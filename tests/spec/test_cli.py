"""``vkc validate`` and ``vkc schema``: exit codes, output lines, help, never a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

import vkctask.cli.commands  # noqa: F401  (registers the commands)
from vkctask.cli import app
from vkctask.errors import SpecError
from vkctask.spec import json_schema_text

from .conftest import BAD, GOOD_BASE, ROOT, SPECS

runner = CliRunner()


def _vkc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vkctask", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )


def test_valid_spec_prints_summary() -> None:
    result = runner.invoke(app, ["validate", str(SPECS / "pr2_fig5.yaml")])
    assert result.exit_code == 0, result.output
    line = result.output.strip()
    assert line.startswith(f"{SPECS / 'pr2_fig5.yaml'}: ok (method vkc, 2 stages, 17 DOF")
    assert "common 3 + right 7 + left 7" in line and "VKC 6" in line


def test_resolved_prints_every_default() -> None:
    result = runner.invoke(app, ["validate", "--resolved", str(GOOD_BASE)])
    assert result.exit_code == 0, result.output
    data = yaml.safe_load(result.output)
    assert data["controller"]["rate_hz"] == 200
    assert data["controller"]["solver"] == {"name": "daqp", "options": {}, "path": "fast"}
    assert data["output"] == {"log": "runs/good_base.mcap", "decimation": 1}
    assert data["controller"]["stages"][1]["constraints"][1]["name"] == "closed_loop"


def test_set_option_is_applied() -> None:
    result = runner.invoke(
        app, ["validate", "--resolved", str(GOOD_BASE), "--set", "controller.rate_hz=50"]
    )
    assert result.exit_code == 0, result.output
    assert yaml.safe_load(result.output)["controller"]["rate_hz"] == 50


def test_library_raises_spec_error_for_main_to_print() -> None:
    result = runner.invoke(app, ["validate", str(BAD / "08_negative_gain.yaml")])
    assert isinstance(result.exception, SpecError)


def test_schema_command_prints_the_schema() -> None:
    result = runner.invoke(app, ["schema"])
    assert result.exit_code == 0
    assert result.output == json_schema_text()


@pytest.mark.parametrize("command", [[], ["validate"], ["schema"]])
def test_help_reads_well(command: list[str]) -> None:
    result = runner.invoke(app, [*command, "--help"])
    assert result.exit_code == 0
    assert "Usage" in result.output
    if command == ["validate"]:
        for word in ("--set", "--resolved", "PATH=VALUE", "SPEC"):
            assert word in result.output


def test_invalid_spec_exits_1_with_one_line_per_error(tmp_path: Path) -> None:
    text = GOOD_BASE.read_text(encoding="utf-8")
    text = text.replace("duration: 1.0", "duration: -1").replace(
        "{type: closed_loop}", "{type: closed_loop, gain: -1}"
    )
    bad = tmp_path / "two_errors.yaml"
    bad.write_text(text.replace("../../robots", str(ROOT / "robots")), encoding="utf-8")
    proc = _vkc("validate", str(bad))
    assert proc.returncode == 1
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert lines == [
        f"{bad}:24:37: controller.stages[1].constraints[1].gain: must be > 0 (got -1)",
        f"{bad}:26:13: simulation.duration: must be > 0 (got -1)",
    ]


def test_override_error_exits_1() -> None:
    proc = _vkc("validate", str(GOOD_BASE), "--set", "controller.rate_hz=-1")
    assert proc.returncode == 1
    assert proc.stderr.strip() == (
        "<--set controller.rate_hz=-1>: controller.rate_hz: must be > 0 (got -1)"
    )


def test_missing_file_exits_1_without_traceback() -> None:
    proc = _vkc("validate", "no/such/spec.yaml")
    assert proc.returncode == 1
    assert (
        proc.stderr.strip() == "no/such/spec.yaml: cannot read spec file: No such file or directory"
    )


@pytest.mark.parametrize(
    "args", [["validate"], ["validate", "--bogus", "x.yaml"], ["nosuchcommand"]]
)
def test_usage_errors_exit_2(args: list[str]) -> None:
    proc = _vkc(*args)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "Usage" in proc.stderr


def test_every_bad_spec_exits_1_without_traceback() -> None:
    # One subprocess, every bad spec: checks main()'s formatting, not only the library's.
    code = (
        "import sys\n"
        "from vkctask.cli import main\n"
        "rcs = []\n"
        "for f in sys.argv[1:]:\n"
        "    sys.argv = ['vkc', 'validate', f]\n"
        "    try:\n"
        "        main()\n"
        "    except SystemExit as e:\n"
        "        rcs.append(e.code)\n"
        "    else:\n"
        "        rcs.append(0)\n"
        "print(rcs)\n"
    )
    files = sorted(str(p) for p in BAD.glob("[0-9]*.yaml"))
    proc = subprocess.run(
        [sys.executable, "-c", code, *files], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert proc.stdout.strip() == str([1] * len(files))
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.splitlines()) == len(files)


def _spec_with(tmp_path: Path, old: str, new: str) -> Path:
    text = GOOD_BASE.read_text(encoding="utf-8").replace("../../robots", str(ROOT / "robots"))
    assert old in text
    path = tmp_path / "spec.yaml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "is empty"),
        ("not xml at all", "is not well-formed XML: line 1, column 1: Start tag expected"),
        ("<robot name='x'>\n<link name='a'>\n", "is not well-formed XML: line 3, column 1"),
    ],
)
def test_a_broken_urdf_is_one_line_and_nothing_else(
    tmp_path: Path, content: str, message: str
) -> None:
    (tmp_path / "r.urdf").write_text(content)
    spec = _spec_with(tmp_path, f"{ROOT / 'robots'}/twoarm/twoarm.urdf", "r.urdf")
    proc = _vkc("validate", str(spec))
    assert proc.returncode == 1 and proc.stdout == ""
    (line,) = proc.stderr.splitlines()
    assert line.startswith(f"{spec}:3:") and "robot.urdf: URDF " in line and message in line


def test_validate_rejects_the_wrench_files_run_rejects(tmp_path: Path) -> None:
    (tmp_path / "w.csv").write_text("t,fx,fy,fz,tx,ty,tz\n0,0,0,0,0,0,0\n0.5,1,0,0,0,0\n")
    spec = _spec_with(
        tmp_path, "  duration: 1.0", "  duration: 1.0\n  wrench: {type: csv, path: w.csv}"
    )
    for command in ("validate", "run"):
        proc = (
            _vkc(command, str(spec), "-o", str(tmp_path / "x.mcap"))
            if command == "run"
            else (_vkc(command, str(spec)))
        )
        assert proc.returncode == 1, command
        (line,) = proc.stderr.splitlines()
        assert line == (
            f"{spec}:27:29: simulation.wrench.path: {tmp_path / 'w.csv'}:3: expected 7 columns "
            "(t, fx, fy, fz, tx, ty, tz), got 6"
        )
    assert not (tmp_path / "x.mcap").exists()


def test_the_same_rule_holds_in_a_spec_file(tmp_path: Path) -> None:
    spec = _spec_with(tmp_path, "duration: 1.0", "duration: 0.001")
    proc = _vkc("validate", str(spec))
    assert proc.returncode == 1
    assert "simulation.duration: must cover at least one control tick" in proc.stderr
