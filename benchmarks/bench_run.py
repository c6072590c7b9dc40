"""A spec's run end to end in a fresh process, with the phase split, against real time.

    python benchmarks/bench_run.py [--spec specs/pr2_fig5.yaml] [--repeat 3] [--duration S]

Each repeat launches a fresh interpreter that runs the spec with every tick logged
(``output.decimation`` as the spec says; pr2_fig5 logs every tick) and reports, measured in
that process:

* imports (vkctask, the spec loader and the runner, from interpreter start),
* start-up (spec load, controller build with its cvxpy problems, log open),
* first tick (wall time from launching the process to the end of the first control tick, and
  the process's CPU time by then: on a loaded machine the wall time counts others' work),
* control (steps and integration) and logging (block recording, reports, metrics, /tf, MCAP),
* end to end (launch to exit, measured by this script), the process's CPU time (on a loaded
  machine wall time counts other people's work too) and its peak RSS.

The repeats share a fresh verification cache (``vkctask/compiler/verified.py``) warmed by one
short run first, whose start-up is printed as the cold start (a spec's first run: the stages'
cvxpy problems built and verified); the repeats are what every later run of the spec costs.

Prints medians over the repeats: seconds, × real time, logging / control, peak memory. A
baseline measured in the same run: the same process with logging off (decimation larger than
the run, and no ``expect:`` claims, which a log without ticks could not satisfy), so the
logging share is measured, not assumed. ``--duration 600`` measures the long
run of the memory goal (peak RSS flat in run length apart from the log file).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, resource, sys, time
t_enter = time.time()
from vkctask.sim import run_spec
from vkctask.spec import load_spec
t_imports = time.time()
first = []
def progress(done, total):
    if not first:
        first.append(time.time())
        first.append(time.process_time())
spec = load_spec(sys.argv[1], overrides=sys.argv[4:])
result = run_spec(spec, log_path=sys.argv[2], duration=float(sys.argv[3]), progress=progress)
s = result.summary
print(json.dumps({
    "enter": t_enter, "imports": t_imports - t_enter, "first_tick": first[0],
    "first_tick_cpu": first[1],
    "startup": s.startup_time, "control": s.control_time + s.engine_time,
    "logging": s.logging_time,
    "sim": s.sim_duration, "ticks": s.ticks,
    "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "cpu": sum(resource.getrusage(resource.RUSAGE_SELF)[:2]),
}))
"""


#: The baseline's overrides: log (almost) nothing and claim nothing about the log.
NO_LOGGING = ["output.decimation=100000000", "expect=[]"]


def run_child(
    spec: str, out: Path, duration: float, overrides: list[str], cache: Path
) -> dict[str, float]:
    t_launch = time.time()
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, spec, str(out), str(duration), *overrides],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), "VKCTASK_CACHE_DIR": str(cache)},
    )
    wall = time.time() - t_launch
    data = json.loads(proc.stdout.strip().splitlines()[-1])
    data["wall"] = wall
    data["first_tick_latency"] = data["first_tick"] - t_launch
    data["log_mb"] = out.stat().st_size / 1e6
    return data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig5.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default: spec)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from vkctask.spec import load_spec

    spec = load_spec(args.spec)
    sim = args.duration if args.duration is not None else spec.simulation.duration
    runs, bare = [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.mcap"
        cache = Path(tmp) / "cache"  # a fresh verification cache (vkctask/compiler/verified.py)
        # The first run of a spec builds and verifies its stages' cvxpy problems: cold start.
        cold = run_child(args.spec, out, 0.05, [], cache)
        for _ in range(args.repeat):  # interleaved: logged, then the no-logging baseline
            runs.append(run_child(args.spec, out, sim, [], cache))
            # expect=[]: a windowed claim rejects a decimation that logs no tick in its window
            bare.append(run_child(args.spec, out, sim, NO_LOGGING, cache))

    def med(rows: list[dict[str, float]], key: str) -> float:
        return statistics.median(r[key] for r in rows)

    wall, ctrl, logt = med(runs, "wall"), med(runs, "control"), med(runs, "logging")
    load = os.getloadavg()[0]
    print(
        f"spec {Path(args.spec).name}: {sim:g} s simulated at {spec.controller.rate_hz:g} Hz, "
        f"every tick logged; median of {args.repeat} fresh processes; load average {load:.1f} "
        f"on {os.cpu_count()} cores"
    )
    print(f"end to end (launch → exit)            {wall:7.2f} s   {sim / wall:6.1f}× real time")
    cpu = med(runs, "cpu")
    print(f"  CPU time of the process             {cpu:7.2f} s   {sim / cpu:6.1f}× real time")
    print(f"  imports                             {med(runs, 'imports'):7.2f} s")
    print(f"  start-up (spec, build, log open)    {med(runs, 'startup'):7.2f} s")
    print(f"  first tick after launch             {med(runs, 'first_tick_latency'):7.2f} s")
    print(f"    CPU time of the process to then   {med(runs, 'first_tick_cpu'):7.2f} s")
    print(
        f"  cold start (the spec's first run, stages verified with cvxpy): start-up "
        f"{cold['startup']:.2f} s, first tick {cold['first_tick_latency']:.2f} s after launch"
    )
    print(f"  control (steps + integration)       {ctrl:7.2f} s   {sim / ctrl:6.1f}× real time")
    print(f"  logging (blocks, reports, MCAP)     {logt:7.2f} s   {logt / ctrl:6.2f} of control")
    print(f"  peak RSS                            {med(runs, 'maxrss_mb'):7.0f} MB")
    print(f"  log file                            {med(runs, 'log_mb'):7.1f} MB")
    print(
        f"baseline, no logging: end to end      {med(bare, 'wall'):7.2f} s; "
        f"control {med(bare, 'control'):.2f} s; peak RSS {med(bare, 'maxrss_mb'):.0f} MB"
    )
    print(
        "goals: ≥ 20× real time end to end (moonshot 50×); logging ≤ 0.3 of control; "
        "first tick ≤ 0.5 s; peak memory of a 600 s run ≤ 300 MB"
    )


if __name__ == "__main__":
    main()
