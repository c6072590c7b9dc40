"""Plot library: figure content (titles, units, line data), missing channels, compare mode."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import MakeLog
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from vkctask.errors import LogError, VkcError
from vkctask.log import LogReader
from vkctask.plot import build_figures, make_runs, plot_log


def _build(paths: list[Path], name: str) -> tuple[Figure, list[str]]:
    figures, errors, warnings = build_figures(make_runs([LogReader(p) for p in paths]), [name])
    assert errors == {}, errors
    return figures[name], warnings.get(name, [])


def _axes(fig: Figure, title_part: str) -> Axes:
    found = [ax for ax in fig.axes if title_part in ax.get_title()]
    assert len(found) == 1, [ax.get_title() for ax in fig.axes]
    return found[0]


def _lines(ax: Axes) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {
        str(line.get_label()): (np.asarray(line.get_xdata()), np.asarray(line.get_ydata()))
        for line in ax.get_lines()
    }


def _assert_units(ax: Axes) -> None:
    assert "[" in ax.get_ylabel() and "]" in ax.get_ylabel(), ax.get_ylabel()


def test_fig4_panels_name_the_equations_and_plot_the_logged_values(make_log: MakeLog) -> None:
    path = make_log()
    fig, _ = _build([path], "fig4")
    reader = LogReader(path)
    msgs = reader.messages("/metrics")
    t = np.array([ti for ti, _ in msgs])
    left = _axes(fig, "Eq. (9)")
    right = _axes(fig, "Dual-arm manipulability, Eq. (12)")
    for ax in (left, right):
        _assert_units(ax)
        assert ax.get_xlabel() == "time [s]"
    lines = _lines(left)
    assert set(lines) == {"γ_m right", "γ_m left"}
    for arm in ("right", "left"):
        x, y = lines[f"γ_m {arm}"]
        np.testing.assert_array_equal(x, t)
        np.testing.assert_array_equal(y, [m["manipulability"][arm] for _, m in msgs])
    ((label, (x, y)),) = _lines(right).items()
    assert label.startswith("γ_dm (CV ")
    expected = [
        np.nan if m["dual_arm_manipulability"] is None else m["dual_arm_manipulability"]
        for _, m in msgs
    ]
    np.testing.assert_array_equal(y, expected)  # the NaN written at tick 5 stays a gap
    assert np.isnan(y[5])
    assert right.get_legend() is not None


def test_fig3_plots_both_twist_norms(make_log: MakeLog) -> None:
    path = make_log()
    fig, _ = _build([path], "fig3")
    msgs = LogReader(path).messages("/metrics")
    top = _axes(fig, "Fig. 3")
    _assert_units(top)
    lines = _lines(top)
    assert set(lines) == {"‖J q̇‖ right", "‖J q̇‖ left"}
    np.testing.assert_array_equal(
        lines["‖J q̇‖ left"][1], [m["twist_norm"]["left"] for _, m in msgs]
    )
    bottom = _axes(fig, "Eq. (8)")
    ((_, (_, y)),) = _lines(bottom).items()
    np.testing.assert_array_equal(y, [m["twist_difference_norm"] for _, m in msgs])


def test_fig5_stacks_chi_dot_slack_costs_height_and_obstacle(make_log: MakeLog) -> None:
    path = make_log()
    fig, warnings = _build([path], "fig5")
    assert warnings == []
    reader = LogReader(path)
    cons = reader.messages("/constraints")

    def by_name(name: str) -> list[dict[str, Any]]:
        return [next(c for c in m["constraints"] if c["name"] == name) for _, m in cons]

    chi = _axes(fig, "χ̇")
    vkc = reader.messages("/vkc")
    chi_lines = _lines(chi)
    assert list(chi_lines) == vkc[0][1]["name"]
    np.testing.assert_array_equal(chi_lines["vkc_y"][1], [m["velocity"][1] for _, m in vkc])

    slack = _axes(fig, "Slack costs")
    assert set(_lines(slack)) == {"qp1/obstacle", "qp2/height"}  # joint limits have no slack
    np.testing.assert_array_equal(
        _lines(slack)["qp1/obstacle"][1], [c["slack_cost"] for c in by_name("obstacle")]
    )

    height = _axes(fig, "Eq. (11)")
    assert "[m]" in height.get_ylabel()
    lines = _lines(height)
    np.testing.assert_array_equal(
        lines["qp2/height"][1], [c["value"][0] for c in by_name("height")]
    )
    np.testing.assert_array_equal(lines["bound ≤ γ_dh"][1], [-0.05] * len(cons))

    obstacle = _axes(fig, "Eq. (10)")
    assert "[m]" in obstacle.get_ylabel() and obstacle.get_xlabel() == "time [s]"
    np.testing.assert_array_equal(
        _lines(obstacle)["qp1/obstacle"][1], [c["value"][0] for c in by_name("obstacle")]
    )


def test_constraint_dashboard_has_one_panel_per_constraint(make_log: MakeLog) -> None:
    path = make_log()
    fig, _ = _build([path], "constraints")
    panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_title()]
    assert [ax.get_title().split(" ")[0] for ax in panels] == [
        "qp1/obstacle",
        "qp2/height",
        "qp2/joint_limits",
    ]
    obstacle = panels[0]
    assert "value ≥ bound" in obstacle.get_title() and "[m]" in obstacle.get_ylabel()
    assert any(isinstance(c, PolyCollection) for c in obstacle.collections)  # margin band
    joint = panels[2]
    values = [line for line in joint.get_lines() if line.get_linestyle() == "-"]
    assert len(values) == 2  # one line per component
    cons = LogReader(path).messages("/constraints")
    np.testing.assert_array_equal(
        values[1].get_ydata(), [m["constraints"][2]["value"][1] for _, m in cons]
    )
    twins = [ax for ax in fig.axes if ax.get_ylabel().startswith("slack ν")]
    assert len(twins) == 2  # obstacle and height have slacks


def test_closed_loop_and_solver_figures(make_log: MakeLog) -> None:
    path = make_log()
    reader = LogReader(path)
    fig, _ = _build([path], "closed_loop")
    top = _axes(fig, "translation")
    assert "Eqs. (2)-(3)" in top.get_title() and "[m]" in top.get_ylabel()
    np.testing.assert_array_equal(
        _lines(top)["translation"][1],
        [m["closed_loop_translation_error"] for _, m in reader.messages("/metrics")],
    )
    assert "[rad]" in _axes(fig, "rotation").get_ylabel()

    fig, _ = _build([path], "solver")
    over_time = _axes(fig, "over time")
    assert "[ms]" in over_time.get_ylabel()
    solver = reader.messages("/solver")
    np.testing.assert_allclose(
        _lines(over_time)["qp2"][1], [1e3 * m["stages"][1]["solve_time"] for _, m in solver]
    )
    hist = _axes(fig, "Distribution")
    assert hist.get_xlabel() == "solve time [ms]" and len(hist.patches) == 2
    assert hist.get_xscale() == "log" and hist.get_yscale() == "log"  # times span decades


def test_log_without_metrics_still_writes_fig5_and_reports_the_others(
    make_log: MakeLog, tmp_path: Path
) -> None:
    topics = ("/vkc", "/constraints", "/solver", "/joint_states")
    path = make_log("nometrics.mcap", topics=topics)
    result = plot_log(path, tmp_path / "out")
    assert set(result.written) == {"fig5", "constraints", "solver"}
    # By default what the log cannot support is skipped, with the reason, and is no error.
    assert set(result.skipped) == {"fig3", "fig4", "closed_loop", "scene", "physics"}
    assert not result.errors
    assert "scene needs /tf" in result.skipped.pop("scene")
    assert "physics needs /physics" in result.skipped.pop("physics")
    for message in result.skipped.values():
        assert "/metrics" in message and "nometrics.mcap" in message
    assert result.ok
    asked = plot_log(path, tmp_path / "out", figures=["fig3", "fig5"])
    assert set(asked.errors) == {"fig3"} and not asked.skipped and not asked.ok
    for files in result.written.values():
        assert all(p.is_file() and p.stat().st_size > 0 for p in files)
    assert result.written["fig5"] == [tmp_path / "out" / "nometrics_fig5.png"]


def test_fig5_without_height_or_obstacle_warns_and_still_draws(make_log: MakeLog) -> None:
    path = make_log(topics=("/vkc", "/constraints"), kinds=("joint_limits",))
    figures, errors, warnings = build_figures(make_runs([LogReader(path)]), ["fig5"])
    assert errors == {}
    assert warnings["fig5"] == [
        "no constraint with a slack in /constraints",
        "no constraint of kind 'height' in /constraints",
        "no constraint of kind 'obstacle' in /constraints",
    ]
    texts = [t.get_text() for t in _axes(figures["fig5"], "Eq. (11)").texts]
    assert texts == ["no constraint of kind 'height' in /constraints"]
    path2 = make_log("only_vkc.mcap", topics=("/vkc",))
    figures, errors, _ = build_figures(make_runs([LogReader(path2)]), ["fig5", "fig3"])
    assert set(errors) == {"fig5", "fig3"}
    assert "/constraints" in errors["fig5"]


def test_compare_mode_has_one_line_per_run_with_legend_labels(
    make_log: MakeLog, tmp_path: Path
) -> None:
    a = make_log("a.mcap", spec_name="pr2_fig4_vkc")
    b = make_log("b.mcap", spec_name="pr2_fig4_master_slave", phase=1.0)
    c = make_log("c_run.mcap", spec_name=None, phase=2.0)
    fig, _ = _build([a, b, c], "fig4")
    right = _axes(fig, "Eq. (12)")
    labels = [str(line.get_label()) for line in right.get_lines()]
    assert len(labels) == 3
    assert [lab.split(" (CV")[0] for lab in labels] == [
        "pr2_fig4_vkc",
        "pr2_fig4_master_slave",
        "c_run",
    ]
    legend = right.get_legend()
    assert legend is not None
    assert [t.get_text() for t in legend.get_texts()] == labels
    for line, path in zip(right.get_lines(), (a, b, c), strict=True):
        expected = LogReader(path).series("/metrics", lambda m: m["dual_arm_manipulability"])[1]
        np.testing.assert_array_equal(line.get_ydata(), expected)
    left_labels = [str(line.get_label()) for line in _axes(fig, "Eq. (9)").get_lines()]
    assert left_labels[:2] == ["pr2_fig4_vkc: γ_m right", "pr2_fig4_vkc: γ_m left"]
    # one colour per run
    colors = [line.get_color() for line in right.get_lines()]
    assert len(set(colors)) == 3

    fig5, _ = _build([a, b], "fig5")
    chi = _axes(fig5, "χ̇")
    assert [str(line.get_label()) for line in chi.get_lines()] == [
        "pr2_fig4_vkc: ‖χ̇‖",
        "pr2_fig4_master_slave: ‖χ̇‖",
    ]

    result = plot_log(
        a, tmp_path / "cmp", compare=[b], figures=["fig4", "solver"], formats=["svg", "pdf"]
    )
    assert result.ok
    assert sorted(p.name for files in result.written.values() for p in files) == [
        "a_compare_fig4.pdf",
        "a_compare_fig4.svg",
        "a_compare_solver.pdf",
        "a_compare_solver.svg",
    ]


def test_runs_of_one_spec_are_named_by_their_files(make_log: MakeLog, tmp_path: Path) -> None:
    a = make_log("a.mcap", spec_name="same")
    b = make_log("b.mcap", spec_name="same")
    assert [r.label for r in make_runs([LogReader(a), LogReader(b)])] == ["a", "b"]
    (tmp_path / "other").mkdir()
    c = make_log("other/a.mcap", spec_name="same")  # same stem too: the paths tell them apart
    assert [r.label for r in make_runs([LogReader(a), LogReader(c)])] == [str(a), str(c)]
    twice = make_runs([LogReader(a), LogReader(a)])
    assert [r.label for r in twice] == [str(a), f"{a} (2)"]


def test_truncated_log_is_plotted(make_log: MakeLog, tmp_path: Path) -> None:
    path = make_log(ticks=2000)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    reader = LogReader(cut)
    assert reader.truncated and 0 < reader.topics()["/metrics"] < 2000
    fig, _ = _build([cut], "fig4")
    ((_, (x, _)),) = _lines(_axes(fig, "Eq. (12)")).items()
    assert len(x) == reader.topics()["/metrics"]
    result = plot_log(cut, tmp_path / "cutplots", figures=["fig4", "fig5"])
    assert result.ok and set(result.written) == {"fig4", "fig5"}


def test_not_mcap_is_one_clear_error(tmp_path: Path) -> None:
    bogus = tmp_path / "bogus.mcap"
    bogus.write_text("not a log")
    with pytest.raises(LogError, match="not an MCAP file"):
        plot_log(bogus, tmp_path / "none")
    assert not (tmp_path / "none").exists()


def test_bad_figure_or_format_raise(make_log: MakeLog, tmp_path: Path) -> None:
    path = make_log()
    with pytest.raises(VkcError, match="unknown figure fig9"):
        plot_log(path, tmp_path, figures=["fig9"])
    with pytest.raises(VkcError, match="unknown format jpg"):
        plot_log(path, tmp_path, formats=["jpg"])
