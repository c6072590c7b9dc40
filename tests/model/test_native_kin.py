"""The native tick (``vkctask/native/kin.c`` through :mod:`vkctask.model.native_kin`) against
the numpy path it replaces, field by field, and its contract: pinocchio's storage read in
place, an output buffer never overwritten while something holds it, NaN reaching the solver's
checks as on the numpy path.

Every field of the tick context (poses, the arm, base, VKC and extended Jacobians, γ and ∇γ
of Eq. (9) of every registered chain) is compared to 1e-12 (relative to the field's scale) over
hypothesis-drawn states of pr2_fig5, twoarm_vkc, a VKC-less spec and bench_scaling's generated
dual-arm robots (2 × 3 … 2 × 12 joints). The finite-difference tests of the rows and of Eq. (9)
(``tests/constraints/test_rows_fd.py``) and the reference comparisons of
``tests/constraints/test_tick_context.py`` run on both paths.
"""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.constraints.conftest import controller, random_state
from tests.model.rounding import fold_tolerance
from vkctask import native
from vkctask.controller import Controller, State
from vkctask.model import native_kin
from vkctask.model.chain import block_later, serial_fold
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-12
seeds = st.integers(0, 2**32 - 1)

#: which fields of the context are compared
FIELDS = ("torso", "poses", "arm_jacobians", "base", "tools", "vkc", "extended", "manip")


def _kernel() -> None:
    if native.load("kin") is None:
        pytest.skip(f"no compiled kin kernel: {[s.format() for s in native.status()]}")


@cache
def generated(n: int) -> Controller:
    """bench_scaling's generated dual-arm robot with ``n`` joints per arm (twoarm_vkc's
    controller)."""
    sys.path.insert(0, str(ROOT))
    import tempfile

    from benchmarks.bench_scaling import dof_specs

    tmp = Path(tempfile.mkdtemp(prefix="vkctask-native-kin-"))
    specs = dict(dof_specs(tmp))
    (path,) = [p for label, p in specs.items() if label == f"2×{n}"]
    return Controller.from_spec(load_spec(path))


def _scale(x: np.ndarray) -> float:
    return max(1.0, float(np.abs(x).max(initial=0.0)))


def assert_same_context(c: Controller, state: State) -> None:
    """The native context and the numpy one of the same state agree to TOL in every field."""
    assert c.robot.native_kin() is not None
    wrench = np.zeros(6)
    ref = c.context(state, wrench, 0.0, native=False)
    nat = c.context(state, wrench, 0.0)
    assert ref._nat is None and nat._nat is not None

    def same(a: np.ndarray, b: np.ndarray) -> None:
        np.testing.assert_allclose(b, a, rtol=0, atol=TOL * _scale(a))

    same(ref.torso_pose(), nat.torso_pose())
    for k in range(2):
        same(ref.arm_pose(k), nat.arm_pose(k))
        same(ref.arm_jacobian(k), nat.arm_jacobian(k))
        same(ref.arm_point_jacobian(k), nat.arm_point_jacobian(k))
    same(ref.base_jacobian, nat.base_jacobian)
    same(ref.tools_relative(), nat.tools_relative())
    if c.chain is not None:
        assert ref.g_tv is not None and nat.g_tv is not None
        same(ref.g_tv, nat.g_tv)
        same(ref.j_tv, nat.j_tv)
        same(ref.extended, nat.extended)
        same(ref.vkc_world_pose(), nat.vkc_world_pose())
    else:
        assert nat.g_tv is None and nat.j_tv is None
    entries = c.robot.manip_plan.entries
    assert entries, "every shipped spec reads Eq. (9) of some chain"
    # γ and ∇γ round apart with the conditioning of the chain's Gram matrix (a narrow arm near
    # a singular posture: 1.2 % of random states of bench_scaling's 2 × 5 robot were off by
    # ~1e-11 at κ ~ 1e3-1e4): compared to tests/model/rounding.py's tolerance
    chains = {0: ref.arm_jacobian(0), 1: ref.arm_jacobian(1)}
    if c.chain is not None:
        assert ref.j_tv is not None
        chains.update({"vkc": ref.j_tv, "extended": ref.extended})
    keys = [key for key, _, _ in entries]
    # and a chain no objective registered, folded on request from the native fields
    keys += [key for key in chains if key not in keys]
    for key in keys:
        tol = fold_tolerance(chains[key])
        g_ref, d_ref = ref.manipulability(key)
        g_nat, d_nat = nat.manipulability(key)
        assert g_nat == pytest.approx(g_ref, rel=tol, abs=tol)
        np.testing.assert_allclose(d_nat, d_ref, rtol=0, atol=tol * _scale(d_ref))


