"""The live session's MCAP log, in the format of ``vkc run`` (so ``vkc plot``, ``vkc info`` and
``vkc check`` read it, and Foxglove shows it as a run: ``/tf``, ``/robot_description`` and the
``/scene/*`` topics), plus what only a live session has on ``/events``: watchdog trips,
rejected messages, clamped commands, the stop.

Ticks go through the simulation's :class:`~vkctask.sim.blocks.BlockRecorder`: per tick a row
of numbers, and the reports, metrics and ``/tf`` computed vectorised when a block is written.
The server decides when a block is written (:meth:`SessionLog.flush`), so that writing never
falls between a joint state and its command.

The session's time starts at its first tick; its duration is known only when it ends and is
written then, in the ``vkctask.session`` record (``vkc check`` evaluates claims over it). The
wrench arrows of ``/scene/wrench`` are scaled by the spec's own scenario (as ``vkc run``
scales them), since a live wrench is not known in advance.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from vkctask import __version__
from vkctask.controller import Command, Controller, State
from vkctask.conventions import VKC_FRAME
from vkctask.errors import ScenarioError
from vkctask.log import SESSION_METADATA_NAME, LogWriter
from vkctask.log.scene import RunScene, build_run_scene
from vkctask.sim.blocks import BlockRecorder
from vkctask.sim.scenario import wrench_scenario
from vkctask.spec.digest import resolved_yaml, spec_hash
from vkctask.spec.models import Spec


def session_scene(spec: Spec, controller: Controller) -> RunScene:
    """The scene ``vkc run`` logs for ``spec`` (robot geometry, world, object, the wrench
    arrows scaled by the spec's scenario, the VKC), built once before the session starts.
    """
    c = controller
    try:
        samples = wrench_scenario(spec, c.dt, spec.simulation.duration).samples
    except ScenarioError:  # a scenario that cannot be sampled here: the default arrow scale
        samples = np.zeros((0, 6))
    return build_run_scene(
        spec.urdf_path,
        spec.urdf_tree(),
        obstacles=spec.simulation.obstacles,
        root=c.model.root,
        offsets=c.grasp.offsets,
        wrenches=samples,
        wrench_frame=VKC_FRAME,
        vkc_parent=c.robot.torso if c.chain is not None else None,
    )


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
        scene = session_scene(spec, controller)
        scene.register(self.log)
        scene.write_static(self.log)
        for warning in scene.warnings:
            self.event(0.0, "warning", warning)
        self._rec = BlockRecorder(controller, self.log, scene=scene, block_seconds=math.inf)
        self._dt = 1.0 / spec.controller.rate_hz
        self.pending = 0  # ticks kept, not yet written
        self.duration = 0.0  # session time the ticks cover: [0, last tick + dt)

    def tick(self, t: float, state: State, wrench: np.ndarray, cmd: Command) -> None:
        """Keep one control tick (call it right after :meth:`Controller.step`: it reads the
        tick's kinematics); written by the next :meth:`flush`.
        """
        self._rec.tick(t, state, wrench, cmd)
        self.pending += 1
        self.duration = max(self.duration, t + self._dt)

    def flush(self) -> None:
        """Write the kept ticks as ``vkc run`` writes a block (~0.1–0.3 ms a tick)."""
        self._rec.flush()
        self.pending = 0

    def event(self, t: float, kind: str, message: str) -> None:
        """A line on ``/events`` (kind: watchdog, rejected, clamped, stopped, ...)."""
        self.log.write("/events", t, {"kind": kind, "stage": None, "message": message})

    def close(self, summary: dict[str, object]) -> None:
        """Write what is kept, the session summary (with the session's ``duration``, which a
        live session knows only now: ``vkc check`` reads it), and finalize the file.
        """
        if self.log.is_open:
            self.flush()
            self.log.add_metadata(SESSION_METADATA_NAME, {**summary, "duration": self.duration})
        self.log.close()
