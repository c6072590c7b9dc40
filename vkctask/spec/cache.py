"""Validated specs, cached: a spec loaded before with the same inputs is not validated again.

Loading a spec is YAML with positions, ``--set`` overrides, pydantic's validation, the
cross-section rules and the URDF cross-checks (:func:`vkctask.spec.load_spec`): about 40–60 ms
of a ``vkc run``'s start on this machine, and building pydantic's validators for the ~50 spec
models another ~30 ms, which the models defer to their first validation (``defer_build``). Its
result depends only on its inputs, so the commands that run a spec (``vkc run``, ``serve``,
``robot-sim``, ``check``, ``posture``; not ``vkc validate``, which always validates) load it
with :func:`load_spec_cached`: the first load validates as :func:`~vkctask.spec.load_spec`
does and records the loaded spec; a later load with the same inputs reads it back (one
unpickle: no YAML, no pydantic validation, no URDF parse; its resolved YAML and hash come with
it).

The key covers every input: the spec file's bytes and resolved path, the working directory,
the overrides, whether the URDF is checked, the versions of Python, pydantic, pydantic-core
and numpy, PyYAML's module file (size and time: PyYAML is not imported for a cached spec),
vkctask's version and the size and modification time of every module of the ``vkctask``
package, and the registered constraint kinds (with their modules' files when they
come from outside vkctask). An entry also records each file the load read beside the spec
(the URDF, CSV wrench files: :func:`inputs`) with the SHA-256 of its bytes, checked on every
read: an edited URDF validates again. A spec that fails to load is never recorded, so a bad
spec is reported exactly as :func:`~vkctask.spec.load_spec` reports it, with its file, line and
key. An entry that cannot be read (another pickle format, a truncated file) is validated again
and replaced; a cache that cannot be written only means validating every time.

The entries are ``specs/<key>.pickle`` in the vkctask cache folder (:mod:`vkctask.cache`), and
like everything there can be deleted at any time. They are pickles: the cache folder is
trusted as the compiled native kernels beside them are (keep it yours, as ``~/.cache`` is).
``VKCTASK_SPEC_CACHE=0`` validates every time.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
from collections.abc import Sequence
from functools import cache
from pathlib import Path
from typing import Any

from vkctask import __version__
from vkctask.cache import cache_root
from vkctask.spec.digest import remember, resolved_yaml, spec_hash
from vkctask.spec.loader import load_spec, parse_spec_text
from vkctask.spec.models import CsvWrench, Spec, SumWrench

ENV_SPEC_CACHE = "VKCTASK_SPEC_CACHE"

#: Bumped when an entry's layout changes (older entries then miss).
_FORMAT = b"vkctask-spec-cache-1"


def cache_dir() -> Path:
    """The folder of the cached specs (see the module doc)."""
    return cache_root() / "specs"


def enabled() -> bool:
    """Whether :func:`load_spec_cached` uses the cache (``VKCTASK_SPEC_CACHE`` not ``0``)."""
    return os.environ.get(ENV_SPEC_CACHE, "").strip().lower() not in ("0", "off", "false", "no")


def inputs(spec: Spec) -> list[Path]:
    """The files a load of ``spec`` reads beside the spec file: the URDF (parsed for the
    cross-checks) and every CSV wrench file (read by the checks as a run reads it).
    """
    out = [spec.urdf_path]
    todo: list[Any] = [spec.simulation.wrench]
    while todo:
        wrench = todo.pop()
        if isinstance(wrench, CsvWrench):
            out.append(spec.resolve(wrench.path))
        elif isinstance(wrench, SumWrench):
            todo += wrench.parts
    return out


def _file_digest(path: Path) -> str | None:
    """SHA-256 of the file's bytes, or ``None`` if it cannot be read."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


