"""The tick kept warm between joint states (vkctask.ros2.warm): when the next joint state is
due, and a rehearsal that leaves the server's controller exactly as it was."""

from __future__ import annotations

import numpy as np
import pytest

from tests.ros2.conftest import ROOT, require_dds
from vkctask.conventions import VKC_FRAME

FIG5 = ROOT / "specs" / "pr2_fig5.yaml"
P = 0.005


def _schedule(spin: float = 300e-6):
    from vkctask.ros2.warm import Schedule

    return Schedule(spin, lead=1e-3)


def test_due_is_the_next_grid_point_of_the_stamps_plus_the_usual_delay():
    s = _schedule()
    assert s.due(0.0) is None  # nothing arrived
    s.arrived(10.0004, 0.0)
    assert s.due(10.001) is None  # one joint state: no period yet
    for k, delay in enumerate([0.0004, 0.0005, 0.0004, 0.0006, 0.0004], start=1):
        s.arrived(10.0 + k * P + delay, k * P)
    # period: the stamps' 5 ms; delay: the median one (0.4 ms) after the last stamp (25 ms)
    assert s.period == pytest.approx(P)
    assert s.due(10.0262) == pytest.approx(10.0 + 6 * P + 0.0004)


def test_a_late_or_lost_joint_state_does_not_shift_or_stretch_the_grid():
    s = _schedule()
    for k in range(8):
        s.arrived(20.0 + k * P + 0.0004, k * P)
    s.arrived(20.0 + 8 * P + 0.0030, 8 * P)  # 2.6 ms later than usual
    assert s.due(20.0 + 8 * P + 0.0031) == pytest.approx(20.0 + 9 * P + 0.0004)
    s.arrived(20.0 + 11 * P + 0.0004, 11 * P)  # two lost in between
    assert s.period == pytest.approx(P)
    assert s.due(20.0 + 11 * P + 0.001) == pytest.approx(20.0 + 12 * P + 0.0004)


def test_due_moves_on_when_a_joint_state_does_not_come_and_gives_up_after_missed_periods():
    from vkctask.ros2.warm import MISSED

    s = _schedule(spin=300e-6)
    for k in range(6):
        s.arrived(30.0 + k * P, k * P)
    last = 30.0 + 5 * P
    assert s.due(last + P + 200e-6) == pytest.approx(last + P)  # within spin: still this one
    assert s.due(last + P + 400e-6) == pytest.approx(last + 2 * P)  # past it: the next
    assert s.due(last + MISSED * P + 400e-6) is None  # no rhythm left: sleep


def test_a_robot_slower_than_real_time_is_followed_on_the_wall_clock():
    s = _schedule()  # stamps 5 ms apart, arriving 10 ms apart (robot-sim at half speed)
    for k in range(10):
        s.arrived(50.0 + 2 * k * P + (0.002 if k == 6 else 0.0003), k * P)
    assert s.period == pytest.approx(2 * P)
    last = 50.0 + 18 * P + 0.0003
    assert s.due(last + 0.001) == pytest.approx(last + 2 * P)


def test_stamps_that_go_back_start_the_rhythm_over():
    s = _schedule()
    for k in range(5):
        s.arrived(60.0 + k * P, k * P)
    s.arrived(60.0 + 5 * P, 0.0)  # another robot, or a restarted clock
    assert s.due(60.0 + 5 * P + 0.001) is None
    s.arrived(60.0 + 6 * P, P)
    assert s.due(60.0 + 6 * P + 0.001) == pytest.approx(60.0 + 7 * P)


def test_the_lead_is_the_median_rehearsal_and_at_most_half_a_period():
    s = _schedule()  # lead 1 ms at start
    for k in range(4):
        s.arrived(40.0 + k * P, k * P)
    s.rehearsed(1.2e-3)
    s.rehearsed(9e-3)  # preempted: does not move it far
    assert s.lead == pytest.approx(1.2e-3)
    for _ in range(3):
        s.rehearsed(9e-3)
    assert s.lead == pytest.approx(0.5 * P)


def _ticks(spec, c, n: int):
    from vkctask.sim.scenario import wrench_scenario

    scen = wrench_scenario(spec, c.dt, n * c.dt)
    state, out = c.initial_state(), []
    for k in range(n):
        w = scen.at_tick(k)
        out.append((state, w))
        state = c.integrate(state, c.step(state, w, k * c.dt, report=False))
    return out


@pytest.fixture(scope="module")
def fig5():
    from vkctask.controller import Controller
    from vkctask.ros2.layout import command_layout
    from vkctask.spec import load_spec

    spec = load_spec(FIG5)
    c = Controller.from_spec(spec)
    return spec, command_layout(spec, c.robot), _ticks(spec, c, 40)


def test_rehearsals_between_the_steps_leave_every_command_bit_for_bit_as_it_was(fig5):
    """Each tick is rehearsed on the state about to be served and the previous tick's joint
    state (its CDR bytes): the served steps equal a controller's that never saw a rehearsal
    (the rehearsal decodes into its own vector and steps its own controller)."""
    require_dds()
    from vkctask.controller import Controller
    from vkctask.ros2.messages import Header, JointState, Time
    from vkctask.ros2.warm import Rehearsal

    spec, lay, ticks = fig5
    plain, served = Controller.from_spec(spec), Controller.from_spec(spec)
    r = Rehearsal(spec, lay)
    assert r.c is not served
    names = list(lay.measured)
    prev = ticks[0]
    for k, (state, w) in enumerate(ticks):
        want = plain.step(state, w, k * plain.dt, report=False)
        js = JointState(Header(Time(0, 0), ""), names, prev[0].q[lay.measured_index].tolist())
        raw = (VKC_FRAME, list(prev[1][:3]), list(prev[1][3:]))
        q_before = state.q.copy()
        assert r.run(bytes(js.serialize()), state, raw, k * plain.dt)
        np.testing.assert_array_equal(state.q, q_before)
        got = served.step(state, w, k * served.dt, report=False)
        assert not got.fallback
        np.testing.assert_array_equal(got.qdot, want.qdot)
        np.testing.assert_array_equal(got.chi_dot, want.chi_dot)
        prev = (state, w)
    assert np.any(ticks[-1][0].q != ticks[0][0].q)  # the rehearsed positions were others


def test_a_rehearsal_stops_between_its_parts_once_an_input_arrived(fig5):
    from vkctask.ros2.warm import Rehearsal

    spec, lay, ticks = fig5
    r = Rehearsal(spec, lay)
    state, w = ticks[3]
    raw = (VKC_FRAME, list(w[:3]), list(w[3:]))
    calls: list[int] = []

    def arrived_after(n: int):
        def arrived() -> bool:
            calls.append(1)
            return len(calls) > n

        return arrived

    stages = len(r.c.stages)
    assert stages >= 2
    for n in range(stages + 1):  # before the kinematics, before each stage
        calls.clear()
        assert not r.run(None, state, raw, 0.0, arrived_after(n))
        assert len(calls) == n + 1
    calls.clear()
    assert r.run(None, state, raw, 0.0, arrived_after(stages + 1))  # nothing came: all of it
    assert len(calls) == stages + 1
