"""The fast chunk reader (``vkctask.log.chunks``) gives what mcap's own reader gives.

:class:`~vkctask.log.LogReader` reads a finalized file's messages from its chunks itself; mcap's
pure-Python reader (``SeekingReader.iter_messages(log_time_order=True)``) is the reference:
the same messages, the same bytes, in the same order, for vkctask's own logs and for files
written by mcap's ``Writer`` with every compression, with and without message indexes, with
chunks out of time order and overlapping, and with several channels on one topic. A file
without chunks goes through mcap's reader; a broken chunk is a :class:`LogError`.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.writer import CompressionType, IndexType, Writer

import vkctask.log.reader as reader_module
from vkctask.errors import LogError
from vkctask.expect.series import TOPIC_SERIES
from vkctask.log import LogReader, LogWriter
from vkctask.log import chunks as chunk_reader
from vkctask.log.writer import chunk_lane
from vkctask.sim import run_spec
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]


def reference(path: Path, topics: list[str]) -> dict[str, list[tuple[int, bytes]]]:
    """Each topic's ``(log time, data)`` by mcap's reader, in its log-time order."""
    out: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}
    with open(path, "rb") as f:
        for _, channel, message in SeekingReader(f).iter_messages(
            topics=topics, log_time_order=True
        ):
            out[channel.topic].append((message.log_time, message.data))
    return {t: items for t, items in out.items() if items}


def fast(path: Path, topics: list[str], size: int = 5) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    for topic, times, datas in LogReader(path).iter_raw(topics, size):
        assert 0 < len(times) <= size
        out.setdefault(topic, []).extend(zip(times, datas, strict=True))
    return out


def foreign(
    path: Path,
    *,
    compression: CompressionType = CompressionType.ZSTD,
    index_types: IndexType = IndexType.ALL,
    use_chunking: bool = True,
    chunk_size: int = 600,
) -> Path:
    """A file written by mcap's own Writer: three channels, two of them on topic ``/a``; log
    times that go back and forth, so chunks overlap in time and are not in time order, and
    equal log times across channels and chunks.
    """
    with open(path, "wb") as f:
        w = Writer(
            f,
            chunk_size=chunk_size,
            compression=compression,
            index_types=index_types,
            use_chunking=use_chunking,
        )
        w.start(profile="", library="another writer")
        schema = w.register_schema("S", "jsonschema", b"{}")
        a1 = w.register_channel("/a", "json", schema)
        b = w.register_channel("/b", "json", schema)
        a2 = w.register_channel("/a", "json", schema)
        w.register_channel("/silent", "json", schema)
        for k in range(120):
            t = (k * 7919) % 53 * 1000  # back and forth, with repeats
            for cid, name in ((a1, "a1"), (b, "b"), (a2, "a2")):
                if (k + cid) % 3:
                    data = json.dumps({"k": k, "ch": name, "pad": "x" * (k % 17)}).encode()
                    w.add_message(cid, log_time=t, data=data, publish_time=t, sequence=k)
        w.finish()
    return path


@pytest.mark.parametrize(
    "compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE]
)
@pytest.mark.parametrize(
    "index_types", [IndexType.ALL, IndexType.CHUNK], ids=["indexed", "no-message-index"]
)
def test_a_foreign_file_reads_as_mcap_reads_it(
    tmp_path: Path, compression: CompressionType, index_types: IndexType
) -> None:
    path = foreign(tmp_path / "f.mcap", compression=compression, index_types=index_types)
    topics = ["/a", "/b", "/silent"]
    want = reference(path, topics)
    assert len(want["/a"]) > 100 and len(want["/b"]) > 50
    assert fast(path, topics) == want
    assert fast(path, ["/b"]) == {"/b": want["/b"]}
    # messages() (every channel read at once, a topic's channels one after the other, then
    # sorted by time): the same messages; one channel's in the same order
    log = LogReader(path)
    for topic in ("/a", "/b"):
        got = [(round(t * 1e9), m) for t, m in log.messages(topic)]
        expected = [(t, json.loads(d)) for t, d in want[topic]]
        assert [t for t, _ in got] == [t for t, _ in expected]
        if topic == "/b":
            assert got == expected
        key = json.dumps
        assert sorted(map(key, got)) == sorted(map(key, expected))


def test_chunks_of_a_foreign_file_overlap_and_are_merged(tmp_path: Path) -> None:
    """The case the group merge exists for: the file's chunks are not in time order."""
    path = foreign(tmp_path / "f.mcap")
    with open(path, "rb") as f:
        summary = SeekingReader(f).get_summary()
    assert summary is not None
    refs = [chunk_reader.ChunkRef.of(c) for c in summary.chunk_indexes]
    groups = list(chunk_reader._groups(refs))
    assert len(refs) > 5 and len(groups) < len(refs)
    starts = [c.start for c in refs]
    assert starts != sorted(starts)


