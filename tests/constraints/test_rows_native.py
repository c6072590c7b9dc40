"""The constraint kinds' native fills (``vkctask/native/rows.c``) against their numpy fills,
the reference: per kind and per stage, to 1e-12, over drawn ticks of the shipped specs.

A kind's native fill is bound when the stage binds its block (``Constraint.bind``); its
numpy fill (``fill_numpy``) stays the reference and the fallback. The stage test builds the
same spec twice, with ``VKCTASK_NATIVE=0`` and with the kernels required, and compares every
array the solver reads after ``Stage.load``.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.constraints.conftest import SPECS as SPEC_DIR
from tests.constraints.conftest import controller, grasp_state, random_state
from vkctask import native
from vkctask.constraints import rows_native
from vkctask.constraints.base import Constraint, RowBlock
from vkctask.constraints.closed_loop import ClosedLoop
from vkctask.controller import Controller, State
from vkctask.model.lie import exp_se3
from vkctask.spec import load_spec

SPECS = ["pr2_fig5", "twoarm_vkc"]
TOL = 1e-12
seeds = st.integers(0, 2**32 - 1)
WRENCH = np.array([1.0, -2.0, 0.5, 0.3, -0.2, 0.1])

pytestmark = pytest.mark.skipif(
    native.mode() == "off" or rows_native.library() is None,
    reason="the rows kernel is not available here (CI requires it: VKCTASK_NATIVE=require)",
)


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
    assert getattr(c, "_kernel", None) is not None, f"{c.name}: no native fill bound"
    c.fill(ctx, c.block)  # type: ignore[arg-type]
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
    assert kernel(fake, cl.gain, True) == 1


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
    """Each spec built twice: numpy fills only, and native fills where a kind has one."""
    out = {}
    mp = pytest.MonkeyPatch()
    try:
        for name in SPECS:
            mp.setenv("VKCTASK_NATIVE", "0")
            slow = Controller.from_spec(load_spec(SPEC_DIR / f"{name}.yaml"))
            mp.undo()
            fast = Controller.from_spec(load_spec(SPEC_DIR / f"{name}.yaml"))
            out[name] = (slow, fast)
    finally:
        mp.undo()
    return out


@pytest.mark.parametrize("name", SPECS)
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
        n_native += sum(getattr(k, "_kernel", None) is not None for k in s_fast.constraints)
        assert_close(s_fast.qp._buf, s_slow.qp._buf, f"stage {s_fast.name}")  # type: ignore[union-attr]
    assert n_native >= 1
