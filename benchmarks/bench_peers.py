"""vkctask's control tick against pink's ``solve_ik`` on the same PR2 model, and against the
floor, interleaved tick by tick in one process.

    pip install -e ".[bench]"        # pink (pin-pink) is a benchmark-only extra
    python benchmarks/bench_peers.py [--spec specs/pr2_fig5.yaml] [--ticks 2000] [--repeat 2]

On the recorded states of the spec's scenario (the closed-loop run replayed, so every variant
sees the same configurations), one tick of each variant in turn:

* **vkctask** — ``Controller.step(report=False)``: pinocchio kinematics, every constraint and
  objective of the spec's two stages (Algorithm 1), two persistent DAQP solves;
* **floor** — the same controller with each stage's QP assembled by hand in numpy and handed
  straight to a persistent DAQP model (:class:`benchmarks.baselines.HandQP`): what is left
  when the QP path costs nothing beyond the solver's own data and the copies into it (the
  direct path has no copies, so vkctask can be at or slightly below this floor);
* **pink** — ``pink.solve_ik`` (DAQP through qpsolvers) on the same PR2 (planar base as the
  composite PX·PY·RZ joint, torso locked through ``buildReducedModel``) with comparable work:
  two ``FrameTask`` (the tool frames), a ``RelativeFrameTask`` (the closed loop), a
  ``PostureTask``, ``ConfigurationLimit`` and ``VelocityLimit``; ``Configuration.update(q)``
  (forward kinematics and Jacobians) is part of its tick, as ``forward`` is of ours.

``--against REV`` adds a fourth variant, ``Controller.step(report=False)`` of the vkctask
package as it was at git revision ``REV`` (``git archive`` into a temporary directory, imported
as ``vkctask_rev``), on its own recorded states, and prints this tree's tick over it: what a
change bought, measured in the same run.

The variants run in turn on each tick, in an order rotated tick by tick (the first after another
variant pays for the caches it left). Prints medians and p90 in µs, the ratios in the issue's
goals (tick ≤ 0.7 × pink, moonshot 0.4 ×; ≤ 150 µs median) and the Python-level calls per
vkctask tick (cProfile, one pass after the timing). The machine is shared: the load average
is printed with the result, and only ratios measured in this same run mean anything.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.baselines import HandQP  # noqa: E402
from vkctask.controller import Controller, State  # noqa: E402
from vkctask.sim.scenario import wrench_scenario  # noqa: E402
from vkctask.spec import load_spec  # noqa: E402

#: The order the variants run in, per tick (rotated: see ``main``).
ROTATIONS = ((0, 1, 2), (1, 2, 0), (2, 0, 1))
#: The same with the ``--against`` variant (3).
ROTATIONS4 = ((0, 1, 2, 3), (1, 2, 3, 0), (2, 3, 0, 1), (3, 0, 1, 2))


def package_at(rev: str) -> Any:
    """The ``vkctask`` package as it was at git revision ``rev``, imported as ``vkctask_rev``
    (``git archive`` into a temporary directory, its own imports renamed): a module with its
    ``controller``, ``spec`` and ``sim.scenario`` loaded.
    """
    import importlib
    import re
    import subprocess
    import tarfile
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="bench_peers_"))
    tar = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "vkctask"], check=True, capture_output=True
    ).stdout
    (tmp / "rev.tar").write_bytes(tar)
    with tarfile.open(tmp / "rev.tar") as t:
        t.extractall(tmp, filter="data")
    (tmp / "vkctask").rename(tmp / "vkctask_rev")
    name = re.compile(r"\bvkctask(?=[. ]|$)", re.M)
    for f in (tmp / "vkctask_rev").rglob("*.py"):
        text = f.read_text()
        lines = [
            name.sub("vkctask_rev", ln) if ("import" in ln or '"vkctask.' in ln) else ln
            for ln in text.splitlines(keepends=True)
        ]
        f.write_text("".join(lines))
    sys.path.insert(0, str(tmp))
    for mod in ("controller", "spec", "sim.scenario"):
        importlib.import_module(f"vkctask_rev.{mod}")
    return importlib.import_module("vkctask_rev")


def record_states(
    c: Controller, spec, ticks: int, scenario=wrench_scenario
) -> list[tuple[State, np.ndarray, float]]:
    scen = scenario(spec, c.dt, ticks * c.dt)
    state, out = c.initial_state(), []
    for k in range(ticks):
        w = scen.at_tick(k)
        out.append((state, w, k * c.dt))
        cmd = c.step(state, w, k * c.dt, report=False)
        state = c.integrate(state, cmd)
    return out


class PinkTick:
    """pink's ``solve_ik`` on the spec's robot with 4 tasks and 2 limits (see the module doc)."""

    def __init__(self, spec, controller: Controller) -> None:
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask, PostureTask, RelativeFrameTask

        self.pin, self.pink = pin, pink
        root = pin.JointModelComposite(3)
        for jm in (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelRZ()):
            root.addJoint(jm)
        full = pin.buildModelFromUrdf(str(spec.urdf_path), root)
        locked = dict(spec.robot.locked)
        q_ref = pin.neutral(full)
        for name, value in locked.items():
            q_ref[full.joints[full.getJointId(name)].idx_q] = value
        model = pin.buildReducedModel(full, [full.getJointId(n) for n in locked], q_ref)
        self.model, self.data = model, model.createData()
        vmax = np.asarray(model.velocityLimit, dtype=float).copy()
        vmax[:3] = [1.0, 1.0, 2.0]  # the spec's planar base limits
        model.velocityLimit = vmax
        ours = controller.model
        # our q → pink's q: the base (x, y, θ) into the composite joint, then each joint by name
        # (continuous joints are (cos, sin) in pinocchio).
        self._lin_dst, self._lin_src, self._cs_dst, self._cs_src = [], [], [], []
        base = model.joints[model.getJointId("root_joint")]
        for k, name in enumerate(("base_x", "base_y", "base_theta")):
            self._lin_dst.append(base.idx_q + k)
            self._lin_src.append(ours.index(name))
        for name in ours.joint_names[3:]:
            jm = model.joints[model.getJointId(name)]
            if jm.nq == 2:
                self._cs_dst.append(jm.idx_q)
                self._cs_src.append(ours.index(name))
            else:
                self._lin_dst.append(jm.idx_q)
                self._lin_src.append(ours.index(name))
        self._q = pin.neutral(model)
        r, left = (a.tip for a in controller.robot.arms)
        self.tasks = [
            FrameTask(r, position_cost=1.0, orientation_cost=1.0),
            FrameTask(left, position_cost=1.0, orientation_cost=1.0),
            RelativeFrameTask(left, r, position_cost=1.0, orientation_cost=1.0),
            PostureTask(cost=1e-3),
        ]
        self.limits = [ConfigurationLimit(model), VelocityLimit(model)]
        q0 = self.to_pink(controller.initial_state().q)
        self.configuration = pink.Configuration(model, self.data, q0)
        for task in self.tasks[:3]:
            task.set_target_from_configuration(self.configuration)
        self.tasks[3].set_target(q0)
        # a target a few centimetres away, so the tasks have work to do
        for task in self.tasks[:2]:
            goal = task.transform_target_to_world.copy()
            goal.translation = goal.translation + np.array([0.05, 0.0, 0.05])
            task.set_target(goal)
        self.dt = controller.dt

    def to_pink(self, q: np.ndarray) -> np.ndarray:
        out = self._q.copy()
        out[self._lin_dst] = q[self._lin_src]
        th = q[self._cs_src]
        out[self._cs_dst] = np.cos(th)
        out[np.asarray(self._cs_dst, dtype=int) + 1] = np.sin(th)
        return out

    def __call__(self, q_pink: np.ndarray) -> np.ndarray:
        self.configuration.update(q_pink)
        return self.pink.solve_ik(
            self.configuration, self.tasks, self.dt, solver="daqp", limits=self.limits
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig5.yaml"))
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=2, help="passes over the recorded ticks")
    ap.add_argument("--against", metavar="REV", help="also the tick of vkctask at this commit")
    args = ap.parse_args()
    try:
        import pink  # noqa: F401
    except ImportError:
        sys.exit('bench_peers needs pink: pip install -e ".[bench]"')
    spec = load_spec(args.spec)
    ours = Controller.from_spec(spec)
    floor = Controller.from_spec(spec)
    for stage in floor.stages:
        stage.use(HandQP(stage.template))
    states = record_states(Controller.from_spec(spec), spec, args.ticks)
    peer = PinkTick(spec, ours)
    pink_q = [peer.to_pink(s.q) for s, _, _ in states]

    old, old_states = None, states
    names: tuple[str, ...] = ("vkctask", "floor (hand QP + DAQP)", "pink solve_ik")
    rotations: tuple[tuple[int, ...], ...] = ROTATIONS
    if args.against:
        rev = package_at(args.against)
        old_spec = rev.spec.load_spec(args.spec)
        old = rev.controller.Controller.from_spec(old_spec)
        old_states = record_states(
            rev.controller.Controller.from_spec(old_spec),
            old_spec,
            args.ticks,
            rev.sim.scenario.wrench_scenario,
        )
        names += (f"vkctask at {args.against}",)
        rotations = ROTATIONS4
    clock = time.perf_counter_ns
    times: dict[str, list[float]] = {n: [] for n in names}
    for _ in range(30):  # warm-up: caches, DAQP workspaces
        for (s, w, t), (so, wo, to) in zip(states[:5], old_states[:5], strict=True):
            ours.step(s, w, t, report=False)
            floor.step(s, w, t, report=False)
            if old is not None:
                old.step(so, wo, to, report=False)
        peer(pink_q[0])
    for _ in range(args.repeat):
        for k, ((s, w, t), qp) in enumerate(zip(states, pink_q, strict=True)):
            # The order rotates tick by tick: whichever runs first after another variant
            # pays for the caches that one left, so no variant is always first.
            for i in rotations[k % len(rotations)]:
                t0 = clock()
                if i == 0:
                    cmd = ours.step(s, w, t, report=False)
                elif i == 1:
                    floor.step(s, w, t, report=False)
                elif i == 2:
                    peer(qp)
                else:
                    so, wo, to = old_states[k]
                    old.step(so, wo, to, report=False)
                times[names[i]].append(clock() - t0)
            assert not cmd.fallback, cmd.reason
    med = {n: float(np.median(v)) / 1e3 for n, v in times.items()}
    load = os.getloadavg()
    print(
        f"spec {Path(args.spec).name}: {len(states)} recorded ticks × {args.repeat}, interleaved; "
        f"load average {load[0]:.1f} on {os.cpu_count()} cores"
    )
    print(f"{'':28} {'median µs':>10} {'p90 µs':>10}")
    for n, v in times.items():
        print(f"{n:28} {med[n]:10.1f} {np.percentile(v, 90) / 1e3:10.1f}")
    print()
    ratio = med[names[0]] / med[names[2]]
    print(f"vkctask / pink   = {ratio:5.2f}   (goal ≤ 0.7, moonshot ≤ 0.4)")
    print(f"vkctask / floor  = {med[names[0]] / med[names[1]]:5.2f}")
    print(f"pink / floor     = {med[names[2]] / med[names[1]]:5.2f}")
    print(f"vkctask median   = {med[names[0]]:5.0f} µs (goal ≤ 150 µs on an idle machine)")
    if old is not None:
        print(f"vkctask / vkctask at {args.against} = {med[names[0]] / med[names[3]]:5.3f}")
        print(f"vkctask at {args.against} / pink = {med[names[3]] / med[names[2]]:5.2f}")
    calls = calls_per_tick(ours, states)
    print(f"vkctask calls    = {calls:5.0f} per tick (cProfile, Python level)")


def calls_per_tick(c: Controller, states: list[tuple[State, np.ndarray, float]]) -> float:
    """Function calls cProfile sees in one ``step(report=False)`` (Python functions and the
    C functions called from Python), averaged over the recorded ticks: the tick's glue."""
    import cProfile
    import pstats

    prof = cProfile.Profile()
    prof.enable()
    for s, w, t in states:
        c.step(s, w, t, report=False)
    prof.disable()
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    return float(sum(v[1] for v in stats.values())) / len(states)


if __name__ == "__main__":
    main()
