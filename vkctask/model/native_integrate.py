"""One control period's integration of the controller's state in one native call
(``vkctask/native/integrate.c``).

:meth:`vkctask.controller.Controller.integrate` applies a command for ``dt``: ``q`` on its
manifold (:meth:`RobotModel.integrate`: ``q + q̇ dt``, continuous joints wrapped) and the
VKC's ``χ`` (:meth:`VirtualChain.integrate`: scalar joints ``χ + χ̇ dt``, each ball
``R ← exp(ω̂ dt) R`` with one Newton step of the polar decomposition). In numpy that is
~25 small array operations a tick (14-27 µs, measured, about a third of the control step);
:class:`NativeIntegrate` binds the model's and the chain's layout once and does the same
arithmetic in one call, into buffers it owns, and hands back fresh copies (a state is never
changed once made: a caller may keep the old one).

The numpy functions stay the reference and the fallback: the kernel's arithmetic is theirs
in their order (``q`` and the scalar joints bit for bit everywhere; a ball's rotation bit for
bit wherever numpy's BLAS rounds a 3 × 3 product as a product and two fused multiply-adds,
as OpenBLAS does on this machine; ``tests/model/test_native_integrate.py``).
"""

from __future__ import annotations

import ctypes
from typing import TYPE_CHECKING

import numpy as np

from vkctask import native
from vkctask.types import FloatArray as F64

if TYPE_CHECKING:
    from vkctask.model.robot import RobotModel
    from vkctask.model.vkc import VirtualChain, VkcState

#: The kernel's name (``vkctask/native/integrate.c``; :func:`vkctask.native.numpy_path`).
KERNEL = "integrate"
#: integrate.c's function: the plan, dt, the number of steps.
_PROTOTYPES = {"integrate_run": (None, (ctypes.c_void_p, ctypes.c_double, ctypes.c_int64))}

_I64P = ctypes.POINTER(ctypes.c_int64)
_F64P = ctypes.POINTER(ctypes.c_double)


class _Plan(ctypes.Structure):
    """``integrate_plan`` of integrate.c (field for field)."""

    _fields_ = [
        ("nq", ctypes.c_int64),
        ("ncont", ctypes.c_int64),
        ("cont", _I64P),
        ("njoints", ctypes.c_int64),
        ("kinds", _I64P),
        ("ns", ctypes.c_int64),
        ("nb", ctypes.c_int64),
        ("q", _F64P),
        ("qdot", _F64P),
        ("pos", _F64P),
        ("rot", _F64P),
        ("chidot", _F64P),
        ("q_out", _F64P),
        ("pos_out", _F64P),
        ("rot_out", _F64P),
    ]


def _ptr(a: np.ndarray, kind: type = _F64P) -> object:
    dtype = np.int64 if kind is _I64P else np.float64
    return ctypes.cast(native.address(a, dtype), kind)


class NativeIntegrate:
    """The integration of one controller's state (:meth:`bind`; :meth:`run` per tick)."""

    @classmethod
    def bind(cls, model: RobotModel, chain: VirtualChain | None) -> NativeIntegrate | None:
        """The kernel bound to ``model``'s ``q`` and ``chain``'s ``χ``, or ``None`` when the
        numpy path must run (``VKCTASK_NATIVE=0``, a :func:`~vkctask.native.numpy_path`, no
        compiler: :func:`vkctask.native.status` says why).
        """
        lib = native.bind(KERNEL, _PROTOTYPES)
        if lib is None:
            return None
        return cls(lib, model, chain)

    def __init__(self, lib: ctypes.CDLL, model: RobotModel, chain: VirtualChain | None) -> None:
        nq = model.nq
        joints = chain.joints if chain is not None else []
        ns = chain.n_scalar if chain is not None else 0
        nb = chain.n_spherical if chain is not None else 0
        nv = chain.nv if chain is not None else 0
        self.nq, self.ns, self.nb, self.nv = nq, ns, nb, nv
        self._q_shape, self._pos_shape, self._rot_shape = (nq,), (ns,), (nb, 3, 3)
        self._nv_shape = (nv,)
        self._cont = np.flatnonzero(model.is_continuous).astype(np.int64)
        self._kinds = np.array(
            [1 if j.kind == "spherical" else 0 for j in joints] or [0], dtype=np.int64
        )
        # inputs (copied in per tick) and outputs (copied out), one buffer each, never resized
        self._q, self._qdot = np.zeros(nq), np.zeros(nq)
        self._pos, self._rot, self._chidot = np.zeros(ns), np.zeros((nb, 3, 3)), np.zeros(nv)
        self._q_out, self._pos_out, self._rot_out = np.zeros(nq), np.zeros(ns), np.zeros((nb, 3, 3))
        # an empty array has no storage of its own: every pointer gets one double at least
        keep: list[np.ndarray] = [np.zeros(1)]
        self._keep = keep

        def ptr(a: np.ndarray, kind: type = _F64P) -> object:
            if not a.size:
                return _ptr(keep[0])
            return _ptr(a, kind)

        cont = self._cont if self._cont.size else np.zeros(1, dtype=np.int64)
        keep.append(cont)
        self._plan = _Plan(
            nq,
            int(self._cont.size),
            ptr(cont, _I64P),
            len(joints),
            ptr(self._kinds, _I64P),
            ns,
            nb,
            ptr(self._q),
            ptr(self._qdot),
            ptr(self._pos),
            ptr(self._rot),
            ptr(self._chidot),
            ptr(self._q_out),
            ptr(self._pos_out),
            ptr(self._rot_out),
        )
        self._fn = lib.integrate_run
        self._pref = ctypes.addressof(self._plan)

    def run(
        self,
        q: object,
        qdot: object,
        chi: VkcState | None,
        chi_dot: object,
        dt: float,
    ) -> tuple[F64, VkcState | None] | None:
        """``q`` and (when ``chi`` is given) ``χ`` after ``dt`` of the command ``qdot``,
        ``chi_dot``: new arrays, the inputs untouched. ``None`` when an input is not a float
        array of the bound shape: the numpy path then integrates it (and says what is wrong).
        """
        if (
            type(q) is not np.ndarray
            or type(qdot) is not np.ndarray
            or q.shape != self._q_shape
            or qdot.shape != self._q_shape
            or q.dtype.kind != "f"
            or qdot.dtype.kind != "f"
        ):
            return None
        self._q[...] = q
        self._qdot[...] = qdot
        if chi is None:
            self._fn(self._pref, dt, 0)
            return self._q_out.copy(), None
        pos, rot = chi.positions, chi.rotations
        if (
            type(chi_dot) is not np.ndarray
            or chi_dot.shape != self._nv_shape
            or pos.shape != self._pos_shape
            or rot.shape != self._rot_shape
        ):
            return None
        self._pos[...] = pos
        self._rot[...] = rot
        self._chidot[...] = chi_dot
        self._fn(self._pref, dt, 1)
        return self._q_out.copy(), type(chi)(self._pos_out.copy(), self._rot_out.copy())