@pytest.mark.parametrize("name", ["pr2_fig5", "twoarm_vkc", "pr2_fig4_master_slave"])
@given(seed=seeds)
@settings(max_examples=15, deadline=None)
def test_every_field_of_the_native_tick_equals_the_numpy_path(name: str, seed: int) -> None:
    _kernel()
    c = controller(name)
    assert_same_context(c, random_state(c, np.random.default_rng(seed)))


@pytest.mark.parametrize("n", range(3, 13))
@given(seed=seeds)
@settings(max_examples=4, deadline=None)
def test_generated_robots_native_equals_numpy(n: int, seed: int) -> None:
    """bench_scaling's robots: arms of 3 (narrow chains, Gram form of Eq. (9)) to 12 joints."""
    _kernel()
    c = generated(n)
    assert c.robot.arm_sizes == (n, n)
    assert_same_context(c, random_state(c, np.random.default_rng(seed)))


@given(seed=seeds, sizes=st.lists(st.integers(1, 9), min_size=1, max_size=4))
@settings(max_examples=60, deadline=None)
def test_kin_fold_equals_serial_fold(seed: int, sizes: list[int]) -> None:
    """``kin_fold`` against :func:`serial_fold` on random chains: wide and narrow (fewer than 6
    columns), grouped columns (a ball's three share a position), and rank-deficient ones
    (a repeated or a zero column: γ = 0 and a zero gradient on both).
    """
    _kernel()
    rng = np.random.default_rng(seed)
    n = sum(sizes)
    jac = rng.normal(size=(6, n))
    groups = []
    o = 0
    for s in sizes:
        g = np.sort(rng.integers(0, max(1, s - 1), size=s)) if rng.random() < 0.4 else None
        groups.append(g)
        kind = rng.random()
        if kind < 0.15 and s >= 2:
            jac[:, o + 1] = jac[:, o]  # repeated: rank deficient when s <= 6
        elif kind < 0.25:
            jac[:, o] = 0.0
        o += s
    later = block_later(tuple(sizes), groups)
    g_ref, d_ref = serial_fold(jac, tuple(sizes), later)
    out = native_kin.fold(jac, sizes, later)
    assert out is not None
    g_nat, d_nat = out
    # Both paths round differently (the Cholesky order differs), and that difference grows with
    # the conditioning of each chain's own Gram matrix (tests/model/rounding.py: 64 ε κ, at
    # least TOL, at most 1e-8; seed=15417, sizes=[2, 6]: the second chain's own six columns
    # have κ = 1.1e5 and γ was off by 2e-12, while κ of the first eight columns, which the
    # tolerance read before, is 47).
    chains, o = [], 0
    for s in sizes:
        chains.append(jac[:, o : o + s])
        o += s
    tol = fold_tolerance(*chains)
    np.testing.assert_allclose(g_nat, g_ref, rtol=tol, atol=tol)
    np.testing.assert_allclose(d_nat, d_ref, rtol=0, atol=tol * _scale(d_ref))
    for g, gr in zip(g_nat, g_ref, strict=True):
        assert (g == 0.0) == (gr == 0.0)


