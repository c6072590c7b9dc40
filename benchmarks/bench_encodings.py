"""Message encodings Foxglove reads, for a block of pr2_fig5 ticks: which one should the log use?

    python benchmarks/bench_encodings.py [--ticks 200] [--repeat 15]

For the two largest topics of a pr2_fig5 log (``/tf``: 23 frames; ``/joint_states``: 17
joints; together about half of a tick's bytes) and a block of ``--ticks`` ticks of real-sized
random data, median over ``--repeat`` rounds, per tick (µs):

* JSON, each tick's message dict through orjson (what ``LogWriter.write`` does): the baseline;
* JSON through ``vkctask.log.template`` (a block's floats in one orjson call, the constant
  text encoded once): what ``vkc run`` writes;
* protobuf wire format (Foxglove's ``foxglove.FrameTransforms`` and a JointState message with
  packed doubles) through the same template machinery, each double as its 8 bytes from one
  numpy ``tobytes`` of the block: no float-to-text at all. No protobuf library is involved, so
  this is a lower bound for any protobuf encoder in Python;

each then compressed with zstd (levels 1 and 3) and lz4 as the MCAP chunks are; plus the
bytes per tick and, for JSON, decoding with orjson (the log's readers). The choice and the
why are in ``docs/log.md`` ("Encoding").
"""

from __future__ import annotations

import argparse
import os
import statistics
import struct
import time
from collections.abc import Callable

import lz4.frame
import numpy as np
import orjson
import zstandard

from vkctask.log.template import JsonTemplate, Num, Nums, Raw

FRAMES = 23
JOINTS = 17
_OPT = orjson.OPT_SERIALIZE_NUMPY


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _field(number: int, wire: int) -> bytes:
    return _varint(number << 3 | wire)


def _string(number: int, s: str) -> bytes:
    data = s.encode()
    return _field(number, 2) + _varint(len(data)) + data


class ProtoTemplate:
    """Constant protobuf bytes around 8-byte double slots and raw per-tick slots (the same
    interleave and join as :class:`JsonTemplate`)."""

    def __init__(self, pieces: list[bytes], kinds: list[str]) -> None:
        self.pieces, self.kinds = pieces, kinds
        self.floats = kinds.count("f")
        self._fpos = [i for i, k in enumerate(kinds) if k == "f"]
        self._rpos = [i for i, k in enumerate(kinds) if k == "r"]

    def encode(self, floats: np.ndarray, raws: list[list[bytes]]) -> list[bytes]:
        nb = floats.shape[0]
        width = 2 * len(self.kinds) + 1
        seq: list[bytes] = [b""] * (nb * width)
        for j, piece in enumerate(self.pieces):
            seq[2 * j :: width] = [piece] * nb
        cells = np.ascontiguousarray(floats, dtype="<f8").view("S8").ravel().tolist()
        # 'S8' drops trailing zero bytes; pad them back (a double's bytes are 8 exactly)
        cells = [c if len(c) == 8 else c.ljust(8, b"\0") for c in cells]
        for j, pos in enumerate(self._fpos):
            seq[2 * pos + 1 :: width] = cells[j :: self.floats]
        for pos, column in zip(self._rpos, raws, strict=True):
            seq[2 * pos + 1 :: width] = column
        return [b"".join(seq[k : k + width]) for k in range(0, nb * width, width)]


def proto_tf(frames: list[tuple[str, str]]) -> tuple[ProtoTemplate, Callable[[float], bytes]]:
    """``foxglove.FrameTransforms``: per frame (field 1 of the message, its length first, which
    depends on the timestamp's varints) parent (2), child (3), translation (4: x, y, z
    doubles 1-3), rotation (5: x, y, z, w doubles 1-4), then the timestamp (1); fields may come
    in any order on the wire."""
    pieces: list[bytes] = []
    kinds: list[str] = []
    pending = b""
    for parent, child in frames:
        pieces.append(pending)
        kinds.append("r")  # frame head: tag + length (with this tick's timestamp)
        body = _string(2, parent) + _string(3, child) + _field(4, 2) + _varint(27)
        for k in range(3):
            pieces.append(body + _field(k + 1, 1))
            kinds.append("f")
            body = b""
        body = _field(5, 2) + _varint(36)
        for k in range(4):
            pieces.append(body + _field(k + 1, 1))
            kinds.append("f")
            body = b""
        pieces.append(b"")
        kinds.append("r")  # the timestamp field
        pending = b""
    pieces.append(b"")

    def stamp(t: float) -> bytes:
        sec, nsec = divmod(round(t * 1e9), 1_000_000_000)
        ts = _field(1, 0) + _varint(sec) + _field(2, 0) + _varint(nsec)
        return _field(1, 2) + _varint(len(ts)) + ts

    return ProtoTemplate(pieces, kinds), stamp


def _varint5(n: int) -> bytes:
    """``n`` < 2**35 as a 5-byte varint (over-long encodings are valid protobuf): a fixed size."""
    return bytes([(n >> 7 * k) & 0x7F | (0x80 if k < 4 else 0) for k in range(5)])


