"""``LogWriter.tap``: every message written on a tapped topic reaches the tap as it is added to
the file (its topic, log time in ns and JSON bytes, whichever method wrote it); other topics'
messages do not; a tap set after a topic's first message sees the later ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np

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
