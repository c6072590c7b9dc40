"""The end of a ``vkc`` process (``vkctask.launch.finish``): a command that finished cleanly
(``vkc run``, once its log is finalized and its writer process ended) ends the process at
once, after the ``atexit`` handlers and a flush of stdout and stderr, without the
interpreter's teardown; the exit status and the output are those of Python's own exit, and the
log is complete. Any other command, or a non-daemon thread still running, ends as Python ends
it."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from vkctask.launch import FINISH, Finish, exit_status, finish
from vkctask.log import LogReader

SPEC = Path(__file__).resolve().parents[1] / "specs" / "pr2_fig5.yaml"

#: A child that marks the three ends: an atexit handler, an object's teardown, then the code.
_PROBE = """
import atexit, sys
import vkctask.launch as launch

class Teardown:
    def __del__(self):
        sys.stdout.write("teardown ran\\n")

keep = Teardown()
atexit.register(lambda: sys.stdout.write("atexit ran\\n"))
sys.stdout.write("buffered output\\n")  # a pipe: block-buffered, only a flush shows it
{body}
"""


def _probe(body: str) -> subprocess.CompletedProcess[str]:
    code = _PROBE.format(body=body)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)


def test_an_allowed_finish_skips_the_teardown_and_keeps_status_atexit_and_output() -> None:
    out = _probe("launch.FINISH.allow()\nlaunch.finish(3)")
    assert out.returncode == 3
    assert out.stdout.splitlines() == ["buffered output", "atexit ran"]  # no teardown
    out = _probe("launch.FINISH.allow()\nlaunch.finish('a message')")
    assert (out.returncode, out.stderr.strip()) == (1, "a message")
    out = _probe("launch.FINISH.allow()\nlaunch.finish(None)")
    assert out.returncode == 0 and "atexit ran" in out.stdout


def test_a_finish_not_allowed_or_beside_a_running_thread_is_pythons_exit() -> None:
    out = _probe("launch.finish(3)")  # not allowed: SystemExit, the interpreter's teardown
    assert out.returncode == 3
    assert out.stdout.splitlines() == ["buffered output", "atexit ran", "teardown ran"]
    body = (
        "import threading, time\n"
        "threading.Thread(target=lambda: (time.sleep(0.3), print('thread done'))).start()\n"
        "launch.FINISH.allow()\n"
        "launch.finish(4)"
    )
    out = _probe(body)  # a non-daemon thread: Python waits for it, as it always does
    assert out.returncode == 4
    assert "thread done" in out.stdout and "teardown ran" in out.stdout


def test_finish_raises_system_exit_unless_allowed(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(FINISH, "allowed", False)
    with pytest.raises(SystemExit) as err:
        finish(5)
    assert err.value.code == 5
    monkeypatch.setattr(FINISH, "allowed", True)
    release = threading.Event()
    worker = threading.Thread(target=release.wait)
    worker.start()
    try:
        with pytest.raises(SystemExit):  # never os._exit beside a running thread
            finish(0)
    finally:
        release.set()
        worker.join()
    fresh = Finish()
    assert not fresh.allowed
    fresh.allow()
    assert fresh.allowed


def test_exit_status_is_pythons() -> None:
    assert [exit_status(c) for c in (None, 0, 2, True, "text")] == [0, 0, 2, 1, 1]


def _vkc(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    code = (
        "import atexit, sys\n"
        "atexit.register(lambda: print('atexit ran', file=sys.stderr))\n"
        f"sys.argv = ['vkc', *{args!r}]\n"
        "from vkctask.launch import main\n"
        "main()\n"
        "print('not reached')\n"
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)


def test_vkc_run_ends_at_once_with_its_log_complete_and_its_output_out(tmp_path: Path) -> None:
    env = {**os.environ, "VKCTASK_CACHE_DIR": str(tmp_path / "cache")}
    log = tmp_path / "run.mcap"
    out = _vkc(["run", str(SPEC), "-q", "-d", "0.5", "-o", str(log)], env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == [str(log)]
    assert "atexit ran" in out.stderr and "not reached" not in out.stdout
    reader = LogReader(str(log))
    assert not reader.truncated
    assert len(reader.messages("/solver")) == 100  # every tick of 0.5 s at 200 Hz
    # a failed claim: exit 1, the claim's line on stderr, the log complete
    failing = ["--set", "expect=[{metric: chi_dot_norm.max, max: 0}]"]
    out = _vkc(["run", str(SPEC), "-q", "-d", "0.5", "-o", str(log), *failing], env)
    assert out.returncode == 1
    assert "FAIL" in out.stderr and "chi_dot_norm" in out.stderr
    assert out.stdout.splitlines() == [str(log)]
    assert not LogReader(str(log)).truncated
    # a bad spec (no run, so no early end): Python's exit, status 1, the located message
    out = _vkc(["run", str(SPEC), "-q", "--set", "controller.rate_hz=-1"], env)
    assert out.returncode == 1
    assert "rate_hz" in out.stderr and "Traceback" not in out.stderr
