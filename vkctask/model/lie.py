"""SO(3) and SE(3) in the Murray–Li–Sastry convention (twist ``[v; ω]``, translation first).

Every function here works on plain numpy arrays:

* a rotation is a (3, 3) orthonormal matrix, a pose ``g = (t, R)`` a (4, 4) homogeneous matrix;
* a twist ``ξ = [v; ω]`` is a 6-vector and ``ξ̂ = [[ω̂, v], [0, 0]]`` its 4×4 matrix;
* ``Ad_g = [[R, S(t) R], [0, R]]`` (Sec. II-A of the paper), ``Ad_g⁻¹ = [[Rᵀ, −Rᵀ S(t)], [0, Rᵀ]]``;
* the Lie bracket is ``[ξa, ξb] = (ωa × vb − ωb × va, ωa × ωb)`` (the twist of ``ξ̂a ξ̂b − ξ̂b ξ̂a``;
  Appendix II, Lemma 1 — see ``docs/math.md`` for the sign printed in the paper);
* a quaternion is ``(x, y, z, w)`` (vector part first, scalar last).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from vkctask.types import FloatArray as F64

Quaternion = tuple[float, float, float, float]

_SMALL = 1e-8


# skew(w).ravel() = w @ _SKEW_MAP (the Levi-Civita symbol as a 3 × 9 matrix)
_SKEW_MAP = np.zeros((3, 9))
for _i, _j, _k, _sgn in ((0, 1, 2, 1.0), (1, 2, 0, 1.0), (2, 0, 1, 1.0)):
    # S(w)[j, k] = −ε_ijk w_i: S[1, 2] = −w0, S[2, 1] = w0, ...
    _SKEW_MAP[_i, 3 * _j + _k] = -_sgn
    _SKEW_MAP[_i, 3 * _k + _j] = _sgn


def skew(w: ArrayLike) -> F64:
    """``S(w)``: the skew-symmetric matrix with ``S(w) x = w × x``."""
    return (np.asarray(w, dtype=float) @ _SKEW_MAP).reshape(3, 3)


def skew3(x: float, y: float, z: float) -> F64:
    """``S((x, y, z))`` from three floats: six element writes into a zero matrix, which on a
    3×3 is cheaper than any numpy product or array construction (the tick's hot paths).
    """
    s = np.zeros((3, 3))
    s[0, 1] = -z
    s[0, 2] = y
    s[1, 0] = z
    s[1, 2] = -x
    s[2, 0] = -y
    s[2, 1] = x
    return s


def skew_stack(ws: ArrayLike) -> F64:
    """``S(w)`` for every row of an (n, 3) array → (n, 3, 3)."""
    a = np.asarray(ws, dtype=float)
    return (a @ _SKEW_MAP).reshape(a.shape[0], 3, 3)


def unskew(m: ArrayLike) -> F64:
    """The inverse of :func:`skew` (takes the skew-symmetric part of ``m``)."""
    a = np.asarray(m, dtype=float)
    return 0.5 * np.array([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])


def hat(xi: ArrayLike) -> F64:
    """Twist ``[v; ω]`` → 4×4 matrix ``[[ω̂, v], [0, 0]]`` in se(3)."""
    x = np.asarray(xi, dtype=float)
    out = np.zeros((4, 4))
    out[:3, :3] = skew(x[3:])
    out[:3, 3] = x[:3]
    return out


def vee(m: ArrayLike) -> F64:
    """4×4 matrix in se(3) → twist ``[v; ω]`` (the skew part of the rotation block is used)."""
    a = np.asarray(m, dtype=float)
    return np.concatenate([a[:3, 3], unskew(a[:3, :3])])


def cross(a: F64, b: F64) -> F64:
    """Row-wise cross product of two (n, 3) arrays (faster than ``np.cross`` for small n)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def exp_so3(w: ArrayLike) -> F64:
    """``exp(ŵ)``: rotation about ``w/|w|`` by ``|w|`` (Rodrigues; series near zero)."""
    w = np.asarray(w, dtype=float)
    th2 = float(w @ w)
    k = skew(w)
    if th2 < _SMALL**2:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        th = np.sqrt(th2)
        a = np.sin(th) / th
        b = (1.0 - np.cos(th)) / th2
    return np.eye(3) + a * k + b * (k @ k)


def log_so3(r: ArrayLike) -> F64:
    """Rotation vector ``w`` with ``exp(ŵ) = R``, ``|w| ∈ [0, π]``; robust near 0 and π."""
    r = np.asarray(r, dtype=float)
    cos_th = float(np.clip(0.5 * (np.trace(r) - 1.0), -1.0, 1.0))
    s = unskew(r)  # = sin(th) * axis
    sn = float(np.linalg.norm(s))
    th = float(np.arctan2(sn, cos_th))  # accurate at every angle, unlike arccos near 0
    if th < 1e-8:
        return s * (1.0 + th * th / 6.0)
    if np.pi - th > 1e-4:
        return s * (th / sn)
    # Near π: use the symmetric part, R + Rᵀ = 2 cos(th) I + 2 (1 − cos th) k kᵀ.
    b = 0.5 * (r + r.T) - cos_th * np.eye(3)
    i = int(np.argmax(np.diag(b)))
    axis = b[:, i] / np.sqrt(max(b[i, i], 1e-300))
    axis = axis / np.linalg.norm(axis)
    if axis @ s < 0.0:
        axis = -axis
    return np.asarray(axis * th)


def _left_jacobian_coeffs(th2: float) -> tuple[float, float]:
    """Coefficients ``(b, c)`` of ``V = I + b ŵ + c ŵ²`` (SE(3) exponential's translation map)."""
    if th2 < 1e-6:
        return 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
    th = np.sqrt(th2)
    return (1.0 - np.cos(th)) / th2, (th - np.sin(th)) / (th2 * th)


def exp_se3(xi: ArrayLike) -> F64:
    """``exp(ξ̂)`` for a twist ``ξ = [v; ω]`` (MLS Prop. 2.9, any ``|ω|``, series near zero)."""
    x = np.asarray(xi, dtype=float)
    v, w = x[:3], x[3:]
    k = skew(w)
    b, c = _left_jacobian_coeffs(float(w @ w))
    out = np.eye(4)
    out[:3, :3] = exp_so3(w)
    out[:3, 3] = (np.eye(3) + b * k + c * (k @ k)) @ v
    return out


def log_se3(g: ArrayLike) -> F64:
    """Twist ``ξ`` with ``exp(ξ̂) = g``, rotation angle in ``[0, π]``."""
    g = np.asarray(g, dtype=float)
    w = log_so3(g[:3, :3])
    th2 = float(w @ w)
    k = skew(w)
    if th2 < 1e-6:
        vinv = np.eye(3) - 0.5 * k + (1.0 / 12.0 + th2 / 720.0) * (k @ k)
    else:
        th = np.sqrt(th2)
        coef = (1.0 - th * np.sin(th) / (2.0 * (1.0 - np.cos(th)))) / th2
        vinv = np.eye(3) - 0.5 * k + coef * (k @ k)
    return np.concatenate([vinv @ g[:3, 3], w])


def inv_se3(g: ArrayLike) -> F64:
    """``g⁻¹ = (−Rᵀ t, Rᵀ)``."""
    g = np.asarray(g, dtype=float)
    out = np.eye(4)
    rt = g[:3, :3].T
    out[:3, :3] = rt
    out[:3, 3] = -rt @ g[:3, 3]
    return out


def make_pose(r: ArrayLike | None = None, t: ArrayLike | None = None) -> F64:
    """The pose ``(t, R)`` as a 4×4 matrix (identity parts by default)."""
    out = np.eye(4)
    if r is not None:
        out[:3, :3] = np.asarray(r, dtype=float)
    if t is not None:
        out[:3, 3] = np.asarray(t, dtype=float)
    return out


def adjoint(g: ArrayLike) -> F64:
    """``Ad_g = [[R, S(t) R], [0, R]]`` (6×6): maps body twists to spatial twists."""
    g = np.asarray(g, dtype=float)
    r = g[:3, :3]
    out = np.zeros((6, 6))
    out[:3, :3] = r
    out[3:, 3:] = r
    out[:3, 3:] = skew(g[:3, 3]) @ r
    return out


def adjoint_inv(g: ArrayLike) -> F64:
    """``Ad_g⁻¹ = Ad_{g⁻¹} = [[Rᵀ, −Rᵀ S(t)], [0, Rᵀ]]`` (6×6)."""
    g = np.asarray(g, dtype=float)
    rt = g[:3, :3].T
    out = np.zeros((6, 6))
    out[:3, :3] = rt
    out[3:, 3:] = rt
    out[:3, 3:] = -rt @ skew(g[:3, 3])
    return out


# The paper's names: Ad(g) and its inverse.
Ad = adjoint
Ad_inv = adjoint_inv


def ad(xi: ArrayLike) -> F64:
    """``ad_ξ = [[ω̂, v̂], [0, ω̂]]`` (6×6), so that ``ad_ξa ξb = [ξa, ξb]``."""
    return (np.asarray(xi, dtype=float) @ _AD_MAP).reshape(6, 6)


def bracket(xa: ArrayLike, xb: ArrayLike) -> F64:
    """Lie bracket ``[ξa, ξb] = (ωa × vb − ωb × va, ωa × ωb)`` (Appendix II, Lemma 1).

    Broadcasts over leading dimensions of (…, 6) arrays.
    """
    a = np.asarray(xa, dtype=float)
    b = np.asarray(xb, dtype=float)
    va, wa = a[..., :3], a[..., 3:]
    vb, wb = b[..., :3], b[..., 3:]
    return np.concatenate([cross(wa, vb) - cross(wb, va), cross(wa, wb)], axis=-1)


# ad(ξ).ravel() = ξ @ _AD_MAP: ad_ξ = [[ω̂, v̂], [0, ω̂]] is linear in ξ = [v; ω].
_AD_MAP = np.zeros((6, 36))
for _c in range(3):
    _blk = _SKEW_MAP[_c].reshape(3, 3)
    _m_w = np.zeros((6, 6))
    _m_w[:3, :3] = _blk
    _m_w[3:, 3:] = _blk
    _AD_MAP[3 + _c] = _m_w.ravel()
    _m_v = np.zeros((6, 6))
    _m_v[:3, 3:] = _blk
    _AD_MAP[_c] = _m_v.ravel()


def ad_stack(xis: ArrayLike) -> F64:
    """``ad_ξ`` for every column of a (6, n) twist matrix → (n, 6, 6)."""
    a = np.asarray(xis, dtype=float)
    return (a.T @ _AD_MAP).reshape(a.shape[1], 6, 6)


def bracket_table(xis: ArrayLike) -> F64:
    """All pairwise brackets of the columns of a (6, n) twist matrix: ``out[l, :, k] =
    [ξ_l, ξ_k]`` (n, 6, n), as two matrix products (no Python loop).
    """
    a = np.asarray(xis, dtype=float)
    n = a.shape[1]
    out: F64 = ((a.T @ _AD_MAP).reshape(6 * n, 6) @ a).reshape(n, 6, n)
    return out


def half_rotation(r: ArrayLike) -> F64:
    """``R_½``: the rotation about the same axis as ``R`` by half its angle (Sec. II-B footnote).

    The angle is taken in ``[0, π]``; at exactly π the axis sign is the one :func:`log_so3` picks.
    """
    return exp_so3(0.5 * log_so3(r))


def rpy_to_matrix(rpy: ArrayLike) -> F64:
    """URDF roll-pitch-yaw: ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    roll, pitch, yaw = np.asarray(rpy, dtype=float)
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def quat_to_matrix(q: ArrayLike) -> F64:
    """Quaternion ``(x, y, z, w)`` → rotation matrix (normalised first; zero quaternion → error)."""
    x, y, z, w = np.asarray(q, dtype=float)
    n = x * x + y * y + z * z + w * w
    if n < 1e-300:
        raise ValueError("zero quaternion")
    s = 2.0 / n
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


def quaternion_from_rotation(
    r00: float,
    r01: float,
    r02: float,
    r10: float,
    r11: float,
    r12: float,
    r20: float,
    r21: float,
    r22: float,
) -> Quaternion:
    """Unit quaternion ``(x, y, z, w)`` of a rotation matrix, by Shepperd's method.

    Shepperd (1978): of the four squared components, ``4w² = 1 + tr R``, ``4x² = 1 + 2R00 − tr R``
    (and likewise for y, z), take the square root of the largest one and get the other three from
    the off-diagonal sums and differences. The divisor is then at least 1/2, so the result is
    accurate for every rotation, including half-turns where the trace formula alone loses all
    precision. The result is normalised (a slightly non-orthonormal input still gives a unit
    quaternion) and has ``w ≥ 0`` (``q`` and ``−q`` are the same rotation).
    """
    trace = r00 + r11 + r22
    if trace >= r00 and trace >= r11 and trace >= r22:
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * r00 - trace, 0.0))
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * r11 - trace, 0.0))
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * r22 - trace, 0.0))
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        norm = -norm
    return x / norm, y / norm, z / norm, w / norm


def matrix_to_quat(r: ArrayLike) -> F64:
    """Rotation matrix → unit quaternion ``(x, y, z, w)`` with ``w ≥ 0`` (Shepperd's method,
    :func:`quaternion_from_rotation` on the matrix's nine entries).
    """
    m = np.asarray(r, dtype=float)
    return np.array(quaternion_from_rotation(*m[:3, :3].ravel().tolist()))


def orthonormalize(r: F64) -> F64:
    """The nearest rotation to ``r`` (polar decomposition through the SVD)."""
    u, _, vt = np.linalg.svd(r)
    out = u @ vt
    if np.linalg.det(out) < 0.0:
        u[:, -1] = -u[:, -1]
        out = u @ vt
    return np.asarray(out, dtype=float)


def quaternions_from_rotations(r: ArrayLike) -> F64:
    """:func:`quaternion_from_rotation` (Shepperd's method, ``w ≥ 0``, normalised) of a stack
    of rotation matrices (…, 3, 3) → (…, 4) ``(x, y, z, w)``: the same branch per matrix,
    chosen with masks instead of ``if``, for logging a block of ticks at once.

    When every matrix of the stack takes the same branch (a block of near-identity rotations,
    such as the closed loop's error, all take the ``w`` one) only that branch is computed:
    the same operations on the same numbers, so the same quaternions bit for bit as the masked
    form (``tests/sim/test_blocks.py``), ~6× faster on 50 rotations (measured).
    """
    m = np.asarray(r, dtype=float)
    r00, r01, r02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    r10, r11, r12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    r20, r21, r22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    trace = r00 + r11 + r22
    b_w = (trace >= r00) & (trace >= r11) & (trace >= r22)
    b_x = ~b_w & (r00 >= r11) & (r00 >= r22)
    b_y = ~b_w & ~b_x & (r11 >= r22)
    if b_w.all():
        s = 2.0 * np.sqrt(np.maximum(1.0 + trace, 0.0))
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif b_x.all():
        s = 2.0 * np.sqrt(np.maximum(1.0 + (2.0 * r00 - trace), 0.0))
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif b_y.all():
        s = 2.0 * np.sqrt(np.maximum(1.0 + (2.0 * r11 - trace), 0.0))
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    elif not (b_w | b_x | b_y).any():
        s = 2.0 * np.sqrt(np.maximum(1.0 + (2.0 * r22 - trace), 0.0))
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    else:
        return _quaternions_masked(m)
    norm = np.sqrt(w * w + x * x + y * y + z * z)
    norm = np.where(w < 0.0, -norm, norm)
    return np.stack([x / norm, y / norm, z / norm, w / norm], axis=-1)


def _quaternions_masked(m: F64) -> F64:
    """:func:`quaternions_from_rotations` of a stack whose matrices take several branches."""
    r00, r01, r02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    r10, r11, r12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    r20, r21, r22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    trace = r00 + r11 + r22
    b_w = (trace >= r00) & (trace >= r11) & (trace >= r22)
    b_x = ~b_w & (r00 >= r11) & (r00 >= r22)
    b_y = ~b_w & ~b_x & (r11 >= r22)
    big = np.select([b_w, b_x, b_y], [trace, 2.0 * r00 - trace, 2.0 * r11 - trace])
    big = np.where(b_w | b_x | b_y, big, 2.0 * r22 - trace)
    s = 2.0 * np.sqrt(np.maximum(1.0 + big, 0.0))
    quarter = 0.25 * s
    d21, d02, d10 = r21 - r12, r02 - r20, r10 - r01
    s01, s02, s12 = r01 + r10, r02 + r20, r12 + r21
    b_z = ~(b_w | b_x | b_y)
    w = np.select([b_w, b_x, b_y, b_z], [quarter, d21 / s, d02 / s, d10 / s])
    x = np.select([b_w, b_x, b_y, b_z], [d21 / s, quarter, s01 / s, s02 / s])
    y = np.select([b_w, b_x, b_y, b_z], [d02 / s, s01 / s, quarter, s12 / s])
    z = np.select([b_w, b_x, b_y, b_z], [d10 / s, s02 / s, s12 / s, quarter])
    norm = np.sqrt(w * w + x * x + y * y + z * z)
    norm = np.where(w < 0.0, -norm, norm)
    return np.stack([x / norm, y / norm, z / norm, w / norm], axis=-1)
