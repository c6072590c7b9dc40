"""The virtual kinematic chain: pose, Jacobian (ball joint by FD along exp(ε ê_k) R), Lie-bracket
derivative, integration on SO(3), midpoint frame, re-anchoring, state vectors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vkctask.errors import ModelError
from vkctask.model import (
    VirtualChain,
    VkcState,
    midpoint_frame,
    prismatic,
    revolute,
    spherical,
)
from vkctask.model.lie import exp_so3, inv_se3, log_so3, make_pose, vee

from .conftest import random_q

SEEDS = st.integers(0, 2**32 - 1)
FAST = settings(max_examples=20, deadline=None)


def paper_chain(anchor: np.ndarray) -> VirtualChain:
    """The paper's VKC: three prismatic joints and a spherical joint (6 DOF)."""
    return VirtualChain(
        [
            prismatic("px", [1, 0, 0]),
            prismatic("py", [0, 1, 0]),
            prismatic("pz", [0, 0, 1]),
            spherical("ball"),
        ],
        anchor,
    )


def mixed_chain(anchor: np.ndarray) -> VirtualChain:
    """Revolute before and prismatic after a ball: exercises every column and bracket."""
    return VirtualChain(
        [
            revolute("yaw", [0, 0, 1], point=[0.2, -0.1, 0.3]),
            prismatic("slide", [1, 1, 0]),
            spherical("ball", point=[0.5, 0.0, 0.8]),
            prismatic("lift", [0, 0, 1]),
            revolute("roll", [1, 0, 0]),
        ],
        anchor,
    )


def random_state(chain: VirtualChain, rng: np.random.Generator) -> VkcState:
    rots = np.array([exp_so3(rng.normal(size=3)) for _ in range(chain.n_spherical)]).reshape(
        -1, 3, 3
    )
    return VkcState(rng.uniform(-1, 1, chain.n_scalar), rots)


def perturb(chain: VirtualChain, state: VkcState, k: int, eps: float) -> VkcState:
    """Move velocity coordinate k by eps: scalar joints additively, ball by exp(ε ê) R."""
    v = np.zeros(chain.nv)
    v[k] = eps
    return chain.integrate(state, v, 1.0)


def random_anchor(rng: np.random.Generator) -> np.ndarray:
    return make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))


@pytest.mark.parametrize("build", [paper_chain, mixed_chain])
@given(seed=SEEDS)
@FAST
def test_vkc_jacobian_and_derivative_vs_fd(build, seed: int) -> None:
    rng = np.random.default_rng(seed)
    chain = build(random_anchor(rng))
    state = random_state(chain, rng)
    jac = chain.jacobian(state)
    g_inv = inv_se3(chain.pose(state))
    eps = 1e-6
    fd = np.empty_like(jac)
    dfd = np.empty((chain.nv, 6, chain.nv))
    for k in range(chain.nv):
        sp, sm = perturb(chain, state, k, eps), perturb(chain, state, k, -eps)
        fd[:, k] = vee((chain.pose(sp) - chain.pose(sm)) / (2 * eps) @ g_inv)
        dfd[k] = (chain.jacobian(sp) - chain.jacobian(sm)) / (2 * eps)
    np.testing.assert_allclose(jac, fd, atol=1e-8)
    np.testing.assert_allclose(chain.jacobian_derivative(state), dfd, atol=1e-7)


def test_paper_chain_layout() -> None:
    chain = paper_chain(np.eye(4))
    assert chain.names == ["px", "py", "pz", "ball_x", "ball_y", "ball_z"]
    assert chain.nv == 6
    np.testing.assert_array_equal(chain.groups, [0, 1, 2, 3, 3, 3])
    # at zero the VKC Jacobian of the paper's chain is the identity about F_v's origin
    anchor = make_pose(exp_so3([0.3, -0.2, 0.1]), [0.7, 0.1, 0.4])
    chain = paper_chain(anchor)
    jac = chain.jacobian(chain.zero_state())
    np.testing.assert_allclose(jac[:3, :3], np.eye(3))
    np.testing.assert_allclose(jac[3:, 3:], np.eye(3))
    # the ball rotates F_v about its own origin: ṫ = v + ω × t = 0 for a pure ball velocity
    t = chain.pose(chain.zero_state())[:3, 3]
    for k in range(3):
        v, w = jac[:3, 3 + k], jac[3:, 3 + k]
        np.testing.assert_allclose(v + np.cross(w, t), 0, atol=1e-15)


