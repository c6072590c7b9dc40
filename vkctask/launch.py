"""The ``vkc`` entry point: Ctrl-C is handled from the first moment, before anything heavy loads.

Python's default turns SIGINT into a ``KeyboardInterrupt`` wherever the main thread happens to
be: inside an import (where some libraries swallow it, or turn it into another exception),
inside a write to the log. So this module, which imports nothing but the standard library,
installs its own handler *before* the CLI and its dependencies are imported, with two modes:

* **immediate** (the default): nothing needs finishing, so print ``interrupted`` and exit 130
  at once, whatever is being imported or computed;
* **deferred** (from the moment a run is about to open its log, see
  :class:`vkctask.sim.runner.StopRequest`): record the request; the runner stops after the
  current tick and finalizes the log, and the CLI prints one line and exits 130;
* **raising** (:meth:`Interrupt.raising`, around code that handles ``KeyboardInterrupt``
  itself, such as a study shutting down its workers): Python's own behaviour.

A SIGINT that the parent process ignores (a background job of a non-interactive shell) stays
ignored, as it would without vkctask.

The end of the process: a command that has finished everything it opened (``vkc run`` once
its log is finalized and its writer process ended) says so (:meth:`Finish.allow`, on
:data:`FINISH`), and :func:`main` then ends the process at once after its output is out
(:func:`finish`): the ``atexit`` handlers run and stdout and stderr are flushed, as at any
exit, but the interpreter's teardown (every module's and object's cleanup: 40-60 ms after a
run, measured by ``benchmarks/bench_run.py``) is skipped, as the writer process already does
(:mod:`vkctask.log.offload`). The exit status and the output are the same either way
(``tests/test_cli_exit.py``). Any other command, or a process that still has a non-daemon
thread running, ends as Python ends it.

The start of the process: Python's cyclic garbage collector is paused while ``vkc`` imports
and builds (:data:`STARTUP_GC`). A start-up allocates ~100 000 objects that live as long as
the process (modules, classes, functions, the controller), and the collector's runs over them
find next to nothing (23 objects in pr2_fig5's one full collection) but cost the first tick
~50-80 ms (a full collection before it, ~50 ms on this machine, and the younger generations'
runs during the imports; ``benchmarks/bench_run.py``). The collector resumes with everything
alive then frozen (:func:`gc.freeze`: never traversed again, as after a fork), once the CLI is
imported, or for ``vkc run`` once the run is about to open its log (:class:`RunStop`).
"""

from __future__ import annotations

import atexit
import gc
import importlib
import os
import signal
import sys
import threading
import types
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from types import FrameType
from typing import Any

EXIT_INTERRUPTED = 130


class Interrupt:
    """The process's Ctrl-C state (one per process: :data:`INTERRUPT`)."""

    def __init__(self) -> None:
        self._requested = False
        self._deferred = False
        self._raising = False
        self.installed = False

    def install(self) -> bool:
        """Take over SIGINT unless it is ignored; returns whether the handler is installed."""
        if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
            return False
        signal.signal(signal.SIGINT, self._handle)
        self.installed = True
        return True

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self._requested = True
        if self._raising:
            raise KeyboardInterrupt
        if not self._deferred:
            exit_interrupted()

    # -- the StopRequest protocol of the runner --------------------------------------------

    def begin(self) -> None:
        """A run is opening its log: from now on a Ctrl-C only asks it to stop."""
        self._deferred = True

    def requested(self) -> bool:
        """Whether Ctrl-C was pressed."""
        return self._requested

    @contextmanager
    def raising(self) -> Iterator[None]:
        """Within: Ctrl-C raises ``KeyboardInterrupt``, for code that cleans up on it."""
        self._raising = True
        try:
            yield
        finally:
            self._raising = False

    @contextmanager
    def run_scope(self) -> Iterator[Interrupt]:
        """The span of one run: immediate until :meth:`begin`, immediate again afterwards."""
        try:
            yield self
        finally:
            self._deferred = False


