"""``vkc sweep``: the speed-up of 2 workers over 1, and each executor's overhead per run.

    python benchmarks/bench_sweep.py [--spec specs/pr2_fig4_vkc.yaml] [--repeat 3]
        [--runs 6] [--duration 1.0] [--tiny-runs 12] [--no-dask]

* speed-up: a study of ``--runs`` runs of ``--duration`` s (a noise wrench, one seed per run)
  on 1 and on 2 workers, for the local executor and a local Dask cluster; the ratio of the
  study's wall times (the goal is ≥ 1.8 on 2 cores);
* overhead per run: a study of ``--tiny-runs`` runs of 0.05 s on 1 worker, against the same
  runs done in this process by ``run_spec`` on already loaded specs (the baseline, measured in
  the same benchmark): (study wall time − Σ baseline) / runs. It includes what an executor adds
  to a run: process start (amortised), scheduling, result transport, the spec load and the
  metrics file (the goal is ≤ 0.3 s).

Every study goes to a fresh folder (nothing is reused). Prints medians over ``--repeat``. The
machine may be shared: a busy second core lowers the speed-up, so read it with the load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vkctask.sim import run_spec  # noqa: E402
from vkctask.spec import load_spec  # noqa: E402
from vkctask.study import (  # noqa: E402
    CliOptions,
    Plan,
    make_executor,
    plan_study,
    run_study,
    study_from_spec,
)


def _plan(spec: str, runs: int, duration: float, out: Path) -> Plan:
    options = CliOptions(
        sets=[
            f"simulation.duration={duration}",
            "simulation.wrench={type: noise, std: [1, 1, 1, 0.2, 0.2, 0.2]}",
        ],
        repeats=runs,
        seed_paths=["simulation.wrench.seed"],
    )
    return plan_study(study_from_spec(spec, options, name="bench"), out, resume=False)


def _study_time(kind: str, workers: int, plan: Plan) -> float:
    t0 = time.perf_counter()
    result = run_study(plan, make_executor(kind, workers))
    wall = time.perf_counter() - t0
    if result.counts.get("ok", 0) != len(plan.tasks):
        raise SystemExit(f"benchmark study failed: {dict(result.counts)} of {len(plan.tasks)}")
    return wall


def _baseline(plan: Plan, tmp: Path) -> float:
    """Σ of run_spec over the plan's runs in this process, specs loaded beforehand."""
    specs = [load_spec(t.spec, t.overrides) for t in plan.tasks]
    run_spec(specs[0], log_path=tmp / "warm.mcap")  # first-call costs are not a run's
    total = 0.0
    for k, spec in enumerate(specs):
        t0 = time.perf_counter()
        run_spec(spec, log_path=tmp / f"base{k}.mcap")
        total += time.perf_counter() - t0
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig4_vkc.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--tiny-runs", type=int, default=12)
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()
    kinds = ["local"] + ([] if args.no_dask else ["dask"])
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start")
    speed: dict[str, list[float]] = {k: [] for k in kinds}
    walls: dict[tuple[str, int], list[float]] = {}
    over: dict[str, list[float]] = {k: [] for k in kinds}
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        for rep in range(args.repeat):
            for kind in kinds:
                t = {}
                for workers in (1, 2):
                    plan = _plan(
                        args.spec, args.runs, args.duration, tmp / f"{kind}{workers}_{rep}"
                    )
                    t[workers] = _study_time(kind, workers, plan)
                    walls.setdefault((kind, workers), []).append(t[workers])
                speed[kind].append(t[1] / t[2])
                tiny = _plan(args.spec, args.tiny_runs, 0.05, tmp / f"{kind}tiny_{rep}")
                base = _baseline(tiny, tmp)
                study = _study_time(kind, 1, tiny)
                over[kind].append((study - base) / len(tiny.tasks))
    print(f"load average {os.getloadavg()[0]:.1f} at end; medians over {args.repeat} repeats")
    print(f"speed-up study: {args.runs} runs × {args.duration:g} s of {Path(args.spec).name}")
    for kind in kinds:
        w1 = statistics.median(walls[(kind, 1)])
        w2 = statistics.median(walls[(kind, 2)])
        s = statistics.median(speed[kind])
        print(f"  {kind:5s}: 1 worker {w1:6.2f} s, 2 workers {w2:6.2f} s, speed-up {s:.2f}×")
    print(f"overhead study: {args.tiny_runs} runs × 0.05 s on 1 worker, vs run_spec in-process")
    for kind in kinds:
        o = statistics.median(over[kind])
        print(f"  {kind:5s}: {o:.3f} s per run (goal ≤ 0.3 s)")


if __name__ == "__main__":
    main()
