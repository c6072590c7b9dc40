"""The writer process's inbox (:class:`vkctask.log.offload._Inbox`) bounds what it holds unread:
a run ahead of its writer waits for it instead of the writer's memory growing with the run
(bench_memory's 600 s run: writer peak 235 → 135 MiB). Nothing is reordered or dropped."""

from __future__ import annotations

import threading

from vkctask.log.offload import _Inbox


def test_a_put_beyond_the_limit_waits_until_the_reader_takes_one() -> None:
    inbox = _Inbox(limit=10)
    inbox.put(b"x" * 11)  # the first message always goes in, however large
    done = threading.Event()

    def second() -> None:
        inbox.put(b"y" * 3)
        done.set()

    t = threading.Thread(target=second, daemon=True)
    t.start()
    assert not done.wait(0.2)  # 11 bytes unread > 10: the put waits
    assert inbox.get() == b"x" * 11
    assert done.wait(5.0)  # room again: the put went in
    assert inbox.get() == b"y" * 3


def test_order_is_kept_and_the_callers_end_never_waits() -> None:
    inbox = _Inbox(limit=4)
    inbox.put(b"abcde")
    inbox.put(None)  # the caller is gone: never held back, so the writer can finalize
    assert inbox.get() == b"abcde"
    assert inbox.get() is None


def test_under_the_limit_nothing_waits() -> None:
    inbox = _Inbox(limit=100)
    for k in range(10):
        inbox.put(bytes([k]) * 10)  # 100 bytes: at the limit, not above it
    assert [inbox.get() for _ in range(10)] == [bytes([k]) * 10 for k in range(10)]
