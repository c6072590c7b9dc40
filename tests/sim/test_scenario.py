"""Wrench scenarios: each kind's values, sums, seeded noise, CSV files and their errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vkctask.errors import ScenarioError, SpecError
from vkctask.sim.scenario import read_wrench_csv, wrench_scenario
from vkctask.spec import load_spec

SPEC = Path(__file__).resolve().parents[2] / "specs" / "twoarm_vkc.yaml"


def scenario(wrench: str, tmp_path: Path | None = None, duration: float = 1.0):
    """The scenario of twoarm_vkc with another wrench; with ``tmp_path`` the spec is copied
    there, so that a CSV path resolves next to the test's files."""
    path = SPEC
    if tmp_path is not None:
        urdf = SPEC.parents[1] / "robots" / "twoarm" / "twoarm.urdf"
        text = SPEC.read_text().replace("../robots/twoarm/twoarm.urdf", str(urdf))
        path = tmp_path / "spec.yaml"
        path.write_text(text)
    spec = load_spec(path, overrides=[f"simulation.wrench={wrench}"])
    return wrench_scenario(spec, 0.01, duration)


def test_zero_constant_step_ramp() -> None:
    assert np.all(scenario("{type: zero}").samples == 0)
    c = scenario("{type: constant, value: [1, 2, 3, 4, 5, 6]}")
    np.testing.assert_array_equal(c.samples[37], [1, 2, 3, 4, 5, 6])
    s = scenario("{type: step, value: [1, 0, 0, 0, 0, 0], time: 0.5, before: [-1, 0, 0, 0, 0, 0]}")
    assert s.at_tick(49)[0] == -1 and s.at_tick(50)[0] == 1
    r = scenario("{type: ramp, start: [0,0,0,0,0,0], end: [2,0,0,0,0,0], t_start: 0.2, t_end: 0.6}")
    assert r.at_tick(10)[0] == 0 and r.at_tick(40)[0] == pytest.approx(1.0)
    assert r.at_tick(80)[0] == pytest.approx(2.0)


def test_sine_matches_its_formula() -> None:
    s = scenario(
        "{type: sine, amplitude: [1,2,0,0,0,3], frequency: [0.5,1,0,0,0,2], "
        "phase: [0,1,0,0,0,0], offset: [0,0,0.5,0,0,0]}"
    )
    t = 0.37
    k = round(t / 0.01)
    expect = [
        np.sin(np.pi * t),
        2 * np.sin(2 * np.pi * t + 1),
        0.5,
        0,
        0,
        3 * np.sin(4 * np.pi * t),
    ]
    np.testing.assert_allclose(s.at_tick(k), expect, atol=1e-12)


def test_noise_is_seeded_and_sums_add() -> None:
    a = scenario("{type: noise, std: [1,1,1,0,0,0], seed: 3}")
    b = scenario("{type: noise, std: [1,1,1,0,0,0], seed: 3}")
    c = scenario("{type: noise, std: [1,1,1,0,0,0], seed: 4}")
    np.testing.assert_array_equal(a.samples, b.samples)
    assert not np.allclose(a.samples, c.samples)
    assert np.all(a.samples[:, 3:] == 0) and 0.8 < a.samples[:, :3].std() < 1.2
    total = scenario(
        "{type: sum, parts: [{type: constant, value: [1,0,0,0,0,0]}, "
        "{type: step, value: [0,2,0,0,0,0], time: 0.5}]}"
    )
    np.testing.assert_array_equal(total.at_tick(60), [1, 2, 0, 0, 0, 0])


def test_csv_is_interpolated(tmp_path: Path) -> None:
    (tmp_path / "w.csv").write_text("t,fx,fy,fz,tx,ty,tz\n0,0,0,0,0,0,0\n1,10,0,0,0,0,-1\n")
    s = scenario("{type: csv, path: w.csv}", tmp_path)
    np.testing.assert_allclose(s.at_tick(25), [2.5, 0, 0, 0, 0, -0.25])


BAD_CSV = [
    ("0,0,0,0,0,0,0\n0.5,1,nan,0,0,0,0\n", "w.csv:2: NaN or infinite"),
    ("0,0,0,0,0,0,0\n0.5,1,0,0,0\n", "w.csv:2: expected 7 columns"),
    ("0,0,0,0,0,0,0\n0.5,abc,0,0,0,0,0\n", "w.csv:2: not a number"),
    ("0,x,0,0,0,0,0\n0.5,1,0,0,0,0,0\n", "w.csv:1: not a number"),  # not a header: t is a number
    ("0,0,0,0,0,0,0\n0,1,0,0,0,0,0\n", "w.csv:2: time 0.0 does not increase"),
    ("t,fx,fy,fz,tx,ty,tz\n", "no wrench samples"),
    ("", "no wrench samples"),
]


@pytest.mark.parametrize(("content", "message"), BAD_CSV)
def test_bad_csv_files_get_clear_errors(tmp_path: Path, content: str, message: str) -> None:
    (tmp_path / "w.csv").write_text(content)
    with pytest.raises(ScenarioError) as err:
        read_wrench_csv(tmp_path / "w.csv")
    assert message in str(err.value)


@pytest.mark.parametrize(("content", "message"), BAD_CSV)
def test_the_spec_checks_reject_every_file_the_run_rejects(
    tmp_path: Path, content: str, message: str
) -> None:
    """``vkc validate`` and ``vkc run`` load a spec the same way, and the spec's cross-checks
    read the file with the run's own reader: a bad file is a located spec issue."""
    (tmp_path / "w.csv").write_text(content)
    with pytest.raises(SpecError) as err:
        scenario("{type: csv, path: w.csv}", tmp_path)
    (issue,) = err.value.issues
    assert issue.path == "simulation.wrench.path" and message in issue.message
    assert issue.file.startswith("<--set")


def test_a_bad_csv_inside_a_sum_is_found(tmp_path: Path) -> None:
    (tmp_path / "w.csv").write_text("0,0,0,0,0,0,0\n1,1,0,0,0,0,0,0\n")
    with pytest.raises(SpecError) as err:
        scenario("{type: sum, parts: [{type: zero}, {type: csv, path: w.csv}]}", tmp_path)
    assert err.value.issues[0].path == "simulation.wrench.parts[1].path"
    assert "w.csv:2: expected 7 columns" in err.value.issues[0].message
