"""Every shipped spec is a regression test: collected by the plugin, with a recorded baseline
that the project's 6 s runs cover (``vkc_duration`` in pyproject.toml)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from vkctask.pytest_plugin import _is_spec_file
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
SPECS = sorted((ROOT / "specs").glob("*.yaml"))
INI = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]


def test_the_test_command_collects_the_shipped_specs() -> None:
    assert "specs" in INI["testpaths"]
    assert len(SPECS) >= 5


@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_a_shipped_spec_has_a_baseline_its_test_run_covers(path: Path) -> None:
    spec = load_spec(path)
    assert _is_spec_file(path)
    assert spec.baseline is not None and spec.baseline.trajectories
    data = json.loads(spec.resolve(spec.baseline.file).read_text())
    run = min(spec.simulation.duration, float(INI["vkc_duration"]))
    covered = spec.baseline.duration or spec.simulation.duration
    assert data["duration"] == covered <= run
    assert data["spec_name"] == spec.name and len(data["metrics"]) > 200
