"""JSON messages of a fixed shape, encoded for a whole block of ticks at once.

A topic whose messages have the same keys, the same strings and the same number of floats at
every tick (``/joint_states``, ``/tf``, ``/constraints``, ``/metrics``, ...) is a constant JSON
text with holes. :class:`JsonTemplate` finds that text once, from an example message in which
each varying leaf is a slot (:class:`Num`, :class:`Nums`, :class:`Raw`), by encoding the
example with orjson and cutting it at the slots. A block is then encoded with one orjson call
for all of its floats (orjson writes the shortest text that reads back to the same double, and
``null`` for NaN and ±inf, as :func:`vkctask.log.writer.encode_json` does for a message dict)
and the messages spliced from the constant pieces and that text: no Python work per float, so a
block of ticks costs little more than its floats' text. The splice is the native kernel
``splice`` (``vkctask/native/splice.c``: every message written into one buffer in one pass),
else (``VKCTASK_NATIVE=0``, no compiler) one ``bytes.split`` of the text and one ``bytes.join``
per message. The bytes equal those of encoding each tick's message dict with orjson, on both
paths (``tests/log/test_template.py``).
"""

from __future__ import annotations

import ctypes
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import accumulate, chain
from typing import Any

import numpy as np
import orjson

from vkctask import native
from vkctask.types import FloatArray

_OPT = orjson.OPT_SERIALIZE_NUMPY
#: Bytes of the splice's output buffer beyond the messages: room for its 16-byte moves up to
#: the last one (``splice.c``'s ``copy_over``; without it the last few copies go byte by byte).
_SLACK = 32
_MARK = "@@vkctask-slot-{}@@"
_SPLIT = re.compile(rb'"@@vkctask-slot-(\d+)@@"')


@dataclass(frozen=True)
class Num:
    """One float of the message (a column of the block's float matrix)."""


@dataclass(frozen=True)
class Nums:
    """A list of ``n`` floats (``n`` columns of the float matrix)."""

    n: int


@dataclass(frozen=True)
class Raw:
    """Any JSON value, encoded by the caller per tick (``true``, ``null``, a string, ...)."""


def float_texts(values: FloatArray) -> list[bytes]:
    """The JSON text of each float of ``values`` in C order (``null`` for NaN and ±inf)."""
    flat = np.ascontiguousarray(values, dtype=float).ravel()
    if flat.size == 0:
        return []
    return orjson.dumps(flat, option=_OPT)[1:-1].split(b",")


