"""Where a study's runs execute: local worker processes, or a Dask cluster.

An executor maps :func:`~vkctask.study.worker.run_task` over the plan's tasks and yields each
:class:`~vkctask.study.worker.RunRecord` as it finishes (in completion order). At most a few
tasks per worker are in flight at once, so neither the queue nor the results held in memory
grow with the size of the study. A task whose worker died becomes an ``error`` record.

* :class:`LocalExecutor`: ``N`` processes forked from a server that has already imported
  vkctask (``forkserver`` with preload), so a worker starts in milliseconds and is reused.
* :class:`DaskExecutor`: Dask distributed (the optional extra ``vkctask[dask]``) on an
  existing scheduler (``--scheduler ADDRESS``), or on a local cluster of ``N`` single-threaded
  worker processes on 127.0.0.1 that it starts and stops. Workers must see the study folder
  (the same file system), since each writes its run's log and metrics file there.
"""

from __future__ import annotations

import itertools
import logging
import multiprocessing as mp
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from vkctask.errors import StudyError
from vkctask.study.plan import RunTask
from vkctask.study.worker import RunRecord, init_worker, run_task, write_record

#: Tasks queued per worker beyond the one it runs (keeps workers busy between results).
QUEUE_PER_WORKER = 1
#: Modules a local worker imports before its first run (the forkserver imports them once; every
#: worker is forked from it): the runner with DAQP and scipy.linalg (the tick's LAPACK), and
#: cvxpy for a stage template not verified yet (``vkctask/compiler/verified.py``). The URDF
#: parse needs no yourdfpy (nor trimesh) any more.
PRELOAD = ["vkctask.study.worker", "vkctask.sim.runner", "cvxpy", "daqp", "scipy.linalg"]


def failed_record(task: RunTask, error: str) -> RunRecord:
    """The record of a task whose worker failed before it could report (written to disk)."""
    record = RunRecord(
        index=task.index,
        name=task.name,
        cells=dict(task.cells),
        repeat=task.repeat,
        seed=task.seed,
        status="error",
        error=error,
        wall_time=0.0,
        spec_hash="",
        log=str(task.log_path.relative_to(task.out_dir)),
        spec=task.spec,
        overrides=list(task.overrides),
    )
    task.record_path.parent.mkdir(parents=True, exist_ok=True)
    write_record(task.record_path, record)
    return record


class Executor(Protocol):
    """Runs tasks and yields their records as they finish."""

    description: str

    def run(self, tasks: Sequence[RunTask]) -> Iterator[RunRecord]:
        """Yield one record per task, in completion order."""
        ...

    def close(self) -> None:
        """Stop the workers (pending tasks are cancelled)."""
        ...


class LocalExecutor:
    """Local worker processes (see the module docstring)."""

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise StudyError(f"need at least one worker (got {workers})")
        self.workers = workers
        self.description = f"{workers} local process{'es' if workers > 1 else ''}"
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
        self._ctx = ctx
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=init_worker)

    def run(self, tasks: Sequence[RunTask]) -> Iterator[RunRecord]:
        """Yield one record per task, in completion order."""
        todo = iter(tasks)
        pending: dict[Future[RunRecord], RunTask] = {}
        limit = self.workers * (1 + QUEUE_PER_WORKER)
        while True:
            for task in todo:
                try:
                    pending[self._pool.submit(run_task, task)] = task
                except BrokenProcessPool:  # a worker died: start afresh for the rest
                    self._pool.shutdown(wait=False, cancel_futures=True)
                    self._pool = self._new_pool()
                    pending[self._pool.submit(run_task, task)] = task
                if len(pending) >= limit:
                    break
            if not pending:
                return
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                task = pending.pop(fut)
                try:
                    yield fut.result()
                except BrokenProcessPool as err:
                    yield failed_record(task, f"worker process died: {err}")
                except Exception as err:
                    yield failed_record(task, f"{type(err).__name__}: {err}")

    def close(self) -> None:
        """Stop the workers; queued tasks are cancelled, running ones finish."""
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """Dask distributed (see the module docstring)."""

    def __init__(self, workers: int, scheduler: str | None = None) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise StudyError(
                "the dask executor needs the dask extra: pip install 'vkctask[dask]'"
            ) from None
        self._cluster: Any = None
        self._pending: dict[Any, RunTask] = {}
        try:
            if scheduler:
                self._client = Client(scheduler, timeout="10s")
                self.description = f"Dask scheduler {scheduler}"
            else:
                self._cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    # Our own cluster: a run's failure is its row, and Ctrl-C (which reaches
                    # its processes too) must not print their shutdown tracebacks.
                    silence_logs=logging.CRITICAL,
                    preload=["vkctask.study.dask_setup"],
                )
                self._client = Client(self._cluster)
                self.description = f"local Dask cluster of {workers} worker(s)"
        except (OSError, TimeoutError) as err:
            self.close()
            where = scheduler or "a local cluster"
            raise StudyError(f"cannot reach Dask ({where}): {err}") from None
        except BaseException:  # Ctrl-C while the cluster starts: stop what was started
            self.close()
            raise

    def _slots(self) -> int:
        info = self._client.scheduler_info()
        threads = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        out: int = max(1, threads)
        return out

    def run(self, tasks: Sequence[RunTask]) -> Iterator[RunRecord]:
        """Yield one record per task, in completion order."""
        from distributed import as_completed

        todo = iter(tasks)
        limit = self._slots() * (1 + QUEUE_PER_WORKER)
        pending = self._pending

        def submit(task: RunTask) -> Any:
            fut = self._client.submit(
                run_task, task, key=f"vkc-{task.index}-{task.name}", pure=False
            )
            pending[fut] = task
            return fut

        first = [submit(t) for t in itertools.islice(todo, limit)]
        stream = as_completed(first)
        for fut in stream:
            task = pending.pop(fut)
            try:
                yield fut.result()
            except Exception as err:
                yield failed_record(task, f"{type(err).__name__}: {err}")
            nxt = next(todo, None)
            if nxt is not None:
                stream.add(submit(nxt))

    def close(self) -> None:
        """Cancel what is queued and disconnect; a local cluster is stopped."""
        client = getattr(self, "_client", None)
        if client is not None:
            if self._pending:
                client.cancel(list(self._pending))
            client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(kind: str, workers: int, scheduler: str | None = None) -> Executor:
    """``local`` or ``dask`` (``scheduler`` implies ``dask``)."""
    if scheduler or kind == "dask":
        return DaskExecutor(workers, scheduler)
    if kind == "local":
        return LocalExecutor(workers)
    raise StudyError(f"unknown executor `{kind}`; choose local or dask")
