"""The constraint kinds' rows in native code: bindings of ``vkctask/native/rows.c``.

A kind's numpy ``fill`` is a dozen small numpy calls of 1–10 µs each (cold caches, as in a
run); its C twin does the same arithmetic in one call. Each binding here lays a kind's
record out once, when the stage binds the constraint's block (:meth:`NativeRows.bind
<vkctask.constraints.base.NativeRows.bind>`, which also runs it per tick): where
the rows go (a view of DAQP's ``A``, rows ``lda`` apart, and ``b``) and the run's constants
(the arrays are kept alive by the binding). A tick passes only the addresses of the tick
context's arrays it reads (remembered while the context hands out the same array) and the
scalars that a user or a test may change between ticks (gains, the saturation switch, ``t``).

Every kind keeps its numpy fill as the reference and the fallback: a binding is ``None`` when
the kernel is unavailable (``VKCTASK_NATIVE=0``, no compiler: :func:`vkctask.native.status`
says why; within :func:`vkctask.native.numpy_path`) or the case is one the kernel does not
cover (a block laid out otherwise, a target of a kind it does not know), and a kernel that
returns 1 (the closed loop's singular Gram matrix, an input of another shape) makes the numpy
fill redo the tick. Every kind of every shipped spec is covered, master-slave's and naive's
admittance through the arms, coordination's pose errors and arms with mimic joints included.
``tests/constraints/test_rows_native.py`` holds native and numpy equal to 1e-12 per tick.
"""

from __future__ import annotations

import ctypes
import weakref
from collections.abc import Callable
from ctypes import c_double, c_int64, c_void_p
from typing import TYPE_CHECKING, Any

import numpy as np

from vkctask import native
from vkctask.constraints.targets import Constant, PiecewiseLinear, Ramp, Sine
from vkctask.types import FloatArray, IntArray

if TYPE_CHECKING:
    from vkctask.constraints.admittance import Admittance
    from vkctask.constraints.base import RowBlock
    from vkctask.constraints.closed_loop import ClosedLoop
    from vkctask.constraints.coordination import Coordination
    from vkctask.constraints.height import Height
    from vkctask.constraints.joint_limits import JointLimits
    from vkctask.constraints.link_distance import LinkDistance
    from vkctask.constraints.obstacle import ObstacleAvoidance
    from vkctask.constraints.velocity_limits import BaseTwistLimits

_F8 = np.dtype(np.float64)
_char = ctypes.c_char
_addressof = ctypes.addressof
#: rows.c's functions (each returns an int status)
_SIGNATURES = (
    ("rows_closed_loop", [c_void_p, c_void_p, c_void_p, c_void_p, c_double, c_int64]),
    ("rows_obstacle", [c_void_p, c_void_p, c_void_p, c_double]),
    ("rows_height", [c_void_p, c_void_p, c_void_p, c_double, c_double]),
    ("rows_coordination", [c_void_p, c_void_p, c_void_p, c_double, c_void_p]),
    ("rows_admittance", [c_void_p, c_void_p, c_void_p, c_void_p, c_void_p]),
    ("rows_base_twist", [c_void_p, c_double, c_double]),
    ("rows_joint_limits", [c_void_p, c_void_p, c_double, c_double]),
    ("rows_link_distance", [c_void_p, c_void_p, c_void_p, c_void_p, c_void_p, c_double]),
    ("rows_admittance_arms", [c_void_p] * 6),
    ("rows_coordination_errors", [c_void_p] * 6),
)
_PROTOTYPES = {name: (ctypes.c_int, args) for name, args in _SIGNATURES}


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


class _ObstacleRec(ctypes.Structure):
    _fields_ = [
        ("A", c_void_p),
        ("lda", c_int64),
        ("b", c_void_p),
        ("m", c_int64),
        ("n", c_int64),
        ("center", c_void_p),
        ("planar", c_void_p),
        ("gamma_d", c_void_p),
        ("src", c_void_p),
        ("ldj", c_int64),
    ]


class _TargetRec(ctypes.Structure):
    _fields_ = [
        ("kind", c_int64),
        ("p", c_double * 5),
        ("count", c_int64),
        ("times", c_void_p),
        ("values", c_void_p),
        ("slopes", c_void_p),
    ]


class _HeightRec(ctypes.Structure):
    _fields_ = [
        ("A", c_void_p),
        ("b", c_void_p),
        ("n", c_int64),
        ("axis", c_int64),
        ("sign", c_double),
        ("margin", c_double),
        ("target", _TargetRec),
        ("src", c_void_p),
        ("ldj", c_int64),
    ]


