"""`vkc serve` and `vkc robot-sim` without the ros2 extra, and with a wrong robot_io: one
clear error each, no traceback."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from vkctask.cli import main

ROOT = Path(__file__).resolve().parents[2]
FIG5 = ROOT / "specs" / "pr2_fig5.yaml"


def _run(monkeypatch: pytest.MonkeyPatch, *args: str) -> int:
    monkeypatch.setattr(sys, "argv", ["vkc", *args])
    with pytest.raises(SystemExit) as exit_:
        main()
    return int(exit_.value.code or 0)


@pytest.mark.parametrize("command", ["serve", "robot-sim"])
def test_without_cyclonedds_the_error_says_how_to_install(monkeypatch, capsys, command):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "cyclonedds" else real(name, *a),
    )
    assert _run(monkeypatch, command, str(FIG5)) == 1
    err = capsys.readouterr().err
    assert err.strip() == "error: ROS 2 support needs CycloneDDS: pip install 'vkctask[ros2]'"


def test_a_bad_group_is_one_located_line(monkeypatch, capsys, dds_env):
    groups = '[{topic: "a/commands", joints: [r_shoulder_pan_joint, nope]}]'
    code = _run(
        monkeypatch, "serve", str(FIG5), "--domain", "231", "--no-log", "--set",
        f"robot_io.groups={groups}",
    )  # fmt: skip
    assert code == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[0] == (
        f"{FIG5}: robot_io.groups[0].joints[1]: 'nope' is not a joint the controller commands"
    )
    assert "Traceback" not in "\n".join(lines)
