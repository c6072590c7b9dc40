"""A log written off the caller's thread: the :class:`~vkctask.log.LogWriter` lives in a child
process (:class:`LogProcess`) or a thread (:class:`LogThread`), and the caller only hands it
commands.

Why a process first: encoding a block of messages is Python work that holds the GIL. A writer
*thread* doing it competes with the caller's loop for the interpreter, and CPython hands the
GIL to a waiting thread only every ``sys.getswitchinterval()`` (5 ms by default, a whole tick
at 200 Hz), so a 200 Hz loop sees late ticks while a block is encoded
(``benchmarks/bench_log_offload.py`` measures both). A child process has its own interpreter:
the caller pays one pickle and one pipe write per command, and the encoding, the compression
and the file writes run on the other core.

Commands go through a pipe in order; the child applies them to its ``LogWriter`` one by one.
The child's one thread reads the pipe itself, whenever it is done with what it has, so a
command sent while it is busy wakes nobody (a thread that read each command as it came woke on
every send and took a core from the caller's loop each time: one preemption per part of ``vkc
run``, measured). A block's rows need not go through the pipe at all: an array the caller
writes into the memory it shares with the child (:meth:`LogProcess.part_rows`, a
:class:`vkctask.log_child.Arena` made before the child starts) is pickled by reference, and
the child copies it out when it reads the command and releases it; the caller waits only when
all of that memory is in parts the child has not read yet (back pressure).
``setup`` (a picklable callable, e.g. a top-level function or a ``functools.partial`` of one)
is called in the child with the open ``LogWriter`` and returns the handler of
:meth:`LogProcess.submit` payloads: this is how a block logger's encoding
(:class:`vkctask.sim.block_process.OffloadedRecorder`, and ``vkc run``'s
:class:`~vkctask.sim.block_process.RunLog`) runs in the child; what the handler's ``result()``
gives at the end comes back from :meth:`LogProcess.close`. An error in the child is kept and
raised as :class:`~vkctask.errors.LogError` by the next :meth:`~LogProcess.submit`,
:meth:`~LogProcess.sync` or by :meth:`~LogProcess.close`; the child then ignores further
commands and still finalizes the file.

The child is a fresh interpreter started with ``python -c`` (not multiprocessing's spawn,
which would re-run an unguarded script's top level), given the caller's ``sys.path`` first.

Once the file is finalized and the reply sent, the child ends with ``os._exit``: nothing of
its interpreter's teardown is left for the caller's :meth:`LogProcess.close` to wait for.

Crash safety: the child ignores Ctrl-C and runs in its own process group (the caller decides
when to close). If the caller dies
(even by SIGKILL), the child reads the end of the pipe, applies what it received (the shared
memory stays mapped in the child: a part handed over is read from it as usual) and finalizes
the log, so nothing handed over is lost. If the child itself is killed, the file keeps its
complete chunks, as a killed ``vkc run`` does. The shared memory has no name anywhere: it ends
with the two processes, however they end.
"""

from __future__ import annotations

import bisect
import collections
import contextlib
import copyreg
import gc
import importlib
import io
import mmap
import os
import pickle
import queue
import signal
import subprocess
import sys
import threading
import traceback
from collections.abc import Callable, Mapping, Sequence
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from vkctask import log_child
from vkctask.errors import LogError
from vkctask.log.writer import LogWriter

#: ``setup(log)`` → the handler of :meth:`LogProcess.submit` payloads (``None``: no handler).
Setup = Callable[[LogWriter], Callable[[Any], None]]


def _apply(log: LogWriter, handler: Callable[[Any], None] | None, cmd: tuple[Any, ...]) -> None:
    op = cmd[0]
    if op == "write":
        log.write(cmd[1], cmd[2], cmd[3])
    elif op == "encoded":
        log.write_encoded(cmd[1], cmd[2], cmd[3])
    elif op == "submit":
        if handler is None:
            raise LogError("submit: this log has no setup handler")
        handler(cmd[1])
    elif op == "register":
        log.register(cmd[1], cmd[2], cmd[3])
    elif op == "metadata":
        log.add_metadata(cmd[1], cmd[2])
    elif op == "attachment":
        log.add_attachment(cmd[1], cmd[2], cmd[3])
    elif op == "flush":
        log.flush()
    else:  # pragma: no cover - the senders below are the only ones
        raise LogError(f"unknown log command {op!r}")


