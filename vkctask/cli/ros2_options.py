"""Options shared by ``vkc serve`` and ``vkc robot-sim``."""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated

import typer

DomainOption = Annotated[
    int | None,
    typer.Option(
        "--domain",
        min=0,
        max=232,
        help="DDS domain id (ROS_DOMAIN_ID); default: $ROS_DOMAIN_ID, else 0.",
        show_default=False,
    ),
]
NamespaceOption = Annotated[
    str,
    typer.Option("--namespace", "-n", help="ROS 2 namespace of the relative topic names."),
]


def domain_id(value: int | None) -> int:
    """The ``--domain`` value, else ``ROS_DOMAIN_ID``, else 0."""
    if value is not None:
        return value
    env = os.environ.get("ROS_DOMAIN_ID", "")
    return int(env) if env.isdigit() else 0


@contextmanager
def stop_on_signals() -> Iterator[tuple[threading.Event, list[str]]]:
    """An event set by Ctrl-C (SIGINT) or SIGTERM, and the name of the signal received; the
    previous handlers are restored on exit. A SIGINT the parent ignores (a background job of a
    non-interactive shell) stays ignored, as everywhere in ``vkc``.
    """
    stop = threading.Event()
    received: list[str] = []

    def handler(signum: int, _frame: object) -> None:
        received.append(signal.Signals(signum).name)
        stop.set()

    wanted = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        wanted.append(signal.SIGINT)
    old = {s: signal.signal(s, handler) for s in wanted}
    try:
        yield stop, received
    finally:
        for s, h in old.items():
            signal.signal(s, h)
