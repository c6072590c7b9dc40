"""Graceful degradation: the closed-loop feedback is saturated so that a large grasp error
cannot make stage 2 infeasible by itself; ``controller.on_infeasible: relax`` re-solves an
infeasible stage with its hard rows as heavily weighted slack and marks the tick degraded
(command, log, summary); ``stop`` keeps the safe command. Reports carry slack in the shape
of their values, and none for hard rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vkctask.constraints.closed_loop import SATURATION_FRACTION, ClosedLoop
from vkctask.controller import Controller, State
from vkctask.log import LogReader
from vkctask.metrics import closed_loop_error
from vkctask.sim import run_spec
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[1] / "specs"
#: Stage 2 of twoarm_vkc with a hard coordination (8): its 4-DOF arms cannot satisfy it.
INFEASIBLE = "controller.stages[1].constraints[0]={type: coordination, gain: 1.0}"


def _off_the_grasp(gain: float) -> tuple[Controller, State, ClosedLoop]:
    spec = load_spec(
        SPECS / "pr2_fig5.yaml", overrides=[f"controller.stages[1].constraints[1].gain={gain}"]
    )
    c = Controller.from_spec(spec)
    s = c.initial_state()
    q = s.q.copy()
    for joint in ("r_shoulder_pan_joint", "r_elbow_flex_joint"):
        q[c.model.index(joint)] += 0.3  # the right tool 0.1 m and more off the grasp
    (cl,) = [k for st in c.stages for k in st.constraints if isinstance(k, ClosedLoop)]
    return c, State(q, s.chi), cl


def test_saturated_feedback_keeps_stage_2_feasible_far_from_the_grasp() -> None:
    c, state, cl = _off_the_grasp(gain=20.0)
    cl.saturate = False  # the feedback as printed: −k e
    assert c.step(state, np.zeros(6), 0.0).reason == "stage qp2: infeasible"
    cl.saturate = True
    cmd = c.step(state, np.zeros(6), 0.0)
    assert cmd.ok and 0.0 < cl.last_scale < 1.0
    # The least-norm joint motion of the scaled feedback is within the share of the limits.
    vmax = np.asarray(c.model.velocity_limit)[cl.support] * SATURATION_FRACTION
    a = cl.block.A
    qstar = a.T @ np.linalg.solve(a @ a.T, cl.block.b)
    assert np.all(np.abs(qstar) <= vmax * (1 + 1e-9))
    assert np.isclose(np.max(np.abs(qstar) / vmax), 1.0)


def test_the_saturated_loop_closes_the_grasp_again() -> None:
    c, state, cl = _off_the_grasp(gain=20.0)
    ref = c.grasp.relative
    errors = []
    for k in range(400):
        ctx = c.context(state, np.zeros(6), k * c.dt)
        errors.append(closed_loop_error(ctx.arm_pose(0), ctx.arm_pose(1), ref)[0])
        cmd = c.step(state, np.zeros(6), k * c.dt)
        assert cmd.ok, cmd.reason
        state = c.integrate(state, cmd)
    assert errors[0] > 0.1 and errors[-1] < 1e-3 and cl.last_scale == 1.0


def test_unsaturated_small_errors_are_untouched() -> None:
    c, _, cl = _off_the_grasp(gain=1.0)
    cmd = c.step(c.initial_state(), np.zeros(6), 0.0)
    assert cmd.ok and cl.last_scale == 1.0
    assert c.last_context is not None
    dt, eps, _ = cl.errors(c.last_context)
    # −k e, as printed (unscaled: last_scale is exactly 1), to rounding: the native fill
    # (vkctask/native/rows.c) composes g_e1e2 from the torso-frame tool poses itself
    np.testing.assert_allclose(cl.block.b, -cl.gain * np.concatenate([dt, eps]), atol=1e-15)


def test_stop_gives_the_safe_command_relax_a_degraded_one() -> None:
    stop = Controller.from_spec(load_spec(SPECS / "twoarm_vkc.yaml", overrides=[INFEASIBLE]))
    relax = Controller.from_spec(
        load_spec(
            SPECS / "twoarm_vkc.yaml", overrides=[INFEASIBLE, "controller.on_infeasible=relax"]
        )
    )
    wrench = np.array([0.0, 2.0, 0.0, 0.0, 0.0, 0.5])
    a = stop.step(stop.initial_state(), wrench, 0.0)
    assert a.fallback and not a.degraded and not a.qdot.any()
    b = relax.step(relax.initial_state(), wrench, 0.0)
    assert b.ok and b.degraded and np.all(np.isfinite(b.qdot)) and b.qdot.any()
    assert a.reason is not None and a.reason.startswith("stage qp2: ")
    assert b.reason is not None and b.reason.startswith(a.reason + "; relaxed, hard rows as")
    assert b.diagnosis and b.diagnosis[0][0] == "coordination"
    # Stage 1 is not relaxed and not changed: stage 2 relaxes only its own rows.
    ok = Controller.from_spec(load_spec(SPECS / "twoarm_vkc.yaml"))
    first = ok.step(ok.initial_state(), wrench, 0.0)
    np.testing.assert_allclose(b.chi_dot, first.chi_dot, atol=1e-9)
    # The relaxed solution still minimises the coordination residual: heavily weighted.
    cons = {r.name: r for r in b.constraints}
    assert cons["coordination"].violation < 1.0


def test_relax_marks_degraded_ticks_in_the_log_and_the_summary(tmp_path: Path) -> None:
    spec = load_spec(
        SPECS / "twoarm_vkc.yaml", overrides=[INFEASIBLE, "controller.on_infeasible=relax"]
    )
    res = run_spec(spec, log_path=tmp_path / "r.mcap", duration=0.2)
    s = res.summary
    assert s.fallbacks == 0 and s.degraded == s.ticks == 40
    assert s.first_degraded is not None and "relaxed" in s.first_degraded
    log = LogReader(tmp_path / "r.mcap")
    events = log.messages("/events")
    assert len(events) == 40 and all(m["kind"] == "degraded" for _, m in events)
    for _, m in log.messages("/joint_states"):
        assert np.all(np.isfinite(m["position"]))


def test_reported_slack_has_the_shape_of_the_value_and_hard_rows_have_none() -> None:
    c = Controller.from_spec(load_spec(SPECS / "pr2_fig5.yaml"))
    cmd = c.step(c.initial_state(), np.array([0.0, 2.0, 2.0, 1.0, 0.0, 0.0]), 0.0)
    by = {r.name: r for r in cmd.constraints}
    twist = by["velocity_limits.base_twist"]
    assert len(twist.value) == 2 and twist.slack == []  # hard: no slack variable
    assert by["closed_loop"].slack == []  # hard in pr2_fig5
    for name in ("admittance", "coordination", "height", "obstacle"):
        r = by[name]
        assert len(r.slack) == len(r.value), name


def test_a_soft_closed_loop_reports_one_slack_per_value() -> None:
    c = Controller.from_spec(load_spec(SPECS / "twoarm_vkc.yaml"))  # closed_loop is soft here
    cmd = c.step(c.initial_state(), np.array([0.0, 2.0, 0.0, 0.0, 0.0, 0.5]), 0.0)
    r = next(r for r in cmd.constraints if r.name == "closed_loop")
    assert len(r.value) == len(r.slack) == 2
    assert r.slack_cost == pytest.approx(1000 * (r.slack[0] ** 2 + r.slack[1] ** 2))
