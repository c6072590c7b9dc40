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
(even by SIGKILL), the child reads the end of the pipe, applies what it received and finalizes
the log, so nothing handed over is lost. If the child itself is killed, the file keeps its
complete chunks, as a killed ``vkc run`` does.
"""

from __future__ import annotations

import collections
import contextlib
import gc
import importlib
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


#: How many bytes of commands the writer process holds unread (:class:`_Inbox`): a run whose
#: writer is behind by more waits for it (back pressure), instead of the writer's memory growing
#: with the run's length (bench_memory's 600 s pr2_fig5 run: writer peak 235 -> 135 MiB).
INBOX_BYTES = 16 << 20

#: At most this many commands waiting in the inbox are taken at once; consecutive ``submit``
#: payloads among them go to the handler together (:meth:`_Worker.submit_many`). A writer that
#: is behind thus writes its waiting parts as one (``vkc run``'s parts are a quarter of a block):
#: fewer, larger calls for the same bytes (a 20 s pr2_fig5 run's parts replayed in process:
#: 160 against 113 µs per tick, measured), while a writer that keeps up still writes each
#: part as it comes.
COALESCE = 8


class _Inbox:
    """The writer process's queue of raw commands, bounded in bytes: :meth:`put` waits while
    more than ``limit`` bytes are unread. The pipe then stays full and the caller's send waits:
    a run ahead of its writer slows to the writer's pace and the writer's memory stays flat in
    the run's length (``benchmarks/bench_memory.py``). Nothing is lost either way: what a send
    returned from is in the pipe or here. ``None`` (the caller is gone) never waits.
    """

    def __init__(self, limit: int) -> None:
        self._items: collections.deque[bytes | None] = collections.deque()
        self._bytes = 0
        self._limit = limit
        self._cv = threading.Condition()

    def put(self, data: bytes | None) -> None:
        with self._cv:
            if data is not None:
                while self._bytes > self._limit:
                    self._cv.wait()
                self._bytes += len(data)
            self._items.append(data)
            self._cv.notify_all()

    def get(self) -> bytes | None:
        return self.get_many(1)[0]

    def get_many(self, most: int, wait: bool = True) -> list[bytes | None]:
        """Up to ``most`` commands in order: the next one (waited for, unless ``wait`` is
        false: then none if none is here) and those already here behind it (never waited for).
        """
        with self._cv:
            while wait and not self._items:
                self._cv.wait()
            out: list[bytes | None] = []
            while self._items and len(out) < most:
                data = self._items.popleft()
                if data is not None:
                    self._bytes -= len(data)
                out.append(data)
            self._cv.notify_all()
            return out


def _child_main(rfd: int, wfd: int) -> None:
    """The writer process's main (``python -c`` of :data:`_CHILD`): commands in on ``rfd``,
    replies out on ``wfd``.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller decides when the log ends
    # The cyclic collector paused over the imports and the setup, and resumed with what they
    # made frozen (never traversed again), as ``vkc`` does (vkctask.launch, STARTUP_GC): their
    # collections found nothing to free, and cost the writer ~50-100 ms of CPU beside the run's
    # own start-up, and a full collection in its first blocks.
    paused = gc.isenabled()
    gc.disable()
    rconn = Connection(rfd, writable=False)
    wconn = Connection(wfd, readable=False)
    # The first message: the caller's import path (so that ``setup`` callables of its modules
    # unpickle here, as multiprocessing's spawn does), then the modules to import at once.
    try:
        sys_path, preload = pickle.loads(rconn.recv_bytes())
    except (EOFError, OSError):  # the caller ended before it sent anything (Ctrl-C at launch)
        os._exit(0)
    sys.path[:] = [p for p in sys_path if p not in sys.path] + sys.path
    # A thread empties the pipe as commands arrive, so the caller's send never waits for the
    # block being written (a pipe holds only what its buffer does). It keeps the raw bytes: the
    # main loop unpickles them, so the pipe is emptied even while the main thread holds the
    # import lock or the GIL (the preload and the setup build, which the first blocks of a run
    # meet: unpickled here, a block waited for its module's import with the pipe full, and the
    # caller's send with it, 0.1-0.24 s measured).
    inbox = _Inbox(INBOX_BYTES)

    def receive() -> None:
        while True:
            try:
                data = rconn.recv_bytes()
            except (EOFError, OSError):  # the caller is gone: write what came, finalize
                inbox.put(None)
                return
            inbox.put(data)

    threading.Thread(target=receive, name="vkctask-log-inbox", daemon=True).start()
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

    def decode(data: bytes | None) -> tuple[Any, ...]:
        if data is None:
            return ("close",)
        try:
            cmd: tuple[Any, ...] = pickle.loads(data)
        except BaseException:  # a command that does not unpickle here
            return ("error", traceback.format_exc())
        return cmd

    pending: collections.deque[tuple[Any, ...]] = collections.deque()
    while True:
        if not pending:
            pending.extend(map(decode, inbox.get_many(COALESCE)))
        cmd = pending.popleft()
        op = cmd[0]
        if op == "submit" and worker is not None:  # with the submits waiting right behind it
            payloads = [cmd[1]]
            while len(payloads) < COALESCE:
                if not pending:
                    pending.extend(map(decode, inbox.get_many(COALESCE, wait=False)))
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
    has room: it holds :data:`PIPE_BYTES`, and a thread of the child empties it as commands
    arrive), so what a send returned from is the child's even if the caller dies next.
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
        try:
            reply: tuple[Any, ...] = self._in.recv()
        except (EOFError, OSError) as err:
            self._proc.wait(timeout=5.0)
            code = self._proc.returncode
            raise LogError(
                f"{self.path}: the log process ended unexpectedly (exit status {code})"
            ) from err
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

    def _send_bytes(self, data: bytes) -> None:
        try:
            self._out.send_bytes(data)
        except OSError as err:  # EPIPE: the child is gone
            raise LogError(f"{self.path}: the log process is gone") from err

    def _send(self, cmd: tuple[Any, ...]) -> None:
        if self._closed:
            raise LogError(f"{self.path}: log is closed")
        self._send_bytes(pickle.dumps(cmd, protocol=pickle.HIGHEST_PROTOCOL))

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
        return self.result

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
