"""The run's log, written in blocks: per tick only a row of numbers, per block (at most one
simulated second) the reports, metrics and ``/tf`` computed vectorised and written.

Per logged tick :meth:`BlockRecorder.tick` keeps one flat float row: ``t``, ``q``, ``χ``,
``q̇``, ``χ̇``, the wrench, what a physics engine measured (:mod:`.physics_log`; nothing under
the kinematic engine), and (for a solved tick) what the reports and metrics are made from:
each constraint's task value and bound in its own units, its slack, whether it is active, both
arms' Jacobians and poses and their γ (Eq. (9), from the tick's memo) and ``g_tv``, written
into one buffer per part (no row allocated per tick). The solver statistics are kept as plain
tuples (:class:`LoggedCommand`).

Per block (:meth:`BlockRecorder.flush`, when the next tick would start a new simulated second,
and at the end or on Ctrl-C) everything else is computed for all of the block's ticks at once:
violations and slack costs, the dual-arm manipulability (12) with batched SVDs, the
closed-loop error, the twists, every link's pose (:func:`vkctask.model.batch.link_poses_batch`)
and its quaternion; then the messages of every tick are encoded (orjson, with each topic's
constant parts encoded once) and written in time order, and the MCAP chunk is closed
(:meth:`LogWriter.flush`). So a process killed with SIGKILL loses at most the block in
progress; Ctrl-C flushes it first and loses nothing. A recorder that hands its blocks to a
writer in another process (a ``sink``) may hand them over in parts (``part_seconds``): the
writer may write each part's messages as it comes (the chunk closed with the block's last
part) or, as ``vkc run``'s does, hold them until the block's last part; the file is the same
either way, and a run killed outright loses at most the part in progress, not a block.

The messages are exactly those of the per-tick topics (``docs/log.md``): the same JSON
Schemas, ``/tf`` as ``foxglove.FrameTransforms`` in protobuf (:mod:`vkctask.log.protobuf`).
Extra per-block writers (e.g. scene markers) are called after each block with the block's
times and link poses (:data:`BlockHook`).
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import orjson

from vkctask.compiler.stage import ACTIVE_TOL
from vkctask.constraints.base import BoundConstraint, Constraint, TickBlock
from vkctask.controller import Command, Controller, State
from vkctask.conventions import VKC_FRAME
from vkctask.log import LogWriter
from vkctask.log.protobuf import FrameTransformsEncoder
from vkctask.log.scene import (
    VKC_TOPIC,
    WRENCH_TOPIC,
    RunScene,
    object_poses,
    vkc_encoded_updates,
    vkc_template,
)
from vkctask.log.template import JsonTemplate, Num, Nums, Raw
from vkctask.log.writer import stamps_json, times_ns
from vkctask.metrics import (
    closed_loop_error_batch,
    dual_arm_manipulability_batch,
    dual_arm_ratio_batch,
    manipulability_gap_batch,
    tool_velocity_difference_batch,
    vkc_drift_batch,
)
from vkctask.model.batch import EdgePoses, LinkPoses, link_poses_batch
from vkctask.model.lie import inv_se3, quaternion_from_rotation, quaternions_from_rotations
from vkctask.sim.engines import PhysicsSample
from vkctask.sim.physics_log import (
    measured_velocity,
    physics_encoder,
    physics_row,
    physics_series_block,
    physics_width,
)
from vkctask.sim.row_plan import RawRowPlan, StalePlan, stage_stats
from vkctask.sim.summary import RunStats
from vkctask.sim.topics import TfTree
from vkctask.spec.models import WRENCH_AXES
from vkctask.types import FloatArray

if TYPE_CHECKING:  # the writer's, where a run's claims are read (RunWriter)
    from vkctask.expect.series import SeriesTap

#: A block holds at most this much simulated time [s].
BLOCK_SECONDS = 1.0

#: A recorder with a sink hands a block over in parts of this much simulated time [s]
#: (``vkc run``'s writer process, which writes a block when its last part comes: a run killed
#: outright loses at most the part in progress, not a whole block).
PART_SECONDS = 0.25

_OPT = orjson.OPT_SERIALIZE_NUMPY


@dataclass(frozen=True)
class Block:
    """What a block hook sees: the block's tick times (B,) and link poses (B, links, 4, 4)
    in ``controller.model.links`` order (solved ticks only).
    """

    times: FloatArray
    link_poses: FloatArray


#: Called after each block is written: ``hook(log, block)``.
BlockHook = Callable[[LogWriter, Block], None]


def _dumps(x: Any) -> bytes:
    return orjson.dumps(x, option=_OPT)


def _json_numbers(x: FloatArray) -> FloatArray:
    """``x`` as the log's reader reads it back: NaN where it is not finite (JSON ``null``)."""
    finite = np.isfinite(x)
    return x if finite.all() else np.where(finite, x, math.nan)


def _same(x: FloatArray) -> FloatArray:
    return x


def tap_array_topics(controllers: Sequence[Controller]) -> frozenset[str]:
    """The topics whose series the recorders of a run with these phases' controllers hand a
    tap from their arrays (:meth:`BlockRecorder._tap_series`): ``/solver`` and
    ``/constraints`` (whose series are each message's, read alone), and the topics whose
    series names come from the first message of each block the reader reads (``/metrics``,
    ``/vkc``, ``/joint_states``, ``/wrench``) if every phase's messages on them have the same
    names; else those are read from the messages, as the file would be.
    """
    topics = {"/solver", "/constraints", "/wrench"}
    if len({tuple(c.joint_names) for c in controllers}) == 1:
        topics.add("/joint_states")
    arms = {(tuple(a.name for a in c.robot.arms), c.chain is not None) for c in controllers}
    if len(arms) == 1:
        topics.add("/metrics")
    if len({tuple(c.vkc_names) for c in controllers if c.chain is not None}) <= 1:
        topics.add("/vkc")
    return frozenset(topics)


#: A stage's statistics as the log keeps them: a :class:`~vkctask.controller.StageReport`'s
#: ``(name, status, iterations, solve_time, total_time)``.
StageStats = tuple[str, str, int, float, float]


class LoggedCommand(NamedTuple):
    """What the log keeps of a tick's :class:`~vkctask.controller.Command` beside its row
    (a tuple: a part of a block pickles ~10× faster than as objects, measured).
    """

    fallback: bool
    degraded: bool
    reason: str | None
    stages: tuple[StageStats, ...]
    tick_time: float


_new_tuple = tuple.__new__


def logged_command(cmd: Command) -> LoggedCommand:
    """:class:`LoggedCommand` of ``cmd`` (made as ``LoggedCommand._make`` does, without the
    generated ``__new__``'s Python call: ~0.3 of its ~1 µs, measured).
    """
    stages = tuple(map(stage_stats, cmd.stages))
    out: LoggedCommand = _new_tuple(
        LoggedCommand, (cmd.fallback, cmd.degraded, cmd.reason, stages, cmd.tick_time)
    )
    return out


