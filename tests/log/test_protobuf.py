"""``/tf`` in protobuf: the schema is Foxglove's own, Foxglove's own decoders read every message
of a real run to the numbers the JSON ``/tf`` carried (bit for bit), the block encoder equals
the per-message one over random poses and every varint boundary of the timestamp, and
vkctask's decoder (no protobuf runtime) equals the official one on ours and on others' bytes.

Foxglove itself cannot run on this machine; its SDK (``foxglove-sdk``: the schemas Foxglove
publishes, and an encoder), Google's ``protobuf`` runtime and ``mcap-protobuf-support`` (the
decoder factory of mcap's reader) are the closest check (``docs/log.md``, "/tf").
"""

from __future__ import annotations

import contextlib
import math
import os
import struct
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vkctask import native
from vkctask.errors import LogError
from vkctask.log import LogReader, LogWriter, protobuf
from vkctask.log.protobuf import (
    FrameTransformsDecoder,
    FrameTransformsEncoder,
    decode_frame_transforms,
    descriptor,
    encode_frame_transforms,
    encode_transforms,
    varint,
)
from vkctask.log.template import JsonTemplate, Num, Raw
from vkctask.sim.blocks import BlockRecorder
from vkctask.sim.runner import run_spec
from vkctask.spec import load_spec

try:  # the test extra (in dev): Foxglove's SDK, Google's runtime, mcap's protobuf decoder
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
except ImportError:  # pragma: no cover - the extra is missing
    if os.environ.get("CI", "").lower() == "true":
        raise  # under CI the official decoders must check the log
    pytest.skip("protobuf (the test extra) is not installed", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[2]
#: What the block writer encoded on /tf for one part: log times [ns], values, frames.
Seen = tuple[list[int], Any, list[tuple[str, str]]]
decode_general = decode_frame_transforms


def _foxglove_messages() -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from foxglove import messages

    return messages


@pytest.fixture(scope="module")
def official() -> Any:
    """Google's protobuf message class of ``foxglove.FrameTransforms``, from the shipped
    descriptor set."""
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(descriptor()).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.FrameTransforms"))


def _as_dict(msg: Any) -> dict[str, Any]:
    """The official decoder's message in the JSON ``/tf``'s shape."""
    return {
        "transforms": [
            {
                "timestamp": {"sec": tr.timestamp.seconds, "nsec": tr.timestamp.nanos},
                "parent_frame_id": tr.parent_frame_id,
                "child_frame_id": tr.child_frame_id,
                "translation": {k: getattr(tr.translation, k) for k in "xyz"},
                "rotation": {k: getattr(tr.rotation, k) for k in "xyzw"},
            }
            for tr in msg.transforms
        ]
    }


def _bits(message: dict[str, Any]) -> list[Any]:
    """Every number of a ``/tf`` dict, the doubles as their 64 bits (so -0.0 ≠ 0.0, NaN = NaN)."""
    out: list[Any] = []
    for tr in message["transforms"]:
        out += [tr["timestamp"]["sec"], tr["timestamp"]["nsec"]]
        out += [tr["parent_frame_id"], tr["child_frame_id"]]
        for part, keys in (("translation", "xyz"), ("rotation", "xyzw")):
            out += [struct.pack("<d", tr[part][k]) for k in keys]
    return out


# -- the schema -----------------------------------------------------------------------------


def test_the_schema_is_foxgloves_own_descriptor_set() -> None:
    schema = _foxglove_messages().FrameTransforms.get_schema()
    assert (schema.name, schema.encoding) == ("foxglove.FrameTransforms", "protobuf")
    assert descriptor() == bytes(schema.data)  # byte for byte: scripts/foxglove_descriptors.py
    files = {f.name: f for f in descriptor_pb2.FileDescriptorSet.FromString(descriptor()).file}
    assert set(files) == {
        "foxglove/FrameTransforms.proto",
        "foxglove/FrameTransform.proto",
        "foxglove/Vector3.proto",
        "foxglove/Quaternion.proto",
        "google/protobuf/timestamp.proto",
    }
    fields = {
        f.name: (f.number, f.type)
        for f in files["foxglove/FrameTransform.proto"].message_type[0].field
    }
    D = descriptor_pb2.FieldDescriptorProto
    assert fields == {
        "timestamp": (1, D.TYPE_MESSAGE),
        "parent_frame_id": (2, D.TYPE_STRING),
        "child_frame_id": (3, D.TYPE_STRING),
        "translation": (4, D.TYPE_MESSAGE),
        "rotation": (5, D.TYPE_MESSAGE),
    }


def test_a_log_stores_tf_as_protobuf_with_that_schema(tmp_path: Path) -> None:
    path = tmp_path / "tf.mcap"
    with LogWriter(path) as log:
        log.write_frame_transforms(0.5, [("world", "base", np.eye(4))])
        log.write("/joint_states", 0.5, {"name": ["j"], "position": [0.0], "velocity": [0.0]})
    reader = LogReader(path)
    assert reader.message_encoding("/tf") == "protobuf"
    assert reader.message_encoding("/joint_states") == "json"
    assert reader.schema_data("/tf") == ("protobuf", descriptor())
    assert reader.schema_names()["/tf"] == "foxglove.FrameTransforms"


# -- a real run, read by Foxglove's decoders ---------------------------------------------------


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Seen]]:
    """0.6 s of pr2_fig5 (in process) and what its block writer encoded on ``/tf``: each
    part's log times [ns] and (ticks, frames, 7) values."""
    seen: list[Seen] = []
    original = BlockRecorder._encode_solved

    def spy(self: BlockRecorder, ns: Any, d: dict[str, Any]) -> Any:
        seen.append((list(ns), d["tf"].copy(), list(self.tf.frames)))
        return original(self, ns, d)

    mp = pytest.MonkeyPatch()
    mp.setattr(BlockRecorder, "_encode_solved", spy)
    try:
        path = tmp_path_factory.mktemp("tfrun") / "run.mcap"
        spec = load_spec(ROOT / "specs" / "pr2_fig5.yaml")
        run_spec(spec, log_path=path, duration=0.6, expect=False, log_process=False)
    finally:
        mp.undo()
    return path, seen


