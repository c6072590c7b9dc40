"""The CLI starts fast: registering the commands (``vkc --help``, ``vkc validate``) imports
neither the plotting stack nor the QP stack; each command imports what it needs when run."""

from __future__ import annotations

import subprocess
import sys


def test_registering_commands_imports_no_matplotlib_or_cvxpy() -> None:
    code = (
        "import sys, vkctask.cli.commands, vkctask.plot.catalog\n"
        "heavy = [m for m in ('matplotlib', 'cvxpy', 'daqp') if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
