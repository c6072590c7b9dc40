"""Forward kinematics against the PR2 check values (shared/reference/pr2-kinematics.md)."""

from __future__ import annotations

import numpy as np
import pytest

from vkctask.errors import ModelError
from vkctask.model import RobotModel

from .conftest import PR2, TWOARM

RIGHT_ARM = [
    "r_shoulder_pan_joint",
    "r_shoulder_lift_joint",
    "r_upper_arm_roll_joint",
    "r_elbow_flex_joint",
    "r_forearm_roll_joint",
    "r_wrist_flex_joint",
    "r_wrist_roll_joint",
]
ARM_Q = (0.3, 0.5, -1.0, -1.0, 2.0, -1.0, 1.0)
CHECK = np.array(
    [
        [0.908531, -0.185447, 0.374408, 0.689505],
        [0.082113, -0.799378, -0.59519, 0.242866],
        [0.40967, 0.571492, -0.711032, 0.817572],
        [0, 0, 0, 1],
    ]
)


@pytest.mark.parametrize("planar", [False, True])
def test_zero_configuration(planar: bool) -> None:
    m = RobotModel.from_urdf(PR2, planar_base=planar)
    q = np.zeros(m.nq)
    for side, y in (("r", -0.188), ("l", 0.188)):
        g = m.relative_pose(q, f"{side}_gripper_tool_frame", "base_footprint")
        np.testing.assert_allclose(g[:3, 3], [0.951, y, 0.790675], atol=1e-9)
        np.testing.assert_allclose(g[:3, :3], np.eye(3), atol=1e-12)


def test_check_pose_free_torso(pr2: RobotModel) -> None:
    q = pr2.q_from({"torso_lift_joint": 0.1, **dict(zip(RIGHT_ARM, ARM_Q, strict=True))})
    g = pr2.relative_pose(q, "r_gripper_tool_frame", "base_footprint")
    np.testing.assert_allclose(g, CHECK, atol=1.5e-6)


def test_check_pose_locked_torso(pr2_locked: RobotModel) -> None:
    m = pr2_locked
    assert "torso_lift_joint" not in m.joint_names
    assert m.nq == 17  # the paper's 3 + 7 + 7
    q = m.q_from(dict(zip(RIGHT_ARM, ARM_Q, strict=True)))
    np.testing.assert_allclose(
        m.relative_pose(q, "r_gripper_tool_frame", "base_footprint"), CHECK, atol=1.5e-6
    )
    with pytest.raises(ModelError, match="locked"):
        m.index("torso_lift_joint")


