"""The names a spec may use are the names its log holds, and the log gives the runner's numbers.

For every shipped spec: the series :func:`vkctask.spec.series.spec_series` derives from the
spec and its URDF (what ``vkc validate`` checks ``expect:`` against) are exactly the series
:class:`vkctask.expect.LogSeries` reads from a run's log; every series it reads (through the
fast chunk reader and the msgspec extractors) equals, bit for bit, the definition read the
slow way (mcap's own reader, the stdlib's JSON, :data:`vkctask.expect.series.TOPIC_SERIES`);
and every flat metric of :func:`vkctask.sim.run_spec` (the runner's own accumulation) equals
the same metric evaluated on the log.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import SeekingReader

from vkctask.expect import LogSeries, evaluate
from vkctask.expect.series import TOPIC_SERIES, Series
from vkctask.sim import run_spec
from vkctask.spec import chains, load_spec
from vkctask.spec.models import ExpectSpec
from vkctask.spec.series import parse_metric, spec_series

SPECS = sorted((Path(__file__).resolve().parents[2] / "specs").glob("*.yaml"))


def definition(path: Path) -> dict[str, Series]:
    """Every series of the log read the slow way: mcap's reader in log-time order, the
    stdlib's JSON, each topic whole through its extractor."""
    msgs: dict[str, list[tuple[float, dict[str, object]]]] = {}
    with open(path, "rb") as f:
        for _, channel, message in SeekingReader(f).iter_messages(log_time_order=True):
            if channel.topic in TOPIC_SERIES:
                item = (message.log_time / 1e9, json.loads(message.data))
                msgs.setdefault(channel.topic, []).append(item)
    out: dict[str, Series] = {}
    for topic, items in msgs.items():
        out.update(TOPIC_SERIES[topic](items))
    return out


@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_spec_series_are_the_log_series_and_give_the_runners_metrics(
    path: Path, tmp_path: Path
) -> None:
    spec = load_spec(path)
    if spec.phases:  # every phase starts within the short run, so its names are logged too
        n = len(spec.phases)
        spec = load_spec(path, [f"phases[{i}].start={0.05 * (i + 1) / n:g}" for i in range(n)])
    res = run_spec(spec, log_path=tmp_path / "run.mcap", duration=0.1, expect=False)
    log = LogSeries.open(str(res.log_path))
    assert sorted(spec_series(spec, chains(spec, spec.urdf_tree()))) == log.names()
    slow = definition(res.log_path)
    assert sorted(slow) == log.names()
    log.load(slow)
    for name, want in slow.items():
        got = log.get(name)
        assert got is not None, name
        assert got.t.tobytes() == want.t.tobytes(), name
        assert got.values.tobytes() == want.values.tobytes(), name
        assert got.values.dtype == want.values.dtype == np.float64, name
    # Wall-clock tick times differ between the runner and its log; chi_dot_norm (0) is in the
    # runner's metrics for methods without a VKC, which log no /vkc.
    # Summary-only metrics (no log series of that name): the per-period CV of (12) and each
    # phase's own aggregates (a `during:` window on the log gives the same numbers).
    # A constraint of the first phase that a later phase has too is one series on the log
    # (both phases) but the runner's flat metric covers the first phase only.
    phases = spec.phase_specs()
    later = tuple(f"constraint.{name}." for name, _, _ in phases[1:])
    later += tuple(
        f"constraint.{c.name}."
        for _, _, ps in phases[1:]
        for st in ps.controller.stages
        for c in st.constraints
    )
    flat = {
        k: v
        for k, v in res.summary.metrics.items()
        if not k.startswith(("tick_time", "phase.", *later)) and ".period_cv." not in k
    }
    names = [k for k in flat if (p := parse_metric(k)) and (p.is_count or log.get(p.series or ""))]
    missing = sorted(set(flat) - set(names))
    assert missing in ([], [f"chi_dot_norm.{a}" for a in ("final", "max", "mean", "min")])
    if spec.phases:  # /vkc is logged by the VKC phase only; the runner counts 0 for the others
        names = [k for k in names if not k.startswith("chi_dot_norm.")]
    assert len(names) >= 40
    outcomes = evaluate([ExpectSpec(metric=k, min=-1e300) for k in names], log)
    for k, o in zip(names, outcomes, strict=True):
        v = flat[k]
        assert o.value is not None, (k, o.message)
        assert (math.isnan(v) and math.isnan(o.value)) or o.value == pytest.approx(
            v, rel=1e-12, abs=1e-15
        ), k
