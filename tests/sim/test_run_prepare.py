"""``run_spec``'s ``prepare``: the caller's work for after the run, done once after the last
tick, with the last rows already handed to the log's writer and before the run waits for it;
its time is not the log's (``log_close_time``, ``logging_time``) nor any other phase's."""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from vkctask.log import LogReader
from vkctask.sim import run_spec
from vkctask.sim import runner as runner_module
from vkctask.spec import load_spec

SPEC = Path(__file__).resolve().parents[2] / "specs" / "pr2_fig5.yaml"


@pytest.mark.parametrize("log_process", [True, False])
def test_prepare_runs_once_after_the_last_tick_and_its_time_is_no_phases(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, log_process: bool
) -> None:
    spec = load_spec(SPEC)
    shift = [0.0]  # the run's clock jumps 100 s inside prepare
    clock = SimpleNamespace(perf_counter=lambda: time.perf_counter() + shift[0])
    monkeypatch.setattr(runner_module, "time", clock)
    ticks: list[int] = []
    calls: list[tuple[int, bool]] = []

    def prepare() -> None:
        import sys

        # after the last tick, with the claims' modules already imported
        calls.append((ticks[-1], "vkctask.expect.evaluate" in sys.modules))
        shift[0] += 100.0

    result = run_spec(
        spec,
        log_path=tmp_path / "r.mcap",
        duration=0.05,
        progress=lambda k, n: ticks.append(k),
        prepare=prepare,
        log_process=log_process,
    )
    assert calls == [(10, True)]
    s = result.summary
    assert s.log_close_time < 100 and s.logging_time < 100 and s.wall_time < 100
    assert result.ok
    assert LogReader(tmp_path / "r.mcap").topics()["/joint_states"] == 10


def test_prepare_is_not_called_for_a_run_that_stops_early(tmp_path: Path) -> None:
    from vkctask.sim.runner import RunInterrupted

    class Stop:
        def __init__(self) -> None:
            self.polls = 0

        def begin(self) -> None:
            pass

        def requested(self) -> bool:
            self.polls += 1
            return self.polls > 3

    calls: list[int] = []
    with pytest.raises(RunInterrupted):
        run_spec(
            load_spec(SPEC),
            log_path=tmp_path / "r.mcap",
            duration=0.05,
            stop=Stop(),
            prepare=lambda: calls.append(1),
        )
    assert calls == []
    assert LogReader(tmp_path / "r.mcap").topics()["/joint_states"] == 3
