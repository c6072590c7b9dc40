"""The messages of an indexed, chunked MCAP file, read straight from its chunks.

:class:`~vkctask.log.LogReader` reads a finalized log's messages here instead of through
mcap's pure-Python reader (``mcap.reader.SeekingReader.iter_messages``), which builds a
record object per record of every chunk and orders the messages in a heap of Python objects
(about 1 s for the four topics a 20 s pr2_fig5 run's claims read, most of a second spent on
messages nobody asked for). Here a chunk costs one read and one decompression; the messages
of the channels asked for are located through the chunk's message indexes, never parsing the
others, and a message costs one slice of the decompressed records.

The order is the one mcap's reader gives with ``log_time_order=True``: by log time, then the
chunk's offset in the file, then the message's place in its chunk. Chunks are taken in the
order of their start times; a run of chunks whose time ranges overlap (never in a vkctask
log, whose chunks follow each other in time) is merged as one group, so memory is one chunk
(or one group of overlapping chunks), whatever the file's length.

The same records are read as :mod:`mcap.records` defines them (``Chunk``, ``MessageIndex``,
``Message``). A chunk without message indexes is walked record by record. Anything this
reader does not handle (a compression other than zstd, lz4 or none) is reported by
:func:`supported` up front, so the caller can use mcap's reader for the whole file.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import IO, Any

from vkctask.errors import LogError

_CHUNK = 0x06
_MESSAGE_INDEX = 0x07
_MESSAGE = 0x05
#: A record's opcode and length.
_RECORD = struct.Struct("<BQ")
#: A Chunk record's fields up to its compression string: start, end, uncompressed size, CRC.
_CHUNK_FIXED = struct.Struct("<QQQI")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
#: A Message record's fields before its data: channel id, sequence, log time, publish time.
_MESSAGE_FIXED = struct.Struct("<HIQQ")
_MESSAGE_DATA = _RECORD.size + _MESSAGE_FIXED.size  # the data's offset in its record
#: A MessageIndex record's fields before its entries: channel id, the entries' byte length.
_INDEX_FIXED = struct.Struct("<HI")
#: A ChunkIndex record's fields up to its message index offsets: start, end, offset, length.
_CHUNK_INDEX_FIXED = struct.Struct("<QQQQ")
#: One entry of a ChunkIndex's message index offsets: channel id, offset.
_INDEX_ENTRY = struct.Struct("<HQ")


@dataclass(frozen=True)
class ChunkRef:
    """Where one chunk is and what it holds (a ChunkIndex record of the summary)."""

    start: int
    end: int
    offset: int
    length: int
    #: Offset of each channel's MessageIndex record (empty: the file has no message indexes).
    index_offsets: Mapping[int, int]
    index_length: int
    compression: str

    @classmethod
    def parse(cls, body: bytes) -> ChunkRef:
        """From the body of a ChunkIndex record (what ``mcap.records.ChunkIndex.read`` reads,
        without its per-field stream calls: a summary holds one per chunk).
        """
        start, end, offset, length = _CHUNK_INDEX_FIXED.unpack_from(body, 0)
        pos = _CHUNK_INDEX_FIXED.size
        (n,) = _U32.unpack_from(body, pos)
        pos += _U32.size
        if n % _INDEX_ENTRY.size or pos + n > len(body):
            raise LogError("a chunk index's message index offsets are malformed")
        entries = struct.unpack_from("<" + "HQ" * (n // _INDEX_ENTRY.size), body, pos)
        pos += n
        (index_length,) = _U64.unpack_from(body, pos)
        pos += _U64.size
        (k,) = _U32.unpack_from(body, pos)
        pos += _U32.size
        compression = body[pos : pos + k].decode()
        _U64.unpack_from(body, pos + k + _U64.size)  # the two sizes follow: the record is whole
        return cls(
            start=start,
            end=end,
            offset=offset,
            length=length,
            index_offsets=dict(zip(entries[0::2], entries[1::2], strict=True)),
            index_length=index_length,
            compression=compression,
        )

    @classmethod
    def of(cls, index: Any) -> ChunkRef:
        """From an ``mcap.records.ChunkIndex``."""
        return cls(
            start=index.message_start_time,
            end=index.message_end_time,
            offset=index.chunk_start_offset,
            length=index.chunk_length,
            index_offsets=dict(index.message_index_offsets),
            index_length=index.message_index_length,
            compression=index.compression,
        )


#: One topic's messages as the caller gets them: log times [ns] and data, in order.
Messages = tuple[list[int], list[bytes]]

_DECOMPRESSORS: dict[str, Callable[[bytes, int], bytes]] = {}


def _decompressor(name: str) -> Callable[[bytes, int], bytes] | None:
    """``(data, uncompressed size) -> records`` for a chunk compression, or ``None``."""
    if name in _DECOMPRESSORS:
        return _DECOMPRESSORS[name]
    fn: Callable[[bytes, int], bytes]
    if name == "":

        def fn(data: bytes, size: int) -> bytes:
            return data

    elif name == "zstd":
        import zstandard

        zstd = zstandard.ZstdDecompressor()

        def fn(data: bytes, size: int) -> bytes:
            out: bytes = zstd.decompress(data, max_output_size=size)
            return out

    elif name == "lz4":
        try:
            import lz4.frame
        except ImportError:
            return None

        def fn(data: bytes, size: int) -> bytes:
            out: bytes = lz4.frame.decompress(data)
            return out

    else:
        return None
    _DECOMPRESSORS[name] = fn
    return fn


def supported(chunks: Sequence[ChunkRef]) -> bool:
    """Whether every chunk's compression can be read here."""
    return all(_decompressor(c.compression) is not None for c in chunks)


