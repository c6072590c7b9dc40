"""The block logger: its messages equal the per-tick payloads (reports, metrics, /tf), its
vectorised helpers equal their one-tick forms, and a killed run loses at most one block."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.sim.logwait import wait_finalized
from vkctask.controller import Controller
from vkctask.errors import VkcError
from vkctask.log import LogReader, LogWriter
from vkctask.metrics import (
    closed_loop_error,
    closed_loop_error_batch,
    dual_arm_manipulability,
    dual_arm_manipulability_batch,
)
from vkctask.model import RobotModel
from vkctask.model.batch import link_poses_batch
from vkctask.model.lie import exp_so3, quaternion_from_rotation, quaternions_from_rotations
from vkctask.model.vkc import midpoint_frame
from vkctask.sim import run_spec
from vkctask.sim.blocks import BlockRecorder
from vkctask.sim.scenario import wrench_scenario
from vkctask.sim.summary import tick_metrics
from vkctask.sim.topics import TfTree
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "specs"


def _close(a: object, b: object) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    if a is None:  # JSON has no NaN or infinity: the log writes null
        return b is None or not math.isfinite(float(b))  # type: ignore[arg-type]
    if isinstance(a, bool) or isinstance(b, bool) or isinstance(a, str):
        return a == b
    return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)  # type: ignore[arg-type]


@pytest.mark.parametrize("spec_name", ["pr2_fig5.yaml", "pr2_fig4_master_slave.yaml"])
def test_block_messages_equal_the_per_tick_payloads(tmp_path: Path, spec_name: str) -> None:
    spec = load_spec(SPECS / spec_name)
    c = Controller.from_spec(spec)
    ticks = 45
    scen = wrench_scenario(spec, c.dt, ticks * c.dt)
    tf = TfTree(c)
    expected: list[tuple[float, list[dict], dict, list[tuple[str, str]], np.ndarray]] = []
    path = tmp_path / "blocks.mcap"
    with LogWriter(path) as log:
        rec = BlockRecorder(c, log, block_seconds=0.05)  # blocks of 10 ticks, one partial
        state = c.initial_state()
        for k in range(ticks):
            t = k * c.dt
            cmd = c.step(state, scen.at_tick(k), t, report=False)
            assert not cmd.fallback
            rec.tick(t, state, scen.at_tick(k), cmd)
            reports = [dict(r.__dict__) for r in c.last_reports()]
            payload, _ = tick_metrics(c, cmd)
            ctx = c.last_context
            assert ctx is not None
            stack = ctx.kin.link_poses()
            rel = [
                np.linalg.inv(stack[p]) @ stack[q]
                for p, q in zip(tf._parent, tf._child, strict=True)
            ]
            # F_v under the torso (without a VKC: where the wrench acts), the object under the root
            rel.append(
                ctx.g_tv
                if ctx.g_tv is not None
                else np.linalg.inv(ctx.torso_pose()) @ ctx.vkc_world_pose()
            )
            rel.append(midpoint_frame(stack[tf._tips[0]], stack[tf._tips[1]]))
            expected.append((t, reports, payload, tf.frames[: len(rel)], np.array(rel)))
            state = c.integrate(state, cmd)
        rec.flush()
    reader = LogReader(path)
    cons = reader.messages("/constraints")
    mets = reader.messages("/metrics")
    tfs = reader.messages("/tf")
    js = reader.messages("/joint_states")
    assert len(cons) == len(mets) == len(tfs) == len(js) == ticks
    for (t, reports, payload, frames, rel), (tc, mc), (_, mm), (_, mt) in zip(
        expected, cons, mets, tfs, strict=True
    ):
        assert tc == pytest.approx(t)
        assert _close(mc["constraints"], reports), (mc["constraints"], reports)
        assert _close(mm, payload)
        got = mt["transforms"]
        assert [(f["parent_frame_id"], f["child_frame_id"]) for f in got] == frames
        for f, g in zip(got, rel, strict=True):
            tr, ro = f["translation"], f["rotation"]
            np.testing.assert_allclose([tr["x"], tr["y"], tr["z"]], g[:3, 3], atol=1e-12)
            quat = quaternion_from_rotation(*g[:3, :3].ravel().tolist())
            np.testing.assert_allclose([ro["x"], ro["y"], ro["z"], ro["w"]], quat, atol=1e-12)
    # the summary folded block by block equals a fold tick by tick
    for name, s in rec.stats.cons.items():
        per_tick = [next(r for r in reps if r["name"] == name) for _, reps, _, _, _ in expected]
        assert s.max_violation == pytest.approx(max(r["violation"] for r in per_tick), abs=1e-15)
        assert s.final_violation == pytest.approx(per_tick[-1]["violation"], abs=1e-15)
        assert s.max_slack_cost == pytest.approx(
            max(r["slack_cost"] for r in per_tick), rel=1e-12, abs=1e-18
        )


def test_link_poses_batch_equals_forward() -> None:
    model = RobotModel.from_urdf(ROOT / "robots/twoarm/twoarm.urdf", planar_base=True)
    q = np.random.default_rng(3).uniform(-3, 3, size=(20, model.nq))
    batch = link_poses_batch(model, q)
    for k in range(20):
        np.testing.assert_allclose(batch[k], model.forward(q[k]).link_poses(), atol=1e-13)


def test_quaternions_from_rotations_take_each_branch_like_the_scalar_form() -> None:
    rng = np.random.default_rng(5)
    rots = [exp_so3(rng.normal(size=3)) for _ in range(200)]
    rots += [exp_so3(np.pi * e) for e in np.eye(3)]  # half-turns: the x, y, z branches
    rots += [np.eye(3), exp_so3([0.0, 0.0, np.pi - 1e-9])]
    stack = np.array(rots)
    got = quaternions_from_rotations(stack)
    want = np.array([quaternion_from_rotation(*r.ravel().tolist()) for r in rots])
    np.testing.assert_allclose(got, want, atol=1e-15)
    assert np.all(got[:, 3] >= 0.0)


@pytest.mark.parametrize("axis", [None, 0, 1, 2])
def test_quaternions_of_a_one_branch_stack_are_the_masked_forms_bit_for_bit(
    axis: int | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A stack whose rotations all take one of Shepperd's branches (near the identity: w;
    near a half-turn about x, y or z: that axis) is computed through that branch alone: the
    same quaternions, bit for bit, as the masked form over all four."""
    import vkctask.model.lie as lie

    masked = lie._quaternions_masked
    calls: list[int] = []
    monkeypatch.setattr(lie, "_quaternions_masked", lambda m: calls.append(len(m)) or masked(m))
    rng = np.random.default_rng(8)
    turn = np.zeros(3) if axis is None else np.pi * np.eye(3)[axis]
    stack = np.array([exp_so3(turn + 0.2 * rng.normal(size=3)) for _ in range(60)])
    got = quaternions_from_rotations(stack)
    assert not calls  # one branch: computed alone
    assert got.tobytes() == masked(stack).tobytes()
    want = np.array([quaternion_from_rotation(*r.ravel().tolist()) for r in stack])
    np.testing.assert_allclose(got, want, atol=1e-15)
    other = np.eye(3) if axis is not None else exp_so3([np.pi, 0.0, 0.0])
    mixed = np.concatenate([stack, other[None]])  # two branches: the masked form
    assert quaternions_from_rotations(mixed).tobytes() == masked(mixed).tobytes()
    assert calls == [61]


