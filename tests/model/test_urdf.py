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
    bad.write_text("<robot name='x'>\n<link name='a'>")
    with pytest.raises(ModelError, match="not well-formed XML: line 2, column 16: Premature end"):
        load_urdf(bad)
    mimic = REVOLUTE.replace("</joint>", '<mimic joint="ghost"/></joint>')
    with pytest.raises(ModelError, match="mimics unknown 'ghost'"):
        load_urdf(write(tmp_path, mimic))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "is empty"),
        ("  \n\n", "is empty"),
        ("hello world", "not well-formed XML: line 1, column 1: Start tag expected"),
        ('<?xml version="1.0"?>\n', "not well-formed XML: line 2, column 1"),
        ("<robot name='x'>\n  <link name='a'>\n</robot>", r"line 3, column 9: .*tag mismatch"),
        ("<sdf version='1.6'/>", "the root element is <sdf>, expected <robot>"),
        ("<robot/>", "<robot> needs a name attribute"),
        ("<robot name='x'>\n<link/></robot>", r":2: <link> needs a name attribute"),
        (
            "<robot name='x'><link name='a'/>\n<joint name='j'><parent link='a'/></joint></robot>",
            r":2: <joint> 'j' needs a type attribute",
        ),
        (
            "<robot name='x'><link name='a'/>\n<joint name='j' type='fixed'><parent link='a'/>"
            "</joint></robot>",
            r":2: <joint> 'j' needs <child link",
        ),
    ],
)
def test_unreadable_urdf_is_one_line_and_no_parser_noise(
    tmp_path: Path, capfd: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    path = tmp_path / "r.urdf"
    path.write_text(text)
    with pytest.raises(ModelError, match=message) as info:
        load_urdf(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # yourdfpy's "Using different parsing approach." is gone
