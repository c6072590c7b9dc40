"""The whole loop over real DDS on loopback: `vkc serve` and `vkc robot-sim` in two processes
reproduce `vkc run`; the watchdog zeroes the robot when it stops; SIGTERM stops serve with
exit 0; a NaN joint state is rejected; Ctrl-C of serve publishes zeros and leaves a readable
log."""

from __future__ import annotations

import json
import re
import signal
import time
from pathlib import Path

import numpy as np

from tests.ros2.conftest import HAVE_DDS, ROOT

FIG5 = ROOT / "specs" / "pr2_fig5.yaml"
TIMEOUT = 0.1  # robot_io.timeout of the shipped specs (the default)

if HAVE_DDS:
    from tests.ros2.listener import Listener
    from vkctask.ros2.bus import Bus
    from vkctask.ros2.messages import (
        Float64MultiArray,
        Header,
        JointState,
        Odometry,
        PoseWithCovariance,
        String,
        Time,
        Twist,
        Vector3,
        Wrench,
        WrenchStamped,
    )

RIGHT = "/right_arm_velocity_controller/commands"
LEFT = "/left_arm_velocity_controller/commands"


def _positions(path: Path, rate: float) -> dict[int, np.ndarray]:
    from vkctask.log import LogReader

    return {
        round(t * rate): np.asarray(m["position"], dtype=float)
        for t, m in LogReader(path).messages("/joint_states")
    }


def _stats(text: str) -> dict[str, int]:
    m = re.search(r"(\d+) periods, (\d+) commands, (\d+) late", text)
    assert m, text
    return {"periods": int(m[1]), "commands": int(m[2]), "late": int(m[3])}


def test_serve_and_robot_sim_reproduce_vkc_run_and_zero_when_the_robot_stops(
    tmp_path, dds_env, domain, procs
):
    from vkctask.sim.runner import run_spec
    from vkctask.spec import load_spec

    duration = 2.0
    run_spec(load_spec(FIG5), log_path=tmp_path / "run.mcap", duration=duration)
    bus = Bus(domain)
    listen = Listener(
        bus, {RIGHT: Float64MultiArray, LEFT: Float64MultiArray, "/joint_states": JointState}
    )
    try:
        d = str(domain)
        # with the tick rehearsed before each joint state: the trajectory must not change
        serve = procs.vkc(
            "serve", str(FIG5), "--domain", d, "--log", str(tmp_path / "serve.mcap"),
            "--duration", "120", "--prewarm", "--spin-us", "150", env=dds_env, cwd=tmp_path,
        )  # fmt: skip
        sim = procs.vkc(
            "robot-sim", str(FIG5), "--domain", d, "--duration", str(duration),
            "--real-time-factor", "0.5", "--wait", "60", env=dds_env, cwd=tmp_path,
        )  # fmt: skip
        sim_out, sim_err = sim.communicate(timeout=120)
        assert sim.returncode == 0, sim_err
        stats = _stats(sim_out)
        assert stats["periods"] == round(duration * 200)

        # The robot stopped publishing: serve zeroes every command within the timeout. Wait
        # for both arms' zeros: serve publishes the right arm's command first, and the
        # listener may hold it before the left arm's arrives.
        def zeroed() -> bool:
            js = listen.get("/joint_states")
            return bool(js) and all(
                any(t > js[-1][0] and not any(m.data) for t, m in listen.get(topic))
                for topic in (RIGHT, LEFT)
            )

        assert listen.wait_for(zeroed, timeout=5.0)
        last_state = listen.get("/joint_states")[-1][0]
        for topic in (RIGHT, LEFT):
            after = [(t, m) for t, m in listen.get(topic) if t > last_state]
            first_zero = next(t for t, m in after if not any(m.data))
            nonzero_late = [t for t, m in after if any(m.data) and t > first_zero]
            assert not nonzero_late, f"{topic}: a non-zero command after the zeros"
            delay = first_zero - last_state
            # timeout, plus at most one control period and scheduling on a shared machine
            assert delay <= TIMEOUT + 0.05, f"{topic}: zeros {delay:.3f} s after the last state"
            print(f"{topic}: zeros {delay:.3f} s after the last joint state")
        serve.send_signal(signal.SIGTERM)  # a service manager's stop: exit 0, log finalized
        out, err = serve.communicate(timeout=60)
        assert serve.returncode == 0, err
        assert "stopped (SIGTERM)" in out
        assert re.search(r"command latency .*: median \d+ µs, p99 \d+ µs over \d+ ticks", out)
        # the tick was rehearsed before joint states (robot-sim's 10 ms periods leave time)
        rehearsed = re.search(r"rehearsals: (\d+) before a joint state", out)
        assert rehearsed and int(rehearsed[1]) > 0, out
    finally:
        listen.close()
        bus.close()

    # Same trajectory as `vkc run`: serve logs the measured q at the robot's stamps k·dt.
    ran, served = _positions(tmp_path / "run.mcap", 200), _positions(tmp_path / "serve.mcap", 200)
    common = sorted(set(ran) & set(served))
    assert len(common) >= 0.5 * len(ran), (len(common), len(ran), out)
    dev = max(float(np.abs(ran[k] - served[k]).max()) for k in common)
    # The two loops are the same computation but for timing: a command that misses its period
    # is applied one period late (|q̇|·dt ≲ 1e-3 rad). Tolerance: 2e-3 rad per late period,
    # at least 2e-3 rad, against a motion of more than ten times that.
    motion = max(float(np.abs(ran[k] - ran[0]).max()) for k in common)
    assert motion > 0.02, motion
    tol = 2e-3 * max(stats["late"], 1)
    print(f"max |Δq| = {dev:.3g} over {len(common)} ticks, {stats['late']} late periods")
    assert dev <= tol, f"max |Δq| = {dev:.3g} with {stats['late']} late periods"

    # `vkc check` reads the session: every claim evaluated over its 2 s but those from 5 s on,
    # no baseline; Foxglove gets the scene topics of a run. (Verdicts near a bound may differ
    # from `vkc run`'s with late periods; test_session_log.py compares them without DDS.)
    from vkctask.expect import check_log
    from vkctask.log import LogReader

    result = check_log(tmp_path / "serve.mcap", load_spec(FIG5))
    assert result.baseline is None and any("not applicable" in n for n in result.notes)
    for o in result.outcomes:
        evaluated = o.window.start < duration
        assert (o.status != "skipped") == evaluated and (o.value is not None) == evaluated, o
    assert LogReader(tmp_path / "serve.mcap").has_topic("/robot_description")


