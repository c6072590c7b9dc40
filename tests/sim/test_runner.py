"""The runner and its log: content, agreement with forward kinematics, determinism,
interruption (SIGINT and SIGKILL), expectations, --strict."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.sim.logwait import wait_finalized
from vkctask.errors import SolverError, SpecError
from vkctask.log import LogReader
from vkctask.model import RobotModel
from vkctask.sim import run_spec
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[2] / "specs"


def quat_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@pytest.fixture(scope="module")
def fig5_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    path = tmp_path_factory.mktemp("run") / "fig5.mcap"
    spec = load_spec(SPECS / "pr2_fig5.yaml")
    result = run_spec(spec, log_path=path, duration=0.5)
    return path, result


def test_log_has_every_topic_and_the_spec(fig5_log) -> None:
    path, result = fig5_log
    log = LogReader(path)
    topics = log.topics()
    for topic in (
        "/joint_states",
        "/vkc",
        "/wrench",
        "/command",
        "/constraints",
        "/metrics",
        "/solver",
        "/tf",
    ):
        assert topics[topic] == 100, topic
    assert log.schema_names()["/tf"] == "foxglove.FrameTransforms"
    meta = log.metadata["vkctask"]
    assert meta["spec_name"] == "pr2_fig5" and len(meta["spec_hash"]) == 64
    assert set(log.attachments) == {"spec.yaml", "robot.urdf"}
    assert not log.truncated
    assert result.summary.ticks == 100


def test_logged_states_are_the_simulated_states(fig5_log) -> None:
    """Integrating the logged velocities reproduces the next logged positions."""
    path, _ = fig5_log
    spec = load_spec(SPECS / "pr2_fig5.yaml")
    model = RobotModel.from_urdf(spec.urdf_path, planar_base=True, locked=dict(spec.robot.locked))
    msgs = LogReader(path).messages("/joint_states")
    for (_, a), (_, b) in itertools.pairwise(msgs):
        assert a["name"] == model.joint_names
        q_next = model.integrate(np.array(a["position"]), np.array(a["velocity"]), 1 / 200)
        np.testing.assert_allclose(q_next, b["position"], atol=1e-12)


def test_frame_transforms_agree_with_forward_kinematics(fig5_log) -> None:
    path, _ = fig5_log
    spec = load_spec(SPECS / "pr2_fig5.yaml")
    model = RobotModel.from_urdf(spec.urdf_path, planar_base=True, locked=dict(spec.robot.locked))
    log = LogReader(path)
    states = log.messages("/joint_states")
    tfs = log.messages("/tf")
    for k in (0, 37, 99):
        assert states[k][0] == tfs[k][0]
        q = np.array(states[k][1]["position"])
        rel = {}
        for tr in tfs[k][1]["transforms"]:
            g = np.eye(4)
            r = tr["rotation"]
            g[:3, :3] = quat_to_matrix(r["x"], r["y"], r["z"], r["w"])
            g[:3, 3] = [tr["translation"][a] for a in "xyz"]
            rel[tr["child_frame_id"]] = (tr["parent_frame_id"], g)
        for tip in ("r_gripper_tool_frame", "l_gripper_tool_frame", "base_footprint"):
            g, frame = np.eye(4), tip
            while frame != "world":
                parent, step = rel[frame]
                g = step @ g
                frame = parent
            np.testing.assert_allclose(g, model.fk(q, tip), atol=1e-9)


def _strip_timing(msg: dict) -> dict:
    out = dict(msg)
    out.pop("tick_time", None)
    if "stages" in out:
        out["stages"] = [
            {k: v for k, v in s.items() if k not in ("solve_time", "total_time")}
            for s in out["stages"]
        ]
    return out


def test_two_runs_give_identical_data(tmp_path: Path) -> None:
    spec = load_spec(
        SPECS / "twoarm_vkc.yaml",
        overrides=["simulation.wrench={type: noise, std: [1,1,1,0.2,0.2,0.2], seed: 5}"],
    )
    a = LogReader(run_spec(spec, log_path=tmp_path / "a.mcap", duration=0.5).log_path)
    b = LogReader(run_spec(spec, log_path=tmp_path / "b.mcap", duration=0.5).log_path)
    assert a.topics() == b.topics()
    for topic in a.topics():
        ma, mb = a.messages(topic), b.messages(topic)
        if topic == "/solver":
            ma = [(t, _strip_timing(m)) for t, m in ma]
            mb = [(t, _strip_timing(m)) for t, m in mb]
        assert ma == mb, topic


def test_expectations_pass_and_fail(tmp_path: Path) -> None:
    spec = load_spec(
        SPECS / "twoarm_vkc.yaml",
        overrides=[
            "expect=[{metric: fallbacks, max: 0}, {metric: closed_loop.translation_error.max, "
            "max: 1e-9}, {metric: constraint.closed_loop.violation.max, after: 0.2, max: 1}, "
            "{metric: dual_arm_manipulability.mean, after: 4, min: 0}]"
        ],
    )
    res = run_spec(spec, log_path=tmp_path / "e.mcap", duration=0.3)
    fallbacks, tight, windowed, late = res.expectations
    assert fallbacks.ok and windowed.status == "pass" and windowed.window.start == 0.2
    assert not tight.ok and "> max 1e-09" in tight.message
    assert late.status == "skipped"  # its window starts after this shortened run
    assert not res.ok


def test_an_unknown_metric_is_rejected_when_the_spec_is_loaded() -> None:
    with pytest.raises(SpecError) as info:
        load_spec(
            SPECS / "twoarm_vkc.yaml",
            overrides=["expect=[{metric: dual_arm_manipulabilty.mean, min: 0}]"],
        )
    (issue,) = info.value.issues
    assert issue.path == "expect[0].metric"
    assert "did you mean `dual_arm_manipulability`" in issue.message


INFEASIBLE = "controller.stages[1].constraints[0]={type: coordination, gain: 1.0}"


def test_strict_stops_at_the_first_solver_failure_and_keeps_the_log(tmp_path: Path) -> None:
    spec = load_spec(SPECS / "twoarm_vkc.yaml", overrides=[INFEASIBLE])
    with pytest.raises(SolverError, match="qp2"):
        run_spec(spec, log_path=tmp_path / "s.mcap", duration=1.0, strict=True)
    log = LogReader(tmp_path / "s.mcap")
    assert log.topics()["/events"] >= 1 and not log.truncated


def test_without_strict_failures_are_logged_and_the_run_goes_on(tmp_path: Path) -> None:
    spec = load_spec(SPECS / "twoarm_vkc.yaml", overrides=[INFEASIBLE])
    res = run_spec(spec, log_path=tmp_path / "f.mcap", duration=0.2)
    assert res.summary.fallbacks > 0 and res.summary.ticks == 40
    log = LogReader(tmp_path / "f.mcap")
    events = log.messages("/events")
    assert events and "qp2" in events[0][1]["message"]
    for _, m in log.messages("/joint_states"):
        assert np.all(np.isfinite(m["position"]))


def _cli(*args: str, env_extra: dict[str, str] | None = None) -> subprocess.Popen[bytes]:
    env = {**os.environ, "MPLBACKEND": "Agg", **(env_extra or {})}
    return subprocess.Popen(
        [sys.executable, "-m", "vkctask", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )


def _wait_for_growth(path: Path, proc: subprocess.Popen[bytes], size: int = 300_000) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size > size:
            return
        if proc.poll() is not None:
            raise AssertionError(proc.stderr.read().decode() if proc.stderr else "exited")
        time.sleep(0.05)
    raise AssertionError("the log never grew")


@pytest.mark.parametrize("log_process", ["0", "1"], ids=["in_process", "writer_process"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_an_interrupted_run_leaves_a_readable_log(
    tmp_path: Path, sig: signal.Signals, log_process: str
) -> None:
    """Ctrl-C: the run stops after the tick and the log is finalized with every tick. SIGKILL:
    written in process, the file is left unfinished (the reader recovers its blocks); a
    writer process (``VKC_LOG_PROCESS=1``) finalizes it with every block handed over.
    """
    out = tmp_path / "long.mcap"
    proc = _cli(
        "run",
        str(SPECS / "twoarm_vkc.yaml"),
        "-o",
        str(out),
        "-d",
        "600",
        "-q",
        env_extra={"VKC_LOG_PROCESS": log_process},
    )
    try:
        _wait_for_growth(out, proc)
        proc.send_signal(sig)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = LogReader(out)
    if sig == signal.SIGKILL and log_process == "1":
        log = wait_finalized(out)
    counts = log.topics()
    assert counts["/joint_states"] > 50
    if sig == signal.SIGINT:
        assert proc.returncode == 130
        assert b"log written to" in (proc.stderr.read() if proc.stderr else b"")
        assert not log.truncated
    else:
        assert proc.returncode == -signal.SIGKILL
        assert log.truncated == (log_process == "0")
    _t, last = log.messages("/joint_states")[-1]
    assert np.all(np.isfinite(last["position"]))


def test_cli_bad_wrench_file_is_a_clear_error(tmp_path: Path) -> None:
    spec_text = (
        (SPECS / "twoarm_vkc.yaml")
        .read_text()
        .replace("../robots/twoarm/twoarm.urdf", str(SPECS.parent / "robots/twoarm/twoarm.urdf"))
    )
    (tmp_path / "spec.yaml").write_text(spec_text)
    (tmp_path / "w.csv").write_text("0,0,0,0,0,0,0\n0.5,1,inf,0,0,0,0\n")
    proc = _cli(
        "run",
        str(tmp_path / "spec.yaml"),
        "-q",
        "-o",
        str(tmp_path / "x.mcap"),
        "--set",
        "simulation.wrench={type: csv, path: w.csv}",
    )
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1
    assert b"w.csv:2: NaN or infinite" in err and b"Traceback" not in err


def test_the_urdf_is_parsed_once_per_spec(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """load → checks → model → run → /tf tree: one parse of the URDF file, passed on."""
    import vkctask.urdf

    calls: list[object] = []
    original = vkctask.urdf._parse_xml  # every parse of a URDF document goes through it

    def counting(*args: object, **kwargs: object) -> object:
        calls.append(args)
        return original(*args, **kwargs)

    monkeypatch.setattr(vkctask.urdf, "_parse_xml", counting)
    spec = load_spec(SPECS / "pr2_fig5.yaml")
    assert len(calls) == 1
    run_spec(spec, log_path=tmp_path / "once.mcap", duration=0.02)
    assert len(calls) == 1