class _Worker:
    """The writing side: owns the ``LogWriter``, applies commands, keeps the first error."""

    def __init__(
        self,
        path: str,
        metadata: Mapping[str, object] | None,
        attachments: Mapping[str, tuple[bytes, str]] | None,
        options: dict[str, Any],
        setup: Setup | None,
    ) -> None:
        self.error: str | None = None
        self.log = LogWriter(path, metadata=metadata, attachments=attachments, **options)
        self.handler: Callable[[Any], None] | None = None
        try:
            self.log.open()
            self.handler = setup(self.log) if setup is not None else None
        except BaseException:
            self.error = traceback.format_exc()

    def apply(self, cmd: tuple[Any, ...]) -> None:
        if self.error is not None:
            return
        try:
            _apply(self.log, self.handler, cmd)
        except BaseException:
            self.error = traceback.format_exc()

    def submit_many(self, payloads: list[Any]) -> None:
        """Hand the handler several ``submit`` payloads that were waiting together: at once
        through its ``many(payloads)`` when it has one (``vkc run``'s writer,
        :class:`~vkctask.sim.block_process.RunWriter`, writes a block's parts as one), else
        one by one. The same outcome as applying them one by one, the first error kept.
        """
        if self.error is not None:
            return
        many = getattr(self.handler, "many", None)
        if many is None or len(payloads) == 1:
            for payload in payloads:
                self.apply(("submit", payload))
            return
        try:
            many(payloads)
        except BaseException:
            self.error = traceback.format_exc()

    def close(self) -> None:
        try:
            self.log.close()
        except BaseException:
            if self.error is None:
                self.error = traceback.format_exc()

    def result(self) -> Any:
        """What the handler reports at the end (its ``result()``, if it has one), else ``None``."""
        report = getattr(self.handler, "result", None)
        if report is None or self.error is not None:
            return None
        try:
            return report()
        except BaseException:
            self.error = traceback.format_exc()
            return None


#: At most this many commands waiting in the pipe are taken at once; consecutive ``submit``
#: payloads among them go to the handler together (:meth:`_Worker.submit_many`). A writer that
#: is behind thus writes its waiting parts as one (``vkc run``'s parts are a quarter of a block):
#: fewer, larger calls for the same bytes (a 20 s pr2_fig5 run's parts replayed in process:
#: 160 against 113 µs per tick, measured), while a writer that keeps up still writes each
#: part as it comes.
COALESCE = 8

#: In the writer process: the memory it shares with its caller (:class:`vkctask.log_child.Arena`,
#: as bytes), and the starts of the caller's allocations read from it since the last release.
_shared: np.ndarray | None = None
_read: list[int] = []


def _shared_rows(
    start: int, offset: int, shape: tuple[int, ...], strides: tuple[int, ...], dtype: str
) -> np.ndarray:
    """In the writer: an array the caller wrote into the memory it shares with the writer and
    handed over by reference (:meth:`LogProcess.part_rows`), copied out, so that the caller
    may write there again as soon as the writer releases it (which it does once it has read
    the command, :func:`_child_main`): the writer then holds the numbers as an unpickled array
    would be held.
    """
    assert _shared is not None, "an array in shared memory, in a writer without any"
    _read.append(start)
    return np.ndarray(shape, dtype, _shared, start + offset, strides).copy()