@dataclass(frozen=True)
class KeptBlock:
    """A block of kept ticks, plain data (what :meth:`BlockRecorder.take` gives and
    :meth:`BlockRecorder.write` writes; picklable, for a writer in another process):
    every tick's row (B, width): its first ``base_width`` numbers every tick's, the rest a
    solved tick's (a fallback tick's are zeros; without a solved tick in the block the rows
    are ``base_width`` wide), each tick's command, and the solved rows' layout (``None``
    before the first solved tick). ``ends_block``: whether the block ends with these ticks
    (else they are a part of it, and its MCAP chunk stays open for the next part).
    """

    rows: FloatArray
    base_width: int
    commands: list[LoggedCommand]
    layout: tuple[list[tuple[str, int]], list[tuple[Any, ...]]] | None
    ends_block: bool = True

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # the commands as plain tuples: a part's pickle ~4× faster than of NamedTuples (each
        # of which pickles through copyreg's __reduce_ex__), measured
        return (
            _kept_block,
            (self.rows, self.base_width, [tuple(c) for c in self.commands], self.layout,
             self.ends_block),
        )  # fmt: skip

    @property
    def base(self) -> FloatArray:
        """Every tick's base row (B, base width)."""
        return self.rows[:, : self.base_width]

    @property
    def solved(self) -> FloatArray | None:
        """The solved ticks' full rows (S, width), or ``None`` without one."""
        index = [i for i, cmd in enumerate(self.commands) if not cmd.fallback]
        if not index or self.rows.shape[1] == self.base_width:
            return None
        return self.rows if len(index) == len(self.commands) else self.rows[index]


def _kept_block(
    rows: FloatArray,
    base_width: int,
    commands: list[tuple[Any, ...]],
    layout: tuple[list[tuple[str, int]], list[tuple[Any, ...]]] | None,
    ends_block: bool,
) -> KeptBlock:
    """A :class:`KeptBlock` unpickled (its commands pickled as plain tuples)."""
    make = LoggedCommand._make
    return KeptBlock(rows, base_width, [make(c) for c in commands], layout, ends_block)


def join_parts(parts: Sequence[KeptBlock]) -> tuple[KeptBlock, list[int]]:
    """Consecutive parts of a run's blocks as one :class:`KeptBlock`: their ticks' rows and
    commands in order, the layout of the first that has one, ending its block if the last
    part does; and the ends of the blocks inside, as tick counts from the first tick (where
    a part that is not the last ends its block). :meth:`BlockRecorder.write` of the two
    (``inner_ends=``) writes the file the parts one by one write, byte for byte: every
    message, the chunks' boundaries (closed per tick) and each block's end (a writer that is
    behind writes its waiting parts as one, fewer and larger calls:
    :meth:`vkctask.sim.block_process.RunWriter.many`).
    """
    if len(parts) == 1:
        return parts[0], []
    width = max(p.rows.shape[1] for p in parts)
    rows = np.zeros((sum(p.rows.shape[0] for p in parts), width))
    ends: list[int] = []
    i = 0
    for p in parts:  # a part without a solved tick is only base_width wide: zeros beyond
        rows[i : i + p.rows.shape[0], : p.rows.shape[1]] = p.rows
        i += p.rows.shape[0]
        if p.ends_block and p is not parts[-1]:
            ends.append(i)
    layout = next((p.layout for p in parts if p.layout is not None), None)
    commands = [c for p in parts for c in p.commands]
    joined = KeptBlock(rows, parts[0].base_width, commands, layout, parts[-1].ends_block)
    return joined, ends


@dataclass(frozen=True)
class _Entry:
    """One row of the ``/constraints`` message: where its numbers sit in a tick's row.

    ``values``: the report's value and bound (kinds without a block report) or the kind's
    :meth:`~vkctask.constraints.base.Constraint.report_inputs` (kinds with one, whose value and
    bound are computed per block); ``act``: what the active flag compares (a constraint's
    ``A u + ν`` and ``b``; a bound's ``lo`` and ``hi`` over the stage's columns; nothing for
    an equality, always active).
    """

    name: str
    stage: str
    kind: str
    sense: str  # report sense: "eq", "le", "ge"
    margin: float
    weight: float
    m: int  # entries of value (and of bound)
    con: Constraint | BoundConstraint
    block: bool  # value and bound from con.task_value_block
    columns: Any  # the stage's columns (bounds), else None
    values: slice
    slack: slice
    act: tuple[slice, slice] | None


_BOOL = (b"false", b"true")


class _Layout:
    """Where each quantity sits in a tick's row (fixed for a run, from the first solved tick)."""

    def __init__(self, sizes: list[tuple[str, int]]) -> None:
        self.slices: dict[str, slice] = {}
        start = 0
        for name, n in sizes:
            self.slices[name] = slice(start, start + n)
            start += n
        self.width = start