def test_a_file_without_chunks_goes_through_mcaps_reader(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = foreign(tmp_path / "f.mcap", use_chunking=False)
    calls: list[int] = []

    def counted(*args: object, **kwargs: object) -> object:
        calls.append(1)
        raise AssertionError("the chunk reader was used on a file without chunks")

    monkeypatch.setattr(chunk_reader, "iter_messages", counted)
    assert fast(path, ["/a", "/b"]) == reference(path, ["/a", "/b"])
    assert not calls


def test_an_unknown_compression_goes_through_mcaps_reader(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = foreign(tmp_path / "f.mcap")
    monkeypatch.setattr(chunk_reader, "_decompressor", lambda name: None)
    monkeypatch.setattr(chunk_reader, "_DECOMPRESSORS", {})
    assert fast(path, ["/a", "/b"]) == reference(path, ["/a", "/b"])


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """0.5 s of pr2_fig5: every topic of a real run, several chunks."""
    spec = load_spec(ROOT / "specs" / "pr2_fig5.yaml")
    path = tmp_path_factory.mktemp("chunks") / "run.mcap"
    run_spec(spec, log_path=path, duration=0.5, expect=False)
    return path


def test_a_run_log_reads_as_mcap_reads_it(run_log: Path) -> None:
    log = LogReader(run_log)
    topics = sorted(log.topics())
    want = reference(run_log, topics)
    assert len(log._contents.chunks) > 3
    assert fast(run_log, topics, size=64) == want
    assert sum(len(v) for v in want.values()) == log.message_count


def test_a_run_log_is_read_chunk_by_chunk_without_mcaps_reader(
    run_log: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    want = reference(run_log, ["/constraints", "/metrics"])

    def refused(*args: object, **kwargs: object) -> object:
        raise AssertionError("mcap's message reader used on a vkctask log")

    monkeypatch.setattr(reader_module.SeekingReader, "iter_messages", refused)
    assert fast(run_log, ["/constraints", "/metrics"]) == want


def _channel_id(path: Path, topic: str) -> int:
    return next(c.id for c in LogReader(path)._contents.channels.values() if c.topic == topic)


def test_a_broken_chunk_is_a_log_error(run_log: Path, tmp_path: Path) -> None:
    data = bytearray(run_log.read_bytes())
    cid = _channel_id(run_log, "/constraints")
    ref = [c for c in LogReader(run_log)._contents.chunks if cid in c.index_offsets][1]
    mid = ref.offset + ref.length // 2
    data[mid : mid + 64] = bytes(64)  # zeros inside the compressed records
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data))
    with pytest.raises(LogError, match=r"broken\.mcap: cannot read messages"):
        fast(broken, ["/constraints"])


def test_a_message_index_pointing_outside_its_chunk_is_a_log_error(
    run_log: Path, tmp_path: Path
) -> None:
    data = bytearray(run_log.read_bytes())
    ref = LogReader(run_log)._contents.chunks[0]
    cid = next(iter(ref.index_offsets))
    at = ref.index_offsets[cid] + 1 + 8 + 2 + 4  # the first entry: log time, offset
    data[at + 8 : at + 16] = (10**9).to_bytes(8, "little")
    broken = tmp_path / "index.mcap"
    broken.write_bytes(bytes(data))
    topic = LogReader(run_log)._contents.channels[cid].topic
    with pytest.raises(LogError, match=r"index\.mcap: cannot read messages"):
        fast(broken, [topic])


def test_the_series_topics_never_open_a_chunk_of_the_view_lane(
    run_log: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A vkctask log keeps /tf, the scene and /command in chunks of their own (lane 1 of
    ``McapFile``): reading the claims' topics decompresses none of them, and reading /tf
    decompresses none of the others, with the same messages as mcap's reader.
    """
    reader = LogReader(run_log)
    topic_of = {c.id: c.topic for c in reader._contents.channels.values()}
    lanes = [{topic_of[cid] for cid in c.index_offsets} for c in reader._contents.chunks]
    view = {t for t in topic_of.values() if chunk_lane(t) == 1}
    assert {"/tf", "/command", "/scene/wrench", "/scene/robot"} <= view
    assert not view & set(TOPIC_SERIES)
    assert all(topics <= view or not topics & view for topics in lanes)  # lane-pure
    assert sum(bool(topics & view) for topics in lanes) > 1
    opened: list[int] = []
    records = chunk_reader._records

    def counted(f: object, c: chunk_reader.ChunkRef) -> tuple[bytes, bytes]:
        opened.append(c.offset)
        return records(f, c)  # type: ignore[arg-type]

    monkeypatch.setattr(chunk_reader, "_records", counted)
    series = ["/constraints", "/metrics", "/solver", "/vkc", "/joint_states", "/wrench"]
    assert fast(run_log, series) == reference(run_log, series)
    by_offset = {c.offset: t for c, t in zip(reader._contents.chunks, lanes, strict=True)}
    assert opened and not any(by_offset[o] & view for o in opened)
    opened.clear()
    assert fast(run_log, ["/tf"]) == reference(run_log, ["/tf"])
    assert opened and all(by_offset[o] <= view for o in opened)
    every = sorted(set(topic_of.values()))
    assert fast(run_log, every) == reference(run_log, every)
    # a streaming reader (Foxglove opening a file it cannot seek) meets every channel first
    with open(run_log, "rb") as f:
        streamed = sorted(
            (c.topic, m.log_time, m.data)
            for _, c, m in NonSeekingReader(f, validate_crcs=True).iter_messages()
        )
    assert streamed == sorted(
        (t, ns, d) for t, items in fast(run_log, every).items() for ns, d in items
    )


def test_a_writer_of_vkctask_with_the_lz4_and_no_compression(tmp_path: Path) -> None:
    for compression in ("lz4", "none"):
        path = tmp_path / f"log-{compression}.mcap"
        with LogWriter(path, compression=compression, chunk_size=2000) as log:
            for k in range(300):
                state = {"name": ["j"], "position": [k * 0.1], "velocity": [None]}
                log.write("/joint_states", k / 10, state)
                log.write("/events", k / 10, {"kind": "tick", "stage": None, "message": f"{k}"})
        topics = ["/joint_states", "/events"]
        assert len(LogReader(path)._contents.chunks) > 10
        assert fast(path, topics, size=50) == reference(path, topics)


def test_the_chunk_reader_is_what_a_finalized_file_uses() -> None:
    # the contract LogReader relies on: every compression vkctask writes is handled here
    for name in ("zstd", "lz4", ""):
        assert chunk_reader._decompressor(name) is not None
    assert chunk_reader._decompressor("bz2") is None
    assert reader_module.chunk_reader is chunk_reader


def _mcap_contents(path: Path) -> dict[str, object]:
    """What mcap's SeekingReader says of a finalized file's summary, header and metadata."""
    with open(path, "rb") as f:
        reader = SeekingReader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        return {
            "schemas": dict(summary.schemas),
            "channels": dict(summary.channels),
            "counts": dict(summary.statistics.channel_message_counts),
            "times": (summary.statistics.message_start_time, summary.statistics.message_end_time),
            "chunks": [chunk_reader.ChunkRef.of(c) for c in summary.chunk_indexes],
            "metadata": {m.name: dict(m.metadata) for m in reader.iter_metadata()},
            "attachments": {a.name: a for a in reader.iter_attachments()},
            "library": reader.get_header().library,
        }


def _ours(path: Path) -> dict[str, object]:
    c = LogReader(path)._contents
    return {
        "schemas": c.schemas,
        "channels": c.channels,
        "counts": c.counts,
        "times": (c.start_ns, c.end_ns),
        "chunks": c.chunks,
        "metadata": c.metadata,
        "attachments": c.attachments,
        "library": c.library,
    }


def test_the_summary_reads_as_mcap_reads_it(run_log: Path, tmp_path: Path) -> None:
    """The summary walk (chunk indexes parsed here, the rest by mcap.records) gives what
    mcap's reader gives: on a run log (metadata, attachments), on mcap's own files."""
    want = _mcap_contents(run_log)
    assert want["metadata"] and want["attachments"] and len(want["chunks"]) > 3  # type: ignore[arg-type]
    assert _ours(run_log) == want
    for k, index_types in enumerate((IndexType.ALL, IndexType.CHUNK)):
        path = foreign(tmp_path / f"f{k}.mcap", index_types=index_types)
        assert _ours(path) == _mcap_contents(path)
        assert not LogReader(path).truncated
