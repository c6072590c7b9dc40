"""robot_io: resolved against the robot: default groups, every joint commanded once, clear
errors naming the key, the base twist in the base frame, the clamp ratio."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vkctask.compiler.build import build_model, build_robot
from vkctask.errors import SpecError
from vkctask.ros2.layout import command_layout, dds_topic, resolve_topic
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
FIG5 = ROOT / "specs" / "pr2_fig5.yaml"


@pytest.fixture(scope="module")
def fig5():
    spec = load_spec(FIG5)
    robot, q0, _ = build_robot(spec, build_model(spec))
    return spec, robot, q0


def _with_io(spec, **io):
    return spec.model_copy(update={"robot_io": spec.robot_io.model_validate(io)})


def test_topic_names_resolve_under_the_namespace():
    assert resolve_topic("joint_states") == "/joint_states"
    assert resolve_topic("joint_states", "pr2") == "/pr2/joint_states"
    assert resolve_topic("a/b", "/pr2/") == "/pr2/a/b"
    assert resolve_topic("/tf", "pr2") == "/tf"
    assert dds_topic("cmd_vel", "pr2") == "rt/pr2/cmd_vel"


def test_default_groups_are_the_arms_and_cover_every_joint(fig5):
    spec, robot, _ = fig5
    lay = command_layout(spec, robot, "pr2")
    assert [g.topic for g in lay.groups] == [
        "/pr2/right_arm_velocity_controller/commands",
        "/pr2/left_arm_velocity_controller/commands",
    ]
    assert lay.groups[0].joints == robot.arms[0].joints
    commanded = sorted(int(i) for g in lay.groups for i in g.index)
    assert lay.base_index is not None
    assert sorted(commanded + lay.base_index.tolist()) == list(range(robot.model.nq))
    assert lay.topics["base_command"] == "/pr2/cmd_vel"
    assert lay.timeouts == {"joint_states": 0.1, "wrench": 0.1, "odometry": 0.1}
    assert "base_x" not in lay.measured and "r_wrist_roll_joint" in lay.measured


def test_unlocked_torso_gets_its_own_group():
    spec = load_spec(FIG5, overrides=["robot.locked={}"])
    robot, _, _ = build_robot(spec, build_model(spec))
    lay = command_layout(spec, robot)
    assert lay.groups[-1].topic == "/torso_velocity_controller/commands"
    assert lay.groups[-1].joints == ("torso_lift_joint",)


def test_bad_groups_name_the_key(fig5):
    spec, robot, _ = fig5
    right, left = robot.arms[0].joints, robot.arms[1].joints
    bad = _with_io(
        spec,
        groups=[
            {"topic": "right/commands", "joints": [*right, "head_pan_joint"]},
            {"topic": "left/commands", "joints": [*left, right[0], "base_x"]},
        ],
    )
    with pytest.raises(SpecError) as err:
        command_layout(bad, robot)
    text = str(err.value)
    assert "robot_io.groups[0].joints[7]: 'head_pan_joint' is not a joint the controller" in text
    dup = "robot_io.groups[1].joints[7]: 'r_shoulder_pan_joint' is already in robot_io.groups[0]"
    assert dup in text
    assert "robot_io.groups[1].joints[8]: 'base_x' is a planar-base joint" in text
    missing = _with_io(spec, groups=[{"topic": "right/commands", "joints": list(right)}])
    with pytest.raises(SpecError, match=r"robot_io.groups: no group commands l_shoulder_pan_joint"):
        command_layout(missing, robot)
    frame = _with_io(spec, wrench={"frame": "r_gripper_tool_fram"})
    with pytest.raises(SpecError, match=r"robot_io.wrench.frame: 'r_gripper_tool_fram' is neither"):
        command_layout(frame, robot)


def test_groups_in_the_controllers_order(fig5):
    spec, robot, _ = fig5
    right, left = robot.arms[0].joints, robot.arms[1].joints
    io = _with_io(
        spec,
        groups=[
            {"topic": "/both/commands", "joints": [*reversed(left), *right]},
        ],
    )
    lay = command_layout(io, robot)
    names = [robot.model.joint_names[i] for i in lay.groups[0].index]
    assert names == [*reversed(left), *right]


@functools.cache
def _fig5_layout():
    """Built once: a hypothesis example must not rebuild the robot (its deadline)."""
    spec = load_spec(FIG5)
    robot, q0, _ = build_robot(spec, build_model(spec))
    return command_layout(spec, robot), q0


@given(
    th=st.floats(-np.pi, np.pi),
    v=st.lists(st.floats(-2, 2), min_size=3, max_size=3),
)
def test_base_twist_is_the_world_rates_in_the_base_frame(th, v):
    lay, q0 = _fig5_layout()
    assert lay.base_index is not None
    q = q0.copy()
    q[lay.base_index[2]] = th
    qdot = np.zeros_like(q)
    qdot[lay.base_index] = v
    vx, vy, wz = lay.base_twist(q, qdot)
    # the base frame's x axis is (cos θ, sin θ) in the world
    assert vx == pytest.approx(np.cos(th) * v[0] + np.sin(th) * v[1], abs=1e-12)
    assert wz == v[2]
    np.testing.assert_allclose(lay.world_rates(th, vx, vy, wz), v, atol=1e-12)


def test_clamp_ratio_is_the_worst_limit_ratio(fig5):
    spec, robot, q0 = fig5
    lay = command_layout(spec, robot)
    qdot = np.zeros(robot.model.nq)
    assert lay.clamp_ratio(q0, qdot) == 0.0
    j = robot.model.index("r_elbow_flex_joint")
    qdot[j] = 3.0 * lay.limits[j]
    assert lay.clamp_ratio(q0, qdot) == pytest.approx(3.0)
    qdot[:] = 0.0
    assert lay.base_index is not None
    _ix, iy, it = lay.base_index
    q = q0.copy()
    q[it] = np.pi / 2  # facing +y: a world-y rate is the base's forward speed
    qdot[iy] = 2.0 * spec.robot.planar_base.linear_velocity
    assert lay.clamp_ratio(q, qdot) == pytest.approx(2.0)
    qdot[iy], qdot[it] = 0.0, 0.5 * spec.robot.planar_base.angular_velocity
    assert lay.clamp_ratio(q, qdot) == pytest.approx(0.5)
