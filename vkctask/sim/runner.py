"""The fixed-step kinematic simulation: a spec in, an MCAP log and a summary out.

Each tick at the controller rate: read the wrench ``h_v(t_k)``, :meth:`Controller.step`,
log (every ``output.decimation``-th tick), then integrate ``q`` on its manifold (planar base,
continuous joints wrap) and ``χ`` on SO(3). Same spec, same data: the only values that differ
between two runs are the wall-clock timings on ``/solver``.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from vkctask import __version__
from vkctask.compiler.build import build_controller
from vkctask.controller import Command, Controller, State
from vkctask.errors import SolverError, VkcError
from vkctask.log import LogWriter
from vkctask.metrics import (
    closed_loop_error,
    coefficient_of_variation,
    dual_arm_manipulability,
)
from vkctask.sim.scenario import wrench_scenario
from vkctask.spec.models import Spec
from vkctask.urdf import load_urdf

Progress = Callable[[int, int], None]


class RunInterrupted(VkcError):
    """The run was interrupted (Ctrl-C); the log up to that tick is finalized."""

    def __init__(self, log_path: Path, ticks: int) -> None:
        self.log_path = log_path
        self.ticks = ticks
        super().__init__(f"interrupted after {ticks} ticks; log written to {log_path}")


@dataclass
class ConstraintSummary:
    """How one constraint fared over the logged ticks."""

    name: str
    kind: str
    stage: str
    max_violation: float
    final_violation: float
    max_slack_cost: float
    final_slack_cost: float

    @property
    def satisfied(self) -> bool:
        """Satisfied at the end of the run (to 1e-3 in the constraint's units)."""
        return self.final_violation <= 1e-3


@dataclass
class ExpectResult:
    """One ``expect:`` assertion checked against the run's metrics."""

    metric: str
    ok: bool
    value: float | None
    message: str


@dataclass
class RunSummary:
    """What a run did: per-constraint outcome, closed-loop error, timings, flat metrics."""

    name: str
    method: str
    ticks: int
    sim_duration: float
    fallbacks: int
    first_fallback: str | None
    constraints: list[ConstraintSummary]
    metrics: dict[str, float]
    startup_time: float
    control_time: float
    logging_time: float
    tick_times: list[float] = field(repr=False, default_factory=list)

    @property
    def wall_time(self) -> float:
        return self.startup_time + self.control_time + self.logging_time


@dataclass
class RunResult:
    log_path: Path
    summary: RunSummary
    expectations: list[ExpectResult]

    @property
    def ok(self) -> bool:
        return all(e.ok for e in self.expectations)


def spec_hash(spec: Spec) -> str:
    """SHA-256 of the resolved spec (every default filled in), as canonical JSON."""
    data = json.dumps(spec.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(data.encode()).hexdigest()


def default_log_path(spec: Spec) -> Path:
    return Path(spec.output.log) if spec.output.log else Path("runs") / f"{spec.name}.mcap"


class _TfTree:
    """Parent/child pairs of every link (as Foxglove's tf tree) and their relative poses."""

    def __init__(self, controller: Controller, spec: Spec) -> None:
        tree = load_urdf(spec.urdf_path)
        model = controller.model
        links = [name for name in model.links if name != model.root]
        self.pairs: list[tuple[str, str]] = []
        for link in links:
            joint = tree.parent_joint.get(link)
            parent = tree.joints[joint].parent if joint is not None else model.root
            self.pairs.append((parent, link))
        order = {name: k for k, name in enumerate(model.links)}
        self._parent = np.array([order[p] for p, _ in self.pairs])
        self._child = np.array([order[c] for _, c in self.pairs])
        self.frames = [*self.pairs, (controller.robot.torso, "vkc")]

    def write(self, log: LogWriter, t: float, controller: Controller) -> None:
        """Every link relative to its parent (and F_v under the torso) on ``/tf``."""
        ctx = controller.last_context
        assert ctx is not None
        stack = ctx.kin.link_poses()
        gp, gc = stack[self._parent], stack[self._child]
        n = len(self.pairs) + (1 if ctx.g_tv is not None else 0)
        rel = np.zeros((n, 4, 4))
        rpt = np.transpose(gp[:, :3, :3], (0, 2, 1))
        m = len(self.pairs)
        rel[:m, :3, :3] = rpt @ gc[:, :3, :3]
        rel[:m, :3, 3] = np.einsum("kij,kj->ki", rpt, gc[:, :3, 3] - gp[:, :3, 3])
        rel[:m, 3, 3] = 1.0
        if ctx.g_tv is not None:
            rel[m] = ctx.g_tv
        log.write_transform_stack(t, self.frames[:n], rel)


class _Recorder:
    """Logs one tick and accumulates what the summary needs."""

    def __init__(self, controller: Controller, spec: Spec, log: LogWriter) -> None:
        self.c = controller
        self.log = log
        self.tf = _TfTree(controller, spec)
        self.joint_names = controller.joint_names
        self.vkc_names = controller.vkc_names
        self.command_names = self.joint_names + self.vkc_names
        self.cons: dict[str, ConstraintSummary] = {}
        self.series: dict[str, list[float]] = {}

    def _add(self, key: str, value: float) -> None:
        self.series.setdefault(key, []).append(value)

    def tick(self, t: float, state: State, wrench: np.ndarray, cmd: Command) -> None:
        c, log = self.c, self.log
        log.write(
            "/joint_states",
            t,
            {"name": self.joint_names, "position": state.q, "velocity": cmd.qdot},
        )
        if c.chain is not None and state.chi is not None:
            log.write(
                "/vkc",
                t,
                {
                    "name": self.vkc_names,
                    "position": state.chi.to_vector(),
                    "velocity": cmd.chi_dot,
                },
            )
        log.write("/wrench", t, {"frame": "vkc", "force": wrench[:3], "torque": wrench[3:]})
        log.write(
            "/command",
            t,
            {
                "name": self.command_names,
                "velocity": np.concatenate([cmd.qdot, cmd.chi_dot]),
                "fallback": cmd.fallback,
                "reason": cmd.reason,
            },
        )
        log.write(
            "/solver",
            t,
            {
                "stages": [
                    {
                        "name": s.name,
                        "status": s.status,
                        "iterations": s.iterations,
                        "solve_time": s.solve_time,
                        "total_time": s.total_time,
                    }
                    for s in cmd.stages
                ],
                "tick_time": cmd.tick_time,
                "fallback": cmd.fallback,
                "reason": cmd.reason,
            },
        )
        if cmd.fallback:
            log.write(
                "/events", t, {"kind": "fallback", "stage": None, "message": cmd.reason or ""}
            )
            return
        reports = c.last_reports()
        log.write("/constraints", t, {"constraints": [r.__dict__ for r in reports]})
        for r in reports:
            s = self.cons.get(r.name)
            if s is None:
                s = self.cons[r.name] = ConstraintSummary(
                    r.name, r.kind, r.stage, 0.0, 0.0, 0.0, 0.0
                )
            s.max_violation = max(s.max_violation, r.violation)
            s.final_violation = r.violation
            s.max_slack_cost = max(s.max_slack_cost, r.slack_cost)
            s.final_slack_cost = r.slack_cost
        self._metrics(t, cmd)
        self.tf.write(log, t, c)

    def _metrics(self, t: float, cmd: Command) -> None:
        ctx = self.c.last_context
        assert ctx is not None
        r = self.c.robot
        jac, twist, gamma = [], {}, {}
        for k, arm in enumerate(r.arms):
            j = ctx.arm_jacobian(k)
            jac.append(j)
            v = j @ cmd.qdot[arm.index]
            twist[arm.name] = (float(np.linalg.norm(v)), v)
            gamma[arm.name] = ctx.arm_manipulability(k)[0]  # Eq. (9), shared with the objectives
        a1, a2 = r.arms
        dual = dual_arm_manipulability(jac[0], jac[1])
        et, er = closed_loop_error(ctx.arm_pose(0), ctx.arm_pose(1), r.closed_loop_ref)
        diff = float(np.linalg.norm(twist[a1.name][1] - twist[a2.name][1]))
        self.log.write(
            "/metrics",
            t,
            {
                "manipulability": gamma,
                "dual_arm_manipulability": dual,
                "closed_loop_translation_error": et,
                "closed_loop_rotation_error": er,
                "twist_norm": {k: v[0] for k, v in twist.items()},
                "twist_difference_norm": diff,
            },
        )
        for name, g in gamma.items():
            self._add(f"manipulability.{name}", g)
        self._add("dual_arm_manipulability", dual)
        self._add("closed_loop.translation_error", et)
        self._add("closed_loop.rotation_error", er)
        self._add("twist_difference_norm", diff)
        self._add("chi_dot_norm", float(np.linalg.norm(cmd.chi_dot)))

    def metrics(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for s in self.cons.values():
            p = f"constraint.{s.name}"
            out[f"{p}.max_violation"] = s.max_violation
            out[f"{p}.final_violation"] = s.final_violation
            out[f"{p}.max_slack_cost"] = s.max_slack_cost
            out[f"{p}.final_slack_cost"] = s.final_slack_cost
        for key, values in self.series.items():
            a = np.asarray(values)
            out[f"{key}.max"] = float(a.max())
            out[f"{key}.min"] = float(a.min())
            out[f"{key}.mean"] = float(a.mean())
            out[f"{key}.final"] = float(a[-1])
        if "dual_arm_manipulability" in self.series:
            out["dual_arm_manipulability.cv"] = coefficient_of_variation(
                self.series["dual_arm_manipulability"]
            )
        return out


def check_expectations(spec: Spec, metrics: dict[str, float]) -> list[ExpectResult]:
    """Evaluate the spec's ``expect:`` entries against a run's metrics."""
    import difflib

    results: list[ExpectResult] = []
    for e in spec.expect:
        value = metrics.get(e.metric)
        if value is None:
            close = difflib.get_close_matches(e.metric, list(metrics), n=1)
            hint = f"; did you mean `{close[0]}`?" if close else ""
            results.append(ExpectResult(e.metric, False, None, f"unknown metric{hint}"))
            continue
        problems = []
        if e.min is not None and not value >= e.min:
            problems.append(f"< min {e.min:g}")
        if e.max is not None and not value <= e.max:
            problems.append(f"> max {e.max:g}")
        if e.approx is not None and not math.isclose(
            value, e.approx, rel_tol=e.rel_tol, abs_tol=e.abs_tol
        ):
            problems.append(f"≠ {e.approx:g} (rel_tol {e.rel_tol:g}, abs_tol {e.abs_tol:g})")
        msg = f"{value:.6g} " + ("ok" if not problems else ", ".join(problems))
        results.append(ExpectResult(e.metric, not problems, value, msg))
    return results


def run_spec(
    spec: Spec,
    *,
    log_path: Path | str | None = None,
    duration: float | None = None,
    strict: bool = False,
    progress: Progress | None = None,
    controller: Controller | None = None,
) -> RunResult:
    """Run a spec's simulation to its log. Raises :class:`SolverError` at the first fallback
    under ``strict``, :class:`RunInterrupted` on Ctrl-C; the log is finalized either way."""
    t_start = time.perf_counter()
    c = controller if controller is not None else build_controller(spec)
    dt = c.dt
    duration = spec.simulation.duration if duration is None else duration
    n = round(duration / dt)
    scenario = wrench_scenario(spec, dt, duration)
    path = Path(log_path) if log_path is not None else default_log_path(spec)
    path.parent.mkdir(parents=True, exist_ok=True)
    resolved = yaml.safe_dump(spec.model_dump(mode="json"), sort_keys=False).encode()
    metadata = {
        "vkctask_version": __version__,
        "spec_name": spec.name,
        "spec_hash": spec_hash(spec),
        "method": spec.controller.method,
        "rate_hz": spec.controller.rate_hz,
        "duration": duration,
    }
    attachments = {
        "spec.yaml": (resolved, "application/yaml"),
        "robot.urdf": (spec.urdf_path.read_bytes(), "application/xml"),
    }
    decimation = spec.output.decimation
    state = c.initial_state()
    fallbacks, first_fallback = 0, None
    control, logging_t = 0.0, 0.0
    tick_times: list[float] = []
    k = 0
    with LogWriter(path, metadata=metadata, attachments=attachments) as log:
        rec = _Recorder(c, spec, log)
        startup = time.perf_counter() - t_start
        try:
            for k in range(n):
                t = k * dt
                wrench = scenario.at_tick(k)
                t0 = time.perf_counter()
                cmd = c.step(state, wrench, t, report=False)
                t1 = time.perf_counter()
                if cmd.fallback:
                    fallbacks += 1
                    first_fallback = first_fallback or f"t = {t:.3f} s: {cmd.reason}"
                if k % decimation == 0 or cmd.fallback:
                    rec.tick(t, state, wrench, cmd)
                t2 = time.perf_counter()
                if cmd.fallback and strict:
                    raise SolverError(
                        f"solver failure at t = {t:.3f} s: {cmd.reason}"
                        + (f" (needs slack: {cmd.diagnosis[0][0]})" if cmd.diagnosis else "")
                    )
                state = c.integrate(state, cmd)
                t3 = time.perf_counter()
                control += (t1 - t0) + (t3 - t2)
                logging_t += t2 - t1
                tick_times.append(cmd.tick_time)
                if progress is not None and (k % 50 == 0 or k == n - 1):
                    progress(k + 1, n)
        except KeyboardInterrupt:
            log.close()
            raise RunInterrupted(path, k) from None
        t_close = time.perf_counter()
    logging_t += time.perf_counter() - t_close
    metrics = rec.metrics()
    tt = np.asarray(tick_times) if tick_times else np.zeros(1)
    metrics.update(
        {
            "ticks": float(n),
            "fallbacks": float(fallbacks),
            "tick_time.median": float(np.median(tt)),
            "tick_time.p99": float(np.percentile(tt, 99)),
        }
    )
    summary = RunSummary(
        name=spec.name,
        method=spec.controller.method,
        ticks=n,
        sim_duration=n * dt,
        fallbacks=fallbacks,
        first_fallback=first_fallback,
        constraints=list(rec.cons.values()),
        metrics=metrics,
        startup_time=startup,
        control_time=control,
        logging_time=logging_t,
        tick_times=tick_times,
    )
    return RunResult(path, summary, check_expectations(spec, metrics))
