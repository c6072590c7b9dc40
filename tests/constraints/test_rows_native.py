"""The constraint kinds' native fills (``vkctask/native/rows.c``) against their numpy fills,
the reference: per kind and per stage, to 1e-12, over drawn ticks of the shipped specs.

A kind's native fill is bound when the stage binds its block (``Constraint.bind``); its
numpy fill (``fill_numpy``) stays the reference and the fallback. The stage test builds the
same spec twice, within ``native.numpy_path("rows")`` and with the kernels, and compares every
array the solver reads after ``Stage.load``.
"""

from __future__ import annotations

from functools import cache
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.constraints.conftest import SPECS as SPEC_DIR
from tests.constraints.conftest import coordination_targets, grasp_state, random_state
from vkctask import native
from vkctask.constraints import rows_native
from vkctask.constraints.base import Constraint, NativeRows, RowBlock
from vkctask.constraints.closed_loop import ClosedLoop
from vkctask.constraints.coordination import Coordination
from vkctask.controller import Controller, State
from vkctask.model.lie import exp_se3
from vkctask.spec import load_spec

SPECS = ["pr2_fig5", "twoarm_vkc"]
#: the stage comparison also on the methods without a VKC (admittance through the arms)
STAGE_SPECS = [*SPECS, "pr2_fig4_master_slave", "pr2_naive"]
#: twoarm's tool frames on its fingers, whose joints mimic the wrists: arms with mimic joints
MIMIC = ("robot.arms[0].tip=right_finger", "robot.arms[1].tip=left_finger")
TOL = 1e-12
seeds = st.integers(0, 2**32 - 1)
WRENCH = np.array([1.0, -2.0, 0.5, 0.3, -0.2, 0.1])

pytestmark = pytest.mark.skipif(
    native.mode() == "off" or rows_native.library() is None,
    reason="the rows kernel is not available here (CI requires it: VKCTASK_NATIVE=require)",
)


@cache
def controller(name: str, *overrides: str) -> Controller:
    """A spec's controller built here with the kernels (conftest's cache may hold one built
    under ``VKCTASK_NATIVE=0`` by the FD tests' numpy pass)."""
    assert native.mode() != "off"
    return Controller.from_spec(load_spec(SPEC_DIR / f"{name}.yaml", overrides=list(overrides)))


def find(c: Controller, cls: type) -> list:
    return [k for s in c.stages for k in s.constraints if isinstance(k, cls)]


def assert_close(native_a: np.ndarray, numpy_a: np.ndarray, what: str) -> None:
    """Equal to ``TOL`` relative to the array's scale (absolute for arrays near zero)."""
    scale = max(1.0, float(np.abs(numpy_a).max(initial=0.0)))
    np.testing.assert_allclose(native_a, numpy_a, rtol=0, atol=TOL * scale, err_msg=what)


def both_paths(c: Constraint, ctx: object) -> tuple[RowBlock, RowBlock]:
    """The constraint's bound block as its native fill leaves it, and a fresh block filled
    by its numpy fill, at the same tick.
    """
    kernel = getattr(c, "_kernel", None)
    assert kernel is not None, f"{c.name}: no native fill bound"
    assert kernel(ctx, c) == 0, f"{c.name}: the kernel left this tick to the numpy fill"
    got = RowBlock(c.block.A.copy(), c.block.b.copy())
    ref = RowBlock.zeros(c.rows, c.support.size)
    c.fill_numpy(ctx, ref)  # type: ignore[attr-defined,arg-type]
    return got, ref


def drawn_state(c: Controller, seed: int) -> State:
    """Half the draws anywhere within the limits, half near the grasp."""
    rng = np.random.default_rng(seed)
    return random_state(c, rng) if seed % 2 else grasp_state(c, rng)


@pytest.mark.parametrize("name", SPECS)
@given(seed=seeds, kick=st.floats(0.0, 0.3))
@settings(max_examples=25, deadline=None)
def test_closed_loop_native_equals_numpy(name: str, seed: int, kick: float) -> None:
    """Eqs. (2)–(3): rows, right side and the saturation's scale, also far from the held pose
    (``kick`` moves the target, so that the feedback saturates)."""
    c = controller(name)
    (cl,) = find(c, ClosedLoop)
    rng = np.random.default_rng(seed)
    state = drawn_state(c, seed)
    held = c.grasp.relative
    cl.ref = held @ exp_se3(kick * rng.standard_normal(6))
    try:
        for saturate in (True, False):
            cl.saturate = saturate
            ctx = c.context(state, WRENCH, 0.3)
            got, ref = both_paths(cl, ctx)
            scale_numpy = cl.last_scale
            cl.fill(ctx, cl.block)
            assert cl.last_scale == pytest.approx(scale_numpy, rel=TOL, abs=TOL)
            assert_close(got.A, ref.A, "A")
            assert_close(got.b, ref.b, "b")
    finally:
        cl.ref, cl.saturate = held, True


