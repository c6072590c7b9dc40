"""The 3D scene: Foxglove's SceneUpdate schema verbatim, every message of a run validates,
entity ids are stable, the object frame is the tools' midpoint, arrows point along the wrench,
missing meshes give a scene and one warning, meshes become GLB, and the scene stays small."""

from __future__ import annotations

import base64
import io
import json
from functools import cache
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest

from vkctask.log import LogReader, LogWriter, scene
from vkctask.log.transforms import quaternion_from_rotation, rotation_from_quaternion
from vkctask.model.lie import exp_so3
from vkctask.model.vkc import midpoint_frame
from vkctask.sim import run_spec
from vkctask.sim.scenario import wrench_scenario
from vkctask.spec import load_spec
from vkctask.urdf import load_urdf

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "specs"
# foxglove-sdk schemas/jsonschema/SceneUpdate.json, the upstream file byte for byte (a test
# copy, so that the schema the package ships is checked against what Foxglove publishes).
UPSTREAM_SCENE_UPDATE = ROOT / "tests" / "data" / "foxglove" / "SceneUpdate.json"


@cache
def validator() -> jsonschema.protocols.Validator:
    schema = json.loads(UPSTREAM_SCENE_UPDATE.read_text())
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def errors(message: dict[str, Any]) -> list[str]:
    return [f"{list(e.absolute_path)}: {e.message}" for e in validator().iter_errors(message)]


@pytest.fixture(scope="module")
def fig5_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scene") / "fig5.mcap"
    run_spec(load_spec(SPECS / "pr2_fig5.yaml"), log_path=path, duration=0.5)
    return path


def test_shipped_schema_is_foxgloves_verbatim() -> None:
    shipped = ROOT / "vkctask" / "log" / "foxglove" / "SceneUpdate.json"
    assert shipped.read_bytes() == UPSTREAM_SCENE_UPDATE.read_bytes()
    assert scene.scene_update_schema() == json.loads(UPSTREAM_SCENE_UPDATE.read_text())
    assert scene.scene_update_schema()["title"] == scene.SCENE_SCHEMA_NAME


def test_validator_rejects_a_broken_entity() -> None:
    good = scene.object_update([np.eye(4), np.eye(4)])
    assert errors(good) == []
    bad = json.loads(json.dumps(good))
    del bad["entities"][0]["frame_locked"]
    bad["entities"][0]["cubes"][0]["size"]["x"] = "wide"
    assert len(errors(bad)) == 2


def test_every_scene_message_of_a_run_validates(fig5_log: Path) -> None:
    log = LogReader(fig5_log)
    names = log.schema_names()
    for topic in scene.SCENE_TOPICS:
        assert names[topic] == "foxglove.SceneUpdate", topic
        assert log.schema(topic) == json.loads(UPSTREAM_SCENE_UPDATE.read_text())
        for _, msg in log.messages(topic):
            assert errors(msg) == [], topic
    assert names["/robot_description"] == "std_msgs/String"
    ((t, desc),) = log.messages("/robot_description")
    assert t == 0.0 and desc["data"] == (ROOT / "robots/pr2/pr2.urdf").read_text()
    jsonschema.validate(desc, log.schema("/robot_description"))


def test_static_topics_once_per_tick_topics_every_logged_tick(fig5_log: Path) -> None:
    log = LogReader(fig5_log)
    counts = log.topics()
    for topic in ("/scene/robot", "/scene/world", "/scene/object", "/robot_description"):
        assert counts[topic] == 1 and log.messages(topic)[0][0] == 0.0, topic
    assert counts["/scene/wrench"] == counts["/wrench"] == 100
    assert counts["/scene/vkc"] == counts["/tf"] == 100


def test_entity_ids_are_stable_and_frames_are_in_tf(fig5_log: Path) -> None:
    log = LogReader(fig5_log)
    frames = {"world"} | {tr["child_frame_id"] for tr in log.messages("/tf")[0][1]["transforms"]}
    assert {"vkc", scene.OBJECT_FRAME} <= frames
    for topic, expected in (
        ("/scene/wrench", [("wrench", "vkc")]),
        ("/scene/vkc", [("vkc/chain", "torso_lift_link")]),
    ):
        for _, msg in log.messages(topic):
            assert [(e["id"], e["frame_id"]) for e in msg["entities"]] == expected
    ((_, robot),) = log.messages("/scene/robot")
    ids = [e["id"] for e in robot["entities"]]
    assert len(ids) == len(set(ids))
    assert all(e["frame_locked"] and e["frame_id"] in frames for e in robot["entities"])
    # The shipped PR2 has primitives: base, torso, and seven arm links on each side.
    assert len(ids) == 16 and "robot/base_link" in ids and "robot/r_wrist_roll_link" in ids
    ((_, world),) = log.messages("/scene/world")
    assert [e["id"] for e in world["entities"]] == ["world/floor", "world/obstacle/pillar"]
    pillar = world["entities"][1]["cylinders"][0]
    assert pillar["size"]["x"] == pytest.approx(0.6) and pillar["pose"]["position"]["x"] == 1.2


