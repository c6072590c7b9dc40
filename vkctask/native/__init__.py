"""Native (C) kernels of the control tick (and of the log writer's JSON templates, ``splice``,
and ``/tf`` protobuf messages, ``pbtf``): compiled on first use, loaded with ctypes.

The tick's arithmetic on pinocchio's Jacobians is a few hundred small numpy calls of 1-10 µs
each; a C kernel does the same arithmetic in one call. Each kernel is one C11 source,
``vkctask/native/<name>.c`` (headers beside it), depending on nothing beyond libc and libm. The
first :func:`load` of a kernel compiles it with the system C compiler into the cache
(:func:`vkctask.cache.cache_root` ``/native``) under a name carrying a digest of its source,
the headers, the flags, the compiler and the platform, so an edited source is never run stale
and a later process only maps the shared library (~1 ms). Compiles are atomic (a temporary
file renamed into place), so concurrent processes are safe.

Every kernel has a numpy implementation beside it: the reference its tests compare with, and
the path that runs when the kernel is unavailable. ``VKCTASK_NATIVE`` chooses:

- ``auto`` (default): compile or load; if that fails (no compiler, say) the numpy path runs and
  :func:`status` says why;
- ``0`` (or ``off``): never compile or load, the numpy path runs;
- ``require``: a kernel that cannot be loaded raises :class:`NativeError` (the test suite sets
  it under ``CI=true``, so CI always exercises the compiled path).

Within :func:`numpy_path` (the tests' switch) the kernels it names take the numpy path whatever
``VKCTASK_NATIVE`` says. Every binding asks :func:`enabled` before it loads or binds its kernel,
so this is the one switch of all of them.

The compiler is ``$CC`` (a command line; first word the program), else ``cc``. Flags: ``-O2
-std=c11 -fPIC -shared -ffp-contract=off`` and never ``-ffast-math``: the compiled arithmetic is
IEEE in source order, so a spec gives the same log bytes run to run. See ``docs/native.md``.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vkctask.cache import cache_root
from vkctask.errors import VkcError

ENV_MODE = "VKCTASK_NATIVE"
#: Where the kernels' sources live.
SOURCE_DIR = Path(__file__).resolve().parent
#: Compiler flags (the digest includes them). No -ffast-math, no FMA contraction: see above.
FLAGS: tuple[str, ...] = ("-O2", "-std=c11", "-fPIC", "-shared", "-ffp-contract=off")
LIBS: tuple[str, ...] = ("-lm",)


class NativeError(VkcError):
    """A native kernel was required (``VKCTASK_NATIVE=require``) and could not be loaded."""


@dataclass(frozen=True, slots=True)
class KernelStatus:
    """What happened to one kernel in this process.

    ``path`` is the loaded library, or ``None`` with ``reason`` saying why the numpy path runs.
    """

    name: str
    path: Path | None
    reason: str

    @property
    def loaded(self) -> bool:
        """The compiled path runs."""
        return self.path is not None

    def format(self) -> str:
        """One line, as ``vkc version`` prints it."""
        if self.path is not None:
            return f"{self.name}: compiled ({self.path})"
        return f"{self.name}: numpy path ({self.reason})"


_LOADED: dict[Path, tuple[ctypes.CDLL | None, KernelStatus]] = {}
#: The reason recorded for a kernel asked for under ``VKCTASK_NATIVE=0``.
_OFF = f"{ENV_MODE}=0"


def mode() -> str:
    """``auto``, ``off`` or ``require``, from ``VKCTASK_NATIVE`` (unknown values read as auto)."""
    raw = os.environ.get(ENV_MODE, "auto").strip().lower()
    if raw in ("0", "off", "false", "no", "numpy"):
        return "off"
    if raw in ("require", "required"):
        return "require"
    return "auto"


#: Kernels held on the numpy path by open :func:`numpy_path` blocks: name -> how many
#: (``ALL``: every kernel).
_HELD: dict[str, int] = {}
ALL = "*"


@contextlib.contextmanager
def numpy_path(*names: str) -> Iterator[None]:
    """Within it the kernels ``names`` (every kernel when none is named) take the numpy path,
    whatever ``VKCTASK_NATIVE`` says: :func:`enabled` is false for them, so nothing binds
    them (rows, qp_load, qp: constraints and stages built meanwhile keep numpy's path), and
    ``kin``, which is asked per tick, computes every tick context in it on the numpy path.
    The tests run one controller, or build one twin, on both paths this way. Blocks nest.
    """
    keys = names or (ALL,)
    for k in keys:
        _HELD[k] = _HELD.get(k, 0) + 1
    try:
        yield
    finally:
        for k in keys:
            _HELD[k] -= 1
            if not _HELD[k]:
                del _HELD[k]


def held(name: str) -> bool:
    """Whether an open :func:`numpy_path` holds kernel ``name`` on the numpy path (cheap: a
    tick may ask).
    """
    return bool(_HELD) and (name in _HELD or ALL in _HELD)


def off_reason(name: str) -> str | None:
    """Why kernel ``name`` must not run now (``VKCTASK_NATIVE=0`` or a :func:`numpy_path`),
    or ``None`` when it may (it may still be unavailable: :func:`load` says).
    """
    if held(name):
        return "held on the numpy path (vkctask.native.numpy_path)"
    if mode() == "off":
        return _OFF
    return None


def enabled(name: str) -> bool:
    """Whether kernel ``name`` may run now: ``VKCTASK_NATIVE`` is not 0 and no
    :func:`numpy_path` holds it. Every binding asks this before it loads or binds its kernel.
    """
    return off_reason(name) is None


def load(name: str) -> ctypes.CDLL | None:
    """The kernel ``vkctask/native/<name>.c`` as a loaded library, or ``None`` when the numpy
    path must run (see :func:`status`). Memoised per process.

    Raises :class:`NativeError` under ``VKCTASK_NATIVE=require`` when it cannot be loaded.
    """
    return load_source(SOURCE_DIR / f"{name}.c")


#: A C function's ctypes prototype: ``(restype, argtypes)`` (``restype`` ``None``: void;
#: ``argtypes`` ``None``: undeclared, each call passes ctypes objects).
Prototype = tuple[Any, Sequence[Any] | None]

#: :func:`bind`'s libraries by kernel name: each bound once, its prototypes set on it.
_BOUND: dict[str, ctypes.CDLL] = {}


def bind(name: str, prototypes: Mapping[str, Prototype]) -> ctypes.CDLL | None:
    """Kernel ``name`` (:func:`load`) with each of its functions in ``prototypes`` given its
    ``(restype, argtypes)``, or ``None`` when the numpy path runs: :func:`enabled` says no
    (``VKCTASK_NATIVE=0``, a :func:`numpy_path`), or the kernel cannot be loaded (no
    compiler: :func:`status` says why; under ``VKCTASK_NATIVE=require`` that raises
    :class:`NativeError`, as :func:`load` does).

    Every binding module asks its kernel through this, as often as it needs it (per part, per
    block): after the first call it is :func:`enabled` and one dict lookup. The prototypes are
    set once per loaded library (:func:`forget` starts over); one kernel's modules pass the
    same ``prototypes``.
    """
    if not enabled(name):
        return None
    lib = _BOUND.get(name)
    if lib is not None:
        return lib
    lib = load(name)
    if lib is None:
        return None
    for symbol, (restype, argtypes) in prototypes.items():
        fn = getattr(lib, symbol)
        fn.restype = restype
        if argtypes is not None:
            fn.argtypes = list(argtypes)
    _BOUND[name] = lib
    return lib


def load_source(source: Path) -> ctypes.CDLL | None:
    """:func:`load` for a source file anywhere (its headers are the ``*.h`` beside it)."""
    source = source.resolve()
    how = mode()
    key = source
    if key in _LOADED and how != "off" and _LOADED[key][1].reason != _OFF:
        lib, st = _LOADED[key]
        if lib is None and how == "require":
            raise NativeError(f"native kernel {st.name} is required but unavailable: {st.reason}")
        return lib
    name = source.stem
    if how == "off":  # remembered for status(), not for later loads under another mode
        _LOADED[key] = (None, KernelStatus(name, None, _OFF))
        return None
    try:
        lib, path = _compile_and_open(source)
        st = KernelStatus(name, path, "")
    except _Unavailable as exc:
        lib, st = None, KernelStatus(name, None, str(exc))
    _LOADED[key] = (lib, st)
    if lib is None and how == "require":
        raise NativeError(f"native kernel {name} is required but unavailable: {st.reason}")
    return lib


def status() -> list[KernelStatus]:
    """What :func:`load` did for each kernel this process asked for, in order of first use."""
    return [st for _, st in _LOADED.values()]


def probe() -> list[KernelStatus]:
    """Load every shipped kernel (compiling what is not cached) and say what became of each.

    Never raises (``vkc version --native`` prints it).
    """
    out = []
    for source in sorted(SOURCE_DIR.glob("*.c")):
        with contextlib.suppress(NativeError):
            load_source(source)
        out.append(_LOADED[source.resolve()][1])
    return out


def forget() -> None:
    """Drop the memo of :func:`load` (tests change ``VKCTASK_NATIVE`` or ``CC`` between loads)."""
    _LOADED.clear()
    _COMPILERS.clear()
    _BOUND.clear()


def address(a: np.ndarray, dtype: type = np.float64) -> int:
    """The address of ``a``'s first element, for binding a kernel at build time.

    ``a`` must be C-contiguous with ``dtype``; the caller keeps ``a`` alive for as long as the
    kernel may write through the address.
    """
    if a.dtype != np.dtype(dtype) or not a.flags.c_contiguous:
        raise ValueError(f"a kernel needs a C-contiguous {np.dtype(dtype)} array, got {a.dtype}")
    return int(a.__array_interface__["data"][0])


class _Unavailable(Exception):
    """Why a kernel cannot be loaded (becomes a status line or a NativeError)."""


#: :func:`_compiler`'s answer by ``(CC, PATH)``: resolving the program on PATH is a
#: ``stat`` per PATH folder, which every kernel's load would repeat (~1-2 ms each).
_COMPILERS: dict[tuple[str, str], list[str]] = {}


def _compiler() -> list[str]:
    """The compiler command line, its program resolved on PATH (memoised per ``CC`` and
    ``PATH``: the same program for every kernel of the process).
    """
    key = (os.environ.get("CC", ""), os.environ.get("PATH", ""))
    found = _COMPILERS.get(key)
    if found is None:
        words = shlex.split(key[0] or "cc")
        program = shutil.which(words[0]) if words else None
        if program is None:
            wanted = words[0] if words else "cc"
            raise _Unavailable(f"no C compiler: {wanted!r} is not on PATH (set CC)")
        found = _COMPILERS[key] = [program, *words[1:]]
    return list(found)


def _digest(source: Path, compiler: list[str]) -> str:
    """Source, headers, flags, compiler (path, size, mtime) and platform, hashed."""
    h = hashlib.sha256()
    h.update(source.read_bytes())
    for header in sorted(source.parent.glob("*.h")):
        h.update(header.name.encode() + b"\0" + header.read_bytes())
    st = os.stat(compiler[0])
    h.update(repr((compiler, st.st_size, st.st_mtime_ns, FLAGS, LIBS)).encode())
    h.update(f"{sys.platform};{platform.machine()};{ctypes.sizeof(ctypes.c_void_p)}".encode())
    return h.hexdigest()[:20]


def _compile_and_open(source: Path) -> tuple[ctypes.CDLL, Path]:
    if not source.is_file():
        raise _Unavailable(f"no source {source}")
    compiler = _compiler()
    digest = _digest(source, compiler)
    suffix = ".dylib" if sys.platform == "darwin" else ".so"
    target_name = f"{source.stem}-{digest}{suffix}"
    folder = cache_root() / "native"
    target = folder / target_name
    if not target.is_file():
        try:
            folder.mkdir(parents=True, exist_ok=True)
            _build(compiler, source, folder, target)
        except OSError:
            # The cache cannot be written: build for this process only.
            folder = Path(tempfile.mkdtemp(prefix="vkctask-native-"))
            target = folder / target_name
            _build(compiler, source, folder, target)
    try:
        return ctypes.CDLL(str(target)), target
    except OSError as exc:
        raise _Unavailable(f"cannot load {target}: {exc}") from None


def _build(compiler: list[str], source: Path, folder: Path, target: Path) -> None:
    """Compile ``source`` into ``target`` atomically (temporary file, then rename)."""
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{target.name}.", suffix=".tmp")
    os.close(fd)
    cmd = [*compiler, *FLAGS, "-o", tmp, str(source), *LIBS]
    try:
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        except OSError as exc:
            raise _Unavailable(f"cannot run the C compiler {compiler[0]}: {exc}") from None
        if done.returncode != 0:
            first = (done.stderr or done.stdout).strip().splitlines()
            detail = "; ".join(first[:4]) if first else f"exit {done.returncode}"
            raise _Unavailable(f"{source.name} did not compile ({shlex.join(cmd)}): {detail}")
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
