"""A solved tick's logged row, kept raw per tick and expanded per part.

:class:`~vkctask.sim.blocks.BlockRecorder` keeps, for each solved tick, what the reports and
metrics are made from (the row layout of :meth:`~vkctask.sim.blocks.BlockRecorder._solved_parts`).
Most of those numbers are products or copies of arrays the tick has already filled: a
constraint's value ``A u`` and its bound ``b`` (the kinds whose report is the default
:meth:`~vkctask.constraints.base.Constraint.task_value`), the active flags' ``A u + ν`` over
the stage's columns, the bounds' ranges, both arms' Jacobians and poses. Computed per tick in
Python each is a small numpy call with its overhead (~80 µs a tick in all, measured).

:class:`RawRowPlan` therefore keeps per solved tick only the *sources*: ``u``, each
constraint's rows ``A`` and ``b``, each slack, the report inputs a kind computes itself, the
arms' Jacobians and poses, γ and ``g_tv``, all copied into one raw row by one
``np.concatenate``; and :meth:`RawRowPlan.expand` turns a part's raw rows into the kept rows
with one product per constraint for the whole part (``np.matmul`` of the stacked rows: the
same BLAS call per tick as ``A @ x`` makes, so the same numbers bit for bit) and one gather
for every copied number. The kept rows are exactly those of the per-tick path: the plan checks
that on the tick it is built on (:meth:`RawRowPlan.build` returns ``None`` otherwise, and the
recorder keeps the per-tick path), and ``tests/sim/test_row_plan.py`` over whole runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from vkctask.constraints.base import Constraint
from vkctask.controller import Controller
from vkctask.model.lie import inv_se3
from vkctask.types import FloatArray, IntArray

# per-tick op codes (RawRowPlan.tick)
_DEF, _TV, _INP, _SLACK, _SLACK_FN, _ACT, _BTV, _BLOHI, _ARMS, _GAMMA, _GTV, _U = range(12)

_ONE = np.ones(1)
_ZERO = np.zeros(1)


def _default_task_value(con: Constraint) -> bool:
    return type(con).task_value is Constraint.task_value


def _default_report_slack(con: Constraint) -> bool:
    return type(con).report_slack is Constraint.report_slack


class RawRowPlan:
    """The per-tick copies and per-part products of a solved tick's row (see the module doc).

    Built by :meth:`build` from the recorder's per-tick plan (``BlockRecorder._make_plan``:
    per stage its columns, its constraints ``(con, block report, soft, loaded rows, zeros)``
    and its bounds ``(bound, block report, static range)``) on a solved tick.
    """

    def __init__(
        self,
        ops: list[tuple[Any, ...]],
        width: int,
        copies: tuple[IntArray, IntArray],
        products: list[tuple[slice, slice, int, int, IntArray, slice | None, int | None]],
        consts: list[tuple[slice, FloatArray]],
        base_width: int,
        full_width: int,
    ) -> None:
        self._ops = ops
        #: the raw row's width: the base row, then the solved tick's sources
        self.width = width
        self._copy_src, self._copy_dst = copies
        self._products = products
        self._consts = consts
        self._bw = base_width
        self._full = full_width

    # -- per tick ---------------------------------------------------------------------------
    def tick(self, c: Controller, values: list[Any]) -> None:
        """Append the last solved tick's sources to ``values`` (the raw row's solved part)."""
        ctx = c.last_context
        last = c._last
        assert ctx is not None and last is not None
        u, results = last
        append = values.append
        slacks = [res.qp.slacks for res in results]
        for op in self._ops:
            code = op[0]
            if code == _DEF:
                blk = op[1].block
                append(blk.A)
                append(blk.b)
            elif code == _ACT:
                nu = slacks[op[1]].get(op[2])
                append(op[3])
                append(op[4])
                if nu is None:
                    append(op[5])
                    append(_ZERO)
                else:
                    append(nu)
                    append(_ONE)
            elif code == _SLACK:
                nu = slacks[op[1]].get(op[2])
                append(op[3] if nu is None else nu)
            elif code == _SLACK_FN:
                nu = slacks[op[1]].get(op[2])
                append(op[4].report_slack(op[3] if nu is None else nu))
            elif code == _INP:
                append(op[1].report_inputs(ctx, u))
            elif code == _TV:
                values += op[1].task_value(ctx, u)
            elif code == _BTV:
                values += op[1].task_value(ctx, u, op[2])[:2]
            elif code == _BLOHI:
                bc, cols = op[1], op[2]
                append(bc.lo[cols])
                append(bc.hi[cols])
            elif code == _ARMS:
                arms = ctx.arms
                jac, pose = arms.jacobian, arms.pose
                values += (jac[0], jac[1], pose[0], pose[1])
            elif code == _GAMMA:
                nat, gam = ctx._nat, op[1]
                if nat is not None and ctx._manip is None and gam is not None:
                    # the registered chains' γ as the kernel wrote them (what manipulability
                    # reads on the native path, without building its dict of gradients)
                    g = nat.gam
                    append(g[gam[0] : gam[0] + 1])
                    append(g[gam[1] : gam[1] + 1])
                else:
                    append(np.array([ctx.arm_manipulability(0)[0], ctx.arm_manipulability(1)[0]]))
            elif code == _GTV:
                g_tv = ctx.g_tv
                append(
                    g_tv if g_tv is not None else inv_se3(ctx.torso_pose()) @ ctx.vkc_world_pose()
                )
            else:  # _U
                append(u)

    # -- per part ---------------------------------------------------------------------------
    def expand(self, raw: FloatArray, fallback: Sequence[bool]) -> FloatArray:
        """The kept rows (B, full width) of a part's raw rows (B, :attr:`width`); a fallback
        tick's solved part is zeros, as the per-tick path keeps it.
        """
        nb = raw.shape[0]
        bw = self._bw
        out = np.empty((nb, self._full))
        out[:, :bw] = raw[:, :bw]
        out[:, self._copy_dst] = raw[:, self._copy_src]
        for dst, a_sl, k, s, x_idx, nu_sl, flag in self._products:
            # contiguous, as a tick's rows are: the same BLAS call per tick (a strided view
            # takes numpy's own loop, which sums in another order)
            a = np.ascontiguousarray(raw[:, a_sl]).reshape(nb, k, s)
            x = np.ascontiguousarray(raw[:, x_idx])  # (fancy indexing gives F order)
            y = np.matmul(a, x[:, :, None])[:, :, 0]
            if nu_sl is not None and flag is not None:
                with_nu = raw[:, flag] != 0.0
                y[with_nu] = y[with_nu] + raw[with_nu, nu_sl]
            out[:, dst] = y
        for dst, value in self._consts:
            out[:, dst] = value
        if any(fallback):
            out[np.asarray(fallback, dtype=bool), bw:] = 0.0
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
    ) -> RawRowPlan | None:
        """The plan of controller ``c`` (its last tick solved), or ``None`` if it does not give
        ``expected`` (the tick's full row by the per-tick path) bit for bit. ``base``: the
        tick's base row parts (``base_width`` numbers).
        """
        ctx = c.last_context
        assert ctx is not None and c._last is not None
        u, _ = c._last
        nu_total = u.size
        ops: list[tuple[Any, ...]] = []
        # kept items: ("copy", raw op index, raw item) / ("product", ...) / ("const", value)
        kept: list[tuple[Any, ...]] = []

        def add(op: tuple[Any, ...], *items: tuple[Any, ...]) -> None:
            ops.append(op)
            kept.extend((len(ops) - 1, *item) for item in items)

        # u first: the products read their x from here (the tick's own u)
        add((_U,))
        for si, (cols, cons, bounds) in enumerate(plan):
            for con, block, soft, rows, zeros in cons:
                if block:
                    add((_INP, con), ("copy", 0))
                elif _default_task_value(con):
                    support = np.asarray(con.support, dtype=np.intp)
                    add((_DEF, con), ("product", 0, support, None), ("copy", 1))
                else:
                    add((_TV, con), ("copy", 0), ("copy", 1))
                if soft:
                    if _default_report_slack(con):
                        add((_SLACK, si, con.name, zeros), ("copy", 0))
                    else:
                        add((_SLACK_FN, si, con.name, zeros, con), ("copy", 0))
                if rows is not None:
                    a, b = rows
                    add(
                        (_ACT, si, con.name, a, b, zeros),
                        ("product", 0, np.asarray(cols, dtype=np.intp), (2, 3)),
                        ("copy", 1),
                    )
            for bc, block, fixed in bounds:
                if not block:
                    add((_BTV, bc, cols), ("copy", 0), ("copy", 1))
                if fixed is not None:
                    kept.append((None, "const", fixed[0]))
                    kept.append((None, "const", fixed[1]))
                else:
                    add((_BLOHI, bc, cols), ("copy", 0), ("copy", 1))
        robot = c.robot
        gam = None
        entries = {key: g for key, g, _ in robot.manip_plan.entries}
        if 0 in entries and 1 in entries:
            gam = (int(entries[0]), int(entries[1]))
        add((_ARMS,), ("copy", 0), ("copy", 1), ("copy", 2), ("copy", 3))
        add((_GAMMA, gam), ("copy", 0))  # (one or two items: copied as one)
        add((_GTV,), ("copy", 0))
        none = (np.zeros(0, np.intp), np.zeros(0, np.intp))
        # the raw layout: each op's items' sizes on this tick
        item_at: dict[tuple[int, int], tuple[int, int, tuple[int, ...]]] = {}
        raw_parts: list[Any] = list(base)
        off = base_width
        for i, op in enumerate(ops):
            one = cls([op], 0, none, [], [], 0, 0)
            got: list[Any] = []
            one.tick(c, got)
            if op[0] == _GAMMA:
                got = [np.concatenate([np.ravel(g) for g in got])]
            for j, g in enumerate(got):
                arr = np.asarray(g, dtype=float)
                item_at[(i, j)] = (off, arr.size, arr.shape)
                off += arr.size
            raw_parts += got
        width = off
        u_raw = item_at[(0, 0)][0]
        src: list[int] = []
        dst: list[int] = []
        products: list[tuple[slice, slice, int, int, IntArray, slice | None, int | None]] = []
        consts: list[tuple[slice, FloatArray]] = []
        cur = base_width
        for item in kept:
            i, what = item[0], item[1]
            if what == "const":
                value = np.asarray(item[2], dtype=float)
                consts.append((slice(cur, cur + value.size), value.copy()))
                cur += value.size
                continue
            if what == "copy":
                start, size, _ = item_at[(i, item[2])]
                src += range(start, start + size)
                dst += range(cur, cur + size)
                cur += size
                continue
            # a product: rows (k, s) of item j times u over `columns`, (+ ν where flagged)
            j, columns, nu = item[2], item[3], item[4]
            start, size, shape = item_at[(i, j)]
            k, s = (shape[0], shape[1]) if len(shape) == 2 else (1, size)
            if k * s != size or s != columns.size:
                return None
            x_idx = u_raw + columns
            nu_sl = flag = None
            if nu is not None:
                ns, nsize, _ = item_at[(i, nu[0])]
                nu_sl = slice(ns, ns + nsize)
                flag = item_at[(i, nu[1])][0]
            products.append(
                (slice(cur, cur + k), slice(start, start + size), k, s, x_idx, nu_sl, flag)
            )
            cur += k
        if cur != expected.size or nu_total != item_at[(0, 0)][1]:
            return None
        plan_ = cls(
            ops,
            width,
            (np.asarray(src, dtype=np.intp), np.asarray(dst, dtype=np.intp)),
            products,
            consts,
            base_width,
            cur,
        )
        # the check: this tick's raw row, expanded, is the per-tick path's row bit for bit
        row = np.concatenate(raw_parts, axis=None)
        if row.size != width:
            return None
        got_row = plan_.expand(row[None], [False])[0]
        if got_row.tobytes() != np.asarray(expected, dtype=float).tobytes():
            return None
        return plan_
