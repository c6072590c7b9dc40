"""One QP stage at run time: constraints and objectives in, a solved block of ``u`` out."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vkctask.compiler import native_load, verified
from vkctask.compiler.direct import DirectQP
from vkctask.compiler.qp import CompiledQP, QPResult, QPTemplate, RowGroup
from vkctask.constraints.base import (
    BoundConstraint,
    Constraint,
    Objective,
    RowBlock,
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
        # reference solve first needs it.
        direct = _direct(template, trust_cache=path == "fast" and solver == "daqp")
        # The diagnosis of a failed tick is a QP of its own (every row group soft), laid out
        # by hand and verified the same way, now: a failing tick never waits for cvxpy.
        self._diagnostic = _direct(self._soft_template("diagnostic", lambda g: 1.0))
        self._relaxed: DirectQP | None = None
        self.relax_weight = RELAX_WEIGHT
        # Per constraint, once: where its support columns sit among this stage's columns
        # (``pos``: stage positions, ``sel``: block columns) and which are decided earlier
        # (``known_sel`` block columns of ``known_cols``, in column order).
        self._where = {int(col): k for k, col in enumerate(self.columns)}
        decided = set(self.known.tolist())
        self._map: list[tuple[IntArray, IntArray, IntArray, IntArray]] = []
        for c in [*constraints, *self.frozen]:
            sup = c.support.tolist()
            sel = np.array([j for j, col in enumerate(sup) if col in self._where], dtype=np.int64)
            pos = np.array([self._where[sup[j]] for j in sel], dtype=np.int64)
            kn = sorted((col, j) for j, col in enumerate(sup) if col in decided)
            known_cols = np.array([col for col, _ in kn], dtype=np.int64)
            known_sel = np.array([j for _, j in kn], dtype=np.int64)
            self._map.append((pos, sel, known_cols, known_sel))
        self.use(direct)

    def use(self, qp: CompiledQP | DirectQP) -> None:
        """Solve with ``qp`` (any object with the views and solves of :class:`CompiledQP`
        for this stage's template; the benchmarks swap in baselines this way).

        Lays the tick out once, so that :meth:`load` only follows the plan:

        * a constraint whose support columns are all this stage's, in the stage's column
          order, has its block bound to ``qp``'s own views (:meth:`Constraint.bind`): its fill
          writes the solver's rows in place, and its right side too unless the stage clamps
          it (a hard inequality keeps its own ``b``, which frozen rows of later stages read);
        * any other constraint keeps its own block, copied through slices where they exist,
          its decided columns moved to the right side;
        * the bounds that never change (:attr:`BoundConstraint.static`) are combined once;
        * each objective's linear cost goes straight into its columns of ``linear_cost``.
        """
        self.qp = qp
        self._a = [qp.view(f"{c.name}.A") for c in self.constraints]
        self._b = [qp.view(f"{c.name}.b") for c in self.constraints]
        self._fa = [qp.view(f"{_frozen(c)}.A") for c in self.frozen]
        self._fb = [qp.view(f"{_frozen(c)}.b") for c in self.frozen]
        for a in [*self._a, *self._fa]:
            a[:] = 0.0  # columns outside a constraint's support stay zero
        self._plan: list[_Step] = []
        for c, a, b, (pos, sel, known_cols, known_sel) in zip(
            self.constraints, self._a, self._b, self._map, strict=False
        ):
            clamp = c.sense == "le" and c.slack_weight is None
            dest = _as_slice(pos)
            if dest is not None and sel.size == c.support.size and not known_cols.size:
                # The rows straight into the solver's A (and b, unless the stage clamps it).
                c.bind(RowBlock(a[:, dest], np.zeros(c.rows) if clamp else b))
                self._plan.append(_Step(c.fill, c.block, b if clamp else None, clamp=clamp))
                continue
            c.bind(RowBlock.zeros(c.rows, c.support.size))
            blk = c.block
            step = _Step(c.fill, blk, b, clamp=clamp)
            src = _as_slice(sel)
            if dest is not None and src is not None:
                step.a_dst, step.a_src = a[:, dest], blk.A[:, src]
            else:
                step.a, step.pos, step.sel = a, pos, sel
            if known_cols.size:
                ksel, kcols = _as_slice(known_sel), _as_slice(known_cols)
                step.known_a = blk.A[:, ksel] if ksel is not None else None
                step.known_sel = known_sel
                step.known_cols = kcols if kcols is not None else known_cols
                step.tmp = np.zeros(c.rows)
            self._plan.append(step)
        # Bounds: the static ones combined once, over the stage's columns; the others per tick.
        cols = self.columns
        lo = np.full(cols.size, -BIG)
        hi = np.full(cols.size, BIG)
        for bc in self.bounds:
            bc.restrict(cols)
        self._dynamic = [bc for bc in self.bounds if not bc.static]
        for bc in self.bounds:
            if bc.static:
                np.maximum(lo, bc.lo[cols], out=lo)
                np.minimum(hi, bc.hi[cols], out=hi)
        self._static_lo, self._static_hi = lo, hi
        self._cols = _as_slice(cols) or cols
        self._lower = qp.view("lower")
        self._upper = qp.view("upper")
        np.minimum(lo, 0.0, out=self._lower)  # u = 0 always within the bounds
        np.maximum(hi, 0.0, out=self._upper)
        # One per-tick bound that can write the stage's bounds itself (joint limits' native
        # kernel): it does the combination below in one call.
        self._bounds_kernel: Callable[[TickContext, BoundConstraint], int] | None = None
        bind_stage = (
            getattr(self._dynamic[0], "bind_stage", None) if len(self._dynamic) == 1 else None
        )
        if bind_stage is not None:
            self._bounds_kernel = bind_stage(cols, (lo, hi), (self._lower, self._upper))
        # Linear costs: each objective's columns of the solver's f, written when no two
        # objectives share a column (the sum is then the value itself), else summed.
        self._linear = qp.view("linear_cost")
        self._linear[:] = 0.0
        self._lin: list[tuple[Objective, slice | IntArray, IntArray | None]] = []
        self._lin_assign = True
        seen: set[int] = set()
        for obj in self.objectives:
            idx = obj.index.tolist()
            if not idx:
                continue
            inside = [j for j, col in enumerate(idx) if col in self._where]
            pos = np.array([self._where[idx[j]] for j in inside], dtype=np.int64)
            pick = None if len(inside) == len(idx) else np.asarray(inside, dtype=np.int64)
            here = set(pos.tolist())
            if pick is not None or seen & here:
                self._lin_assign = False
            seen |= here
            self._lin.append((obj, _as_slice(pos) or pos, pick))
        # The glue after the fills (copies into the solver, decided columns, clamps, and the
        # bounds unless a bound kernel writes them) as one native call, laid out now; None:
        # the numpy path (_glue_numpy) runs.
        self._glue = native_load.glue_for(self)

    def load(self, ctx: TickContext, u: FloatArray) -> None:
        """Evaluate every term at ``ctx`` and write the QP's parameters (no modelling).

        The fills write their rows; what follows them (copies into the solver's arrays,
        columns decided earlier moved to the right side, clamps, the bounds) is one native
        call (:class:`~vkctask.compiler.native_load.LoadGlue`) or, without the kernel,
        :meth:`_glue_numpy` (the reference).
        """
        glue = self._glue
        if glue is None or not (u is glue.u or glue.bind_u(u)):
            self._glue_numpy(ctx, u)
            return
        for step in self._plan:
            step.fill(ctx, step.blk)  # in place: the solver's rows, or the constraint's own
        bounds = getattr(self, "_bounds_kernel", None)  # a bound that writes the stage's own
        if bounds is None:
            for bc in self._dynamic:
                bc.update(ctx)
            glue.run()  # the rows' glue and the bounds
        else:
            glue.run()  # the rows' glue (laid out without the bounds)
            if bounds(ctx, self._dynamic[0]):  # declined this tick: numpy's combination
                self._bounds_numpy(ctx)
        self._linear_costs(ctx)

    def _bounds_numpy(self, ctx: TickContext) -> None:
        """The stage's bounds from the dynamic bound constraints, in numpy."""
        lower, upper, cols = self._lower, self._upper, self._cols
        lo, hi = self._static_lo, self._static_hi
        for bc in self._dynamic:
            bc.update(ctx)
            lo = np.maximum(lo, bc.lo[cols], out=lower)
            hi = np.minimum(hi, bc.hi[cols], out=upper)
        np.minimum(lower, 0.0, out=lower)  # u = 0 always within the bounds
        np.maximum(upper, 0.0, out=upper)

    def _linear_costs(self, ctx: TickContext) -> None:
        """Each objective's linear cost into its columns of the solver's ``f``."""
        if self._lin:
            f = self._linear
            if self._lin_assign:
                for obj, dest, _ in self._lin:
                    f[dest] = obj.linear(ctx)
            else:
                f[:] = 0.0
                for obj, dest, pick in self._lin:
                    lin = obj.linear(ctx)
                    f[dest] += lin if pick is None else lin[pick]

    def _glue_numpy(self, ctx: TickContext, u: FloatArray) -> None:
        """:meth:`load` in numpy: the native glue's reference and fallback."""
        for step in self._plan:
            step.fill(ctx, step.blk)  # in place: the solver's rows, or the constraint's own
            b = step.b
            if b is None:
                continue
            blk = step.blk
            if step.a_dst is not None:
                step.a_dst[...] = step.a_src
            elif step.a is not None:
                step.a[:, step.pos] = blk.A[:, step.sel]
            if step.tmp is not None:
                ka = step.known_a if step.known_a is not None else blk.A[:, step.known_sel]
                np.matmul(ka, u[step.known_cols], out=step.tmp)
                np.subtract(blk.b, step.tmp, out=b)
                if step.clamp:
                    np.maximum(b, 0.0, out=b)
            elif step.clamp:
                np.maximum(blk.b, 0.0, out=b)  # u = 0 stays feasible for hard inequalities
            else:
                b[:] = blk.b
        n = len(self.constraints)
        for k, (c, a, b) in enumerate(zip(self.frozen, self._fa, self._fb, strict=True)):
            pos, sel, known_cols, known_sel = self._map[n + k]
            blk = c.block  # filled by its own (earlier) stage this tick
            achieved = blk.A @ u[c.support]  # (k,): the earlier stage's solution
            target = achieved if c.sense == "eq" else np.maximum(blk.b, achieved)
            a[:, pos] = blk.A[:, sel]
            b[:] = target - blk.A[:, known_sel] @ u[known_cols] if known_cols.size else target
        bk = self._bounds_kernel
        if bk is not None and not bk(ctx, self._dynamic[0]):
            pass  # the one per-tick bound wrote lo, hi and the stage's bounds
        elif self._dynamic:
            self._bounds_numpy(ctx)
        self._linear_costs(ctx)

    def run(self, ctx: TickContext, u: FloatArray) -> StageResult:
        """Load, solve, and write the solution into ``u[columns]`` (left as is on failure)."""
        t0 = time.perf_counter()
        self.load(ctx, u)
        if self.path == "reference" or self.solver != "daqp":
            res = self.qp.solve_reference(self.solver, self.options)
        else:
            res = self.qp.solve_fast(self.options)
        if res.ok:
            u[self._cols] = res.u
        return StageResult(self.name, res, time.perf_counter() - t0)

    def active(self, k: int, u: FloatArray, slack: FloatArray) -> bool:
        """Whether constraint ``k`` holds with equality in the solved QP (always, for ``eq``):
        any row with ``A u + ν ≥ b − ACTIVE_TOL`` (:meth:`active_inputs`).
        """
        c = self.constraints[k]
        if c.sense == "eq":
            return True
        lhs, b = self.active_inputs(k, u, slack)
        return bool(np.any(lhs >= b - ACTIVE_TOL))

    def loaded_rows(self, k: int) -> tuple[FloatArray, FloatArray]:
        """Constraint ``k``'s rows as each tick loads them: ``(A, b)``, views of the solver's
        arrays over the stage's columns (what :meth:`active_inputs` reads; for a reader that
        keeps them, e.g. the block logger's per-tick plan, not to be written).
        """
        return self._a[k], self._b[k]

    def active_inputs(
        self, k: int, u: FloatArray, slack: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """What :meth:`active` compares for constraint ``k``: its rows' ``A u + ν`` and ``b``
        as loaded this tick (new arrays; the block logger compares a block of ticks at once).
        """
        return self._a[k] @ u[self.columns] + slack, self._b[k].copy()

    def _soft_template(self, kind: str, weight: Callable[[RowGroup], float]) -> QPTemplate:
        """This stage's template with every row group soft, of slack weight ``weight(group)``
        (named ``<stage>.<kind>``; same blocks, same quadratic cost, same bounds).
        """
        t = QPTemplate(f"{self.name}.{kind}")
        t.blocks = list(self.template.blocks)
        t.quadratic = list(self.template.quadratic)
        for g in self.template.groups:
            t.add_rows(g.name, g.rows, g.sense, weight(g))
        return t

    def prepare_relaxed(self, weight: float = RELAX_WEIGHT) -> None:
        """Lay out, once at build time, the relaxed problem of :meth:`relax`: the same stage
        with every hard row group (frozen rows included) soft with slack weight ``weight``;
        soft groups keep their weights, the bounds stay hard (they always contain 0). Its fast
        path is verified against its cvxpy problem like the stage's own (once per template,
        cached), so a later run's build and its first degraded tick need no cvxpy.
        """
        self._relaxed = _direct(
            self._soft_template(
                "relaxed", lambda g: weight if g.slack_weight is None else g.slack_weight
            )
        )
        self.relax_weight = weight

    def _resolve_soft(self, qp: DirectQP) -> QPResult:
        """Solve ``qp`` (a soft variant of this stage) on the problem loaded this tick.

        The rows, right sides, bounds and linear cost are copied from this stage's solver;
        entries that are not finite (the reason the stage may have failed) become 0.
        """
        for what in ("lower", "upper", "linear_cost"):
            _copy_finite(qp.view(what), self.qp.view(what))
        for g in self.template.groups:
            _copy_finite(qp.view(f"{g.name}.A"), self.qp.view(f"{g.name}.A"))
            _copy_finite(qp.view(f"{g.name}.b"), self.qp.view(f"{g.name}.b"))
        return qp.solve_fast()

    def relax(self) -> QPResult:
        """Re-solve the loaded (infeasible) QP relaxed (see :meth:`prepare_relaxed`); always
        feasible, since u = 0 is within the bounds and every row has a slack.
        """
        if self._relaxed is None:
            raise RuntimeError(f"stage {self.name}: prepare_relaxed() was not called")
        return self._resolve_soft(self._relaxed)

    def hard_groups(self) -> set[str]:
        """Names of the row groups without slack (hard constraints and frozen rows)."""
        hard = {c.name for c in self.constraints if c.slack_weight is None}
        return hard | {_frozen(c) for c in self.frozen}

    def diagnose(self) -> list[tuple[str, float]]:
        """Which constraints make the loaded QP fail: re-solve with every row group soft
        (unit slack weights; laid out and verified when the stage was built) and rank the
        hard groups by the slack they need, largest first.
        """
        res = self._resolve_soft(self._diagnostic)
        if not res.ok:
            return []
        needs = [(name, float(np.linalg.norm(nu))) for name, nu in res.slacks.items()]
        hard = self.hard_groups()
        needs = [(n, v) for n, v in needs if n in hard and v > 1e-9]
        return sorted(needs, key=lambda nv: -nv[1])


def _direct(template: QPTemplate, *, trust_cache: bool = True) -> DirectQP:
    """``template``'s fast path; verified against its cvxpy problem first unless the cache
    (:mod:`vkctask.compiler.verified`) says it was before (and ``trust_cache``), in which case
    no cvxpy is imported.
    """
    if trust_cache and verified.is_verified(template):
        return DirectQP(template)
    direct = DirectQP(template, template.compile())
    direct.verify(samples=1)
    verified.mark_verified(template)
    return direct


def _copy_finite(dst: FloatArray, src: FloatArray) -> None:
    """``dst[:] = src``, with 0 where ``src`` is not finite."""
    dst[...] = src
    bad = ~np.isfinite(dst)
    if bad.any():
        dst[bad] = 0.0


class _Step:
    """One constraint's part of :meth:`Stage.load`, laid out by :meth:`Stage.use`.

    ``b`` is ``None`` when the fill writes the solver's rows and right side itself; otherwise
    the solver's right side, written from the block's (``a_dst[...] = a_src`` or the gather
    ``a[:, pos] = blk.A[:, sel]`` for the rows, minus ``known_a @ u[known_cols]`` for columns
    decided earlier, clamped ≥ 0 for a hard inequality).
    """

    __slots__ = (
        "a",
        "a_dst",
        "a_src",
        "b",
        "blk",
        "clamp",
        "fill",
        "known_a",
        "known_cols",
        "known_sel",
        "pos",
        "sel",
        "tmp",
    )

    def __init__(
        self,
        fill: Callable[[TickContext, RowBlock], None],
        blk: RowBlock,
        b: FloatArray | None,
        *,
        clamp: bool,
    ) -> None:
        self.fill = fill
        self.blk = blk
        self.b = b
        self.clamp = clamp
        self.a_dst: FloatArray | None = None
        self.a_src: FloatArray | None = None
        self.a: FloatArray | None = None
        self.pos: IntArray | None = None
        self.sel: IntArray | None = None
        self.known_a: FloatArray | None = None
        self.known_sel: IntArray | None = None
        self.known_cols: slice | IntArray | None = None
        self.tmp: FloatArray | None = None


def _as_slice(index: IntArray) -> slice | None:
    """``index`` as the slice it equals, when it is a non-empty run of consecutive integers."""
    if index.size == 0 or not np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return None
    return slice(int(index[0]), int(index[0]) + index.size)


def _frozen(c: Constraint) -> str:
    """The row group name of an earlier stage's constraint frozen in a later stage."""
    return f"{c.name}.frozen"
