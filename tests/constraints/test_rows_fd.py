"""Every constraint row and objective gradient against central finite differences.

A formula copied from the paper is not evidence; the finite difference is. For each kind we
perturb one coordinate of ``u`` (a joint, or one VKC velocity coordinate integrated on SO(3))
and compare the change of the task function with the constraint's ``A`` column.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.constraints.conftest import (
    H,
    controller,
    coordination_targets,
    q_fd,
    random_state,
    twist_fd,
)
from vkctask import native
from vkctask.constraints import obstacle as obstacle_mod
from vkctask.constraints import rows_native
from vkctask.constraints.admittance import Admittance
from vkctask.constraints.closed_loop import SATURATION_FRACTION, ClosedLoop, closed_loop_error
from vkctask.constraints.coordination import Coordination
from vkctask.constraints.height import Height
from vkctask.constraints.objectives import Manipulability
from vkctask.constraints.obstacle import Obstacle, ObstacleAvoidance
from vkctask.controller import Controller, State
from vkctask.model.chain import manipulability_and_gradient, serial_jacobian_derivative
from vkctask.model.lie import adjoint, exp_se3

#: every test here runs on the native tick and on the numpy path
pytestmark = pytest.mark.usefixtures("kin_path")
SPECS = ["pr2_fig5", "twoarm_vkc"]
#: twoarm with each tool frame on its finger, whose joint mimics the wrist: arms with a mimic
#: joint (the tick context has no side-by-side arm Jacobian then; the kernels join the two)
MIMIC = ("robot.arms[0].tip=right_finger", "robot.arms[1].tip=left_finger")
#: the kinds over both arms, also on arms with a mimic joint
ARM_CASES = [("pr2_fig5",), ("twoarm_vkc",), ("twoarm_vkc", *MIMIC)]


def case_id(case: tuple[str, ...]) -> str:
    return case[0] + ("+mimic" if len(case) > 1 else "")


seeds = st.integers(0, 2**32 - 1)


@pytest.fixture(scope="module", autouse=True, params=["native", "numpy"])
def fill_path(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    """Every test here on both fills of each kind: the native kernels (``rows.c``, what
    ``evaluate`` runs when they are available) and the numpy fills (``native.numpy_path("rows")``).
    """
    if request.param == "numpy":
        with native.numpy_path("rows"):
            yield request.param
        return
    if rows_native.library() is None:
        pytest.skip("the rows kernel is not available here (CI requires it)")
    yield request.param


def find(c: Controller, cls: type) -> list:
    return [k for s in c.stages for k in s.constraints if isinstance(k, cls)]


def ctx_at(c: Controller, state: State, t: float = 0.3):
    return c.context(state, np.array([1.0, -2.0, 0.5, 0.3, -0.2, 0.1]), t)


def chi_fd(c: Controller, state: State, k: int, f):
    """Central difference of ``f(State)`` along VKC velocity coordinate ``k``."""
    assert c.chain is not None
    e = np.zeros(c.chain.nv)
    e[k] = 1.0
    plus = State(state.q, c.chain.integrate(state.chi, e, H))
    minus = State(state.q, c.chain.integrate(state.chi, -e, H))
    return (np.asarray(f(plus)) - np.asarray(f(minus))) / (2 * H)


@pytest.mark.parametrize("case", ARM_CASES, ids=case_id)
@given(seed=seeds)
@settings(max_examples=15, deadline=None)
def test_closed_loop_rows_are_the_derivative_of_the_error(case: tuple[str, ...], seed: int) -> None:
    c = controller(*case)
    state = random_state(c, np.random.default_rng(seed))
    (cl,) = find(c, ClosedLoop)
    ctx = ctx_at(c, state)
    cl_A, cl_b = cl.evaluate(ctx)
    r = c.robot
    a1, a2 = r.arms

    def err(q: np.ndarray) -> np.ndarray:
        kin = c.model.forward(q)
        dt, eps, _ = closed_loop_error(
            kin.relative_pose(a1.tip, r.torso),
            kin.relative_pose(a2.tip, r.torso),
            c.grasp.relative,
        )
        return np.concatenate([dt, eps])

    for j in np.concatenate([a1.index, a2.index]):
        np.testing.assert_allclose(cl_A[:, j], q_fd(err, state.q, int(j)), atol=1e-6)
    # The right side: the feedback -k [Δt; ε] of (2)-(3), scaled by s ∈ (0, 1] so that the
    # least-norm joint motion achieving it stays within the limits' share (saturation).
    feedback = -cl.gain * err(state.q)
    s = cl.last_scale
    assert 0.0 < s <= 1.0
    np.testing.assert_allclose(cl_b, s * feedback, atol=1e-12)
    support = np.concatenate([a1.index, a2.index])
    a = cl_A[:, support]
    gram = a @ a.T
    qstar = a.T @ np.linalg.solve(gram, cl_b)
    share = SATURATION_FRACTION * c.model.velocity_limit[support]
    need = float(np.max(np.abs(qstar) / share))
    # This check's own solve is accurate to ~ε κ(a aᵀ): near a singular pose (twoarm_vkc,
    # seed 8400: κ = 1.6e11) it is off by ~4e-7 on either path, so its tolerance follows κ.
    tol = min(1e-3, max(1e-9, 64 * np.finfo(float).eps * np.linalg.cond(gram)))
    assert need <= 1.0 + tol
    if s < 1.0:  # saturated: exactly at the share on the binding joint, not below it
        assert need == pytest.approx(1.0, rel=tol)
    cl.saturate = False  # without saturation, the paper's right side exactly
    try:
        np.testing.assert_allclose(cl.evaluate(ctx_at(c, state))[1], feedback, atol=1e-12)
    finally:
        cl.saturate = True


@pytest.mark.parametrize("name", SPECS)
@given(seed=seeds)
@settings(max_examples=15, deadline=None)
def test_admittance_rows_are_the_twist_of_the_virtual_end_effector(name: str, seed: int) -> None:
    """Eq. (7): C [q̇s; χ̇] is the spatial velocity of F_v in the base frame."""
    c = controller(name)
    state = random_state(c, np.random.default_rng(seed))
    (adm,) = find(c, Admittance)
    adm_A, adm_b = adm.evaluate(ctx_at(c, state))
    r = c.robot

    def g_bv(s: State) -> np.ndarray:
        assert c.chain is not None and s.chi is not None
        return c.model.forward(s.q).pose(r.torso) @ c.chain.pose(s.chi)

    for j in r.base_index:

        def path(h: float, j: int = int(j)) -> np.ndarray:
            q = state.q.copy()
            q[j] += h
            return g_bv(State(q, state.chi))

        np.testing.assert_allclose(adm_A[:, j], twist_fd(path), atol=1e-6)
    assert c.chain is not None
    for k, col in enumerate(r.vkc_index):

        def vpath(h: float, k: int = k) -> np.ndarray:
            e = np.zeros(c.chain.nv)  # type: ignore[union-attr]
            e[k] = 1.0
            return g_bv(State(state.q, c.chain.integrate(state.chi, e, h)))  # type: ignore[union-attr,arg-type]

        np.testing.assert_allclose(adm_A[:, col], twist_fd(vpath), atol=1e-6)
    # The right side is Eq. (4): Ad_{g_bv} D⁻¹ h_v.
    w = np.array([1.0, -2.0, 0.5, 0.3, -0.2, 0.1])
    np.testing.assert_allclose(adm_b, adjoint(g_bv(state)) @ (w / adm.damping), atol=1e-12)


@pytest.mark.parametrize("case", ARM_CASES, ids=case_id)
@given(seed=seeds)
@settings(max_examples=10, deadline=None)
def test_coordination_rows_match_arm_and_vkc_twists(case: tuple[str, ...], seed: int) -> None:
    """Eq. (8): arm columns are J^t_te_i (twist of the tool in F_t), VKC columns −J^t_tv."""
    c = controller(*case)
    state = random_state(c, np.random.default_rng(seed))
    (co,) = find(c, Coordination)
    co_A, _ = co.evaluate(ctx_at(c, state))
    r = c.robot
    for k, arm in enumerate(r.arms):
        rows = slice(6 * k, 6 * k + 6)
        for j in arm.index:

            def path(h: float, j: int = int(j), arm=arm) -> np.ndarray:
                q = state.q.copy()
                q[j] += h
                return c.model.forward(q).relative_pose(arm.tip, r.torso)

            np.testing.assert_allclose(co_A[rows, j], twist_fd(path), atol=1e-6)
        assert c.chain is not None
        for kk, col in enumerate(r.vkc_index):

            def vpath(h: float, kk: int = kk) -> np.ndarray:
                e = np.zeros(c.chain.nv)  # type: ignore[union-attr]
                e[kk] = 1.0
                return c.chain.pose(c.chain.integrate(state.chi, e, h))  # type: ignore[union-attr,arg-type]

            np.testing.assert_allclose(co_A[rows, col], -twist_fd(vpath), atol=1e-6)


@pytest.mark.parametrize("name", ["pr2_fig4_master_slave", "pr2_naive"])
@given(seed=seeds)
@settings(max_examples=10, deadline=None)
def test_admittance_rows_through_the_arms_are_each_tools_twist(name: str, seed: int) -> None:
    """Eqs. (6) (master-slave: the master arm) and (5) (naive: both arms): per arm, the rows
    ``B_k`` over (q̇s, q̇_k) are the spatial velocity of tool frame k in the root frame, zero
    on the other columns, and the right side is Eq. (4)'s twist of F_v, which rides on tool
    frame 1 without a VKC (``g_bv = g_{b,e1} g_{e1,v}``)."""
    c = controller(name)
    state = random_state(c, np.random.default_rng(seed))
    (adm,) = find(c, Admittance)
    adm_A, adm_b = adm.evaluate(ctx_at(c, state))
    r = c.robot
    assert c.chain is None and len(adm._arms) == (2 if name == "pr2_naive" else 1)
    for k, arm in enumerate(adm._arms):
        rows = slice(6 * k, 6 * k + 6)
        cols = np.concatenate([r.base_index, arm.index])
        for j in cols:

            def path(h: float, j: int = int(j), tip: str = arm.tip) -> np.ndarray:
                q = state.q.copy()
                q[j] += h
                return c.model.forward(q).pose(tip)

            np.testing.assert_allclose(adm_A[rows, j], twist_fd(path), atol=1e-6)
        others = np.setdiff1d(np.arange(r.nu), cols)
        assert not adm_A[rows][:, others].any()
    g_bv = c.model.forward(state.q).pose(r.arms[0].tip) @ r.g_e1v
    w = np.array([1.0, -2.0, 0.5, 0.3, -0.2, 0.1])
    v = adjoint(g_bv) @ (w / adm.damping)
    np.testing.assert_allclose(adm_b, np.tile(v, len(adm._arms)), atol=1e-12)


#: rotation angles of the coordination error drawn below: the log's series near 0, its
#: general branch, and its symmetric-part branch within 1e-4 of π
ANGLES = [0.0, 1e-9, 1e-5, 0.7, 2.5, np.pi - 1e-3, np.pi - 1e-5, np.pi]


@pytest.mark.parametrize("angle", ANGLES)
@given(seed=seeds)
@settings(max_examples=5, deadline=None)
def test_coordination_right_side_carries_each_tool_to_its_target(angle: float, seed: int) -> None:
    """With a gain ``k > 0`` Eq. (8)'s right side is ``k ξ_i`` per arm (docs/math.md's
    departure), ``ξ_i`` the error twist with ``exp(ξ̂_i) g_{t,e_i} = g*_i = g_tv g_{v,e_i}(0)``:
    checked through the exponential (not the log the fill takes), for target offsets whose
    error rotates the tool by ``angle``."""
    c = controller("pr2_fig4_vkc")
    (co,) = find(c, Coordination)
    assert co.gain > 0
    rng = np.random.default_rng(seed)
    state = random_state(c, rng)
    ctx = ctx_at(c, state)
    held = co.offsets
    stars, co.offsets = coordination_targets(ctx, angle, rng)
    try:
        _, b = co.evaluate(ctx)
    finally:
        co.offsets = held
    for k in range(2):
        err = b[6 * k : 6 * k + 6] / co.gain
        assert np.linalg.norm(err[3:]) <= np.pi + 1e-12
        np.testing.assert_allclose(exp_se3(err) @ ctx.arm_pose(k), stars[k], atol=1e-9)


def test_coordination_gain_reduces_the_pose_error() -> None:
    """With k > 0, moving the arms by the rows' solution shrinks the tool/VKC pose error."""
    c = controller("pr2_fig5", "controller.stages[1].constraints[0].gain=2.0")
    state = random_state(c, np.random.default_rng(3))
    (co,) = find(c, Coordination)
    ctx = ctx_at(c, state)
    co_A, co_b = co.evaluate(ctx)
    e0 = np.linalg.norm(co.pose_errors(ctx))
    r = c.robot
    cols = np.concatenate([a.index for a in r.arms])
    du, *_ = np.linalg.lstsq(co_A[:, cols], co_b, rcond=None)
    q = state.q.copy()
    q[cols] += 1e-3 * du
    e1 = np.linalg.norm(co.pose_errors(ctx_at(c, State(q, state.chi))))
    assert e1 < e0 * (1 - 0.5 * 1e-3 * co.gain)


