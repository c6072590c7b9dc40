"""A test-side ROS 2 node: records every message on some topics with its arrival time, and
publishes robot inputs by hand."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

from vkctask.ros2.bus import Bus


@dataclass
class Listener:
    """Records ``(monotonic arrival time, message)`` per topic in a background thread."""

    bus: Bus
    topics: dict[str, type]
    received: dict[str, list[tuple[float, Any]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._readers = {n: self.bus.reader(n, t, depth=256) for n, t in self.topics.items()}
        self.received = {n: [] for n in self.topics}
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.bus.wait(0.005)
            now = time.monotonic()
            with self._lock:
                for name, reader in self._readers.items():
                    for s in reader.take(N=256):
                        if getattr(getattr(s, "sample_info", None), "valid_data", False):
                            self.received[name].append((now, s))

    def get(self, name: str) -> list[tuple[float, Any]]:
        with self._lock:
            return list(self.received[name])

    def wait_for(self, predicate, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            time.sleep(0.01)
        return predicate()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