def test_object_frame_is_the_tools_midpoint_in_tf(fig5_log: Path) -> None:
    from vkctask.plot.scene import frame_poses

    log = LogReader(fig5_log)
    tf = log.messages("/tf")
    for t in (0.0, 1.0):
        poses = frame_poses(tf, t)
        expected = midpoint_frame(poses["r_gripper_tool_frame"], poses["l_gripper_tool_frame"])
        np.testing.assert_allclose(poses[scene.OBJECT_FRAME], expected, atol=1e-9)


def random_pose(rng: np.random.Generator, angle: float | None = None) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    g = np.eye(4)
    g[:3, :3] = exp_so3(axis * (rng.uniform(0, np.pi) if angle is None else angle))
    g[:3, 3] = rng.normal(size=3)
    return g


def test_object_poses_vectorised_equal_midpoint_frame() -> None:
    rng = np.random.default_rng(3)
    g1 = np.array([random_pose(rng) for _ in range(64)])
    # include relative rotations near a half turn and none at all
    g2 = np.array(
        [g @ random_pose(rng) for g in g1[:60]]
        + [
            g1[k] @ random_pose(rng, a)
            for k, a in zip(range(60, 64), (np.pi - 1e-6, 1e-9, 0.0, np.pi / 2), strict=True)
        ]
    )
    out = scene.object_poses(g1, g2)
    for k in range(64):
        np.testing.assert_allclose(out[k], midpoint_frame(g1[k], g2[k]), atol=1e-9)
    np.testing.assert_allclose(scene.object_poses(g1[0], g2[0]), out[0])


def test_vectorised_quaternions_match_shepperd() -> None:
    rng = np.random.default_rng(5)
    rots = np.array(
        [random_pose(rng)[:3, :3] for _ in range(200)]
        + [exp_so3(np.array(a) * np.pi) for a in np.eye(3)]
    )  # half turns
    q = scene._quaternions(rots)
    for r, qk in zip(rots, q, strict=True):
        ref = np.array(quaternion_from_rotation(*r.ravel()))
        assert np.allclose(qk, ref, atol=1e-12) or np.allclose(qk, -ref, atol=1e-12)
        np.testing.assert_allclose(rotation_from_quaternion(qk), r, atol=1e-12)


def test_wrench_arrows_point_along_force_and_torque_axis() -> None:
    rng = np.random.default_rng(7)
    w = rng.normal(size=(50, 6)) * 3
    w[0] = 0.0
    w[1, :3] = (-2.0, 0.0, 0.0)  # straight back along −x
    arrows = scene.WrenchArrows.for_samples("vkc", w)
    msgs = arrows.updates(np.arange(50) * 0.005, w)
    longest = {0: 0.0, 1: 0.0}
    for k, msg in enumerate(msgs):
        assert errors(msg) == []
        (e,) = msg["entities"]
        assert e["id"] == "wrench" and e["frame_id"] == "vkc" and e["frame_locked"]
        for i, (vec, s) in enumerate(
            ((w[k, :3], arrows.force_scale), (w[k, 3:], arrows.torque_scale))
        ):
            a = e["arrows"][i]
            length = a["shaft_length"] + a["head_length"]
            assert length == pytest.approx(s * np.linalg.norm(vec), abs=2e-5)
            longest[i] = max(longest[i], length)
            if np.linalg.norm(vec) > 0:
                o = a["pose"]["orientation"]
                x_axis = np.array(rotation_from_quaternion([o["x"], o["y"], o["z"], o["w"]]))[:, 0]
                np.testing.assert_allclose(x_axis, vec / np.linalg.norm(vec), atol=1e-4)
    assert longest[0] == pytest.approx(scene.ARROW_LENGTH, abs=1e-4)
    assert longest[1] == pytest.approx(scene.ARROW_LENGTH, abs=1e-4)
    assert msgs[0]["entities"][0]["arrows"][0]["shaft_length"] == 0.0