class _CoordinationRec(ctypes.Structure):
    _fields_ = [
        ("A", c_void_p),
        ("lda", c_int64),
        ("b", c_void_p),
        ("n1", c_int64),
        ("n2", c_int64),
        ("nv", c_int64),
    ]


class _BaseTwistRec(ctypes.Structure):
    _fields_ = [("A", c_void_p), ("lda", c_int64), ("b", c_void_p)]


class _JointLimitsRec(ctypes.Structure):
    _fields_ = [
        ("n", c_int64),
        ("qidx", c_void_p),
        ("pos", c_void_p),
        ("qmin", c_void_p),
        ("qmax", c_void_p),
        ("lo", c_void_p),
        ("hi", c_void_p),
        ("m", c_int64),
        ("static_lo", c_void_p),
        ("static_hi", c_void_p),
        ("lower", c_void_p),
        ("upper", c_void_p),
    ]


class _LinkDistanceRec(ctypes.Structure):
    _fields_ = [
        ("A", c_void_p),
        ("b", c_void_p),
        ("s", c_int64),
        ("na", c_int64),
        ("nb", c_int64),
        ("cols_a", c_void_p),
        ("cols_b", c_void_p),
        ("seg", c_void_p),
        ("ra", c_double),
        ("rb", c_double),
        ("distance", c_double),
        ("margin", c_double),
        ("src_a", c_void_p),
        ("src_b", c_void_p),
        ("lda_j", c_int64),
        ("ldb_j", c_int64),
    ]


class _AdmittanceRec(ctypes.Structure):
    _fields_ = [
        ("A", c_void_p),
        ("lda", c_int64),
        ("b", c_void_p),
        ("n", c_int64),
        ("damping", c_void_p),
    ]


class _AdmittanceArmsRec(ctypes.Structure):
    _fields_ = [
        ("A", c_void_p),
        ("lda", c_int64),
        ("b", c_void_p),
        ("m", c_int64),
        ("damping", c_void_p),
        ("n", c_int64 * 2),
        ("src", c_void_p * 2),
        ("ld", c_int64 * 2),
        ("dst", c_void_p * 2),
    ]


def _nothing() -> None:
    return None


def library() -> Any:
    """The loaded ``rows`` kernel with its functions' signatures declared, or ``None`` (the
    numpy path; :func:`vkctask.native.status` says why). Raises
    :class:`~vkctask.native.NativeError` under ``VKCTASK_NATIVE=require`` when unavailable.
    """
    return native.bind("rows", _PROTOTYPES)  # None: VKCTASK_NATIVE=0, a numpy_path("rows")


class Slot:
    """One input array of a kernel: its address, remembered while the tick context hands out
    the same array object. The array is referred to weakly (a kernel never keeps a tick's
    arrays, or a buffer they view, alive: the tick context may reuse a buffer nobody holds),
    so a new array at the old address is a new object and is looked at afresh.

    Calling it with an array gives the address of a C-contiguous float64 array of ``shape``
    holding the same numbers (the array itself, or a contiguous copy), or 0 when the array
    does not have that shape (the caller takes the numpy path).
    """

    __slots__ = ("addr", "keep", "shape", "src")

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = shape
        self.src: Callable[[], object] = _nothing
        self.keep: FloatArray | None = None
        self.addr = 0

    def __call__(self, a: FloatArray) -> int:
        """The address of ``a``'s numbers as the kernel reads them (0: not of ``shape``)."""
        if self.src() is a:
            return self.addr
        c = a
        if c.dtype != _F8 or c.shape != self.shape:
            c = np.ascontiguousarray(c, dtype=_F8)
            if c.shape != self.shape:
                return 0
        try:
            # a writable C-contiguous buffer's address (~1 µs; ndarray.ctypes.data is ~4 µs)
            addr = _addressof(_char.from_buffer(c))  # type: ignore[arg-type]
        except (TypeError, ValueError, BufferError):  # read-only or not contiguous: a copy
            c = np.array(c, dtype=_F8, order="C")
            addr = _addressof(_char.from_buffer(c))  # type: ignore[arg-type]
        # a copy is kept (it is the kernel's own); the array itself only weakly
        self.src, self.keep, self.addr = weakref.ref(a), (c if c is not a else None), addr
        return addr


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


