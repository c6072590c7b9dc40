"""``vkc sweep``: the speed-up of 2 workers over 1, and each executor's overhead per run.

    python benchmarks/bench_sweep.py [--spec specs/pr2_fig4_vkc.yaml] [--repeat 3]
        [--runs 8] [--duration 1.0] [--tiny-runs 12] [--no-dask]

A study's wall time is a fixed start-up (local: the forkserver starts and imports vkctask,
cvxpy, DAQP, yourdfpy, once per process, measured first as the "cold start"; the workers'
first runs; Dask: a local cluster and its workers start, for every study) plus its runs. On a
short study the start-up, paid once whatever the worker count, caps the ratio of wall times
below 2 even when the workers scale perfectly, so the benchmark reports both:

* **speed-up**: a study of ``--runs`` runs of ``--duration`` s (a noise wrench, one seed per
  run) on 1 and on 2 workers, for the local executor and a local Dask cluster.
  ``wall`` is the ratio of the whole study's wall times (start-up included: what a user of a
  study this short sees); ``steady`` is the ratio of the throughputs once every worker has
  finished its first run (runs per second between the w-th and the last completion), which
  is what the wall ratio tends to as the study grows (the goal: ≥ 1.8 on 2 cores).
  ``start-up`` is the wall time not explained by that throughput (wall − runs / throughput).
* **overhead per run**: a study of ``--tiny-runs`` runs of 0.05 s on 1 worker, against the same
  runs done in this process by ``run_spec`` on already loaded specs (the baseline, measured in
  the same benchmark). ``amortised`` = (study wall − Σ baseline) / runs, start-up included;
  ``marginal`` = (1 / throughput − mean baseline run): what one more run costs beyond its
  simulation (scheduling, result transport, the spec load, the metrics file). The goal is
  ≤ 0.3 s.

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
from dataclasses import dataclass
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


@dataclass
class Timing:
    """One study: its wall time and the throughput after every worker's first run."""

    wall: float
    rate: float  # runs per second between the w-th and the last completion
    runs: int

    @property
    def startup(self) -> float:
        """The wall time the steady throughput does not explain."""
        return self.wall - self.runs / self.rate


def _study(kind: str, workers: int, plan: Plan) -> Timing:
    done: list[float] = []
    t0 = time.perf_counter()
    result = run_study(
        plan,
        make_executor(kind, workers),
        on_record=lambda _: done.append(time.perf_counter() - t0),
    )
    wall = time.perf_counter() - t0
    n = len(plan.tasks)
    if result.counts.get("ok", 0) != n:
        raise SystemExit(f"benchmark study failed: {dict(result.counts)} of {n}")
    if n < workers + 2:
        raise SystemExit(f"--runs must be at least {workers + 2} to measure a throughput")
    done.sort()
    rate = (n - workers) / (done[-1] - done[workers - 1])
    return Timing(wall, rate, n)


def _baseline(plan: Plan, tmp: Path) -> list[float]:
    """run_spec of each of the plan's runs in this process, specs loaded beforehand."""
    specs = [load_spec(t.spec, t.overrides) for t in plan.tasks]
    run_spec(specs[0], log_path=tmp / "warm.mcap")  # first-call costs are not a run's
    out = []
    for k, spec in enumerate(specs):
        t0 = time.perf_counter()
        run_spec(spec, log_path=tmp / f"base{k}.mcap")
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    """Measure both executors (see the module docstring) and print medians."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig4_vkc.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--tiny-runs", type=int, default=12)
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()
    kinds = ["local"] + ([] if args.no_dask else ["dask"])
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start")
    runs: dict[tuple[str, int], list[Timing]] = {}
    tiny: dict[str, list[tuple[float, float, float]]] = {k: [] for k in kinds}
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        # The forkserver starts once per process (every `vkc sweep` pays it once); start it
        # here so that the first measured local study does not carry it alone.
        cold = _study("local", 1, _plan(args.spec, 3, 0.05, tmp / "cold"))
        print(f"local cold start (forkserver imports, once per process): {cold.startup:.2f} s")
        for rep in range(args.repeat):
            for kind in kinds:
                for workers in (1, 2):
                    out = tmp / f"{kind}{workers}_{rep}"
                    plan = _plan(args.spec, args.runs, args.duration, out)
                    runs.setdefault((kind, workers), []).append(_study(kind, workers, plan))
                plan = _plan(args.spec, args.tiny_runs, 0.05, tmp / f"{kind}tiny_{rep}")
                base = _baseline(plan, tmp)
                t = _study(kind, 1, plan)
                n = len(plan.tasks)
                amortised = (t.wall - sum(base)) / n
                marginal = 1.0 / t.rate - statistics.mean(base)
                tiny[kind].append((amortised, marginal, t.startup))
    med = statistics.median
    print(f"load average {os.getloadavg()[0]:.1f} at end; medians over {args.repeat} repeats")
    print(f"speed-up study: {args.runs} runs × {args.duration:g} s of {Path(args.spec).name}")
    for kind in kinds:
        one, two = runs[(kind, 1)], runs[(kind, 2)]
        wall = med([a.wall / b.wall for a, b in zip(one, two, strict=True)])
        steady = med([b.rate / a.rate for a, b in zip(one, two, strict=True)])
        print(
            f"  {kind:5s}: 1 worker {med([t.wall for t in one]):6.2f} s "
            f"(start-up {med([t.startup for t in one]):5.2f} s), "
            f"2 workers {med([t.wall for t in two]):6.2f} s "
            f"(start-up {med([t.startup for t in two]):5.2f} s); "
            f"speed-up wall {wall:.2f}×, steady {steady:.2f}× (goal ≥ 1.8)"
        )
    print(f"overhead study: {args.tiny_runs} runs × 0.05 s on 1 worker, vs run_spec in-process")
    for kind in kinds:
        a = med([x[0] for x in tiny[kind]])
        m = med([x[1] for x in tiny[kind]])
        s = med([x[2] for x in tiny[kind]])
        print(
            f"  {kind:5s}: amortised {a:.3f} s per run, marginal {m:.3f} s per run "
            f"(goal ≤ 0.3 s); start-up {s:.2f} s per study"
        )


if __name__ == "__main__":
    main()
