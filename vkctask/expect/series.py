"""The series of a run log: one number per logged tick, by name (``docs/run.md``).

:class:`LogSeries` reads them from any vkctask MCAP log through
:class:`~vkctask.log.LogReader`, so expectations and baselines are evaluated on what was
logged, not on state kept by the runner. Names are those of
:func:`vkctask.spec.series.spec_series` (a test checks the two agree on every shipped spec).
The log is read in streaming passes that keep only the series asked for (:class:`LogSeries`),
so evaluating claims on a long run costs the claims' series, not the run's messages.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vkctask.errors import LogError
from vkctask.log import METADATA_NAME, SESSION_METADATA_NAME
from vkctask.spec.models import WRENCH_AXES
from vkctask.spec.series import CONSTRAINT_FIELDS, PHYSICS_HEADS

if TYPE_CHECKING:
    from vkctask.log import LogReader

# The log's read side (mcap's reader, the chunk reader, zstandard, lz4) and the msgspec
# extractors load where a log is read or messages are decoded: a run whose claims' series came
# back from its writer (LogSeries.held) evaluates them without either.

FloatArray = np.ndarray


@dataclass(frozen=True)
class Series:
    """Times [s] and values of one logged quantity (NaN where the log holds ``null``)."""

    t: FloatArray
    values: FloatArray


def _num(x: Any) -> float:
    return math.nan if x is None else float(x)


Extract = Callable[[list[tuple[float, dict[str, Any]]]], dict[str, Series]]


def _columns(
    msgs: list[tuple[float, dict[str, Any]]], keys: list[tuple[str, Any]]
) -> dict[str, Series]:
    """One series per ``(name, getter)`` over ``msgs``."""
    t = np.array([ts for ts, _ in msgs], dtype=float)
    out: dict[str, Series] = {}
    for name, get in keys:
        out[name] = Series(t, np.array([_num(get(m)) for _, m in msgs], dtype=float))
    return out


def _metrics(msgs: list[tuple[float, dict[str, Any]]]) -> dict[str, Series]:
    first = msgs[0][1]
    keys: list[tuple[str, Any]] = []
    for arm in first["manipulability"]:
        keys.append((f"manipulability.{arm}", lambda m, a=arm: m["manipulability"][a]))
    for arm in first["twist_norm"]:
        keys.append((f"twist_norm.{arm}", lambda m, a=arm: m["twist_norm"][a]))
    keys += [
        ("dual_arm_manipulability", lambda m: m["dual_arm_manipulability"]),
        ("closed_loop.translation_error", lambda m: m["closed_loop_translation_error"]),
        ("closed_loop.rotation_error", lambda m: m["closed_loop_rotation_error"]),
        ("twist_difference_norm", lambda m: m["twist_difference_norm"]),
    ]
    # the paper's evidence (issue 12): present in logs from vkctask 0.x on; absent → not a series
    for key in ("manipulability_gap", "dual_arm_ratio", "tool_velocity_difference_norm"):
        if key in first:
            keys.append((key, lambda m, k=key: m.get(k)))
    if "vkc_drift" in first or any("vkc_drift" in m for _, m in msgs):
        for part in ("translation", "rotation"):
            keys.append((f"vkc_drift.{part}", lambda m, p=part: (m.get("vkc_drift") or {}).get(p)))
    return _columns(msgs, keys)


def _vectors(
    msgs: list[tuple[float, dict[str, Any]]], field: str
) -> tuple[FloatArray, FloatArray, list[str]]:
    t = np.array([ts for ts, _ in msgs], dtype=float)
    a = np.array([[_num(x) for x in m[field]] for _, m in msgs], dtype=float)
    return t, a.reshape(len(msgs), -1), list(msgs[0][1]["name"])


def _joint_states(msgs: list[tuple[float, dict[str, Any]]]) -> dict[str, Series]:
    t, q, names = _vectors(msgs, "position")
    _, v, _ = _vectors(msgs, "velocity")
    out: dict[str, Series] = {}
    for k, j in enumerate(names):
        out[f"joint.{j}.position"] = Series(t, q[:, k])
        out[f"joint.{j}.velocity"] = Series(t, v[:, k])
    return out


def _vkc(msgs: list[tuple[float, dict[str, Any]]]) -> dict[str, Series]:
    t, v, names = _vectors(msgs, "velocity")
    out = {"chi_dot_norm": Series(t, np.linalg.norm(v, axis=1))}
    for k, j in enumerate(names):
        out[f"vkc.{j}.velocity"] = Series(t, v[:, k])
    return out


def _wrench(msgs: list[tuple[float, dict[str, Any]]]) -> dict[str, Series]:
    t = np.array([ts for ts, _ in msgs], dtype=float)
    h = np.array([[_num(x) for x in (*m["force"], *m["torque"])] for _, m in msgs], dtype=float)
    return {f"wrench.{a}": Series(t, h[:, k]) for k, a in enumerate(WRENCH_AXES)}


def _constraints(msgs: list[tuple[float, dict[str, Any]]]) -> dict[str, Series]:
    cols: dict[str, tuple[list[float], list[float]]] = {}
    for ts, m in msgs:
        for r in m["constraints"]:
            for f in CONSTRAINT_FIELDS:
                tt, vv = cols.setdefault(f"constraint.{r['name']}.{f}", ([], []))
                tt.append(ts)
                vv.append(_num(r[f]))
    return {k: Series(np.array(tt), np.array(vv)) for k, (tt, vv) in cols.items()}


def _solver(msgs: list[tuple[float, dict[str, Any]]]) -> dict[str, Series]:
    out = _columns(
        msgs,
        [("tick_time", lambda m: m["tick_time"]), ("fallback", lambda m: bool(m["fallback"]))],
    )
    cols: dict[str, tuple[list[float], list[float]]] = {}
    for ts, m in msgs:
        for s in m["stages"]:
            for f in ("solve_time", "iterations"):
                tt, vv = cols.setdefault(f"solver.{s['name']}.{f}", ([], []))
                tt.append(ts)
                vv.append(_num(s[f]))
    out.update({k: Series(np.array(tt), np.array(vv)) for k, (tt, vv) in cols.items()})
    return out


def _physics(msgs: list[tuple[float, dict[str, Any]]]) -> dict[str, Series]:
    """A physics engine's ``/physics`` (``vkctask.sim.physics_log``): the series the runner's
    physics metrics aggregate (``internal_force``, ``sensing_error.force``, ...), computed the
    same way from the logged vectors, and the vectors' components.
    """
    t, f, _ = _vectors(msgs, "internal_force")
    _, tau, _ = _vectors(msgs, "internal_torque")
    _, af, _ = _vectors(msgs, "applied_force")
    _, at, _ = _vectors(msgs, "applied_torque")
    _, sf, _ = _vectors(msgs, "sensed_force")
    _, st, _ = _vectors(msgs, "sensed_torque")
    _, vm, _ = _vectors(msgs, "velocity_measured")
    _, vc, _ = _vectors(msgs, "velocity_commanded")
    _, pos, _ = _vectors(msgs, "object_position")
    applied = np.hstack([af, at])
    sensed = np.hstack([sf, st])
    track = np.abs(vm - vc)
    out = {
        "internal_force": Series(t, np.linalg.norm(f, axis=1)),
        "internal_torque": Series(t, np.linalg.norm(tau, axis=1)),
        "sensing_error.force": Series(t, np.linalg.norm(sf - af, axis=1)),
        "sensing_error.torque": Series(t, np.linalg.norm(st - at, axis=1)),
        "velocity_tracking_error": Series(
            t, track.max(axis=1) if track.shape[1] else np.zeros(len(t))
        ),
    }
    for k, a in enumerate(("x", "y", "z")):
        out[f"internal_force.{a}"] = Series(t, f[:, k])
        out[f"internal_torque.{a}"] = Series(t, tau[:, k])
        out[f"object_position.{a}"] = Series(t, pos[:, k])
    for k, a in enumerate(WRENCH_AXES):
        out[f"applied_wrench.{a}"] = Series(t, applied[:, k])
        out[f"sensed_wrench.{a}"] = Series(t, sensed[:, k])
    return out


#: Topic → how its messages become series.
TOPIC_SERIES: dict[str, Extract] = {
    "/metrics": _metrics,
    "/joint_states": _joint_states,
    "/vkc": _vkc,
    "/wrench": _wrench,
    "/constraints": _constraints,
    "/solver": _solver,
    "/physics": _physics,
}


@dataclass(frozen=True)
class RunInfo:
    """What a log says about its run: control rate, simulated time, number of ticks, and
    whether it is a live session (``vkc serve``: time from its first tick, no planned
    duration, no simulated run to compare a baseline with).
    """

    rate_hz: float
    duration: float
    ticks: int
    live: bool = False

    @property
    def dt(self) -> float:
        """The control period (s)."""
        return 1.0 / self.rate_hz


#: Messages decoded at a time per topic while a log's series are read (memory: one block).
BLOCK = 256


class LogSeries:
    """The series of one run log, read in streaming passes.

    A series is decoded when it is asked for (:meth:`get`) or announced (:meth:`load`, which
    reads every series asked for in one pass over the file): the log's messages are streamed
    in blocks (:meth:`LogReader.iter_blocks`), each block goes through its topic's extractor
    (:data:`TOPIC_SERIES`), and only the series asked for are kept, as float arrays (the
    series of one topic share their time array). Memory is the kept series, not the log: a
    600 s run's claims read a few MB where its messages decoded would be gigabytes.
    :meth:`release` drops series no longer needed (a baseline goes topic by topic).
    """

    def __init__(self, log: LogReader | None, info: RunInfo | None = None, path: str = "") -> None:
        """``LogSeries(reader)``: the series of the log ``reader`` reads. ``LogSeries(None,
        info, path)``: of the log at ``path``, opened only if a series is asked for that was
        not handed in (:meth:`held`).
        """
        self._log = log
        self._path = path if log is None else str(log.path)
        self._cache: dict[str, Series | None] = {}
        self._names: dict[str, list[str]] = {}
        if info is None:
            info = _run_info(self._reader())
        self.info = info

    @classmethod
    def open(cls, path: str) -> LogSeries:
        """Read the log at ``path`` (raises :class:`LogError`)."""
        from vkctask.log import LogReader

        return cls(LogReader(path))

    @classmethod
    def held(cls, path: str, info: RunInfo, held: HeldSeries) -> LogSeries:
        """The series of the log at ``path``, of the run ``info`` describes, with the series
        ``held`` holds already read (by a :class:`SeriesTap` while the log was written: the
        same messages through the same extractors, so the same series as a pass over the
        file gives, ``tests/expect/test_held_series.py``); anything else is read from the
        file when asked for.
        """
        self = cls(None, info, path)
        self._take(held)
        return self

    @property
    def log(self) -> LogReader:
        """The log's reader (the file is opened at the first use)."""
        return self._reader()

    def _reader(self) -> LogReader:
        if self._log is None:
            from vkctask.log import LogReader

            self._log = LogReader(self._path)
        return self._log

    def load(self, names: Iterable[str]) -> None:
        """Decode the series ``names`` (those not already kept) in one pass over the log; a
        name the log lacks is remembered as missing.
        """
        want: dict[str, set[str]] = {}
        for name in names:
            if name in self._cache:
                continue
            for topic in _topics_for(name):
                if topic in self._names and name not in self._names[topic]:
                    continue  # this topic was read and has no such series
                want.setdefault(topic, set()).add(name)
        if want:
            self._stream(want)
        for topics in want.values():
            for name in topics:
                self._cache.setdefault(name, None)

    @property
    def kept(self) -> list[str]:
        """The series held in memory now."""
        return [name for name, s in self._cache.items() if s is not None]

    def release(self, names: Iterable[str]) -> None:
        """Forget the series ``names`` (they are read again if asked for)."""
        for name in names:
            if self._cache.get(name) is not None:
                del self._cache[name]

    def _stream(self, want: dict[str, set[str]]) -> None:
        """One pass over the log: the series ``want[topic]`` of each topic, and the names of
        every series of those topics.
        """
        log = self._reader()
        topics = [t for t in want if t in TOPIC_SERIES and log.has_topic(t)]
        pieces = _Pieces(want, topics)
        for topic, log_times, datas in log.iter_raw(topics, BLOCK):
            pieces.add(topic, _extract(log.path, topic, log_times, datas))
        self._take(pieces.held(want))

    def _take(self, held: HeldSeries) -> None:
        """Keep what a pass (or a :class:`SeriesTap`) read: its series and series names."""
        for topic, names in held.names.items():
            self._names[topic] = names
        self._cache.update(held.series)

    def names(self, topics: Iterable[str] | None = None) -> list[str]:
        """Every series of the log (of ``topics`` only, if given), sorted. Reading names
        keeps no series.
        """
        topics = list(topics if topics is not None else TOPIC_SERIES)
        unread = [t for t in topics if t not in self._names]
        if unread:
            self._stream({t: set() for t in unread})
        out: list[str] = []
        for topic in topics:
            out += self._names[topic]
        return sorted(out)

    def get(self, name: str) -> Series | None:
        """The series ``name``, or ``None`` if the log has none of that name."""
        if name not in self._cache:
            self.load([name])
        return self._cache.get(name)

    def fallback_times(self) -> FloatArray:
        """Times of the ticks that fell back to the safe command (every one is logged)."""
        s = self.get("fallback")
        if s is None:
            return np.zeros(0)
        return s.t[s.values > 0.5]


