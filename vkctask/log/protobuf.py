"""``/tf`` in protobuf: Foxglove's ``foxglove.FrameTransforms``, its wire format written for a
whole block of ticks with numpy and read back without a protobuf runtime.

The schema is Foxglove's own: the MCAP schema record of ``/tf`` has encoding ``protobuf``, name
``foxglove.FrameTransforms`` and as data the serialized ``google.protobuf.FileDescriptorSet``
of ``foxglove/FrameTransforms.proto`` and its dependencies (``FrameTransform``, ``Vector3``,
``Quaternion``, ``google/protobuf/timestamp.proto``), shipped in
``vkctask/log/foxglove/FrameTransforms.fds`` byte for byte as Foxglove's SDK (``foxglove-sdk``)
publishes it (``scripts/foxglove_descriptors.py`` writes it; ``tests/log/test_protobuf.py``
checks it against the SDK's).

The wire format (proto3), as this module writes it: every field in field-number order and
written even when it is 0 (a parser reads an explicit default as the default), the doubles as
their 8 little-endian bytes (wire type 1)::

    FrameTransforms  := (0x0a <len> FrameTransform)*
    FrameTransform   := 0x0a <len> Timestamp  0x12 <len> parent  0x1a <len> child
                        0x22 0x1b Vector3  0x2a 0x24 Quaternion
    Timestamp        := 0x08 <varint seconds>  0x10 <varint nanos>
    Vector3          := 0x09 x  0x11 y  0x19 z            (three doubles: 27 bytes)
    Quaternion       := 0x09 x  0x11 y  0x19 z  0x21 w    (four doubles: 36 bytes)

So a message's layout is fixed by its frame ids and the byte lengths of its timestamp's two
varints. :class:`FrameTransformsEncoder` writes a block of ticks with one template per run of
ticks whose varints have equal lengths: the native kernel ``pbtf`` (``vkctask/native/pbtf.c``)
copies the template and puts the doubles' and the varints' bytes in, or (``VKCTASK_NATIVE=0``,
no compiler) numpy does, with one indexed assignment into copies of the template: the same
bytes, and no Python per tick but one slice of the block's bytes per message.
:meth:`FrameTransformsEncoder.encode_one` writes one message with one ``struct.pack``, and
:func:`encode_transforms` / :func:`encode_frame_transforms` field by field (the reference;
the latter from the message's dict, each transform with its own timestamp): the same bytes for
the same numbers.

Reading (:func:`decode_frame_transforms`, :class:`FrameTransformsDecoder`) accepts any valid
encoding (fields in any order, defaults omitted, unknown fields skipped, repeated singular
fields: the last one wins) and returns the dict the JSON ``/tf`` gave: ``{"transforms":
[{"timestamp": {"sec", "nsec"}, "parent_frame_id", "child_frame_id", "translation": {"x", "y",
"z"}, "rotation": {"x", "y", "z", "w"}}, ...]}``. A double that is NaN or infinite reads back
as that double (the JSON ``/tf`` wrote ``null``).
"""

from __future__ import annotations

import ctypes
import itertools
import struct
from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from vkctask.errors import LogError

#: The MCAP schema name and encodings of ``/tf``.
SCHEMA_NAME = "foxglove.FrameTransforms"
SCHEMA_ENCODING = "protobuf"
MESSAGE_ENCODING = "protobuf"

_NS_PER_S = 1_000_000_000
_TRANSLATION_LEN = 27  # three (tag, double) pairs
_ROTATION_LEN = 36  # four
_TRANSLATION_HEAD = b"\x22\x1b"  # field 4, wire type 2, 27 bytes
_ROTATION_HEAD = b"\x2a\x24"  # field 5, wire type 2, 36 bytes
_DOUBLE_TAGS = (b"\x09", b"\x11", b"\x19", b"\x21")  # fields 1-4, wire type 1 (64-bit)
_U64 = 1 << 64


