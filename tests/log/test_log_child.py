"""The writer process started at launch (``vkctask/log_child.py``): which command lines start
it, that the run's log takes that very process, that one nobody takes ends by itself and
writes nothing, and that it collects no garbage over its imports and setup.
"""

from __future__ import annotations

import gc
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tests.processes import wait_gone
from vkctask import log_child
from vkctask.log.offload import LogProcess

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("argv", "env", "expected"),
    [
        (["run", "specs/pr2_fig5.yaml"], None, True),
        (["run", "-q", "specs/pr2_fig5.yaml", "-o", "x.mcap"], None, True),
        (["-v", "run", "specs/pr2_fig5.yaml"], None, True),
        (["run", "--help"], None, False),
        (["validate", "specs/pr2_fig5.yaml"], None, False),
        (["plot", "run.mcap"], None, False),
        ([], None, False),
        (["run", "specs/pr2_fig5.yaml"], "0", False),
        (["run", "specs/pr2_fig5.yaml"], "off", False),
        (["run", "specs/pr2_fig5.yaml"], "1", True),
        (["run", "specs/pr2_fig5.yaml"], "maybe", False),  # the runner says what is wrong
    ],
)
def test_which_command_lines_start_a_writer(
    monkeypatch: pytest.MonkeyPatch, argv: list[str], env: str | None, expected: bool
) -> None:
    if env is None:
        monkeypatch.delenv(log_child.LOG_PROCESS_ENV, raising=False)
        # the default needs two cores, as the runner's choice (use_log_process)
        monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    else:
        monkeypatch.setenv(log_child.LOG_PROCESS_ENV, env)
    assert log_child.wanted(argv) is expected


