"""For tests that start processes: waiting until one has ended."""

from __future__ import annotations

import os
import time

import pytest


def wait_gone(pid: int, what: str, timeout: float = 60.0, poll: float = 0.05) -> None:
    """Return once process ``pid`` no longer exists; fail the test with ``what`` if it is
    still running after ``timeout`` seconds (a writer whose caller was killed, say, which its
    caller can no longer reap: it is polled, not waited for).
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(poll)
    pytest.fail(what)
