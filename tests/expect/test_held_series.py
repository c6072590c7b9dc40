"""A run's claims are read from its messages as they are written (``SeriesTap`` on the
``LogWriter``, in the writer process or in the run's own), not from the file afterwards: the
series, the series names and the outcomes are exactly those of reading the finished log back
(``LogSeries.open``, what ``vkc check LOG SPEC`` does), on every topic and series of a run log,
in both log modes, with phases and fallbacks; what a claim needs beyond them is read from the
file."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from vkctask.expect import LogSeries, Outcome, evaluate
from vkctask.expect.series import TOPIC_SERIES, HeldSeries, Series, SeriesTap, run_info
from vkctask.log import LogReader, LogWriter
from vkctask.log.writer import METADATA_NAME
from vkctask.sim import run_spec
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[2] / "specs"
#: Stage 2 of twoarm_vkc with a hard coordination (8): infeasible, so the ticks fall back.
INFEASIBLE = "controller.stages[1].constraints[0]={type: coordination, gain: 1.0}"


def _same_series(a: Series | None, b: Series | None) -> None:
    assert (a is None) == (b is None)
    if a is None or b is None:
        return
    for x, y in ((a.t, b.t), (a.values, b.values)):
        assert x.dtype == y.dtype and x.shape == y.shape
        assert x.tobytes() == y.tobytes()  # bit for bit, NaN and signed zeros included


def _same_outcomes(a: list[Outcome], b: list[Outcome]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for f in dataclasses.fields(Outcome):
            u, v = getattr(x, f.name), getattr(y, f.name)
            if isinstance(u, float) and math.isnan(u):
                assert isinstance(v, float) and math.isnan(v), f.name
            else:
                assert u == v, (f.name, u, v)


def _copy_with_tap(src: Path, dst: Path, names: list[str]) -> HeldSeries:
    """Write ``src``'s messages again into ``dst``, in time order, through a tapped writer."""
    reader = LogReader(str(src))
    topics = [t for t in TOPIC_SERIES if reader.has_topic(t)]
    items = []
    for topic, times, datas in reader.iter_raw(topics, 10_000):
        items += [(ns, k, topic, d) for k, (ns, d) in enumerate(zip(times, datas, strict=True))]
    items.sort(key=lambda item: (item[0], topics.index(item[2]), item[1]))
    tap = SeriesTap(names, dst)
    with LogWriter(dst, metadata=reader.metadata[METADATA_NAME]) as log:
        log.tap(tap.topics, tap.feed)
        for ns, _, topic, data in items:
            log.write_encoded(topic, ns / 1e9, data)
    return tap.held()


@pytest.mark.parametrize(
    ("spec", "overrides", "duration"),
    [
        ("pr2_fig5.yaml", [], 1.5),
        ("twoarm_vkc.yaml", [INFEASIBLE], 0.3),  # every tick falls back
        ("pr2_fig5_mujoco.yaml", [], 0.3),  # /physics
    ],
)
def test_a_tap_reads_every_series_of_a_log_as_a_pass_over_the_file_does(
    tmp_path: Path, spec: str, overrides: list[str], duration: float
) -> None:
    if spec.endswith("mujoco.yaml"):
        pytest.importorskip("mujoco")
    s = load_spec(SPECS / spec, overrides=overrides)
    run = run_spec(s, log_path=tmp_path / "run.mcap", duration=duration, expect=False)
    back = LogSeries.open(str(run.log_path))
    names = back.names()
    assert len(names) > 20
    held = _copy_with_tap(run.log_path, tmp_path / "copy.mcap", [*names, "no.such_series"])
    again = LogSeries.open(str(tmp_path / "copy.mcap"))
    assert again.names() == names  # the copy is the same log
    for name in names:
        _same_series(held.series[name], back.get(name))
    assert held.series["no.such_series"] is None
    read = {t: back.names([t]) for t in held.names}
    assert held.names == read


def _spec_claims() -> list[str]:
    return [
        "expect=["
        "{metric: fallbacks, max: 0},"
        "{metric: ticks, min: 1},"
        "{metric: constraint.obstacle.violation.max, after: 0.5, max: 1.0e-3},"
        "{metric: constraint.height.slack_cost.p90, max: 1.0},"
        "{metric: constraint.obstacle.final_violation, max: 1.0e-3},"
        "{metric: constraint.coordination.active.mean, max: 1.0},"
        "{metric: closed_loop.translation_error.max, max: 1.0e-3},"
        "{metric: chi_dot_norm.median, during: [0.2, 0.8], max: 0.5},"
        "{metric: manipulability.right.min, min: 0},"
        "{metric: joint.r_shoulder_lift_joint.position.final, min: -1},"
        "{metric: wrench.fx.max, max: 100},"
        "{metric: tick_time.p99, max: 1.0},"
        "{metric: dual_arm_manipulability.cv, max: 1},"
        "{metric: chi_dot_norm.max, during: [0, 9], max: 0.5}"  # partial: the run is shorter
        "]"
    ]


