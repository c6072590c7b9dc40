"""The fast path of a stage: rows written where DAQP reads them.

:class:`DirectQP` lays out DAQP's dense problem for a :class:`~vkctask.compiler.qp.QPTemplate`
once, by hand, over ``x = [u; ν]`` (the stage's variables, then one slack per soft row)::

    min ½ xᵀ H x + fᵀ x     H = diag(2d, 2w)           (Σ d_k u_k² + Σ w_i ‖ν_i‖²)
    s.t. lower ≤ u ≤ upper                              (DAQP simple bounds)
         b_low ≤ [A_i | I_i] x ≤ b_i                    (b_low = b_i for equalities, else −∞)

and hands out the same views as :class:`~vkctask.compiler.qp.CompiledQP` (``"<group>.A"``,
``"<group>.b"``, ``"lower"``, ``"upper"``, ``"linear_cost"``) — but as views into DAQP's own
arrays (rows of ``A``, entries of ``b_upper``, ``b_lower`` and ``f``). A constraint's fill
therefore lands where the solver reads it: no parameter vector, no parameter map, no per-tick
allocation of the problem; a tick copies the equality rows' right side into ``b_low`` and calls
the persistent :class:`daqp.Model`.

The cvxpy problem (:class:`CompiledQP`, built once and DPP-checked) stays the definition of
the stage: :meth:`DirectQP.solve_reference` writes the same numbers into its parameters and
calls ``Problem.solve``; the tests compare both paths tick by tick to 1e-9, and
:meth:`DirectQP.verify` does so on sample problems when the stage is built.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from vkctask.compiler import native_qp
from vkctask.compiler.native_qp import NOT_FINITE, SETUP_FAILED
from vkctask.compiler.qp import DAQP_STATUS, CompiledQP, QPResult, QPTemplate
from vkctask.errors import CompileError
from vkctask.types import FloatArray

if TYPE_CHECKING:
    from vkctask.compiler.native_qp import NativeSolver

#: DAQP's "no bound" value.
_INF = 1e30
#: Options never seen (the native settings are made at the first solve).
_UNSET = object()


class DirectQP:
    """A stage's QP as DAQP's dense arrays, filled in place (see the module doc)."""

    def __init__(
        self,
        template: QPTemplate,
        reference: CompiledQP | None = None,
        *,
        native: bool | None = None,
    ) -> None:
        self.template = template
        self.name = template.name
        self.groups = list(template.groups)
        self.n = n = template.n
        self.reference = reference
        soft = [g for g in self.groups if g.soft]
        ns = sum(g.rows for g in soft)
        self.nx = nx = n + ns
        self.m = m = sum(g.rows for g in self.groups)
        h = np.zeros(nx)
        h[:n] = 2.0 * np.asarray(template.quadratic, dtype=float)
        # DAQP's arrays, one buffer: a single product checks that every input is finite.
        self._buf = np.zeros(m * nx + nx + 2 * (nx + m))
        cut = np.cumsum([m * nx, nx, nx + m])
        self.A = self._buf[: cut[0]].reshape(m, nx)
        self.f = self._buf[cut[0] : cut[1]]
        self.bup = self._buf[cut[1] : cut[2]]
        self.blo = self._buf[cut[2] :]
        self.bup[:] = _INF
        self.blo[:] = -_INF
        self.sense = np.zeros(nx + m, dtype=np.int32)
        self._views: dict[str, FloatArray] = {}
        self._slack_index: dict[str, slice] = {}
        eq_rows: list[int] = []
        r, s = 0, n
        for g in self.groups:
            rows = slice(r, r + g.rows)
            self._views[f"{g.name}.A"] = self.A[rows, :n]
            self._views[f"{g.name}.b"] = self.bup[nx + r : nx + r + g.rows]
            if g.soft:
                h[s : s + g.rows] = 2.0 * float(g.slack_weight)  # type: ignore[arg-type]
                self.A[rows, s : s + g.rows] = np.eye(g.rows)
                self._slack_index[g.name] = slice(s, s + g.rows)
                s += g.rows
            if g.sense == "eq":
                eq_rows.extend(range(nx + r, nx + r + g.rows))
                self.sense[nx + r : nx + r + g.rows] = 5  # equality: active and immutable
            r += g.rows
        self._eq = np.asarray(eq_rows, dtype=np.int64)
        #: the equality rows' (lower, upper) bounds as pairs of views, one per run of rows
        self._eq_views: list[tuple[FloatArray, FloatArray]] = []
        for start, stop in _runs(eq_rows):
            self._eq_views.append((self.blo[start:stop], self.bup[start:stop]))
        self._slacks = list(self._slack_index.items())
        self._views["lower"] = self.blo[:n]
        self._views["upper"] = self.bup[:n]
        self._views["linear_cost"] = self.f[:n]
        self.H = np.diag(h)
        self._eps_prox = 0.0 if np.all(h > 0.0) else 1e-6
        self._model: Any = None
        # The native solve (vkctask/native/qp.c), unless it is unavailable or ``native`` is
        # False; it drives DAQP's workspace with daqp.Model's calls, so both paths agree bit
        # for bit (compiler/native_qp.py).
        self._native: NativeSolver | None = None
        if native is not False:
            self._native = native_qp.solver_for(self)
            if native and self._native is None:
                raise RuntimeError(f"stage {self.name!r}: the native DAQP solve is unavailable")
        self._configured: object = _UNSET  # the options the native settings were made from

    # ------------------------------------------------------------------------------------------
    def view(self, what: str) -> FloatArray:
        """The writable view (into DAQP's arrays) of ``"<group>.A"``, ``"<group>.b"``,
        ``"lower"``, ``"upper"`` or ``"linear_cost"``.
        """
        return self._views[what]

    def inputs_finite(self) -> bool:
        """Whether every loaded parameter is finite (a NaN never reaches the solver).

        One product over DAQP's arrays: a NaN or an infinity anywhere makes ``x · x`` NaN or
        infinite (a BLAS ``ddot``, cheaper than a ufunc reduction). Only when it is not finite
        are the entries looked at one by one (large finite entries can overflow it).
        """
        buf = self._buf
        return math.isfinite(buf.dot(buf)) or bool(np.isfinite(buf).all())

    @property
    def native(self) -> bool:
        """Whether :meth:`solve_fast` runs the native kernel (else ``daqp.Model``).

        Settable: ``False`` switches to ``daqp.Model``, ``True`` to the kernel (a
        ``RuntimeError`` when it is unavailable); either way the next solve starts cold.
        """
        return self._native is not None

    @native.setter
    def native(self, on: bool) -> None:
        self.reset()
        self._native = native_qp.solver_for(self) if on else None
        self._configured = _UNSET
        if on and self._native is None:
            raise RuntimeError(f"stage {self.name!r}: the native DAQP solve is unavailable")

    def solve_fast(self, options: dict[str, object] | None = None) -> QPResult:
        """One tick: equality rows' lower bounds, then the persistent DAQP model.

        Natively (one call, :class:`~vkctask.compiler.native_qp.NativeSolver`) or through
        ``daqp.Model`` (:meth:`_solve_model`): the same DAQP calls, the same result.
        """
        nat = self._native
        if nat is None:
            return self._solve_model(options)
        t0 = time.perf_counter()
        if options is not self._configured:
            settings: dict[str, object] = {"eps_prox": self._eps_prox}
            settings.update(options or {})
            nat.configure(settings)
            self._configured = options
        flag = nat.tick()
        return self.native_result(flag, t0=t0)

    def native_result(
        self, flag: int, solve_time: float = 0.0, t0: float | None = None
    ) -> QPResult:
        """The result of the native solve that returned ``flag`` (its solution, iterations and
        objective are the kernel's outputs until the next solve): what :meth:`solve_fast`
        returns, and the fused tick (:mod:`vkctask.compiler.fused`) reads. ``solve_time``, or
        the time since ``t0``.
        """
        nat = self._native
        assert nat is not None
        out = nat.out
        if flag < 0:
            what = out[2]
            if what == NOT_FINITE:
                return self._failed("non-finite input", t0, solve_time=solve_time)
            if what == SETUP_FAILED:
                return self._failed(f"DAQP setup failed ({flag})", t0, solve_time=solve_time)
            return self._failed(_status(flag), t0, int(out[1]), solve_time=solve_time)
        x = nat.x.copy()
        return QPResult(
            True,
            _status(flag),
            x[: self.n],
            {k: x[sl] for k, sl in self._slacks},
            int(out[1]),
            solve_time if t0 is None else time.perf_counter() - t0,
            float(out[0]),
        )

    def reset(self) -> None:
        """Drop the solver's warm start: the next :meth:`solve_fast` sets DAQP up cold."""
        self._model = None
        if self._native is not None:
            self._native.reset()

    def _solve_model(self, options: dict[str, object] | None = None) -> QPResult:
        """:meth:`solve_fast` through the Python ``daqp.Model`` (the reference of the native
        kernel, and the path when it is unavailable).
        """
        t0 = time.perf_counter()
        buf = self._buf
        if not math.isfinite(buf.dot(buf)) and not np.isfinite(buf).all():
            return self._failed("non-finite input", t0)
        for lo, up in self._eq_views:
            lo[...] = up
        model = self._model
        if model is None:
            import daqp

            model = daqp.Model()
            settings: dict[str, object] = {"eps_prox": self._eps_prox}
            settings.update(options or {})
            model.settings = settings
            flag, _ = model.setup(self.H, self.f, self.A, self.bup, self.blo, self.sense)
            if flag < 0:
                return self._failed(f"DAQP setup failed ({flag})", t0)
            self._model = model
        else:
            model.update(f=self.f, A=self.A, bupper=self.bup, blower=self.blo)
        x, fval, flag, info = model.solve()
        if flag < 0:
            # A failed warm start can leave a bad active set: drop the model, start cold next time.
            self._model = None
            return self._failed(_status(flag), t0, int(info["iterations"]))
        return QPResult(
            True,
            _status(flag),
            x[: self.n],
            {k: x[sl] for k, sl in self._slacks},
            int(info["iterations"]),
            time.perf_counter() - t0,
            float(fval),
        )

    def _reference(self) -> CompiledQP:
        if self.reference is None:
            self.reference = self.template.compile()
        return self.reference

    def solve_reference(
        self, solver: str = "DAQP", options: dict[str, object] | None = None
    ) -> QPResult:
        """The same numbers through the stage's cvxpy problem (``Problem.solve``)."""
        ref = self._reference()
        for what, v in self._views.items():
            ref.view(what)[:] = v
        return ref.solve_reference(solver, options)

    def verify(self, samples: int = 2, seed: int = 0, atol: float = 1e-7) -> None:
        """Check the hand-laid-out problem against the cvxpy problem on random feasible
        samples (both solved with DAQP); raises :class:`CompileError` on a mismatch.
        """
        rng = np.random.default_rng(seed)
        saved = {k: v.copy() for k, v in self._views.items()}
        try:
            for _ in range(samples):
                u0 = 0.1 * rng.standard_normal(self.n)
                for g in self.groups:
                    a = rng.standard_normal((g.rows, self.n))
                    self.view(f"{g.name}.A")[:] = a
                    b = a @ u0 + (np.abs(rng.standard_normal(g.rows)) if g.sense == "le" else 0)
                    self.view(f"{g.name}.b")[:] = b
                self.view("lower")[:] = -1.0
                self.view("upper")[:] = 1.0
                self.view("linear_cost")[:] = 0.1 * rng.standard_normal(self.n)
                fast, ref = self.solve_fast(), self.solve_reference()
                if not (fast.ok and ref.ok) or not np.allclose(fast.u, ref.u, atol=atol):
                    raise CompileError(
                        f"stage {self.name!r}: the fast path disagrees with the cvxpy problem "
                        f"({fast.status} vs {ref.status}); use solver.path: reference"
                    )
        finally:
            for k, v in saved.items():
                self._views[k][:] = v
            self.reset()

    def _failed(
        self, status: str, t0: float | None, iterations: int = 0, *, solve_time: float = 0.0
    ) -> QPResult:
        return QPResult(
            ok=False,
            status=status,
            u=np.zeros(self.n),
            slacks={g.name: np.zeros(g.rows) for g in self.groups if g.soft},
            iterations=iterations,
            solve_time=solve_time if t0 is None else time.perf_counter() - t0,
        )


# The product of inputs that are not all finite may raise numpy's floating-point warnings
# (``inf − inf``, an overflow); those inputs give the "non-finite input" status instead.
warnings.filterwarnings("ignore", category=RuntimeWarning, module=__name__)


def _status(flag: int) -> str:
    """DAQP's exit flag as a status name."""
    return DAQP_STATUS.get(int(flag)) or f"daqp_{flag}"


def _runs(rows: list[int]) -> list[tuple[int, int]]:
    """``rows`` (increasing) as ``(start, stop)`` runs of consecutive integers."""
    out: list[tuple[int, int]] = []
    for r in rows:
        if out and out[-1][1] == r:
            out[-1] = (out[-1][0], r + 1)
        else:
            out.append((r, r + 1))
    return out
