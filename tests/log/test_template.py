"""JSON templates (``vkctask/log/template.py``): a block's messages are the bytes orjson writes
for each tick's message dict, for any doubles (NaN and ±inf as ``null``, −0, subnormals, the
extremes), raw slots, empty lists, one tick and many, on both paths: the native splice
(``vkctask/native/splice.c``) and Python's split and join (``VKCTASK_NATIVE=0``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vkctask import native
from vkctask.log import template
from vkctask.log.template import JsonTemplate, Num, Nums, Raw, float_texts

_OPT = orjson.OPT_SERIALIZE_NUMPY


def _tf_like(frames: int) -> dict[str, object]:
    return {
        "transforms": [
            {
                "timestamp": Raw(),
                "parent_frame_id": f"p{k}",
                "child_frame_id": 'c"q\u00e9',
                "translation": {"x": Num(), "y": Num(), "z": Num()},
                "rotation": {"x": Num(), "y": Num(), "z": Num(), "w": Num()},
            }
            for k in range(frames)
        ]
    }


def _fill(example: object, floats: list[float], raws: list[object]) -> object:
    """The message dict a template stands for, its slots filled in order."""
    if isinstance(example, Num):
        return floats.pop(0)
    if isinstance(example, Nums):
        return [floats.pop(0) for _ in range(example.n)]
    if isinstance(example, Raw):
        return raws.pop(0)
    if isinstance(example, dict):
        return {k: _fill(v, floats, raws) for k, v in example.items()}
    if isinstance(example, list):
        return [_fill(v, floats, raws) for v in example]
    return example


EXAMPLES = [
    {"name": ["a", "b"], "position": Nums(2), "velocity": Nums(2)},
    {"velocity": Nums(3), "fallback": Raw(), "reason": Raw(), "nested": {"a": Num(), "e": []}},
    {"empty": Nums(0), "x": Num(), "const": 0.1, "flag": True, "none": None},
    _tf_like(3),
    {"constant": "only"},
]

doubles = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from(
    [0.0, -0.0, 5e-324, -5e-324, 1.7976931348623157e308, 1e-300, 0.1, 1 / 3, 1e16, 123456789.0]
)


PATHS = ["native", "python"]


@contextlib.contextmanager
def _path(name: str) -> Iterator[None]:
    """Encode on the native splice (which must then be loaded) or on the Python path."""
    if name == "python":
        with native.numpy_path("splice"):
            assert template._splice_lib() is None
            yield
        return
    if template._splice_lib() is None:
        if native.mode() == "require":
            raise AssertionError("the splice kernel is required but did not load")
        pytest.skip("the splice kernel is not loaded here (VKCTASK_NATIVE=0 or no C compiler)")
    yield


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("example", EXAMPLES, ids=range(len(EXAMPLES)))
@given(data=st.data())
@settings(max_examples=40, deadline=None)
def test_block_equals_orjson_of_each_tick(
    example: dict[str, object], path: str, data: st.DataObject
) -> None:
    tpl = JsonTemplate(example)
    nb = data.draw(st.integers(1, 6))
    values = data.draw(arrays(np.float64, (nb, tpl.floats), elements=doubles))
    raw_values = [
        data.draw(
            st.lists(
                st.one_of(st.booleans(), st.none(), st.text(max_size=5), st.integers(-9, 9)),
                min_size=nb,
                max_size=nb,
            )
        )
        for _ in range(tpl.raws)
    ]
    raws = [[orjson.dumps(v) for v in column] for column in raw_values]
    with _path(path):
        got = tpl.encode(values, raws)
    for k in range(nb):
        message = _fill(example, values[k].tolist(), [col[k] for col in raw_values])
        assert got[k] == orjson.dumps(message, option=_OPT)
        # and what a reader gets back: NaN and ±inf as null, every other double exactly
        back = orjson.loads(got[k])
        assert back == orjson.loads(orjson.dumps(message))


def test_float_texts_are_orjsons_shortest_round_trip() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(7, 5)) * 10.0 ** rng.integers(-30, 30, size=(7, 5))
    x[0, 0], x[1, 1], x[2, 2] = np.nan, np.inf, -0.0
    texts = float_texts(x)
    assert len(texts) == x.size
    for t, v in zip(texts, x.ravel().tolist(), strict=True):
        assert t == orjson.dumps(v)
    assert float_texts(np.zeros((3, 0))) == []


@pytest.mark.parametrize("path", PATHS)
def test_shape_errors_and_empty_blocks(path: str) -> None:
    tpl = JsonTemplate({"v": Nums(2), "r": Raw()})
    assert (tpl.floats, tpl.raws) == (2, 1)
    with _path(path):
        assert tpl.encode(np.zeros((0, 2)), [[]]) == []
        with pytest.raises(ValueError, match="shape"):
            tpl.encode(np.zeros((2, 3)), [[b"1", b"2"]])
        with pytest.raises(ValueError, match="raw"):
            tpl.encode(np.zeros((2, 2)), [[b"1"]])
    with pytest.raises(ValueError, match="constant text"):
        JsonTemplate({"v": "@@vkctask-slot-0@@", "x": Num()})


def test_one_raw_column_in_many_slots_and_many_columns() -> None:
    """``/tf`` passes one list of stamps for every frame's slot, ``/command`` two lists: the
    native splice reads each column once and gives what the Python path gives.
    """
    tpl = JsonTemplate(_tf_like(4) | {"a": Raw(), "b": Raw()})
    rng = np.random.default_rng(1)
    values = rng.normal(size=(5, tpl.floats))
    stamps = [orjson.dumps({"sec": k, "nsec": 7 * k}) for k in range(5)]
    other = [orjson.dumps("é" * k) for k in range(5)]
    raws = [stamps] * 4 + [other, [b"true"] * 5]
    with _path("python"):
        want = tpl.encode(values, raws)
    with _path("native"):
        assert tpl.encode(values, raws) == want
        assert tpl.encode(values, [list(c) for c in raws]) == want  # separate, equal columns


def test_native_splice_refuses_a_text_that_is_not_the_blocks() -> None:
    """The kernel checks the number text against the slots and the output's size: too few
    numbers, numbers left over, a text that is not a JSON list, a buffer too small give -1.
    """
    with _path("native"):
        lib = template._splice_lib()
    consts = b'{"x":,"y":}'
    const_off = np.array([0, 5, 10, 11], dtype=np.int64)
    slots = np.array([-1, -1], dtype=np.int32)
    raw_off = np.zeros(1, dtype=np.int64)

    def splice(text: bytes, nb: int, cap: int = 256) -> tuple[int, bytes]:
        out = np.zeros(cap, dtype=np.uint8)
        ends = np.zeros(nb, dtype=np.int64)
        args = (consts, const_off.ctypes.data, slots.ctypes.data, b"", raw_off.ctypes.data)
        w = lib.vkc_splice(text, len(text), nb, 2, *args, out.ctypes.data, cap, ends.ctypes.data)
        return w, out[: max(w, 0)].tobytes()

    two = b'{"x":1.0,"y":2.5}{"x":null,"y":-0.0}'
    assert splice(b"[1.0,2.5,null,-0.0]", 2) == (len(two), two)
    assert splice(b"[1.0,2.5,3.0]", 2)[0] == -1  # a number short
    assert splice(b"[1.0,2.5,3.0]", 1)[0] == -1  # a number left over
    assert splice(b"1.0,2.5", 1)[0] == -1  # not a list
    assert splice(b"[1.0,,2.5]", 1)[0] == -1  # an empty number
    assert splice(b"[1.0,2.5]", 1, cap=10)[0] == -1  # no room
