"""The kinematic quantities of a tick in one native call (``vkctask/native/kin.c``).

Pinocchio stays the kinematics engine: :meth:`PinEngine.compute` leaves every joint's world
screw in ``data.J`` and every frame's world pose in ``data.oMf``. Both are Eigen storage at
addresses fixed for the model's life, so :class:`NativeKin` binds them once (with every index,
size and constant of the tick) and a tick is one call, ``kin_tick``, which writes into one
output buffer:

* the torso pose ``g_bt``, both tool frames in the torso frame ``g_{t,e_k}`` and ``g_{e1,e2}``;
* both arms' spatial Jacobians in the torso frame ``J^t_te_k = Ad_{g_bt}⁻¹ [ξ'_j]`` (Appendix
  II, Eq. (15)) and the base Jacobian ``J_bt``;
* the VKC pose and Jacobian ``g_tv``, ``J^t_tv`` (closed form for prismatic joints followed by
  a ball, :meth:`VirtualChain.pose_and_jacobian`; any other VKC is computed by that method and
  copied in);
* the extended chain ``C = [J_bt, Ad_{g_bt} J^t_tv]`` (Eq. (7)'s matrix, Sec. II-C(d));
* ``γ`` and ``∇γ`` of Eq. (9) for every registered chain in one fold (``kin_fold``, the same
  arithmetic as :func:`vkctask.model.chain.serial_fold`, which stays the reference).

The tick context (:class:`vkctask.constraints.base.TickContext`) reads these as fresh numpy
views of the buffer. A buffer is reused only while nothing holds a view of it or the context
that owns it (:meth:`NativeKin.buffers` counts references), so a context kept across ticks
(a test's finite differences, a tool) keeps its own numbers: another buffer is taken instead.
"""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from vkctask import native
from vkctask.model.chain import RANK_TOL
from vkctask.types import FloatArray as F64

if TYPE_CHECKING:
    from vkctask.model.pin_engine import PinEngine
    from vkctask.model.vkc import VirtualChain, VkcState

_I64P = ctypes.POINTER(ctypes.c_int64)
_F64P = ctypes.POINTER(ctypes.c_double)
_VP, _I64, _D = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double
#: kin.c's functions (``kin_tick`` is passed ctypes objects: its plan by reference, the buffer)
_PROTOTYPES = {
    "kin_tick": (None, None),
    "kin_fold": (None, (_VP, _I64, _I64, _VP, _VP, _D, _VP, _VP, _VP)),
}

#: The fold's parts, as kin.c numbers them.
PART_CODES = {"arms": 0, "vkc": 1, "extended": 2}


class _Plan(ctypes.Structure):
    """``kin_plan`` of kin.c (field for field)."""

    _fields_ = [
        ("J", _F64P),
        ("oMf", _F64P),
        ("torso", ctypes.c_int64),
        ("tip1", ctypes.c_int64),
        ("tip2", ctypes.c_int64),
        ("n1", ctypes.c_int64),
        ("n2", ctypes.c_int64),
        ("arm_cols", _I64P),
        ("nb", ctypes.c_int64),
        ("base_cols", _I64P),
        ("vkc_mode", ctypes.c_int64),
        ("nv", ctypes.c_int64),
        ("npre", ctypes.c_int64),
        ("pre_axes", _F64P),
        ("ball", _F64P),
        ("anchor_on_ball", _F64P),
        ("jac0", _F64P),
        ("chi", _F64P),
        ("nfold", ctypes.c_int64),
        ("nchains", ctypes.c_int64),
        ("sizes", _I64P),
        ("parts", _I64P),
        ("later", _F64P),
        ("work", _F64P),
        ("rank_tol", ctypes.c_double),
        ("o_gbt", ctypes.c_int64),
        ("o_pose1", ctypes.c_int64),
        ("o_pose2", ctypes.c_int64),
        ("o_tools", ctypes.c_int64),
        ("o_both", ctypes.c_int64),
        ("o_base", ctypes.c_int64),
        ("o_gtv", ctypes.c_int64),
        ("o_jtv", ctypes.c_int64),
        ("o_ext", ctypes.c_int64),
        ("o_gam", ctypes.c_int64),
        ("o_grad", ctypes.c_int64),
    ]


