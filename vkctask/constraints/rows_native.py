"""The constraint kinds' rows in native code: bindings of ``vkctask/native/rows.c``.

A kind's numpy ``fill`` is a dozen small numpy calls of 1–10 µs each (cold caches, as in a
run); its C twin does the same arithmetic in one call. Each binding here lays a kind's
record out once, when the stage binds the constraint's block (:meth:`Constraint.bind`): where
the rows go (a view of DAQP's ``A``, rows ``lda`` apart, and ``b``) and the run's constants
(the arrays are kept alive by the binding). A tick passes only the addresses of the tick
context's arrays it reads (remembered while the context hands out the same array) and the
scalars that a user or a test may change between ticks (gains, the saturation switch, ``t``).

Every kind keeps its numpy fill as the reference and the fallback: a binding is ``None`` when
the kernel is unavailable (``VKCTASK_NATIVE=0``, no compiler: :func:`vkctask.native.status`
says why) or the case is one the kernel does not cover (e.g. arms with mimic joints, a target
of a kind it does not know), and a kernel that returns 1 (the closed loop's singular Gram
matrix) makes the numpy fill redo the tick. ``tests/constraints/test_rows_native.py`` holds
native and numpy equal to 1e-12 per tick.
"""

from __future__ import annotations

import ctypes
from ctypes import c_double, c_int64, c_void_p
from typing import TYPE_CHECKING, Any

import numpy as np

from vkctask import native
from vkctask.types import FloatArray

if TYPE_CHECKING:
    from vkctask.constraints.base import RowBlock
    from vkctask.constraints.closed_loop import ClosedLoop

_F8 = np.dtype(np.float64)
_DECLARED: set[int] = set()
_SIGNATURES = (("rows_closed_loop", [c_void_p, c_void_p, c_void_p, c_void_p, c_double, c_int64]),)


class _ClosedLoopRec(ctypes.Structure):
    _fields_ = [
        ("A", c_void_p),
        ("lda", c_int64),
        ("b", c_void_p),
        ("n", c_int64),
        ("sign", c_void_p),
        ("inv_vmax", c_void_p),
        ("ref_rt", c_void_p),
        ("ref_t", c_void_p),
        ("scale", c_void_p),
        ("limited", c_int64),
    ]


def library() -> Any:
    """The loaded ``rows`` kernel with its functions' signatures declared, or ``None`` (the
    numpy path; :func:`vkctask.native.status` says why). Raises
    :class:`~vkctask.native.NativeError` under ``VKCTASK_NATIVE=require`` when unavailable.
    """
    if native.mode() == "off":
        return None
    lib = native.load("rows")
    if lib is not None and id(lib) not in _DECLARED:
        for name, args in _SIGNATURES:
            fn = getattr(lib, name)
            fn.argtypes = args
            fn.restype = ctypes.c_int
        _DECLARED.add(id(lib))  # the library stays loaded (vkctask.native keeps it)
    return lib


class Slot:
    """One input array of a kernel: its address, remembered while the tick context hands out
    the same array object (held here, so its memory cannot be reused meanwhile).

    Calling it with an array gives the address of a C-contiguous float64 array of ``shape``
    holding the same numbers (the array itself, or a contiguous copy), or 0 when the array
    does not have that shape (the caller takes the numpy path).
    """

    __slots__ = ("addr", "keep", "shape", "src")

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = shape
        self.src: object = None
        self.keep: FloatArray | None = None
        self.addr = 0

    def __call__(self, a: FloatArray) -> int:
        """The address of ``a``'s numbers as the kernel reads them (0: not of ``shape``)."""
        if a is self.src:
            return self.addr
        c = a
        if c.dtype != _F8 or not c.flags.c_contiguous:
            c = np.ascontiguousarray(c, dtype=_F8)
        if c.shape != self.shape:
            return 0
        self.src, self.keep, self.addr = a, c, int(c.ctypes.data)
        return self.addr


def _rows_view(a: FloatArray, rows: int, cols: int) -> tuple[int, int]:
    """The address and row stride (in doubles) of a ``(rows, cols)`` float64 block whose rows
    are contiguous (a view of DAQP's ``A`` or a block of its own), or ``(0, 0)`` if it is not
    laid out that way.
    """
    if a.dtype != _F8 or a.shape != (rows, cols):
        return 0, 0
    s0, s1 = a.strides
    if cols > 1 and s1 != 8:
        return 0, 0
    if rows > 1 and (s0 % 8 or s0 < 8 * cols):
        return 0, 0
    return int(a.__array_interface__["data"][0]), (s0 // 8 if rows > 1 else cols)


def _vec(a: FloatArray, n: int) -> int:
    """The address of a contiguous float64 vector of ``n`` entries, or 0."""
    if a.dtype != _F8 or a.shape != (n,) or (n > 1 and a.strides[0] != 8):
        return 0
    return int(a.__array_interface__["data"][0])


def _const(values: Any) -> FloatArray:
    """A C-contiguous float64 copy of ``values`` (kept alive by the binding)."""
    return np.ascontiguousarray(np.asarray(values, dtype=_F8))


class ClosedLoopKernel:
    """Eqs. (2)–(3) (``rows_closed_loop``): :meth:`ClosedLoop.fill
    <vkctask.constraints.closed_loop.ClosedLoop.fill>` in one call, the saturation's 6×6
    Cholesky solve included.
    """

    __slots__ = ("_fn", "_jac", "_keep", "_pose1", "_pose2", "addr", "rec", "scale")

    def __init__(self, lib: Any, c: ClosedLoop, out: RowBlock) -> None:
        n = int(c.support.size)
        a_addr, lda = _rows_view(out.A, 6, n)
        b_addr = _vec(out.b, 6)
        if not a_addr or not b_addr:
            raise ValueError("block layout")
        self.scale = np.ones(1)
        self._keep = (c._sign, c._inv_vmax, c._ref_rt, c._ref_t, self.scale, out)
        rec = _ClosedLoopRec(
            a_addr,
            lda,
            b_addr,
            n,
            native.address(c._sign),
            native.address(c._inv_vmax),
            native.address(c._ref_rt),
            native.address(c._ref_t),
            native.address(self.scale),
            int(c._limited),
        )
        self.rec = rec
        self.addr = ctypes.addressof(rec)
        self._fn = lib.rows_closed_loop
        self._pose1, self._pose2 = Slot((4, 4)), Slot((4, 4))
        self._jac = Slot((6, n))

    def __call__(self, ctx: Any, gain: float, saturate: bool) -> int:
        """Fill the bound rows for this tick: 0 done, else the numpy fill must run."""
        arms = ctx.arms
        both = arms.both
        if both is None:
            return 1
        p1, p2, jac = self._pose1(arms.pose[0]), self._pose2(arms.pose[1]), self._jac(both)
        if not (p1 and p2 and jac):
            return 1
        return int(self._fn(self.addr, p1, p2, jac, gain, saturate))


def bind(kernel: type[Any], c: Any, out: RowBlock) -> Any:
    """``kernel`` bound to constraint ``c``'s block ``out``, or ``None`` when the numpy fill
    must run (no kernel: see :func:`vkctask.native.status`; a layout or case it does not
    cover).
    """
    lib = library()
    if lib is None:
        return None
    try:
        return kernel(lib, c, out)
    except ValueError:
        return None


__all__ = ["ClosedLoopKernel", "Slot", "bind", "library"]
