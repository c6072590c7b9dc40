"""``vkc validate SPEC [--resolved] [--set PATH=VALUE]...``."""

from __future__ import annotations

from typing import Annotated

import typer
import yaml

from vkctask.cli import app
from vkctask.cli.options import SetOption, SpecArgument, load_spec_from_cli
from vkctask.spec import Spec, chains


def summary(spec: Spec) -> str:
    """One line describing a valid spec: method, stages and the DOF split."""
    ch = chains(spec, spec.urdf_tree())
    arms = " + ".join(f"{name} {len(joints)}" for name, joints in ch.arms)
    n = len(spec.controller.stages)
    parts = [
        f"method {spec.controller.method}",
        f"{n} stage{'s' if n != 1 else ''}",
        f"{ch.dof} DOF (common {len(ch.common)} + {arms})",
    ]
    if spec.vkc is not None:
        parts.append(f"VKC {ch.nv}")
    n_con = sum(len(s.constraints) for s in spec.controller.stages)
    parts.append(f"{n_con} constraints")
    return f"ok ({', '.join(parts)})"


@app.command("validate")
def validate(
    spec: SpecArgument,
    sets: SetOption = None,
    resolved: Annotated[
        bool,
        typer.Option(
            "--resolved",
            help="Print the spec with every default filled in (YAML) instead of the summary.",
        ),
    ] = False,
) -> None:
    """Check a spec: YAML, every key and value, and the cross-checks against its URDF.

    A valid spec prints a one-line summary (exit 0).

    An invalid one prints one line per problem (exit 1): FILE:LINE:COL: KEY.PATH: MESSAGE
    """
    loaded = load_spec_from_cli(spec, sets)
    if resolved:
        typer.echo(
            yaml.safe_dump(
                loaded.model_dump(mode="json"), sort_keys=False, allow_unicode=True, width=100
            ),
            nl=False,
        )
    else:
        typer.echo(f"{spec}: {summary(loaded)}")