def _child_main(rfd: int, wfd: int, arena_fd: int = -1) -> None:
    """The writer process's main (``python -c`` of :data:`_CHILD`): commands in on ``rfd``,
    replies out on ``wfd``; the memory shared with the caller (:class:`vkctask.log_child.Arena`)
    inherited (a forked writer) or mapped from ``arena_fd`` (a fresh interpreter).
    """
    global _shared
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller decides when the log ends
    # The cyclic collector paused over the imports and the setup, and resumed with what they
    # made frozen (never traversed again), as ``vkc`` does (vkctask.launch, STARTUP_GC): their
    # collections found nothing to free, and cost the writer ~50-100 ms of CPU beside the run's
    # own start-up, and a full collection in its first blocks.
    paused = gc.isenabled()
    gc.disable()
    rconn = Connection(rfd, writable=False)
    wconn = Connection(wfd, readable=False)
    shared: mmap.mmap | None = None
    if log_child.inherited is not None:
        shared = log_child.inherited.map
    elif arena_fd >= 0:
        with contextlib.suppress(OSError, ValueError):
            shared = mmap.mmap(arena_fd, 0)
        os.close(arena_fd)
    _shared = None if shared is None else np.frombuffer(shared, np.uint8)
    # The first message: the caller's import path (so that ``setup`` callables of its modules
    # unpickle here, as multiprocessing's spawn does), then the modules to import at once.
    try:
        sys_path, preload = pickle.loads(rconn.recv_bytes())
    except (EOFError, OSError):  # the caller ended before it sent anything (Ctrl-C at launch)
        os._exit(0)
    sys.path[:] = [p for p in sys_path if p not in sys.path] + sys.path
    # The imports the writer will need, while the caller builds what it needs itself.
    preload_error: str | None = None
    for name in preload:
        try:
            importlib.import_module(name)
        except BaseException:
            preload_error = traceback.format_exc()
    worker: _Worker | None = None

    def reply(*message: Any) -> None:
        with contextlib.suppress(OSError):  # the caller may be gone: go on, then finalize
            wconn.send(message)

    def decode(data: bytes) -> tuple[Any, ...]:
        try:
            cmd: tuple[Any, ...] = pickle.loads(data)
        except BaseException:  # a command that does not unpickle here
            return ("error", traceback.format_exc())
        return cmd

    def take(most: int, wait: bool) -> list[tuple[Any, ...]]:
        """Up to ``most`` commands in order: the next one (waited for, unless ``wait`` is
        false: then none if none is in the pipe) and those already in the pipe behind it
        (never waited for). This thread reads the pipe itself, only when it is done with
        what it has: a command the caller sends while the writer is busy wakes nobody (a
        thread that read each one as it came woke on every send, and took a core from the
        caller's loop each time, measured). What they held of the shared memory is copied
        out by then, and released to the caller in one reply.
        """
        out: list[tuple[Any, ...]] = []
        while len(out) < most and ((wait and not out) or rconn.poll()):
            try:
                data = rconn.recv_bytes()
            except (EOFError, OSError):  # the caller is gone: write what came, finalize
                out.append(("close",))
                break
            out.append(decode(data))
        if _read:
            reply("released", None, list(_read))
            _read.clear()
        return out

    pending: collections.deque[tuple[Any, ...]] = collections.deque()
    while True:
        if not pending:
            pending.extend(take(COALESCE, wait=True))
        cmd = pending.popleft()
        op = cmd[0]
        if op == "submit" and worker is not None:  # with the submits waiting right behind it
            payloads = [cmd[1]]
            while len(payloads) < COALESCE:
                if not pending:
                    pending.extend(take(COALESCE, wait=False))
                if not pending or pending[0][0] != "submit":
                    break
                payloads.append(pending.popleft()[1])
            worker.submit_many(payloads)
        elif op == "open":
            _, path, metadata, attachments, options, setup = cmd
            worker = _Worker(path, metadata, attachments, options, setup)
            if preload_error is not None and worker.error is None:
                worker.error = preload_error
            if paused:  # set up: the collector resumes, over what the blocks make only
                paused = False
                gc.freeze()
                gc.enable()
            reply("opened", worker.error)
        elif op == "sync":
            reply("synced", None if worker is None else worker.error)
        elif op == "close":
            break
        elif worker is None:  # nothing opened: only close is expected
            continue
        elif op == "error":
            if worker.error is None:
                worker.error = cmd[1]
        else:
            worker.apply(cmd)
    result = None
    if worker is not None:
        worker.close()
        result = worker.result()
    error = None if worker is None else worker.error
    try:
        closed = pickle.dumps(("closed", error, result))
    except BaseException:  # a result that does not pickle
        closed = pickle.dumps(("closed", error or traceback.format_exc(), None))
    with contextlib.suppress(OSError):  # the caller may be gone
        wconn.send_bytes(closed)
    # Done: the file is finalized and closed, the reply sent. End here, without the
    # interpreter's teardown (the modules' and the controller's cleanup: ~0.2 s of a run's
    # close measured, on top of the last block), which the caller's close() would wait for.
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(0 if error is None else 1)