@given(seed=seeds)
@settings(max_examples=15, deadline=None)
def test_height_row_is_the_derivative_of_the_height(seed: int) -> None:
    c = controller("pr2_fig5")
    state = random_state(c, np.random.default_rng(seed))
    (ht,) = find(c, Height)
    ctx = ctx_at(c, state, t=0.7)
    ht_A, ht_b = ht.evaluate(ctx)

    def height(q: np.ndarray) -> float:
        return float(c.model.forward(q).relative_pose(ht.frame, ht.reference)[ht.axis, 3])

    for j in range(c.model.nq):
        np.testing.assert_allclose(ht_A[0, j], ht.sign * q_fd(height, state.q, j), atol=1e-6)
    gd, rate = ht.target.value(0.7), ht.target.rate(0.7)
    expect = -ht.gain * (ht.sign * (height(state.q) - gd) + ht.margin) + ht.sign * rate
    assert ht_b[0] == pytest.approx(expect, abs=1e-12)


@given(seed=seeds)
@settings(max_examples=15, deadline=None)
def test_obstacle_row_is_minus_the_gradient_of_the_squared_distance(seed: int) -> None:
    c = controller("pr2_fig5")
    state = random_state(c, np.random.default_rng(seed))
    (ob,) = find(c, ObstacleAvoidance)
    ob_A, ob_b = ob.evaluate(ctx_at(c, state))
    o = ob.obstacles[0]

    def gamma(q: np.ndarray) -> float:
        d = c.model.forward(q).pose(ob.frame)[:3, 3] - o.center
        if o.vertical_cylinder:
            d[2] = 0.0
        return float(d @ d)

    for j in range(c.model.nq):
        np.testing.assert_allclose(ob_A[0, j], -q_fd(gamma, state.q, j), atol=1e-6)
    gd = (o.radius + ob.distance + ob.margin) ** 2
    assert ob_b[0] == pytest.approx(ob.gain * (gamma(state.q) - gd), abs=1e-12)


