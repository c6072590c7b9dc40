"""Reading a run's claims back from its log: the ``expect:`` pass of ``vkc run``, and ``vkc check``.

    python benchmarks/bench_expect.py [--spec specs/pr2_fig5.yaml] [--duration 20] [--repeat 5]
                                      [--log RUN.mcap]

One ``run_spec`` of the spec (every tick logged, claims not evaluated) writes the log, unless
``--log`` names one. Then, interleaved per repeat in this process, the spec's ``expect:`` claims
are evaluated on that log (``vkctask.expect.evaluate`` on a fresh ``LogSeries``, as
``run_spec`` does after a run) three ways:

* ``mcap reader``: the baseline, the way it was read before ``vkctask.log.chunks``: mcap's
  pure-Python ``SeekingReader.iter_messages(log_time_order=True)``, orjson per message, the
  series' definition (``TOPIC_SERIES``) on the dicts;
* ``chunk reader``: vkctask's own chunk reader, still orjson and the definition;
* ``chunk reader + msgspec``: what vkctask does (``vkctask.expect.fast`` for the topics it
  reads, typed structs holding only the fields the series use).

The outcomes of the three must be equal (checked). Then ``vkc check LOG`` (the log's own
claims), ``vkc check LOG SPEC`` (with the spec's baseline) and ``vkc info LOG`` each run as
fresh processes (the real command line, ``vkctask.launch.main``), the baseline with the first
way patched in, interleaved, end to end.

Prints medians (wall and process CPU seconds) and ratios against the baseline of the same run.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Run in a child process before the command line: the baseline's reading, or nothing.
_CHILD = """
import sys
sys.path.insert(0, {bench!r})
if {legacy!r}:
    import bench_expect
    bench_expect.legacy().__enter__()
from vkctask.launch import main
sys.argv = ["vkc", *{argv!r}]
main()
"""


@contextlib.contextmanager
def legacy(msgspec: bool = False, chunks: bool = False) -> Iterator[None]:
    """Read logs as before: mcap's reader (unless ``chunks``) and the definition of every series
    (unless ``msgspec``)."""
    import vkctask.expect.fast as series_module  # RAW_SERIES: the extractors series.py uses
    import vkctask.log.chunks as chunk_reader

    saved_supported, saved_raw = chunk_reader.supported, dict(series_module.RAW_SERIES)
    if not chunks:
        chunk_reader.supported = lambda refs: False  # type: ignore[assignment]
    if not msgspec:
        series_module.RAW_SERIES.clear()
    try:
        yield
    finally:
        chunk_reader.supported = saved_supported  # type: ignore[assignment]
        series_module.RAW_SERIES.clear()
        series_module.RAW_SERIES.update(saved_raw)


def _cpu() -> float:
    return time.process_time()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig5.yaml"))
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--log", default=None, help="an existing run log of the spec")
    args = ap.parse_args()

    from vkctask.expect import LogSeries, evaluate
    from vkctask.log import LogReader
    from vkctask.sim import run_spec
    from vkctask.spec import load_spec

    spec = load_spec(args.spec)
    tmp = tempfile.TemporaryDirectory()
    if args.log is None:
        log_path = Path(tmp.name) / "run.mcap"
        run_spec(spec, log_path=log_path, duration=args.duration, expect=False)
    else:
        log_path = Path(args.log)
    size = log_path.stat().st_size
    reader = LogReader(log_path)
    print(
        f"{spec.name}: {reader.duration:.2f} s logged, {reader.message_count} messages, "
        f"{size / 1e6:.1f} MB, {len(spec.expect)} claims; load {os.getloadavg()[0]:.2f}"
    )

    ways = {
        "mcap reader (baseline)": lambda: legacy(),
        "chunk reader": lambda: legacy(chunks=True),
        "chunk reader + msgspec": lambda: contextlib.nullcontext(),
    }
    wall: dict[str, list[float]] = {k: [] for k in ways}
    cpu: dict[str, list[float]] = {k: [] for k in ways}
    lines: dict[str, list[str]] = {}
    for _ in range(args.repeat):
        for name, way in ways.items():
            with way():
                t0, c0 = time.perf_counter(), _cpu()
                outcomes = evaluate(spec.expect, LogSeries.open(str(log_path)), None)
                wall[name].append(time.perf_counter() - t0)
                cpu[name].append(_cpu() - c0)
            got = [o.line() for o in outcomes]
            if lines.setdefault("", got) != got:
                raise SystemExit(f"{name}: outcomes differ from the baseline's:\n{got}")
    base = statistics.median(wall["mcap reader (baseline)"])
    print(f"\nexpect: evaluation, in process (median of {args.repeat}):")
    print(f"  {'way':<26} {'wall s':>8} {'cpu s':>8} {'ratio':>7}")
    for name in ways:
        w, c = statistics.median(wall[name]), statistics.median(cpu[name])
        print(f"  {name:<26} {w:8.3f} {c:8.3f} {w / base:7.3f}")

    commands = {
        "vkc check LOG": ["check", str(log_path)],
        "vkc check LOG SPEC": ["check", str(log_path), args.spec],
        "vkc info LOG": ["info", str(log_path)],
    }
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    bench = str(Path(__file__).resolve().parent)
    load = os.getloadavg()[0]
    print(f"\nfresh processes, end to end (median of {args.repeat}; load {load:.2f}):")
    print(f"  {'command':<22} {'baseline s':>11} {'now s':>8} {'ratio':>7}")
    for label, argv in commands.items():
        times: dict[bool, list[float]] = {True: [], False: []}
        for _ in range(args.repeat):
            for old in (True, False):
                code = _CHILD.format(bench=bench, legacy=old, argv=argv)
                t0 = time.perf_counter()
                proc = subprocess.run(
                    [sys.executable, "-c", code], env=env, capture_output=True, text=True
                )
                times[old].append(time.perf_counter() - t0)
                if proc.returncode not in (0, 1):
                    raise SystemExit(f"{label} failed ({proc.returncode}):\n{proc.stderr}")
        b, n = statistics.median(times[True]), statistics.median(times[False])
        print(f"  {label:<22} {b:11.3f} {n:8.3f} {n / b:7.3f}")
    tmp.cleanup()


if __name__ == "__main__":
    main()
