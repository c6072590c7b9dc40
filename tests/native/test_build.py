"""Native kernels are compiled once per source, never run stale, and fail into the numpy path
(or a clear NativeError under ``VKCTASK_NATIVE=require``): ``vkctask/native/__init__.py``.

Each test writes its own small C source, so these hold whatever kernels ship.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from vkctask import native
from vkctask.cache import ENV_DIR

DOT = """
#include <stddef.h>
double vk_dot(const double *a, const double *b, size_t n) {
    double s = 0.0;
    for (size_t i = 0; i < n; ++i) s += a[i] * b[i];
    return s;
}
"""

#: The suite's mode, before the fixture below clears it for each test.
SUITE_MODE = os.environ.get(native.ENV_MODE)


@pytest.fixture(autouse=True)
def _fresh(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Each test: its own cache folder, the default mode, no memo."""
    monkeypatch.setenv(ENV_DIR, str(tmp_path / "cache"))
    monkeypatch.delenv(native.ENV_MODE, raising=False)
    native.forget()
    yield
    native.forget()


def _source(folder: Path, text: str = DOT, name: str = "dotk") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.c"
    path.write_text(text)
    return path


def _dot(lib: ctypes.CDLL, a: np.ndarray, b: np.ndarray) -> float:
    fn = lib.vk_dot
    fn.restype = ctypes.c_double
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
    return float(fn(native.address(a), native.address(b), a.size))


def _built(tmp_path: Path) -> list[Path]:
    return sorted((tmp_path / "cache" / "native").glob("*.so"))


def test_a_source_compiles_once_into_the_cache_and_computes(tmp_path: Path) -> None:
    src = _source(tmp_path / "src")
    lib = native.load_source(src)
    assert lib is not None
    a, b = np.arange(5.0), np.linspace(-1.0, 2.0, 5)
    assert _dot(lib, a, b) == pytest.approx(float(a @ b), rel=1e-15)
    (built,) = _built(tmp_path)
    stamp = built.stat().st_mtime_ns
    (st,) = native.status()
    assert st.loaded and st.path == built and "compiled" in st.format()
    native.forget()
    assert native.load_source(src) is not None  # a new process: loaded, not rebuilt
    assert _built(tmp_path) == [built] and built.stat().st_mtime_ns == stamp


def test_an_edited_source_or_header_builds_anew(tmp_path: Path) -> None:
    src = _source(tmp_path / "src")
    native.load_source(src)
    native.forget()
    src.write_text(DOT.replace("s += a[i] * b[i]", "s += 2.0 * a[i] * b[i]"))
    lib = native.load_source(src)
    assert lib is not None and len(_built(tmp_path)) == 2
    a = np.ones(3)
    assert _dot(lib, a, a) == 6.0  # the edited code runs, never the stale library
    native.forget()
    (src.parent / "common.h").write_text("/* a header beside the source */\n")
    native.load_source(src)
    assert len(_built(tmp_path)) == 3


