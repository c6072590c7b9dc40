"""``vkc robot-sim SPEC [--domain N] [--namespace NS] [--duration S] [--real-time-factor X]``."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from vkctask.cli import EXIT_INTERRUPTED, app
from vkctask.cli.options import SetOption, SpecArgument, load_spec_from_cli
from vkctask.cli.ros2_options import DomainOption, NamespaceOption, domain_id, stop_on_signals


@app.command("robot-sim")
def robot_sim(
    spec: SpecArgument,
    domain: DomainOption = None,
    namespace: NamespaceOption = "",
    duration: Annotated[
        float | None,
        typer.Option(
            "--duration", "-d", min=0.0, help="Simulated time in s (default: the spec's)."
        ),
    ] = None,
    real_time_factor: Annotated[
        float,
        typer.Option("--real-time-factor", min=0.01, help="Simulated seconds per wall second."),
    ] = 1.0,
    wait: Annotated[
        float,
        typer.Option(
            "--wait", min=0.0, help="Seconds to wait for a controller on the command topics."
        ),
    ] = 10.0,
    sets: SetOption = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print only errors.")] = False,
) -> None:
    """Simulate the spec's robot on ROS 2 topics, for `vkc serve` (or any controller) to drive.

    Publishes joint states, odometry and the spec's wrench scenario (frame vkc) every control
    period, and integrates the newest velocity commands it receives (zero when older than
    robot_io.timeout).

    Exit codes: 0 done · 1 invalid spec or the ros2 extra is missing · 2 usage · 130 Ctrl-C
    """
    from vkctask.ros2 import require_cyclonedds

    require_cyclonedds()
    from vkctask.ros2.bus import Bus
    from vkctask.ros2.robot_sim import RobotSim

    loaded = load_spec_from_cli(spec, sets)
    bus = Bus(domain_id(domain))
    with stop_on_signals() as (stop, received):
        sim = RobotSim(loaded, bus, namespace=namespace, real_time_factor=real_time_factor)
        found = sim.wait_for_controller(wait)
        if not quiet:
            who = "controller connected" if found else f"no controller after {wait:g} s"
            typer.echo(f"robot-sim {loaded.name} on DDS domain {bus.domain}: {who}")
        stats = sim.run(stop, duration)
    if not quiet:
        typer.echo(
            f"{stats.ticks} periods, {stats.commands} commands, {stats.late} late, "
            f"{stats.stale} with a stale command, {stats.malformed} malformed"
        )
    if "SIGINT" in received:
        sys.exit(EXIT_INTERRUPTED)
