"""Eq. (9) with Lemma 1 folded in (chain.serial_manipulability, the controller's path) against
the two-step reference (∂J/∂q table, then the gradient) and against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vkctask.model import RobotModel, manipulability_and_gradient, serial_jacobian_derivative
from vkctask.model.chain import serial_manipulabilities, serial_manipulability
from vkctask.model.lie import adjoint

from .conftest import central_fd, random_q
from .rounding import fold_tolerance


@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 10),
    grouped=st.booleans(),
)
@settings(max_examples=60, deadline=None)
def test_equals_the_two_step_reference(seed: int, n: int, grouped: bool) -> None:
    rng = np.random.default_rng(seed)
    jac = rng.normal(size=(6, n))
    groups = np.sort(rng.integers(0, max(1, n - 1), size=n)) if grouped else None
    gamma, grad = serial_manipulability(jac, groups)
    g_ref, d_ref = manipulability_and_gradient(jac, serial_jacobian_derivative(jac, groups))
    assert gamma == pytest.approx(g_ref, rel=1e-10)
    np.testing.assert_allclose(grad, d_ref, atol=1e-10 * max(1.0, np.abs(d_ref).max()))


def test_stacked_chains_equal_one_by_one() -> None:
    rng = np.random.default_rng(4)
    jac = rng.normal(size=(3, 6, 7))
    gamma, grad = serial_manipulability(jac)
    for k in range(3):
        g, d = serial_manipulability(jac[k])
        assert gamma[k] == pytest.approx(g, rel=1e-12)
        np.testing.assert_allclose(grad[k], d, atol=1e-12)


@given(seed=st.integers(0, 2**32 - 1), sizes=st.lists(st.integers(1, 10), min_size=1, max_size=4))
@settings(max_examples=40, deadline=None)
def test_chains_side_by_side_equal_the_two_step_reference(seed: int, sizes: list[int]) -> None:
    """One fold over several chains' columns (both arms of a tick) gives each chain's own
    (γ, ∇γ), narrow chains (n < 6) and a rank-deficient one among them.
    """
    rng = np.random.default_rng(seed)
    jacs = [rng.normal(size=(6, n)) for n in sizes]
    if len(jacs) > 1:
        jacs[1][:, :] = 0.0  # rank 0: γ = 0, ∇γ = 0, and the others untouched
    got = serial_manipulabilities(jacs)
    # the fold and the two-step reference round apart with each chain's conditioning (a fixed
    # 1e-10 failed 11 of ~50 000 random chains, κ up to 5e10): tests/model/rounding.py
    tol = fold_tolerance(*jacs)
    for jac, (gamma, grad) in zip(jacs, got, strict=True):
        g_ref, d_ref = manipulability_and_gradient(jac, serial_jacobian_derivative(jac))
        assert gamma == pytest.approx(g_ref, rel=tol, abs=tol)
        np.testing.assert_allclose(grad, d_ref, atol=tol * max(1.0, np.abs(d_ref).max()))


def test_rank_deficient_gives_zero_not_nan() -> None:
    rng = np.random.default_rng(5)
    jac = rng.normal(size=(6, 7))
    jac[:, 3] = jac[:, 2]  # rank 6 still (7 columns)
    jac[:, 4:] = 0.0  # rank 4 < 6
    gamma, grad = serial_manipulability(jac)
    assert gamma == 0.0 and np.all(grad == 0.0)
    stack = np.stack([jac, rng.normal(size=(6, 7))])
    gam, gr = serial_manipulability(stack)
    assert gam[0] == 0.0 and gam[1] > 0.0 and np.all(np.isfinite(gr))


def test_shape_errors() -> None:
    with pytest.raises(ValueError, match="6 rows"):
        serial_manipulability(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="groups"):
        serial_manipulability(np.ones((6, 4)), groups=[0, 1])


@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=10, deadline=None)
def test_gradient_vs_fd_on_pr2_arm_and_extended_chain(pr2: RobotModel, seed: int) -> None:
    q0 = random_q(pr2, seed)
    arm = pr2.path_joints("torso_lift_link", "r_gripper_tool_frame")
    base = ["base_x", "base_y", "base_theta", "torso_lift_joint"]
    for joints, build in (
        (
            arm,
            lambda kin: kin.jacobian("r_gripper_tool_frame", joints=arm, ref="torso_lift_link"),
        ),
        (
            base + arm,
            lambda kin: np.hstack(
                [
                    kin.jacobian("torso_lift_link", joints=base),
                    adjoint(kin.pose("torso_lift_link"))
                    @ kin.jacobian("r_gripper_tool_frame", joints=arm, ref="torso_lift_link"),
                ]
            ),
        ),
    ):
        idx = pr2.indices(joints)

        def gamma_of(x: np.ndarray, idx=idx, build=build) -> float:
            q = q0.copy()
            q[idx] = x
            return serial_manipulability(build(pr2.forward(q)))[0]

        _, grad = serial_manipulability(build(pr2.forward(q0)))
        np.testing.assert_allclose(grad, central_fd(gamma_of, q0[idx]), atol=1e-7)