class JacobianSource:
    """Where a kernel reads a frame's spatial Jacobian ``J`` over ``joints`` (in ``ref``, default
    the root) every tick, chosen once: a matrix of the tick context whose columns ``src``
    (rows ``ld`` apart) are ``J``'s.

    * in the root frame, on a path without mimic joints: the model's joint screws
      ``kin.screws`` themselves (``J``'s columns are the path bodies' screws, exactly the
      numbers :meth:`Kinematics.jacobian <vkctask.model.Kinematics.jacobian>` copies out);
    * an arm's ``J^t_te`` in the torso frame: both arms' Jacobians side by side
      (:attr:`TickContext.arms <vkctask.constraints.base.TickContext.arms>`);
    * otherwise :meth:`TickContext.jacobian` by name, all its columns.
    """

    __slots__ = ("frame", "joints", "ld", "ref", "shape", "src", "way")

    def __init__(self, robot: Any, frame: str, joints: tuple[str, ...], ref: str | None) -> None:
        model = robot.model
        self.frame, self.joints, self.ref = frame, joints, ref
        n = len(joints)
        h = model.jacobian_handle(frame, list(joints), ref)
        fast = robot.fast_keys.get((frame, "spatial", joints, ref))
        if h.direct and h.ref_id == model._root_id and h.inst.size == n:
            self.way, nb = "screws", int(model._nb)
            self.src = np.ascontiguousarray(h.inst, dtype=np.int64)
            self.shape, self.ld = (6, nb), nb
        elif fast is not None and fast[0] == "spatial" and robot.arm_inst is not None:
            n1, n2 = robot.arm_sizes
            self.way = "arms"
            self.src = np.arange(n, dtype=np.int64) + (n1 if fast[1] == 1 else 0)
            self.shape, self.ld = (6, n1 + n2), n1 + n2
        else:
            self.way = "by name"
            self.src = np.arange(n, dtype=np.int64)
            self.shape, self.ld = (6, n), n

    def matrix(self, ctx: Any) -> FloatArray:
        """This tick's matrix (see the class docstring)."""
        if self.way == "screws":
            screws: FloatArray = ctx.kin.screws
            return screws
        if self.way == "arms":
            both: FloatArray | None = ctx.arms.both
            if both is not None:
                return both
        out: FloatArray = ctx.jacobian(self.frame, "spatial", self.joints, self.ref)
        return out


def _block(out: RowBlock, rows: int, cols: int) -> tuple[int, int, int]:
    """``(A's address, its row stride, b's address)`` of a kind's block of ``rows`` rows over
    ``cols`` columns (:func:`_rows_view`, :func:`_vec`); raises ``ValueError`` (the numpy
    fill runs) when it is not laid out as the kernels write it.
    """
    a_addr, lda = _rows_view(out.A, rows, cols)
    b_addr = _vec(out.b, rows)
    if not a_addr or not b_addr:
        raise ValueError("block layout")
    return a_addr, lda, b_addr


class RowsKernel:
    """A kind's fill in ``rows.c``, bound once to a record (:meth:`bind`'s table of kinds is
    the subclasses below): a subclass's ``__init__(lib, c, out)`` checks the case and the
    block's layout (``ValueError``: the numpy fill runs), lays out its record and calls
    :meth:`_bind`; calling the kernel with the tick context and the constraint fills the
    bound rows for this tick and returns 0, or non-zero when the numpy fill must redo them
    (an input not laid out as the kernel reads it, a case it leaves to numpy).
    """

    __slots__ = ("_fn", "_keep", "addr", "rec")

    #: the C function (its arguments: :data:`_SIGNATURES`)
    symbol = ""

    def __init__(self, lib: Any, c: Any, out: Any) -> None:
        """Lay out the record of constraint ``c``'s block ``out`` (``ValueError``: a case or a
        layout the kernel does not cover).
        """
        raise NotImplementedError

    def _bind(self, lib: Any, rec: ctypes.Structure, *keep: object, symbol: str = "") -> None:
        """Remember the record (its address is what the C function, :attr:`symbol` unless
        named, takes first), the function, and the arrays the record points into (kept alive
        with the binding).
        """
        self.rec = rec
        self.addr = ctypes.addressof(rec)
        self._fn = getattr(lib, symbol or self.symbol)
        self._keep = keep

    def __call__(self, ctx: Any, c: Any) -> int:
        """Fill the bound rows for this tick: 0 done, else the numpy fill must run."""
        raise NotImplementedError

    @property
    def sources(self) -> tuple[JacobianSource, ...]:
        """The Jacobian sources the kernel reads per tick, in its C function's argument order
        (a stable accessor: a fused tick binds the same matrices, :mod:`vkctask.compiler.
        fused`): one for the obstacle and the height, one per link for link distance, one per
        arm for the admittance through the arms; none for the kinds that read only the tick
        context's own fields (poses, both arms' Jacobians, ``J^t_tv``, ``C``).
        """
        return ()