def _extract(
    path: str | Path, topic: str, times: list[int], datas: list[bytes]
) -> dict[str, Series]:
    """The series of one block of ``topic``'s messages: through the topic's extractor from
    undecoded messages (:data:`vkctask.expect.fast.RAW_SERIES`) where it has one and the block
    is of the shape it reads, else by the definition (:data:`TOPIC_SERIES`) on the decoded
    messages.
    """
    from vkctask.expect.fast import RAW_SERIES
    from vkctask.log.reader import decode_messages

    t = np.array(times, dtype=np.int64) / 1e9  # the reader's ns / 1e9, element by element
    fast = RAW_SERIES.get(topic)
    if fast is not None:
        cols = fast(t, datas)
        if cols is not None:
            return {name: Series(tt, vv) for name, (tt, vv) in cols.items()}
    block = list(zip(t.tolist(), decode_messages(datas, Path(path), topic), strict=True))
    try:
        return TOPIC_SERIES[topic](block)
    except (KeyError, IndexError, TypeError, ValueError) as err:
        raise LogError(f"{path}: {topic}: messages lack a field: {err!r}") from err


def _topics_for(name: str) -> tuple[str, ...]:
    """The topics a series of this name may come from (cheap routing before decoding)."""
    head = name.split(".", 1)[0]
    if head in PHYSICS_HEADS:
        return ("/physics",)
    return {
        "joint": ("/joint_states",),
        "vkc": ("/vkc",),
        "chi_dot_norm": ("/vkc",),
        "wrench": ("/wrench",),
        "constraint": ("/constraints",),
        "solver": ("/solver",),
        "tick_time": ("/solver",),
        "fallback": ("/solver",),
    }.get(head, ("/metrics",))


