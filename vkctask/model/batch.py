"""Forward kinematics of many configurations at once (the numpy reference's batched form), for
work that needs every link's pose of a block of ticks, such as the log's ``/tf``.

Same products as :meth:`RobotModel.forward_reference`, with a leading axis over the
configurations: ``M_b = O_b exp(ξ̂_b q_b)`` (Rodrigues through the precomputed basis) for all
bodies and ticks in one product, then one batched matrix product per body down the tree.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from vkctask.errors import ModelError
from vkctask.types import FloatArray as F64

if TYPE_CHECKING:
    from vkctask.model.robot import RobotModel


def link_poses_batch(model: RobotModel, q: ArrayLike) -> F64:
    """Pose in the root frame of every link for each row of ``q`` (B, nq) → (B, links, 4, 4)
    in ``model.links`` order: :meth:`Kinematics.link_poses` of each configuration.
    """
    qs = np.asarray(q, dtype=float)
    nb = model._nb
    val = (qs[:, model._b_q] * model._b_mult + model._b_off)[:, :, None]  # (B, nb, 1)
    coef = np.sin(val * model._coef_scale + model._coef_phase) + val * model._coef_lin
    m = (coef[:, :, None, :] @ model._basis).reshape(qs.shape[0], nb, 4, 4)
    t = np.empty((qs.shape[0], nb + 1, 4, 4))
    t[:, 0] = np.eye(4)
    for b, p in model._plan:
        if p < 0:
            t[:, b + 1] = m[:, b]
        else:
            np.matmul(t[:, p + 1], m[:, b], out=t[:, b + 1])
    return np.asarray(t[:, model._link_body + 1] @ model._link_offset)


class LinkPoses:
    """:func:`link_poses_batch` of some links only (``links``: indices in ``model.links``
    order): the same products, for the bodies on the way from the root to those links alone
    (e.g. the torso's pose needs the base's joints, not the arms'). ``LinkPoses(model,
    links)(q)`` → (B, len(links), 4, 4): the same numbers as ``link_poses_batch(model,
    q)[:, links]`` (``tests/model/test_batch.py``).
    """

    def __init__(self, model: RobotModel, links: ArrayLike) -> None:
        idx = np.asarray(links, dtype=np.int64).reshape(-1)
        lb = model._link_body[idx]
        need = np.zeros(model._nb, dtype=bool)
        for b in lb.tolist():
            if b >= 0:
                need[b] = True
                need |= model._anc[:, b]
        sub = np.flatnonzero(need)  # parents before children, as in model._plan
        pos = {int(b): i for i, b in enumerate(sub.tolist())}
        self._sub = sub
        self._plan = [(i, pos.get(int(model._b_parent[b]), -1)) for i, b in enumerate(sub.tolist())]
        self._take = np.array([pos[int(b)] + 1 if b >= 0 else 0 for b in lb.tolist()])
        self._offset = model._link_offset[idx]
        self._basis = model._basis[sub]
        self._q, self._mult, self._off = model._b_q[sub], model._b_mult[sub], model._b_off[sub]
        self._model = model

    def __call__(self, q: ArrayLike) -> F64:
        """The links' poses in the root frame for each row of ``q`` (B, nq)."""
        model = self._model
        qs = np.asarray(q, dtype=float)
        n = len(self._sub)
        val = (qs[:, self._q] * self._mult + self._off)[:, :, None]  # (B, n, 1)
        coef = np.sin(val * model._coef_scale + model._coef_phase) + val * model._coef_lin
        m = (coef[:, :, None, :] @ self._basis).reshape(qs.shape[0], n, 4, 4)
        t = np.empty((qs.shape[0], n + 1, 4, 4))
        t[:, 0] = np.eye(4)
        for i, p in self._plan:
            if p < 0:
                t[:, i + 1] = m[:, i]
            else:
                np.matmul(t[:, p + 1], m[:, i], out=t[:, i + 1])
        return np.asarray(t[:, self._take] @ self._offset)


