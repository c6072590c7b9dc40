"""``vkc serve``: the spec's controller against live ROS 2 topics, with a watchdog.

One loop, woken by DDS whenever an input arrives (or at the latest every control period);
optionally (``prewarm``, ``spin``: :mod:`vkctask.ros2.warm`; off by default, see
docs/robot.md for when they help and when they hurt), once the joint states come in a
rhythm, the loop rehearses the tick on a second controller just before the next one is due
and polls the readers around that time instead of sleeping:

1. take the newest odometry and wrench, then the newest joint state; each is checked
   (:mod:`vkctask.ros2.inputs`) and a bad one is rejected: zero velocities, a status message,
   an event in the log;
2. on a new joint state with every input fresh (or when the last input turns fresh after a
   joint state arrived), one tick: χ is advanced over the time since
   the last tick with the χ̇ that was sent, :meth:`Controller.step` runs on the measured ``q``,
   the command is clamped to the spec's velocity limits (scaled as a whole, so the arms stay
   coordinated) and published: the base twist and one array per joint group; then the tick is
   kept for the log (a row of numbers, as ``vkc run``'s block recorder keeps it). Kept ticks
   are handed to the log's writer process (:mod:`vkctask.ros2.session`: one pickle into a
   pipe, the writing happens there) when the time left before the next joint state allows,
   or while the watchdog holds the robot; when 0.2 s of ticks are kept they are handed over
   regardless (``ServeStats.forced_flushes``);
3. the watchdog: when any input is older than its timeout (or never arrived), zero velocities
   are published every period until all inputs are fresh again.

Between a joint state and its command lies only what the command needs: taking and checking
the inputs (taken as CDR bytes and decoded by :mod:`vkctask.ros2.cdr`, the joint state's
names compared as bytes with the last message's), χ (advanced by one
period right after the previous command was written, in the usual case of a stamp one period
later), :meth:`Controller.step`, the clamp and the writes (the commands encoded to CDR bytes
from the arrays, :class:`vkctask.ros2.bus.CdrWriter`). The log row, the status, the
statistics and the next χ come after the writes; the objects built at start-up are frozen
out of the garbage collector (``gc.freeze``), so a full collection does not stall a tick, and
while serving the collector runs only after a tick's writes (:func:`collect_garbage`, with the
collector's own thresholds), never inside a step.
:attr:`ServeStats.latencies` counts each tick from waking with its joint state to its last
command written (``vkc serve`` prints the median and p99 when it stops).

A fallback tick (a failed stage) publishes the controller's safe command, zero. Stopping
(:meth:`Server.run` returns, on ``stop`` or an error) publishes zeros, waits for them to be
acknowledged, and finalizes the log. The tick time ``t`` is the joint state's stamp relative
to the first one (the robot's clock), so a time-varying target follows the robot's time; a
stamp that does not advance (a driver that sends none) advances by the loop's wall time.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import orjson

from vkctask.controller import Controller, State
from vkctask.conventions import VKC_FRAME
from vkctask.model import VkcState
from vkctask.ros2 import cdr
from vkctask.ros2.bus import Bus, take_newest_bytes
from vkctask.ros2.inputs import InputRejected, JointStateReader, planar_pose, wrench_at_vkc
from vkctask.ros2.layout import IoLayout, command_layout
from vkctask.ros2.messages import (
    JointState,
    Odometry,
    String,
    WrenchStamped,
    odometry_pose,
    wrench_fields,
)
from vkctask.ros2.session import SessionLog
from vkctask.ros2.warm import MARGIN, Rehearsal, Schedule, poll
from vkctask.spec.models import Spec

#: How often the status topic repeats an unchanged state [s].
STATUS_PERIOD = 1.0
#: Kept ticks are written in blocks of at least this many ...
FLUSH_MIN = 20
#: ... and at the latest when this many seconds of ticks are kept (what a killed server can
#: lose: the writer process writes everything handed over).
FLUSH_MAX = 0.2
#: How long after a side input (odometry, wrench) the loop polls for its joint state [s] (with
#: ``spin`` > 0): robots publish them together, the joint state is the one a tick waits for.
BURST_POLL = 1e-3
#: χ advanced by one period right after publishing is used when the next joint state's stamp
#: is one period later within this much [s] (else χ is advanced over the stamps' difference).
CHI_AHEAD_TOLERANCE = 1e-6


@dataclass
class ServeStats:
    """What a session did (also the log's ``vkctask.session`` metadata)."""

    ticks: int = 0
    zero_commands: int = 0
    watchdog_trips: int = 0
    rejected: int = 0
    fallbacks: int = 0
    clamped: int = 0
    forced_flushes: int = 0
    #: Rehearsals of the tick before a joint state (vkctask.ros2.warm): done, stopped by an
    #: input arriving, skipped for want of time before the joint state was due.
    rehearsals: int = 0
    rehearsals_stopped: int = 0
    rehearsals_skipped: int = 0
    tick_times: list[float] = field(default_factory=list, repr=False)
    #: Per tick: waking with the joint state → every command written [s] (monotonic clock).
    latencies: list[float] = field(default_factory=list, repr=False)

    def summary(self) -> dict[str, object]:
        """The counters and tick-time statistics as a plain dictionary."""
        tt = np.asarray(self.tick_times) if self.tick_times else np.zeros(1)
        return {
            "ticks": self.ticks,
            "zero_commands": self.zero_commands,
            "watchdog_trips": self.watchdog_trips,
            "rejected": self.rejected,
            "fallbacks": self.fallbacks,
            "clamped": self.clamped,
            "forced_flushes": self.forced_flushes,
            "rehearsals": self.rehearsals,
            "rehearsals_stopped": self.rehearsals_stopped,
            "rehearsals_skipped": self.rehearsals_skipped,
            "tick_time_median": float(np.median(tt)),
            "latency_median": self.latency()[0],
            "latency_p99": self.latency()[1],
        }

    def latency(self) -> tuple[float, float]:
        """Median and p99 of :attr:`latencies` [s] (zeros before the first tick)."""
        lat = np.asarray(self.latencies) if self.latencies else np.zeros(1)
        return float(np.median(lat)), float(np.percentile(lat, 99))


def collect_garbage() -> None:
    """Run the collection the garbage collector would have run by now (its thresholds, its
    generations), if any: the serve loop calls it after a tick's writes, with automatic
    collection off, so that no collection falls between a joint state and its command.
    """
    n0, n1, n2 = gc.get_count()
    t0, t1, t2 = gc.get_threshold()
    if n0 <= t0:
        return
    generation = 0
    if n1 >= t1:
        generation = 2 if n2 >= t2 else 1
    gc.collect(generation)


class Watchdog:
    """Ages of the inputs on the loop's monotonic clock; an input never seen is stale."""

    def __init__(self, timeouts: dict[str, float]) -> None:
        self.timeouts = dict(timeouts)
        self.seen: dict[str, float] = {}

    def feed(self, role: str, now: float) -> None:
        """Record that input ``role`` arrived at time ``now``."""
        self.seen[role] = now

    def stale(self, now: float) -> list[str]:
        """Inputs older than their timeout (or missing), in the layout's order."""
        return [r for r, limit in self.timeouts.items() if now - self.seen.get(r, -np.inf) > limit]

    def next_deadline(self, now: float) -> float:
        """Seconds until the first fresh input goes stale (inf if none is fresh)."""
        left = [self.seen[r] + limit - now for r, limit in self.timeouts.items() if r in self.seen]
        left = [x for x in left if x >= 0.0]
        return min(left) if left else float("inf")


class Server:
    """The ``vkc serve`` loop for one spec on one DDS participant (see the module docstring)."""

    def __init__(
        self,
        spec: Spec,
        bus: Bus,
        *,
        namespace: str = "",
        log_path: Path | None = None,
        controller: Controller | None = None,
        prewarm: bool = False,
        spin: float = 0.0,
    ) -> None:
        self.spec = spec
        self.bus = bus
        self.c = controller if controller is not None else Controller.from_spec(spec)
        self.layout: IoLayout = command_layout(spec, self.c.robot, namespace)
        lay = self.layout
        self.dt = self.c.dt
        self.stats = ServeStats()
        self.watchdog = Watchdog(lay.timeouts)
        self._reader = JointStateReader(lay)
        init = self.c.initial_state()
        # One step before serving, its command discarded: what a process's first step does
        # once (modules imported on first use, first solves) happens here, not between the
        # first joint state and its command (measured: a warm-cache pr2_fig5's first step
        # took 0.43 s, importing scipy.linalg). Like any earlier tick, it only warm-starts
        # the solver.
        self.c.step(init, np.zeros(6), 0.0, report=False)
        self.q = init.q.copy()  # measured joints and base pose fill it
        self.chi = init.chi
        self._pending: float | None = None  # the stamp of a valid joint state not ticked on
        self._raw_wrench: tuple[str, list[float], list[float]] | None = None
        self._chi_dot = np.zeros(self.c.robot.nu - self.c.model.nq)
        # χ advanced by one period with the χ̇ sent, computed after publishing
        self._chi_ahead: VkcState | None = None
        self._t0_stamp: float | None = None
        self._t_prev: float | None = None
        self._t_last = 0.0  # session time of the last tick
        self._wall_last: float | None = None
        self._last_zero = -np.inf
        self._stale_before = False
        self._clamped_before = False
        self._status_key: tuple[str, str] | None = None
        self._status_at = -np.inf
        self._decimation = spec.output.decimation
        self._flush_cost = 0.0  # running mean of handing one kept tick over [s]
        self._period = self.dt  # running mean of the wall time between ticks [s]
        self._start = time.monotonic()
        # Between joint states (vkctask.ros2.warm): a rehearsal of the tick just before the
        # next is due, and polling the readers around it instead of sleeping.
        self._rehearsal = Rehearsal(spec, lay) if prewarm else None
        self._schedule = Schedule(spin, self._rehearsal.cost if self._rehearsal else 0.0)
        self._last_js: bytes | None = None  # the last accepted joint state's CDR bytes
        self._burst = False  # a side input came since the last tick: its joint state is near
        self._burst_at = 0.0  # when that side input was taken (monotonic) [s]
        self.log: SessionLog | None = None
        self.log_path = log_path
        if log_path is not None:
            self.log = SessionLog(
                spec,
                self.c,
                log_path,
                {"mode": "serve", "domain": bus.domain, "namespace": namespace or "/"},
            )
        # The DDS entities last: a robot (or robot-sim) that waits for our subscription starts
        # when the server is ready, not while its log writer is still starting.
        self._js = bus.reader(lay.topics["joint_states"], JointState)
        self._js_arrived = bus.has_data(self._js)
        self._wrench_reader = bus.reader(lay.topics["wrench"], WrenchStamped)
        self._odom = (
            bus.reader(lay.topics["odometry"], Odometry) if "odometry" in lay.topics else None
        )
        self._groups = [(g, bus.array_writer(g.topic, len(g.index))) for g in lay.groups]
        self._base = (
            bus.twist_writer(lay.topics["base_command"]) if "base_command" in lay.topics else None
        )
        self._status = bus.writer(lay.topics["status"], String)

    # -- the loop ----------------------------------------------------------------------------
    def run(self, stop: threading.Event | None = None, duration: float | None = None) -> ServeStats:
        """Serve until ``stop`` is set or ``duration`` seconds have passed; always ends with
        zero velocities published and the log finalized.
        """
        stop = stop if stop is not None else threading.Event()
        # Everything built so far (the model, the compiled problems) lives as long as the
        # loop: out of the collector's reach, so that a full collection never stalls a tick.
        gc.collect()
        gc.freeze()
        # The collector runs where the loop allows it (after the writes, see _collect), not
        # wherever an allocation crosses its threshold: inside a step, before the command.
        automatic = gc.isenabled()
        gc.disable()
        start = self._start = time.monotonic()
        try:
            while not stop.is_set():
                now = time.monotonic()
                if duration is not None and now - start >= duration:
                    break
                wake = min(self.dt, self.watchdog.next_deadline(now) + 1e-4)
                self._wait(now, now + wake)
                self.step_once(time.monotonic())
        finally:
            self.shutdown("stopped")
            gc.unfreeze()
            if automatic:
                gc.enable()
        return self.stats

    def _wait(self, now: float, limit: float) -> None:
        """Until an input arrives or the clock passes ``limit``: asleep on the wait set, but
        first rehearsing the tick to end :data:`~vkctask.ros2.warm.MARGIN` before the next
        joint state is due (if there is the time for it), then polling until ``spin`` after
        it is due (from ``spin`` before it without a rehearsal), and polling for the joint
        state once its side inputs came (:mod:`vkctask.ros2.warm`).
        """
        sched = self._schedule
        if self._burst and sched.spin > 0.0 and now < self._burst_at + BURST_POLL:
            # the side inputs came: their joint state is near (late or not), poll for it
            poll(self._js_arrived, min(self._burst_at + BURST_POLL, limit))
            return
        due = sched.due(now)
        if due is None or (self._rehearsal is None and sched.spin <= 0.0):  # sleep
            self.bus.wait(limit - now)
            return
        poll_from = due - sched.spin
        rehearsal = self._rehearsal if sched.rehearsed_for != due else None
        start = poll_from
        if rehearsal is not None:
            start = min(poll_from, due - MARGIN) - sched.lead
            # not this period: no time left for it, or the joint state's burst has begun
            if now >= start or self._raw_wrench is None or self._burst:
                rehearsal, start = None, poll_from
                sched.rehearsed_for = due
                self.stats.rehearsals_skipped += 1
                if sched.spin <= 0.0:
                    self.bus.wait(limit - now)
                    return
        if now < start:
            if self.bus.wait(min(start, limit) - now):
                return  # an input came first
            if time.monotonic() >= limit:
                return
        if rehearsal is not None and self._raw_wrench is not None:
            sched.rehearsed_for = due
            chi = self._chi_ahead if self._chi_ahead is not None else self.chi
            state, t = State(self.q, chi), self._t_last + self.dt
            if rehearsal.run(self._last_js, state, self._raw_wrench, t, self._js_arrived):
                sched.rehearsed(time.monotonic() - start)
                self.stats.rehearsals += 1
            else:
                self.stats.rehearsals_stopped += 1
                return  # an input arrived during it
            if sched.spin <= 0.0:
                self.bus.wait(limit - time.monotonic())
                return
            # Poll from here on, not sleep: measured in one process, a step 0.3 ms after a
            # rehearsal took 556 µs with the core polling meanwhile, 702 µs with it asleep
            # (other processes ran and took the caches back), 747 µs without a rehearsal.
        poll(self.bus.ready, min(due + sched.spin, limit))

    def step_once(self, now: float) -> None:
        """Take what arrived, then tick, or publish zeros if an input is stale."""
        rejected = self._poll_side_inputs(now)
        data = take_newest_bytes(self._js)
        if data is not None:
            try:
                self._pending = self._read_joint_state(data)
                self._last_js = data
                self.watchdog.feed("joint_states", now)
            except InputRejected as err:
                rejected = err
        if rejected is not None:
            self._pending = None
            self._reject(rejected, now)
            return
        stale = self.watchdog.stale(now)
        if stale:
            self._watchdog(stale, now)
        elif self._pending is not None:
            stamp, self._pending = self._pending, None
            self._tick(stamp, now)

    def _read_joint_state(self, data: bytes) -> float:
        """Check a joint state's CDR bytes and write its positions into ``q``; its stamp [s].
        Raises :class:`InputRejected` (``q`` is then unchanged).
        """
        try:
            view = cdr.joint_state_view(data, self._reader.key)
        except cdr.Unsupported:  # not a buffer the fast path reads: CycloneDDS's decoder
            js = JointState.deserialize(data)
            self._reader.read(list(js.name), js.position, self.q)
            return float(js.header.stamp.sec + js.header.stamp.nanosec * 1e-9)
        self._reader.read_view(view, self.q)
        sec, nanosec = view.stamp
        return sec + nanosec * 1e-9

    def _poll_side_inputs(self, now: float) -> InputRejected | None:
        rejected: InputRejected | None = None
        data = take_newest_bytes(self._wrench_reader)
        if data is not None:
            self._burst_started(now)
            frame_id, values = wrench_fields(data)
            frame = self.layout.wrench_frame or frame_id or VKC_FRAME
            if all(math.isfinite(v) for v in values):
                self._raw_wrench = (frame, values[:3], values[3:])
                self.watchdog.feed("wrench", now)
            else:
                rejected = InputRejected("wrench", "non-finite force or torque")
        if self._odom is not None:
            data = take_newest_bytes(self._odom)
            if data is not None:
                self._burst_started(now)
                x, y, _z, qx, qy, qz, qw = odometry_pose(data)
                try:
                    pose = planar_pose(x, y, qx, qy, qz, qw)
                    assert self.layout.base_index is not None
                    self.q[self.layout.base_index] = pose
                    self.watchdog.feed("odometry", now)
                except InputRejected as err:
                    rejected = err
        return rejected

    def _burst_started(self, now: float) -> None:
        if not self._burst:
            self._burst, self._burst_at = True, now

    # -- one tick ----------------------------------------------------------------------------
    def _session_time(self, now: float) -> float:
        if self._wall_last is None:
            return max(now - self._start, 0.0)
        return self._t_last + max(now - self._wall_last, 0.0)

    def _tick(self, stamp: float, now: float) -> None:
        c, lay = self.c, self.layout
        if self._t0_stamp is None or self._t_prev is None or self._wall_last is None:
            self._t0_stamp, t = stamp, 0.0
        else:
            t = stamp - self._t0_stamp
            if t <= self._t_prev:  # stamps that do not advance (a driver without): wall time
                t = self._t_prev + max(now - self._wall_last, 0.0)
        if self._t_prev is not None and self.chi is not None and c.chain is not None:
            hold = min(max(t - self._t_prev, 0.0), max(lay.timeouts.values()))
            if self._chi_ahead is not None and abs(hold - self.dt) <= CHI_AHEAD_TOLERANCE:
                self.chi = self._chi_ahead  # the usual case: one period later, done already
            elif hold > 0.0 and self._chi_dot.any():
                self.chi = c.chain.integrate(self.chi, self._chi_dot, hold)
        self._chi_ahead = None
        state = State(self.q.copy(), self.chi)
        assert self._raw_wrench is not None  # fresh by the watchdog
        frame, force, torque = self._raw_wrench
        try:
            chain, chi = c.chain, self.chi
            sensor = frame != VKC_FRAME and chain is not None and chi is not None
            g_tv = chain.pose(chi) if sensor and chain is not None and chi is not None else None
            wrench = wrench_at_vkc(c.model, state.q, c.robot.torso, g_tv, frame, force, torque)
        except InputRejected as err:
            self._reject(err, now)
            return
        cmd = c.step(state, wrench, t, report=False)
        ratio = lay.clamp_ratio(state.q, cmd.qdot)
        if ratio > 1.0:
            cmd = dataclasses.replace(cmd, qdot=cmd.qdot / ratio, chi_dot=cmd.chi_dot / ratio)
        self._publish(state.q, cmd.qdot)
        self.stats.latencies.append(time.monotonic() - now)
        self._schedule.arrived(now, t)
        self._burst = False
        self.stats.ticks += 1
        self.stats.tick_times.append(cmd.tick_time)
        self._chi_dot = cmd.chi_dot.copy() if cmd.chi_dot.size else self._chi_dot
        if cmd.fallback:
            self._chi_dot[:] = 0.0
            self.stats.fallbacks += 1
            self.stats.zero_commands += 1
        if self._wall_last is not None:  # running mean of the joint states' period
            gap = min(now - self._wall_last, 1.0)
            self._period = 0.95 * self._period + 0.05 * gap
        self._t_prev, self._t_last, self._wall_last = t, t, now
        if self._stale_before:
            self._stale_before = False
            self._event(t, "watchdog", "all inputs fresh again; control resumed")
        clamped = ratio > 1.0
        if clamped:
            self.stats.clamped += 1
            if not self._clamped_before:
                self._event(t, "clamped", f"command scaled by 1/{ratio:.3g} to the velocity limits")
        self._clamped_before = clamped
        if self.log is not None and (
            (self.stats.ticks - 1) % self._decimation == 0 or cmd.fallback
        ):
            self.log.tick(t, state, wrench, cmd)
            self._maybe_flush(now)
        if cmd.fallback:
            self._set_status("fallback", cmd.reason or "", now)
        elif clamped:
            self._set_status("clamped", f"scaled by 1/{ratio:.3g}", now)
        else:
            self._set_status("running", "", now)
        if c.chain is not None and self.chi is not None and np.any(self._chi_dot):
            self._chi_ahead = c.chain.integrate(self.chi, self._chi_dot, self.dt)
        collect_garbage()

    def _maybe_flush(self, wake: float) -> None:
        # Handing a block over never falls between a joint state and its command: kept ticks
        # go when their usual cost fits in what is left of the period the joint states come at.
        log = self.log
        if log is None or log.pending < FLUSH_MIN:
            return
        t0 = time.monotonic()
        fits = (t0 - wake) + self._flush_cost * log.pending <= 0.8 * self._period
        if not fits and log.pending < FLUSH_MAX * self.c.rate_hz:
            return
        if not fits:
            self.stats.forced_flushes += 1
        n = log.pending
        log.flush()
        cost = (time.monotonic() - t0) / n
        self._flush_cost = cost if self._flush_cost == 0.0 else 0.8 * self._flush_cost + 0.2 * cost

    # -- outputs -----------------------------------------------------------------------------
    def _publish(self, q: np.ndarray, qdot: np.ndarray) -> None:
        for group, writer in self._groups:
            writer.write(qdot[group.index])
        if self._base is not None:
            self._base.write(*self.layout.base_twist(q, qdot))

    def publish_zeros(self) -> None:
        """Zero velocity on every command topic."""
        self._publish(self.q, np.zeros(self.c.model.nq))
        self._chi_dot[:] = 0.0
        self._chi_ahead = None
        self.stats.zero_commands += 1

    def _watchdog(self, stale: list[str], now: float) -> None:
        seen = self.watchdog.seen
        ages = ", ".join(
            f"{r} ({f'{now - seen[r]:.3f} s old' if r in seen else 'never received'})"
            for r in stale
        )
        if not self._stale_before:
            self._stale_before = True
            if self.stats.ticks:  # waiting for the first inputs is not a trip
                self.stats.watchdog_trips += 1
                self._event(self._session_time(now), "watchdog", f"zero velocities: {ages}")
        if now - self._last_zero >= 0.9 * self.dt:
            self.publish_zeros()
            self._last_zero = now
        if self.log is not None and self.log.pending:  # the robot is held: time to write
            self.log.flush()
        state = "stale" if self.stats.ticks else "waiting"
        self._set_status(state, f"zero velocities: {ages}", now, key=",".join(stale))
        collect_garbage()

    def _reject(self, err: InputRejected, now: float) -> None:
        self.stats.rejected += 1
        self.publish_zeros()
        self._last_zero = now
        self._event(self._session_time(now), "rejected", str(err))
        self._set_status("rejected", str(err), now)

    def _event(self, t: float, kind: str, message: str) -> None:
        if self.log is not None:
            self.log.event(t, kind, message)

    def _set_status(self, state: str, message: str, now: float, key: str | None = None) -> None:
        k = (state, message if key is None else key)
        if k == self._status_key and now - self._status_at < STATUS_PERIOD:
            return
        self._status_key, self._status_at = k, now
        text = orjson.dumps(
            {"state": state, "message": message, "ticks": self.stats.ticks}
        ).decode()
        self._status.write(String(text))

    def shutdown(self, reason: str) -> None:
        """Zero velocities, a last status, acknowledged delivery, the log finalized."""
        now = time.monotonic()
        self.publish_zeros()
        self._status_key = None
        self._set_status("stopped", f"{reason}; zero velocities published", now)
        self.bus.flush()
        if self.log is not None:
            self._event(self._session_time(now), "stopped", reason)
            self.log.close(self.stats.summary())
            self.log = None
