"""``vkc schema``: print the JSON Schema of the spec language."""

from __future__ import annotations

import typer

from vkctask.cli import app
from vkctask.spec import json_schema_text


@app.command("schema")
def schema() -> None:
    """Print the JSON Schema of a spec (a copy is committed as docs/spec.schema.json).

    Editors that speak the yaml-language-server protocol complete and check a spec that starts
    with `# yaml-language-server: $schema=../docs/spec.schema.json`.

    Exit codes: 0 printed · 2 usage error
    """
    typer.echo(json_schema_text(), nl=False)