class FrameInput:
    """A frame's inputs to a kernel, laid out once: where its spatial Jacobian over ``joints``
    in ``ref`` (default the root) is read (:attr:`js`, a :class:`JacobianSource`), and the
    slots of its pose and of that matrix. The kernels keep the slots as their own attributes
    too and call them straight (the tick's fewest Python calls); a fused tick reads ``js``.
    """

    __slots__ = ("_jac", "_pose", "frame", "js", "ref")

    def __init__(self, robot: Any, frame: str, joints: tuple[str, ...], ref: str | None) -> None:
        self.frame, self.ref = frame, ref
        self.js = JacobianSource(robot, frame, joints, ref)
        self._pose, self._jac = Slot((4, 4)), Slot(self.js.shape)


def _joined(arms: Any, buf: FloatArray, n1: int) -> FloatArray | None:
    """Both arms' ``J^t_te`` side by side for arms with mimic joints, whose tick context has
    none (``arms.both`` is ``None``): the two copied into ``buf`` (6, n1 + n2) of the
    binding's, or ``None`` when they are not of that shape (the numpy fill runs).
    """
    j1, j2 = arms.jacobian
    if j1.shape != (6, n1) or j2.shape != (6, buf.shape[1] - n1):
        return None
    buf[:, :n1] = j1
    buf[:, n1:] = j2
    return buf


class ClosedLoopKernel(RowsKernel):
    """Eqs. (2)–(3) (``rows_closed_loop``): :meth:`ClosedLoop.fill
    <vkctask.constraints.closed_loop.ClosedLoop.fill>` in one call, the saturation's 6×6
    Cholesky solve included.
    """

    __slots__ = ("_jac", "_join", "_n1", "_pose1", "_pose2", "scale")
    symbol = "rows_closed_loop"

    def __init__(self, lib: Any, c: ClosedLoop, out: RowBlock) -> None:
        n = int(c.support.size)
        a_addr, lda, b_addr = _block(out, 6, n)
        self.scale = np.ones(1)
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
        self._bind(lib, rec, c._sign, c._inv_vmax, c._ref_rt, c._ref_t, out)
        self._pose1, self._pose2 = Slot((4, 4)), Slot((4, 4))
        self._jac, self._join, self._n1 = Slot((6, n)), np.zeros((6, n)), c.robot.arms[0].index.size

    def __call__(self, ctx: Any, c: ClosedLoop) -> int:
        """Reads both tool poses and both arms' Jacobians; 1 also for a singular Gram matrix."""
        arms = ctx.arms
        both = arms.both
        if both is None and (both := _joined(arms, self._join, self._n1)) is None:
            return 1
        p1, p2, jac = self._pose1(arms.pose[0]), self._pose2(arms.pose[1]), self._jac(both)
        if not (p1 and p2 and jac):
            return 1
        rc = int(self._fn(self.addr, p1, p2, jac, c.gain, c.saturate))
        if not rc:
            c._scale_box = self.scale
        return rc


class ObstacleKernel(RowsKernel):
    """Eq. (10) (``rows_obstacle``): :meth:`ObstacleAvoidance.fill
    <vkctask.constraints.obstacle.ObstacleAvoidance.fill>` in one call.
    """

    __slots__ = ("_frame", "_jac", "_js", "_pose")
    symbol = "rows_obstacle"

    def __init__(self, lib: Any, c: ObstacleAvoidance, out: RowBlock) -> None:
        m, n = c.rows, int(c.support.size)
        a_addr, lda, b_addr = _block(out, m, n)
        center = _const(c._center)
        planar = _const(c._planar.astype(np.float64))
        gamma_d = _const(c._gamma_d)
        self._frame = f = FrameInput(c.robot, c.frame, c.joints, None)
        js = self._js = f.js
        self._pose, self._jac = f._pose, f._jac
        rec = _ObstacleRec(
            a_addr,
            lda,
            b_addr,
            m,
            n,
            native.address(center),
            native.address(planar),
            native.address(gamma_d),
            native.address(js.src, np.int64),
            js.ld,
        )
        self._bind(lib, rec, center, planar, gamma_d, out)

    @property
    def sources(self) -> tuple[JacobianSource, ...]:
        """The frame's Jacobian source."""
        return (self._js,)

    def __call__(self, ctx: Any, c: ObstacleAvoidance) -> int:
        """Reads the frame's pose and Jacobian; the gain is read every tick."""
        pose = self._pose(ctx.relative_pose(c.frame))
        jac = self._jac(self._js.matrix(ctx))
        if not (pose and jac):
            return 1
        return int(self._fn(self.addr, pose, jac, c.gain))


