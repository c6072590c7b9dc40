"""The controller: properties that must hold for any state and wrench, failure handling, and
one convergence scenario per constraint kind."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.constraints.conftest import SPECS, controller, grasp_state, random_state
from vkctask import native
from vkctask.constraints.closed_loop import ClosedLoop
from vkctask.constraints.coordination import Coordination
from vkctask.constraints.velocity_limits import VelocityLimits
from vkctask.controller import Command, Controller, State
from vkctask.model.lie import exp_se3
from vkctask.spec import load_spec

seeds = st.integers(0, 2**32 - 1)
wrenches = st.lists(st.floats(-5, 5), min_size=6, max_size=6).map(np.array)


def run(
    c: Controller, state: State, ticks: int, wrench: np.ndarray | None = None
) -> tuple[State, list]:
    wrench = np.zeros(6) if wrench is None else wrench
    cmds = []
    for k in range(ticks):
        cmd = c.step(state, wrench, k * c.dt)
        assert not cmd.fallback, cmd.reason
        cmds.append(cmd)
        state = c.integrate(state, cmd)
    return state, cmds


def report(cmd, name):
    return next(r for r in cmd.constraints if r.name == name)


@pytest.mark.parametrize("kin", ["native", "numpy"])
@pytest.mark.parametrize("name", ["pr2_fig5", "pr2_fig4_master_slave", "pr2_naive", "twoarm_vkc"])
def test_fast_path_equals_reference_path_on_recorded_ticks(name: str, kin: str) -> None:
    """The fast path, its tick context native (vkctask/native/kin.c) or numpy, against the
    cvxpy reference path on the numpy context."""
    if kin == "native" and native.load("kin") is None:  # never under CI (it requires kin)
        pytest.skip(f"no compiled kin kernel: {[s.format() for s in native.status()]}")
    fast = controller(name)
    ref = controller(name, "controller.solver.path=reference")
    state = fast.initial_state()
    w = np.array([0.5, 1.0, -1.0, 0.3, 0.2, -0.1])
    for k in range(25):
        with contextlib.nullcontext() if kin == "native" else native.numpy_path("kin"):
            a = fast.step(state, w, k * fast.dt)
            assert fast.last_context is not None
            assert (fast.last_context._nat is not None) == (kin == "native")
        with native.numpy_path("kin"):
            b = ref.step(state, w, k * fast.dt)
        assert not a.fallback and not b.fallback
        np.testing.assert_allclose(a.qdot, b.qdot, atol=1e-9)
        np.testing.assert_allclose(a.chi_dot, b.chi_dot, atol=1e-9)
        state = fast.integrate(state, a)


#: Grasp-respecting states drawn per property test, and the share of them that must solve.
N_STATES, MIN_SOLVED = 40, 0.95


def solved_ticks(name: str, seed: int) -> list[tuple[State, np.ndarray, Command]]:
    """One tick at each of ``N_STATES`` random states that hold the grasp (random postures
    projected onto the closed-loop manifold) with a random wrench; asserts that at least
    ``MIN_SOLVED`` of them solve (so a property checked on the solved ones checks something)
    and returns the solved ``(state, wrench, command)``."""
    c = controller(name)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(N_STATES):
        state = grasp_state(c, rng)
        wrench = rng.uniform(-5, 5, 6)
        cmd = c.step(state, wrench, 0.0)
        assert np.all(np.isfinite(cmd.qdot)) and np.all(np.isfinite(cmd.chi_dot))
        if cmd.fallback:
            assert np.all(cmd.qdot == 0) and np.all(cmd.chi_dot == 0)
        else:
            out.append((state, wrench, cmd))
    assert len(out) >= MIN_SOLVED * N_STATES, f"{name}: {N_STATES - len(out)} fallbacks"
    return out


def _assert_within_bounds(c: Controller, cmd: Command) -> None:
    """|q̇| within the velocity limits; each stage's bounds (clamped to contain 0) hold."""
    assert np.all(np.abs(cmd.qdot) <= c.model.velocity_limit + 1e-9)
    u = np.concatenate([cmd.qdot, cmd.chi_dot])
    for stage in c.stages:
        for b in stage.bounds:
            lo = np.minimum(b.lo[stage.columns], 0.0)
            hi = np.maximum(b.hi[stage.columns], 0.0)
            x = u[stage.columns]
            assert np.all(x >= lo - 1e-9) and np.all(x <= hi + 1e-9), b.name


@pytest.mark.parametrize("name", ["pr2_fig5", "pr2_fig4_master_slave", "twoarm_vkc"])
@pytest.mark.parametrize("seed", [0, 1])
def test_bounds_hold_and_commands_are_finite(name: str, seed: int) -> None:
    c = controller(name)
    for state, wrench, _ in solved_ticks(name, seed):
        cmd = c.step(state, wrench, 0.0)
        _assert_within_bounds(c, cmd)


