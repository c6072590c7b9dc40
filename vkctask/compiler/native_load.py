"""A stage's load glue in one native call (``vkctask/native/qp_load.c``).

After the constraints' fills, :meth:`Stage.load <vkctask.compiler.stage.Stage.load>` copies
the rows of constraints that keep their own block into the solver's ``A`` and ``b``, moves
columns decided by an earlier stage to the right side (Algorithm 1: stage 2 takes stage 1's
``χ̇`` as data), clamps hard inequalities' right sides at 0 and combines the stage's bounds:
~10 small numpy calls per stage, 1–3 µs each on a cold cache. :class:`LoadGlue` does the same
in one call, on a plan laid out once when the stage binds its QP (:meth:`Stage.use`); the
numpy path stays as the reference (``Stage._glue_numpy``) and the fallback.
``tests/compiler/test_native_load.py`` compares both on every stage's solver arrays.
"""

from __future__ import annotations

import ctypes
import functools
import weakref
from typing import TYPE_CHECKING

import numpy as np

from vkctask import native

if TYPE_CHECKING:
    from vkctask.compiler.stage import Stage

OP_ROWS_RUN, OP_ROWS_GATHER, OP_B_COPY, OP_B_CLAMP, OP_B_KNOWN = 1, 2, 3, 4, 5

_VP, _I64, _CI = ctypes.c_void_p, ctypes.c_int64, ctypes.c_int
#: qp_load.c's functions.
_PROTOTYPES = {
    "qp_load_new": (_VP, (_CI,)),
    "qp_load_free": (None, (_VP,)),
    "qp_load_op": (_CI, (_VP, _CI, _CI, _CI, _CI, _VP, _I64, _VP, _I64, _VP, _VP, _VP, _VP)),
    "qp_load_bounds": (_CI, (_VP, _CI, _CI, _VP, _VP, _VP, _VP, _VP, _VP, _VP)),
    "qp_load_set_u": (None, (_VP, _VP)),
    "qp_load_run": (None, (_VP,)),
}


def kernel() -> ctypes.CDLL | None:
    """The loaded kernel, or ``None`` (the numpy path: ``VKCTASK_NATIVE=0``, within
    :func:`vkctask.native.numpy_path`, or unavailable; ``vkctask.native.status`` says why).

    Raises :class:`~vkctask.native.NativeError` under ``VKCTASK_NATIVE=require`` when it
    cannot be loaded.
    """
    return native.bind("qp_load", _PROTOTYPES)


def _rows(a: np.ndarray) -> tuple[int, int, int] | None:
    """``(address, rows, row stride)`` of a 2-D float64 view with unit column stride."""
    if a.dtype != np.float64 or a.ndim != 2:
        return None
    if a.shape[1] > 1 and a.strides[1] != 8:
        return None
    if a.strides[0] % 8:
        return None
    return int(a.__array_interface__["data"][0]), a.shape[0], a.strides[0] // 8


def _vec(a: np.ndarray) -> int | None:
    """The address of a contiguous float64 vector (or ``None``)."""
    if a.dtype != np.float64 or a.ndim != 1 or (a.size > 1 and a.strides[0] != 8):
        return None
    return int(a.__array_interface__["data"][0])


def _index(ix: object, n: int) -> np.ndarray:
    """An index (slice or integer array) as a contiguous int64 array of ``n`` entries."""
    if isinstance(ix, slice):
        return np.arange(ix.start, ix.stop, dtype=np.int64)
    out = np.ascontiguousarray(ix, dtype=np.int64)
    if out.size != n:
        raise ValueError("index size")
    return out


class LoadGlue:
    """One stage's post-fill glue as one ``qp_load_run`` call (see the module doc).

    Built by :func:`glue_for` from the stage's plan; :meth:`run` needs the tick's ``u``
    bound (:meth:`bind_u`, once: the controller's ``u`` is the same array every tick).
    """

    def __init__(self, lib: ctypes.CDLL, handle: int, keep: list[object]) -> None:
        self._lib = lib
        self._handle = ctypes.c_void_p(handle)
        self._keep = keep
        self.u: np.ndarray | None = None
        #: Whether :meth:`run` also writes the stage's bounds.
        self.bounds = False
        self._finalizer = weakref.finalize(self, _free, lib, handle, keep)
        #: One tick's glue (``qp_load_run``, bound once).
        self.run = functools.partial(lib.qp_load_run, self._handle)

    def bind_u(self, u: np.ndarray) -> bool:
        """Bind the tick's ``u`` (read by the decided columns' products); ``False`` when it
        is not a contiguous float64 vector (then the numpy path runs this tick).
        """
        addr = _vec(u)
        if addr is None:
            return False
        self._lib.qp_load_set_u(self._handle, addr)
        self.u = u
        return True


