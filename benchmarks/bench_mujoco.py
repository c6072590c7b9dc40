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

    python benchmarks/bench_mujoco.py --fresh 3     # also `vkc run` in fresh processes

``--fresh N`` adds what a user's command costs, beside the in-process runs (which it does not
replace): ``vkc run specs/pr2_fig5.yaml`` and ``vkc run specs/pr2_fig5_mujoco.yaml`` (the same
robot, controller and scenario on the mujoco engine, with its own claims), each in a fresh
interpreter, interleaved, ``N`` times; medians of the wall time from launch to exit
(interpreter start, imports, spec load, start-up, the run, the ``expect:`` evaluation and the
output), × real time. As in ``bench_run.py``, vkctask's bytecode is compiled first (as any
install leaves it), and the runs share a fresh verification cache that one short run of
each spec warms first (a spec's first run builds and verifies its cvxpy problems, once).

``--startup N`` times the engine's model build and its whole construction (the build, MjData
and the settling) N times in this process; ``--imports N`` MuJoCo's import in fresh
interpreters; ``--options`` MuJoCo option variants against the shipped options.

    python benchmarks/bench_mujoco.py --against c9f4e45     # also the engine of that commit

``--against REV`` adds the engine alone, old against new: one closed-loop mujoco run's
commands are recorded, then replayed open loop (``sense`` + ``advance`` only, which is the
engine's whole work; the physics is deterministic, so both replay the same trajectory)
through this tree's engine and through ``vkctask/sim/engines/mujoco.py`` with its model
builder ``mujoco_model.py`` as they were at ``REV`` (``git show``), ``--repeat`` times;
medians of the process time per tick, their ratio, the part of it in ``mj_step`` per
physics step (and its ratio), and the largest difference of the replayed joint positions.
"""

from __future__ import annotations

import argparse
import compileall
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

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


def record_commands(spec_path: str, duration: float) -> list[tuple[Any, np.ndarray]]:
    """``(command's q̇ and χ̇, applied wrench)`` per tick of a closed-loop mujoco run."""
    from vkctask.sim.scenario import wrench_scenario

    spec = load_spec(spec_path, overrides=["simulation.engine=mujoco"])
    c = Controller.from_spec(spec)
    engine = MujocoEngine(c, spec)
    scenario = wrench_scenario(spec, c.dt, duration)
    state = engine.initial_state()
    out = []
    for k in range(round(duration / c.dt)):
        applied = scenario.at_tick(k)
        cmd = c.step(state, engine.sense(applied), k * c.dt, report=False)
        state = engine.advance(state, cmd, applied)
        # what an engine reads of a command, copied (the controller may reuse its buffers)
        out.append((SimpleNamespace(qdot=cmd.qdot.copy(), chi_dot=cmd.chi_dot.copy()), applied))
    return out


def _module_at(rev: str, path: str, name: str) -> Any:
    """The module ``path`` as it was at git revision ``rev`` (loaded from ``git show``)."""
    text = subprocess.run(
        ["git", "show", f"{rev}:{path}"], cwd=ROOT, check=True, capture_output=True, text=True
    ).stdout
    file = Path(tempfile.mkdtemp()) / f"{name}.py"
    file.write_text(text)
    spec = importlib.util.spec_from_file_location(name, file)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # a dataclass looks its module up while being defined
    spec.loader.exec_module(module)
    return module


def engine_at(rev: str) -> type:
    """``MujocoEngine`` as it was at git revision ``rev``, with the model builder of ``rev``
    too (both files loaded from ``git show``), so that a change of the model is compared
    as well as a change of the engine.
    """
    model = _module_at(rev, "vkctask/sim/engines/mujoco_model.py", f"mujoco_model_{rev}")
    engine = _module_at(rev, "vkctask/sim/engines/mujoco.py", f"mujoco_engine_{rev}")
    engine.build_mujoco_model = model.build_mujoco_model
    engine.import_mujoco = model.import_mujoco
    return engine.MujocoEngine  # type: ignore[no-any-return]


def replay_both(
    engines: dict[str, type], spec_path: str, ticks: list[tuple[Any, np.ndarray]]
) -> tuple[dict[str, float], dict[str, float], dict[str, np.ndarray]]:
    """Process time of each engine's ``sense`` + ``advance`` over the recorded ticks, the
    engines stepped in lockstep (their order alternating tick by tick, so that a change of
    machine load hits both alike), the part of it in ``mj_step`` per physics step, and each
    one's final ``q``.
    """
    spec = load_spec(spec_path, overrides=["simulation.engine=mujoco"])
    c = Controller.from_spec(spec)
    live = {name: cls(c, spec) for name, cls in engines.items()}
    steps = {name: _StepClock(e._mj) for name, e in live.items()}
    for name, e in live.items():
        e._mj = steps[name]  # from here on (the settling is not timed)
    states = {name: e.initial_state() for name, e in live.items()}
    spent = dict.fromkeys(live, 0.0)
    order = list(live)
    clock = time.process_time
    for cmd, applied in ticks:
        for name in order:
            e = live[name]
            t0 = clock()
            e.sense(applied)
            states[name] = e.advance(states[name], cmd, applied)
            spent[name] += clock() - t0
        order.reverse()
    per_step = {name: steps[name].spent / (len(ticks) * e.mm.substeps) for name, e in live.items()}
    return spent, per_step, {name: s.q for name, s in states.items()}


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


def end_to_end(spec_path: str, repeat: int) -> None:
    """Both engines' whole runs, interleaved, and the mujoco engine's split (module doc)."""
    specs = {
        "kinematic": load_spec(spec_path),
        "mujoco": load_spec(spec_path, overrides=["simulation.engine=mujoco"]),
    }
    sim = specs["kinematic"].simulation.duration
    rows: dict[str, list[tuple[float, ...]]] = {k: [] for k in specs}
    split: list[tuple[float, float, float, int]] = []
    phys: list[float] = []
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeat):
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
            phys.append(physics_only(spec_path, sim))
    load1 = os.getloadavg()
    med = {k: [statistics.median(x) for x in zip(*v, strict=True)] for k, v in rows.items()}
    print(f"spec {Path(spec_path).name}: {sim:g} s simulated; medians of {repeat} runs")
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


def engine_against(spec_path: str, rev: str, repeat: int) -> None:
    """The engine alone, this tree's against ``rev``'s, on one recorded run (module doc)."""
    old_cls = engine_at(rev)
    sim = load_spec(spec_path).simulation.duration
    ticks = record_commands(spec_path, sim)
    load0 = os.getloadavg()
    times: dict[str, list[float]] = {"old": [], "new": []}
    step_times: dict[str, list[float]] = {"old": [], "new": []}
    finals: dict[str, np.ndarray] = {}
    for _ in range(repeat):
        spent, per_step, finals = replay_both(
            {"old": old_cls, "new": MujocoEngine}, spec_path, ticks
        )
        for name, t in spent.items():
            times[name].append(t)
            step_times[name].append(per_step[name])
    old, new = (statistics.median(times[k]) for k in ("old", "new"))
    s_old, s_new = (statistics.median(step_times[k]) for k in ("old", "new"))
    n = len(ticks)
    print(
        f"engine alone, {n} recorded ticks replayed (process time, medians of {repeat}; load "
        f"{load0[0]:.2f} -> {os.getloadavg()[0]:.2f}): {rev} {1e6 * old / n:.0f} µs/tick, "
        f"this tree {1e6 * new / n:.0f} µs/tick, ratio {new / old:.2f}; of which mj_step "
        f"{1e6 * s_old:.1f} and {1e6 * s_new:.1f} µs/step, ratio {s_new / s_old:.2f}; final q "
        f"differs by {np.abs(finals['new'] - finals['old']).max():.1g}"
    )


class _StepClock:
    """A stand-in for the ``mujoco`` module that times ``mj_step`` (process time)."""

    def __init__(self, mujoco: Any) -> None:
        self._mujoco = mujoco
        self.spent = 0.0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._mujoco, name)

    def mj_step(self, m: Any, d: Any, nstep: int = 1) -> None:
        t0 = time.process_time()
        self._mujoco.mj_step(m, d, nstep)
        self.spent += time.process_time() - t0