@lru_cache(maxsize=1)
def descriptor() -> bytes:
    """The serialized ``FileDescriptorSet`` of ``foxglove.FrameTransforms`` (the schema
    record's data), as Foxglove publishes it.
    """
    from importlib import resources  # here: a run's process never reads it (the writer does)

    return resources.files("vkctask.log").joinpath("foxglove/FrameTransforms.fds").read_bytes()


def varint(n: int) -> bytes:
    """The protobuf varint of ``n`` (a negative int64 as its 10-byte two's complement)."""
    if n < 0:
        n += _U64
    out = bytearray()
    while n > 0x7F:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _string(tag: bytes, s: str) -> bytes:
    data = s.encode("utf-8")
    return tag + varint(len(data)) + data


def _frame_ids(frames: Sequence[tuple[str, str]]) -> list[bytes]:
    """Each frame's constant ``parent`` and ``child`` fields."""
    out = []
    for parent, child in frames:
        if type(parent) is not str or type(child) is not str:
            raise LogError(f"/tf: frame ids must be strings, got {parent!r}, {child!r}")
        out.append(_string(b"\x12", parent) + _string(b"\x1a", child))
    return out


def _frame(ids: bytes, timestamp: bytes, values: Sequence[float]) -> bytes:
    """One ``FrameTransform`` field of ``FrameTransforms`` (tag, length, body)."""
    tx, ty, tz, x, y, z, w = values
    body = b"".join(
        (
            b"\x0a",
            varint(len(timestamp)),
            timestamp,
            ids,
            _TRANSLATION_HEAD,
            struct.pack("<BdBdBd", 0x09, tx, 0x11, ty, 0x19, tz),
            _ROTATION_HEAD,
            struct.pack("<BdBdBdBd", 0x09, x, 0x11, y, 0x19, z, 0x21, w),
        )
    )
    return b"\x0a" + varint(len(body)) + body


def _timestamp(sec: int, nsec: int) -> bytes:
    return b"\x08" + varint(sec) + b"\x10" + varint(nsec)


def encode_transforms(frames: Sequence[tuple[str, str]], ns: int, values: Any) -> bytes:
    """One ``FrameTransforms`` message: each ``(parent, child)`` of ``frames`` with its row of
    ``values`` (n, 7: translation ``x, y, z``, quaternion ``x, y, z, w``), every transform
    stamped with log time ``ns`` [ns]. The same bytes as :class:`FrameTransformsEncoder`.
    """
    ts = _timestamp(*divmod(int(ns), _NS_PER_S))
    rows = np.asarray(values, dtype=float).reshape(len(frames), 7).tolist()
    return b"".join(_frame(ids, ts, row) for ids, row in zip(_frame_ids(frames), rows, strict=True))


def encode_frame_transforms(message: Mapping[str, Any]) -> bytes:
    """The protobuf of a ``foxglove.FrameTransforms`` message given as the JSON ``/tf``'s dict
    (each transform with its own timestamp ``{"sec", "nsec"}``; ``translation`` and
    ``rotation`` as ``{"x", ...}`` mappings). Raises :class:`LogError` for a message of
    another shape.
    """
    try:
        out = []
        for tr in message["transforms"]:
            stamp = tr["timestamp"]
            sec, nsec = stamp["sec"], stamp["nsec"]
            if type(sec) is not int or type(nsec) is not int:
                raise TypeError(f"timestamp sec and nsec must be integers, got {stamp!r}")
            if not -(1 << 63) <= sec < 1 << 63 or not -(1 << 31) <= nsec < 1 << 31:
                raise ValueError(f"timestamp out of range: {stamp!r}")
            t, r = tr["translation"], tr["rotation"]
            values = [float(t[k]) for k in "xyz"] + [float(r[k]) for k in "xyzw"]
            (ids,) = _frame_ids([(tr["parent_frame_id"], tr["child_frame_id"])])
            out.append(_frame(ids, _timestamp(sec, nsec), values))
    except (KeyError, TypeError, ValueError) as err:
        raise LogError(f"/tf: not a foxglove.FrameTransforms message: {err!r:.200}") from err
    return b"".join(out)


