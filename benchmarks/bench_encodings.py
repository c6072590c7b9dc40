"""``/tf`` encodings Foxglove reads, on a real pr2_fig5 run's transforms: which should the log use?

    python benchmarks/bench_encodings.py [--seconds 4] [--repeat 7] [--log RUN.mcap]

Runs ``--seconds`` of pr2_fig5 in this process and keeps what its block writer put on ``/tf``
(each block's tick log times and its 23 frames' translations and quaternions: the real
numbers),
cut in parts of ``--part`` ticks as ``vkc run`` hands them to its writer, then, median over
``--repeat`` rounds, per tick (µs):

* JSON, each tick's message dict through orjson (what ``LogWriter.write`` does for a dict);
* JSON through ``vkctask.log.template`` for each part (what ``vkc run`` wrote before ``/tf``
  was protobuf);
* protobuf (``foxglove.FrameTransforms``, :mod:`vkctask.log.protobuf`) one message at a time
  (``FrameTransformsEncoder.encode_one``: the per-tick writers, ``vkc serve``);
* protobuf for each part (``FrameTransformsEncoder.encode``: what ``vkc run`` writes), on
  numpy's path and (where it is compiled) the native kernel ``pbtf``, which ``vkc run`` uses;

and for each the bytes per tick, then what the file pays for them: the log's compressor
(zstd 1, ``hash_log`` 13, ``min_match`` 7) on 256 KiB pieces as the chunks are, the bytes
after it, the CRC of the chunks; and the reader side: decoding every message back to the
``/tf`` dict (orjson for JSON; vkctask's decoder and, when installed, Google's protobuf
runtime for protobuf). ``--log`` also recompresses a log's chunks with zstd 1, zstd 3 and lz4.
The choice and the why are in ``docs/log.md`` ("Encoding").
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import zlib
from collections.abc import Callable
from datetime import UTC
from pathlib import Path
from typing import Any

import lz4.frame
import orjson
import zstandard

from vkctask import native
from vkctask.log.protobuf import FrameTransformsDecoder, FrameTransformsEncoder, descriptor
from vkctask.log.template import JsonTemplate, Num, Raw

ROOT = Path(__file__).resolve().parents[1]
CHUNK = 256 * 1024
Part = tuple[Any, Any]  # tick log times [ns] (B,), values (B, frames, 7)


def _compress_and_crc(data: bytes, compress: Callable[[bytes], bytes]) -> tuple[float, float, int]:
    """``data`` cut in the writer's chunk size, compressed and CRC'd as the file's chunks are:
    the two times [s] and the compressed bytes.
    """
    pieces = [data[k : k + CHUNK] for k in range(0, len(data), CHUNK)]
    t0 = time.perf_counter()
    packed = sum(len(compress(p)) for p in pieces)
    t1 = time.perf_counter()
    for p in pieces:
        zlib.crc32(p)
    return t1 - t0, time.perf_counter() - t1, packed


def real_tf(seconds: float) -> tuple[list[tuple[str, str]], list[Part]]:
    """The frames and every part's ``/tf`` of ``seconds`` of pr2_fig5, as its writer had them."""
    import tempfile

    from vkctask.sim.blocks import BlockRecorder
    from vkctask.sim.runner import run_spec
    from vkctask.spec import load_spec

    parts: list[Part] = []
    frames: list[tuple[str, str]] = []
    original = BlockRecorder._encode_solved

    def spy(self: BlockRecorder, ns: Any, d: dict[str, Any]) -> Any:
        frames[:] = self.tf.frames
        parts.append((list(ns), d["tf"].copy()))
        return original(self, ns, d)

    BlockRecorder._encode_solved = spy  # type: ignore[method-assign]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            spec = load_spec(ROOT / "specs" / "pr2_fig5.yaml")
            run_spec(
                spec,
                log_path=Path(tmp) / "run.mcap",
                duration=seconds,
                expect=False,
                log_process=False,
            )
    finally:
        BlockRecorder._encode_solved = original  # type: ignore[method-assign]
    return frames, parts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument(
        "--part", type=int, default=50, help="ticks per part (vkc run's writer: 0.25 s)"
    )
    ap.add_argument("--log", help="also recompress this MCAP log's chunks (e.g. a vkc run's)")
    ap.add_argument(
        "--scene",
        metavar="RUN.mcap",
        help="also measure this log's per-tick scene topics (JSON) as protobuf SceneUpdate",
    )
    args = ap.parse_args()
    frames, blocks = real_tf(args.seconds)
    parts = [  # as vkc run hands them to its writer process: parts of its blocks
        (times[k : k + args.part], values[k : k + args.part])
        for times, values in blocks
        for k in range(0, len(times), args.part)
    ]
    ticks = sum(len(t) for t, _ in parts)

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
    ns_parts = [list(ns) for ns, _ in parts]

    def json_dicts() -> list[bytes]:
        out = []
        for ns_list, (_, values) in zip(ns_parts, parts, strict=True):
            for ns, v in zip(ns_list, values.tolist(), strict=True):
                sec, nsec = divmod(ns, 1_000_000_000)
                out.append(
                    orjson.dumps(
                        {
                            "transforms": [
                                {
                                    "timestamp": {"sec": sec, "nsec": nsec},
                                    "parent_frame_id": p,
                                    "child_frame_id": c,
                                    "translation": dict(zip("xyz", row[:3], strict=True)),
                                    "rotation": dict(zip("xyzw", row[3:], strict=True)),
                                }
                                for (p, c), row in zip(frames, v, strict=True)
                            ]
                        }
                    )
                )
        return out

    def json_templates() -> list[bytes]:
        out: list[bytes] = []
        for ns_list, (_, values) in zip(ns_parts, parts, strict=True):
            stamps = [b'{"sec":%d,"nsec":%d}' % divmod(ns, 1_000_000_000) for ns in ns_list]
            out += tpl.encode(values.reshape(len(values), -1), [stamps] * tpl.raws)
        return out

    encoder = FrameTransformsEncoder(frames)

    def protobuf_messages() -> list[bytes]:
        out = []
        for ns_list, (_, values) in zip(ns_parts, parts, strict=True):
            out += [encoder.encode_one(ns, v) for ns, v in zip(ns_list, values, strict=True)]
        return out

    def protobuf_parts() -> list[bytes]:
        out: list[bytes] = []
        for ns_list, (_, values) in zip(ns_parts, parts, strict=True):
            out += encoder.encode(ns_list, values)
        return out

    def protobuf_parts_numpy() -> list[bytes]:
        with native.numpy_path("pbtf"):
            return protobuf_parts()

    encoders: dict[str, Callable[[], list[bytes]]] = {
        "JSON, a dict per message": json_dicts,
        "JSON, templates per part (before)": json_templates,
        "protobuf, one message at a time": protobuf_messages,
        "protobuf, per part, numpy's path": protobuf_parts_numpy,
        "protobuf, per part (now)": protobuf_parts,
    }
    # the same numbers every way
    decoded_json = [orjson.loads(m) for m in json_templates()]
    decoder = FrameTransformsDecoder()
    assert [decoder(m) for m in protobuf_parts()] == decoded_json
    assert protobuf_parts() == protobuf_messages() == protobuf_parts_numpy()
    assert [orjson.loads(m) for m in json_dicts()] == decoded_json

    from vkctask.log.mcap_file import _compressor

    compress = _compressor("zstd")
    official = _official()
    results = []
    for name, fn in encoders.items():
        enc, zst, crc, dec, dec_official = [], [], [], [], []
        data = b""
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = fn()
            enc.append(time.perf_counter() - t0)
            data = b"".join(out)
            tz, tc, packed = _compress_and_crc(data, compress)
            zst.append(tz)
            crc.append(tc)
            if name.startswith("JSON"):
                t0 = time.perf_counter()
                for m in out:
                    orjson.loads(m)
                dec.append(time.perf_counter() - t0)
            else:
                read = FrameTransformsDecoder()
                t0 = time.perf_counter()
                for m in out:
                    read(m)
                dec.append(time.perf_counter() - t0)
                if official is not None:
                    t0 = time.perf_counter()
                    for m in out:
                        official.FromString(m)
                    dec_official.append(time.perf_counter() - t0)
        results.append((name, enc, len(data), zst, packed, crc, dec, dec_official))

    us = 1e6 / ticks
    print(
        f"/tf of {args.seconds:g} s of pr2_fig5 ({ticks} ticks in {len(parts)} parts, "
        f"{len(frames)} frames), median of {args.repeat}; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; µs per tick"
    )
    print(
        f"{'encoding':<36}{'encode':>8}{'bytes':>7}{'zstd':>7}{'crc':>6}{'total':>8}"
        f"{'zstd B':>8}{'decode':>8}"
    )
    base = None
    for name, enc, size, zst, packed, crc, dec, _ in results:
        e, z, c = (statistics.median(v) * us for v in (enc, zst, crc))
        total = e + z + c
        base = base if base is not None else total
        print(
            f"{name:<36}{e:8.1f}{size / ticks:7.0f}{z:7.1f}{c:6.1f}{total:8.1f}"
            f"{packed / ticks:8.0f}{statistics.median(dec) * us:8.1f}"
        )
    for name, *_, dec_official in results:
        if dec_official:
            print(
                f"  {name}: decoded by Google's protobuf runtime (upb) in "
                f"{statistics.median(dec_official) * us:.1f} µs per tick"
            )
    if args.log:
        recompress(args.log, args.repeat)
    if args.scene:
        scene_as_protobuf(args.scene, args.repeat)


