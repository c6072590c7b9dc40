"""``vkc run``'s plain command lines read without typer.

Importing typer, building its click command and parsing take ~25-35 ms of CPU before a run
can start (measured beside numpy, pydantic and the run's modules, load ~4: the import 20-29
ms, the command 2-3 ms, the parse 2-3 ms). A ``vkc run`` command line in the plain forms
(:func:`parse_run`) is read here into exactly the arguments typer would pass the command
(``tests/test_cli_fast.py`` holds them equal on a corpus of command lines), and the command's
body (:func:`vkctask.cli.running.run_command`) runs as typer's click would run it
(:func:`run`: its ``Aborted!`` on ``KeyboardInterrupt`` or ``EOFError``, its quiet exit 1 on a
closed pipe). Every other command line (help, a usage error, any other command, and the
forms below) goes through typer, so typer stays the definition of the command line, its help
and its errors.

Plain: ``run``, then the spec file and the options in any order, each option a token of its
own (``--out X``, ``--out=X``, ``-o X``; ``--set`` repeatable; ``--quiet``, ``-q``,
``--strict``), no option other than a ``--set`` given twice, no value empty or starting with
``-``, a ``--duration`` that ``float`` reads (click's conversion), no path that exists but
cannot be read (click's check), and stdout and stderr in UTF-8 (click writes to them as
they are then).
"""

from __future__ import annotations

import codecs
import errno
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from vkctask.cli.output import echo

#: The run command's options that take a value, by every name, and their parameter.
_VALUED = {
    "--out": "out",
    "-o": "out",
    "--set": "sets",
    "-s": "sets",
    "--duration": "duration",
    "-d": "duration",
}
#: Its flags, by every name.
_FLAGS = {"--quiet": "quiet", "-q": "quiet", "--strict": "strict"}


def _utf8(stream: TextIO | None) -> bool:
    encoding = getattr(stream, "encoding", None)
    try:
        return encoding is not None and codecs.lookup(encoding).name == "utf-8"
    except LookupError:
        return False


def _readable_or_absent(path: str) -> bool:
    """The check of click's ``Path`` with typer's defaults: a path that exists must be readable."""
    try:
        os.stat(path)
    except OSError:
        return True
    return os.access(path, os.R_OK)


def parse_run(argv: Sequence[str]) -> dict[str, Any] | None:
    """The keyword arguments typer would call the run command with for ``argv`` (the
    arguments after ``vkc``), or ``None`` where the command line is not plain (see the module
    doc) and typer must read it.
    """
    if not argv or argv[0] != "run" or not (_utf8(sys.stdout) and _utf8(sys.stderr)):
        return None
    values: dict[str, str] = {}
    sets: list[str] = []
    flags: set[str] = set()
    positional: list[str] = []
    i = 1
    while i < len(argv):
        token = argv[i]
        i += 1
        name, eq, value = token.partition("=") if token.startswith("--") else (token, "", "")
        if name in _VALUED:
            if not eq:
                if i >= len(argv):
                    return None
                value = argv[i]
                i += 1
            if not value or value.startswith("-"):
                return None
            key = _VALUED[name]
            if key == "sets":
                sets.append(value)
            elif key in values:
                return None
            else:
                values[key] = value
        elif name in _FLAGS and not eq:
            if _FLAGS[name] in flags:
                return None
            flags.add(_FLAGS[name])
        elif token.startswith("-"):
            return None
        else:
            positional.append(token)
    if len(positional) != 1:
        return None
    duration = None
    if "duration" in values:
        try:
            duration = float(values["duration"])
        except ValueError:
            return None
    paths = [positional[0]] + ([values["out"]] if "out" in values else [])
    if not all(_readable_or_absent(p) for p in paths):
        return None
    return {
        "spec": Path(positional[0]),
        "out": Path(values["out"]) if "out" in values else None,
        "sets": sets or None,
        "duration": duration,
        "quiet": "quiet" in flags,
        "strict": "strict" in flags,
    }


class _PacifyFlush:
    """click's ``PacifyFlushWrapper``: a stream whose flush ignores a closed pipe."""

    def __init__(self, wrapped: TextIO) -> None:
        self.wrapped = wrapped

    def flush(self) -> None:
        try:
            self.wrapped.flush()
        except OSError as e:
            if e.errno != errno.EPIPE:
                raise

    def __getattr__(self, name: str) -> Any:
        return getattr(self.wrapped, name)


def run(args: dict[str, Any]) -> None:
    """The run command's body on :func:`parse_run`'s arguments, as click runs a command in
    its standalone mode: ``SystemExit(0)`` once it returns; ``KeyboardInterrupt`` or
    ``EOFError`` prints an empty line and ``Aborted!`` on stderr and exits 1; a write to a
    closed pipe exits 1, with the standard streams' flushes pacified; everything else
    (``SystemExit``, the library's errors) passes.
    """
    from vkctask.cli.running import run_command

    try:
        run_command(**args)
    except (EOFError, KeyboardInterrupt):
        echo(err=True)
        echo("Aborted!", err=True)
        sys.exit(1)
    except OSError as e:
        if e.errno == errno.EPIPE:
            sys.stdout = _PacifyFlush(sys.stdout)
            sys.stderr = _PacifyFlush(sys.stderr)
            sys.exit(1)
        raise
    sys.exit(0)  # click's standalone mode ends a command that returned so