class BlockRecorder:
    """Keeps a row per logged tick and writes the log block by block (see the module doc)."""

    #: Whether a solved tick's row is kept raw and expanded per part (:mod:`.row_plan`; the
    #: same rows as the per-tick :meth:`_solved_fast`, which runs when this is off or the raw
    #: plan does not give the first solved tick's row bit for bit). Read at the first solved
    #: tick.
    raw_rows: bool = True

    def __init__(
        self,
        controller: Controller,
        log: LogWriter | None,
        *,
        block_seconds: float = BLOCK_SECONDS,
        hooks: Sequence[BlockHook] = (),
        scene: RunScene | None = None,
        stats: RunStats | None = None,
        prefix: str = "",
        physics: bool = False,
        sink: Callable[[KeptBlock], None] | None = None,
        part_seconds: float | None = None,
        rows_out: Callable[[tuple[int, int]], FloatArray | None] | None = None,
    ) -> None:
        """``stats`` and ``prefix``: a later phase of a run (:mod:`vkctask.sim.runner`) folds its
        ticks into the run's statistics, its constraints summarised as ``<prefix><name>``.
        ``sink``: :meth:`flush` hands each block (:meth:`take`) to it instead of writing it
        (``log`` may then be ``None``; :class:`vkctask.sim.block_process.OffloadedRecorder`).
        ``part_seconds`` (with a sink): the block is handed over in parts, one each time a tick
        starts a new ``part_seconds`` of the block (:data:`PART_SECONDS`); the writer may write
        each part's messages when it comes (the chunk closed with the block's last part) or
        hold them until then (:class:`~vkctask.sim.block_process.RunWriter`): the file is the
        same as with whole blocks. ``rows_out(shape)`` (with a sink): the array :meth:`take`
        writes a part's rows into (``None``: a new one), e.g. memory shared with the writer
        process (:meth:`vkctask.log.offload.LogProcess.part_rows`: the part is handed over
        without a copy).
        """
        self.c = controller
        self.log = log
        self.sink = sink
        self._rows_out = rows_out if sink is not None else None
        self._part = float(part_seconds) if sink is not None and part_seconds else None
        self._open = False  # a block in progress (some of its ticks may be handed over)
        self._parted = False  # a part of the block in progress has been handed over
        self._tp = 0.0  # the start of the part in progress
        self._layout_data: tuple[list[tuple[str, int]], list[tuple[Any, ...]]] | None = None
        self.stats = RunStats() if stats is None else stats
        self.prefix = prefix
        self.block_seconds = float(block_seconds)
        self.hooks = list(hooks)
        self.scene = scene  # the per-tick scene topics (/scene/wrench, /scene/vkc), if any
        self.tf = TfTree(controller)
        self._edges: EdgePoses | None = None  # /tf's link edges (built at the first block)
        self._torso: LinkPoses | None = None  # the torso's world pose (the same)
        self.has_vkc = controller.chain is not None
        r = controller.robot
        nq = controller.model.nq
        nv = len(controller.vkc_names)
        # χ is kept as it is (scalar joints, then each ball's rotation matrix, row-major) and
        # turned into the logged vector (a quaternion per ball, VkcState.to_vector) per block
        nchi, self._chi_scalars, self._chi_balls = 0, 0, 0
        if self.has_vkc:
            s0 = controller.initial_state().chi
            if s0 is not None:
                nchi = s0.to_vector().size
                self._chi_scalars, self._chi_balls = s0.positions.size, len(s0.rotations)
        self._chi_zeros = np.zeros(self._chi_scalars + 9 * self._chi_balls)
        self._t = np.zeros(1)
        self.physics = physics
        self._base = _Layout(
            [
                ("t", 1),
                ("q", nq),
                ("chi", self._chi_zeros.size),
                ("qdot", nq),
                ("chidot", nv),
                ("wrench", 6),
                ("phys", physics_width(nq) if physics else 0),
            ]
        )
        self._nq = nq
        self._encode_physics = physics_encoder(controller.joint_names)
        self._n1, self._n2 = (len(a.joints) for a in r.arms)
        self._solved_layout: _Layout | None = None
        self._entries: list[_Entry] = []
        self._unique_entries = True
        self._plan: list[Any] | None = None  # the per-tick reads (:meth:`_make_plan`)
        # a solved tick's sources, kept raw and expanded per part (:mod:`.row_plan`)
        self._raw: RawRowPlan | None = None
        self._rows: list[FloatArray] = []
        self._cmds: list[LoggedCommand] = []
        # Once the layout is known, the rows of a part are written into one buffer (copied
        # once when the part is taken, then reused): no row allocated, no stack per part.
        self._buf: FloatArray | None = None
        self._buf_addr = 0  # its address and row stride (_set_buf)
        self._stride = 0
        self._mixed = False  # rows kept before the layout was known: taken the long way
        span = self._part if self._part is not None else self.block_seconds
        self._ticks_per_part = (
            math.ceil(span / controller.dt - 1e-9) + 2 if math.isfinite(span) else 64
        )
        self._t0 = 0.0
        self._arm_names = [a.name for a in r.arms]
        # the topics of every tick, as templates: their constant JSON encoded once
        self._js = JsonTemplate(
            {"name": controller.joint_names, "position": Nums(nq), "velocity": Nums(nq)}
        )
        self._vkc = JsonTemplate(
            {"name": controller.vkc_names, "position": Nums(nchi), "velocity": Nums(nv)}
        )
        self._wrench = JsonTemplate({"frame": VKC_FRAME, "force": Nums(3), "torque": Nums(3)})
        self._command = JsonTemplate(
            {
                "name": controller.joint_names + controller.vkc_names,
                "velocity": Nums(nq + nv),
                "fallback": Raw(),
                "reason": Raw(),
            }
        )
        self._tf_enc = FrameTransformsEncoder(self.tf.frames)  # /tf: protobuf
        a1, a2 = self._arm_names
        metrics: dict[str, Any] = {
            "manipulability": {a1: Num(), a2: Num()},
            "dual_arm_manipulability": Num(),
            "closed_loop_translation_error": Num(),
            "closed_loop_rotation_error": Num(),
            "twist_norm": {a1: Num(), a2: Num()},
            "twist_difference_norm": Num(),
            "manipulability_gap": Num(),
            "dual_arm_ratio": Num(),
            "tool_velocity_difference_norm": Num(),
        }
        if self.has_vkc:
            metrics["vkc_drift"] = {"translation": Num(), "rotation": Num()}
        self._metrics = JsonTemplate(metrics)
        #: The series of /metrics' columns (:meth:`_derive`'s order), as the log's reader names
        #: them (vkctask.expect.series: _metrics)
        self._metric_names = [
            f"manipulability.{a1}",
            f"manipulability.{a2}",
            "dual_arm_manipulability",
            "closed_loop.translation_error",
            "closed_loop.rotation_error",
            f"twist_norm.{a1}",
            f"twist_norm.{a2}",
            "twist_difference_norm",
            "manipulability_gap",
            "dual_arm_ratio",
            "tool_velocity_difference_norm",
        ]
        if self.has_vkc:
            self._metric_names += ["vkc_drift.translation", "vkc_drift.rotation"]
        self._constraints: JsonTemplate | None = None  # from the first solved tick's layout
        self._scene_wrench = scene.wrench.template() if scene is not None else None
        self._scene_vkc = (
            vkc_template(scene.vkc_parent)
            if scene is not None and scene.vkc_parent is not None
            else None
        )
        #: A run's claims' series read as the log is written (set by
        #: :class:`~vkctask.sim.block_process.RunWriter`), and the topics whose series this
        #: recorder hands it from its arrays (:meth:`_tap_series`, :func:`tap_array_topics`).
        self.tap: SeriesTap | None = None
        self.tap_topics: frozenset[str] = frozenset()

    # -- per tick -------------------------------------------------------------------------
    def tick(
        self,
        t: float,
        state: State,
        wrench: FloatArray,
        cmd: Command,
        physics: PhysicsSample | None = None,
    ) -> None:
        """Keep this tick's row (flushing the block first if ``t`` starts a new one);
        ``physics`` is what a physics engine measured (required when built with ``physics``).
        """
        if self._open and t >= self._t0 + self.block_seconds - 1e-9:
            self.flush()
        if not self._open:
            self._t0 = self._tp = t
            self._open = True
        elif self._part is not None and self._rows and t >= self._tp + self._part - 1e-9:
            part = self.take(ends_block=False)
            assert part is not None and self.sink is not None
            self.sink(part)
            self._tp, self._parted = t, True
        self._t[0] = t
        raw = self._raw
        buf = self._buf
        if raw is not None and raw.stepped_ready and buf is not None and not self._mixed:
            # the common tick: solved whole in the fused call, with the arrays it was stepped
            # with: the whole raw row in one native call, nothing else read (as below)
            c = self.c
            ctx, last, n = c.last_context, c._last, len(self._rows)
            if (
                not cmd.fallback
                and n < buf.shape[0]
                and ctx is not None
                and last is not None
                and ctx.q is state.q
                and ctx.chi is state.chi
                and ctx.wrench is wrench
                and cmd.qdot.base is last[0]
                and c.last_fused is not None
            ):
                row = buf[n]
                try:
                    done = raw.tick_fused(c, row, [], self._buf_addr + n * self._stride, True)
                except StalePlan:  # (the way below declines the plan)
                    done = False
                if done:
                    self._rows.append(row)
                    self._cmds.append(logged_command(cmd))
                    return
        chi = state.chi if self.has_vkc else None
        parts: list[Any] = [self._t, state.q]  # copied into the row below (concatenate)
        if chi is not None:
            parts += (chi.positions, chi.rotations.ravel())
        else:
            parts.append(self._chi_zeros)
        w = np.asarray(wrench, float)
        parts += (cmd.qdot, cmd.chi_dot, w)
        if self.physics:
            assert physics is not None, "a physics recorder needs each tick's PhysicsSample"
            parts.append(physics_row(physics))
        if buf is not None and not self._mixed:  # the layout known: into the part's buffer
            n = len(self._rows)
            if n == buf.shape[0]:
                buf = self._set_buf(np.concatenate([buf, np.zeros_like(buf)]))
            row = buf[n]
            if cmd.fallback:
                np.concatenate(parts, out=row[: self._base.width])
                if raw is None:
                    row[self._base.width :] = 0.0  # (the raw rows' are zeroed by take)
            elif raw is not None:  # the raw row: expanded per part by take (.row_plan)
                nbase = len(parts)
                c = self.c
                try:
                    # a tick run whole in the fused call: its sources copied in one native call
                    # (the base row too when its arrays are those the tick was stepped with)
                    ctx = c.last_context
                    if (
                        raw.fused is None
                        or c.last_fused is None
                        or ctx is None
                        or not raw.tick_fused(
                            c,
                            row,
                            parts,
                            self._buf_addr + n * self._stride,
                            ctx.q is state.q
                            and ctx.chi is state.chi
                            and ctx.wrench is w
                            and c._last is not None
                            and cmd.qdot.base is c._last[0],
                        )
                    ):
                        raw.tick(c, parts)
                        np.concatenate(parts, axis=None, out=row)
                except StalePlan:  # a constraint bound again: the per-tick path from now on
                    del parts[nbase:]
                    self._decline_raw()
                    self._solved_fast(parts)
                    self._rows.append(np.concatenate(parts))
                    self._cmds.append(logged_command(cmd))
                    return
            else:
                self._solved_fast(parts)
                np.concatenate(parts, out=row)
            self._rows.append(row)
            self._cmds.append(logged_command(cmd))
            return
        if not cmd.fallback:
            if self._plan is None:
                nbase = len(parts)
                parts += self._solved_parts()
                if self._plan is not None and self.raw_rows:  # the layout set on this tick
                    self._raw = RawRowPlan.build(
                        self.c,
                        self._plan,
                        parts[:nbase],
                        self._base.width,
                        np.concatenate(parts),
                        self._fused_base(),
                    )
            else:
                self._solved_fast(parts)
        self._rows.append(np.concatenate(parts))
        if self._solved_layout is not None:
            self._mixed = True  # rows of two widths in this part: take() pads them
        self._cmds.append(logged_command(cmd))

    def _fused_base(self) -> list[FloatArray] | None:
        """The arrays the base row's numbers are in after a tick run whole in the controller's
        fused call, in the base row's order (``t`` this recorder's; ``q``, ``χ``, ``u`` and the
        wrench the fused plan's copies), or ``None`` (no fused plan, physics rows, ``χ`` not
        kept by the plan as the base row keeps it).
        """
        fz = self.c._fused
        if fz is None or self.physics:
            return None
        chi = self._chi_zeros
        if self.has_vkc:
            kin = fz.kin
            if not kin.closed_form or kin._chi.size != chi.size:
                return None
            chi = kin._chi
        return [self._t, fz.q, chi, fz.u, fz.w]

    def _set_buf(self, buf: FloatArray) -> FloatArray:
        """Write the part's rows into ``buf`` (C-contiguous) from now on."""
        self._buf = buf
        self._buf_addr = int(buf.__array_interface__["data"][0])
        self._stride = int(buf.strides[0])
        return buf

    def _decline_raw(self) -> None:
        """Stop keeping raw rows (:class:`~vkctask.sim.row_plan.StalePlan`): the part's raw rows
        so far expanded, the rest of the part kept row by row (``take`` pads it, as a part
        that saw the layout appear), later parts by :meth:`_solved_fast`.
        """
        raw, buf = self._raw, self._buf
        assert raw is not None and buf is not None
        n = len(self._rows)
        kept = raw.expand(buf[:n], [c.fallback for c in self._cmds])
        self._rows = list(kept)
        self._raw = None
        self._mixed = True

    def _make_plan(self) -> None:
        """What :meth:`_solved_fast` reads per tick, in :meth:`_solved_parts`'s row order: per
        stage its columns, then per constraint (itself, whether its report is per block,
        whether it logs slack, the rows as loaded (A, b views of the solver's arrays) for
        the active flag, zeros for a tick without its slack) and per bound (itself, whether
        its report is per block, its range over the stage's columns if it never changes:
        a static bound's, :attr:`BoundConstraint.static`, copied once).
        """
        plan = []
        for stage in self.c.stages:
            cons = []
            for k, con in enumerate(stage.constraints):
                rows = None if con.sense == "eq" else stage.loaded_rows(k)
                cons.append(
                    (
                        con,
                        bool(con.block_report),
                        con.slack_weight is not None,
                        rows,
                        np.zeros(con.rows),
                    )
                )
            cols = stage.columns
            bounds = [
                (bc, bool(bc.block_report), (bc.lo[cols], bc.hi[cols]) if bc.static else None)
                for bc in stage.bounds
            ]
            plan.append((stage.columns, cons, bounds))
        self._plan = plan

    def _solved_fast(self, values: list[Any]) -> None:
        """:meth:`_solved_parts` after the first solved tick (the layout known): the same
        numbers appended to ``values``, read through :meth:`_make_plan`'s plan.
        """
        c = self.c
        ctx = c.last_context
        assert ctx is not None and c._last is not None and self._plan is not None
        u, results = c._last
        slacks: dict[str, FloatArray] = {}
        for res in results:
            slacks.update(res.qp.slacks)
        append = values.append
        for cols, cons, bounds in self._plan:
            uc = u[cols]
            for con, block, soft, rows, zeros in cons:
                nu = slacks.get(con.name)
                if block:
                    append(con.report_inputs(ctx, u))
                else:
                    values += con.task_value(ctx, u)
                if soft:
                    append(con.report_slack(zeros if nu is None else nu))
                if rows is not None:
                    a, b = rows
                    append(a @ uc if nu is None else a @ uc + nu)
                    append(b)  # a view: tick() copies the row before the next solve
            for bc, block, fixed in bounds:
                if not block:
                    values += bc.task_value(ctx, u, cols)[:2]
                values += fixed if fixed is not None else (bc.lo[cols], bc.hi[cols])
        g_tv = (
            ctx.g_tv if ctx.g_tv is not None else inv_se3(ctx.torso_pose()) @ ctx.vkc_world_pose()
        )
        values += (
            ctx.arm_jacobian(0).ravel(),
            ctx.arm_jacobian(1).ravel(),
            ctx.arm_pose(0).ravel(),
            ctx.arm_pose(1).ravel(),
            np.array([ctx.arm_manipulability(0)[0], ctx.arm_manipulability(1)[0]]),
            g_tv.ravel(),
        )

    def _solved_parts(self) -> list[FloatArray]:
        """Report and metric inputs of the last solved tick (read before the next step): per
        constraint what its report is made from (see :class:`_Entry`), then both arms'
        Jacobians, poses and γ, and ``g_tv``.
        """
        c = self.c
        ctx = c.last_context
        assert ctx is not None and c._last is not None
        u, results = c._last
        slacks = {name: nu for res in results for name, nu in res.qp.slacks.items()}
        values: list[FloatArray] = []
        first = self._solved_layout is None
        sizes: list[tuple[str, int]] = []
        entries: list[tuple[Any, ...]] = []
        for si, stage in enumerate(c.stages):
            for k, con in enumerate(stage.constraints):
                nu = slacks.get(con.name)
                row_slack = np.zeros(con.rows) if nu is None else nu
                if con.block_report:
                    parts = [np.asarray(con.report_inputs(ctx, u), float)]
                else:
                    value, bound = con.task_value(ctx, u)
                    parts = [np.asarray(value, float), np.asarray(bound, float)]
                # Hard rows have no slack variable: nothing to log (a fixed size per block).
                slack = np.zeros(0) if con.slack_weight is None else con.report_slack(row_slack)
                act = [] if con.sense == "eq" else list(stage.active_inputs(k, u, row_slack))
                values += [*parts, slack, *act]
                if first:
                    m = len(con.task_value(ctx, u)[0]) if con.block_report else len(parts[0])
                    sizes += [
                        (f"{con.name}.values", sum(len(p) for p in parts)),
                        (f"{con.name}.slack", len(slack)),
                        (f"{con.name}.act", sum(len(a) for a in act)),
                    ]
                    weight = con.slack_weight or 0.0
                    entries.append((si, False, k, con.report_sense, con.margin, weight, m))
            cols = stage.columns
            for j, bc in enumerate(stage.bounds):
                if bc.block_report:
                    parts = []
                else:
                    value_l, bound_l, _ = bc.task_value(ctx, u, cols)
                    parts = [np.asarray(value_l, float), np.asarray(bound_l, float)]
                values += [*parts, bc.lo[cols], bc.hi[cols]]
                if first:
                    value_l, _, sense = bc.task_value(ctx, u, cols)
                    sizes += [
                        (f"{bc.name}.values", sum(len(p) for p in parts)),
                        (f"{bc.name}.slack", 0),
                        (f"{bc.name}.act", 2 * len(cols)),
                    ]
                    margin = getattr(bc, "margin", 0.0)
                    entries.append((si, True, j, sense, margin, 0.0, len(value_l)))
        j1, j2 = ctx.arm_jacobian(0), ctx.arm_jacobian(1)
        g1, g2 = ctx.arm_pose(0), ctx.arm_pose(1)
        gam = [ctx.arm_manipulability(0)[0], ctx.arm_manipulability(1)[0]]
        # F_v in the torso frame; without a VKC, where the wrench acts (the scene draws it there)
        g_tv = (
            ctx.g_tv if ctx.g_tv is not None else inv_se3(ctx.torso_pose()) @ ctx.vkc_world_pose()
        )
        values += [j1.ravel(), j2.ravel(), g1.ravel(), g2.ravel(), np.array(gam), g_tv.ravel()]
        if first:
            sizes += [
                ("J1", j1.size),
                ("J2", j2.size),
                ("g1", 16),
                ("g2", 16),
                ("gamma", 2),
                ("g_tv", 16),
            ]
            self._set_layout(sizes, entries)
            self._make_plan()
        return values

    def _set_layout(self, sizes: list[tuple[str, int]], entries: list[tuple[Any, ...]]) -> None:
        """The solved ticks' row layout: ``sizes`` in row order, ``entries`` one per reported
        constraint as ``(stage index, is a bound, index in the stage, sense, margin, slack
        weight, value size)`` (plain data: a writer in another process sets the same layout
        on its own controller, :class:`KeptBlock`).
        """
        self._layout_data = (list(sizes), list(entries))
        off = self._base.width
        layout = _Layout([("_base", off), *sizes])
        self._solved_layout = layout
        s = layout.slices
        self._entries = []
        example = []
        for si, is_bound, idx, sense, margin, weight, m in entries:
            stage = self.c.stages[si]
            con: Constraint | BoundConstraint = (
                stage.bounds[idx] if is_bound else stage.constraints[idx]
            )
            cols = stage.columns if is_bound else None
            name = con.name
            act = s[f"{name}.act"]
            half = (act.stop - act.start) // 2
            nslack = s[f"{name}.slack"].stop - s[f"{name}.slack"].start
            self._entries.append(
                _Entry(
                    name,
                    stage.name,
                    con.kind,
                    sense,
                    float(margin),
                    float(weight),
                    m,
                    con,
                    bool(con.block_report),
                    cols,
                    s[f"{name}.values"],
                    s[f"{name}.slack"],
                    None
                    if half == 0
                    else (slice(act.start, act.start + half), slice(act.start + half, act.stop)),
                )
            )
            example.append(
                {
                    "name": name,
                    "stage": stage.name,
                    "kind": con.kind,
                    "sense": sense,
                    "margin": float(margin),
                    "value": Nums(m),
                    "bound": Nums(m),
                    "slack": Nums(nslack),
                    "slack_cost": Num(),
                    "active": Raw(),
                    "violation": Num(),
                }
            )
        self._constraints = JsonTemplate({"constraints": example})
        # (a name twice in one message: the reader's own rule, so the tap reads the messages)
        self._unique_entries = len({e.name for e in self._entries}) == len(self._entries)

    # -- per block ------------------------------------------------------------------------
    def flush(self) -> None:
        """Compute and write the block's messages, then close the MCAP chunk (or hand the
        kept ticks to ``sink``, when the recorder was built with one).
        """
        block = self.take()
        if block is None:
            return
        if self.sink is not None:
            self.sink(block)
        else:
            self.write(block)

    def take(self, ends_block: bool = True) -> KeptBlock | None:
        """The kept ticks as plain arrays (``None`` if none), keeping none; ``ends_block``:
        the block ends with them (else they are a part of it, see ``part_seconds``).
        """
        parted = self._parted
        if ends_block:
            self._open = self._parted = False
        if not self._rows:  # the block's end alone, if some of it was handed over
            if not (ends_block and parted):
                return None
            return KeptBlock(
                np.zeros((0, self._base.width)), self._base.width, [], self._layout_data
            )
        rows, cmds = self._rows, self._cmds
        self._rows, self._cmds = [], []
        if self._buf is not None and not self._mixed:
            n = len(rows)
            raw = self._raw
            width = raw.kept_width if raw is not None else self._buf.shape[1]
            out = self._rows_out((n, width)) if self._rows_out is not None else None
            if raw is not None:  # the raw rows expanded (into out, or a new array)
                kept = raw.expand(self._buf[:n], [c.fallback for c in cmds], out)
            elif out is not None:
                np.copyto(out, self._buf[:n])  # the buffer is the next part's
                kept = out
            else:
                kept = self._buf[:n].copy()
        else:
            width = max(len(row) for row in rows)
            kept = np.zeros((len(rows), width))
            for i, row in enumerate(rows):
                kept[i, : len(row)] = row
            if self._solved_layout is not None:
                cap = max(8, self._ticks_per_part)
                width = self._solved_layout.width if self._raw is None else self._raw.width
                self._set_buf(np.zeros((cap, width)))
                self._mixed = False
        return KeptBlock(kept, self._base.width, cmds, self._layout_data, ends_block)

    def write(self, kept: KeptBlock, inner_ends: Sequence[int] = ()) -> None:
        """Compute and write a block's messages (:meth:`take` of this recorder or of one of
        the same controller in another process), then close the MCAP chunk (unless the
        ticks are a part of a block that goes on: ``kept.ends_block``). ``inner_ends``: the
        ends of blocks inside these ticks, as tick counts (parts of consecutive blocks
        joined, :func:`join_parts`), where the chunks are closed too. The hooks are called
        with the ticks written.
        """
        log = self.log
        assert log is not None, "a recorder without a log hands its blocks to its sink"
        if not kept.commands:  # the end of a block whose ticks came in parts before
            if kept.ends_block or inner_ends:
                log.flush()
            return
        if self._solved_layout is None and kept.layout is not None:
            self._set_layout(*kept.layout)
        b = self._base.slices
        base, cmds = kept.base, kept.commands
        times = base[:, 0]
        solved = [i for i, cmd in enumerate(cmds) if not cmd.fallback]
        derived = self._derive(kept.solved) if kept.solved is not None else None
        # every tick's Foxglove stamp, once for the topics that carry one (/tf, /scene/*)
        stamps = stamps_json(times)
        solved_stamps = stamps if len(solved) == len(cmds) else [stamps[i] for i in solved]
        ns = times_ns(times)  # and their log times (/tf's protobuf timestamps)
        solved_ns = ns if len(solved) == len(cmds) else [ns[i] for i in solved]
        wrench = base[:, b["wrench"]]
        wrench_msgs = (
            self.scene.wrench.encoded_updates(times, wrench, self._scene_wrench, stamps)
            if self.scene is not None
            else None
        )
        q, qdot, chidot = base[:, b["q"]], base[:, b["qdot"]], base[:, b["chidot"]]
        physics_msgs: list[bytes] | None = None
        if self.physics:
            phys = base[:, b["phys"]]
            series = physics_series_block(phys, qdot)
            self.stats.add_series_block(series)
            physics_msgs = self._encode_physics(phys, qdot, series)
            # a joint state is measured: the command under the kinematic engine, physics' else
            velocity = np.stack([measured_velocity(p, self._nq) for p in phys])
        else:
            velocity = qdot
        js = self._js.encode(np.concatenate([q, velocity], axis=1))
        vkc = (
            self._vkc.encode(np.concatenate([self._chi_vectors(base[:, b["chi"]]), chidot], axis=1))
            if self.has_vkc
            else None
        )
        wr = self._wrench.encode(wrench)
        command = self._command.encode(
            np.concatenate([qdot, chidot], axis=1),
            [
                [_BOOL[cmd.fallback] for cmd in cmds],
                [b"null" if cmd.reason is None else _dumps(cmd.reason) for cmd in cmds],
            ],
        )
        solved_msgs = self._encode_solved(solved_ns, derived) if derived is not None else None
        vkc_msgs = (  # F_v's origin in the torso frame
            vkc_encoded_updates(
                self.scene.vkc_parent,
                times[solved],
                derived["g_tv"],
                self._scene_vkc,
                solved_stamps,
            )
            if derived is not None and self.scene is not None and self.scene.vkc_parent
            else None
        )
        solver = self._encode_solver(cmds)
        # every tick's columns (topic, one message per tick), in the order a tick writes them
        common: list[tuple[str, list[bytes]]] = [("/joint_states", js)]
        if physics_msgs is not None:
            common.append(("/physics", physics_msgs))
        if vkc is not None:
            common.append(("/vkc", vkc))
        common.append(("/wrench", wr))
        if wrench_msgs is not None:
            common.append((WRENCH_TOPIC, wrench_msgs))
        common += (("/command", command), ("/solver", solver))
        # the solved ticks' columns, one message per solved tick
        after: list[tuple[str, list[bytes]]] = []
        if solved_msgs is not None:
            constraints, metrics, tf = solved_msgs
            after += (("/constraints", constraints), ("/metrics", metrics), ("/tf", tf))
            if vkc_msgs is not None:
                after.append((VKC_TOPIC, vkc_msgs))
        if self.tap is not None and derived is not None:  # the claims' series, from the arrays
            self._tap_series(cmds, times, derived, q, velocity, chidot, wrench)
        # Runs of plain solved ticks go in one call; a fallback or degraded tick (with its
        # /events message between or after its tick's messages) alone, as before. A block
        # that ends inside (inner_ends) closes its chunks after its last tick.
        ends = sorted(inner_ends)
        k_solved = 0
        i, nb = 0, len(cmds)
        while True:
            while ends and ends[0] <= i:  # a block ends before tick i
                log.flush()
                ends.pop(0)
            if i >= nb:
                break
            stop = ends[0] if ends else nb
            cmd = cmds[i]
            if not (cmd.fallback or cmd.degraded):
                j = i + 1
                while j < stop and not (cmds[j].fallback or cmds[j].degraded):
                    j += 1
                ks = k_solved + (j - i)
                log.write_encoded_columns(
                    times[i:j].tolist(),
                    [(topic, col[i:j]) for topic, col in common]
                    + [(topic, col[k_solved:ks]) for topic, col in after],
                )
                i, k_solved = j, ks
                continue
            t = float(times[i])
            items = [(topic, col[i]) for topic, col in common]
            if cmd.fallback:
                log.write_encoded_tick(t, items)
                log.write(
                    "/events", t, {"kind": "fallback", "stage": None, "message": cmd.reason or ""}
                )
                i += 1
                continue
            # on_infeasible: relax solved it with hard rows as slack
            log.write_encoded_tick(t, items)
            log.write(
                "/events", t, {"kind": "degraded", "stage": None, "message": cmd.reason or ""}
            )
            log.write_encoded_tick(t, [(topic, col[k_solved]) for topic, col in after])
            k_solved += 1
            i += 1
        if derived is not None:
            for hook in self.hooks:
                hook(log, Block(times[solved], derived["links"]))
        if kept.ends_block:
            log.flush()

    def _encode_solver(self, cmds: Sequence[LoggedCommand]) -> list[bytes]:
        """The ``/solver`` message of each tick (:func:`vkctask.sim.topics.solver_payload`'s
        JSON, from the kept tuples): one orjson call per tick, which for this small message
        is ~3× faster than a :class:`JsonTemplate` (1.4 against 4.1 µs a tick, measured).
        """
        return [
            _dumps(
                {
                    "stages": [
                        {
                            "name": name,
                            "status": status,
                            "iterations": iterations,
                            "solve_time": solve_time,
                            "total_time": total_time,
                        }
                        for name, status, iterations, solve_time, total_time in c.stages
                    ],
                    "tick_time": c.tick_time,
                    "fallback": c.fallback,
                    "reason": c.reason,
                }
            )
            for c in cmds
        ]

    def _tap_series(
        self,
        cmds: Sequence[LoggedCommand],
        times: FloatArray,
        derived: dict[str, Any],
        q: FloatArray,
        velocity: FloatArray,
        chidot: FloatArray,
        wrench: FloatArray,
    ) -> None:
        """Hand :attr:`tap` the series of this part's messages on :attr:`tap_topics` from the
        arrays they are encoded from (:meth:`SeriesTap.feed_series`), instead of its decoding
        them back from their JSON: the same numbers (orjson writes the shortest text that
        reads back to the same double; ``null`` for NaN and ±inf, read as NaN) under the
        names each topic's extractor gives (:data:`vkctask.expect.series.TOPIC_SERIES`). A part
        with a fallback or degraded tick is left to the messages (their ``/events`` and their
        own messages come between the columns).
        """
        tap = self.tap
        assert tap is not None
        if any(cmd.fallback or cmd.degraded for cmd in cmds):
            return
        topics = self.tap_topics.intersection(tap.topics)
        if not topics:
            return
        n = len(cmds)
        t = np.rint(times * 1e9).astype(np.int64) / 1e9  # the log's ns (round(t · 1e9)) / 1e9
        if "/solver" in topics:
            from vkctask.expect.fast import _gather

            signatures = [tuple([st[0] for st in cmd.stages]) for cmd in cmds]
            stages = [st for cmd in cmds for st in cmd.stages]
            values = _json_numbers(
                np.array([[st[3] for st in stages], [st[2] for st in stages]], dtype=float)
            ).reshape(2, len(stages))
            columns = _gather(t, signatures, values, "solver", ("solve_time", "iterations"))
            if columns is not None:
                tick = _json_numbers(np.array([cmd.tick_time for cmd in cmds], dtype=float))
                columns["tick_time"] = (t, tick)
                columns["fallback"] = (t, np.zeros(n))
                tap.feed_series("/solver", n, columns)
        if "/constraints" in topics and self._unique_entries:
            clean = _json_numbers if not np.isfinite(derived["constraints"][0]).all() else _same
            columns = {}
            for name, v, c, a in derived["constraint_series"]:
                columns[f"constraint.{name}.violation"] = (t, clean(v))
                columns[f"constraint.{name}.slack_cost"] = (t, clean(c))
                columns[f"constraint.{name}.active"] = (t, a.astype(float))
            tap.feed_series("/constraints", n, columns)
        if "/metrics" in topics:
            m = _json_numbers(derived["metrics"])
            tap.feed_series(
                "/metrics", n, {name: (t, m[:, k]) for k, name in enumerate(self._metric_names)}
            )
        if "/vkc" in topics and self.has_vkc:
            v = _json_numbers(np.ascontiguousarray(chidot))
            columns = {"chi_dot_norm": (t, np.linalg.norm(v, axis=1))}
            for k, j in enumerate(self.c.vkc_names):
                columns[f"vkc.{j}.velocity"] = (t, v[:, k].copy())
            tap.feed_series("/vkc", n, columns)
        if "/joint_states" in topics:
            qq, vv = _json_numbers(q), _json_numbers(velocity)
            columns = {}
            for k, j in enumerate(self.c.joint_names):
                columns[f"joint.{j}.position"] = (t, qq[:, k])
                columns[f"joint.{j}.velocity"] = (t, vv[:, k])
            tap.feed_series("/joint_states", n, columns)
        if "/wrench" in topics:
            h = _json_numbers(wrench)
            tap.feed_series(
                "/wrench", n, {f"wrench.{a}": (t, h[:, k]) for k, a in enumerate(WRENCH_AXES)}
            )

    def _chi_vectors(self, raw: FloatArray) -> FloatArray:
        """The logged χ of a block's kept χ rows (B, scalars + 9 per ball): the scalars, then a
        quaternion per ball, the numbers :meth:`VkcState.to_vector` gives (the same function
        of the same nine entries).
        """
        ns, nb = self._chi_scalars, self._chi_balls
        if nb == 0:
            return raw
        rot = raw[:, ns:].reshape(-1, 3, 3)  # (B · balls, 3, 3), row-major
        d = rot[:, [0, 1, 2], [0, 1, 2]]
        trace = d[:, 0] + d[:, 1] + d[:, 2]
        if (trace[:, None] >= d).all():
            # every rotation takes Shepperd's w branch (a VKC's ball near its anchor: all of a
            # run, for pr2_fig5): quaternions_from_rotations computes that branch with the same
            # operations in the same order as quaternion_from_rotation, so the same numbers
            # bit for bit (tests/sim/test_blocks.py), without a Python call per rotation
            quats = quaternions_from_rotations(rot)
        else:  # its other branches round (1 + 2 r_ii) - tr R, the batch 1 + (2 r_ii - tr R)
            quats = np.array([quaternion_from_rotation(*r) for r in rot.reshape(-1, 9).tolist()])
        return np.concatenate([raw[:, :ns], quats.reshape(len(raw), 4 * nb)], axis=1)

    def _derive(self, block: FloatArray) -> dict[str, Any]:
        """Everything vectorised over the block's solved ticks (their rows, (S, width))."""
        assert self._solved_layout is not None
        s = self._solved_layout.slices
        bs = self._base.slices
        nb = block.shape[0]
        out: dict[str, Any] = {"block": block}
        t = block[:, 0]
        q = block[:, bs["q"]]
        u = block[:, bs["qdot"].start : bs["chidot"].stop]  # u = [q̇; χ̇]
        # constraints: value, bound, violation, slack cost, active; folded into the summary
        floats, active = [], []
        tapped: list[tuple[str, FloatArray, FloatArray, Any]] = []  # for _tap_series
        for e in self._entries:
            inputs = block[:, e.values]
            if e.block:
                ticks = TickBlock(t, q, u, inputs)
                if isinstance(e.con, BoundConstraint):
                    value, bound = e.con.task_value_block(ticks, e.columns)
                else:
                    value, bound = e.con.task_value_block(ticks)
            else:
                value, bound = inputs[:, : e.m], inputs[:, e.m :]
            diff = value - bound
            if e.sense == "le":
                v = np.maximum(0.0, diff.max(axis=1, initial=0.0))
            elif e.sense == "ge":
                v = np.maximum(0.0, (-diff).max(axis=1, initial=0.0))
            else:
                v = np.abs(diff).max(axis=1, initial=0.0)
            slack = block[:, e.slack]
            c = e.weight * (slack * slack).sum(axis=1)
            if e.act is None:
                a = np.ones(nb, dtype=bool)
            elif e.columns is not None:  # bounds: u at either end of its range
                x, lo, hi = u[:, e.columns], block[:, e.act[0]], block[:, e.act[1]]
                a = np.any((x <= lo + 1e-9) | (x >= hi - 1e-9), axis=1)
            else:
                a = np.any(block[:, e.act[0]] >= block[:, e.act[1]] - ACTIVE_TOL, axis=1)
            floats += [value, bound, slack, c[:, None], v[:, None]]
            active.append([_BOOL[x] for x in a.tolist()])
            tapped.append((e.name, v, c, a))
            self.stats.add_constraint_block(self.prefix + e.name, e.kind, e.stage, v, c)
        out["constraints"] = (np.concatenate(floats, axis=1), active)
        out["constraint_series"] = tapped
        # metrics
        j1 = block[:, s["J1"]].reshape(nb, 6, self._n1)
        j2 = block[:, s["J2"]].reshape(nb, 6, self._n2)
        g1 = block[:, s["g1"]].reshape(nb, 4, 4)
        g2 = block[:, s["g2"]].reshape(nb, 4, 4)
        r = self.c.robot
        qdot = block[:, bs["qdot"]]
        v1 = (j1 @ qdot[:, r.arms[0].index][:, :, None])[:, :, 0]
        v2 = (j2 @ qdot[:, r.arms[1].index][:, :, None])[:, :, 0]
        tw1, tw2 = np.linalg.norm(v1, axis=1), np.linalg.norm(v2, axis=1)
        diff = np.linalg.norm(v1 - v2, axis=1)
        dual = dual_arm_manipulability_batch(j1, j2)
        et, er = closed_loop_error_batch(g1, g2, self.c.grasp.relative)
        gamma = block[:, s["gamma"]]
        chidot = block[:, bs["chidot"]]
        gap = manipulability_gap_batch(gamma[:, 0], gamma[:, 1])
        ratio = dual_arm_ratio_batch(dual, gamma[:, 0], gamma[:, 1])
        tool = tool_velocity_difference_batch(g1, v1, g2, v2)
        series = {f"manipulability.{n}": gamma[:, k] for k, n in enumerate(self._arm_names)}
        series.update(
            {
                "dual_arm_manipulability": dual,
                "closed_loop.translation_error": et,
                "closed_loop.rotation_error": er,
                "twist_difference_norm": diff,
                "chi_dot_norm": np.linalg.norm(chidot, axis=1),
                "manipulability_gap": gap,
                "dual_arm_ratio": ratio,
                "tool_velocity_difference_norm": tool,
            }
        )
        metric_cols = [gamma[:, 0], gamma[:, 1], dual, et, er, tw1, tw2, diff, gap, ratio, tool]
        drift: tuple[FloatArray, FloatArray] | None = None
        if self.has_vkc:  # where the VKC says the tools are, against where they are
            g_tv_b = block[:, s["g_tv"]].reshape(nb, 4, 4)
            d1 = vkc_drift_batch(g1, g_tv_b, self.c.grasp.offsets[0])
            d2 = vkc_drift_batch(g2, g_tv_b, self.c.grasp.offsets[1])
            drift = (np.maximum(d1[0], d2[0]), np.maximum(d1[1], d2[1]))
            series["vkc_drift.translation"], series["vkc_drift.rotation"] = drift
            metric_cols += list(drift)
        # a phase without a VKC logs no drift: NaN in the run's series, as on the log, so
        # the series stay aligned with the ticks of the phases
        done = len(self.stats.series.get("dual_arm_manipulability", ()))
        for key in ("vkc_drift.translation", "vkc_drift.rotation"):
            have = key in self.stats.series
            if drift is None and have:
                series[key] = np.full(nb, np.nan)
            elif drift is not None and not have and done:
                self.stats.series[key] = array("d", [math.nan] * done)
        self.stats.add_series_block(series, t)
        out["metrics"] = np.stack(metric_cols, axis=1)
        # /tf: every link relative to its parent (from the joint between them: EdgePoses), F_v
        # under the torso, the object under the root: the midpoint of the tools' world poses,
        # each the torso's world pose (from the base's joints alone: LinkPoses) times the
        # tool's pose in the torso frame the tick computed (g1, g2 of the row), not every
        # link's world pose (the same frames to rounding, 4e-16 on pr2_fig5)
        if self.hooks:  # the hooks are handed every link's world pose
            out["links"] = link_poses_batch(self.c.model, q)
        if self._edges is None or self._torso is None:
            model = self.c.model
            self._edges = EdgePoses(model, self.tf._parent, self.tf._child)
            self._torso = LinkPoses(model, [model.links.index(self.c.robot.torso)])
        g_tv = block[:, s["g_tv"]].reshape(nb, 1, 4, 4)
        out["g_tv"] = g_tv[:, 0, :3, 3]
        torso = self._torso(q)[:, 0]
        g_obj = object_poses(torso @ g1, torso @ g2)[:, None]
        rot = np.concatenate([g_tv[:, :, :3, :3], g_obj[:, :, :3, :3]], axis=1)
        trans = np.concatenate([g_tv[:, :, :3, 3], g_obj[:, :, :3, 3]], axis=1)
        quat = quaternions_from_rotations(rot)
        out["tf"] = np.concatenate(  # (B, frames, 7)
            [self._edges.translations_and_quaternions(q), np.concatenate([trans, quat], axis=2)],
            axis=1,
        )
        return out

    def _encode_solved(
        self, ns: Sequence[int], d: dict[str, Any]
    ) -> tuple[list[bytes], list[bytes], list[bytes]]:
        """The ``/constraints``, ``/metrics`` and ``/tf`` messages of the block's solved ticks
        (``ns``: their log times, :func:`~vkctask.log.writer.times_ns`: ``/tf``'s protobuf
        timestamps).
        """
        assert self._constraints is not None
        floats, active = d["constraints"]
        constraints = self._constraints.encode(floats, active)
        metrics = self._metrics.encode(d["metrics"])
        tf_msgs = self._tf_enc.encode(ns, d["tf"])
        return constraints, metrics, tf_msgs