def option_variants() -> dict[str, dict[str, int | float]]:
    """MuJoCo ``opt`` fields to try against the shipped ones."""
    import mujoco

    solver, integ, off = mujoco.mjtSolver, mujoco.mjtIntegrator, mujoco.mjtDisableBit
    return {
        "solver PGS": {"solver": int(solver.mjSOL_PGS)},
        "solver CG": {"solver": int(solver.mjSOL_CG)},
        "integrator implicitfast": {"integrator": int(integ.mjINT_IMPLICITFAST)},
        "integrator implicit": {"integrator": int(integ.mjINT_IMPLICIT)},
        "Euler, damping explicit": {"disableflags": int(off.mjDSBL_EULERDAMP)},
        "iterations 3": {"iterations": 3},
        "tolerance 1e-6": {"tolerance": 1e-6},
        "no warmstart": {"disableflags": int(off.mjDSBL_WARMSTART)},
        "no contact stage": {"disableflags": int(off.mjDSBL_CONTACT)},
        "no joint limits": {"disableflags": int(off.mjDSBL_LIMIT)},
        "no constraint islands": {"disableflags": int(off.mjDSBL_ISLAND)},
    }


def options_against_shipped(spec_path: str, repeat: int) -> None:
    """Each option variant in lockstep with the shipped options over one recorded run."""
    import mujoco

    import vkctask.sim.engines.mujoco as engine_module
    from vkctask.sim.physics_log import physics_row

    sim = load_spec(spec_path).simulation.duration
    ticks = record_commands(spec_path, sim)
    spec = load_spec(spec_path, overrides=["simulation.engine=mujoco"])
    c = Controller.from_spec(spec)
    names = vars(engine_module)  # the engine module's globals: its build_mujoco_model
    shipped_build = names["build_mujoco_model"]

    def engine_with(opts: dict[str, int | float]) -> tuple[MujocoEngine, _StepClock]:
        def build(*a: Any, **k: Any) -> Any:
            mm = shipped_build(*a, **k)
            for key, value in opts.items():
                setattr(mm.model.opt, key, value)
            return mm

        names["build_mujoco_model"] = build
        try:
            e = MujocoEngine(c, spec)
        finally:
            names["build_mujoco_model"] = shipped_build
        clock = _StepClock(mujoco)
        e._mj = clock
        return e, clock

    substeps = spec.simulation.mujoco.physics_rate_hz / spec.controller.rate_hz
    steps = len(ticks) * substeps
    load0 = os.getloadavg()
    print(
        f"options, {len(ticks)} recorded ticks replayed, each variant in lockstep with the "
        f"shipped options (mj_step process time, medians of {repeat}); largest differences "
        "from the shipped options' replay:"
    )
    for name, opts in option_variants().items():
        ratios, cost = [], []
        diverged = ""
        dq = df = ds = 0.0
        for _ in range(repeat):
            try:
                (base, base_clock), (var, var_clock) = engine_with({}), engine_with(opts)
                engines = [base, var]
                states = [base.initial_state(), var.initial_state()]
                order = [0, 1]
                for cmd, applied in ticks:
                    for i in order:  # alternating, so that neither always steps first
                        engines[i].sense(applied)
                        states[i] = engines[i].advance(states[i], cmd, applied)
                    order.reverse()
                    sample_b, sample_v = base.sample(), var.sample()
                    assert sample_b is not None and sample_v is not None
                    pb, pv = physics_row(sample_b), physics_row(sample_v)
                    df = max(df, abs(float(np.linalg.norm(pv[:3]) - np.linalg.norm(pb[:3]))))
                    ds = max(ds, float(np.abs(pv[12:18] - pb[12:18]).max()))
                    dq = max(dq, float(np.abs(states[1].q - states[0].q).max()))
            except Exception as err:  # a variant that diverges is a result, not a crash
                diverged = f"diverged: {str(err).splitlines()[0]}"
                break
            ratios.append(var_clock.spent / base_clock.spent)
            cost.append(var_clock.spent / steps)
        if diverged:
            print(f"  {name:22} {diverged}")
            continue
        print(
            f"  {name:22} {1e6 * statistics.median(cost):6.1f} µs/step, ratio "
            f"{statistics.median(ratios):.2f}; |Δq| {dq:.1e} rad, |Δ internal force| {df:.1e} N, "
            f"|Δ sensed wrench| {ds:.1e}"
        )
    print(f"load average {load0[0]:.2f} -> {os.getloadavg()[0]:.2f} (1 min)")