class _Layout:
    """The bytes of one message for fixed varint lengths, where its doubles and its
    timestamps' varint bytes go, and how to write a run of ticks' messages (native or numpy)
    or one (``struct``).
    """

    def __init__(self, ids: list[bytes], len_sec: int, len_nsec: int) -> None:
        ts = b"\x08" + b"\x00" * len_sec + b"\x10" + b"\x00" * len_nsec
        template = bytearray()
        doubles: list[int] = []  # offset of each double, (frame, 7) in C order
        stamps: list[int] = []  # offset of each frame's seconds varint (nanos follow 1 later)
        for frame_ids in ids:
            body_len = 2 + len(ts) + len(frame_ids) + 2 + _TRANSLATION_LEN + 2 + _ROTATION_LEN
            template += b"\x0a" + varint(body_len)
            template += b"\x0a" + varint(len(ts))
            stamps.append(len(template) + 1)
            template += ts + frame_ids + _TRANSLATION_HEAD
            for k in range(3):
                template += _DOUBLE_TAGS[k]
                doubles.append(len(template))
                template += b"\x00" * 8
            template += _ROTATION_HEAD
            for k in range(4):
                template += _DOUBLE_TAGS[k]
                doubles.append(len(template))
                template += b"\x00" * 8
        self.size = len(template)
        self.template = np.frombuffer(bytes(template), dtype=np.uint8)
        self.frames = len(ids)
        self.len_sec, self.len_nsec = len_sec, len_nsec
        #: each double's offset ((frame, 7) in C order) and each frame's seconds varint's
        #: (its nanos' varint starts ``len_sec + 1`` later)
        self.doubles = doubles
        self.stamps = stamps
        ts_cols = [o + d for o in stamps for d in range(len_sec)]
        ts_cols += [o + len_sec + 1 + d for o in stamps for d in range(len_nsec)]
        # the bytes of every tick that vary: its doubles' (8 each, in order), then the
        # varints' (each frame's seconds, then each frame's nanos)
        self.columns = np.concatenate(
            [(np.array(doubles)[:, None] + np.arange(8)).ravel(), np.array(ts_cols, dtype=int)]
        ).astype(np.intp)
        self._shift_sec = np.arange(len_sec, dtype=np.uint64) * np.uint64(7)
        self._shift_nsec = np.arange(len_nsec, dtype=np.uint64) * np.uint64(7)
        # one message by one struct.pack: per frame 18 arguments, the constant pieces (frame
        # head, ids, tags) between its seconds, nanos and seven doubles
        data = bytes(template)
        fmt, pos = ["<"], 0
        args: list[Any] = []
        for k, o in enumerate(stamps):
            items = [(o, f"{len_sec}s"), (o + len_sec + 1, f"{len_nsec}s")]
            items += [(d, "d") for d in doubles[7 * k : 7 * k + 7]]
            for off, code in items:
                fmt += (f"{off - pos}s", code)
                args += (data[pos:off], None)
                pos = off + (8 if code == "d" else int(code[:-1]))
        assert pos == self.size and len(args) == 18 * len(ids)
        self._struct = struct.Struct("".join(fmt))
        self._args = args
        self._native_args: tuple[bytes, np.ndarray, np.ndarray] | None = None

    def pack(self, sec: int, nsec: int, values: list[float]) -> bytes:
        """One message (the bytes :meth:`encode` gives for this tick): ``values`` is the
        (frames · 7) doubles in C order.
        """
        args = self._args.copy()
        f = self.frames
        args[1::18] = [varint(sec)] * f
        args[3::18] = [varint(nsec)] * f
        for j in range(7):
            args[5 + 2 * j :: 18] = values[j::7]
        return self._struct.pack(*args)

    def encode(self, sec: np.ndarray, nsec: np.ndarray, values: np.ndarray) -> bytes:
        """The messages of ``len(sec)`` ticks, concatenated (each :attr:`size` bytes): by the
        native kernel ``pbtf`` (``vkctask/native/pbtf.c``) where it runs, else numpy's.
        """
        lib = _pbtf_lib()
        if lib is not None:
            data = self._encode_native(lib, sec, nsec, values)
            if data is not None:
                return data
        return self._encode_numpy(sec, nsec, values)

    def _encode_native(
        self, lib: Any, sec: np.ndarray, nsec: np.ndarray, values: np.ndarray
    ) -> bytes | None:
        """:meth:`encode` by ``vkc_pbtf`` (``None`` if it declines: then numpy's path)."""
        n = len(sec)
        if self._native_args is None:
            tmpl = self.template.tobytes()
            dbl = np.array(self.doubles, dtype=np.int64)
            stamps = np.array(self.stamps, dtype=np.int64)
            self._native_args = (tmpl, dbl, stamps)
        tmpl, dbl, stamps = self._native_args
        vals = np.ascontiguousarray(values, dtype="<f8")
        s = np.ascontiguousarray(sec, dtype=np.uint64)
        ns = np.ascontiguousarray(nsec, dtype=np.uint64)
        out = np.empty(n * self.size, dtype=np.uint8)
        written = lib.vkc_pbtf(
            tmpl, self.size, n, vals.ctypes.data, len(self.doubles), dbl.ctypes.data,
            s.ctypes.data, ns.ctypes.data, self.len_sec, self.len_nsec, stamps.ctypes.data,
            self.frames, out.ctypes.data,
        )  # fmt: skip
        if written != n * self.size:
            return None
        data: bytes = out.tobytes()
        return data

    def _encode_numpy(self, sec: np.ndarray, nsec: np.ndarray, values: np.ndarray) -> bytes:
        """:meth:`encode` in numpy: the variable bytes in one indexed assignment."""
        n, f = len(sec), self.frames
        nd = 56 * f
        var = np.empty((n, len(self.columns)), dtype=np.uint8)
        var[:, :nd] = np.ascontiguousarray(values, dtype="<f8").reshape(n, 7 * f).view(np.uint8)
        ls = self.len_sec * f
        var[:, nd : nd + ls].reshape(n, f, self.len_sec)[:] = _varints(sec, self._shift_sec)[
            :, None, :
        ]
        var[:, nd + ls :].reshape(n, f, self.len_nsec)[:] = _varints(nsec, self._shift_nsec)[
            :, None, :
        ]
        out = np.empty((n, self.size), dtype=np.uint8)
        out[:] = self.template
        out[:, self.columns] = var
        return out.tobytes()


