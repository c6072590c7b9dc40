"""MCAP log writer: JSON messages with JSON Schema channels, one channel per topic; ``/tf`` in
protobuf (Foxglove's ``foxglove.FrameTransforms``, :mod:`vkctask.log.protobuf`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING, Any, BinaryIO, cast

import numpy as np
import orjson

from vkctask import __version__
from vkctask.errors import LogError
from vkctask.log.protobuf import FrameTransformsEncoder, encode_frame_transforms
from vkctask.log.schemas import TOPICS, TopicSpec, topic_spec
from vkctask.log.transforms import quaternion_from_rotation

if TYPE_CHECKING:  # imported when a log is opened: a run whose log a writer process writes
    # imports this module (its block recorder's JSON helpers) but never mcap's records (~13 ms)
    from vkctask.log.mcap_file import McapFile

#: What :meth:`LogWriter.tap` calls with each message: ``(topic, log time [ns], bytes)`` (the
#: message as written: JSON, or ``/tf``'s protobuf).
Tap = Callable[[str, int, bytes], None]
#: What it calls instead, when given, with a column of messages of one topic written at once
#: (:meth:`LogWriter.write_encoded_columns`): ``(topic, log times [ns], bytes)``.
ColumnTap = Callable[[str, Sequence[int], Sequence[bytes]], None]

#: Uncompressed size at which a chunk is compressed and written out (per chunk lane in use, see
#: :func:`chunk_lane`). A process killed with SIGKILL loses at most the messages of the chunks
#: being filled (about 35 ticks of a PR2 run in two lanes; ``vkc run`` also writes them out at
#: every block).
DEFAULT_CHUNK_SIZE = 256 * 1024

#: The topics that fill chunks of their own (lane 1 of :class:`~vkctask.log.mcap_file.McapFile`,
#: see there): the 3-D view (``/tf``, ``/scene/*``, ``/robot_description``) and ``/command``,
#: about 60 % of a pr2_fig5 log's bytes, none of them read as a series
#: (``vkctask.expect.series.TOPIC_SERIES``). A pass over the series (the ``expect:`` claims,
#: ``vkc check``, the figures' series) then skips their chunks unopened; Foxglove reads either.
LANE_TOPICS = frozenset({"/tf", "/robot_description", "/command"})
LANE_PREFIXES = ("/scene/",)


def chunk_lane(topic: str) -> int:
    """The chunk lane of ``topic``: 1 for :data:`LANE_TOPICS` and ``/scene/*``, else 0."""
    return 1 if topic in LANE_TOPICS or topic.startswith(LANE_PREFIXES) else 0


#: Name of the Metadata record holding ``LogWriter(metadata=...)``.
METADATA_NAME = "vkctask"
#: Name of the Metadata record a live session's log (``vkc serve``) ends with: its summary and
#: its ``duration``, known only at the end (the ``vkctask`` record then has ``mode: serve``).
SESSION_METADATA_NAME = "vkctask.session"

#: ``compression=`` → the MCAP chunk compression string.
_COMPRESSION = {"zstd": "zstd", "lz4": "lz4", "none": ""}

_NS_PER_S = 1_000_000_000
_MAX_TIME_S = float(2**64 - 1) / _NS_PER_S


def _default(obj: object) -> Any:
    # numpy objects orjson does not take natively (e.g. object arrays).
    if isinstance(obj, np.ndarray | np.generic):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


_OPTIONS = orjson.OPT_SERIALIZE_NUMPY


def encode_json(obj: Any) -> bytes:
    """Compact JSON of ``obj`` (numpy arrays and scalars allowed); NaN and ±inf become ``null``.

    orjson writes floats as the shortest text that reads back to the same double (like
    ``repr``), about 18× faster than the stdlib encoder on a tick's ~400 floats.
    """
    try:
        return orjson.dumps(obj, default=_default, option=_OPTIONS)
    except orjson.JSONEncodeError as err:
        raise TypeError(str(err)) from err


def _to_ns(t: float) -> int:
    if not 0.0 <= t <= _MAX_TIME_S:  # also rejects NaN
        raise LogError(f"log time must be a finite number of seconds ≥ 0, got {t!r}")
    return round(t * _NS_PER_S)


def times_ns(times: Sequence[float] | np.ndarray) -> list[int]:
    """:func:`_to_ns` of each time (the same checks and ints), vectorised: ``round(t · 1e9)``
    is ``rint`` of the same double product (both round half to even).
    """
    arr = np.asarray(times, dtype=float).reshape(-1)
    if arr.size == 0:
        return []
    # (also rejects NaN; times past 2**62 ns, ~146 years, go one by one: int64 holds them)
    if not (arr >= 0.0).all() or not arr.max() < _LARGE_S:
        return [_to_ns(t) for t in arr.tolist()]
    out: list[int] = np.rint(arr * _NS_PER_S).astype(np.int64).tolist()
    return out


_LARGE_S = float(2**62) / _NS_PER_S


def stamps_json(times: Sequence[float] | np.ndarray) -> list[bytes]:
    """:func:`stamp_json` of each time, the ns computed at once (:func:`times_ns`)."""
    return [b'{"sec":%d,"nsec":%d}' % divmod(ns, _NS_PER_S) for ns in times_ns(times)]


def stamp_json(t: float) -> bytes:
    """The JSON of a Foxglove ``time`` for simulated time ``t`` [s]: ``{"sec":…,"nsec":…}``,
    as the JSON scene topics stamp their entities (``/tf``'s protobuf timestamps hold the
    same ``log time`` ns, :mod:`vkctask.log.protobuf`).
    """
    return b'{"sec":%d,"nsec":%d}' % divmod(_to_ns(t), _NS_PER_S)


class _FlushingFile:
    """A file whose every write reaches the OS at once.

    The mcap writer writes only whole records (a chunk, its message indexes, ...). Flushing
    after each write means a process killed with SIGKILL leaves every finished chunk on disk.
    """

    def __init__(self, path: Path) -> None:
        self._file: BinaryIO = open(path, "wb")  # noqa: SIM115 - closed by close()

    def write(self, data: bytes) -> int:
        n = self._file.write(data)
        self._file.flush()
        return n

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


class LogWriter:
    """Writes a vkctask run log as MCAP.

    Lifecycle (as foxglove/mcap's writer): :meth:`open` starts the file and writes the metadata
    and attachments; each topic's schema and channel are registered once, on its first message;
    :meth:`write` adds messages; :meth:`close` writes the last chunk, the summary (schemas,
    channels, statistics, chunk/attachment/metadata indexes) and the footer. As a context
    manager the log is closed on normal exit and on any exception, ``KeyboardInterrupt``
    included. Chunks are about ``chunk_size`` bytes before compression and are written as
    soon as they are full, so a killed process leaves a file :class:`~vkctask.log.LogReader`
    recovers up to the last complete chunk. The topics of :func:`chunk_lane` 1 (``/tf``, the
    scene, ``/command``) fill chunks of their own beside the others' (closed at the same
    moments), so reading the series topics never decompresses them.

    Times are simulated time in seconds ≥ 0, stored as log time = publish time in ns.
    Messages are dicts (numpy arrays and scalars allowed) encoded as compact JSON; a NaN or
    infinity is written as ``null``. :meth:`write` accepts the topics of
    :data:`vkctask.log.TOPICS` and any topic added with :meth:`register`; any other topic, a
    message lacking a top-level key of its schema, or a value JSON cannot hold raises
    :class:`~vkctask.errors.LogError`.

    ``metadata`` goes into one MCAP Metadata record named ``"vkctask"`` (values are converted
    with ``str``). ``attachments`` maps a name to ``(data, media_type)``. ``compression`` is
    ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: Mapping[str, object] | None = None,
        attachments: Mapping[str, tuple[bytes, str]] | None = None,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "zstd",
    ) -> None:
        if compression not in _COMPRESSION:
            raise LogError(
                f"unknown compression {compression!r}; choose one of {', '.join(_COMPRESSION)}"
            )
        if chunk_size <= 0:
            raise LogError(f"chunk_size must be positive, got {chunk_size}")
        self._path = Path(path)
        self._metadata = {str(k): str(v) for k, v in (metadata or {}).items()}
        self._attachments = dict(attachments or {})
        self._chunk_size = chunk_size
        self._compression = _COMPRESSION[compression]
        self._topics: dict[str, TopicSpec] = dict(TOPICS)
        self._channels: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._file: _FlushingFile | None = None
        self._writer: McapFile | None = None
        self._closed = False
        #: /tf's encoder of each frame list written (its layouts built once)
        self._tf_encoders: dict[tuple[tuple[str, str], ...], FrameTransformsEncoder] = {}
        #: :meth:`tap`: by topic, and by the channel id of each tapped topic once it has one
        self._tap_topics: dict[str, tuple[Tap, ColumnTap | None]] = {}
        self._taps: dict[int, tuple[str, Tap, ColumnTap | None]] = {}
        #: :meth:`before_close`'s callables, called first by :meth:`close`
        self._before_close: list[Callable[[], None]] = []

    # -- lifecycle --------------------------------------------------------------------------

    @property
    def path(self) -> Path:
        """The file being written."""
        return self._path

    @property
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`close`."""
        return self._writer is not None

    def open(self) -> LogWriter:
        """Create the file, write the header, the metadata and the attachments."""
        if self._writer is not None:
            return self
        if self._closed:
            raise LogError(f"{self._path}: log already closed")
        try:
            self._path.parent.mkdir(parents=True, exist_ok=True)
            self._file = _FlushingFile(self._path)
        except OSError as err:
            raise LogError(f"cannot create log {self._path}: {err.strerror or err}") from err
        from vkctask.log.mcap_file import McapFile

        try:
            writer = McapFile(
                cast(IO[bytes], self._file),
                chunk_size=self._chunk_size,
                compression=self._compression,
            )
        except ImportError as err:  # compression library missing
            self._file.close()
            raise LogError(f"cannot write {self._path}: {err}") from err
        writer.start(profile="", library=f"vkctask/{__version__}")
        self._writer = writer
        if self._metadata:
            writer.add_metadata(METADATA_NAME, self._metadata)
        now = time.time_ns()
        for name, (data, media_type) in self._attachments.items():
            writer.add_attachment(
                create_time=now, log_time=0, name=name, media_type=media_type, data=bytes(data)
            )
        return self

    def before_close(self, fn: Callable[[], None]) -> None:
        """Call ``fn()`` when :meth:`close` starts, while the log is still open (a writer that
        holds messages back writes them there: :class:`~vkctask.sim.block_process.RunWriter`
        holds a block's parts until its last one). The file is finalized even if ``fn`` raises
        (its error is then :meth:`close`'s).
        """
        self._before_close.append(fn)

    def close(self) -> None:
        """Finalize the file (last chunk, summary, index, footer) and close it. Idempotent."""
        hooks, self._before_close = self._before_close, []
        try:
            if self._writer is not None:
                for fn in hooks:
                    fn()
        finally:
            writer, self._writer = self._writer, None
            self._closed = True
            if writer is not None:
                assert self._file is not None
                try:
                    writer.finish()
                finally:
                    self._file.close()

    def __enter__(self) -> LogWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- topics -----------------------------------------------------------------------------

    def register(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> None:
        """Allow messages on an extra ``topic`` with the given JSON Schema.

        The schema's ``required`` list (if any) is checked on every message like the built-in
        topics. Registering a built-in topic or an already registered one raises ``LogError``.
        """
        if topic in self._topics:
            raise LogError(f"topic {topic} is already registered")
        self._topics[topic] = topic_spec(topic, schema_name, schema)

    def tap(self, topics: Iterable[str], fn: Tap, column: ColumnTap | None = None) -> None:
        """Call ``fn(topic, log time [ns], data)`` with every message written on ``topics``
        from now on, as it is added to the file (its bytes, whichever method wrote it: JSON, or
        ``/tf``'s protobuf):
        e.g. :class:`vkctask.expect.series.SeriesTap`, which reads a run's claims from the messages
        as they are written instead of from the file afterwards. One tap per topic.
        ``column(topic, log times, datas)``, if given, is called instead of ``fn`` once per
        topic with the messages a :meth:`write_encoded_columns` call writes on it (the same
        messages in the same order, in one call).
        """
        for topic in topics:
            self._tap_topics[topic] = (fn, column)
            channel_id = self._channels.get(topic)
            if channel_id is not None:
                self._taps[channel_id] = (topic, fn, column)

    def counts(self) -> dict[str, int]:
        """The number of messages written so far, by topic."""
        return {topic: self._sequence[cid] for topic, cid in self._channels.items()}

    def _channel(self, topic: str) -> int:
        """The channel id of ``topic``, its schema and channel registered on first use."""
        channel_id = self._channels.get(topic)
        if channel_id is not None:
            return channel_id
        writer = self._require_open()
        spec = self._topics.get(topic)
        if spec is None:
            raise LogError(
                f"unknown log topic {topic!r}; known topics: {', '.join(self._topics)} "
                "(add one with LogWriter.register)"
            )
        lane = chunk_lane(topic)
        schema_id = self._schema_ids.get(spec.schema_name)
        if schema_id is None:
            schema_id = writer.register_schema(
                name=spec.schema_name,
                encoding=spec.schema_encoding,
                data=spec.schema_bytes,
                lane=lane,
            )
            self._schema_ids[spec.schema_name] = schema_id
        channel_id = writer.register_channel(
            topic=topic, message_encoding=spec.message_encoding, schema_id=schema_id, lane=lane
        )
        self._channels[topic] = channel_id
        self._sequence[channel_id] = 0
        tap = self._tap_topics.get(topic)
        if tap is not None:
            self._taps[channel_id] = (topic, *tap)
        out: int = channel_id
        return out

    def _require_open(self) -> McapFile:
        if self._writer is None:
            state = "closed" if self._closed else "not open"
            raise LogError(f"{self._path}: log is {state}")
        return self._writer

    # -- messages ---------------------------------------------------------------------------

    def write(self, topic: str, t: float, message: Mapping[str, Any]) -> None:
        """Add one message on ``topic`` at simulated time ``t`` [s]."""
        channel_id = self._channel(topic)
        spec = self._topics[topic]
        if not isinstance(message, Mapping):
            raise LogError(f"{topic}: a message is a mapping, got {type(message).__name__}")
        if not spec.required <= message.keys():
            missing = sorted(spec.required - message.keys())
            raise LogError(f"{topic}: message lacks {', '.join(missing)} ({spec.schema_name})")
        if spec.message_encoding == "protobuf":  # /tf: foxglove.FrameTransforms
            data = encode_frame_transforms(message)
        else:
            try:
                data = encode_json(message)
            except (TypeError, RecursionError) as err:
                raise LogError(f"{topic}: message cannot be written as JSON: {err}") from err
        self._add(channel_id, _to_ns(t), data)

    def _add(self, channel_id: int, ns: int, data: bytes) -> None:
        writer = self._writer
        if writer is None:
            self._require_open()
            return
        seq = self._sequence[channel_id] = self._sequence[channel_id] + 1
        writer.add_message(channel_id, ns, data, seq)
        if self._taps:
            self._tapped(((channel_id, data, seq),), ns)

    def _tapped(self, batch: Iterable[tuple[int, bytes, int]], ns: int) -> None:
        """Hand the messages just added on tapped channels to their taps (:meth:`tap`)."""
        taps = self._taps
        for channel_id, data, _ in batch:
            tap = taps.get(channel_id)
            if tap is not None:
                tap[1](tap[0], ns, data)

    def write_frame_transforms(self, t: float, transforms: Iterable[tuple[str, str, Any]]) -> None:
        """Add a ``foxglove.FrameTransforms`` message on ``/tf`` at simulated time ``t`` [s].

        ``transforms`` holds ``(parent_frame_id, child_frame_id, T)`` with ``T`` the 4×4
        homogeneous transform ``g_parent,child`` (numpy array or nested lists; only the top
        3×4 block is read). Every transform is stamped with ``t``; rotations become unit
        quaternions by Shepperd's method (:func:`vkctask.log.transforms.quaternion_from_rotation`).
        """
        ns = _to_ns(t)
        frames: list[tuple[str, str]] = []
        values: list[tuple[float, ...]] = []
        for item in transforms:
            try:
                parent, child, matrix = item
                rows = matrix.tolist() if hasattr(matrix, "tolist") else matrix
                (r00, r01, r02, tx), (r10, r11, r12, ty), (r20, r21, r22, tz) = (
                    rows[0][:4],
                    rows[1][:4],
                    rows[2][:4],
                )
                x, y, z, w = quaternion_from_rotation(r00, r01, r02, r10, r11, r12, r20, r21, r22)
                values.append(
                    (float(tx), float(ty), float(tz), float(x), float(y), float(z), float(w))
                )
            except (TypeError, ValueError, IndexError, ZeroDivisionError) as err:
                raise LogError(
                    f"/tf: each transform is (parent, child, 4×4 matrix); got {item!r:.200}"
                ) from err
            if type(parent) is not str or type(child) is not str:
                raise LogError(f"/tf: frame ids must be strings, got {parent!r}, {child!r}")
            frames.append((parent, child))
        channel_id = self._channel("/tf")
        self._add(channel_id, ns, self._tf_encoder(frames).encode_one(ns, values))

    def write_transform_stack(
        self, t: float, frames: Sequence[tuple[str, str]], poses: np.ndarray
    ) -> None:
        """:meth:`write_frame_transforms` for ``poses`` stacked as an ``(n, 4, 4)`` array, one per
        ``(parent, child)`` in ``frames`` (one conversion to Python floats for the whole stack;
        for a few dozen small matrices that beats vectorising Shepperd's branches).
        """
        poses = np.asarray(poses, dtype=float)
        if poses.shape != (len(frames), 4, 4):
            raise LogError(f"/tf: expected {len(frames)} poses of shape (4, 4), got {poses.shape}")
        ns = _to_ns(t)
        values: list[tuple[float, ...]] = []
        rot = poses[:, :3, :3].reshape(len(frames), 9).tolist()
        for (tx, ty, tz), r in zip(poses[:, :3, 3].tolist(), rot, strict=True):
            values.append((tx, ty, tz, *quaternion_from_rotation(*r)))
        channel_id = self._channel("/tf")
        self._add(channel_id, ns, self._tf_encoder(frames).encode_one(ns, values))

    def _tf_encoder(self, frames: Sequence[tuple[str, str]]) -> FrameTransformsEncoder:
        key = tuple(frames)
        encoder = self._tf_encoders.get(key)
        if encoder is None:
            encoder = self._tf_encoders[key] = FrameTransformsEncoder(key)
        return encoder

    def write_encoded(self, topic: str, t: float, data: bytes) -> None:
        """Add one message on ``topic`` whose JSON the caller encoded (the block logger,
        which encodes each topic's constant parts once); not checked against the schema.
        """
        channel_id = self._channel(topic)
        self._add(channel_id, _to_ns(t), data)

    def write_encoded_tick(self, t: float, messages: Sequence[tuple[str, bytes]]) -> None:
        """:meth:`write_encoded` of several messages at one time ``t`` (one tick's topics, in
        order): the same records, with the time converted once and one call into the file.
        """
        ns = _to_ns(t)
        writer = self._require_open()
        sequence = self._sequence
        batch = []
        for topic, data in messages:
            channel_id = self._channel(topic)
            seq = sequence[channel_id] = sequence[channel_id] + 1
            batch.append((channel_id, data, seq))
        writer.add_messages(ns, batch)
        if self._taps:
            self._tapped(batch, ns)

    def write_encoded_columns(
        self, times: Sequence[float], columns: Sequence[tuple[str, Sequence[bytes]]]
    ) -> None:
        """:meth:`write_encoded_tick` of a block of ticks at once: at each ``times[i]`` the
        message ``data[i]`` of each ``(topic, data)`` column, in column order. The same
        records as one :meth:`write_encoded_tick` per tick (chunks closed at the same
        messages), for a fraction of its Python work per message
        (:meth:`~vkctask.log.mcap_file.McapFile.add_columns`).
        """
        writer = self._require_open()
        ns = times_ns(times)
        if any(len(data) != len(ns) for _, data in columns):
            raise LogError(f"a column of messages does not hold one for each of {len(ns)} times")
        sequence = self._sequence
        batch = []
        for topic, data in columns:
            channel_id = self._channel(topic)
            seq0 = sequence[channel_id] + 1
            sequence[channel_id] += len(data)
            batch.append((channel_id, list(data), seq0))
        writer.add_columns(ns, batch)
        # A writer that hands its messages to taps as they are added (``LogWriter.tap`` where
        # this writer has it) hands these over too, topic by topic, each in time order.
        taps = self._taps
        if taps:
            for channel_id, data, _ in batch:
                tap = taps.get(channel_id)
                if tap is None:
                    continue
                topic, fn, column = tap
                if column is not None:
                    column(topic, ns, data)
                    continue
                for t_ns, message in zip(ns, data, strict=True):
                    fn(topic, t_ns, message)

    def write_transform_values(
        self, t: float, frames: Sequence[tuple[str, str]], values: np.ndarray
    ) -> None:
        """A ``foxglove.FrameTransforms`` message on ``/tf`` from ``values`` (n, 7): each
        frame's translation ``x, y, z`` and unit quaternion ``x, y, z, w``, already computed
        (e.g. for a block of ticks at once). The bytes :meth:`write_frame_transforms` writes
        for the same numbers.
        """
        values = np.asarray(values, dtype=float)
        if values.shape != (len(frames), 7):
            raise LogError(f"/tf: expected values of shape ({len(frames)}, 7), got {values.shape}")
        ns = _to_ns(t)
        channel_id = self._channel("/tf")
        self._add(channel_id, ns, self._tf_encoder(frames).encode_one(ns, values))

    def flush(self) -> None:
        """Close the MCAP chunk in progress and write it out (a block boundary: a process
        killed after this loses nothing written before).
        """
        self._require_open().flush()

    def add_metadata(self, name: str, data: Mapping[str, object]) -> None:
        """Add one more Metadata record (values converted with ``str``)."""
        self._require_open().add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def add_attachment(self, name: str, data: bytes, media_type: str) -> None:
        """Add one more attachment (written at once, outside the chunks)."""
        self._require_open().add_attachment(
            create_time=time.time_ns(), log_time=0, name=name, media_type=media_type, data=data
        )