def _target(rec: _TargetRec, target: object, keep: list[object]) -> bool:
    """Write ``target`` (a :mod:`~vkctask.constraints.targets` kind) into ``rec``; ``False``
    for a target the kernel does not know (then the numpy fill runs).
    """
    if type(target) is Constant:
        rec.kind, rec.p[0] = 0, target.level
    elif type(target) is Sine:
        rec.kind = 1
        rec.p[0], rec.p[1], rec.p[2], rec.p[3] = (
            target.offset,
            target.amplitude,
            target.omega,
            target.phase,
        )
    elif type(target) is Ramp:
        rec.kind = 2
        rec.p[0], rec.p[1], rec.p[2], rec.p[3], rec.p[4] = (
            target.start,
            target.end,
            target.t_start,
            target.t_end,
            target.slope,
        )
    elif type(target) is PiecewiseLinear:
        times, values = _const(target.times), _const(target.values)
        slopes = _const(target.slopes) if target.slopes else np.zeros(1)
        keep += [times, values, slopes]
        rec.kind, rec.count = 3, len(target.times)
        rec.times, rec.values = native.address(times), native.address(values)
        rec.slopes = native.address(slopes)
    else:
        return False
    return True


class HeightKernel(RowsKernel):
    """Eq. (11) (``rows_height``): :meth:`Height.fill <vkctask.constraints.height.Height.fill>`
    in one call, the target ``γ_d(t)`` and its rate included.
    """

    __slots__ = ("_frame", "_jac", "_js", "_pose", "target")
    symbol = "rows_height"

    def __init__(self, lib: Any, c: Height, out: RowBlock) -> None:
        n = int(c.support.size)
        a_addr, _, b_addr = _block(out, 1, n)
        self._frame = f = FrameInput(c.robot, c.frame, c.joints, c.reference)
        js = self._js = f.js
        self._pose, self._jac = f._pose, f._jac
        keep: list[object] = [out]
        rec = _HeightRec(a_addr, b_addr, n, c.axis, c.sign, c.margin)
        rec.src, rec.ldj = native.address(js.src, np.int64), js.ld
        if not _target(rec.target, c.target, keep):
            raise ValueError("target kind")
        self.target = c.target
        self._bind(lib, rec, *keep)

    @property
    def sources(self) -> tuple[JacobianSource, ...]:
        """The frame's Jacobian source (in the reference frame)."""
        return (self._js,)

    def __call__(self, ctx: Any, c: Height) -> int:
        """Reads the frame's pose in the reference frame and its Jacobian, and ``t``."""
        if c.target is not self.target:
            return 1  # a new target object: the numpy fill (rebind to go native again)
        pose = self._pose(ctx.relative_pose(c.frame, c.reference))
        jac = self._jac(self._js.matrix(ctx))
        if not (pose and jac):
            return 1
        return int(self._fn(self.addr, pose, jac, c.gain, ctx.t))


class CoordinationKernel(RowsKernel):
    """Eq. (8) (``rows_coordination``): :meth:`Coordination.fill
    <vkctask.constraints.coordination.Coordination.fill>` in one call; with a gain, the pose
    errors of its right side (:meth:`~vkctask.constraints.coordination.Coordination.
    pose_errors`) in one more (``rows_coordination_errors``).
    """

    __slots__ = (
        "_err",
        "_err_addr",
        "_errors",
        "_gtv",
        "_jac",
        "_join",
        "_jtv",
        "_n1",
        "_off",
        "_pose",
    )
    symbol = "rows_coordination"

    def __init__(self, lib: Any, c: Coordination, out: RowBlock) -> None:
        n1, n2 = (a.index.size for a in c.robot.arms)
        nv = int(c.support.size) - n1 - n2
        a_addr, lda, b_addr = _block(out, 12, int(c.support.size))
        self._err = np.zeros(12)
        self._err_addr = native.address(self._err)
        self._bind(lib, _CoordinationRec(a_addr, lda, b_addr, n1, n2, nv), out)
        self._errors = lib.rows_coordination_errors
        self._jac, self._jtv = Slot((6, n1 + n2)), Slot((6, nv))
        self._join, self._n1 = np.zeros((6, n1 + n2)), n1
        self._pose, self._off = (Slot((4, 4)), Slot((4, 4))), (Slot((4, 4)), Slot((4, 4)))
        self._gtv = Slot((4, 4))

    def __call__(self, ctx: Any, c: Coordination) -> int:
        """Reads both arms' Jacobians and ``J^t_tv``; with a gain also the poses and offsets."""
        arms, j_tv = ctx.arms, ctx.j_tv
        if j_tv is None:
            return 1
        both = arms.both
        if both is None and (both := _joined(arms, self._join, self._n1)) is None:
            return 1
        jac, jtv = self._jac(both), self._jtv(j_tv)
        if not (jac and jtv):
            return 1
        gain = c.gain
        if gain > 0:
            pose, off = self._pose, self._off
            p1, p2 = pose[0](arms.pose[0]), pose[1](arms.pose[1])
            o1, o2 = off[0](c.offsets[0]), off[1](c.offsets[1])
            gtv = self._gtv(ctx.g_tv)
            if not (p1 and p2 and o1 and o2 and gtv):
                return 1
            self._errors(o1, o2, p1, p2, gtv, self._err_addr)
            return int(self._fn(self.addr, jac, jtv, gain, self._err_addr))
        return int(self._fn(self.addr, jac, jtv, gain, None))