class JsonTemplate:
    """A message shape: constant text around float slots and raw slots.

    ``example`` is the message with its varying leaves replaced by :class:`Num`,
    :class:`Nums` and :class:`Raw`; everything else (keys, names, constants) is encoded once.
    :attr:`floats` is the number of float columns per tick (in the order the slots appear in
    the example), :attr:`raws` the number of raw slots.
    """

    def __init__(self, example: Mapping[str, Any]) -> None:
        kinds: list[str] = []  # per slot: "f" or "r"

        def mark(x: Any) -> Any:
            if isinstance(x, Num):
                kinds.append("f")
                return _MARK.format(len(kinds) - 1)
            if isinstance(x, Nums):
                out = []
                for _ in range(x.n):
                    kinds.append("f")
                    out.append(_MARK.format(len(kinds) - 1))
                return out
            if isinstance(x, Raw):
                kinds.append("r")
                return _MARK.format(len(kinds) - 1)
            if isinstance(x, Mapping):
                return {k: mark(v) for k, v in x.items()}
            if isinstance(x, list | tuple):
                return [mark(v) for v in x]
            return x

        text = orjson.dumps(mark(example), option=_OPT)
        parts = _SPLIT.split(text)
        self.pieces: list[bytes] = parts[0::2]
        order = [int(i) for i in parts[1::2]]
        if order != list(range(len(kinds))):
            raise ValueError("a slot marker appears in the message's constant text")
        self.kinds = kinds
        self.floats = kinds.count("f")
        self.raws = kinds.count("r")
        self._fpos = [i for i, k in enumerate(kinds) if k == "f"]
        self._rpos = [i for i, k in enumerate(kinds) if k == "r"]
        # for the native splice: the pieces back to back, where each starts, and per slot -1
        # (a float) or its raw column (the raw columns' numbering, by the sequences passed)
        self._consts = b"".join(self.pieces)
        self._const_off = np.array(
            list(accumulate((len(p) for p in self.pieces), initial=0)), dtype=np.int64
        )
        self._slots: dict[tuple[int, ...], Any] = {}

    def encode(self, floats: FloatArray, raws: Sequence[Sequence[bytes]] = ()) -> list[bytes]:
        """The messages of a block: ``floats`` (B, :attr:`floats`), ``raws`` one sequence of
        B encoded values per raw slot.
        """
        values = np.asarray(floats, dtype=float)
        nb = values.shape[0]
        if values.shape != (nb, self.floats):
            raise ValueError(f"expected floats of shape (B, {self.floats}), got {values.shape}")
        if len(raws) != self.raws or any(len(r) != nb for r in raws):
            raise ValueError(f"expected {self.raws} raw slots of {nb} values each")
        if nb == 0:
            return []
        lib = _splice_lib()
        if lib is not None:
            return self._encode_native(lib, values, raws, nb)
        ns = len(self.kinds)
        width = 2 * ns + 1  # pieces and slots of one message
        seq: list[bytes] = [b""] * (nb * width)
        for j, piece in enumerate(self.pieces):
            seq[2 * j :: width] = [piece] * nb
        if self.floats:
            texts = float_texts(values)
            nf = self.floats
            for j, pos in enumerate(self._fpos):
                seq[2 * pos + 1 :: width] = texts[j::nf]
        for pos, column in zip(self._rpos, raws, strict=True):
            seq[2 * pos + 1 :: width] = list(column)
        join = b"".join
        return [join(seq[k : k + width]) for k in range(0, nb * width, width)]

    def _encode_native(
        self, lib: Any, values: FloatArray, raws: Sequence[Sequence[bytes]], nb: int
    ) -> list[bytes]:
        """:meth:`encode` by the native splice (``vkctask/native/splice.c``): the same bytes."""
        flat = np.ascontiguousarray(values).ravel()
        text = orjson.dumps(flat, option=_OPT) if self.floats else b""
        # the raw columns, each once (``/tf`` passes one list of stamps for all its frames)
        columns: list[Sequence[bytes]] = []
        seen: dict[int, int] = {}
        pattern = []
        for column in raws:
            k = seen.get(id(column))
            if k is None:
                k = seen[id(column)] = len(columns)
                columns.append(column)
            pattern.append(k)
        key = tuple(pattern)
        slots = self._slots.get(key)
        if slots is None:
            kinds = np.full(len(self.kinds), -1, dtype=np.int32)
            kinds[self._rpos] = pattern
            slots = self._slots[key] = kinds
        entries = list(chain.from_iterable(columns))
        raw_text = b"".join(entries)
        raw_off = np.array(list(accumulate(map(len, entries), initial=0)), dtype=np.int64)
        raw_bytes = sum(int(raw_off[(k + 1) * nb] - raw_off[k * nb]) for k in pattern)
        # (and room for the kernel's 16-byte moves past the last message: _SLACK)
        cap = len(text) + nb * len(self._consts) + raw_bytes + _SLACK
        out = np.empty(cap, dtype=np.uint8)
        ends = np.empty(nb, dtype=np.int64)
        w = lib.vkc_splice(
            text,
            len(text),
            nb,
            len(self.kinds),
            self._consts,
            self._const_off.ctypes.data,
            slots.ctypes.data,
            raw_text,
            raw_off.ctypes.data,
            out.ctypes.data,
            cap,
            ends.ctypes.data,
        )
        if w < 0:  # cannot happen for orjson's text of these floats: a bug, not bad input
            raise RuntimeError("the native JSON splice did not fit the template's slots")
        data = out[:w].tobytes()
        stops = ends.tolist()
        return [data[a:b] for a, b in zip([0, *stops[:-1]], stops, strict=True)]


_I64, _PTR, _CHARS = ctypes.c_int64, ctypes.c_void_p, ctypes.c_char_p
#: splice.c's function.
_SPLICE = {
    "vkc_splice": (
        _I64,
        (_CHARS, _I64, _I64, _I64, _CHARS, _PTR, _PTR, _CHARS, _PTR, _PTR, _I64, _PTR),
    )
}


def _splice_lib() -> Any:
    """The ``splice`` kernel, or ``None`` when the Python path runs (``VKCTASK_NATIVE=0``, a
    :func:`vkctask.native.numpy_path`, or no compiler). Asked per block and topic.
    """
    return native.bind("splice", _SPLICE)
