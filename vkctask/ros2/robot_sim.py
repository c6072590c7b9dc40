"""``vkc robot-sim``: vkctask's kinematic simulation as a robot on the other side of DDS.

Every period ``dt`` (the spec's control rate, stretched by ``1 / real_time_factor`` of wall
time) it publishes what a ros2_control robot would: ``sensor_msgs/JointState`` (the controlled
joints, the locked and the held ones), ``nav_msgs/Odometry`` (planar base), and the spec's wrench
scenario as ``geometry_msgs/WrenchStamped`` in frame ``vkc`` (h_v at F_v). Messages are
stamped with simulated time ``k·dt``. It then integrates, over the period, the newest velocity
command received before the period's end, exactly as ``vkc run`` integrates a tick's command
(``q`` on its manifold); a command older than ``robot_io.timeout`` counts as zero, as on the
PR2. The base twist (base frame) is turned back into world rates with the heading the command
was computed at.

When every command arrives within its period, the trajectory is ``vkc run``'s; a command that
misses its period is applied one period late (``RobotSimStats.late`` counts those periods).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from vkctask.compiler.build import build_model, build_robot
from vkctask.conventions import VKC_FRAME
from vkctask.errors import VkcError
from vkctask.ros2.bus import Bus
from vkctask.ros2.layout import IoLayout, command_layout
from vkctask.ros2.messages import (
    Float64MultiArray,
    Header,
    JointState,
    Odometry,
    Point,
    Pose,
    PoseWithCovariance,
    Quaternion,
    Time,
    Twist,
    Vector3,
    Wrench,
    WrenchStamped,
)
from vkctask.sim.scenario import wrench_scenario
from vkctask.spec.models import Spec

if TYPE_CHECKING:
    from cyclonedds.sub import DataReader


@dataclass
class RobotSimStats:
    """What the simulated robot saw: periods, commands, and periods whose command was late."""

    ticks: int = 0
    commands: int = 0
    late: int = 0
    stale: int = 0
    malformed: int = 0


class RobotSim:
    """A simulated robot for one spec on one DDS participant (see the module docstring)."""

    def __init__(
        self,
        spec: Spec,
        bus: Bus,
        *,
        namespace: str = "",
        real_time_factor: float = 1.0,
    ) -> None:
        if not real_time_factor > 0:
            raise VkcError(f"real-time factor must be > 0, got {real_time_factor}")
        self.spec = spec
        self.bus = bus
        self.model = build_model(spec)
        robot, q0, _ = build_robot(spec, self.model)
        self.layout: IoLayout = command_layout(spec, robot, namespace)
        lay = self.layout
        self.q = q0.copy()
        self.dt = 1.0 / spec.controller.rate_hz
        self.period = self.dt / real_time_factor
        self.timeout = spec.robot_io.timeout
        self.stats = RobotSimStats()
        fixed = {**self.model.locked, **self.model.held}  # published at their positions
        self._names = [*lay.measured, *fixed]
        self._locked = [float(v) for v in fixed.values()]
        self._js = bus.writer(lay.topics["joint_states"], JointState)
        self._wrench = bus.writer(lay.topics["wrench"], WrenchStamped)
        self._odom = (
            bus.writer(lay.topics["odometry"], Odometry) if "odometry" in lay.topics else None
        )
        self._groups = [(g, bus.reader(g.topic, Float64MultiArray)) for g in lay.groups]
        self._base = (
            bus.reader(lay.topics["base_command"], Twist) if "base_command" in lay.topics else None
        )
        n = len(self._groups) + (1 if self._base is not None else 0)
        self._value: list[np.ndarray | None] = [None] * n  # newest command per topic
        self._at = np.full(n, -np.inf)  # its arrival (wall, monotonic)

    def _publish(self, k: int, wrench: np.ndarray) -> None:
        stamp = Time.from_seconds(k * self.dt)
        lay, q = self.layout, self.q
        if self._odom is not None:
            assert lay.base_index is not None
            x, y, th = (float(v) for v in q[lay.base_index])
            pose = Pose(Point(x, y, 0.0), Quaternion(0.0, 0.0, np.sin(th / 2), np.cos(th / 2)))
            self._odom.write(
                Odometry(Header(stamp, "odom"), "base_footprint", PoseWithCovariance(pose))
            )
        self._wrench.write(
            WrenchStamped(
                Header(stamp, VKC_FRAME),
                Wrench(Vector3(*map(float, wrench[:3])), Vector3(*map(float, wrench[3:]))),
            )
        )
        positions = [*q[lay.measured_index].tolist(), *self._locked]
        self._js.write(JointState(Header(stamp, ""), self._names, positions))

    def _collect(self, since: float) -> bool:
        """Take every command waiting; True if each topic got one after ``since``."""
        now = time.monotonic()
        for k, (group, reader) in enumerate(self._groups):
            for msg in reader.take(N=16):
                if not getattr(getattr(msg, "sample_info", None), "valid_data", False):
                    continue
                data = np.asarray(msg.data, dtype=float)
                if data.shape != (len(group.joints),) or not np.all(np.isfinite(data)):
                    self.stats.malformed += 1
                    continue
                self._value[k], self._at[k] = data, now
                self.stats.commands += 1
        if self._base is not None:
            for tw in self._base.take(N=16):
                if not getattr(getattr(tw, "sample_info", None), "valid_data", False):
                    continue
                v = np.array([tw.linear.x, tw.linear.y, tw.angular.z], dtype=float)
                if not np.all(np.isfinite(v)):
                    self.stats.malformed += 1
                    continue
                self._value[-1], self._at[-1] = v, now
        return bool(np.all(self._at > since))

    def _velocity(self, now: float) -> np.ndarray:
        lay = self.layout
        qdot = np.zeros(self.model.nq)
        fresh = now - self._at <= self.timeout * self.period / self.dt
        if not np.all(fresh):
            self.stats.stale += 1
        for k, (group, _) in enumerate(self._groups):
            value = self._value[k]
            if fresh[k] and value is not None:
                qdot[group.index] = value
        if self._base is not None and fresh[-1] and self._value[-1] is not None:
            assert lay.base_index is not None
            vx, vy, wz = self._value[-1]
            qdot[lay.base_index] = lay.world_rates(float(self.q[lay.base_index[2]]), vx, vy, wz)
        return qdot

    def wait_for_controller(self, timeout: float) -> bool:
        """Wait until every command topic has a publisher (at most ``timeout`` s), then let
        discovery settle; True if one was found on each.
        """
        readers: list[DataReader[Any]] = [r for _, r in self._groups]
        if self._base is not None:
            readers.append(self._base)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if all(r.get_subscription_matched_status().current_count > 0 for r in readers):
                time.sleep(0.3)  # the controller's readers match our writers meanwhile
                self._collect(time.monotonic())  # drop what came before the first period
                self._value = [None] * len(self._value)
                self._at[:] = -np.inf
                return True
            time.sleep(0.02)
        return False

    def run(
        self, stop: threading.Event | None = None, duration: float | None = None
    ) -> RobotSimStats:
        """Simulate ``duration`` seconds of simulated time (default: the spec's), or until
        ``stop`` is set.
        """
        stop = stop if stop is not None else threading.Event()
        duration = self.spec.simulation.duration if duration is None else duration
        n = round(duration / self.dt)
        scenario = wrench_scenario(self.spec, self.dt, duration)
        start = time.monotonic()
        for k in range(n):
            if stop.is_set():
                break
            published = time.monotonic()
            self._publish(k, scenario.at_tick(k))
            deadline = start + (k + 1) * self.period
            answered = False
            while True:  # the newest command before the period ends is the one applied
                answered = self._collect(published) or answered
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.bus.wait(left)
            if not answered:
                self.stats.late += 1
            qdot = self._velocity(time.monotonic())
            self.q = self.model.integrate(self.q, qdot, self.dt)
            self.stats.ticks += 1
        return self.stats