def _f64p(a: np.ndarray) -> Any:
    return ctypes.cast(native.address(a), _F64P)


def _i64p(a: np.ndarray) -> Any:
    return ctypes.cast(native.address(a, np.int64), _I64P)


class KinBuffers:
    """One output buffer of ``kin_tick`` and its fields as (6, n) / (4, 4) arrays.

    The field arrays are views made once; a tick context reads *fresh* views of them
    (``buf.both[...]``), whose base is :attr:`arr`, so that a held view shows in ``arr``'s
    reference count (:meth:`NativeKin.buffers`).
    """

    __slots__ = (
        "addr",
        "arr",
        "base",
        "both",
        "ext",
        "gam",
        "gbt",
        "grad",
        "gtv",
        "jtv",
        "nviews",
        "pose1",
        "pose2",
        "tools",
    )

    def __init__(self, size: int, layout: dict[str, tuple[int, tuple[int, ...]]]) -> None:
        self.arr = np.zeros(size)
        self.addr = ctypes.c_void_p(native.address(self.arr))
        views: list[F64] = []

        def view(name: str) -> F64:
            o, shape = layout[name]
            v = self.arr[o : o + int(np.prod(shape))].reshape(shape)
            views.append(v)
            return v

        def maybe(name: str) -> F64 | None:
            return view(name) if name in layout else None

        self.gbt: F64 = view("gbt")
        self.pose1: F64 = view("pose1")
        self.pose2: F64 = view("pose2")
        self.tools: F64 = view("tools")
        self.both: F64 = view("both")
        self.base: F64 = view("base")
        self.gtv: F64 | None = maybe("gtv")
        self.jtv: F64 | None = maybe("jtv")
        self.ext: F64 | None = maybe("ext")
        self.gam: F64 = view("gam")
        self.grad: F64 = view("grad")
        #: views of :attr:`arr` this object itself holds (each one reference to it)
        self.nviews = len(views)


