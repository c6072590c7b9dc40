"""The paper's 20 s Fig. 5 scenario on the mujoco engine against the kinematic engine.

    python benchmarks/bench_mujoco.py [--spec specs/pr2_fig5.yaml] [--repeat 3]

Both engines run ``run_spec`` on the same spec in this process, interleaved (kinematic, mujoco,
kinematic, ...), so machine load hits both alike. Per engine, medians over the repeats: the
wall time of the run (start-up included: controller build, and for mujoco the model build and
its 0.5 s settling), × real time, and the split into control, engine (integration or physics)
and logging. The ratio mujoco / kinematic is the price of physics in the loop. A third line
times the physics alone: the mujoco engine stepped with zero commands for the same simulated
time, no controller and no log. Goal: mujoco ≥ 5× real time end to end.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vkctask.controller import Controller  # noqa: E402
from vkctask.sim import run_spec  # noqa: E402
from vkctask.sim.engines.mujoco import MujocoEngine  # noqa: E402
from vkctask.spec import load_spec  # noqa: E402


def physics_only(spec_path: str, duration: float) -> float:
    """Wall time of the physics alone: ``advance`` under zero commands for ``duration``."""
    spec = load_spec(spec_path, overrides=["simulation.engine=mujoco"])
    c = Controller.from_spec(spec)
    engine = MujocoEngine(c, spec)
    state = engine.initial_state()
    cmd = c.step(state, np.zeros(6), 0.0, report=False)
    cmd.qdot[:] = 0.0
    zero = np.zeros(6)
    n = round(duration / c.dt)
    t0 = time.perf_counter()
    for _ in range(n):
        engine.sense(zero)
        state = engine.advance(state, cmd, zero)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig5.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    specs = {
        "kinematic": load_spec(args.spec),
        "mujoco": load_spec(args.spec, overrides=["simulation.engine=mujoco"]),
    }
    sim = specs["kinematic"].simulation.duration
    rows: dict[str, list[tuple[float, float, float, float]]] = {k: [] for k in specs}
    phys: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for name, spec in specs.items():
                t0 = time.perf_counter()
                s = run_spec(spec, log_path=Path(tmp) / f"{name}.mcap").summary
                wall = time.perf_counter() - t0
                rows[name].append((wall, s.control_time, s.engine_time, s.logging_time))
            phys.append(physics_only(args.spec, sim))
    med = {k: [statistics.median(x) for x in zip(*v, strict=True)] for k, v in rows.items()}
    print(f"spec {Path(args.spec).name}: {sim:g} s simulated; medians of {args.repeat} runs")
    print(f"{'engine':10} {'wall s':>8} {'× RT':>7} {'control':>8} {'engine':>8} {'logging':>8}")
    for name, (wall, ctrl, eng, logt) in med.items():
        print(f"{name:10} {wall:8.2f} {sim / wall:7.1f} {ctrl:8.2f} {eng:8.2f} {logt:8.2f}")
    p = statistics.median(phys)
    print(f"physics alone (zero commands, no controller, no log): {p:.2f} s, {sim / p:.1f}× RT")
    print(f"ratio mujoco / kinematic (wall): {med['mujoco'][0] / med['kinematic'][0]:.2f}")
    print("goal: mujoco ≥ 5× real time end to end")


if __name__ == "__main__":
    main()
