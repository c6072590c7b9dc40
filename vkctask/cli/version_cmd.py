"""``vkc version``."""

import typer

from vkctask import __version__
from vkctask.cli import app


@app.command("version")
def version() -> None:
    """Print the vkctask version."""
    typer.echo(__version__)
