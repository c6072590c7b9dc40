"""URDF parsing: meshes are never loaded, unsupported joints and broken trees are clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vkctask.errors import ModelError
from vkctask.model import RobotModel
from vkctask.urdf import load_urdf

BASE = """<?xml version="1.0"?>
<robot name="t">
  <link name="a">
    <visual><geometry><mesh filename="package://nowhere/meshes/a.dae"/></geometry></visual>
    <collision><geometry><mesh filename="package://nowhere/meshes/a.stl"/></geometry></collision>
  </link>
  <link name="b"/>
  {joints}
</robot>
"""
REVOLUTE = """<joint name="j" type="revolute"><parent link="a"/><child link="b"/>
  <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/>
  <limit lower="-1" upper="1" effort="1" velocity="2"/></joint>"""


def write(tmp_path: Path, joints: str) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(BASE.format(joints=joints))
    return path


def test_package_meshes_are_ignored(tmp_path: Path) -> None:
    model = RobotModel.from_urdf(write(tmp_path, REVOLUTE))
    assert model.joint_names == ["j"]
    np.testing.assert_allclose(model.fk(np.array([0.0]), "b")[:3, 3], [0, 0, 0.5])


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_floating_and_planar_joints_are_clear_errors(tmp_path: Path, kind: str) -> None:
    joints = f'<joint name="j" type="{kind}"><parent link="a"/><child link="b"/></joint>'
    with pytest.raises(ModelError, match=f"'j' has type '{kind}'.*planar_base"):
        load_urdf(write(tmp_path, joints))


def test_broken_files_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="not found"):
        load_urdf(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ModelError, match="cannot parse URDF"):
        load_urdf(bad)
    mimic = REVOLUTE.replace("</joint>", '<mimic joint="ghost"/></joint>')
    with pytest.raises(ModelError, match="mimics unknown 'ghost'"):
        load_urdf(write(tmp_path, mimic))
