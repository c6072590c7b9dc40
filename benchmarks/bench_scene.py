"""Cost of the 3D scene per logged tick: the /scene/wrench and /scene/vkc messages and the
``object`` frame, built one tick at a time and for a block of ticks.

Run with ``python benchmarks/bench_scene.py [--ticks N] [--block B]``. Prints median µs per
tick (built and JSON-encoded, no MCAP) and, as the baseline measured in the same run, the
encoding of the tick's 24-transform ``/tf`` message (PR2 sizes; protobuf, one message at a
time). Repeats interleave the
variants so that the shared machine's noise hits them alike.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from vkctask.log import encode_json, scene
from vkctask.log.protobuf import FrameTransformsEncoder
from vkctask.model.lie import exp_so3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--block", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    n, b = args.ticks, args.block
    rng = np.random.default_rng(0)
    t = np.arange(n) * 0.005
    w = np.stack([np.sin(t)] * 6, axis=1) * (0, 2, 2, 1, 0, 0)
    g1 = np.array([np.eye(4)] * n)
    g1[:, :3, :3] = [exp_so3(rng.normal(size=3)) for _ in range(n)]
    g1[:, :3, 3] = rng.normal(size=(n, 3))
    g2 = g1 @ np.array([np.eye(4)] * n)
    g2[:, 1, 3] += 0.02
    t_pv = rng.normal(size=(n, 3))
    arrows = scene.WrenchArrows.for_samples("vkc", w)
    frames = [(f"parent_{k}", f"child_{k}") for k in range(24)]
    tf_values = rng.normal(size=(n, 24, 7))

    tf = FrameTransformsEncoder(frames)

    def tf_tick() -> None:  # one message at a time, as LogWriter.write_transform_values
        for k in range(n):
            tf.encode_one(k * 5_000_000, tf_values[k])

    def scene_tick() -> None:
        for k in range(n):
            encode_json(arrows.update(t[k], w[k]))
            encode_json(scene.vkc_update("torso", t[k], *t_pv[k].tolist()))
            scene.object_pose(g1[k], g2[k])

    def scene_block() -> None:
        for s in range(0, n, b):
            sl = slice(s, s + b)
            for m in arrows.updates(t[sl], w[sl]):
                encode_json(m)
            for m in scene.vkc_updates("torso", t[sl], t_pv[sl]):
                encode_json(m)
            scene.object_poses(g1[sl], g2[sl])

    variants: dict[str, Callable[[], None]] = {
        "baseline: /tf encode (24 transforms)": tf_tick,
        "scene, one tick at a time": scene_tick,
        f"scene, blocks of {b} ticks": scene_block,
    }
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(args.repeats):
        for name, fn in variants.items():
            t0 = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - t0) / n * 1e6)
    base = statistics.median(times["baseline: /tf encode (24 transforms)"])
    print(f"{n} ticks, {args.repeats} interleaved repeats; median µs per tick (ratio to baseline)")
    for name, values in times.items():
        med = statistics.median(values)
        print(f"  {name:<40} {med:8.1f} µs  ({med / base:.2f}×)")


if __name__ == "__main__":
    main()
