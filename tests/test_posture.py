"""The initial posture: ``assess`` (what ``vkc validate`` reports) and ``improve`` (``vkc
posture``): γ_m (9), singular values, γ_dm (12), joint room, separation, warnings; a better
posture that keeps the grasp, the limits and the requested separation."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest
import yaml

from vkctask.errors import VkcError
from vkctask.metrics import closed_loop_error, dual_arm_manipulability
from vkctask.posture import Arms, assess, improve
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]
FIG5 = ROOT / "specs" / "pr2_fig5.yaml"


def _vkc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vkctask", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )


def test_assess_reports_the_shipped_posture_without_warnings() -> None:
    spec = load_spec(FIG5)
    report = assess(spec)
    arms = Arms.of(spec)
    q = arms.model.q_from(dict(spec.robot.initial))
    (g1, g2), (j1, j2) = arms.poses_and_jacobians(q)
    for arm, jac in zip(report.arms, (j1, j2), strict=True):
        s = np.linalg.svd(jac, compute_uv=False)
        assert arm.sigma_min == pytest.approx(s[-1]) and arm.sigma_max == pytest.approx(s[0])
        assert arm.gamma == pytest.approx(np.prod(s))  # √det(J Jᵀ), Eq. (9)
    assert report.dual == pytest.approx(dual_arm_manipulability(j1, j2))
    assert report.separation == pytest.approx(np.linalg.norm(g1[:3, 3] - g2[:3, 3]))
    names = [j.name for j in report.joints]
    assert "r_elbow_flex_joint" in names and "base_x" not in names  # unlimited: no room
    assert "r_forearm_roll_joint" not in names  # continuous
    assert report.warnings == []


def test_a_straight_elbow_at_its_limit_is_warned_about() -> None:
    spec = load_spec(FIG5, overrides=["robot.initial.r_elbow_flex_joint=0.0"])
    report = assess(spec)
    right = report.arms[0]
    assert right.sigma_min < 0.05 < report.arms[1].sigma_min
    assert report.warnings == [
        "arm `right` is near a singularity: smallest singular value of its Jacobian "
        f"{right.sigma_min:.3g} < 0.05 (try `vkc posture`)",
        "joint `r_elbow_flex_joint` is 0 from its upper limit 0 (closer than 0.116)",
    ]


def _grasp(spec_overrides: list[str]) -> np.ndarray:
    spec = load_spec(FIG5, overrides=spec_overrides)
    arms = Arms.of(spec)
    (g1, g2), _ = arms.poses_and_jacobians(arms.model.q_from(dict(spec.robot.initial)))
    return np.linalg.inv(g1) @ g2


@pytest.mark.parametrize("separation", [None, 0.3])
def test_improve_keeps_the_grasp_and_the_limits_and_raises_dual_manipulability(
    separation: float | None,
) -> None:
    spec = load_spec(FIG5)
    result = improve(spec, separation=separation)
    ref = _grasp([])
    if separation is not None:
        ref[:3, 3] *= separation / np.linalg.norm(ref[:3, 3])
    arms = Arms.of(spec)
    (g1, g2), (j1, j2) = arms.poses_and_jacobians(result.q)
    et, er = closed_loop_error(g1, g2, ref)  # an independent check of the grasp
    assert et < 1e-6 and er < 1e-6
    assert result.after.separation == pytest.approx(np.linalg.norm(ref[:3, 3]), abs=1e-6)
    assert dual_arm_manipulability(j1, j2) == pytest.approx(result.after.dual)
    assert result.after.dual > 1.3 * result.before.dual
    assert result.after.warnings == []  # the room assess asks for is kept
    model = arms.model
    for name, value in result.initial.items():
        i = model.index(name)
        assert model.lower[i] <= value <= model.upper[i]
    moved = set(result.initial) - set(spec.robot.initial)
    assert moved <= {model.joint_names[i] for i in np.concatenate(arms.index)}


def test_improve_refuses_what_it_cannot_do() -> None:
    with pytest.raises(VkcError, match="fewer than the 6 of a twist"):
        improve(load_spec(ROOT / "specs" / "twoarm_vkc.yaml"))
    with pytest.raises(VkcError, match="separation must be > 0"):
        improve(load_spec(FIG5), separation=0.0)
    with pytest.raises(VkcError, match="no posture found that holds the grasp"):
        improve(load_spec(FIG5), separation=3.0)  # farther apart than the arms reach


def test_vkc_posture_prints_robot_initial_that_validates_better() -> None:
    proc = _vkc("posture", str(FIG5), "--separation", "0.25")
    assert proc.returncode == 0, proc.stderr
    data = yaml.safe_load(proc.stdout)
    assert proc.stdout.startswith("# vkc posture ") and list(data) == ["robot"]
    initial = data["robot"]["initial"]
    value = "{" + ", ".join(f"{k}: {v!r}" for k, v in initial.items()) + "}"
    better = load_spec(FIG5, overrides=[f"robot.initial={value}"])
    report = assess(better)
    assert report.separation == pytest.approx(0.25, abs=1e-4)
    assert report.dual > assess(load_spec(FIG5)).dual and report.warnings == []
    assert "before (robot.initial):" in proc.stderr and "after:" in proc.stderr


def test_vkc_validate_prints_the_posture_report_and_warnings() -> None:
    proc = _vkc("validate", str(FIG5), "--set", "robot.initial.l_elbow_flex_joint=-0.01")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout.splitlines()
    assert out[0].startswith(f"{FIG5}: ok (") and out[1] == "posture (robot.initial):"
    assert out[2].startswith("  arm right (r_gripper_tool_frame): γ_m (9) 0.121")
    assert any(line.startswith("  dual-arm γ_dm (12) ") for line in out)
    assert any(line.split()[0] == "l_elbow_flex_joint" for line in out[5:])
    singular, limit = proc.stderr.splitlines()  # a nearly straight elbow: both warnings
    assert singular.startswith("warning: arm `left` is near a singularity: smallest singular")
    assert limit == (
        "warning: joint `l_elbow_flex_joint` is 0.01 from its upper limit 0 (closer than 0.116)"
    )


def _tutorial_baxter(tmp_path: Path) -> Path:
    """The tutorial's Baxter spec (docs/tutorial.md, step 3) next to Baxter's URDF from the
    ``example-robot-data`` test extra."""
    purelib = Path(sysconfig.get_paths()["purelib"])
    urdf = purelib / "cmeel.prefix/share/example-robot-data/robots/baxter_description/urdf"
    if not (urdf / "baxter.urdf").exists():
        if os.environ.get("CI"):
            pytest.fail("example-robot-data (the test extra) is not installed")
        pytest.skip("example-robot-data (the test extra) is not installed")
    page = (ROOT / "docs" / "tutorial.md").read_text(encoding="utf-8")
    block = re.search(
        r"<!-- file: my_baxter/baxter.yaml -->\n```yaml\n(.*?)^```", page, re.S | re.M
    )
    assert block is not None
    (tmp_path / "baxter.urdf").symlink_to(urdf / "baxter.urdf")
    spec = tmp_path / "baxter.yaml"
    spec.write_text(block[1], encoding="utf-8")
    return spec


def test_only_the_controlled_joints_are_reported(tmp_path: Path) -> None:
    """Baxter's head and gripper fingers are on neither arm's path: the controller never moves
    them, so their room to a limit (the fingers rest at their lower limit) is not reported."""
    spec = load_spec(_tutorial_baxter(tmp_path))
    arms = Arms.of(spec)
    report = assess(spec, arms=arms)
    names = {j.name for j in report.joints}
    model = arms.model
    # Not in q at all: nothing controls them, so the model holds them (issue 14, item 9).
    assert {"head_pan", "r_gripper_l_finger_joint"} <= set(model.held)
    assert not {"head_pan", "r_gripper_l_finger_joint"} & set(model.joint_names)
    assert names == {model.joint_names[i] for i in (*arms.index[0], *arms.index[1])}
    assert not [w for w in report.warnings if "finger" in w or "head" in w]
