"""Chain functions on raw Jacobians (groups, rank deficiency) and RobotModel.integrate."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vkctask.errors import ModelError
from vkctask.model import (
    RobotModel,
    manipulability_and_gradient,
    serial_jacobian_derivative,
    wrap_angle,
)
from vkctask.model.lie import adjoint

from .conftest import central_fd, random_q


@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=15, deadline=None)
def test_extended_chain_base_plus_arm(pr2: RobotModel, seed: int) -> None:
    """B_i = [J_bt, Ad_{g_bt} J^t_te] is a serial chain's spatial Jacobian: its Lemma-1
    derivative matches FD of B (how the controller uses the chain functions)."""
    base = ["base_x", "base_y", "base_theta", "torso_lift_joint"]
    arm = pr2.path_joints("torso_lift_link", "r_gripper_tool_frame")
    idx = pr2.indices(base + arm)
    q0 = random_q(pr2, seed)

    def b_matrix(x: np.ndarray) -> np.ndarray:
        q = q0.copy()
        q[idx] = x
        kin = pr2.forward(q)
        j_bt = kin.jacobian("torso_lift_link", joints=base)
        j_te = kin.jacobian("r_gripper_tool_frame", joints=arm, ref="torso_lift_link")
        return np.hstack([j_bt, adjoint(kin.pose("torso_lift_link")) @ j_te])

    b = b_matrix(q0[idx])
    np.testing.assert_allclose(b, pr2.jacobian(q0, "r_gripper_tool_frame", joints=base + arm))
    db = serial_jacobian_derivative(b)
    np.testing.assert_allclose(db, central_fd(b_matrix, q0[idx]), atol=1e-7)
    gamma, grad = manipulability_and_gradient(b, db)
    fd = central_fd(
        lambda x: manipulability_and_gradient(b_matrix(x), serial_jacobian_derivative(b))[0],
        q0[idx],
    )
    np.testing.assert_allclose(grad, fd, atol=1e-7)
    assert gamma > 0


def test_groups_share_a_position() -> None:
    rng = np.random.default_rng(0)
    jac = rng.normal(size=(6, 5))
    full = serial_jacobian_derivative(jac)
    grouped = serial_jacobian_derivative(jac, groups=[0, 1, 1, 1, 2])
    # columns 1..3 do not depend on each other, everything else as in the plain chain
    for j in range(5):
        for i in range(5):
            expect = full[j, :, i] if not (1 <= i <= 3 and 1 <= j <= 3) else 0.0
            np.testing.assert_allclose(grouped[j, :, i], expect)
    later, earlier = np.tril_indices(5)  # ∂ξ'_i/∂q_j = 0 for j ≥ i
    assert np.all(full[later, :, earlier] == 0)
    with pytest.raises(ValueError, match="groups"):
        serial_jacobian_derivative(jac, groups=[0, 1])


def test_manipulability_matches_singular_values() -> None:
    rng = np.random.default_rng(1)
    jac = rng.normal(size=(6, 7))
    gamma, _ = manipulability_and_gradient(jac, np.zeros((7, 6, 7)))
    assert gamma == pytest.approx(np.prod(np.linalg.svd(jac, compute_uv=False)), rel=1e-12)
    thin = rng.normal(size=(6, 4))
    gamma, _ = manipulability_and_gradient(thin, np.zeros((4, 6, 4)))
    assert gamma == pytest.approx(np.prod(np.linalg.svd(thin, compute_uv=False)), rel=1e-12)


def test_singular_arm_configuration_gives_finite_values(pr2: RobotModel) -> None:
    q = np.zeros(pr2.nq)  # PR2 arm stretched with aligned roll axes: singular
    gamma, grad = pr2.forward(q).manipulability(
        "r_gripper_tool_frame",
        pr2.path_joints("torso_lift_link", "r_gripper_tool_frame"),
        "torso_lift_link",
    )
    assert np.isfinite(gamma) and np.all(np.isfinite(grad))
    assert gamma == pytest.approx(0.0, abs=1e-12)


def test_integrate_wraps_continuous(twoarm_base: RobotModel) -> None:
    m = twoarm_base
    q = m.q_from({"right_wrist_roll_joint": 3.0, "base_theta": -3.0, "torso_yaw_joint": 1.9})
    qd = m.q_from(
        {"right_wrist_roll_joint": 1.0, "base_theta": -1.0, "torso_yaw_joint": 1.0, "base_x": 0.5}
    )
    out = m.integrate(q, qd, 0.5)
    assert out[m.index("right_wrist_roll_joint")] == pytest.approx(3.5 - 2 * np.pi)
    assert out[m.index("base_theta")] == pytest.approx(-3.5 + 2 * np.pi)
    assert out[m.index("torso_yaw_joint")] == pytest.approx(2.4)  # revolute: not wrapped
    assert out[m.index("base_x")] == pytest.approx(0.25)
    assert np.all((out[m.is_continuous] > -np.pi) & (out[m.is_continuous] <= np.pi))
    np.testing.assert_allclose(wrap_angle([np.pi, -np.pi, 3 * np.pi, 0.0]), [np.pi] * 3 + [0.0])
    with pytest.raises(ModelError, match="qdot"):
        m.integrate(q, np.zeros(2), 0.1)


def test_planar_base_integration_is_world_frame(pr2: RobotModel) -> None:
    """(ẋ, ẏ) are world-frame rates: the footprint moves along world x whatever θ is."""
    q = pr2.q_from({"base_theta": 1.2})
    qd = pr2.q_from({"base_x": 1.0})
    q1 = pr2.integrate(q, qd, 0.1)
    d = pr2.fk(q1, "base_footprint")[:3, 3] - pr2.fk(q, "base_footprint")[:3, 3]
    np.testing.assert_allclose(d, [0.1, 0.0, 0.0], atol=1e-15)
    # and the base Jacobian over the base joints is consistent with that: J_bt's linear part for
    # base_x at the footprint origin is world x
    jp = pr2.jacobian(q, "base_footprint", "point", joints=["base_x", "base_y", "base_theta"])
    np.testing.assert_allclose(jp, [[1, 0, 0], [0, 1, 0], [0, 0, 0]], atol=1e-15)
