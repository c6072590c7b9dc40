"""A stage's DAQP solve in one native call (``vkctask/native/qp.c``).

:meth:`DirectQP.solve_fast <vkctask.compiler.direct.DirectQP.solve_fast>` checks that DAQP's
arrays are finite, copies the equality rows' right side into their lower bounds, updates the
persistent ``daqp.Model`` and solves. Through the Python ``daqp.Model`` that is ~30 µs of
Python-level work per stage on a cold cache (``update`` converts four arrays and builds
memoryviews; ``solve`` builds a dict and copies). :class:`NativeSolver` does the same in one
call: the C kernel drives DAQP's own workspace through DAQP's C functions — the very symbols
``daqp.Model`` calls, taken from the daqp extension module Python has loaded — with the same
arguments in the same order (setup with the same settings, then ``daqp_update_ldp`` with the
same mask and the last solve's active set as the warm start). The solution is therefore bit
for bit the Python path's; ``tests/compiler/test_native_qp.py`` checks it tick by tick.

ABI guard: the kernel reads DAQP's structs (``vkctask/native/qp_daqp.h``, copied from DAQP
|DAQP_VERSION|). It is used only when the installed daqp is exactly that version and the
structs' sizes agree; for any other version :func:`solver_for` returns ``None`` and the Python
``daqp.Model`` path runs (:func:`status` says why). ``VKCTASK_NATIVE=0`` forces the Python
path; under ``VKCTASK_NATIVE=require`` an unusable kernel is a :class:`NativeError`.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import weakref
from typing import TYPE_CHECKING

import numpy as np

from vkctask import native
from vkctask.native import NativeError

if TYPE_CHECKING:
    from vkctask.compiler.direct import DirectQP

#: The DAQP release whose struct layouts ``qp_daqp.h`` copies.
DAQP_VERSION = "0.11.0"
#: ``qp_tick``'s ``out[2]``: what happened.
SOLVED, SETUP_FAILED, NOT_FINITE = 0.0, 1.0, 2.0

_c_double, _c_int = ctypes.c_double, ctypes.c_int


class DaqpSettings(ctypes.Structure):
    """``DAQPSettings`` of DAQP |DAQP_VERSION| (``csrc/include/types.h``): the keys of
    ``daqp.Model.settings``, in the struct's order.
    """

    _fields_ = [
        ("primal_tol", _c_double),
        ("dual_tol", _c_double),
        ("zero_tol", _c_double),
        ("pivot_tol", _c_double),
        ("progress_tol", _c_double),
        ("cycle_tol", _c_int),
        ("iter_limit", _c_int),
        ("fval_bound", _c_double),
        ("eps_prox", _c_double),
        ("eta_prox", _c_double),
        ("rho_soft", _c_double),
        ("rel_subopt", _c_double),
        ("abs_subopt", _c_double),
        ("sing_tol", _c_double),
        ("refactor_tol", _c_double),
        ("time_limit", _c_double),
        ("w_soft", _c_double),
        ("eq_reduction", _c_int),
        ("presolve", _c_int),
    ]


_SETTING_KEYS = frozenset(field[0] for field in DaqpSettings._fields_)
#: DAQP's functions the kernel calls, in ``qp_bind_api``'s order.
_API = (
    "allocate_daqp_settings",
    "setup_daqp_main",
    "daqp_update_ldp",
    "daqp_solve",
    "free_daqp_workspace",
    "free_daqp_ldp",
    "daqp_default_settings",
)
_VP, _I64 = ctypes.c_void_p, ctypes.c_int64
#: qp.c's functions (its pointers to doubles and ints passed as addresses).
_PROTOTYPES = {
    "qp_settings_size": (_I64, ()),
    "qp_bind_api": (_c_int, (_VP,) * len(_API)),
    "qp_new": (_VP, (_c_int, _c_int, *(_VP,) * 6, _VP, _I64, _VP, _I64, _VP, _VP, _VP)),
    "qp_user_settings": (_VP, (_VP,)),
    "qp_tick": (_c_int, (_VP,)),
    "qp_reset": (None, (_VP,)),
    "qp_free": (None, (_VP,)),
}

_kernel: ctypes.CDLL | None = None
_reason: str | None = None  # why the Python path runs (None: not decided yet)


def installed_daqp_version() -> str | None:
    """The installed daqp distribution's version, or ``None``: its ``dist-info`` folder's name
    (:func:`vkctask.compiler.verified.installed_version`; ``importlib.metadata.version`` would
    search ``sys.path`` and parse the metadata with :mod:`email`, ~5-10 ms of every run's
    start-up).
    """
    from vkctask.compiler.verified import installed_version

    version = installed_version("daqp")
    return None if version == "none" else version


def kernel() -> ctypes.CDLL | None:
    """The loaded, bound kernel, or ``None`` when the Python ``daqp.Model`` path must run
    (:func:`status` says why). Decided once per process (:func:`forget` starts over).

    Raises :class:`NativeError` under ``VKCTASK_NATIVE=require`` when the kernel is unusable.
    """
    global _kernel, _reason
    if not native.enabled("qp"):  # VKCTASK_NATIVE=0 or within native.numpy_path
        return None
    if _reason is None:
        _kernel, _reason = _open()
    if _kernel is None and native.mode() == "require":
        raise NativeError(f"native kernel qp is required but unavailable: {_reason}")
    return _kernel


def status() -> str:
    """One line: which path a stage's DAQP solve takes in this process, and why."""
    lib = None
    with contextlib.suppress(NativeError):
        lib = kernel()
    if lib is not None:
        return f"qp: compiled, driving DAQP {DAQP_VERSION}'s C API"
    return f"qp: daqp.Model from Python ({native.off_reason('qp') or _reason})"


