"""The block logger in process: what a logged tick costs against the control tick, and the two
ways of handing a block's messages to the MCAP file.

    python benchmarks/bench_blocks.py [--spec specs/pr2_fig5.yaml] [--seconds 10]

One process runs the spec's controller tick by tick (steps and integration, as ``vkc run``)
with every tick kept by :class:`vkctask.sim.blocks.BlockRecorder` (with the wrench it was
stepped with, before the state advances, as ``vkc run`` keeps it) and a block written every
simulated second, and times, per tick: the control step, keeping the row (``tick``), taking
the block's rows (``take``: the kept rows as plain arrays, the raw rows expanded,
:mod:`vkctask.sim.row_plan`) and writing the blocks (``write``: reports, metrics, /tf,
encoding, MCAP, compression), the last two spread over the block's ticks; logging is keep +
take + write. Blocks alternate between the two ways of adding a tick's messages to the
file, so both are measured in the same run on the same ticks: one ``write_encoded`` call per
message (the baseline) and one ``write_encoded_tick`` per tick. Prints medians over the
blocks (µs per tick) and logging / control.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig5.yaml"))
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds")
    args = ap.parse_args()

    from vkctask.controller import Controller
    from vkctask.log import LogWriter
    from vkctask.sim.block_process import spec_scene
    from vkctask.sim.blocks import BlockRecorder
    from vkctask.sim.scenario import wrench_scenario
    from vkctask.spec import load_spec

    spec = load_spec(args.spec)
    c = Controller.from_spec(spec)
    n = round(args.seconds / c.dt)
    per_block = round(1.0 / c.dt)
    scen = wrench_scenario(spec, c.dt, n * c.dt)
    control, keep, take = [], [], []
    write: dict[str, list[float]] = {"per message": [], "per tick": []}
    with tempfile.TemporaryDirectory() as tmp:
        log = LogWriter(Path(tmp) / "bench.mcap").open()
        batched = log.write_encoded_tick

        def per_message(t: float, messages: Sequence[tuple[str, bytes]]) -> None:
            for topic, data in messages:
                log.write_encoded(topic, t, data)

        scene = spec_scene(spec, c)
        scene.register(log)
        scene.write_static(log)
        rec = BlockRecorder(c, log, scene=scene, block_seconds=float("inf"))
        state = c.initial_state()
        for k in range(n):
            # as vkc run's loop (vkctask/sim/runner.py): the tick kept with the wrench it was
            # stepped with, before the state advances
            t0 = time.perf_counter()
            wrench = scen.at_tick(k)
            cmd = c.step(state, wrench, k * c.dt, report=False)
            t1 = time.perf_counter()
            rec.tick(k * c.dt, state, wrench, cmd)
            t2 = time.perf_counter()
            state = c.integrate(state, cmd)
            control.append(t1 - t0 + time.perf_counter() - t2)
            keep.append(t2 - t1)
            if (k + 1) % per_block == 0:
                way = "per tick" if (k + 1) // per_block % 2 else "per message"
                log.write_encoded_tick = batched if way == "per tick" else per_message  # type: ignore[method-assign]
                t3 = time.perf_counter()
                kept = rec.take()
                t4 = time.perf_counter()
                assert kept is not None
                rec.write(kept)
                take.append((t4 - t3) / per_block)
                write[way].append((time.perf_counter() - t4) / per_block)
        rec.flush()
        log.close()
    step = statistics.median(control) * 1e6
    row = statistics.median(keep) * 1e6
    print(
        f"spec {Path(args.spec).name}: {n} ticks, a block every {per_block} ticks; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; median µs per tick"
    )
    print(f"control (step + integration)        {step:8.1f}")
    print(f"keep the row (tick)                 {row:8.1f}   {row / step:5.2f} of control")
    took = statistics.median(take) * 1e6
    print(f"take the block's rows (take)        {took:8.1f}   {took / step:5.2f} of control")
    row += took
    base = statistics.median(write["per message"]) * 1e6
    for way, times in write.items():
        w = statistics.median(times) * 1e6
        print(
            f"write the blocks, {way:<12}       {w:8.1f}   ×{w / base:4.2f}   "
            f"logging {row + w:7.1f} = {(row + w) / step:5.2f} of control  ({len(times)} blocks)"
        )


if __name__ == "__main__":
    main()
