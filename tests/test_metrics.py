"""Metrics: manipulability (9), dual-arm manipulability (12) against its SDP, closed-loop error."""

from __future__ import annotations

import math
import warnings

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vkctask import metrics
from vkctask.errors import VkcError
from vkctask.metrics import (
    closed_loop_error,
    coefficient_of_variation,
    dual_arm_manipulability,
    dual_arm_manipulability_batch,
    manipulability,
    median,
    percentile,
    rotation_angle,
    twist_difference_norm,
    twist_norm,
)


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _adjoint(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    S = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[:3, 3:] = S @ R
    Ad[3:, 3:] = R
    return Ad


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    g = np.eye(4)
    g[:3, :3] = R
    g[:3, 3] = t
    return g


def sdp_dual_arm(J1: np.ndarray, J2: np.ndarray, block: str = "IB") -> float:
    """``max det B`` s.t. each ellipsoid {B u} ⊂ E_i, solved as a log-det SDP with cvxpy.

    ``{B u : ‖u‖ ≤ 1} ⊂ {x : xᵀ A⁻¹ x ≤ 1}`` ⟺ ``B A⁻¹ B ⪯ I`` ⟺ ``B² ⪯ A`` (shown in
    dual_arm_manipulability's docstring); as an LMI either ``[[I, B], [B, A]] ⪰ 0`` ("IB") or
    ``[[A, B], [B, I]] ⪰ 0`` ("AB").
    """
    m = J1.shape[0]
    B = cp.Variable((m, m), symmetric=True)
    eye = np.eye(m)
    cons = []
    for J in (J1, J2):
        A = J @ J.T
        A = 0.5 * (A + A.T)
        lmi = cp.bmat([[eye, B], [B, A]]) if block == "IB" else cp.bmat([[A, B], [B, eye]])
        cons.append(0.5 * (lmi + lmi.T) >> 0)
    prob = cp.Problem(cp.Maximize(cp.log_det(B)), cons)
    with warnings.catch_warnings():  # the status below says it; the value is compared anyway
        warnings.filterwarnings("ignore", "Solution may be inaccurate")
        prob.solve(solver=cp.CLARABEL)
    # An ill-conditioned arm (seed 5178 of the property test: σ_min(J1) = 0.017) ends Clarabel
    # at reduced accuracy; its value was still 1.3e-6 from the closed form, and the callers'
    # rel=1e-4 comparison stays the judge.
    assert prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE), prob.status
    return float(np.exp(prob.value))


def _random_jacobians(seed: int, n1: int = 7, n2: int = 7) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    # Different scales per row make the two ellipsoids genuinely different in shape.
    scale = np.diag(rng.uniform(0.3, 2.0, size=6))
    return scale @ rng.normal(size=(6, n1)), rng.normal(size=(6, n2))


# -- manipulability (9) -----------------------------------------------------------------------


def test_manipulability_is_sqrt_det_jjt() -> None:
    J = np.random.default_rng(0).normal(size=(6, 7))
    assert manipulability(J) == pytest.approx(math.sqrt(np.linalg.det(J @ J.T)), rel=1e-12)


def test_manipulability_of_rank_deficient_and_wide_jacobians_is_zero() -> None:
    J = np.random.default_rng(1).normal(size=(6, 7))
    J[5] = J[4]
    assert manipulability(J) == 0.0
    assert manipulability(np.ones((6, 5))) == 0.0
    assert manipulability(np.eye(6)[:, :5]) == 0.0


def test_manipulability_of_non_finite_is_nan_and_bad_shape_raises() -> None:
    J = np.eye(6)
    J[0, 0] = np.nan
    assert math.isnan(manipulability(J))
    with pytest.raises(VkcError, match="2-D"):
        manipulability(np.ones(6))


# -- dual-arm manipulability (12) ------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_dual_arm_matches_both_sdp_block_forms(seed: int) -> None:
    J1, J2 = _random_jacobians(seed)
    closed = dual_arm_manipulability(J1, J2)
    for block in ("IB", "AB"):
        assert closed == pytest.approx(sdp_dual_arm(J1, J2, block), rel=1e-4)


def test_dual_arm_of_equal_ellipsoids_is_gamma_m() -> None:
    J1, _ = _random_jacobians(5)
    # A different Jacobian with the same J Jᵀ: J Q for an orthogonal 7×7 Q.
    Q, _ = np.linalg.qr(np.random.default_rng(6).normal(size=(7, 7)))
    assert dual_arm_manipulability(J1, J1 @ Q) == pytest.approx(manipulability(J1), rel=1e-10)


