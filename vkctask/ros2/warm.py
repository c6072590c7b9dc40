"""Keeping ``vkc serve``'s tick warm between joint states: a rehearsal just before the next one
is due, and polling instead of sleeping while it comes.

At 200 Hz the loop is idle for most of each 5 ms period, and the step that follows a sleep
finds the interpreter's and the libraries' code out of the core's caches: measured in one
process (pr2_fig5, load ~1), a step takes 761 µs after a 4.5 ms sleep against 452 µs back to
back, and still 634-719 µs after a 5 ms busy spin, so it is not the core's idle state that
costs but what ran on the core meanwhile. A step of *another* controller of the same spec
just before recovers it (471 µs): the code is shared, the data are not, so the real
controller's state (the solvers' warm starts) is untouched and its commands are exactly
those it would compute without the rehearsal.

:class:`Rehearsal` is that other controller and the rest of the tick's path that has no side
effect (the joint state's decoding into a scratch vector, the wrench transform, the clamp,
the commands' encoding, no write), in parts, so that a joint state arriving meanwhile stops
it. :class:`Schedule` predicts when the next joint state arrives (the robot's stamps give
the period and the phase; medians, so a late or lost message does not shift it) and when a
rehearsal must start to end :data:`MARGIN` before then; the serve loop then polls the
readers (:func:`poll`, a few µs a check) instead of sleeping on the wait set until ``spin``
after the joint state is due: a thread's wake-up saved, and the rehearsal's work still in the
caches (measured in one process: a step 0.3 ms after a rehearsal 556 µs with the core polling
in between, 702 µs with it asleep, 747 µs without a rehearsal). The cost: one more step's CPU
per tick (0.3-1 ms measured at 200 Hz), a core busy while polling (``MARGIN + spin`` per
period), and a second controller built at start-up.
"""

from __future__ import annotations

import itertools
import math
import statistics
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from vkctask.controller import Controller, State
from vkctask.conventions import VKC_FRAME
from vkctask.ros2 import cdr
from vkctask.ros2.inputs import InputRejected, JointStateReader, wrench_at_vkc
from vkctask.ros2.layout import IoLayout
from vkctask.spec.models import Spec
from vkctask.types import FloatArray

#: Joint states the arrival prediction takes the medians of.
GAPS = 15
#: How long before the next joint state is due a rehearsal aims to end [s].
MARGIN = 300e-6
#: Periods without a joint state after which the loop stops predicting and sleeps.
MISSED = 4


class Rehearsal:
    """A tick of the serve loop without effects: a second controller of the spec steps on the
    last tick's inputs and the commands are encoded but not written (see the module doc).
    """

    def __init__(self, spec: Spec, layout: IoLayout) -> None:
        self.c = Controller.from_spec(spec)
        self.layout = layout
        self._reader = JointStateReader(layout)
        init = self.c.initial_state()
        self._q = init.q.copy()
        self._u = np.zeros(self.c.robot.nu)
        for _ in range(2):  # the first pays the first-call costs; the second sets the cost
            t0 = time.monotonic()
            self.run(None, init, (VKC_FRAME, [0.0] * 3, [0.0] * 3), 0.0)
            #: One rehearsal's duration at start-up (hot) [s].
            self.cost = time.monotonic() - t0

    def run(
        self,
        joint_state: bytes | None,
        state: State,
        raw_wrench: tuple[str, list[float], list[float]],
        t: float,
        arrived: Callable[[], bool] = lambda: False,
    ) -> bool:
        """Rehearse one tick on ``state`` (not changed), the last joint state's CDR bytes and
        the last wrench; False if it stopped early because ``arrived()`` turned true (checked
        between its parts, the longest of which is one stage's solve).
        """
        c, lay = self.c, self.layout
        q = self._q
        q[:] = state.q
        if joint_state is not None:
            try:
                view = cdr.joint_state_view(joint_state, self._reader.key)
                self._reader.read_view(view, q)
            except (cdr.Unsupported, InputRejected):
                pass
        frame, force, torque = raw_wrench
        chain, chi = c.chain, state.chi
        sensor = frame != VKC_FRAME and chain is not None and chi is not None
        g_tv = chain.pose(chi) if sensor and chain is not None and chi is not None else None
        try:
            wrench: FloatArray = wrench_at_vkc(
                c.model, q, c.robot.torso, g_tv, frame, force, torque
            )
        except InputRejected:
            wrench = np.zeros(6)
        # Controller.step's work (its kinematics, then each stage's load and solve in order),
        # in parts, so that a joint state arriving meanwhile waits for one part at most.
        if arrived():
            return False
        ctx = c.context(State(q, chi), wrench, t)
        u = self._u
        u[:] = 0.0
        for stage in c.stages:
            if arrived():
                return False
            stage.run(ctx, u)
        qdot = u[: c.model.nq]
        lay.clamp_ratio(q, qdot)
        for group in lay.groups:
            cdr.float64_multi_array(qdot[group.index])
        if lay.base_index is not None:
            cdr.twist(*lay.base_twist(q, qdot))
        return True