def _run_info(log: LogReader) -> RunInfo:
    return run_info(log.metadata, log.path, log.truncated, log.end_time)


def run_info(
    metadata: Mapping[str, Mapping[str, str]],
    path: str | Path,
    truncated: bool = False,
    end_time: float = 0.0,
) -> RunInfo:
    """The :class:`RunInfo` of a log with these Metadata records (``{record name: {key:
    value}}``, values as strings, as a log stores them), ``truncated`` (a killed run) with its
    last message at ``end_time`` [s]; ``path`` names the log in errors.
    """
    meta = metadata.get(METADATA_NAME, {})
    live = meta.get("mode") == "serve"
    try:
        rate = float(meta["rate_hz"])
        if live:  # known at the end (a killed session has none: what was logged)
            end = metadata.get(SESSION_METADATA_NAME, {}).get("duration")
            duration = float(end) if end is not None else end_time + 1.0 / rate
        else:
            duration = float(meta["duration"])
    except (KeyError, ValueError) as err:
        raise LogError(
            f"{path}: not a vkctask run log (its metadata lacks the control rate and "
            f"duration: {err})"
        ) from None
    if truncated:  # a killed run: the simulated time is what was logged
        duration = min(duration, end_time + 1.0 / rate)
    return RunInfo(rate, duration, round(duration * rate), live)