def test_dual_arm_of_nested_ellipsoids_is_the_smaller_gamma() -> None:
    J1, _ = _random_jacobians(7)
    # Scaling J1 by 0.5 gives an ellipsoid inside E_1.
    small = 0.5 * J1
    assert dual_arm_manipulability(J1, small) == pytest.approx(manipulability(small), rel=1e-10)
    assert dual_arm_manipulability(small, J1) == pytest.approx(manipulability(small), rel=1e-10)
    # A generic nested pair: A2 = A1 − C with 0 ⪯ C ⪯ A1 (J2 = chol of it).
    A1 = J1 @ J1.T
    A2 = 0.6 * A1 - 0.1 * (J1[:, :1] @ J1[:, :1].T)
    J2n = np.linalg.cholesky(A2)
    assert dual_arm_manipulability(J1, J2n) == pytest.approx(manipulability(J2n), rel=1e-9)


def test_dual_arm_axis_aligned_is_product_of_minima() -> None:
    a = np.array([2.0, 0.5, 1.0, 3.0, 0.2, 1.5])
    b = np.array([1.0, 1.0, 0.3, 4.0, 0.1, 2.5])
    expected = float(np.prod(np.minimum(a, b)))
    assert dual_arm_manipulability(np.diag(a), np.diag(b)) == pytest.approx(expected, rel=1e-12)
    assert sdp_dual_arm(np.diag(a), np.diag(b)) == pytest.approx(expected, rel=1e-4)


def test_dual_arm_is_frame_invariant_and_symmetric() -> None:
    J1, J2 = _random_jacobians(8)
    Ad = _adjoint(_rot(np.array([1.0, 2.0, -0.5]), 2.1), np.array([0.3, -1.2, 0.7]))
    assert np.linalg.det(Ad) == pytest.approx(1.0)
    base = dual_arm_manipulability(J1, J2)
    assert dual_arm_manipulability(Ad @ J1, Ad @ J2) == pytest.approx(base, rel=1e-9)
    assert dual_arm_manipulability(J2, J1) == pytest.approx(base, rel=1e-12)


def test_dual_arm_singular_arm_gives_zero() -> None:
    J1, J2 = _random_jacobians(9)
    J2[:, :] = J2[0]  # rank 1
    assert dual_arm_manipulability(J1, J2) == 0.0
    assert dual_arm_manipulability(J2, J1) == 0.0
    assert dual_arm_manipulability(J1, np.ones((6, 4))) == 0.0


def test_dual_arm_rejects_mismatched_rows_and_gives_nan_on_nan() -> None:
    with pytest.raises(VkcError, match="same number of rows"):
        dual_arm_manipulability(np.eye(6), np.eye(3))
    J = np.eye(6)
    J[2, 2] = np.inf
    assert math.isnan(dual_arm_manipulability(np.eye(6), J))


_jacobian = arrays(
    np.float64,
    (6, 7),
    elements=st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False, width=64),
)


@settings(max_examples=60, deadline=None)
@given(_jacobian, _jacobian)
def test_dual_arm_bounds_and_symmetry_property(J1: np.ndarray, J2: np.ndarray) -> None:
    g = dual_arm_manipulability(J1, J2)
    g1, g2 = manipulability(J1), manipulability(J2)
    assert 0.0 <= g <= min(g1, g2) * (1 + 1e-9) + 1e-300
    assert dual_arm_manipulability(J2, J1) == pytest.approx(g, rel=1e-7, abs=1e-12)


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 10_000))
@example(5178)  # an ill-conditioned arm: the SDP ends at reduced accuracy (see sdp_dual_arm)
def test_dual_arm_equals_sdp_property(seed: int) -> None:
    J1, J2 = _random_jacobians(seed, n1=6 + seed % 3, n2=7)
    assert dual_arm_manipulability(J1, J2) == pytest.approx(sdp_dual_arm(J1, J2), rel=1e-4)


def _with_singular_values(rng: np.random.Generator, s: list[float]) -> np.ndarray:
    u, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    v, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    return np.asarray(u @ np.diag(s) @ v[:6])


