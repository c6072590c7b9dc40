"""The names a spec may use are the names its log holds, and the log gives the runner's numbers.

For every shipped spec: the series :func:`vkctask.spec.series.spec_series` derives from the
spec and its URDF (what ``vkc validate`` checks ``expect:`` against) are exactly the series
:class:`vkctask.expect.LogSeries` reads from a run's log; and every flat metric of
:func:`vkctask.sim.run_spec` (the runner's own accumulation) equals the same metric evaluated
on the log.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from vkctask.expect import LogSeries, evaluate
from vkctask.sim import run_spec
from vkctask.spec import chains, load_spec
from vkctask.spec.models import ExpectSpec
from vkctask.spec.series import parse_metric, spec_series

SPECS = sorted((Path(__file__).resolve().parents[2] / "specs").glob("*.yaml"))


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
