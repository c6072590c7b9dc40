"""The live session's MCAP log, in the format of ``vkc run`` (so ``vkc plot`` and ``vkc info``
read it), plus what only a live session has on ``/events``: watchdog trips, rejected messages,
clamped commands, the stop."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vkctask import __version__
from vkctask.controller import Command, Controller, State
from vkctask.log import LogWriter
from vkctask.sim.summary import RunStats, tick_metrics
from vkctask.sim.topics import TopicWriter
from vkctask.spec.digest import resolved_yaml, spec_hash
from vkctask.spec.models import Spec


class SessionLog:
    """Opens the log at once (metadata, the resolved spec and the URDF as attachments, as
    ``vkc run``), logs ticks with the simulation's topic writer and metrics, and closes with
    a summary record ``vkctask.session``."""

    def __init__(
        self, spec: Spec, controller: Controller, path: Path, metadata: dict[str, object]
    ) -> None:
        resolved = resolved_yaml(spec)
        meta: dict[str, object] = {
            "vkctask_version": __version__,
            "spec_name": spec.name,
            "spec_hash": spec_hash(spec),
            "method": spec.controller.method,
            "rate_hz": spec.controller.rate_hz,
            **metadata,
        }
        attachments = {
            "spec.yaml": (resolved, "application/yaml"),
            "robot.urdf": (spec.urdf_path.read_bytes(), "application/xml"),
        }
        self.path = path
        self.log = LogWriter(path, metadata=meta, attachments=attachments).open()
        self.c = controller
        self.topics = TopicWriter(controller, self.log)
        self.stats = RunStats()

    def tick(self, t: float, state: State, wrench: np.ndarray, cmd: Command) -> None:
        """One control tick, as ``vkc run`` logs it: :meth:`command` then :meth:`details`."""
        self.command(t, state, wrench, cmd)
        self.details(t, cmd)

    def command(self, t: float, state: State, wrench: np.ndarray, cmd: Command) -> None:
        """What every tick logs (~0.1 ms): state, VKC, wrench, command, solver, a fallback."""
        self.topics.command(t, state, wrench, cmd)

    def details(self, t: float, cmd: Command) -> None:
        """The rest of a successful tick (~0.7 ms on the PR2): constraint reports, metrics,
        ``/tf``; call it right after :meth:`command` (it reads the controller's last tick)."""
        if cmd.fallback:
            return
        reports = self.c.last_reports()
        self.topics.constraints(t, reports)
        self.stats.add_reports(reports)
        payload, series = tick_metrics(self.c, cmd)
        self.log.write("/metrics", t, payload)
        self.stats.add_series(series)
        self.topics.transforms(t)

    def event(self, t: float, kind: str, message: str) -> None:
        """A line on ``/events`` (kind: watchdog, rejected, clamped, stopped, ...)."""
        self.log.write("/events", t, {"kind": kind, "stage": None, "message": message})

    def close(self, summary: dict[str, object]) -> None:
        """Write the session summary and finalize the file."""
        if self.log.is_open:
            self.log.add_metadata("vkctask.session", summary)
        self.log.close()
