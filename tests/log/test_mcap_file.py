"""vkctask's MCAP writer (``vkctask/log/mcap_file.py``) against foxglove/mcap's own writer: the
same inputs give files that mcap's readers (seeking and streaming, CRCs validated) read as the
same schemas, channels, messages, metadata, attachments and statistics.
"""

from __future__ import annotations

import io

import pytest
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from vkctask.log.mcap_file import McapFile

_MCAP_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "": CompressionType.NONE,
}


def _write(writer: McapFile | Writer, n: int, lanes: tuple[int, int, int] = (0, 0, 0)) -> None:
    """The same calls on either writer: two schemas, three channels, interleaved messages
    (one channel's times out of order within a chunk), metadata and attachments between them.
    ``lanes``: the McapFile lane of each channel (schema ``a`` is used in two of them).
    """
    writer.start(profile="", library="test")
    s1 = writer.register_schema(name="a", encoding="jsonschema", data=b'{"type":"object"}')
    s2 = writer.register_schema(name="b", encoding="jsonschema", data=b"{}")
    c1 = _channel(writer, "/one", s1, lanes[0])
    c2 = _channel(writer, "/two", s2, lanes[1])
    writer.add_metadata("meta", {"k": "v", "n": str(n)})
    writer.add_attachment(
        create_time=1, log_time=0, name="x.txt", media_type="text/plain", data=b"x"
    )
    c3 = 0
    for k in range(n):
        t = 1_000_000 * k + 100
        _add(writer, c1, t, b'{"k":%d}' % k, k + 1)
        _add(writer, c2, t + 7 if k % 5 else t - 7, b'{"v":"%s"}' % (b"z" * (k % 13)), k + 1)
        if k == n // 2:
            c3 = _channel(writer, "/three", s1, lanes[2])
            writer.add_metadata("half", {"at": str(k)})
        if c3 and k % 3 == 0:
            _add(writer, c3, t + 1, b"{}", k)
        if k % 40 == 39:
            writer.flush()  # a block boundary
    writer.finish()


def _channel(writer: McapFile | Writer, topic: str, schema: int, lane: int) -> int:
    if isinstance(writer, McapFile):
        return writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schema, lane=lane
        )
    return writer.register_channel(topic=topic, message_encoding="json", schema_id=schema)


def _add(writer: McapFile | Writer, ch: int, t: int, data: bytes, seq: int) -> None:
    if isinstance(writer, McapFile):
        writer.add_message(ch, t, data, seq)
    else:
        writer.add_message(channel_id=ch, log_time=t, data=data, publish_time=t, sequence=seq)


def _files(
    compression: str, n: int, chunk_size: int, lanes: tuple[int, int, int] = (0, 0, 0)
) -> tuple[bytes, bytes]:
    ours, theirs = io.BytesIO(), io.BytesIO()
    _write(McapFile(ours, chunk_size=chunk_size, compression=compression), n, lanes)
    _write(Writer(theirs, chunk_size=chunk_size, compression=_MCAP_COMPRESSION[compression]), n)
    return ours.getvalue(), theirs.getvalue()