@pytest.mark.parametrize("name", ["pr2_fig5", "pr2_fig4_master_slave", "twoarm_vkc"])
@given(seed=seeds, wrench=wrenches)
@settings(max_examples=20, deadline=None)
def test_any_state_gives_a_finite_command_or_the_safe_one(
    name: str, seed: int, wrench: np.ndarray
) -> None:
    """Arbitrary postures (the grasp broken): never NaN; a fallback is exactly zero."""
    c = controller(name)
    cmd = c.step(random_state(c, np.random.default_rng(seed)), wrench, 0.0)
    assert np.all(np.isfinite(cmd.qdot)) and np.all(np.isfinite(cmd.chi_dot))
    if cmd.fallback:
        assert np.all(cmd.qdot == 0) and np.all(cmd.chi_dot == 0)
    else:
        _assert_within_bounds(c, cmd)


@pytest.mark.parametrize("seed", [0, 1])
def test_stage_two_never_changes_stage_one(seed: int) -> None:
    """q̇s and χ̇ are applied exactly as stage 1 solved them in that tick, and equal an
    independent solve of stage 1 alone (to solver precision: DAQP's warm start differs)."""
    c = controller("pr2_fig5")
    for state, wrench, _ in solved_ticks("pr2_fig5", seed):
        cmd = c.step(state, wrench, 0.0)
        assert c._last is not None
        stage1 = c._last[1][0]
        cols = c.stages[0].columns
        applied = np.concatenate([cmd.qdot, cmd.chi_dot])[cols]
        np.testing.assert_array_equal(applied, stage1.qp.u)
        u = np.zeros(c.robot.nu)
        c.stages[0].run(c.context(state, wrench, 0.0), u)
        np.testing.assert_allclose(applied, u[cols], atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
def test_hard_equalities_hold(seed: int) -> None:
    """pr2_fig5's closed loop is hard: when the stage solves, its rows hold exactly."""
    c = controller("pr2_fig5")
    stage = c.stages[1]
    (k,) = [i for i, x in enumerate(stage.constraints) if isinstance(x, ClosedLoop)]
    for state, wrench, _ in solved_ticks("pr2_fig5", seed):
        cmd = c.step(state, wrench, 0.0, report=False)
        u = np.concatenate([cmd.qdot, cmd.chi_dot])
        np.testing.assert_allclose(stage._a[k] @ u[stage.columns], stage._b[k], atol=1e-8)


def test_a_satisfied_task_gives_zero_velocity() -> None:
    """No wrench, no manipulability term, every constraint satisfied: the robot stays still."""
    c = controller(
        "pr2_fig4_vkc",
        "controller.stages[0].objectives[1].weight=0",
        "controller.stages[1].objectives[1].weight=0",
        "controller.stages[1].objectives[2].weight=0",
    )
    cmd = c.step(c.initial_state(), np.zeros(6), 0.0)
    assert not cmd.fallback
    np.testing.assert_allclose(cmd.qdot, 0.0, atol=1e-9)
    np.testing.assert_allclose(cmd.chi_dot, 0.0, atol=1e-9)


@given(seed=seeds, wrench=wrenches)
@settings(max_examples=10, deadline=None)
def test_scaling_all_weights_of_a_stage_changes_nothing(seed: int, wrench: np.ndarray) -> None:
    base = controller("pr2_fig5")
    stage = load_spec(SPECS / "pr2_fig5.yaml").controller.stages[1]
    factor = 7.0
    sets = [
        f"controller.stages[1].objectives[{i}].weight={factor * o.weight}"
        for i, o in enumerate(stage.objectives)
    ] + [
        f"controller.stages[1].constraints[{i}].slack_weight={factor * c.slack_weight}"
        for i, c in enumerate(stage.constraints)
        if c.slack_weight is not None
    ]
    scaled = controller("pr2_fig5", *sets)
    state = random_state(base, np.random.default_rng(seed))
    a = base.step(state, wrench, 0.0, report=False)
    b = scaled.step(state, wrench, 0.0, report=False)
    assert a.fallback == b.fallback
    np.testing.assert_allclose(a.qdot, b.qdot, atol=1e-7)


def test_non_finite_inputs_give_the_safe_command() -> None:
    c = controller("pr2_fig5")
    state = c.initial_state()
    assert c.step(state, np.zeros(6), 0.0).ok and c.last_reports()
    cmd = c.step(state, np.array([np.nan, 0, 0, 0, 0, 0]), 0.0)
    assert cmd.fallback and "wrench" in (cmd.reason or "")
    assert c.last_reports() == []  # nothing left over from the previous tick
    assert np.all(cmd.qdot == 0) and np.all(cmd.chi_dot == 0)
    bad = State(state.q.copy(), state.chi)
    bad.q[0] = np.inf
    cmd = c.step(bad, np.zeros(6), 0.0)
    assert cmd.fallback and np.all(cmd.qdot == 0)


def test_an_infeasible_stage_falls_back_and_names_the_culprit() -> None:
    """4-DOF arms cannot follow a 6-DOF VKC exactly: hard coordination rows are infeasible."""
    c = controller(
        "twoarm_vkc",
        "controller.stages[1].constraints[0]={type: coordination, gain: 1.0}",
    )
    cmd = c.step(c.initial_state(), np.array([3.0, 0, 0, 0, 0, 2.0]), 0.0)
    assert cmd.fallback
    assert cmd.reason is not None and "qp2" in cmd.reason
    assert cmd.diagnosis and cmd.diagnosis[0][0] == "coordination"
    assert np.all(cmd.qdot == 0)


def test_the_diagnosis_ranks_the_culprits_largest_first() -> None:
    """Three hard row groups need slack; the diagnosis lists them by the slack they need."""
    c = controller(
        "twoarm_vkc",
        "controller.stages[1].constraints[0]={type: coordination, gain: 1.0}",
        "controller.stages[1].constraints[1]={type: closed_loop, gain: 1.0}",
        "controller.stages[1].constraints[2]="
        "{type: height, frame: right_tool, axis: z, sense: '<=', target: 0.0, gain: 5.0}",
    )
    cmd = c.step(c.initial_state(), np.array([0.0, 3.0, 3.0, 2.0, 0.0, 0.0]), 0.0)
    assert cmd.fallback
    names = [n for n, _ in cmd.diagnosis]
    needs = [v for _, v in cmd.diagnosis]
    assert len(needs) >= 2 and set(names) <= {"coordination", "closed_loop", "height"}
    assert needs == sorted(needs, reverse=True) and needs[0] > needs[-1]


def test_a_hard_inequality_violated_beyond_reach_keeps_zero_feasible() -> None:
    """A hard obstacle row with a large gain, the base 0.1 m inside the clearance: the row's
    recovery rate (k(γ_d − γ) = 25 m²/s on the squared distance, about 10 m/s) is beyond the
    base's 1 m/s, so without the clamp of its right side to ≥ 0 the stage is infeasible. With
    it the tick solves and does not close in."""
    c = controller(
        "pr2_fig5",
        "controller.stages[0].constraints[1]="
        "{type: obstacle, frame: base_footprint, obstacles: [pillar], distance: 1.0, gain: 100.0}",
    )
    state = c.initial_state()
    ob = next(k for k in c.stages[0].constraints if k.kind == "obstacle")
    ctx = c.context(state, np.zeros(6), 0.0)
    assert ob.task_value(ctx, np.zeros(c.robot.nu))[0][0] < 0.95  # inside the clearance
    cmd = c.step(state, np.zeros(6), 0.0)
    assert not cmd.fallback, cmd.reason
    a, b = ob.evaluate(ctx)
    u = np.concatenate([cmd.qdot, cmd.chi_dot])
    assert b[0] < -10.0 and a[0] @ u <= 1e-9  # raw right side far below 0; the row holds at 0


def test_a_joint_past_its_limit_is_let_back_not_forced_beyond_its_speed() -> None:
    """A joint 0.1 rad past its lower limit with gain 100: the bound −k((q − q_min) − m) asks
    for +10 rad/s, above the velocity limit; the bounds are clamped to contain 0, so the
    stage solves (and the joint may only move back inside)."""
    c = controller(
        "pr2_fig5", "controller.stages[1].constraints[3]={type: joint_limits, gain: 100.0}"
    )
    state = c.initial_state()
    j = c.model.index("r_elbow_flex_joint")
    state.q[j] = c.model.lower[j] - 0.1
    cmd = c.step(state, np.zeros(6), 0.0)
    assert not cmd.fallback, cmd.reason
    assert cmd.qdot[j] >= -1e-9
    assert c.model.velocity_limit[j] < 100.0 * 0.1  # the unclamped bound would be infeasible


# --- one scenario per kind: violated at the start, satisfied after convergence -------------


def test_obstacle_becomes_satisfied() -> None:
    c = controller("pr2_fig5")
    state = c.initial_state()
    cmd0 = c.step(state, np.zeros(6), 0.0)
    assert report(cmd0, "obstacle").violation > 0.05
    _, cmds = run(c, state, 800)
    assert report(cmds[-1], "obstacle").violation < 1e-3


def test_height_becomes_satisfied() -> None:
    c = controller(
        "pr2_fig5",
        "controller.stages[1].constraints[0].gain=0",
        "controller.stages[1].constraints[0].slack_weight=100",
        "controller.stages[1].constraints[2].slack_weight=1000",
    )
    state = c.initial_state()
    assert report(c.step(state, np.zeros(6), 0.0), "height").violation > 0.1
    _, cmds = run(c, state, 1600)
    assert report(cmds[-1], "height").violation < 1e-3
    assert report(cmds[-1], "height").slack_cost < 1e-6


def test_joint_limits_pull_a_joint_back_inside() -> None:
    c = controller("pr2_fig4_vkc")
    state = c.initial_state()
    j = c.model.index("r_elbow_flex_joint")
    state.q[j] = c.model.upper[j] + 0.03  # beyond the limit
    end, _ = run(c, state, 600)
    assert end.q[j] <= c.model.upper[j] - 0.04  # inside, near the margin (0.05)


def test_closed_loop_restores_the_grasp() -> None:
    c = controller("pr2_fig4_vkc")
    state = c.initial_state()
    (cl,) = [k for s in c.stages for k in s.constraints if isinstance(k, ClosedLoop)]
    np.testing.assert_array_equal(cl.ref, c.grasp.relative)  # the grasp at the start
    # Ask for another relative pose than the start's: the rows must drive the arms to it.
    try:  # (the controller is cached: put the target back)
        cl.ref = c.grasp.relative @ exp_se3(np.array([0.01, -0.01, 0.02, 0.02, 0.0, -0.03]))
        cmd0 = c.step(state, np.zeros(6), 0.0)
        assert report(cmd0, cl.name).violation > 0.01
        _, cmds = run(c, state, 1000)
        assert report(cmds[-1], cl.name).violation < 1e-3
    finally:
        cl.ref = c.grasp.relative


def test_coordination_gain_pulls_the_arms_onto_the_vkc() -> None:
    c = controller("pr2_fig4_vkc", "controller.stages[1].constraints[0].gain=2.0")
    state = c.initial_state()
    (co,) = [k for s in c.stages for k in s.constraints if isinstance(k, Coordination)]
    offsets = c.grasp.offsets
    assert co.offsets is offsets  # the grasp at the start
    try:  # (the controller is cached: put the target back)
        # Move where the VKC holds the object (one rigid motion for both grasps, so the
        # closed loop stays satisfiable): the arms must follow.
        kick = exp_se3(np.array([0.02, 0.0, -0.01, 0.0, 0.03, 0.0]))
        co.offsets = (kick @ offsets[0], kick @ offsets[1])
        e0 = np.linalg.norm(co.pose_errors(c.context(state, np.zeros(6), 0.0)))
        end, _ = run(c, state, 600)
        e1 = np.linalg.norm(co.pose_errors(c.context(end, np.zeros(6), 0.0)))
        assert e0 > 0.02 and e1 < 0.1 * e0
    finally:
        co.offsets = offsets


def test_admittance_follows_the_commanded_twist() -> None:
    c = controller("pr2_fig4_vkc")
    w = np.array([2.0, -1.0, 0.5, 0.2, 0.1, -0.3])
    _, cmds = run(c, c.initial_state(), 50, w)
    r = report(cmds[-1], "admittance")
    np.testing.assert_allclose(r.value, r.bound, atol=1e-4)
    assert np.linalg.norm(r.bound) > 0.05


def test_velocity_limits_cap_a_huge_wrench() -> None:
    c = controller("pr2_fig4_vkc")
    cmd = c.step(c.initial_state(), np.array([500.0, 300, 0, 0, 0, 200]), 0.0)
    assert not cmd.fallback
    assert np.all(np.abs(cmd.qdot) <= c.model.velocity_limit + 1e-9)
    twist = report(cmd, "velocity_limits.base_twist")
    assert max(twist.value) <= 1.0 + 1e-9 and max(twist.value) > 0.5
    vl = [b for s in c.stages for b in s.bounds if isinstance(b, VelocityLimits)]
    assert vl


@pytest.mark.parametrize("solver", ["clarabel", "osqp"])
def test_other_solvers_agree_with_daqp(solver: str) -> None:
    """solver.name osqp/clarabel take the reference path; same QP, same answer, relative to
    the size of the command (measured: OSQP with cvxpy's polishing 2e-14, Clarabel 2e-10)."""
    daqp = controller("twoarm_vkc")
    other = controller("twoarm_vkc", f"controller.solver.name={solver}")
    state = daqp.initial_state()
    w = np.array([1.0, -0.5, 0.5, 0.0, 0.0, 0.2])
    a, b = daqp.step(state, w, 0.0), other.step(state, w, 0.0)
    assert not a.fallback and not b.fallback
    assert b.stages[0].status.startswith("optimal")
    ua, ub = np.concatenate([a.qdot, a.chi_dot]), np.concatenate([b.qdot, b.chi_dot])
    assert np.linalg.norm(ua) > 1e-2  # a command worth comparing
    assert np.linalg.norm(ub - ua) <= 1e-6 * np.linalg.norm(ua)
