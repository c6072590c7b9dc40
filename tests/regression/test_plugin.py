"""The pytest plugin, driven the way users drive it: ``pytest`` on a folder of spec files.

Each test writes specs (the twoarm robot, a fraction of a second simulated) into a fresh
folder and runs pytest on it in-process (pytester), or in a subprocess for pytest-xdist.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "robots" / "twoarm" / "twoarm.urdf"
BASE = (ROOT / "specs" / "twoarm_vkc.yaml").read_text(encoding="utf-8")

pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")

HOLDS = """\
expect:
  - {metric: fallbacks, max: 0}
  - {metric: closed_loop.translation_error.max, max: 1.0e-3}
  - {metric: constraint.closed_loop.violation.max, after: 0.1, max: 1.0e-2}
"""
BROKEN = """\
expect:
  - {metric: fallbacks, max: 0}
  - {metric: closed_loop.translation_error.max, after: 0.1, max: 1.0e-9}
"""


@pytest.fixture(scope="module", autouse=True)
def _imports_done_outside_pytester(tmp_path_factory: pytest.TempPathFactory) -> None:
    """pytester's in-process runs drop the modules an inner run imported, and importing a
    native extension a second time aborts the process: make one real run first, so that every
    lazy import (cvxpy, yourdfpy, ...) happens out here."""
    from vkctask.expect import check_log
    from vkctask.sim import run_spec
    from vkctask.spec import load_spec

    spec = write_spec(tmp_path_factory.mktemp("warm"), "warm", HOLDS, duration=0.2)
    run = run_spec(load_spec(spec), log_path=spec.with_suffix(".mcap"), expect=False)
    check_log(run.log_path, load_spec(spec))


def write_spec(folder: Path, name: str, claims: str, *, duration: float = 0.3) -> Path:
    """The shipped twoarm spec as ``name``, simulating ``duration`` s, with ``claims``."""
    text = BASE.replace("../robots/twoarm/twoarm.urdf", str(URDF))
    text = text.replace("name: twoarm_vkc", f"name: {name}")
    text = text.replace("duration: 5.0", f"duration: {duration}")
    head = text.split("\nexpect:")[0].split("\nbaseline:")[0]
    path = folder / f"{name}.yaml"
    path.write_text(head.rstrip("\n") + "\n" + claims, encoding="utf-8")
    return path


def test_a_spec_whose_claims_hold_passes_and_reports_each_claim(pytester: pytest.Pytester) -> None:
    write_spec(pytester.path, "holds", HOLDS)
    (pytester.path / "notes.yaml").write_text("version: 1\nexpect: []\n")  # no claims: not a test
    res = pytester.runpytest("-rP", "-p", "no:cacheprovider")
    res.assert_outcomes(passed=1)
    res.stdout.fnmatch_lines(
        [
            "*holds (holds.yaml): 0.3 s simulated*",
            "PASS fallbacks over the run: 0 (bound ≤ 0)",
            "PASS constraint.closed_loop.violation.max after 0.1 s: * (bound ≤ 0.01); "
            "worst sample * at t = *",
        ]
    )


def test_a_failing_claim_names_the_metric_the_value_the_bound_and_when(
    pytester: pytest.Pytester,
) -> None:
    write_spec(pytester.path, "broken", BROKEN)
    res = pytester.runpytest("-p", "no:cacheprovider")
    res.assert_outcomes(failed=1)
    res.stdout.fnmatch_lines(
        [
            "broken: 1 claim(s) failed: FAIL closed_loop.translation_error.max after 0.1 s: "
            "* > max 1e-09; worst sample * at t = 0.*",
            "PASS fallbacks over the run: 0 (bound ≤ 0)",
            "log: *broken.mcap (vkc check / vkc plot it)",
            "FAILED broken.yaml::broken - broken: 1 claim(s) failed*",
        ]
    )


def test_a_bad_expectation_is_rejected_at_collection_with_its_line(
    pytester: pytest.Pytester,
) -> None:
    claims = "expect:\n  - {metric: closed_loop.translaton_error.max, max: 1.0e-3}\n"
    path = write_spec(pytester.path, "typo", claims)
    res = pytester.runpytest("-p", "no:cacheprovider")
    res.assert_outcomes(errors=1)
    out = res.stdout.str()
    assert "invalid spec:" in out
    assert (
        f"{path}:63:14: expect[0].metric: unknown series `closed_loop.translaton_error`; "
        "did you mean `closed_loop.translation_error`?"
    ) in out


def test_baseline_drift_is_caught_and_only_an_explicit_update_rewrites_it(
    pytester: pytest.Pytester,
) -> None:
    write_spec(pytester.path, "based", HOLDS + "baseline: {file: baselines/based.json}\n")
    file = pytester.path / "baselines" / "based.json"
    missing = pytester.runpytest("-p", "no:cacheprovider")
    missing.assert_outcomes(failed=1)
    missing.stdout.fnmatch_lines(
        ["*baseline missing*", "*record it with pytest --vkc-update-baselines"]
    )
    assert not file.exists()

    record = pytester.runpytest("-p", "no:cacheprovider", "--vkc-update-baselines")
    record.assert_outcomes(passed=1)
    record.stdout.fnmatch_lines(["*vkctask baselines*", f"{file}: recorded for based (* metrics)"])
    data = json.loads(file.read_text())
    assert data["duration"] == 0.3 and data["spec_name"] == "based"

    pytester.runpytest("-p", "no:cacheprovider").assert_outcomes(passed=1)

    # Someone's change moves the run: the recorded mean of (9) no longer holds.
    data["metrics"]["manipulability.right.mean"] *= 1.001
    file.write_text(json.dumps(data))
    drift = pytester.runpytest("-p", "no:cacheprovider")
    drift.assert_outcomes(failed=1)
    drift.stdout.fnmatch_lines(
        ["*baseline drift*", "  manipulability.right.mean: * vs baseline * (|Δ| *"]
    )
    assert json.loads(file.read_text()) == data  # nothing rewrote it

    update = pytester.runpytest("-p", "no:cacheprovider", "--vkc-update-baselines")
    update.assert_outcomes(passed=1)
    update.stdout.fnmatch_lines(
        [
            f"{file}: rewritten for based, 1 change(s):",
            "  manipulability.right.mean: * vs baseline *",
        ]
    )
    assert json.loads(file.read_text())["metrics"]["manipulability.right.mean"] == pytest.approx(
        data["metrics"]["manipulability.right.mean"] / 1.001, rel=1e-12
    )


def test_an_update_does_not_turn_a_failing_claim_green(pytester: pytest.Pytester) -> None:
    write_spec(pytester.path, "broken", BROKEN + "baseline: {file: b.json}\n")
    res = pytester.runpytest("-p", "no:cacheprovider", "--vkc-update-baselines")
    res.assert_outcomes(failed=1)
    assert (pytester.path / "b.json").exists()  # the baseline is recorded, the claim still fails


def test_duration_cap_select_by_name_and_slow_marker(pytester: pytest.Pytester) -> None:
    write_spec(pytester.path, "quick", HOLDS)
    late = "expect:\n  - {metric: closed_loop.translation_error.max, after: 0.4, max: 1.0e-3}\n"
    write_spec(pytester.path, "long", late, duration=12.0)
    res = pytester.runpytest("-p", "no:cacheprovider", "--vkc-duration", "0.3", "-rs")
    res.assert_outcomes(passed=1, skipped=1)  # `long`'s only claim starts after 0.3 s
    res.stdout.fnmatch_lines(
        ["*vkctask: spec runs capped at 0.3 s*", "SKIPPED*long: no claim can be evaluated*"]
    )
    pytester.runpytest("-p", "no:cacheprovider", "-k", "quick").assert_outcomes(passed=1)
    picked = pytester.runpytest("-p", "no:cacheprovider", "-m", "slow", "--collect-only", "-q")
    picked.stdout.fnmatch_lines(["long.yaml::long", "*1/2 tests collected (1 deselected)*"])
    bad = pytester.runpytest("-p", "no:cacheprovider", "--vkc-duration", "soon")
    assert bad.ret == pytest.ExitCode.USAGE_ERROR


def test_a_phase_beyond_the_capped_run_is_reported_not_reached(pytester: pytest.Pytester) -> None:
    path = write_spec(pytester.path, "phased", HOLDS, duration=1.0)
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    data["phases"] = [{"start": 0.5, "name": "later", "controller": data["controller"]}]
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    res = pytester.runpytest("-p", "no:cacheprovider", "--vkc-duration", "0.3", "-rP")
    res.assert_outcomes(passed=1)
    res.stdout.fnmatch_lines(
        [
            "NOT REACHED phase later (from t = 0.5 s): the run ends at 0.3 s",
            "*claims beyond the shortened runs*",
            "phased.yaml::phased: 3 partly evaluated, 1 phase(s) not reached",
        ]
    )


def test_parallel_runs_and_junit_xml_one_testcase_per_spec(pytester: pytest.Pytester) -> None:
    write_spec(pytester.path, "first", HOLDS)
    write_spec(pytester.path, "second", BROKEN)
    xml = pytester.path / "out.xml"
    res = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-n", "2", f"--junitxml={xml}")
    res.assert_outcomes(passed=1, failed=1)
    cases = {c.get("name"): c for c in ET.parse(xml).getroot().iter("testcase")}
    assert sorted(cases) == ["first", "second"]
    assert cases["second"].find("failure") is not None and cases["first"].find("failure") is None
    props = {p.get("name"): p.get("value") for p in cases["first"].iter("property")}
    assert props["expect[0]"].startswith("PASS fallbacks") and props["vkc_log"].endswith(".mcap")
