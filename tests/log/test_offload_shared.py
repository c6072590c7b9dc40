"""Parts handed to the writer process through the memory it shares with its caller
(:class:`vkctask.log_child.Arena`, :meth:`vkctask.log.offload.LogProcess.part_rows`): an array
written there goes by reference (the pipe carries a few bytes for it, not its numbers), the
writer gets exactly what was written, the caller never writes into memory the writer has not
released (it waits instead: back pressure), what was handed over before the caller is killed
is in the file, and nothing of the memory outlives the two processes (no name anywhere, no
mapping left once the log is closed). Both ways a writer starts: a fresh interpreter (the
memory passed as a descriptor) and a fork (inherited).
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.processes import wait_gone
from vkctask import log_child
from vkctask.log import LogReader, LogWriter
from vkctask.log.offload import LogProcess

ROOT = Path(__file__).resolve().parents[2]
LINUX = sys.platform.startswith("linux")


class _Collect:
    """A writer's handler that keeps, of each ``(k, rows)`` payload, what its rows hold (their
    smallest and largest number, their shape) and writes an ``/events`` message for it; the
    first payload takes ``delay`` s (a writer that is behind), after touching ``marker``.
    """

    def __init__(self, log: LogWriter, delay: float, marker: str | None) -> None:
        self.log = log
        self.delay = delay
        self.marker = marker
        self.got: list[tuple[int, float, float, tuple[int, ...]]] = []

    def __call__(self, payload: tuple[int, np.ndarray]) -> None:
        k, rows = payload
        if not self.got and self.delay:
            if self.marker:
                Path(self.marker).touch()
            time.sleep(self.delay)
        self.got.append((k, float(rows.min()), float(rows.max()), rows.shape))
        self.log.write("/events", 0.001 * k, {"kind": "part", "stage": None, "message": str(k)})

    def result(self) -> list[tuple[int, float, float, tuple[int, ...]]]:
        return self.got


def _collect(delay: float, log: LogWriter, marker: str | None = None) -> _Collect:
    return _Collect(log, delay, marker)


def _maps() -> str:
    return Path("/proc/self/maps").read_text() if LINUX else ""


def _sends(log: Any, sizes: list[int]) -> None:
    """Keep the size of each command ``log`` writes into its pipe in ``sizes``."""
    send = log._send_bytes
    log._send_bytes = lambda data: (sizes.append(len(data)), send(data))[1]


def _shm() -> set[str]:
    """vkctask's names in ``/dev/shm`` (others' processes share it: their names are theirs)."""
    names = os.listdir("/dev/shm") if os.path.isdir("/dev/shm") else []
    return {n for n in names if "vkc" in n.lower()}


def test_rows_in_shared_memory_go_by_reference_and_arrive_as_written(tmp_path: Path) -> None:
    shm = _shm()
    log = LogProcess(tmp_path / "a.mcap", setup=functools.partial(_collect, 0.0))
    assert log.shares
    sizes: list[int] = []
    _sends(log, sizes)
    rows: np.ndarray | None = None
    for k in range(6):
        rows = log.part_rows((50, 1000))  # 400 kB
        assert rows is not None and rows.shape == (50, 1000)
        rows[:] = k
        rows[-1, -1] = k + 0.5  # the last number too
        log.submit((k, rows))
    private = np.full((3, 4), 7.0)  # an array of this process's memory: pickled as numpy does
    log.submit((6, private))
    del rows  # (the mapping goes with the last array of it)
    got = log.close()
    assert got == [(k, float(k), k + 0.5, (50, 1000)) for k in range(6)] + [(6, 7.0, 7.0, (3, 4))]
    assert max(sizes[:6]) < 1000  # the rows' 400 kB were not in the pipe
    assert LogReader(tmp_path / "a.mcap").topics() == {"/events": 7}
    assert not log.shares and log.part_rows((1, 1)) is None
    assert "vkctask-log" not in _maps()  # the mapping is given back with the log
    assert _shm() == shm  # and nothing was ever named


def test_the_caller_waits_for_memory_the_writer_has_not_released(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Memory for 3 parts, a writer busy with the first part for 1 s: parts 1-3 wait unread in
    the pipe (their memory not released), so the 5th allocation waits until the writer reads
    them; every part arrives as it was written (none was overwritten before the writer read
    it).
    """
    monkeypatch.setattr(log_child, "ARENA_BYTES", 3 * 50 * 1000 * 8)
    marker = tmp_path / "busy"
    log = LogProcess(
        tmp_path / "b.mcap", setup=functools.partial(_collect, 1.0, marker=str(marker))
    )
    waits = []
    for k in range(10):
        t = time.perf_counter()
        rows = log.part_rows((50, 1000))
        waits.append(time.perf_counter() - t)
        assert rows is not None
        assert len(log._live) <= 3
        rows[:] = k
        log.submit((k, rows))
        while k == 0 and not marker.exists():  # the writer is busy with part 0 from now on
            time.sleep(0.005)
    got = log.close()
    assert got == [(k, float(k), float(k), (50, 1000)) for k in range(10)]
    assert waits[4] > 0.3  # parts 1-3 unread: it waited for the busy writer (back pressure)
    assert max(waits[1:4]) < 0.3


