"""Latency of `vkc serve`: from a joint-state message to the command it produces, at 200 Hz.

    python benchmarks/bench_serve.py [--spec specs/pr2_fig5.yaml] [--messages 1000]

This process plays the robot: on a 5 ms schedule it publishes odometry, a wrench and a joint
state of a recorded trajectory of the spec (so each tick solves the QPs it would solve in
`vkc run`), and waits for the first message on the right arm's command topic. One joint state
is outstanding at a time: the next is sent at the first slot after the answer (a late answer
skips slots and is counted), so every answer is matched to the joint state that caused it.
Over DDS on loopback only (the shipped configuration), each node in its own process:

* **echo** — a node that answers each joint state at once with a zero array: DDS both ways,
  Python wake-ups, no control (the floor any bridge pays);
* **serve --no-log** — `vkc serve` without the session log;
* **serve** — `vkc serve` as shipped, logging the session (logging happens after publishing);
* **serve --prewarm** — `vkc serve --no-log --prewarm --spin-us 150`: the tick rehearsed on a
  second controller before each joint state is due, and the readers polled around it
  instead of sleeping (`vkctask/ros2/warm.py`; what the two options buy against
  **serve --no-log**, measured in the same run);
* **step** (in-process) — `Controller.step` alone on the same states, back to back;
* **step paced** (in-process) — the same, one step per 5 ms period with the process asleep in
  between, as serve's steps are (a step after a sleep finds colder caches: on this shared
  machine it is measured slower than back to back);
* **decode** (in-process) — the inputs of one tick (joint state, odometry, wrench) from their
  CDR bytes: CycloneDDS's deserializer into messages and serve's path (`vkctask.ros2.cdr`:
  the joint state as a view, its names compared as bytes), interleaved, with their ratio;
* **encode** (in-process) — one tick's commands (two arms, the base): messages through
  CycloneDDS's serializer and serve's encoders, interleaved, with their ratio.

Columns, on one machine's clocks:

* **round trip** — writing the joint state → taking the command (monotonic clock);
* **to written** — writing the joint state → the command's DDS source timestamp, i.e. the
  inbound DDS leg plus the node's own work (wall clock, the same machine);
* **in → out** — serve's own count: waking with the joint state → every command written
  (serve's `command latency` line); the part of the issue's goal the bridge owns.

Prints medians and p99 in µs and the ratios against echo's round trip, measured in the same
run (the machine is shared and noisy: medians and ratios, not means). Goal: ≤ 1 ms median.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vkctask.ros2.bus import LOOPBACK_CONFIG  # noqa: E402

RIGHT = "/right_arm_velocity_controller/commands"
#: How long a joint state waits for its command before it counts as unanswered [s].
ANSWER_WAIT = 0.05


def echo(domain: int, seconds: float) -> None:
    """The baseline node: one zero array back for every joint state."""
    from vkctask.ros2.bus import Bus, take_latest
    from vkctask.ros2.messages import Float64MultiArray, JointState

    bus = Bus(domain)
    reader = bus.reader("/joint_states", JointState)
    writer = bus.writer(RIGHT, Float64MultiArray)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        bus.wait(0.05)
        if take_latest(reader) is not None:
            writer.write(Float64MultiArray(data=[0.0] * 7))
    bus.close()


def record(spec_path: Path, n: int):
    """``n`` states of the spec's own run: (q, wrench) per tick, and the step times (back to
    back, then paced at the control rate)."""
    from vkctask.controller import Controller
    from vkctask.sim.scenario import wrench_scenario
    from vkctask.spec import load_spec

    spec = load_spec(spec_path)
    c = Controller.from_spec(spec)
    scen = wrench_scenario(spec, c.dt, n * c.dt)
    state, out, ticks, steps = c.initial_state(), [], [], []
    for k in range(n):
        w = scen.at_tick(k)
        out.append((state.q.copy(), w))
        ticks.append((state, w))
        t0 = time.perf_counter()
        cmd = c.step(state, w, k * c.dt, report=False)
        steps.append(time.perf_counter() - t0)
        state = c.integrate(state, cmd)
    paced = []
    start = time.perf_counter()
    for k, (state, w) in enumerate(ticks):
        left = start + k * c.dt - time.perf_counter()
        if left > 0:
            time.sleep(left)
        t0 = time.perf_counter()
        c.step(state, w, k * c.dt, report=False)
        paced.append(time.perf_counter() - t0)
    return spec, c, out, np.asarray(steps), np.asarray(paced)


@dataclass
class Measured:
    """One node's answers: round trips and the inbound leg + work [s], late and lost ones."""

    round_trip: list[float] = field(default_factory=list)
    to_written: list[float] = field(default_factory=list)
    late: int = 0
    unanswered: int = 0
    in_out: tuple[float, float] | None = None  # serve's own (median, p99) [s]
    rehearsals: str = ""  # serve's count of its rehearsals