def forget() -> None:
    """Decide again at the next :func:`kernel` (tests change the mode or the version)."""
    global _kernel, _reason
    _kernel, _reason = None, None


def _open() -> tuple[ctypes.CDLL | None, str]:
    version = installed_daqp_version()
    if version != DAQP_VERSION:
        return None, f"daqp {version} installed; the kernel reads DAQP {DAQP_VERSION}'s structs"
    try:
        lib = native.bind("qp", _PROTOTYPES)
    except NativeError as exc:
        return None, str(exc)
    if lib is None:
        st = [s for s in native.status() if s.name == "qp"]
        return None, st[-1].reason if st else "the kernel did not load"
    try:
        import daqp

        module = ctypes.CDLL(daqp.__file__, mode=ctypes.RTLD_GLOBAL)
        fns = [ctypes.cast(getattr(module, name), ctypes.c_void_p) for name in _API]
    except (ImportError, OSError, AttributeError) as exc:
        return None, f"daqp's C API is not reachable: {exc}"
    if lib.qp_settings_size() != ctypes.sizeof(DaqpSettings):
        return None, "DAQPSettings' size differs between the kernel and its binding"
    lib.qp_bind_api(*fns)
    return lib, ""


def solver_for(qp: DirectQP) -> NativeSolver | None:
    """A :class:`NativeSolver` bound to ``qp``'s arrays, or ``None`` (the Python path)."""
    lib = kernel()
    return None if lib is None else NativeSolver(lib, qp)


class NativeSolver:
    """One stage's DAQP workspace, driven by ``qp_tick`` (Algorithm 1's stage QP in the fast
    path's layout; docs/math.md "(fast path)"): finiteness check, equality right sides, setup
    or ``daqp_update_ldp`` with the warm start, ``daqp_solve`` — one call per tick.

    Bound once to ``qp``'s arrays (kept alive here); a tick passes only the handle.
    """

    def __init__(self, lib: ctypes.CDLL, qp: DirectQP) -> None:
        self._lib = lib
        nx, m = qp.nx, qp.nx + qp.m
        self.x = np.zeros(nx)
        self.lam = np.zeros(m)
        self.out = np.zeros(3)
        if qp.sense.dtype != np.intc:
            raise TypeError("DAQP's sense must be a C int array")
        self._eq = np.ascontiguousarray(qp._eq, dtype=np.int64)
        self._keep = (qp.H, qp._buf, qp.sense, self._eq, self.x, self.lam, self.out)
        a = native.address
        handle = lib.qp_new(
            nx,
            m,
            a(qp.H),
            a(qp.f),
            a(qp.A) if qp.m else 0,
            a(qp.bup),
            a(qp.blo),
            a(qp.sense, np.intc),
            a(qp._buf),
            qp._buf.size,
            a(self._eq, np.int64) if self._eq.size else 0,
            self._eq.size,
            a(self.x),
            a(self.lam),
            a(self.out),
        )
        if not handle:
            raise MemoryError("qp_new")
        self._handle = ctypes.c_void_p(handle)
        # Freed with the solver; the arrays DAQP's workspace points into outlive it.
        self._finalizer = weakref.finalize(self, _free, lib, handle, self._keep)
        settings = DaqpSettings.from_address(lib.qp_user_settings(self._handle))
        self._settings = settings
        self._defaults = bytes(settings)  # daqp_default_settings, as a fresh daqp.Model has
        #: One tick (``qp_tick``, bound once): DAQP's exit flag; :attr:`out` has the rest.
        self.tick = functools.partial(lib.qp_tick, self._handle)

    def configure(self, settings: dict[str, object]) -> None:
        """The settings of the next setup: DAQP's defaults with ``settings`` applied, as
        ``daqp.Model.settings = settings`` on a fresh model does (unknown keys are ignored).
        """
        ctypes.memmove(ctypes.addressof(self._settings), self._defaults, len(self._defaults))
        for key, value in settings.items():
            if key in _SETTING_KEYS:
                setattr(self._settings, key, value)

    def reset(self) -> None:
        """Drop DAQP's workspace: the next tick sets up cold (as a new ``daqp.Model``)."""
        self._lib.qp_reset(self._handle)


def _free(lib: ctypes.CDLL, handle: int, keep: tuple[np.ndarray, ...]) -> None:
    """Free a solver's handle and DAQP's workspace (``keep``: the arrays it points into)."""
    lib.qp_free(ctypes.c_void_p(handle))
    del keep