def _damping(c: Admittance) -> FloatArray:
    """The diagonal of D as the kernels read it (``ValueError``: not 6 entries)."""
    damping = _const(c.damping)
    if damping.shape != (6,):
        raise ValueError("damping")
    return damping


class AdmittanceKernel(RowsKernel):
    """Eq. (7) (``rows_admittance``): :meth:`Admittance.fill
    <vkctask.constraints.admittance.Admittance.fill>` through the VKC in one call, Eq. (4)'s
    commanded twist included.
    """

    __slots__ = ("_ext", "_g_bt", "_g_tv", "_wrench")
    symbol = "rows_admittance"
    #: no Jacobians by source: ``C`` is the tick context's (the arms' form has them)
    _js: tuple[JacobianSource, ...] = ()

    def __init__(self, lib: Any, c: Admittance, out: RowBlock) -> None:
        if c.through != "vkc":
            raise ValueError("through the arms: AdmittanceArmsKernel")
        n = int(c.support.size)
        a_addr, lda, b_addr = _block(out, 6, n)
        damping = _damping(c)
        self._bind(
            lib, _AdmittanceRec(a_addr, lda, b_addr, n, native.address(damping)), damping, out
        )
        self._ext, self._g_bt, self._g_tv = Slot((6, n)), Slot((4, 4)), Slot((4, 4))
        self._wrench = Slot((6,))

    def __call__(self, ctx: Any, c: Admittance) -> int:
        """Reads ``C``, ``g_bt``, ``g_tv`` and the wrench."""
        if ctx.g_tv is None:
            return 1
        ext = self._ext(ctx.extended)
        g_bt, g_tv = self._g_bt(ctx.torso_pose()), self._g_tv(ctx.g_tv)
        w = self._wrench(ctx.wrench)
        if not (ext and g_bt and g_tv and w):
            return 1
        return int(self._fn(self.addr, ext, g_bt, g_tv, w))


class AdmittanceArmsKernel(RowsKernel):
    """Eq. (6) through the master arm, Eq. (5) through both (``rows_admittance_arms``):
    :meth:`Admittance.fill <vkctask.constraints.admittance.Admittance.fill>` in one call,
    Eq. (4)'s commanded twist included.
    """

    __slots__ = ("_e1v", "_g_a", "_g_b", "_jac", "_js", "_tip", "_wrench")
    symbol = "rows_admittance_arms"

    def __init__(self, lib: Any, c: Admittance, out: RowBlock) -> None:
        arms = c._arms
        if not arms:
            raise ValueError("through the VKC: AdmittanceKernel")
        a_addr, lda, b_addr = _block(out, 6 * len(arms), int(c.support.size))
        damping = _damping(c)
        r = c.robot
        nb = int(r.base_index.size)
        self._js = tuple(JacobianSource(r, a.tip, r.base_joints + a.joints, c._root) for a in arms)
        self._jac = tuple(Slot(js.shape) for js in self._js)
        dst = [
            np.ascontiguousarray(
                np.r_[np.arange(nb), np.arange(c._arm_cols[k].start, c._arm_cols[k].stop)],
                dtype=np.int64,
            )
            for k in range(len(arms))
        ]
        if any(d.size != js.src.size for d, js in zip(dst, self._js, strict=True)):
            raise ValueError("Jacobian columns")
        rec = _AdmittanceArmsRec(a_addr, lda, b_addr, len(arms), native.address(damping))
        for k, (d, js) in enumerate(zip(dst, self._js, strict=True)):
            rec.n[k], rec.ld[k] = d.size, js.ld
            rec.src[k] = native.address(js.src, np.int64)
            rec.dst[k] = native.address(d, np.int64)
        # no VKC: F_v rides on the first arm's tool frame (TickContext.vkc_world_pose)
        e1v = _const(r.g_e1v) if r.g_e1v is not None else np.eye(4)
        self._e1v, self._tip = native.address(e1v), r.arms[0].tip
        self._bind(lib, rec, damping, out, dst, self._js, e1v)
        self._g_a, self._g_b, self._wrench = Slot((4, 4)), Slot((4, 4)), Slot((6,))

    @property
    def sources(self) -> tuple[JacobianSource, ...]:
        """Each arm's tool Jacobian source over (base, arm), the master's (or arm 1's) first."""
        return self._js

    def __call__(self, ctx: Any, c: Admittance) -> int:
        """Reads the wrench, ``g_bv``'s two factors and each arm's Jacobian."""
        w = self._wrench(ctx.wrench)
        g_tv = ctx.g_tv
        if g_tv is not None:
            g_a, g_b = self._g_a(ctx.torso_pose()), self._g_b(g_tv)
        else:
            g_a, g_b = self._g_a(ctx.relative_pose(self._tip)), self._e1v
        js, slots = self._js, self._jac
        j1 = slots[0](js[0].matrix(ctx))
        j2 = slots[1](js[1].matrix(ctx)) if len(js) > 1 else j1
        if not (g_a and g_b and w and j1 and j2):
            return 1
        return int(self._fn(self.addr, g_a, g_b, w, j1, j2))


