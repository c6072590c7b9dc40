"""docs/results.md is generated from a study, and says what the study's numbers say.

The shipped study (``studies/paper_evidence.yaml``) is run shortened here (1.2 s per run, a
wrench of 2 Hz so that the per-period metrics have two periods, one amplitude pair and one
posture, the switch at 0.6 s), the page is generated from it, and every number and verdict
on the page is checked against the runs' metrics files: a generator that printed anything
else, or the same page whatever the numbers, fails here.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import pytest

from vkctask.plot.results import compare, fmt, read_evidence, write_results
from vkctask.study import CliOptions, load_study, make_executor, plan_study, run_study

ROOT = Path(__file__).resolve().parents[2]
READINGS = ("vkc", "ms", "ms_hard", "strict", "switch10")


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("paper_evidence")
    options = CliOptions(
        sets=["simulation.duration=1.2", "simulation.wrench.frequency=[2, 2, 2, 2, 2, 2]"]
    )
    plan = plan_study(load_study(ROOT / "studies/paper_evidence.yaml", options), out)
    kept = []
    for t in plan.tasks:
        cells = dict(t.cells)
        if not cells.get("reading"):  # the Fig. 5 combination
            kept.append(t)
        elif (
            cells["reading"] in READINGS
            and cells["amplitude"] in ("1", "3")
            and cells["posture"] == "home"
        ):
            extra = ("phases[0].start=0.6",) if cells["reading"] == "switch10" else ()
            kept.append(replace(t, overrides=(*t.overrides, *extra)))
    plan = replace(plan, tasks=tuple(replace(t, index=i) for i, t in enumerate(kept)))
    assert len(plan.tasks) == 2 * len(READINGS) + 1
    run_study(plan, make_executor("local", workers=2))
    return out


def _record(sweep: Path, name: str) -> dict:
    return json.loads((sweep / "runs" / f"{name}.json").read_text())


def test_the_page_prints_each_runs_numbers_beside_its_hash(sweep: Path, tmp_path: Path) -> None:
    page = write_results(sweep, tmp_path / "results.md")
    text = page.read_text()
    ev = read_evidence(sweep)
    assert len(ev.runs) == 2 * len(READINGS) + 1, ev.unfinished
    for run in ev.runs:
        assert f"`{run.short}`" in text, run.name
    # one table row per condition: `| 1 | home | <vkc> | <vkc_w10>...`; check every cell
    for key in ("dual_arm_manipulability.cv", "twist_difference_norm.mean"):
        for amp in ("1", "3"):
            for reading in ("vkc", "ms", "strict"):
                run = ev.find(reading=reading, amplitude=amp, posture="home")
                assert run is not None
                rec = _record(sweep, run.name)
                assert rec["spec_hash"].startswith(run.short)
                want = f"{fmt(rec['metrics'][key])} `{run.short}`"
                assert want in text, (key, amp, reading, want)
    for name in ("fig4_cv.png", "fig4_series.png", "fig3_twists.png", "switch.png"):
        assert (tmp_path / "results" / name).stat().st_size > 1000, name
    # the switch run has both phases' per-period CV
    sw = ev.find(reading="switch10", amplitude="1", posture="home")
    assert sw is not None
    assert fmt(sw.metric("phase.vkc.dual_arm_manipulability.period_cv.mean")) != "n/a"
    assert fmt(sw.metric("phase.master_slave.dual_arm_manipulability.period_cv.mean")) != "n/a"
    assert "## Fig. 5" in text and "## Fig. 4" in text and "## Fig. 3" in text


def test_the_verdicts_follow_the_numbers(sweep: Path, tmp_path: Path) -> None:
    ev = read_evidence(sweep)
    key = "dual_arm_manipulability.cv"
    want = sum(
        1
        for amp in ("1", "3")
        if (a := ev.find(reading="vkc", amplitude=amp, posture="home"))
        and (b := ev.find(reading="ms", amplitude=amp, posture="home"))
        and a.metric(key) < b.metric(key)
    )
    c = compare(ev, "vkc", "ms", key)
    assert (c.agree, c.n) == (want, 2)
    text = write_results(sweep, tmp_path / "a.md").read_text()
    line = re.search(rf"`vkc` vs `ms` on `{re.escape(key)}` — in (\d) of (\d)", text)
    assert line is not None and (int(line[1]), int(line[2])) == (want, 2)
    # make VKC's CV the worst in every condition: the verdict must turn to "does not hold"
    copy = tmp_path / "copy"
    copy.mkdir()
    for f in ("study.json", "summary.csv"):
        (copy / f).write_bytes((sweep / f).read_bytes())
    (copy / "runs").mkdir()
    for f in (sweep / "runs").iterdir():
        data = f.read_bytes()
        if f.suffix == ".json":
            rec = json.loads(data)
            if rec["cells"].get("reading") == "vkc":
                rec["metrics"][key] = 1e3
            data = json.dumps(rec).encode()
        (copy / "runs" / f.name).write_bytes(data)
    text2 = write_results(copy, tmp_path / "b.md").read_text()
    assert f"`vkc` vs `ms` on `{key}` — in 0 of 2 conditions" in text2
    line2 = next(x for x in text2.splitlines() if f"`vkc` vs `ms` on `{key}` —" in x)
    assert line2.endswith("**does not hold**")
