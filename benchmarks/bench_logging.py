"""Cost of logging one control tick: one message on every topic plus a 20-transform /tf.

Run with ``python benchmarks/bench_logging.py [--ticks N]``. Prints the median time per tick
in µs of the :class:`vkctask.log.LogWriter` (zstd, lz4, uncompressed) and of two baselines
measured in the same run: ``json.dumps`` of the same payloads with no MCAP at all, and the
JSON encoding alone as the writer does it. The payloads have the PR2's sizes (17 joints, a
6-DOF VKC, nine constraint groups, 20 frames). The controller tick is about 250 µs; logging
should stay under half of it.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vkctask.log import LogWriter, encode_json

N_JOINTS = 17
N_FRAMES = 20


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def make_tick(rng: np.random.Generator) -> tuple[dict[str, dict[str, Any]], list[Any]]:
    """Payloads of one tick, by topic, and the /tf transforms."""
    names = [f"joint_{i:02d}_of_the_pr2_arm" for i in range(N_JOINTS)]
    vec = lambda n: rng.normal(size=n).tolist()  # noqa: E731
    groups = [("qp1", "admittance", "eq", 6), ("qp1", "obstacle", "ge", 1)]
    groups += [("qp1", "joint_limits", "le", 3), ("qp1", "velocity_limits", "le", 3)]
    groups += [("qp2", "coordination", "eq", 12), ("qp2", "closed_loop", "eq", 6)]
    groups += [("qp2", "height", "le", 1), ("qp2", "joint_limits", "le", 14)]
    groups += [("qp2", "velocity_limits", "le", 14)]
    constraints = [
        {
            "name": f"{stage}.{kind}",
            "stage": stage,
            "kind": kind,
            "sense": sense,
            "value": vec(n),
            "bound": vec(n),
            "margin": 0.01,
            "slack": vec(n) if kind in ("admittance", "coordination", "height") else [],
            "slack_cost": float(rng.random()),
            "active": bool(rng.random() > 0.5),
            "violation": 0.0,
        }
        for stage, kind, sense, n in groups
    ]
    payloads: dict[str, dict[str, Any]] = {
        "/joint_states": {"name": names, "position": vec(N_JOINTS), "velocity": vec(N_JOINTS)},
        "/vkc": {
            "name": ["vkc_x", "vkc_y", "vkc_z", "vkc_ball_x", "vkc_ball_y", "vkc_ball_z"],
            "position": vec(7),
            "velocity": vec(6),
        },
        "/wrench": {"frame": "virtual_ee", "force": vec(3), "torque": vec(3)},
        "/command": {"name": names, "velocity": vec(N_JOINTS), "fallback": False, "reason": None},
        "/constraints": {"constraints": constraints},
        "/metrics": {
            "manipulability": {"right": float(rng.random()), "left": float(rng.random())},
            "dual_arm_manipulability": float(rng.random()),
            "closed_loop_translation_error": float(rng.random()),
            "closed_loop_rotation_error": float(rng.random()),
            "twist_norm": {"right": float(rng.random()), "left": float(rng.random())},
            "twist_difference_norm": float(rng.random()),
        },
        "/solver": {
            "stages": [
                {
                    "name": s,
                    "status": "optimal",
                    "iterations": 2,
                    "solve_time": 3e-5,
                    "total_time": 8e-5,
                }
                for s in ("qp1", "qp2")
            ],
            "tick_time": 2.4e-4,
            "fallback": False,
            "reason": None,
        },
        "/events": {"kind": "info", "stage": None, "message": "tick"},
    }
    transforms = []
    for i in range(N_FRAMES):
        T = np.eye(4)
        T[:3, :3] = _rotation(rng)
        T[:3, 3] = rng.normal(size=3)
        transforms.append((f"link_{i}", f"link_{i + 1}", T))
    return payloads, transforms


def _median_us(fn: Callable[[int], None], ticks: int) -> float:
    times = []
    for k in range(ticks):
        t0 = time.perf_counter_ns()
        fn(k)
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / 1000.0


def bench_writer(
    ticks: int, compression: str, payloads: dict[str, Any], transforms: list[Any], path: Path
) -> float:
    with LogWriter(path, compression=compression) as log:

        def tick(k: int) -> None:
            t = k * 0.005
            for topic, msg in payloads.items():
                log.write(topic, t, msg)
            log.write_frame_transforms(t, transforms)

        return _median_us(tick, ticks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=5000, help="ticks per measurement")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    payloads, transforms = make_tick(rng)
    tf_dict = {
        "transforms": [
            {
                "timestamp": {"sec": 1, "nsec": 5000000},
                "parent_frame_id": p,
                "child_frame_id": c,
                "translation": dict(zip("xyz", T[:3, 3].tolist(), strict=True)),
                "rotation": dict(zip("xyzw", rng.normal(size=4).tolist(), strict=True)),
            }
            for p, c, T in transforms
        ]
    }
    all_payloads = [*payloads.values(), tf_dict]

    def bare_json(_: int) -> None:
        for msg in all_payloads:
            json.dumps(msg).encode()

    def our_json(_: int) -> None:
        for msg in all_payloads:
            encode_json(msg)

    results: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for compression in ("zstd", "lz4", "none"):
            path = Path(tmp) / f"bench_{compression}.mcap"
            results[f"LogWriter ({compression})"] = bench_writer(
                args.ticks, compression, payloads, transforms, path
            )
            size = path.stat().st_size
            results[f"  file size per tick ({compression}) [bytes]"] = size / args.ticks
    results["baseline: json.dumps of the same dicts, no MCAP"] = _median_us(bare_json, args.ticks)
    results["baseline: encode_json of the same dicts, no MCAP"] = _median_us(our_json, args.ticks)
    raw = sum(len(encode_json(m)) for m in all_payloads)

    base = results["baseline: json.dumps of the same dicts, no MCAP"]
    print(f"ticks: {args.ticks}; JSON per tick: {raw} bytes; {len(all_payloads)} messages")
    for name, value in results.items():
        if name.startswith("  "):
            print(f"{name:<58} {value:10.0f}")
        else:
            ratio = value / base if base > 0 and math.isfinite(base) else float("nan")
            print(f"{name:<58} {value:8.1f} µs/tick (median)  ×{ratio:.2f} of json.dumps")


if __name__ == "__main__":
    main()