def _json_tf(frames: list[tuple[str, str]], ns: list[int], values: Any) -> list[bytes]:
    """The JSON ``/tf`` the block writer wrote before ``/tf`` was protobuf (its template)."""
    tpl = JsonTemplate(
        {
            "transforms": [
                {
                    "timestamp": Raw(),
                    "parent_frame_id": p,
                    "child_frame_id": c,
                    "translation": {"x": Num(), "y": Num(), "z": Num()},
                    "rotation": {"x": Num(), "y": Num(), "z": Num(), "w": Num()},
                }
                for p, c in frames
            ]
        }
    )
    stamps = [b'{"sec":%d,"nsec":%d}' % divmod(t, 10**9) for t in ns]
    return tpl.encode(values.reshape(len(values), -1), [stamps] * tpl.raws)


def test_foxgloves_decoders_read_a_runs_tf_as_its_json_gave_it(
    run: tuple[Path, list[Seen]], official: Any
) -> None:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    path, seen = run
    expected = []
    for ns_list, values, frames in seen:
        expected += [orjson.loads(m) for m in _json_tf(frames, ns_list, values)]
    assert len(expected) == 120 and len(expected[0]["transforms"]) == 23
    # mcap's own reader with mcap-protobuf-support's decoder factory (CRCs checked)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        decoded = [
            (message.log_time, proto)
            for _, _, message, proto in reader.iter_decoded_messages(topics=["/tf"])
        ]
    assert len(decoded) == len(expected)
    general = []  # the general decoder reads a layout once; the learned one the rest
    mp = pytest.MonkeyPatch()

    def counted(data: bytes) -> dict[str, Any]:
        general.append(data)
        return decode_general(data)

    mp.setattr(protobuf, "decode_frame_transforms", counted)
    try:
        ours = LogReader(path).messages("/tf")
    finally:
        mp.undo()
    assert 1 <= len(general) <= 3
    for (ns, proto), want, (t, mine) in zip(decoded, expected, ours, strict=True):
        as_dict = _as_dict(proto)
        assert _bits(as_dict) == _bits(want)  # the JSON's numbers, bit for bit
        assert _bits(mine) == _bits(want)
        assert mine == as_dict
        stamp = want["transforms"][0]["timestamp"]
        assert ns == stamp["sec"] * 10**9 + stamp["nsec"] and t == ns / 1e9
    # Google's runtime with the shipped descriptors, on the raw messages
    raw = [d for _, _, datas in LogReader(path).iter_raw(["/tf"]) for d in datas]
    assert [_as_dict(official.FromString(d)) for d in raw] == [m for _, m in ours]