URDF_WITH_MESHES = """<?xml version="1.0"?>
<robot name="meshy">
  <link name="base">
    <visual><geometry><mesh filename="meshes/box.stl" scale="2 1 1"/></geometry></visual>
  </link>
  <link name="arm">
    <visual><geometry><mesh filename="package://gone/meshes/arm.dae"/></geometry></visual>
  </link>
  <link name="hand">
    <collision><geometry><mesh filename="meshes/hand.stl"/></geometry></collision>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/><origin xyz="0 0 0.5"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="arm"/><child link="hand"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="j3" type="fixed">
    <parent link="hand"/><child link="tool"/><origin xyz="0.1 0 0"/>
  </joint>
</robot>
"""


def test_missing_meshes_give_sticks_and_one_warning_resolved_meshes_give_glb(
    tmp_path: Path,
) -> None:
    import trimesh

    (tmp_path / "meshes").mkdir()
    trimesh.creation.box(extents=(0.1, 0.2, 0.3)).export(tmp_path / "meshes" / "box.stl")
    path = tmp_path / "meshy.urdf"
    path.write_text(URDF_WITH_MESHES)
    geometry = scene.robot_geometry(path)
    assert geometry.missing_meshes == ["package://gone/meshes/arm.dae", "meshes/hand.stl"]
    (warning,) = geometry.warnings
    assert "2 mesh files" in warning and "arm.dae" in warning
    update = scene.robot_update(load_urdf(path), geometry)
    assert errors(update) == []
    by_id = {e["id"]: e for e in update["entities"]}
    assert set(by_id) == {"robot/base", "robot/arm", "robot/hand"}  # the tool is a frame
    # The links whose meshes are gone are sticks: a line to the child joint and a ball.
    (stick,) = by_id["robot/arm"]["lines"]
    assert [list(p.values()) for p in stick["points"]] == [[0, 0, 0], [0.3, 0, 0]]
    assert by_id["robot/hand"]["spheres"] and by_id["robot/hand"]["lines"]
    # The resolved mesh is a GLB, y-up as glTF says, with the URDF's scale applied.
    (model,) = by_id["robot/base"]["models"]
    assert model["media_type"] == "model/gltf-binary"
    mesh = trimesh.load(io.BytesIO(base64.b64decode(model["data"])), file_type="glb", force="mesh")
    extents = np.ptp(np.asarray(mesh.vertices) @ scene.Z_UP_TO_Y_UP[:3, :3], axis=0)
    np.testing.assert_allclose(extents, (0.2, 0.2, 0.3), atol=1e-6)
    np.testing.assert_allclose(
        np.ptp(np.asarray(mesh.vertices), axis=0), (0.2, 0.3, 0.2), atol=1e-6
    )


def test_urdf_without_any_geometry_is_a_stick_figure(tmp_path: Path) -> None:
    text = "\n".join(
        line
        for line in URDF_WITH_MESHES.splitlines()
        if "visual" not in line and "collision" not in line
    )
    path = tmp_path / "bare.urdf"
    path.write_text(text)
    geometry = scene.robot_geometry(path)
    assert geometry.shapes == {} and geometry.warnings == []
    update = scene.robot_update(load_urdf(path), geometry)
    assert [e["id"] for e in update["entities"]] == [
        "robot/base",
        "robot/arm",
        "robot/hand",
        "robot/tool",
    ]
    assert errors(update) == []


def test_run_with_missing_meshes_warns_once_and_logs_a_scene(tmp_path: Path) -> None:
    urdf = (ROOT / "robots/twoarm/twoarm.urdf").read_text()
    urdf = urdf.replace(
        '<link name="right_tool"/>',
        '<link name="right_tool"><visual><geometry><mesh filename="nowhere/tool.stl"/>'
        "</geometry></visual></link>",
    )
    (tmp_path / "robot.urdf").write_text(urdf)
    text = (
        (SPECS / "twoarm_vkc.yaml")
        .read_text()
        .replace("../robots/twoarm/twoarm.urdf", str(tmp_path / "robot.urdf"))
    )
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(text)
    result = run_spec(load_spec(spec_path), log_path=tmp_path / "run.mcap", duration=0.05)
    (warning,) = result.warnings
    assert "1 mesh file" in warning and "nowhere/tool.stl" in warning
    log = LogReader(result.log_path)
    events = [m for _, m in log.messages("/events") if m["kind"] == "warning"]
    assert [e["message"] for e in events] == [warning]
    ((_, robot),) = log.messages("/scene/robot")
    tool = next(e for e in robot["entities"] if e["id"] == "robot/right_tool")
    assert tool["spheres"] and errors(robot) == []


