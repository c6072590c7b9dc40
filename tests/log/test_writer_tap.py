"""``LogWriter.tap``: every message written on a tapped topic reaches the tap as it is added to
the file (its topic, log time in ns and JSON bytes, whichever method wrote it); other topics'
messages do not; a tap set after a topic's first message sees the later ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vkctask.log import LogReader, LogWriter


def test_a_tap_sees_every_message_of_its_topics_as_written(tmp_path: Path) -> None:
    seen: list[tuple[str, int, bytes]] = []
    tap = lambda topic, ns, data: seen.append((topic, ns, data))  # noqa: E731
    path = tmp_path / "t.mcap"
    with LogWriter(path) as log:
        log.write("/events", 0.0, {"kind": "k", "stage": None, "message": "before the tap"})
        log.tap(["/events", "/tf", "/vkc"], tap)
        log.write("/events", 0.5, {"kind": "k", "stage": None, "message": "m"})
        log.write_encoded("/vkc", 0.005, b'{"name":[],"position":[],"velocity":[]}')
        log.write_encoded_tick(
            0.01,
            [("/wrench", b'{"frame":"v","force":[0,0,0],"torque":[0,0,0]}'), ("/vkc", b"{}")],
        )
        log.write_transform_values(0.02, [("world", "base")], np.array([[0, 0, 0, 0, 0, 0, 1.0]]))
    assert [(t, ns) for t, ns, _ in seen] == [
        ("/events", 500_000_000),
        ("/vkc", 5_000_000),
        ("/vkc", 10_000_000),
        ("/tf", 20_000_000),
    ]
    reader = LogReader(str(path))
    for topic in ("/events", "/vkc", "/tf"):
        written = [d for _, times, datas in reader.iter_raw([topic]) for d in datas]
        tapped = [d for t, _, d in seen if t == topic]
        assert written[-len(tapped) :] == tapped  # the very bytes of the file


def test_a_column_tap_gets_each_column_of_a_block_at_once(tmp_path: Path) -> None:
    """With ``column=``, a block written at once (``write_encoded_columns``) reaches the tap as
    one call per tapped topic (the same messages and times, in order); single messages still
    reach ``fn``. ``times_ns`` gives ``_to_ns``'s ints (and its error for a bad time).
    """
    from vkctask.errors import LogError
    from vkctask.log.writer import _to_ns, times_ns

    one: list[tuple[str, int, bytes]] = []
    cols: list[tuple[str, list[int], list[bytes]]] = []
    times = [0.005 * k for k in range(7)] + [1.0000000005]
    vkc = [b'{"name":[],"position":[],"velocity":[%d]}' % k for k in range(len(times))]
    wrench = [b'{"frame":"v","force":[0,0,0],"torque":[0,0,%d]}' % k for k in range(len(times))]
    with LogWriter(tmp_path / "c.mcap") as log:
        log.tap(
            ["/vkc", "/events"],
            lambda topic, ns, data: one.append((topic, ns, data)),
            lambda topic, ns, datas: cols.append((topic, list(ns), list(datas))),
        )
        log.write_encoded_columns(times, [("/vkc", vkc), ("/wrench", wrench)])
        log.write("/events", 0.5, {"kind": "k", "stage": None, "message": "m"})
    assert cols == [("/vkc", [_to_ns(t) for t in times], vkc)]
    assert [(t, ns) for t, ns, _ in one] == [("/events", 500_000_000)]
    assert times_ns(np.array(times)) == [_to_ns(t) for t in times]
    with pytest.raises(LogError, match="finite number of seconds"):
        times_ns([0.0, float("nan")])
    with pytest.raises(LogError, match="finite number of seconds"):
        times_ns([-1.0])
