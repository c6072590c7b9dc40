"""Pure functions on the spatial Jacobian of a serial chain (any chain: an arm in the torso
frame, the VKC, the extended chain base + VKC).

A spatial Jacobian ``J = [ξ'_1 … ξ'_n]`` (6×n, MLS, twist ``[v; ω]``) of a product of
exponentials ``g = exp(ξ̂_1 q_1) ⋯ exp(ξ̂_n q_n) g(0)`` has columns ``ξ'_i = Ad_{g_{1,i−1}} ξ_i``
(Appendix II, Eq. (15)). Their derivatives are Lie brackets (Appendix II, Lemma 1)::

    ∂ξ'_i / ∂q_j = [ξ'_j, ξ'_i]   if joint j comes before joint i in the chain, else 0,

for revolute and prismatic joints alike (a prismatic joint is ``ξ = (axis, 0)``). A spherical
joint contributes several coordinates at one chain position; ``groups`` says which columns share
a position (they do not depend on each other).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from vkctask.model.lie import _AD_MAP, bracket_table
from vkctask.types import FloatArray as F64

#: A Jacobian is treated as rank deficient (γ = 0, gradient 0) when
#: ``det(μ) ≤ RANK_TOL · (tr(μ)/k)^k`` (k = size of μ): the product of μ's eigenvalues relative to
#: their mean to the k-th power, i.e. far below rounding of a well-scaled matrix.
RANK_TOL = 1e-15

_MASKS: dict[int, F64] = {}


def _serial_mask(n: int) -> F64:
    m = _MASKS.get(n)
    if m is None:
        m = np.triu(np.ones((n, n)), 1)[:, None, :]
        _MASKS[n] = m
    return m


def serial_jacobian_derivative(J: ArrayLike, groups: ArrayLike | None = None) -> F64:
    """``∂J/∂q`` of a serial chain's spatial Jacobian by Lie brackets (Appendix II, Lemma 1).

    Parameters
    ----------
    J:
        (6, n) spatial Jacobian, columns in chain order (base first).
    groups:
        Optional (n,) chain position of each column (non-decreasing is typical but not needed);
        columns with equal group share a position and do not depend on each other. Default:
        every column its own position, in order.

    Returns:
    -------
    (n, 6, n) array ``dJ`` with ``dJ[j] = ∂J/∂q_j``, i.e. ``dJ[j, :, i] = [ξ'_j, ξ'_i]`` when
    column j's position is before column i's, else 0. (The ``q̇_j`` printed at the end of the
    paper's Eq. (16) does not belong there: this is the partial derivative.)
    """
    jac = np.asarray(J, dtype=float)
    n = jac.shape[1]
    brackets = bracket_table(jac)  # [j, :, i] = ad(ξ'_j) ξ'_i = [ξ'_j, ξ'_i]
    if groups is None:
        mask = _serial_mask(n)
    else:
        g = np.asarray(groups)
        if g.shape != (n,):
            raise ValueError(f"groups must have shape ({n},), got {g.shape}")
        mask = (g[:, None] < g[None, :]).astype(float)[:, None, :]
    return np.asarray(brackets * mask)


def manipulability_and_gradient(J: ArrayLike, dJ: ArrayLike) -> tuple[Any, F64]:
    """Manipulability ``γ = √det(J Jᵀ)`` and its gradient (Eq. (9)).

    ``∂γ/∂q_j = ½ γ tr(μ⁻¹ ∂μ/∂q_j)`` with ``μ = J Jᵀ`` and
    ``∂μ/∂q_j = (∂J/∂q_j) Jᵀ + J (∂J/∂q_j)ᵀ``, which simplifies to
    ``γ · Σ (μ⁻¹ J) ∘ (∂J/∂q_j)`` (elementwise product summed). The paper prints
    ``det(μ)^{-½} det(μ)`` for the prefactor, which is γ.

    A chain with fewer than 6 coordinates has ``det(J Jᵀ) ≡ 0``; for it the Gram matrix of the
    columns is used instead, ``γ = √det(Jᵀ J)`` (the volume of its n-dimensional velocity
    ellipsoid), with the same gradient formula (``K = J (JᵀJ)⁻¹``). A rank-deficient ``J`` (see
    :data:`RANK_TOL`) gives ``γ = 0`` and a zero gradient, never NaN.

    Parameters
    ----------
    J: (m, n) Jacobian (m = 6 for twists), or a stack (k, m, n) of k chains of equal size
        (one LAPACK call for all of them — e.g. both arms in one tick).
    dJ: (n, m, n) with ``dJ[j] = ∂J/∂q_j`` (see :func:`serial_jacobian_derivative`), or a
        stack (k, n, m, n).

    Returns:
    -------
    ``(γ, ∇γ)``: a float and an (n,) array, or (k,) and (k, n) arrays for stacked input.
    """
    jac = np.asarray(J, dtype=float)
    djac = np.asarray(dJ, dtype=float)
    if jac.ndim == 2:
        return _manip_single(jac, djac)
    nb, m, n = jac.shape
    if djac.shape != (nb, n, m, n):
        raise ValueError(f"dJ must have shape {(nb, n, m, n)}, got {djac.shape}")
    wide = n >= m
    jt = jac.transpose(0, 2, 1)
    gram = jac @ jt if wide else jt @ jac
    k = gram.shape[-1]
    det = np.linalg.det(gram)
    mean = np.trace(gram, axis1=1, axis2=2) / k
    ok = (mean > 0.0) & (det > RANK_TOL * mean**k)
    gamma = np.sqrt(det * ok)
    if not ok.all():
        gram = np.where(ok[:, None, None], gram, np.eye(k))
    kmat = np.linalg.solve(gram, jac) if wide else np.linalg.solve(gram, jt).transpose(0, 2, 1)
    grad = (djac.reshape(nb, n, m * n) @ kmat.reshape(nb, m * n, 1))[..., 0] * gamma[:, None]
    return gamma, grad


def _manip_single(jac: F64, djac: F64) -> tuple[float, F64]:
    m, n = jac.shape
    if djac.shape != (n, m, n):
        raise ValueError(f"dJ must have shape {(n, m, n)}, got {djac.shape}")
    wide = n >= m
    gram = jac @ jac.T if wide else jac.T @ jac
    k = gram.shape[0]
    det = float(np.linalg.det(gram))
    mean = float(gram.trace()) / k
    if not (mean > 0.0 and det > RANK_TOL * mean**k):
        return 0.0, np.zeros(n)
    gamma = math.sqrt(det)
    kmat = np.linalg.solve(gram, jac) if wide else np.linalg.solve(gram, jac.T).T
    return gamma, (djac.reshape(n, m * n) @ kmat.reshape(m * n)) * gamma


# (ad_ξᵀ k)_c = Σ_ab _ADT[c, 6a + b] ξ_a k_b: ad_ξ[b, c] = Σ_a ξ_a _AD_MAP[a, 6b + c].
_ADT = np.ascontiguousarray(_AD_MAP.reshape(6, 6, 6).transpose(2, 0, 1).reshape(6, 36))

_LATER: dict[tuple[int, ...], F64] = {}


def _later_mask(n: int, groups: ArrayLike | None) -> F64:
    """``L[i, j] = 1`` when column i sits at a later chain position than column j (cached)."""
    key = (n,) if groups is None else (n, *np.asarray(groups).tolist())
    m = _LATER.get(key)
    if m is None:
        g = np.arange(n) if groups is None else np.asarray(groups)
        if g.shape != (n,):
            raise ValueError(f"groups must have shape ({n},), got {g.shape}")
        m = (g[:, None] > g[None, :]).astype(float)
        _LATER[key] = m
    return m


def serial_manipulability(J: ArrayLike, groups: ArrayLike | None = None) -> tuple[Any, F64]:
    """``(γ, ∇γ)`` of a serial chain's spatial Jacobian: Eq. (9) with Appendix II, Lemma 1
    folded in, without forming ``∂J/∂q``.

    Same value as ``manipulability_and_gradient(J, serial_jacobian_derivative(J, groups))``.
    With ``K = μ⁻¹ J`` (``K = J (JᵀJ)⁻¹`` for a chain of fewer than 6 columns),
    ``∂γ/∂q_j = γ Σ_i K_i · ∂ξ'_i/∂q_j`` and Lemma 1 gives ``∂ξ'_i/∂q_j = [ξ'_j, ξ'_i] =
    −ad_{ξ'_i} ξ'_j`` for columns i after j, so

        ``∂γ/∂q_j = −γ ξ'_j · Σ_{i after j} ad_{ξ'_i}ᵀ K_i``,

    one 6-vector per column and a suffix sum: O(n) products instead of the (n, 6, n) table.
    ``μ`` is factored and solved by one LAPACK call (``dposv``: Cholesky ``μ = UᵀU``,
    ``γ = Π diag(U)``, ``K`` by the two triangular solves): on 6×6 matrices the call overhead
    of ``det`` and ``solve`` is the cost. ``J`` may be a stack (k, 6, n) of chains of equal
    size (e.g. both arms), giving (k,) and (k, n). Rank deficiency (see :data:`RANK_TOL`)
    gives ``γ = 0`` and a zero gradient.
    """
    jac = np.asarray(J, dtype=float)
    if jac.ndim == 3:
        out = [serial_manipulability(j, groups) for j in jac]
        return np.array([g for g, _ in out]), np.array([d for _, d in out]).reshape(
            jac.shape[0], -1
        )
    m, n = jac.shape
    if m != 6:
        raise ValueError(f"a spatial Jacobian has 6 rows, got {m}")
    gammas, grad = serial_fold(jac, (n,), _later_mask(n, groups))
    return gammas[0], grad


_BLOCKS: dict[tuple[object, ...], F64] = {}


def block_later(sizes: tuple[int, ...], groups: Sequence[ArrayLike | None] | None = None) -> F64:
    """The block-diagonal :func:`_later_mask` of chains of ``sizes`` columns side by side
    (``groups[c]``: chain c's column positions, as for :func:`serial_manipulability`; default
    every column its own position).
    """
    gs = list(groups) if groups is not None else [None] * len(sizes)
    key: tuple[object, ...] = (
        sizes,
        *(None if g is None else tuple(np.asarray(g).tolist()) for g in gs),
    )
    m = _BLOCKS.get(key)
    if m is None:
        n = sum(sizes)
        m = np.zeros((n, n))
        o = 0
        for s, g in zip(sizes, gs, strict=True):
            m[o : o + s, o : o + s] = _later_mask(s, g)
            o += s
        _BLOCKS[key] = m
    return m


def serial_manipulabilities(jacs: Sequence[F64]) -> list[tuple[float, F64]]:
    """:func:`serial_manipulability` of several serial chains (no grouped columns), e.g. both
    arms of one tick: the fold of Eq. (9) done once for all of them, their columns side by side
    with a block-diagonal "later" mask.
    """
    sizes = tuple(int(j.shape[1]) for j in jacs)
    jcat = np.concatenate(jacs, axis=1) if len(jacs) > 1 else np.asarray(jacs[0])
    gammas, grad = serial_fold(jcat, sizes, block_later(sizes))
    out: list[tuple[float, F64]] = []
    o = 0
    for g, s in zip(gammas, sizes, strict=True):
        out.append((g, grad[o : o + s]))
        o += s
    return out


_LAPACK: list[Any] = []


def lapack() -> Any:
    """Scipy's LAPACK wrappers, loaded on first use without ``scipy.linalg``
    (:mod:`vkctask.model.lapack`).
    """
    if not _LAPACK:
        from vkctask.model.lapack import load

        _LAPACK.append(load())
    return _LAPACK[0]


def serial_fold(jcat: F64, sizes: tuple[int, ...], later: F64) -> tuple[list[float], F64]:
    """``(γ_c, ∇γ)`` of serial chains whose (6, n_c) spatial Jacobians sit side by side in
    ``jcat`` (``sizes`` their column counts), ``later`` the (n, n) mask ``L[i, j] = 1`` when
    column i comes after column j in the same chain (see :func:`serial_manipulability`).

    Per chain one ``dposv`` gives ``U`` (``γ = Π diag U``) and ``K = μ⁻¹ J`` scaled by ``−γ``;
    then, for all chains at once, ``w_i = ad_{ξ'_i}ᵀ K_i`` is one
    product with the constant (6, 36) map, the suffix sums one product with ``later``, and
    ``∇γ_j = ξ'_j · Σ_{i>j} w_i``. The rank test (:data:`RANK_TOL`) reads ``tr μ`` as the
    sum of the chain's squared entries, all chains' column norms from one product.
    """
    lapack_ = _LAPACK[0] if _LAPACK else lapack()
    gammas: list[float] = []
    ks: list[F64] = []
    norms = _ONES6.dot(jcat * jcat).tolist()  # ‖ξ'_i‖², so tr(JJᵀ) = tr(JᵀJ) = Σ_i ‖ξ'_i‖²
    o = 0
    for n in sizes:
        jac = jcat if len(sizes) == 1 else jcat[:, o : o + n]
        wide = n >= 6
        k = 6 if wide else n
        gram = jac.dot(jac.T) if wide else jac.T.dot(jac)
        chol, x, info = lapack_.dposv(gram, jac if wide else jac.T)
        gamma = math.prod(chol.diagonal().tolist()) if info == 0 else 0.0
        mean = sum(norms[o : o + n]) / k
        if mean > 0.0 and gamma * gamma > RANK_TOL * mean**k:
            x *= -gamma  # dposv's own solution array
            ks.append(x if wide else x.T)
        else:
            gamma = 0.0
            ks.append(np.zeros((6, n)))
        gammas.append(gamma)
        o += n
    kmat = ks[0] if len(ks) == 1 else np.concatenate(ks, axis=1)
    n = jcat.shape[1]
    outer = (jcat[:, None, :] * kmat[None, :, :]).reshape(36, n)
    return gammas, _ONES6.dot(_ADT.dot(outer).dot(later) * jcat)


_ONES6 = np.ones(6)