def glue_for(stage: Stage) -> LoadGlue | None:
    """The stage's plan as a :class:`LoadGlue`, or ``None`` (the numpy path) when the kernel
    is unavailable or a view is not laid out as the kernel reads it.
    """
    lib = kernel()
    if lib is None or stage.frozen:  # frozen rows (priority): the numpy path
        return None
    keep: list[object] = []
    ops: list[tuple[int, ...]] = []
    for step in stage._plan:
        if step.b is None:
            continue
        blk = step.blk
        keep += [blk.A, blk.b, step.b, step.a_dst, step.a_src, step.a]
        b, bsrc = _vec(step.b), _vec(blk.b)
        if b is None or bsrc is None:
            return None
        if step.a_dst is not None and step.a_src is not None:
            dst, src = _rows(step.a_dst), _rows(step.a_src)
            if dst is None or src is None or step.a_dst.shape != step.a_src.shape:
                return None
            ops.append((OP_ROWS_RUN, dst[1], step.a_dst.shape[1], 0, dst[0], dst[2],
                        src[0], src[2], 0, 0, 0))  # fmt: skip
        elif step.a is not None and step.pos is not None and step.sel is not None:
            dst, src = _rows(step.a), _rows(blk.A)
            if dst is None or src is None:
                return None
            pos, sel = _index(step.pos, len(step.pos)), _index(step.sel, len(step.sel))
            keep += [pos, sel]
            ops.append((OP_ROWS_GATHER, dst[1], pos.size, 0, dst[0], dst[2], src[0], src[2],
                        pos.ctypes.data, sel.ctypes.data, 0))  # fmt: skip
        if step.tmp is not None:
            src = _rows(blk.A)
            assert step.known_sel is not None and step.known_cols is not None
            ksel = _index(step.known_sel, step.known_sel.size)
            kcol = _index(step.known_cols, ksel.size)
            if src is None:
                return None
            keep += [ksel, kcol]
            ops.append((OP_B_KNOWN, blk.b.size, ksel.size, int(step.clamp), b, 0, src[0],
                        src[2], ksel.ctypes.data, kcol.ctypes.data, bsrc))  # fmt: skip
        elif step.clamp:
            ops.append((OP_B_CLAMP, blk.b.size, 0, 1, b, 0, bsrc, 0, 0, 0, 0))
        else:
            ops.append((OP_B_COPY, blk.b.size, 0, 0, b, 0, bsrc, 0, 0, 0, 0))
    handle = lib.qp_load_new(len(ops))
    if not handle:
        raise MemoryError("qp_load_new")
    glue = LoadGlue(lib, handle, keep)
    for op in ops:  # (kind, rows, cols, clamp, dst, dst stride, src, src stride, pos, sel, b)
        k = lib.qp_load_op(glue._handle, *op[:10], 0, op[10])
        if k < 0:
            return None
    if stage._dynamic and getattr(stage, "_bounds_kernel", None) is None:
        cols = _index(stage._cols, stage.columns.size)
        lo = (ctypes.c_void_p * len(stage._dynamic))()
        hi = (ctypes.c_void_p * len(stage._dynamic))()
        for k, bc in enumerate(stage._dynamic):
            a, z = _vec(bc.lo), _vec(bc.hi)
            if a is None or z is None:
                return None
            lo[k], hi[k] = a, z
        vecs = [_vec(x) for x in (stage._static_lo, stage._static_hi, stage._lower,
                                  stage._upper)]  # fmt: skip
        if any(v is None for v in vecs):
            return None
        keep += [cols, stage._static_lo, stage._static_hi, stage._lower, stage._upper]
        keep += [a for bc in stage._dynamic for a in (bc.lo, bc.hi)]
        if lib.qp_load_bounds(glue._handle, cols.size, len(stage._dynamic), vecs[0], vecs[1],
                              lo, hi, cols.ctypes.data, vecs[2], vecs[3]) < 0:  # fmt: skip
            raise MemoryError("qp_load_bounds")
        glue.bounds = True
    return glue


def _free(lib: ctypes.CDLL, handle: int, keep: list[object]) -> None:
    lib.qp_load_free(ctypes.c_void_p(handle))
    del keep
