"""A writer process that is behind takes the commands waiting in its pipe together
(``vkctask/log/offload.py``, :data:`~vkctask.log.offload.COALESCE`) and hands consecutive
``submit`` payloads to a handler with a ``many`` method at once; ``vkc run``'s writer
(:meth:`RunWriter.many`) writes its waiting parts as one (:func:`join_parts`), closing the
chunks where each block ends. The
file is the same, byte for byte, however the parts were grouped: the grouping depends on
timing, the log must not.
"""

from __future__ import annotations

import hashlib
import random
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import vkctask.sim.block_process as bp
from vkctask.log import LogReader, LogWriter
from vkctask.log.offload import COALESCE, LogProcess
from vkctask.sim import run_spec
from vkctask.sim.blocks import KeptBlock, join_parts
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[2] / "specs"
INFEASIBLE = "controller.stages[1].constraints[0]={type: coordination, gain: 1.0}"


class _Slow:
    """A handler whose first payload takes long (so that the next ones wait in the pipe);
    it records how the payloads came: alone (``__call__``) or together (``many``).
    """

    def __init__(self, many: bool) -> None:
        self.calls: list[list[Any]] = []
        if many:
            self.many = self._many

    def __call__(self, payload: Any) -> None:
        if not self.calls:
            time.sleep(0.5)
        self.calls.append([payload])

    def _many(self, payloads: list[Any]) -> None:
        if not self.calls:
            time.sleep(0.5)
        self.calls.append(list(payloads))

    def result(self) -> list[list[Any]]:
        return self.calls


def _with_many(log: LogWriter) -> _Slow:
    return _Slow(many=True)


def _without_many(log: LogWriter) -> _Slow:
    return _Slow(many=False)


@pytest.mark.parametrize("many", [True, False], ids=["many", "one_by_one"])
def test_waiting_submits_reach_the_handler_together_in_order(tmp_path: Path, many: bool) -> None:
    proc = LogProcess(tmp_path / "x.mcap", setup=_with_many if many else _without_many)
    for k in range(20):
        proc.submit(k)
    calls = proc.close()
    assert [p for call in calls for p in call] == list(range(20))  # all, in order
    sizes = [len(call) for call in calls]
    assert max(sizes) <= COALESCE
    if many:  # the submits waited behind the slow first call
        assert max(sizes) > 1
    else:  # a handler without ``many`` gets each payload alone, as before
        assert sizes == [1] * 20


class _Recorded:
    """Stands in for the writer process: keeps what the run hands it."""

    cmds: list[Any]
    setup: Any
    shares = False  # the rows are kept here, in this process's memory

    def __init__(self, preload: Any = None) -> None:
        self.pid = None

    def open(self, path: Path, metadata: Any, attachments: Any, setup: Any, wait: bool) -> None:
        _Recorded.setup = (path, metadata, attachments, setup)
        _Recorded.cmds = []

    def submit(self, cmd: Any) -> None:
        _Recorded.cmds.append(cmd)

    def close(self) -> Any:
        return _replay(Path(_Recorded.setup[0]), None)


def _replay(path: Path, groups: list[int] | None) -> Any:
    """The recorded commands written by a :class:`RunWriter`: one by one (``groups`` None)
    or through :meth:`RunWriter.many` in groups of those sizes.
    """
    _, metadata, attachments, setup = _Recorded.setup
    with LogWriter(path, metadata=metadata, attachments=attachments) as log:
        writer = setup(log)
        cmds = list(_Recorded.cmds)
        if groups is None:
            for cmd in cmds:
                writer(cmd)
        else:
            i = 0
            for size in groups:
                writer.many(cmds[i : i + size])
                i += size
            assert i == len(cmds)
    return writer.result()


CASES = {
    "pr2_fig5": ("pr2_fig5.yaml", [], 2.2),  # two blocks and a part, in parts of 50 ticks
    "switch": ("pr2_fig4_switch.yaml", ["phases[0].start=0.7"], 1.5),  # a phase between parts
    "fallbacks": ("twoarm_vkc.yaml", [INFEASIBLE], 0.6),  # rows without a solution
}