@pytest.mark.parametrize("seed", range(2))
def test_dual_arm_batch_matches_the_sdp(seed: int) -> None:
    J1, J2 = _random_jacobians(seed)
    got = dual_arm_manipulability_batch(J1[None], J2[None])[0]
    assert got == pytest.approx(sdp_dual_arm(J1, J2), rel=1e-4)
    assert got == pytest.approx(dual_arm_manipulability(J1, J2), rel=1e-12)


def test_dual_arm_batch_takes_the_svd_form_near_a_singularity(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Ticks whose arms are near a singularity (cond 1e5, squared above GRAM_COND2_MAX) are
    the SVD form's to the last digits; through the Gram matrices they would be 1e-6 apart
    (measured), so the test fails if the guard lets them through. Well-conditioned ticks of
    the same block take the Gram form: the SVD form sees only the near-singular ones.
    """
    rng = np.random.default_rng(7)
    near = [_with_singular_values(rng, [1.0, 1.0, 0.9, 0.8, 0.5, 1e-5]) for _ in range(4)]
    well = [rng.normal(size=(6, 7)) for _ in range(4)]
    j1 = np.array(near + well + well[:2] + [np.zeros((6, 7))])
    j2 = np.array(well + well[::-1] + near[:2] + [rng.normal(size=(6, 7))])
    seen: list[int] = []
    svd_form = metrics._dual_svd

    def spy(a1: np.ndarray, a2: np.ndarray) -> np.ndarray:
        seen.append(len(a1))
        return svd_form(a1, a2)

    monkeypatch.setattr(metrics, "_dual_svd", spy)
    got = dual_arm_manipulability_batch(j1, j2)
    want = [dual_arm_manipulability(a, b) for a, b in zip(j1, j2, strict=True)]
    # the zero arm (A_1 singular: no Cholesky) sends the whole block to the SVD form
    np.testing.assert_allclose(got, want, rtol=1e-13)
    assert got[-1] == 0.0 and seen == [len(j1)]
    seen.clear()
    got = dual_arm_manipulability_batch(j1[:-1], j2[:-1])
    near_ticks = [0, 1, 2, 3, 8, 9]
    np.testing.assert_allclose(got[near_ticks], np.array(want)[near_ticks], rtol=1e-13)
    np.testing.assert_allclose(got, want[:-1], rtol=1e-10)
    assert seen == [len(near_ticks)]


def _lapack_gives_up() -> tuple[np.ndarray, np.ndarray]:
    """A pair hypothesis found: a rank-5 J1 (a nearly singular Cholesky factor) and a J2 of
    subnormal-scale entries and one 1, on which LAPACK's eigvalsh did not converge."""
    J1 = np.ones((6, 7))
    J1[0, :2] = J1[1, 4] = J1[2, 2] = J1[3, 3] = 0.0
    J2 = np.full((6, 7), 1.25438793e-161)
    J2[0, 2] = J2[1, 3] = J2[2, 0] = J2[3, 1] = 0.0
    J2[4, 0] = 1.0
    return J1, J2


@settings(max_examples=60, deadline=None)
@given(_jacobian, _jacobian)
@example(*_lapack_gives_up())
def test_dual_arm_batch_equals_the_one_tick_form_property(J1: np.ndarray, J2: np.ndarray) -> None:
    """Any pair of Jacobians, rank-deficient ones included (hypothesis tries zeros and repeated
    entries): the batch gives the one-tick SVD form's value, 0 for a singular arm.
    """
    j1 = np.array([J1, J2, J1])
    j2 = np.array([J2, J1, 0.5 * J1])
    got = dual_arm_manipulability_batch(j1, j2)
    want = [dual_arm_manipulability(a, b) for a, b in zip(j1, j2, strict=True)]
    scale = max(manipulability(J1), manipulability(J2))
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * scale)
    for g, w in zip(got, want, strict=True):
        assert (g == 0.0) == (w == 0.0)


# -- twists and closed-loop error -------------------------------------------------------------


def test_twist_norms() -> None:
    J1, J2 = _random_jacobians(10)
    q1, q2 = np.arange(7.0), -np.arange(7.0)
    assert twist_norm(J1, q1) == pytest.approx(np.linalg.norm(J1 @ q1))
    assert twist_difference_norm(J1, q1, J2, q2) == pytest.approx(np.linalg.norm(J1 @ q1 - J2 @ q2))
    assert twist_difference_norm(J1, q1, J1, q1) == 0.0