def _quat_mul(a: F64, b: F64) -> F64:
    """Hamilton product of quaternions ``(x, y, z, w)``."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def _quat(r: F64) -> F64:
    from vkctask.model.lie import quaternion_from_rotation

    return np.array(quaternion_from_rotation(*np.asarray(r, dtype=float)[:3, :3].ravel().tolist()))


class EdgePoses:
    """The pose of each child link relative to its parent link (``/tf``'s edges) for a block
    of configurations, from the one joint between them rather than from two world poses.

    ``EdgePoses(model, parents, children)`` (link indices in ``model.links`` order, one pair
    per edge). The child link of an edge sits on the parent link's body (a fixed or locked
    joint between them: a constant pose, computed once) or on a body whose parent body is
    the parent link's (one joint ``b``): with the parent link's offset ``O_p`` on its body and
    the child's ``O_c`` on ``b``, ``g_pc = O_p⁻¹ M_b(θ) O_c`` with ``M_b = O_b exp(ξ̂_b θ)``
    (:func:`link_poses_batch`'s ``[1, sin θ, cos θ, d]`` form, so ``g_pc`` is that combination
    of four constant matrices). Its rotation's quaternion is ``sin(θ/2) P + cos(θ/2) Q`` for a
    revolute joint (``q(O_p⁻¹ O_b) ⊗ (sin(θ/2) a, cos(θ/2)) ⊗ q(O_c)``, linear in the
    half-angle's sine and cosine) and constant for a prismatic one. A URDF edge is one joint,
    so every edge is of one of the two kinds (:class:`ModelError` otherwise).

    The same poses as ``g_p⁻¹ g_c`` of :func:`link_poses_batch` and the same quaternions as
    :func:`~vkctask.model.lie.quaternions_from_rotations` of their rotations (``w ≥ 0``,
    normalised) up to rounding (``tests/model/test_batch.py``: 1e-13; a quaternion whose
    ``w`` is 0 to rounding may come out as the other of ``q`` and ``−q``).
    """

    def __init__(self, model: RobotModel, parents: ArrayLike, children: ArrayLike) -> None:
        par = np.asarray(parents, dtype=np.int64)
        chi = np.asarray(children, dtype=np.int64)
        lb, off = model._link_body, model._link_offset
        basis = model._basis.reshape(model._nb, 4, 4, 4)
        const: list[int] = []
        joint: list[int] = []
        for e, (ip, ic) in enumerate(zip(par.tolist(), chi.tolist(), strict=True)):
            bp, bc = int(lb[ip]), int(lb[ic])
            if bp == bc:
                const.append(e)
            elif bc >= 0 and int(model._b_parent[bc]) == bp:
                joint.append(e)
            else:
                raise ModelError(
                    f"link {model.links[ic]!r} is not one joint below link {model.links[ip]!r}"
                )
        self.n = len(par)
        self._par, self._chi = par, chi
        inv_p = [np.linalg.inv(off[ip]) for ip in par.tolist()]
        # constant edges: pose and quaternion once
        self._const = np.array(const, dtype=np.int64)
        g_const = [inv_p[e] @ off[chi[e]] for e in const]
        self._const_t = np.array([g[:3, 3] for g in g_const]).reshape(-1, 3)
        self._const_q = np.array([_quat(g) for g in g_const]).reshape(-1, 4)
        # one joint: g = Σ_k coef_k W_k; revolute quaternion sin(θ/2) P + cos(θ/2) Q
        self._joint = np.array(joint, dtype=np.int64)
        bodies = [int(lb[chi[e]]) for e in joint]
        self._body = np.array(bodies, dtype=np.int64)
        w = np.array(
            [
                [inv_p[e] @ basis[b, k] @ off[chi[e]] for k in range(4)]
                for e, b in zip(joint, bodies, strict=True)
            ]
        ).reshape(-1, 4, 4, 4)
        self._w_t = w[:, :, :3, 3]  # (J, 4 coefficients, 3)
        rev = ~model._b_prism[self._body] if bodies else np.zeros(0, dtype=bool)
        self._rev = rev
        p_q, q_q = [], []
        for e, b, r in zip(joint, bodies, rev.tolist(), strict=True):
            left = _quat(inv_p[e] @ model._b_origin[b])
            right = _quat(off[chi[e]])
            if r:
                a = model._b_axis[b]
                p_q.append(_quat_mul(_quat_mul(left, np.array([a[0], a[1], a[2], 0.0])), right))
                q_q.append(_quat_mul(left, right))
            else:  # prismatic: the rotation is constant
                p_q.append(np.zeros(4))
                q_q.append(_quat(inv_p[e] @ model._b_origin[b] @ off[chi[e]]))
        self._p = np.array(p_q).reshape(-1, 4)
        self._q = np.array(q_q).reshape(-1, 4)
        self._model = model

    def translations_and_quaternions(self, q: ArrayLike) -> F64:
        """Each edge's translation and quaternion ``(x, y, z, w)`` with ``w ≥ 0`` for each
        row of ``q`` (B, nq) → (B, edges, 7).
        """
        model = self._model
        qs = np.asarray(q, dtype=float)
        nb = qs.shape[0]
        out = np.empty((nb, self.n, 7))
        if self._const.size:
            out[:, self._const, :3] = self._const_t
            out[:, self._const, 3:] = self._const_q
        if self._joint.size:
            b = self._body
            val = qs[:, model._b_q[b]] * model._b_mult[b] + model._b_off[b]  # (B, J)
            coef = np.sin(val[:, :, None] * model._coef_scale + model._coef_phase) + (
                val[:, :, None] * model._coef_lin
            )  # (B, J, 4): [1, sin θ, cos θ, d]
            out[:, self._joint, :3] = np.einsum("bjk,jki->bji", coef, self._w_t)
            half = 0.5 * val[:, :, None]
            quat = np.sin(half) * self._p + np.cos(half) * self._q  # prismatic: P = 0
            quat /= np.sqrt((quat * quat).sum(axis=2))[:, :, None] * np.where(
                quat[:, :, 3:] < 0.0, -1.0, 1.0
            )
            out[:, self._joint, 3:] = quat
        return out
