"""A chunked MCAP writer whose message path costs one ``struct.pack`` per message.

The records are those of foxglove/mcap's Python ``Writer`` (``mcap.writer``), in the same
order and with the same summary (schemas, channels, statistics, chunk, attachment and metadata
indexes, summary offsets, footer CRC), so every MCAP reader and Foxglove read the file the
same way. What differs is the hot path: ``mcap.writer.Writer.add_message`` builds a
``Message`` record object, a ``MessageIndex`` entry and statistics through several Python calls
per message (about 15–35 µs a message on this machine, ten messages per logged tick); here a
message is one packed header appended to a list, its index entry two ints, and the statistics
are counted per chunk. A chunk (its records compressed, then its message indexes) goes to the
stream in one ``write``, so a process killed while writing leaves at most a truncated last
chunk, which :class:`~vkctask.log.LogReader` skips.

The rare records (header, schemas, channels, metadata, attachments, the summary) are written
with ``mcap.records`` themselves.

**Lanes.** A channel may be given a lane (``register_channel(..., lane=k)``): each lane fills
a chunk of its own, so a reader that wants only some topics skips the chunks of the others
unopened (:mod:`vkctask.log.chunks` reads a chunk only if its index names a wanted channel).
The chunks still close together: once the records of all lanes exceed ``chunk_size`` per lane
in use, every lane's chunk is written, lane by lane, in one ``write``. So a lane's chunk is
``chunk_size`` on average (smaller chunks would compress worse), the chunks of one such window
span the same ticks, and a reader that reads every topic holds one window at a time. A
channel's schema and channel records go into its lane's chunk (a schema used in two lanes is
written in both: MCAP allows repeated identical records), so a streaming reader meets them
before the channel's first message. With one lane (the default) the file is the one this
writer always wrote.
"""

from __future__ import annotations

import bisect
import ctypes
import struct
import zlib
from collections import defaultdict
from typing import IO, Any

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from vkctask import native

MAGIC = b"\x89MCAP0\r\n"

