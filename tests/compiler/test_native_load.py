"""The stage's load glue in native code (vkctask/native/qp_load.c) against its numpy path.

After the fills, the kernel copies rows into the solver, moves the columns stage 1 decided to
the right side (Algorithm 1), clamps hard inequalities and combines the bounds; the numpy
path (``Stage._glue_numpy``) is the reference. Every stage's solver arrays must agree after
``Stage.load`` (to 1e-12; copies, clamps and bounds exactly, signs of zeros included) at
drawn states of pr2_fig5 and twoarm_vkc, and a NaN anywhere a fill writes must still reach
the solver's arrays, where the solve's finiteness check catches it.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.constraints.conftest import SPECS, assert_same_commands, grasp_state, numpy_controller
from vkctask import native
from vkctask.compiler import native_load
from vkctask.controller import Controller
from vkctask.spec import load_spec

NAMES = ["pr2_fig5", "twoarm_vkc", "pr2_fig4_master_slave"]


def _build(name: str) -> Controller:
    return Controller.from_spec(load_spec(SPECS / f"{name}.yaml"))


@cache
def _native_controller(name: str) -> Controller:
    if native.load("qp_load") is None:  # VKCTASK_NATIVE=0 or no compiler (never under CI)
        pytest.skip(f"no compiled qp_load kernel: {[s.format() for s in native.status()]}")
    return _build(name)


def _load_both(name: str, state, wrench) -> tuple[Controller, Controller]:  # type: ignore[no-untyped-def]
    nat, ref = _native_controller(name), numpy_controller(name, "qp_load")
    for c in (nat, ref):
        ctx = c.context(state, wrench, 0.0)
        u = c._u
        u[:] = 0.0
        for stage in c.stages:
            stage.load(ctx, u)
            res = stage.qp.solve_fast(stage.options)
            if res.ok:
                u[stage._cols] = res.u
    return nat, ref


@pytest.mark.parametrize("name", NAMES)
@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=8, deadline=None)
def test_every_stage_loads_the_same_arrays(name: str, seed: int) -> None:
    nat, ref = _native_controller(name), numpy_controller(name, "qp_load")
    assert all(s._glue is not None for s in nat.stages)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        state = grasp_state(nat, rng)
        wrench = rng.uniform(-5, 5, 6)
        _load_both(name, state, wrench)
        np.testing.assert_allclose(nat._u, ref._u, rtol=0, atol=1e-12)
        for a, b in zip(nat.stages, ref.stages, strict=True):
            np.testing.assert_allclose(a.qp._buf, b.qp._buf, rtol=0, atol=1e-12)
            # the bounds and the copied rows exactly, zeros' signs included
            for view in ("lower", "upper"):
                x, y = a.qp.view(view), b.qp.view(view)
                assert np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y))


@pytest.mark.parametrize("name", NAMES)
def test_the_commands_are_the_same(name: str) -> None:
    assert_same_commands(_native_controller(name), numpy_controller(name, "qp_load"), 30, 1e-12)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_fill_reaches_the_solver_and_is_caught(bad: float) -> None:
    """Each glued block's rows and right side, and each dynamic bound: a non-finite entry
    written by a fill ends in the solver's arrays, so the solve reports it."""
    c = _native_controller("pr2_fig5")
    state = c.initial_state()
    ctx = c.context(state, np.zeros(6), 0.0)
    checked = 0
    for stage in c.stages:
        glue = stage._glue
        assert glue is not None and glue.bind_u(c._u)
        for step in stage._plan:
            if step.b is None:
                continue
            for arr in (step.blk.b, step.blk.A):
                stage.load(ctx, c._u)
                assert stage.qp.inputs_finite()
                arr.flat[-1] = bad
                glue.run()
                assert not stage.qp.inputs_finite()
                assert stage.qp.solve_fast().status == "non-finite input"
                checked += 1
        for bc in stage._dynamic if glue.bounds else []:
            for arr in (bc.lo, bc.hi):
                stage.load(ctx, c._u)
                col = stage.columns[np.isfinite(arr[stage.columns])][0]
                arr[col] = np.nan
                glue.run()
                assert stage.qp.solve_fast().status == "non-finite input"
                checked += 1
        stage.load(ctx, c._u)
    assert checked >= 4  # the coordination rows and the base-twist clamp, at least


def test_the_numpy_twin_has_no_glue() -> None:
    """``native.numpy_path("qp_load")`` at build leaves every stage on ``Stage._glue_numpy``
    (the twin the tests above compare with), and only that kernel."""
    ref = numpy_controller("pr2_fig5", "qp_load")
    assert all(s._glue is None for s in ref.stages)
    if native.load("qp") is not None:
        assert all(s.qp.native for s in ref.stages)


def test_native_off_takes_the_numpy_path(monkeypatch: pytest.MonkeyPatch) -> None:
    native_load.kernel()  # bound first where it can be: the switch is asked at every call
    monkeypatch.setenv(native.ENV_MODE, "0")
    assert native_load.kernel() is None
    c = Controller.from_spec(load_spec(SPECS / "pr2_fig5.yaml"))
    assert all(s._glue is None for s in c.stages)
    assert not c.step(c.initial_state(), np.zeros(6), 0.0).fallback