def proto_tf_records(frames: list[tuple[str, str]], nb: int) -> Callable[..., list[bytes]]:
    """``foxglove.FrameTransforms`` as one numpy record per frame, the timestamp's varints
    written over-long at a fixed 5 bytes so every frame has a fixed size: a block's messages
    are one ``tobytes`` and one slice per tick, the least Python work protobuf can take.
    """
    fields: list[tuple[str, str]] = []
    consts: dict[str, bytes] = {}
    ts_len = 1 + 1 + 1 + 5 + 1 + 5  # tag, length, (tag, 5-byte varint) × 2
    for i, (p, c) in enumerate(frames):
        body = len(_string(2, p) + _string(3, c)) + 2 + 27 + 2 + 36 + ts_len
        head = _field(1, 2) + _varint(body) + _string(2, p) + _string(3, c)
        head += _field(4, 2) + _varint(27) + _field(1, 1)
        pieces = [head, _field(2, 1), _field(3, 1), _field(5, 2) + _varint(36) + _field(1, 1)]
        pieces += [_field(2, 1), _field(3, 1), _field(4, 1)]
        for k, piece in enumerate(pieces):
            consts[f"c{i}_{k}"] = piece
            fields.append((f"c{i}_{k}", f"S{len(piece)}"))
            fields.append((f"d{i}_{k}", "<f8"))
        fields.append((f"ts{i}", f"S{ts_len}"))
    dtype = np.dtype(fields)
    rec = np.zeros(nb, dtype=dtype)
    for name, piece in consts.items():
        rec[name] = piece

    def encode(values: np.ndarray, times: np.ndarray) -> list[bytes]:
        for i in range(len(frames)):
            for k in range(7):
                rec[f"d{i}_{k}"] = values[:, i, k]
        stamps = []
        for t in times.tolist():
            sec, nsec = divmod(round(t * 1e9), 1_000_000_000)
            stamps.append(
                _field(1, 2)
                + bytes([ts_len - 2])
                + b"\x08"
                + _varint5(sec)
                + b"\x10"
                + _varint5(nsec)
            )
        for i in range(len(frames)):
            rec[f"ts{i}"] = stamps
        data = rec.tobytes()
        size = dtype.itemsize
        return [data[k * size : (k + 1) * size] for k in range(nb)]

    return encode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--log", help="also recompress this MCAP log's chunks (e.g. a vkc run's)")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    nb = args.ticks
    frames = [(f"pr2_link_{k}", f"pr2_link_{k + 1}") for k in range(FRAMES)]
    names = [f"r_joint_{k}_of_the_arm" for k in range(JOINTS)]
    tf = rng.normal(size=(nb, FRAMES, 7))
    tf[:, :, 3:] /= np.linalg.norm(tf[:, :, 3:], axis=2, keepdims=True)
    js = rng.normal(size=(nb, 2 * JOINTS))
    times = np.arange(nb) * 0.005 + 3.0

    def json_dicts() -> list[bytes]:
        out = []
        for k in range(nb):
            sec, nsec = divmod(round(times[k] * 1e9), 1_000_000_000)
            stamp = {"sec": sec, "nsec": nsec}
            out.append(
                orjson.dumps(
                    {
                        "transforms": [
                            {
                                "timestamp": stamp,
                                "parent_frame_id": p,
                                "child_frame_id": c,
                                "translation": dict(zip("xyz", tf[k, i, :3].tolist(), strict=True)),
                                "rotation": dict(zip("xyzw", tf[k, i, 3:].tolist(), strict=True)),
                            }
                            for i, (p, c) in enumerate(frames)
                        ]
                    }
                )
            )
            out.append(
                orjson.dumps(
                    {"name": names, "position": js[k, :JOINTS], "velocity": js[k, JOINTS:]},
                    option=_OPT,
                )
            )
        return out

    tf_tpl = JsonTemplate(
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
    js_tpl = JsonTemplate({"name": names, "position": Nums(JOINTS), "velocity": Nums(JOINTS)})

    def json_templates() -> list[bytes]:
        stamps = [
            b'{"sec":%d,"nsec":%d}' % divmod(round(t * 1e9), 1_000_000_000) for t in times.tolist()
        ]
        a = tf_tpl.encode(tf.reshape(nb, -1), [stamps] * tf_tpl.raws)
        return a + js_tpl.encode(js)

    ptf, pstamp = proto_tf(frames)
    name_bytes = b"".join(_string(1, n) for n in names)
    packed = _varint(8 * JOINTS)
    pjs = ProtoTemplate(
        [name_bytes + _field(2, 2) + packed, _field(3, 2) + packed, b""], ["r", "r"]
    )

    def protobuf() -> list[bytes]:
        stamps = [pstamp(t) for t in times.tolist()]
        raws: list[list[bytes]] = []
        for p, c in frames:
            size = len(_string(2, p) + _string(3, c)) + 2 + 27 + 2 + 36
            raws += [[_field(1, 2) + _varint(size + len(s)) for s in stamps], stamps]
        a = ptf.encode(tf.reshape(nb, -1), raws)
        pos = js[:, :JOINTS].astype("<f8")
        vel = js[:, JOINTS:].astype("<f8")
        b = pjs.encode(np.zeros((nb, 0)), [[r.tobytes() for r in pos], [r.tobytes() for r in vel]])
        return a + b

    # the protobuf bytes decode to the same doubles (packed positions, one frame's fields)
    msg = protobuf()
    first = msg[nb]
    start = len(name_bytes) + 1 + len(packed)
    assert np.array_equal(np.frombuffer(first[start : start + 8 * JOINTS], "<f8"), js[0, :JOINTS])
    frame0 = msg[0]
    x_at = frame0.index(_field(4, 2) + _varint(27)) + 3
    assert struct.unpack("<d", frame0[x_at : x_at + 8])[0] == tf[0, 0, 0]

    tf_records = proto_tf_records(frames, nb)

    def protobuf_records() -> list[bytes]:
        a = tf_records(tf, times)
        data = js.astype("<f8")
        head1 = name_bytes + _field(2, 2) + packed
        head2 = _field(3, 2) + packed
        n = 8 * JOINTS
        b = [head1 + r[:n] + head2 + r[n:] for r in (row.tobytes() for row in data)]
        return a + b

    # the record form decodes to the same doubles as the template form
    rec_msg = protobuf_records()
    x_at = rec_msg[0].index(_field(4, 2) + _varint(27)) + 3
    assert struct.unpack("<d", rec_msg[0][x_at : x_at + 8])[0] == tf[0, 0, 0]

    encoders = {"JSON, a dict per message": json_dicts, "JSON, templates per block": json_templates}
    encoders["protobuf, templates per block"] = protobuf
    encoders["protobuf, numpy records per block"] = protobuf_records
    from vkctask.log.mcap_file import _compressor

    compressors: dict[str, Callable[[bytes], bytes]] = {
        "the log's": _compressor("zstd"),  # zstd 1 with a smaller table, longer matches
        "zstd 1": zstandard.ZstdCompressor(level=1).compress,
        "zstd 3": zstandard.ZstdCompressor(level=3).compress,
        "lz4": lz4.frame.compress,
    }
    rows = []
    for name, fn in encoders.items():
        times_enc, sizes, comp = [], 0, {c: [] for c in compressors}
        packed_size = {c: 0 for c in compressors}
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = fn()
            times_enc.append(time.perf_counter() - t0)
            data = b"".join(out)
            sizes = len(data)
            for c, f in compressors.items():
                t1 = time.perf_counter()
                z = f(data)
                comp[c].append(time.perf_counter() - t1)
                packed_size[c] = len(z)
        rows.append((name, statistics.median(times_enc), sizes, comp, packed_size))
    decode = []
    data = json_templates()
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        for m in data:
            orjson.loads(m)
        decode.append(time.perf_counter() - t0)
    base = rows[0][1]
    print(
        f"/tf ({FRAMES} frames) + /joint_states ({JOINTS} joints), blocks of {nb} ticks, median "
        f"of {args.repeat}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; "
        "µs per tick"
    )
    head = "".join(f"{'+ ' + c:>10}" for c in compressors)
    print(f"{'encoding':<34}{'encode':>8}{'×':>6}{'bytes':>7}{head}{'  zstd-1 bytes':>14}")
    for name, t, size, comp, psize in rows:
        cols = "".join(f"{(t + statistics.median(v)) / nb * 1e6:10.1f}" for v in comp.values())
        print(
            f"{name:<34}{t / nb * 1e6:8.1f}{t / base:6.2f}{size / nb:7.0f}{cols}"
            f"{psize['zstd 1'] / nb:14.0f}"
        )
    dec = statistics.median(decode) / nb * 1e6
    print(f"decoding the JSON with orjson (the log's readers): {dec:.1f} µs per tick")
    if args.log:
        recompress(args.log, compressors, args.repeat)


def recompress(path: str, compressors: dict[str, Callable[[bytes], bytes]], repeat: int) -> None:
    """Each compressor on the uncompressed chunks of a real log: ns per byte and ratio."""
    import io

    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        records = StreamReader(io.BytesIO(f.read()), emit_chunks=True).records
        chunks = [r for r in records if isinstance(r, Chunk)]
    raw = [
        zstandard.decompress(c.data, c.uncompressed_size) if c.compression == "zstd" else c.data
        for c in chunks
        if c.compression in ("zstd", "")
    ]
    total = sum(len(r) for r in raw)
    print(f"{path}: {len(raw)} chunks, {total / 1e6:.1f} MB of records")
    for name, f in compressors.items():
        best, size = [], 0
        for _ in range(max(1, repeat // 5)):
            t0 = time.perf_counter()
            size = sum(len(f(r)) for r in raw)
            best.append(time.perf_counter() - t0)
        ns = statistics.median(best) / total * 1e9
        print(f"  {name:<8} {ns:6.2f} ns per byte, ratio {total / size:5.2f}")


if __name__ == "__main__":
    main()