def test_batch_metrics_equal_the_one_tick_metrics() -> None:
    rng = np.random.default_rng(6)
    j1 = rng.normal(size=(30, 6, 7))
    j2 = rng.normal(size=(30, 6, 7))
    j2[3, :, 5:] = 0.0  # singular second arm → 0
    j1[4, 0, 0] = np.nan  # → NaN
    got = dual_arm_manipulability_batch(j1, j2)
    want = [dual_arm_manipulability(a, b) for a, b in zip(j1, j2, strict=True)]
    # the batch goes through the Gram matrices (ε cond² apart from the SVD form: 1e-11 here)
    np.testing.assert_allclose(got, want, rtol=1e-10, equal_nan=True)
    assert got[3] == 0.0 and math.isnan(got[4])
    g1 = np.tile(np.eye(4), (10, 1, 1))
    g2 = np.tile(np.eye(4), (10, 1, 1))
    for k in range(10):
        g1[k, :3, :3], g1[k, :3, 3] = exp_so3(rng.normal(size=3)), rng.normal(size=3)
        g2[k, :3, :3], g2[k, :3, 3] = exp_so3(rng.normal(size=3)), rng.normal(size=3)
    ref = np.eye(4)
    ref[:3, :3], ref[:3, 3] = exp_so3([0.1, 0.2, 0.3]), [0.0, 0.3, 0.0]
    et, er = closed_loop_error_batch(g1, g2, ref)
    for k in range(10):
        a, b = closed_loop_error(g1[k], g2[k], ref)
        assert et[k] == pytest.approx(a, rel=1e-12) and er[k] == pytest.approx(b, rel=1e-12)
    with pytest.raises(VkcError):
        closed_loop_error_batch(g1, g2, np.eye(3))


