"""The ``vkc`` command line: thin typer commands over the library.

Only this package prints and exits. Library code raises :class:`vkctask.errors.VkcError`
subclasses; :func:`main` turns them into one message per line and an exit code.

Exit codes: 0 success; 1 invalid input (spec, log, wrench file) or a failed run; 2 usage error
(unknown option, missing argument); 3 solver failure under ``--strict``; 130 interrupted (Ctrl-C).

The typer application :data:`app` is made on first use (``from vkctask.cli import app``, as
every command module does): a plain ``vkc run`` command line is read without typer
(:mod:`vkctask.cli.fast`), and importing typer is ~20-30 ms of its start.
"""

from __future__ import annotations

import importlib
import sys
from typing import TYPE_CHECKING, Any

from vkctask.cli.output import (
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    EXIT_SOLVER,
    EXIT_USAGE,
    library_errors,
)

if TYPE_CHECKING:
    import typer

    #: The typer application (made by :func:`_make_app` on first use).
    app: typer.Typer

__all__ = [
    "COMMANDS",
    "EXIT_INTERRUPTED",
    "EXIT_INVALID",
    "EXIT_OK",
    "EXIT_SOLVER",
    "EXIT_USAGE",
    "app",
    "main",
    "typer_main",
]


def _make_app() -> typer.Typer:
    import typer

    made = typer.Typer(
        name="vkc",
        help=(
            "Whole-body velocity control of a mobile dual-arm robot with a virtual kinematic "
            "chain (Wang et al.). Write a YAML spec, then validate, run and plot it."
        ),
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        context_settings={"help_option_names": ["-h", "--help"]},
    )
    made.callback()(_root)
    return made


def __getattr__(name: str) -> Any:
    """``app``, made on first use (a module attribute; inside this module: :func:`_app`)."""
    if name == "app":
        return _app()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _app() -> typer.Typer:
    """The typer application, made once."""
    made = globals().get("app")
    if made is None:
        made = globals()["app"] = _make_app()
    return made


#: Each command's module (importing it registers the command on ``app``), by command name.
COMMANDS = {
    "check": "vkctask.cli.check_cmd",
    "info": "vkctask.cli.info_cmd",
    "plot": "vkctask.cli.plot_cmd",
    "posture": "vkctask.cli.posture_cmd",
    "robot-sim": "vkctask.cli.robot_sim_cmd",
    "run": "vkctask.cli.run_cmd",
    "schema": "vkctask.cli.schema_cmd",
    "serve": "vkctask.cli.serve_cmd",
    "sweep": "vkctask.cli.sweep_cmd",
    "validate": "vkctask.cli.validate_cmd",
    "version": "vkctask.cli.version_cmd",
}


def _register(argv: list[str] | None = None) -> None:
    """Register the command that ``argv`` (the arguments after ``vkc``) names, or all of them.

    A command line that names a command (its first argument not an option) imports only that
    command's module: ``vkc run`` does not pay for ``plot``, ``sweep`` or ``serve``. Without a
    command (``vkc``, ``vkc --help``) or with an unknown one, every command is registered, so
    the help lists them all and the usage error is typer's own.
    """
    name = next((a for a in argv or [] if not a.startswith("-")), None)
    if name in COMMANDS:
        importlib.import_module(COMMANDS[name])
    else:
        from vkctask.cli import commands  # noqa: F401


def _root() -> None:
    """Whole-body velocity control of a mobile dual-arm robot with a virtual kinematic chain."""


def main() -> None:
    """Entry point of ``vkc`` and ``python -m vkctask``.

    A plain ``vkc run`` command line (:func:`vkctask.cli.fast.parse_run`) runs the run
    command's body directly, as typer would call it; every other command line goes through
    typer (:func:`typer_main`).
    """
    from vkctask.cli import fast

    args = fast.parse_run(sys.argv[1:])
    if args is None:
        typer_main()
        return
    with library_errors():
        fast.run(args)


def typer_main() -> None:
    """The command line through typer: typer handles usage errors itself (exit 2, with the
    usage line). Library errors are typed; each becomes a message on stderr, never a
    traceback.
    """
    _register(sys.argv[1:])
    with library_errors():
        _app()()
