"""Engine selection and what a physics run leaves for the plots (no MuJoCo needed for the
first two; the physics figure is drawn from a real mujoco run when the extra is there)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from vkctask.controller import Controller
from vkctask.errors import EngineError
from vkctask.log import LogReader
from vkctask.plot import plot_log
from vkctask.sim import run_spec
from vkctask.sim.engines import KinematicEngine, make_engine
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[2] / "specs"


def test_kinematic_engine_is_the_default_and_integrates_exactly() -> None:
    spec = load_spec(SPECS / "twoarm_vkc.yaml")
    assert spec.simulation.engine == "kinematic"
    c = Controller.from_spec(spec)
    engine = make_engine(spec, c)
    assert isinstance(engine, KinematicEngine)
    state = engine.initial_state()
    wrench = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.1])
    assert engine.sense(wrench) is wrench  # perfect sensing
    cmd = c.step(state, wrench, 0.0)
    nxt = engine.advance(state, cmd, wrench)
    np.testing.assert_array_equal(nxt.q, c.integrate(state, cmd).q)
    assert engine.sample() is None


def test_missing_extra_is_one_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    spec = load_spec(SPECS / "twoarm_vkc.yaml", overrides=["simulation.engine=mujoco"])
    with pytest.raises(EngineError, match=r"pip install 'vkctask\[mujoco\]'"):
        make_engine(spec, Controller.from_spec(spec))


def test_kinematic_log_has_no_physics_and_plot_skips_that_figure(tmp_path: Path) -> None:
    spec = load_spec(SPECS / "twoarm_vkc.yaml")
    result = run_spec(spec, log_path=tmp_path / "k.mcap", duration=0.2)
    assert not LogReader(result.log_path).has_topic("/physics")
    plots = plot_log(result.log_path, tmp_path / "plots")
    assert plots.ok and "physics" not in plots.written
    assert "simulation.engine mujoco writes it" in plots.skipped["physics"]
    asked = plot_log(result.log_path, tmp_path / "plots", figures=["physics"])
    assert "physics needs /physics" in asked.errors["physics"]


def test_physics_figure_and_metrics_of_a_mujoco_run(tmp_path: Path) -> None:
    if os.environ.get("CI") != "true":
        pytest.importorskip("mujoco")
    spec = load_spec(
        SPECS / "pr2_fig4_vkc.yaml",
        overrides=["simulation.engine=mujoco", "simulation.duration=0.3"],
    )
    result = run_spec(spec, log_path=tmp_path / "m.mcap")
    m = result.summary.metrics
    for key in (
        "internal_force",
        "internal_torque",
        "sensing_error.force",
        "sensing_error.torque",
        "velocity_tracking_error",
    ):
        assert np.isfinite(m[f"{key}.max"]) and m[f"{key}.max"] >= m[f"{key}.min"] >= 0.0
    log = LogReader(result.log_path)
    assert log.metadata["vkctask"]["engine"] == "mujoco"
    phys = log.messages("/physics")
    assert len(phys) == 60
    _, first = phys[0]
    assert first["name"] == Controller.from_spec(spec).joint_names
    assert len(first["velocity_measured"]) == len(first["velocity_commanded"]) == 17
    # /joint_states carries the measured velocity, /wrench what the controller was told
    _, js = log.messages("/joint_states")[0]
    assert js["velocity"] == first["velocity_measured"]
    _, w = log.messages("/wrench")[0]
    assert w["force"] == first["sensed_force"]
    plots = plot_log(result.log_path, tmp_path / "plots", figures=["physics"])
    assert plots.ok, plots.errors
    assert plots.written["physics"][0].stat().st_size > 10_000
