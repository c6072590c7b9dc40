"""Study files: located errors for bad ones; the plan's runs, names, order and seeds."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.study.conftest import TWOARM
from vkctask.errors import SpecError
from vkctask.spec import load_spec
from vkctask.study import CliOptions, load_study, plan_study, study_from_spec

GRID = f"""\
spec: {TWOARM}
set:
  simulation.duration: 0.25
axes:
  - path: simulation.wrench.amplitude
    name: amplitude
    values: [[0.5, 0.5, 0.5, 0, 0, 0.2], [1, 1, 1, 0, 0, 0.4]]
    labels: ["0.5", "1"]
  - zip:
      - {{path: controller.rate_hz, values: [100, 200]}}
      - {{path: output.decimation, values: [1, 2]}}
combinations:
  - set: {{controller.rate_hz: 50}}
repeats: 2
seed: {{paths: [simulation.duration_seed_unused]}}
"""


def _plan(tmp_path: Path, text: str, name: str = "grid.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return plan_study(load_study(path), tmp_path / "out")


def test_grid_zip_combinations_and_repeats_expand_in_order(tmp_path: Path) -> None:
    plan = _plan(tmp_path, GRID)
    names = [t.name for t in plan.tasks]
    # 2 amplitudes × 2 zipped (rate, decimation) + 1 combination, each repeated twice.
    assert names == [
        "amplitude=0.5_rate_hz=100_decimation=1_r0",
        "amplitude=0.5_rate_hz=100_decimation=1_r1",
        "amplitude=0.5_rate_hz=200_decimation=2_r0",
        "amplitude=0.5_rate_hz=200_decimation=2_r1",
        "amplitude=1_rate_hz=100_decimation=1_r0",
        "amplitude=1_rate_hz=100_decimation=1_r1",
        "amplitude=1_rate_hz=200_decimation=2_r0",
        "amplitude=1_rate_hz=200_decimation=2_r1",
        "rate_hz=50_r0",
        "rate_hz=50_r1",
    ]
    assert plan.columns == ("amplitude", "rate_hz", "decimation")
    # The combination's path is the zipped axis's: it fills that axis's column.
    assert dict(plan.tasks[-1].cells) == {"rate_hz": "50"}
    assert [t.index for t in plan.tasks] == list(range(10))


def test_overrides_reach_the_spec_exactly(tmp_path: Path) -> None:
    text = GRID.replace("repeats: 2\nseed: {paths: [simulation.duration_seed_unused]}\n", "")
    plan = _plan(tmp_path, text)
    task = plan.tasks[3]  # amplitude 1, rate 200, decimation 2
    spec = load_spec(task.spec, task.overrides)
    assert spec.name == task.name
    assert spec.simulation.duration == 0.25
    assert spec.simulation.wrench.amplitude == [1, 1, 1, 0, 0, 0.4]  # type: ignore[union-attr]
    assert spec.controller.rate_hz == 200
    assert spec.output.decimation == 2


def test_seeds_derive_from_overrides_not_from_order(tmp_path: Path) -> None:
    plan = _plan(tmp_path, GRID)
    seeds = {t.name: t.seed for t in plan.tasks}
    assert len(set(seeds.values())) == len(seeds)  # every run its own seed
    assert all(
        f"simulation.duration_seed_unused={s}" in t.overrides
        for t, s in zip(plan.tasks, seeds.values(), strict=True)
    )
    # Reversing the values of an axis reorders the runs but gives each run the same seed.
    flipped = GRID.replace(
        "[[0.5, 0.5, 0.5, 0, 0, 0.2], [1, 1, 1, 0, 0, 0.4]]",
        "[[1, 1, 1, 0, 0, 0.4], [0.5, 0.5, 0.5, 0, 0, 0.2]]",
    ).replace('["0.5", "1"]', '["1", "0.5"]')
    other = _plan(tmp_path, flipped, "flipped.yaml")
    assert [t.name for t in other.tasks] != list(seeds)
    assert {t.name: t.seed for t in other.tasks} == seeds
    # vary_with: [] gives every condition the same seed per repeat (paired comparisons).
    paired = _plan(tmp_path, GRID.replace("unused]}", "unused], vary_with: []}"), "paired.yaml")
    by_repeat = {r: {t.seed for t in paired.tasks if t.repeat == r} for r in (0, 1)}
    assert all(len(s) == 1 for s in by_repeat.values())
    assert by_repeat[0] != by_repeat[1]


def test_bundle_axis_sets_several_keys_and_may_change_the_spec(tmp_path: Path) -> None:
    text = f"""\