def _scene_dict(message: dict[str, Any]) -> dict[str, Any]:
    """A JSON ``foxglove.SceneUpdate`` as protobuf's JSON mapping reads it: its times
    (``{sec, nsec}``) as a Timestamp's and a Duration's strings."""

    def walk(x: Any, key: str = "") -> Any:
        if isinstance(x, dict):
            if key in ("timestamp", "lifetime") and set(x) == {"sec", "nsec"}:
                ns = x["sec"] * 1_000_000_000 + x["nsec"]
                if key == "lifetime":
                    return f"{ns / 1e9:.9f}s"
                from datetime import datetime

                stamp = datetime.fromtimestamp(x["sec"], tz=UTC)
                return stamp.strftime("%Y-%m-%dT%H:%M:%S") + f".{x['nsec']:09d}Z"
            return {k: walk(v, k) for k, v in x.items()}
        if isinstance(x, list):
            return [walk(v, key) for v in x]
        return x

    out: dict[str, Any] = walk(message)
    return out


def scene_as_protobuf(path: str, repeat: int) -> None:
    """The per-tick scene topics of a log (``/scene/wrench``, ``/scene/vkc``: JSON, as
    ``vkc run`` writes them) against the same messages as protobuf ``foxglove.SceneUpdate``
    (Foxglove's SDK's descriptors, serialized by Google's runtime: its zero fields omitted,
    so a fixed-layout writer like ``/tf``'s, which writes them, would be somewhat larger):
    bytes, the log's zstd and the CRC on them, and decoding. Needs the ``test`` extra.
    """
    import warnings

    from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory

    from vkctask.log import LogReader
    from vkctask.log.mcap_file import _compressor

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from foxglove import messages as fm

    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(fm.SceneUpdate.get_schema().data).file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.SceneUpdate"))
    compress = _compressor("zstd")
    reader = LogReader(path)
    print(f"{path}: the per-tick scene topics as JSON and as protobuf SceneUpdate")
    print(
        f"{'topic':<16}{'encoding':<10}{'msgs':>6}{'bytes':>7}{'zstd':>7}{'crc':>6}"
        f"{'zstd B':>8}{'decode':>8}  (µs per message)"
    )
    for topic in ("/scene/wrench", "/scene/vkc"):
        if not reader.has_topic(topic):
            continue
        raw = [d for _, _, datas in reader.iter_raw([topic]) for d in datas]
        protos = [
            json_format.ParseDict(_scene_dict(orjson.loads(d)), cls()).SerializeToString()
            for d in raw
        ]
        for name, data, decode in (
            ("JSON", raw, orjson.loads),
            ("protobuf", protos, cls.FromString),
        ):
            blob = b"".join(data)
            zst, crc, dec = [], [], []
            packed = 0
            for _ in range(repeat):
                tz, tc, packed = _compress_and_crc(blob, compress)
                zst.append(tz)
                crc.append(tc)
                t0 = time.perf_counter()
                for m in data:
                    decode(m)
                dec.append(time.perf_counter() - t0)
            n = len(data)
            print(
                f"{topic:<16}{name:<10}{n:6d}{len(blob) / n:7.0f}"
                f"{statistics.median(zst) / n * 1e6:7.2f}{statistics.median(crc) / n * 1e6:6.2f}"
                f"{packed / n:8.0f}{statistics.median(dec) / n * 1e6:8.1f}"
            )


def _official() -> Any:
    """Google's message class of foxglove.FrameTransforms, if protobuf is installed."""
    try:
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    except ImportError:
        return None
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(descriptor()).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.FrameTransforms"))


def recompress(path: str, repeat: int) -> None:
    """Each compressor on the uncompressed chunks of a real log: ns per byte and ratio."""
    import io

    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    from vkctask.log.mcap_file import _compressor

    compressors: dict[str, Callable[[bytes], bytes]] = {
        "the log's": _compressor("zstd"),  # zstd 1 with a smaller table, longer matches
        "zstd 1": zstandard.ZstdCompressor(level=1).compress,
        "zstd 3": zstandard.ZstdCompressor(level=3).compress,
        "lz4": lz4.frame.compress,
    }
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
    for name, fn in compressors.items():
        best, size = [], 0
        for _ in range(max(1, repeat // 5)):
            t0 = time.perf_counter()
            size = sum(len(fn(r)) for r in raw)
            best.append(time.perf_counter() - t0)
        ns = statistics.median(best) / total * 1e9
        print(f"  {name:<9} {ns:6.2f} ns per byte, ratio {total / size:5.2f}")


if __name__ == "__main__":
    main()