class _Commands:
    """The caller's side, shared by :class:`LogProcess` and :class:`LogThread`."""

    path: Path

    def _send(self, cmd: tuple[Any, ...]) -> None:
        raise NotImplementedError

    def write(self, topic: str, t: float, message: Mapping[str, Any]) -> None:
        """:meth:`LogWriter.write`, in the writer (the message is pickled: plain data)."""
        self._send(("write", topic, t, message))

    def write_encoded(self, topic: str, t: float, data: bytes) -> None:
        """:meth:`LogWriter.write_encoded`, in the writer."""
        self._send(("encoded", topic, t, data))

    def register(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> None:
        """:meth:`LogWriter.register`, in the writer."""
        self._send(("register", topic, schema_name, dict(schema)))

    def add_metadata(self, name: str, data: Mapping[str, object]) -> None:
        """:meth:`LogWriter.add_metadata`, in the writer."""
        self._send(("metadata", name, dict(data)))

    def add_attachment(self, name: str, data: bytes, media_type: str) -> None:
        """:meth:`LogWriter.add_attachment`, in the writer."""
        self._send(("attachment", name, data, media_type))

    def submit(self, payload: Any) -> None:
        """Hand ``payload`` to the handler ``setup`` made in the writer."""
        self._send(("submit", payload))

    def flush(self) -> None:
        """:meth:`LogWriter.flush` (close the chunk in progress), in the writer."""
        self._send(("flush",))


#: The writer process's command line and its command pipe's size (:mod:`vkctask.log_child`).
_CHILD = log_child.CHILD
PIPE_BYTES = log_child.PIPE_BYTES


class LogProcess(_Commands):
    """A :class:`LogWriter` in a child process (a fresh interpreter: safe beside threads and
    DDS, and importable from any script, guarded by ``if __name__ == "__main__"`` or not).

    ``LogProcess(path, metadata, attachments, setup=None, **options)``: ``options`` go to
    ``LogWriter`` (``chunk_size``, ``compression``). The constructor waits until the child
    has opened the file (raising :class:`LogError` if it could not). The methods mirror
    ``LogWriter``'s and return at once; :meth:`sync` waits until the child has applied
    everything sent, :meth:`close` finalizes the file and ends the child, returning what the
    handler's ``result()`` gave (if the handler has one; also kept as :attr:`result`). Usable
    as a context manager (closed on exit).

    Started early: ``LogProcess(preload=("module", ...))`` without a path starts the child
    and lets it import those modules while the caller goes on; :meth:`open` (``wait=False``:
    without waiting for the child) then opens the log. A child closed before it was opened
    writes no file.

    A command is pickled and written into the pipe by the caller (one ``write`` while the pipe
    has room: it holds :data:`PIPE_BYTES`, and the child reads it whenever it is done with
    what it has), so what a send returned from is the child's even if the caller dies next.
    Arrays of :meth:`part_rows` in a command go by reference (see the module doc).
    """

    def __init__(
        self,
        path: str | Path | None = None,
        metadata: Mapping[str, object] | None = None,
        attachments: Mapping[str, tuple[bytes, str]] | None = None,
        *,
        setup: Setup | None = None,
        preload: Sequence[str] = (),
        wait: bool = True,
        **options: Any,
    ) -> None:
        self.path = Path(path) if path is not None else Path("<not opened>")
        self.result: Any = None
        self._closed = False
        self._opened = False
        self._error: str | None = None  # the child's error, once seen
        # the child vkc started at launch for these modules (vkctask.log_child), else a new one
        child = log_child.take(preload)
        if child is None:
            try:
                child = log_child.spawn(preload)
            except OSError as err:
                raise LogError(f"{path}: could not start the log process: {err}") from err
        self._proc = child.proc
        self._out = child.out
        self._in = child.replies
        # The memory shared with the child (:meth:`part_rows`): its allocations not yet
        # released by the child (start -> bytes, and their starts in order), those handed over
        self._arena = child.arena
        self._mem: np.ndarray | None = None
        self._live: dict[int, int] = {}
        self._starts: list[int] = []
        self._published: set[int] = set()
        self._table: dict[Any, Any] | None = None
        if self._arena is not None:
            self._mem = np.frombuffer(self._arena.map, np.uint8)
            self._mem_addr = int(self._mem.ctypes.data)
            self._table = dict(copyreg.dispatch_table)
            self._table[np.ndarray] = self._reduce_array
        if path is not None:
            self.open(path, metadata, attachments, setup=setup, wait=wait, **options)

    def open(
        self,
        path: str | Path,
        metadata: Mapping[str, object] | None = None,
        attachments: Mapping[str, tuple[bytes, str]] | None = None,
        *,
        setup: Setup | None = None,
        wait: bool = True,
        **options: Any,
    ) -> None:
        """Open the log in the child (once); ``wait=False`` returns at once (an error opening
        it is raised by the next :meth:`submit`, :meth:`sync` or :meth:`close`).
        """
        if self._opened:
            raise LogError(f"{self.path}: the log process has opened its log already")
        self.path = Path(path)
        self._send(("open", str(self.path), metadata, attachments, options, setup))
        self._opened = True
        if wait:
            self._reply("opened")

    @property
    def pid(self) -> int | None:
        """The child's process id."""
        return self._proc.pid

    def _fail(self, error: str) -> LogError:
        self._error = error
        return LogError(f"{self.path}: the log process failed:\n{error}")

    def _recv(self) -> tuple[Any, ...]:
        """The next reply (the shared memory the child released with it is free again)."""
        try:
            reply: tuple[Any, ...] = self._in.recv()
        except (EOFError, OSError) as err:
            self._proc.wait(timeout=5.0)
            code = self._proc.returncode
            raise LogError(
                f"{self.path}: the log process ended unexpectedly (exit status {code})"
            ) from err
        if reply[0] == "released":
            self._release(reply[2])
        return reply

    def _reply(self, expect: str) -> tuple[Any, ...]:
        """Read replies up to ``expect``'s; raise the child's error, if any."""
        while True:
            reply = self._recv()
            if reply[1] is not None:
                raise self._fail(reply[1])
            if reply[0] == expect:
                return reply

    def _check(self) -> None:
        """Raise the child's error if a reply has reported one (without waiting)."""
        if self._error is not None:
            raise self._fail(self._error)
        while self._in.poll():
            reply = self._recv()
            if reply[1] is not None:
                raise self._fail(reply[1])

    # -- the memory shared with the child ---------------------------------------------------
    @property
    def shares(self) -> bool:
        """Whether :meth:`part_rows` can give arrays in memory shared with the child."""
        return self._mem is not None and not self._closed

    def part_rows(self, shape: tuple[int, int]) -> np.ndarray | None:
        """A float array of ``shape`` in the memory shared with the child, or ``None`` (no
        such memory, or more than it holds): what the caller writes there and then hands
        over in a command (:meth:`submit`) goes by reference, without a copy and without its
        bytes in the pipe; the child copies it out when it reads the command and releases it.
        Never overwritten before: with every byte of the memory in parts the child has not
        released, this waits for the child to release one (back pressure: a caller ahead of
        its writer by :data:`~vkctask.log_child.ARENA_BYTES` slows to its pace). An array that
        is never handed over stays allocated (while only such arrays hold the memory, this
        gives ``None`` rather than wait).
        """
        mem = self._mem
        if mem is None or self._closed:
            return None
        n = -(-shape[0] * shape[1] * 8 // 64) * 64  # whole cache lines
        if n == 0 or n > mem.size:
            return None
        self._check()  # (and what the child released since)
        while True:
            start = self._fit(n)
            if start is not None:
                break
            if not self._published:  # nothing handed over is left to come back
                return None
            reply = self._recv()  # wait for the child to release some
            if reply[1] is not None:
                raise self._fail(reply[1])
        self._live[start] = n
        bisect.insort(self._starts, start)
        return np.ndarray(shape, np.float64, mem, start)

    def _fit(self, n: int) -> int | None:
        """The lowest start of ``n`` free bytes (the fewest pages touched), or ``None``."""
        end = 0
        for start in self._starts:
            if start - end >= n:
                return end
            end = start + self._live[start]
        assert self._mem is not None
        return end if self._mem.size - end >= n else None

    def _release(self, starts: Sequence[int]) -> None:
        for start in starts:
            if self._live.pop(start, None) is not None:
                del self._starts[bisect.bisect_left(self._starts, start)]
                self._published.discard(start)

    def _reduce_array(self, a: np.ndarray) -> tuple[Any, ...]:
        """Pickle an array: by reference (:func:`_shared_rows`) if it lies in an allocation of
        :meth:`part_rows`, which is handed over from then on; else as numpy does.
        """
        offset = int(a.__array_interface__["data"][0]) - self._mem_addr
        k = bisect.bisect_right(self._starts, offset) - 1
        if k >= 0 and offset < self._starts[k] + self._live[self._starts[k]]:
            start = self._starts[k]
            self._published.add(start)
            return (_shared_rows, (start, offset - start, a.shape, a.strides, a.dtype.str))
        out = a.__reduce_ex__(pickle.HIGHEST_PROTOCOL)
        assert isinstance(out, tuple)  # (an ndarray's reduce is never a global's name)
        return out

    def _send_bytes(self, data: bytes) -> None:
        try:
            self._out.send_bytes(data)
        except OSError as err:  # EPIPE: the child is gone
            raise LogError(f"{self.path}: the log process is gone") from err

    def _send(self, cmd: tuple[Any, ...]) -> None:
        if self._closed:
            raise LogError(f"{self.path}: log is closed")
        if self._table is None:
            self._send_bytes(pickle.dumps(cmd, protocol=pickle.HIGHEST_PROTOCOL))
            return
        f = io.BytesIO()
        pickler = pickle.Pickler(f, protocol=pickle.HIGHEST_PROTOCOL)
        pickler.dispatch_table = self._table  # arrays in the shared memory: by reference
        pickler.dump(cmd)
        self._send_bytes(f.getvalue())

    def submit(self, payload: Any) -> None:
        """Hand ``payload`` to the handler ``setup`` made in the writer (raises the child's
        error, if one has been reported by then).
        """
        self._check()
        self._send(("submit", payload))

    def sync(self) -> None:
        """Wait until the child has applied every command sent; raise its error, if any."""
        self._send(("sync",))
        self._reply("synced")

    def close(self) -> Any:
        """Finalize the file in the child and wait for it to end (idempotent); returns the
        handler's ``result()`` (``None`` without one).
        """
        if self._closed:
            return self.result
        self._send(("close",))
        self._closed = True
        try:
            reply = self._reply("closed")
            self.result = reply[2]
        finally:
            try:
                self._proc.wait(timeout=30.0)
            except subprocess.TimeoutExpired:  # pragma: no cover - a writer that hangs
                self._proc.kill()
                self._proc.wait()
            self._out.close()
            self._in.close()
            self._unmap()
        return self.result

    def _unmap(self) -> None:
        """Give the shared memory back (now, unless an array of it is still held somewhere:
        then when the last one goes).
        """
        arena, self._arena, self._mem, self._table = self._arena, None, None, None
        self._live.clear()
        self._starts.clear()
        self._published.clear()
        if arena is not None:
            with contextlib.suppress(BufferError):
                arena.map.close()

    def __enter__(self) -> LogProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class LogThread(_Commands):
    """The same as :class:`LogProcess` with the writer in a thread of this process (for
    comparison: its encoding holds the GIL against the caller's loop; see the module doc).
    """

    def __init__(
        self,
        path: str | Path,
        metadata: Mapping[str, object] | None = None,
        attachments: Mapping[str, tuple[bytes, str]] | None = None,
        *,
        setup: Setup | None = None,
        **options: Any,
    ) -> None:
        self.path = Path(path)
        self._queue: queue.Queue[tuple[Any, ...]] = queue.Queue()
        self._worker = _Worker(str(self.path), metadata, attachments, options, setup)
        if self._worker.error is not None:
            raise LogError(f"{self.path}: the log writer failed:\n{self._worker.error}")
        self._thread = threading.Thread(target=self._run, name="vkctask-log", daemon=True)
        self.result: Any = None
        self._closed = False
        self._thread.start()

    def _run(self) -> None:
        while True:
            cmd = self._queue.get()
            if cmd[0] == "close":
                break
            if cmd[0] == "sync":
                cmd[1].set()
                continue
            self._worker.apply(cmd)
        self._worker.close()
        self.result = self._worker.result()

    def _send(self, cmd: tuple[Any, ...]) -> None:
        if self._closed:
            raise LogError(f"{self.path}: log is closed")
        self._queue.put(cmd)

    def _raise(self) -> None:
        if self._worker.error is not None:
            raise LogError(f"{self.path}: the log writer failed:\n{self._worker.error}")

    def sync(self) -> None:
        """Wait until the thread has applied every command sent; raise its error, if any."""
        done = threading.Event()
        self._send(("sync", done))
        done.wait()
        self._raise()

    def close(self) -> Any:
        """Finalize the file and end the thread (idempotent); returns the handler's
        ``result()``, as :meth:`LogProcess.close`.
        """
        if self._closed:
            return self.result
        self._send(("close",))
        self._closed = True
        self._thread.join()
        self._raise()
        return self.result

    def __enter__(self) -> LogThread:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
