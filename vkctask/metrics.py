"""Run metrics: manipulability (9), dual-arm manipulability (12), closed-loop error (2)-(3).

Pure numpy functions on arrays; the simulation runner computes the Jacobians and poses.
Twists are ``[v; ω]`` (translation first) and poses 4×4 homogeneous matrices (``docs/math.md``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from vkctask.errors import VkcError


def _matrix(J: ArrayLike, name: str) -> np.ndarray:
    A = np.asarray(J, dtype=float)
    if A.ndim != 2 or A.shape[0] == 0:
        raise VkcError(f"{name} must be a non-empty 2-D matrix, got shape {A.shape}")
    return A


def _rank_tol(s: np.ndarray, shape: tuple[int, ...]) -> float:
    # numpy.linalg.matrix_rank's default tolerance.
    return float(s.max(initial=0.0)) * max(shape) * np.finfo(float).eps


def manipulability(J: ArrayLike) -> float:
    """Velocity manipulability ``γ_m = √det(J Jᵀ)``, Eq. (9) (Yoshikawa).

    Computed as the product of the singular values of the m×n Jacobian ``J`` (no squaring,
    so it stays accurate near singularities); 0 if ``J`` has rank < m (including n < m); NaN
    if ``J`` has a NaN or infinite entry (a metric must not stop a run).
    ``γ_m`` is the volume of the velocity ellipsoid ``{J q̇ : ‖q̇‖ ≤ 1}`` divided by the
    volume of the unit ball.
    """
    A = _matrix(J, "J")
    m, n = A.shape
    if not np.isfinite(A).all():
        return math.nan
    if n < m:
        return 0.0
    s = np.linalg.svd(A, compute_uv=False)
    if s.min() <= _rank_tol(s, A.shape):
        return 0.0
    return float(np.prod(s))


def dual_arm_manipulability(J1: ArrayLike, J2: ArrayLike) -> float:
    r"""Dual-arm manipulability ``γ_dm``, Eq. (12): the largest ellipsoid in ``E_1 ∩ E_2``.

    The paper defines ``γ_dm`` only as proportional to the intersection of the two arms'
    velocity ellipsoids. Here it is the volume (relative to the unit ball, like ``γ_m``) of
    the largest centred ellipsoid inside ``E_1 ∩ E_2``, with
    ``E_i = {x : xᵀ (J_i J_iᵀ)⁻¹ x ≤ 1} = {J_i q̇_i : ‖q̇_i‖ ≤ 1}``. Both ``J_i`` (m×n_i, usually
    6×7 spatial Jacobians in the torso frame) must map to the same object twist.

    Closed form. Let ``A_i = J_i J_iᵀ`` and whiten by ``A_1``: with ``W Wᵀ = A_1``,
    ``x = W y`` maps ``E_1`` to the unit ball and ``E_2`` to ``{y : yᵀ M⁻¹ y ≤ 1}``,
    ``M = W⁻¹ A_2 W⁻ᵀ`` with eigenvalues ``λ_k`` (the generalized eigenvalues of
    ``(A_2, A_1)``). In M's eigenbasis both sets are symmetric under every reflection
    ``y_k → −y_k``. The ellipsoids ``{B u : ‖u‖ ≤ 1}``, ``B ⪰ 0``, inside the intersection form
    a convex set on which ``log det B`` is strictly concave, so the maximiser is unique, equal
    to its own reflections, hence diagonal there (and centred, the intersection being centrally
    symmetric). A diagonal ``B`` lies in the ball iff ``b_k ≤ 1`` and in ``E(M)`` iff
    ``b_k ≤ √λ_k``. Mapping back multiplies volumes by ``|det W| = √det A_1 = γ_m1``:

        γ_dm = √det(A_1) · Π_k min(1, √λ_k).

    Numerically, with the SVD ``J_1 = U S Vᵀ``, ``W = U S`` and ``√λ_k`` are the singular values
    of ``S⁻¹ Uᵀ J_2``. Properties: ``γ_dm = γ_m`` when ``E_1 = E_2``; ``γ_dm = γ_m2`` when
    ``E_2 ⊆ E_1``; ``0 ≤ γ_dm ≤ min(γ_m1, γ_m2)``; symmetric in the two arms; invariant
    under a common change of frame ``J_i → Ad_g J_i`` (``det Ad_g = 1``). A singular arm
    (rank ``J_i`` < m) has a flat ellipsoid and gives 0; a NaN or infinite entry gives NaN.

    Equivalently ``γ_dm = max det B`` s.t. ``B ⪰ 0`` and ``B A_i⁻¹ B ⪯ I`` for both arms, i.e.
    ``[[I, B], [B, A_i]] ⪰ 0`` (Schur complement: ``B² ⪯ A_i``; the same condition as
    ``[[A_i, B], [B, I]] ⪰ 0``, a permutation of it), the SDP the tests solve with cvxpy.
    """
    A1 = _matrix(J1, "J1")
    A2 = _matrix(J2, "J2")
    if A1.shape[0] != A2.shape[0]:
        raise VkcError(
            f"J1 and J2 must have the same number of rows (twist dimension), "
            f"got {A1.shape[0]} and {A2.shape[0]}"
        )
    m = A1.shape[0]
    if not (np.isfinite(A1).all() and np.isfinite(A2).all()):
        return math.nan
    if A1.shape[1] < m or A2.shape[1] < m:
        return 0.0
    U, s1, _ = np.linalg.svd(A1, full_matrices=False)
    if s1.min() <= _rank_tol(s1, A1.shape):
        return 0.0
    s2 = np.linalg.svd(A2, compute_uv=False)
    if s2.min() <= _rank_tol(s2, A2.shape):
        return 0.0
    K = (U.T @ A2) / s1[:, None]
    root_lambda = np.linalg.svd(K, compute_uv=False)
    return float(np.prod(s1) * np.prod(np.minimum(1.0, root_lambda)))


def twist_norm(J: ArrayLike, qdot: ArrayLike) -> float:
    """``‖J q̇‖₂``: the norm of the end-effector twist of one arm (the paper's Fig. 3)."""
    return float(np.linalg.norm(_matrix(J, "J") @ np.asarray(qdot, dtype=float)))


def twist_difference_norm(
    J1: ArrayLike, qdot1: ArrayLike, J2: ArrayLike, qdot2: ArrayLike
) -> float:
    """``‖J_1 q̇_1 − J_2 q̇_2‖₂``: how much the two arms' twists disagree (zero under (8))."""
    v1 = _matrix(J1, "J1") @ np.asarray(qdot1, dtype=float)
    v2 = _matrix(J2, "J2") @ np.asarray(qdot2, dtype=float)
    return float(np.linalg.norm(v1 - v2))


def _pose(g: ArrayLike, name: str) -> np.ndarray:
    G = np.asarray(g, dtype=float)
    if G.shape != (4, 4):
        raise VkcError(f"{name} must be a 4×4 homogeneous transform, got shape {G.shape}")
    return G


def rotation_angle(R: ArrayLike) -> float:
    """Angle ``θ ∈ [0, π]`` of a rotation matrix, as ``atan2(‖vee(R − Rᵀ)‖/2, (tr R − 1)/2)``.

    Accurate over the whole range, unlike ``arccos((tr R − 1)/2)`` near 0 and π.
    """
    M = np.asarray(R, dtype=float)
    skew = M - M.T
    sin = 0.5 * math.sqrt(skew[2, 1] ** 2 + skew[0, 2] ** 2 + skew[1, 0] ** 2)
    cos = 0.5 * (M[0, 0] + M[1, 1] + M[2, 2] - 1.0)
    return math.atan2(sin, cos)


def closed_loop_error(
    g_e1: ArrayLike, g_e2: ArrayLike, g_e1e2_ref: ArrayLike
) -> tuple[float, float]:
    """Error of the closed-loop constraint (2)-(3): ``(translation [m], rotation angle [rad])``.

    ``g_e1``, ``g_e2`` are the two tool frames' poses in any common frame (the torso's), and
    ``g_e1e2_ref`` is the relative pose ``g_e1⁻¹ g_e2`` at the start of the run. With
    ``g_e1e2 = g_e1⁻¹ g_e2``: the translation error is ``‖t_e1e2 − t*‖`` (in F_e1, i.e.
    ``‖R_e1ᵀ (t_e2 − t_e1) − t*‖``) and the rotation error the angle of ``R*ᵀ R_e1e2``.
    """
    G1 = _pose(g_e1, "g_e1")
    G2 = _pose(g_e2, "g_e2")
    Gref = _pose(g_e1e2_ref, "g_e1e2_ref")
    R1, t1 = G1[:3, :3], G1[:3, 3]
    R_rel = R1.T @ G2[:3, :3]
    t_rel = R1.T @ (G2[:3, 3] - t1)
    translation = float(np.linalg.norm(t_rel - Gref[:3, 3]))
    rotation = rotation_angle(Gref[:3, :3].T @ R_rel)
    return translation, rotation


def coefficient_of_variation(values: Sequence[float] | np.ndarray) -> float:
    """Standard deviation over mean of the finite ``values``: the spread of (12) over a run.

    ``docs/math.md`` uses it to check the paper's Fig. 4 claim (the VKC method's ``γ_dm``
    varies less than master-slave's). NaN if there are no finite values or the mean is 0.
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan
    mean = float(x.mean())
    if mean == 0.0:
        return math.nan
    return float(x.std()) / abs(mean)


def percentile(values: Sequence[float] | np.ndarray, q: float) -> float:
    """The ``q``-th percentile (0 ≤ q ≤ 100) of the non-empty ``values``: the same number as
    ``np.percentile(values, q)`` (its default ``linear`` method, NaN if a value is NaN), bit
    for bit (``tests/test_metrics.py``), without what numpy's own imports on its first call:
    ``numpy.ma`` (~10 ms of a fresh process, which a run would pay after its last tick for its
    tick-time statistics).
    """
    x = np.asarray(values, dtype=float).ravel()
    n = x.size
    if n == 0:
        raise VkcError("percentile of no values")
    if not 0.0 <= q <= 100.0:
        raise VkcError(f"percentile {q!r} outside [0, 100]")
    if np.isnan(x).any():
        return math.nan
    virtual = (n - 1) * (q / 100)  # numpy's linear method: (n - 1) · q
    if virtual >= n - 1:  # numpy: both neighbours the last value, "below" at index -1
        below, above, gamma = n - 1, n - 1, virtual + 1
    else:
        below = math.floor(virtual)
        above, gamma = below + 1, virtual - below
    # numpy's partition (the same positions: equal values, such as 0.0 and -0.0, land where
    # numpy's land)
    s = np.partition(x, sorted({0, n - 1, below, above}))
    a, b = float(s[below]), float(s[above])
    diff = b - a  # numpy's _lerp: from the nearer end
    return a + diff * gamma if gamma < 0.5 else b - diff * (1 - gamma)


def median(values: Sequence[float] | np.ndarray) -> float:
    """``np.median(values)`` of the non-empty ``values`` (the mean of the middle two of an even
    count; NaN if a value is NaN), bit for bit, without importing ``numpy.ma``
    (:func:`percentile`).
    """
    x = np.asarray(values, dtype=float).ravel()
    n = x.size
    if n == 0:
        raise VkcError("median of no values")
    if np.isnan(x).any():
        return math.nan
    h = n // 2  # numpy's partition, then the mean of the middle one or two
    s = np.partition(x, sorted({max(h - 1, 0), h, n - 1}))
    return float(np.mean(s[h : h + 1] if n % 2 else s[h - 1 : h + 1]))


# -- the same metrics over a block of ticks (the runner's block logger) ------------------------


#: :func:`dual_arm_manipulability_batch` computes a tick through the Gram matrices when a bound on
#: both arms' squared condition numbers is below this (else through the SVDs).
GRAM_COND2_MAX = 1e6


def dual_arm_manipulability_batch(J1: ArrayLike, J2: ArrayLike) -> np.ndarray:
    """:func:`dual_arm_manipulability` (Eq. (12)) of each tick of a block: ``J1`` (B, m, n1),
    ``J2`` (B, m, n2) → (B,). The same closed form, ``γ_dm = √det(A_1) · Π_k min(1, √λ_k)``,
    through the Gram matrices instead of three SVDs per tick (about 3× cheaper in numpy's
    batched LAPACK: 5 against 16 µs a tick, measured on blocks of 50 pr2_fig5 ticks):
    ``A_1 = J_1 J_1ᵀ = L Lᵀ`` (Cholesky, so ``W = L`` whitens ``E_1`` and
    ``√det A_1 = Π diag L``), ``K = L⁻¹ J_2`` and ``λ_k`` the eigenvalues of
    ``M = K Kᵀ = L⁻¹ A_2 L⁻ᵀ`` (symmetric: ``eigvalsh``).

    Forming ``J Jᵀ`` squares the condition number, so this form differs from the SVD form by
    up to about ``ε cond²`` relative (1e-13 on pr2_fig5's arms, whose cond is at most 22), and
    near a singularity it would lose the digits the SVD form keeps. A tick is therefore
    computed this way only when an upper bound on both arms' squared condition numbers is
    below :data:`GRAM_COND2_MAX` (there the two forms differ by less than 2e-11 relative,
    measured on 20000 random Gaussian 6×7 pairs):
    ``cond²(J_1) ≤ tr(A_1) tr(A_1⁻¹)`` with ``tr(A_1⁻¹) = ‖L⁻¹‖²_F``, and
    ``cond²(J_2) ≤ tr(A_2) tr(A_1⁻¹) / λ_min(M)`` (``λ_min(A_2) ≥ λ_min(M) λ_min(A_1)``). Every
    other tick (and a block whose ``A_1`` is not numerically positive definite) goes through
    the SVD form of :func:`dual_arm_manipulability`, with its rank test: 0 for a singular arm.
    """
    A1 = np.asarray(J1, dtype=float)
    A2 = np.asarray(J2, dtype=float)
    nb, m = A1.shape[0], A1.shape[1]
    out = np.full(nb, math.nan)
    finite = np.isfinite(A1).all(axis=(1, 2)) & np.isfinite(A2).all(axis=(1, 2))
    if A1.shape[2] < m or A2.shape[2] < m:
        out[finite] = 0.0
        return out
    idx = np.flatnonzero(finite)
    if idx.size == 0:
        return out
    a1, a2 = A1[idx], A2[idx]
    gram1 = a1 @ a1.transpose(0, 2, 1)
    try:
        L = np.linalg.cholesky(gram1)
    except np.linalg.LinAlgError:  # an A_1 not numerically positive definite: the SVDs
        out[idx] = _dual_svd(a1, a2)
        return out
    val = np.empty(idx.size)
    gram = np.zeros(idx.size, dtype=bool)  # the ticks the Gram form gives
    # (a nearly singular tick may overflow here: it takes the SVD form below)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        Li = np.linalg.inv(L)
        inv_trace = (Li * Li).sum(axis=(1, 2))  # tr(A_1⁻¹)
        cond1 = (a1 * a1).sum(axis=(1, 2)) * inv_trace
        first = cond1 < GRAM_COND2_MAX  # the first arm well conditioned (False for NaN)
        sel = slice(None) if first.all() else np.flatnonzero(first)
        K = Li[sel] @ a2[sel]
        try:
            lam = np.linalg.eigvalsh(K @ K.transpose(0, 2, 1))  # ascending
        except np.linalg.LinAlgError:  # LAPACK gave up on one of them: the SVDs for all
            lam = None
        if lam is not None:
            cond2 = (a2[sel] * a2[sel]).sum(axis=(1, 2)) * inv_trace[sel] / lam[:, 0]
            gram[sel] = (lam[:, 0] > 0.0) & (cond2 < GRAM_COND2_MAX)
            val[sel] = np.prod(np.diagonal(L[sel], axis1=1, axis2=2), axis=1) * np.sqrt(
                np.prod(np.minimum(1.0, lam), axis=1)
            )
    if not gram.all():
        rest = np.flatnonzero(~gram)
        val[rest] = _dual_svd(a1[rest], a2[rest])
    out[idx] = val
    return out


def _dual_svd(a1: np.ndarray, a2: np.ndarray) -> np.ndarray:
    """:func:`dual_arm_manipulability`'s SVD form (and rank test) of a block of finite ticks."""
    U, s1, _ = np.linalg.svd(a1, full_matrices=False)
    s2 = np.linalg.svd(a2, compute_uv=False)
    eps = np.finfo(float).eps
    ok1 = s1.min(axis=1) > s1.max(axis=1) * max(a1.shape[1:]) * eps
    ok2 = s2.min(axis=1) > s2.max(axis=1) * max(a2.shape[1:]) * eps
    # a singular first arm's K is not formed (1/0: LAPACK's SVD fails on it); its value is 0
    K = (U.transpose(0, 2, 1) @ a2) / np.where(ok1, s1.T, 1.0).T[:, :, None]
    root_lambda = np.linalg.svd(K, compute_uv=False)
    val = np.prod(s1, axis=1) * np.prod(np.minimum(1.0, root_lambda), axis=1)
    return np.where(ok1 & ok2, val, 0.0)


def closed_loop_error_batch(
    g_e1: ArrayLike, g_e2: ArrayLike, g_e1e2_ref: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`closed_loop_error` of each tick of a block: ``g_e1``, ``g_e2`` (B, 4, 4) →
    translation (B,) [m] and rotation angle (B,) [rad].
    """
    G1 = np.asarray(g_e1, dtype=float)
    G2 = np.asarray(g_e2, dtype=float)
    Gref = _pose(g_e1e2_ref, "g_e1e2_ref")
    R1t = G1[:, :3, :3].transpose(0, 2, 1)
    t_rel = (R1t @ (G2[:, :3, 3] - G1[:, :3, 3])[:, :, None])[:, :, 0]
    translation = np.sqrt(((t_rel - Gref[:3, 3]) ** 2).sum(axis=1))
    M = Gref[:3, :3].T @ (R1t @ G2[:, :3, :3])
    sin = 0.5 * np.sqrt(
        (M[:, 2, 1] - M[:, 1, 2]) ** 2
        + (M[:, 0, 2] - M[:, 2, 0]) ** 2
        + (M[:, 1, 0] - M[:, 0, 1]) ** 2
    )
    cos = 0.5 * (M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2] - 1.0)
    return translation, np.arctan2(sin, cos)


# -- the paper's evidence (issue 12): overlap of the arms' ellipsoids, drift, tool origins ----


def manipulability_gap_batch(gamma1: ArrayLike, gamma2: ArrayLike) -> np.ndarray:
    """``|γ_1 − γ_2| / (γ_1 + γ_2)`` per tick, of the arms' manipulabilities (9).

    0 when the two arms are equally manipulable, 1 when one arm is singular: the "overlap of
    the measure (9) between the two arms" that the paper's Fig. 4 caption credits for the VKC
    method's steadier (12). NaN where both are 0 (or a value is not finite).
    """
    g1 = np.asarray(gamma1, dtype=float)
    g2 = np.asarray(gamma2, dtype=float)
    s = g1 + g2
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.abs(g1 - g2) / s
    return np.where(s > 0.0, out, math.nan)


def manipulability_gap(gamma1: float, gamma2: float) -> float:
    """:func:`manipulability_gap_batch` of one tick."""
    return float(manipulability_gap_batch([gamma1], [gamma2])[0])


def dual_arm_ratio_batch(dual: ArrayLike, gamma1: ArrayLike, gamma2: ArrayLike) -> np.ndarray:
    """``γ_dm / min(γ_1, γ_2)`` per tick: how much of the smaller ellipsoid (9) lies in the
    largest ellipsoid inside both (12).

    In [0, 1] (:func:`dual_arm_manipulability` never exceeds ``min(γ_1, γ_2)``); 1 when the
    smaller arm's ellipsoid lies inside the other's. NaN where ``min(γ_1, γ_2)`` is 0.
    """
    d = np.asarray(dual, dtype=float)
    m = np.minimum(np.asarray(gamma1, dtype=float), np.asarray(gamma2, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = d / m
    return np.where(m > 0.0, out, math.nan)


def dual_arm_ratio(dual: float, gamma1: float, gamma2: float) -> float:
    """:func:`dual_arm_ratio_batch` of one tick."""
    return float(dual_arm_ratio_batch([dual], [gamma1], [gamma2])[0])


def tool_velocity_difference_batch(
    g1: ArrayLike, twist1: ArrayLike, g2: ArrayLike, twist2: ArrayLike
) -> np.ndarray:
    """``‖ṫ_1 − ṫ_2‖`` per tick: the difference of the tool frames' origin velocities [m/s].

    ``g_i`` (B, 4, 4) are the tool poses and ``twist_i = J_i q̇_i`` (B, 6) their spatial
    twists ``[v; ω]``, both in one frame (the torso's). The velocity of the origin of tool i
    is the point velocity ``ṫ_i = v_i + ω_i × t_i`` (``docs/math.md``: ``v`` is the velocity of
    the body point at the frame's origin, not of the tool's origin). Beside the twist
    difference ``‖J_1 q̇_1 − J_2 q̇_2‖`` of Fig. 3: for a rigid grasp the twists are equal and
    the origins' velocities differ by ``ω × (t_1 − t_2)``.
    """
    G1 = np.asarray(g1, dtype=float)
    G2 = np.asarray(g2, dtype=float)
    V1 = np.asarray(twist1, dtype=float)
    V2 = np.asarray(twist2, dtype=float)
    p1 = V1[:, :3] + np.cross(V1[:, 3:], G1[:, :3, 3])
    p2 = V2[:, :3] + np.cross(V2[:, 3:], G2[:, :3, 3])
    return np.asarray(np.linalg.norm(p1 - p2, axis=1))


def vkc_drift_batch(
    g_tool: ArrayLike, g_tv: ArrayLike, offset: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Drift of one arm from the VKC per tick: ``(translation [m], rotation angle [rad])``.

    The VKC says tool i is at ``g_tv · g_vi`` (``g_vi = g_tv(0)⁻¹ g_ti(0)``, its start
    offset from F_v); the drift is the pose error of ``g_ti`` from there: the norm of the
    translation and the angle of the rotation of ``(g_tv g_vi)⁻¹ g_ti``. Eq. (8) with gain 0
    (the paper's form) only matches velocities, so this error can grow over a run; a
    coordination gain ``k > 0`` keeps it bounded (``docs/math.md``). ``g_tool``, ``g_tv``:
    (B, 4, 4) in the torso frame; ``offset``: 4×4.
    """
    G = np.asarray(g_tool, dtype=float)
    V = np.asarray(g_tv, dtype=float) @ _pose(offset, "offset")
    Rvt = V[:, :3, :3].transpose(0, 2, 1)
    trans = np.linalg.norm((Rvt @ (G[:, :3, 3] - V[:, :3, 3])[:, :, None])[:, :, 0], axis=1)
    M = Rvt @ G[:, :3, :3]
    sin = 0.5 * np.sqrt(
        (M[:, 2, 1] - M[:, 1, 2]) ** 2
        + (M[:, 0, 2] - M[:, 2, 0]) ** 2
        + (M[:, 1, 0] - M[:, 0, 1]) ** 2
    )
    cos = 0.5 * (M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2] - 1.0)
    return trans, np.arctan2(sin, cos)


def period_cv(
    t: ArrayLike, values: ArrayLike, period: float, start: float = 0.0
) -> list[tuple[float, float]]:
    """The coefficient of variation of ``values`` over each full period of the wrench.

    Periods are ``[start + k T, start + (k+1) T)`` for ``T = period``, as far as the samples
    ``t`` (sorted) cover them; returns ``(period start, CV)`` per full period. The per-period
    spread of (12) separates a steady oscillation (the same CV every period) from a posture
    that drifts (CV over the run grows, per period it does not), which the CV over the whole
    run cannot.
    """
    tt = np.asarray(t, dtype=float)
    x = np.asarray(values, dtype=float)
    if period <= 0.0 or tt.size == 0:
        return []
    eps = 1e-9
    out: list[tuple[float, float]] = []
    k = 0
    step = float(tt[1] - tt[0]) if tt.size > 1 else 0.0
    while True:
        lo = start + k * period
        hi = lo + period
        if hi > tt[-1] + step + eps:  # the samples must cover the whole period
            break
        m = (tt >= lo - eps) & (tt < hi - eps)
        if m.any():
            out.append((lo, coefficient_of_variation(x[m])))
        k += 1
    return out
