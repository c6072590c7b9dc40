"""The state's integration in one native call (``vkctask/native/integrate.c`` through
:mod:`vkctask.model.native_integrate`, :meth:`Controller.integrate`) against the numpy path it
replaces (:meth:`RobotModel.integrate`, :meth:`VirtualChain.integrate`), bit for bit:

* ``q``, continuous joints wrapped (numpy's floored remainder), and the VKC's scalar joints:
  equal bit for bit on any machine (the same IEEE operations in the same order);
* a ball's rotation (pinocchio's ``exp3``, then 3 × 3 products and a Newton step): bit for bit
  wherever numpy's BLAS rounds a 3 × 3 product as the kernel does (a product, then two fused
  multiply-adds), which :func:`_blas_like_kernel` checks on this machine; elsewhere to 1e-15.

And its contract: the inputs are never changed, each call returns new arrays, an input of
another shape goes to the numpy path (which raises what it raised), and a closed loop of
pr2_fig5 ticks keeps the same states on both paths.
"""

from __future__ import annotations

from fractions import Fraction
from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.constraints.conftest import SPECS as SPEC_DIR
from tests.constraints.conftest import controller, random_state
from vkctask import native
from vkctask.controller import Command, Controller, State
from vkctask.errors import ModelError
from vkctask.model.native_integrate import KERNEL, NativeIntegrate
from vkctask.model.vkc import VkcState
from vkctask.spec import load_spec

SPECS = ("pr2_fig5", "twoarm_vkc", "pr2_fig4_master_slave")
seeds = st.integers(0, 2**32 - 1)


def _kernel() -> None:
    if native.load(KERNEL) is None:
        pytest.skip(f"no compiled integrate kernel: {[s.format() for s in native.status()]}")


@cache
def _blas_like_kernel() -> bool:
    """Whether numpy's 3 × 3 products round as the kernel's (``a*b`` then two ``fma``), on
    random matrices: then the ball's rotation is the numpy path's bit for bit too.
    """
    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = rng.standard_normal((3, 3)), rng.standard_normal((3, 3))
        ref = a.dot(b)
        for i in range(3):
            for j in range(3):
                s = _fma(a[i, 2], b[2, j], _fma(a[i, 1], b[1, j], a[i, 0] * b[0, j]))
                if s != ref[i, j]:
                    return False
    return True


def _fma(x: float, y: float, z: float) -> float:
    """``x y + z`` rounded once (exact rational arithmetic, then one rounding)."""
    return float(Fraction(x) * Fraction(y) + Fraction(z))


def _both(
    c: Controller, state: State, cmd: Command, dt: float | None = None
) -> tuple[State, State]:
    fast = c.integrate(state, cmd, dt)
    with native.numpy_path(KERNEL):
        ref = c.integrate(state, cmd)
    return fast, ref


def _assert_same(fast: State, ref: State) -> None:
    assert fast.q.dtype == ref.q.dtype and fast.q.tobytes() == ref.q.tobytes()
    if ref.chi is None:
        assert fast.chi is None
        return
    assert fast.chi is not None
    assert fast.chi.positions.tobytes() == ref.chi.positions.tobytes()
    if _blas_like_kernel():
        assert fast.chi.rotations.tobytes() == ref.chi.rotations.tobytes()
    else:  # pragma: no cover - another BLAS: rounding level only
        np.testing.assert_allclose(fast.chi.rotations, ref.chi.rotations, rtol=0, atol=1e-15)


def _command(c: Controller, qdot: np.ndarray, chi_dot: np.ndarray) -> Command:
    return Command(c.joint_names, qdot, c.vkc_names, chi_dot, [], [])


@pytest.mark.parametrize("name", SPECS)
@settings(max_examples=300)
@given(seed=seeds, scale=st.sampled_from([0.0, 1e-9, 1e-4, 1e-2, 1.0, 50.0]))
def test_native_integration_equals_the_numpy_path(name: str, seed: int, scale: float) -> None:
    """Random states and commands, from rest to fast enough that every continuous joint wraps
    and the ball's exp takes its Taylor branch (|ω dt| below 2^-13) or not."""
    _kernel()
    c = controller(name)
    rng = np.random.default_rng(seed)
    state = random_state(c, rng)
    state = State(state.q + rng.uniform(-4.0, 4.0, c.model.nq), state.chi)
    nv = 0 if c.chain is None else c.chain.nv
    cmd = _command(
        c, rng.standard_normal(c.model.nq) * scale * 100, rng.standard_normal(nv) * scale
    )
    fast, ref = _both(c, state, cmd)
    _assert_same(fast, ref)