def test_closed_loop_saturates_natively_too() -> None:
    """A large grasp error with a high gain is scaled down by the native fill as by numpy's
    (s < 1); the gain is read at every tick, not bound."""
    c = controller("pr2_fig5")
    (cl,) = find(c, ClosedLoop)
    held, gain = c.grasp.relative, cl.gain
    cl.ref = held @ exp_se3(np.array([0.05, -0.05, 0.05, 0.1, 0.1, -0.1]))
    cl.gain = 20.0
    try:
        ctx = c.context(c.initial_state(), WRENCH, 0.0)
        got, ref = both_paths(cl, ctx)
        s_numpy = cl.last_scale
        cl.fill(ctx, cl.block)
        assert 0.0 < cl.last_scale < 1.0
        assert cl.last_scale == pytest.approx(s_numpy, rel=TOL)
        assert_close(got.b, ref.b, "b")
    finally:
        cl.ref, cl.gain = held, gain


def test_closed_loop_singular_gram_takes_the_numpy_least_squares() -> None:
    """A singular ``A Aᵀ`` (arms folded onto a line: here, zero Jacobians) is not the kernel's
    case: it returns 1 and the fill falls back to numpy's least-squares saturation."""
    c = controller("pr2_fig5")
    (cl,) = find(c, ClosedLoop)
    ctx = c.context(c.initial_state(), WRENCH, 0.0)
    arms = ctx.arms
    fake = SimpleNamespace(
        arms=SimpleNamespace(pose=arms.pose, both=np.zeros_like(arms.both), jacobian=None)
    )
    block = RowBlock.zeros(6, cl.support.size)
    kernel = rows_native.bind(rows_native.ClosedLoopKernel, cl, block)
    assert kernel is not None
    held, cl.saturate = cl.saturate, True
    try:
        assert kernel(fake, cl) == 1
    finally:
        cl.saturate = held


def test_a_block_laid_out_otherwise_takes_the_numpy_fill() -> None:
    """A block whose rows are not laid out as the kernel writes them gets no kernel."""
    c = controller("pr2_fig5")
    (cl,) = find(c, ClosedLoop)
    a = np.zeros((cl.support.size, 6)).T  # column-major rows: not the kernel's layout
    assert rows_native.bind(rows_native.ClosedLoopKernel, cl, RowBlock(a, np.zeros(6))) is None


def test_without_the_kernel_every_fill_is_numpys(monkeypatch: pytest.MonkeyPatch) -> None:
    """``VKCTASK_NATIVE=0``: no kind binds a native fill, the stages still solve."""
    monkeypatch.setenv("VKCTASK_NATIVE", "0")
    c = Controller.from_spec(load_spec(SPEC_DIR / "pr2_fig5.yaml"))
    for s in c.stages:
        for k in s.constraints:
            assert getattr(k, "_kernel", None) is None, k.name
    cmd = c.step(c.initial_state(), WRENCH, 0.0)
    assert cmd.ok


@pytest.fixture(scope="module")
def twin_controllers() -> dict[str, tuple[Controller, Controller]]:
    """Each spec built twice: numpy fills only (``native.numpy_path("rows")``; the tick context
    is the same in both), and native fills where a kind has one."""
    out = {}
    for name in STAGE_SPECS:
        with native.numpy_path("rows"):
            slow = Controller.from_spec(load_spec(SPEC_DIR / f"{name}.yaml"))
        fast = Controller.from_spec(load_spec(SPEC_DIR / f"{name}.yaml"))
        out[name] = (slow, fast)
    return out


