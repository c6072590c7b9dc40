"""Every shipped study is valid, and each of its runs' specs loads with the run's overrides."""

from __future__ import annotations

from pathlib import Path

import pytest

from vkctask.spec import load_spec
from vkctask.study import load_study, plan_study

STUDIES = sorted((Path(__file__).resolve().parents[2] / "studies").glob("*.yaml"))


def test_studies_are_shipped() -> None:
    assert STUDIES


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_shipped_study_plans_into_valid_runs(path: Path, tmp_path: Path) -> None:
    plan = plan_study(load_study(path), tmp_path)
    assert plan.tasks
    for task in plan.tasks:
        spec = load_spec(task.spec, task.overrides)
        assert spec.name == task.name
