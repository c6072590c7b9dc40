"""Controllers built from the shipped specs, and finite-difference helpers."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from vkctask import native
from vkctask.constraints.base import TickContext
from vkctask.controller import Controller, State
from vkctask.model.lie import exp_se3, exp_so3, unskew
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[2] / "specs"
H = 1e-6


@pytest.fixture(scope="module", params=["native", "numpy"])
def kin_path(request: pytest.FixtureRequest) -> Iterator[str]:
    """Run a module's tests on both paths of the tick context: the native kernel
    (``vkctask/native/kin.c``) and the numpy reference (module scope, so hypothesis' tests
    may use it; ``pytestmark = pytest.mark.usefixtures("kin_path")``).
    """
    if request.param == "native":
        if native.load("kin") is None:  # never under CI (VKCTASK_NATIVE=require)
            pytest.skip(f"no compiled kin kernel: {[s.format() for s in native.status()]}")
        yield "native"
        return
    with native.numpy_path("kin"):
        yield "numpy"


@cache
def controller(name: str, *overrides: str) -> Controller:
    return Controller.from_spec(load_spec(SPECS / f"{name}.yaml", overrides=list(overrides)))


@cache
def numpy_controller(name: str, *kernels: str) -> Controller:
    """``name``'s controller built with ``kernels`` held on the numpy path
    (:func:`vkctask.native.numpy_path`; every kernel when none is named): the reference twin
    of :func:`controller`'s. Kernels bound at build (rows, qp_load, qp) stay numpy for good;
    ``kin``'s tick context is chosen per tick, so hold it around the ticks too.
    """
    with native.numpy_path(*kernels):
        return Controller.from_spec(load_spec(SPECS / f"{name}.yaml"))


def assert_same_commands(nat: Controller, ref: Controller, ticks: int, atol: float) -> None:
    """Step both controllers tick for tick in one closed loop (from ``nat``'s initial state,
    under one wrench, integrating ``nat``'s command): no tick falls back, and both commands
    (q̇ and χ̇) agree to ``atol``."""
    state = nat.initial_state()
    w = np.array([0.5, 1.0, -1.0, 0.3, 0.2, -0.1])
    for k in range(ticks):
        a = nat.step(state, w, k * nat.dt, report=False)
        b = ref.step(state, w, k * nat.dt, report=False)
        assert not a.fallback and not b.fallback
        np.testing.assert_allclose(a.qdot, b.qdot, rtol=0, atol=atol)
        np.testing.assert_allclose(a.chi_dot, b.chi_dot, rtol=0, atol=atol)
        state = nat.integrate(state, a)


def random_state(c: Controller, rng: np.random.Generator) -> State:
    """A random configuration inside the joint limits, and a random VKC state."""
    m = c.model
    lo = np.where(np.isfinite(m.lower), m.lower, -np.pi)
    hi = np.where(np.isfinite(m.upper), m.upper, np.pi)
    q = lo + (hi - lo) * rng.uniform(0.05, 0.95, m.nq)
    chi = None
    if c.chain is not None:
        chi = c.chain.zero_state()
        chi.positions[:] = rng.uniform(-0.1, 0.1, chi.positions.shape)
        for k in range(chi.rotations.shape[0]):
            chi.rotations[k] = exp_so3(rng.uniform(-0.5, 0.5, 3))
    return State(q, chi)


def twist_fd(pose: Callable[[float], np.ndarray]) -> np.ndarray:
    """Central finite difference of a pose path's spatial velocity ``(ġ g⁻¹)^∨`` at 0."""
    gdot = (pose(H) - pose(-H)) / (2 * H)
    xi = gdot @ np.linalg.inv(pose(0.0))
    return np.concatenate([xi[:3, 3], unskew(xi[:3, :3])])


def q_fd(f: Callable[[np.ndarray], np.ndarray], q: np.ndarray, j: int) -> np.ndarray:
    dq = np.zeros_like(q)
    dq[j] = H
    return (np.asarray(f(q + dq)) - np.asarray(f(q - dq))) / (2 * H)


def grasp_state(c: Controller, rng: np.random.Generator, spread: float = 0.3) -> State:
    """A random posture that holds the grasp: the initial configuration perturbed by
    N(0, spread²) per joint (inside the limits), then projected onto the closed-loop manifold
    (Eqs. (2)–(3): the tool frames' start relative pose) by Gauss–Newton on both arms' joints,
    with a random VKC state. Where the projection does not converge (arms with few joints far
    from the start), the draw is repeated with half the spread."""
    for _ in range(6):
        state = _project(c, rng, spread)
        if state is not None:
            return state
        spread /= 2
    raise AssertionError("the grasp projection did not converge")


def _project(c: Controller, rng: np.random.Generator, spread: float) -> State | None:
    from vkctask.constraints.closed_loop import ClosedLoop

    m, r = c.model, c.robot
    lo = np.where(np.isfinite(m.lower), m.lower, -np.inf)
    hi = np.where(np.isfinite(m.upper), m.upper, np.inf)
    q = np.clip(c.initial_state().q + rng.normal(0.0, spread, m.nq), lo + 1e-3, hi - 1e-3)
    loop = ClosedLoop("projection", r, c.grasp.relative, gain=1.0)
    cols = loop.support
    for _ in range(50):
        ctx = c.context(State(q, None), np.zeros(6), 0.0)
        dt, eps, _ = loop.errors(ctx)
        err = np.concatenate([dt, eps])
        if np.linalg.norm(err) < 1e-12:
            break
        a, _ = loop.evaluate(ctx)
        q = q.copy()
        q[cols] -= np.linalg.lstsq(a[:, cols], err, rcond=None)[0]
        q = np.clip(q, lo, hi)
    else:
        return None
    chi = None
    if c.chain is not None:
        chi = c.chain.zero_state()
        chi.positions[:] = rng.uniform(-0.05, 0.05, chi.positions.shape)
        for k in range(chi.rotations.shape[0]):
            chi.rotations[k] = exp_so3(rng.uniform(-0.2, 0.2, 3))
    return State(q, chi)


def coordination_targets(
    ctx: TickContext, angle: float, rng: np.random.Generator
) -> tuple[list[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Per arm a target ``g*_i`` whose error from tool frame i rotates by ``angle`` (about a
    drawn axis, with a small drawn translation), and the coordination offsets
    ``g_{v,e_i}(0) = g_tv⁻¹ g*_i`` that ask for it (Eq. (8) with a gain)."""
    assert ctx.g_tv is not None
    stars = []
    for k in range(2):
        axis = rng.standard_normal(3)
        xi = np.concatenate([0.1 * rng.standard_normal(3), angle * axis / np.linalg.norm(axis)])
        stars.append(exp_se3(xi) @ ctx.arm_pose(k))
    inv = np.linalg.inv(ctx.g_tv)
    return stars, (inv @ stars[0], inv @ stars[1])