def drive(spec, controller, states, domain: int, period: float) -> Measured:
    """Publish the states on a ``1 / period`` Hz schedule, one outstanding at a time."""
    from vkctask.ros2.bus import Bus
    from vkctask.ros2.layout import command_layout
    from vkctask.ros2.messages import (
        Float64MultiArray,
        Header,
        JointState,
        Odometry,
        Time,
        Vector3,
        Wrench,
        WrenchStamped,
    )

    lay = command_layout(spec, controller.robot)
    bus = Bus(domain)
    w_js = bus.writer("/joint_states", JointState)
    w_odom = bus.writer("/odom", Odometry)
    w_wrench = bus.writer("/wrench", WrenchStamped)
    reader = bus.reader(RIGHT, Float64MultiArray, depth=16)
    names = list(lay.measured)

    def publish(k: int, q: np.ndarray, w: np.ndarray) -> tuple[float, int]:
        stamp = Time.from_seconds(k * period)
        if lay.base_index is not None:
            x, y, th = (float(v) for v in q[lay.base_index])
            od = Odometry(Header(stamp, "odom"), "base_footprint")
            od.pose.pose.position.x, od.pose.pose.position.y = x, y
            od.pose.pose.orientation.z = float(np.sin(th / 2))
            od.pose.pose.orientation.w = float(np.cos(th / 2))
            w_odom.write(od)
        force, torque = Vector3(*map(float, w[:3])), Vector3(*map(float, w[3:]))
        w_wrench.write(WrenchStamped(Header(stamp, "vkc"), Wrench(force, torque)))
        js = JointState(Header(stamp, ""), names, q[lay.measured_index].tolist())
        wall, t = time.time_ns(), time.perf_counter()
        w_js.write(js)
        return t, wall

    def answer(until: float) -> tuple[float, int] | None:
        """The first command taken before ``until``: (when, its source timestamp [ns])."""
        while time.perf_counter() < until:
            bus.wait(until - time.perf_counter())
            for s in reader.take(N=16):
                if getattr(getattr(s, "sample_info", None), "valid_data", False):
                    return time.perf_counter(), int(s.sample_info.source_timestamp)
        return None

    # Until the node answers (discovery, start-up), then drop what came before.
    deadline = time.monotonic() + 120
    k = 0
    while time.monotonic() < deadline:
        q, w = states[0]
        publish(k, q, w)
        k += 1
        if answer(time.perf_counter() + period) is not None:
            break
    time.sleep(0.05)
    reader.take(N=16)
    out = Measured()
    start = time.perf_counter()
    slot = 0
    while slot < len(states):
        left = start + slot * period - time.perf_counter()
        if left > 0:
            time.sleep(left)
        reader.take(N=16)  # nothing is outstanding: drop strays (none expected)
        sent, wall = publish(k + slot, *states[slot])
        got = answer(sent + ANSWER_WAIT)
        if got is None:
            out.unanswered += 1
            slot += 1
            continue
        taken, source_ns = got
        out.round_trip.append(taken - sent)
        out.to_written.append((source_ns - wall) * 1e-9)
        out.late += taken - sent > period
        slot = max(slot + 1, math.ceil((taken - start) / period))
    bus.close()
    return out