def test_scene_of_a_20_s_run_adds_at_most_2_mb(tmp_path: Path) -> None:
    """Everything the scene adds to a 20 s pr2_fig5 log at 200 Hz, every tick logged: the
    static topics, the wrench arrows and the VKC line per tick, and the ``object`` and ``vkc``
    frames on ``/tf``, with the run's own wrench and moving frames."""
    spec = load_spec(SPECS / "pr2_fig5.yaml")
    dt, n = 1.0 / spec.controller.rate_hz, round(20.0 * spec.controller.rate_hz)
    wrenches = wrench_scenario(spec, dt, 20.0).samples
    t = np.arange(n) * dt
    rng = np.random.default_rng(0)
    g = np.array([random_pose(rng, 0.3) for _ in range(n)])
    g[:, :3, 3] = np.stack([0.5 + 0.1 * np.sin(t), 0.05 * np.cos(t), 0.9 + 0.02 * t], 1)
    path = tmp_path / "scene_only.mcap"
    with LogWriter(path) as log:
        tree = load_urdf(spec.urdf_path)
        rs = scene.build_run_scene(
            spec.urdf_path,
            tree,
            obstacles=spec.simulation.obstacles,
            root="world",
            offsets=[np.eye(4), np.eye(4)],
            wrenches=wrenches,
            wrench_frame="vkc",
            vkc_parent="torso_lift_link",
        )
        rs.register(log)
        rs.write_static(log)
        for k in range(n):
            log.write(scene.WRENCH_TOPIC, t[k], rs.wrench.update(t[k], wrenches[k]))
            log.write(
                scene.VKC_TOPIC,
                t[k],
                scene.vkc_updates("torso_lift_link", [t[k]], g[k, None, :3, 3])[0],
            )
            log.write_transform_stack(
                t[k], [("torso_lift_link", "vkc"), ("world", "object")], g[[k, k]]
            )
    size = path.stat().st_size
    assert size <= 2_000_000, size
    assert LogReader(path).topics()["/scene/wrench"] == n == 4000


def _field(message: Any, path: str) -> Any:
    """Follow a Foxglove message path's plain part (``a.b``, ``a[:]{k=="v"}.b[0]``)."""
    import re

    value = message
    for part in re.findall(r"[A-Za-z_]+|\[[^\]]*\]|\{[^}]*\}", path):
        if part.startswith("{"):
            key, want = re.fullmatch(r'\{(\w+)=="([^"]*)"\}', part).groups()  # type: ignore[union-attr]
            value = next(v for v in value if v[key] == want)
        elif part == "[:]":
            continue
        elif part.startswith("["):
            value = value[int(part[1:-1])]
        else:
            value = value[part]
    return value


def test_shipped_layout_names_only_what_a_run_logs(fig5_log: Path) -> None:
    from vkctask.log.layout import layout_path

    layout = json.loads(layout_path().read_text(encoding="utf-8"))
    log = LogReader(fig5_log)

    def panels(node: Any) -> list[str]:
        return [node] if isinstance(node, str) else panels(node["first"]) + panels(node["second"])

    assert sorted(panels(layout["layout"])) == sorted(layout["configById"])
    three_d = layout["configById"]["3D!vkcscene"]
    assert three_d["followTf"] == "world"
    assert set(three_d["topics"]) == {*scene.SCENE_TOPICS, "/robot_description"}
    assert set(three_d["topics"]) <= set(log.topics())
    paths = [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]
    paths.append(layout["configById"]["Table!vkcconstraints"]["topicPath"])
    assert len(paths) == 14
    for path in paths:
        topic, _, rest = path.partition(".")
        _, message = log.messages(topic)[-1]
        assert _field(message, rest) is not None, path


def test_vkc_info_says_how_to_open_the_log_in_foxglove(fig5_log: Path) -> None:
    from typer.testing import CliRunner

    import vkctask.cli.commands  # noqa: F401  (registers the commands on app)
    from vkctask.cli import app
    from vkctask.log.layout import layout_path

    result = CliRunner().invoke(app, ["info", str(fig5_log)])
    assert result.exit_code == 0, result.output
    assert result.stdout.splitlines()[-1] == (
        "view in Foxglove: open this file (Open local file), then Layout → Import from file: "
        f"{layout_path()}"
    )
    assert layout_path().is_file()
