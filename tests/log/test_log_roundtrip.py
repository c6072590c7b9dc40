"""LogWriter → LogReader round trips: values, NaN → null, /tf, metadata, attachments, errors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vkctask.errors import LogError
from vkctask.log import TOPICS, LogReader, LogWriter
from vkctask.log.protobuf import descriptor
from vkctask.log.transforms import quaternion_from_matrix, rotation_from_quaternion


def _rot(axis: list[float], angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _tf(R: np.ndarray, t: list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def messages_of_tick(k: int) -> dict[str, dict[str, Any]]:
    """One message per vkctask topic, with values that depend on the tick ``k``."""
    x = 0.1 * k + 1.0 / 3.0
    return {
        "/joint_states": {"name": ["a", "b"], "position": [x, -x], "velocity": [2 * x, 0.0]},
        "/vkc": {
            "name": ["vkc_x", "vkc_ball_x", "vkc_ball_y", "vkc_ball_z"],
            "position": [x, 0.0, 0.0, 0.0, 1.0],
            "velocity": [x, 0.1, 0.2, 0.3],
        },
        "/wrench": {"frame": "virtual", "force": [x, 0.0, 1.0], "torque": [0.0, 0.0, -x]},
        "/command": {
            "name": ["a", "b"],
            "velocity": [x, x],
            "fallback": k % 2 == 1,
            "reason": "qp1 infeasible" if k % 2 else None,
        },
        "/constraints": {
            "constraints": [
                {
                    "name": "obstacle",
                    "stage": "qp1",
                    "kind": "obstacle",
                    "sense": "ge",
                    "value": [0.5 + x],
                    "bound": [1.0],
                    "margin": 0.02,
                    "slack": [x],
                    "slack_cost": x * x,
                    "active": True,
                    "violation": max(0.0, 0.5 - x),
                },
            ]
        },
        "/metrics": {
            "manipulability": {"right": x, "left": 2 * x},
            "dual_arm_manipulability": x,
            "closed_loop_translation_error": 1e-4 * x,
            "closed_loop_rotation_error": 1e-5 * x,
            "twist_norm": {"right": x, "left": x + 0.01},
            "twist_difference_norm": 0.01,
        },
        "/solver": {
            "stages": [
                {
                    "name": "qp1",
                    "status": "optimal",
                    "iterations": k,
                    "solve_time": 1e-5 * x,
                    "total_time": 2e-5 * x,
                }
            ],
            "tick_time": 3e-5 * x,
            "fallback": False,
            "reason": None,
        },
        "/events": {"kind": "info", "stage": None, "message": f"tick {k} \u00e9\u03c7"},
    }


def test_every_topic_round_trips_exactly(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    times = [k * 0.005 for k in range(50)]
    with LogWriter(path) as log:
        for k, t in enumerate(times):
            for topic, msg in messages_of_tick(k).items():
                log.write(topic, t, msg)
    reader = LogReader(path)
    assert not reader.truncated
    assert reader.topics() == {topic: 50 for topic in messages_of_tick(0)}
    for topic in messages_of_tick(0):
        got = reader.messages(topic)
        assert [t for t, _ in got] == pytest.approx(times, abs=1e-12)
        assert [m for _, m in got] == [messages_of_tick(k)[topic] for k in range(50)]
    assert reader.duration == pytest.approx(times[-1])
    assert reader.start_time == 0.0
    assert reader.schema_names()["/metrics"] == "vkctask.Metrics"


def test_log_time_is_simulated_time_in_ns(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path = tmp_path / "t.mcap"
    with LogWriter(path) as log:
        log.write("/events", 1.25, {"kind": "k", "stage": None, "message": "m"})
        log.write("/events", 0.1 + 0.2, {"kind": "k", "stage": None, "message": "m"})
    with open(path, "rb") as f:
        msgs = [m for _, _, m in make_reader(f).iter_messages(log_time_order=False)]
    assert [(m.log_time, m.publish_time) for m in msgs] == [
        (1_250_000_000, 1_250_000_000),
        (300_000_000, 300_000_000),
    ]
    assert [m.sequence for m in msgs] == [1, 2]


def test_nan_and_inf_are_written_as_null_and_numpy_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "nan.mcap"
    with LogWriter(path) as log:
        log.write(
            "/joint_states",
            0.0,
            {
                "name": ["a", "b", "c"],
                "position": np.array([1.5, np.nan, np.inf]),
                "velocity": [np.float32(0.5), -math.inf, np.int64(3)],
            },
        )
        log.write(
            "/metrics",
            0.0,
            {**messages_of_tick(0)["/metrics"], "dual_arm_manipulability": float("nan")},
        )
    reader = LogReader(path)
    ((_, js),) = reader.messages("/joint_states")
    assert js["position"] == [1.5, None, None]
    assert js["velocity"] == [0.5, None, 3]
    t, v = reader.series("/joint_states", lambda m: m["position"])
    assert t.tolist() == [0.0]
    assert v[0, 0] == 1.5 and np.isnan(v[0, 1:]).all()
    ((_, metrics),) = reader.messages("/metrics")
    assert metrics["dual_arm_manipulability"] is None
    with LogWriter(tmp_path / "plain.mcap", compression="none") as log:
        log.write("/wrench", 0.0, {"frame": "v", "force": [math.nan] * 3, "torque": [1.0] * 3})
    data = (tmp_path / "plain.mcap").read_bytes()
    assert b'"force":[null,null,null]' in data
    assert b"NaN" not in data and b"Infinity" not in data


def test_frame_transforms_are_foxglove_messages_with_correct_quaternions(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    transforms = []
    for i in range(20):
        angle = [0.0, math.pi, math.pi - 1e-9, 1e-12][i] if i < 4 else rng.uniform(0, math.pi)
        R = _rot(rng.normal(size=3).tolist(), angle)
        transforms.append((f"f{i}", f"f{i + 1}", _tf(R, rng.normal(size=3).tolist())))
    transforms.append(("f20", "f21", _tf(np.diag([1.0, -1.0, -1.0]), [0, 0, 0]).tolist()))
    path = tmp_path / "tf.mcap"
    with LogWriter(path) as log:
        log.write_frame_transforms(2.000000005, transforms)
        log.write_frame_transforms(3.5, transforms[:2])
    reader = LogReader(path)
    assert reader.schema_names()["/tf"] == "foxglove.FrameTransforms"
    (t0, m0), (_, m1) = reader.messages("/tf")
    assert t0 == pytest.approx(2.000000005)
    assert len(m0["transforms"]) == 21 and len(m1["transforms"]) == 2
    for (parent, child, T), out in zip(transforms, m0["transforms"], strict=True):
        T = np.asarray(T)
        assert out["timestamp"] == {"sec": 2, "nsec": 5}
        assert (out["parent_frame_id"], out["child_frame_id"]) == (parent, child)
        assert [out["translation"][k] for k in "xyz"] == T[:3, 3].tolist()
        q = [out["rotation"][k] for k in "xyzw"]
        assert math.fsum(c * c for c in q) == pytest.approx(1.0, abs=1e-14)
        assert q[3] >= 0.0
        assert np.allclose(rotation_from_quaternion(q), T[:3, :3], atol=1e-12)
    assert m1["transforms"][1]["timestamp"] == {"sec": 3, "nsec": 500_000_000}


def test_quaternion_known_values_and_non_finite_tf(tmp_path: Path) -> None:
    assert quaternion_from_matrix(np.eye(3).tolist()) == (0.0, 0.0, 0.0, 1.0)
    x, y, z, w = quaternion_from_matrix(_rot([0, 0, 1], math.pi).tolist())
    assert (abs(z), w) == pytest.approx((1.0, 0.0), abs=1e-15)
    x, y, z, w = quaternion_from_matrix(_rot([1, 0, 0], math.pi / 2).tolist())
    assert (x, y, z, w) == pytest.approx((math.sqrt(0.5), 0, 0, math.sqrt(0.5)), abs=1e-15)
    T = np.eye(4)
    T[0, 3] = np.nan
    path = tmp_path / "nantf.mcap"
    with LogWriter(path) as log:
        log.write_frame_transforms(0.0, [("a", "b", T), ('we"ird%s', "c", np.eye(4))])
    ((_, m),) = LogReader(path).messages("/tf")
    # /tf is protobuf: a NaN is written as its double and reads back as NaN (JSON: null)
    x = m["transforms"][0]["translation"].pop("x")
    assert math.isnan(x) and m["transforms"][0]["translation"] == {"y": 0.0, "z": 0.0}
    assert m["transforms"][1]["parent_frame_id"] == 'we"ird%s'


def test_metadata_and_attachments_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "meta.mcap"
    spec = b"name: pr2_fig5\n"
    urdf = b"<robot name='pr2'/>"
    with LogWriter(
        path,
        metadata={
            "vkctask_version": "0.1.0",
            "spec_hash": "abc123",
            "spec_name": "pr2_fig5",
            "rate_hz": 200,
        },
        attachments={
            "spec.yaml": (spec, "application/yaml"),
            "robot.urdf": (urdf, "application/xml"),
        },
    ) as log:
        log.add_metadata("extra", {"k": "v"})
        log.write("/events", 0.0, {"kind": "start", "stage": None, "message": ""})
    reader = LogReader(path)
    assert reader.metadata == {
        "vkctask": {
            "vkctask_version": "0.1.0",
            "spec_hash": "abc123",
            "spec_name": "pr2_fig5",
            "rate_hz": "200",
        },
        "extra": {"k": "v"},
    }
    assert reader.attachments == {"spec.yaml": spec, "robot.urdf": urdf}
    assert reader.attachment_media_types == {
        "spec.yaml": "application/yaml",
        "robot.urdf": "application/xml",
    }
    assert reader.library.startswith("vkctask/")


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_log_is_finalized_when_the_with_block_raises(tmp_path: Path, exc: type) -> None:
    path = tmp_path / "exc.mcap"
    with pytest.raises(exc), LogWriter(path) as log:
        for k in range(10):
            log.write("/wrench", k * 0.01, messages_of_tick(k)["/wrench"])
        raise exc()
    reader = LogReader(path)
    assert not reader.truncated
    assert reader.topics() == {"/wrench": 10}
    assert len(reader.messages("/wrench")) == 10


def test_explicit_open_close_and_lifecycle_errors(tmp_path: Path) -> None:
    log = LogWriter(tmp_path / "sub" / "explicit.mcap")
    with pytest.raises(LogError, match="not open"):
        log.write("/wrench", 0.0, messages_of_tick(0)["/wrench"])
    assert log.open() is log and log.is_open
    log.write("/wrench", 0.0, messages_of_tick(0)["/wrench"])
    log.close()
    log.close()  # idempotent
    with pytest.raises(LogError, match="closed"):
        log.write("/wrench", 0.1, messages_of_tick(0)["/wrench"])
    with pytest.raises(LogError, match="closed"):
        log.open()
    assert LogReader(tmp_path / "sub" / "explicit.mcap").topics() == {"/wrench": 1}


def test_write_rejects_bad_input_with_log_error(tmp_path: Path) -> None:
    with LogWriter(tmp_path / "bad.mcap") as log:
        with pytest.raises(LogError, match="unknown log topic '/nope'"):
            log.write("/nope", 0.0, {})
        with pytest.raises(LogError, match="lacks torque"):
            log.write("/wrench", 0.0, {"frame": "v", "force": [0, 0, 0]})
        with pytest.raises(LogError, match="mapping"):
            log.write("/wrench", 0.0, [1, 2])  # type: ignore[arg-type]
        with pytest.raises(LogError, match="JSON"):
            log.write("/events", 0.0, {"kind": object(), "stage": None, "message": ""})
        for bad_t in (-1.0, math.nan, math.inf):
            with pytest.raises(LogError, match="log time"):
                log.write("/events", bad_t, {"kind": "", "stage": None, "message": ""})
        with pytest.raises(LogError, match="4×4"):
            log.write_frame_transforms(0.0, [("a", "b", np.eye(2))])
        with pytest.raises(LogError, match="strings"):
            log.write_frame_transforms(0.0, [("a", 3, np.eye(4))])
        with pytest.raises(LogError, match="already registered"):
            log.register("/tf", "x", {})
    with pytest.raises(LogError, match="compression"):
        LogWriter(tmp_path / "x.mcap", compression="gzip")


def test_registered_extra_topic(tmp_path: Path) -> None:
    path = tmp_path / "extra.mcap"
    schema = {
        "title": "my.Thing",
        "type": "object",
        "properties": {"v": {"type": "number"}},
        "required": ["v"],
    }
    with LogWriter(path) as log:
        log.register("/thing", "my.Thing", schema)
        log.write("/thing", 0.5, {"v": 2.0})
        with pytest.raises(LogError, match="lacks v"):
            log.write("/thing", 0.5, {})
    reader = LogReader(path)
    assert reader.schema_names() == {"/thing": "my.Thing"}
    assert reader.schema("/thing") == schema
    assert reader.messages("/thing") == [(0.5, {"v": 2.0})]


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_compressions_read_back(tmp_path: Path, compression: str) -> None:
    path = tmp_path / f"{compression}.mcap"
    with LogWriter(path, compression=compression, chunk_size=2048) as log:
        for k in range(200):
            log.write("/vkc", k * 0.005, messages_of_tick(k)["/vkc"])
    got = LogReader(path).messages("/vkc")
    assert [m for _, m in got] == [messages_of_tick(k)["/vkc"] for k in range(200)]


def test_reader_errors(tmp_path: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("hello, this is not a log\n")
    with pytest.raises(LogError, match="not an MCAP file"):
        LogReader(text)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(LogError, match=r"not an MCAP file \(empty"):
        LogReader(empty)
    with pytest.raises(LogError, match="cannot read log"):
        LogReader(tmp_path / "missing.mcap")
    path = tmp_path / "ok.mcap"
    with LogWriter(path) as log:
        log.write("/wrench", 0.0, messages_of_tick(0)["/wrench"])
    reader = LogReader(path)
    with pytest.raises(LogError, match=r"no channel /metrics \(channels: /wrench\)"):
        reader.messages("/metrics")
    with pytest.raises(LogError, match="/wrench: messages lack"):
        reader.series("/wrench", lambda m: m["nope"])


def test_finalized_file_is_read_from_summary_without_chunks(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "summary.mcap"
    with LogWriter(path, metadata={"spec_name": "s"}, chunk_size=1024) as log:
        for k in range(100):
            log.write("/metrics", k * 0.005, messages_of_tick(k)["/metrics"])
    import mcap.reader
    import mcap.stream_reader

    def no_chunks(*args: object, **kwargs: object) -> None:
        raise AssertionError("a chunk was decompressed")

    monkeypatch.setattr(mcap.reader, "breakup_chunk", no_chunks)
    monkeypatch.setattr(mcap.stream_reader, "breakup_chunk", no_chunks)
    reader = LogReader(path)
    assert not reader.truncated
    assert reader.topics() == {"/metrics": 100}
    assert reader.duration == pytest.approx(0.495)
    assert reader.metadata == {"vkctask": {"spec_name": "s"}}
    monkeypatch.undo()
    assert len(reader.messages("/metrics")) == 100


def test_topics_table_matches_schemas() -> None:
    assert set(TOPICS) == {
        "/joint_states",
        "/vkc",
        "/wrench",
        "/command",
        "/constraints",
        "/metrics",
        "/solver",
        "/events",
        "/physics",
        "/tf",
    }
    for spec in TOPICS.values():
        assert spec.schema["title"] == spec.schema_name
        if spec.message_encoding == "protobuf":  # /tf: Foxglove's descriptors as the schema
            assert (spec.topic, spec.schema_encoding) == ("/tf", "protobuf")
            assert spec.schema_bytes == descriptor()
        else:
            assert spec.schema_encoding == "jsonschema"
            assert json.loads(spec.schema_bytes) == spec.schema
