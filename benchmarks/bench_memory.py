"""Peak memory of a run against its length, in fresh processes: is it flat?

    python benchmarks/bench_memory.py [--spec specs/pr2_fig5.yaml] [--durations 60 120 600]

For each simulated duration, one fresh interpreter runs the spec with every tick logged
(``run_spec(duration=...)``, the spec's ``expect:`` claims evaluated on the finished log, as
``vkc run`` does) and reports its resident memory (RSS):

* at the first tick (imports, the built controller, the open log),
* at the last tick (the loop: block recorder, run statistics, the MCAP writer's index),
* the process's peak (``ru_maxrss``), which includes the post-run ``expect:`` evaluation,
* the writer process's (``vkc run`` writes its log in one, ``RunLog``): its RSS at the last
  tick and its peak, and both peaks added (more than the two ever hold at once: the
  ``expect:`` evaluation runs after the writer has ended),

with a verification cache warmed first (so no run imports cvxpy: a spec's later runs), then a
second fresh interpreter checks the log (:func:`vkctask.expect.check_log`, what
``vkc check LOG`` does) and reports its peak. Prints a table and how much each grows per 100 s
of simulated time between the shortest and the longest run (the goal: a 600 s run's peak
≤ 300 MB, flat in run length apart from the log file, which is on disk). Memory does not
depend on the machine's load, so this benchmark need not hold the benchmark lock; the load
average is printed anyway.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD_RUN = r"""
import json, os, resource, sys, time
from vkctask.sim import run_spec
from vkctask.spec import load_spec

def rss_mb(pid="self"):
    with open(f"/proc/{pid}/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20

def children_mb():  # the writer process's RSS (vkc run logs in a writer process)
    total = 0.0
    for task in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{task}/children") as f:
                pids = f.read().split()
        except OSError:
            continue
        for pid in pids:
            try:
                total += rss_mb(pid)
            except OSError:
                pass
    return total

marks = {}
def progress(done, total):
    if done == 1:
        marks["first"] = rss_mb()
    if done == total:
        marks["last"] = rss_mb()
        marks["writer_last"] = children_mb()
        marks["t_loop_end"] = time.perf_counter()
spec = load_spec(sys.argv[1])
result = run_spec(spec, log_path=sys.argv[2], duration=float(sys.argv[3]), progress=progress)
t_end = time.perf_counter()
print(json.dumps({
    "first": marks["first"], "last": marks["last"], "after": rss_mb(),
    "peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "expect_s": t_end - marks["t_loop_end"], "claims": len(result.expectations),
    "ok": result.ok, "log_process": result.summary.log_process,
    "writer_last": marks["writer_last"],
    # the writer has ended (the log is closed): its peak
    "writer_peak": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
}))
"""

CHILD_CHECK = r"""
import json, resource, sys, time
from vkctask.expect import check_log
t0 = time.perf_counter()
result = check_log(sys.argv[1])
print(json.dumps({
    "peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "seconds": time.perf_counter() - t0, "claims": len(result.outcomes),
}))
"""


def child(code: str, *args: str) -> dict[str, float]:
    proc = subprocess.run(
        [sys.executable, "-c", code, *args],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    data: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig5.yaml"))
    ap.add_argument("--durations", type=float, nargs="+", default=[60.0, 120.0, 600.0])
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        # A fresh verification cache, warmed by one short run: every measured run then starts
        # the way a spec's later runs do (no cvxpy; vkctask/compiler/verified.py).
        os.environ["VKCTASK_CACHE_DIR"] = str(Path(tmp) / "cache")
        child(CHILD_RUN, args.spec, str(Path(tmp) / "warm.mcap"), "0.05")
        for d in sorted(args.durations):
            out = Path(tmp) / f"run_{d:g}.mcap"
            t0 = time.perf_counter()
            run = child(CHILD_RUN, args.spec, str(out), str(d))
            check = child(CHILD_CHECK, str(out))
            run["wall"] = time.perf_counter() - t0
            run["log_mb"] = out.stat().st_size / 2**20
            run["check_peak"] = check["peak"]
            run["check_s"] = check["seconds"]
            rows.append((d, run))
            out.unlink()
    print(
        f"spec {Path(args.spec).name}, every tick logged, fresh processes; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; RSS in MiB"
    )
    print(
        f"{'sim s':>7} {'first tick':>10} {'last tick':>10} {'run peak':>9} {'writer last':>11} "
        f"{'writer peak':>11} {'both peaks':>10} {'expect s':>9} "
        f"{'check peak':>10} {'check s':>8} {'log MiB':>8} {'wall s':>7}"
    )
    for d, r in rows:
        both = r["peak"] + r["writer_peak"]
        print(
            f"{d:7g} {r['first']:10.0f} {r['last']:10.0f} {r['peak']:9.0f} "
            f"{r['writer_last']:11.0f} {r['writer_peak']:11.0f} {both:10.0f} {r['expect_s']:9.2f} "
            f"{r['check_peak']:10.0f} {r['check_s']:8.2f} {r['log_mb']:8.1f} {r['wall']:7.0f}"
        )
    if len(rows) > 1:
        (d0, a), (d1, b) = rows[0], rows[-1]
        per = 100.0 / (d1 - d0)
        print(
            f"growth per 100 s simulated ({d0:g} → {d1:g} s): run peak "
            f"{(b['peak'] - a['peak']) * per:+.1f} MiB, writer peak "
            f"{(b['writer_peak'] - a['writer_peak']) * per:+.1f} MiB, loop (last - first tick) "
            f"{((b['last'] - b['first']) - (a['last'] - a['first'])) * per:+.1f} MiB, "
            f"check peak {(b['check_peak'] - a['check_peak']) * per:+.1f} MiB; "
            f"log file {(b['log_mb'] - a['log_mb']) * per:+.1f} MiB"
        )
    print(
        "goal: peak RSS of a 600 s run ≤ 300 MB (the run's and its writer process's peaks "
        "together), flat in run length apart from the log file"
    )


if __name__ == "__main__":
    main()