def test_planar_base_moves_footprint(pr2: RobotModel) -> None:
    q = pr2.q_from({"base_x": 1.0, "base_y": -2.0, "base_theta": 0.5})
    g = pr2.fk(q, "base_footprint")
    c, s = np.cos(0.5), np.sin(0.5)
    np.testing.assert_allclose(g[:3, :3], [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-14)
    np.testing.assert_allclose(g[:3, 3], [1.0, -2.0, 0.0], atol=1e-14)
    assert pr2.root == "world"
    assert pr2.joint_names[:3] == ["base_x", "base_y", "base_theta"]


def test_all_poses_match_fk(twoarm: RobotModel) -> None:
    q = np.linspace(-0.3, 0.4, twoarm.nq)
    kin = twoarm.forward(q)
    poses = kin.all_poses()
    assert set(poses) == set(twoarm.links)
    for link, g in poses.items():
        np.testing.assert_allclose(g, twoarm.fk(q, link), atol=1e-14)


def test_mimic_joint_follows_master(twoarm: RobotModel) -> None:
    # right_finger_joint: prismatic along y of right_tool, q = 0.01 · right_wrist_roll_joint
    q = twoarm.q_from({"right_wrist_roll_joint": 1.5})
    g = twoarm.relative_pose(q, "right_finger", "right_tool")
    np.testing.assert_allclose(g[:3, 3], [0.0, 0.015, 0.0], atol=1e-15)
    assert "right_finger_joint" not in twoarm.joint_names
    assert twoarm.path_joints("right_tool", "right_finger") == ["right_wrist_roll_joint"]


def test_joint_order_and_limits(twoarm: RobotModel, pr2: RobotModel) -> None:
    assert twoarm.joint_names == [
        "torso_yaw_joint",
        "right_shoulder_yaw_joint",
        "right_shoulder_pitch_joint",
        "right_elbow_slide_joint",
        "right_wrist_roll_joint",
        "left_shoulder_yaw_joint",
        "left_shoulder_pitch_joint",
        "left_elbow_slide_joint",
        "left_wrist_roll_joint",
    ]
    i = twoarm.index("right_wrist_roll_joint")
    assert twoarm.is_continuous[i] and np.isinf(twoarm.lower[i]) and np.isinf(twoarm.upper[i])
    assert twoarm.velocity_limit[i] == 3.0
    j = pr2.index("r_shoulder_pan_joint")
    assert (pr2.lower[j], pr2.upper[j], pr2.velocity_limit[j]) == (-2.2854, 0.7146, 2.088)
    assert pr2.is_continuous[pr2.index("base_theta")]
    assert np.isinf(pr2.velocity_limit[pr2.index("base_x")])
    m = RobotModel.from_urdf(PR2, planar_base=True, velocity_limits={"base_x": 1.0})
    assert m.velocity_limit[m.index("base_x")] == 1.0
    np.testing.assert_array_equal(
        twoarm.indices(["torso_yaw_joint", "left_wrist_roll_joint"]), [0, 8]
    )


def test_path_joints(pr2: RobotModel) -> None:
    assert pr2.path_joints("torso_lift_link", "r_gripper_tool_frame") == RIGHT_ARM
    assert pr2.path_joints("world", "torso_lift_link") == [
        "base_x",
        "base_y",
        "base_theta",
        "torso_lift_joint",
    ]
    with pytest.raises(ModelError, match="does not descend"):
        pr2.path_joints("r_gripper_tool_frame", "torso_lift_link")


def test_unknown_names_suggest_close_matches(pr2: RobotModel) -> None:
    q = np.zeros(pr2.nq)
    with pytest.raises(ModelError, match="r_gripper_tool_frame"):
        pr2.fk(q, "r_gripper_tool_fram")
    with pytest.raises(ModelError, match="r_elbow_flex_joint"):
        pr2.index("r_elbow_flx_joint")
    with pytest.raises(ModelError, match="l_wrist_roll_joint"):
        pr2.q_from({"l_wrist_rol_joint": 1.0})
    with pytest.raises(ModelError, match="torso_lift_joint"):
        RobotModel.from_urdf(PR2, locked={"torso_lift": 0.0})
    with pytest.raises(ModelError, match="base_theta"):
        RobotModel.from_urdf(PR2, planar_base=True, velocity_limits={"base_thet": 1.0})
    with pytest.raises(ModelError, match="shape"):
        pr2.fk(np.zeros(3), "torso_lift_link")
    with pytest.raises(ModelError, match="kind"):
        pr2.jacobian(q, "torso_lift_link", kind="analytic")


def test_q_from_default(twoarm: RobotModel) -> None:
    base = np.arange(twoarm.nq, dtype=float)
    q = twoarm.q_from({"torso_yaw_joint": -1.0}, default=base)
    assert q[0] == -1.0
    np.testing.assert_array_equal(q[1:], base[1:])


def test_mimic_of_locked_master_is_fixed() -> None:
    m = RobotModel.from_urdf(TWOARM, locked={"right_wrist_roll_joint": 2.0})
    q = np.zeros(m.nq)
    g = m.relative_pose(q, "right_finger", "right_tool")
    np.testing.assert_allclose(g[:3, 3], [0.0, 0.02, 0.0], atol=1e-15)
    with pytest.raises(ModelError, match="mimic"):
        RobotModel.from_urdf(TWOARM, locked={"right_finger_joint": 0.0})
