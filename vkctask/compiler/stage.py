"""One QP stage at run time: constraints and objectives in, a solved block of ``u`` out."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from vkctask.compiler import verified
from vkctask.compiler.direct import DirectQP
from vkctask.compiler.qp import CompiledQP, QPResult, QPTemplate
from vkctask.constraints.base import (
    BoundConstraint,
    Constraint,
    Objective,
    TickContext,
)
from vkctask.types import FloatArray, IntArray

#: Stand-in for "unbounded" in QP bounds (the fast path's inputs must be finite).
BIG = 1e6
#: Slack weight of the hard rows when ``controller.on_infeasible: relax`` re-solves a stage.
RELAX_WEIGHT = 1e6
#: A row is reported active when it holds with equality to this tolerance.
ACTIVE_TOL = 1e-7


@dataclass
class StageResult:
    """One stage's outcome in one tick."""

    name: str
    qp: QPResult
    total_time: float


class Stage:
    """A QP stage over the columns ``columns`` of ``u``; columns ``known`` were decided earlier.

    Built once (:meth:`__init__` compiles the QP); :meth:`run` only writes the rows into the
    solver's arrays (:class:`~vkctask.compiler.direct.DirectQP` views) and calls the solver.
    """

    def __init__(
        self,
        name: str,
        blocks: list[tuple[str, IntArray]],
        known: IntArray,
        constraints: list[Constraint],
        bounds: list[BoundConstraint],
        objectives: list[Objective],
        nu: int,
        *,
        path: str = "fast",
        solver: str = "daqp",
        options: dict[str, object] | None = None,
        frozen: list[Constraint] | None = None,
    ) -> None:
        self.name = name
        self.columns = np.concatenate([idx for _, idx in blocks]).astype(np.int64)
        self.known = np.asarray(known, dtype=np.int64)
        self.constraints = constraints
        self.bounds = bounds
        self.objectives = objectives
        self.path = path
        self.solver = solver
        self.options = dict(options or {})
        d = np.zeros(nu)
        for obj in objectives:
            d += obj.quadratic_weights(nu)
        template = QPTemplate(name)
        for bname, idx in blocks:
            template.add_block(bname, len(idx), d[idx])
        for c in constraints:
            template.add_rows(c.name, c.rows, c.sense, c.slack_weight)
        # Freeze rows (real priority): rows of earlier stages that this stage's variables can
        # move; their achieved values are kept (equalities) or not worsened (inequalities).
        cols = set(self.columns.tolist())
        self.frozen = [c for c in frozen or [] if cols & set(c.support.tolist())]
        for c in self.frozen:
            template.add_rows(_frozen(c), c.rows, c.sense, None)
        self.template = template
        # The cvxpy problem (DPP-checked) defines the stage and is the reference path; the
        # fast path is DAQP's own arrays, which the constraints' rows are written into. It is
        # verified against the cvxpy problem once per template (compiler/verified.py); a
        # template verified before is built without cvxpy, whose problem is then built when a
        # reference solve or a diagnosis first needs it.
        if path == "fast" and solver == "daqp" and verified.is_verified(template):
            direct = DirectQP(template)
        else:
            direct = DirectQP(template, template.compile())
            direct.verify(samples=1)
            verified.mark_verified(template)
        self.use(direct)
        self._lo = np.full(nu, -BIG)
        self._hi = np.full(nu, BIG)
        self._c = np.zeros(nu)
        self._diagnostic: CompiledQP | None = None
        self._relaxed: CompiledQP | None = None
        self.relax_weight = RELAX_WEIGHT
        # Per constraint, once: where its support columns sit among this stage's columns
        # (``pos``: stage positions, ``sel``: block columns) and which are decided earlier
        # (``known_sel`` block columns of ``known_cols``, in column order).
        where = {int(col): k for k, col in enumerate(self.columns)}
        decided = set(self.known.tolist())
        self._map: list[tuple[IntArray, IntArray, IntArray, IntArray]] = []
        #: per constraint: its rows' destination columns as a slice when contiguous, and
        #: whether all of its support is in this stage (no gather of ``blk.A`` then)
        self._fast: list[tuple[slice | None, bool]] = []
        for c in [*constraints, *self.frozen]:
            sup = c.support.tolist()
            sel = np.array([j for j, col in enumerate(sup) if col in where], dtype=np.int64)
            pos = np.array([where[sup[j]] for j in sel], dtype=np.int64)
            kn = sorted((col, j) for j, col in enumerate(sup) if col in decided)
            known_cols = np.array([col for col, _ in kn], dtype=np.int64)
            known_sel = np.array([j for _, j in kn], dtype=np.int64)
            self._map.append((pos, sel, known_cols, known_sel))
            contiguous = pos.size > 0 and bool(np.array_equal(pos, np.arange(pos[0], pos[-1] + 1)))
            whole = bool(np.array_equal(sel, np.arange(len(sup))))
            self._fast.append((slice(int(pos[0]), int(pos[-1]) + 1) if contiguous else None, whole))

    def use(self, qp: CompiledQP | DirectQP) -> None:
        """Solve with ``qp`` (any object with the views and solves of :class:`CompiledQP`
        for this stage's template; the benchmarks swap in baselines this way).
        """
        self.qp = qp
        self._a = [qp.view(f"{c.name}.A") for c in self.constraints]
        self._b = [qp.view(f"{c.name}.b") for c in self.constraints]
        self._fa = [qp.view(f"{_frozen(c)}.A") for c in self.frozen]
        self._fb = [qp.view(f"{_frozen(c)}.b") for c in self.frozen]
        for a in [*self._a, *self._fa]:
            a[:] = 0.0  # columns outside a constraint's support stay zero
        self._lower = qp.view("lower")
        self._upper = qp.view("upper")
        self._linear = qp.view("linear_cost")

    def load(self, ctx: TickContext, u: FloatArray) -> None:
        """Evaluate every term at ``ctx`` and write the QP's parameters (no modelling)."""
        cols = self.columns
        n = len(self.constraints)
        for c, a, b, (pos, sel, known_cols, known_sel), (dest, whole) in zip(
            self.constraints, self._a, self._b, self._map[:n], self._fast[:n], strict=True
        ):
            blk = c.block
            c.fill(ctx, blk)  # (k, s) and (k,), in place
            rows = blk.A if whole else blk.A[:, sel]
            if dest is not None:
                a[:, dest] = rows  # straight into the solver's A
            else:
                a[:, pos] = rows
            if known_cols.size:
                np.subtract(blk.b, blk.A[:, known_sel] @ u[known_cols], out=b)
            else:
                b[:] = blk.b
            if c.sense == "le" and c.slack_weight is None:
                np.maximum(b, 0.0, out=b)  # u = 0 stays feasible for hard inequalities
        for k, (c, a, b) in enumerate(zip(self.frozen, self._fa, self._fb, strict=True)):
            pos, sel, known_cols, known_sel = self._map[n + k]
            blk = c.block  # filled by its own (earlier) stage this tick
            achieved = blk.A @ u[c.support]  # (k,): the earlier stage's solution
            target = achieved if c.sense == "eq" else np.maximum(blk.b, achieved)
            a[:, pos] = blk.A[:, sel]
            b[:] = target - blk.A[:, known_sel] @ u[known_cols] if known_cols.size else target
        lo, hi = self._lo, self._hi
        lo[:] = -BIG
        hi[:] = BIG
        for bc in self.bounds:
            bc.update(ctx)
            np.maximum(lo, bc.lo, out=lo)
            np.minimum(hi, bc.hi, out=hi)
        # Clamp: u = 0 always within the bounds.
        self._lower[:] = np.minimum(np.maximum(lo[cols], -BIG), 0.0)
        self._upper[:] = np.maximum(np.minimum(hi[cols], BIG), 0.0)
        c_lin = self._c
        c_lin[:] = 0.0
        for obj in self.objectives:
            lin = obj.update(ctx)
            if lin is not None:
                c_lin += lin
        self._linear[:] = c_lin[cols]

    def run(self, ctx: TickContext, u: FloatArray) -> StageResult:
        """Load, solve, and write the solution into ``u[columns]`` (left as is on failure)."""
        t0 = time.perf_counter()
        self.load(ctx, u)
        if self.path == "reference" or self.solver != "daqp":
            res = self.qp.solve_reference(self.solver, self.options)
        else:
            res = self.qp.solve_fast(self.options)
        if res.ok:
            u[self.columns] = res.u
        return StageResult(self.name, res, time.perf_counter() - t0)

    def active(self, k: int, u: FloatArray, slack: FloatArray) -> bool:
        """Whether constraint ``k`` holds with equality in the solved QP (always, for ``eq``)."""
        c = self.constraints[k]
        if c.sense == "eq":
            return True
        lhs = self._a[k] @ u[self.columns] + slack
        return bool(np.any(lhs >= self._b[k] - ACTIVE_TOL))

    def prepare_relaxed(self, weight: float = RELAX_WEIGHT) -> None:
        """Compile, once at build time, the relaxed problem of :meth:`relax`: the same stage
        with every hard row group (frozen rows included) soft with slack weight ``weight``;
        soft groups keep their weights, the bounds stay hard (they always contain 0).
        """
        t = QPTemplate(f"{self.name}.relaxed")
        t.blocks = list(self.template.blocks)
        t.quadratic = list(self.template.quadratic)
        for g in self.template.groups:
            w = weight if g.slack_weight is None else g.slack_weight
            t.add_rows(g.name, g.rows, g.sense, w)
        self._relaxed = t.compile(verify=False)
        self.relax_weight = weight

    def relax(self) -> QPResult:
        """Re-solve the loaded (infeasible) QP relaxed (see :meth:`prepare_relaxed`); always
        feasible, since u = 0 is within the bounds and every row has a slack.
        """
        relaxed = self._relaxed
        if relaxed is None:
            raise RuntimeError(f"stage {self.name}: prepare_relaxed() was not called")
        for what in ("lower", "upper", "linear_cost"):
            relaxed.view(what)[:] = self.qp.view(what)
        for g in self.template.groups:
            relaxed.view(f"{g.name}.A")[:] = self.qp.view(f"{g.name}.A")
            relaxed.view(f"{g.name}.b")[:] = self.qp.view(f"{g.name}.b")
        relaxed.theta[~np.isfinite(relaxed.theta)] = 0.0
        return relaxed.solve_fast()

    def hard_groups(self) -> set[str]:
        """Names of the row groups without slack (hard constraints and frozen rows)."""
        hard = {c.name for c in self.constraints if c.slack_weight is None}
        return hard | {_frozen(c) for c in self.frozen}

    def diagnose(self) -> list[tuple[str, float]]:
        """Which constraints make the loaded QP fail: re-solve with every row group soft
        (unit slack weights) and rank the groups by the slack they need, largest first.
        """
        if self._diagnostic is None:
            t = QPTemplate(f"{self.name}.diagnostic")
            t.blocks = list(self.template.blocks)
            t.quadratic = list(self.template.quadratic)
            for g in self.template.groups:
                t.add_rows(g.name, g.rows, g.sense, 1.0)
            self._diagnostic = t.compile(verify=False)
        diag = self._diagnostic
        for what in ("lower", "upper", "linear_cost"):
            diag.view(what)[:] = self.qp.view(what)
        for g in self.template.groups:
            diag.view(f"{g.name}.A")[:] = self.qp.view(f"{g.name}.A")
            diag.view(f"{g.name}.b")[:] = self.qp.view(f"{g.name}.b")
        diag.theta[~np.isfinite(diag.theta)] = 0.0
        res = diag.solve_fast()
        if not res.ok:
            return []
        needs = [(name, float(np.linalg.norm(nu))) for name, nu in res.slacks.items()]
        hard = {c.name for c in self.constraints if c.slack_weight is None}
        hard |= {_frozen(c) for c in self.frozen}
        needs = [(n, v) for n, v in needs if n in hard and v > 1e-9]
        return sorted(needs, key=lambda nv: -nv[1])


def _frozen(c: Constraint) -> str:
    """The row group name of an earlier stage's constraint frozen in a later stage."""
    return f"{c.name}.frozen"
