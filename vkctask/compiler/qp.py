"""A parametrized QP, built once in cvxpy, solved every tick without modelling work.

A :class:`QPTemplate` collects the pieces of one QP stage — named variable blocks, groups of
linear rows (equalities or ``≤`` inequalities, hard or with a slack), per-variable bounds, a
fixed diagonal quadratic cost and a parametrized linear cost — and :meth:`QPTemplate.compile`
turns them into a :class:`CompiledQP`:

* a ``cvxpy.Problem`` with a named ``Variable`` per block and per slack, and a named
  ``Parameter`` per row matrix, right side, bound and linear cost; DPP is checked at build
  time (every term by itself, so that the error names the term);
* the **fast path**: cvxpy's own affine map from the parameter vector to the QP data (the
  tensors of the parametrized program that ``Problem.get_problem_data`` returns) is composed
  once into one sparse matrix ``M`` whose product with ``[θ; 1]`` is DAQP's dense
  ``H, f, A, b_upper`` in place. A tick writes θ (through views), does one sparse mat-vec and
  calls a persistent :class:`daqp.Model`. The map is verified at build time against
  ``apply_parameters`` on random values, so a change inside cvxpy fails at compile time;
* the **reference path**: ``Problem.solve`` on the same problem, for tests and for solvers
  without a fast path.

Every QP here has the form of Sec. IV-D of the paper::

    minimise   Σ_k d_k u_k² + Σ_i w_i ‖ν_i‖² + cᵀ u
    subject to A_i u + ν_i = b_i   (equality groups)     A_i u + ν_i ≤ b_i   (inequality groups)
               lb ≤ u ≤ ub

with ``ν_i`` present only for groups with a slack weight (``w_i``) and absent (hard) otherwise.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from vkctask.errors import CompileError
from vkctask.types import FloatArray

if TYPE_CHECKING:
    import scipy.sparse as sp

Sense = Literal["eq", "le"]

#: DAQP exit flags (https://darnstrom.github.io/daqp/parameters) → status names.
DAQP_STATUS = {
    1: "optimal",
    2: "optimal_soft",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration_limit",
    -5: "nonconvex",
    -6: "overdetermined_initial_active_set",
}


@dataclass(frozen=True)
class RowGroup:
    """A named group of linear rows ``A u (+ ν) {=, ≤} b`` in a QP."""

    name: str
    rows: int
    sense: Sense
    slack_weight: float | None  # None: hard rows

    @property
    def soft(self) -> bool:
        """Whether the rows have a slack (a slack weight is set)."""
        return self.slack_weight is not None


@dataclass
class QPResult:
    """The outcome of one solve: status, the solution by block, slacks by row group, timing."""

    ok: bool
    status: str
    u: FloatArray
    slacks: dict[str, FloatArray]
    iterations: int
    solve_time: float
    objective: float = float("nan")


@dataclass
class QPTemplate:
    """Collects the pieces of one QP (see the module docstring); compile once, solve often."""

    name: str
    blocks: list[tuple[str, int]] = field(default_factory=list)
    groups: list[RowGroup] = field(default_factory=list)
    quadratic: list[float] = field(default_factory=list)

    @property
    def n(self) -> int:
        """Number of decision variables (all blocks)."""
        return sum(size for _, size in self.blocks)

    def add_block(self, name: str, size: int, weight: float | FloatArray = 1.0) -> None:
        """Add ``size`` decision variables named ``name`` with diagonal cost weights ``d_k``."""
        w = np.broadcast_to(np.asarray(weight, dtype=float), (size,))
        if np.any(w < 0) or not np.all(np.isfinite(w)):
            raise CompileError(f"stage {self.name!r}: weights of {name!r} must be finite, ≥ 0")
        self.blocks.append((name, size))
        self.quadratic.extend(float(x) for x in w)

    def add_rows(
        self, name: str, rows: int, sense: Sense, slack_weight: float | None = None
    ) -> RowGroup:
        """Add a group of ``rows`` linear rows; a slack weight makes them soft."""
        if any(g.name == name for g in self.groups):
            raise CompileError(f"stage {self.name!r}: two row groups named {name!r}")
        if slack_weight is not None and (slack_weight < 0 or not np.isfinite(slack_weight)):
            raise CompileError(f"stage {self.name!r}: slack weight of {name!r} must be ≥ 0")
        group = RowGroup(name, rows, sense, slack_weight)
        self.groups.append(group)
        return group

    def compile(self, *, verify: bool = True) -> CompiledQP:
        """Build the cvxpy problem and its fast path once (see :class:`CompiledQP`)."""
        return CompiledQP(self, verify=verify)


def _param_name(stage: str, what: str) -> str:
    return f"{stage}.{what}"


class CompiledQP:
    """A QP built once: parameter views to write, a fast solve and a reference solve."""

    def __init__(self, template: QPTemplate, *, verify: bool = True) -> None:
        import cvxpy as cp

        self.template = template
        self.name = template.name
        self.groups = list(template.groups)
        n = template.n
        if n == 0:
            raise CompileError(f"stage {template.name!r} has no decision variables")
        self.n = n
        # --- the cvxpy problem, with a name on everything ------------------------------------
        variables = [cp.Variable(size, name=bname) for bname, size in template.blocks]
        u = variables[0] if len(variables) == 1 else cp.hstack(variables)
        stage = template.name
        self._params: dict[str, cp.Parameter] = {}

        def param(what: str, shape: tuple[int, ...]) -> cp.Parameter:
            p = cp.Parameter(shape, name=_param_name(stage, what))
            self._params[what] = p
            return p

        d = np.asarray(template.quadratic, dtype=float)
        terms: list[tuple[str, cp.Expression]] = []
        # A quadratic form per block on the Variable itself: cvxpy adds no auxiliary variables.
        start = 0
        for var, (bname, size) in zip(variables, template.blocks, strict=True):
            dk = d[start : start + size]
            start += size
            terms.append((f"velocity cost of {bname}", cp.quad_form(var, np.diag(dk))))
        linear = param("linear_cost", (n,))
        terms.append(("linear cost cᵀu", linear @ u))
        constraints: list[tuple[str, cp.Constraint]] = []
        self._slack_vars: dict[str, cp.Variable] = {}
        for g in self.groups:
            a = param(f"{g.name}.A", (g.rows, n))
            b = param(f"{g.name}.b", (g.rows,))
            lhs = a @ u
            if g.soft:
                nu = cp.Variable(g.rows, name=f"{stage}.{g.name}.slack")
                self._slack_vars[g.name] = nu
                lhs = lhs + nu
                w = float(g.slack_weight)  # type: ignore[arg-type]
                terms.append((f"slack cost of {g.name}", cp.quad_form(nu, w * np.eye(g.rows))))
            constraints.append((g.name, lhs == b if g.sense == "eq" else lhs <= b))
        lb = param("lower", (n,))
        ub = param("upper", (n,))
        # Bounds as constraints: Variable(bounds=[Parameter, ...]) breaks DPP in cvxpy 1.9.
        constraints.append(("lower bounds", u >= lb))
        constraints.append(("upper bounds", u <= ub))
        for label, expr in terms:
            if not expr.is_dpp():
                raise CompileError(f"stage {stage!r}: objective term {label} is not DPP")
        for label, con in constraints:
            if not con.is_dpp():
                raise CompileError(f"stage {stage!r}: constraint {label} is not DPP")
        self.problem = cp.Problem(
            cp.Minimize(sum((e for _, e in terms), start=cp.Constant(0.0))),
            [c for _, c in constraints],
        )
        if not self.problem.is_dpp():
            raise CompileError(f"stage {stage!r}: the problem is not DPP")
        self._variables = variables

        # --- θ: one buffer holding every parameter, cvxpy's column order, with views ---------
        for p in self.problem.parameters():
            p.value = np.zeros(p.shape)
        data, _, _ = self.problem.get_problem_data(cp.DAQP)
        pp = data["param_prob"]
        self._pp = pp
        total = int(pp.total_param_size)
        self.theta = np.zeros(total + 1)
        self.theta[total] = 1.0  # the constant column of cvxpy's tensors
        self._views: dict[str, FloatArray] = {}
        for what, p in self._params.items():
            col = pp.param_id_to_col[p.id]
            size = int(np.prod(p.shape))
            flat = self.theta[col : col + size]
            # cvxpy flattens matrix parameters column-major: a Fortran-ordered view writes θ.
            self._views[what] = flat.reshape(p.shape, order="F") if len(p.shape) == 2 else flat
        # Where each block and slack lives in cvxpy's variable vector x.
        self.nx = int(pp.x.size)
        self._u_index = np.concatenate(
            [np.arange(pp.var_id_to_col[v.id], pp.var_id_to_col[v.id] + v.size) for v in variables]
        )
        self._slack_index = {
            name: np.arange(pp.var_id_to_col[v.id], pp.var_id_to_col[v.id] + v.size)
            for name, v in self._slack_vars.items()
        }
        self.n_eq = int(pp.cone_dims.zero)
        self.n_in = int(pp.cone_dims.nonneg)
        self._build_fast_map()
        if verify:
            self._verify_fast_map()
        self._model: Any = None  # persistent daqp.Model, created at the first fast solve
        self._blower = np.empty(self.n_eq + self.n_in)
        self._blower[self.n_eq :] = -np.inf
        self._sense = np.concatenate(
            [np.full(self.n_eq, 5, dtype=np.int32), np.zeros(self.n_in, dtype=np.int32)]
        )
        self._eps_prox = 0.0
        try:
            np.linalg.cholesky(self._mul()[0])
        except np.linalg.LinAlgError:
            self._eps_prox = 1e-6

    # ------------------------------------------------------------------------------------------
    def view(self, what: str) -> FloatArray:
        """The writable view into θ of parameter ``what`` (``"<group>.A"``, ``"<group>.b"``,
        ``"lower"``, ``"upper"``, ``"linear_cost"``).
        """
        return self._views[what]

    def _build_fast_map(self) -> None:
        """Compose cvxpy's tensors into ``M``: ``M @ [θ; 1] = [vec(H); f; vec(A_daqp); b_up]``.

        cvxpy's program is ``min ½xᵀPx + qᵀx`` s.t. ``AF x + bg ∈ {0}^neq × R₊^nin``; DAQP's is
        ``min ½xᵀHx + fᵀx`` s.t. ``b_low ≤ A x ≤ b_up``. So ``H = P``, ``f = q``, equality rows
        ``AF x = −bg``, inequality rows ``−AF x ≤ bg``.
        """
        import scipy.sparse as sp  # only a cvxpy problem pays for scipy.sparse (~0.3 s)

        pp = self._pp
        nx, m = self.nx, self.n_eq + self.n_in
        self._off_h, self._off_f = 0, nx * nx
        self._off_a = self._off_f + nx
        self._off_b = self._off_a + m * nx
        size = self._off_b + m
        pieces: list[sp.coo_array] = []
        ncols = self.theta.size

        def csc_positions(
            reduced: object,
        ) -> tuple[sp.csr_array, NDArray[np.int64], NDArray[np.int64]]:
            reduced.cache(keep_zeros=True)  # type: ignore[attr-defined]
            mat = sp.csr_array(reduced.reduced_mat)  # type: ignore[attr-defined]
            indices, indptr, _shape = reduced.problem_data_index  # type: ignore[attr-defined]
            cols = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
            return mat, np.asarray(indices), cols

        # P (the quadratic cost)
        matp, prow, pcol = csc_positions(pp.reduced_P)
        coo = sp.coo_array(matp)
        pieces.append(
            sp.coo_array(
                (coo.data, (self._off_h + prow[coo.row] * nx + pcol[coo.row], coo.col)),
                shape=(size, ncols),
            )
        )
        # q (the linear cost): rows 0..nx-1 of pp.q; row nx is the constant offset.
        qcoo = sp.coo_array(sp.csr_array(pp.q)[:nx])
        pieces.append(
            sp.coo_array((qcoo.data, (self._off_f + qcoo.row, qcoo.col)), shape=(size, ncols))
        )
        # [AF | bg]
        mata, arow, acol = csc_positions(pp.reduced_A)
        coo = sp.coo_array(mata)
        r, c = arow[coo.row], acol[coo.row]
        sign = np.where(r < self.n_eq, 1.0, -1.0)
        in_a = c < nx
        pieces.append(
            sp.coo_array(
                (
                    sign[in_a] * coo.data[in_a],
                    (self._off_a + r[in_a] * nx + c[in_a], coo.col[in_a]),
                ),
                shape=(size, ncols),
            )
        )
        in_b = ~in_a
        pieces.append(
            sp.coo_array(
                (-sign[in_b] * coo.data[in_b], (self._off_b + r[in_b], coo.col[in_b])),
                shape=(size, ncols),
            )
        )
        total = pieces[0]
        for piece in pieces[1:]:
            total = total + piece
        self._map = sp.csr_array(total)

    def _mul(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        out = self._map @ self.theta
        nx, m = self.nx, self.n_eq + self.n_in
        h = out[: self._off_f].reshape(nx, nx)
        f = out[self._off_f : self._off_a]
        a = out[self._off_a : self._off_b].reshape(m, nx)
        b = out[self._off_b :]
        return h, f, a, b

    def _verify_fast_map(self) -> None:
        rng = np.random.default_rng(0)
        for _ in range(2):
            self.theta[:-1] = rng.standard_normal(self.theta.size - 1)
            h, f, a, b = self._mul()
            values = {
                p.id: np.asarray(self.theta[self._pp.param_id_to_col[p.id] :][: p.size]).reshape(
                    p.shape, order="F"
                )
                for p in self.problem.parameters()
            }
            P, q, _d, AF, bg = self._pp.apply_parameters(values, quad_obj=True, keep_zeros=True)
            sign = np.concatenate([np.ones(self.n_eq), -np.ones(self.n_in)])
            ok = (
                np.allclose(h, P.toarray(), atol=1e-12)
                and np.allclose(f, q, atol=1e-12)
                and np.allclose(a, sign[:, None] * AF.toarray(), atol=1e-12)
                and np.allclose(b, -sign * bg, atol=1e-12)
            )
            if not ok:
                raise CompileError(
                    f"stage {self.name!r}: the fast path's parameter map disagrees with cvxpy's "
                    "apply_parameters (an unsupported cvxpy version?); use solver.path: reference"
                )
        self.theta[:-1] = 0.0

    # ------------------------------------------------------------------------------------------
    def inputs_finite(self) -> bool:
        """Whether every loaded parameter is finite (a NaN never reaches the solver)."""
        return bool(np.isfinite(self.theta).all())

    def solve_fast(self, options: dict[str, object] | None = None) -> QPResult:
        """One tick: one sparse mat-vec into DAQP's arrays, then the persistent DAQP model."""
        import daqp

        t0 = time.perf_counter()
        if not self.inputs_finite():
            return self._failed("non-finite input", t0)
        h, f, a, bup = self._mul()
        blow = self._blower
        blow[: self.n_eq] = bup[: self.n_eq]
        if self._model is None:
            model = daqp.Model()
            settings: dict[str, object] = {"eps_prox": self._eps_prox}
            settings.update(options or {})
            model.settings = settings
            flag, _ = model.setup(h, f, a, bup, blow, self._sense)
            if flag < 0:
                return self._failed(f"DAQP setup failed ({flag})", t0)
            self._model = model
        else:
            self._model.update(f=f, A=a, bupper=bup, blower=blow)
        x, fval, flag, info = self._model.solve()
        if flag < 0:
            # A failed warm start can leave a bad active set: drop the model, start cold next time.
            self._model = None
            return self._failed(
                DAQP_STATUS.get(int(flag), f"daqp_{flag}"), t0, int(info["iterations"])
            )
        x = np.asarray(x)
        return QPResult(
            ok=True,
            status=DAQP_STATUS.get(int(flag), f"daqp_{flag}"),
            u=x[self._u_index],
            slacks={k: x[idx] for k, idx in self._slack_index.items()},
            iterations=int(info["iterations"]),
            solve_time=time.perf_counter() - t0,
            objective=float(fval),
        )

    def solve_reference(
        self, solver: str = "DAQP", options: dict[str, object] | None = None
    ) -> QPResult:
        """The same QP through ``Problem.solve`` (cvxpy's checks and canonicalization)."""
        import cvxpy as cp

        t0 = time.perf_counter()
        if not self.inputs_finite():
            return self._failed("non-finite input", t0)
        for what, p in self._params.items():
            p.value = np.array(self._views[what])
        try:
            self.problem.solve(solver=solver.upper(), **(options or {}))
        except cp.error.SolverError as err:
            return self._failed(f"solver error: {err}", t0)
        status = str(self.problem.status)
        if status not in ("optimal", "optimal_inaccurate"):
            return self._failed(status, t0)
        u = np.concatenate([np.atleast_1d(np.asarray(v.value)) for v in self._variables])
        stats = self.problem.solver_stats
        return QPResult(
            ok=True,
            status=status,
            u=u,
            slacks={k: np.atleast_1d(np.asarray(v.value)) for k, v in self._slack_vars.items()},
            iterations=int(stats.num_iters or 0) if stats is not None else 0,
            solve_time=time.perf_counter() - t0,
            objective=float(self.problem.value),
        )

    def _failed(self, status: str, t0: float, iterations: int = 0) -> QPResult:
        return QPResult(
            ok=False,
            status=status,
            u=np.zeros(self.n),
            slacks={g.name: np.zeros(g.rows) for g in self.groups if g.soft},
            iterations=iterations,
            solve_time=time.perf_counter() - t0,
        )