def exit_interrupted(message: str = "interrupted") -> None:
    """Flush what was printed, print ``message`` as one line on stderr, exit 130 at once."""
    for stream in (sys.stdout, sys.stderr):
        with suppress(Exception):  # a flush interrupted mid-write may refuse; go on
            stream.flush()
    try:
        os.write(2, (message + "\n").encode())
    finally:
        os._exit(EXIT_INTERRUPTED)


#: The process's interrupt state, installed by :func:`main`.
INTERRUPT = Interrupt()


#: Environment set for the ``vkc`` process before numpy loads, unless the user set it already.
#: vkctask's linear algebra is on matrices of 6 × n (n < 30): OpenBLAS's thread pool only adds
#: wake-ups, and starting it costs CPU time that a run's first tick then waits for (measured
#: by ``benchmarks/bench_run.py``). A study's worker processes inherit it, which is what
#: processes running side by side want too.
SINGLE_THREADED_BLAS = {"OPENBLAS_NUM_THREADS": "1"}

#: pydantic looks for plugins (validation hooks such as tracing) in every installed
#: distribution's entry points when the first model class is built: a scan of every package's
#: metadata (~130 here) that the first tick waited for. vkctask's spec models use no plugin.
#: Set before the CLI imports pydantic, unless the user set it (an empty value keeps plugins).
NO_PYDANTIC_PLUGINS = {"PYDANTIC_DISABLE_PLUGINS": "__all__"}

#: pydantic's plugin loader, the module its validators ask for their plugins.
PLUGIN_LOADER = "pydantic.plugin._loader"


class _NoPluginLoader(types.ModuleType):
    """Stands in for pydantic's plugin loader (:data:`PLUGIN_LOADER`) while plugins are
    disabled (:data:`NO_PYDANTIC_PLUGINS`, or the user's own setting that disables them all).

    With plugins disabled, pydantic's ``get_plugins()`` returns none at once, but its module
    imports :mod:`importlib.metadata` (and with it :mod:`email`, ~15 ms of a run's start-up,
    measured) only to be able to scan the installed packages' entry points, which it then never
    does. This module's ``get_plugins()`` returns none too while the setting disables them;
    anything else (the setting changed, another name of the module) loads pydantic's own module
    in its place and answers from it.
    """

    def get_plugins(self) -> tuple[()] | Any:
        if os.environ.get("PYDANTIC_DISABLE_PLUGINS") in _PLUGINS_OFF:
            return ()
        return self._real().get_plugins()

    def _real(self) -> types.ModuleType:
        if sys.modules.get(PLUGIN_LOADER) is self:
            del sys.modules[PLUGIN_LOADER]
        return importlib.import_module(PLUGIN_LOADER)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self._real(), name)


#: The values of ``PYDANTIC_DISABLE_PLUGINS`` that disable every plugin (pydantic's own test).
_PLUGINS_OFF = ("__all__", "1", "true")


def skip_plugin_loader() -> None:
    """Put :class:`_NoPluginLoader` in place of pydantic's plugin loader, if plugins are all
    disabled and the loader is not imported yet.
    """
    if os.environ.get("PYDANTIC_DISABLE_PLUGINS") in _PLUGINS_OFF:
        sys.modules.setdefault(PLUGIN_LOADER, _NoPluginLoader(PLUGIN_LOADER))


class Finish:
    """Whether the command that ran may end the process at once (one per process:
    :data:`FINISH`).
    """

    def __init__(self) -> None:
        self.allowed = False

    def allow(self) -> None:
        """The command has closed everything it opened (files finalized, child processes
        ended): nothing is left for the interpreter's teardown but memory.
        """
        self.allowed = True


#: The process's end, allowed by a command that finished cleanly (see the module doc).
FINISH = Finish()