def decode_times(spec, controller, states, rounds: int = 2000) -> tuple[float, float]:
    """Median time to decode one tick's inputs [s]: CycloneDDS's deserializer into messages,
    serve's path (the joint state as a view against the known names, the wrench's and the
    odometry's numbers)."""
    from cyclonedds.idl import IdlStruct

    from vkctask.ros2 import cdr
    from vkctask.ros2.layout import command_layout
    from vkctask.ros2.messages import (
        Header,
        JointState,
        Odometry,
        Time,
        WrenchStamped,
        odometry_pose,
        wrench_fields,
    )

    lay = command_layout(spec, controller.robot)
    q, _ = states[0]
    js = JointState(Header(Time(1, 2), ""), list(lay.measured), q[lay.measured_index].tolist())
    js_b = js.serialize()
    od_b = Odometry(Header(Time(1, 2), "odom"), "base_footprint").serialize()
    wr_b = WrenchStamped(Header(Time(1, 2), "vkc")).serialize()
    key = cdr.joint_state_view(js_b).names_key
    library = IdlStruct.deserialize.__func__  # type: ignore[attr-defined]
    lib, fast = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        library(JointState, js_b)
        library(Odometry, od_b)
        library(WrenchStamped, wr_b)
        t1 = time.perf_counter()
        cdr.joint_state_view(js_b, key)
        odometry_pose(od_b)
        wrench_fields(wr_b)
        t2 = time.perf_counter()
        lib.append(t1 - t0)
        fast.append(t2 - t1)
    return float(np.median(lib)), float(np.median(fast))


def encode_times(spec, controller, states, rounds: int = 2000) -> tuple[float, float]:
    """Median time to encode one tick's commands [s]: messages through CycloneDDS's
    serializer, serve's encoders (``vkctask.ros2.cdr``)."""
    from vkctask.ros2 import cdr
    from vkctask.ros2.layout import command_layout
    from vkctask.ros2.messages import array_message, twist_message

    lay = command_layout(spec, controller.robot)
    q, w = states[0]
    qdot = controller.step(controller.initial_state(), w, 0.0, report=False).qdot
    base = lay.base_twist(q, qdot) if lay.base_index is not None else None
    lib, fast = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for g in lay.groups:
            array_message(qdot[g.index].tolist()).serialize()
        if base is not None:
            twist_message(*base).serialize()
        t1 = time.perf_counter()
        for g in lay.groups:
            cdr.float64_multi_array(qdot[g.index])
        if base is not None:
            cdr.twist(*base)
        t2 = time.perf_counter()
        lib.append(t1 - t0)
        fast.append(t2 - t1)
    return float(np.median(lib)), float(np.median(fast))


