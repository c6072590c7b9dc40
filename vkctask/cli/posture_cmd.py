"""``vkc posture SPEC [--separation M] [--margin M] [--set PATH=VALUE]...``.

Also the posture report that ``vkc validate`` prints (:func:`report_lines`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

import typer
import yaml

from vkctask.cli import app
from vkctask.cli.options import SetOption, SpecArgument, load_spec_from_cli

if TYPE_CHECKING:
    from vkctask.posture import PostureReport


def report_lines(report: PostureReport, title: str = "posture (robot.initial)") -> list[str]:
    """The posture report as lines: arms, γ_dm, separation, each limited joint's room."""
    lines = [f"{title}:"]
    for arm in report.arms:
        lines.append(
            f"  arm {arm.name} ({arm.tip}): γ_m (9) {arm.gamma:.3g}, singular values of "
            f"J^t_te {arm.sigma_min:.3g} … {arm.sigma_max:.3g}"
        )
    lines.append(
        f"  dual-arm γ_dm (12) {report.dual:.3g}; tool separation {report.separation:.3g} m"
    )
    if report.joints:
        width = max(len(j.name) for j in report.joints)
        lines.append("  joints: position in [lower, upper], room to lower / upper")
        for j in report.joints:
            lines.append(
                f"    {j.name:<{width}}  {j.position:8.4f} in [{j.lower:8.4f}, {j.upper:8.4f}]"
                f"  {j.to_lower:7.4f} / {j.to_upper:7.4f}"
            )
    return lines


@app.command("posture")
def posture(
    spec: SpecArgument,
    separation: Annotated[
        float | None,
        typer.Option(
            "--separation",
            metavar="M",
            help="Distance between the tool frames in m (default: as in robot.initial).",
            show_default=False,
        ),
    ] = None,
    margin: Annotated[
        float | None,
        typer.Option(
            "--margin",
            metavar="M",
            help="Room kept from each joint limit, rad or m (default: the spec's joint_limits "
            "margin; never less than 5 % of a joint's range).",
            show_default=False,
        ),
    ] = None,
    sets: SetOption = None,
) -> None:
    """Find an initial posture that maximises the dual-arm manipulability (12).

    Keeps the grasp of robot.initial (the tools' relative pose, at the requested separation)
    and the joint limits; moves only the arms' joints. Prints the result as the spec's
    robot.initial (YAML, on stdout) and the report before and after (on stderr).

    Exit codes: 0 found · 1 invalid spec, or no posture holds the grasp within the limits.
    """
    from vkctask.posture import improve  # pinocchio and scipy only when running

    loaded = load_spec_from_cli(spec, sets)
    result = improve(loaded, separation=separation, margin=margin)
    for line in report_lines(result.before, "before (robot.initial)"):
        typer.echo(line, err=True)
    for line in report_lines(result.after, "after"):
        typer.echo(line, err=True)
    for warning in result.after.warnings:
        typer.echo(f"warning: {warning}", err=True)
    et, er = result.grasp_error
    typer.echo(
        f"# vkc posture {spec}: γ_dm (12) {result.before.dual:.4g} → {result.after.dual:.4g}, "
        f"tool separation {result.after.separation:.4g} m, grasp error {et:.1g} m, {er:.1g} rad"
    )
    initial = {name: round(value, 6) for name, value in result.initial.items()}
    typer.echo(
        yaml.safe_dump({"robot": {"initial": initial}}, sort_keys=False, width=100), nl=False
    )
