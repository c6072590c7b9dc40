"""`vkc run` of a spec end to end in a fresh process, with the phase split, against real time.

    python benchmarks/bench_run.py [--spec specs/pr2_fig5.yaml] [--repeat 3] [--duration S]
                                   [--quiet]

Each repeat launches a fresh interpreter that runs the real command line, ``vkc run SPEC -o
OUT`` (``vkctask.launch.main``, as the ``vkc`` script does; ``--quiet`` adds ``-q``), with
every tick logged (``output.decimation`` as the spec says; pr2_fig5 logs every tick). The
child only wraps, as their modules are first imported, the CLI's spec loading, ``run_spec``
and the first ``Controller.step`` (then the original is put back), to read the clock at
those points; it imports nothing of vkctask ahead of the command. Measured in that process:

* interpreter start (launch to the first line of the child),
* imports and argument parsing (to the CLI's spec load), the spec load,
* start-up (``run_spec``'s: controller build, log open, scene),
* first tick: wall time from launching the process to the end of the first control tick,
  and the CPU time by then of the process and of its main thread (on a loaded machine the
  wall time counts others' work; the process's counts library threads, such as OpenBLAS's
  pool, which spin when they get a core),
* control (steps and integration) and logging (block recording, reports, metrics, /tf, MCAP),
* the time outside those phases: the loop's glue (its clock reads, the progress bar), what
  the run does after handing the last part to the writer and before waiting for it
  (``run_spec``'s ``prepare``: the modules of the claims' evaluation and of the CLI's output,
  imported while the writer finishes), and the ``expect:`` evaluation after the log's close;
  then the CLI's output and exit,
* end to end (launch to exit, measured by this script), the process's CPU time and its peak
  RSS.

The repeats share a fresh vkctask cache (``VKCTASK_CACHE_DIR``) warmed by one short run first,
whose start-up is printed as the cold start (a spec's first run on a machine: the stages'
cvxpy problems built and verified, ``vkctask/compiler/verified.py``; the native kernels
compiled, ``vkctask/native``; the spec validated and recorded, ``vkctask/spec/cache.py``), so
no compile and no verification is ever inside a measured repeat; the repeats are what every
later run of the spec costs.
vkctask's bytecode is compiled first (``compileall``), as any install leaves it: pip compiles
it, and an editable install writes it at the first import unless ``PYTHONDONTWRITEBYTECODE``
is set (it is on the shared development machine, where otherwise every process would compile
vkctask's ~100 modules from source, ~0.2 s).

Prints medians over the repeats: seconds, × real time, logging / control, peak memory (and
the writer process's CPU time and peak RSS: ``vkc run`` writes its log in a writer process,
``RunLog`` in ``vkctask/sim/block_process.py``), and three baselines measured in the same
run, interleaved with the repeats:

* the same run with its log written in the run's own process (``VKC_LOG_PROCESS=0``, what
  ``vkc run`` did before the writer process), so the writer's gain is measured in one run;

* the same run with logging off (decimation larger than the run, and no ``expect:`` claims,
  which a log without ticks could not satisfy), so the logging share is measured, not assumed;
* the import floor: a fresh process that only imports the libraries every run needs (numpy,
  pinocchio, pydantic, PyYAML, lxml, DAQP, mcap) and nothing of vkctask; the first tick is
  also given as a ratio to it.

``--duration 600`` measures the long run of the memory goal (peak RSS flat in run length apart
from the log file).
"""

from __future__ import annotations

import argparse
import compileall
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import atexit, json, resource, sys, time
t_enter = time.time()
import importlib.abc, importlib.machinery

marks = {}
out = {}

def mark(key):
    marks.setdefault(key, (time.time(), time.process_time(), time.thread_time()))

def wrap(fn, key, keep=False):
    def wrapper(*args, **kwargs):
        mark(key + ".in")
        result = fn(*args, **kwargs)
        mark(key + ".out")
        if keep:
            out[key] = result
        return result
    return wrapper

def patch(name, module):
    if name == "vkctask.sim.block_process":  # the last part's hand-over (or the close)
        close, flush = module.RunLog.close, module.RunLog.flush  # follows the last tick at once
        def closing(self):
            mark("last_tick")
            mark("close.in")
            try:
                return close(self)
            finally:
                mark("close.out")
        def flushing(self):
            mark("last_tick")
            try:
                return flush(self)
            finally:
                mark("flush.out")
        module.RunLog.close, module.RunLog.flush = closing, flushing
    if name == "vkctask.cli.spec_load":
        module.load_spec_from_cli = wrap(module.load_spec_from_cli, "spec")
    elif name == "vkctask.sim.runner":
        module.run_spec = wrap(module.run_spec, "run", keep=True)
    elif name == "vkctask.controller":
        cls = module.Controller
        step = cls.step
        def first_step(self, *args, **kwargs):
            cmd = step(self, *args, **kwargs)
            mark("first_tick")
            cls.step = step  # every later tick calls the original directly
            return cmd
        cls.step = first_step