def test_one_core_starts_no_writer(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(log_child.LOG_PROCESS_ENV, raising=False)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    assert not log_child.wanted(["run", "specs/pr2_fig5.yaml"])


def test_the_log_takes_the_writer_started_at_launch(tmp_path: Path) -> None:
    """A LogProcess of the same modules takes the prestarted process (once); one of other
    modules, or a second one, starts its own.
    """
    assert log_child.prestart(log_child.RUN_PRELOAD)
    kept = log_child._kept
    assert kept is not None
    other = LogProcess(tmp_path / "other.mcap", preload=())
    assert other.pid != kept.proc.pid
    other.close()
    log = LogProcess(preload=log_child.RUN_PRELOAD)
    assert log.pid == kept.proc.pid and log_child._kept is None
    log.open(tmp_path / "taken.mcap")
    log.write("/events", 0.0, {"kind": "warning", "stage": None, "message": "hello"})
    log.close()
    assert kept.proc.returncode == 0
    second = LogProcess(tmp_path / "second.mcap", preload=log_child.RUN_PRELOAD)
    assert second.pid != kept.proc.pid
    second.close()
    from vkctask.log import LogReader

    assert [m["message"] for _, m in LogReader(tmp_path / "taken.mcap").messages("/events")] == [
        "hello"
    ]


def test_a_writer_that_ended_is_not_taken(tmp_path: Path) -> None:
    assert log_child.prestart(())
    kept = log_child._kept
    assert kept is not None
    kept.proc.kill()
    kept.proc.wait()
    log = LogProcess(tmp_path / "fresh.mcap")
    assert log.pid != kept.proc.pid
    log.close()
    assert (tmp_path / "fresh.mcap").exists()


_UNTAKEN = r"""
import sys
from vkctask import log_child
log_child.prestart(log_child.RUN_PRELOAD)
print(log_child._kept.proc.pid, flush=True)
"""


def test_a_writer_nobody_takes_ends_with_its_caller_and_writes_nothing(tmp_path: Path) -> None:
    """``vkc run`` with a spec that does not load: the prestarted writer reads the end of its
    pipe when the process exits, and ends without a file.
    """
    proc = subprocess.run(
        [sys.executable, "-c", _UNTAKEN],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    pid = int(proc.stdout.split()[0])
    wait_gone(pid, f"the untaken writer {pid} is still running")
    assert list(tmp_path.iterdir()) == []


def test_a_writer_whose_caller_ends_at_once_ends_quietly() -> None:
    """Ctrl-C right after launch: the caller ends before the writer has read anything; the
    writer ends without a word on the stderr it shares with the caller.
    """
    proc = subprocess.Popen(
        [sys.executable, "-c", log_child.CHILD, "0", "1"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and err == b""


class _GcSeen:
    """A writer's handler (:func:`_gc_setup`) that reports the collector's state."""

    def __init__(self, during_setup: bool) -> None:
        self.seen = [during_setup]

    def __call__(self, payload: object) -> None:
        self.seen += [gc.isenabled(), gc.get_freeze_count() > 0]

    def result(self) -> list[bool]:
        return self.seen


def _gc_setup(log: object) -> _GcSeen:
    return _GcSeen(gc.isenabled())


def test_the_writer_collects_nothing_over_its_setup_then_runs_the_collector(
    tmp_path: Path,
) -> None:
    """Paused through its imports and setup; running for its blocks, with what the setup made
    frozen (``vkctask.log.offload._child_main``)."""
    log = LogProcess(tmp_path / "gc.mcap", setup=_gc_setup, preload=())
    log.submit("a block")
    assert log.close() == [False, True, True]


def _setup_seen(setup: Any, log: object) -> _ModulesSeen:
    """``setup`` (a run's writer setup), reporting the modules it imported."""
    before = set(sys.modules)
    setup(log)
    return _ModulesSeen(sorted(set(sys.modules) - before))


class _ModulesSeen:
    def __init__(self, new: list[str]) -> None:
        self.new = new

    def __call__(self, payload: object) -> None:
        pass

    def result(self) -> list[str]:
        return self.new


def test_a_runs_writer_imports_nothing_heavy_once_the_run_opens_its_log(tmp_path: Path) -> None:
    """What a run's writer needs for its setup (the controllers' stages bind DAQP's module,
    the file's compressor, the claims' tap and its decoders) is in its preload
    (``log_child.RUN_PRELOAD``), imported while it waits for the run's ``open``."""
    import functools

    from vkctask.controller import Controller
    from vkctask.sim.block_process import _run_writer_setup, run_tool_poses
    from vkctask.spec import load_spec
    from vkctask.spec.series import series_needed

    spec = load_spec(ROOT / "specs" / "pr2_fig5.yaml")
    tools = run_tool_poses([Controller.from_spec(spec)])
    claims = tuple(series_needed(spec.expect))
    setup = functools.partial(_run_writer_setup, spec, 1.0, False, tools, claims=claims)
    log = LogProcess(
        tmp_path / "setup.mcap",
        setup=functools.partial(_setup_seen, setup),
        preload=log_child.RUN_PRELOAD,
    )
    new = log.close()
    heavy = ["daqp", "zstandard", "msgspec", "vkctask.expect.series", "vkctask.log.mcap_file"]
    heavy += ["xml.etree.ElementTree", "importlib.resources"]
    assert [m for m in heavy if m in new] == []


#: A run's writer as :meth:`RunLog.start` makes it, in a fresh process (one thread, or two
#: with ``THREAD``): prints whether it was forked, its command line against ours, and
#: whether a pipe of ours that we closed read its end while the writer ran.
_FORKED = r"""
import os, select, sys, threading
from pathlib import Path
if "THREAD" in sys.argv:
    stop = threading.Event()
    threading.Thread(target=stop.wait, daemon=True).start()
r, w = os.pipe()
from vkctask import log_child
from vkctask.log.offload import LogProcess
from vkctask.sim.block_process import RunLog
run = RunLog.start()
proc = run._proc._proc
os.close(w)
eof = bool(select.select([r], [], [], 30.0)[0]) and os.read(r, 1) == b""
cmd = Path(f"/proc/{proc.pid}/cmdline").read_bytes()
print(type(proc).__name__, cmd == Path("/proc/self/cmdline").read_bytes(), eof, flush=True)
run._proc.close()
print(proc.returncode)
"""


def _run_forked(*args: str, env: dict[str, str] | None = None) -> list[str]:
    proc = subprocess.run(
        [sys.executable, "-c", _FORKED, *args],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})},
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.split()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a writer is forked on Linux")
def test_a_runs_writer_is_forked_from_the_run_and_keeps_none_of_its_pipes() -> None:
    """One thread: the writer is a fork of the run (its command line is the run's), it holds
    no descriptor of the run's but its own pipes (a pipe the run closed reads its end), and
    it ends cleanly when the log closes."""
    assert _run_forked() == ["Forked", "True", "True", "0"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a writer is forked on Linux")
def test_a_runs_writer_is_a_fresh_interpreter_beside_threads_or_when_asked() -> None:
    """Another thread running (a fork would copy its locks), or ``VKC_LOG_FORK=0``: a fresh
    interpreter (``python -c`` of ``log_child.CHILD``), as before."""
    assert _run_forked("THREAD") == ["Popen", "False", "True", "0"]
    assert _run_forked(env={log_child.FORK_ENV: "0"}) == ["Popen", "False", "True", "0"]


def test_forks_follows_the_platform_and_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(log_child.FORK_ENV, raising=False)
    assert log_child.forks() is sys.platform.startswith("linux")
    for off in ("0", "off", "no"):
        monkeypatch.setenv(log_child.FORK_ENV, off)
        assert not log_child.forks()
    monkeypatch.setattr(sys, "platform", "darwin")
    monkeypatch.setenv(log_child.FORK_ENV, "1")
    assert not log_child.forks()


_FORKED_GC = r"""
import gc, sys
from vkctask import log_child
from vkctask.log.offload import LogProcess
sys.path.insert(0, sys.argv[1])
from tests.log.test_log_child import _gc_setup
gc.disable()  # as vkc run's start-up pause (vkctask.launch.STARTUP_GC) leaves it at the fork
from vkctask.log.offload import _child_main
assert log_child.prefork((), _child_main)
log = LogProcess(sys.argv[2], setup=_gc_setup, preload=())
log.submit("a block")
print(log.close())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a writer is forked on Linux")
def test_a_forked_writer_collects_nothing_over_its_setup_then_runs_the_collector(
    tmp_path: Path,
) -> None:
    """Forked while the run's collector is paused: the writer's is paused through its setup
    and runs for its blocks, with what the setup made frozen, as a spawned writer's."""
    proc = subprocess.run(
        [sys.executable, "-c", _FORKED_GC, str(ROOT), str(tmp_path / "gc.mcap")],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["[False,", "True,", "True]"]


#: A short ``run_spec`` in a fresh process (one thread, or two with ``THREAD``) that prints
#: in which order the run started its writer (forked or spawned) and built its controllers.
_ORDER = r"""
import sys, threading
if "THREAD" in sys.argv:
    stop = threading.Event()
    threading.Thread(target=stop.wait, daemon=True).start()
from vkctask import log_child
from vkctask.controller import Controller
from vkctask.sim import run_spec
from vkctask.spec import load_spec
seen = []
fork, spawn, build = log_child._fork, log_child.spawn, Controller.from_spec.__func__
def record(name, fn):
    def wrapped(*a, **k):
        seen.append(name)
        return fn(*a, **k)
    return wrapped
log_child._fork, log_child.spawn = record("fork", fork), record("spawn", spawn)
Controller.from_spec = classmethod(record("build", build))
run_spec(load_spec(sys.argv[1]), log_path=sys.argv[2], duration=0.02, log_process=True)
print(" ".join(seen))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a writer is forked on Linux")
def test_a_runs_writer_starts_before_the_run_builds_its_controllers(tmp_path: Path) -> None:
    """Forked or spawned, the writer starts before the run's build, so that its preload runs
    beside the build on the other core and it is ready by the first tick (forked after the
    build instead, it was ready later and the run's end waited ~0.1 s longer for it:
    ``docs/run.md``)."""

    def order(*args: str) -> str:
        spec, log = ROOT / "specs" / "pr2_fig4_switch.yaml", tmp_path / "order.mcap"
        proc = subprocess.run(
            [sys.executable, "-c", _ORDER, str(spec), str(log), *args],
            capture_output=True,
            text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        return proc.stdout.strip().splitlines()[-1]

    # pr2_fig4_switch: two phases, so two controllers, both built after the writer started
    assert order() == "fork build build"
    assert order("THREAD").startswith("spawn build build")