class LinkDistanceKernel(RowsKernel):
    """The clearance of two capsules (``rows_link_distance``): :meth:`LinkDistance.fill
    <vkctask.constraints.link_distance.LinkDistance.fill>` in one call, the closest points of
    the two segments included.
    """

    __slots__ = ("_frames", "_jac", "_js", "_pose")
    symbol = "rows_link_distance"

    def __init__(self, lib: Any, c: LinkDistance, out: RowBlock) -> None:
        width = int(c.support.size)
        a_addr, _, b_addr = _block(out, 1, width)
        cols_a = np.ascontiguousarray(c._cols[0], dtype=np.int64)
        cols_b = np.ascontiguousarray(c._cols[1], dtype=np.int64)
        seg = _const([x for pair in c.segments for end in pair for x in end])
        if seg.shape != (12,):
            raise ValueError("segments")
        # the same matrix for both links (the screws): one slot each still, cheap on a hit
        fa, fb = self._frames = (
            FrameInput(c.robot, c.links[0], c.joints[0], None),
            FrameInput(c.robot, c.links[1], c.joints[1], None),
        )
        ja, jb = fa.js, fb.js
        self._js, self._pose, self._jac = (ja, jb), (fa._pose, fb._pose), (fa._jac, fb._jac)
        rec = _LinkDistanceRec(
            a_addr,
            b_addr,
            width,
            int(cols_a.size),
            int(cols_b.size),
            native.address(cols_a, np.int64),
            native.address(cols_b, np.int64),
            native.address(seg),
            c.radii[0],
            c.radii[1],
            c.distance,
            c.margin,
            native.address(ja.src, np.int64),
            native.address(jb.src, np.int64),
            ja.ld,
            jb.ld,
        )
        self._bind(lib, rec, cols_a, cols_b, seg, out)

    @property
    def sources(self) -> tuple[JacobianSource, ...]:
        """Both links' Jacobian sources, link a's first."""
        return self._js

    def __call__(self, ctx: Any, c: LinkDistance) -> int:
        """Reads both links' poses and Jacobians; the gain is read every tick."""
        la, lb = c.links
        pa = self._pose[0](ctx.relative_pose(la))
        pb = self._pose[1](ctx.relative_pose(lb))
        jac_a = self._jac[0](self._js[0].matrix(ctx))
        jac_b = self._jac[1](self._js[1].matrix(ctx))
        if not (pa and pb and jac_a and jac_b):
            return 1
        return int(self._fn(self.addr, pa, pb, jac_a, jac_b, c.gain))


class BaseTwistKernel(RowsKernel):
    """The planar base's twist limits (``rows_base_twist``): :meth:`BaseTwistLimits.fill
    <vkctask.constraints.velocity_limits.BaseTwistLimits.fill>` in one call.
    """

    __slots__ = ()
    symbol = "rows_base_twist"

    def __init__(self, lib: Any, c: BaseTwistLimits, out: RowBlock) -> None:
        a_addr, lda, b_addr = _block(out, 4, 2)
        self._bind(lib, _BaseTwistRec(a_addr, lda, b_addr), out)

    def __call__(self, ctx: Any, c: BaseTwistLimits) -> int:
        """Reads the base's heading and the limit (always 0: done)."""
        return int(self._fn(self.addr, ctx.q[c._theta], c.linear))