def test_rotation_angle_over_its_range() -> None:
    axis = np.array([0.2, -1.0, 0.4])
    for angle in (0.0, 1e-9, 0.3, 1.0, math.pi / 2, 3.0, math.pi - 1e-9, math.pi):
        assert rotation_angle(_rot(axis, angle)) == pytest.approx(angle, abs=1e-12)


def test_closed_loop_error_zero_at_reference_and_measures_offsets() -> None:
    g1 = _pose(_rot(np.array([0.0, 0.0, 1.0]), 0.7), np.array([0.5, -0.2, 0.9]))
    ref = _pose(_rot(np.array([1.0, 0.0, 0.0]), 0.4), np.array([0.0, 0.4, 0.0]))
    g2 = g1 @ ref
    trans, rot = closed_loop_error(g1, g2, ref)
    assert trans == pytest.approx(0.0, abs=1e-12)
    assert rot == pytest.approx(0.0, abs=1e-7)
    # Move e2 by 3 cm along e1's x axis and turn it by 0.2 rad about its own z axis.
    offset = _pose(_rot(np.array([0.0, 0.0, 1.0]), 0.2), np.zeros(3))
    g2_moved = _pose(np.eye(3), np.array([0.03, 0.0, 0.0]))
    g2b = g1 @ g2_moved @ ref @ offset
    trans, rot = closed_loop_error(g1, g2b, ref)
    assert trans == pytest.approx(0.03, rel=1e-9)
    assert rot == pytest.approx(0.2, rel=1e-9)
    # The error is the same seen from any common frame.
    h = _pose(_rot(np.array([1.0, 1.0, 0.0]), 1.1), np.array([2.0, 0.0, -1.0]))
    assert closed_loop_error(h @ g1, h @ g2b, ref) == pytest.approx((trans, rot), rel=1e-9)
    with pytest.raises(VkcError, match="4×4"):
        closed_loop_error(np.eye(3), g2, ref)


def test_coefficient_of_variation() -> None:
    assert coefficient_of_variation([2.0, 2.0, 2.0]) == 0.0
    assert coefficient_of_variation([1.0, 3.0, np.nan]) == pytest.approx(0.5)
    assert math.isnan(coefficient_of_variation([]))
    assert math.isnan(coefficient_of_variation([1.0, -1.0]))


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (
        a == b and math.copysign(1, a) == math.copysign(1, b)
    )


@settings(max_examples=300, deadline=None)
@given(
    arrays(
        float,
        st.integers(1, 60),
        elements=st.floats(allow_nan=False, allow_infinity=False, width=64)
        | st.sampled_from([0.0, -0.0, 1.0, 1e-300, 1e300]),
    ),
    st.floats(0.0, 100.0),
)
def test_percentile_and_median_are_numpys_bit_for_bit(values: np.ndarray, q: float) -> None:
    """vkctask's percentile and median (no numpy.ma import) give numpy's numbers exactly."""
    assert _same(percentile(values, q), float(np.percentile(values, q)))
    for fixed in (0.0, 50.0, 99.0, 100.0):
        assert _same(percentile(values, fixed), float(np.percentile(values, fixed)))
    assert _same(median(values), float(np.median(values)))
    assert _same(median(values.tolist()), float(np.median(values)))


def test_percentile_and_median_of_nan_inf_and_bad_input() -> None:
    with_nan = np.array([1.0, np.nan, 3.0])
    assert math.isnan(percentile(with_nan, 50)) and math.isnan(median(with_nan))
    for values in ([1.0, np.inf], [-np.inf, np.inf], [np.inf, np.inf, 2.0], [-np.inf, 0.0]):
        for q in (0.0, 25.0, 50.0, 75.0, 99.0, 100.0):
            with np.errstate(invalid="ignore"):
                assert _same(percentile(values, q), float(np.percentile(values, q))), (values, q)
        with np.errstate(invalid="ignore"):
            assert _same(median(values), float(np.median(values))), values
    assert percentile([4.0, 1.0, 2.0, 3.0], 50) == 2.5 and median([4.0, 1.0, 2.0, 3.0]) == 2.5
    with pytest.raises(VkcError):
        percentile([], 50)
    with pytest.raises(VkcError):
        median([])
    with pytest.raises(VkcError):
        percentile([1.0], 101)
