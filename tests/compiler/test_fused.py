"""The fused tick (vkctask/native/tick.c, vkctask/compiler/fused.py) against the unfused one.

A fused tick makes the unfused native tick's kernel calls from C, in the same order with the
same arguments, so its command must equal the unfused tick's bit for bit: the same
velocities, stage statuses and iterations, the same solver arrays and the same constraint
reports, tick after tick of a closed loop (the solvers' warm starts included), at drawn
grasp states, with gains changed between ticks. Where it hands a stage back to Python (a
kernel declines, a solve fails, an input is not finite) the outcome must again be the
unfused tick's: the same safe command, reason and diagnosis.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.constraints.conftest import SPECS, grasp_state
from vkctask import native
from vkctask.compiler import fused
from vkctask.controller import Command, Controller, State
from vkctask.sim.scenario import wrench_scenario
from vkctask.spec import load_spec

#: Specs whose every tick fuses.
FUSED = ["pr2_fig5", "twoarm_vkc", "pr2_link_distance", "pr2_fig4_vkc"]


def _build(name: str) -> Controller:
    return Controller.from_spec(load_spec(SPECS / f"{name}.yaml"))


def _need_kernel() -> None:
    if native.mode() == "off" or native.load("tick") is None:  # never under CI (require)
        pytest.skip(f"no compiled tick kernel: {[s.format() for s in native.status()]}")


@cache
def _pair(name: str) -> tuple[Controller, Controller]:
    """A fused controller and an unfused twin (its plan dropped), of the same history
    (shared by the tests that step both alike and change nothing)."""
    return _fresh_pair(name)


def _fresh_pair(name: str) -> tuple[Controller, Controller]:
    _need_kernel()
    a, b = _build(name), _build(name)
    assert a._fused is not None, f"{name}: every piece of its tick is native, it must fuse"
    b._fused = None
    return a, b


def _same(a: Command, b: Command) -> None:
    assert a.fallback == b.fallback and a.degraded == b.degraded
    assert a.reason == b.reason and a.diagnosis == b.diagnosis
    assert np.array_equal(a.qdot, b.qdot) and np.array_equal(a.chi_dot, b.chi_dot)
    assert [(s.name, s.ok, s.status, s.iterations) for s in a.stages] == [
        (s.name, s.ok, s.status, s.iterations) for s in b.stages
    ]


def _same_tick(ca: Controller, cb: Controller, a: Command, b: Command) -> None:
    _same(a, b)
    for sa, sb in zip(ca.stages, cb.stages, strict=True):
        assert np.array_equal(sa.qp._buf, sb.qp._buf, equal_nan=True)
    if not a.fallback:
        ra, rb = ca.last_reports(), cb.last_reports()
        assert [r.value for r in ra] == [r.value for r in rb]
        assert [(r.slack, r.active, r.bound) for r in ra] == [
            (r.slack, r.active, r.bound) for r in rb
        ]
        ga = [getattr(o, "gamma", None) for s in ca.stages for o in s.objectives]
        gb = [getattr(o, "gamma", None) for s in cb.stages for o in s.objectives]
        assert ga == gb


@pytest.mark.parametrize("name", FUSED)
def test_a_closed_loop_is_the_same_fused_and_unfused(name: str) -> None:
    ca, cb = _build(name), _build(name)
    _need_kernel()
    assert ca._fused is not None
    cb._fused = None
    spec = load_spec(SPECS / f"{name}.yaml")
    scen = wrench_scenario(spec, ca.dt, 120 * ca.dt)
    sa, sb = ca.initial_state(), cb.initial_state()
    for k in range(120):
        w = scen.at_tick(k)
        a = ca.step(sa, w, k * ca.dt, report=k % 7 == 0)
        b = cb.step(sb, w, k * cb.dt, report=k % 7 == 0)
        _same_tick(ca, cb, a, b)
        assert [r.value for r in a.constraints] == [r.value for r in b.constraints]
        sa, sb = ca.integrate(sa, a), cb.integrate(sb, b)
        assert np.array_equal(sa.q, sb.q)


@pytest.mark.parametrize("name", FUSED)
@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=6, deadline=None)
def test_drawn_grasp_states_are_the_same_fused_and_unfused(name: str, seed: int) -> None:
    ca, cb = _pair(name)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        state = grasp_state(ca, rng)
        w = rng.uniform(-5, 5, 6)
        t = float(rng.uniform(0, 10))
        _same_tick(ca, cb, ca.step(state, w, t), cb.step(state, w, t))


def test_gains_and_weights_changed_between_ticks_reach_the_fused_tick() -> None:
    ca, cb = _fresh_pair("pr2_fig5")
    rng = np.random.default_rng(3)
    state = grasp_state(ca, rng)
    w = rng.uniform(-5, 5, 6)
    for gain, weight, saturate in ((0.5, 2.0, False), (3.0, 0.1, True), (1.0, 1.0, True)):
        for c in (ca, cb):
            for stage in c.stages:
                for con in stage.constraints:
                    if hasattr(con, "gain"):
                        con.gain = gain
                    if hasattr(con, "saturate"):
                        con.saturate = saturate
                for obj in stage.objectives:
                    if type(obj).__name__ == "Manipulability":
                        obj.weight = weight
                for bc in stage.bounds:
                    if hasattr(bc, "gain"):
                        bc.gain = gain
        a, b = ca.step(state, w, 0.3), cb.step(state, w, 0.3)
        _same_tick(ca, cb, a, b)
    fz = ca._fused
    assert fz is not None and 1.0 in fz.scalars.tolist()  # the last gains were read


@pytest.mark.parametrize(
    ("what", "reason"),
    [
        ("wrench nan", "non-finite or malformed wrench"),
        ("wrench inf", "non-finite or malformed wrench"),
        ("wrench shape", "non-finite or malformed wrench"),
        ("q nan", "non-finite joint positions"),
        ("chi nan", "stage qp1: non-finite input"),
    ],
)
def test_bad_inputs_give_the_unfused_safe_command(what: str, reason: str) -> None:
    ca, cb = _pair("pr2_fig5")
    state = grasp_state(ca, np.random.default_rng(5))
    w = np.ones(6)
    q = state.q.copy()
    chi = state.chi
    if what == "wrench nan":
        w[2] = np.nan
    elif what == "wrench inf":
        w[4] = -np.inf
    elif what == "wrench shape":
        w = np.ones(5)
    elif what == "q nan":
        q[4] = np.nan
    else:
        assert chi is not None
        pos = chi.positions.copy()
        pos[0] = np.nan
        chi = type(chi)(pos, chi.rotations)
    bad = State(q, chi)
    a, b = ca.step(bad, w, 0.0), cb.step(bad, w, 0.0)
    assert a.fallback and a.reason is not None and a.reason.startswith(reason)
    _same(a, b)
    assert not np.isnan(a.qdot).any() and not np.isnan(a.chi_dot).any()
    # the next good tick is the unfused one's again (the failed stage restarts cold on both)
    _same_tick(ca, cb, ca.step(state, np.ones(6), 0.1), cb.step(state, np.ones(6), 0.1))


def test_a_declined_stage_is_finished_by_the_python_path() -> None:
    # pr2_fig4_vkc's coordination (stage 2) has a gain; without its pose-error function the
    # op declines (as a kernel returning non-zero does), so tick_run hands stage 2 back after
    # solving stage 1 and Controller._solve finishes the tick
    ca, cb = _fresh_pair("pr2_fig4_vkc")
    fz = ca._fused
    assert fz is not None
    (op,) = [o for o in fz._op_arr if o.kind == fused.OP_COORDINATION]
    fn2, op.fn2 = op.fn2, None
    state = grasp_state(ca, np.random.default_rng(9))
    try:
        for k in range(4):
            t = 0.1 * k
            a, b = ca.step(state, np.zeros(6), t), cb.step(state, np.zeros(6), t)
            _same_tick(ca, cb, a, b)
        buf = fz.kin.prepare(state.chi)
        assert fz.run(state.q, np.zeros(6), 0.0, buf) == 3 + 2 * 1  # stage 2 handed back
        cb.step(state, np.zeros(6), 0.0)  # the twin's stages solved too (the same warm start)
    finally:
        op.fn2 = fn2
    a, b = ca.step(state, np.zeros(6), 0.5), cb.step(state, np.zeros(6), 0.5)
    assert fz.run(state.q, np.zeros(6), 0.0, fz.kin.prepare(state.chi)) == fused.OK
    cb.step(state, np.zeros(6), 0.0)
    _same_tick(ca, cb, ca.step(state, np.zeros(6), 0.6), cb.step(state, np.zeros(6), 0.6))


@pytest.mark.parametrize("on_infeasible", ["stop", "relax"])
def test_an_infeasible_stage_is_diagnosed_or_relaxed_as_unfused(on_infeasible: str) -> None:
    # the closed loop's feedback unsaturated with a large gain, far off the grasp: stage 2 is
    # infeasible (tests/test_degradation.py); tick_run hands it back after its failed solve
    _need_kernel()
    spec = load_spec(
        SPECS / "pr2_fig5.yaml",
        overrides=[
            "controller.stages[1].constraints[1].gain=20.0",
            f"controller.on_infeasible={on_infeasible}",
        ],
    )
    ca, cb = Controller.from_spec(spec), Controller.from_spec(spec)
    assert ca._fused is not None
    cb._fused = None
    s = ca.initial_state()
    q = s.q.copy()
    for joint in ("r_shoulder_pan_joint", "r_elbow_flex_joint"):
        q[ca.model.index(joint)] += 0.3
    state = State(q, s.chi)
    for c in (ca, cb):
        for con in c.stages[1].constraints:
            if hasattr(con, "saturate"):
                con.saturate = False
    for k in range(3):
        a, b = ca.step(state, np.zeros(6), k * ca.dt), cb.step(state, np.zeros(6), k * cb.dt)
        assert a.reason is not None and a.reason.startswith("stage qp2: infeasible")
        assert a.fallback == (on_infeasible == "stop") and a.degraded == (on_infeasible == "relax")
        assert a.diagnosis
        _same(a, b)
        for sa, sb in zip(ca.stages, cb.stages, strict=True):
            assert np.array_equal(sa.qp._buf, sb.qp._buf)


def test_the_plan_follows_the_stages() -> None:
    ca, _ = _fresh_pair("pr2_fig5")
    fz = ca._fused
    state = grasp_state(ca, np.random.default_rng(2))
    assert fz is not None and not fz.ready()  # the solvers' options are set by a first tick
    ca.step(state, np.zeros(6), 0.0)
    assert fz.ready()
    stage = ca.stages[1]
    glue = stage._glue
    stage._glue = None  # the numpy glue: the plan must not run
    assert not fz.ready()
    stage._glue = glue
    assert fz.ready()
    # a load with another u rebinds the glue's u (Stage.load): the plan waits for a tick
    # that binds the controller's u again
    ctx = ca.context(state, np.zeros(6), 0.0)
    stage.load(ctx, np.zeros_like(ca._u))
    assert not fz.ready()
    ca.step(state, np.zeros(6), 0.0)
    assert fz.ready()
    with native.numpy_path("kin"):
        assert not fz.ready()
    with native.numpy_path("tick"):
        assert not fz.ready()
        assert not ca.step(state, np.zeros(6), 0.0).fallback  # the unfused tick
    qp = stage.qp
    qp.native = False  # daqp.Model: the plan's solver handle is gone
    try:
        assert not fz.ready()
        assert not ca.step(state, np.zeros(6), 0.0).fallback
    finally:
        qp.native = True
    assert not fz.ready()  # a new solver handle: a new plan is needed
    fz = ca._fused = fused.FusedTick.bind(ca.robot, ca.stages, ca._u)
    assert fz is not None and not fz.ready()  # the new solver's options not yet set:
    ca.step(state, np.zeros(6), 0.0)  # the unfused tick configures it,
    assert fz.ready()  # and the plan runs again


def test_native_off_builds_no_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    with native.numpy_path("tick"):
        assert _build("pr2_fig5")._fused is None
    monkeypatch.setenv(native.ENV_MODE, "0")
    c = _build("pr2_fig5")
    assert c._fused is None
    assert not c.step(c.initial_state(), np.zeros(6), 0.0).fallback


def test_specs_the_plan_cannot_run_stay_unfused() -> None:
    _need_kernel()
    # master-slave: no VKC and admittance through an arm (numpy's fill)
    assert _build("pr2_fig4_master_slave")._fused is None