def test_the_writer_process_writes_the_same_tf_bytes(
    run: tuple[Path, list[Seen]], tmp_path: Path
) -> None:
    path, _ = run
    other = tmp_path / "process.mcap"
    spec = load_spec(ROOT / "specs" / "pr2_fig5.yaml")
    run_spec(spec, log_path=other, duration=0.6, expect=False, log_process=True)
    tf = [list(LogReader(p).iter_raw(["/tf"])) for p in (path, other)]
    assert tf[0] == tf[1]


# -- the encoders ---------------------------------------------------------------------------

FRAME_IDS = st.text(alphabet=st.characters(codec="utf-8"), max_size=140)
#: log times [ns] at and around every varint length change of the seconds and the nanos
BOUNDARIES = [0, 1, 127, 128, 2**14 - 1, 2**14, 2**21 - 1, 2**21, 2**28 - 1, 2**28, 999_999_999]
STAMPS = st.one_of(
    st.builds(
        lambda s, n: s * 10**9 + n,
        st.sampled_from([0, 1, 127, 128, 2**14 - 1, 2**14, 2**21, 2**28, 2**34]),
        st.sampled_from(BOUNDARIES),
    ),
    st.integers(min_value=0, max_value=2**64 - 1),
)
DOUBLES = st.floats(allow_nan=True, allow_infinity=True, width=64)


PATHS = ["native", "numpy"]


@contextlib.contextmanager
def _path(name: str) -> Iterator[None]:
    """Encode a part on the native kernel ``pbtf`` (which must then be loaded) or numpy's."""
    if name == "numpy":
        with native.numpy_path("pbtf"):
            assert protobuf._pbtf_lib() is None
            yield
        return
    if protobuf._pbtf_lib() is None:
        if native.mode() == "require":
            raise AssertionError("the pbtf kernel is required but did not load")
        pytest.skip("the pbtf kernel is not loaded here (VKCTASK_NATIVE=0 or no C compiler)")
    yield


