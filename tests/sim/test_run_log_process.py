"""``vkc run``'s log written by a writer process (``RunLog`` in ``vkctask/sim/block_process.py``
over ``vkctask/log/offload.py``): the same file content and the same summary as the log
written in the run's own process, on both engines, across phases and fallbacks; a daemonic
process logs in process; the writer's errors reach the run as :class:`LogError`.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import orjson
import pytest

from vkctask.errors import LogError, VkcError
from vkctask.log import LogReader
from vkctask.sim import run_spec
from vkctask.sim.runner import RunResult, use_log_process
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[2] / "specs"
INFEASIBLE = "controller.stages[1].constraints[0]={type: coordination, gain: 1.0}"

CASES = {
    # the scene, the VKC, two blocks and a part (each handed to the writer in parts)
    "pr2_fig5": ("pr2_fig5.yaml", [], 2.2),
    # a phase switch mid-block: its event, the second controller, phase metrics
    "switch": ("pr2_fig4_switch.yaml", ["phases[0].start=0.7"], 1.5),
    # fallbacks: their events, rows without a solution
    "fallbacks": ("twoarm_vkc.yaml", [INFEASIBLE], 0.3),
}


def _timing_free(data: bytes) -> bytes:
    """A ``/solver`` message without its wall-clock timings (the only data that differs
    between two runs of a spec).
    """
    msg = orjson.loads(data)
    msg.pop("tick_time", None)
    for s in msg.get("stages", []):
        s.pop("solve_time", None)
        s.pop("total_time", None)
    return orjson.dumps(msg)


@pytest.fixture
def fixed_timings(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Every tick's solver timings kept as 0.0 (the run's process keeps them, whichever
    process writes the log): the ``/solver`` messages, and so where the chunks close (a
    chunk closes at the first tick its lanes' bytes reach the chunk size), no longer
    depend on how fast the machine was. :func:`_content` checks that it took effect.
    """
    from vkctask.sim import blocks

    real = blocks.logged_command

    def untimed(cmd: Any) -> Any:
        c = real(cmd)
        stages = tuple((n, s, i, 0.0, 0.0) for n, s, i, _, _ in c.stages)
        return c._replace(stages=stages, tick_time=0.0)

    monkeypatch.setattr(blocks, "logged_command", untimed)
    FIXED_TIMINGS.append(True)
    yield
    FIXED_TIMINGS.pop()


#: Non-empty while :func:`fixed_timings` is in effect.
FIXED_TIMINGS: list[bool] = []


