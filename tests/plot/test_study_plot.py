"""Study plots: a metric against one axis, a line per value of another, a panel per third."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vkctask.errors import VkcError
from vkctask.plot.study import build_study_figure, plot_study, read_study, study_logs
from vkctask.study.summary import SummaryWriter, rewrite_in_order
from vkctask.study.worker import RunRecord, write_record

COLUMNS = ("method", "amplitude", "posture")


def _study(tmp_path: Path, name: str = "s", scale: float = 1.0) -> Path:
    """A study folder as `vkc sweep` writes it: 2 methods × 3 amplitudes × 2 postures × 2
    repeats, metric cv = scale · amplitude · (1 for vkc, 2 for ms) + repeat/10; one run failed."""
    out = tmp_path / name
    (out / "runs").mkdir(parents=True)
    labels = {"method": ["vkc", "ms"], "amplitude": ["3", "1", "2"], "posture": ["a", "b"]}
    meta = {"name": name, "columns": list(COLUMNS), "labels": labels, "metrics": ["cv"]}
    (out / "study.json").write_text(json.dumps(meta))
    records = []
    for m in labels["method"]:
        for a in labels["amplitude"]:
            for p in labels["posture"]:
                for r in (0, 1):
                    run = f"method={m}_amplitude={a}_posture={p}_r{r}"
                    cv = scale * float(a) * (1 if m == "vkc" else 2) + r / 10
                    failed = (m, a, p, r) == ("ms", "2", "b", 1)
                    rec = RunRecord(
                        index=len(records),
                        name=run,
                        cells={"method": m, "amplitude": a, "posture": p},
                        repeat=r,
                        seed=r,
                        status="error" if failed else "ok",
                        error="boom" if failed else "",
                        wall_time=1.0,
                        spec_hash="h",
                        log=f"runs/{run}.mcap",
                        metrics={} if failed else {"cv": cv, "other": -cv},
                    )
                    write_record(out / "runs" / f"{run}.json", rec)
                    (out / "runs" / f"{run}.mcap").write_bytes(b"")
                    records.append(rec)
    SummaryWriter(out / "summary.csv", COLUMNS, ["cv"]).close()
    rewrite_in_order(out / "summary.csv", COLUMNS, ["cv"], records)
    return out


def test_lines_per_method_panels_per_posture_and_repeat_bands(tmp_path: Path) -> None:
    study = read_study(_study(tmp_path))
    assert study.unfinished == 1 and len(study.rows) == 23
    fig = build_study_figure([study], "cv", "amplitude", "method", ["posture"], {})
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in axes] == ["posture=a", "posture=b"]
    lines = {ln.get_label(): ln for ln in axes[0].get_lines()}
    assert set(lines) == {"method=vkc", "method=ms"}
    # Numeric x: amplitudes sorted, the mean of the two repeats (0 and 0.1 added).
    x, y = lines["method=ms"].get_data()
    assert list(x) == [1.0, 2.0, 3.0]
    np.testing.assert_allclose(y, [2.05, 4.05, 6.05])
    # The band spans the repeats; in panel b the failed ms run leaves one repeat at amplitude 2.
    assert len(axes[0].collections) == 2
    _, yb = {ln.get_label(): ln for ln in axes[1].get_lines()}["method=ms"].get_data()
    np.testing.assert_allclose(yb, [2.05, 4.0, 6.05])


def test_plot_study_writes_a_figure_per_metric_and_reads_untabulated_ones(tmp_path: Path) -> None:
    out = tmp_path / "figs"
    result = plot_study(_study(tmp_path), out, metrics=["cv", "other", "nope"], x="amplitude")
    assert sorted(result.written) == ["cv", "other"]
    assert all(p.is_file() and p.stat().st_size > 0 for ps in result.written.values() for p in ps)
    assert "nope" in result.errors
    assert "1 unfinished run(s) left out" in result.warnings["cv"][0]


def test_where_fixes_an_axis_and_compare_overlays_another_study(tmp_path: Path) -> None:
    a, b = _study(tmp_path, "a"), _study(tmp_path, "b", scale=3.0)
    study_a, study_b = read_study(a), read_study(b)
    fig = build_study_figure([study_a, study_b], "cv", "amplitude", "method", [], {"posture": "a"})
    labels = sorted(ln.get_label() for ln in fig.axes[0].get_lines())
    assert labels == ["a: method=ms", "a: method=vkc", "b: method=ms", "b: method=vkc"]
    line = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}["b: method=vkc"]
    np.testing.assert_allclose(line.get_ydata(), [3.05, 6.05, 9.05])
    assert line.get_linestyle() == "--"
    result = plot_study(a, tmp_path / "f", where={"posture": "a"}, compare=[b])
    assert result.ok and list(result.written) == ["cv"]


def test_errors_name_the_folder_and_the_axes(tmp_path: Path) -> None:
    with pytest.raises(VkcError, match="not a study folder"):
        plot_study(tmp_path)
    with pytest.raises(VkcError, match=r"no axis `speed` \(its axes: method, amplitude, posture\)"):
        plot_study(_study(tmp_path), x="speed")


def test_study_logs_lists_finished_runs_in_table_order(tmp_path: Path) -> None:
    logs = study_logs(_study(tmp_path))
    assert len(logs) == 23
    assert logs[0].name == "method=vkc_amplitude=3_posture=a_r0.mcap"
