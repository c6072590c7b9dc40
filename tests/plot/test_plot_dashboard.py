"""The constraint dashboard on a real run: twist tasks split into linear and angular panels;
joint limits as each joint's position within its range (no panel where no limit exists)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vkctask.log import LogReader
from vkctask.model import RobotModel
from vkctask.plot import build_figures, make_runs
from vkctask.sim import run_spec
from vkctask.spec import load_spec

SPEC = Path(__file__).resolve().parents[2] / "specs" / "pr2_fig5.yaml"


@pytest.fixture(scope="module")
def fig5_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("dash") / "fig5.mcap"
    run_spec(load_spec(SPEC), log_path=path, duration=0.1)
    return path


def _dashboard(path: Path):
    figures, errors, warnings = build_figures(make_runs([LogReader(path)]), ["constraints"])
    assert errors == {} and "constraints" not in warnings
    return figures["constraints"]


def test_twist_tasks_get_one_panel_per_three_rows(fig5_log: Path) -> None:
    fig = _dashboard(fig5_log)
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible() and ax.get_title()]
    admittance = [t for t in titles if t.startswith("qp1/admittance")]
    assert admittance == [
        "qp1/admittance (admittance, linear, value = bound)",
        "qp1/admittance (admittance, angular, value = bound)",
    ]
    coordination = [t for t in titles if t.startswith("qp2/coordination")]
    assert [t.split(", ")[1] for t in coordination] == [
        "arm 1 linear",
        "arm 1 angular",
        "arm 2 linear",
        "arm 2 angular",
    ]
    (lin,) = [ax for ax in fig.axes if ax.get_title() == admittance[0]]
    assert lin.get_ylabel() == "value [m/s]"
    values = [line for line in lin.get_lines() if str(line.get_label()).startswith("value")]
    assert [str(v.get_label()) for v in values] == ["value x", "value y", "value z"]
    cons = LogReader(fig5_log).messages("/constraints")
    adm = [next(c for c in m["constraints"] if c["name"] == "admittance") for _, m in cons]
    np.testing.assert_array_equal(values[2].get_ydata(), [c["value"][2] for c in adm])


def test_joint_limits_show_each_joint_within_its_range(fig5_log: Path) -> None:
    fig = _dashboard(fig5_log)
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible() and ax.get_title()]
    # Stage 1 solves the planar base (no position limits; the torso is locked): no panel.
    assert not any(t.startswith("qp1/joint_limits") for t in titles)
    (ax,) = [a for a in fig.axes if a.get_title().startswith("qp2/joint_limits")]
    spec = load_spec(SPEC)
    model = RobotModel.from_urdf(spec.urdf_path, planar_base=True, locked=dict(spec.robot.locked))
    states = LogReader(fig5_log).messages("/joint_states")
    lines = {str(line.get_label()): line for line in ax.get_lines() if line.get_label()[0] != "_"}
    arm_joints = [
        n
        for n in model.joint_names
        if n[:2] in ("r_", "l_") and np.isfinite(model.lower[model.index(n)])
    ]
    assert sorted(lines) == sorted(arm_joints)  # continuous joints (no range) are left out
    for name in arm_joints:
        i = model.index(name)
        lo, hi = model.lower[i], model.upper[i]
        expected = [(m["position"][i] - lo) / (hi - lo) for _, m in states]
        np.testing.assert_allclose(lines[name].get_ydata(), expected, rtol=1e-12)
    limits = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert sorted(float(line.get_ydata()[0]) for line in limits) == [0.0, 1.0]
    assert len(ax.patches) == 2 * len(arm_joints)  # the margin band at both ends
