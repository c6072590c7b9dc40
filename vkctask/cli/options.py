"""Options shared by every command that reads a spec (``validate``, ``run``, ...)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vkctask.cli.spec_load import duration_issues, load_spec_from_cli

__all__ = ["SetOption", "SpecArgument", "duration_issues", "load_spec_from_cli"]

#: ``--set PATH=VALUE`` (repeatable): override a spec value, parsed as YAML and validated.
SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        "-s",
        metavar="PATH=VALUE",
        help=(
            "Override a spec value before validation, e.g. --set controller.rate_hz=100 or "
            "--set 'controller.stages[0].constraints[1].gain=2'. The value is parsed as YAML. "
            "Repeatable; applied in order."
        ),
        show_default=False,
    ),
]

#: The positional spec file argument.
SpecArgument = Annotated[
    Path,
    typer.Argument(
        metavar="SPEC",
        help="The YAML spec file.",
        show_default=False,
    ),
]
