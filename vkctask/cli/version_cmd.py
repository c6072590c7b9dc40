"""``vkc version``."""

import typer

from vkctask import __version__
from vkctask.cli import app


@app.command("version")
def version() -> None:
    """Print the vkctask version.

    Exit codes: 0 printed · 2 usage error
    """
    typer.echo(__version__)
