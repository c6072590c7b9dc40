"""Truncated logs: a file cut mid-way and a writer killed with SIGKILL are recovered."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from vkctask.log import LogReader, LogWriter


def _event(k: int) -> dict[str, object]:
    return {"kind": "tick", "stage": None, "message": f"{k:06d}" + "x" * 40}


def chunk_ends(data: bytes) -> list[tuple[int, int]]:
    """``(end offset, messages in it)`` of each complete Chunk record of an MCAP file.

    Walks the record framing (opcode, u64 length) itself and parses each complete chunk on its
    own, independently of LogReader's scan.
    """
    out = []
    pos = 8
    while pos + 9 <= len(data):
        opcode = data[pos]
        end = pos + 9 + int.from_bytes(data[pos + 1 : pos + 9], "little")
        if end > len(data):
            break
        if opcode == 0x06:
            stream = StreamReader(io.BytesIO(data[pos:end]), skip_magic=True, emit_chunks=True)
            record = next(iter(stream.records))
            assert isinstance(record, Chunk)
            out.append((end, sum(isinstance(r, Message) for r in breakup_chunk(record))))
        pos = end
    return out


def expected_recovered(data: bytes, cut: int) -> int:
    return sum(n for end, n in chunk_ends(data) if end <= cut)


@pytest.fixture(scope="module")
def finished_log(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    path = tmp_path_factory.mktemp("trunc") / "full.mcap"
    with LogWriter(
        path,
        metadata={"spec_name": "cut"},
        chunk_size=4096,
        attachments={"spec.yaml": (b"name: cut\n", "application/yaml")},
    ) as log:
        for k in range(1000):
            log.write("/events", k * 0.005, _event(k))
            if k % 3 == 0:
                log.write(
                    "/wrench", k * 0.005, {"frame": "v", "force": [k, 0, 0], "torque": [0, 0, 0]}
                )
    return path.read_bytes()


@pytest.mark.parametrize("fraction", [0.1, 0.37, 0.5, 0.81, 0.999])
def test_cut_file_recovers_every_message_of_complete_chunks(
    tmp_path: Path, finished_log: bytes, fraction: float
) -> None:
    cut = int(len(finished_log) * fraction)
    path = tmp_path / "cut.mcap"
    path.write_bytes(finished_log[:cut])
    reader = LogReader(path)
    assert reader.truncated
    events = reader.messages("/events")
    wrenches = reader.messages("/wrench") if reader.has_topic("/wrench") else []
    assert len(events) + len(wrenches) == expected_recovered(finished_log, cut) > 0
    assert [m for _, m in events] == [_event(k) for k in range(len(events))]
    assert [t for t, _ in events] == pytest.approx([k * 0.005 for k in range(len(events))])
    assert reader.topics()["/events"] == len(events)
    assert reader.metadata == {"vkctask": {"spec_name": "cut"}}
    assert reader.attachments == {"spec.yaml": b"name: cut\n"}
    assert reader.duration == pytest.approx(events[-1][0])


def test_file_without_summary_only_its_footer_cut(tmp_path: Path, finished_log: bytes) -> None:
    path = tmp_path / "nofooter.mcap"
    path.write_bytes(finished_log[:-5])
    reader = LogReader(path)
    assert reader.truncated
    assert len(reader.messages("/events")) == 1000


def test_file_with_only_the_header(tmp_path: Path) -> None:
    path = tmp_path / "header.mcap"
    path.write_bytes(b"\x89MCAP0\r\n\x01\x05")
    reader = LogReader(path)
    assert reader.truncated and reader.topics() == {} and reader.duration == 0.0


WRITER_SCRIPT = textwrap.dedent(
    """
    import sys, time
    from vkctask.log import LogWriter
    log = LogWriter(sys.argv[1], metadata={"spec_name": "killed"}, chunk_size=2048,
                    attachments={"robot.urdf": (b"<robot/>", "application/xml")})
    log.open()
    k = 0
    while True:
        log.write("/events", k * 0.005,
                  {"kind": "tick", "stage": None, "message": f"{k:06d}" + "x" * 40})
        k += 1
        if k % 50 == 0:
            time.sleep(0.001)
    """
)


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL")
def test_writer_killed_with_sigkill_leaves_a_recoverable_file(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(path)])
    try:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            if path.exists() and path.stat().st_size > 40_000:
                break
            time.sleep(0.02)
        else:
            pytest.fail("the writer did not produce data")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    data = path.read_bytes()
    reader = LogReader(path)
    assert reader.truncated
    events = reader.messages("/events")
    assert len(events) == expected_recovered(data, len(data)) > 0
    assert [m for _, m in events] == [_event(k) for k in range(len(events))]
    assert reader.metadata == {"vkctask": {"spec_name": "killed"}}
    assert reader.attachments == {"robot.urdf": b"<robot/>"}