def test_wrap_edges_equal_the_numpy_path() -> None:
    """Angles on the wrap's edges: ±π, multiples of 2π, zeros of either sign, huge values."""
    _kernel()
    c = controller("pr2_fig5")
    cont = np.flatnonzero(c.model.is_continuous)
    assert cont.size  # base_theta and the PR2's continuous joints
    edges = [np.pi, -np.pi, 2 * np.pi, -2 * np.pi, 3 * np.pi, 0.0, -0.0, 1e300, -1e-300, 7.0]
    for value in edges:
        q = c.initial_state().q.copy()
        q[cont] = value
        for qd in (0.0, -0.0, 1e-12):
            cmd = _command(c, np.full(c.model.nq, qd), np.zeros(c.chain.nv if c.chain else 0))
            fast, ref = _both(c, State(q, c.initial_state().chi), cmd)
            _assert_same(fast, ref)


def test_a_closed_loop_keeps_the_same_states() -> None:
    """200 pr2_fig5 ticks under a wrench, integrated natively and on the numpy path from the
    same start: every state the same (so a run's log is)."""
    _kernel()
    c = controller("pr2_fig5")
    w = np.array([5.0, -3.0, 2.0, 0.3, -0.2, 0.1])
    a = b = c.initial_state()
    for k in range(200):
        cmd = c.step(a, w, k * c.dt, report=False)
        assert not cmd.fallback
        a = c.integrate(a, cmd)
        with native.numpy_path(KERNEL):
            b = c.integrate(b, cmd)
        _assert_same(a, b)


def test_the_inputs_stay_and_each_call_gives_new_arrays() -> None:
    _kernel()
    c = controller("pr2_fig5")
    rng = np.random.default_rng(7)
    state = random_state(c, rng)
    assert c.chain is not None and state.chi is not None
    before = (state.q.copy(), state.chi.positions.copy(), state.chi.rotations.copy())
    cmd = _command(c, rng.standard_normal(c.model.nq), rng.standard_normal(c.chain.nv))
    one = c.integrate(state, cmd)
    two = c.integrate(state, cmd)
    for x, y in zip(before, (state.q, state.chi.positions, state.chi.rotations), strict=True):
        assert x.tobytes() == y.tobytes()
    assert one.chi is not None and two.chi is not None
    assert not np.shares_memory(one.q, two.q)
    assert not np.shares_memory(one.chi.rotations, two.chi.rotations)
    assert not np.shares_memory(one.chi.positions, two.chi.positions)
    assert one.q.tobytes() == two.q.tobytes()


def test_no_vkc_command_keeps_chi_itself() -> None:
    """A command without χ̇ (or a state without χ) leaves χ the very object it was, as the
    numpy path does; only q moves."""
    _kernel()
    c = controller("pr2_fig5")
    state = c.initial_state()
    cmd = _command(c, np.ones(c.model.nq), np.zeros(0))
    fast, ref = _both(c, state, cmd)
    assert fast.chi is state.chi and ref.chi is state.chi
    assert fast.q.tobytes() == ref.q.tobytes()
    fast, ref = _both(c, State(state.q, None), _command(c, np.ones(c.model.nq), np.ones(6)))
    assert fast.chi is None and ref.chi is None
    assert fast.q.tobytes() == ref.q.tobytes()


def test_other_inputs_take_the_numpy_path_and_its_errors() -> None:
    _kernel()
    c = controller("pr2_fig5")
    state = c.initial_state()
    assert c.chain is not None
    with pytest.raises(ModelError, match="qdot must have shape"):
        c.integrate(state, _command(c, np.ones(c.model.nq + 1), np.zeros(c.chain.nv)))
    with pytest.raises(ModelError, match="chidot must have shape"):
        c.integrate(state, _command(c, np.ones(c.model.nq), np.ones(c.chain.nv - 1)))
    bad_chi = VkcState(np.zeros(2), np.tile(np.eye(3), (1, 1, 1)))
    with pytest.raises(ModelError, match="VKC state has"):
        c.integrate(State(state.q, bad_chi), _command(c, np.ones(c.model.nq), np.ones(6)))
    # a list q is the numpy path's too, with the same result
    listed = c.integrate(State(state.q.tolist(), state.chi), _command(c, np.ones(17), np.ones(6)))
    fast = c.integrate(state, _command(c, np.ones(17), np.ones(6)))
    assert listed.q.tobytes() == fast.q.tobytes()


def test_numpy_mode_binds_no_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    """``VKCTASK_NATIVE=0``: nothing is bound, and the numpy path integrates."""
    monkeypatch.setenv(native.ENV_MODE, "0")
    c = controller("pr2_fig5")
    assert NativeIntegrate.bind(c.model, c.chain) is None
    fresh = Controller.from_spec(load_spec(SPEC_DIR / "pr2_fig5.yaml"))
    state = fresh.initial_state()
    out = fresh.integrate(state, _command(fresh, np.ones(17), np.ones(6)))
    assert fresh._native_integrate is None and fresh._integrate_bound
    with native.numpy_path(KERNEL):
        ref = controller("pr2_fig5").integrate(state, _command(fresh, np.ones(17), np.ones(6)))
    _assert_same(out, ref)