def test_memory_held_only_by_arrays_never_handed_over_is_not_waited_for(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(log_child, "ARENA_BYTES", 2 * 8 * 1024)
    log = LogProcess(tmp_path / "c.mcap", setup=functools.partial(_collect, 0.0))
    kept = [log.part_rows((1, 1024)), log.part_rows((1, 1024))]
    assert all(r is not None for r in kept)
    assert log.part_rows((1, 1024)) is None  # full, and nothing handed over will come back
    assert log.part_rows((1, 3000)) is None  # more than it holds
    assert log.close() == []


_KILLED = r"""
import os, signal, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from functools import partial
from vkctask import log_child
from vkctask.log import offload
from tests.log.test_offload_shared import _collect
if sys.argv[3] == "fork":
    assert log_child.prefork((), offload._child_main)
log = offload.LogProcess(sys.argv[2], setup=partial(_collect, 0.3), preload=())
assert log.shares
print(log.pid, flush=True)
for k in range(5):
    rows = log.part_rows((50, 1000))
    rows[:] = k
    log.submit((k, rows))
os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.mark.parametrize(
    "start",
    ["spawn", pytest.param("fork", marks=pytest.mark.skipif(not LINUX, reason="Linux forks"))],
)
def test_a_killed_caller_loses_no_part_it_handed_over(tmp_path: Path, start: str) -> None:
    """SIGKILL of the caller right after it handed over 5 parts (the writer still busy with
    the first): the writer reads the rest from the shared memory, writes them, finalizes the
    file, and ends; nothing is left behind."""
    shm = _shm()
    path = tmp_path / "killed.mcap"
    proc = subprocess.run(
        [sys.executable, "-c", _KILLED, str(ROOT), str(path), start],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == -9, proc.stderr
    wait_gone(int(proc.stdout.split()[0]), "the writer did not end after its caller was killed")
    reader = LogReader(path)
    assert not reader.truncated
    assert [m["message"] for _, m in reader.messages("/events")] == [str(k) for k in range(5)]
    assert _shm() == shm


def test_a_runs_parts_go_through_shared_memory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``vkc run``'s writer process (``RunLog``): each part's rows are written into the shared
    memory by the recorder's ``take`` and handed over by reference, so no command in the pipe
    carries them (a part of pr2_fig5 is 50 rows of ~8 kB)."""
    import vkctask.sim.block_process as bp
    from vkctask.sim import run_spec
    from vkctask.spec import load_spec

    sizes: list[int] = []
    real = bp.LogProcess

    class Spied(real):  # type: ignore[misc, valid-type]
        def __init__(self, *a: Any, **k: Any) -> None:
            super().__init__(*a, **k)
            _sends(self, sizes)

    monkeypatch.setattr(bp, "LogProcess", Spied)
    spec = load_spec(ROOT / "specs" / "pr2_fig5.yaml")
    run_spec(spec, log_path=tmp_path / "run.mcap", duration=2.0, log_process=True)
    assert len(sizes) > 8
    assert max(sizes[2:]) < 64 * 1024  # after the open (its attachments): no rows in the pipe
    assert LogReader(tmp_path / "run.mcap").topics()["/joint_states"] == 400