_KILL_AT = """
import os, signal, sys
from vkctask.sim import run_spec
from vkctask.spec import load_spec
def progress(done, total):
    if done == 251:
        {action}
run_spec(load_spec(sys.argv[1]), log_path=sys.argv[2], duration=3.0, progress=progress,
         log_process=sys.argv[3] == "writer_process")
"""

WHERE = ["in_process", "writer_process"]


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL")
@pytest.mark.parametrize("where", WHERE)
def test_sigkill_loses_at_most_the_block_in_progress(tmp_path: Path, where: str) -> None:
    """At 200 Hz a block is 200 ticks; killed after tick 250, ticks 0–199 are on disk. Written
    in process, the file is left unfinished (the reader recovers it); a writer process
    finalizes it when the run's end of the pipe closes, with every part of a block handed
    over: ticks 0–249 (the part of 1.0–1.25 s went over as tick 250 started the next).
    """
    out = tmp_path / "killed.mcap"
    code = _KILL_AT.format(action="os.kill(os.getpid(), signal.SIGKILL)")
    proc = subprocess.run(
        [sys.executable, "-c", code, str(SPECS / "pr2_fig5.yaml"), str(out), where],
        capture_output=True,
        timeout=300,
    )
    assert proc.returncode == -9, proc.stderr.decode()
    if where == "in_process":
        log = LogReader(out)
        assert log.truncated
    else:
        log = wait_finalized(out)
        assert not log.truncated
    times = [t for t, _ in log.messages("/joint_states")]
    assert 200 <= len(times) <= 251
    if where == "writer_process":
        assert len(times) == 250 and times[-1] == pytest.approx(1.245)
    assert times == sorted(times) and times[199] == pytest.approx(0.995)
    assert len(log.messages("/tf")) == len(times)


@pytest.mark.parametrize("where", WHERE)
def test_ctrl_c_loses_nothing(tmp_path: Path, where: str) -> None:
    """Ctrl-C after tick 250: all 251 ticks, the block in progress included, are in the log."""
    from vkctask.sim.runner import RunInterrupted

    out = tmp_path / "interrupted.mcap"

    def progress(done: int, total: int) -> None:
        if done == 251:
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted):
        run_spec(
            load_spec(SPECS / "pr2_fig5.yaml"),
            log_path=out,
            duration=3.0,
            progress=progress,
            log_process=where == "writer_process",
        )
    log = LogReader(out)
    assert not log.truncated
    for topic in ("/joint_states", "/constraints", "/metrics", "/tf"):
        assert len(log.messages(topic)) == 251, topic