class JointLimitsKernel(RowsKernel):
    """Joint position limits as a stage's bounds (``rows_joint_limits``): :meth:`JointLimits.
    update <vkctask.constraints.joint_limits.JointLimits.update>` and the stage's combination
    with its static bounds (``Stage.load``) in one call, for a stage whose only per-tick bound
    this is.
    """

    __slots__ = ("_q",)
    symbol = "rows_joint_limits"

    def __init__(
        self,
        lib: Any,
        c: JointLimits,
        columns: IntArray,
        static: tuple[FloatArray, FloatArray],
        out: tuple[FloatArray, FloatArray],
    ) -> None:
        if c._limits is None:
            raise ValueError("different joints with lower and upper limits")
        m = int(columns.size)
        where = {int(col): k for k, col in enumerate(columns.tolist())}
        qidx = np.ascontiguousarray(c._lo_idx, dtype=np.int64)
        if any(int(j) not in where for j in qidx):
            raise ValueError("a limited joint outside the stage")
        pos = np.array([where[int(j)] for j in qidx], dtype=np.int64)
        qmin, qmax = _const(c._lower_f), _const(c._upper_f)
        lo, hi = c.lo, c.hi
        s_lo, s_hi = _const(static[0]), _const(static[1])
        lower, upper = out
        addrs = [_vec(lo, lo.size), _vec(hi, hi.size), _vec(lower, m), _vec(upper, m)]
        if not all(addrs) or s_lo.shape != (m,) or s_hi.shape != (m,):
            raise ValueError("bounds layout")
        rec = _JointLimitsRec(
            int(qidx.size),
            native.address(qidx, np.int64),
            native.address(pos, np.int64),
            native.address(qmin),
            native.address(qmax),
            addrs[0],
            addrs[1],
            m,
            native.address(s_lo),
            native.address(s_hi),
            addrs[2],
            addrs[3],
        )
        self._bind(lib, rec, qidx, pos, qmin, qmax, lo, hi, s_lo, s_hi, lower, upper)
        self._q = Slot((c._nq,))

    def __call__(self, ctx: Any, c: JointLimits) -> int:
        """Write the bound's ``lo``, ``hi`` and the stage's bounds: 0 done, else numpy's."""
        q = self._q(ctx.q)
        if not q:
            return 1
        return int(self._fn(self.addr, q, c.gain, c.margin))


def bind_bounds(
    c: JointLimits,
    columns: IntArray,
    static: tuple[FloatArray, FloatArray],
    out: tuple[FloatArray, FloatArray],
) -> JointLimitsKernel | None:
    """:class:`JointLimitsKernel` for a stage over ``columns`` with static bounds ``static``
    writing the solver's ``out`` bounds, or ``None`` (the numpy path; see :func:`bind`).
    """
    lib = library()
    if lib is None:
        return None
    try:
        return JointLimitsKernel(lib, c, columns, static, out)
    except ValueError:
        return None


def bind(kernel: type[RowsKernel], c: Any, out: RowBlock) -> RowsKernel | None:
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


class KernelInputs:
    """What a bound kernel reads per tick, for a caller that makes its C call itself (the
    fused tick, :mod:`vkctask.compiler.fused`, calls ``symbol`` at ``fn`` with the record at
    ``rec`` from C): the function, and per kind what :meth:`RowsKernel.__call__` fetches.

    * ``frames``: the kernel's frame inputs (a frame's pose in ``ref`` and its Jacobian) in
      their call's order, as ``(frame, ref, JacobianSource)`` (obstacle, height, link
      distance);
    * ``errors``: coordination's pose-error function (``rows_coordination_errors``) and the
      address of the 12 doubles it writes, which ``rows_coordination`` then reads;
    * ``target``: height's target object (the kernel declines another one).

    The other inputs (poses, Jacobians of the tick context, the scalars of the constraint)
    are the ones :meth:`RowsKernel.__call__` names in its docstring.
    """

    __slots__ = ("errors", "fn", "frames", "rec", "symbol", "target")

    def __init__(self, k: RowsKernel) -> None:
        self.symbol: str = k._fn.__name__
        self.fn = int(ctypes.cast(k._fn, c_void_p).value or 0)
        self.rec = k.addr
        # the kinds whose frame poses the caller supplies (RowsKernel.sources, in call order)
        framed = isinstance(k, (ObstacleKernel, HeightKernel, LinkDistanceKernel))
        sources = k.sources if framed else ()
        # each frame input: the pose of js.frame in js.ref and the Jacobian js reads
        self.frames = tuple((js.frame, js.ref, js) for js in sources)
        self.errors: tuple[int, int] | None = None
        if isinstance(k, CoordinationKernel):
            self.errors = (int(ctypes.cast(k._errors, c_void_p).value or 0), k._err_addr)
        self.target = k.target if isinstance(k, HeightKernel) else None


__all__ = [
    "AdmittanceArmsKernel",
    "AdmittanceKernel",
    "BaseTwistKernel",
    "ClosedLoopKernel",
    "CoordinationKernel",
    "FrameInput",
    "HeightKernel",
    "JacobianSource",
    "JointLimitsKernel",
    "KernelInputs",
    "LinkDistanceKernel",
    "ObstacleKernel",
    "RowsKernel",
    "Slot",
    "bind",
    "bind_bounds",
    "library",
]