def test_zero_state_gives_anchor_and_set_pose() -> None:
    rng = np.random.default_rng(1)
    anchor = random_anchor(rng)
    chain = paper_chain(anchor)
    np.testing.assert_allclose(chain.pose(chain.zero_state()), anchor, atol=1e-15)
    target = random_anchor(rng)
    zero = chain.set_pose(target)
    np.testing.assert_allclose(chain.pose(zero), target, atol=1e-15)
    # the ball now rotates about the new origin
    s = chain.integrate(zero, [0, 0, 0, 0.3, -0.2, 0.5], 1.0)
    np.testing.assert_allclose(chain.pose(s)[:3, 3], target[:3, 3], atol=1e-14)


def test_midpoint_frame() -> None:
    rng = np.random.default_rng(2)
    g1, g2 = random_anchor(rng), random_anchor(rng)
    gv = midpoint_frame(g1, g2)
    np.testing.assert_allclose(gv[:3, 3], 0.5 * (g1[:3, 3] + g2[:3, 3]))
    # R_1ᵀ R_v is half of R_1ᵀ R_2: same axis, half angle
    w12 = log_so3(g1[:3, :3].T @ g2[:3, :3])
    np.testing.assert_allclose(log_so3(g1[:3, :3].T @ gv[:3, :3]), 0.5 * w12, atol=1e-12)
    # ... so F_v is also halfway seen from e2
    np.testing.assert_allclose(log_so3(gv[:3, :3].T @ g2[:3, :3]), 0.5 * w12, atol=1e-12)
    chain = VirtualChain.from_midpoint([spherical("b")], g1, g2)
    np.testing.assert_allclose(chain.pose(chain.zero_state()), gv)


def test_midpoint_from_pr2_tool_frames(pr2) -> None:
    kin = pr2.forward(random_q(pr2, 4))
    g1 = kin.relative_pose("r_gripper_tool_frame", "torso_lift_link")
    g2 = kin.relative_pose("l_gripper_tool_frame", "torso_lift_link")
    chain = VirtualChain.from_midpoint(
        [
            prismatic("x", [1, 0, 0]),
            prismatic("y", [0, 1, 0]),
            prismatic("z", [0, 0, 1]),
            spherical("s"),
        ],
        g1,
        g2,
    )
    np.testing.assert_allclose(chain.pose(chain.zero_state()), midpoint_frame(g1, g2))


def test_ball_integration_matches_exp_and_stays_orthonormal() -> None:
    chain = paper_chain(np.eye(4))
    state = chain.zero_state()
    omega = np.array([0.4, -1.1, 0.7])
    dt = 0.005
    for _ in range(4000):  # 20 s at 200 Hz, about 26 rad in total: well past any gimbal lock
        state = chain.integrate(state, np.r_[0.0, 0.0, 0.0, omega], dt)
    r = state.rotations[0]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-13)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-13)
    np.testing.assert_allclose(r, exp_so3(omega * dt * 4000), atol=1e-10)
    # scalar joints integrate additively
    s = chain.integrate(chain.zero_state(), [1.0, 2.0, 3.0, 0, 0, 0], 0.5)
    np.testing.assert_allclose(s.positions, [0.5, 1.0, 1.5])


def test_state_vector_roundtrip() -> None:
    rng = np.random.default_rng(3)
    chain = mixed_chain(np.eye(4))
    state = random_state(chain, rng)
    vec = state.to_vector()
    assert vec.shape == (chain.n_scalar + 4,)
    back = chain.state_from_vector(vec)
    np.testing.assert_allclose(back.positions, state.positions)
    np.testing.assert_allclose(back.rotations, state.rotations, atol=1e-14)