@pytest.mark.parametrize("spec_file", ["pr2_fig5.yaml", "twoarm_vkc.yaml"])
def test_the_per_tick_plan_keeps_the_numbers_of_the_full_read(spec_file: str) -> None:
    """After the first solved tick a row is read through the plan made once (static bounds'
    ranges copied once, the solver's right sides read in place and copied with the row): the
    same numbers as the full read of the same tick, and a kept row never changes afterwards.
    """
    from vkctask.sim.engines import make_engine

    spec = load_spec(SPECS / spec_file)
    c = Controller.from_spec(spec)
    engine = make_engine(spec, c)
    scenario = wrench_scenario(spec, c.dt, 0.3)
    rec = BlockRecorder(c, None, sink=lambda block: None)
    rec.raw_rows = False  # the per-tick path (the raw plan's rows: tests/sim/test_row_plan.py)
    state = engine.initial_state()
    kept = []
    for k in range(40):
        t = k * c.dt
        wrench = engine.sense(scenario.at_tick(k))
        cmd = c.step(state, wrench, t, report=False)
        rec.tick(t, state, wrench, cmd, engine.sample())
        assert not cmd.fallback
        row = rec._rows[-1]
        if k > 0:
            full = np.concatenate([row[: rec._base.width], *rec._solved_parts()])
            assert np.array_equal(row, full)
        kept.append((row, row.copy()))
        state = engine.advance(state, cmd, scenario.at_tick(k))
    assert all(np.array_equal(row, copy) for row, copy in kept)


def test_a_block_written_in_columns_is_the_block_written_tick_by_tick(tmp_path: Path) -> None:
    """``BlockRecorder.write`` hands runs of plain solved ticks to the file in one call
    (``LogWriter.write_encoded_columns``) and a fallback or degraded tick (with its ``/events``
    message) alone: the file is byte for byte the one of every tick written by itself, on
    blocks with fallbacks and degraded ticks at the start, in the middle and at the end.
    """
    from dataclasses import replace

    from vkctask.sim.blocks import KeptBlock

    spec = load_spec(SPECS / "twoarm_vkc.yaml")
    c = Controller.from_spec(spec)
    scenario = wrench_scenario(spec, c.dt, 0.5)
    blocks: list[KeptBlock] = []
    rec = BlockRecorder(c, None, sink=blocks.append, block_seconds=0.2)
    state = c.initial_state()
    for k in range(100):
        cmd = c.step(state, scenario.at_tick(k), k * c.dt, report=False)
        rec.tick(k * c.dt, state, scenario.at_tick(k), cmd)
        state = c.integrate(state, cmd)
    rec.flush()
    assert len(blocks) == 3 and all(b.solved is not None for b in blocks)
    assert all(b.rows.shape[1] > b.base_width for b in blocks)
    # as if the solver had failed (no solved row) or relaxed (a row, and an event) there
    fallback, degraded = {0, 7, 8, 33, 39, 40, 99}, {1, 9, 20, 21, 38, 79}
    mixed, tick = [], 0
    for b in blocks:
        rows, commands = b.rows.copy(), []
        for i, cmd in enumerate(b.commands):
            k = tick + i
            if k in fallback:
                cmd = cmd._replace(fallback=True, reason="stage qp2: infeasible")
                rows[i, b.base_width :] = 0.0
            elif k in degraded:
                cmd = cmd._replace(degraded=True, reason="relaxed")
            commands.append(cmd)
        tick += len(commands)
        mixed.append(replace(b, rows=rows, commands=commands))

    def tick_by_tick(log: LogWriter, times: object, columns: object) -> None:
        for i, t in enumerate(times):  # type: ignore[arg-type]
            log.write_encoded_tick(t, [(topic, data[i]) for topic, data in columns])  # type: ignore[attr-defined]

    files = []
    for columns in (True, False):
        path = tmp_path / f"{columns}.mcap"
        with LogWriter(path, chunk_size=4096) as log:
            if not columns:
                log.write_encoded_columns = lambda times, cols, log=log: tick_by_tick(  # type: ignore[method-assign]
                    log, times, cols
                )
            writer = BlockRecorder(Controller.from_spec(spec), log)
            for b in mixed:
                writer.write(b)
        files.append(path.read_bytes())
    assert files[0] == files[1]
    log = LogReader(tmp_path / "True.mcap")
    events = [m["kind"] for _, m in log.messages("/events")]
    assert events.count("fallback") == len(fallback) and events.count("degraded") == len(degraded)
    assert len(log.messages("/joint_states")) == 100
    assert len(log.messages("/tf")) == 100 - len(fallback)