class Hook(importlib.abc.MetaPathFinder):
    names = {
        "vkctask.cli.spec_load", "vkctask.sim.runner", "vkctask.controller",
        "vkctask.sim.block_process",
    }

    def find_spec(self, name, path, target=None):
        if name not in self.names:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        loader = spec.loader
        exec_module = loader.exec_module
        def patched(module):
            exec_module(module)
            patch(name, module)
        loader.exec_module = patched
        return spec

sys.meta_path.insert(0, Hook())
sys.argv = ["vkc", "run", *sys.argv[1:]]

def report():  # at exit: the vkc entry point ends the process itself (vkctask.launch.finish)
    t_exit = time.time()
    s = out["run"].summary
    print(json.dumps({
        "enter": t_enter, "marks": marks, "exit": t_exit,
        "startup": s.startup_time, "control": s.control_time + s.engine_time,
        "logging": s.logging_time, "wall_in_run": s.wall_time,
        "sim": s.sim_duration, "ticks": s.ticks,
        "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "cpu": sum(resource.getrusage(resource.RUSAGE_SELF)[:2]),
        "log_process": s.log_process, "log_close": s.log_close_time,
        # the writer process (ended and waited for when the log closed)
        "writer_cpu": sum(resource.getrusage(resource.RUSAGE_CHILDREN)[:2]),
        "writer_maxrss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
    }), flush=True)