@pytest.mark.parametrize("name", SPECS)
@given(seed=seeds)
@settings(max_examples=10, deadline=None)
def test_manipulability_costs_are_minus_weighted_gradients(name: str, seed: int) -> None:
    """Eq. (9): the linear cost of each manipulability term is −w ∇γ_m, for arm, VKC and
    extended chains alike."""
    c = controller(name)
    state = random_state(c, np.random.default_rng(seed))
    ctx = ctx_at(c, state)
    r = c.robot
    terms = [o for s in c.stages for o in s.objectives if isinstance(o, Manipulability)]
    assert terms
    for term in terms:
        cost = term.update(ctx)

        def gamma(s: State, term=term) -> float:
            x = c.context(s, ctx.wrench, ctx.t)
            if term.chain == "extended":
                jb = x.jacobian(r.torso, "spatial", r.base_joints, r.model.root)
                jac = np.hstack([jb, adjoint(x.torso_pose()) @ x.j_tv])
            elif term.chain == "vkc":
                jac = x.j_tv
            else:
                jac = x.jacobian(term.arm.tip, "spatial", term.arm.joints, r.torso)
            return manipulability_and_gradient(jac, serial_jacobian_derivative(jac))[0]

        for col in term.index:
            if col < c.model.nq:

                def fq(q: np.ndarray) -> float:
                    return gamma(State(q, state.chi))

                fd = q_fd(fq, state.q, int(col))
            else:
                fd = chi_fd(c, state, int(col) - c.model.nq, gamma)
            np.testing.assert_allclose(cost[col], -term.weight * fd, atol=1e-6)