class NativeKin:
    """``kin_tick`` bound to one robot's pinocchio data, arms, base, VKC and fold (see the
    module doc); :meth:`bind` builds it, or returns ``None`` when the numpy path must run.
    """

    def __init__(
        self,
        lib: ctypes.CDLL,
        engine: PinEngine,
        torso: int,
        tips: tuple[int, int],
        arm_cols: Sequence[int],
        n1: int,
        base_cols: Sequence[int],
        chain: VirtualChain | None,
        parts: Sequence[str],
        sizes: Sequence[int],
        later: F64,
    ) -> None:
        self._fn = lib.kin_tick
        data = engine.data
        jarr = data.J
        nbody = jarr.shape[1]
        fids = engine.frame_ids
        self._keep: list[Any] = [engine]
        plan = _Plan()
        plan.J = ctypes.cast(int(jarr.__array_interface__["data"][0]), _F64P)
        plan.oMf = ctypes.cast(_omf_address(data), _F64P)
        plan.torso = fids[torso]
        plan.tip1, plan.tip2 = fids[tips[0]], fids[tips[1]]
        cols = np.ascontiguousarray(arm_cols, dtype=np.int64)
        bcols = np.ascontiguousarray(base_cols, dtype=np.int64)
        if cols.size and (cols.min() < 0 or cols.max() >= nbody):
            raise ValueError("arm columns outside the model")
        if bcols.size and (bcols.min() < 0 or bcols.max() >= nbody):
            raise ValueError("base columns outside the model")
        plan.n1, plan.n2 = n1, cols.size - n1
        plan.arm_cols = _i64p(cols)
        plan.nb = bcols.size
        plan.base_cols = _i64p(bcols)
        self._keep += [cols, bcols]
        na, nb = cols.size, bcols.size
        layout: dict[str, tuple[int, tuple[int, ...]]] = {}
        size = 0

        def put(name: str, shape: tuple[int, ...]) -> int:
            nonlocal size
            layout[name] = (size, shape)
            size += int(np.prod(shape))
            return layout[name][0]

        plan.o_gbt = put("gbt", (4, 4))
        plan.o_pose1 = put("pose1", (4, 4))
        plan.o_pose2 = put("pose2", (4, 4))
        plan.o_tools = put("tools", (4, 4))
        plan.o_both = put("both", (6, na))
        plan.o_base = put("base", (6, nb))
        self.chain = chain
        #: the VKC's closed form runs in C (prismatic joints, then one ball)
        self.closed_form = False
        self._chi = np.zeros(0)
        if chain is None:
            plan.vkc_mode = 0
            plan.o_gtv = plan.o_jtv = plan.o_ext = -1
            plan.nv = plan.npre = 0
        else:
            nv = chain.nv
            plan.nv = nv
            plan.o_gtv = put("gtv", (4, 4))
            plan.o_jtv = put("jtv", (6, nv))
            plan.o_ext = put("ext", (6, nb + nv))
            self.closed_form = bool(chain._pre_ball)
            plan.vkc_mode = 1 if self.closed_form else 2
            if self.closed_form:
                npre = chain._npre
                plan.npre = npre
                consts = [
                    np.ascontiguousarray(chain._pre_axes, dtype=float).reshape(3, npre),
                    np.ascontiguousarray(chain._ball, dtype=float),
                    np.ascontiguousarray(chain._anchor_on_ball, dtype=float),
                    np.ascontiguousarray(chain._jac0, dtype=float),
                ]
                plan.pre_axes, plan.ball, plan.anchor_on_ball, plan.jac0 = (
                    _f64p(c) if c.size else ctypes.cast(0, _F64P) for c in consts
                )
                self._keep += consts
                self._chi = np.zeros(npre + 9)
                plan.chi = _f64p(self._chi)
        n = int(sum(sizes))
        plan.nfold = n
        plan.nchains = len(sizes)
        size_arr = np.ascontiguousarray(sizes, dtype=np.int64)
        part_arr = np.full(4, -1, dtype=np.int64)
        for k, part in enumerate(parts):
            part_arr[k] = PART_CODES[part]
        lat = np.ascontiguousarray(later, dtype=float)
        if lat.shape != (n, n):
            raise ValueError(f"the fold's mask has shape {lat.shape}, expected {(n, n)}")
        work = np.zeros(18 * n + 72)
        plan.sizes = _i64p(size_arr) if size_arr.size else ctypes.cast(0, _I64P)
        plan.parts = _i64p(part_arr)
        plan.later = _f64p(lat) if lat.size else ctypes.cast(0, _F64P)
        plan.work = _f64p(work)
        plan.rank_tol = RANK_TOL
        plan.o_gam = put("gam", (len(sizes),))
        plan.o_grad = put("grad", (n,))
        self._keep += [size_arr, part_arr, lat, work]
        self._plan = plan
        self._pref = ctypes.byref(plan)
        self._size = size
        self._layout = layout
        self._pool: list[KinBuffers] = []
        self._getrefcount = sys.getrefcount

    @classmethod
    def bind(cls, engine: PinEngine | None, **kw: Any) -> NativeKin | None:
        """The kernel bound to ``engine``'s data, or ``None`` when the numpy path must run:
        no pinocchio engine, no compiled ``kin`` (see :func:`vkctask.native.status`; under
        ``VKCTASK_NATIVE=require`` that raises :class:`~vkctask.native.NativeError`), or
        pinocchio's storage not laid out as kin.c reads it.
        """
        if engine is None:
            return None
        lib = native.bind("kin", _PROTOTYPES)
        if lib is None:
            return None
        if not _pin_layout_ok(engine):
            return None
        return cls(lib, engine, **kw)

    def buffers(self) -> KinBuffers:
        """An output buffer nothing outside this binding refers to: neither the buffer object
        (a live tick context holds it) nor a view of its array (a caller kept a field).
        """
        refs = self._getrefcount
        for b in self._pool:
            # references: the pool, the loop variable, the argument (+ b's own views of arr)
            if refs(b) == 3 and refs(b.arr) == b.nviews + 2:
                return b
        b = KinBuffers(self._size, self._layout)
        if len(self._pool) < 4:
            self._pool.append(b)
        return b

    def tick(self, chi: VkcState | None) -> KinBuffers:
        """Run ``kin_tick`` for the configuration pinocchio's data holds now (the caller has
        just run :meth:`PinEngine.compute`) and ``chi``; returns the buffer it wrote.
        """
        b = self.prepare(chi)
        self._fn(self._pref, b.addr)
        return b

    def prepare(self, chi: VkcState | None) -> KinBuffers:
        """What :meth:`tick` does before its call: a free buffer and ``chi`` where the kernel
        reads it; the fused tick (:mod:`vkctask.compiler.fused`) then runs ``kin_tick`` into
        the returned buffer itself.
        """
        b = self.buffers()
        if self.chain is not None:
            assert chi is not None
            if self.closed_form:
                c = self._chi
                npre = c.size - 9
                c[:npre] = chi.positions
                c[npre:] = chi.rotations.reshape(9)
            else:
                g, j = self.chain.pose_and_jacobian(chi)
                assert b.gtv is not None and b.jtv is not None
                b.gtv[...] = g
                b.jtv[...] = j
        return b