def _content(data: bytes) -> dict[str, object]:
    reader = SeekingReader(io.BytesIO(data), validate_crcs=True)
    summary = reader.get_summary()
    assert summary is not None
    stats = summary.statistics
    assert stats is not None
    messages = [
        (ch.topic, sc.name if sc else None, m.log_time, m.publish_time, m.sequence, m.data)
        for sc, ch, m in reader.iter_messages(log_time_order=True)
    ]
    in_file_order = [
        (ch.topic, m.log_time, m.data) for _, ch, m in reader.iter_messages(log_time_order=False)
    ]
    streamed = [
        (ch.topic, m.log_time, m.data)
        for _, ch, m in NonSeekingReader(io.BytesIO(data), validate_crcs=True).iter_messages()
    ]
    return {
        "messages": messages,
        "file_order": sorted(in_file_order),
        "streamed": sorted(streamed),
        "schemas": sorted((s.id, s.name, s.encoding, s.data) for s in summary.schemas.values()),
        "channels": sorted(
            (c.id, c.topic, c.message_encoding, c.schema_id) for c in summary.channels.values()
        ),
        "metadata": [(m.name, m.metadata) for m in reader.iter_metadata()],
        "attachments": [(a.name, a.media_type, a.data) for a in reader.iter_attachments()],
        "stats": (
            stats.message_count,
            stats.schema_count,
            stats.channel_count,
            stats.attachment_count,
            stats.metadata_count,
            stats.message_start_time,
            stats.message_end_time,
            dict(stats.channel_message_counts),
        ),
    }


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
@pytest.mark.parametrize("chunk_size", [512, 1 << 20])
def test_reads_back_as_mcaps_own_writer(compression: str, chunk_size: int) -> None:
    ours, theirs = _files(compression, 200, chunk_size)
    a, b = _content(ours), _content(theirs)
    assert a == b
    assert len(a["messages"]) > 400  # type: ignore[arg-type]


def test_message_indexes_point_at_their_messages() -> None:
    """Every MessageIndex entry is (log time, offset) of a message of its channel in the chunk
    before it, and each chunk's records decompress to the declared size and CRC (checked by
    the StreamReader).
    """
    ours, _ = _files("zstd", 120, 700)
    records = list(StreamReader(io.BytesIO(ours), emit_chunks=True, validate_crcs=True).records)
    chunk: Chunk | None = None
    checked = 0
    for r in records:
        if isinstance(r, Chunk):
            chunk = r
        elif isinstance(r, MessageIndex):
            assert chunk is not None
            import zstandard

            body = zstandard.decompress(chunk.data, chunk.uncompressed_size)
            for t, offset in r.records:
                assert body[offset] == 0x05  # a Message record starts there
                channel = int.from_bytes(body[offset + 9 : offset + 11], "little")
                log_time = int.from_bytes(body[offset + 15 : offset + 23], "little")
                assert (channel, log_time) == (r.channel_id, t)
                checked += 1
    assert checked > 240


@pytest.mark.parametrize("chunk_size", [300, 1 << 20])
def test_add_messages_writes_what_add_message_does(chunk_size: int) -> None:
    """A tick's messages in one add_messages call: the same messages, indexes and statistics
    as one add_message each (chunks may close a few messages later).
    """
    files = []
    for batched in (False, True):
        out = io.BytesIO()
        w = McapFile(out, chunk_size=chunk_size, compression="zstd")
        w.start(profile="", library="test")
        s = w.register_schema(name="a", encoding="jsonschema", data=b"{}")
        ch = [
            w.register_channel(topic=f"/t{k}", message_encoding="json", schema_id=s)
            for k in range(3)
        ]
        for k in range(150):
            msgs = [(ch[j], b'{"k":%d,"j":%d}' % (k, j), k + 1) for j in range(3) if (k + j) % 4]
            if batched:
                w.add_messages(1000 + 10 * k, msgs)
            else:
                for c, data, seq in msgs:
                    w.add_message(c, 1000 + 10 * k, data, seq)
            if k % 50 == 49:
                w.flush()
        w.add_messages(5, [])  # nothing
        w.finish()
        files.append(out.getvalue())
    assert _content(files[0]) == _content(files[1])