@pytest.mark.parametrize("name", ["pr2_fig5", "pr2_fig4_master_slave", "pr2_naive", "twoarm_vkc"])
@given(seed=seeds)
@settings(max_examples=5, deadline=None)
def test_stage_writes_each_kinds_block_where_its_support_columns_are(name: str, seed: int) -> None:
    """The stage maps each kind's (k, support) block into its QP: the row matrix is the full
    rows on the stage's columns, the right side ``b − A[:, decided] u[decided]`` (clamped ≥ 0
    for hard inequalities), for any decided values of earlier stages."""
    c = controller(name)
    rng = np.random.default_rng(seed)
    ctx = ctx_at(c, random_state(c, rng))
    u = rng.standard_normal(c.robot.nu)
    for stage in c.stages:
        stage.load(ctx, u)
        for k in stage.constraints:
            a_full, b_full = k.evaluate(ctx)
            rhs = b_full - a_full[:, stage.known] @ u[stage.known]
            if k.sense == "le" and k.slack_weight is None:
                rhs = np.maximum(rhs, 0.0)
            # to rounding: the stage's fill and ``evaluate`` may be the two paths (native, numpy)
            rows = a_full[:, stage.columns]
            scale = max(1.0, float(np.abs(rows).max(initial=0.0)))
            np.testing.assert_allclose(
                stage.qp.view(f"{k.name}.A"), rows, rtol=0, atol=1e-12 * scale
            )
            np.testing.assert_allclose(stage.qp.view(f"{k.name}.b"), rhs, rtol=0, atol=1e-12)