@pytest.mark.parametrize("name", STAGE_SPECS)
@given(seed=seeds, t=st.floats(0.0, 20.0))
@settings(max_examples=15, deadline=None)
def test_every_stage_loads_the_same_arrays_natively(
    twin_controllers: dict[str, tuple[Controller, Controller]], name: str, seed: int, t: float
) -> None:
    """Per stage, after ``Stage.load`` at one drawn tick: DAQP's arrays (rows, right sides,
    bounds, linear cost) of the native build equal the numpy build's."""
    slow, fast = twin_controllers[name]
    state = drawn_state(slow, seed)
    u = np.random.default_rng(seed).normal(0.0, 0.1, slow.robot.nu)
    ctx_slow = slow.context(state, WRENCH, t)
    ctx_fast = fast.context(state, WRENCH, t)
    n_native = 0
    for s_slow, s_fast in zip(slow.stages, fast.stages, strict=True):
        s_slow.load(ctx_slow, u)
        s_fast.load(ctx_fast, u)
        for s in (s_slow, s_fast):
            # the equality rows' lower bounds are the solve's to write (blo = bup), not load's:
            # without this the comparison depends on whether a build verified (solved) first
            for lo, up in s.qp._eq_views:  # type: ignore[union-attr]
                lo[...] = up
        n_native += sum(getattr(k, "_kernel", None) is not None for k in s_fast.constraints)
        # what a load writes (an equality row's lower bound is copied from b by the solve)
        views = ["lower", "upper", "linear_cost"]
        views += [f"{g.name}.{x}" for g in s_fast.template.groups for x in ("A", "b")]
        for v in views:
            assert_close(s_fast.qp.view(v), s_slow.qp.view(v), f"stage {s_fast.name}: {v}")
    assert n_native >= 1


HEIGHT = "controller.stages[1].constraints[2].target="
SINE = HEIGHT + "{type: sine, offset: -0.05, amplitude: 0.04, frequency: 0.5, phase: 0.3}"
RAMP = HEIGHT + "{type: ramp, start: 0.0, end: -0.1, t_start: 2.0, t_end: 12.0}"
PIECEWISE = HEIGHT + (
    "{type: piecewise_linear, points: [[1.0, 0.0], [4.0, -0.1], [9.0, -0.05], [15.0, -0.08]]}"
)
#: (spec, overrides): every kind with a native fill, every target kind, both coordination forms
CASES = [
    ("pr2_fig5",),
    ("twoarm_vkc",),
    ("pr2_fig4_vkc",),  # coordination with a gain (pose errors on the right side)
    ("pr2_fig4_master_slave",),  # admittance through the master arm, Eq. (6)
    ("pr2_naive",),  # admittance through both arms, Eq. (5)
    ("twoarm_vkc", *MIMIC),  # arms with mimic joints
    ("pr2_link_distance",),
    ("pr2_refine",),
    ("pr2_fig5", SINE),
    ("pr2_fig5", RAMP),
    ("pr2_fig5", PIECEWISE),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: "+".join(x.split("=")[0][-30:] for x in c))
@given(seed=seeds, t=st.floats(0.0, 20.0))
@settings(max_examples=12, deadline=None)
def test_every_native_fill_equals_its_numpy_fill(
    case: tuple[str, ...], seed: int, t: float
) -> None:
    """Per kind: every constraint with a bound native fill, at a drawn tick and time (the
    targets' value and rate at ``t``), against its numpy fill."""
    c = controller(*case)
    ctx = c.context(drawn_state(c, seed), WRENCH, t)
    if case[1:] == MIMIC:
        assert ctx.arms.both is None  # the kernels join the two arms' Jacobians themselves
    kinds = set()
    for stage in c.stages:
        for k in stage.constraints:
            if not isinstance(k, NativeRows):
                continue
            got, ref = both_paths(k, ctx)  # every kind with rows in rows.c has its kernel bound
            assert_close(got.A, ref.A, f"{k.name}: A")
            assert_close(got.b, ref.b, f"{k.name}: b")
            kinds.add(k.kind)
    assert "admittance" in kinds and ("closed_loop" in kinds or case == ("pr2_naive",))


def test_pr2_fig5_fills_every_row_and_bound_natively() -> None:
    """The benchmark spec: every constraint of both stages and both stages' per-tick bounds
    (joint limits) take the native path."""
    c = controller("pr2_fig5")
    for stage in c.stages:
        for k in stage.constraints:
            assert getattr(k, "_kernel", None) is not None, k.name
        # stage 1's joints (base, VKC) have no position limits: its bounds are all static
        assert (stage._bounds_kernel is not None) == bool(stage._dynamic), stage.name
    assert c.stages[1]._bounds_kernel is not None
    assert {k.kind for s in c.stages for k in s.constraints} == {
        "admittance",
        "obstacle",
        "velocity_limits",
        "coordination",
        "closed_loop",
        "height",
    }