_I64, _PTR = ctypes.c_int64, ctypes.c_void_p
#: pbtf.c's function: template, size, n, values, ndoubles, dbl_off, sec, nsec, len_sec,
#: len_nsec, stamp_off, frames, out.
_PBTF = {
    "vkc_pbtf": (
        _I64,
        (ctypes.c_char_p, _I64, _I64, _PTR, _I64, _PTR, _PTR, _PTR, _I64, _I64, _PTR, _I64, _PTR),
    )
}


def _pbtf_lib() -> Any:
    """The ``pbtf`` kernel, or ``None`` when numpy's path runs (``VKCTASK_NATIVE=0``, a
    :func:`vkctask.native.numpy_path`, or no compiler). Asked per part.
    """
    from vkctask import native

    return native.bind("pbtf", _PBTF)


def _varints(n: np.ndarray, shifts: np.ndarray) -> np.ndarray:
    """The ``len(shifts)``-byte varints of the non-negative ``n`` (k,), as a (k, bytes)
    uint8 array (each must need exactly that many bytes).
    """
    out = (n.astype(np.uint64)[:, None] >> shifts) & np.uint64(0x7F)
    out[:, :-1] |= np.uint64(0x80)
    result: np.ndarray = out.astype(np.uint8)
    return result


#: The smallest number whose varint takes k + 1 bytes, k = 0 … 9.
_VARINT_STEPS = np.array([0] + [1 << (7 * k) for k in range(1, 10)], dtype=np.uint64)