@given(seed=seeds)
@settings(max_examples=10, deadline=None)
def test_many_obstacles_rows_are_the_gradients_too(seed: int) -> None:
    """Beyond ``FEW`` obstacles the rows are filled as arrays: every row, point or cylinder,
    is still minus the gradient of its squared distance, and both fills give the same rows."""
    c = controller("pr2_fig5")
    rng = np.random.default_rng(seed)
    state = random_state(c, rng)
    (base,) = find(c, ObstacleAvoidance)
    obstacles = [
        Obstacle(f"o{k}", rng.uniform(-3, 3, 3), 0.0)
        if k % 2
        else Obstacle(f"o{k}", np.array([*rng.uniform(-3, 3, 2), 0.0]), 0.2, vertical_cylinder=True)
        for k in range(obstacle_mod.FEW + 3)
    ]
    ob = ObstacleAvoidance("many", c.robot, base.frame, obstacles, 0.5, 1.3, 0.02)
    ctx = ctx_at(c, state)
    ob_A, ob_b = ob.evaluate(ctx)
    for k, o in enumerate(obstacles):

        def gamma(q: np.ndarray, o: Obstacle = o) -> float:
            d = c.model.forward(q).pose(ob.frame)[:3, 3] - o.center
            if o.vertical_cylinder:
                d[2] = 0.0
            return float(d @ d)

        fd = np.array([-q_fd(gamma, state.q, int(j)) for j in ob.support])
        np.testing.assert_allclose(ob_A[k][ob.support], fd, atol=1e-6)
        gd = (o.radius + ob.distance + ob.margin) ** 2
        assert ob_b[k] == pytest.approx(ob.gain * (gamma(state.q) - gd), abs=1e-12)
    few = obstacle_mod.FEW
    try:
        obstacle_mod.FEW = len(obstacles)  # the float fill for all of them
        few_A, few_b = ob.evaluate(ctx)
    finally:
        obstacle_mod.FEW = few
    np.testing.assert_allclose(few_A, ob_A, rtol=0, atol=1e-14)
    np.testing.assert_allclose(few_b, ob_b, rtol=0, atol=1e-14)


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    t = 0.0 if d @ d < 1e-24 else float(np.clip((p - a) @ d / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * d)))


