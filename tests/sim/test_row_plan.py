"""The raw row plan (vkctask/sim/row_plan.py): a solved tick's sources kept per tick and
expanded per part give the rows of the per-tick path bit for bit, on every path a tick takes
(fused, unfused, numpy, fallback and degraded ticks, physics rows), and a run's log is the same
file byte for byte with the plan on or off.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.sim.test_run_log_process import CASES as LOG_CASES
from tests.sim.test_run_log_process import _content, _untimed, fixed_timings  # noqa: F401
from vkctask import native
from vkctask.controller import Controller
from vkctask.sim import run_spec
from vkctask.sim.blocks import BlockRecorder, KeptBlock
from vkctask.sim.engines import make_engine
from vkctask.sim.scenario import wrench_scenario
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "specs"
#: Stage 2 of twoarm_vkc with a hard coordination (8): infeasible, relaxed every tick.
RELAXED = [
    "controller.stages[1].constraints[0]={type: coordination, gain: 1.0}",
    "controller.on_infeasible=relax",
]
#: ticks whose wrench is NaN: the safe command (a fallback tick, no solved row)
NAN_TICKS = {0, 1, 17, 18, 49, 50, 51, 88}


def _twins(
    c: Controller, **kw: Any
) -> tuple[dict[bool, BlockRecorder], dict[bool, list[KeptBlock]]]:
    """A recorder with the raw plan (``recs[True]``) and one without (``recs[False]``), each
    handing its parts of 0.1 s to ``got[raw]``; ``kw`` go to both.
    """
    got: dict[bool, list[KeptBlock]] = {True: [], False: []}
    recs = {}
    for raw in (True, False):
        recs[raw] = BlockRecorder(c, None, sink=got[raw].append, part_seconds=0.1, **kw)
        recs[raw].raw_rows = raw
    return recs, got


def _both(
    spec_file: str,
    overrides: list[str],
    ticks: int,
    numpy_kin: range = range(0),
    rebind: int | None = None,
) -> tuple[KeptBlock, KeptBlock]:
    """The ticks kept by a recorder with the raw plan and by one without, fed the same closed
    loop (the raw one reads each tick first), handed over in parts of 0.1 s. The ticks
    ``numpy_kin`` run their kinematics on the numpy path (no native buffer to copy); at tick
    ``rebind`` every constraint is bound to a new block over the same arrays.
    """
    spec = load_spec(SPECS / spec_file, overrides=overrides)
    c = Controller.from_spec(spec)
    engine = make_engine(spec, c)
    physics = engine.physical
    scenario = wrench_scenario(spec, c.dt, ticks * c.dt)
    recs, got = _twins(c, block_seconds=0.3, physics=physics)
    state = engine.initial_state()
    for k in range(ticks):
        t = k * c.dt
        wrench = engine.sense(scenario.at_tick(k))
        if k in NAN_TICKS:
            wrench = np.full(6, np.nan)
        if k == rebind:
            for stage in c.stages:
                for con in stage.constraints:
                    con.block = dataclasses.replace(con.block)
        if k in numpy_kin:
            with native.numpy_path("kin"):
                cmd = c.step(state, wrench, t, report=False)
        else:
            cmd = c.step(state, wrench, t, report=False)
        for raw in (True, False):
            recs[raw].tick(t, state, wrench, cmd, engine.sample())
        state = engine.advance(state, cmd, scenario.at_tick(k))
    for raw in (True, False):
        recs[raw].flush()
    assert (recs[True]._raw is None) == (rebind is not None), "the raw plan declined"
    assert recs[False]._raw is None
    return _joined(got[True]), _joined(got[False])


def _joined(parts: list[KeptBlock]) -> KeptBlock:
    width = max(p.rows.shape[1] for p in parts)
    rows = [np.pad(p.rows, ((0, 0), (0, width - p.rows.shape[1]))) for p in parts]
    return KeptBlock(
        np.concatenate(rows), parts[0].base_width, [c for p in parts for c in p.commands], None
    )


def _same(a: KeptBlock, b: KeptBlock) -> None:
    assert a.rows.shape == b.rows.shape
    assert a.rows.tobytes() == b.rows.tobytes()  # bit for bit, NaN and the sign of 0 too
    assert a.commands == b.commands


CASES = [
    ("pr2_fig5.yaml", []),  # fused
    ("pr2_fig4_vkc.yaml", []),
    ("pr2_link_distance.yaml", []),
    ("pr2_fig4_master_slave.yaml", []),  # unfused (admittance through the arms)
    ("pr2_naive.yaml", []),
    ("pr2_refine.yaml", []),  # frozen rows
    ("twoarm_vkc.yaml", RELAXED),  # degraded ticks: hard rows' slack in the active flags
]


@pytest.mark.parametrize(("spec_file", "overrides"), CASES, ids=[c[0] for c in CASES])
def test_raw_rows_are_the_per_tick_rows(spec_file: str, overrides: list[str]) -> None:
    raw, ref = _both(spec_file, overrides, 100)
    assert sum(c.fallback for c in ref.commands) == len(NAN_TICKS)
    if overrides is RELAXED:
        assert sum(c.degraded for c in ref.commands) == 100 - len(NAN_TICKS)
    _same(raw, ref)


#: pr2_fig5 with a time-varying height target: the bound is the one op a fused tick's copy
#: leaves to Python (the target at the tick's time)
SINE_HEIGHT = [
    "controller.stages[1].constraints[2].target={type: sine, offset: -0.05, amplitude: 0.02, "
    "frequency: 0.5}"
]


@pytest.mark.parametrize(
    ("spec_file", "overrides", "fused"),
    [
        ("pr2_fig5.yaml", [], True),
        ("pr2_fig5.yaml", SINE_HEIGHT, True),
        ("twoarm_vkc.yaml", [], True),  # a report_slack in Python beside the copy
        ("pr2_fig4_switch.yaml", [], True),
        ("pr2_fig4_master_slave.yaml", [], False),  # unfused
        ("pr2_link_distance.yaml", [], False),  # no arm's γ in the fold: the op loop
    ],
    ids=["pr2_fig5", "sine_height", "twoarm_vkc", "switch", "master_slave", "link_distance"],
)
def test_fused_ticks_are_copied_in_one_call(
    monkeypatch: pytest.MonkeyPatch, spec_file: str, overrides: list[str], fused: bool
) -> None:
    """A tick solved whole in the fused call keeps its raw row by one native copy of the
    arrays that tick wrote (RawRowPlan.tick_fused), checked against the op loop on the first
    such tick and kept on: every solved tick after the first part (whose rows are kept row by
    row) takes it, to the per-tick path's rows bit for bit; an unfused controller never does,
    nor a plan without the native kinematics buffer.
    """
    from vkctask.sim import row_plan

    real = row_plan.RawRowPlan.tick_fused
    copied: list[bool] = []

    def counted(self: row_plan.RawRowPlan, *args: Any) -> bool:
        done = real(self, *args)
        copied.append(done)
        return done

    monkeypatch.setattr(row_plan.RawRowPlan, "tick_fused", counted)
    raw, ref = _both(spec_file, overrides, 100)
    _same(raw, ref)
    first_part = 20  # 0.1 s at 200 Hz
    solved = sum(not c.fallback for c in ref.commands[first_part:])
    assert copied.count(True) == (solved if fused else 0)


def test_a_fused_copy_that_misreads_is_dropped(monkeypatch: pytest.MonkeyPatch) -> None:
    """The first fused tick is also kept by the op loop: a copy that gives another row (here
    the native call writes nothing) is dropped for good, and the rows stay the per-tick ones.
    """
    from vkctask.sim import row_plan

    real = row_plan.RawRowPlan._bind_fused

    def broken(self: row_plan.RawRowPlan, *args: Any) -> None:
        real(self, *args)
        assert self.fused is not None
        self.fused.run = lambda plan, kin, row: None

    monkeypatch.setattr(row_plan.RawRowPlan, "_bind_fused", broken)
    spec = load_spec(SPECS / "pr2_fig5.yaml")
    c = Controller.from_spec(spec)
    recs, got = _twins(c)
    state = c.initial_state()
    for k in range(60):
        cmd = c.step(state, np.zeros(6), k * c.dt, report=False)
        for raw in (True, False):
            recs[raw].tick(k * c.dt, state, np.zeros(6), cmd)
        state = c.integrate(state, cmd)
    for raw in (True, False):
        recs[raw].flush()
    plan = recs[True]._raw
    assert plan is not None and plan._checked and plan.fused is None
    _same(_joined(got[True]), _joined(got[False]))


@pytest.mark.parametrize("wrong_base", [False, True], ids=["base", "wrong_base"])
def test_the_base_row_is_copied_when_stepped_with_its_arrays(
    monkeypatch: pytest.MonkeyPatch, wrong_base: bool
) -> None:
    """A fused tick's base row (t, q, χ, the command, the wrench) is copied with the solved
    part from the fused plan's own copies only when the recorder is handed the arrays the tick
    was stepped with (here every other tick gets a copy of the wrench: concatenated), each way
    checked once against the op loop; a base copied from the wrong arrays (q read from the
    command) is caught there and the copy dropped, the rows staying the per-tick ones.
    """
    if wrong_base:
        real = BlockRecorder._fused_base

        def misplaced(self: BlockRecorder) -> list[np.ndarray] | None:
            got = real(self)
            assert got is not None
            return [got[0], got[3][: got[1].size], *got[2:]]

        monkeypatch.setattr(BlockRecorder, "_fused_base", misplaced)
    spec = load_spec(SPECS / "pr2_fig5.yaml")
    c = Controller.from_spec(spec)
    scenario = wrench_scenario(spec, c.dt, 80 * c.dt)
    recs, got = _twins(c)
    state = c.initial_state()
    for k in range(80):
        wrench = scenario.at_tick(k)
        cmd = c.step(state, wrench, k * c.dt, report=False)
        for raw in (True, False):
            recs[raw].tick(k * c.dt, state, wrench if k % 2 else wrench.copy(), cmd)
        state = c.integrate(state, cmd)
    for raw in (True, False):
        recs[raw].flush()
    plan = recs[True]._raw
    assert plan is not None
    if wrong_base:
        assert plan.fused is None
    else:
        assert plan.fused is not None and plan._checked == [True, True]
    _same(_joined(got[True]), _joined(got[False]))


def test_report_poses_are_the_reports_numbers() -> None:
    """Each kind's declared pose (Constraint.report_pose / value_pose) gives the numbers of
    its report_inputs / task_value, on the native and the numpy path.
    """
    from vkctask.constraints.base import Constraint

    seen = set()
    for numpy_path in (False, True):
        for spec_file, overrides in (("pr2_fig5.yaml", []), ("pr2_fig5.yaml", SINE_HEIGHT)):
            spec = load_spec(SPECS / spec_file, overrides=overrides)
            with native.numpy_path() if numpy_path else _nothing():
                c = Controller.from_spec(spec)
                state = c.initial_state()
                for k in range(3):
                    cmd = c.step(state, np.array([0, 1.0, 1.0, 0.5, 0, 0]), 0.3 * k)
                    ctx, (u, _) = c.last_context, c._last
                    assert ctx is not None and (ctx._nat is None) == numpy_path
                    for stage in c.stages:
                        for con in stage.constraints:
                            read = con.report_pose()
                            if read is not None:
                                pose = ctx.relative_pose(read.frame, read.ref)
                                got = pose[read.index].reshape(-1)
                                assert got.tobytes() == con.report_inputs(ctx, u).tobytes()
                                seen.add(con.kind)
                            read = con.value_pose()
                            if read is not None:
                                value, bound = con.task_value(ctx, u)
                                pose = ctx.relative_pose(read.frame, read.ref)
                                assert pose[read.index].reshape(-1).tobytes() == value.tobytes()
                                assert con.task_bound(ctx.t).tobytes() == bound.tobytes()
                                static = con.task_bound_static()
                                if static is not None:  # a constant target: every t's bound
                                    assert static.tobytes() == bound.tobytes()
                                    seen.add("static bound")
                                seen.add(con.kind)
                            if type(con).report_pose is Constraint.report_pose:
                                assert con.report_pose() is None
                    state = c.integrate(state, cmd)
    assert seen == {"obstacle", "closed_loop", "height", "static bound"}


@pytest.mark.parametrize(("overrides", "in_python"), [([], 0), (SINE_HEIGHT, 1)])
def test_a_constant_bound_is_copied_and_a_stepped_tick_needs_no_base_parts(
    monkeypatch: pytest.MonkeyPatch, overrides: list[str], in_python: int
) -> None:
    """pr2_fig5's height target is constant: its bound is copied with the rest of the fused
    tick (Constraint.task_bound_static), nothing is left to Python; a sine target's bound
    is still computed at each tick's time. A tick stepped with the recorder's arrays takes
    the one native call without the base row's parts (BlockRecorder.tick's first way), once
    the copy with the base has been held to the op loop; the rows are the per-tick path's.
    """
    from vkctask.sim import row_plan

    real = row_plan.RawRowPlan.tick_fused
    bases: list[int] = []

    def counted(self: row_plan.RawRowPlan, c: Any, row: Any, base: Any, *args: Any) -> bool:
        bases.append(len(base))
        return real(self, c, row, base, *args)

    monkeypatch.setattr(row_plan.RawRowPlan, "tick_fused", counted)
    raw, ref = _both("pr2_fig5.yaml", overrides, 100)
    _same(raw, ref)
    assert bases.count(0) >= 70  # after the first part and the first check: no base parts
    spec = load_spec(SPECS / "pr2_fig5.yaml", overrides=overrides)
    c = Controller.from_spec(spec)
    rec = BlockRecorder(c, None, sink=lambda b: None, part_seconds=0.1)
    state = c.initial_state()
    for k in range(30):
        cmd = c.step(state, np.zeros(6), k * c.dt, report=False)
        rec.tick(k * c.dt, state, np.zeros(6), cmd)
        state = c.integrate(state, cmd)
    assert rec._raw is not None and rec._raw.fused is not None
    assert sum(1 for bound, *_ in rec._raw.fused.py if bound) == in_python


def _nothing() -> Any:
    import contextlib

    return contextlib.nullcontext()


def test_raw_rows_on_the_numpy_path() -> None:
    with native.numpy_path():
        raw, ref = _both("pr2_fig5.yaml", [], 60)
    _same(raw, ref)


def test_raw_rows_without_the_native_kinematics_buffer() -> None:
    """A plan that copies the native kinematics buffer, on ticks whose kinematics ran on the
    numpy path: the numbers it reads from the buffer are read one by one, to the same rows.
    """
    raw, ref = _both("pr2_fig5.yaml", [], 90, numpy_kin=range(30, 60))
    _same(raw, ref)


def test_a_constraint_bound_again_ends_the_raw_rows() -> None:
    """A constraint bound to another block after the plan was made: the part's raw rows so
    far are expanded, and the recorder goes on by the per-tick path, to the same rows.
    """
    raw, ref = _both("pr2_fig5.yaml", [], 90, rebind=44)
    _same(raw, ref)


def test_raw_rows_with_physics() -> None:
    pytest.importorskip("mujoco")
    raw, ref = _both("pr2_fig5_mujoco.yaml", [], 60)
    assert raw.rows.shape[1] > ref.base_width
    _same(raw, ref)


def test_a_plan_that_misreads_declines(monkeypatch: pytest.MonkeyPatch) -> None:
    """The plan checks itself on the tick it is built on: a plan whose expansion is wrong
    (here, the products' sign) is not used, and the per-tick path keeps the same rows.
    """
    from vkctask.sim import row_plan

    real = row_plan.RawRowPlan.expand

    def wrong(self: row_plan.RawRowPlan, raw: np.ndarray, fallback: list[bool]) -> np.ndarray:
        out = real(self, raw, fallback)
        for dst, *_ in self._products:
            out[:, dst] = -out[:, dst]
        return out

    monkeypatch.setattr(row_plan.RawRowPlan, "expand", wrong)
    spec = load_spec(SPECS / "pr2_fig5.yaml")
    c = Controller.from_spec(spec)
    rec = BlockRecorder(c, None, sink=lambda block: None)
    state = c.initial_state()
    cmd = c.step(state, np.zeros(6), 0.0, report=False)
    rec.tick(0.0, state, np.zeros(6), cmd)
    assert rec._plan is not None and rec._raw is None


def _run_log(tmp_path: Path, case: str, raw: bool, log_process: bool) -> list[Any]:
    spec_file, overrides, duration = LOG_CASES[case]
    path = tmp_path / f"{case}-{raw}.mcap"
    spec = load_spec(SPECS / spec_file, overrides=overrides)
    BlockRecorder.raw_rows = raw
    try:
        result = run_spec(spec, log_path=path, duration=duration, log_process=log_process)
    finally:
        BlockRecorder.raw_rows = True
    return [_content(path), _untimed(result)]


@pytest.mark.parametrize(
    ("case", "log_process"), [("pr2_fig5", True), ("switch", False), ("fallbacks", False)]
)
@pytest.mark.usefixtures("fixed_timings")
def test_the_log_is_the_same(tmp_path: Path, case: str, log_process: bool) -> None:
    """A run's log with the raw plan has the messages, chunks, metadata and summary of the
    per-tick path, byte for byte (``/solver`` without its wall-clock timings): blocks handed
    over in parts, a phase switch mid-block, fallback ticks.
    """
    assert _run_log(tmp_path, case, True, log_process) == _run_log(
        tmp_path, case, False, log_process
    )


def test_a_kept_part_pickles_to_itself() -> None:
    """What goes to the writer process: a part's rows, its commands (pickled as plain
    tuples, unpickled as :class:`LoggedCommand`) and its layout, as kept.
    """
    import pickle

    from vkctask.sim.blocks import LoggedCommand

    spec = load_spec(SPECS / "twoarm_vkc.yaml", overrides=RELAXED)
    c = Controller.from_spec(spec)
    parts: list[KeptBlock] = []
    rec = BlockRecorder(c, None, sink=parts.append, part_seconds=0.1)
    state = c.initial_state()
    for k in range(30):
        cmd = c.step(state, np.zeros(6), k * c.dt, report=False)
        rec.tick(k * c.dt, state, np.zeros(6), cmd)
        state = c.integrate(state, cmd)
    raw = parts[-1]
    assert raw.layout is not None and not raw.ends_block
    back = pickle.loads(pickle.dumps(raw, protocol=pickle.HIGHEST_PROTOCOL))
    assert isinstance(back, KeptBlock)
    assert back.rows.tobytes() == raw.rows.tobytes() and back.base_width == raw.base_width
    assert back.commands == raw.commands and back.layout == raw.layout
    assert back.ends_block == raw.ends_block
    assert all(type(c) is LoggedCommand for c in back.commands)
    assert back.commands[5].degraded and back.commands[5].reason == raw.commands[5].reason
