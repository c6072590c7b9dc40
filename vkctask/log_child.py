"""The log writer's child process, started with the standard library alone, so that ``vkc run``
can start it before anything heavy is imported (:func:`prestart`, called by
:mod:`vkctask.launch`).

A run's writer process (:class:`vkctask.log.offload.LogProcess`, ``vkc run``'s
:class:`~vkctask.sim.block_process.RunLog`) spends its first ~0.4 s importing numpy, the spec
models and the controller's modules before it can write a block. Started when the run starts
(after the run's own imports), the writer then begins a few hundred ticks behind the loop, and
the end of the run waits for it to catch up. Started at launch instead, its imports run on the
second core beside the run's own, and it is ready when the first blocks come.

:func:`spawn` starts a child (a fresh interpreter running
:func:`vkctask.log.offload._child_main`) and sends it the caller's ``sys.path`` and the modules
to import at once; :func:`prestart` keeps one such child for the next
:class:`~vkctask.log.offload.LogProcess` with the same modules (:func:`take`). A kept child
that is never taken ends by itself when this process ends (it reads the end of its pipe, and
writes no file).

A run's writer on Linux is not a fresh interpreter but a fork of the run's own process
(:func:`prefork`, called by :meth:`vkctask.sim.block_process.RunLog.start` once the run's
imports are done, before it builds its controllers): it inherits every module the run has
imported (numpy, pydantic, the spec models, the controller's and the block writer's modules),
so it imports only what the run does not (the file's records, its compressor, the claims'
decoders: :data:`RUN_PRELOAD`), ~0.3 s less CPU than a fresh interpreter's imports, and none
of it beside the run's own imports on the other core (measured, ``benchmarks/bench_run.py``:
at load 3.5, first tick 0.88 -> 0.53 s, end to end 1.80 -> 1.52 s, the writer's CPU 1.01 ->
0.67 s, medians of 6 interleaved runs). A fork is made only where it is safe: Linux, and no
other Python thread running (else a fresh interpreter is spawned, as before), and not with
``VKC_LOG_FORK=0``. So ``vkc run`` starts no writer at launch where the run will fork one
(:func:`forks`). The forked writer keeps only its own pipes and the standard streams (stdin
and stdout on ``/dev/null``, as a spawned one's), is in its own process group, and from then
on is the same writer (:func:`vkctask.log.offload._child_main`), ending with ``os._exit``.

Either way the writer shares memory with its caller (:class:`Arena`, made before the writer
starts: inherited by a fork, passed as a descriptor to a fresh interpreter), into which the
caller writes the rows it hands over (:meth:`vkctask.log.offload.LogProcess.part_rows`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported once the child is started (the import takes ~30 ms)
    from multiprocessing.connection import Connection

#: The writer process's command line after the interpreter (``python -c``): no ``__main__``
#: of the caller is re-imported (multiprocessing's ``spawn`` would run an unguarded script's
#: top level again), and the child's process group is its own, so a terminal's Ctrl-C reaches
#: only the caller, which decides when the log ends.
CHILD = (
    "import sys; from vkctask.log.offload import _child_main; _child_main(*map(int, sys.argv[1:4]))"
)

#: Bytes the command pipe holds (Linux raises a pipe to at most ``/proc/sys/fs/pipe-max-size``,
#: 1 MiB by default): a block of rows fits while the writer is busy.
PIPE_BYTES = 1 << 20

#: The modules a run's writer imports at once (:meth:`vkctask.sim.block_process.RunLog.start`):
#: everything it needs before its first block (its controllers, the scene, the block writer,
#: the file's records and compressor, the claims' series tap with its decoders, DAQP's module
#: that its stages bind, the scene's XML parser and packaged schema reader), so that between
#: the run's ``open`` and its first block the writer imports nothing (its setup: 51-81 -> 35-65
#: ms, measured at load 4), while before the ``open`` it waits anyway.
RUN_PRELOAD = (
    "vkctask.sim.block_process",
    "vkctask.log.mcap_file",
    "vkctask.expect.series",
    "vkctask.expect.fast",
    "zstandard",
    "daqp",
    "xml.etree.ElementTree",
    "importlib.resources",
    "base64",
)

#: The environment variable of :func:`vkctask.sim.runner.use_log_process` (``0``/``1``).
LOG_PROCESS_ENV = "VKC_LOG_PROCESS"

#: ``VKC_LOG_FORK=0``: a run's writer is a fresh interpreter (started at launch by ``vkc run``)
#: even where it could be forked (:func:`forks`).
FORK_ENV = "VKC_LOG_FORK"

#: Bytes of the memory a run shares with its writer (:class:`Arena`): the rows of the parts
#: handed over but not yet read by the writer (a run further ahead of its writer waits for
#: it). Mapped, not allocated: only the pages a part was written to become resident (the
#: lowest free bytes are used first), but those stay resident in both processes, so this
#: bounds what a run's memory grows by (bench_memory's 600 s pr2_fig5 run, whose writer falls
#: behind: 16 MiB filled it, +16 MiB in the run's RSS and +10 in the writer's, against the
#: inbox it replaced; 4 MiB is ~27 parts of that run's 150 kB, ~7 simulated seconds ahead).
ARENA_BYTES = 4 << 20


class Arena:
    """Memory shared by a run and its writer process, made before the writer starts: an
    anonymous shared mapping that a forked writer inherits, or, for a fresh interpreter, a
    file without a name (``memfd_create`` on Linux, else an unlinked temporary file) whose
    descriptor the writer is given (:attr:`fd`, closed here once it is started). Nothing of it
    outlives the two processes, however they end: no name in ``/dev/shm`` or anywhere else.
    The caller's side of its use is :meth:`vkctask.log.offload.LogProcess.part_rows`.
    """

    def __init__(self, size: int | None = None, *, fd: bool = False) -> None:
        import mmap

        size = ARENA_BYTES if size is None else size
        self.size = size
        self.fd: int | None = None
        if not fd:
            self.map = mmap.mmap(-1, size)  # MAP_SHARED | MAP_ANONYMOUS
            return
        if hasattr(os, "memfd_create"):
            self.fd = os.memfd_create("vkctask-log")
        else:  # pragma: no cover - off Linux
            import tempfile

            with tempfile.TemporaryFile() as f:  # unlinked at once
                self.fd = os.dup(f.fileno())
        try:
            os.ftruncate(self.fd, size)
            self.map = mmap.mmap(self.fd, size)
        except BaseException:
            os.close(self.fd)
            raise

    def started(self) -> None:
        """The writer has its own copy of the descriptor (or none is needed): close this one."""
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


#: The arena a forked writer inherited (:func:`_forked_writer`), for
#: :func:`vkctask.log.offload._child_main`; ``None`` in any other process.
inherited: Arena | None = None

#: glibc's ``mallopt`` parameter of the threshold :func:`spawn` sets by environment
#: (``MALLOC_MMAP_THRESHOLD_``), which a forked writer sets by call.
_M_MMAP_THRESHOLD = -3
#: Bytes above which a writer's allocations are mmapped (see :func:`spawn`).
MMAP_THRESHOLD = 128 * 1024


class Child:
    """A started writer process: the process, the command pipe's writing end and the reply
    pipe's reading end (as :class:`~multiprocessing.connection.Connection`), and the modules
    it was told to import.
    """

    __slots__ = ("arena", "out", "preload", "proc", "replies")

    def __init__(
        self,
        proc: subprocess.Popen[bytes] | Forked,
        out: Connection,
        replies: Connection,
        preload: tuple[str, ...],
        arena: Arena | None = None,
    ) -> None:
        self.proc = proc
        self.out = out
        self.replies = replies
        self.preload = preload
        #: The memory it shares with this process (``None``: none could be made).
        self.arena = arena


def _grow_pipe(fd: int) -> None:
    try:
        import fcntl

        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), PIPE_BYTES)
    except (ImportError, OSError):  # not Linux, or above the system's limit: the default
        pass


def spawn(preload: Sequence[str] = ()) -> Child:
    """Start a writer process and send it this process's ``sys.path`` and ``preload`` (the
    modules it imports at once). Raises ``OSError`` if the process cannot be started.
    """
    try:
        arena: Arena | None = Arena(fd=True)
    except (OSError, ValueError):  # no shared memory here: the parts go through the pipe
        arena = None
    fds = () if arena is None or arena.fd is None else (arena.fd,)
    cmd_r, cmd_w = os.pipe()
    reply_r, reply_w = os.pipe()
    _grow_pipe(cmd_w)
    env = dict(os.environ)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices; the caller has the core
    # glibc: a block's arrays (~0.5 MB) always mmapped, so freed ones go back to the system
    # (by default the threshold rises to the largest freed size, and they stay in the heap:
    # ~10 MiB more at the end of a 600 s pr2_fig5 run, bench_memory)
    env.setdefault("MALLOC_MMAP_THRESHOLD_", str(MMAP_THRESHOLD))
    try:
        proc = subprocess.Popen(
            [sys.executable, "-c", CHILD, str(cmd_r), str(reply_w), *map(str, fds)],
            pass_fds=(cmd_r, reply_w, *fds),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            env=env,
            process_group=0,
        )
    except OSError:
        for fd in (cmd_r, cmd_w, reply_r, reply_w, *fds):
            os.close(fd)
        raise
    os.close(cmd_r)
    os.close(reply_w)
    if arena is not None:
        arena.started()
    import pickle
    from multiprocessing.connection import Connection

    out = Connection(cmd_w, readable=False)
    replies = Connection(reply_r, writable=False)
    out.send_bytes(pickle.dumps((list(sys.path), list(preload))))
    return Child(proc, out, replies, tuple(preload), arena)


#: The child :func:`prestart` started, until :func:`take` hands it over.
_kept: Child | None = None


def prestart(preload: Sequence[str]) -> bool:
    """Start a writer process now, for the next :class:`~vkctask.log.offload.LogProcess` of
    ``preload`` (:func:`take`); returns whether one was started (never raises: a child that
    cannot be started is started again, or fails, where it is needed).
    """
    global _kept
    if _kept is not None:
        return True
    try:
        _kept = spawn(preload)
    except OSError:
        return False
    return True


class Forked:
    """A forked writer process, through the part of :class:`subprocess.Popen`'s interface the
    log uses (``pid``, ``returncode``, :meth:`poll`, :meth:`wait`, :meth:`kill`).
    """

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.returncode: int | None = None

    def poll(self) -> int | None:
        """The exit status (as ``Popen``'s: negative for a signal), or ``None`` while it runs."""
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the end; ``subprocess.TimeoutExpired`` after ``timeout`` seconds."""
        if timeout is None:
            while self.returncode is None:
                _, status = os.waitpid(self.pid, 0)
                self.returncode = os.waitstatus_to_exitcode(status)
            return self.returncode
        end = time.monotonic() + timeout
        while self.poll() is None:
            if time.monotonic() > end:
                raise subprocess.TimeoutExpired(f"log writer {self.pid}", timeout)
            time.sleep(0.0005)
        assert self.returncode is not None
        return self.returncode

    def kill(self) -> None:
        """SIGKILL, unless it has ended."""
        if self.poll() is None:
            os.kill(self.pid, signal.SIGKILL)


def forks() -> bool:
    """Whether a run's writer is forked from the run (:func:`prefork`) on this system, unless
    another thread runs then: Linux, and not ``VKC_LOG_FORK=0``.
    """
    return (
        sys.platform.startswith("linux")
        and hasattr(os, "fork")
        and os.environ.get(FORK_ENV, "").strip().lower() not in ("0", "false", "no", "off")
    )


def prefork(preload: Sequence[str], main: Callable[[int, int], None]) -> bool:
    """Fork a writer now, for the next :class:`~vkctask.log.offload.LogProcess` of
    ``preload`` (:func:`take`), if :func:`forks` and this process runs no other thread;
    returns whether one is kept (one started at launch, or forked now). ``main`` is the
    writer's main (:func:`vkctask.log.offload._child_main`, which the caller passes: this
    module imports nothing of vkctask), called in the child with its two pipe descriptors.
    Never raises: a child that cannot be forked is spawned where it is needed.
    """
    global _kept
    if _kept is not None:
        return True
    if not forks() or threading.active_count() > 1:
        return False
    try:
        _kept = _fork(preload, main)
    except OSError:
        return False
    return True


def _fork(preload: Sequence[str], main: Callable[[int, int], None]) -> Child:
    """Fork a writer (see the module doc); in the child, never returns."""
    import pickle
    from multiprocessing.connection import Connection

    try:
        arena: Arena | None = Arena()  # before the fork: the writer inherits the mapping
    except (OSError, ValueError):  # no shared memory here: the parts go through the pipe
        arena = None
    cmd_r, cmd_w = os.pipe()
    reply_r, reply_w = os.pipe()
    _grow_pipe(cmd_w)
    for stream in (sys.stdout, sys.stderr):  # nothing buffered is written twice
        with contextlib.suppress(Exception):
            stream.flush()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the writer (covered in its own process)
        code = 1
        try:
            _forked_writer(cmd_r, reply_w, main, arena)
            code = 0
        finally:
            os._exit(code)
    with contextlib.suppress(OSError):  # in its own group before any Ctrl-C can reach it
        os.setpgid(pid, pid)
    os.close(cmd_r)
    os.close(reply_w)
    out = Connection(cmd_w, readable=False)
    replies = Connection(reply_r, writable=False)
    out.send_bytes(pickle.dumps((list(sys.path), list(preload))))
    return Child(Forked(pid), out, replies, tuple(preload), arena)


def _forked_writer(  # pragma: no cover - in the child
    cmd_r: int, reply_w: int, main: Callable[[int, int], None], arena: Arena | None = None
) -> None:
    """The forked writer: set up as a spawned one is (``arena``: the mapping it inherited, kept
    as :data:`inherited`), then the writer's main.
    """
    global inherited
    inherited = arena
    os.setpgid(0, 0)  # a terminal's Ctrl-C reaches only the run
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # only its own pipes and the standard streams: a pipe of the run's that it held open
    # would not end when the run closes it (another writer's, a test's)
    low, high = sorted((cmd_r, reply_w))
    os.closerange(3, low)
    os.closerange(low + 1, high)
    os.closerange(high + 1, 1 << 20)
    null = os.open(os.devnull, os.O_RDWR)
    os.dup2(null, 0)
    os.dup2(null, 1)
    os.close(null)
    if "MALLOC_MMAP_THRESHOLD_" not in os.environ:  # what spawn() sets by environment
        with contextlib.suppress(Exception):
            import ctypes

            ctypes.CDLL(None).mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
    import gc

    gc.enable()  # as in a fresh interpreter: the writer pauses it over its setup, then runs it
    main(cmd_r, reply_w)


def take(preload: Sequence[str]) -> Child | None:
    """The child :func:`prestart` started for ``preload`` (once), if it is still running."""
    global _kept
    child = _kept
    if child is None or child.preload != tuple(preload):
        return None
    _kept = None
    if child.proc.poll() is not None:  # it ended (killed?): start another one
        child.out.close()
        child.replies.close()
        return None
    return child


def log_process_env() -> bool | None:
    """What :data:`LOG_PROCESS_ENV` asks for: ``True``, ``False``, or ``None`` (unset or not a
    value it takes; :func:`vkctask.sim.runner.use_log_process` raises on the latter).
    """
    env = os.environ.get(LOG_PROCESS_ENV, "").strip().lower()
    if env in ("0", "false", "no", "off"):
        return False
    if env in ("1", "true", "yes", "on"):
        return True
    return None


def wanted(argv: Sequence[str]) -> bool:
    """Whether a ``vkc`` command line (``argv`` after the program) will most likely write a
    run's log in a writer process: ``vkc run`` (not its ``--help``), unless
    :data:`LOG_PROCESS_ENV` says no or this process may use only one core (the rules of
    :func:`vkctask.sim.runner.use_log_process` that are known before the spec is read).
    """
    words = [a for a in argv if not a.startswith("-")]
    if not words or words[0] != "run" or "--help" in argv or "-h" in argv:
        return False
    env = log_process_env()
    if env is not None:
        return env
    if os.environ.get(LOG_PROCESS_ENV, "").strip():
        return False  # not a value the runner takes: it will say so
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (cores or 1) >= 2
