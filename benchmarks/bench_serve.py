"""Latency of `vkc serve`: from a joint-state message to the command it produces, at 200 Hz.

    python benchmarks/bench_serve.py [--spec specs/pr2_fig5.yaml] [--messages 1000]

This process plays the robot: every 5 ms it publishes odometry, a wrench and a joint state of
a recorded trajectory of the spec (so each tick solves the QPs it would solve in `vkc run`),
and waits for the first message on the right arm's command topic. The latency is the time from
writing the joint state to taking that command, on one monotonic clock. Measured in one run,
over DDS on loopback only (the shipped configuration), each in its own process:

* **echo** — a node that answers each joint state at once with a zero array: DDS both ways,
  Python wake-ups, no control (the floor any bridge pays);
* **serve --no-log** — `vkc serve` without the session log;
* **serve** — `vkc serve` as shipped, logging the session (logging happens after publishing);
* **step** (in this process) — `Controller.step` alone on the same states.

Prints medians and p99 in µs and the ratios against echo (the machine is shared and noisy:
medians and ratios, not means). Goal: serve's median ≤ 1 ms.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vkctask.ros2.bus import LOOPBACK_CONFIG  # noqa: E402

RIGHT = "/right_arm_velocity_controller/commands"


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
    """``n`` states of the spec's own run: (q, wrench) per tick, and the step times."""
    from vkctask.controller import Controller
    from vkctask.sim.scenario import wrench_scenario
    from vkctask.spec import load_spec

    spec = load_spec(spec_path)
    c = Controller.from_spec(spec)
    scen = wrench_scenario(spec, c.dt, n * c.dt)
    state, out, steps = c.initial_state(), [], []
    for k in range(n):
        w = scen.at_tick(k)
        out.append((state.q.copy(), w))
        t0 = time.perf_counter()
        cmd = c.step(state, w, k * c.dt, report=False)
        steps.append(time.perf_counter() - t0)
        state = c.integrate(state, cmd)
    return spec, c, out, np.asarray(steps)


def drive(spec, controller, states, domain: int, period: float) -> np.ndarray:
    """Publish the states at ``1 / period`` Hz; the latency of each answered one [s]."""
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

    def publish(k: int, q: np.ndarray, w: np.ndarray) -> float:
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
        t = time.perf_counter()
        w_js.write(js)
        return t

    # Until the node answers (discovery, start-up), then drop what came before.
    deadline = time.monotonic() + 120
    k = 0
    while time.monotonic() < deadline:
        q, w = states[0]
        publish(k, q, w)
        k += 1
        bus.wait(period)
        if reader.take(N=16):
            break
    time.sleep(0.2)
    reader.take(N=16)
    lat = []
    start = time.perf_counter()
    for i, (q, w) in enumerate(states):
        sent = publish(k + i, q, w)
        end = start + (i + 1) * period
        got = None
        while got is None and time.perf_counter() < end:
            bus.wait(end - time.perf_counter())
            if reader.take(N=16):
                got = time.perf_counter()
        if got is not None:
            lat.append(got - sent)
        left = end - time.perf_counter()
        if left > 0:
            time.sleep(left)
    bus.close()
    return np.asarray(lat)


def measure(cmd: list[str], env: dict[str, str], run) -> np.ndarray:
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        return run()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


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
    spec, controller, states, steps = record(spec_path, args.messages)
    period = 1.0 / spec.controller.rate_hz
    env = dict(os.environ)
    py = sys.executable
    runs: dict[str, np.ndarray] = {}
    with tempfile.TemporaryDirectory() as tmp:
        modes = {
            "echo": [py, __file__, "--echo", "--domain", str(args.domain)],
            "serve --no-log": [
                py, "-m", "vkctask", "serve", str(spec_path), "--domain", str(args.domain),
                "--no-log", "-q",
            ],
            "serve": [
                py, "-m", "vkctask", "serve", str(spec_path), "--domain", str(args.domain),
                "--log", str(Path(tmp) / "serve.mcap"), "-q",
            ],
        }  # fmt: skip
        for label, cmd in modes.items():
            runs[label] = measure(
                cmd,
                env,
                lambda: drive(spec, controller, states, args.domain, period),
            )
    print(
        f"{spec.name}: {len(states)} joint states at {spec.controller.rate_hz:g} Hz over DDS "
        "(loopback); latency joint state → command"
    )
    base = float(np.median(runs["echo"])) if runs["echo"].size else float("nan")
    print(f"{'':18}{'answered':>10}{'median µs':>12}{'p99 µs':>10}{'× echo':>9}")
    for label, lat in runs.items():
        if not lat.size:
            print(f"{label:18}{0:>10}")
            continue
        med, p99 = float(np.median(lat)), float(np.percentile(lat, 99))
        print(f"{label:18}{lat.size:>10}{med * 1e6:>12.0f}{p99 * 1e6:>10.0f}{med / base:>9.2f}")
    print(
        f"{'step (in-process)':18}{steps.size:>10}{np.median(steps) * 1e6:>12.0f}"
        f"{np.percentile(steps, 99) * 1e6:>10.0f}{np.median(steps) / base:>9.2f}"
    )
    med = float(np.median(runs["serve"])) if runs["serve"].size else float("inf")
    verdict = "met" if med <= 1e-3 else "not met"
    print(f"goal: serve median ≤ 1000 µs: {verdict} ({med * 1e6:.0f} µs)")


if __name__ == "__main__":
    main()