def _content(path: Path) -> dict[str, Any]:
    from mcap.reader import make_reader

    topics: dict[str, list[tuple[int, bytes]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, ch, m in reader.iter_messages(log_time_order=False):
            if ch.topic == "/solver" and FIXED_TIMINGS:
                solver = orjson.loads(m.data)
                assert solver["tick_time"] == 0 and all(
                    st["solve_time"] == st["total_time"] == 0 for st in solver["stages"]
                )
            data = _timing_free(m.data) if ch.topic == "/solver" else m.data
            topics.setdefault(ch.topic, []).append((m.log_time, data))
        f.seek(0)
        attachments = [(a.name, a.media_type, a.data) for a in reader.iter_attachments()]
        f.seek(0)
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        f.seek(0)
        summary = reader.get_summary()
        assert summary is not None
        # the chunks: which ticks each holds (a block's, closed at its end), in file order
        chunks = [
            (c.message_start_time, c.message_end_time)
            for c in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        ]
    return {"topics": topics, "attachments": attachments, "metadata": metadata, "chunks": chunks}


def _untimed(result: RunResult) -> dict[str, Any]:
    s = result.summary
    return {
        # NaN (a phase without a VKC has no drift) as a string, so equal metrics compare equal
        "metrics": {k: repr(v) for k, v in s.metrics.items() if not k.startswith("tick_time")},
        "constraints": s.constraints,
        "fallbacks": (s.fallbacks, s.first_fallback, s.ticks),
        "warnings": result.warnings,
        "expectations": [(e.metric, e.ok, e.value) for e in result.expectations],
    }


def _both(tmp_path: Path, spec_file: str, overrides: list[str], duration: float) -> list[Any]:
    spec = load_spec(SPECS / spec_file, overrides=overrides)
    out = []
    for offloaded in (False, True):
        path = tmp_path / f"{'writer' if offloaded else 'in_process'}.mcap"
        result = run_spec(spec, log_path=path, duration=duration, log_process=offloaded)
        assert result.summary.log_process is offloaded
        assert 0.0 <= result.summary.log_close_time <= result.summary.logging_time
        assert not LogReader(path).truncated
        out.append((_content(path), _untimed(result)))
    return out


@pytest.mark.usefixtures("fixed_timings")
@pytest.mark.parametrize("case", list(CASES))
def test_the_writer_process_writes_the_in_process_log(tmp_path: Path, case: str) -> None:
    """Every message of every topic the same bytes in the same order (``/solver`` without its
    timings), the same metadata and attachments, the same metrics and constraint summaries.
    """
    (a, sa), (b, sb) = _both(tmp_path, *CASES[case])
    assert list(a["topics"]) == list(b["topics"])
    for topic, messages in a["topics"].items():
        assert b["topics"][topic] == messages, topic
    assert b["metadata"] == a["metadata"] and b["attachments"] == a["attachments"]
    assert b["chunks"] == a["chunks"]  # handed over in parts, written in the same chunks
    assert sb == sa
    if case == "switch":
        assert any(k.startswith("phase.") for k in sa["metrics"])
        assert any(c.name.startswith("master_slave.") for c in sa["constraints"])
    if case == "fallbacks":
        assert sa["fallbacks"][0] > 0 and len(a["topics"]["/events"]) >= sa["fallbacks"][0]


@pytest.mark.usefixtures("fixed_timings")
def test_the_writer_process_logs_physics(tmp_path: Path) -> None:
    """The mujoco engine's ``/physics`` and its metric series, through the writer process."""
    pytest.importorskip("mujoco")
    (a, sa), (b, sb) = _both(tmp_path, "pr2_fig5_mujoco.yaml", [], 1.2)
    assert len(a["topics"]["/physics"]) == 240
    assert b["topics"] == a["topics"] and sb == sa
    assert "internal_force.max" in sa["metrics"]


def _run_here(spec_file: str, log_path: str) -> tuple[bool, int]:
    result = run_spec(load_spec(SPECS / spec_file), log_path=log_path, duration=0.3)
    return result.summary.log_process, LogReader(log_path).topics()["/joint_states"]


def test_a_daemonic_process_logs_in_process(tmp_path: Path) -> None:
    """A pool's workers (and Dask's) are daemonic: the run logs in its own process there."""
    ctx = mp.get_context("spawn")
    with ctx.Pool(1) as pool:
        offloaded, ticks = pool.apply(_run_here, ("twoarm_vkc.yaml", str(tmp_path / "d.mcap")))
    assert offloaded is False and ticks == 60
    assert use_log_process() is True  # this process may have a writer


def test_the_choice_of_writer(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("VKC_LOG_PROCESS", raising=False)
    assert use_log_process(False) is False and use_log_process(True) is True
    assert use_log_process(None, controller=object()) is False  # type: ignore[arg-type]
    monkeypatch.setenv("VKC_LOG_PROCESS", "0")
    assert use_log_process() is False and use_log_process(True) is True
    monkeypatch.setenv("VKC_LOG_PROCESS", "maybe")
    with pytest.raises(VkcError, match="VKC_LOG_PROCESS"):
        use_log_process()


@pytest.mark.parametrize("offloaded", [False, True], ids=["in_process", "writer_process"])
def test_a_log_that_cannot_be_written_is_a_log_error(tmp_path: Path, offloaded: bool) -> None:
    """The writer process's error (here: the log path is a directory) is the run's
    :class:`LogError`, naming the file, as in process.
    """
    target = tmp_path / "taken.mcap"
    target.mkdir()
    spec = load_spec(SPECS / "twoarm_vkc.yaml")
    with pytest.raises(LogError, match=r"taken\.mcap"):
        run_spec(spec, log_path=target, duration=1.5, log_process=offloaded)


def test_a_run_that_fails_before_its_log_writes_no_file(tmp_path: Path) -> None:
    """The writer process starts first; a run that fails to build ends it without a file."""
    spec = load_spec(SPECS / "twoarm_vkc.yaml")
    with pytest.raises(VkcError, match="shorter than one control tick"):
        run_spec(spec, log_path=tmp_path / "none.mcap", duration=1e-4, log_process=True)
    assert not (tmp_path / "none.mcap").exists()


_WRITER_IMPORTS = """
import pickle, sys
from vkctask.log import LogWriter
setup = pickle.loads(sys.stdin.buffer.read())
log = LogWriter(sys.argv[1])
log.open()
writer = setup(log)
log.close()
print(any(m.split(".")[0] == "pinocchio" for m in sys.modules), writer.controllers[0].model.engine)
"""


def test_the_run_writer_builds_its_controllers_without_pinocchio(tmp_path: Path) -> None:
    """``vkc run``'s writer builds each phase's controller on the numpy kinematics engine from
    the run's tool poses at the start (the only kinematics a build evaluates), so it never
    imports pinocchio (~48 MB of its memory) and holds the run's numbers: the grasp, the VKC's
    placement, the initial state, every constraint's targets (the logs above are equal too).
    """
    import functools
    import pickle
    import subprocess
    import sys

    import numpy as np

    from vkctask.controller import Controller
    from vkctask.log import LogWriter
    from vkctask.sim.block_process import RunWriter, _run_writer_setup, run_tool_poses

    spec = load_spec(SPECS / "pr2_fig4_switch.yaml")
    run = [Controller.from_spec(spec)]
    run += [Controller.from_spec(ps) for _, _, ps in spec.phase_specs()[1:]]
    tools = run_tool_poses(run)
    setup = functools.partial(_run_writer_setup, spec, 1.0, False, tools)
    proc = subprocess.run(
        [sys.executable, "-c", _WRITER_IMPORTS, str(tmp_path / "w.mcap")],
        input=pickle.dumps(setup),
        capture_output=True,
        check=True,
    )
    assert proc.stdout.split() == [b"False", b"numpy"], proc.stderr.decode()
    log = LogWriter(tmp_path / "here.mcap")
    log.open()
    writer = RunWriter(log, spec, 1.0, False, tools=tools)
    log.close()
    assert len(writer.controllers) == len(run) == 2
    for mine, theirs in zip(writer.controllers, run, strict=True):
        assert mine.model.engine == "numpy" and theirs.model.engine == "pinocchio"
        for a, b in zip(
            [*mine.grasp.offsets, mine.grasp.relative, mine.robot.g_e1v, mine.initial_state().q],
            [
                *theirs.grasp.offsets,
                theirs.grasp.relative,
                theirs.robot.g_e1v,
                theirs.initial_state().q,
            ],
            strict=True,
        ):
            assert np.array_equal(a, b)
        if theirs.chain is not None:
            assert mine.chain is not None
            assert np.array_equal(
                mine.chain.pose(mine.chain.zero_state()),
                theirs.chain.pose(theirs.chain.zero_state()),
            )
