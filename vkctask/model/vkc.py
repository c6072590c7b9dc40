"""The virtual kinematic chain (VKC, Sec. II-C/D): virtual joints from the torso frame F_t to the
virtual end-effector F_v.

Model (product of exponentials, everything in the parent frame F_t)::

    g_tv(χ) = G_1(χ_1) G_2(χ_2) ⋯ G_m(χ_m) · g_tv0

* prismatic joint, axis ``a``: ``G = exp(ξ̂ χ)``, ``ξ = (a, 0)``;
* revolute joint, axis ``a`` through ``p``: ``G = exp(ξ̂ χ)``, ``ξ = (p × a, a)``;
* spherical (ball) joint with centre ``c``: ``G = [[R, c − R c], [0, 1]]``, ``R ∈ SO(3)`` stored
  as a matrix. Its velocity coordinates are the angular velocity ``ω`` about the x, y, z axes of
  the frame at its place in the chain (F_t's axes when only prismatic joints precede it, as in
  the paper's 3 prismatic + spherical VKC): ``Ṙ = ω̂ R``, integrated as ``R ← exp(ω̂ dt) R`` — no
  gimbal lock. Its three Jacobian columns are the rotations about those axes through the
  (current) centre, ``Ad_{G_1⋯G_{k−1}} (c × e_i, e_i)``.

``g_tv0`` (the anchor) is the pose of F_v at χ = 0; by default revolute points and ball centres
are its origin (the initial F_v origin), so the ball rotates F_v about its own origin.

The spatial Jacobian ``J^t_tv`` (6 × nv, ``V^t_tv = J^t_tv χ̇``) has columns
``Ad_{G_1⋯G_{k−1}} ξ_k`` (Appendix II, Eq. (15)) and its derivative follows Appendix II, Lemma 1
with the ball's three coordinates sharing one chain position; for the ball, "∂/∂χ_j" is the
derivative along its velocity coordinate, ``R → exp(ε ê_j) R``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from vkctask.errors import ModelError
from vkctask.model.chain import serial_jacobian_derivative
from vkctask.model.lie import (
    exp_so3,
    half_rotation,
    quat_to_matrix,
    quaternion_from_rotation,
    skew,
)
from vkctask.types import FloatArray as F64

_KINDS = ("prismatic", "revolute", "spherical")


@dataclass(frozen=True)
class VirtualJoint:
    """One virtual joint. ``axis`` (unit) for prismatic/revolute; ``point`` (parent frame, at
    χ = 0) for revolute/spherical, ``None`` = the anchor's origin (initial F_v origin).
    """

    name: str
    kind: str
    axis: F64 | None = None
    point: F64 | None = None

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ModelError(f"virtual joint {self.name!r}: unknown kind {self.kind!r}")
        if self.kind != "spherical":
            if self.axis is None:
                raise ModelError(f"virtual joint {self.name!r}: {self.kind} needs an axis")
            a = np.asarray(self.axis, dtype=float).reshape(3)
            n = float(np.linalg.norm(a))
            if not np.isfinite(n) or n < 1e-12:
                raise ModelError(f"virtual joint {self.name!r}: axis must be a nonzero 3-vector")
            object.__setattr__(self, "axis", a / n)
        if self.point is not None:
            object.__setattr__(self, "point", np.asarray(self.point, dtype=float).reshape(3))

    @property
    def nv(self) -> int:
        """Number of velocity coordinates of this joint (3 for a spherical joint)."""
        return 3 if self.kind == "spherical" else 1

    @property
    def coordinate_names(self) -> list[str]:
        """Names of this joint's velocity coordinates."""
        if self.kind == "spherical":
            return [f"{self.name}_x", f"{self.name}_y", f"{self.name}_z"]
        return [self.name]


def prismatic(name: str, axis: ArrayLike) -> VirtualJoint:
    """A virtual prismatic joint along ``axis`` (parent frame)."""
    return VirtualJoint(name, "prismatic", axis=np.asarray(axis, dtype=float))


def revolute(name: str, axis: ArrayLike, point: ArrayLike | None = None) -> VirtualJoint:
    """A virtual revolute joint about ``axis`` through ``point`` (parent frame, default: the
    initial F_v origin).
    """
    return VirtualJoint(
        name,
        "revolute",
        axis=np.asarray(axis, dtype=float),
        point=None if point is None else np.asarray(point, dtype=float),
    )