def _groups(chunks: Sequence[ChunkRef]) -> Iterator[list[ChunkRef]]:
    """The chunks in mcap's reading order (start time, then offset), in groups whose
    messages may interleave in log-time order; consecutive groups never do.
    """
    ordered = sorted(chunks, key=lambda c: (c.start, c.offset))
    group: list[ChunkRef] = []
    end = offset = -1
    for c in ordered:
        # A later chunk whose messages all sort after the group's: later in time, or at the
        # group's last time but further in the file (ties go by chunk offset).
        if group and (c.start > end or (c.start == end and c.offset > offset)):
            yield group
            group = []
        if not group:
            end, offset = c.end, c.offset
        else:
            end, offset = max(end, c.end), max(offset, c.offset)
        group.append(c)
    if group:
        yield group


def _records(f: IO[bytes], c: ChunkRef) -> tuple[bytes, bytes]:
    """The chunk's decompressed records and the bytes of its message indexes."""
    f.seek(c.offset)
    raw = f.read(c.length + c.index_length)
    if len(raw) < c.length + c.index_length:
        raise LogError(f"a chunk at offset {c.offset} runs past the end of the file")
    opcode, _ = _RECORD.unpack_from(raw, 0)
    if opcode != _CHUNK:
        raise LogError(f"the chunk index points at a record of opcode {opcode:#x}, not a chunk")
    pos = _RECORD.size
    _, _, size, crc = _CHUNK_FIXED.unpack_from(raw, pos)
    pos += _CHUNK_FIXED.size
    (n,) = _U32.unpack_from(raw, pos)
    pos += _U32.size + n
    (n,) = _U64.unpack_from(raw, pos)
    pos += _U64.size
    if pos + n > c.length:
        raise LogError(f"the chunk at offset {c.offset} is longer than its record")
    decompress = _decompressor(c.compression)
    assert decompress is not None  # checked by supported()
    try:
        records = decompress(raw[pos : pos + n], size)
    except Exception as err:  # zstandard.ZstdError, lz4's RuntimeError: a broken chunk
        raise LogError(f"cannot decompress the chunk at offset {c.offset}: {err}") from err
    # a broken chunk need not fail to decompress (zeros in a literal section decompress to
    # other bytes): its CRC (0: not computed, as MCAP allows) says so
    if crc and zlib.crc32(records) != crc:
        raise LogError(f"the chunk at offset {c.offset} fails its CRC (a broken chunk)")
    return records, raw[c.length :]