def test_the_solver_topic_is_the_payload_of_each_tick() -> None:
    """``/solver`` of a block from the kept tuples (``LoggedCommand``): the JSON of each
    tick's ``solver_payload`` (its stages, times, fallback and reason), byte for byte, also
    for a tick that reports fewer stages, a NaN time and a reason with quotes and non-ASCII
    text.
    """
    import orjson

    from vkctask.controller import StageReport
    from vkctask.sim.blocks import logged_command
    from vkctask.sim.topics import solver_payload

    spec = load_spec(SPECS / "pr2_fig5.yaml")
    c = Controller.from_spec(spec)
    state = c.initial_state()
    scenario = wrench_scenario(spec, c.dt, 0.1)
    commands = []
    for k in range(12):
        cmd = c.step(state, scenario.at_tick(k), k * c.dt, report=False)
        commands.append(cmd)
        state = c.integrate(state, cmd)
    first = commands[3].stages[0]
    commands[3].stages = [first]  # stage 2 never ran
    commands[5].stages = [
        StageReport(s.name, False, "infeasible", 17, math.nan, s.total_time)
        for s in commands[5].stages
    ]
    commands[5].fallback, commands[5].reason = True, 'stage qp2: "infeasible" – ±∞'
    commands[7].reason = "relaxed"
    rec = BlockRecorder(c, None, sink=lambda block: None)
    got = rec._encode_solver([logged_command(cmd) for cmd in commands])
    want = [
        orjson.dumps(solver_payload(cmd), option=orjson.OPT_SERIALIZE_NUMPY) for cmd in commands
    ]
    assert got == want
    assert b"null" in got[5] and b'"iterations":17' in got[5]


@pytest.mark.parametrize("far", [False, True], ids=["near_anchor", "half_turns"])
def test_the_logged_chi_is_to_vectors_bit_for_bit(far: bool) -> None:
    """A block's χ (:meth:`BlockRecorder._chi_vectors`) is each tick's
    :meth:`VkcState.to_vector`, bit for bit: through the batch when every ball takes
    Shepperd's w branch (near its anchor), per rotation when some do not (half-turns).
    """
    from vkctask.model.vkc import VkcState

    spec = load_spec(SPECS / "pr2_fig5.yaml")
    c = Controller.from_spec(spec, engine="numpy")
    rec = BlockRecorder(c, None)
    s0 = c.initial_state().chi
    assert s0 is not None and rec._chi_balls == len(s0.rotations) >= 1
    rng = np.random.default_rng(11)
    states = []
    for k in range(60):
        axis = np.pi * np.eye(3)[k % 3] if far and k % 2 else np.zeros(3)
        rots = np.array([exp_so3(axis + 0.3 * rng.normal(size=3)) for _ in s0.rotations])
        states.append(VkcState(s0.positions + rng.normal(size=s0.positions.shape), rots))
    raw = np.array([np.concatenate([s.positions, s.rotations.reshape(-1)]) for s in states])
    got = rec._chi_vectors(raw)
    want = np.array([s.to_vector() for s in states])
    assert got.tobytes() == want.tobytes()
