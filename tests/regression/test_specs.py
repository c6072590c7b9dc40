"""Specs double as regression tests: each shipped spec runs, and its metrics must match the
values committed in ``expected.json`` (deterministic metrics only; timings are excluded).

After an intended change of behaviour, regenerate the file and review its diff:

    VKC_UPDATE_REGRESSION=1 pytest tests/regression
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from vkctask.sim import run_spec
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
EXPECTED = Path(__file__).with_name("expected.json")
#: Simulated seconds per spec: long enough for the behaviour, short enough for the suite.
DURATION = {
    "pr2_fig5": 6.0,
    "pr2_fig4_vkc": 4.0,
    "pr2_fig4_master_slave": 4.0,
    "pr2_naive": 2.0,
    "pr2_link_distance": 3.0,
    "pr2_refine": 3.0,
    "twoarm_vkc": 5.0,
}
#: Machine-dependent metrics, never compared.
SKIP = ("tick_time.",)
REL, ABS = 1e-5, 1e-9


def spec_names() -> list[str]:
    return sorted(p.stem for p in (ROOT / "specs").glob("*.yaml"))


def test_every_shipped_spec_has_a_regression_entry() -> None:
    assert spec_names() == sorted(DURATION)


def _same(a: float, b: float) -> bool:
    # NaN matches NaN: e.g. the spread of (12) is undefined when it is 0 throughout (4-DOF arms).
    return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=REL, abs_tol=ABS)


def _metrics(name: str, tmp_path: Path) -> dict[str, float]:
    spec = load_spec(ROOT / "specs" / f"{name}.yaml")
    res = run_spec(spec, log_path=tmp_path / f"{name}.mcap", duration=DURATION[name])
    assert res.summary.fallbacks == 0
    return {k: v for k, v in sorted(res.summary.metrics.items()) if not k.startswith(SKIP)}


@pytest.mark.parametrize("name", sorted(DURATION))
def test_spec_metrics_match_committed_values(name: str, tmp_path: Path) -> None:
    got = _metrics(name, tmp_path)
    expected = json.loads(EXPECTED.read_text()) if EXPECTED.exists() else {}
    if os.environ.get("VKC_UPDATE_REGRESSION"):
        expected[name] = got
        EXPECTED.write_text(json.dumps(expected, indent=1, sort_keys=True) + "\n")
        return
    assert name in expected, f"no committed metrics for {name}; see this module's docstring"
    want = expected[name]
    assert set(got) == set(want), f"metric names changed: {sorted(set(got) ^ set(want))}"
    bad = {k: (got[k], want[k]) for k in want if not _same(got[k], want[k])}
    assert not bad, f"{name}: metrics differ from tests/regression/expected.json: {bad}"
