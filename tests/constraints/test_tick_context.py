"""The tick context's per-tick quantities (computed once, from pinocchio) against the numpy
reference kinematics asked for the same thing by name, and their lifetime: a context stays
valid after later ticks overwrote the engine's shared data.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.constraints.conftest import controller, random_state
from vkctask.model.chain import manipulability_and_gradient
from vkctask.model.lie import adjoint

#: every test here runs on the native tick and on the numpy path
pytestmark = pytest.mark.usefixtures("kin_path")
SPECS = ["pr2_fig5", "twoarm_vkc"]
TOL = 1e-12


@pytest.mark.parametrize("name", SPECS)
@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=10, deadline=None)
def test_per_tick_quantities_equal_the_numpy_reference(name: str, seed: int) -> None:
    c = controller(name)
    state = random_state(c, np.random.default_rng(seed))
    ctx = c.context(state, np.zeros(6), 0.0)
    assert ctx.kin.model.engine == "pinocchio"
    ref = c.model.forward_reference(state.q)  # the numpy pass
    r = c.robot
    torso = r.torso
    np.testing.assert_allclose(ctx.torso_pose(), ref.pose(torso), rtol=0, atol=TOL)
    for k, arm in enumerate(r.arms):
        g = ref.relative_pose(arm.tip, torso)
        np.testing.assert_allclose(ctx.arm_pose(k), g, rtol=0, atol=TOL)
        jac = ref.jacobian(arm.tip, "spatial", arm.joints, torso)
        np.testing.assert_allclose(ctx.arm_jacobian(k), jac, rtol=0, atol=TOL)
        pt = ref.jacobian(arm.tip, "point", arm.joints, torso)
        np.testing.assert_allclose(ctx.arm_point_jacobian(k), pt, rtol=0, atol=TOL)
        # by name, the generic path answers with the same arrays
        assert ctx.jacobian(arm.tip, "point", arm.joints, torso) is ctx.arm_point_jacobian(k)
        assert ctx.relative_pose(arm.tip, torso) is ctx.arm_pose(k)
        gamma, grad = ctx.arm_manipulability(k)
        g_ref, d_ref = manipulability_and_gradient(jac, ref.jacobian_derivative(arm.handle))
        assert gamma == pytest.approx(g_ref, rel=1e-10)
        np.testing.assert_allclose(grad, d_ref, atol=1e-10 * max(1.0, np.abs(d_ref).max()))
    jb = ref.jacobian(torso, "spatial", r.base_joints, c.model.root)
    np.testing.assert_allclose(ctx.base_jacobian, jb, rtol=0, atol=TOL)
    assert ctx.jacobian(torso, "spatial", r.base_joints, c.model.root) is ctx.base_jacobian
    g12 = ref.relative_pose(r.arms[1].tip, r.arms[0].tip)
    np.testing.assert_allclose(ctx.relative_pose(r.arms[1].tip, r.arms[0].tip), g12, atol=TOL)
    if ctx.j_tv is not None:
        ext = np.hstack([jb, adjoint(ref.pose(torso)) @ ctx.j_tv])
        np.testing.assert_allclose(ctx.extended, ext, rtol=0, atol=TOL)
        np.testing.assert_allclose(ctx.vkc_in_base(), ext[:, len(r.base_joints) :], atol=TOL)


def test_a_context_stays_valid_after_later_ticks() -> None:
    """The engine's data is shared: a context whose quantities are first read after other
    ticks (the runner's reports, a test) still gives its own tick's numbers.
    """
    c = controller("pr2_fig5")
    rng = np.random.default_rng(7)
    s0, s1 = random_state(c, rng), random_state(c, rng)
    old = c.context(s0, np.zeros(6), 0.0)
    c.context(s1, np.zeros(6), 0.0).arm_pose(0)  # overwrites the shared pinocchio data
    fresh = c.context(s0, np.zeros(6), 0.0)
    np.testing.assert_array_equal(fresh.arm_pose(1), c.context(s0, np.zeros(6), 0.0).arm_pose(1))
    c.context(s1, np.zeros(6), 0.0).arm_pose(0)
    for k in range(2):
        np.testing.assert_allclose(old.arm_pose(k), fresh.arm_pose(k), rtol=0, atol=1e-15)
        np.testing.assert_allclose(old.arm_jacobian(k), fresh.arm_jacobian(k), atol=1e-15)
    r = c.robot
    np.testing.assert_allclose(
        old.relative_pose("base_footprint"), fresh.relative_pose("base_footprint"), atol=1e-15
    )
    np.testing.assert_allclose(
        old.relative_pose(r.arms[1].tip, r.arms[0].tip),
        fresh.relative_pose(r.arms[1].tip, r.arms[0].tip),
        atol=1e-15,
    )


@pytest.mark.parametrize("name", SPECS)
@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=10, deadline=None)
def test_every_chain_of_one_fold_equals_the_two_step_reference(name: str, seed: int) -> None:
    """The objectives' chains of Eq. (9) are folded together once per tick: each chain's
    (γ, ∇γ) equals the two-step reference on its own Jacobian (also for a chain that no
    objective registered, folded alone), and each objective's linear cost is −w ∇γ.
    """
    from vkctask.constraints.objectives import Manipulability
    from vkctask.model.chain import serial_jacobian_derivative

    c = controller(name)
    state = random_state(c, np.random.default_rng(seed))
    ctx = c.context(state, np.zeros(6), 0.0)
    r = c.robot
    registered = {key for key, _, _ in r.manip_plan.entries}
    objectives = [o for s in c.stages for o in s.objectives if isinstance(o, Manipulability)]
    assert objectives and {o._key for o in objectives} <= registered
    chains: dict[object, tuple[np.ndarray, np.ndarray | None]] = {
        k: (ctx.arm_jacobian(k), None) for k in (0, 1)
    }
    if ctx.j_tv is not None:
        groups = np.asarray(r.chain.groups)
        nb = r.base_index.size
        chains["vkc"] = (ctx.j_tv, groups)
        chains["extended"] = (ctx.extended, np.concatenate([np.arange(nb), nb + groups]))
    for key, (jac, groups) in chains.items():
        gamma, grad = ctx.manipulability(key)
        g_ref, d_ref = manipulability_and_gradient(jac, serial_jacobian_derivative(jac, groups))
        assert gamma == pytest.approx(g_ref, rel=1e-10), key
        np.testing.assert_allclose(grad, d_ref, atol=1e-10 * max(1.0, np.abs(d_ref).max()))
        assert ctx.manipulability(key)[1] is grad  # computed once per tick
    for obj in objectives:
        np.testing.assert_array_equal(
            obj.linear(ctx), -obj.weight * ctx.manipulability(obj._key)[1]
        )
