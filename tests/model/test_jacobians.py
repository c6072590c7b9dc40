"""Jacobians (spatial, body, point), their Lie-bracket derivatives and the manipulability
gradient against central finite differences at random configurations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from vkctask.model import RobotModel, manipulability_and_gradient
from vkctask.model.lie import adjoint_inv, inv_se3

from .conftest import central_fd, random_q, richardson_fd, spatial_fd

SEEDS = st.integers(0, 2**32 - 1)
FAST = settings(max_examples=15, deadline=None)

# (model fixture, frame, ref, joints selector)
CASES = [
    ("pr2", "r_gripper_tool_frame", None, None),
    ("pr2", "l_gripper_tool_frame", "torso_lift_link", None),
    ("pr2", "r_gripper_tool_frame", "torso_lift_link", "path"),
    ("pr2", "torso_lift_link", None, ["base_x", "base_y", "base_theta"]),
    ("pr2", "l_gripper_tool_frame", "r_gripper_tool_frame", None),  # ref not an ancestor
    (
        "pr2",
        "r_elbow_flex_link",
        "l_wrist_flex_link",
        ["r_shoulder_lift_joint", "l_elbow_flex_joint", "base_x"],
    ),
    ("twoarm", "right_finger", None, None),  # mimic on the path
    ("twoarm", "right_finger", "torso_link", "path"),
    ("twoarm", "left_tool", "right_finger", None),
    ("twoarm_base", "left_finger", "right_tool", None),
    (
        "twoarm_base",
        "right_tool",
        "world",
        ["base_theta", "torso_yaw_joint", "right_elbow_slide_joint"],
    ),
]


def _joints(model: RobotModel, frame: str, ref: str | None, sel):
    if sel == "path":
        return model.path_joints(ref or model.root, frame)
    return sel


def _fixture(request, name: str) -> RobotModel:
    return request.getfixturevalue(name)


def _sub(model: RobotModel, q: np.ndarray, joints):
    """Map a vector over `joints` (or all q) into a full q."""
    idx = np.arange(model.nq) if joints is None else model.indices(joints)

    def full(x: np.ndarray) -> np.ndarray:
        out = q.copy()
        out[idx] = x
        return out

    return idx, full


@pytest.mark.parametrize(("mname", "frame", "ref", "sel"), CASES)
@given(seed=SEEDS)
@FAST
def test_spatial_body_point_vs_fd(request, mname, frame, ref, sel, seed) -> None:
    model = _fixture(request, mname)
    joints = _joints(model, frame, ref, sel)
    q = random_q(model, seed)
    refn = ref or model.root
    idx, full = _sub(model, q, joints)
    kin = model.forward(q)

    def pose(x):
        return model.relative_pose(full(x), frame, refn)

    js = kin.jacobian(frame, "spatial", joints, ref)
    np.testing.assert_allclose(js, spatial_fd(pose, q[idx]), atol=1e-8)
    # body Jacobian: (g⁻¹ dg)^∨
    g = pose(q[idx])
    jb_fd = adjoint_inv(g) @ spatial_fd(pose, q[idx])
    np.testing.assert_allclose(kin.jacobian(frame, "body", joints, ref), jb_fd, atol=1e-8)
    # point Jacobian: d t / dq
    jp_fd = central_fd(lambda x: pose(x)[:3, 3], q[idx]).T
    np.testing.assert_allclose(kin.jacobian(frame, "point", joints, ref), jp_fd, atol=1e-8)
    # model-level wrapper agrees with the Kinematics object
    np.testing.assert_array_equal(model.jacobian(q, frame, "spatial", joints, ref), js)


@pytest.mark.parametrize(("mname", "frame", "ref", "sel"), CASES)
@given(seed=SEEDS)
@FAST
def test_jacobian_derivative_vs_fd(request, mname, frame, ref, sel, seed) -> None:
    model = _fixture(request, mname)
    joints = _joints(model, frame, ref, sel)
    q = random_q(model, seed)
    idx, full = _sub(model, q, joints)
    dj = model.forward(q).jacobian_derivative(frame, joints, ref)
    fd = central_fd(lambda x: model.jacobian(full(x), frame, "spatial", joints, ref), q[idx])
    assert dj.shape == (idx.size, 6, idx.size)
    np.testing.assert_allclose(dj, fd, atol=1e-7)


@pytest.mark.parametrize(
    ("mname", "frame", "ref", "sel"),
    [
        ("pr2", "r_gripper_tool_frame", "torso_lift_link", "path"),
        ("pr2", "l_gripper_tool_frame", "torso_lift_link", "path"),
        ("pr2", "l_gripper_tool_frame", None, None),  # 18 columns: √det(J Jᵀ)
        ("twoarm", "right_finger", "torso_link", "path"),  # 4 columns: √det(Jᵀ J)
        ("twoarm_base", "left_tool", None, None),
    ],
)
@given(seed=SEEDS)
@example(seed=1101)  # twoarm_base: ∂γ/∂base_y 3e-7 off with plain central FD at h = 1e-6
@example(seed=1964)  # twoarm_base: ∂γ/∂torso_yaw = 0: plain FD 1.2e-7 off, Richardson 6.4e-10
@example(seed=569781012)  # twoarm_base: the worst of 1800 random states, Richardson 5.5e-10
@FAST
def test_manipulability_gradient_vs_fd(request, mname, frame, ref, sel, seed) -> None:
    model = _fixture(request, mname)
    joints = _joints(model, frame, ref, sel)
    q = random_q(model, seed)
    idx, full = _sub(model, q, joints)
    gamma, grad = model.forward(q).manipulability(frame, joints, ref)
    jac = model.jacobian(q, frame, "spatial", joints, ref)
    k = jac @ jac.T if jac.shape[1] >= 6 else jac.T @ jac
    assert gamma == pytest.approx(np.sqrt(np.linalg.det(k)), rel=1e-9, abs=1e-14)
    # γ has a kink (like |x|) where J loses rank: FD is only meaningful away from it
    assume(np.linalg.svd(jac, compute_uv=False)[: min(jac.shape)].min() > 1e-3)
    fd = richardson_fd(
        lambda x: model.forward(full(x)).manipulability(frame, joints, ref)[0], q[idx]
    )
    # The tolerance is the FD's own error, not the gradient's. Richardson (h = 1e-3) leaves
    # truncation O(h⁴) and round-off ≈ 3 ε_γ / h, ε_γ the noise of one evaluation of γ. Where
    # a component is 0 (twoarm_base: base_x, base_y, base_theta, torso_yaw, as γ of the world
    # spatial Jacobian is invariant under rigid motions of the whole chain) only round-off is
    # left: measured ε_γ ≈ 1.6e-13 at σ_min ≈ 2e-3, i.e. ≈ 5e-10; at most 5.5e-10 over 1800
    # random twoarm_base states and 7.6e-11 over 300 of each other case (σ_min > 1e-3). So:
    # 1e-6 relative to the component plus 1e-8 absolute (per unit of γ above 1), 18× the worst
    # round-off measured. (Plain central FD, h = 1e-6, is off by 1.2e-7 at seed 1964.)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-8 * max(1.0, gamma))


@given(seed=SEEDS)
@FAST
def test_rigidly_attached_frames_share_spatial_velocity(pr2: RobotModel, seed: int) -> None:
    """Pins the convention: V = (ġ g⁻¹)^∨ is the same for any frame on one rigid body."""
    q = random_q(pr2, seed)
    qdot = np.random.default_rng(seed).normal(size=pr2.nq)
    kin = pr2.forward(q)
    for ref in (None, "torso_lift_link", "base_footprint"):
        a = kin.jacobian("r_wrist_roll_link", ref=ref) @ qdot
        b = kin.jacobian("r_gripper_tool_frame", ref=ref) @ qdot
        np.testing.assert_allclose(a, b, atol=1e-12)
        # ... while their point velocities differ (the tool frame is 0.18 m away)
        pa = kin.jacobian("r_wrist_roll_link", "point", ref=ref) @ qdot
        pb = kin.jacobian("r_gripper_tool_frame", "point", ref=ref) @ qdot
        w = b[3:]
        t = kin.relative_pose("r_gripper_tool_frame", ref or pr2.root)[:3, 3]
        ta = kin.relative_pose("r_wrist_roll_link", ref or pr2.root)[:3, 3]
        np.testing.assert_allclose(pb - pa, np.cross(w, t - ta), atol=1e-12)


def test_columns_off_path_are_zero(pr2: RobotModel) -> None:
    q = random_q(pr2, 3)
    jac = pr2.jacobian(q, "r_gripper_tool_frame", ref="torso_lift_link")
    on = set(pr2.path_joints("torso_lift_link", "r_gripper_tool_frame"))
    for i, n in enumerate(pr2.joint_names):
        assert np.any(jac[:, i] != 0) == (n in on), n


def test_composition_eq1(pr2: RobotModel) -> None:
    """Eq. (1) / MLS Prop. 2.15: V^b_be = V^b_bt + Ad_{g_bt} V^t_te (B_i = [J_bt, Ad J_i])."""
    q = random_q(pr2, 11)
    kin = pr2.forward(q)
    j_be = kin.jacobian("r_gripper_tool_frame")
    j_bt = kin.jacobian("torso_lift_link")
    j_te = kin.jacobian("r_gripper_tool_frame", ref="torso_lift_link")
    from vkctask.model.lie import adjoint

    np.testing.assert_allclose(j_be, j_bt + adjoint(kin.pose("torso_lift_link")) @ j_te, atol=1e-13)
    np.testing.assert_allclose(
        kin.relative_pose("torso_lift_link", "r_gripper_tool_frame"),
        inv_se3(kin.relative_pose("r_gripper_tool_frame", "torso_lift_link")),
        atol=1e-14,
    )


def test_rank_deficient_manipulability_is_zero_not_nan() -> None:
    jac = np.zeros((6, 7))
    jac[:, :5] = np.random.default_rng(0).normal(size=(6, 5))
    gamma, grad = manipulability_and_gradient(jac, np.ones((7, 6, 7)))
    assert gamma == 0.0 and np.all(grad == 0.0)
    gamma, grad = manipulability_and_gradient(np.zeros((6, 3)), np.zeros((3, 6, 3)))
    assert gamma == 0.0 and np.all(np.isfinite(grad))


def test_handle_reuse_matches_names(pr2: RobotModel) -> None:
    q = random_q(pr2, 5)
    joints = pr2.path_joints("torso_lift_link", "l_gripper_tool_frame")
    h = pr2.jacobian_handle("l_gripper_tool_frame", joints, "torso_lift_link")
    assert h.direct
    kin = pr2.forward(q)
    np.testing.assert_array_equal(
        kin.jacobian(h), kin.jacobian("l_gripper_tool_frame", "spatial", joints, "torso_lift_link")
    )
    fid = pr2.frame_id("l_gripper_tool_frame")
    np.testing.assert_array_equal(kin.pose(fid), kin.pose("l_gripper_tool_frame"))


def test_batched_manipulabilities_match_single(pr2: RobotModel) -> None:
    kin = pr2.forward(random_q(pr2, 21))
    torso = "torso_lift_link"
    hs = [
        pr2.jacobian_handle(t, pr2.path_joints(torso, t), torso)
        for t in ("r_gripper_tool_frame", "l_gripper_tool_frame")
    ]
    hs.append(
        pr2.jacobian_handle("r_wrist_flex_link", pr2.path_joints(torso, "r_wrist_flex_link"), torso)
    )
    for h, (gamma, grad) in zip(hs, kin.manipulabilities(hs), strict=True):
        g1, d1 = kin.manipulability(h)
        assert gamma == pytest.approx(g1, rel=1e-12)
        np.testing.assert_allclose(grad, d1, rtol=1e-10, atol=1e-15)
