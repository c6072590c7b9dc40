"""Waiting for a writer process to finalize a log whose run was killed."""

from __future__ import annotations

import time
from pathlib import Path

from vkctask.log import LogReader


def wait_finalized(path: Path, timeout: float = 60.0) -> LogReader:
    """The log once its writer process has finalized it (its caller is gone), or as it is
    after ``timeout`` seconds.
    """
    deadline = time.monotonic() + timeout
    while True:
        log = LogReader(path)
        if not log.truncated or time.monotonic() > deadline:
            return log
        time.sleep(0.1)