@dataclass
class HeldSeries:
    """Series read while a log was written (:class:`SeriesTap`), plain data (picklable: a
    writer process hands them back): the series asked for by name (``None``: the log has
    none of that name) and, per topic read, the names of all its series.
    """

    series: dict[str, Series | None] = field(default_factory=dict)
    names: dict[str, list[str]] = field(default_factory=dict)


class _Pieces:
    """The blocks' series of one pass, gathered into whole series (only those wanted)."""

    def __init__(self, want: Mapping[str, set[str]], topics: Iterable[str]) -> None:
        self.want = want
        self.parts: dict[str, list[Series]] = {}
        self.seen: dict[str, dict[str, None]] = {t: {} for t in topics}

    def add(self, topic: str, cols: dict[str, Series]) -> None:
        """One block of ``topic``'s messages, as its extractor gave it."""
        names = self.seen[topic]
        keep = self.want[topic]
        for name, series in cols.items():
            names[name] = None
            if name in keep:
                if series.values.base is not None:
                    # a row of the extractor's whole block (``/metrics``: every metric of the
                    # block in one matrix): kept alone, not with the rows nobody asked for
                    series = Series(series.t, series.values.copy())
                self.parts.setdefault(name, []).append(series)

    def held(self, want: Mapping[str, set[str]]) -> HeldSeries:
        """The whole series (those of one topic share their times), the names per topic and
        ``None`` for each series wanted that no block held.
        """
        out = HeldSeries()
        for topic, seen in self.seen.items():
            out.names[topic] = sorted(seen)
        for topic in want:
            out.names.setdefault(topic, [])
        times: dict[tuple[int, ...], FloatArray] = {}  # series of one topic share their times
        for name in list(self.parts):
            parts = self.parts[name]
            key = tuple(id(p.t) for p in parts)
            shared = times.get(key)
            if shared is None:
                shared = times[key] = np.concatenate([p.t for p in parts])
            whole = out.series[name] = Series(shared, np.concatenate([p.values for p in parts]))
            # the blocks give way to the whole series as each is joined: the join holds one
            # series twice at most, not every series (a 600 s run's writer: -12 MiB at its end)
            self.parts[name] = [whole]
        for names in want.values():
            for name in names:
                out.series.setdefault(name, None)
        return out