def _robot_inputs(setup, nan_at: str | None = None):
    """A joint state, odometry and a wrench of the spec's initial pose, stamped now."""
    _spec, _robot, q0, lay = setup
    stamp = Time.from_seconds(time.time())
    names = list(lay.measured)
    positions = q0[lay.measured_index].tolist()
    if nan_at is not None:
        positions[names.index(nan_at)] = float("nan")
    js = JointState(Header(stamp, ""), names, positions)
    x, y, th = (float(v) for v in q0[lay.base_index])
    odom = Odometry(Header(stamp, "odom"), "base_footprint", PoseWithCovariance())
    odom.pose.pose.position.x, odom.pose.pose.position.y = x, y
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = np.sin(th / 2), np.cos(th / 2)
    wrench = WrenchStamped(Header(stamp, "vkc"), Wrench(Vector3(0.0, 2.0, 1.0), Vector3()))
    return js, odom, wrench


def test_nan_joint_state_is_rejected_and_ctrl_c_publishes_zeros(tmp_path, dds_env, domain, procs):
    from vkctask.compiler.build import build_model, build_robot
    from vkctask.log import LogReader
    from vkctask.ros2.layout import command_layout
    from vkctask.spec import load_spec

    spec = load_spec(FIG5)
    robot, q0, _ = build_robot(spec, build_model(spec))
    setup = (spec, robot, q0, command_layout(spec, robot))
    bus = Bus(domain)
    listen = Listener(
        bus,
        {
            RIGHT: Float64MultiArray,
            LEFT: Float64MultiArray,
            "/cmd_vel": Twist,
            "/vkc/status": String,
        },
    )
    w_js = bus.writer("/joint_states", JointState)
    w_odom = bus.writer("/odom", Odometry)
    w_wrench = bus.writer("/wrench", WrenchStamped)

    def publish(nan_at: str | None = None) -> float:
        js, odom, wrench = _robot_inputs(setup, nan_at)
        w_odom.write(odom)
        w_wrench.write(wrench)
        sent = time.monotonic()
        w_js.write(js)
        return sent

    def states() -> list[dict]:
        return [json.loads(m.data) for _, m in listen.get("/vkc/status")]

    log = tmp_path / "serve.mcap"
    serve = procs.vkc(
        "serve", str(FIG5), "--domain", str(domain), "--log", str(log), "--duration", "120",
        env=dds_env, cwd=tmp_path,
    )  # fmt: skip
    try:
        assert listen.wait_for(lambda: any(s["state"] == "waiting" for s in states()), 60)

        def running() -> bool:
            publish()
            time.sleep(0.01)
            return any(s["state"] == "running" for s in states())

        assert listen.wait_for(running, 30), states()
        for _ in range(20):
            publish()
            time.sleep(0.01)
        time.sleep(0.05)
        assert any(any(m.data) for _, m in listen.get(RIGHT)), "the wrench moves the arms"

        sent = publish(nan_at="r_elbow_flex_joint")
        assert listen.wait_for(lambda: any(s["state"] == "rejected" for s in states()), 5)
        rejected = next(s for s in states() if s["state"] == "rejected")
        assert "non-finite position of r_elbow_flex_joint" in rejected["message"]
        after = [m for t, m in listen.get(RIGHT) if t > sent]
        assert after and not any(after[0].data), "the NaN gives a zero command"
        assert all(not any(m.data) for m in after), "nothing but zeros until a good state"

        for _ in range(20):  # good states again: control resumes
            publish()
            time.sleep(0.01)
        time.sleep(0.05)
        assert any(any(m.data) for t, m in listen.get(RIGHT) if t > sent)

        for _ in range(5):
            publish()
            time.sleep(0.01)
        serve.send_signal(signal.SIGINT)
        stop = time.monotonic()
        _out, err = serve.communicate(timeout=60)
        assert serve.returncode == 130, err
        time.sleep(0.1)
        for topic in (RIGHT, LEFT):
            last_t, last = listen.get(topic)[-1]
            assert last_t > stop and not any(last.data), f"{topic}: last command is not zero"
        _, twist = listen.get("/cmd_vel")[-1]
        assert (twist.linear.x, twist.linear.y, twist.angular.z) == (0.0, 0.0, 0.0)
        assert states()[-1]["state"] == "stopped"
    finally:
        listen.close()
        bus.close()

    reader = LogReader(log)  # finalized: `vkc info` and `vkc plot` read it
    events = [m for _, m in reader.messages("/events")]
    kinds = [e["kind"] for e in events]
    assert "rejected" in kinds and kinds[-1] == "stopped", kinds
    logged = [m["position"] for _, m in reader.messages("/joint_states")]
    assert logged and all(None not in p for p in logged), "the NaN state never reached the log"
    assert not reader.truncated
