"""The controller: Algorithm 1 of the paper (two stages), master-slave (Table III) and naive
(Eq. (5)) — one :meth:`Controller.step` per control tick.

Everything is built once by :meth:`Controller.from_spec` (robot model, VKC, constraints, the
compiled QPs); :meth:`Controller.step` evaluates kinematics once, loads each stage's
parameters, solves, and returns a :class:`Command`. It never puts NaN into a command: a failed
stage gives the safe command (zero velocity) with the reason and a diagnosis.

Driving it from your own loop::

    controller = Controller.from_spec(load_spec("specs/pr2_fig5.yaml"))
    state = controller.initial_state()
    while running:
        cmd = controller.step(state, wrench, t)        # wrench h_v at F_v: (fx, fy, fz, tx, ty, tz)
        send_velocities(cmd.velocities())              # {joint name: velocity}
        state = controller.integrate(state, cmd, dt)   # or read the robot's measured q
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from vkctask import native
from vkctask.compiler.build import ToolPoses, build
from vkctask.compiler.fused import BAD_Q, BAD_WRENCH, FusedTick
from vkctask.compiler.stage import Stage, StageResult
from vkctask.constraints.base import ConstraintReport, DualArm, Grasp, TickContext
from vkctask.model import RobotModel, VirtualChain, VkcState, midpoint_frame
from vkctask.model.native_integrate import KERNEL as INTEGRATE_KERNEL
from vkctask.model.native_integrate import NativeIntegrate
from vkctask.types import FloatArray

if TYPE_CHECKING:
    from vkctask.spec.models import Spec


@dataclass
class State:
    """The controller's state: robot joint positions ``q`` and the VKC's positions ``χ``."""

    q: FloatArray
    chi: VkcState | None = None


@dataclass
class StageReport:
    """One stage in one tick: solver status, iterations and times (s)."""

    name: str
    ok: bool
    status: str
    iterations: int
    solve_time: float
    total_time: float


@dataclass
class Command:
    """One tick's output: joint velocities, χ̇, and what every constraint and stage did."""

    joint_names: list[str]
    qdot: FloatArray
    vkc_names: list[str]
    chi_dot: FloatArray
    constraints: list[ConstraintReport]
    stages: list[StageReport]
    fallback: bool = False
    reason: str | None = None
    diagnosis: list[tuple[str, float]] = field(default_factory=list)
    tick_time: float = 0.0
    #: ``on_infeasible: relax`` re-solved a stage with its hard rows as slack: a solution,
    #: but the hard constraints in ``diagnosis`` are not held this tick (``reason`` says so).
    degraded: bool = False

    def velocities(self) -> dict[str, float]:
        """Joint velocity by joint name (rad/s or m/s)."""
        return dict(zip(self.joint_names, self.qdot.tolist(), strict=True))

    @property
    def ok(self) -> bool:
        """Whether the stages solved (no fallback)."""
        return not self.fallback