class SeriesTap:
    """The series ``names`` of a log, read from its messages as they are written (a
    :meth:`vkctask.log.LogWriter.tap` on :attr:`topics`): each topic's messages in blocks of
    :data:`BLOCK` through the same extractors as a pass over the file (:class:`LogSeries`),
    so :meth:`held` is what that pass would read, without reading the file back. ``path``
    names the log in errors.
    """

    def __init__(self, names: Iterable[str], path: str | Path) -> None:
        want: dict[str, set[str]] = {}
        for name in names:
            for topic in _topics_for(name):
                want.setdefault(topic, set()).add(name)
        self.want = want
        self.path = str(path)
        #: The topics whose messages :meth:`feed` wants.
        self.topics = [t for t in want if t in TOPIC_SERIES]
        self._pieces = _Pieces(want, [])
        self._pending: dict[str, tuple[list[int], list[bytes]]] = {}
        #: Messages fed, by topic (checked against what the log wrote: :meth:`complete`).
        self.fed: dict[str, int] = {}
        #: By topic, how many of the next messages :meth:`feed` is given were already read
        #: as series (:meth:`feed_series`).
        self._skip: dict[str, int] = {}

    def feed_series(
        self, topic: str, count: int, series: Mapping[str, tuple[FloatArray, FloatArray]]
    ) -> None:
        """The next ``count`` messages of ``topic``, as series: every series those messages
        hold, by name, as ``(log times [s], values)`` (log time in ns / 1e9, as the file gives
        it), exactly as the topic's extractor reads them from the JSON (NaN for ``null``):
        the writer's arrays the messages were encoded from
        (:meth:`vkctask.sim.blocks.BlockRecorder.write`), so that they are not decoded
        again. Those messages must then be written: :meth:`feed` counts them without reading
        them (:meth:`complete` is false until it has). The series of a topic whose names
        depend on which messages are read together (``/metrics`` and the vector topics:
        from a block's first message) are fed this way only when all of the run's messages
        on it have the same names (``tests/expect/test_held_series.py`` holds them equal to
        the file's, bit for bit).
        """
        if topic in self._pending:  # the messages fed before these first, in time order
            self._extract(topic)
        self.fed[topic] = self.fed.get(topic, 0) + count
        self._skip[topic] = self._skip.get(topic, 0) + count
        self._pieces.seen.setdefault(topic, {})
        self._pieces.add(topic, {name: Series(t, v) for name, (t, v) in series.items()})

    def feed(self, topic: str, ns: int, data: bytes) -> None:
        """One message of ``topic`` at log time ``ns``, as written."""
        skip = self._skip.get(topic)
        if skip:  # read already, as series (feed_series)
            self._skip[topic] = skip - 1
            return
        self.fed[topic] = self.fed.get(topic, 0) + 1
        pending = self._pending.get(topic)
        if pending is None:
            pending = self._pending[topic] = ([], [])
            self._pieces.seen.setdefault(topic, {})
        times, datas = pending
        times.append(ns)
        datas.append(data)
        if len(times) >= BLOCK:
            self._extract(topic)

    def feed_column(self, topic: str, ns: Sequence[int], datas: Sequence[bytes]) -> None:
        """:meth:`feed` of each message of a column of ``topic`` written at once (a
        :meth:`vkctask.log.LogWriter.tap` column): those already read as series counted at
        once, the others fed one by one.
        """
        skip = self._skip.get(topic, 0)
        n = len(datas)
        if skip >= n:
            self._skip[topic] = skip - n
            return
        for t_ns, data in zip(ns, datas, strict=True):
            self.feed(topic, t_ns, data)

    def _extract(self, topic: str) -> None:
        times, datas = self._pending.pop(topic)
        self._pieces.add(topic, _extract(self.path, topic, times, datas))

    def complete(self, written: Mapping[str, int]) -> bool:
        """Whether every message the log wrote on the tapped topics (``written``: counts by
        topic, :meth:`vkctask.log.LogWriter.counts`) was fed: a way of writing that bypassed
        the tap would otherwise leave series short (the run then reads its log back).
        """
        return all(
            self.fed.get(t, 0) == written.get(t, 0) and not self._skip.get(t) for t in self.topics
        )

    def held(self) -> HeldSeries:
        """The series asked for (after the log's last message)."""
        for topic in list(self._pending):
            self._extract(topic)
        return self._pieces.held(self.want)