def measure(cmd: list[str], env: dict[str, str], run) -> Measured:
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        got = run()
    finally:
        proc.terminate()
        try:
            stdout, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            stdout, _ = proc.communicate()
    m = re.search(r"command latency .*?: median (\d+) µs, p99 (\d+) µs", stdout or "")
    if m:
        got.in_out = (int(m[1]) * 1e-6, int(m[2]) * 1e-6)
    m = re.search(r"rehearsals: (.*)", stdout or "")
    if m:
        got.rehearsals = m[1]
    return got


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "pr2_fig5.yaml"))
    ap.add_argument("--messages", type=int, default=1000)
    ap.add_argument("--domain", type=int, default=200 + os.getpid() % 30)
    ap.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    os.environ.setdefault("CYCLONEDDS_URI", LOOPBACK_CONFIG.as_uri())
    if args.echo:
        echo(args.domain, 600)
        return
    spec_path = Path(args.spec)
    spec, controller, states, steps, paced = record(spec_path, args.messages)
    period = 1.0 / spec.controller.rate_hz
    env = dict(os.environ)
    py = sys.executable
    runs: dict[str, Measured] = {}
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        modes = {
            "echo": [py, __file__, "--echo", "--domain", str(args.domain)],
            "serve --no-log": [
                py, "-m", "vkctask", "serve", str(spec_path), "--domain", str(args.domain),
                "--no-log",
            ],
            "serve": [
                py, "-m", "vkctask", "serve", str(spec_path), "--domain", str(args.domain),
                "--log", str(Path(tmp) / "serve.mcap"),
            ],
            "serve --prewarm": [
                py, "-m", "vkctask", "serve", str(spec_path), "--domain", str(args.domain),
                "--no-log", "--prewarm", "--spin-us", "150",
            ],
        }  # fmt: skip
        for label, cmd in modes.items():
            runs[label] = measure(
                cmd,
                env,
                lambda: drive(spec, controller, states, args.domain, period),
            )
    load_after = os.getloadavg()
    print(
        f"{spec.name}: {len(states)} joint-state slots at {spec.controller.rate_hz:g} Hz over "
        f"DDS (loopback), one outstanding; load average {load[0]:.2f} before, "
        f"{load_after[0]:.2f} after"
    )
    echo_rt = runs["echo"].round_trip
    base = float(np.median(echo_rt)) if echo_rt else float("nan")

    def us(x: float) -> str:
        return f"{x * 1e6:.0f}"

    head = ("", "answered", "late", "lost", "round trip", "p99", "× echo", "to written",
            "in → out", "p99")  # fmt: skip
    print(f"{head[0]:18}" + "".join(f"{h:>11}" for h in head[1:]))
    for label, m in runs.items():
        rt = np.asarray(m.round_trip)
        if not rt.size:
            print(f"{label:18}{0:>11}{m.late:>11}{m.unanswered:>11}")
            continue
        med = float(np.median(rt))
        cells = [
            str(rt.size), str(m.late), str(m.unanswered), us(med), us(float(np.percentile(rt, 99))),
            f"{med / base:.2f}", us(float(np.median(m.to_written))),
            us(m.in_out[0]) if m.in_out else "–", us(m.in_out[1]) if m.in_out else "–",
        ]  # fmt: skip
        print(f"{label:18}" + "".join(f"{c:>11}" for c in cells))
    for label, times in (("step (in-process)", steps), ("step paced", paced)):
        sm, s99 = float(np.median(times)), float(np.percentile(times, 99))
        cells = [str(times.size), "", "", us(sm), us(s99), f"{sm / base:.2f}", "", "", ""]
        print(f"{label:18}" + "".join(f"{c:>11}" for c in cells))
    for label, m in runs.items():
        if m.rehearsals:
            print(f"{label}: rehearsals: {m.rehearsals}")
    lib, fast = decode_times(spec, controller, states)
    print(
        f"decode one tick's inputs (in-process): CycloneDDS {us(lib)} µs, serve's "
        f"{us(fast)} µs ({lib / fast:.1f}× faster)"
    )
    lib, fast = encode_times(spec, controller, states)
    print(
        f"encode one tick's commands (in-process): CycloneDDS {us(lib)} µs, serve's "
        f"{us(fast)} µs ({lib / fast:.1f}× faster)"
    )
    serve = runs["serve"]
    med = float(np.median(serve.round_trip)) if serve.round_trip else float("inf")
    print(
        f"goal ≤ 1000 µs median: round trip {'met' if med <= 1e-3 else 'not met'} "
        f"({us(med)} µs)"
        + (
            f"; serve's in → out {'met' if serve.in_out[0] <= 1e-3 else 'not met'} "
            f"({us(serve.in_out[0])} µs)"
            if serve.in_out
            else ""
        )
    )


if __name__ == "__main__":
    main()