class Controller:
    """Solves the stages of one method every tick (see the module docstring)."""

    def __init__(
        self,
        robot: DualArm,
        stages: list[Stage],
        initial: State,
        *,
        method: str,
        rate_hz: float,
        grasp: Grasp,
        on_infeasible: str = "stop",
    ) -> None:
        if on_infeasible not in ("stop", "relax"):
            raise ValueError(f"on_infeasible must be 'stop' or 'relax', got {on_infeasible!r}")
        self.on_infeasible = on_infeasible
        if on_infeasible == "relax":
            for stage in stages:
                stage.prepare_relaxed()  # built once, like the stages themselves
        self.robot = robot
        #: The grasp at the start (the closed-loop metric, the scene and the physics read it).
        self.grasp = grasp
        self.model: RobotModel = robot.model
        self.chain: VirtualChain | None = robot.chain
        self.stages = stages
        self.method = method
        self.rate_hz = rate_hz
        self.dt = 1.0 / rate_hz
        self._initial = initial
        self._u = np.zeros(robot.nu)
        self._joint_names = list(self.model.joint_names)
        self._vkc_names = [] if self.chain is None else list(self.chain.names)
        self.last_context: TickContext | None = None
        self._last: tuple[FloatArray, list[StageResult]] | None = None
        #: the whole tick as one native call (compiler/fused.py), or None: the unfused path
        self._fused: FusedTick | None = FusedTick.bind(robot, stages, self._u)
        self._whole_fused = False  # the last step ran whole in the fused call (last_fused)
        #: :meth:`integrate`'s native kernel, bound at its first call (None: the numpy path)
        self._native_integrate: NativeIntegrate | None = None
        self._integrate_bound = False

    # -- construction --------------------------------------------------------------------
    @classmethod
    def from_spec(
        cls, spec: Spec, *, engine: str = "pinocchio", tools: ToolPoses | None = None
    ) -> Controller:
        """Build everything a spec describes (robot model, VKC, constraints, compiled QPs).

        ``engine`` and ``tools``: as :func:`vkctask.compiler.build.build`'s (a log writer's
        controller, built without pinocchio, with the run's tool poses at the start).
        """
        b = build(spec, engine=engine, tools=tools)
        return cls(
            b.robot,
            b.stages,
            State(b.q0, b.chi0),
            method=b.method,
            rate_hz=b.rate_hz,
            grasp=b.grasp,
            on_infeasible=spec.controller.on_infeasible,
        )

    @property
    def joint_names(self) -> list[str]:
        """Names of ``Command.qdot``'s entries (fixed for the controller's life): the controlled
        joints only (the planar base's, the common chain's, the arms').
        """
        return self._joint_names

    @property
    def held_joints(self) -> dict[str, float]:
        """Joints nothing controls, by name, at the position they are held at: neither in ``q``
        nor in a command, so a driver leaves them alone (:attr:`RobotModel.held`).
        """
        return dict(self.model.held)

    @property
    def vkc_names(self) -> list[str]:
        """Names of ``Command.chi_dot``'s entries."""
        return self._vkc_names

    @property
    def last_fused(self) -> FusedTick | None:
        """The fused plan (:mod:`vkctask.compiler.fused`) when the last :meth:`step` ran whole
        in its one native call, every stage solved there; else ``None``. Until the next step
        the numbers of that tick are then where the plan wrote them: the command in the plan's
        ``u``, each stage's solution (slacks included) in its solver's ``x``, the rows in the
        stages' solver arrays, the kinematics in :attr:`last_context`'s buffer and the frame
        poses the rows read in :meth:`FusedTick.frame_pose` (what a log recorder copies,
        :mod:`vkctask.sim.row_plan`).
        """
        return self._fused if self._whole_fused else None

    def initial_state(self) -> State:
        """The spec's initial configuration and the VKC at the midpoint frame F_v."""
        s = self._initial
        return State(s.q.copy(), s.chi)

    def continue_from(self, state: State) -> State:
        """The state this controller takes over from another phase's (same robot, same ``q``).

        ``χ`` carries across when this controller has a VKC and the state holds one. A
        controller without a VKC drops it. A controller with a VKC taking over a state without
        one (after a master-slave phase, say) re-anchors its VKC at the midpoint frame of the
        tool frames *now*, as a run does at its start, and starts from ``χ = 0``.
        """
        q = state.q.copy()
        if self.chain is None:
            return State(q, None)
        if state.chi is not None:
            return State(q, state.chi)
        kin = self.model.forward(q)
        torso = self.robot.torso
        g_t1 = kin.relative_pose(self.robot.arms[0].tip, torso)
        g_t2 = kin.relative_pose(self.robot.arms[1].tip, torso)
        return State(q, self.chain.set_pose(midpoint_frame(g_t1, g_t2)))

    # -- one tick ------------------------------------------------------------------------
    def context(
        self, state: State, wrench: FloatArray, t: float, *, native: bool = True
    ) -> TickContext:
        """Kinematics for this tick, computed once (also used by the runner's metrics).

        Pinocchio's forward pass, then (when the kernel is available, see
        :meth:`DualArm.native_kin`) one native call for the torso and tool poses, the arm,
        base, VKC and extended Jacobians and every registered chain's Eq. (9); ``native=False``
        takes the numpy path (the reference the tests hold the native one to).
        """
        kin = self.model.forward(state.q)
        w = (
            wrench
            if type(wrench) is np.ndarray and wrench.dtype == float
            else np.asarray(wrench, float)
        )
        ctx = TickContext(self.robot, t, state.q, kin, state.chi, w)
        chi = state.chi
        nk = self.robot.native_kin() if native else None
        if nk is not None and (self.chain is None or chi is not None):
            n = ctx._nat = nk.tick(chi)
            if n.gtv is not None and n.jtv is not None:
                ctx.g_tv, ctx.j_tv = n.gtv[...], n.jtv[...]
        elif self.chain is not None and chi is not None:
            ctx.g_tv, ctx.j_tv = self.chain.pose_and_jacobian(chi)
        return ctx

    def step(self, state: State, wrench: FloatArray, t: float, *, report: bool = True) -> Command:
        """Solve the stages in order (Algorithm 1: stage 2 takes stage 1's χ̇ as data).

        ``report=False`` skips the per-constraint reports (values, bounds, slacks), which only
        logs and dashboards need; the velocities are the same.

        Returns the safe command (zero velocity) if any stage fails or any input is not
        finite; ``Command.reason`` says why and ``Command.diagnosis`` names the hard
        constraints that needed slack, largest first. With ``on_infeasible="relax"`` a failed
        stage is re-solved with its hard rows as heavily weighted slack instead, and the
        command is marked ``degraded`` (same ``reason`` and ``diagnosis``).
        """
        t0 = time.perf_counter()
        self.last_context, self._last = None, None  # nothing stale after an early fallback
        self._whole_fused = False
        u = self._u
        u[:] = 0.0
        wrench = np.asarray(wrench, dtype=float)
        fz = self._fused
        if (
            fz is not None
            and wrench.shape == (6,)
            and (self.chain is None or state.chi is not None)
            and fz.ready()
        ):
            return self._step_fused(fz, state, wrench, t, t0, report)
        if wrench.shape != (6,) or not _finite(wrench):
            return self._safe(state, [], f"non-finite or malformed wrench {wrench!r}", t0)
        if not _finite(state.q):
            return self._safe(state, [], "non-finite joint positions", t0)
        ctx = self.context(state, wrench, t)
        self.last_context = ctx
        return self._solve(state, ctx, [], t0, report)

    def _step_fused(
        self, fz: FusedTick, state: State, wrench: FloatArray, t: float, t0: float, report: bool
    ) -> Command:
        """:meth:`step` as one native call (:mod:`vkctask.compiler.fused`): pinocchio's forward
        pass, then the kinematics, every stage's rows and solve in ``tick_run``. A stage the
        call hands back (a kernel declined the tick, or its solve failed) and the stages after
        it are finished by :meth:`_solve`, as the unfused tick would.
        """
        kin = self.model.forward(state.q)
        ctx = TickContext(self.robot, t, state.q, kin, state.chi, wrench)
        buf = ctx._nat = fz.kin.prepare(state.chi)
        if buf.gtv is not None and buf.jtv is not None:
            ctx.g_tv, ctx.j_tv = buf.gtv[...], buf.jtv[...]
        code = fz.run(state.q, wrench, t, buf)
        if code == BAD_WRENCH:
            return self._safe(state, [], f"non-finite or malformed wrench {wrench!r}", t0)
        if code == BAD_Q:
            return self._safe(state, [], "non-finite joint positions", t0)
        self.last_context = ctx
        stages = self.stages
        done = len(stages) if code == 0 else (code - 3) // 2
        results = [StageResult(stages[k].name, *fz.result(k)) for k in range(done)]
        fz.after(buf)  # (a stage handed back rewrites its own on the Python path)
        if code == 0:
            self._whole_fused = True
            return self._command(ctx, self._u.copy(), results, t0, report)
        # stage `done`'s solve failed (an even code): its result, then the Python path's
        failed = StageResult(stages[done].name, *fz.result(done)) if code % 2 == 0 else None
        return self._solve(state, ctx, results, t0, report, failed)

    def _solve(
        self,
        state: State,
        ctx: TickContext,
        results: list[StageResult],
        t0: float,
        report: bool,
        failed: StageResult | None = None,
    ) -> Command:
        """Solve the stages after those in ``results`` (``failed``: the next one's result,
        already solved), handling failures as :meth:`step` says.
        """
        u = self._u
        degraded: list[str] = []
        needs: list[tuple[str, float]] = []
        for stage in self.stages[len(results) :]:
            res = stage.run(ctx, u) if failed is None else failed
            failed = None
            results.append(res)
            if res.qp.ok:
                continue
            if self.on_infeasible == "relax":
                t1 = time.perf_counter()
                relaxed = stage.relax()
                if relaxed.ok:
                    u[stage.columns] = relaxed.u
                    results[-1] = StageResult(
                        stage.name, relaxed, res.total_time + time.perf_counter() - t1
                    )
                    hard = stage.hard_groups()
                    slack = [
                        (name, float(np.linalg.norm(nu)))
                        for name, nu in relaxed.slacks.items()
                        if name in hard and np.linalg.norm(nu) > 1e-9
                    ]
                    slack.sort(key=lambda nv: -nv[1])
                    needs += slack
                    held = ", ".join(f"{n} ({v:.3g})" for n, v in slack) or "none"
                    degraded.append(
                        f"stage {stage.name}: {res.qp.status}; relaxed, hard rows as slack of "
                        f"weight {stage.relax_weight:g}: {held}"
                    )
                    continue
            return self._safe(
                state, results, f"stage {stage.name}: {res.qp.status}", t0, stage.diagnose()
            )
        cmd = self._command(ctx, u.copy(), results, t0, report)
        if degraded:
            cmd.degraded, cmd.reason, cmd.diagnosis = True, "; ".join(degraded), needs
        return cmd

    def integrate(self, state: State, command: Command, dt: float | None = None) -> State:
        """Apply a command for ``dt`` (default one tick): q on its manifold, χ on SO(3).

        In one native call when the kernel is available (:class:`NativeIntegrate`, bound at
        the first call; the same arithmetic as the numpy path, which :meth:`RobotModel.integrate`
        and :meth:`VirtualChain.integrate` are and which runs otherwise). A new state either
        way: ``state`` is left as it was.
        """
        dt = self.dt if dt is None else dt
        chi = state.chi
        with_chi = self.chain is not None and chi is not None and command.chi_dot.size > 0
        if not self._integrate_bound:
            self._native_integrate = NativeIntegrate.bind(self.model, self.chain)
            self._integrate_bound = True
        fast = self._native_integrate
        if fast is not None and not native.held(INTEGRATE_KERNEL):
            out = fast.run(state.q, command.qdot, chi if with_chi else None, command.chi_dot, dt)
            if out is not None:
                return State(out[0], out[1] if with_chi else chi)
        q = self.model.integrate(state.q, command.qdot, dt)
        if with_chi:
            assert self.chain is not None and chi is not None
            chi = self.chain.integrate(chi, command.chi_dot, dt)
        return State(q, chi)

    # -- reports -------------------------------------------------------------------------
    @staticmethod
    def _stage_reports(results: list[StageResult]) -> list[StageReport]:
        out = []
        for r in results:
            qp = r.qp
            out.append(
                StageReport(r.name, qp.ok, qp.status, qp.iterations, qp.solve_time, r.total_time)
            )
        return out

    def _command(
        self,
        ctx: TickContext,
        u: FloatArray,
        results: list[StageResult],
        t0: float,
        report: bool,
    ) -> Command:
        nq = self.model.nq
        self._last = (u, results)
        return Command(
            self._joint_names,
            u[:nq],
            self._vkc_names,
            u[nq:],
            self.reports(ctx, u, results) if report else [],
            self._stage_reports(results),
            tick_time=time.perf_counter() - t0,
        )

    def last_reports(self) -> list[ConstraintReport]:
        """The constraint reports of the last successful :meth:`step` (computed on demand,
        so a loop can skip them on ticks it does not log). Empty after a fallback.
        """
        if self._last is None or self.last_context is None:
            return []
        u, results = self._last
        return self.reports(self.last_context, u, results)

    def reports(
        self, ctx: TickContext, u: FloatArray, results: list[StageResult]
    ) -> list[ConstraintReport]:
        """What every constraint did this tick, in its own units (for logs and dashboards)."""
        reports: list[ConstraintReport] = []
        slacks = {name: nu for r in results for name, nu in r.qp.slacks.items()}
        for stage in self.stages:
            for k, c in enumerate(stage.constraints):
                value, bound = c.task_value(ctx, u)
                nu = slacks.get(c.name)
                row_slack = np.zeros(c.rows) if nu is None else nu
                # In the shape of the task value; hard rows have no slack variable, so none.
                slack = np.zeros(0) if c.slack_weight is None else c.report_slack(row_slack)
                w = c.slack_weight or 0.0
                active = stage.active(k, u, row_slack)
                reports.append(
                    ConstraintReport(
                        name=c.name,
                        stage=stage.name,
                        kind=c.kind,
                        sense=c.report_sense,
                        value=value.tolist(),
                        bound=bound.tolist(),
                        margin=c.margin,
                        slack=slack.tolist(),
                        slack_cost=float(w * row_slack @ row_slack),
                        active=active,
                        violation=c.violation(value, bound),
                    )
                )
            for bc in stage.bounds:
                reports.append(bc.report(ctx, u, stage.name, stage.columns))
        return reports

    def _safe(
        self,
        state: State,
        results: list[StageResult],
        reason: str,
        t0: float,
        diagnosis: list[tuple[str, float]] | None = None,
    ) -> Command:
        nq = self.model.nq
        return Command(
            joint_names=self.joint_names,
            qdot=np.zeros(nq),
            vkc_names=self.vkc_names,
            chi_dot=np.zeros(self.robot.nu - nq),
            constraints=[],
            stages=self._stage_reports(results),
            fallback=True,
            reason=reason,
            diagnosis=list(diagnosis or []),
            tick_time=time.perf_counter() - t0,
        )


def _finite(x: FloatArray) -> bool:
    """Whether every entry of ``x`` is finite: ``x · x`` is NaN or infinite if one is not (one
    call); only when it is not finite (a NaN, an infinity, or an overflow of large finite
    entries) are the entries looked at one by one.
    """
    if type(x) is not np.ndarray:
        x = np.asarray(x, dtype=float)
    return math.isfinite(x.dot(x)) or bool(np.isfinite(x).all())