def test_joint_limits_write_the_bound_and_the_stage_bounds_natively(
    twin_controllers: dict[str, tuple[Controller, Controller]],
) -> None:
    """The joint limits' kernel writes the bound's own ``lo``, ``hi`` (the reports read them)
    as :meth:`JointLimits.update` does, and the stage's bounds as ``Stage.load`` combines them."""
    slow, fast = twin_controllers["pr2_fig5"]
    rng = np.random.default_rng(3)
    for _ in range(20):
        state = random_state(slow, rng)
        u = np.zeros(slow.robot.nu)
        for s_slow, s_fast in zip(slow.stages, fast.stages, strict=True):
            s_slow.load(slow.context(state, WRENCH, 0.0), u)
            s_fast.load(fast.context(state, WRENCH, 0.0), u)
            for a, b in zip(s_slow._dynamic, s_fast._dynamic, strict=True):
                np.testing.assert_array_equal(a.lo, b.lo)
                np.testing.assert_array_equal(a.hi, b.hi)
            np.testing.assert_array_equal(s_fast._lower, s_slow._lower)
            np.testing.assert_array_equal(s_fast._upper, s_slow._upper)


def test_non_finite_inputs_fall_back_the_same_way(
    twin_controllers: dict[str, tuple[Controller, Controller]],
) -> None:
    """A NaN reaching the rows (here through χ, which the step does not check) gives the safe
    command, the same reason and the same diagnosis on both paths."""
    for name in SPECS:
        slow, fast = twin_controllers[name]
        out = []
        for c in (slow, fast):
            s = c.initial_state()
            assert s.chi is not None
            s.chi.positions[:] = np.nan
            out.append(c.step(s, WRENCH, 0.0))
        a, b = out
        assert a.fallback and b.fallback, name
        assert a.reason == b.reason and "non-finite" in (a.reason or ""), (a.reason, b.reason)
        assert [n for n, _ in a.diagnosis] == [n for n, _ in b.diagnosis]
        np.testing.assert_allclose([v for _, v in a.diagnosis], [v for _, v in b.diagnosis])
        assert not b.qdot.any()


#: the coordination error's rotation angles: the log's series near 0, its general branch and
#: its symmetric-part branch within 1e-4 of π (π itself is left out: there the axis' sign is
#: a rounding of zero, and either is right; tests/constraints/test_rows_fd.py covers it)
ANGLES = [0.0, 1e-9, 1e-5, 0.7, 2.5, np.pi - 1e-3, np.pi - 1e-5]


@pytest.mark.parametrize("angle", ANGLES)
@given(seed=seeds)
@settings(max_examples=5, deadline=None)
def test_coordination_pose_errors_native_equal_numpy(angle: float, seed: int) -> None:
    """Eq. (8) with a gain: the pose-error twists of the right side (``rows_coordination_
    errors``, the log of SE(3) in C) against :meth:`Coordination.pose_errors`, for target
    offsets whose error rotates each tool by ``angle``."""
    c = controller("pr2_fig4_vkc")
    (co,) = find(c, Coordination)
    assert co.gain > 0
    rng = np.random.default_rng(seed)
    ctx = c.context(drawn_state(c, seed), WRENCH, 0.0)
    held = co.offsets
    _, co.offsets = coordination_targets(ctx, angle, rng)
    try:
        got, ref = both_paths(co, ctx)
    finally:
        co.offsets = held
    assert_close(got.A, ref.A, "A")
    assert_close(got.b, ref.b, "b")


#: how many Jacobian sources each kernel reads (RowsKernel.sources, what a fused tick binds)
SOURCES = {
    "ObstacleKernel": 1,
    "HeightKernel": 1,
    "LinkDistanceKernel": 2,
    "ClosedLoopKernel": 0,
    "CoordinationKernel": 0,
    "AdmittanceKernel": 0,
    "BaseTwistKernel": 0,
}


@pytest.mark.parametrize("name", ["pr2_fig5", "pr2_link_distance", "pr2_fig4_master_slave"])
def test_every_kernel_names_the_jacobian_sources_it_reads(name: str) -> None:
    """``RowsKernel.sources``: the matrices a kernel reads by source, as the tick context hands
    them out (each of the shape its slot expects)."""
    c = controller(name)
    ctx = c.context(c.initial_state(), WRENCH, 0.0)
    for s in c.stages:
        for k in s.constraints:
            kernel = getattr(k, "_kernel", None)
            if kernel is None:
                continue
            kind = type(kernel).__name__
            want = len(k._arms) if kind == "AdmittanceArmsKernel" else SOURCES[kind]
            assert len(kernel.sources) == want, kind
            for js in kernel.sources:
                assert isinstance(js, rows_native.JacobianSource)
                assert js.matrix(ctx).shape == js.shape, (kind, js.way)
