"""How the control tick grows: against degrees of freedom and against constraint rows.

    python benchmarks/bench_scaling.py [--ticks 300] [--plot scaling.png]

* **DOF**: generated dual-arm robots (a torso yaw joint, two arms of 3 … 12 revolute joints
  with axes cycling z, y, x), run with the twoarm_vkc controller (VKC method, two stages),
  plus the shipped twoarm and PR2 (pr2_fig5) specs;
* **rows**: pr2_fig5 with 1 … 32 cylinder obstacles in its obstacle constraint (one row
  each, in stage 1; the extra pillars stand far away, so every tick solves the same task).

Each configuration replays its own closed-loop run (the ticks recorded first, then timed,
``Controller.step(report=False)``), the configurations interleaved tick by tick so the
machine's load hits them alike. Prints a table of medians (µs) and, for the row sweep, the
least-squares slope (µs per row) and the log-log growth exponent (1 = linear); with
``--plot`` writes both curves to a PNG. The machine is shared: read the shape, not the µs.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vkctask.controller import Controller  # noqa: E402
from vkctask.sim.scenario import wrench_scenario  # noqa: E402
from vkctask.spec import load_spec  # noqa: E402

AXES = ("0 0 1", "0 1 0", "1 0 0")


def dual_arm_urdf(n: int) -> str:
    """A torso yaw joint and two arms of ``n`` revolute joints each, tool frames at the tips."""
    links = ["base_link", "torso_link"]
    joints = [
        '<joint name="torso_yaw_joint" type="revolute"><parent link="base_link"/>'
        '<child link="torso_link"/><origin xyz="0 0 0.5"/><axis xyz="0 0 1"/>'
        '<limit lower="-2" upper="2" effort="1" velocity="1"/></joint>'
    ]
    seg = 0.6 / n
    for side, y in (("right", -0.25), ("left", 0.25)):
        parent = "torso_link"
        for k in range(n):
            link = f"{side}_link{k}"
            links.append(link)
            origin = f"0 {y} 0.1" if k == 0 else f"{seg} 0 0"
            joints.append(
                f'<joint name="{side}_joint{k}" type="revolute"><parent link="{parent}"/>'
                f'<child link="{link}"/><origin xyz="{origin}"/><axis xyz="{AXES[k % 3]}"/>'
                '<limit lower="-2.5" upper="2.5" effort="1" velocity="2"/></joint>'
            )
            parent = link
        links.append(f"{side}_tool")
        joints.append(
            f'<joint name="{side}_tool_joint" type="fixed"><parent link="{parent}"/>'
            f'<child link="{side}_tool"/><origin xyz="{seg} 0 0"/></joint>'
        )
    body = "".join(f'<link name="{name}"/>' for name in links) + "".join(joints)
    return f'<?xml version="1.0"?><robot name="dual{n}">{body}</robot>'


def write_spec(data: dict, path: Path) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def dof_specs(tmp: Path) -> list[tuple[str, Path]]:
    base = yaml.safe_load((ROOT / "specs" / "twoarm_vkc.yaml").read_text())
    out = []
    for n in range(3, 13):
        urdf = tmp / f"dual{n}.urdf"
        urdf.write_text(dual_arm_urdf(n))
        data = copy.deepcopy(base)
        data["name"] = f"dual_2x{n}"
        data["robot"]["urdf"] = str(urdf)
        data["robot"]["initial"] = {
            f"{side}_joint{k}": (0.4 if k % 2 else -0.3) * (1 if side == "right" else -1)
            for side in ("right", "left")
            for k in range(n)
        }
        out.append((f"2×{n}", write_spec(data, tmp / f"dual{n}.yaml")))
    twoarm = copy.deepcopy(base)
    twoarm["robot"]["urdf"] = str(ROOT / "robots" / "twoarm" / "twoarm.urdf")
    out.append(("twoarm", write_spec(twoarm, tmp / "twoarm.yaml")))
    out.append(("PR2 (pr2_fig5)", ROOT / "specs" / "pr2_fig5.yaml"))
    return out


def row_specs(tmp: Path) -> list[tuple[int, Path]]:
    base = yaml.safe_load((ROOT / "specs" / "pr2_fig5.yaml").read_text())
    base["robot"]["urdf"] = str(ROOT / "robots" / "pr2" / "pr2.urdf")
    out = []
    for count in (1, 2, 4, 8, 16, 32):
        data = copy.deepcopy(base)
        obstacles = [data["simulation"]["obstacles"][0]]
        for k in range(1, count):
            angle = 2 * np.pi * k / count
            obstacles.append(
                {
                    "type": "cylinder",
                    "name": f"far{k}",
                    "center": [float(20 * np.cos(angle)), float(20 * np.sin(angle))],
                    "radius": 0.3,
                }
            )
        data["simulation"]["obstacles"] = obstacles
        for stage in data["controller"]["stages"]:
            for c in stage["constraints"]:
                if c["type"] == "obstacle":
                    c["obstacles"] = [o["name"] for o in obstacles]
        out.append((count, write_spec(data, tmp / f"rows{count}.yaml")))
    return out


def prepare(path: Path, ticks: int):
    spec = load_spec(path)
    c = Controller.from_spec(spec)
    scen = wrench_scenario(spec, c.dt, ticks * c.dt)
    state, states = c.initial_state(), []
    for k in range(ticks):
        w = scen.at_tick(k)
        states.append((state, w, k * c.dt))
        cmd = c.step(state, w, k * c.dt, report=False)
        state = c.integrate(state, cmd)
    rows = sum(g.rows for s in c.stages for g in s.template.groups)
    return c, states, rows


def time_interleaved(configs, repeat: int = 2) -> list[np.ndarray]:
    clock = time.perf_counter_ns
    out: list[list[int]] = [[] for _ in configs]
    for c, states, _ in configs:  # warm-up
        for s, w, t in states[:20]:
            c.step(s, w, t, report=False)
    for _ in range(repeat):
        for k in range(max(len(st) for _, st, _ in configs)):
            for i, (c, states, _) in enumerate(configs):
                s, w, t = states[k % len(states)]
                t0 = clock()
                c.step(s, w, t, report=False)
                out[i].append(clock() - t0)
    return [np.asarray(x) / 1e3 for x in out]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=300)
    ap.add_argument("--plot", default=None, help="write the two curves to this PNG")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        dof = [(label, prepare(p, args.ticks)) for label, p in dof_specs(tmp)]
        rows = [(count, prepare(p, args.ticks)) for count, p in row_specs(tmp)]
    t_dof = time_interleaved([cfg for _, cfg in dof])
    t_rows = time_interleaved([cfg for _, cfg in rows])
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; medians in µs")
    print(f"{'robot':16} {'nq':>4} {'nu':>4} {'rows':>5} {'median µs':>10} {'p90 µs':>8}")
    dof_x, dof_y = [], []
    for (label, (c, _, nrows)), t in zip(dof, t_dof, strict=True):
        med = float(np.median(t))
        print(
            f"{label:16} {c.model.nq:4d} {c.robot.nu:4d} {nrows:5d} {med:10.1f} "
            f"{np.percentile(t, 90):8.1f}"
        )
        if label.startswith("2×"):
            dof_x.append(c.model.nq)
            dof_y.append(med)
    print()
    print(f"{'obstacles':>9} {'rows':>5} {'median µs':>10} {'p90 µs':>8}")
    rx, ry = [], []
    for (count, (_, _, nrows)), t in zip(rows, t_rows, strict=True):
        med = float(np.median(t))
        rx.append(nrows)
        ry.append(med)
        print(f"{count:9d} {nrows:5d} {med:10.1f} {np.percentile(t, 90):8.1f}")
    slope, icept = np.polyfit(rx, ry, 1)
    expo = np.polyfit(np.log(rx), np.log(ry), 1)[0]
    dslope = np.polyfit(dof_x, dof_y, 1)[0]
    print()
    print(f"rows: {slope:.2f} µs per row over a {icept:.0f} µs base; log-log exponent {expo:.2f}")
    print(f"DOF (generated robots): {dslope:.2f} µs per joint")
    print("goal: cost growing no faster than linearly in rows (exponent ≤ 1)")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
        a.plot(dof_x, dof_y, "o-")
        a.set_xlabel("robot joints (generated dual arm 2×3 … 2×12 + torso)")
        a.set_ylabel("tick median [µs]")
        a.set_title("tick vs degrees of freedom")
        b.plot(rx, ry, "o-")
        b.set_xlabel("constraint rows (1 … 32 obstacles on pr2_fig5)")
        b.set_ylabel("tick median [µs]")
        b.set_title(f"tick vs rows (exponent {expo:.2f})")
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
