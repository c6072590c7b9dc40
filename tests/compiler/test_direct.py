"""The direct fast path: DAQP's arrays filled through views equal cvxpy's reference path.

Every test runs on both solves of the fast path: the native kernel (``native``: one call
driving DAQP's C API, vkctask/native/qp.c) and ``daqp.Model`` from Python (``model``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vkctask.compiler import native_qp
from vkctask.compiler.direct import DirectQP
from vkctask.errors import CompileError

from .test_qp import fill, template


@pytest.fixture(params=["native", "model"])
def path(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def direct(path: str = "native") -> DirectQP:
    if path == "native" and native_qp.kernel() is None:  # never under CI (it requires qp)
        pytest.skip(f"no native DAQP solve: {native_qp.status()}")
    t = template()
    qp = DirectQP(t, t.compile(), native=path == "native")
    assert qp.native == (path == "native")
    return qp


@pytest.mark.parametrize("path", ["native", "model"])
@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=30, deadline=None)
def test_direct_path_equals_reference(path: str, seed: int) -> None:
    qp = direct(path)
    rng = np.random.default_rng(seed)
    for _ in range(3):  # several ticks: DAQP's warm start too
        fill(qp, rng)
        fast, ref = qp.solve_fast(), qp.solve_reference()
        assert fast.ok and ref.ok, (fast.status, ref.status)
        np.testing.assert_allclose(fast.u, ref.u, atol=1e-9)
        for name in fast.slacks:
            np.testing.assert_allclose(fast.slacks[name], ref.slacks[name], atol=1e-9)


def test_views_are_the_solvers_own_arrays(path: str) -> None:
    qp = direct(path)
    for g in qp.groups:
        assert np.shares_memory(qp.view(f"{g.name}.A"), qp.A)
        assert np.shares_memory(qp.view(f"{g.name}.b"), qp.bup)
    assert np.shares_memory(qp.view("lower"), qp.blo)
    assert np.shares_memory(qp.view("upper"), qp.bup)
    assert np.shares_memory(qp.view("linear_cost"), qp.f)
    qp.view("task.A")[1, 2] = 7.0
    assert qp.A[1, 2] == 7.0


def test_non_finite_input_and_infeasible_rows_are_statuses(path: str) -> None:
    qp = direct(path)
    fill(qp, np.random.default_rng(0))
    qp.view("task.A")[0, 0] = np.inf
    res = qp.solve_fast()
    assert not res.ok and res.status == "non-finite input" and np.all(res.u == 0.0)
    fill(qp, np.random.default_rng(1))
    qp.view("hard_le.A")[:] = 0.0
    qp.view("hard_le.A")[0, 0] = 1.0
    qp.view("hard_le.A")[1, 0] = -1.0
    qp.view("hard_le.b")[:] = -1.0  # x0 ≤ −1 and −x0 ≤ −1
    res = qp.solve_fast()
    assert not res.ok and res.status == "infeasible"
    fill(qp, np.random.default_rng(1))  # after a failure the next tick starts cold, and solves
    assert qp.solve_fast().ok


def test_verify_catches_a_wrong_layout(path: str) -> None:
    qp = direct(path)
    qp.verify()
    qp.H[0, 0] *= 3.0  # a cost the cvxpy problem does not have
    with pytest.raises(CompileError, match="disagrees with the cvxpy problem"):
        qp.verify()


@pytest.mark.parametrize("what", ["task.A", "hard_le.b", "task.b", "lower", "upper", "linear_cost"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_every_non_finite_input_is_caught(what: str, bad: float, path: str) -> None:
    """The one-reduction check catches NaN and ±inf in each of DAQP's inputs, and the solver
    is not called (its warm start stays as it was: the next tick equals a twin's that never
    saw the bad input)."""
    qp, twin = direct(path), direct(path)
    for q in (qp, twin):
        fill(q, np.random.default_rng(2))
        assert q.solve_fast().ok and q.inputs_finite()
    model = qp._model
    view = qp.view(what)
    saved = view.copy()
    view[(-1,) * view.ndim] = bad
    assert not qp.inputs_finite()
    res = qp.solve_fast()
    assert not res.ok and res.status == "non-finite input" and np.all(res.u == 0.0)
    assert qp._model is model
    view[...] = saved
    for q in (qp, twin):
        fill(q, np.random.default_rng(3))
    a, b = qp.solve_fast(), twin.solve_fast()
    assert a.ok and np.array_equal(a.u, b.u) and a.iterations == b.iterations


def test_large_finite_inputs_are_not_taken_for_non_finite(path: str) -> None:
    """Entries whose sum overflows are still finite: the one-sum check looks closer then."""
    qp = direct(path)
    fill(qp, np.random.default_rng(4))
    qp.view("task.b")[:2] = 1e308
    assert qp.inputs_finite()
    assert qp.solve_fast().status != "non-finite input"
