"""Shared fixtures and finite-difference helpers for the model tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from vkctask.model import RobotModel
from vkctask.model.lie import inv_se3, vee

ROOT = Path(__file__).resolve().parents[2]
PR2 = ROOT / "robots" / "pr2" / "pr2.urdf"
TWOARM = ROOT / "robots" / "twoarm" / "twoarm.urdf"

EPS = 1e-6


@pytest.fixture(scope="session")
def pr2() -> RobotModel:
    return RobotModel.from_urdf(PR2, planar_base=True)


@pytest.fixture(scope="session")
def pr2_locked() -> RobotModel:
    return RobotModel.from_urdf(PR2, planar_base=True, locked={"torso_lift_joint": 0.1})


@pytest.fixture(scope="session")
def twoarm() -> RobotModel:
    return RobotModel.from_urdf(TWOARM)


@pytest.fixture(scope="session")
def twoarm_base() -> RobotModel:
    return RobotModel.from_urdf(TWOARM, planar_base=True)


def random_q(model: RobotModel, seed: int) -> np.ndarray:
    """A random configuration inside the limits (±π for unbounded angles, ±2 m for the base)."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(model.lower), model.lower, -np.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, np.pi)
    for n in ("base_x", "base_y"):
        if n in model.joint_names:
            lo[model.index(n)], hi[model.index(n)] = -2.0, 2.0
    return rng.uniform(lo, hi)


def spatial_fd(pose: Callable[[np.ndarray], np.ndarray], x: np.ndarray, eps: float = EPS):
    """Central FD of a spatial Jacobian: column i = vee((g(x+εe_i) − g(x−εe_i))/2ε · g⁻¹)."""
    g_inv = inv_se3(pose(x))
    cols = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = eps
        dg = (pose(x + e) - pose(x - e)) / (2 * eps)
        cols.append(vee(dg @ g_inv))
    return np.array(cols).T


def richardson_fd(
    fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, eps: float = 1e-3
) -> np.ndarray:
    """Central FD with one Richardson step, ``(4 D(h/2) − D(h)) / 3``: error O(h⁴), so a
    large step keeps round-off small where the function is steep (γ_m near a singularity:
    plain central FD with h = 1e-6 is off by 3e-7 there, e.g. twoarm_base, seed 1101)."""
    return (4 * central_fd(fun, x, eps / 2) - central_fd(fun, x, eps)) / 3


def central_fd(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, eps: float = EPS):
    """Central FD of an array-valued function; result[i] = ∂fun/∂x_i."""
    out = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = eps
        out.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * eps))
    return np.array(out)