def _indexed(
    c: ChunkRef, index: bytes, channels: Mapping[int, str]
) -> dict[int, tuple[list[int], list[int]]]:
    """(log times, offsets in the records) of each wanted channel's messages, from the
    chunk's message indexes, in the order the index lists them.
    """
    out: dict[int, tuple[list[int], list[int]]] = {}
    for cid, at in c.index_offsets.items():
        if cid not in channels:
            continue
        pos = at - c.offset - c.length
        opcode, _ = _RECORD.unpack_from(index, pos)
        if opcode != _MESSAGE_INDEX:
            raise LogError(f"a message index of the chunk at offset {c.offset} is not one")
        _, n = _INDEX_FIXED.unpack_from(index, pos + _RECORD.size)
        entries = struct.unpack_from(f"<{n // 8}Q", index, pos + _RECORD.size + _INDEX_FIXED.size)
        out[cid] = (list(entries[0::2]), list(entries[1::2]))
    return out


def _walked(records: bytes, channels: Mapping[int, str]) -> dict[int, tuple[list[int], list[int]]]:
    """As :func:`_indexed`, by walking every record (a chunk without message indexes)."""
    out: dict[int, tuple[list[int], list[int]]] = {}
    pos, n = 0, len(records)
    while pos + _RECORD.size <= n:
        opcode, length = _RECORD.unpack_from(records, pos)
        if opcode == _MESSAGE:
            cid, _, log_time, _ = _MESSAGE_FIXED.unpack_from(records, pos + _RECORD.size)
            if cid in channels:
                times, offsets = out.setdefault(cid, ([], []))
                times.append(log_time)
                offsets.append(pos)
        pos += _RECORD.size + length
    return out


#: One chunk's part of a topic: log times, the chunk's rank in the file, offsets, data.
_Part = tuple[list[int], int, list[int], list[bytes]]


def iter_messages(
    f: IO[bytes], chunks: Sequence[ChunkRef], channels: Mapping[int, str]
) -> Iterator[dict[str, Messages]]:
    """The messages of ``channels`` (id → topic) in ``f``'s chunks, by topic, each topic's
    in mcap's log-time order: one ``{topic: (log times [ns], data)}`` per group of chunks
    (:func:`_groups`), so per chunk in a vkctask log.

    Chunks whose message indexes name none of ``channels`` are not read. Raises
    :class:`~vkctask.errors.LogError` for a chunk that cannot be read.
    """
    wanted = [
        c for c in chunks if not c.index_offsets or any(cid in channels for cid in c.index_offsets)
    ]
    for group in _groups(wanted):
        found: dict[str, list[_Part]] = {}
        for rank, c in enumerate(sorted(group, key=lambda c: c.offset)):
            try:
                records, index = _records(f, c)
                if c.index_offsets:
                    located = _indexed(c, index, channels)
                else:
                    located = _walked(records, channels)
                for cid, (t, o) in located.items():
                    found.setdefault(channels[cid], []).append((t, rank, o, _data(records, o)))
            except (struct.error, ValueError, IndexError) as err:
                raise LogError(f"cannot read the chunk at offset {c.offset}: {err}") from err
        yield {topic: _ordered(parts) for topic, parts in found.items()}


def _data(records: bytes, offsets: list[int]) -> list[bytes]:
    """The data of the Message records at ``offsets`` of a chunk's ``records``."""
    out: list[bytes] = []
    append = out.append
    unpack = _RECORD.unpack_from
    n = len(records)
    for off in offsets:
        opcode, length = unpack(records, off)
        end = off + _RECORD.size + length
        if opcode != _MESSAGE or length < _MESSAGE_FIXED.size or end > n:
            raise LogError(f"the message index entry at {off} is not a message of the chunk")
        append(records[off + _MESSAGE_DATA : end])
    return out


def _ordered(parts: list[_Part]) -> Messages:
    """One topic's messages of a group by (log time, chunk rank, offset in the chunk)."""
    keys: list[tuple[int, ...]]
    if len(parts) == 1:
        t, _, o, datas = parts[0]
        if t == sorted(t) and o == sorted(o):  # written in time order: nothing to do
            return t, datas
        keys = list(zip(t, o, strict=True))
    else:
        t = [x for p in parts for x in p[0]]
        datas = [d for p in parts for d in p[3]]
        keys = [(ti, p[1], oi) for p in parts for ti, oi in zip(p[0], p[2], strict=True)]
    order = sorted(range(len(t)), key=keys.__getitem__)
    return [t[k] for k in order], [datas[k] for k in order]