class Schedule:
    """When the next joint state is due, and what the loop does until then.

    A robot publishes its joint states on a grid, one every period of its clock. The stamps
    number the grid points (the stamp period: the median of the last stamp differences, so a
    lost message does not double it); the arrivals give the wall-clock period (the median of
    the last arrival gaps, each divided by the grid points it spans, so a simulated robot
    running slower than real time is followed too) and the phase (the median of where the last
    arrivals put the last grid point, so a late message does not shift the grid). The next
    joint state is due one wall period after that point.

    ``spin`` [s]: the loop polls from this long before the next joint state is due until this
    long after it (then it sleeps on the wait set again); a rehearsal starts :attr:`lead`
    before it is planned to end.
    """

    def __init__(self, spin: float, lead: float = 0.0) -> None:
        self.spin = spin
        self._seen: deque[tuple[float, float]] = deque(maxlen=GAPS + 1)  # (arrival, stamp)
        self._base: float | None = None  # when the last grid point's joint state arrives
        #: The wall-clock time between the robot's joint states [s] (None before two).
        self.period: float | None = None
        self.rehearsed_for: float | None = None  # the arrival the last rehearsal was for
        self._took: deque[float] = deque([lead], maxlen=GAPS)
        #: How long before its planned end a rehearsal starts: the median of the last ones'
        #: times from planned start (the wait set's wake-up included) to end [s], at most
        #: half a period (a rehearsal preempted for long does not push the next ones away).
        self.lead = lead

    def arrived(self, now: float, t: float) -> None:
        """A joint state stamped ``t`` (the session's time) was ticked on, woken with at
        ``now`` (the loop's monotonic clock); called after the tick's writes.
        """
        seen = self._seen
        if seen and t <= seen[-1][1]:  # not a later grid point: start the rhythm over
            seen.clear()
        seen.append((now, t))
        if len(seen) < 2:
            self._base = self.period = None
            return
        pairs = list(seen)
        stamp_period = statistics.median(b[1] - a[1] for a, b in itertools.pairwise(pairs))
        per_step = []
        for (a0, t0), (a1, t1) in itertools.pairwise(pairs):
            steps = round((t1 - t0) / stamp_period)
            if steps >= 1:
                per_step.append((a1 - a0) / steps)
        period = statistics.median(per_step)
        self.period = period
        self._base = statistics.median(
            a + round((t - tk) / stamp_period) * period for a, tk in pairs
        )

    def rehearsed(self, took: float) -> None:
        """A rehearsal ended ``took`` seconds after its planned start."""
        self._took.append(took)
        lead = statistics.median(self._took)
        self.lead = min(lead, 0.5 * self.period) if self.period is not None else lead

    def due(self, now: float) -> float | None:
        """When the next joint state is due on the monotonic clock: the first grid point not
        more than ``spin`` in the past; None before two joint states, or when none came for
        :data:`MISSED` periods (no rhythm to keep).
        """
        if self._base is None or self.period is None or self.period <= 0.0:
            return None
        k = max(1, math.ceil((now - self.spin - self._base) / self.period))
        if k > MISSED:
            return None
        return self._base + k * self.period


def poll(ready: object, until: float) -> bool:
    """Call ``ready()`` until it returns true (True) or the clock passes ``until`` (False)."""
    check = ready  # a bound method: one attribute lookup, not per iteration
    while True:
        if check():  # type: ignore[operator]
            return True
        if time.monotonic() >= until:
            return False