def test_kin_fold_passes_nan_through_as_numpy_does() -> None:
    """A NaN in J gives γ = 0 (the factorisation fails) and a NaN gradient on both paths, so
    the stage's finiteness check catches it."""
    _kernel()
    jac = np.random.default_rng(1).normal(size=(6, 7))
    jac[2, 3] = np.nan
    later = block_later((7,))
    g_ref, d_ref = serial_fold(jac, (7,), later)
    out = native_kin.fold(jac, [7], later)
    assert out is not None
    assert out[0] == g_ref == [0.0]
    np.testing.assert_array_equal(np.isnan(out[1]), np.isnan(d_ref))
    assert np.isnan(out[1]).any()


def test_a_nan_vkc_state_falls_back_alike() -> None:
    """A NaN in χ reaches the stage through the native fields as through the numpy ones: the
    same safe command and reason."""
    _kernel()
    c = controller("pr2_fig5")
    state = c.initial_state()
    assert state.chi is not None
    chi = state.chi.copy()
    chi.rotations[0, 1, 2] = np.nan
    cmd = c.step(State(state.q, chi), np.zeros(6), 0.0, report=False)
    assert c.last_context is not None and c.last_context._nat is not None
    with native.numpy_path("kin"):
        ref = c.step(State(state.q, chi), np.zeros(6), 0.0, report=False)
        assert c.last_context is not None and c.last_context._nat is None
    for x in (cmd, ref):
        assert x.fallback
        assert not np.isnan(x.qdot).any() and not np.isnan(x.chi_dot).any()
    assert cmd.reason == ref.reason and cmd.diagnosis == ref.diagnosis


def test_pinocchio_storage_is_read_in_place() -> None:
    """kin.c reads ``data.J`` and ``data.oMf`` through addresses bound once: they must stay put
    across ticks, forward-only refreshes and frame updates, and hold the tick's numbers."""
    _kernel()
    c = controller("pr2_fig5")
    eng = c.model._pin
    assert eng is not None and native_kin._pin_layout_ok(eng)
    j0 = eng.data.J.__array_interface__["data"][0]
    f0 = native_kin._omf_address(eng.data)
    rng = np.random.default_rng(3)
    for _ in range(3):
        s = random_state(c, rng)
        kin = c.model.forward(s.q)
        assert eng.data.J.__array_interface__["data"][0] == j0
        assert native_kin._omf_address(eng.data) == f0
        np.testing.assert_array_equal(kin.screws, eng.data.J)
        eng.refresh(eng.values(random_state(c, rng).q), -1)
        assert native_kin._omf_address(eng.data) == f0


def test_a_buffer_is_reused_only_when_nothing_holds_it() -> None:
    """A closed loop reuses one output buffer (no allocation per tick); a context, or a view
    of one of its fields, kept across ticks keeps its numbers (another buffer is taken)."""
    _kernel()
    c = controller("pr2_fig5")
    nk = c.robot.native_kin()
    assert nk is not None
    s = c.initial_state()
    used = set()
    for k in range(6):
        cmd = c.step(s, np.zeros(6), 0.005 * k, report=False)
        assert c.last_context is not None and c.last_context._nat is not None
        used.add(id(c.last_context._nat))
        s = c.integrate(s, cmd)
    assert len(used) <= 2  # the last context (held by the controller) and the one before
    rng = np.random.default_rng(5)
    s0, s1 = random_state(c, rng), random_state(c, rng)
    held_pose = c.context(s0, np.zeros(6), 0.0).arm_pose(0)  # the context itself is gone
    held_grad = c.context(s0, np.zeros(6), 0.0).manipulability("extended")[1]
    want_pose = c.context(s0, np.zeros(6), 0.0, native=False).arm_pose(0).copy()
    want_grad = c.context(s0, np.zeros(6), 0.0, native=False).manipulability("extended")[1]
    for _ in range(5):
        c.context(s1, np.zeros(6), 0.0).arm_pose(0)
    np.testing.assert_allclose(held_pose, want_pose, rtol=0, atol=1e-15)
    np.testing.assert_allclose(held_grad, want_grad, rtol=0, atol=TOL * _scale(want_grad))
