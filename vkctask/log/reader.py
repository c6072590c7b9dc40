"""MCAP log reader: the summary and index of a finalized file, or a scan of a truncated one."""

from __future__ import annotations

import io
import json
import os
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import SeekingReader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader, breakup_chunk

from vkctask.errors import LogError
from vkctask.log import chunks as chunk_reader
from vkctask.log.chunks import ChunkRef
from vkctask.log.protobuf import SCHEMA_NAME as FRAME_TRANSFORMS_SCHEMA
from vkctask.log.protobuf import FrameTransformsDecoder

MCAP_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")
_FOOTER_OPCODE = 0x02
_NS_PER_S = 1e9

# What a broken record can raise inside the mcap library or a decompressor.
_BROKEN = (McapError, EndOfFile, struct.error, ValueError, RuntimeError, UnicodeDecodeError)


@dataclass
class _Contents:
    """What was read from the file (indexes, or everything a scan found)."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, Attachment] = field(default_factory=dict)
    raw: dict[int, list[tuple[int, bytes]]] | None = None
    #: The summary's chunk indexes (a finalized file; empty for a scanned one).
    chunks: list[ChunkRef] = field(default_factory=list)
    library: str = ""
    scanned: int = 0

    def add_message(self, message: Message) -> None:
        assert self.raw is not None
        if message.channel_id not in self.channels:
            return  # a message before its channel: not a valid MCAP, skip it
        self.raw.setdefault(message.channel_id, []).append((message.log_time, message.data))
        if self.scanned == 0:
            self.start_ns = self.end_ns = message.log_time
        else:
            self.start_ns = min(self.start_ns, message.log_time)
            self.end_ns = max(self.end_ns, message.log_time)
        self.scanned += 1
        self.counts[message.channel_id] = self.counts.get(message.channel_id, 0) + 1


class LogReader:
    """Reads a vkctask MCAP log (see :class:`vkctask.log.LogWriter`).

    A finalized file is read through its summary: topics, counts, duration, metadata and
    attachments come from the summary section and its indexes without decompressing any chunk.
    A file without a valid footer and summary (the writer was killed, or the disk filled up) is
    scanned record by record from the start; the scan stops at the first incomplete or corrupt
    record, so every message up to the last complete chunk is recovered and
    :attr:`truncated` is ``True``.

    Messages are decoded lazily: the first :meth:`messages` call reads every chunk once and
    keeps the raw messages per topic (memory: the uncompressed size of the messages); each
    topic is decoded on first use, by its channel's message encoding: JSON, or for ``/tf``
    (``foxglove.FrameTransforms``) protobuf, read into the dict the JSON ``/tf`` of older logs
    gives (:mod:`vkctask.log.protobuf`). JSON ``null`` (a NaN or infinity at write time) reads
    back as ``None``; :meth:`series` turns it into NaN.

    Raises :class:`~vkctask.errors.LogError` for a file that does not exist, is not MCAP, or
    lacks the topic asked for.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self._path = Path(path)
        try:
            with open(self._path, "rb") as f:
                magic = f.read(len(MCAP_MAGIC))
        except OSError as err:
            raise LogError(f"cannot read log {self._path}: {err.strerror or err}") from err
        if magic != MCAP_MAGIC:
            what = "empty" if not magic else "its first bytes are not the MCAP magic"
            raise LogError(f"{self._path} is not an MCAP file ({what})")
        contents = self._read_summary()
        self._truncated = contents is None
        if contents is None:
            contents = self._scan()
        self._contents = contents
        self._decoded: dict[str, list[tuple[float, dict[str, Any]]]] = {}

    # -- opening ----------------------------------------------------------------------------

    def _read_summary(self) -> _Contents | None:
        """Contents from the summary section, or ``None`` if the file has no valid footer.

        The summary's records are walked here; the few schemas, channels, statistics,
        metadata and attachments are parsed by ``mcap.records``, the chunk indexes (one per
        chunk) by :meth:`ChunkRef.parse`.
        """
        try:
            with open(self._path, "rb") as f:
                return _summary(f)
        except (*_BROKEN, LogError, KeyError):
            return None

    def _scan(self) -> _Contents:
        """Read every complete record from the start; stop at the first broken one."""
        data = self._path.read_bytes()
        end = _complete_prefix(data)
        contents = _Contents(raw={})
        stream = StreamReader(
            io.BytesIO(data[len(MCAP_MAGIC) : end]), skip_magic=True, emit_chunks=True
        )
        try:  # the stream ends without a footer: EndOfFile after the last complete record
            for record in stream.records:
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except _BROKEN:
                        break
                    for item in inner:
                        _scan_record(contents, item)
                else:
                    _scan_record(contents, record)
                    if isinstance(record, Footer):
                        break
        except _BROKEN:
            pass
        return contents

    # -- properties -------------------------------------------------------------------------

    @property
    def path(self) -> Path:
        """The log file."""
        return self._path

    @property
    def truncated(self) -> bool:
        """True if the file had no valid summary/footer and was recovered by scanning it."""
        return self._truncated

    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name (the writer's ``metadata`` is under ``"vkctask"``)."""
        return {name: dict(values) for name, values in self._contents.metadata.items()}

    @property
    def attachments(self) -> dict[str, bytes]:
        """Attachment data by name."""
        return {name: att.data for name, att in self._contents.attachments.items()}

    @property
    def attachment_media_types(self) -> dict[str, str]:
        """Attachment media types by name."""
        return {name: att.media_type for name, att in self._contents.attachments.items()}

    @property
    def library(self) -> str:
        """The writer library named in the MCAP header (``""`` if a scan did not reach it)."""
        return self._contents.library

    @property
    def start_time(self) -> float:
        """Log time of the first message [s] (0 for a log without messages)."""
        return self._contents.start_ns / _NS_PER_S if self.message_count else 0.0

    @property
    def end_time(self) -> float:
        """Log time of the last message [s] (0 for a log without messages)."""
        return self._contents.end_ns / _NS_PER_S if self.message_count else 0.0

    @property
    def duration(self) -> float:
        """Time from the first to the last message [s]."""
        return self.end_time - self.start_time

    @property
    def message_count(self) -> int:
        """Number of messages on all topics."""
        return sum(self._contents.counts.values())

    def topics(self) -> dict[str, int]:
        """Message count by topic, for every channel of the log."""
        out: dict[str, int] = {}
        for cid, channel in self._contents.channels.items():
            out[channel.topic] = out.get(channel.topic, 0) + self._contents.counts.get(cid, 0)
        return out

    def schema_names(self) -> dict[str, str]:
        """Schema name by topic (``""`` for a channel without a schema)."""
        out: dict[str, str] = {}
        for channel in self._contents.channels.values():
            schema = self._contents.schemas.get(channel.schema_id)
            out[channel.topic] = schema.name if schema is not None else ""
        return out

    def schema(self, topic: str) -> dict[str, Any]:
        """The JSON Schema of ``topic``'s channel (``LogError`` for a schema of another
        encoding, such as ``/tf``'s protobuf descriptors: see :meth:`schema_data`).
        """
        for channel in self._contents.channels.values():
            if channel.topic == topic:
                schema = self._contents.schemas.get(channel.schema_id)
                if schema is None:
                    raise LogError(f"{self._path}: channel {topic} has no schema")
                if schema.encoding != "jsonschema":
                    raise LogError(
                        f"{self._path}: the schema of {topic} is {schema.encoding}, not a "
                        "JSON Schema"
                    )
                try:
                    result: dict[str, Any] = json.loads(schema.data)
                except ValueError as err:
                    raise LogError(f"{self._path}: schema of {topic} is not JSON") from err
                return result
        raise self._missing(topic)

    def schema_data(self, topic: str) -> tuple[str, bytes]:
        """``(encoding, data)`` of ``topic``'s schema record as stored (``jsonschema`` and its
        JSON, or ``protobuf`` and a serialized FileDescriptorSet).
        """
        for channel in self._contents.channels.values():
            if channel.topic == topic:
                schema = self._contents.schemas.get(channel.schema_id)
                if schema is None:
                    raise LogError(f"{self._path}: channel {topic} has no schema")
                return str(schema.encoding), bytes(schema.data)
        raise self._missing(topic)

    def has_topic(self, topic: str) -> bool:
        """True if the log has a channel ``topic``."""
        return any(c.topic == topic for c in self._contents.channels.values())

    # -- messages ---------------------------------------------------------------------------

    def _missing(self, topic: str) -> LogError:
        have = ", ".join(sorted(self.topics())) or "none"
        return LogError(f"{self._path}: log has no channel {topic} (channels: {have})")

    def _raw(self) -> dict[int, list[tuple[int, bytes]]]:
        if self._contents.raw is None:
            raw: dict[int, list[tuple[int, bytes]]] = {}
            for cid in self._contents.channels:  # one topic per channel here
                raw[cid] = []
            every = {cid: str(cid) for cid in self._contents.channels}
            for batch in self._batches(every):
                for key, (times, datas) in batch.items():
                    raw[int(key)] += zip(times, datas, strict=True)
            self._contents.raw = {cid: items for cid, items in raw.items() if items}
        return self._contents.raw

    def _batches(self, channels: dict[int, str]) -> Iterator[dict[str, chunk_reader.Messages]]:
        """The messages of ``channels`` (id → topic) by topic, each topic's in log-time order
        (as mcap's reader orders them), in batches.

        A scanned file's messages are in memory already; a finalized one is read chunk by
        chunk (:mod:`vkctask.log.chunks`), or, for what that reader does not handle (no
        chunk index, an unknown compression), through mcap's own reader.
        """
        contents = self._contents
        if contents.raw is not None:
            by_topic: dict[str, list[tuple[int, bytes]]] = {}
            for cid, topic in channels.items():
                by_topic.setdefault(topic, []).extend(contents.raw.get(cid, ()))
            batch: dict[str, chunk_reader.Messages] = {}
            for topic, items in by_topic.items():
                items.sort(key=lambda item: item[0])  # stable: file order for equal times
                batch[topic] = ([ns for ns, _ in items], [d for _, d in items])
            yield batch
            return
        with open(self._path, "rb") as f:
            if contents.chunks and chunk_reader.supported(contents.chunks):
                try:
                    yield from chunk_reader.iter_messages(f, contents.chunks, channels)
                except LogError as err:
                    raise LogError(f"{self._path}: cannot read messages: {err}") from err
                return
            yield from self._mcap_batches(f, channels)

    def _mcap_batches(
        self, f: io.BufferedReader, channels: dict[int, str], size: int = 1024
    ) -> Iterator[dict[str, chunk_reader.Messages]]:
        """:meth:`_batches` through mcap's reader (``SeekingReader.iter_messages``)."""
        wanted = sorted({self._contents.channels[cid].topic for cid in channels})
        stream = SeekingReader(f).iter_messages(topics=wanted, log_time_order=True)
        batch: dict[str, chunk_reader.Messages] = {}
        count = 0
        while True:
            try:
                item = next(stream, None)
            except _BROKEN as err:
                raise LogError(f"{self._path}: cannot read messages: {err}") from err
            if item is None:
                break
            _, channel, message = item
            key = channels.get(channel.id)
            if key is None:
                continue
            times, datas = batch.setdefault(key, ([], []))
            times.append(message.log_time)
            datas.append(message.data)
            count += 1
            if count >= size:
                yield batch
                batch, count = {}, 0
        if batch:
            yield batch

    def messages(self, topic: str) -> list[tuple[float, dict[str, Any]]]:
        """``(time [s], message)`` of every message on ``topic``, in time order."""
        cached = self._decoded.get(topic)
        if cached is not None:
            return cached
        ids = [cid for cid, c in self._contents.channels.items() if c.topic == topic]
        if not ids:
            raise self._missing(topic)
        raw = self._raw()
        items = [item for cid in ids for item in raw.get(cid, ())]
        items.sort(key=lambda item: item[0])  # stable; already sorted in a runner's log
        decode = self._decoder(topic)
        if decode is None:
            try:
                decoded = [(ns / _NS_PER_S, json.loads(data)) for ns, data in items]
            except ValueError as err:
                raise LogError(f"{self._path}: a message on {topic} is not JSON: {err}") from err
        else:
            decoded = [(ns / _NS_PER_S, decode(data)) for ns, data in items]
        self._decoded[topic] = decoded
        return decoded

    def message_encoding(self, topic: str) -> str:
        """The MCAP message encoding of ``topic``'s channel (``json``; ``protobuf`` for the
        ``/tf`` of a log written since ``/tf`` is protobuf, :mod:`vkctask.log.protobuf`).
        """
        for channel in self._contents.channels.values():
            if channel.topic == topic:
                return str(channel.message_encoding)
        raise self._missing(topic)

    def _decoder(self, topic: str) -> Callable[[bytes], Any] | None:
        """How ``topic``'s messages are decoded: ``None`` for JSON (the callers' own JSON
        paths), else a function of one message's bytes that raises ``LogError``. The encoding
        is the channel's: ``/tf`` is JSON in older logs, protobuf since.
        """
        encoding = self.message_encoding(topic)
        if encoding == "json":
            return None
        names = self.schema_names()
        if encoding == "protobuf" and names.get(topic) == FRAME_TRANSFORMS_SCHEMA:
            fast = FrameTransformsDecoder()
            path = self._path

            def decode(data: bytes) -> Any:
                try:
                    return fast(data)
                except ValueError as err:
                    raise LogError(
                        f"{path}: a message on {topic} is not a {FRAME_TRANSFORMS_SCHEMA}: {err}"
                    ) from err

            return decode
        raise LogError(
            f"{self._path}: {topic}: cannot decode {encoding} messages of schema "
            f"{names.get(topic) or '(none)'} (vkctask reads JSON, and foxglove.FrameTransforms "
            "in protobuf)"
        )

    def iter_raw(
        self, topics: Iterable[str], size: int = 256
    ) -> Iterator[tuple[str, list[int], list[bytes]]]:
        """Stream the undecoded messages of ``topics`` in one pass over the file, in blocks.

        Yields ``(topic, log times [ns], data)`` with the next at most ``size`` messages of
        ``topic``, in time order (as :meth:`messages`: stable, so messages with equal times
        keep their order in the file); a topic's blocks come in order. Memory is one chunk of
        the file and one block per topic, whatever the log's length. A topic the log lacks
        yields nothing.
        """
        names = set(topics)
        by_channel = {
            cid: c.topic for cid, c in self._contents.channels.items() if c.topic in names
        }
        if not by_channel:
            return
        pending: dict[str, tuple[list[int], list[bytes]]] = {}
        for batch in self._batches(by_channel):
            for topic, (times, datas) in batch.items():
                block = pending.get(topic)
                if block is None:
                    block = pending[topic] = ([], [])
                block[0].extend(times)
                block[1].extend(datas)
                while len(block[0]) >= size:
                    yield topic, block[0][:size], block[1][:size]
                    del block[0][:size], block[1][:size]
        for topic, (ns_list, data_list) in pending.items():
            if ns_list:
                yield topic, ns_list, data_list

    def iter_blocks(
        self, topics: Iterable[str], size: int = 256
    ) -> Iterator[tuple[str, list[tuple[float, dict[str, Any]]]]]:
        """Stream the messages of ``topics`` in one pass over the file, in blocks.

        Yields ``(topic, block)`` with ``block`` the next at most ``size`` messages of ``topic``
        as ``(time [s], message)``, in the order of :meth:`iter_raw`. Memory is one chunk of
        the file and one block per topic, whatever the log's length, so a long run's series
        can be folded without holding its messages (:class:`vkctask.expect.LogSeries`).
        A topic the log lacks yields nothing.
        """
        decoders: dict[str, Callable[[bytes], Any] | None] = {}
        for topic, times, datas in self.iter_raw(topics, size):
            if topic not in decoders:
                decoders[topic] = self._decoder(topic)
            decode = decoders[topic]
            if decode is None:
                messages = decode_messages(datas, self._path, topic)
            else:
                messages = [decode(d) for d in datas]
            yield topic, [(ns / _NS_PER_S, m) for ns, m in zip(times, messages, strict=True)]

    def series(
        self, topic: str, fn: Callable[[dict[str, Any]], Any]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Times [s] and ``fn(message)`` of every message on ``topic`` as float arrays.

        ``fn`` returns a number or a fixed-length sequence of numbers (a 2-D result then has one
        row per message); ``None`` becomes NaN. A message that lacks what ``fn`` reads raises
        :class:`~vkctask.errors.LogError` naming the topic.
        """
        msgs = self.messages(topic)
        times = np.array([t for t, _ in msgs], dtype=float)
        try:
            values = [fn(m) for _, m in msgs]
            array = np.array(values, dtype=float)
        except (KeyError, IndexError, TypeError, ValueError) as err:
            raise LogError(f"{self._path}: {topic}: messages lack the field read: {err!r}") from err
        return times, array

    def __repr__(self) -> str:
        state = ", truncated" if self._truncated else ""
        return f"LogReader({str(self._path)!r}{state})"


def decode_messages(datas: list[bytes], path: Path, topic: str) -> list[Any]:
    """The JSON messages ``datas`` of ``topic``, decoded by orjson (a vkctask log is strict
    JSON: NaN is written as ``null``); a message orjson refuses (``NaN`` or ``Infinity`` from
    another writer) is read by the stdlib, and one neither reads raises
    :class:`~vkctask.errors.LogError`.
    """
    loads = orjson.loads
    try:
        return [loads(d) for d in datas]
    except orjson.JSONDecodeError:
        return [_decode_one(d, path, topic) for d in datas]


def _decode_one(data: bytes, path: Path, topic: str) -> Any:
    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError:  # orjson is strict JSON; the stdlib also reads NaN, Infinity
        pass
    try:
        return json.loads(data)
    except ValueError as err:
        raise LogError(f"{path}: a message on {topic} is not JSON: {err}") from err


_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, CRC
_OPCODE_HEADER, _OPCODE_SCHEMA, _OPCODE_CHANNEL = 0x01, 0x03, 0x04
_OPCODE_CHUNK_INDEX, _OPCODE_ATTACHMENT_INDEX, _OPCODE_STATISTICS = 0x08, 0x0A, 0x0B
_OPCODE_METADATA_INDEX = 0x0D


def _record_at(f: io.BufferedReader, offset: int, opcode: int) -> bytes:
    """The body of the record at ``offset``, which must be of ``opcode``."""
    f.seek(offset)
    head = f.read(_RECORD_HEADER.size)
    op, length = _RECORD_HEADER.unpack(head)
    if op != opcode:
        raise LogError(f"expected a record of opcode {opcode:#x} at {offset}, found {op:#x}")
    body = f.read(length)
    if len(body) != length:
        raise LogError(f"the record at {offset} runs past the end of the file")
    return body


def _summary(f: io.BufferedReader) -> _Contents | None:
    """A finalized file's contents from its footer and summary section (``None``: none)."""
    f.seek(0, io.SEEK_END)
    size = f.tell()
    if size < 2 * len(MCAP_MAGIC) + _FOOTER.size:
        return None
    f.seek(size - len(MCAP_MAGIC) - _FOOTER.size)
    tail = f.read()
    if tail[_FOOTER.size :] != MCAP_MAGIC:
        return None
    opcode, length, start, _, _ = _FOOTER.unpack_from(tail)
    if opcode != _FOOTER_OPCODE or length != _FOOTER.size - _RECORD_HEADER.size or start == 0:
        return None
    end = size - len(MCAP_MAGIC) - _FOOTER.size
    if not len(MCAP_MAGIC) <= start <= end:
        return None
    f.seek(start)
    section = f.read(end - start)
    contents = _Contents()
    stats: Statistics | None = None
    meta_at: list[int] = []
    attach_at: list[int] = []
    pos = 0
    while pos < len(section):
        opcode, length = _RECORD_HEADER.unpack_from(section, pos)
        body = section[pos + _RECORD_HEADER.size : pos + _RECORD_HEADER.size + length]
        if len(body) != length:
            return None
        pos += _RECORD_HEADER.size + length
        if opcode == _OPCODE_CHUNK_INDEX:
            contents.chunks.append(ChunkRef.parse(body))
        elif opcode == _OPCODE_SCHEMA:
            schema = Schema.read(_stream(body))
            contents.schemas[schema.id] = schema
        elif opcode == _OPCODE_CHANNEL:
            channel = Channel.read(_stream(body))
            contents.channels[channel.id] = channel
        elif opcode == _OPCODE_STATISTICS:
            stats = Statistics.read(_stream(body))
        elif opcode == _OPCODE_METADATA_INDEX:
            meta_at.append(_U64_FIRST.unpack_from(body)[0])
        elif opcode == _OPCODE_ATTACHMENT_INDEX:
            attach_at.append(_U64_FIRST.unpack_from(body)[0])
    if stats is None:
        return None
    contents.counts = dict(stats.channel_message_counts)
    contents.start_ns, contents.end_ns = stats.message_start_time, stats.message_end_time
    for at in meta_at:
        meta = Metadata.read(_stream(_record_at(f, at, _OPCODE_METADATA)))
        contents.metadata[meta.name] = dict(meta.metadata)
    for at in attach_at:
        att = Attachment.read(_stream(_record_at(f, at, _OPCODE_ATTACHMENT)))
        contents.attachments[att.name] = att
    contents.library = Header.read(_stream(_record_at(f, len(MCAP_MAGIC), _OPCODE_HEADER))).library
    return contents


_U64_FIRST = struct.Struct("<Q")
_OPCODE_ATTACHMENT, _OPCODE_METADATA = 0x09, 0x0C


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def _complete_prefix(data: bytes) -> int:
    """Offset just past the last complete top-level record (or the footer's magic)."""
    pos = len(MCAP_MAGIC)
    n = len(data)
    while pos + _RECORD_HEADER.size <= n:
        opcode, length = _RECORD_HEADER.unpack_from(data, pos)
        end = pos + _RECORD_HEADER.size + length
        if end > n:
            break
        pos = end
        if opcode == _FOOTER_OPCODE:
            break
    return pos


def _scan_record(contents: _Contents, record: Any) -> None:
    if isinstance(record, Schema):
        contents.schemas[record.id] = record
    elif isinstance(record, Channel):
        contents.channels[record.id] = record
    elif isinstance(record, Message):
        contents.add_message(record)
    elif isinstance(record, Metadata):
        contents.metadata[record.name] = dict(record.metadata)
    elif isinstance(record, Attachment):
        contents.attachments[record.name] = record
    elif isinstance(record, Header):
        contents.library = record.library
