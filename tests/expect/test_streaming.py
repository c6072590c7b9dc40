"""Claims are evaluated in a streaming pass over the log, keeping only the series they read.

A 600 s run's messages decoded at once would be gigabytes (issue 10), so
:class:`vkctask.expect.LogSeries` streams the log in blocks: the series it keeps must be the
series the whole-topic decode gives (bit for bit, across block boundaries), nothing beyond what
was asked for is kept, and the evaluation never decodes a topic whole.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import vkctask.expect.series as series_module
from vkctask.expect import LogSeries, evaluate
from vkctask.expect.evaluate import series_needed
from vkctask.expect.series import TOPIC_SERIES
from vkctask.log import LogReader
from vkctask.sim import run_spec
from vkctask.spec import load_spec
from vkctask.spec.models import ExpectSpec

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """0.5 s of pr2_fig5 (100 ticks; a fallback-free run with every topic)."""
    spec = load_spec(ROOT / "specs" / "pr2_fig5.yaml")
    path = tmp_path_factory.mktemp("stream") / "run.mcap"
    run_spec(spec, log_path=path, duration=0.5, expect=False)
    return path


def _whole(path: Path) -> dict[str, series_module.Series]:
    """Every series by decoding each topic whole (the reader's ``messages``)."""
    reader = LogReader(path)
    out: dict[str, series_module.Series] = {}
    for topic, extract in TOPIC_SERIES.items():
        if reader.has_topic(topic) and reader.messages(topic):
            out.update(extract(reader.messages(topic)))
    return out


@pytest.mark.parametrize("block", [7, 2048])
def test_streamed_series_equal_the_whole_topic_decode(
    run_log: Path, block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(series_module, "BLOCK", block)  # 7: many blocks, ragged last one
    want = _whole(run_log)
    log = LogSeries.open(str(run_log))
    assert log.names() == sorted(want)
    log.load(want)
    assert len(want) > 60
    for name, s in want.items():
        got = log.get(name)
        assert got is not None, name
        np.testing.assert_array_equal(got.t, s.t, err_msg=name)
        np.testing.assert_array_equal(got.values, s.values, err_msg=name)


def test_evaluation_keeps_only_the_claimed_series_and_never_decodes_a_topic_whole(
    run_log: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def whole(self: LogReader, topic: str) -> None:
        raise AssertionError(f"{topic} decoded whole")

    monkeypatch.setattr(LogReader, "messages", whole)
    claims = [
        ExpectSpec(metric="dual_arm_manipulability.p50", min=0.0),
        ExpectSpec(metric="constraint.closed_loop.max_violation", max=1.0),
        ExpectSpec(metric="joint.r_shoulder_pan_joint.position.max", max=10.0),
        ExpectSpec(metric="fallbacks", max=0),
        ExpectSpec(metric="ticks", min=1),
    ]
    log = LogSeries.open(str(run_log))
    outcomes = evaluate(claims, log)
    assert [o.status for o in outcomes] == ["pass"] * 5, [o.message for o in outcomes]
    needed = series_needed(claims)
    assert needed == [
        "dual_arm_manipulability",
        "constraint.closed_loop.violation",
        "joint.r_shoulder_pan_joint.position",
        "fallback",
    ]
    assert sorted(log.kept) == sorted(needed)
    # the series of one topic read together share one time array
    log.load(["joint.r_shoulder_pan_joint.velocity", "joint.l_shoulder_pan_joint.velocity"])
    a = log.get("joint.r_shoulder_pan_joint.velocity")
    b = log.get("joint.l_shoulder_pan_joint.velocity")
    assert a is not None and b is not None and a.t is b.t
    log.release(["joint.r_shoulder_pan_joint.velocity"])
    assert "joint.r_shoulder_pan_joint.velocity" not in log.kept


def test_a_truncated_log_streams_what_its_scan_recovered(run_log: Path, tmp_path: Path) -> None:
    data = run_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    reader = LogReader(cut)
    assert reader.truncated
    streamed: dict[str, list[float]] = {}
    for topic, block in reader.iter_blocks(["/metrics", "/solver"], size=5):
        streamed.setdefault(topic, []).extend(t for t, _ in block)
    for topic in ("/metrics", "/solver"):
        assert streamed.get(topic, []) == [t for t, _ in reader.messages(topic)]
    assert reader.messages("/metrics"), "the cut keeps some blocks"
