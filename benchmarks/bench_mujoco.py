"""The paper's 20 s Fig. 5 scenario on the mujoco engine against the kinematic engine.

    python benchmarks/bench_mujoco.py [--spec specs/pr2_fig5.yaml] [--repeat 3]

Both engines run ``run_spec`` on the same spec in this process, interleaved (kinematic, mujoco,
kinematic, ...), so machine load hits both alike. Per engine, medians over the repeats: the
wall time of the run (start-up included: controller build, and for mujoco the model build and
its 0.5 s settling), × real time, and the split into control, engine (integration or physics)
and logging. The ratio mujoco / kinematic is the price of physics in the loop. The mujoco
engine's time is split into its physics periods (``_period``: servo set-points, payload
feed-forward, the ``substeps`` MuJoCo steps), its sensing (``sense``: F/T sensors, weld forces)
and the rest of ``advance`` (read-back, the VKC's integration), timed by wrapping those methods
in this process. A last line times the physics alone: the mujoco engine stepped with zero
commands for the same simulated time, no controller and no log. Goal: mujoco ≥ 5× real time
end to end. The load average is printed before and after.
"""

from __future__ import annotations

import argparse
import os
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


class EngineClock:
    """Wall time spent in the mujoco engine's ``_period`` and ``sense`` (method wrappers)."""

    def __init__(self) -> None:
        self.period = 0.0
        self.sense = 0.0
        self.periods = 0
        self._orig = (MujocoEngine._period, MujocoEngine.sense)

    def __enter__(self) -> EngineClock:
        period, sense = self._orig
        clock = self

        def timed_period(eng: MujocoEngine, qdot: np.ndarray, applied: np.ndarray) -> None:
            t0 = time.perf_counter()
            period(eng, qdot, applied)
            clock.period += time.perf_counter() - t0
            clock.periods += 1

        def timed_sense(eng: MujocoEngine, applied: np.ndarray) -> np.ndarray:
            t0 = time.perf_counter()
            out = sense(eng, applied)
            clock.sense += time.perf_counter() - t0
            return out

        MujocoEngine._period = timed_period  # type: ignore[method-assign,assignment]
        MujocoEngine.sense = timed_sense  # type: ignore[method-assign,assignment]
        return self

    def __exit__(self, *exc: object) -> None:
        MujocoEngine._period, MujocoEngine.sense = self._orig  # type: ignore[method-assign]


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
    rows: dict[str, list[tuple[float, ...]]] = {k: [] for k in specs}
    split: list[tuple[float, float, float, int]] = []
    phys: list[float] = []
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for name, spec in specs.items():
                with EngineClock() as clock:
                    t0 = time.perf_counter()
                    s = run_spec(spec, log_path=Path(tmp) / f"{name}.mcap").summary
                    wall = time.perf_counter() - t0
                rows[name].append(
                    (wall, s.startup_time, s.control_time, s.engine_time, s.logging_time)
                )
                if name == "mujoco":
                    rest = s.engine_time - clock.sense - clock.period
                    split.append((clock.period, clock.sense, rest, clock.periods))
            phys.append(physics_only(args.spec, sim))
    load1 = os.getloadavg()
    med = {k: [statistics.median(x) for x in zip(*v, strict=True)] for k, v in rows.items()}
    print(f"spec {Path(args.spec).name}: {sim:g} s simulated; medians of {args.repeat} runs")
    print(f"load average before {load0[0]:.2f}, after {load1[0]:.2f} (1 min)")
    head = f"{'engine':10} {'wall s':>8} {'× RT':>7} {'startup':>8} {'control':>8}"
    print(f"{head} {'engine':>8} {'logging':>8}")
    for name, (wall, start, ctrl, eng, logt) in med.items():
        print(
            f"{name:10} {wall:8.2f} {sim / wall:7.1f} {start:8.2f} {ctrl:8.2f} {eng:8.2f} "
            f"{logt:8.2f}"
        )
    per, sen, rest, npd = (statistics.median(x) for x in zip(*split, strict=True))
    mj = specs["mujoco"]
    substeps = mj.simulation.mujoco.physics_rate_hz / mj.controller.rate_hz
    print(
        f"mujoco engine: physics periods {per:.2f} s ({npd:.0f} periods of {substeps:g} steps, "
        f"{1e6 * per / (npd * substeps):.0f} µs/step), sensing {sen:.2f} s "
        f"({1e6 * sen / (sim * mj.controller.rate_hz):.0f} µs/tick), "
        f"rest of advance {rest:.2f} s"
    )
    p = statistics.median(phys)
    print(f"physics alone (zero commands, no controller, no log): {p:.2f} s, {sim / p:.1f}× RT")
    print(f"ratio mujoco / kinematic (wall): {med['mujoco'][0] / med['kinematic'][0]:.2f}")
    print("goal: mujoco ≥ 5× real time end to end")


if __name__ == "__main__":
    main()
