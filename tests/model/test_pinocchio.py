"""FK and spatial Jacobians against pinocchio (an independent implementation, test-only oracle)
on the PR2 with the planar base, to 1e-9. Joints are mapped by name: pinocchio orders them
differently and stores continuous joints as (cos, sin)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vkctask.model import RobotModel

from .conftest import PR2, random_q

pin = pytest.importorskip("pinocchio")

PLANAR = """
  <link name="world"/><link name="base_x_link"/><link name="base_y_link"/>
  <joint name="base_x" type="prismatic"><parent link="world"/><child link="base_x_link"/>
    <axis xyz="1 0 0"/><limit lower="-100" upper="100" effort="1" velocity="1"/></joint>
  <joint name="base_y" type="prismatic"><parent link="base_x_link"/><child link="base_y_link"/>
    <axis xyz="0 1 0"/><limit lower="-100" upper="100" effort="1" velocity="1"/></joint>
  <joint name="base_theta" type="continuous"><parent link="base_y_link"/>
    <child link="{root}"/><axis xyz="0 0 1"/><limit effort="1" velocity="1"/></joint>
"""

FRAMES = [
    "base_footprint",
    "torso_lift_link",
    "r_elbow_flex_link",
    "r_gripper_tool_frame",
    "l_wrist_flex_link",
    "l_gripper_tool_frame",
]


def planar_urdf_text(model: RobotModel) -> str:
    text = PR2.read_text()
    head_end = text.index(">", text.index("<robot")) + 1
    root = "base_footprint"
    return text[:head_end] + PLANAR.format(root=root) + text[head_end:]


@pytest.fixture(scope="module")
def pin_model(pr2: RobotModel):
    model = pin.buildModelFromXML(planar_urdf_text(pr2))
    return model, model.createData()


def to_pin_q(pr2: RobotModel, pmodel, q: np.ndarray) -> np.ndarray:
    qp = pin.neutral(pmodel)
    for i, name in enumerate(pr2.joint_names):
        jm = pmodel.joints[pmodel.getJointId(name)]
        if jm.nq == 2:  # continuous: (cos, sin)
            qp[jm.idx_q], qp[jm.idx_q + 1] = np.cos(q[i]), np.sin(q[i])
        else:
            qp[jm.idx_q] = q[i]
    return qp


def v_columns(pr2: RobotModel, pmodel) -> np.ndarray:
    return np.array([pmodel.joints[pmodel.getJointId(n)].idx_v for n in pr2.joint_names])


def test_same_joint_set(pr2: RobotModel, pin_model) -> None:
    pmodel, _ = pin_model
    assert pmodel.nv == pr2.nq
    assert {pmodel.names[i] for i in range(1, pmodel.njoints)} == set(pr2.joint_names)


@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=30, deadline=None)
def test_fk_and_world_jacobian_match_pinocchio(pr2: RobotModel, pin_model, seed: int) -> None:
    pmodel, pdata = pin_model
    q = random_q(pr2, seed)
    qp = to_pin_q(pr2, pmodel, q)
    pin.computeJointJacobians(pmodel, pdata, qp)
    pin.updateFramePlacements(pmodel, pdata)
    cols = v_columns(pr2, pmodel)
    kin = pr2.forward(q)
    for frame in FRAMES:
        fid = pmodel.getFrameId(frame)
        np.testing.assert_allclose(kin.pose(frame), pdata.oMf[fid].homogeneous, atol=1e-9)
        # pinocchio's WORLD-frame Jacobian in its [v; ω] order is the MLS spatial Jacobian
        jw = pin.getFrameJacobian(pmodel, pdata, fid, pin.ReferenceFrame.WORLD)
        np.testing.assert_allclose(kin.jacobian(frame), jw[:, cols], atol=1e-9)
        # and its LOCAL Jacobian is the body Jacobian
        jl = pin.getFrameJacobian(pmodel, pdata, fid, pin.ReferenceFrame.LOCAL)
        np.testing.assert_allclose(kin.jacobian(frame, "body"), jl[:, cols], atol=1e-9)
        # LOCAL_WORLD_ALIGNED linear part is the origin (point) velocity in the world frame
        ja = pin.getFrameJacobian(pmodel, pdata, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(kin.jacobian(frame, "point"), ja[:3, cols], atol=1e-9)


def test_world_jacobian_is_spatial_velocity_numerically(pr2: RobotModel, pin_model) -> None:
    """The claim behind the comparison: pinocchio's WORLD Jacobian maps q̇ to (ġ g⁻¹)^∨."""
    pmodel, pdata = pin_model
    q = random_q(pr2, 7)
    qdot = np.random.default_rng(7).normal(size=pr2.nq)
    fid = pmodel.getFrameId("r_gripper_tool_frame")

    def pose(x: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(pmodel, pdata, to_pin_q(pr2, pmodel, x))
        return pdata.oMf[fid].homogeneous.copy()

    eps = 1e-6
    g = pose(q)
    dg = (pose(q + eps * qdot) - pose(q - eps * qdot)) / (2 * eps)
    xi = dg @ np.linalg.inv(g)
    v_fd = np.r_[xi[:3, 3], xi[2, 1], xi[0, 2], xi[1, 0]]
    pin.computeJointJacobians(pmodel, pdata, to_pin_q(pr2, pmodel, q))
    pin.updateFramePlacements(pmodel, pdata)
    jw = pin.getFrameJacobian(pmodel, pdata, fid, pin.ReferenceFrame.WORLD)
    qdot_pin = np.zeros(pmodel.nv)
    qdot_pin[v_columns(pr2, pmodel)] = qdot
    np.testing.assert_allclose(jw @ qdot_pin, v_fd, atol=1e-8)


def test_planar_base_model_equals_urdf_with_explicit_base(pr2: RobotModel) -> None:
    """planar_base=True is the same robot as a URDF with the three base joints written out."""
    from vkctask.urdf import load_urdf

    explicit = RobotModel.from_tree(load_urdf("pr2_planar.urdf", text=planar_urdf_text(pr2)))
    assert explicit.joint_names == pr2.joint_names
    q = random_q(pr2, 9)
    for frame in FRAMES:
        np.testing.assert_allclose(explicit.fk(q, frame), pr2.fk(q, frame), atol=1e-14)
        np.testing.assert_allclose(explicit.jacobian(q, frame), pr2.jacobian(q, frame), atol=1e-14)
