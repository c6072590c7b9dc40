"""The native solve of a stage (vkctask/native/qp.c) against ``daqp.Model`` from Python.

The kernel drives DAQP's workspace with the calls ``daqp.Model`` makes (setup with the same
settings, ``daqp_update_ldp`` with the same mask and warm start, ``daqp_solve``), so every
tick must agree: statuses, iterations, objective and solution, on random problems (several
ticks each: the warm start) and on the controller's own stages (pr2_fig5, twoarm_vkc) at
drawn states and along a closed loop. Any daqp other than the one whose structs the kernel
reads takes the Python path.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.constraints.conftest import SPECS, assert_same_commands, grasp_state, numpy_controller
from vkctask import native
from vkctask.compiler import native_qp
from vkctask.compiler.direct import DirectQP
from vkctask.controller import Controller
from vkctask.native import NativeError
from vkctask.spec import load_spec

from .test_qp import fill, template

#: Per tick, native and Python solutions agree to this (they are equal: same DAQP calls).
TOL = 1e-12


def _pair() -> tuple[DirectQP, DirectQP]:
    t = template()
    return DirectQP(t, native=True), DirectQP(t, native=False)


def _same(a, b) -> None:  # type: ignore[no-untyped-def]
    assert (a.ok, a.status, a.iterations) == (b.ok, b.status, b.iterations)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=TOL)
    assert a.slacks.keys() == b.slacks.keys()
    for name in a.slacks:
        np.testing.assert_allclose(a.slacks[name], b.slacks[name], rtol=0, atol=TOL)
    if a.ok:
        assert abs(a.objective - b.objective) <= TOL * max(1.0, abs(b.objective))


def _need_kernel() -> None:
    """The tests of the kernel itself skip when it cannot run (VKCTASK_NATIVE=0, no compiler,
    another daqp); never under CI, which requires it (tests/conftest.py)."""
    if native_qp.kernel() is None:
        pytest.skip(f"no native DAQP solve: {native_qp.status()}")


@given(seed=st.integers(0, 2**32 - 1), infeasible=st.booleans())
@settings(max_examples=40, deadline=None)
def test_native_solve_equals_daqp_model_tick_by_tick(seed: int, infeasible: bool) -> None:
    _need_kernel()
    nat, ref = _pair()
    rng = np.random.default_rng(seed)
    for k in range(6):  # warm starts, and (when drawn) a failed tick and the cold restart
        fill(nat, rng)
        if infeasible and k == 3:
            nat.view("hard_le.A")[:2, 0] = [1.0, -1.0]
            nat.view("hard_le.A")[:2, 1:] = 0.0
            nat.view("hard_le.b")[:] = -1.0
        ref._buf[:] = nat._buf
        a, b = nat.solve_fast(), ref.solve_fast()
        _same(a, b)
        if infeasible and k == 3:
            assert not a.ok and a.status == "infeasible"


def test_the_stages_options_reach_daqp() -> None:
    """The stage's solver options are DAQP's settings on both paths (here an iteration limit
    that a cold solve of this problem exceeds)."""
    _need_kernel()
    nat, ref = _pair()
    fill(nat, np.random.default_rng(5))
    ref._buf[:] = nat._buf
    free = nat.solve_fast()
    assert free.ok and free.iterations > 1
    nat.reset()
    a, b = nat.solve_fast({"iter_limit": 1}), ref.solve_fast({"iter_limit": 1})
    _same(a, b)
    assert a.status == "iteration_limit"


@cache
def _native_controller(name: str) -> Controller:
    """This module's own native build: stepped only here, tick for tick with its numpy twin,
    so both DAQP warm starts have the same history (the iteration counts are compared)."""
    return Controller.from_spec(load_spec(SPECS / f"{name}.yaml"))


@pytest.mark.parametrize("name", ["pr2_fig5", "twoarm_vkc"])
@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=10, deadline=None)
def test_controller_ticks_equal_on_both_paths(name: str, seed: int) -> None:
    _need_kernel()
    nat, ref = _native_controller(name), numpy_controller(name, "qp")
    assert all(s.qp.native for s in nat.stages)
    assert not any(s.qp.native for s in ref.stages)
    rng = np.random.default_rng(seed)
    solved = 0
    for _ in range(4):
        state = grasp_state(nat, rng)
        wrench = rng.uniform(-5, 5, 6)
        a = nat.step(state, wrench, 0.0, report=False)
        b = ref.step(state, wrench, 0.0, report=False)
        assert (a.fallback, a.reason, a.diagnosis) == (b.fallback, b.reason, b.diagnosis)
        solved += not a.fallback
        np.testing.assert_allclose(a.qdot, b.qdot, rtol=0, atol=TOL)
        np.testing.assert_allclose(a.chi_dot, b.chi_dot, rtol=0, atol=TOL)
        for x, y in zip(a.stages, b.stages, strict=True):
            assert (x.status, x.iterations) == (y.status, y.iterations)
    assert solved >= 3


@pytest.mark.parametrize("name", ["pr2_fig5", "twoarm_vkc"])
def test_a_closed_loop_is_the_same_on_both_paths(name: str) -> None:
    assert_same_commands(_native_controller(name), numpy_controller(name, "qp"), 60, TOL)


@pytest.fixture
def fresh(monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    """Decide the kernel again in this test (and again after it)."""
    native_qp.forget()
    yield monkeypatch
    native_qp.forget()


def test_another_daqp_version_takes_the_python_path(fresh: pytest.MonkeyPatch) -> None:
    fresh.setenv(native.ENV_MODE, "auto")
    fresh.setattr(native_qp, "installed_daqp_version", lambda: "0.10.0")
    assert native_qp.kernel() is None
    assert "daqp 0.10.0 installed" in native_qp.status()
    t = template()
    qp = DirectQP(t)
    assert not qp.native
    ref = DirectQP(t, native=False)
    fill(qp, np.random.default_rng(7))
    ref._buf[:] = qp._buf
    _same(qp.solve_fast(), ref.solve_fast())
    with pytest.raises(RuntimeError, match="unavailable"):
        DirectQP(t, native=True)
    fresh.setenv(native.ENV_MODE, "require")
    with pytest.raises(NativeError, match=r"daqp 0\.10\.0"):
        native_qp.kernel()


def test_native_off_takes_the_python_path(fresh: pytest.MonkeyPatch) -> None:
    fresh.setenv(native.ENV_MODE, "0")
    assert native_qp.kernel() is None
    assert not DirectQP(template()).native
    assert "VKCTASK_NATIVE=0" in native_qp.status()


def test_the_installed_daqp_is_the_one_the_kernel_reads(fresh: pytest.MonkeyPatch) -> None:
    """The dependency is pinned to the DAQP whose structs qp_daqp.h copies (pyproject)."""
    fresh.setenv(native.ENV_MODE, "auto")
    assert native_qp.installed_daqp_version() == native_qp.DAQP_VERSION
    assert native_qp.kernel() is not None
    assert "compiled" in native_qp.status()
