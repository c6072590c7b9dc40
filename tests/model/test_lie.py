"""SO(3)/SE(3) helpers: exp/log round trips, adjoint identities, bracket, quaternions, R_½."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vkctask.model import lie

VEC3 = arrays(np.float64, 3, elements=st.floats(-4.0, 4.0))
VEC6 = arrays(np.float64, 6, elements=st.floats(-4.0, 4.0))
FAST = settings(max_examples=60, deadline=None)


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (independent of lie)."""
    k = 10
    a = m / 2.0**k
    out, term = np.eye(m.shape[0]), np.eye(m.shape[0])
    for i in range(1, 20):
        term = term @ a / i
        out = out + term
    for _ in range(k):
        out = out @ out
    return out


@given(VEC3)
@FAST
def test_exp_so3_is_matrix_exponential(w) -> None:
    r = lie.exp_so3(w)
    np.testing.assert_allclose(r, _expm(lie.skew(w)), atol=1e-12)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-13)


@given(VEC6)
@FAST
def test_exp_se3_is_matrix_exponential_and_log_inverts(xi) -> None:
    g = lie.exp_se3(xi)
    np.testing.assert_allclose(g, _expm(lie.hat(xi)), atol=1e-11)
    g2 = lie.exp_se3(lie.log_se3(g))
    np.testing.assert_allclose(g2, g, atol=1e-10)
    if np.linalg.norm(xi[3:]) < np.pi - 1e-3:
        np.testing.assert_allclose(lie.log_se3(g), xi, atol=1e-9)


def test_log_so3_near_zero_and_pi() -> None:
    for w in ([1e-9, 0, 0], [0, 0, np.pi], [np.pi - 1e-7, 0, 0], [1, 1, 1]):
        w = np.asarray(w, dtype=float)
        w = w / np.linalg.norm(w) * min(np.linalg.norm(w), np.pi) if np.linalg.norm(w) > 0 else w
        r = lie.exp_so3(w)
        np.testing.assert_allclose(lie.exp_so3(lie.log_so3(r)), r, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(lie.log_so3(r)), np.linalg.norm(w), atol=1e-7)


@given(VEC6, VEC6, VEC6)
@FAST
def test_adjoint_and_bracket(x, y, xi) -> None:
    g = lie.exp_se3(x)
    # Ad_g ξ = (g ξ̂ g⁻¹)^∨, and Ad⁻¹ inverts it
    np.testing.assert_allclose(
        lie.adjoint(g) @ xi, lie.vee(g @ lie.hat(xi) @ lie.inv_se3(g)), atol=1e-10
    )
    np.testing.assert_allclose(lie.adjoint_inv(g) @ lie.adjoint(g), np.eye(6), atol=1e-10)
    assert abs(np.linalg.det(lie.adjoint(g)) - 1.0) < 1e-8
    # [ξa, ξb] = (ξ̂a ξ̂b − ξ̂b ξ̂a)^∨ = ad_ξa ξb; Ad preserves brackets
    ha, hb = lie.hat(y), lie.hat(xi)
    br = lie.bracket(y, xi)
    np.testing.assert_allclose(br, lie.vee(ha @ hb - hb @ ha), atol=1e-11)
    np.testing.assert_allclose(lie.ad(y) @ xi, br, atol=1e-12)
    np.testing.assert_allclose(lie.ad_stack(y[:, None])[0], lie.ad(y), atol=0)
    a = lie.adjoint(g)
    np.testing.assert_allclose(lie.bracket(a @ y, a @ xi), a @ br, atol=1e-9)


@given(VEC3)
@FAST
def test_quaternion_roundtrip(w) -> None:
    r = lie.exp_so3(w)
    q = lie.matrix_to_quat(r)
    assert q[3] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-14
    np.testing.assert_allclose(lie.quat_to_matrix(q), r, atol=1e-13)
    np.testing.assert_allclose(lie.quat_to_matrix(-3.0 * q), r, atol=1e-13)
    th = np.linalg.norm(w)
    if 1e-6 < th < np.pi:
        np.testing.assert_allclose(q[:3], np.sin(th / 2) * w / th, atol=1e-12)


def test_quaternion_at_half_turns() -> None:
    for axis in np.eye(3):
        r = lie.exp_so3(np.pi * axis)
        np.testing.assert_allclose(np.abs(lie.matrix_to_quat(r)), np.r_[axis, 0.0], atol=1e-15)


@given(VEC3)
@FAST
def test_half_rotation(w) -> None:
    r = lie.exp_so3(w)
    h = lie.half_rotation(r)
    np.testing.assert_allclose(h @ h, r, atol=1e-10)
    angle = np.linalg.norm(lie.log_so3(r))
    np.testing.assert_allclose(np.linalg.norm(lie.log_so3(h)), angle / 2, atol=1e-9)


def test_rpy_matches_urdf_convention() -> None:
    r, p, y = 0.3, -0.7, 1.1
    expected = lie.exp_so3([0, 0, y]) @ lie.exp_so3([0, p, 0]) @ lie.exp_so3([r, 0, 0])
    np.testing.assert_allclose(lie.rpy_to_matrix([r, p, y]), expected, atol=1e-15)


def test_orthonormalize() -> None:
    r = lie.exp_so3([0.2, 0.4, -0.1]) + 1e-6 * np.random.default_rng(0).normal(size=(3, 3))
    o = lie.orthonormalize(r)
    np.testing.assert_allclose(o.T @ o, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(o, r, atol=1e-5)
