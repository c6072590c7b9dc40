"""Homogeneous transforms → Foxglove ``FrameTransform`` fields (translation + unit quaternion)."""

from __future__ import annotations

import math
from collections.abc import Sequence

Quaternion = tuple[float, float, float, float]


def quaternion_from_rotation(
    r00: float,
    r01: float,
    r02: float,
    r10: float,
    r11: float,
    r12: float,
    r20: float,
    r21: float,
    r22: float,
) -> Quaternion:
    """Unit quaternion ``(x, y, z, w)`` of a rotation matrix, by Shepperd's method.

    Shepperd (1978): of the four squared components, ``4w² = 1 + tr R``, ``4x² = 1 + 2R00 − tr R``
    (and likewise for y, z), take the square root of the largest one and get the other three from
    the off-diagonal sums and differences. The divisor is then at least 1/2, so the result is
    accurate for every rotation, including half-turns where the trace formula alone loses all
    precision. The result is normalised (a slightly non-orthonormal input still gives a unit
    quaternion) and has ``w ≥ 0`` (``q`` and ``−q`` are the same rotation).
    """
    trace = r00 + r11 + r22
    if trace >= r00 and trace >= r11 and trace >= r22:
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * r00 - trace, 0.0))
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * r11 - trace, 0.0))
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * r22 - trace, 0.0))
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        norm = -norm
    return x / norm, y / norm, z / norm, w / norm


def quaternion_from_matrix(rotation: Sequence[Sequence[float]]) -> Quaternion:
    """:func:`quaternion_from_rotation` of a 3×3 (or the top-left block of a 4×4) matrix."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = (row[:3] for row in rotation[:3])
    return quaternion_from_rotation(r00, r01, r02, r10, r11, r12, r20, r21, r22)


def rotation_from_quaternion(q: Sequence[float]) -> list[list[float]]:
    """The rotation matrix of a unit quaternion ``(x, y, z, w)`` (the inverse map)."""
    x, y, z, w = q
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
