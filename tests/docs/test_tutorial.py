"""The tutorial runs as written: a new user's walk-through, block by block, in an empty folder.

``docs/tutorial.md``'s fenced blocks become one shell script, in page order: a ``sh`` block is
run as it stands; a block right after ``<!-- file: NAME -->`` is written to ``NAME`` first (the
page tells the reader to save it). Each ``<!-- expect: TEXT -->`` right after a ``sh`` block
(one or more, one per line) asserts that ``TEXT`` appears in what the commands printed. The
script runs with this environment's ``python`` and ``vkc`` first on ``PATH``, so
``pip install example-robot-data`` finds the test extra already installed and downloads
nothing.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "tutorial.md"

STEP = re.compile(
    r"(?:<!--\s*file:\s*(?P<file>\S+)\s*-->\s*\n)?```(?P<lang>\w*)[^\n]*\n(?P<body>.*?)^```"
    r"(?P<expects>(?:[ \t]*\n<!--\s*expect:.*?-->)*)",
    flags=re.S | re.M,
)
EXPECT = re.compile(r"<!--\s*expect:\s*(.*?)\s*-->", flags=re.S)


def walkthrough(text: str) -> tuple[str, list[str]]:
    """The page as one bash script, and the texts its output must contain."""
    lines = ["set -euo pipefail"]
    expects: list[str] = []
    for n, m in enumerate(STEP.finditer(text)):
        body = m["body"]
        if m["file"]:
            marker = f"VKC_TUTORIAL_EOF_{n}"
            lines += [
                f"mkdir -p {shlex.quote(str(Path(m['file']).parent))}",
                f"cat > {shlex.quote(m['file'])} <<'{marker}'",
                body.rstrip("\n"),
                marker,
            ]
        elif m["lang"] == "sh":
            lines += [f"echo '+ block {n}'", body]
        expects += EXPECT.findall(m["expects"])
    return "\n".join(lines) + "\n", expects


def test_walkthrough_parser_sees_files_commands_and_expectations() -> None:
    """The parser is not vacuous: files, commands and expectations are all picked up."""
    page = (
        "<!-- file: a/b.yaml -->\n```yaml\nversion: 1\n```\n\n```sh\nvkc validate a/b.yaml\n```\n"
        "<!-- expect: ok -->\n<!-- expect: two\n  lines -->\n\n```sh\nvkc run a/b.yaml\n```\n"
        "\n<!-- expect: not this block's -->\n"
    )
    script, expects = walkthrough(page)
    assert "cat > a/b.yaml <<'VKC_TUTORIAL_EOF_0'\nversion: 1\nVKC_TUTORIAL_EOF_0" in script
    assert "vkc validate a/b.yaml" in script and "vkc run a/b.yaml" in script
    assert expects == ["ok", "two\n  lines"]  # consecutive comments right after a block only


def test_tutorial_runs_as_written(tmp_path: Path) -> None:
    script, expects = walkthrough(PAGE.read_text(encoding="utf-8"))
    assert "vkc run" in script and "vkc validate" in script and expects
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["MPLBACKEND"] = "Agg"
    env["PIP_NO_INDEX"] = "1"  # offline: the extra is installed, nothing may be downloaded
    (tmp_path / "walkthrough.sh").write_text(script, encoding="utf-8")
    proc = subprocess.run(
        ["bash", "walkthrough.sh"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"the tutorial failed (exit {proc.returncode}):\n{out[-4000:]}"
    assert "Traceback" not in out, out[-4000:]
    for text in expects:
        assert text in out, f"the tutorial's output lacks {text!r}:\n{out[-4000:]}"
