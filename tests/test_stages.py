"""Stages as data: layouts decide each stage's variables, and a later stage that solves the same
variables again has real priority below the earlier ones (freeze rows).

``pr2_refine`` (method ``vkc_refine``) solves the arms twice: stage 2 with the coordination (8)
and the closed loop (2)–(3), stage 3 with a secondary clearance task. Stage 3 must leave stage
2's task values exactly as stage 2 achieved them, and still do something."""

from __future__ import annotations

import numpy as np

from tests.constraints.conftest import controller
from vkctask.constraints.base import Constraint
from vkctask.layout import PRESETS


def _achieved(c: Constraint, u: np.ndarray) -> np.ndarray:
    return c.block.A @ u[c.support]


def test_presets_are_layouts_of_stages() -> None:
    assert [len(p.stages) for p in PRESETS.values()] == [2, 1, 3, 2, 1]
    refine = PRESETS["vkc_refine"]
    assert refine.refined(2) == ("arms",) and refine.decided_before(2) == ("base", "vkc")
    assert PRESETS["vkc"].refined(1) == () and PRESETS["vkc"].decided_before(1) == ("base", "vkc")


def test_only_the_refining_stage_has_freeze_rows() -> None:
    c = controller("pr2_refine")
    frozen = [[f.name for f in s.frozen] for s in c.stages]
    assert frozen == [[], [], ["coordination", "closed_loop"]]
    assert all(not s.frozen for s in controller("pr2_fig5").stages)


def test_a_later_stage_cannot_worsen_an_earlier_stages_task_values() -> None:
    c = controller("pr2_refine")
    state = c.initial_state()
    qp2, qp3 = c.stages[1], c.stages[2]
    arms = qp3.columns
    moved = 0.0
    for k in range(60):
        wrench = np.array([0.0, 2.0, 2.0, 1.0, 0.0, 0.0]) * np.sin(0.4 * np.pi * k * c.dt)
        ctx = c.context(state, wrench, k * c.dt)
        u = np.zeros(c.robot.nu)
        for stage in c.stages[:2]:
            assert stage.run(ctx, u).qp.ok
        after2 = {con.name: _achieved(con, u) for con in qp2.constraints}
        u2 = u[arms].copy()
        assert qp3.run(ctx, u).qp.ok
        for con in qp2.constraints:  # equality tasks of stage 2: the same achieved values
            np.testing.assert_allclose(_achieved(con, u), after2[con.name], atol=1e-7)
        moved = max(moved, float(np.abs(u[arms] - u2).max()))
        cmd = c.step(state, wrench, k * c.dt)
        np.testing.assert_array_equal(cmd.qdot, u[: c.model.nq])
        state = c.integrate(state, cmd)
    assert moved > 1e-3  # stage 3 changed the arms' velocities: the check above is not vacuous