@pytest.mark.parametrize("path", PATHS)
@settings(max_examples=60, deadline=None)
@given(
    frames=st.lists(st.tuples(FRAME_IDS, FRAME_IDS), min_size=1, max_size=5),
    stamps=st.lists(STAMPS, min_size=1, max_size=12),
    data=st.data(),
)
def test_the_block_encoder_equals_the_message_encoder_and_protobuf(
    path: str, frames: list[tuple[str, str]], stamps: list[int], data: Any, official: Any
) -> None:
    n, f = len(stamps), len(frames)
    flat = data.draw(st.lists(DOUBLES, min_size=n * f * 7, max_size=n * f * 7))
    values = np.array(flat, dtype=float).reshape(n, f, 7)
    with _path(path):
        block = FrameTransformsEncoder(frames).encode(stamps, values)
    decoder = FrameTransformsDecoder()
    encoder = FrameTransformsEncoder(frames)
    for ns, v, msg in zip(stamps, values, block, strict=True):
        assert msg == encode_transforms(frames, ns, v)  # field by field
        assert msg == encoder.encode_one(ns, v)  # one struct.pack
        want = {
            "transforms": [
                {
                    "timestamp": {"sec": ns // 10**9, "nsec": ns % 10**9},
                    "parent_frame_id": p,
                    "child_frame_id": c,
                    "translation": dict(zip("xyz", row[:3].tolist(), strict=True)),
                    "rotation": dict(zip("xyzw", row[3:].tolist(), strict=True)),
                }
                for (p, c), row in zip(frames, v, strict=True)
            ]
        }
        assert msg == encode_frame_transforms(want)
        assert _bits(_as_dict(official.FromString(msg))) == _bits(want)
        assert _bits(decode_frame_transforms(msg)) == _bits(want)
        assert _bits(decoder(msg)) == _bits(want)  # the learned layout, from the 2nd on


@pytest.mark.parametrize("path", PATHS)
def test_every_varint_boundary_of_a_block(path: str, official: Any) -> None:
    stamps = [s * 10**9 + n for s in (0, 127, 128, 2**14, 2**21, 2**28) for n in BOUNDARIES]
    values = np.random.default_rng(1).normal(size=(len(stamps), 2, 7))
    with _path(path):
        block = FrameTransformsEncoder([("a", "b"), ("b", "c")]).encode(stamps, values)
    frames = [("a", "b"), ("b", "c")]
    assert block == [encode_transforms(frames, ns, v) for ns, v in zip(stamps, values, strict=True)]
    assert len({len(m) for m in block}) > 5  # the layouts differ
    for ns, msg in zip(stamps, block, strict=True):
        stamp = official.FromString(msg).transforms[1].timestamp
        assert (stamp.seconds, stamp.nanos) == divmod(ns, 10**9)
    assert varint(0) == b"\x00" and varint(127) == b"\x7f" and varint(128) == b"\x80\x01"
    assert varint(-1) == b"\xff" * 9 + b"\x01"


def test_the_decoder_reads_other_writers_encodings(official: Any) -> None:
    """Foxglove's SDK omits zeros; Google's runtime too; fields may come in any order, with
    unknown ones, or be repeated (the last one wins)."""
    fm = _foxglove_messages()
    sdk = fm.FrameTransforms(
        transforms=[
            fm.FrameTransform(
                timestamp=fm.Timestamp(sec=3, nsec=0),
                parent_frame_id="world",
                child_frame_id="",
                translation=fm.Vector3(x=1.5, y=0.0, z=-2.0),
                rotation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            fm.FrameTransform(parent_frame_id="a", child_frame_id="b"),
        ]
    ).encode()
    decoder = FrameTransformsDecoder()
    for data in (sdk, sdk):  # the second time: a layout learned from a foreign message?
        got = decoder(bytes(data))
        assert got == _as_dict(official.FromString(bytes(data)))
        assert got["transforms"][0]["translation"] == {"x": 1.5, "y": 0.0, "z": -2.0}
        assert got["transforms"][1]["rotation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 0.0}
    msg = official()
    tr = msg.transforms.add()
    tr.timestamp.seconds, tr.timestamp.nanos = -5, -7  # negative: 10-byte varints
    tr.parent_frame_id = "ü"
    tr.rotation.w = math.inf
    data = msg.SerializeToString()
    assert decode_frame_transforms(data) == _as_dict(official.FromString(data))
    # reordered fields, an unknown varint field 9 and a repeated child id (the last wins)
    body = b"\x1a\x01x" + b"\x48\x05" + b"\x12\x01p" + b"\x1a\x01y" + b"\x0a\x02\x08\x01"
    data = b"\x0a" + varint(len(body)) + body
    assert decode_frame_transforms(data) == _as_dict(official.FromString(data))
    assert decode_frame_transforms(data)["transforms"][0]["child_frame_id"] == "y"
    for broken in (b"\x0a\x05\x0a", b"\x0a", b"\x0f\x00", b"\x00"):
        with pytest.raises(ValueError):
            decode_frame_transforms(broken)


def test_the_learned_layout_checks_each_frames_timestamp(official: Any) -> None:
    """Once a layout is learned, a message of that layout whose frames carry different
    timestamps (of the same varint lengths) is read as it is, not with the first one's."""

    def message(stamps: list[tuple[int, int]]) -> bytes:
        msg = official()
        for k, (sec, nsec) in enumerate(stamps):
            tr = msg.transforms.add()
            tr.timestamp.seconds, tr.timestamp.nanos = sec, nsec
            tr.parent_frame_id, tr.child_frame_id = f"p{k}", f"c{k}"
            for part, keys in ((tr.translation, "xyz"), (tr.rotation, "xyzw")):
                for i, key in enumerate(keys):
                    setattr(part, key, 0.5 + i + k)
        data: bytes = msg.SerializeToString()
        return data

    decoder = FrameTransformsDecoder()
    same = message([(3, 5), (3, 5)])
    assert same == encode_transforms(
        [("p0", "c0"), ("p1", "c1")],
        3 * 10**9 + 5,
        [[0.5, 1.5, 2.5, 0.5, 1.5, 2.5, 3.5], [1.5, 2.5, 3.5, 1.5, 2.5, 3.5, 4.5]],
    )  # all fields set: Google's runtime writes our layout
    decoder(same)
    assert decoder(same) == _as_dict(official.FromString(same))
    assert decoder._by_size  # learned
    other = message([(3, 5), (4, 6)])
    assert len(other) == len(same)
    assert decoder(other) == _as_dict(official.FromString(other))


def test_the_native_kernel_refuses_what_is_not_its_layout() -> None:
    """``vkc_pbtf`` returns -1 for a time whose varint is not of the layout's length or an
    offset past the message (it writes nothing out of bounds), and the encoder then takes
    numpy's path, to the same bytes."""
    lib = protobuf._pbtf_lib()
    if lib is None:
        if native.mode() == "require":
            raise AssertionError("the pbtf kernel is required but did not load")
        pytest.skip("the pbtf kernel is not loaded here")
    lay = FrameTransformsEncoder([("a", "b")]).layout(1, 1)
    values = np.zeros((1, 7))

    def call(sec: int, nsec: int, doubles: list[int], size: int) -> int:
        out = np.zeros(size, dtype=np.uint8)
        dbl = np.array(doubles, dtype=np.int64)
        stamps = np.array(lay.stamps, dtype=np.int64)
        s, ns = np.array([sec], dtype=np.uint64), np.array([nsec], dtype=np.uint64)
        written: int = lib.vkc_pbtf(
            lay.template.tobytes(), size, 1, values.ctypes.data, len(doubles), dbl.ctypes.data,
            s.ctypes.data, ns.ctypes.data, 1, 1, stamps.ctypes.data, 1, out.ctypes.data,
        )  # fmt: skip
        return written

    assert call(3, 5, lay.doubles, lay.size) == lay.size
    assert call(128, 5, lay.doubles, lay.size) == -1  # a 2-byte varint in a 1-byte layout
    assert call(3, 300, lay.doubles, lay.size) == -1
    assert call(3, 5, [*lay.doubles[:-1], lay.size - 7], lay.size) == -1
    assert lay._encode_native(lib, np.array([128]), np.array([5]), values[None]) is None
    assert lay.encode(np.array([3]), np.array([5]), values[None]) == lay._encode_numpy(
        np.array([3]), np.array([5]), values[None]
    )


def test_bad_tf_messages_are_log_errors(tmp_path: Path) -> None:
    with LogWriter(tmp_path / "bad.mcap") as log:
        with pytest.raises(LogError, match=r"not a foxglove\.FrameTransforms"):
            log.write("/tf", 0.0, {"transforms": [{"timestamp": {"sec": 0.5, "nsec": 0}}]})
        with pytest.raises(LogError, match="frame ids must be strings"):
            FrameTransformsEncoder([("a", 3)])  # type: ignore[list-item]
        with pytest.raises(LogError, match="shape"):
            FrameTransformsEncoder([("a", "b")]).encode([0], np.zeros((1, 2, 7)))
        with pytest.raises(LogError, match=r"in \[0, 2\*\*64\)"):
            FrameTransformsEncoder([("a", "b")]).encode([-1], np.zeros((1, 1, 7)))


def test_a_broken_tf_message_is_a_log_error(tmp_path: Path) -> None:
    path = tmp_path / "broken.mcap"
    with LogWriter(path) as log:
        log.write_encoded("/tf", 0.0, b"\x0a\x05\x0a")
    with pytest.raises(LogError, match=r"a message on /tf is not a foxglove\.FrameTransforms"):
        LogReader(path).messages("/tf")


def test_a_json_tf_log_still_reads(tmp_path: Path) -> None:
    """Logs written before ``/tf`` was protobuf: the channel's encoding says JSON."""
    from mcap.writer import Writer

    from vkctask.log.schemas import TOPICS

    path = tmp_path / "old.mcap"
    message = {
        "transforms": [
            {
                "timestamp": {"sec": 1, "nsec": 5},
                "parent_frame_id": "world",
                "child_frame_id": "base",
                "translation": {"x": 0.1, "y": None, "z": 0.0},
                "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            }
        ]
    }
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema(
            "foxglove.FrameTransforms", "jsonschema", orjson.dumps(TOPICS["/tf"].schema)
        )
        cid = w.register_channel("/tf", "json", sid)
        w.add_message(cid, 1_000_000_005, orjson.dumps(message), 1_000_000_005)
        w.finish()
    reader = LogReader(path)
    assert reader.message_encoding("/tf") == "json"
    assert reader.messages("/tf") == [(1.000000005, message)]
    assert [m for _, block in reader.iter_blocks(["/tf"]) for _, m in block] == [message]
