"""The block log written by another process (``vkctask/sim/block_process.py`` over
``vkctask/log/offload.py``): the same file content as the in-process recorder, nothing lost
when the caller is killed, the writer's errors raised in the caller.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.processes import wait_gone
from vkctask.controller import Controller
from vkctask.errors import LogError
from vkctask.log import LogReader, LogWriter
from vkctask.log.offload import LogProcess, LogThread
from vkctask.sim.block_process import OffloadedRecorder, spec_scene
from vkctask.sim.blocks import BlockRecorder
from vkctask.sim.scenario import wrench_scenario
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "specs" / "pr2_fig5.yaml"
META = {"spec_name": "pr2_fig5", "mode": "test"}


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        return [(ch.topic, m.log_time, m.data) for _, ch, m in reader.iter_messages()]


@pytest.mark.parametrize("thread", [False, True], ids=["process", "thread"])
def test_offloaded_log_equals_the_in_process_log(tmp_path: Path, thread: bool) -> None:
    spec = load_spec(SPEC)
    c = Controller.from_spec(spec)
    ticks = 50
    scen = wrench_scenario(spec, c.dt, ticks * c.dt)
    a, b = tmp_path / "in_process.mcap", tmp_path / "offloaded.mcap"
    off = OffloadedRecorder(spec, c, b, META, scene=spec_scene, block_seconds=0.1, thread=thread)
    with LogWriter(a, metadata=META) as log:
        scene = spec_scene(spec, c)
        scene.register(log)
        scene.write_static(log)
        rec = BlockRecorder(c, log, scene=scene, block_seconds=0.1)
        state = c.initial_state()
        for k in range(ticks):
            t = k * c.dt
            cmd = c.step(state, scen.at_tick(k), t, report=False)
            rec.tick(t, state, scen.at_tick(k), cmd)
            off.tick(t, state, scen.at_tick(k), cmd)
            if k == 30:
                for w in (log, off):
                    w.write("/events", t, {"kind": "note", "stage": None, "message": "x"})
            state = c.integrate(state, cmd)
        rec.flush()
        log.add_metadata("end", {"ticks": ticks})
    off.add_metadata("end", {"ticks": ticks})
    off.close()
    got, want = _messages(b), _messages(a)
    assert len(want) > 10 * ticks
    assert sorted(got) == sorted(want)
    ra, rb = LogReader(a), LogReader(b)
    assert rb.topics() == ra.topics() and not rb.truncated
    assert rb.metadata == ra.metadata


def test_killed_caller_loses_nothing_handed_over(tmp_path: Path) -> None:
    """SIGKILL of the caller: the writer reads the pipe's end, writes what it got and
    finalizes the file (a footer, every handed-over tick).
    """
    path = tmp_path / "killed.mcap"
    code = f"""
import os, signal, sys
from vkctask.controller import Controller
from vkctask.sim.block_process import OffloadedRecorder
from vkctask.sim.scenario import wrench_scenario
from vkctask.spec import load_spec
spec = load_spec({str(SPEC)!r})
c = Controller.from_spec(spec)
scen = wrench_scenario(spec, c.dt, 0.5)
off = OffloadedRecorder(spec, c, {str(path)!r}, block_seconds=0.1)
print(off.log.pid, flush=True)
state = c.initial_state()
for k in range(45):
    cmd = c.step(state, scen.at_tick(k), k * c.dt, report=False)
    off.tick(k * c.dt, state, scen.at_tick(k), cmd)
    state = c.integrate(state, cmd)
off.flush()
os.kill(os.getpid(), signal.SIGKILL)
"""
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == -9, proc.stderr
    wait_gone(int(proc.stdout.split()[0]), "the writer did not end after its caller was killed")
    reader = LogReader(path)
    assert not reader.truncated
    assert reader.topics()["/joint_states"] == 45
    assert reader.topics()["/tf"] == 45


@pytest.mark.parametrize("kind", [LogProcess, LogThread])
def test_writer_errors_reach_the_caller(tmp_path: Path, kind: type) -> None:
    with pytest.raises(LogError, match="unknown log topic"), kind(tmp_path / "e.mcap") as log:
        log.write("/joint_states", 0.0, {"name": [], "position": [], "velocity": []})
        log.write("/nope", 0.0, {})
        log.sync()
    # still a finalized, readable file with what came before the error
    assert LogReader(tmp_path / "e.mcap").topics() == {"/joint_states": 1}
    with pytest.raises(LogError, match="no setup handler"), kind(tmp_path / "f.mcap") as log:
        log.submit(1)
        log.sync()


def test_setup_failure_is_raised_at_start(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="ZeroDivisionError"):
        LogProcess(tmp_path / "s.mcap", setup=_broken_setup)


def _broken_setup(log: LogWriter) -> None:
    raise ZeroDivisionError("setup")


def _atexit_marker(marker: str, log: LogWriter) -> None:
    """A setup whose process would write ``marker`` at its interpreter's teardown."""
    import atexit

    atexit.register(Path(marker).write_text, "teardown ran")


def test_the_writer_ends_without_its_interpreters_teardown(tmp_path: Path) -> None:
    """After the file is finalized and the reply sent, the writer process ends at once
    (``os._exit``): its interpreter's teardown, which a caller's ``close()`` would wait for,
    never runs, so an ``atexit`` handler of the writer does not either. The exit status says
    whether the writer failed.
    """
    import functools

    marker = tmp_path / "marker"
    log = LogProcess(tmp_path / "ok.mcap", setup=functools.partial(_atexit_marker, str(marker)))
    log.write("/joint_states", 0.0, {"name": [], "position": [], "velocity": []})
    log.close()
    assert log._proc.returncode == 0
    assert not marker.exists()
    assert LogReader(tmp_path / "ok.mcap").topics() == {"/joint_states": 1}
    failing = LogProcess(tmp_path / "bad.mcap")
    failing.write("/nope", 0.0, {})
    with pytest.raises(LogError, match="unknown log topic"):
        failing.close()
    assert failing._proc.returncode == 1