@pytest.mark.parametrize("case", list(CASES))
def test_parts_written_together_make_the_same_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, case: str
) -> None:
    spec_file, overrides, duration = CASES[case]
    spec = load_spec(SPECS / spec_file, overrides=overrides)
    monkeypatch.setattr(bp, "LogProcess", _Recorded)
    run_spec(spec, log_path=tmp_path / "run.mcap", duration=duration, log_process=True)
    cmds = _Recorded.cmds
    monkeypatch.setattr(time, "time_ns", lambda: 1)  # the attachments' create time, fixed
    assert sum(1 for c in cmds if c[0] == "block" and not c[1].ends_block) >= 2
    one = tmp_path / "one_by_one.mcap"
    want = _replay(one, None)
    rng = random.Random(7)
    groupings = [[len(cmds)], [2] * (len(cmds) // 2) + [len(cmds) % 2]]
    groupings.append([])
    while sum(groupings[-1]) < len(cmds):
        groupings[-1].append(min(rng.randint(1, COALESCE), len(cmds) - sum(groupings[-1])))
    digest = hashlib.sha256(one.read_bytes()).hexdigest()
    for k, groups in enumerate(groupings):
        path = tmp_path / f"grouped_{k}.mcap"
        got = _replay(path, [g for g in groups if g])
        assert hashlib.sha256(path.read_bytes()).hexdigest() == digest, groups
        assert repr(got) == repr(want)  # the metrics, summaries and held series too


def test_join_parts_keeps_every_tick_and_says_where_blocks_end() -> None:
    layout: tuple[list[tuple[str, int]], list[tuple[Any, ...]]] = ([("x", 1)], [])
    a = KeptBlock(np.ones((2, 3)), 3, [], None, ends_block=False)  # no solved tick: base only
    b = KeptBlock(np.full((3, 5), 2.0), 3, [], layout, ends_block=False)
    c = KeptBlock(np.zeros((0, 3)), 3, [], None, ends_block=True)  # the block's end alone
    d = KeptBlock(np.full((4, 5), 3.0), 3, [], layout, ends_block=True)  # the next block
    e = KeptBlock(np.full((1, 5), 4.0), 3, [], layout, ends_block=False)  # and a part
    j, ends = join_parts([a, b, c])
    assert j.rows.shape == (5, 5) and j.ends_block and j.layout is layout and ends == []
    assert (j.rows[:2, :3] == 1).all() and (j.rows[:2, 3:] == 0).all()
    assert (j.rows[2:] == 2).all()
    j, ends = join_parts([a, b, c, d, e])
    assert j.rows.shape == (10, 5) and not j.ends_block and ends == [5, 9]
    assert (j.rows[5:9] == 3).all() and (j.rows[9:] == 4).all()
    assert join_parts([a]) == (a, [])


def _recorded_writes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, duration: float
) -> tuple[list[Any], LogWriter, Any, list[int]]:
    """A pr2_fig5 run's commands, and a fresh RunWriter of them whose writes are counted
    (ticks per :meth:`BlockRecorder.write` call).
    """
    spec = load_spec(SPECS / "pr2_fig5.yaml")
    monkeypatch.setattr(bp, "LogProcess", _Recorded)
    run_spec(spec, log_path=tmp_path / "run.mcap", duration=duration, log_process=True)
    cmds = list(_Recorded.cmds)
    _, metadata, attachments, setup = _Recorded.setup
    writes: list[int] = []
    log = LogWriter(tmp_path / "held.mcap", metadata=metadata, attachments=attachments).open()
    writer = setup(log)
    real = writer.rec.write

    def counted(kept: KeptBlock, ends: Any = ()) -> None:
        writes.append(len(kept.commands))
        real(kept, ends)

    monkeypatch.setattr(writer.rec, "write", counted)
    return cmds, log, writer, writes


def test_a_block_is_written_when_its_last_part_comes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The writer holds a block's parts and writes them with its last one (one call per
    block, not per part), and what it holds when the log closes (a run killed inside a block)
    is written before the file is finalized.
    """
    cmds, log, writer, writes = _recorded_writes(tmp_path, monkeypatch, 2.6)
    assert [c[1].ends_block for c in cmds[:8]] == [False] * 3 + [True] + [False] * 3 + [True]
    seen = []
    for cmd in cmds[:5]:  # killed in the second block: 1.0-1.25 s handed over, not ended
        writer(cmd)
        seen.append(log.counts().get("/joint_states", 0))
    assert seen == [0, 0, 0, 200, 200] and writes == [200]
    log.close()
    assert writes == [200, 50]
    assert len(LogReader(tmp_path / "held.mcap").messages("/joint_states")) == 250


def test_the_runs_last_second_is_written_part_by_part(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """From the run's last simulated second on (2.6 s: from 1.6 s) each part is written as it
    comes, so the run's end waits for one part; the file is the same byte for byte.
    """
    cmds, log, writer, writes = _recorded_writes(tmp_path, monkeypatch, 2.6)
    for cmd in cmds:
        writer(cmd)
    log.close()
    # 0-1 s: one block; 1.0-1.5 s held, 1.5-1.75 s ends past 1.6 s: written with them; then
    # every part alone (1.75-2.0, 2.0-2.25, 2.25-2.5, 2.5-2.6)
    assert writes == [200, 150, 50, 50, 50, 20]
    monkeypatch.setattr(time, "time_ns", lambda: 1)
    assert (
        hashlib.sha256(_replay_bytes(tmp_path / "a.mcap", cmds)).hexdigest()
        == hashlib.sha256(_replay_bytes(tmp_path / "b.mcap", cmds, [len(cmds)])).hexdigest()
    )


def _replay_bytes(path: Path, cmds: list[Any], groups: list[int] | None = None) -> bytes:
    _Recorded.cmds = cmds
    _replay(path, groups)
    return path.read_bytes()


def test_before_close_runs_while_the_log_is_open_and_the_file_is_finalized_anyway(
    tmp_path: Path,
) -> None:
    log = LogWriter(tmp_path / "x.mcap").open()

    def late() -> None:
        log.write("/events", 0.5, {"kind": "warning", "stage": None, "message": "late"})
        raise RuntimeError("boom")

    log.before_close(late)
    with pytest.raises(RuntimeError, match="boom"):
        log.close()
    log.close()  # idempotent: the hook ran once
    reader = LogReader(tmp_path / "x.mcap")
    assert not reader.truncated
    assert [m["message"] for _, m in reader.messages("/events")] == ["late"]
