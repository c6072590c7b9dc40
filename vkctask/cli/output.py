"""What the CLI prints with, typer or not: the exit codes, click's ``echo`` for a line of text
(what ``typer.echo`` does), and the library's typed errors as lines on stderr and an exit code
(:func:`library_errors`). Standard library only, so that ``vkc run``'s plain command lines
(:mod:`vkctask.cli.fast`) print exactly as typer's commands do without importing typer.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

from vkctask.errors import SolverError, SpecError, VkcError

EXIT_OK = 0
EXIT_INVALID = 1
EXIT_USAGE = 2
EXIT_SOLVER = 3
EXIT_INTERRUPTED = 130

#: click's ``strip_ansi``: the escape sequences it removes from text for a stream that is not a
#: terminal.
_ANSI = re.compile(r"\033\[[;?0-9]*[a-zA-Z]")


def _isatty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except Exception:  # click's isatty: a stream that cannot say is not a terminal
        return False


def echo(message: str = "", err: bool = False) -> None:
    """``click.echo(message, err=err)`` (``typer.echo``) for text on a UTF-8 stream: the message
    and a newline, escape sequences stripped unless the stream is a terminal (or a Jupyter
    kernel's), written and flushed.
    """
    stream = sys.stderr if err else sys.stdout
    if stream is None:  # no stream (pythonw): click writes nothing either
        return
    out = message + "\n"
    if not _isatty(stream) and not type(stream).__module__.startswith("ipykernel."):
        out = _ANSI.sub("", out)
    stream.write(out)
    stream.flush()


@contextmanager
def library_errors() -> Iterator[None]:
    """The CLI's handling of the library's errors (:mod:`vkctask.errors`): each becomes its
    lines on stderr and an exit code, never a traceback (see :mod:`vkctask.cli`).
    """
    try:
        yield
    except SpecError as err:
        for issue in err.issues:
            echo(issue.format(), err=True)
        sys.exit(EXIT_INVALID)
    except SolverError as err:
        echo(f"error: {err}", err=True)
        sys.exit(EXIT_SOLVER)
    except VkcError as err:
        echo(f"error: {err}", err=True)
        sys.exit(EXIT_INVALID)
    except KeyboardInterrupt:
        echo("interrupted", err=True)
        sys.exit(EXIT_INTERRUPTED)
