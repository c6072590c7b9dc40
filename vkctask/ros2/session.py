"""The live session's MCAP log, in the format of ``vkc run`` (so ``vkc plot`` and ``vkc info``
read it), plus what only a live session has on ``/events``: watchdog trips, rejected messages,
clamped commands, the stop.

Ticks go through the simulation's :class:`~vkctask.sim.blocks.BlockRecorder`: per tick a row
of numbers, and the reports, metrics and ``/tf`` computed vectorised when a block is written.
The server decides when a block is written (:meth:`SessionLog.flush`), so that writing never
falls between a joint state and its command.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from vkctask import __version__
from vkctask.controller import Command, Controller, State
from vkctask.log import LogWriter
from vkctask.sim.blocks import BlockRecorder
from vkctask.spec.digest import resolved_yaml, spec_hash
from vkctask.spec.models import Spec


class SessionLog:
    """Opens the log at once (metadata, the resolved spec and the URDF as attachments, as
    ``vkc run``); :meth:`tick` keeps a tick, :meth:`flush` writes the kept ones, :meth:`close`
    writes the rest, a summary record ``vkctask.session`` and the footer.
    """

    def __init__(
        self, spec: Spec, controller: Controller, path: Path, metadata: dict[str, object]
    ) -> None:
        meta: dict[str, object] = {
            "vkctask_version": __version__,
            "spec_name": spec.name,
            "spec_hash": spec_hash(spec),
            "method": spec.controller.method,
            "rate_hz": spec.controller.rate_hz,
            **metadata,
        }
        attachments = {
            "spec.yaml": (resolved_yaml(spec), "application/yaml"),
            "robot.urdf": (spec.urdf_path.read_bytes(), "application/xml"),
        }
        self.path = path
        self.log = LogWriter(path, metadata=meta, attachments=attachments).open()
        self._rec = BlockRecorder(controller, self.log, block_seconds=math.inf)
        self.pending = 0  # ticks kept, not yet written

    def tick(self, t: float, state: State, wrench: np.ndarray, cmd: Command) -> None:
        """Keep one control tick (call it right after :meth:`Controller.step`: it reads the
        tick's kinematics); written by the next :meth:`flush`.
        """
        self._rec.tick(t, state, wrench, cmd)
        self.pending += 1

    def flush(self) -> None:
        """Write the kept ticks as ``vkc run`` writes a block (~0.1–0.3 ms a tick)."""
        self._rec.flush()
        self.pending = 0

    def event(self, t: float, kind: str, message: str) -> None:
        """A line on ``/events`` (kind: watchdog, rejected, clamped, stopped, ...)."""
        self.log.write("/events", t, {"kind": kind, "stage": None, "message": message})

    def close(self, summary: dict[str, object]) -> None:
        """Write what is kept, the session summary, and finalize the file."""
        if self.log.is_open:
            self.flush()
            self.log.add_metadata("vkctask.session", summary)
        self.log.close()