atexit.register(report)
from vkctask.launch import main
main()  # the real entry point, as the vkc script runs it: its exit is measured too
"""

#: The writer process's probe: the ``sitecustomize`` of the processes this script starts
#: (their ``PYTHONPATH`` leads with its folder; no other ``sitecustomize`` is installed), which
#: acts only in ``vkc run``'s writer process when ``VKC_BENCH_WRITER`` names a file: a spawned
#: writer (``python -c`` of ``vkctask.log_child.CHILD``, whose arguments are two pipe
#: descriptors), or one forked from the run (``vkctask.log_child.prefork``: the probe is in
#: the run's process then, and its marks start at the fork, where the writer's CPU time starts
#: too). It wraps, as ``vkctask.log.offload`` is first imported, the writer's main, its preload
#: imports, its log's open and setup, each command it applies and its close, and writes their
#: clock times (and its CPU time at each) to that file as the writer ends (``os._exit``).
#: Nothing of the writer's work changes, nor of the run's (the wrapped functions are the
#: writer's only).
WRITER_PROBE = r"""
import os, sys
_OUT = os.environ.get("VKC_BENCH_WRITER")
if _OUT:
    import json, time, importlib.abc, importlib.machinery
    _t0 = time.time()
    _pid = os.getpid()
    _marks = {"start": (_t0, time.process_time())}
    _busy = [0.0, 0, None, None]  # seconds applying commands, how many, first start, last end

    def _mark(key):
        _marks.setdefault(key, (time.time(), time.process_time()))

    def _patch(m):
        main, worker = m._child_main, m._Worker
        init, apply, close = worker.__init__, worker.apply, worker.close
        real = m.importlib

        class _Imports:  # the preload, as _child_main imports it
            @staticmethod
            def import_module(name):
                _mark("preload.in")
                try:
                    return real.import_module(name)
                finally:
                    _marks["preload.out"] = (time.time(), time.process_time())

        def child_main(*a):
            if os.getpid() != _pid:  # forked from the run: the writer starts here
                _marks.clear()
                _marks["start"] = (time.time(), time.process_time())
            _mark("main")  # numpy and vkctask.log imported, the pipes open
            exit_ = os._exit

            def _exit(code):
                _mark("exit")
                with open(_OUT, "w") as f:
                    json.dump({"marks": _marks, "busy": _busy}, f)
                exit_(code)

            os._exit = _exit
            return main(*a)

        def w_init(self, *a, **k):
            _mark("open")
            init(self, *a, **k)
            _mark("ready")

        many = worker.submit_many
        _inside = [False]  # in submit_many, whose payloads alone it applies one by one

        def _busy_for(t, e, n):
            _busy[0] += e - t
            _busy[1] += n
            _busy[2] = t if _busy[2] is None else _busy[2]
            _busy[3] = e

        def w_apply(self, cmd):
            if _inside[0]:
                return apply(self, cmd)
            t = time.time()
            apply(self, cmd)
            _busy_for(t, time.time(), 1)

        def w_many(self, payloads):  # submits that waited together: each a command
            t = time.time()
            _inside[0] = True
            try:
                many(self, payloads)
            finally:
                _inside[0] = False
            _busy_for(t, time.time(), len(payloads))

        def w_close(self):
            _mark("close")
            close(self)
            _mark("closed")

        m.importlib = _Imports
        m._child_main = child_main
        worker.__init__, worker.apply, worker.close = w_init, w_apply, w_close
        worker.submit_many = w_many

    class _Hook(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name != "vkctask.log.offload":
                return None
            spec = importlib.machinery.PathFinder.find_spec(name, path)
            exec_module = spec.loader.exec_module

            def patched(module):
                exec_module(module)
                _patch(module)

            spec.loader.exec_module = patched
            return spec

    sys.meta_path.insert(0, _Hook())
"""

#: What every run imports: the import floor a first tick cannot beat.
FLOOR = r"""
import resource, time, json
t_enter = time.time()
import numpy, pinocchio, pydantic, yaml, lxml.etree, daqp, mcap.writer
print(json.dumps({
    "enter": t_enter, "done": time.time(), "cpu": time.process_time(), "thread": time.thread_time()
}))
"""

#: The baseline's overrides: log (almost) nothing and claim nothing about the log.
NO_LOGGING = ["output.decimation=100000000", "expect=[]"]


#: Where the log is written: the default (a writer process, ``RunLog``) and, as the baseline
#: measured in the same run, the run's own process.
IN_PROCESS = {"VKC_LOG_PROCESS": "0"}


def _env(cache: Path, extra: dict[str, str] | None = None) -> dict[str, str]:
    # the writer's probe (WRITER_PROBE, written beside the cache) leads the path
    path = os.pathsep.join([str(cache.parent / "probe"), str(ROOT)])
    env = {**os.environ, "PYTHONPATH": path, "VKCTASK_CACHE_DIR": str(cache)}
    env.pop("VKC_LOG_PROCESS", None)
    env.pop("VKC_BENCH_WRITER", None)
    return {**env, **(extra or {})}


def _writer_timeline(path: Path, t_launch: float, last_tick: float) -> dict[str, float]:
    """The writer process's timeline (WRITER_PROBE's file), in seconds after launch."""
    if not path.exists():
        return {}
    data = json.loads(path.read_text())
    m, (busy, count, first, last) = data["marks"], data["busy"]
    out = {f"writer_{k.replace('.', '_')}": m[k][0] - t_launch for k in m}
    out.update({f"writer_cpu_{k.replace('.', '_')}": m[k][1] for k in m})
    out["writer_busy"] = busy
    out["writer_commands"] = count
    if first is not None:
        out["writer_first_command"] = first - t_launch
        out["writer_last_command"] = last - t_launch
        # how long the writer still wrote after the run's last tick
        out["writer_behind"] = last - last_tick
    return out


def run_child(
    spec: str,
    out: Path,
    duration: float,
    overrides: list[str],
    cache: Path,
    quiet: bool,
    env: dict[str, str] | None = None,
) -> dict[str, float]:
    """One fresh ``vkc run`` process; its phases in seconds."""
    args = [spec, "-o", str(out), "--duration", repr(duration)]
    args += [a for o in overrides for a in ("--set", o)] + (["--quiet"] if quiet else [])
    probe = cache.parent / "probe"
    probe.mkdir(exist_ok=True)
    (probe / "sitecustomize.py").write_text(WRITER_PROBE)
    timeline = cache.parent / "writer.json"
    timeline.unlink(missing_ok=True)
    t_launch = time.time()
    proc = subprocess.run(
        # -P: not the working directory first on sys.path (python -c puts it there), which
        # would import another tree's vkctask when this script is run from that tree
        [sys.executable, "-P", "-c", CHILD, *args],
        capture_output=True,
        text=True,
        env={**_env(cache, env), "VKC_BENCH_WRITER": str(timeline)},
    )
    wall = time.time() - t_launch
    if proc.returncode != 0:
        raise SystemExit(f"vkc run failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    data = json.loads(proc.stdout.strip().splitlines()[-1])
    m = data.pop("marks")
    run_time = m["run.out"][0] - m["run.in"][0]
    return {
        **data,
        "wall": wall,
        "interpreter": data["enter"] - t_launch,
        "imports": m["spec.in"][0] - data["enter"],
        "spec_load": m["spec.out"][0] - m["spec.in"][0],
        "first_tick_latency": m["first_tick"][0] - t_launch,
        "first_tick_cpu": m["first_tick"][1],
        "first_tick_thread": m["first_tick"][2],
        "evaluation": run_time - data["wall_in_run"],
        # of it: run_spec's prepare (the claims' and the output's imports, after the last
        # part's hand-over, while the writer finishes the file) and what follows the close
        "prepare": m["close.in"][0] - m.get("flush.out", m["close.in"])[0],
        "after_close": m["run.out"][0] - m["close.out"][0],
        "exit": t_launch + wall - m["run.out"][0],
        "log_mb": out.stat().st_size / 1e6,
        "cpu_total": data["cpu"] + data["writer_cpu"],
        "rss_total": data["maxrss_mb"] + (data["writer_maxrss_mb"] if data["log_process"] else 0),
        "last_tick": m["last_tick"][0] - t_launch,
        **_writer_timeline(timeline, t_launch, m["last_tick"][0]),
    }


def run_floor(cache: Path) -> dict[str, float]:
    """The import floor in a fresh process: wall from launch and CPU when done."""
    t_launch = time.time()
    proc = subprocess.run(
        [sys.executable, "-P", "-c", FLOOR],
        check=True,
        capture_output=True,
        text=True,
        env=_env(cache),
    )
    data = json.loads(proc.stdout.strip().splitlines()[-1])
    return {"wall": data["done"] - t_launch, "cpu": data["cpu"], "thread": data["thread"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig5.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default: spec)")
    ap.add_argument("--quiet", action="store_true", help="vkc run -q (no progress bar, table)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from vkctask.spec import load_spec

    spec = load_spec(args.spec)
    sim = args.duration if args.duration is not None else spec.simulation.duration
    compileall.compile_dir(ROOT / "vkctask", quiet=1)  # as any install leaves it (module doc)
    runs, inproc, bare, floor = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.mcap"
        cache = Path(tmp) / "cache"  # a fresh verification cache (vkctask/compiler/verified.py)
        # The first run of a spec builds and verifies its stages' cvxpy problems, compiles the
        # native kernels and records the validated spec, all in this cache: the cold start.
        cold = run_child(args.spec, out, 0.05, [], cache, args.quiet)
        # interleaved: logged (writer process), logged in process, no logging, import floor
        for _ in range(args.repeat):
            runs.append(run_child(args.spec, out, sim, [], cache, args.quiet))
            inproc.append(run_child(args.spec, out, sim, [], cache, args.quiet, IN_PROCESS))
            # expect=[]: a windowed claim rejects a decimation that logs no tick in its window
            bare.append(run_child(args.spec, out, sim, NO_LOGGING, cache, args.quiet))
            floor.append(run_floor(cache))

    def med(rows: list[dict[str, float]], key: str) -> float:
        return statistics.median(r[key] for r in rows)

    wall, ctrl, logt = med(runs, "wall"), med(runs, "control"), med(runs, "logging")
    load = os.getloadavg()[0]
    mode = "vkc run -q" if args.quiet else "vkc run"
    print(
        f"{mode} {Path(args.spec).name}: {sim:g} s simulated at {spec.controller.rate_hz:g} Hz, "
        f"every tick logged; median of {args.repeat} fresh processes; load average {load:.1f} "
        f"on {os.cpu_count()} cores"
    )
    print(f"end to end (launch → exit)            {wall:7.2f} s   {sim / wall:6.1f}× real time")
    cpu = med(runs, "cpu")
    print(f"  CPU time of the process             {cpu:7.2f} s   {sim / cpu:6.1f}× real time")
    if all(r["log_process"] for r in runs):
        print(f"  CPU time of the writer process      {med(runs, 'writer_cpu'):7.2f} s")
    for label, key in [
        ("interpreter start", "interpreter"),
        ("imports, argument parsing", "imports"),
        ("spec load", "spec_load"),
        ("start-up (build, log open, scene)", "startup"),
    ]:
        print(f"  {label:<36}{med(runs, key):7.2f} s")
    first, first_cpu = med(runs, "first_tick_latency"), med(runs, "first_tick_cpu")
    first_thread = med(runs, "first_tick_thread")
    fw, fc, ft = med(floor, "wall"), med(floor, "cpu"), med(floor, "thread")
    print(f"  first tick after launch             {first:7.2f} s   {first / fw:6.2f}× the floor")
    ratio = first_cpu / fc
    print(f"    CPU time of the process to then   {first_cpu:7.2f} s   {ratio:6.2f}× the floor")
    ratio = first_thread / ft
    print(f"    CPU time of its main thread       {first_thread:7.2f} s   {ratio:6.2f}× the floor")
    print(
        f"  cold start (the spec's first run: stages verified, kernels compiled): start-up "
        f"{cold['startup']:.2f} s, first tick {cold['first_tick_latency']:.2f} s after launch "
        f"({cold['first_tick_cpu']:.2f} s CPU)"
    )
    print(f"  control (steps + integration)       {ctrl:7.2f} s   {sim / ctrl:6.1f}× real time")
    print(f"  logging (blocks, reports, MCAP)     {logt:7.2f} s   {logt / ctrl:6.2f} of control")
    close = med(runs, "log_close")
    rest = (logt - close) / ctrl
    print(
        f"    closing the log after the last tick {close:6.2f} s   (the rest {rest:.2f} of control)"
    )
    prep, after = med(runs, "prepare"), med(runs, "after_close")
    glue = med(runs, "evaluation") - prep - after
    print(f"  outside the phases above            {med(runs, 'evaluation'):7.2f} s")
    print(f"    the loop's glue, the progress bar {glue:7.3f} s")
    print(f"    after the last part's hand-over   {prep:7.3f} s   (imports for the claims, output)")
    print(f"    the claims, after the log's close {after:7.3f} s")
    print(f"  output and exit                     {med(runs, 'exit'):7.2f} s")
    if all("writer_ready" in r for r in runs):
        w = {k: med(runs, k) for k in runs[0] if k.startswith("writer_")}
        print(
            "  the writer process, s after launch: started "
            f"{w['writer_start']:.2f}, its first imports done {w['writer_main']:.2f}, "
            f"its preload done {w['writer_preload_out']:.2f} "
            f"(CPU {w['writer_cpu_preload_out']:.2f} s), the log opened "
            f"{w['writer_open']:.2f}, ready {w['writer_ready']:.2f} "
            f"(CPU {w['writer_cpu_ready']:.2f} s); the run's first tick "
            f"{first:.2f}, its last {med(runs, 'last_tick'):.2f}"
        )
        span = max(1e-9, w["writer_last_command"] - w["writer_first_command"])
        print(
            f"    writing the run's parts {w['writer_busy']:.2f} s "
            f"({w['writer_commands']:.0f} commands, from {w['writer_first_command']:.2f} to "
            f"{w['writer_last_command']:.2f} s, busy {w['writer_busy'] / span:.0%} of it); "
            f"behind the run's last tick by {w['writer_behind']:.2f} s; file finalized "
            f"{w['writer_closed']:.2f} s"
        )
    print(f"  peak RSS                            {med(runs, 'maxrss_mb'):7.0f} MB")
    if all(r["log_process"] for r in runs):
        print(f"  peak RSS of the writer process      {med(runs, 'writer_maxrss_mb'):7.0f} MB")
    print(f"  log file                            {med(runs, 'log_mb'):7.1f} MB")
    iw, ic, il = med(inproc, "wall"), med(inproc, "control"), med(inproc, "logging")
    print(
        f"baseline, log written in the run's process (VKC_LOG_PROCESS=0): end to end {iw:.2f} s "
        f"({sim / iw:.1f}× real time), control {ic:.2f} s, logging {il:.2f} s "
        f"({il / ic:.2f} of control), CPU {med(inproc, 'cpu'):.2f} s, "
        f"peak RSS {med(inproc, 'maxrss_mb'):.0f} MB"
    )
    print(
        f"  writer process / in process: end to end ×{wall / iw:.2f}, logging ×{logt / il:.2f}, "
        f"CPU (both processes) ×{med(runs, 'cpu_total') / med(inproc, 'cpu'):.2f}, "
        f"peak RSS (both processes) {med(runs, 'rss_total'):.0f} MB"
    )
    print(
        f"baseline, no logging: end to end      {med(bare, 'wall'):7.2f} s; "
        f"control {med(bare, 'control'):.2f} s; peak RSS {med(bare, 'maxrss_mb'):.0f} MB"
    )
    print(
        f"baseline, import floor (numpy, pinocchio, pydantic, yaml, lxml, daqp, mcap): "
        f"{fw:.2f} s after launch, {fc:.2f} s CPU ({ft:.2f} s in the main thread)"
    )
    print(
        "goals: ≥ 20× real time end to end (moonshot 50×); logging ≤ 0.3 of control; "
        "first tick ≤ 0.5 s; peak memory of a 600 s run ≤ 300 MB"
    )


if __name__ == "__main__":
    main()
