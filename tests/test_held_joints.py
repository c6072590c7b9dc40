"""Commands carry only the controlled joints (issue 14, item 9).

A robot has joints that no task moves: a head, grippers and their fingers, wheels. They are
not on the paths root → torso → tool, so the controller cannot use them; in ``q`` and in the
commands they would be "velocity 0.0", which a driver actively holds. They are held instead:
out of ``q``, out of every command, listed apart at the position they keep (the spec's
``robot.initial`` value, or 0 moved into the URDF limits), and still on ``/tf``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from vkctask.compiler.build import build_model, uncontrolled_joints
from vkctask.controller import Controller
from vkctask.errors import ModelError
from vkctask.log import LogReader
from vkctask.model import RobotModel
from vkctask.sim import run_spec
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]
TWOARM_URDF = ROOT / "robots" / "twoarm" / "twoarm.urdf"
TWOARM_SPEC = ROOT / "specs" / "twoarm_vkc.yaml"

#: A head on the torso, a gripper with a mimic finger below the right tool frame, a wheel on
#: the base: movable joints on no controlled path.
EXTRA = """
  <link name="head_link"><inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="head_pan_joint" type="revolute">
    <parent link="torso_link"/><child link="head_link"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.0" upper="1.0" effort="1" velocity="1"/>
  </joint>
  <link name="right_gripper_link"/>
  <joint name="right_gripper_joint" type="revolute">
    <parent link="right_tool"/><child link="right_gripper_link"/>
    <origin xyz="0.02 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.1" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <link name="right_gripper_finger_link"/>
  <joint name="right_gripper_finger_joint" type="revolute">
    <parent link="right_gripper_link"/><child link="right_gripper_finger_link"/>
    <origin xyz="0.03 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
    <mimic joint="right_gripper_joint" multiplier="2.0" offset="0.1"/>
  </joint>
  <link name="wheel_link"/>
  <joint name="wheel_joint" type="continuous">
    <parent link="base_link"/><child link="wheel_link"/>
    <origin xyz="0 0.2 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
  </joint>
"""
HELD = {"head_pan_joint": 0.25, "right_gripper_joint": 0.1, "wheel_joint": 0.0}


@pytest.fixture()
def spec_path(tmp_path: Path) -> Path:
    """twoarm_vkc on the twoarm URDF with the extra joints; the head starts turned by 0.25."""
    text = TWOARM_URDF.read_text(encoding="utf-8")
    (tmp_path / "robot.urdf").write_text(text.replace("</robot>", EXTRA + "</robot>"))
    data = yaml.safe_load(TWOARM_SPEC.read_text(encoding="utf-8"))
    data["robot"]["urdf"] = "robot.urdf"
    data["robot"]["initial"]["head_pan_joint"] = 0.25
    data["simulation"]["duration"] = 0.05
    data["expect"] = []
    data["output"] = {"log": "run.mcap"}
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def test_q_holds_the_controlled_joints_and_the_rest_is_held(spec_path: Path) -> None:
    spec = load_spec(spec_path)
    model = build_model(spec)
    plain = build_model(load_spec(TWOARM_SPEC))
    assert model.joint_names == plain.joint_names  # the extra joints added nothing to q
    assert model.held == HELD  # the head at its initial value, the gripper moved into [0.1, 0.5]
    assert uncontrolled_joints(spec, spec.urdf_tree()) == HELD
    with pytest.raises(ModelError, match=r"'head_pan_joint' is not controlled.*held at 0\.25"):
        model.index("head_pan_joint")


def test_held_joints_keep_their_position_in_the_kinematics(spec_path: Path) -> None:
    """Every link, the held ones' and the mimic finger's included, is where the full model puts
    it with the held joints at their positions."""
    spec = load_spec(spec_path)
    model = build_model(spec)
    full = RobotModel.from_tree(spec.urdf_tree())
    assert set(HELD) <= set(full.joint_names)
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.5, 0.5, model.nq)
    qf = full.q_from({**dict(zip(model.joint_names, q, strict=True)), **HELD})
    kin, kin_full = model.forward(q), full.forward(qf)
    for link in ("head_link", "right_gripper_finger_link", "wheel_link", "right_tool", "left_tool"):
        np.testing.assert_allclose(kin.pose(link), kin_full.pose(link), atol=1e-12)


def test_commands_and_the_log_carry_only_controlled_joints(spec_path: Path) -> None:
    spec = load_spec(spec_path)
    c = Controller.from_spec(spec)
    assert c.held_joints == HELD
    cmd = c.step(c.initial_state(), np.zeros(6), 0.0)
    assert list(cmd.velocities()) == c.joint_names
    assert not set(HELD) & set(cmd.velocities())

    result = run_spec(spec)
    log = LogReader(result.log_path)
    meta = log.metadata["vkctask"]
    assert meta["held_joints"] == "head_pan_joint=0.25 right_gripper_joint=0.1 wheel_joint=0"
    _, js = log.messages("/joint_states")[0]
    assert js["name"] == c.joint_names
    frames = {t["child_frame_id"] for _, m in log.messages("/tf") for t in m["transforms"]}
    assert {"head_link", "right_gripper_finger_link", "wheel_link"} <= frames


def test_robot_io_commands_no_held_joint(spec_path: Path) -> None:
    """The default command groups are the arms' (no group for a head at velocity 0)."""
    from vkctask.ros2.layout import command_layout

    spec = load_spec(spec_path)
    c = Controller.from_spec(spec)
    lay = command_layout(spec, c.robot)
    commanded = [j for g in lay.groups for j in g.joints]
    assert sorted(commanded) == sorted(j for a in c.robot.arms for j in a.joints) + sorted(
        n for n in c.joint_names if n not in {j for a in c.robot.arms for j in a.joints}
    )
    assert not set(HELD) & set(commanded)


def _tiago_dual() -> Path | None:
    base = Path(sys.prefix) / "lib"
    hits = sorted(
        base.glob(
            "python3*/site-packages/cmeel.prefix/share/example-robot-data/robots/"
            "tiago_description/robots/tiago_dual.urdf"
        )
    )
    return hits[0] if hits else None


def test_tiago_dual_q_is_the_base_torso_and_two_arms(tmp_path: Path) -> None:
    """TIAGo++ (example-robot-data, the test extra): 101 movable URDF joints (wheels, casters,
    head, two five-finger hands); q had 104 entries with the planar base, now 3 + 1 + 7 + 7."""
    urdf = _tiago_dual()
    if urdf is None:
        if os.environ.get("CI"):
            raise AssertionError("example-robot-data (the test extra) is not installed")
        pytest.skip("example-robot-data is not installed")
    data = yaml.safe_load((ROOT / "specs" / "pr2_fig4_vkc.yaml").read_text(encoding="utf-8"))
    data["robot"].update(
        urdf=str(urdf),
        torso="torso_lift_link",
        arms=[
            {"name": "right", "tip": "arm_right_tool_link"},
            {"name": "left", "tip": "arm_left_tool_link"},
        ],
        locked={},
        initial={},
    )
    path = tmp_path / "tiago.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    model = build_model(load_spec(path))
    arms = [f"arm_{s}_{k}_joint" for s in ("right", "left") for k in range(1, 8)]
    assert sorted(model.joint_names) == sorted(
        ["base_x", "base_y", "base_theta", "torso_lift_joint", *arms]
    )
    assert len(model.held) == 101 - 15
    assert {"head_1_joint", "wheel_left_joint", "hand_right_index_flex_3_joint"} <= set(model.held)
