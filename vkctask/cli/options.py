"""Options shared by every command that reads a spec (``validate``, ``run``, ...)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated

import typer

from vkctask.spec import Spec, load_spec
from vkctask.spec.overrides import Override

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


def load_spec_from_cli(
    path: Path | str, sets: Sequence[str] | None, *, duration: float | None = None
) -> Spec:
    """Load ``path`` with the ``--set`` overrides, then ``--duration`` (as
    ``simulation.duration``, so the spec's rules apply to it); raises :class:`SpecError`
    (printed by main).
    """
    overrides: list[str] = list(sets or ())
    if duration is not None:
        label = f"<--duration {duration:g}>"
        overrides.append(Override(f"simulation.duration={duration!r}", label))
    return load_spec(path, overrides=overrides)