def test_off_mode_never_compiles(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(native.ENV_MODE, "0")
    assert native.load_source(_source(tmp_path / "src")) is None
    (st,) = native.status()
    assert not st.loaded and native.ENV_MODE in st.reason and "numpy path" in st.format()
    assert _built(tmp_path) == []


def test_no_compiler_falls_back_in_auto_and_is_an_error_when_required(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("CC", "/nonexistent/bin/cc-for-test")
    src = _source(tmp_path / "src")
    assert native.load_source(src) is None
    (st,) = native.status()
    assert "no C compiler" in st.reason and "cc-for-test" in st.reason and "CC" in st.reason
    native.forget()
    monkeypatch.setenv(native.ENV_MODE, "require")
    with pytest.raises(native.NativeError, match="dotk is required but unavailable: no C compiler"):
        native.load_source(src)


def test_a_source_that_does_not_compile_says_where(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    src = _source(tmp_path / "src", "double broken( {\n", name="broken")
    assert native.load_source(src) is None
    (st,) = native.status()
    assert "broken.c did not compile" in st.reason and "broken.c:1" in st.reason
    assert _built(tmp_path) == [] and not list((tmp_path / "cache" / "native").glob(".*tmp"))
    native.forget()
    monkeypatch.setenv(native.ENV_MODE, "require")
    with pytest.raises(native.NativeError, match=r"broken\.c did not compile"):
        native.load_source(src)


def test_an_unwritable_cache_builds_for_this_process(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the cache folder would go")
    monkeypatch.setenv(ENV_DIR, str(blocker))
    lib = native.load_source(_source(tmp_path / "src"))
    assert lib is not None
    (st,) = native.status()
    assert st.path is not None and not str(st.path).startswith(str(blocker))
    assert os.path.isfile(st.path)


def test_address_refuses_what_a_kernel_cannot_read() -> None:
    a = np.zeros((3, 4))
    assert native.address(a) == a.ctypes.data
    with pytest.raises(ValueError, match="C-contiguous float64"):
        native.address(a[:, ::2])
    with pytest.raises(ValueError, match="C-contiguous float64"):
        native.address(a.astype(np.float32))
    assert native.address(np.zeros(3, np.int32), np.int32) > 0


def test_ci_requires_the_compiled_path() -> None:
    """Under CI=true the suite runs with VKCTASK_NATIVE=require (tests/conftest.py), so no
    kernel test silently takes the numpy path."""
    if not os.environ.get("CI"):
        pytest.skip("outside CI the default mode applies")
    assert SUITE_MODE == "require"


def test_vkc_version_native_says_what_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from typer.testing import CliRunner

    import vkctask.cli.commands  # noqa: F401  (registers the commands)
    from vkctask.cli import app

    monkeypatch.setattr(native, "SOURCE_DIR", tmp_path / "src")
    _source(tmp_path / "src")
    _source(tmp_path / "src", "int nope( {\n", name="nope")
    result = CliRunner().invoke(app, ["version", "--native"])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[1].startswith("native kernel dotk: compiled (") and "native" in lines[1]
    assert lines[2].startswith("native kernel nope: numpy path (nope.c did not compile")


def test_numpy_path_holds_the_kernels_it_names_and_nests(monkeypatch: pytest.MonkeyPatch) -> None:
    """The one switch the bindings ask (``native.enabled``): a ``numpy_path`` block holds the
    kernels it names (every kernel without names), blocks nest, and ``VKCTASK_NATIVE=0``
    turns every kernel off with its own reason."""
    assert native.enabled("rows") and native.enabled("kin") and not native.held("rows")
    with native.numpy_path("rows"):
        assert not native.enabled("rows") and native.held("rows")
        assert native.enabled("kin")
        with native.numpy_path():
            assert not native.enabled("kin") and not native.enabled("qp")
            with native.numpy_path("rows"):
                assert not native.enabled("rows")
            assert not native.enabled("rows")
        assert native.enabled("kin") and not native.enabled("rows")
        assert "numpy_path" in str(native.off_reason("rows"))
    assert native.enabled("rows") and native.off_reason("rows") is None
    monkeypatch.setenv(native.ENV_MODE, "0")
    assert not native.enabled("kin") and native.off_reason("kin") == f"{native.ENV_MODE}=0"
    assert not native.held("kin")


def test_a_numpy_path_block_is_left_as_it_was_after_an_error() -> None:
    with pytest.raises(RuntimeError), native.numpy_path("qp"):
        assert not native.enabled("qp")
        raise RuntimeError("boom")
    assert native.enabled("qp") and not native.held("qp")


def test_bind_declares_a_kernels_prototypes_once_and_asks_the_switch_every_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``native.bind`` is every binding module's one way to its kernel: the prototypes set
    on the first call, the library itself on every later one, ``None`` whenever the switch
    (``VKCTASK_NATIVE``, a ``numpy_path``) says numpy, and no compiler is a fallback or,
    required, an error."""
    args = (ctypes.c_void_p, ctypes.c_double, ctypes.c_int64)
    protos: dict[str, native.Prototype] = {"integrate_run": (ctypes.c_int64, args)}
    lib = native.bind("integrate", protos)
    assert lib is not None
    fn = lib.integrate_run
    assert fn.restype is ctypes.c_int64 and tuple(fn.argtypes) == args
    assert native.bind("integrate", {"integrate_run": (None, ())}) is lib  # bound once
    assert lib.integrate_run.restype is ctypes.c_int64 and tuple(fn.argtypes) == args
    with native.numpy_path("integrate"):
        assert native.bind("integrate", protos) is None
    monkeypatch.setenv(native.ENV_MODE, "0")
    assert native.bind("integrate", protos) is None
    monkeypatch.delenv(native.ENV_MODE)
    assert native.bind("integrate", protos) is lib
    native.forget()  # a new process: bound again, the prototypes set on the new library
    again = native.bind("integrate", {"integrate_run": (None, args)})
    assert again is not None and again.integrate_run.restype is None
    native.forget()
    monkeypatch.setenv("CC", "/nonexistent/bin/cc-for-test")
    assert native.bind("integrate", protos) is None
    monkeypatch.setenv(native.ENV_MODE, "require")
    with pytest.raises(native.NativeError, match="integrate is required but unavailable"):
        native.bind("integrate", protos)