def _varint_lengths(n: np.ndarray) -> np.ndarray:
    """The byte length of each uint64 ``n``'s varint."""
    return np.searchsorted(_VARINT_STEPS, n, side="right")


class FrameTransformsEncoder:
    """``foxglove.FrameTransforms`` messages of a fixed list of ``(parent, child)`` frames for
    blocks of ticks (:meth:`encode`); the bytes of :func:`encode_transforms` for each tick.
    """

    def __init__(self, frames: Sequence[tuple[str, str]]) -> None:
        self.frames = [(str(p), str(c)) for p, c in frames]
        self._ids = _frame_ids(frames)
        self._layouts: dict[tuple[int, int], _Layout] = {}

    def layout(self, len_sec: int, len_nsec: int) -> _Layout:
        """The layout of a message whose varints take ``len_sec`` and ``len_nsec`` bytes."""
        key = (len_sec, len_nsec)
        found = self._layouts.get(key)
        if found is None:
            found = self._layouts[key] = _Layout(self._ids, len_sec, len_nsec)
        return found

    def encode_one(self, ns: int, values: Any) -> bytes:
        """One message at log time ``ns`` [ns] of ``values`` (frames, 7): the bytes of
        :meth:`encode` for one tick, in one ``struct.pack`` (the per-tick writers' path).
        """
        flat = np.asarray(values, dtype=float).reshape(-1).tolist()
        if len(flat) != 7 * len(self.frames):
            raise LogError(f"/tf: expected {len(self.frames)} × 7 values, got {len(flat)}")
        if not 0 <= ns < _U64:
            raise LogError(f"/tf: log times must be integers in [0, 2**64) ns, got {ns}")
        sec, nsec = divmod(int(ns), _NS_PER_S)
        return self.layout(len(varint(sec)), len(varint(nsec))).pack(sec, nsec, flat)

    def encode(self, ns: Any, values: Any) -> list[bytes]:
        """One message per tick: log times ``ns`` (B,) [ns, integers in [0, 2**64)] and
        ``values`` (B, frames, 7) (each frame's translation and unit quaternion), every
        transform stamped with its tick's time.
        """
        try:
            if isinstance(ns, np.ndarray):
                if ns.dtype.kind not in "iu" or (ns.dtype.kind == "i" and (ns < 0).any()):
                    raise ValueError(f"got an array of {ns.dtype} {ns!r:.80}")
                ns = ns.astype(np.uint64).reshape(-1)
            else:  # Python ints (np.asarray would make floats of some mixes)
                ns = np.array([int(x) for x in ns], dtype=np.uint64)
        except (OverflowError, ValueError, TypeError) as err:
            raise LogError(f"/tf: log times must be integers in [0, 2**64) ns: {err}") from err
        values = np.asarray(values, dtype=float)
        n = len(ns)
        if values.shape != (n, len(self.frames), 7):
            raise LogError(
                f"/tf: expected values of shape ({n}, {len(self.frames)}, 7), got {values.shape}"
            )
        if n == 0:
            return []
        sec, nsec = np.divmod(ns, np.uint64(_NS_PER_S))
        ls, ln = _varint_lengths(sec), _varint_lengths(nsec)
        key = ls * 16 + ln  # the layout of each tick (varint lengths ≤ 10)
        # runs of ticks of one layout (a part of a run has one or two: the nanoseconds'
        # varint grows at 2**7, 2**14, 2**21, 2**28 ns into each second)
        cuts = [0, *(np.flatnonzero(key[1:] != key[:-1]) + 1).tolist(), n]
        out: list[bytes] = []
        for a, b in itertools.pairwise(cuts):
            lay = self.layout(int(ls[a]), int(ln[a]))
            data = lay.encode(sec[a:b], nsec[a:b], values[a:b])
            m = lay.size
            out += [data[j : j + m] for j in range(0, (b - a) * m, m)]
        return out


# -- reading ------------------------------------------------------------------------------


