"""``vkc run``'s plain command lines read without typer (``vkctask/cli/fast.py``): the same
arguments as typer passes the command, on a corpus of command lines; every other form left to
typer; and the same exit status and output, byte for byte, as through typer."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from vkctask.cli import fast, running

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "pr2_fig5.yaml"

PLAIN = [
    ["run", "a.yaml"],
    ["run", "a.yaml", "-q"],
    ["run", "-q", "a.yaml", "--strict"],
    ["run", "a.yaml", "-o", "out/x.mcap", "--duration", "0.5"],
    ["run", "--out=x.mcap", "a.yaml", "--duration=1e-2", "--quiet"],
    ["run", "a.yaml", "-s", "controller.rate_hz=100", "--set", "x=[1, 2]", "--set=y=z"],
    ["run", "a.yaml", "-d", " 2 "],
    ["run", "a.yaml", "-d", "inf"],
    ["run", "a.yaml", "-d", "1_0"],
    ["run", "dir with space/a=b.yaml", "-o", "o=p.mcap"],
]

NOT_PLAIN = [
    [],
    ["run"],
    ["validate", "a.yaml"],
    ["run", "--help"],
    ["run", "a.yaml", "-h"],
    ["run", "a.yaml", "b.yaml"],
    ["run", "a.yaml", "--"],
    ["run", "-", "-q"],
    ["run", "a.yaml", "-qo", "x.mcap"],
    ["run", "a.yaml", "-ox.mcap"],
    ["run", "a.yaml", "-o=x.mcap"],
    ["run", "a.yaml", "-o"],
    ["run", "a.yaml", "-o", "-q"],
    ["run", "a.yaml", "--out="],
    ["run", "a.yaml", "-d", "-1"],
    ["run", "a.yaml", "-d", "soon"],
    ["run", "a.yaml", "-d", "1", "-d", "2"],
    ["run", "a.yaml", "-q", "-q"],
    ["run", "a.yaml", "--quiet=yes"],
    ["run", "a.yaml", "--no-quiet"],
    ["run", "a.yaml", "--verbose"],
]


def _typers_arguments(argv: list[str], monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    import vkctask.cli.run_cmd  # noqa: F401  (registers the command)
    from vkctask.cli import app

    seen: list[dict[str, Any]] = []

    def record(spec: Any, out: Any, sets: Any, duration: Any, quiet: Any, strict: Any) -> None:
        seen.append(dict(spec=spec, out=out, sets=sets, duration=duration, quiet=quiet))
        seen[-1]["strict"] = strict

    monkeypatch.setattr(running, "run_command", record)
    result = CliRunner().invoke(app, argv)
    assert result.exit_code == 0, result.output
    return seen[0]


@pytest.mark.parametrize("argv", PLAIN, ids=" ".join)
def test_a_plain_command_line_gives_the_command_typers_arguments(
    argv: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    parsed = fast.parse_run(argv)
    assert parsed is not None
    assert parsed == _typers_arguments(argv, monkeypatch)
    assert [type(v) for v in parsed.values()] == [
        type(v) for v in _typers_arguments(argv, monkeypatch).values()
    ]


@pytest.mark.parametrize("argv", NOT_PLAIN, ids=lambda a: " ".join(a) or "(none)")
def test_any_other_command_line_is_left_to_typer(argv: list[str]) -> None:
    assert fast.parse_run(argv) is None


def test_a_spec_file_that_cannot_be_read_is_left_to_typer(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = tmp_path / "a.yaml"
    spec.write_text("name: x\n")
    assert fast.parse_run(["run", str(spec)]) is not None
    monkeypatch.setattr(os, "access", lambda path, mode: False)
    assert fast.parse_run(["run", str(spec)]) is None  # click says it is not readable
    assert fast.parse_run(["run", str(tmp_path / "absent.yaml")]) is not None


def _vkc(argv: list[str], through: str, env: dict[str, str]) -> tuple[int, str, str, bool]:
    code = (
        "import sys\n"
        f"sys.argv = ['vkc', *{argv!r}]\n"
        "import vkctask.cli as cli\n"
        f"cli.main = cli.{through}\n"
        "from vkctask.launch import run\n"
        "try:\n"
        "    run()\n"
        "except SystemExit as exc:\n"
        "    code = exc.code\n"
        "sys.stdout.flush()\n"
        "sys.stderr.write(f'|typer={\"typer\" in sys.modules}|code={code}')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    err, tail = out.stderr.rsplit("|typer=", 1)
    typer_loaded, code_text = tail.split("|code=")
    return int(code_text), out.stdout, err, typer_loaded == "True"


def test_a_run_read_without_typer_exits_and_prints_as_through_typer(tmp_path: Path) -> None:
    """A warm run (-q: its output has no timings), a claim that fails, a spec that does not
    load, a --duration that is not a run: the same status, stdout and stderr either way, and
    typer imported only on typer's way."""
    env = {**os.environ, "VKCTASK_CACHE_DIR": str(tmp_path / "cache")}
    bad = tmp_path / "bad.yaml"
    bad.write_text(SPEC.read_text().replace("rate_hz: 200", "rate_hz: -1"))
    log = str(tmp_path / "r.mcap")
    cases = [
        ["run", str(SPEC), "-q", "-d", "0.05", "-o", log],
        [
            "run",
            str(SPEC),
            "-q",
            "-d",
            "0.05",
            "-o",
            log,
            "--set",
            "expect=[{metric: ticks, max: 1}]",
        ],
        ["run", str(bad), "-q", "-o", log],
        ["run", str(SPEC), "--duration", "0", "-o", log],
    ]
    _vkc(cases[0], "main", env)  # the spec's first run (stages verified) is not compared
    for argv in cases:
        code, out, err, loaded = _vkc(argv, "main", env)
        assert (code, out, err, loaded) == (*_vkc(argv, "typer_main", env)[:3], False), argv
        assert code == (0 if argv is cases[0] else 1), (argv, err)