def import_cost(n: int) -> None:
    """MuJoCo's import in fresh interpreters, the engine's way and plainly (each child times
    only its import of MuJoCo, after the same vkctask import).
    """
    head = "import time, vkctask.sim.engines.mujoco_model as m; t = time.perf_counter(); "
    tail = "; print(time.perf_counter() - t)"
    ways = {
        "import_mujoco()": head + "m.import_mujoco()" + tail,
        "import mujoco": head + "import mujoco" + tail,
    }
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    times: dict[str, list[float]] = {k: [] for k in ways}
    load0 = os.getloadavg()
    for _ in range(n):
        for name, code in ways.items():
            out = subprocess.run(
                [sys.executable, "-c", code], cwd=ROOT, env=env, check=True, capture_output=True
            )
            times[name].append(float(out.stdout))
    med = {k: statistics.median(v) for k, v in times.items()}
    print(
        f"MuJoCo's import in a fresh interpreter (medians of {n}; load {load0[0]:.2f} -> "
        f"{os.getloadavg()[0]:.2f}): the engine's import_mujoco() {med['import_mujoco()']:.3f} s,"
        f" plain import mujoco {med['import mujoco']:.3f} s, ratio "
        f"{med['import_mujoco()'] / med['import mujoco']:.2f}"
    )