@pytest.mark.parametrize("lanes", [(0, 1, 1), (1, 0, 2), (2, 2, 0)])
@pytest.mark.parametrize("chunk_size", [512, 1 << 20])
def test_lanes_read_back_as_mcaps_own_writer_and_keep_their_chunks_apart(
    lanes: tuple[int, int, int], chunk_size: int
) -> None:
    """Channels in lanes: the same content for every reader of mcap (seeking in log-time and
    file order, streaming with CRCs, which needs every schema and channel record before its
    first message); each chunk holds the messages of one lane only.
    """
    ours, theirs = _files("zstd", 200, chunk_size, lanes)
    assert _content(ours) == _content(theirs)
    records = list(StreamReader(io.BytesIO(ours), emit_chunks=True, validate_crcs=True).records)
    lane_of = {1: lanes[0], 2: lanes[1], 3: lanes[2]}
    chunks = []
    channels: set[int] = set()
    for r in records:
        if isinstance(r, Chunk):
            chunks.append((r, set()))
        elif isinstance(r, MessageIndex) and r.records:
            chunks[-1][1].add(r.channel_id)
            channels.add(r.channel_id)
    assert channels == {1, 2, 3}
    assert all(len({lane_of[c] for c in ids}) == 1 for _, ids in chunks)
    if chunk_size == 512:
        assert len(chunks) > 2 * len(set(lanes))


def _column_calls(
    w: McapFile, chunk_size: int, columns: bool, lanes: tuple[int, ...] = (0, 1, 0, 2)
) -> None:
    """Blocks of ticks on four channels in three lanes (messages of many sizes, one channel
    absent from some blocks), written tick by tick (``add_messages``) or block by block
    (``add_columns``), with single messages and block boundaries between the blocks.
    """
    w.start(profile="", library="test")
    s = w.register_schema(name="a", encoding="jsonschema", data=b"{}")
    ch = [
        w.register_channel(topic=f"/c{k}", message_encoding="json", schema_id=s, lane=lane)
        for k, lane in enumerate(lanes)
    ]
    seq = dict.fromkeys(ch, 0)
    tick = 0
    for block in range(7):
        n = 1 + (block * 13) % 40
        used = ch if block % 3 else ch[:3]
        times = [1000 * (tick + i) for i in range(n)]
        data = {
            c: [b"x" * ((tick + i) * (j + 3) % 97) + b"%d" % i for i in range(n)]
            for j, c in enumerate(used)
        }
        if columns:
            w.add_columns(times, [(c, data[c], seq[c] + 1) for c in used])
        else:
            for i in range(n):
                w.add_messages(times[i], [(c, data[c][i], seq[c] + 1 + i) for c in used])
        for c in used:
            seq[c] += n
        tick += n
        w.add_message(ch[0], 1000 * tick, b"{}", seq[ch[0]] + 1)  # one message between blocks
        seq[ch[0]] += 1
        if block % 2:
            w.flush()
    w.add_columns([], [])  # nothing
    w.finish()


@pytest.mark.parametrize("chunk_size", [200, 700, 1 << 20])
@pytest.mark.parametrize("lanes", [(0, 0, 0, 0), (0, 1, 0, 2)])
def test_add_columns_writes_what_add_messages_writes_tick_by_tick(
    chunk_size: int, lanes: tuple[int, ...]
) -> None:
    """A block of ticks in one add_columns call: the same file, byte for byte, as one
    add_messages per tick (the same records, message indexes and statistics, and the chunks
    closed after the same ticks), whatever the chunk size and the lanes.
    """
    files = []
    for columns in (False, True):
        out = io.BytesIO()
        _column_calls(
            McapFile(out, chunk_size=chunk_size, compression="zstd"), chunk_size, columns, lanes
        )
        files.append(out.getvalue())
    assert files[0] == files[1]
    content = _content(files[1])
    assert len(content["messages"]) > 300  # type: ignore[arg-type]
    records = StreamReader(io.BytesIO(files[1]), emit_chunks=True).records
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert len(chunks) > (10 if chunk_size < 1000 else 3)


def test_add_columns_needs_a_message_per_time() -> None:
    w = McapFile(io.BytesIO(), chunk_size=1000, compression="")
    w.start()
    s = w.register_schema(name="a", encoding="jsonschema", data=b"{}")
    c = w.register_channel(topic="/a", message_encoding="json", schema_id=s)
    with pytest.raises(ValueError, match="2 messages for 3 log times"):
        w.add_columns([1, 2, 3], [(c, [b"{}", b"{}"], 1)])
