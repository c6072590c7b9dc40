"""``vkc version``."""

from typing import Annotated

import typer

from vkctask import __version__
from vkctask.cli import app


@app.command("version")
def version(
    native: Annotated[
        bool,
        typer.Option(
            "--native",
            help="Also say, per native kernel, whether the compiled path runs (compiling what "
            "is not cached) or the numpy path, and why.",
        ),
    ] = False,
) -> None:
    """Print the vkctask version.

    Exit codes: 0 printed · 2 usage error
    """
    typer.echo(__version__)
    if native:
        from vkctask import native as kernels

        statuses = kernels.probe()
        if not statuses:
            typer.echo("native kernels: none shipped")
        for st in statuses:
            typer.echo(f"native kernel {st.format()}")
