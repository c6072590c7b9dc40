"""The documentation cannot drift from the code.

* ``docs/cli.md`` is generated from the typer app and must equal a fresh rendering;
* every ``vkc`` command line a page shows (fenced, indented or inline) names a command and
  options that exist;
* every Python block runs as written (from the repository root);
* every relative link between pages points at a file that exists.

``tests/docs/test_tutorial.py`` goes further for the tutorial: it runs the page's shell blocks
in order, as a new user would, and so validates and runs the spec it shows.
"""

from __future__ import annotations

import os
import re
import shlex
from pathlib import Path
from typing import Any

import pytest
import typer

from vkctask.cli import _register, app
from vkctask.cli.reference import render

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])

FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", flags=re.S | re.M)
#: ``<!-- file: NAME -->`` right before a fenced block: the block is that file's content.
FILE_MARK = re.compile(r"<!--\s*file:\s*(\S+)\s*-->\s*\n```")


def _rel(page: Path) -> str:
    return str(page.relative_to(ROOT))


def fenced(page: Path, lang: str) -> list[str]:
    """The fenced blocks of one language on ``page``, in order, except the blocks a page marks
    ``<!-- file: NAME -->``: those are files of the page's own walk-through, which
    ``tests/docs/test_tutorial.py`` writes and runs in place."""
    text = page.read_text(encoding="utf-8")
    return [
        m[2]
        for m in FENCE.finditer(text)
        if m[1] == lang and not FILE_MARK.search(text[max(0, m.start() - 200) : m.start() + 3])
    ]


def _commands() -> dict[str, Any]:
    _register()
    group = typer.main.get_command(app)
    return dict(getattr(group, "commands", {}))


def vkc_lines(page: Path) -> list[str]:
    """Every ``vkc ...`` command line on a page: in fenced shell blocks, indented blocks, and
    inline code spans. Continuation backslashes are joined; comments are dropped."""
    text = page.read_text(encoding="utf-8").replace("\\\n", " ")
    found: list[str] = []
    for line in text.splitlines():
        stripped = line.strip().removeprefix("$ ")
        for part in re.split(r"&&|\|\||;|\|", stripped):
            part = part.split(" #", 1)[0].strip()
            if part.startswith("vkc ") and "`" not in part:
                found.append(part)
        found.extend(span.strip() for span in re.findall(r"`(vkc [^`]+)`", line) if "…" not in span)
    return found


def test_cli_reference_is_current() -> None:
    """``docs/cli.md`` equals what the app renders now (regenerate: see the page's header)."""
    page = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    assert page == render(), "docs/cli.md is stale: python -m vkctask.cli.reference > docs/cli.md"


def test_cli_reference_lists_every_command_and_option() -> None:
    page = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    for name, command in _commands().items():
        assert f"## `vkc {name}`" in page
        for param in command.params:
            for opt in getattr(param, "opts", []):
                if opt.startswith("-"):
                    assert f"`{opt}`" in page, f"vkc {name} {opt} missing from docs/cli.md"


def test_cli_reference_gives_every_command_its_exit_codes() -> None:
    """Each command's section says how it exits, and no table row has a stray pipe."""
    page = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    sections = page.split("\n## `vkc ")[1:]
    assert len(sections) == len(_commands())
    for section in sections:
        name = section.split("`", 1)[0]
        assert re.search(r"[Ee]xit (codes?:?\s*)?\d", section), f"vkc {name}: no exit codes"
        header = next((ln for ln in section.splitlines() if ln.startswith("| argument")), None)
        for row in section.splitlines():
            if header is not None and row.startswith("| `"):
                cells = re.split(r"(?<!\\)\|", row)
                assert len(cells) == len(header.split("|")), f"vkc {name}: {row}"


def _check_command_line(line: str, commands: dict[str, Any]) -> list[str]:
    try:
        words = shlex.split(line)
    except ValueError:
        words = line.split()
    if len(words) < 2 or words[1].startswith("-") or not re.fullmatch(r"[a-z-]+", words[1]):
        return []  # `vkc --help`, or prose such as "vkc commands"
    name = words[1]
    if name not in commands:
        return [f"unknown command `vkc {name}` in: {line}"]
    known = {"-h", "--help"}
    for param in commands[name].params:
        known.update(getattr(param, "opts", []))
        known.update(getattr(param, "secondary_opts", []))
    problems = []
    for word in words[2:]:
        if word.startswith("-") and len(word) > 1 and not re.fullmatch(r"-\d.*", word):
            opt = word.split("=", 1)[0]
            if opt not in known:
                problems.append(f"`vkc {name}` has no option {opt}: {line}")
    return problems


@pytest.mark.parametrize("page", PAGES, ids=_rel)
def test_every_command_shown_exists(page: Path) -> None:
    commands = _commands()
    problems = [p for line in vkc_lines(page) for p in _check_command_line(line, commands)]
    assert not problems, "\n".join(problems)


def test_the_option_check_catches_a_wrong_option() -> None:
    """The check above is not vacuous: a made-up option and command are reported."""
    commands = _commands()
    assert _check_command_line("vkc run specs/x.yaml --no-such-option", commands)
    assert _check_command_line("vkc frobnicate specs/x.yaml", commands)
    assert not _check_command_line("vkc run specs/x.yaml --duration 1 -q", commands)


@pytest.mark.parametrize("page", [p for p in PAGES if fenced(p, "python")], ids=_rel)
def test_python_blocks_run(page: Path) -> None:
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        for code in fenced(page, "python"):
            exec(compile(code, _rel(page), "exec"), {"__name__": "__doc_example__"})
    finally:
        os.chdir(cwd)


LINK = re.compile(r"\]\(([^)#\s]+)(#[^)]*)?\)")


@pytest.mark.parametrize("page", PAGES, ids=_rel)
def test_relative_links_resolve(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    missing = [
        target
        for target, _ in LINK.findall(text)
        if "://" not in target and not (page.parent / target).exists()
    ]
    assert not missing, f"{_rel(page)} links to missing files: {missing}"