@cache
def _code_stamp() -> bytes:
    """The versions and the vkctask sources a validation depends on (once per process)."""
    import importlib.util

    import numpy
    import pydantic
    import pydantic_core

    h = hashlib.sha256(_FORMAT)
    for part in (sys.version, pydantic.VERSION, pydantic_core.__version__, numpy.__version__):
        h.update(part.encode() + b"\0")
    h.update(__version__.encode() + b"\0")
    # PyYAML by its module file, without importing it (a cached spec never needs it)
    found = importlib.util.find_spec("yaml")
    origin = found.origin if found is not None else None
    if origin:
        st = os.stat(origin)
        h.update(f"yaml={origin}:{st.st_size}:{st.st_mtime_ns};".encode())
    package = Path(__file__).resolve().parents[1]
    for folder, dirs, files in os.walk(package):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                st = os.stat(os.path.join(folder, name))
                rel = os.path.relpath(os.path.join(folder, name), package)
                h.update(f"{rel}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.digest()


def _kinds_stamp() -> bytes:
    """The registered constraint kinds (they make the spec language), with the files of the
    modules that define them when those lie outside the vkctask package (whose files the code
    stamp covers).
    """
    from vkctask.constraints.registry import kinds

    package = str(Path(__file__).resolve().parents[1])
    parts = []
    for kind in kinds():
        for cls in (type(kind), kind.spec):
            module = sys.modules.get(cls.__module__)
            where = getattr(module, "__file__", None) or ""
            stamp = ""
            if where and not os.path.abspath(where).startswith(package):
                try:
                    st = os.stat(where)
                    stamp = f"{where}:{st.st_size}:{st.st_mtime_ns}"
                except OSError:
                    stamp = where
            parts.append(f"{kind.name}={cls.__module__}.{cls.__qualname__}@{stamp}")
    return ";".join(parts).encode()


def _key(path: Path, raw: bytes, overrides: Sequence[str], check_urdf: bool) -> str:
    h = hashlib.sha256(_code_stamp())
    h.update(_kinds_stamp() + b"\0")
    for part in (str(path.resolve()), os.getcwd(), repr(list(overrides)), repr(check_urdf)):
        h.update(part.encode("utf-8", "surrogateescape") + b"\0")
    h.update(raw)
    return h.hexdigest()


def _read(entry: Path) -> Spec | None:
    """The entry's spec if the entry is whole and every input file is as recorded."""
    try:
        data = pickle.loads(entry.read_bytes())
        deps, spec, resolved, digest = data["deps"], data["spec"], data["resolved"], data["hash"]
    except FileNotFoundError:
        return None
    except Exception:  # an entry of another format or version, a truncated file: validate
        return None
    if not isinstance(spec, Spec) or not isinstance(resolved, bytes):
        return None
    for name, recorded in deps:
        if _file_digest(Path(name)) != recorded:
            return None
    remember(spec, resolved, digest)
    return spec


def _write(entry: Path, spec: Spec) -> None:
    deps = [(str(p), _file_digest(p)) for p in inputs(spec)]
    data = {"deps": deps, "spec": spec, "resolved": resolved_yaml(spec), "hash": spec_hash(spec)}
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        tmp = entry.with_name(f"{entry.name}.{os.getpid()}.tmp")
        tmp.write_bytes(pickle.dumps(data, protocol=pickle.HIGHEST_PROTOCOL))
        os.replace(tmp, entry)
    except (OSError, pickle.PicklingError, TypeError, AttributeError):
        pass  # not cached: the next load validates again


def load_spec_cached(
    path: str | Path, overrides: Sequence[str] = (), *, check_urdf: bool = True
) -> Spec:
    """:func:`vkctask.spec.load_spec`, read from the cache when the same inputs were loaded
    before (see the module doc). Raises :class:`~vkctask.errors.SpecError` exactly as
    ``load_spec`` does.
    """
    if not enabled():
        return load_spec(path, overrides, check_urdf=check_urdf)
    p = Path(path)
    try:
        raw = p.read_bytes()
        text = raw.decode("utf-8")
    except (OSError, UnicodeDecodeError):
        return load_spec(path, overrides, check_urdf=check_urdf)  # its error, as it words it
    try:
        entry = cache_dir() / f"{_key(p, raw, overrides, check_urdf)}.pickle"
    except OSError:  # the working directory is gone, a module vanished: no cache
        return load_spec(path, overrides, check_urdf=check_urdf)
    spec = _read(entry)
    if spec is not None:
        return spec
    # the bytes the key was made of (the file may change meanwhile), as load_spec reads them
    spec = parse_spec_text(
        text, file=str(path), source=p, overrides=overrides, check_urdf=check_urdf
    )
    _write(entry, spec)
    return spec
