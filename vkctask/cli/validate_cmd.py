"""``vkc validate SPEC [--resolved] [--set PATH=VALUE]...``."""

from __future__ import annotations

from typing import Annotated

import typer
import yaml

from vkctask.cli import app
from vkctask.cli.options import SetOption, SpecArgument, load_spec_from_cli
from vkctask.cli.posture_cmd import report_lines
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
    """Check a spec: YAML, every key and value, the cross-checks against its URDF, and
    everything `vkc run` does before its first tick (the controller build, the wrench).

    A valid spec prints a one-line summary and a report of its initial posture: each arm's
    γ_m and the singular values of its Jacobian, γ_dm, the tools' separation and each
    joint's room to its limits; warnings (near a singularity or a limit) go to stderr
    (exit 0).

    An invalid one prints one line per problem (exit 1): FILE:LINE:COL: KEY.PATH: MESSAGE
    """
    loaded = load_spec_from_cli(spec, sets, cached=False)
    if resolved:
        typer.echo(
            yaml.safe_dump(
                loaded.model_dump(mode="json"), sort_keys=False, allow_unicode=True, width=100
            ),
            nl=False,
        )
        return
    from vkctask.compiler.verified import verify_always
    from vkctask.posture import Arms, assess
    from vkctask.sim.runner import preflight  # cvxpy: the run's own build, before tick 1

    # validate builds every stage's cvxpy problem and verifies the fast path against it,
    # whatever the verification cache says (vkctask/compiler/verified.py)
    with verify_always():
        controller, _, _ = preflight(loaded)
    typer.echo(f"{spec}: {summary(loaded)}")
    report = assess(loaded, arms=Arms.of(loaded, controller.model))
    for line in report_lines(report):
        typer.echo(line)
    for warning in report.warnings:
        typer.echo(f"warning: {warning}", err=True)