def _segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> float:
    """Segment-segment distance, independently of the kind's closest-point routine: the
    interior critical point of ‖p(s) − q(t)‖² when it lies in [0, 1]², else the best of the
    four endpoint-to-segment distances."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    m = np.array([[d1 @ d1, -d1 @ d2], [-d1 @ d2, d2 @ d2]])
    cands = [
        _point_segment(p0, q0, q1),
        _point_segment(p1, q0, q1),
        _point_segment(q0, p0, p1),
        _point_segment(q1, p0, p1),
    ]
    if abs(np.linalg.det(m)) > 1e-12:
        s, t = np.linalg.solve(m, [-(d1 @ r), d2 @ r])
        if 0 <= s <= 1 and 0 <= t <= 1:
            cands.append(float(np.linalg.norm(p0 + s * d1 - q0 - t * d2)))
    return min(cands)


@given(seed=seeds)
@settings(max_examples=50, deadline=None)
def test_capsule_closest_points_give_the_segment_distance(seed: int) -> None:
    from vkctask.constraints.link_distance import closest_points

    rng = np.random.default_rng(seed)
    p0, p1, q0, q1 = rng.uniform(-1, 1, (4, 3))
    if seed % 5 == 0:
        q1 = q0 + 0.3 * (p1 - p0)  # parallel segments
    s, t = closest_points(p0, p1, q0, q1)
    assert 0 <= s <= 1 and 0 <= t <= 1
    got = float(np.linalg.norm(p0 + s * (p1 - p0) - q0 - t * (q1 - q0)))
    assert got == pytest.approx(_segment_distance(p0, p1, q0, q1), abs=1e-9)


@given(seed=seeds)
@settings(max_examples=15, deadline=None)
def test_link_distance_rows_are_minus_the_gradient_of_the_clearance(seed: int) -> None:
    """Both capsule pairs of the shipped spec (arm/arm, arm/torso) against central finite
    differences of the clearance computed from forward kinematics."""
    from vkctask.constraints.link_distance import LinkDistance

    c = controller("pr2_link_distance")
    state = random_state(c, np.random.default_rng(seed))
    kinds = find(c, LinkDistance)
    assert len(kinds) == 2
    for ld in kinds:
        a_full, b = ld.evaluate(ctx_at(c, state))

        def clearance(q: np.ndarray, ld: LinkDistance = ld) -> float:
            kin = c.model.forward(q)
            ends = []
            for link, (s, e) in zip(ld.links, ld.segments, strict=True):
                g = kin.pose(link)
                ends += [g[:3, :3] @ s + g[:3, 3], g[:3, :3] @ e + g[:3, 3]]
            return _segment_distance(*ends) - sum(ld.radii)

        gamma = clearance(state.q)
        for j in range(c.model.nq):
            np.testing.assert_allclose(a_full[0, j], -q_fd(clearance, state.q, j), atol=1e-6)
        assert np.all(a_full[0, c.model.nq :] == 0.0)
        assert b[0] == pytest.approx(ld.gain * (gamma - ld.distance - ld.margin), abs=1e-9)


@pytest.mark.parametrize("name", SPECS)
@given(seed=seeds)
@settings(max_examples=10, deadline=None)
def test_closed_loop_errors_of_the_tick_equal_the_reference(name: str, seed: int) -> None:
    """The fill's errors (from the tick's arm poses) are :func:`closed_loop_error`'s."""
    c = controller(name)
    state = random_state(c, np.random.default_rng(seed))
    (cl,) = find(c, ClosedLoop)
    r = c.robot
    kin = c.model.forward(state.q)
    ref = closed_loop_error(
        kin.relative_pose(r.arms[0].tip, r.torso),
        kin.relative_pose(r.arms[1].tip, r.torso),
        c.grasp.relative,
    )
    got = cl.errors(ctx_at(c, state))
    np.testing.assert_allclose(got[0], ref[0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(got[1], ref[1], rtol=0, atol=1e-14)
    assert got[2] == pytest.approx(ref[2], abs=1e-14)
