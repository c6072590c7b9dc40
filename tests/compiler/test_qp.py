"""The compiled QP: the fast path equals cvxpy's reference path; failures are statuses."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from vkctask.compiler.qp import QPTemplate
from vkctask.errors import CompileError


def template() -> QPTemplate:
    t = QPTemplate("stage")
    t.add_block("a", 4, 1.0)
    t.add_block("b", 3, np.array([0.5, 2.0, 1.0]))
    t.add_rows("task", 5, "eq", 100.0)
    t.add_rows("hard_eq", 1, "eq", None)
    t.add_rows("limit", 2, "le", 10.0)
    t.add_rows("hard_le", 2, "le", None)
    return t


def fill(qp, rng: np.random.Generator) -> None:
    """Random data of a feasible QP: the hard rows hold at a point inside the bounds (a random
    hard equality alone can be out of the box's reach, seed 56490273)."""
    inside = rng.uniform(-0.4, 0.4, qp.n)  # the bounds below contain [-0.5, 0.5]
    for g in qp.groups:
        a = rng.standard_normal((g.rows, qp.n))
        qp.view(f"{g.name}.A")[:] = a
        b = rng.standard_normal(g.rows)
        if g.name == "hard_eq":
            b = a @ inside
        elif g.name == "hard_le":
            b = np.maximum(np.abs(b), a @ inside)
        qp.view(f"{g.name}.b")[:] = b
    qp.view("lower")[:] = -rng.uniform(0.5, 2.0, qp.n)
    qp.view("upper")[:] = rng.uniform(0.5, 2.0, qp.n)
    qp.view("linear_cost")[:] = 0.1 * rng.standard_normal(qp.n)


@given(seed=st.integers(0, 2**32 - 1))
@example(seed=56490273)
@settings(max_examples=30, deadline=None)
def test_fast_path_equals_reference(seed: int) -> None:
    qp = template().compile()
    rng = np.random.default_rng(seed)
    for _ in range(3):  # several ticks: exercises DAQP's warm start too
        fill(qp, rng)
        fast, ref = qp.solve_fast(), qp.solve_reference()
        assert fast.ok and ref.ok, (fast.status, ref.status)
        np.testing.assert_allclose(fast.u, ref.u, atol=1e-8)
        for name in fast.slacks:
            np.testing.assert_allclose(fast.slacks[name], ref.slacks[name], atol=1e-8)


def test_problem_is_named_and_dpp() -> None:
    qp = template().compile()
    assert qp.problem.is_dpp()
    names = {v.name() for v in qp.problem.variables()}
    assert {"a", "b", "stage.task.slack", "stage.limit.slack"} <= names
    params = {p.name() for p in qp.problem.parameters()}
    assert {"stage.task.A", "stage.task.b", "stage.lower", "stage.upper"} <= params


def test_non_finite_input_is_a_failed_status_not_nan() -> None:
    qp = template().compile()
    fill(qp, np.random.default_rng(0))
    qp.view("task.b")[2] = np.nan
    res = qp.solve_fast()
    assert not res.ok and res.status == "non-finite input"
    assert np.all(res.u == 0.0)
    assert not qp.solve_reference().ok


def test_contradictory_hard_rows_are_infeasible() -> None:
    t = QPTemplate("bad")
    t.add_block("x", 2)
    t.add_rows("one", 1, "eq")
    t.add_rows("two", 1, "eq")
    qp = t.compile()
    qp.view("one.A")[:] = [[1.0, 0.0]]
    qp.view("one.b")[:] = [1.0]
    qp.view("two.A")[:] = [[1.0, 0.0]]
    qp.view("two.b")[:] = [-1.0]
    qp.view("lower")[:] = -10
    qp.view("upper")[:] = 10
    res = qp.solve_fast()
    assert not res.ok
    assert np.all(np.isfinite(res.u))


def test_template_errors() -> None:
    t = QPTemplate("s")
    t.add_rows("r", 1, "eq")
    with pytest.raises(CompileError, match="two row groups"):
        t.add_rows("r", 1, "eq")
    with pytest.raises(CompileError, match="slack weight"):
        t.add_rows("s", 1, "eq", -1.0)
    with pytest.raises(CompileError, match="weights"):
        t.add_block("x", 2, -1.0)
    with pytest.raises(CompileError, match="no decision variables"):
        QPTemplate("empty").compile()
