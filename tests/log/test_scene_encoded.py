"""The per-tick scene topics encoded per block through templates are the bytes of encoding
each tick's message dict: ``/scene/wrench`` (zero wrenches, along −x, non-finite entries,
large and tiny forces) and ``/scene/vkc``.
"""

from __future__ import annotations

import numpy as np

from vkctask.log import encode_json
from vkctask.log.scene import (
    WrenchArrows,
    _stamps,
    round_like_python,
    vkc_encoded_updates,
    vkc_template,
    vkc_update,
)


def test_wrench_arrows_encoded_equal_the_messages() -> None:
    rng = np.random.default_rng(3)
    w = rng.normal(size=(300, 6)) * 10.0 ** rng.integers(-6, 3, size=(300, 1))
    w[0] = 0.0
    w[1, :3] = (-2.0, 0.0, 0.0)  # a half turn about z
    w[2, 3] = np.nan
    w[3, 0] = 1e30
    w[4, 3:] = (0.0, 1e-12, 0.0)
    times = np.arange(300) * 0.005 + 0.0025
    arrows = WrenchArrows.for_samples("vkc", np.nan_to_num(w))
    got = arrows.encoded_updates(times, w, arrows.template())
    want = [encode_json(m) for m in arrows.updates(times, w)]
    assert got == want
    assert arrows.encoded_updates(times[:0], w[:0]) == []


def test_vkc_line_encoded_equals_the_messages() -> None:
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(120, 3)) * 0.3
    pts[0] = (-0.0, 1e-7, 123.456789)
    times = np.arange(120) * 0.01
    got = vkc_encoded_updates("torso_lift_link", times, pts, vkc_template("torso_lift_link"))
    want = [
        encode_json(vkc_update("torso_lift_link", float(t), *p))
        for t, p in zip(times, pts, strict=True)
    ]
    assert got == want


def _python_round(values: np.ndarray, digits: int) -> np.ndarray:
    return np.array([round(v, digits) for v in values.ravel().tolist()]).reshape(values.shape)


def test_round_like_python_is_pythons_round_bit_for_bit() -> None:
    """Python's round (half to even on the exact value), vectorised: at and beside every
    half-integer of the scaled value (where the product's own rounding could decide), exact
    halves (0.015625 = 1562.5e-5), signed zeros, huge and non-finite values.
    """
    rng = np.random.default_rng(5)
    half = (rng.integers(-(10**7), 10**7, 20000) + 0.5) / 1e5
    values = np.concatenate(
        [
            rng.normal(size=20000) * 10.0 ** rng.integers(-8, 4, size=20000),
            half,
            np.nextafter(half, np.inf),
            np.nextafter(half, -np.inf),
            np.nextafter(np.nextafter(half, np.inf), np.inf),
            [0.0, -0.0, -1e-9, 0.015625, -0.015625, 2.5e-5, 1e300, -1e300, 2.0**60],
            [np.nan, np.inf, -np.inf],
        ]
    )
    for digits in (5, 3):
        got = round_like_python(values, digits)
        want = _python_round(values, digits)
        same = (got.view(np.int64) == want.view(np.int64)) | (np.isnan(got) & np.isnan(want))
        assert same.all(), values[~same][:5]
    block = rng.normal(size=(7, 3))
    assert round_like_python(block, 5).shape == (7, 3)


def test_the_stamps_of_a_block_are_the_per_message_stamps() -> None:
    times = np.concatenate([np.arange(500) * 0.005, [0.0025, 1.0000000005, 12345.6789]])
    want = [b'{"sec":%d,"nsec":%d}' % divmod(round(t * 1e9), 10**9) for t in times.tolist()]
    assert _stamps(times) == want