#: A fresh ``vkc`` process: the console script's entry point with these arguments.
VKC = "import sys; sys.argv = ['vkc', *sys.argv[1:]]; from vkctask.launch import main; main()"


def fresh_processes(kinematic_spec: str, mujoco_spec: str, repeat: int) -> None:
    """``vkc run`` of both specs in fresh processes, interleaved (module doc)."""
    compileall.compile_dir(ROOT / "vkctask", quiet=1)  # as any install leaves it
    specs = {"kinematic": kinematic_spec, "mujoco": mujoco_spec}
    sims = {k: load_spec(v).simulation.duration for k, v in specs.items()}
    walls: dict[str, list[float]] = {k: [] for k in specs}
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "VKCTASK_CACHE_DIR": f"{tmp}/cache"}

        def launch(name: str, *extra: str) -> float:
            args = ["run", specs[name], "-o", f"{tmp}/{name}.mcap", "-q", *extra]
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, "-c", VKC, *args], env=env, capture_output=True, text=True
            )
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                raise SystemExit(f"vkc {' '.join(args)} exited {proc.returncode}:\n{proc.stdout}")
            return wall

        for name in specs:  # the verification cache warmed: a spec's first run, once
            launch(name, "--duration", "0.05")
        load0 = os.getloadavg()
        for _ in range(repeat):
            for name in specs:
                walls[name].append(launch(name))
    load1 = os.getloadavg()
    print(
        f"fresh process `vkc run -q` (launch to exit, medians of {repeat}; load average "
        f"{load0[0]:.2f} -> {load1[0]:.2f}):"
    )
    med = {k: statistics.median(v) for k, v in walls.items()}
    for name, wall in med.items():
        print(
            f"  {name:10} {Path(specs[name]).name:22} {wall:6.2f} s  {sims[name] / wall:5.1f}× RT"
        )
    print(f"  ratio mujoco / kinematic: {med['mujoco'] / med['kinematic']:.2f}")


def startup_cost(spec_path: str, n: int) -> None:
    """The engine's model build and its whole construction (build, MjData, settling), ``n``
    times in this process after one warm-up (the controller built once).
    """
    import vkctask.sim.engines.mujoco as engine_module

    spec = load_spec(spec_path, overrides=["simulation.engine=mujoco"])
    c = Controller.from_spec(spec)
    MujocoEngine(c, spec)  # MuJoCo imported, first-use costs paid
    names = vars(engine_module)
    shipped_build = names["build_mujoco_model"]
    builds: list[float] = []

    def timed_build(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        mm = shipped_build(*a, **k)
        builds.append(time.perf_counter() - t0)
        return mm

    whole: list[float] = []
    load0 = os.getloadavg()
    names["build_mujoco_model"] = timed_build
    try:
        for _ in range(n):
            t0 = time.perf_counter()
            MujocoEngine(c, spec)
            whole.append(time.perf_counter() - t0)
    finally:
        names["build_mujoco_model"] = shipped_build
    b, w = statistics.median(builds), statistics.median(whole)
    print(
        f"engine start-up (medians of {n}; load {load0[0]:.2f} -> {os.getloadavg()[0]:.2f}): "
        f"model build {1e3 * b:.1f} ms, whole engine {1e3 * w:.1f} ms (MjData and the "
        f"{spec.simulation.mujoco.settle_time:g} s settling {1e3 * (w - b):.1f} ms)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig5.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--against", metavar="REV", help="also replay the engine of this commit")
    ap.add_argument("--engine-only", action="store_true", help="skip the end-to-end runs")
    ap.add_argument("--options", action="store_true", help="MuJoCo option variants")
    ap.add_argument("--imports", type=int, default=0, metavar="N", help="time MuJoCo's import")
    ap.add_argument(
        "--fresh", type=int, default=0, metavar="N", help="also `vkc run` in N fresh processes"
    )
    ap.add_argument("--mujoco-spec", default=str(ROOT / "specs" / "pr2_fig5_mujoco.yaml"))
    ap.add_argument(
        "--startup", type=int, default=0, metavar="N", help="time the engine's construction"
    )
    args = ap.parse_args()
    if not args.engine_only:
        end_to_end(args.spec, args.repeat)
    if args.fresh:
        fresh_processes(args.spec, args.mujoco_spec, args.fresh)
    if args.options:
        options_against_shipped(args.spec, args.repeat)
    if args.imports:
        import_cost(args.imports)
    if args.startup:
        startup_cost(args.spec, args.startup)
    if args.against:
        engine_against(args.spec, args.against, args.repeat)


if __name__ == "__main__":
    main()