@pytest.mark.parametrize("log_process", [True, False])
def test_a_runs_outcomes_equal_those_of_its_log_read_back(
    tmp_path: Path, log_process: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    def read_back(path: str) -> LogSeries:
        raise AssertionError(
            "the run read its log back: a message on a tapped topic was written without "
            "reaching LogWriter.tap (every LogWriter method that adds messages must call it)"
        )

    spec = load_spec(SPECS / "pr2_fig5.yaml", overrides=_spec_claims())
    with monkeypatch.context() as m:
        m.setattr(LogSeries, "open", staticmethod(read_back))
        run = run_spec(spec, log_path=tmp_path / "r.mcap", duration=1.0, log_process=log_process)
    assert len(run.expectations) == 14 and sum(e.status == "pass" for e in run.expectations) > 8
    assert any(e.partial for e in run.expectations)
    back = evaluate(spec.expect, LogSeries.open(str(run.log_path)), spec.simulation.duration)
    _same_outcomes(run.expectations, back)


def test_with_phases_and_with_fallbacks_too(tmp_path: Path) -> None:
    claims = (
        "expect=[{metric: fallbacks, max: 0}, {metric: twist_difference_norm.mean, max: 1},"
        " {metric: constraint.coordination.violation.max, max: 1}]"
    )
    spec = load_spec(SPECS / "pr2_fig4_switch.yaml", overrides=["phases[0].start=0.25", claims])
    run = run_spec(spec, log_path=tmp_path / "p.mcap", duration=0.5)
    back = evaluate(spec.expect, LogSeries.open(str(run.log_path)), spec.simulation.duration)
    _same_outcomes(run.expectations, back)
    spec = load_spec(
        SPECS / "twoarm_vkc.yaml",
        overrides=[INFEASIBLE, "expect=[{metric: fallbacks, max: 0}]"],
    )
    run = run_spec(spec, log_path=tmp_path / "f.mcap", duration=0.2)
    assert run.expectations[0].status == "fail" and run.expectations[0].value == 40
    back = evaluate(spec.expect, LogSeries.open(str(run.log_path)), spec.simulation.duration)
    _same_outcomes(run.expectations, back)


def test_a_tap_that_missed_messages_is_not_complete(tmp_path: Path) -> None:
    """A message written past the tap (a way of writing that does not call it) makes the tap
    incomplete: the run then reads its log back instead of using short series."""
    tap = SeriesTap(["chi_dot_norm", "fallback"], tmp_path / "x.mcap")
    with LogWriter(tmp_path / "x.mcap") as log:
        log.tap(tap.topics, tap.feed)
        log.write_encoded("/vkc", 0.0, b'{"name":["a"],"position":[0],"velocity":[1]}')
        assert tap.complete(log.counts())
        log._taps.clear()  # as if a new way of writing forgot the taps
        log.write_encoded("/vkc", 0.005, b'{"name":["a"],"position":[0],"velocity":[2]}')
        assert log.counts()["/vkc"] == 2 and tap.fed == {"/vkc": 1}
        assert not tap.complete(log.counts())


def test_held_series_read_what_they_lack_from_the_file(tmp_path: Path) -> None:
    spec = load_spec(SPECS / "pr2_fig5.yaml")
    run = run_spec(spec, log_path=tmp_path / "r.mcap", duration=0.3, expect=False)
    back = LogSeries.open(str(run.log_path))
    info = run_info(LogReader(str(run.log_path)).metadata, run.log_path)
    assert info == back.info
    tap_only = HeldSeries({"chi_dot_norm": back.get("chi_dot_norm")}, {})
    held = LogSeries.held(str(run.log_path), info, tap_only)
    assert held._log is None  # nothing read from the file yet
    _same_series(held.get("chi_dot_norm"), back.get("chi_dot_norm"))
    assert held._log is None
    _same_series(held.get("wrench.fx"), back.get("wrench.fx"))  # read from the file
    assert held.names() == back.names()
    np.testing.assert_array_equal(held.fallback_times(), back.fallback_times())


def test_the_tap_keeps_only_the_series_asked_for_and_joins_them_once() -> None:
    """A block's extractor gives its series as rows of one matrix (``/metrics``: every metric
    of the block): the tap keeps copies of the rows its claims read, not the matrix with the
    rest, so a long run's writer holds one float per tick per claimed series (bench_memory).
    Joining the blocks leaves one piece per series, and joining again gives the same series.
    """
    from vkctask.expect.series import _Pieces

    pieces = _Pieces({"/metrics": {"a"}}, ["/metrics"])
    blocks = []
    for k in range(3):
        t = np.arange(4.0) + 4 * k
        matrix = np.arange(12.0).reshape(3, 4) + 100 * k  # rows a, b, c of the block
        blocks.append(matrix)
        pieces.add("/metrics", {name: Series(t, matrix[i]) for i, name in enumerate("abc")})
    kept = pieces.parts["a"]
    assert all(p.values.base is None for p in kept)  # not views of the matrices
    assert sum(p.values.nbytes for p in kept) == 3 * 4 * 8
    first = pieces.held({"/metrics": {"a"}})
    assert len(pieces.parts["a"]) == 1
    again = pieces.held({"/metrics": {"a"}})
    for held in (first, again):
        s = held.series["a"]
        assert s is not None
        np.testing.assert_array_equal(s.values, np.concatenate([m[0] for m in blocks]))
        np.testing.assert_array_equal(s.t, np.arange(12.0))
    assert first.names == again.names == {"/metrics": ["a", "b", "c"]}


@pytest.mark.parametrize(
    ("spec", "overrides", "duration", "log_process"),
    [
        ("pr2_fig5.yaml", [], 2.0, True),  # 400 ticks: the reader's blocks of 256 messages
        ("pr2_fig5.yaml", [], 2.0, False),
        ("pr2_fig4_switch.yaml", ["phases[0].start=0.5"], 1.5, True),  # phases, VKC from 0.5 s
        ("twoarm_vkc.yaml", [INFEASIBLE], 0.3, False),  # every tick falls back: the messages
        ("pr2_fig5_mujoco.yaml", [], 0.3, True),  # a measured joint velocity
    ],
)
def test_the_series_a_writer_reads_from_its_arrays_are_the_files_bit_for_bit(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    spec: str,
    overrides: list[str],
    duration: float,
    log_process: bool,
) -> None:
    """The block writer hands the claims' series to the tap from the arrays it encodes the
    messages from (``BlockRecorder._tap_series``), not decoded back: every series of the log
    asked for, they are those of reading the finished file (names per topic included), in
    both log modes, with phases (a VKC from the second phase on: /metrics' drift and /vkc
    read from the messages) and with fallbacks.
    """
    if spec.endswith("mujoco.yaml"):
        pytest.importorskip("mujoco")
    import vkctask.sim.runner as runner
    from vkctask.sim.blocks import BlockRecorder

    claims = "expect=[{metric: ticks, min: 0}]"
    s = load_spec(SPECS / spec, overrides=[*overrides, claims])
    first = run_spec(s, log_path=tmp_path / "a.mcap", duration=duration, expect=False)
    names = LogSeries.open(str(first.log_path)).names()
    assert len(names) > 20
    held: list[HeldSeries] = []
    fed: list[str] = []
    real_held, real_feed = LogSeries.held.__func__, BlockRecorder._tap_series  # type: ignore[attr-defined]

    def keep(cls: type[LogSeries], path: str, info: object, h: HeldSeries) -> LogSeries:
        held.append(h)
        return real_held(cls, path, info, h)  # type: ignore[no-any-return]

    def spy(self: BlockRecorder, *args: object) -> None:
        fed.append("part")
        real_feed(self, *args)

    monkeypatch.setattr(LogSeries, "held", classmethod(keep))
    monkeypatch.setattr(BlockRecorder, "_tap_series", spy)
    monkeypatch.setattr(runner, "series_needed", lambda expect: names)
    run = run_spec(s, log_path=tmp_path / "b.mcap", duration=duration, log_process=log_process)
    assert len(held) == 1, "the run read its log back"
    back = LogSeries.open(str(run.log_path))
    assert back.names() == names
    for name in names:
        _same_series(held[0].series[name], back.get(name))
    assert held[0].names == {t: back.names([t]) for t in held[0].names}
    if not log_process:  # in this process the spy sees whether the arrays' path was taken
        assert bool(fed) == (not overrides or overrides[0] != INFEASIBLE)
