"""A solved tick's logged row, kept raw per tick and expanded per part.

:class:`~vkctask.sim.blocks.BlockRecorder` keeps, for each solved tick, what the reports and
metrics are made from (the row layout of :meth:`~vkctask.sim.blocks.BlockRecorder._solved_parts`).
Most of those numbers are products or copies of arrays the tick has already filled: a
constraint's value ``A u`` and its bound ``b`` (the kinds whose report is the default
:meth:`~vkctask.constraints.base.Constraint.task_value`), the active flags' ``A u + ν`` over
the stage's columns, the bounds' ranges, both arms' Jacobians and poses, γ and ``g_tv``.
Computed per tick in Python each is a small numpy call with its overhead (~40–80 µs a tick in
all, measured).

:class:`RawRowPlan` therefore keeps per solved tick only the *sources*, copied into one raw
row by one ``np.concatenate``: ``u``; the solver buffers the constraints' rows ``A`` and ``b``
are views of (each buffer whole, once: a stage's rows share one); each slack; the report inputs
and task values a kind computes itself; the bounds' ranges that change; on the native path the
tick's kinematics buffer whole (:class:`~vkctask.model.native_kin.KinBuffers`: the arms'
Jacobians and poses, γ, ``g_tv``), else those read one by one. :meth:`RawRowPlan.expand` turns
a part's raw rows into the kept rows with one gather for every copied number and one product
per constraint for the whole part (``np.matmul`` of the stacked rows, made contiguous: the
same BLAS call per tick as the tick's ``A @ x``, so the same numbers bit for bit).

A kind whose report numbers are those of one pose of the tick says so
(:meth:`~vkctask.constraints.base.Constraint.report_pose`,
:meth:`~vkctask.constraints.base.Constraint.value_pose`: the obstacle's frame origin, the
closed loop's ``g_{e1,e2}``, the height's coordinate): a pose the kinematics buffer holds is
then read from its copy, another one copied whole per tick, instead of a call of the kind.

After a tick run whole in the fused native call (:attr:`Controller.last_fused
<vkctask.controller.Controller.last_fused>`) every source sits in an array bound at build
time (the command, each stage's solution, the solver arrays, the frame poses the rows read,
the bounds) or in the tick's kinematics buffer, so :meth:`RawRowPlan.tick_fused` copies the
raw row in one native call (``vkctask/native/gather.c``), leaving to Python only what no
array holds (a time-varying task bound, a kind's own task value or slack report). The op
loop :meth:`RawRowPlan.tick` keeps every other tick; the first fused tick is kept by both and
the copy dropped unless they agree bit for bit.

The kept rows are exactly those of the per-tick path: the plan checks that on the tick it is
built on (:meth:`RawRowPlan.build` returns ``None`` otherwise, and the recorder keeps the
per-tick path) and ``tests/sim/test_row_plan.py`` over whole runs. A constraint bound to
another block after the plan was made (:meth:`~vkctask.constraints.base.Constraint.bind`)
makes :meth:`RawRowPlan.tick` raise :class:`StalePlan`; the recorder then expands what it kept
and goes on by the per-tick path.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from operator import attrgetter
from typing import Any

import numpy as np

from vkctask import native
from vkctask.constraints.base import Constraint, PoseRead
from vkctask.controller import Controller
from vkctask.model.lie import inv_se3
from vkctask.types import FloatArray, IntArray

# per-tick op codes (RawRowPlan.tick)
(_U, _ROOTS, _TV, _INP, _SLACK, _SLACK_FN, _NU, _BTV, _BLOHI, _KIN, _ARMS, _GAMMA, _GTV) = range(13)
_FLAGS, _POSE, _BOUND = 13, 14, 15
#: the ops a fused tick's gather cannot copy: run in Python, written into their raw columns
_PY_OPS = (_TV, _INP, _SLACK_FN, _BTV, _BOUND, _GTV)

#: gather.c's function: the copy plan, the tick's kinematics buffer, the raw row
_GATHER = {"gather_run": (None, (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p))}

#: a stage's statistics as :class:`~vkctask.sim.blocks.LoggedCommand` keeps them
stage_stats = attrgetter("name", "status", "iterations", "solve_time", "total_time")


class StalePlan(Exception):
    """A constraint reads another block than the one the plan copies (it was bound again)."""


def _default_task_value(con: Constraint) -> bool:
    return type(con).task_value is Constraint.task_value


def _default_report_slack(con: Constraint) -> bool:
    return type(con).report_slack is Constraint.report_slack


def _root(a: FloatArray) -> FloatArray:
    r = a
    while isinstance(r.base, np.ndarray):
        r = r.base
    return r


def _index_in(view: FloatArray, root: FloatArray) -> IntArray | None:
    """The flat indices of ``view``'s numbers in ``root`` (C-contiguous float64), shaped as
    ``view``; ``None`` if ``view`` does not lie in ``root`` as a strided view.
    """
    if not root.flags.c_contiguous or root.dtype != np.float64 or view.dtype != np.float64:
        return None
    off = view.__array_interface__["data"][0] - root.__array_interface__["data"][0]
    if off % 8 or any(s % 8 for s in view.strides) or off < 0:
        return None
    out: IntArray = np.full(view.shape, off // 8, dtype=np.intp)
    for d, (n, stride) in enumerate(zip(view.shape, view.strides, strict=True)):
        shape = [1] * view.ndim
        shape[d] = n
        out = out + (np.arange(n, dtype=np.intp) * (stride // 8)).reshape(shape)
    if out.size and (out.min() < 0 or out.max() >= root.size):
        return None
    if not np.array_equal(root.reshape(-1)[out], view):
        return None
    return out


class RawRowPlan:
    """The per-tick copies and per-part products of a solved tick's row (see the module doc).

    Built by :meth:`build` from the recorder's per-tick plan (``BlockRecorder._make_plan``:
    per stage its columns, its constraints ``(con, block report, soft, loaded rows, zeros)``
    and its bounds ``(bound, block report, static range)``) on a solved tick.
    """

    def __init__(self, ops: list[tuple[Any, ...]], flags: FloatArray) -> None:
        self._ops = ops
        self._flags = flags  # per tick: whether each active flag's row had a slack
        #: the raw row's width: the base row, then the solved tick's sources
        self.width = 0
        self._bw = 0
        self._full = 0
        # the raw column of each kept column (a product's or constant's: a placeholder)
        self._copy_src: IntArray = np.zeros(0, np.intp)
        # the raw columns of the products' operands, side by side
        self._operands: IntArray = np.zeros(0, np.intp)
        # (kept columns, k, s, where in the operands A (k, s) starts, x (s,), ν (k,) or -1,
        # ν's flag or -1)
        self._products: list[tuple[slice, int, int, int, int, int, int]] = []
        self._consts: list[tuple[slice, FloatArray]] = []
        #: a fused tick's raw row as one native copy (:meth:`tick_fused`), or ``None``
        self.fused: _FusedGather | None = None
        #: whether the copy was held to :meth:`tick` on a fused tick (without, with the base)
        self._checked = [False, False]

    # -- per tick ---------------------------------------------------------------------------
    def tick(self, c: Controller, values: list[Any]) -> None:
        """Append the last solved tick's sources to ``values`` (the raw row's solved part);
        raises :class:`StalePlan` when a constraint was bound to another block.
        """
        ctx = c.last_context
        last = c._last
        assert ctx is not None and last is not None
        u, results = last
        append = values.append
        slacks = [res.qp.slacks for res in results]
        flags = self._flags
        for op in self._ops:
            code = op[0]
            if code == _SLACK:
                nu = slacks[op[1]].get(op[2])
                if op[4] >= 0:
                    flags[op[4]] = nu is not None
                append(op[3] if nu is None else nu)
            elif code == _ROOTS:
                for con, blk in op[1]:
                    if con.block is not blk:
                        raise StalePlan(con.name)
                values += op[2]
            elif code == _KIN:
                nat = ctx._nat
                if nat is not None and nat.arr.size == op[1]:
                    append(nat.arr[op[10] : op[11]])
                else:
                    append(self._kin_generic(ctx, op)[op[10] : op[11]])
            elif code == _NU:
                nu = slacks[op[1]].get(op[2])
                flags[op[4]] = nu is not None
                append(op[3] if nu is None else nu)
            elif code == _INP:
                append(op[1].report_inputs(ctx, u))
            elif code == _TV:
                values += op[1].task_value(ctx, u)
            elif code == _U:
                append(u)
            elif code == _FLAGS:
                append(flags)
            elif code == _SLACK_FN:
                nu = slacks[op[1]].get(op[2])
                append(op[4].report_slack(op[3] if nu is None else nu))
            elif code == _BTV:
                values += op[1].task_value(ctx, u, op[2])[:2]
            elif code == _BLOHI:
                bc, cols = op[1], op[2]
                append(bc.lo[cols])
                append(bc.hi[cols])
            elif code == _POSE:
                append(ctx.relative_pose(op[1], op[2]))
            elif code == _BOUND:
                append(op[1].task_bound(ctx.t))
            elif code == _ARMS:
                arms = ctx.arms
                jac, pose = arms.jacobian, arms.pose
                values += (jac[0], jac[1], pose[0], pose[1])
            elif code == _GAMMA:
                append(np.array([ctx.arm_manipulability(0)[0], ctx.arm_manipulability(1)[0]]))
            else:  # _GTV
                append(_g_tv(ctx))

    @property
    def stepped_ready(self) -> bool:
        """Whether :meth:`tick_fused` can copy a stepped tick's whole raw row (the base row
        included) without being given the base row's parts: a fused copy with the base, held
        to :meth:`tick` once already.
        """
        fg = self.fused
        return fg is not None and fg.plan_all != 0 and self._checked[True]

    def tick_fused(
        self, c: Controller, row: FloatArray, base: list[Any], addr: int, stepped: bool = False
    ) -> bool:
        """Write the last tick's whole raw row into ``row`` (at address ``addr``) when that
        tick ran whole in the fused native call (:attr:`Controller.last_fused`): the solved
        part copied from the arrays the tick wrote in one native call
        (``vkctask/native/gather.c``) and the few ops it cannot copy run here; the base row
        ``base`` (its parts) concatenated, or, when ``stepped`` (the base's arrays are those
        the tick was stepped with, and :meth:`build` was given where the fused tick keeps
        them), copied in the same call. ``False`` (nothing to rely on in ``row``) when the copy
        cannot serve this tick; :meth:`tick` then does. The first fused tick of each kind
        (with and without the base) is also kept by :meth:`tick`, and the copy is dropped for
        good unless the two give the same kept row bit for bit. Raises :class:`StalePlan` as
        :meth:`tick`.
        """
        fg = self.fused
        ctx = c.last_context
        assert fg is not None and ctx is not None
        nat = ctx._nat
        if nat is None or nat.arr.size != fg.kin_size:
            return False
        for con, blk in fg.guards:
            if con.block is not blk:
                raise StalePlan(con.name)
        for obj, name, value in fg.same:
            if getattr(obj, name) is not value:
                return False
        if stepped and fg.plan_all:
            fg.run(fg.plan_all, nat.addr, addr)
        else:
            stepped = False
            np.concatenate(base, out=row[: self._bw])
            fg.run(fg.plan, nat.addr, addr)
        for bound, obj, start, stop in fg.py:
            if bound:  # a task bound at the tick's time
                row[start:stop] = obj.task_bound(ctx.t)
            else:  # a plan of one op
                vals: list[Any] = []
                obj.tick(c, vals)
                np.concatenate(vals, axis=None, out=row[start:stop])
        if not self._checked[stepped]:
            self._checked[stepped] = True
            vals = list(base)
            self.tick(c, vals)
            ref = np.concatenate(vals, axis=None)
            mine = self.expand(row[None], [False])
            if mine.tobytes() != self.expand(ref[None], [False]).tobytes():
                self.fused = None
                row[:] = ref
        return True

    def _bind_fused(
        self,
        c: Controller,
        item_at: dict[tuple[int, int], tuple[int, int]],
        base: Sequence[FloatArray] | None,
    ) -> None:
        """Lay out :meth:`tick_fused`'s copy for controller ``c`` (its fused plan, the raw
        layout ``item_at``: per op and item its columns; ``base``: the arrays the base row's
        parts are in after a fused tick, if known); none when ``c`` has no fused tick, the
        ``gather`` kernel is unavailable, or a source is not where the copy could read it.
        """
        fz = c._fused
        if fz is None:
            return
        lib = native.bind("gather", _GATHER)
        if lib is None:
            return
        src: list[int] = []
        src_off: list[int] = []
        lens: list[int] = []
        dst: list[int] = []
        keep: list[Any] = []
        guards: tuple[tuple[Constraint, Any], ...] = ()
        same: list[tuple[object, str, object]] = []
        py: list[tuple[bool, Any, int, int]] = []
        kin_size = -1
        flags = np.zeros(self._flags.size)

        def copy(a: FloatArray, start: int, at: int, n: int) -> None:
            keep.append(a)
            src.append(native.address(a) + 8 * start)
            src_off.append(0)
            lens.append(n)
            dst.append(at)

        nitems: dict[int, int] = {}
        for i, _ in item_at:
            nitems[i] = nitems.get(i, 0) + 1
        for i, o in enumerate(self._ops):
            code = o[0]
            off, n = item_at[(i, 0)]
            if code == _U:
                if fz.u.size != n:
                    return
                copy(fz.u, 0, off, n)
            elif code == _ROOTS:
                guards = o[1]
                for j, r in enumerate(o[2]):
                    copy(r, 0, *item_at[(i, j)])
            elif code == _KIN:
                kin_size = o[1]
                src.append(0)
                src_off.append(o[10])
                lens.append(n)
                dst.append(off)
            elif code == _POSE and o[2] is None and fz.frame_pose(o[1]) is not None:
                g = fz.frame_pose(o[1])
                assert g is not None and n == 16
                copy(g, 0, off, n)
            elif code in (_SLACK, _NU):
                si, name, zeros, flag = o[1:5]
                qp = fz.qps[si]
                solver = getattr(qp, "_native", None)
                sl = getattr(qp, "_slack_index", {}).get(name)
                if code == _SLACK:  # a soft group's slack: in the solver's solution
                    if solver is None or sl is None or sl.stop - sl.start != n:
                        return
                    copy(solver.x, sl.start, off, n)
                    if flag >= 0:
                        flags[flag] = 1.0
                else:  # hard rows: no slack on a tick solved in the fused call
                    if sl is not None or zeros.size != n:
                        return
                    copy(zeros, 0, off, n)
            elif code == _FLAGS:
                copy(flags, 0, off, n)
            elif code == _BLOHI:
                bc, cols = o[1], np.asarray(o[2], dtype=np.intp).reshape(-1)
                for j, name in enumerate(("lo", "hi")):
                    a = getattr(bc, name)
                    if a.dtype != np.float64 or not a.flags.c_contiguous:
                        return
                    same.append((bc, name, a))
                    at = item_at[(i, j)][0]
                    for start, stop, d in _runs(cols):
                        copy(a, start, at + d, stop - start)
            elif code == _BOUND and (fixed := _static_bound(o[1], n)) is not None:
                copy(fixed, 0, off, n)  # a constant target: copied with the rest, not per tick
            elif code in _PY_OPS or code == _POSE:
                last_off, last_n = item_at[(i, nitems[i] - 1)]
                one = (True, o[1]) if code == _BOUND else (False, RawRowPlan([o], self._flags))
                py.append((*one, off, last_off + last_n))
            else:  # (_ARMS, _GAMMA: a plan without the kinematics buffer)
                return
        if kin_size < 0:
            return
        plans = [self._gather_plan(src, src_off, lens, dst, keep)]
        if base is not None and sum(a.size for a in base) == self._bw:
            at = 0
            n0 = len(src)
            for a in base:
                copy(a, 0, at, a.size)
                at += a.size
            # the base's copies first, then the solved part's
            order = list(range(n0, len(src))) + list(range(n0))
            src, src_off, lens, dst = ([x[k] for k in order] for x in (src, src_off, lens, dst))
            plans.append(self._gather_plan(src, src_off, lens, dst, keep))
        run = lib.gather_run
        self.fused = _FusedGather(
            run, plans[0], plans[1] if len(plans) > 1 else 0, (keep, fz), kin_size, guards,
            tuple(same), py
        )  # fmt: skip

    @staticmethod
    def _gather_plan(
        src: list[int], src_off: list[int], lens: list[int], dst: list[int], keep: list[Any]
    ) -> int:
        """The address of a ``gather_plan`` of these copies (it and its arrays kept in
        ``keep``).
        """
        arrays = [np.asarray(x, dtype=np.int64) for x in (src, src_off, lens, dst)]
        plan = _GatherPlan(len(src), *(native.address(a, np.int64) for a in arrays))
        keep += [plan, *arrays]
        return ctypes.addressof(plan)

    @staticmethod
    def _kin_generic(ctx: Any, op: tuple[Any, ...]) -> FloatArray:
        """A tick without the native kinematics buffer: the numbers the plan reads from it,
        written where the buffer has them.
        """
        _, _, scratch, ij1, ij2, ip1, ip2, ig, igtv, poses = op[:10]
        arms = ctx.arms
        scratch[ij1] = arms.jacobian[0]
        scratch[ij2] = arms.jacobian[1]
        scratch[ip1] = arms.pose[0]
        scratch[ip2] = arms.pose[1]
        scratch[ig[0]] = ctx.arm_manipulability(0)[0]
        scratch[ig[1]] = ctx.arm_manipulability(1)[0]
        if igtv is not None:
            scratch[igtv] = _g_tv(ctx)
        for frame, ref, at in poses:  # the report poses the plan reads from the buffer
            scratch[at] = ctx.relative_pose(frame, ref).reshape(-1)
        out: FloatArray = scratch
        return out

    # -- per part ---------------------------------------------------------------------------
    @property
    def kept_width(self) -> int:
        """The kept rows' width (:meth:`expand`'s)."""
        return self._full

    def expand(
        self, raw: FloatArray, fallback: Sequence[bool], out: FloatArray | None = None
    ) -> FloatArray:
        """The kept rows (B, :attr:`kept_width`) of a part's raw rows (B, :attr:`width`); a
        fallback tick's solved part is zeros, as the per-tick path keeps it. ``out``: the
        array to write them into (C-contiguous, e.g. memory shared with the log's writer),
        else a new one.
        """
        nb = raw.shape[0]
        # every copied number (products: below); into out without a buffer in between
        # (numpy buffers take's output in its default mode, "raise": the indices are valid)
        out = np.take(raw, self._copy_src, axis=1, out=out, mode="raise" if out is None else "clip")
        ops = np.take(raw, self._operands, axis=1)  # the products' operands, side by side
        rs = ops.strides[0]
        for dst, k, s, oa, ox, onu, oflag in self._products:
            # each tick's A (k, s) and x (s,) contiguous, as the tick's own rows and u[cols]:
            # the same BLAS call per tick (a strided operand takes numpy's own loop, which sums
            # in another order)
            a = np.ndarray((nb, k, s), np.float64, ops, 8 * oa, (rs, 8 * s, 8))
            x = np.ndarray((nb, s, 1), np.float64, ops, 8 * ox, (rs, 8, 8))
            y = np.matmul(a, x)[:, :, 0]
            if onu >= 0:  # + ν on the ticks that had one (exactly: not + 0 on the others)
                y = np.where(ops[:, oflag : oflag + 1] != 0.0, y + ops[:, onu : onu + k], y)
            out[:, dst] = y
        for dst, value in self._consts:
            out[:, dst] = value
        if any(fallback):
            out[np.asarray(fallback, dtype=bool), self._bw :] = 0.0
        return out

    # -- build ------------------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        c: Controller,
        plan: list[Any],
        base: list[Any],
        base_width: int,
        expected: FloatArray,
        fused_base: Sequence[FloatArray] | None = None,
    ) -> RawRowPlan | None:
        """The plan of controller ``c`` (its last tick solved), or ``None`` if it does not give
        ``expected`` (the tick's full row by the per-tick path) bit for bit. ``base``: the
        tick's base row parts (``base_width`` numbers); ``fused_base``: the arrays the base
        row's numbers are in after a fused tick (see :meth:`tick_fused`), if any.
        """
        ctx = c.last_context
        assert ctx is not None and c._last is not None
        ops: list[tuple[Any, ...]] = []
        # what the kept row is made of, in its order: ("copy", src) / ("const", value) /
        # ("product", a, columns, nu, flag), each source as (op, item, flat index or None)
        kept: list[tuple[Any, ...]] = []
        roots: dict[int, FloatArray] = {}
        guards: list[tuple[Constraint, Any]] = []
        nflags = 0

        def root_of(a: FloatArray) -> tuple[str, int, IntArray] | None:
            r = _root(a)
            idx = _index_in(a, r)
            if idx is None:
                return None
            roots.setdefault(id(r), r)
            return ("root", id(r), idx)

        def op(*o: Any) -> int:
            ops.append(o)
            return len(ops) - 1

        u_op = op(_U)
        kin = _kin_op(c, ctx)
        k_op = op(*kin) if kin is not None else -1
        pose_ops: dict[tuple[str, str | None], int] = {}
        square = np.arange(16, dtype=np.intp).reshape(4, 4)

        def pose_src(read: PoseRead) -> tuple[int, int, IntArray]:
            # a pose in the kinematics buffer is copied with it; another one on its own
            local = square[read.index].reshape(-1)
            if kin is not None:
                field = _kin_field(c, ctx, read.frame, read.ref)
                if field is not None:
                    kin[-1].append((read.frame, read.ref, field))  # (for a numpy-path tick)
                    return (k_op, 0, field[local])
            key = (read.frame, read.ref)
            i = pose_ops.get(key)
            if i is None:
                i = pose_ops[key] = op(_POSE, read.frame, read.ref)
            return (i, 0, local)

        for si, (cols, cons, bounds) in enumerate(plan):
            columns = np.asarray(cols, dtype=np.intp)
            for con, block, soft, rows, zeros in cons:
                if block:
                    if type(con).report_inputs is not Constraint.report_inputs:
                        read = con.report_pose()
                        kept.append(
                            ("copy", (op(_INP, con), 0, None) if read is None else pose_src(read))
                        )
                    # (else none: the default's are no numbers)
                elif _default_task_value(con):
                    blk = con.block
                    a, b = root_of(blk.A), root_of(blk.b)
                    support = np.asarray(con.support, dtype=np.intp)
                    if a is None or b is None:
                        return None
                    guards.append((con, blk))
                    kept.append(("product", a, support, None, None))
                    kept.append(("copy", b))
                elif (read := con.value_pose()) is not None:
                    kept += [("copy", pose_src(read)), ("copy", (op(_BOUND, con), 0, None))]
                else:
                    i = op(_TV, con)
                    kept += [("copy", (i, 0, None)), ("copy", (i, 1, None))]
                nu_src: tuple[Any, ...] | None = None
                flag = -1
                if rows is not None:
                    flag, nflags = nflags, nflags + 1
                if soft:
                    if _default_report_slack(con):
                        i = op(_SLACK, si, con.name, zeros, flag)
                        nu_src = (i, 0, None)
                    else:
                        i = op(_SLACK_FN, si, con.name, zeros, con)
                    kept.append(("copy", (i, 0, None)))
                if rows is not None:
                    if nu_src is None:  # hard rows: a slack only when relaxed
                        nu_src = (op(_NU, si, con.name, zeros, flag), 0, None)
                    a, b = root_of(rows[0]), root_of(rows[1])
                    if a is None or b is None:
                        return None
                    kept.append(("product", a, columns, nu_src, flag))
                    kept.append(("copy", b))
            for bc, block, fixed in bounds:
                if not block:
                    i = op(_BTV, bc, cols)
                    kept += [("copy", (i, 0, None)), ("copy", (i, 1, None))]
                if fixed is not None:
                    kept += [("const", fixed[0]), ("const", fixed[1])]
                else:
                    i = op(_BLOHI, bc, cols)
                    kept += [("copy", (i, 0, None)), ("copy", (i, 1, None))]
        # each root is copied over the span of its numbers the kept row reads (a persistent
        # view of it), and the kinematics buffer too: a narrower raw row
        span: dict[int, tuple[int, int]] = {}
        for item in kept:
            for src in item[1:]:
                if isinstance(src, tuple) and src and src[0] == "root" and src[2].size:
                    lo, hi = span.get(src[1], (src[2].min(), src[2].max() + 1))
                    span[src[1]] = (min(lo, int(src[2].min())), max(hi, int(src[2].max()) + 1))
        root_views = tuple(r.reshape(-1)[slice(*span.get(key, (0, 0)))] for key, r in roots.items())
        roots_op = op(_ROOTS, tuple(guards), root_views)
        root_item = {key: j for j, key in enumerate(roots)}
        root_lo = {key: span.get(key, (0, 0))[0] for key in roots}
        kept = [_resolve(item, roots_op, root_item, root_lo) for item in kept]
        if kin is not None:
            for idx in (kin[3], kin[4], kin[5], kin[6], np.asarray(kin[7])):
                kept.append(("copy", (k_op, 0, idx)))
            g_tv = (k_op, 0, kin[8]) if kin[8] is not None else (op(_GTV), 0, None)
            kept.append(("copy", g_tv))
            used = [
                np.asarray(src[2]).reshape(-1)
                for item in kept
                for src in item[1:]
                if isinstance(src, tuple) and len(src) == 3 and src[0] == k_op
            ]
            at = np.concatenate(used)
            klo, khi = int(at.min()), int(at.max()) + 1
            ops[k_op] = (*kin, klo, khi)
            kept = [_shift(item, k_op, klo) for item in kept]
        else:
            i = op(_ARMS)
            kept += [("copy", (i, j, None)) for j in range(4)]
            kept.append(("copy", (op(_GAMMA), 0, None)))
            kept.append(("copy", (op(_GTV), 0, None)))
        flags = np.zeros(nflags)
        flags_op = op(_FLAGS)
        self = cls(ops, flags)
        # the raw layout: each op's items' sizes on this tick
        item_at: dict[tuple[int, int], tuple[int, int]] = {}
        raw_parts: list[Any] = list(base)
        off = base_width
        for i, o in enumerate(ops):
            got: list[Any] = []
            one = cls([o], flags)
            try:
                one.tick(c, got)
            except StalePlan:
                return None
            for j, g in enumerate(got):
                size = np.size(g)
                item_at[(i, j)] = (off, size)
                off += size
            raw_parts += got
        width = off

        def where(src: tuple[int, int, IntArray | None]) -> IntArray:
            start, size = item_at[(src[0], src[1])]
            local = np.arange(size, dtype=np.intp) if src[2] is None else src[2]
            return np.asarray(local, dtype=np.intp) + start

        # the kept row: a gather of the raw row (the base, every copied number; a product's
        # or constant's columns gather a placeholder, overwritten), then the products and
        # constants; the products' operands gathered side by side
        src_l: list[IntArray] = [np.arange(base_width, dtype=np.intp)]
        operands: list[IntArray] = []
        n_ops = 0
        cur = base_width
        for item in kept:
            if item[0] == "const":
                value = np.asarray(item[1], dtype=float).reshape(-1)
                self._consts.append((slice(cur, cur + value.size), value.copy()))
                src_l.append(np.zeros(value.size, dtype=np.intp))
                cur += value.size
            elif item[0] == "copy":
                s = where(item[1]).reshape(-1)
                src_l.append(s)
                cur += s.size
            else:
                _, a_src, columns, nu_src, flag = item
                a_idx = where(a_src)
                if a_idx.ndim != 2 or a_idx.shape[1] != columns.size:
                    return None
                k, s_ = a_idx.shape
                parts = [a_idx.reshape(-1), item_at[(u_op, 0)][0] + columns]
                onu = oflag = -1
                if nu_src is not None:
                    parts += [where(nu_src).reshape(-1), [item_at[(flags_op, 0)][0] + flag]]
                    onu, oflag = n_ops + k * s_ + s_, n_ops + k * s_ + s_ + k
                self._products.append(
                    (slice(cur, cur + k), k, s_, n_ops, n_ops + k * s_, onu, oflag)
                )
                for p in parts:
                    operands.append(np.asarray(p, dtype=np.intp))
                    n_ops += len(p)
                src_l.append(np.zeros(k, dtype=np.intp))
                cur += k
        if cur != expected.size:
            return None
        self._copy_src = np.concatenate(src_l)
        self._operands = np.concatenate(operands) if operands else np.zeros(0, np.intp)
        self.width, self._bw, self._full = width, base_width, cur
        # the check: this tick's raw row, expanded, is the per-tick path's row bit for bit
        row = np.concatenate(raw_parts, axis=None)
        if row.size != width:
            return None
        got_row = self.expand(row[None], [False])[0]
        if got_row.tobytes() != np.asarray(expected, dtype=float).tobytes():
            return None
        self._bind_fused(c, item_at, fused_base)
        return self


class _GatherPlan(ctypes.Structure):
    """``gather_plan`` of gather.c (field for field)."""

    _fields_ = [
        ("n", ctypes.c_int64),
        ("src", ctypes.c_void_p),
        ("src_off", ctypes.c_void_p),
        ("len", ctypes.c_void_p),
        ("dst_off", ctypes.c_void_p),
    ]


class _FusedGather:
    """:meth:`RawRowPlan.tick_fused`'s copy: the bound ``gather_run`` and its plans'
    addresses (the solved part; the base row and the solved part, or 0),
    what they read (kept alive), the kinematics buffer's size, the constraints' blocks the
    copied solver arrays are (a stale one raises :class:`StalePlan`), the arrays that must
    still be the ones bound, and the ops run in Python (whether it is a constraint's
    :meth:`~vkctask.constraints.base.Constraint.task_bound`, the constraint or a plan of one
    op, its raw columns).
    """

    __slots__ = ("guards", "keep", "kin_size", "plan", "plan_all", "py", "run", "same")

    def __init__(self, run: Any, plan: int, plan_all: int, keep: Any, kin_size: int,
                 guards: tuple[tuple[Constraint, Any], ...],
                 same: tuple[tuple[object, str, object], ...],
                 py: list[tuple[bool, Any, int, int]]) -> None:  # fmt: skip
        self.run, self.plan, self.plan_all = run, plan, plan_all
        self.keep, self.kin_size = keep, kin_size
        self.guards, self.same, self.py = guards, same, py


def _static_bound(con: Constraint, n: int) -> FloatArray | None:
    """``con``'s task bound if it is the same at every tick (:meth:`Constraint.task_bound_static`,
    ``n`` numbers, as a contiguous float array the copy can read), else ``None``.
    """
    fixed = con.task_bound_static()
    if fixed is None:
        return None
    out = np.ascontiguousarray(fixed, dtype=np.float64).reshape(-1)
    return out if out.size == n else None


def _runs(cols: IntArray) -> list[tuple[int, int, int]]:
    """``cols`` as runs of consecutive indices: (first, end, where the run starts in cols)."""
    out: list[tuple[int, int, int]] = []
    d = 0
    for k in range(1, cols.size + 1):
        if k == cols.size or cols[k] != cols[k - 1] + 1:
            out.append((int(cols[d]), int(cols[k - 1]) + 1, d))
            d = k
    return out


def _g_tv(ctx: Any) -> FloatArray:
    """F_v in the torso frame; without a VKC, where the wrench acts (as the per-tick path)."""
    g: FloatArray = (
        ctx.g_tv if ctx.g_tv is not None else inv_se3(ctx.torso_pose()) @ ctx.vkc_world_pose()
    )
    return g


def _resolve(
    item: tuple[Any, ...], roots_op: int, root_item: dict[int, int], root_lo: dict[int, int]
) -> tuple[Any, ...]:
    """``item`` with its ("root", id, index) sources as (the roots op, the root's item, index
    in the root's copied span, which starts at ``root_lo``).
    """

    def fix(src: Any) -> Any:
        if isinstance(src, tuple) and src and src[0] == "root":
            return (roots_op, root_item[src[1]], src[2] - root_lo[src[1]])
        return src

    return tuple(fix(x) for x in item)


def _shift(item: tuple[Any, ...], k_op: int, lo: int) -> tuple[Any, ...]:
    """``item`` with its sources in the kinematics buffer's op indexed from ``lo`` (where its
    copied span starts).
    """

    def fix(src: Any) -> Any:
        if isinstance(src, tuple) and len(src) == 3 and src[0] == k_op:
            return (k_op, src[1], np.asarray(src[2]) - lo)
        return src

    return tuple(fix(x) for x in item)


def _kin_op(c: Controller, ctx: Any) -> tuple[Any, ...] | None:
    """The op copying the native kinematics buffer whole, with where the arms' Jacobians and
    poses, γ and ``g_tv`` sit in it; ``None`` without a native buffer this tick, when γ of the
    arms is not in the registered fold, or a field is not a view of the buffer.
    """
    nat = ctx._nat
    if nat is None:
        return None
    entries = {key: g for key, g, _ in c.robot.manip_plan.entries}
    if 0 not in entries or 1 not in entries:
        return None
    arr = nat.arr
    arms = ctx.arms
    idx = [_index_in(v, arr) for v in (*arms.jacobian, *arms.pose)]
    gam = _index_in(nat.gam, arr)
    g_tv = None
    if ctx.g_tv is not None:
        g_tv = _index_in(ctx.g_tv, arr)
        if g_tv is None:
            return None
    if gam is None or any(i is None for i in idx):
        return None
    ig = (int(gam[int(entries[0])]), int(gam[int(entries[1])]))
    # the last item: the poses the plan reads from the buffer (filled by RawRowPlan.build)
    return (_KIN, arr.size, np.zeros(arr.size), *idx, ig, g_tv, [])


#: the kinematics buffer's pose fields (KinBuffers) of the tick context's fast keys
_POSE_FIELDS = {("torso", 0): "gbt", ("tools", 0): "tools", ("pose", 0): "pose1",
                ("pose", 1): "pose2"}  # fmt: skip


def _kin_field(c: Controller, ctx: Any, frame: str, ref: str | None) -> IntArray | None:
    """The flat indices (16,) in the native kinematics buffer of ``ctx.relative_pose(frame,
    ref)`` (a pose the buffer holds: the torso's, a tool's in the torso frame, ``g_{e1,e2}``),
    or ``None``.
    """
    fast = c.robot.fast_keys.get(("pose", frame, ref))
    name = None if fast is None else _POSE_FIELDS.get(fast)
    if name is None:
        return None
    nat = ctx._nat
    idx = _index_in(getattr(nat, name), nat.arr)
    return None if idx is None else idx.reshape(-1)