spec: {TWOARM}
axes:
  - name: posture
    values:
      - {{label: home, set: {{simulation.duration: 0.5}}}}
      - label: other
        spec: {TWOARM}
        set: {{simulation.duration: 0.75, controller.rate_hz: 100}}
"""
    plan = _plan(tmp_path, text)
    assert [t.name for t in plan.tasks] == ["posture=home", "posture=other"]
    assert plan.tasks[1].overrides[:2] == ("simulation.duration=0.75", "controller.rate_hz=100")


BAD = [
    ("spec: x.yaml\naxs: []\n", "bad.yaml:2:1: axs: unknown key `axs`; did you mean `axes`?"),
    (
        f"spec: {TWOARM}\naxes:\n  - {{path: 'controller..rate_hz', values: [1]}}\n",
        "bad.yaml:3:12: axes[0].path: malformed key path `controller..rate_hz`",
    ),
    (
        f"spec: {TWOARM}\naxes:\n  - zip:\n      - {{path: a, values: [1, 2]}}\n"
        "      - {path: b, values: [1]}\n",
        "bad.yaml:4:7: axes[0].zip: zipped axes must have the same number of values (got 2, 1)",
    ),
    (
        f"spec: {TWOARM}\nrepeats: 3\n",
        "bad.yaml:2:10: repeats: repeats need `seed: {paths: [...]}`",
    ),
    (
        f"spec: {TWOARM}\naxes:\n  - {{path: a, values: [1, 2], labels: [x]}}\n",
        "bad.yaml:3:39: axes[0].labels: needs one label per value (2), got 1",
    ),
    ("spec: nowhere.yaml\n", "bad.yaml:1:7: spec: spec file not found"),
    (
        f"spec: {TWOARM}\naxes:\n  - {{path: a.gain, values: [1]}}\n"
        "  - {path: b.gain, values: [2]}\n",
        "bad.yaml:4:12: axes[1].path: two axes are named `gain`; give one of them a `name`",
    ),
    (
        f"spec: {TWOARM}\naxes:\n  - {{path: a, values: [1, 1.0]}}\n",
        "bad.yaml:3:27: axes[0].values[1]: value 2 has the same label `1` as value 1",
    ),
    (f"spec: {TWOARM}\nrepeats: 0\n", "bad.yaml:2:10: repeats: must be >= 1 (got 0)"),
    ("axes: []\n", "bad.yaml:1:1: missing required key `spec` (the base spec file)"),
]


@pytest.mark.parametrize(("text", "expected"), BAD, ids=[str(i) for i in range(len(BAD))])
def test_a_bad_study_file_gets_a_located_error(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(SpecError) as err:
        load_study(path)
    lines = [i.format().replace(str(path), "bad.yaml") for i in err.value.issues]
    assert any(line.startswith(expected) for line in lines), lines


def test_command_line_axes_are_located_at_the_option() -> None:
    with pytest.raises(SpecError) as err:
        study_from_spec(TWOARM, CliOptions(grids=["controller.rate_hz=100"]))
    assert (
        err.value.issues[0]
        .format()
        .startswith(
            "<--grid controller.rate_hz=100>: controller.rate_hz: values must be a non-empty"
        )
    )
    with pytest.raises(SpecError) as err:
        study_from_spec(TWOARM, CliOptions(grids=["controller..x=[1]"]))
    assert err.value.issues[0].format().startswith("<--grid controller..x=[1]>: axes[0].path:")


def test_vkc_sweep_reports_a_bad_study_file_without_a_traceback(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(f"spec: {TWOARM}\naxes:\n  - {{path: a, valeus: [1]}}\n")
    proc = subprocess.run(
        [sys.executable, "-m", "vkctask", "sweep", str(path), "-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert (
        f"{path}:3:15: axes[0].valeus: unknown key `valeus`; did you mean `values`?" in proc.stderr
    )
    assert not (tmp_path / "out").exists()