def _read_varint(data: bytes, pos: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= len(data):
            raise ValueError("truncated varint")
        b = data[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7
        if shift >= 70:
            raise ValueError("varint longer than 10 bytes")


def _fields(data: bytes) -> list[tuple[int, int, Any]]:
    """The ``(field number, wire type, value)`` of a message: an int (varint), bytes
    (length-delimited) or a float (64-bit: read as a double; 32-bit fields are skipped
    as no field of this schema has that type).
    """
    out: list[tuple[int, int, Any]] = []
    pos, end = 0, len(data)
    while pos < end:
        key, pos = _read_varint(data, pos)
        number, wire = key >> 3, key & 7
        value: Any
        if number == 0:
            raise ValueError("field number 0")
        if wire == 0:
            value, pos = _read_varint(data, pos)
        elif wire == 1:
            if pos + 8 > end:
                raise ValueError("truncated 64-bit field")
            value = struct.unpack_from("<d", data, pos)[0]
            pos += 8
        elif wire == 2:
            size, pos = _read_varint(data, pos)
            if pos + size > end:
                raise ValueError("truncated length-delimited field")
            value = data[pos : pos + size]
            pos += size
        elif wire == 5:
            if pos + 4 > end:
                raise ValueError("truncated 32-bit field")
            pos += 4
            continue
        else:
            raise ValueError(f"unsupported wire type {wire}")
        out.append((number, wire, value))
    return out


def _signed(n: int, bits: int) -> int:
    """A varint's int64/int32 value (negative numbers are written as 64-bit)."""
    n &= _U64 - 1
    if n >= 1 << 63:
        n -= _U64
    if bits == 32:  # int32: the low 32 bits, two's complement
        n &= 0xFFFFFFFF
        if n >= 1 << 31:
            n -= 1 << 32
    return n


def _decode_transform(data: bytes) -> dict[str, Any]:
    sec = nsec = 0
    parent = child = ""
    trans = [0.0, 0.0, 0.0]
    rot = [0.0, 0.0, 0.0, 0.0]
    for number, wire, value in _fields(data):
        if number == 1 and wire == 2:
            for n2, w2, v2 in _fields(value):
                if n2 == 1 and w2 == 0:
                    sec = _signed(v2, 64)
                elif n2 == 2 and w2 == 0:
                    nsec = _signed(v2, 32)
        elif number == 2 and wire == 2:
            parent = value.decode("utf-8")
        elif number == 3 and wire == 2:
            child = value.decode("utf-8")
        elif number in (4, 5) and wire == 2:
            target = trans if number == 4 else rot
            for n2, w2, v2 in _fields(value):
                if w2 == 1 and 1 <= n2 <= len(target):
                    target[n2 - 1] = v2
    return {
        "timestamp": {"sec": sec, "nsec": nsec},
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": {"x": trans[0], "y": trans[1], "z": trans[2]},
        "rotation": {"x": rot[0], "y": rot[1], "z": rot[2], "w": rot[3]},
    }


def decode_frame_transforms(data: bytes) -> dict[str, Any]:
    """The dict of a ``foxglove.FrameTransforms`` message (the JSON ``/tf``'s shape), from any
    valid protobuf encoding of it. Raises ``ValueError`` for bytes that are not one.
    """
    transforms = []
    try:
        for number, wire, value in _fields(data):
            if number == 1 and wire == 2:
                transforms.append(_decode_transform(value))
    except UnicodeDecodeError as err:
        raise ValueError(f"a frame id is not UTF-8: {err}") from err
    return {"transforms": transforms}


def _read_stamp(raw: bytes) -> tuple[int, int] | None:
    """``(sec, nsec)`` of a timestamp body laid out as :func:`_timestamp` writes it (seconds,
    then nanos, nothing else), or ``None`` for one laid out otherwise.
    """
    if raw[0] != 0x08:
        return None
    sec, pos = _read_varint(raw, 1)
    if pos >= len(raw) or raw[pos] != 0x10:
        return None
    nsec, end = _read_varint(raw, pos + 1)
    if end != len(raw):
        return None
    return _signed(sec, 64), _signed(nsec, 32)


class _Reading:
    """A message layout :class:`_Layout` writes, for reading it: the constant bytes as an
    integer mask and value, one ``struct`` for every double and each frame's timestamp.
    """

    def __init__(self, frames: list[tuple[str, str]], lay: _Layout) -> None:
        self.frames = frames
        self.size = lay.size
        variable = np.zeros(lay.size, dtype=bool)
        doubles = lay.doubles
        for o in doubles:
            variable[o : o + 8] = True
        ts_len = 2 + lay.len_sec + lay.len_nsec
        starts = [o - 1 for o in lay.stamps]
        for o in starts:  # each frame's timestamp body (its tags too: read as one piece)
            variable[o : o + ts_len] = True
        mask = np.where(variable, 0, 0xFF).astype(np.uint8).tobytes()
        self.mask = int.from_bytes(mask, "little")
        self.const = int.from_bytes(lay.template.tobytes(), "little") & self.mask
        items = sorted([(o, "d") for o in doubles] + [(o, f"{ts_len}s") for o in starts])
        fmt, pos = ["<"], 0
        for o, code in items:
            fmt.append(f"{o - pos}x{code}" if o > pos else code)
            pos = o + (8 if code == "d" else ts_len)
        fmt.append(f"{lay.size - pos}x")
        self.struct = struct.Struct("".join(fmt))
        self.per_frame = 8  # a timestamp, then its frame's seven doubles

    def decode(self, data: bytes) -> dict[str, Any] | None:
        """The message's dict, or ``None`` when ``data`` is not of this layout (or its frames
        carry different timestamps).
        """
        if len(data) != self.size or int.from_bytes(data, "little") & self.mask != self.const:
            return None
        values = self.struct.unpack(data)
        stamp = values[0]
        if values[:: self.per_frame].count(stamp) != len(self.frames):
            return None
        read = _read_stamp(stamp)
        if read is None:
            return None
        sec, nsec = read
        out = []
        for k, (parent, child) in enumerate(self.frames):
            _, tx, ty, tz, x, y, z, w = values[8 * k : 8 * k + 8]
            out.append(
                {
                    "timestamp": {"sec": sec, "nsec": nsec},
                    "parent_frame_id": parent,
                    "child_frame_id": child,
                    "translation": {"x": tx, "y": ty, "z": tz},
                    "rotation": {"x": x, "y": y, "z": z, "w": w},
                }
            )
        return {"transforms": out}


class FrameTransformsDecoder:
    """:func:`decode_frame_transforms` for the messages of one channel: a message of the layout
    this module writes is read with one ``struct`` call once a message of its layout (its frame
    ids and the lengths of its timestamp's varints) has been decoded; any other goes through
    the general decoder. The same dicts either way (``tests/log/test_protobuf.py``).
    """

    def __init__(self) -> None:
        self._by_size: dict[int, list[_Reading]] = {}

    def __call__(self, data: bytes) -> dict[str, Any]:
        """The dict of one message (``ValueError`` for bytes that are not one)."""
        for reading in self._by_size.get(len(data), ()):
            out = reading.decode(data)
            if out is not None:
                return out
        out = decode_frame_transforms(data)
        self._learn(data, out)
        return out

    def _learn(self, data: bytes, message: dict[str, Any]) -> None:
        transforms = message["transforms"]
        readings = self._by_size.setdefault(len(data), [])
        if not transforms or len(readings) >= 8:
            return
        stamp = transforms[0]["timestamp"]
        if stamp["sec"] < 0 or stamp["nsec"] < 0:
            return
        frames = [(tr["parent_frame_id"], tr["child_frame_id"]) for tr in transforms]
        lay = _Layout(_frame_ids(frames), len(varint(stamp["sec"])), len(varint(stamp["nsec"])))
        if lay.size != len(data):
            return
        reading = _Reading(frames, lay)
        if reading.decode(data) == message:  # a layout of ours: read the next ones fast
            readings.append(reading)