def test_vkc_errors() -> None:
    with pytest.raises(ModelError, match="duplicate"):
        VirtualChain([prismatic("a", [1, 0, 0]), prismatic("a", [0, 1, 0])], np.eye(4))
    with pytest.raises(ModelError, match="axis"):
        prismatic("a", [0, 0, 0])
    chain = paper_chain(np.eye(4))
    with pytest.raises(ModelError, match="chidot"):
        chain.integrate(chain.zero_state(), np.zeros(5), 0.1)
    with pytest.raises(ModelError, match="state"):
        chain.pose(VkcState(np.zeros(2), np.zeros((1, 3, 3))))


@FAST
@given(seed=SEEDS)
def test_pose_is_the_product_of_the_joint_factors(seed: int) -> None:
    """``pose`` (closed form, no identity per joint) equals ``G_1 ⋯ G_n g_tv0`` multiplied out
    as 4×4 matrices, for the paper's chain and a chain with rotations before prismatic joints."""
    rng = np.random.default_rng(seed)
    anchor = make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))
    for chain in (paper_chain(anchor), mixed_chain(anchor)):
        state = random_state(chain, rng)
        g = np.eye(4)
        for r, t in chain._factors(state):
            g = g @ make_pose(r, t)
        np.testing.assert_allclose(chain.pose(state), g @ anchor, rtol=0, atol=1e-14)


def _chains(anchor: np.ndarray) -> list[VirtualChain]:
    """Every shape the fused pass branches on: a prismatic prefix then a ball (the paper's,
    the closed form), then a revolute joint, prismatic only, a rotation first, rotations after
    a ball, a ball alone and a ball off the anchor's origin.
    """
    return [
        paper_chain(anchor),
        mixed_chain(anchor),
        VirtualChain(
            [prismatic("a", [1, 2, 0]), prismatic("b", [0, 0, 1]), revolute("r", [0, 1, 1])],
            anchor,
        ),
        VirtualChain([prismatic("a", [1, 0, 0]), prismatic("b", [0, 1, 1])], anchor),
        VirtualChain([spherical("ball"), prismatic("a", [0, 0, 1])], anchor),
        VirtualChain([spherical("ball", point=[0.3, -0.2, 0.1])], anchor),
        VirtualChain([prismatic("a", [0, 0, 1]), spherical("ball", point=[0.1, 0, 0])], anchor),
        VirtualChain(
            [
                prismatic("a", [0, 1, 0]),
                spherical("b1", point=[0.1, 0.2, 0.3]),
                spherical("b2"),
                prismatic("c", [1, 0, 0]),
            ],
            anchor,
        ),
    ]


@given(seed=SEEDS)
@FAST
def test_fused_pose_and_jacobian_equal_the_reference(seed: int) -> None:
    """The run-time closed form gives :meth:`pose` and :meth:`jacobian` (the readable
    reference, itself held to the factor product and to finite differences) to rounding.
    """
    rng = np.random.default_rng(seed)
    for chain in _chains(random_anchor(rng)):
        state = random_state(chain, rng)
        g, jac = chain.pose_and_jacobian(state)
        np.testing.assert_allclose(g, chain.pose(state), rtol=0, atol=1e-14)
        np.testing.assert_allclose(jac, chain.jacobian(state), rtol=0, atol=1e-14)
        g0, j0 = chain.pose_and_jacobian(state)  # the template is copied, never written
        np.testing.assert_array_equal(j0, jac)
        np.testing.assert_array_equal(g0, g)


@given(seed=SEEDS, scale=st.sampled_from([1e-9, 1e-3, 0.1, 2.0]))
@FAST
def test_integrate_equals_the_numpy_reference(seed: int, scale: float) -> None:
    """The ball's step uses pinocchio's exp3: the same as exp_so3 (Rodrigues, series near 0)
    followed by the same Newton step, to rounding, from tiny to large steps.
    """
    rng = np.random.default_rng(seed)
    chain = paper_chain(make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3)))
    state = VkcState(rng.normal(size=3), exp_so3(rng.normal(size=3))[None])
    v = scale * rng.normal(size=6)
    got = chain.integrate(state, v, 0.5)
    r = exp_so3(v[3:] * 0.5) @ state.rotations[0]
    np.testing.assert_allclose(got.rotations[0], 1.5 * r - 0.5 * r @ r.T @ r, rtol=0, atol=1e-15)
    np.testing.assert_allclose(got.positions, state.positions + 0.5 * v[:3], rtol=0, atol=1e-15)
