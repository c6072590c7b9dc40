"""`vkc plot --figure scene --at ...`: stills of the logged scene, placed by /tf."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import MakeLog
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
from typer.testing import CliRunner

import vkctask.cli.plot_cmd  # noqa: F401  (registers the command on app)
from vkctask.cli import app
from vkctask.log import LogReader
from vkctask.plot import build_figures, make_runs
from vkctask.plot.scene import frame_poses, scene_entities
from vkctask.sim import run_spec
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[2] / "specs"
runner = CliRunner()


@pytest.fixture(scope="module")
def fig5_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("still") / "fig5.mcap"
    run_spec(load_spec(SPECS / "pr2_fig5.yaml"), log_path=path, duration=1.3)
    return path


def _polys(ax: object) -> int:
    polys = [c for c in ax.collections if isinstance(c, Poly3DCollection)]  # type: ignore[attr-defined]
    return sum(len(c.get_facecolor()) for c in polys)


def _segments(c: Line3DCollection) -> list[np.ndarray]:
    # the 3D segments as given (get_segments() holds the 2D projection once drawn)
    return [np.asarray(s) for s in c._segments3d]  # type: ignore[attr-defined]


def test_still_draws_the_scene_at_each_time(fig5_log: Path) -> None:
    figures, errors, warnings = build_figures(
        make_runs([LogReader(fig5_log)]), ["scene"], at=[0.0, 1.25]
    )
    assert errors == {} and warnings == {}
    axes = figures["scene"].axes
    assert [ax.get_title() for ax in axes] == ["t = 0.00 s", "t = 1.25 s"]
    # At t = 0 the sine wrench is zero (no arrows); at 1.25 s it peaks: two cones more.
    assert _polys(axes[1]) == _polys(axes[0]) + 2 * 12
    assert _polys(axes[0]) > 500  # 16 links of primitives, floor, pillar, object
    # lines: the VKC line, plus the two arrow shafts at 1.25 s
    lines = [len(_segments(c)) for c in axes[1].collections if isinstance(c, Line3DCollection)]
    assert lines == [3]


def test_frame_poses_compose_tf_and_follow_time(fig5_log: Path) -> None:
    tf = LogReader(fig5_log).messages("/tf")
    p0, p1 = frame_poses(tf, 0.0), frame_poses(tf, 1.25)
    assert np.allclose(p0["world"], np.eye(4))
    # the base moves away from the pillar (Eq. (10)): base_footprint's x changes over time
    assert p1["base_footprint"][0, 3] != p0["base_footprint"][0, 3]
    # composed: the tool in world = base_footprint ∘ ... ∘ tool; rotation stays orthonormal
    r = p1["r_gripper_tool_frame"][:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-9)


def test_scene_entities_replace_by_id_and_honour_deletions() -> None:
    def msg(ids: list[str], deletions: list[dict[str, object]] | None = None) -> dict:
        return {"deletions": deletions or [], "entities": [{"id": i, "v": t} for i in ids]}

    t = 0
    msgs = [(0.0, msg(["a", "b"]))]
    t = 1
    msgs.append((1.0, msg(["a"])))
    msgs.append((2.0, msg([], [{"type": 0, "id": "b"}])))
    msgs.append((3.0, msg(["c"], [{"type": 1, "id": ""}])))
    assert {k: e["v"] for k, e in scene_entities(msgs, 0.5).items()} == {"a": 0, "b": 0}
    assert {k: e["v"] for k, e in scene_entities(msgs, 1.5).items()} == {"a": 1, "b": 0}
    assert set(scene_entities(msgs, 2.0)) == {"a"}
    assert set(scene_entities(msgs, 9.0)) == {"c"}


def test_log_without_scene_is_drawn_from_tf_with_a_warning(make_log: MakeLog) -> None:
    path = make_log("old.mcap")
    figures, errors, warnings = build_figures(make_runs([LogReader(path)]), ["scene"], at=[1.0])
    assert errors == {}
    assert warnings["scene"] == [
        f"{path} has no /scene/robot: the robot is drawn from /tf as sticks"
    ]
    (ax,) = figures["scene"].axes
    (sticks,) = [c for c in ax.collections if isinstance(c, Line3DCollection)]
    (seg,) = _segments(sticks)
    np.testing.assert_allclose(seg, [[0, 0, 0], [0.1, 0, 0]], atol=1e-12)  # world → base at t=1


def test_cli_scene_at_times_and_bad_times(fig5_log: Path, tmp_path: Path) -> None:
    result = runner.invoke(
        app, ["plot", str(fig5_log), "--figure", "scene", "--at", "0,0.5", "-o", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    assert result.stdout.strip() == f"wrote {tmp_path / 'fig5_scene.png'}"
    result = runner.invoke(app, ["plot", str(fig5_log), "--figure", "scene", "--at", "30"])
    assert result.exit_code == 0
    assert "t = 30 s is outside fig5.mcap (0 … 1.295 s): drawn at 1.295 s" in result.stderr
    for bad in ("0,ten", "-1", ",", "inf"):
        result = runner.invoke(app, ["plot", str(fig5_log), "--figure", "scene", "--at", bad])
        assert result.exit_code == 2, bad
        assert "--at" in result.stderr