#: A Message record's fixed part: opcode, record length, channel id, sequence, log time,
#: publish time (the data follows).
_MESSAGE = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = 2 + 4 + 8 + 8
#: The same fixed part as a packed numpy record (a block's headers packed at once).
_MESSAGE_DTYPE = np.dtype(
    [
        ("op", "u1"),
        ("length", "<u8"),
        ("channel", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
    ]
)
#: A Chunk record up to its compression string: opcode, length, start, end, size, CRC.
_CHUNK_HEAD = struct.Struct("<BQQQQI")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
#: A MessageIndex record's fixed part: opcode, record length, channel id, records' byte length.
_INDEX_HEAD = struct.Struct("<BQHI")


#: The ``crc32`` kernel's prototypes (:func:`vkctask.native.bind`).
_CRC = {"vkc_crc32": (ctypes.c_uint32, (ctypes.c_void_p, ctypes.c_int64, ctypes.c_uint32))}


def chunk_crc(data: bytes) -> int:
    """MCAP's CRC-32 of a chunk's uncompressed records: ``zlib.crc32(data)``, computed by the
    native kernel ``vkctask/native/crc32.c`` where it loads (carry-less multiplication on
    CPUs with PCLMULQDQ: ~11 against zlib's ~2.3 GB/s on this machine, measured), else by
    zlib (``VKCTASK_NATIVE=0``, :func:`vkctask.native.numpy_path`, no compiler). The same
    number either way (``tests/log/test_crc32.py``).
    """
    lib = native.bind("crc32", _CRC)
    if lib is None:
        return zlib.crc32(data)
    out: int = lib.vkc_crc32(data, len(data), 0)
    return out


def _compressor(name: str) -> Any:
    """The chunk compression function of ``name`` (``"zstd"``, ``"lz4"`` or ``""``)."""
    if name == "zstd":
        import zstandard

        # level 1, not zstd's default 3: on pr2_fig5's chunks it is faster and compresses as
        # well (benchmarks/bench_encodings.py); with a smaller match table (hash_log 13, level
        # 1's is 14) and matches of 7 bytes or more (level 1: 6): the log's JSON repeats its
        # keys and names, not short runs of digits, so this is ~10 % faster for the same file
        # (240 chunks of a 20 s pr2_fig5 run: 27.2 against 30.2 µs a tick, 10.66 against
        # 10.65 MB)
        params = zstandard.ZstdCompressionParameters.from_level(1, hash_log=13, min_match=7)
        return zstandard.ZstdCompressor(compression_params=params).compress
    if name == "lz4":
        import lz4.frame

        return lz4.frame.compress
    return None


class _Lane:
    """One lane's chunk in progress: its records, their size, each channel's (time, offset)
    entries, its time range and message count, and the schemas whose records it has had.
    """

    __slots__ = ("end", "index", "messages", "parts", "schemas", "size", "start")

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0
        self.index: dict[int, list[int]] = {}
        self.start = 0
        self.end = 0
        self.messages = 0
        self.schemas: set[int] = set()


class _Block:
    """One lane's columns of an :meth:`McapFile.add_columns` call, laid out once: the records
    in tick order (each tick's columns in column order) as header and data pieces, their
    headers packed as one array, their sizes' running sum; :meth:`add` appends ticks ``a``
    to ``b`` to the lane's chunk in progress.
    """

    __slots__ = ("channels", "cum", "k", "lane", "parts", "per_tick", "times")

    def __init__(
        self, lane: _Lane, columns: list[tuple[int, list[bytes], int]], log_times: list[int]
    ) -> None:
        n, k = len(log_times), len(columns)
        count = n * k
        if k == 1:
            datas = columns[0][1]
        else:
            datas = [d for tick in zip(*(c[1] for c in columns), strict=True) for d in tick]
        # each record's size: its header (opcode, length, channel, sequence, two times) + data
        sizes = np.fromiter(map(len, datas), dtype=np.int64, count=count) + (9 + _MESSAGE_FIXED)
        head = np.empty(count, dtype=_MESSAGE_DTYPE)
        head["op"] = Opcode.MESSAGE
        head["length"] = sizes - 9
        head["channel"] = np.tile(np.array([c[0] for c in columns], dtype=np.uint16), n)
        seq0 = np.array([c[2] for c in columns], dtype=np.int64)
        head["sequence"] = (np.arange(n, dtype=np.int64)[:, None] + seq0[None, :]).ravel()
        head["log_time"] = head["publish_time"] = np.repeat(np.array(log_times, np.uint64), k)
        packed = head.tobytes()
        w = _MESSAGE.size
        parts: list[bytes] = [b""] * (2 * count)
        parts[0::2] = [packed[o : o + w] for o in range(0, w * count, w)]
        parts[1::2] = datas
        self.lane, self.k, self.parts, self.times = lane, k, parts, log_times
        self.channels = [c[0] for c in columns]
        self.per_tick = sizes.reshape(n, k).sum(axis=1)
        self.cum = np.concatenate([[0], np.cumsum(sizes)])  # records' offsets from the first

    def add(self, a: int, b: int) -> None:
        """Ticks ``a`` to ``b`` into the lane's chunk in progress."""
        lane, k = self.lane, self.k
        n, lo, hi = b - a, a * k, b * k
        lane.parts += self.parts[2 * lo : 2 * hi]
        offsets = (self.cum[lo:hi] + (lane.size - int(self.cum[lo]))).tolist()
        times = self.times[a:b]
        index = lane.index
        for m, channel_id in enumerate(self.channels):
            entries = index.get(channel_id)
            if entries is None:
                entries = index[channel_id] = []
            pairs = [0] * (2 * n)
            pairs[0::2] = times
            pairs[1::2] = offsets[m::k]
            entries += pairs
        t0, t1 = min(times), max(times)
        if lane.messages == 0:
            lane.start, lane.end = t0, t1
        else:
            lane.start, lane.end = min(lane.start, t0), max(lane.end, t1)
        lane.messages += hi - lo
        lane.size += int(self.cum[hi] - self.cum[lo])


class McapFile:
    """Writes an MCAP file to ``stream`` (anything with ``write`` and ``tell``).

    Lifecycle: :meth:`start`, then :meth:`register_schema` / :meth:`register_channel` (their
    records go into the chunk in progress, as ``mcap.writer`` does), :meth:`add_message`,
    :meth:`add_metadata`, :meth:`add_attachment` in any order, :meth:`flush` to close the
    chunk in progress, :meth:`finish` for the summary and the footer. A chunk is closed
    and written once its uncompressed records exceed ``chunk_size`` bytes.
    ``compression``: ``"zstd"``, ``"lz4"`` or ``""`` (none).
    """

    def __init__(self, stream: IO[bytes], *, chunk_size: int, compression: str) -> None:
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._compress = _compressor(compression)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = defaultdict(int)  # messages per channel
        self._messages = 0
        self._chunks = 0
        self._start_time = 0
        self._end_time = 0
        # the chunks in progress, one per lane (lane 0 first); the size of all their records
        self._lanes: list[_Lane] = [_Lane()]
        self._lane_of: dict[int, _Lane] = {}  # channel id → its lane's chunk in progress
        self._size = 0

    def _record(self, record: Any) -> bytes:
        builder = RecordBuilder()
        record.write(builder)
        out: bytes = builder.end()
        return out

    def _emit(self, data: bytes) -> None:
        self._stream.write(data)

    # -- records --------------------------------------------------------------------------
    def start(self, profile: str = "", library: str = "") -> None:
        """The magic and the Header record."""
        self._emit(MAGIC + self._record(Header(profile, library)))

    def _lane(self, lane: int) -> _Lane:
        if lane < 0:
            raise ValueError(f"a lane is a number >= 0, got {lane}")
        while len(self._lanes) <= lane:
            self._lanes.append(_Lane())
        return self._lanes[lane]

    def register_schema(self, name: str, encoding: str, data: bytes, lane: int = 0) -> int:
        """A new schema's id (its record goes into the chunk in progress of ``lane``)."""
        schema_id = len(self._schemas) + 1
        schema = Schema(id=schema_id, data=data, encoding=encoding, name=name)
        self._schemas[schema_id] = schema
        target = self._lane(lane)
        self._append(target, self._record(schema))
        target.schemas.add(schema_id)
        return schema_id

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict[str, str] | None = None,
        lane: int = 0,
    ) -> int:
        """A new channel's id (its record goes into the chunk in progress of ``lane``, where
        its messages go; after its schema's record if that lane has not had it yet).
        """
        channel_id = len(self._channels) + 1
        channel = Channel(
            id=channel_id,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata or {}),
        )
        self._channels[channel_id] = channel
        target = self._lane(lane)
        schema = self._schemas.get(schema_id)
        if schema is not None and schema_id not in target.schemas:
            self._append(target, self._record(schema))
            target.schemas.add(schema_id)
        self._append(target, self._record(channel))
        self._lane_of[channel_id] = target
        return channel_id

    def _append(self, lane: _Lane, record: bytes) -> None:
        lane.parts.append(record)
        lane.size += len(record)
        self._size += len(record)

    def add_message(self, channel_id: int, log_time: int, data: bytes, sequence: int) -> None:
        """One message (log time = publish time) into the chunk in progress of its channel's
        lane (lane 0 for a channel this writer did not register).
        """
        lane = self._lane_of.get(channel_id, self._lanes[0])
        if lane.messages == 0:
            lane.start = lane.end = log_time
        elif log_time < lane.start:
            lane.start = log_time
        elif log_time > lane.end:
            lane.end = log_time
        entries = lane.index.get(channel_id)
        if entries is None:
            entries = lane.index[channel_id] = []
        entries += (log_time, lane.size)
        n = len(data)
        lane.parts += (
            _MESSAGE.pack(
                Opcode.MESSAGE, _MESSAGE_FIXED + n, channel_id, sequence, log_time, log_time
            ),
            data,
        )
        lane.size += 1 + 8 + _MESSAGE_FIXED + n
        self._size += 1 + 8 + _MESSAGE_FIXED + n
        lane.messages += 1
        if self._size > self._chunk_size * len(self._lanes):
            self.flush()

    def add_messages(self, log_time: int, messages: list[tuple[int, bytes, int]]) -> None:
        """Several messages of one log time, ``(channel id, data, sequence)`` each: the same
        records as :meth:`add_message` one by one, with the chunks closed at most once, after
        them (a chunk may then exceed ``chunk_size`` by these messages).
        """
        if not messages:
            return
        lanes = self._lanes
        before = [lane.messages for lane in lanes]
        lane_of, first = self._lane_of, lanes[0]
        pack, op, fixed = _MESSAGE.pack, Opcode.MESSAGE, _MESSAGE_FIXED
        for channel_id, data, sequence in messages:
            lane = lane_of.get(channel_id, first)
            index = lane.index
            entries = index.get(channel_id)
            if entries is None:
                entries = index[channel_id] = []
            size = lane.size
            entries += (log_time, size)
            n = len(data)
            lane.parts += (pack(op, fixed + n, channel_id, sequence, log_time, log_time), data)
            lane.size = size + 9 + fixed + n
            lane.messages += 1
        total = 0
        for lane, had in zip(lanes, before, strict=True):
            total += lane.size
            if lane.messages == had:
                continue
            if had == 0:
                lane.start = lane.end = log_time
            elif log_time < lane.start:
                lane.start = log_time
            elif log_time > lane.end:
                lane.end = log_time
        self._size = total
        if total > self._chunk_size * len(lanes):
            self.flush()

    def add_columns(
        self, log_times: list[int], columns: list[tuple[int, list[bytes], int]]
    ) -> None:
        """A block of ticks at once: at ``log_times[i]`` the messages ``data[i]`` of each column
        ``(channel id, data, first sequence)`` in column order, with sequence ``first + i``.
        The same records, message indexes, statistics and chunk boundaries as
        :meth:`add_messages` called tick by tick (a chunk is closed after the tick whose
        messages take the records past ``chunk_size`` per lane), with the sizes, headers,
        offsets and index entries of the whole block computed at once, per lane
        (:class:`_Block`), and each chunk's window of ticks sliced out of them.
        """
        nb = len(log_times)
        if nb == 0 or not columns:
            return
        for _, data, _ in columns:
            if len(data) != nb:
                raise ValueError(f"a column holds {len(data)} messages for {nb} log times")
        first = self._lanes[0]
        by_lane: dict[int, tuple[_Lane, list[int]]] = {}  # id(lane) → lane, its columns
        for j, (channel_id, _, _) in enumerate(columns):
            lane = self._lane_of.get(channel_id, first)
            by_lane.setdefault(id(lane), (lane, []))[1].append(j)
        blocks = [
            _Block(lane, [columns[j] for j in cols], log_times) for lane, cols in by_lane.values()
        ]
        # each tick's records, all lanes: where add_messages would close the chunks
        per_tick = sum(b.per_tick for b in blocks)
        cum = np.cumsum(per_tick).tolist()
        start = 0
        while start < nb:
            # the window of ticks up to (and with) the one after which add_messages flushes
            limit = self._chunk_size * len(self._lanes)
            before = cum[start - 1] if start else 0
            # the first tick whose records take the total past the limit ends the window
            end = bisect.bisect_right(cum, limit - self._size + before, lo=start) + 1
            end = min(end, nb)
            for b in blocks:
                b.add(start, end)
            self._size = total = sum(lane.size for lane in self._lanes)
            if total > limit:
                self.flush()
            start = end

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A Metadata record (after the chunk in progress, which is closed first)."""
        self.flush()
        record = self._record(Metadata(name=name, metadata=data))
        offset = self._stream.tell()
        self._emit(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        """An Attachment record (after the chunk in progress, which is closed first)."""
        self.flush()
        record = self._record(
            Attachment(
                create_time=create_time,
                log_time=log_time,
                name=name,
                media_type=media_type,
                data=data,
            )
        )
        offset = self._stream.tell()
        self._emit(record)
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=len(record),
                create_time=create_time,
                log_time=log_time,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )

    # -- chunks ---------------------------------------------------------------------------
    def flush(self) -> None:
        """Close the chunks in progress (those holding a message) and write them, each with
        its message indexes, lane by lane, in one ``write``.
        """
        offset = self._stream.tell()
        pieces: list[bytes] = []
        for lane in self._lanes:
            if lane.messages:
                offset = self._chunk(lane, offset, pieces)
        if pieces:
            self._emit(b"".join(pieces))
        self._size = sum(lane.size for lane in self._lanes)

    def _chunk(self, lane: _Lane, offset: int, pieces: list[bytes]) -> int:
        """Lane's chunk and message indexes appended to ``pieces`` (to be written at
        ``offset``); the lane starts a new chunk. Returns the offset after them.
        """
        data = b"".join(lane.parts)
        crc = chunk_crc(data)
        packed = data if self._compress is None else self._compress(data)
        comp = self._compression.encode()
        head = _CHUNK_HEAD.pack(
            Opcode.CHUNK,
            8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(packed),
            lane.start,
            lane.end,
            len(data),
            crc,
        )
        chunk = b"".join((head, _U32.pack(len(comp)), comp, _U64.pack(len(packed)), packed))
        pieces.append(chunk)
        index_offsets: dict[int, int] = {}
        at = offset + len(chunk)
        for channel_id, entries in lane.index.items():
            body = struct.pack(f"<{len(entries)}Q", *entries)
            record = _INDEX_HEAD.pack(
                Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel_id, len(body)
            )
            index_offsets[channel_id] = at
            pieces += (record, body)
            at += len(record) + len(body)
            self._counts[channel_id] += len(entries) // 2
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=lane.start,
                message_end_time=lane.end,
                chunk_start_offset=offset,
                chunk_length=len(chunk),
                message_index_offsets=index_offsets,
                message_index_length=at - offset - len(chunk),
                compression=self._compression,
                compressed_size=len(packed),
                uncompressed_size=len(data),
            )
        )
        if self._messages == 0:
            self._start_time, self._end_time = lane.start, lane.end
        else:
            self._start_time = min(self._start_time, lane.start)
            self._end_time = max(self._end_time, lane.end)
        self._messages += lane.messages
        self._chunks += 1
        lane.parts, lane.size, lane.index, lane.messages = [], 0, {}, 0
        return at

    def finish(self) -> None:
        """The last chunk, DataEnd, the summary section, the footer and the closing magic.

        Schemas and channels registered after the last message are written into the summary
        only if no chunk holds them (a chunk without messages is not written).
        """
        self.flush()
        self._emit(self._record(DataEnd(0)))
        summary_start = self._stream.tell()
        parts: list[bytes] = []
        size = 0
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records: list[Any]) -> None:
            nonlocal size
            start = size
            for r in records:
                data = self._record(r)
                parts.append(data)
                size += len(data)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + start,
                    group_length=size - start,
                )
            )

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        stats = Statistics(
            message_count=self._messages,
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes),
            chunk_count=self._chunks,
            message_start_time=self._start_time,
            message_end_time=self._end_time,
            channel_message_counts=dict(self._counts),
        )
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, list(self._chunk_indexes))
        group(Opcode.ATTACHMENT_INDEX, list(self._attachment_indexes))
        group(Opcode.METADATA_INDEX, list(self._metadata_indexes))
        summary_offset_start = summary_start + size
        for so in offsets:
            data = self._record(so)
            parts.append(data)
            size += len(data)
        summary = b"".join(parts)
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            struct.pack(
                "<BQQQ",
                Opcode.FOOTER,
                8 + 8 + 4,
                summary_start if summary else 0,
                summary_offset_start,
            ),
            crc,
        )
        footer = self._record(
            Footer(
                summary_start=summary_start if summary else 0,
                summary_offset_start=summary_offset_start,
                summary_crc=crc,
            )
        )
        self._emit(summary + footer + MAGIC)
