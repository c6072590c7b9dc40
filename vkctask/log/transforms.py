"""Homogeneous transforms → Foxglove ``FrameTransform`` fields (translation + unit quaternion)."""

from __future__ import annotations

from collections.abc import Sequence

from vkctask.model.lie import Quaternion, quaternion_from_rotation

__all__ = [
    "Quaternion",
    "quaternion_from_matrix",
    "quaternion_from_rotation",
    "rotation_from_quaternion",
]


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
