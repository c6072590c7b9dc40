"""A run that switches controller (spec ``phases:``, the paper's Fig. 4 design): one run, one
log, every phase built before the first tick, the state carried across, the switch on
``/events`` and in the plots, per-phase metrics, and located errors for bad phases."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vkctask.controller import Controller, State
from vkctask.errors import SpecError
from vkctask.log import LogReader
from vkctask.model import midpoint_frame
from vkctask.sim.runner import run_spec
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
SWITCH = ROOT / "specs" / "pr2_fig4_switch.yaml"
SHORT = ["simulation.duration=1.0", "phases[0].start=0.5"]


@pytest.fixture(scope="module")
def switched_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[LogReader, dict[str, float]]:
    out = tmp_path_factory.mktemp("phases") / "switch.mcap"
    result = run_spec(load_spec(SWITCH, overrides=SHORT), log_path=out)
    return LogReader(out), result.summary.metrics


def test_shipped_switch_spec_has_two_phases() -> None:
    spec = load_spec(SWITCH)
    assert [(n, s, p.controller.method) for n, s, p in spec.phase_specs()] == [
        ("vkc", 0.0, "vkc"),
        ("master_slave", 10.0, "master_slave"),
    ]


def test_every_phase_is_built_before_the_first_tick(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    calls: list[str] = []
    build, step = Controller.from_spec.__func__, Controller.step  # type: ignore[attr-defined]

    # (a writer forked from this process inherits the stand-in and builds its controllers
    # through it, with the writer's keywords: counted in the writer's memory, not here)
    def from_spec(cls: type[Controller], spec: object, **kw: object) -> Controller:
        calls.append("build")
        return build(cls, spec, **kw)

    def stepping(self: Controller, *a: object, **kw: object) -> object:
        calls.append("step")
        return step(self, *a, **kw)

    monkeypatch.setattr(Controller, "from_spec", classmethod(from_spec))
    monkeypatch.setattr(Controller, "step", stepping)
    spec = load_spec(SWITCH, overrides=["simulation.duration=0.02", "phases[0].start=0.01"])
    run_spec(spec, log_path=tmp_path / "build.mcap")
    assert calls[:2] == ["build", "build"] and "build" not in calls[2:]
    assert calls.count("step") == 4


def test_the_switch_is_an_event_and_the_controller_changes(
    switched_run: tuple[LogReader, dict[str, float]],
) -> None:
    log, _ = switched_run
    events = [(t, m["message"]) for t, m in log.messages("/events") if m["kind"] == "phase"]
    assert events == [
        (0.0, "phase vkc: vkc from t = 0 s"),
        (0.5, "phase master_slave: master_slave from t = 0.5 s"),
    ]
    stages = {t: {c["stage"] for c in m["constraints"]} for t, m in log.messages("/constraints")}
    assert stages[0.495] == {"qp1", "qp2"}
    assert stages[0.5] == {"qp"}
    # χ is logged while the VKC drives, not after (master-slave has no VKC)
    assert max(t for t, _ in log.messages("/vkc")) == pytest.approx(0.495)


def test_the_state_carries_across_the_switch(
    switched_run: tuple[LogReader, dict[str, float]],
) -> None:
    log, _ = switched_run
    t, q = log.series("/joint_states", lambda m: m["position"])
    _, qdot = log.series("/joint_states", lambda m: m["velocity"])
    k = int(np.searchsorted(t, 0.5))
    dt = t[1] - t[0]
    # the first master-slave tick starts where the last VKC tick's command took the robot
    step = q[k] - q[k - 1]
    step[2] = (step[2] + np.pi) % (2 * np.pi) - np.pi  # base_theta wraps
    assert np.allclose(step, qdot[k - 1] * dt, atol=1e-9)
    _, err = log.series("/metrics", lambda m: m["closed_loop_translation_error"])
    assert err.max() < 1e-3  # the grasp holds through the switch


def test_metrics_per_phase(switched_run: tuple[LogReader, dict[str, float]]) -> None:
    _, metrics = switched_run
    for phase in ("vkc", "master_slave"):
        assert f"phase.{phase}.dual_arm_manipulability.cv" in metrics
        assert f"phase.{phase}.closed_loop.translation_error.max" in metrics
    vkc_final = metrics["phase.vkc.dual_arm_manipulability.final"]
    assert metrics["phase.master_slave.dual_arm_manipulability.max"] > 0
    assert metrics["dual_arm_manipulability.max"] >= vkc_final
    # later phases' constraints are summarised under their phase's name
    assert "constraint.master_slave.closed_loop.max_violation" in metrics
    assert "constraint.closed_loop.max_violation" in metrics


def test_back_to_the_vkc_re_anchors_it_at_the_tools_midpoint() -> None:
    """After a phase without a VKC, the VKC starts again where F_v would start a run."""
    c = Controller.from_spec(load_spec(ROOT / "specs" / "pr2_fig4_vkc.yaml"))
    s0 = c.initial_state()
    q = s0.q.copy()
    q[c.robot.arms[0].index] += 0.05  # the arms moved while master-slave drove
    q[c.robot.arms[1].index] -= 0.03
    state = c.continue_from(State(q, None))
    assert state.chi is not None and c.chain is not None
    kin = c.model.forward(q)
    g1 = kin.relative_pose(c.robot.arms[0].tip, c.robot.torso)
    g2 = kin.relative_pose(c.robot.arms[1].tip, c.robot.torso)
    assert np.allclose(c.chain.pose(state.chi), midpoint_frame(g1, g2), atol=1e-12)
    # a VKC state carries across unchanged; a controller without a VKC drops it
    kept = c.continue_from(s0)
    assert kept.chi is s0.chi
    ms = Controller.from_spec(load_spec(ROOT / "specs" / "pr2_fig4_master_slave.yaml"))
    assert ms.continue_from(s0).chi is None


def test_plots_mark_the_switch(switched_run: tuple[LogReader, dict[str, float]]) -> None:
    from vkctask.plot.data import make_runs
    from vkctask.plot.render import build_figures

    log, _ = switched_run
    figures, errors, _ = build_figures(make_runs([log]), ["fig4", "fig3"])
    assert not errors
    for fig in figures.values():  # every axis of fig3 and fig4 is a time axis
        for ax in fig.axes:
            xs = [list(line.get_xdata()) for line in ax.get_lines()]
            assert [0.5, 0.5] in xs, f"{ax.get_title()} does not show the switch"


@pytest.mark.parametrize(
    ("override", "where", "says"),
    [
        ("phases[0].start=25", "phases[0].start", "before the end of the run"),
        ("phases[0].controller.rate_hz=100", "phases[0].controller.rate_hz", "control rate"),
        (
            "phases[0].controller.stages[0].constraints[1].type=coordination",
            "phases[0].controller.stages[0].constraints[1]",
            "only for stage 2 of method vkc",
        ),
    ],
)
def test_bad_phases_are_located(override: str, where: str, says: str) -> None:
    with pytest.raises(SpecError) as info:
        load_spec(SWITCH, overrides=[override])
    issues = [(i.path, i.message) for i in info.value.issues]
    assert any(p == where and says in m for p, m in issues), issues


def test_a_later_phase_named_like_the_first_renames_the_first() -> None:
    spec = load_spec(SWITCH, overrides=["phases[0].name=vkc"])
    assert [name for name, _, _ in spec.phase_specs()] == ["vkc_0", "vkc"]


def test_phases_must_start_in_order() -> None:
    extra = (
        "phases=[{start: 10, controller: {method: naive, stages: [{name: a, constraints: "
        "[{type: admittance, damping: [20, 20, 20, 5, 5, 5], slack_weight: 1000}]}]}}, "
        "{start: 5, controller: {method: naive, stages: [{name: b, constraints: "
        "[{type: admittance, damping: [20, 20, 20, 5, 5, 5], slack_weight: 1000}]}]}}]"
    )
    with pytest.raises(SpecError) as info:
        load_spec(SWITCH, overrides=[extra])
    issues = [(i.path, i.message) for i in info.value.issues]
    assert any(p == "phases[1].start" and "after the previous" in m for p, m in issues), issues
    assert any(p == "phases[1].name" and "duplicate phase name" in m for p, m in issues), issues
