"""``vkc serve SPEC [--domain N] [--namespace NS] [--log OUT.mcap | --no-log] [--duration S]``
``[--prewarm] [--spin-us US]``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from vkctask.cli import EXIT_INTERRUPTED, app
from vkctask.cli.options import SetOption, SpecArgument, load_spec_from_cli
from vkctask.cli.ros2_options import DomainOption, NamespaceOption, domain_id, stop_on_signals


@app.command("serve")
def serve(
    spec: SpecArgument,
    domain: DomainOption = None,
    namespace: NamespaceOption = "",
    log: Annotated[
        Path | None,
        typer.Option("--log", "-o", help="Session log (default: runs/NAME.serve.mcap)."),
    ] = None,
    no_log: Annotated[bool, typer.Option("--no-log", help="Do not log the session.")] = False,
    duration: Annotated[
        float | None,
        typer.Option("--duration", "-d", min=0.0, help="Stop after this many seconds."),
    ] = None,
    prewarm: Annotated[
        bool,
        typer.Option(
            "--prewarm/--no-prewarm",
            help="Rehearse the tick on a second controller just before each joint state is "
            "due, so the step finds its code in the caches (one more step of CPU a tick; "
            "for an otherwise idle computer: on a loaded one it was measured slower).",
        ),
    ] = False,
    spin_us: Annotated[
        float,
        typer.Option(
            "--spin-us",
            min=0.0,
            help="Poll the inputs instead of sleeping until this many µs after each joint state "
            "is due, from the rehearsal or as long before (a core busy meanwhile; 0: sleep; "
            "150 measured best with --prewarm).",
        ),
    ] = 0.0,
    sets: SetOption = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print only errors.")] = False,
) -> None:
    """Run the spec's controller against live ROS 2 topics (the spec's robot_io: section).

    Reads joint states, the wrench and the odometry; publishes the base twist, one velocity
    array per joint group and a JSON status (docs/robot.md).

    Zero velocities when an input is older than robot_io.timeout, a message is malformed, a
    tick falls back, and on Ctrl-C or SIGTERM.

    DDS stays on loopback unless CYCLONEDDS_URI points at another configuration.

    Exit codes:

    0 stopped by --duration or SIGTERM · 1 invalid spec, or the ros2 extra is missing

    2 usage error · 130 stopped by Ctrl-C (zeros published, log finalized)
    """
    from vkctask.ros2 import require_cyclonedds

    require_cyclonedds()
    from vkctask.ros2.bus import Bus
    from vkctask.ros2.serve import Server

    loaded = load_spec_from_cli(spec, sets)
    log_path = None if no_log else (log or Path("runs") / f"{loaded.name}.serve.mcap")
    bus = Bus(domain_id(domain))
    with stop_on_signals() as (stop, received):
        server = Server(
            loaded,
            bus,
            namespace=namespace,
            log_path=log_path,
            prewarm=prewarm,
            spin=spin_us * 1e-6,
        )
        if not quiet:
            lay = server.layout
            ins = [lay.topics[r] for r in lay.inputs]
            typer.echo(f"serving {loaded.name} on DDS domain {bus.domain} ({bus.config})")
            typer.echo(f"  in:  {', '.join(ins)}")
            if "base_command" in lay.topics:
                typer.echo(f"  out: {lay.topics['base_command']} (geometry_msgs/Twist)")
            for g in lay.groups:
                typer.echo(f"  out: {g.topic} [{', '.join(g.joints)}]")
            typer.echo(f"  status: {lay.topics['status']}")
            typer.echo(f"  watchdog: zero velocities after {loaded.robot_io.timeout:g} s")
        stats = server.run(stop, duration)
    if not quiet:
        s = stats.summary()
        lat = stats.latency()
        typer.echo(
            f"stopped ({received[0] if received else 'duration'}): {s['ticks']} ticks, "
            f"{s['watchdog_trips']} watchdog trip(s), {s['rejected']} rejected message(s), "
            f"{s['fallbacks']} fallback(s), {s['clamped']} clamped; zero velocities published"
        )
        if stats.latencies:
            median, p99 = lat
            typer.echo(
                "command latency (waking with a joint state → every command written): "
                f"median {median * 1e6:.0f} µs, p99 {p99 * 1e6:.0f} µs over {s['ticks']} ticks"
            )
        if prewarm:
            typer.echo(
                f"rehearsals: {stats.rehearsals} before a joint state, "
                f"{stats.rehearsals_stopped} stopped by one arriving, "
                f"{stats.rehearsals_skipped} skipped for want of time"
            )
        if log_path is not None:
            typer.echo(f"log: {log_path}")
    if "SIGINT" in received:
        sys.exit(EXIT_INTERRUPTED)