def _omf_address(data: Any) -> int:
    return int(data.oMf[0].rotation.__array_interface__["data"][0])


def _pin_layout_ok(engine: PinEngine) -> bool:
    """Whether pinocchio's ``data.J`` is a Fortran-ordered (6, nv) array and ``data.oMf`` a
    contiguous run of (R column-major, t) records of 12 doubles, as kin.c reads them.
    """
    data = engine.data
    jarr = data.J
    if jarr.dtype != np.float64 or jarr.shape[0] != 6 or not jarr.flags.f_contiguous:
        return False
    if int(jarr.__array_interface__["data"][0]) != int(data.J.__array_interface__["data"][0]):
        return False
    base = _omf_address(data)
    for k in range(len(data.oMf)):
        se3 = data.oMf[k]
        r, t = se3.rotation, se3.translation
        if not r.flags.f_contiguous or r.dtype != np.float64:
            return False
        if int(r.__array_interface__["data"][0]) != base + 96 * k:
            return False
        if int(t.__array_interface__["data"][0]) != base + 96 * k + 72:
            return False
    return True


def fold(jcat: F64, sizes: Sequence[int], later: F64) -> tuple[list[float], F64] | None:
    """``kin_fold`` of kin.c on its own: ``(γ_c, ∇γ)`` of Eq. (9) for serial chains side by
    side (the arguments and results of :func:`vkctask.model.chain.serial_fold`, which it
    mirrors), or ``None`` without the compiled kernel. Allocates: for tests and tools; a tick
    runs it inside :meth:`NativeKin.tick`.
    """
    lib = native.bind("kin", _PROTOTYPES)
    if lib is None:
        return None
    j = np.asarray(jcat, dtype=float)
    n = j.shape[1]
    jw = np.asfortranarray(j)  # column-major, as the kernel reads it
    sz = np.ascontiguousarray(sizes, dtype=np.int64)
    lat = np.ascontiguousarray(later, dtype=float)
    if j.shape[0] != 6 or int(sz.sum()) != n or lat.shape != (n, n):
        raise ValueError("fold: a (6, n) Jacobian, sizes summing to n, an (n, n) mask")
    scratch = np.zeros(12 * n + 72)
    gammas = np.zeros(sz.size)
    grad = np.zeros(n)
    lib.kin_fold(
        int(jw.__array_interface__["data"][0]) if n else None,
        n,
        sz.size,
        native.address(sz, np.int64) if sz.size else None,
        native.address(lat) if n else None,
        RANK_TOL,
        native.address(scratch),
        native.address(gammas) if sz.size else None,
        native.address(grad) if n else None,
    )
    return gammas.tolist(), grad
