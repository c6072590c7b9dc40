"""Fast decoding of the input messages ``vkc serve`` takes every tick (joint states, odometry,
wrench), straight from their CDR bytes.

CycloneDDS's Python deserializer reads a message field by field (an ``Odometry`` with its two
36-element covariances: ~70 µs; a ``JointState``: ~40 µs), on the path from a joint state to
its command. These decoders read the same bytes with one ``struct`` call per run of numbers.
They handle what ROS 2 and CycloneDDS write for these ``@final`` types: little-endian XCDR1
(``CDR_LE``, encapsulation ``0x0001``: 8-byte values aligned to 8) and XCDR2
(``PLAIN_CDR2_LE``, ``0x0007``: alignment at most 4, a length header before a sequence of
strings). Anything else (big-endian, a malformed buffer) raises :class:`Unsupported`, and
the message types then fall back to CycloneDDS's own deserializer, so a message is decoded
exactly as before or not at all. ``tests/ros2/test_cdr.py`` checks both encodings against
CycloneDDS's serializer.
"""

from __future__ import annotations

import struct
from typing import Any

_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_XCDR1_LE = b"\x00\x01"
_XCDR2_LE = b"\x00\x07"


class Unsupported(Exception):
    """Not a buffer these decoders read (the caller falls back to CycloneDDS's)."""


class _Cdr:
    """A cursor over one little-endian CDR buffer (alignment relative to the body)."""

    __slots__ = ("buf", "pos", "v2")

    def __init__(self, data: bytes) -> None:
        head = bytes(data[:2])
        if head == _XCDR1_LE:
            self.v2 = False
        elif head == _XCDR2_LE:
            self.v2 = True
        else:
            raise Unsupported(f"encapsulation {head.hex()}")
        self.buf = data
        self.pos = 4

    def align(self, n: int) -> None:
        if self.v2 and n > 4:
            n = 4
        r = (self.pos - 4) % n
        if r:
            self.pos += n - r

    def u32(self) -> int:
        self.align(4)
        (v,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return int(v)

    def time(self) -> tuple[int, int]:
        self.align(4)
        sec, nsec = _TIME.unpack_from(self.buf, self.pos)
        self.pos += 8
        return int(sec), int(nsec)

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.buf):
            raise Unsupported("string length")
        s = bytes(self.buf[self.pos : self.pos + n - 1]).decode("utf-8")
        self.pos += n
        return s

    def strings(self) -> list[str]:
        if self.v2:
            self.u32()  # DHEADER: the sequence's size in bytes
        return [self.string() for _ in range(self.u32())]

    def doubles(self, n: int) -> list[float]:
        if n == 0:
            return []
        self.align(8)
        end = self.pos + 8 * n
        if end > len(self.buf):
            raise Unsupported("sequence length")
        values = list(struct.unpack_from(f"<{n}d", self.buf, self.pos))
        self.pos = end
        return values

    def double_seq(self) -> list[float]:
        return self.doubles(self.u32())


def _decode(data: bytes, fn: Any) -> Any:
    """``fn`` over the whole buffer: every byte read, none left (else :class:`Unsupported`)."""
    try:
        c = _Cdr(data)
        out = fn(c)
    except (struct.error, UnicodeDecodeError, IndexError) as err:
        raise Unsupported(str(err)) from None
    if c.pos != len(data):
        raise Unsupported(f"{len(data) - c.pos} bytes not read")
    return out


def joint_state_fields(data: bytes) -> tuple[tuple[int, int], str, list[str], list[list[float]]]:
    """``sensor_msgs/JointState``: ((sec, nanosec), frame_id, name, [position, velocity,
    effort]).
    """

    def read(c: _Cdr) -> Any:
        stamp, frame = c.time(), c.string()
        names = c.strings()
        return stamp, frame, names, [c.double_seq(), c.double_seq(), c.double_seq()]

    out: tuple[tuple[int, int], str, list[str], list[list[float]]] = _decode(data, read)
    return out


def wrench_stamped_fields(data: bytes) -> tuple[tuple[int, int], str, list[float]]:
    """``geometry_msgs/WrenchStamped``: ((sec, nanosec), frame_id, [fx, fy, fz, tx, ty, tz])."""

    def read(c: _Cdr) -> Any:
        return c.time(), c.string(), c.doubles(6)

    out: tuple[tuple[int, int], str, list[float]] = _decode(data, read)
    return out


def odometry_fields(
    data: bytes,
) -> tuple[tuple[int, int], str, str, list[float], list[float], list[float], list[float]]:
    """``nav_msgs/Odometry``: ((sec, nanosec), frame_id, child_frame_id, pose (x, y, z, qx, qy,
    qz, qw), its covariance (36), twist (vx, vy, vz, wx, wy, wz), its covariance (36)).
    """

    def read(c: _Cdr) -> Any:
        stamp, frame, child = c.time(), c.string(), c.string()
        return stamp, frame, child, c.doubles(7), c.doubles(36), c.doubles(6), c.doubles(36)

    out: tuple[tuple[int, int], str, str, list[float], list[float], list[float], list[float]]
    out = _decode(data, read)
    return out
