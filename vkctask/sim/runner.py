"""The fixed-step simulation loop: a spec in, an MCAP log and a summary out.

Each tick at the controller rate: the scenario's wrench ``h_v(t_k)``, what the engine senses of
it (:meth:`Engine.sense`), :meth:`Controller.step`, log (every ``output.decimation``-th tick,
in blocks: :mod:`.blocks`), then the engine advances the world one control period
(:mod:`vkctask.sim.engines`: the ``kinematic`` engine integrates ``q`` on its manifold and
``χ`` on SO(3); ``mujoco`` runs physics, and the blocks log ``/physics``). Same spec, same
data: the only values that differ between two runs are the wall-clock timings on ``/solver``.
The loop's other jobs live in their own modules: topic payloads and ``/tf`` (:mod:`.topics`),
metrics (:mod:`.summary`), the spec's hash (:mod:`vkctask.spec.digest`); ``expect:`` entries
are evaluated by :mod:`vkctask.expect` on the series the log's writer read from the messages
as it wrote them (the same series as reading the finished log back gives).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from vkctask import __version__
from vkctask.controller import Controller
from vkctask.errors import LogError, ScenarioError, SolverError, VkcError
from vkctask.log.writer import METADATA_NAME
from vkctask.metrics import median, percentile
from vkctask.sim.block_process import RunLog
from vkctask.sim.engines import make_engine
from vkctask.sim.scenario import WrenchScenario, wrench_scenario
from vkctask.sim.summary import ConstraintSummary
from vkctask.spec.digest import resolved_yaml, spec_hash
from vkctask.spec.models import Spec
from vkctask.spec.series import series_needed
from vkctask.types import FloatArray

if TYPE_CHECKING:  # vkctask.expect (and the log's reader) load after the run, when it is read
    from vkctask.expect import Outcome, UnreachedPhase

__all__ = [
    "ConstraintSummary",
    "Progress",
    "RunInterrupted",
    "RunResult",
    "RunSummary",
    "run_spec",
    "spec_hash",
]

Progress = Callable[[int, int], None]


class StopRequest(Protocol):
    """How a caller asks a run to stop early (the CLI's Ctrl-C handler, :mod:`vkctask.launch`).

    :meth:`begin` is called just before the log is opened; from then on the runner polls
    :meth:`requested` once per tick and, when it is true, stops after that tick, finalizes the
    log and raises :class:`RunInterrupted`.
    """

    def begin(self) -> None: ...

    def requested(self) -> bool: ...


class RunInterrupted(VkcError):
    """The run was interrupted (Ctrl-C); the log up to that tick is finalized."""

    def __init__(self, log_path: Path, ticks: int) -> None:
        self.log_path = log_path
        self.ticks = ticks
        super().__init__(f"interrupted after {ticks} ticks; log written to {log_path}")


@dataclass
class RunSummary:
    """What a run did: per-constraint outcome, closed-loop error, timings, flat metrics."""

    name: str
    method: str
    ticks: int
    sim_duration: float
    fallbacks: int
    first_fallback: str | None
    constraints: list[ConstraintSummary]
    metrics: dict[str, float]
    startup_time: float
    control_time: float
    logging_time: float
    #: each tick's controller time [s], one float64 per tick
    tick_times: FloatArray = field(repr=False, default_factory=lambda: np.zeros(0))
    engine: str = "kinematic"
    engine_time: float = 0.0  # the engine's sense + advance (integration or physics), s
    #: Ticks solved by ``controller.on_infeasible: relax`` with hard rows as slack.
    degraded: int = 0
    first_degraded: str | None = None
    #: Whether a writer process wrote the log (:func:`use_log_process`).
    log_process: bool = False
    #: Of ``logging_time``: closing the log after the last tick (the last block written; with
    #: a writer process, waiting for it to write what it was handed and finalize the file).
    log_close_time: float = 0.0

    @property
    def wall_time(self) -> float:
        """Start-up, control, logging and engine time together (s)."""
        return self.startup_time + self.control_time + self.logging_time + self.engine_time


@dataclass
class RunResult:
    """A finished run: where its log is, its summary and its ``expect:`` results."""

    log_path: Path
    summary: RunSummary
    expectations: list[Outcome]
    #: What the run could not do fully but did anyway (e.g. URDF meshes that did not load).
    warnings: list[str] = field(default_factory=list)
    #: Later phases a shortened run (``duration`` below the spec's) never switched to.
    unreached: list[UnreachedPhase] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether every ``expect:`` entry passed."""
        return all(e.ok for e in self.expectations)


#: The environment variable that chooses where a run's log is written: ``0`` (or ``false``,
#: ``no``, ``off``) in the run's own process, ``1`` (``true``, ``yes``, ``on``) in a writer
#: process; unset: :func:`use_log_process` decides.
LOG_PROCESS_ENV = "VKC_LOG_PROCESS"


def use_log_process(requested: bool | None = None, controller: Controller | None = None) -> bool:
    """Whether a run writes its log in a writer process (:class:`~.block_process.RunLog`).

    ``requested`` if given, else :data:`LOG_PROCESS_ENV` if set, else yes unless

    * the caller passed its own ``controller`` (the writer builds its controllers from the
      spec, so it could not know of changes made to the caller's),
    * this is a daemonic process (multiprocessing pool workers, Dask's worker processes: a
      daemonic process is not meant to have children of its own, and is ended without
      waiting for them),
    * this process may use only one core (a writer would only take turns with the loop).
    """
    if requested is not None:
        return requested
    env = os.environ.get(LOG_PROCESS_ENV, "").strip().lower()
    if env in ("0", "false", "no", "off"):
        return False
    if env in ("1", "true", "yes", "on"):
        return True
    if env:
        raise VkcError(f"{LOG_PROCESS_ENV}={env!r}: expected 0 or 1")
    if controller is not None or mp.current_process().daemon:
        return False
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (cores or 1) >= 2


def preflight(
    spec: Spec, *, duration: float | None = None, controller: Controller | None = None
) -> tuple[Controller, WrenchScenario, int]:
    """Everything a run does before its first tick: build the controller, count the ticks,
    sample the wrench scenario. ``vkc validate`` calls it too, so it rejects what a run would.
    Raises :class:`VkcError` subclasses.
    """
    c = controller if controller is not None else Controller.from_spec(spec)
    duration = spec.simulation.duration if duration is None else duration
    n = round(duration / c.dt)
    if n < 1:
        raise ScenarioError(
            f"duration {duration:g} s is shorter than one control tick ({c.dt:g} s)"
        )
    return c, wrench_scenario(spec, c.dt, duration), n


def _prepare_after_run(prepare: Callable[[], object] | None) -> None:
    """What a run does after its last tick before it waits for its log (see ``run_spec``'s
    ``prepare``): the modules that evaluate the claims and report the phases (the claims'
    series also come back from the writer as :mod:`vkctask.expect.series` objects), then the
    caller's own.
    """
    import vkctask.expect  # noqa: F401

    if prepare is not None:
        prepare()


def run_spec(
    spec: Spec,
    *,
    log_path: Path | str | None = None,
    duration: float | None = None,
    strict: bool = False,
    progress: Progress | None = None,
    controller: Controller | None = None,
    stop: StopRequest | None = None,
    expect: bool = True,
    log_process: bool | None = None,
    prepare: Callable[[], object] | None = None,
) -> RunResult:
    """Run a spec's simulation to its log. Raises :class:`SolverError` at the first fallback
    under ``strict``, :class:`RunInterrupted` on Ctrl-C (a ``KeyboardInterrupt`` in the loop,
    or ``stop`` requesting it); the log is finalized either way.

    With ``expect`` (the default) the spec's ``expect:`` entries are evaluated on the log's
    series (:func:`vkctask.expect.evaluate`; the series the claims read come back from the log's
    writer, read from the messages as it wrote them, :class:`~vkctask.expect.series.SeriesTap`);
    callers that check the log themselves (the pytest plugin, with the baseline too) pass
    ``expect=False``.

    ``log_process``: write the log in a writer process (``True``: the loop keeps a row per
    tick and hands over a block per simulated second; the writer computes the reports,
    metrics and ``/tf``, encodes and writes them on another core) or in this one
    (``False``); the file is the same either way. ``None``: :func:`use_log_process` decides
    (a writer process unless ``VKC_LOG_PROCESS=0``, a ``controller`` is given, this process is
    daemonic or has one core).

    ``prepare``: called once after the last tick, once its rows are handed to the writer and
    before the run waits for the writer to finalize the file: the caller's own work for after
    the run (``vkc run`` imports what its output prints with), done while the writer finishes
    on the other core instead of after it. The run's own such work (the claims' modules) is
    done there too. Not called on a run that stops early or fails.
    """
    t_start = time.perf_counter()
    # The writer process starts first: its interpreter imports while this one builds the run.
    runlog = RunLog.start() if use_log_process(log_process, controller) else None
    try:
        c, scenario, n = preflight(spec, duration=duration, controller=controller)
        # Every phase's problems are built before the first tick (spec.phases, paper Fig. 4).
        phases = spec.phase_specs()
        controllers = [c] + [Controller.from_spec(ps) for _, _, ps in phases[1:]]
        engine = make_engine(spec, c)
    except BaseException:
        if runlog is not None:
            runlog.abort()  # never opened: no file
        raise
    dt = c.dt
    switch_at = {round(start / dt): i for i, (_, start, _) in enumerate(phases) if i > 0}
    duration = spec.simulation.duration if duration is None else duration
    path = Path(log_path) if log_path is not None else spec.log_path
    path.parent.mkdir(parents=True, exist_ok=True)
    resolved = resolved_yaml(spec)
    metadata = {
        "vkctask_version": __version__,
        "spec_name": spec.name,
        "spec_hash": spec_hash(spec),
        "method": spec.controller.method,
        "phases": " ".join(f"{name}@{start:g}" for name, start, _ in phases),
        "rate_hz": spec.controller.rate_hz,
        "duration": duration,
        "engine": engine.name,
        # Joints nothing controls (not in q, not commanded), at the positions they are held at.
        "held_joints": " ".join(f"{k}={v:g}" for k, v in c.model.held.items()),
    }
    attachments = {
        "spec.yaml": (resolved, "application/yaml"),
        "robot.urdf": (spec.urdf_path.read_bytes(), "application/xml"),
    }
    decimation = spec.output.decimation
    state = engine.initial_state()
    fallbacks, first_fallback = 0, None
    degraded, first_degraded = 0, None
    control, logging_t, engine_t = 0.0, 0.0, 0.0
    tick_times = np.empty(n)  # one float per tick, filled as the loop goes
    k = 0
    stopped = False
    if stop is not None:
        stop.begin()
    log_args = (spec, duration, controllers, engine.physical, path, metadata, attachments)
    # The claims' series are read from the messages as the writer writes them (RunWriter).
    claims = series_needed(spec.expect) if expect else []
    if runlog is not None:
        runlog.open(*log_args, claims=claims)
    else:
        runlog = RunLog.in_process(*log_args, wrenches=scenario.samples, claims=claims)
    startup = time.perf_counter() - t_start
    # the loop's own lookups, once: the wrench of tick k is the scenario's row k (n + 1 rows,
    # WrenchScenario.at_tick's), and the stop request's poll
    wrenches = scenario.samples
    requested = stop.requested if stop is not None else None
    try:
        for k in range(n):
            if requested is not None and requested():
                stopped = True
                break
            t = k * dt
            if k in switch_at:  # a new phase: same log, same statistics, the state carried
                i = switch_at[k]
                runlog.switch(i, t)
                c = controllers[i]
                state = c.continue_from(state)
            applied = wrenches[k]
            tw = time.perf_counter()
            wrench = engine.sense(applied)
            t0 = time.perf_counter()
            cmd = c.step(state, wrench, t, report=False)
            t1 = time.perf_counter()
            if cmd.fallback:
                fallbacks += 1
                first_fallback = first_fallback or f"t = {t:.3f} s: {cmd.reason}"
            if cmd.degraded:
                degraded += 1
                first_degraded = first_degraded or f"t = {t:.3f} s: {cmd.reason}"
            if k % decimation == 0 or cmd.fallback or cmd.degraded:
                runlog.tick(t, state, wrench, cmd, engine.sample())
            t2 = time.perf_counter()
            if cmd.fallback and strict:
                raise SolverError(
                    f"solver failure at t = {t:.3f} s: {cmd.reason}"
                    + (f" (needs slack: {cmd.diagnosis[0][0]})" if cmd.diagnosis else "")
                )
            state = engine.advance(state, cmd, applied)
            t3 = time.perf_counter()
            control += t1 - t0
            engine_t += (t0 - tw) + (t3 - t2)
            logging_t += t2 - t1
            tick_times[k] = cmd.tick_time
            if progress is not None and (k % 50 == 0 or k == n - 1):
                progress(k + 1, n)
    except KeyboardInterrupt:
        runlog.close()  # the block in progress too: Ctrl-C loses nothing
        raise RunInterrupted(path, k) from None
    except BaseException:
        with contextlib.suppress(LogError):  # the run's own error is the one to raise
            runlog.close()
        raise
    t_close = time.perf_counter()
    if not stopped:
        # The last part handed over, then what comes after the run prepared while the writer
        # writes it and finalizes the file (its time is not the log's: closing excludes it).
        try:
            runlog.flush()
        except BaseException:
            with contextlib.suppress(LogError):  # the hand-over's error is the one to raise
                runlog.close()
            raise
        t_prepare = time.perf_counter()
        _prepare_after_run(prepare)
        t_close += time.perf_counter() - t_prepare
    logged = runlog.close()
    if stopped:
        raise RunInterrupted(path, k)
    closing = time.perf_counter() - t_close
    logging_t += closing
    metrics = dict(logged.metrics)
    tt = tick_times if n else np.zeros(1)
    metrics.update(
        {
            "ticks": float(n),
            "fallbacks": float(fallbacks),
            "tick_time.median": median(tt),  # np.median's, without importing numpy.ma
            "tick_time.p99": percentile(tt, 99),
        }
    )
    summary = RunSummary(
        name=spec.name,
        method=" → ".join(ps.controller.method for _, _, ps in phases),
        ticks=n,
        sim_duration=n * dt,
        fallbacks=fallbacks,
        first_fallback=first_fallback,
        degraded=degraded,
        first_degraded=first_degraded,
        constraints=logged.constraints,
        metrics=metrics,
        startup_time=startup,
        control_time=control,
        logging_time=logging_t,
        log_close_time=closing,
        tick_times=tick_times,
        engine=engine.name,
        engine_time=engine_t,
        log_process=runlog.offloaded,
    )
    from vkctask.expect import LogSeries, evaluate, unreached_phases
    from vkctask.expect.series import run_info

    outcomes: list[Outcome] = []
    if expect and spec.expect:
        # The series the claims read came back from the writer (read from the messages as it
        # wrote them); anything else a claim needs is read from the file.
        if logged.series is not None:
            info = run_info({METADATA_NAME: {k: str(v) for k, v in metadata.items()}}, path)
            series = LogSeries.held(str(path), info, logged.series)
        else:
            series = LogSeries.open(str(path))
        outcomes = evaluate(spec.expect, series, spec.simulation.duration)
    unreached = unreached_phases(spec, n, spec.controller.rate_hz)
    return RunResult(path, summary, outcomes, logged.warnings, unreached)
