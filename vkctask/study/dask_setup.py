"""Preloaded into each worker process of the local Dask cluster that ``vkc sweep`` starts.

Ctrl-C in a terminal reaches every process of its group, the cluster's workers included; a
Dask worker process dies of it with a traceback. Ours ignore it instead: the parent, which
does receive it, cancels the queued runs and stops the cluster.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    """Dask's preload hook: the worker process ignores Ctrl-C (the parent handles it)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