def spherical(name: str, point: ArrayLike | None = None) -> VirtualJoint:
    """A virtual ball joint centred at ``point`` (default: the initial F_v origin); velocity
    coordinates ``name_x, name_y, name_z`` (angular velocity).
    """
    return VirtualJoint(
        name, "spherical", point=None if point is None else np.asarray(point, dtype=float)
    )


@dataclass
class VkcState:
    """VKC positions: scalar joints' values (chain order) and each ball's rotation matrix."""

    positions: F64
    rotations: F64 = field(default_factory=lambda: np.zeros((0, 3, 3)))

    def copy(self) -> VkcState:
        """An independent copy of the state."""
        return VkcState(self.positions.copy(), self.rotations.copy())

    def to_vector(self) -> F64:
        """Flat vector: scalar joints, then a quaternion ``(x, y, z, w)`` per ball (logging;
        :func:`~vkctask.model.lie.quaternion_from_rotation` on each ball's nine entries, the
        vector built once from floats).
        """
        if not self.rotations.shape[0]:
            return self.positions.copy()
        out = self.positions.tolist()
        for r in self.rotations.reshape(-1, 9).tolist():
            out += quaternion_from_rotation(*r)
        return np.array(out)

    @classmethod
    def from_vector(cls, vector: ArrayLike, n_spherical: int) -> VkcState:
        """Inverse of :meth:`to_vector` (quaternions are normalised)."""
        v = np.asarray(vector, dtype=float)
        ns = v.size - 4 * n_spherical
        if ns < 0:
            raise ModelError(f"VKC state vector of length {v.size} is too short")
        quats = v[ns:].reshape(n_spherical, 4)
        rots = np.array([quat_to_matrix(q) for q in quats]).reshape(n_spherical, 3, 3)
        return cls(v[:ns].copy(), rots)


def midpoint_frame(g_te1: ArrayLike, g_te2: ArrayLike) -> F64:
    """F_v of Sec. II-B: ``t = (t1 + t2)/2``, ``R = R1 · R_½`` with ``R_½`` the half rotation of
    ``R1ᵀ R2`` (same axis, half angle).
    """
    g1 = np.asarray(g_te1, dtype=float)
    g2 = np.asarray(g_te2, dtype=float)
    out = np.eye(4)
    out[:3, 3] = 0.5 * (g1[:3, 3] + g2[:3, 3])
    out[:3, :3] = g1[:3, :3] @ half_rotation(g1[:3, :3].T @ g2[:3, :3])
    return out