class StartupGC:
    """The cyclic garbage collector paused over the process's start-up (one per process:
    :data:`STARTUP_GC`; see the module doc).
    """

    def __init__(self) -> None:
        self.paused = False

    def pause(self) -> None:
        """Pause the collector (if it runs; a collector the caller disabled stays disabled)."""
        if gc.isenabled():
            gc.disable()
            self.paused = True

    def resume(self) -> None:
        """Freeze every object alive now (:func:`gc.freeze`: later collections skip them) and
        resume the collector, if :meth:`pause` paused it (idempotent).
        """
        if self.paused:
            self.paused = False
            gc.freeze()
            gc.enable()


#: The process's start-up collector pause, begun by :func:`run`.
STARTUP_GC = StartupGC()


class RunStop:
    """The :class:`~vkctask.sim.runner.StopRequest` ``vkc run`` hands the runner: Ctrl-C
    through :data:`INTERRUPT` (when its handler is installed), and the end of the start-up's
    collector pause (:data:`STARTUP_GC`) once the run is about to open its log, its controllers
    built: the first tick waits for no collection of what the start-up made.
    """

    def __init__(self, interrupt: Interrupt) -> None:
        self.interrupt = interrupt

    def begin(self) -> None:
        """The run opens its log (the runner calls this just before its first tick)."""
        STARTUP_GC.resume()
        if self.interrupt.installed:
            self.interrupt.begin()

    def requested(self) -> bool:
        """Whether Ctrl-C was pressed (never, without the handler: Python's own
        ``KeyboardInterrupt`` stops the run then).
        """
        return self.interrupt.installed and self.interrupt.requested()


def exit_status(code: object) -> int:
    """The process's exit status for ``SystemExit(code)``, as Python computes it: ``None`` 0, an
    integer itself, anything else 1 (after printing it on stderr, as Python does).
    """
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    with suppress(Exception):
        print(code, file=sys.stderr)
    return 1


def finish(code: object) -> None:
    """End the process with ``SystemExit(code)``'s status: at once (:func:`os._exit`, after the
    ``atexit`` handlers and a flush of stdout and stderr) if the command allowed it
    (:data:`FINISH`) and no other non-daemon thread runs; else by raising ``SystemExit(code)``,
    Python's own exit.
    """
    others = [t for t in threading.enumerate() if t is not threading.main_thread()]
    if not FINISH.allowed or any(not t.daemon for t in others):
        raise SystemExit(code)
    status = exit_status(code)
    atexit._run_exitfuncs()  # what Python runs at exit (they print their own errors)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # e.g. a closed pipe: Python's exit status for a failed flush
            status = 120
    os._exit(status)


def run() -> None:
    """``vkc`` up to the end of its command: install the Ctrl-C handler, then import and run
    the CLI (which ends with ``SystemExit``, as a typer application does). For callers that go
    on after the command (tests, benchmarks); the ``vkc`` command is :func:`main`.
    """
    STARTUP_GC.pause()  # until the CLI is imported, or a run's first tick (module doc)
    INTERRUPT.install()
    for key, value in {**SINGLE_THREADED_BLAS, **NO_PYDANTIC_PLUGINS}.items():
        os.environ.setdefault(key, value)
    skip_plugin_loader()
    # `vkc run`'s log writer process: forked by the run once its imports are done, where it
    # can be (vkctask.log_child.forks: it inherits them); else a fresh interpreter started
    # now, whose imports run beside the CLI's (the run takes it when it opens its log)
    from vkctask import log_child

    if log_child.wanted(sys.argv[1:]) and not log_child.forks():
        log_child.prestart(log_child.RUN_PRELOAD)
    from vkctask.cli import main as cli_main

    if not _names_run(sys.argv[1:]):  # a run resumes it at its first tick (RunStop)
        STARTUP_GC.resume()
    cli_main()


def _names_run(argv: list[str]) -> bool:
    """Whether a ``vkc`` command line names the ``run`` command."""
    words = [a for a in argv if not a.startswith("-")]
    return bool(words) and words[0] == "run"


def main() -> None:
    """``vkc``: :func:`run`, then :func:`finish` (at once, if the command allowed it)."""
    try:
        run()
    except SystemExit as exc:
        finish(exc.code)
    else:
        finish(None)
