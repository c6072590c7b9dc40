"""The block log written by another process: the caller's loop keeps a row per tick and hands
each block over; reports, metrics, ``/tf``, the encoding, the compression and the file writes
happen in the writer (:class:`vkctask.log.offload.LogProcess`).

The writer process builds its own controller from the same spec (``Controller.from_spec`` is
deterministic: the same robot model, constraints and grasp), so the log it writes is the log
:class:`~vkctask.sim.blocks.BlockRecorder` writes in process, byte for byte
(``tests/sim/test_block_process.py``). Its start-up (imports, the build) runs in the child,
while the caller goes on. The writer builds its controllers on the numpy kinematics engine
from the caller's tool poses at the start (:func:`log_controller`): the same numbers, without
pinocchio.

For a loop that must never stall (``vkc serve``): per tick :meth:`OffloadedRecorder.tick`
costs what :meth:`BlockRecorder.tick` does (the row), and :meth:`OffloadedRecorder.flush`
one pickle of the block's arrays into a pipe (``benchmarks/bench_log_offload.py``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vkctask import log_child
from vkctask.compiler.build import ToolPoses, start_tool_poses
from vkctask.controller import Command, Controller, State
from vkctask.conventions import VKC_FRAME
from vkctask.errors import LogError, ScenarioError
from vkctask.log import LogWriter, offload
from vkctask.log.offload import LogProcess, LogThread
from vkctask.log.scene import RunScene, build_run_scene
from vkctask.log_child import RUN_PRELOAD
from vkctask.sim.blocks import (
    BLOCK_SECONDS,
    PART_SECONDS,
    BlockRecorder,
    KeptBlock,
    join_parts,
    tap_array_topics,
)
from vkctask.sim.engines import PhysicsSample
from vkctask.sim.scenario import wrench_period, wrench_scenario
from vkctask.sim.summary import ConstraintSummary, RunStats
from vkctask.spec.models import Spec
from vkctask.types import FloatArray

if TYPE_CHECKING:  # imported where a run's claims are read (in its writer)
    from vkctask.expect.series import HeldSeries, SeriesTap

#: ``scene(spec, controller)`` → the run's scene (a picklable callable, e.g. a module-level
#: function), built in the writer.
SceneFactory = Callable[[Spec, Controller], RunScene]


def spec_scene(spec: Spec, controller: Controller) -> RunScene:
    """The scene ``vkc run`` logs for ``spec`` over its whole duration (robot geometry, world,
    object, the wrench arrows scaled by the spec's scenario, the VKC): a :data:`SceneFactory`.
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


def _writer_setup(
    spec: Spec,
    scene: SceneFactory | None,
    block_seconds: float,
    physics: bool,
    tools: ToolPoses,
    log: LogWriter,
) -> Callable[[Any], None]:
    """In the writer: the controller (:func:`log_controller`, from the caller's tool poses at
    the start), the scene's static topics and the block writer.
    """
    controller = log_controller(spec, tools)
    run_scene = scene(spec, controller) if scene is not None else None
    if run_scene is not None:
        run_scene.register(log)
        run_scene.write_static(log)
        for warning in run_scene.warnings:
            log.write("/events", 0.0, {"kind": "warning", "stage": None, "message": warning})
    rec = BlockRecorder(
        controller, log, scene=run_scene, block_seconds=block_seconds, physics=physics
    )

    def handle(block: KeptBlock) -> None:
        rec.write(block)

    return handle


class OffloadedRecorder:
    """:class:`BlockRecorder` whose blocks are written by a child process.

    ``OffloadedRecorder(spec, controller, path, metadata, attachments, scene=None,
    block_seconds=1.0, physics=False, thread=False)``: ``controller`` is the caller's (built
    from ``spec``; its ticks are read after each ``step``), ``scene`` a picklable
    :data:`SceneFactory` (the writer registers and writes the scene's static topics at once).
    ``block_seconds=math.inf`` leaves the block boundaries to the caller (:meth:`flush`).
    ``thread=True`` runs the writer in a thread of this process instead (for comparison;
    see :mod:`vkctask.log.offload` on the GIL).

    :meth:`tick`, :meth:`flush`, :meth:`write` (a message of any topic, e.g. ``/events``),
    :meth:`add_metadata`, :meth:`sync`, :meth:`close`; all but :meth:`sync` and
    :meth:`close` return without waiting for the writer.
    """

    def __init__(
        self,
        spec: Spec,
        controller: Controller,
        path: str | Path,
        metadata: Mapping[str, object] | None = None,
        attachments: Mapping[str, tuple[bytes, str]] | None = None,
        *,
        scene: SceneFactory | None = None,
        block_seconds: float = BLOCK_SECONDS,
        physics: bool = False,
        thread: bool = False,
        **options: Any,
    ) -> None:
        tools = run_tool_poses([controller])[0]
        setup = functools.partial(_writer_setup, spec, scene, block_seconds, physics, tools)
        kind = LogThread if thread else LogProcess
        self.log: LogProcess | LogThread = kind(path, metadata, attachments, setup=setup, **options)
        self.path = Path(path)
        log = self.log
        self._rec = BlockRecorder(
            controller,
            None,
            block_seconds=block_seconds,
            physics=physics,
            sink=log.submit,
            # each block's rows written into memory shared with the writer (handed over by
            # reference: no pickle of them, no copy through the pipe)
            rows_out=log.part_rows if isinstance(log, LogProcess) and log.shares else None,
        )

    def tick(
        self,
        t: float,
        state: State,
        wrench: FloatArray,
        cmd: Command,
        physics: PhysicsSample | None = None,
    ) -> None:
        """:meth:`BlockRecorder.tick` (a full block is handed to the writer)."""
        self._rec.tick(t, state, wrench, cmd, physics)

    @property
    def pending(self) -> int:
        """Ticks kept, not yet handed to the writer."""
        return len(self._rec._rows)

    def flush(self) -> None:
        """Hand the kept ticks to the writer as a block (returns at once)."""
        self._rec.flush()

    def write(self, topic: str, t: float, message: Mapping[str, Any]) -> None:
        """A message on any registered topic, written by the writer in order."""
        self.log.write(topic, t, message)

    def add_metadata(self, name: str, data: Mapping[str, object]) -> None:
        """A Metadata record, written by the writer in order."""
        self.log.add_metadata(name, data)

    def sync(self) -> None:
        """Wait until the writer has written everything handed over (raises its error)."""
        self.log.sync()

    def close(self) -> None:
        """Hand over the kept ticks, then finalize the log and end the writer."""
        self.flush()
        self.log.close()


# -- a run's log (vkc run / run_spec) -----------------------------------------------------


def _phase_event(name: str, method: str, t: float) -> dict[str, object]:
    """The ``/events`` message that marks the start of a phase."""
    return {"kind": "phase", "stage": None, "message": f"phase {name}: {method} from t = {t:g} s"}


@dataclass
class RunLogResult:
    """What the writer of a run's log gives back at the end: the run's flat metrics and
    constraint summaries (:meth:`RunStats.metrics`, from the reports and metric series folded
    in block by block; computed by the writer, so that its series, one float per tick each,
    are not copied back) and the scene's warnings.
    """

    metrics: dict[str, float]
    constraints: list[ConstraintSummary]
    warnings: list[str]
    #: The series the run's ``expect:`` claims read, read from the messages as they were
    #: written (``RunWriter(claims=...)``; ``None`` if none were asked for).
    series: HeldSeries | None = None


class RunWriter:
    """The writing side of a run's log, in the run's process or in the writer process: the
    scene (static topics, warnings), the phase events and each phase's :class:`BlockRecorder`
    folding into one :class:`RunStats`.

    ``RunWriter(log, spec, duration, physics, controllers=None, wrenches=None, tools=None)``:
    one controller per phase of ``spec`` (built from the spec when not given: the writer
    process's own, the same as the run's: with ``tools``, each phase's tool poses at the start
    as the run's controllers computed them, :func:`run_tool_poses`, built as a log writer's,
    :func:`log_controller`), the scenario's wrench samples (sampled from the spec for
    ``duration`` when not given) for the scene's arrow scale; ``claims``: the series the run's
    ``expect:`` claims read (:func:`vkctask.spec.series.series_needed`), read from the messages
    as they are written (a :class:`~vkctask.expect.series.SeriesTap` on the log) and handed
    back with :meth:`result`, so the claims are evaluated without reading the log back. Commands
    (:meth:`__call__`, the :class:`~vkctask.log.offload.LogProcess` handler): ``("block",
    KeptBlock)`` writes a block, ``("phase", i, t)`` starts phase ``i`` at ``t``.
    """

    def __init__(
        self,
        log: LogWriter,
        spec: Spec,
        duration: float,
        physics: bool,
        controllers: list[Controller] | None = None,
        wrenches: FloatArray | None = None,
        tools: list[ToolPoses] | None = None,
        claims: Sequence[str] = (),
    ) -> None:
        self.log = log
        self.tap: SeriesTap | None = None
        if claims:
            from vkctask.expect.series import SeriesTap

            self.tap = SeriesTap(claims, log.path)
            log.tap(self.tap.topics, self.tap.feed, self.tap.feed_column)
        self.phases = spec.phase_specs()
        if controllers is None:
            specs = [spec] + [ps for _, _, ps in self.phases[1:]]
            if tools is None:
                controllers = [Controller.from_spec(s) for s in specs]
            else:
                controllers = [log_controller(s, g) for s, g in zip(specs, tools, strict=True)]
        self.controllers = controllers
        c = controllers[0]
        if wrenches is None:
            wrenches = wrench_scenario(spec, c.dt, duration).samples
        self.physics = physics
        self.scene = build_run_scene(
            spec.urdf_path,
            spec.urdf_tree(),
            obstacles=spec.simulation.obstacles,
            root=c.model.root,
            offsets=c.grasp.offsets,
            wrenches=wrenches,
            wrench_frame=VKC_FRAME,
            vkc_parent=c.robot.torso if c.chain is not None else None,
        )
        self.scene.register(log)
        self.scene.write_static(log)
        for warning in self.scene.warnings:
            log.write("/events", 0.0, {"kind": "warning", "stage": None, "message": warning})
        self.stats = RunStats(period=wrench_period(spec.simulation.wrench))
        self.rec = BlockRecorder(c, log, scene=self.scene, physics=physics, stats=self.stats)
        # the recorders hand the tap the series of these topics from their arrays
        self._tap_topics = tap_array_topics(controllers)
        self._tap(self.rec)
        # the parts of the block in progress, held until its last part (_hold), and written
        # before the file is finalized in any case (a run killed inside a block); the run's
        # last simulated second is written part by part, from this time on
        self._held: list[KeptBlock] = []
        self._tail_from = duration - BLOCK_SECONDS
        log.before_close(self._write_held)
        if len(self.phases) > 1:
            self.stats.mark_phase(self.phases[0][0])
            log.write("/events", 0.0, _phase_event(self.phases[0][0], c.method, 0.0))

    def switch(self, i: int, t: float) -> None:
        """Phase ``i`` starts at ``t``: the block in progress written, the phase's event, its
        recorder (its constraints summarised as ``<phase>.<name>``).
        """
        self._write_held()
        self.rec.flush()
        name = self.phases[i][0]
        c = self.controllers[i]
        self.log.write("/events", t, _phase_event(name, c.method, t))
        self.stats.mark_phase(name)
        self.rec = BlockRecorder(
            c,
            self.log,
            scene=self.scene,
            physics=self.physics,
            stats=self.stats,
            prefix=f"{name}.",
        )
        self._tap(self.rec)

    def _tap(self, rec: BlockRecorder) -> None:
        """Give a recorder the run's tap (the claims' series, :class:`SeriesTap`)."""
        rec.tap = self.tap
        rec.tap_topics = self._tap_topics

    def __call__(self, cmd: tuple[Any, ...]) -> None:
        """Apply one command of the run (see the class doc)."""
        if cmd[0] == "block":
            self._hold([cmd[1]])
        elif cmd[0] == "phase":
            self.switch(cmd[1], cmd[2])
        else:
            raise LogError(f"unknown run log command {cmd[0]!r}")

    def many(self, cmds: Sequence[tuple[Any, ...]]) -> None:
        """Apply commands that waited together in the writer's pipe
        (:meth:`vkctask.log.offload._Worker.submit_many`): consecutive parts of the phase's
        blocks held and written as :meth:`__call__` would (:meth:`_hold`), the rest as
        :meth:`__call__` does.
        """
        run: list[KeptBlock] = []
        for cmd in cmds:
            if cmd[0] != "block":
                self._hold(run)
                run = []
                self(cmd)
                continue
            run.append(cmd[1])
        self._hold(run)

    def _hold(self, parts: list[KeptBlock]) -> None:
        """Parts of the run's blocks, in order: those up to the last that ends its block are
        written as one with the parts held before them (:func:`~vkctask.sim.blocks.join_parts`:
        the same bytes as one by one, in fewer and larger calls), the rest held for the next;
        in the run's last simulated second every part is written as it comes.

        So a writer writes a block when its last part comes, not each part as it comes: every
        :meth:`BlockRecorder.write` call costs ~2 ms beside its ticks' (a 20 s pr2_fig5 run's
        80 parts replayed in process: ~110 µs a tick written part by part against ~80 a
        block at a time, measured), which a writer that keeps up with its run paid for every
        part. The run's last second is the exception: there each part is written when it
        comes, so that the end of the run waits for the last part's write, not the last
        block's. The run still hands its ticks over a part at a time, so a run killed outright
        loses at most the part in progress (what is held is written before the file is
        finalized: :meth:`LogWriter.before_close`).
        """
        held = self._held + parts
        if held and self._in_tail(held[-1]):
            last = len(held) - 1
        else:
            last = next((k for k in range(len(held) - 1, -1, -1) if held[k].ends_block), -1)
        self._held = held[last + 1 :]
        if last >= 0:
            self.rec.write(*join_parts(held[: last + 1]))

    def _in_tail(self, part: KeptBlock) -> bool:
        """Whether ``part``'s last tick is in the run's last simulated second."""
        return len(part.rows) > 0 and float(part.rows[-1, 0]) > self._tail_from

    def _write_held(self) -> None:
        """Write the parts held (a block the run has not ended: a run killed inside it)."""
        held, self._held = self._held, []
        if held:
            self.rec.write(*join_parts(held))

    def result(self) -> RunLogResult:
        """The run's metrics, constraint summaries and the scene's warnings (after the last
        block).
        """
        stats = self.stats
        series = None
        if self.tap is not None and self.tap.complete(self.log.counts()):
            series = self.tap.held()  # else (a message the tap missed) the run reads the log
        return RunLogResult(
            stats.metrics(), list(stats.cons.values()), list(self.scene.warnings), series
        )


def run_tool_poses(controllers: list[Controller]) -> list[ToolPoses]:
    """Each controller's tool poses at its start (:func:`~vkctask.compiler.build.start_tool_poses`
    of its model at its initial ``q``): what a log writer's build needs of the run's
    kinematics (:func:`log_controller`).
    """
    out = []
    for c in controllers:
        r = c.robot
        out.append(start_tool_poses(c.model, c.initial_state().q, [a.tip for a in r.arms], r.torso))
    return out


def log_controller(spec: Spec, tools: ToolPoses) -> Controller:
    """The controller a run's log writer builds from ``spec``: the run's, but on the numpy
    kinematics engine, given the run's tool poses at the start (``tools``), so that every
    number it holds is the run's controller's (the grasp, the VKC's anchor, the constraints'
    targets) without importing pinocchio: the writer evaluates no kinematics per tick (its
    link poses are :func:`~vkctask.model.batch.link_poses_batch`'s), and pinocchio's import
    alone is ~48 MB of its resident memory (measured).
    """
    return Controller.from_spec(spec, engine="numpy", tools=tools)


def _run_writer_setup(
    spec: Spec,
    duration: float,
    physics: bool,
    tools: list[ToolPoses] | None,
    log: LogWriter,
    *,
    claims: Sequence[str] = (),
) -> RunWriter:
    """In the writer process: the run's writer, with its own controllers (a :data:`Setup`)."""
    return RunWriter(log, spec, duration, physics, tools=tools, claims=claims)


class RunLog:
    """A run's log as :mod:`vkctask.sim.runner` drives it: :meth:`tick` keeps a tick's row,
    :meth:`switch` starts a phase, :meth:`write` an ``/events`` message, :meth:`close`
    writes the rest and finalizes the file, returning the :class:`RunLogResult`.

    In process (:meth:`in_process`): the run's own :class:`RunWriter`, blocks written as the
    loop goes (what ``vkc run`` did before). Offloaded (:meth:`start`, then :meth:`open`): a
    :class:`~vkctask.log.offload.LogProcess` started before the run builds its controllers
    (forked from the run where it can be, :func:`vkctask.log_child.prefork`, with the run's
    modules imported; else a fresh interpreter, importing them meanwhile) builds its own from
    the spec and writes the same file; the run keeps only the rows and hands them over in parts of
    :data:`~vkctask.sim.blocks.PART_SECONDS` of a block (at most one simulated second;
    :class:`BlockRecorder` with a sink), which the writer holds and writes a block at a time,
    when its last part comes, and part by part in the run's last simulated second
    (:meth:`RunWriter._hold`), so that the run's end waits for the last part's write only.
    A SIGKILL of the run loses at most the part in progress (the writer finalizes the file
    on the pipe's end); Ctrl-C loses nothing; an error in the writer is raised as
    :class:`~vkctask.errors.LogError` at the next block.
    """

    def __init__(self) -> None:
        self._writer: RunWriter | None = None
        self._proc: LogProcess | None = None
        self._log: LogWriter | None = None
        self.rec: BlockRecorder

    @classmethod
    def start(cls) -> RunLog:
        """Start the writer process (it imports while the caller builds the run): forked from
        this process where that is safe (:func:`vkctask.log_child.prefork`: it inherits the
        run's modules), else the one ``vkc run`` started at launch, else a new interpreter.
        """
        self = cls()
        log_child.prefork(RUN_PRELOAD, offload._child_main)
        self._proc = LogProcess(preload=RUN_PRELOAD)
        return self

    def open(
        self,
        spec: Spec,
        duration: float,
        controllers: list[Controller],
        physics: bool,
        path: Path,
        metadata: Mapping[str, object],
        attachments: Mapping[str, tuple[bytes, str]],
        claims: Sequence[str] = (),
    ) -> None:
        """Open the log in the writer process :meth:`start` started (without waiting for it:
        its error opening the file is raised at the first block or at :meth:`close`).
        ``claims``: the series the writer reads as it writes (:class:`RunWriter`).
        """
        assert self._proc is not None, "RunLog.start() first (or RunLog.in_process)"
        self._physics = physics
        self._controllers = controllers
        setup = functools.partial(
            _run_writer_setup,
            spec,
            duration,
            physics,
            run_tool_poses(controllers),
            claims=tuple(claims),
        )
        self._proc.open(path, metadata, attachments, setup=setup, wait=False)
        self.rec = self._recorder(controllers[0])

    @classmethod
    def in_process(
        cls,
        spec: Spec,
        duration: float,
        controllers: list[Controller],
        physics: bool,
        path: Path,
        metadata: Mapping[str, object],
        attachments: Mapping[str, tuple[bytes, str]],
        wrenches: FloatArray,
        claims: Sequence[str] = (),
    ) -> RunLog:
        """The log written by the run's own process (``claims``: as :meth:`open`'s)."""
        self = cls()
        self._log = LogWriter(path, metadata=metadata, attachments=attachments)
        self._log.open()
        try:
            self._writer = RunWriter(
                self._log, spec, duration, physics, controllers, wrenches, claims=claims
            )
        except BaseException:
            self._log.close()
            raise
        self.rec = self._writer.rec
        return self

    @property
    def offloaded(self) -> bool:
        """Whether a writer process writes the log."""
        return self._proc is not None

    @property
    def pid(self) -> int | None:
        """The writer process's id (``None`` in process)."""
        return self._proc.pid if self._proc is not None else None

    def _recorder(self, controller: Controller) -> BlockRecorder:
        """A recorder that keeps the rows and hands each block to the writer process (which
        folds it into the run's statistics under the phase's prefix).
        """
        assert self._proc is not None
        proc = self._proc
        return BlockRecorder(
            controller,
            None,
            physics=self._physics,
            sink=lambda b: proc.submit(("block", b)),
            part_seconds=PART_SECONDS,
            # each part's rows written into memory shared with the writer, handed over by
            # reference (LogProcess.part_rows: the pipe carries the rest, a few kB a part)
            rows_out=proc.part_rows if proc.shares else None,
        )

    def tick(
        self,
        t: float,
        state: State,
        wrench: FloatArray,
        cmd: Command,
        physics: PhysicsSample | None = None,
    ) -> None:
        """Keep a tick (:meth:`BlockRecorder.tick`; a full block is written or handed over)."""
        self.rec.tick(t, state, wrench, cmd, physics)

    def switch(self, i: int, t: float) -> None:
        """Phase ``i`` starts at ``t`` (the block in progress first)."""
        if self._writer is not None:
            self._writer.switch(i, t)
            self.rec = self._writer.rec
            return
        assert self._proc is not None
        self.rec.flush()
        self._proc.submit(("phase", i, t))
        self.rec = self._recorder(self._controllers[i])

    def flush(self) -> None:
        """Write (or hand over) the block in progress."""
        self.rec.flush()

    def close(self) -> RunLogResult:
        """The block in progress, then the file finalized; the run's statistics."""
        if self._writer is not None:
            assert self._log is not None
            try:
                self.rec.flush()
            finally:
                self._log.close()
            return self._writer.result()
        assert self._proc is not None
        try:
            self.rec.flush()
        finally:
            result = self._proc.close()
        assert isinstance(result, RunLogResult)
        return result

    def abort(self) -> None:
        """End a writer process that was started but never opened (no file is written)."""
        if self._proc is not None:
            self._proc.close()
