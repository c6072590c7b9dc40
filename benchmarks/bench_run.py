"""``vkc run`` on the paper's 20 s scenario at 200 Hz, end to end, split into start-up,
control and logging.

    python benchmarks/bench_run.py [--spec specs/pr2_fig5.yaml] [--repeat 3]

* end to end: the ``vkc run`` command in a fresh process (interpreter and imports included),
  wall time from launch to exit;
* split: ``run_spec`` in this process, which measures start-up (controller build, log open),
  control (steps and integration) and logging (reports, metrics, JSON, MCAP) separately;
* baseline in the same run: the same loop without logging (``output.decimation`` larger than
  the run), so the logging share is measured, not assumed.

Prints medians over the repeats: times in s, × real time, and logging / control.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vkctask.sim import run_spec  # noqa: E402
from vkctask.spec import load_spec  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig5.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    spec = load_spec(args.spec)
    sim = spec.simulation.duration
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.mcap"
        e2e = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "vkctask", "run", args.spec, "-q", "-o", str(out)],
                check=True,
                stdout=subprocess.DEVNULL,
            )
            e2e.append(time.perf_counter() - t0)
        splits = []
        for _ in range(args.repeat):
            s = run_spec(spec, log_path=out).summary
            splits.append((s.startup_time, s.control_time, s.logging_time))
        quiet = load_spec(args.spec, overrides=["output.decimation=1000000"])
        bare = []
        for _ in range(args.repeat):
            s = run_spec(quiet, log_path=out).summary
            bare.append(s.control_time + s.logging_time)
        size = out.stat().st_size
    start, ctrl, logt = (statistics.median(x) for x in zip(*splits, strict=True))
    wall = statistics.median(e2e)
    print(f"spec {Path(args.spec).name}: {sim:g} s simulated at {spec.controller.rate_hz:g} Hz")
    print(f"end to end (vkc run, fresh process)   {wall:7.2f} s   {sim / wall:6.1f}× real time")
    print(f"  start-up (build, log open)          {start:7.2f} s")
    print(f"  control (steps + integration)       {ctrl:7.2f} s   {sim / ctrl:6.1f}× real time")
    print(f"  logging (reports, metrics, MCAP)    {logt:7.2f} s   {logt / ctrl:6.2f} of control")
    print(f"baseline: same loop, no logging       {statistics.median(bare):7.2f} s")
    print(f"log size (last run, no logging)       {size / 1e6:7.2f} MB")
    print("goals: ≥ 20× real time end to end; logging ≤ 0.5 of control")


if __name__ == "__main__":
    main()