class VirtualChain:
    """The VKC from F_t (parent) to F_v; see the module docstring for the model."""

    def __init__(self, joints: Sequence[VirtualJoint], anchor: ArrayLike):
        self._spec = list(joints)
        names: list[str] = []
        for j in self._spec:
            names.extend(j.coordinate_names)
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelError(f"duplicate VKC coordinate names: {dup}")
        self.names = names
        self.nv = len(names)
        self.n_scalar = sum(1 for j in self._spec if j.kind != "spherical")
        self.n_spherical = sum(1 for j in self._spec if j.kind == "spherical")
        groups: list[int] = []
        for pos, j in enumerate(self._spec):
            groups.extend([pos] * j.nv)
        self.groups = np.array(groups, dtype=np.int64)
        # The fused closed form (:meth:`pose_and_jacobian`): the leading prismatic joints move
        # F_v by ``A χ_pre`` (A: their axes as columns) and their Jacobian columns are the
        # constant ``(a, 0)``; a ball right after them has the constant angular block ``I``.
        npre = 0
        while npre < len(self._spec) and self._spec[npre].kind == "prismatic":
            npre += 1
        self._npre = npre
        self._pre_axes = (
            np.array([j.axis for j in self._spec[:npre]], dtype=float).reshape(npre, 3).T.copy()
        )
        jac0 = np.zeros((6, self.nv))
        jac0[:3, :npre] = self._pre_axes
        if npre < len(self._spec) and self._spec[npre].kind == "spherical":
            jac0[3:, npre : npre + 3] = np.eye(3)
        self._jac0 = jac0
        self._g0 = np.zeros((4, 4))
        self._g0[3, 3] = 1.0
        #: the paper's shape, prismatic joints then one ball: :meth:`pose_and_jacobian` has a
        #: closed form without a loop
        self._pre_ball = npre == len(self._spec) - 1 and self._spec[-1].kind == "spherical"
        self._set_anchor(np.asarray(anchor, dtype=float))

    def _set_anchor(self, anchor: F64) -> None:
        if anchor.shape != (4, 4):
            raise ModelError(f"VKC anchor must be a 4×4 pose, got shape {anchor.shape}")
        self.anchor = anchor.copy()
        origin = anchor[:3, 3]
        self._points = [
            (origin.copy() if j.point is None else j.point) if j.kind != "prismatic" else None
            for j in self._spec
        ]
        if self._pre_ball:
            ball = self._points[-1]
            assert ball is not None
            self._ball = ball
            self._ball_to_anchor = anchor[:3, 3] - ball  # t_0 − c_0, fixed on the ball
            #: F_v on the ball's frame (R_0, t_0 − c_0), so g_tv = (R_b, c) · this
            self._anchor_on_ball = np.eye(4)
            self._anchor_on_ball[:3, :3] = anchor[:3, :3]
            self._anchor_on_ball[:3, 3] = self._ball_to_anchor

    @property
    def joints(self) -> list[VirtualJoint]:
        """The virtual joints, parent first."""
        return list(self._spec)

    @classmethod
    def from_midpoint(
        cls, joints: Sequence[VirtualJoint], g_te1: ArrayLike, g_te2: ArrayLike
    ) -> VirtualChain:
        """A VKC whose F_v at χ = 0 is the midpoint frame of the two tool frames (Sec. II-B),
        both given in the parent frame F_t.
        """
        return cls(joints, midpoint_frame(g_te1, g_te2))

    def set_pose(self, g_tv: ArrayLike) -> VkcState:
        """Re-anchor so that the zero state gives ``g_tv`` ("set from a desired pose"); default
        revolute points and ball centres move to its origin. Returns the zero state.
        """
        self._set_anchor(np.asarray(g_tv, dtype=float))
        return self.zero_state()

    def zero_state(self) -> VkcState:
        """The state at χ = 0 (F_v at the anchor)."""
        return VkcState(np.zeros(self.n_scalar), np.tile(np.eye(3), (self.n_spherical, 1, 1)))

    def state_from_vector(self, vector: ArrayLike) -> VkcState:
        """The state of a position vector (as :meth:`VkcState.to_vector` writes it)."""
        return VkcState.from_vector(vector, self.n_spherical)

    def _check(self, state: VkcState) -> None:
        if state.positions.shape != (self.n_scalar,) or state.rotations.shape != (
            self.n_spherical,
            3,
            3,
        ):
            raise ModelError(
                f"VKC state has {state.positions.shape} positions and {state.rotations.shape} "
                f"rotations; expected ({self.n_scalar},) and ({self.n_spherical}, 3, 3)"
            )

    def _factors(self, state: VkcState) -> list[tuple[F64, F64]]:
        """(R, t) of each joint's factor ``G_k``."""
        out: list[tuple[F64, F64]] = []
        si = bi = 0
        for j, p in zip(self._spec, self._points, strict=True):
            if j.kind == "prismatic":
                assert j.axis is not None
                out.append((np.eye(3), j.axis * state.positions[si]))
                si += 1
            elif j.kind == "revolute":
                assert j.axis is not None and p is not None
                r = exp_so3(j.axis * state.positions[si])
                out.append((r, p - r @ p))
                si += 1
            else:
                assert p is not None
                r = state.rotations[bi]
                out.append((r, p - r @ p))
                bi += 1
        return out

    def pose(self, state: VkcState) -> F64:
        """``g_tv`` (4×4) in the parent frame: ``G_1 ⋯ G_n · g_tv0``.

        The product of the factors (:meth:`_factors`) in closed form: a prismatic factor only
        moves ``t`` (``t += R a χ``), a revolute or ball factor ``(R_k, p − R_k p)`` composes
        ``t += R (p − R_k p)``, ``R ← R R_k``; while ``R`` is still the identity (the prismatic
        joints before the first rotation) the products with it are skipped. The same numbers
        as multiplying the factors (``tests/model/test_vkc.py``), without a 3×3 identity per
        joint.
        """
        self._check(state)
        r: F64 | None = None  # rotation so far (None: the identity)
        t = np.zeros(3)
        si = bi = 0
        for j, p in zip(self._spec, self._points, strict=True):
            if j.kind == "prismatic":
                assert j.axis is not None
                d = j.axis * state.positions[si]
                si += 1
                t += d if r is None else r @ d
                continue
            assert p is not None
            if j.kind == "revolute":
                assert j.axis is not None
                rk = exp_so3(j.axis * state.positions[si])
                si += 1
            else:
                rk = state.rotations[bi]
                bi += 1
            tk = p - rk @ p
            t += tk if r is None else r @ tk
            r = rk if r is None else r @ rk
        g = np.zeros((4, 4))
        g[3, 3] = 1.0
        if r is None:
            g[:3, :3] = self.anchor[:3, :3]
            g[:3, 3] = t + self.anchor[:3, 3]
        else:
            g[:3, :3] = r @ self.anchor[:3, :3]
            g[:3, 3] = t + r @ self.anchor[:3, 3]
        return g

    def jacobian(self, state: VkcState) -> F64:
        """Spatial Jacobian ``J^t_tv`` (6 × nv) in the parent frame: ``V^t_tv = J χ̇``.

        Column(s) of joint k: ``Ad_{G_1⋯G_{k−1}} ξ_k``, i.e. the joint's axis and point carried
        by the preceding factors (a ball: the three axes of the frame at its place, through its
        current centre).
        """
        self._check(state)
        jac = np.zeros((6, self.nv))
        r: F64 | None = None  # rotation of G_1⋯G_{k−1} (None: identity, the common case)
        t = np.zeros(3)
        col = si = bi = 0
        last = len(self._spec) - 1
        for k, (j, p) in enumerate(zip(self._spec, self._points, strict=True)):
            if j.kind == "prismatic":
                assert j.axis is not None
                a = j.axis if r is None else r @ j.axis
                jac[:3, col] = a
                if k < last:
                    t = t + a * state.positions[si]
                col += 1
                si += 1
                continue
            assert p is not None
            c = t + (p if r is None else r @ p)  # current centre / point on the axis
            if j.kind == "revolute":
                assert j.axis is not None
                a = j.axis if r is None else r @ j.axis
                jac[3:, col] = a
                jac[:3, col] = skew(c) @ a
                rk = exp_so3(j.axis * state.positions[si]) if k < last else None
                col += 1
                si += 1
            else:
                axes = np.eye(3) if r is None else r
                jac[3:, col : col + 3] = axes
                jac[:3, col : col + 3] = skew(c) @ axes
                rk = state.rotations[bi]
                col += 3
                bi += 1
            if k < last and rk is not None:
                # G_k = (R_k, p − R_k p): t ← t + r (p − R_k p), r ← r R_k
                rp = rk @ p
                t = t + ((p - rp) if r is None else r @ (p - rp))
                r = rk if r is None else r @ rk
        return jac

    def pose_and_jacobian(self, state: VkcState) -> tuple[F64, F64]:
        """``(g_tv, J^t_tv)`` in one pass: :meth:`pose` and :meth:`jacobian` (the readable
        reference, which the tests hold this to) fused, in closed form for the run-time tick.

        The leading prismatic joints contribute ``t = A χ_pre`` (one product; ``A`` their axes)
        and their constant Jacobian columns ``(a, 0)`` (copied from a template built once, with
        the identity angular block of a ball right after them). The joints after them go
        through the same composition as :meth:`pose` (``t += R (p − R_k p)``, ``R ← R R_k``),
        each column ``Ad_{G_1⋯G_{k−1}} ξ_k`` written from the running ``(R, t)``. For the
        paper's VKC (three prismatic joints, then a ball) that is: ``t``, the ball's centre
        ``c = t + p``, its columns ``(S(c), I)``, and ``g_tv = (R R_0, t + p − R p + R t_0)``.
        """
        self._check(state)
        pos = state.positions
        npre = self._npre
        if self._pre_ball:
            # c = A χ + c_0 (the ball's centre), columns (a, 0) and (S(c), I),
            # g_tv = (R R_0, c + R (t_0 − c_0))
            c = self._pre_axes.dot(pos) + self._ball if npre else self._ball.copy()
            x, y, z = c.tolist()
            jac = self._jac0.copy()  # (a, 0) and the ball's (·, I)
            jac[0, npre + 1] = -z
            jac[0, npre + 2] = y
            jac[1, npre] = z
            jac[1, npre + 2] = -x
            jac[2, npre] = -y
            jac[2, npre + 1] = x
            # g_tv = (R_b, c) · (R_0, t_0 − c_0): one 4×4 product
            g = self._g0.copy()  # the bottom row (0, 0, 0, 1)
            g[:3, :3] = state.rotations[0]
            g[:3, 3] = c
            return g.dot(self._anchor_on_ball), jac
        t = self._pre_axes @ pos[:npre] if npre else np.zeros(3)
        jac = self._jac0.copy()
        r: F64 | None = None  # rotation so far (None: the identity)
        col = si = npre
        bi = 0
        for j, p in zip(self._spec[npre:], self._points[npre:], strict=True):
            if j.kind == "prismatic":
                assert j.axis is not None
                a = j.axis if r is None else r @ j.axis
                jac[:3, col] = a
                t = t + a * pos[si]
                col += 1
                si += 1
                continue
            assert p is not None
            c = t + (p if r is None else r @ p)  # current centre / point on the axis
            if j.kind == "revolute":
                assert j.axis is not None
                a = j.axis if r is None else r @ j.axis
                jac[3:, col] = a
                jac[:3, col] = skew(c) @ a
                rk = exp_so3(j.axis * pos[si])
                col += 1
                si += 1
            else:
                if r is None:  # the angular block is the template's identity
                    jac[:3, col : col + 3] = skew(c)
                else:
                    jac[3:, col : col + 3] = r
                    jac[:3, col : col + 3] = skew(c) @ r
                rk = state.rotations[bi]
                col += 3
                bi += 1
            tk = p - rk @ p
            t = t + (tk if r is None else r @ tk)
            r = rk if r is None else r @ rk
        g = np.zeros((4, 4))
        g[3, 3] = 1.0
        if r is None:
            g[:3, :3] = self.anchor[:3, :3]
            g[:3, 3] = t + self.anchor[:3, 3]
        else:
            g[:3, :3] = r @ self.anchor[:3, :3]
            g[:3, 3] = t + r @ self.anchor[:3, 3]
        return g, jac

    def jacobian_derivative(self, state: VkcState) -> F64:
        """``∂J^t_tv/∂χ`` (nv, 6, nv), ``[j] = ∂J/∂χ_j`` (Appendix II, Lemma 1, ball coordinates
        sharing one position).
        """
        return serial_jacobian_derivative(self.jacobian(state), self.groups)

    def integrate(self, state: VkcState, chidot: ArrayLike, dt: float) -> VkcState:
        """Scalar joints ``χ += χ̇ dt``; each ball ``R ← exp(ω̂ dt) R`` (then re-orthonormalised).

        ``exp`` is pinocchio's ``exp3`` (Rodrigues in C++; :func:`~vkctask.model.lie.exp_so3`
        is the readable reference the tests hold it to), so a tick's step costs a few
        products.
        """
        self._check(state)
        v = np.asarray(chidot, dtype=float)
        if v.shape != (self.nv,):
            raise ModelError(f"chidot must have shape ({self.nv},), got {v.shape}")
        pos = state.positions.copy()
        rots = state.rotations.copy()
        exp3 = _EXP3[0] if _EXP3 else _exp3()
        si = bi = col = 0
        for j in self._spec:
            if j.kind == "spherical":
                r = exp3(v[col : col + 3] * dt).dot(rots[bi])
                # one Newton step of the polar decomposition keeps R orthonormal to rounding
                rots[bi] = 1.5 * r - 0.5 * r.dot(r.T).dot(r)
                bi += 1
                col += 3
            else:
                pos[si] += v[col] * dt
                si += 1
                col += 1
        return VkcState(pos, rots)


_EXP3: list[Callable[[F64], F64]] = []


def _exp3() -> Callable[[F64], F64]:
    """``exp(ŵ)`` for the tick's integration: pinocchio's ``exp3`` (the run-time kinematics
    engine's), or :func:`~vkctask.model.lie.exp_so3` without pinocchio; looked up once.
    """
    try:
        import pinocchio

        fn: Callable[[F64], F64] = pinocchio.exp3
    except ImportError:  # pragma: no cover - pin is a runtime dependency
        fn = exp_so3
    _EXP3.append(fn)
    return fn
