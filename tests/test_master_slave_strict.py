"""The strict reading of master-slave (Sec. III-C, Table III): stage 1 solves the base and the
master arm with the master chain (6); stage 2 solves the slave arm alone with the closed loop
(2)–(3), the master's velocities fixed (data on the right side, not variables)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.constraints.conftest import controller
from vkctask.errors import SpecError
from vkctask.layout import PRESETS
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[1] / "specs"
STRICT = "pr2_fig4_master_slave_strict"


def test_the_strict_layout_solves_the_master_then_the_slave() -> None:
    lay = PRESETS["master_slave_strict"]
    assert [s.variables for s in lay.stages] == [("base", "master"), ("slave",)]
    assert lay.decided_before(1) == ("base", "master") and lay.refined(1) == ()
    assert lay.admittance == "master" and not lay.uses_vkc


@pytest.mark.parametrize("master", ["right", "left"])
def test_stage_columns_follow_the_master_arm(master: str) -> None:
    slave = "left" if master == "right" else "right"
    c = controller(
        STRICT,
        f"controller.master={master}",
        f"controller.stages[0].objectives[1].chain={master}",
        f"controller.stages[1].objectives[1].chain={slave}",
    )
    r = c.robot
    m = r.arm(master)
    s = next(a for a in r.arms if a.name != master)
    qp1, qp2 = c.stages
    np.testing.assert_array_equal(np.sort(qp1.columns), np.sort(np.r_[r.base_index, m.index]))
    np.testing.assert_array_equal(qp2.columns, s.index)
    np.testing.assert_array_equal(np.sort(qp2.known), np.sort(np.r_[r.base_index, m.index]))


def test_the_slave_stage_keeps_the_masters_velocities_and_closes_the_loop() -> None:
    c = controller(STRICT)
    state = c.initial_state()
    qp1, qp2 = c.stages
    master, slave = qp1.columns, qp2.columns
    cl = next(con for con in qp2.constraints if con.kind == "closed_loop")
    moved = 0.0
    for k in range(40):
        wrench = np.full(6, 2.0) * np.sin(0.4 * np.pi * k * c.dt + np.arange(6) * 0.5)
        ctx = c.context(state, wrench, k * c.dt)
        u = np.zeros(c.robot.nu)
        assert qp1.run(ctx, u).qp.ok
        after1 = u[master].copy()
        assert not np.any(u[slave])  # stage 1 does not touch the slave
        res = qp2.run(ctx, u)
        assert res.qp.ok
        np.testing.assert_array_equal(u[master], after1)  # the master's velocities are fixed
        # the closed-loop rows (2)–(3) over both arms hold, with the master's part as data:
        # A [q̇1; q̇2] + ν = b, ν the stage's slack
        nu = res.qp.slacks[cl.name]
        np.testing.assert_allclose(cl.block.A @ u[cl.support] + nu, cl.block.b, atol=1e-8)
        # and the slave follows: its motion removes most of what the master's alone would break
        still = u.copy()
        still[slave] = 0.0
        broken = np.linalg.norm(cl.block.A @ still[cl.support] - cl.block.b)
        if broken > 1e-6:
            assert np.linalg.norm(nu) < 0.2 * broken
        moved = max(moved, float(np.abs(u[slave]).max()))
        cmd = c.step(state, wrench, k * c.dt)
        np.testing.assert_array_equal(cmd.qdot, u[: c.model.nq])
        state = c.integrate(state, cmd)
    assert moved > 1e-3  # the slave did move: the closed-loop check is not vacuous


def test_an_objective_on_the_other_arm_is_a_located_error() -> None:
    with pytest.raises(SpecError) as err:
        load_spec(
            SPECS / f"{STRICT}.yaml",
            overrides=["controller.stages[0].objectives[1].chain=left"],
        )
    text = str(err.value)
    assert "objectives" in text and "`right`" in text, text


def test_the_slave_stage_needs_the_closed_loop() -> None:
    with pytest.raises(SpecError) as err:
        load_spec(
            SPECS / f"{STRICT}.yaml",
            overrides=["controller.stages[1].constraints=[{type: joint_limits}]"],
        )
    assert "needs `closed_loop`" in str(err.value)
