"""The robot model: URDF joint tree → forward kinematics and Jacobians by product of exponentials.

Conventions (Murray–Li–Sastry, see ``docs/math.md``): a pose ``g_ab`` maps frame-b coordinates
to frame a; a twist is ``[v; ω]`` (translation first); the spatial velocity of ``g_ab`` is
``V^a_ab = (ġ g⁻¹)^∨``. Frames are the URDF's link names. With ``planar_base=True`` the model adds
a root link ``world`` and joints ``base_x`` (prismatic along world x), ``base_y`` (prismatic
along world y) and ``base_theta`` (revolute about z, wrapped like a continuous joint) above the
URDF's root link, through the intermediate links ``base_x_link`` and ``base_y_link``.

Build-time work (everything that does not depend on ``q``) is done once in
:meth:`RobotModel.from_tree`: fixed and locked joints are folded into constant transforms, each
movable joint keeps its axis, its constant "origin" transform from its parent moving body, and
the Rodrigues terms of its axis. :meth:`RobotModel.forward` then computes, in one pass per tick,
all moving-body poses (the exponentials of all joints batched) and all joint screws in the root
frame; every Jacobian, derivative and manipulability is a few small matrix products on top.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vkctask.errors import ModelError
from vkctask.model.chain import manipulability_and_gradient
from vkctask.model.lie import _SKEW_MAP, bracket_table, skew
from vkctask.urdf import UrdfJoint, UrdfTree, load_urdf

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

PLANAR_BASE_JOINTS = ("base_x", "base_y", "base_theta")
PLANAR_BASE_LINKS = ("world", "base_x_link", "base_y_link")

JacobianKind = str  # "spatial" | "body" | "point"
_KINDS = ("spatial", "body", "point")


def _unknown(kind: str, name: str, candidates: Iterable[str]) -> ModelError:
    cands = list(candidates)
    close = difflib.get_close_matches(str(name), cands, n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    return ModelError(f"unknown {kind} {name!r}{hint}")


def _local_motion(joint_type: str, axis: F64, value: float) -> F64:
    """``exp(ξ̂_local value)`` of a joint about/along its axis in its own frame."""
    out = np.eye(4)
    if joint_type == "prismatic":
        out[:3, 3] = axis * value
    else:
        k = skew(axis)
        out[:3, :3] = np.eye(3) + np.sin(value) * k + (1.0 - np.cos(value)) * (k @ k)
    return out


def wrap_angle(x: ArrayLike) -> F64:
    """Wrap angles to ``(−π, π]``."""
    a = np.asarray(x, dtype=float)
    return np.asarray(np.pi - np.mod(np.pi - a, 2.0 * np.pi))


@dataclass(frozen=True)
class JacobianHandle:
    """A Jacobian request resolved to indices once (no name lookups per tick).

    ``inst`` are the moving bodies (joint instances, mimic joints included) on the path between
    ``ref`` and ``frame``; column ``c`` of the Jacobian is ``Σ_k mix_c[k, c] η_k`` where ``η_k``
    is body k's screw expressed in ``ref`` (sign −1 for bodies on the ``ref`` side of the path,
    mimic multiplier included). ``coef[l, k]`` is ``A(l, k) − A(l, ref)`` (A = "is an ancestor
    of"), the tree form of Appendix II, Lemma 1: ``∂η_k/∂(body l) = coef[l, k] [η_l, η_k]``.
    """

    frame: str
    ref: str
    joints: tuple[str, ...]
    frame_id: int
    ref_id: int
    inst: I64
    mix_c: F64
    mix_d: F64
    coef: F64
    direct: bool
    coef3: F64  # coef shaped (p, 1, p), to scale a bracket table

    @property
    def n(self) -> int:
        return len(self.joints)


class Kinematics:
    """Everything computed once per tick by :meth:`RobotModel.forward` for one ``q``.

    ``body_poses[b]`` is the pose in the root frame of moving body b (the child frame of its
    joint); ``screws[:, b]`` its joint's spatial screw ``ξ'_b = Ad_{g_{root,b}} ξ_b`` in the
    root frame (MLS spatial Jacobian column, Appendix II, Eq. (15)).
    """

    def __init__(self, model: RobotModel, q: F64, body_poses: F64, screws: F64):
        self.model = model
        self.q = q
        self.body_poses = body_poses
        self.screws = screws
        self._pose_cache: dict[int, F64] = {}
        self._adinv_cache: dict[int, F64] = {}

    # -- poses ---------------------------------------------------------------------------
    def _pose_id(self, fid: int) -> F64:
        g = self._pose_cache.get(fid)
        if g is None:
            m = self.model
            b = int(m._link_body[fid])
            if b < 0:
                g = m._link_offset[fid]
            elif m._link_identity[fid]:
                g = self.body_poses[b]
            else:
                g = self.body_poses[b] @ m._link_offset[fid]
            self._pose_cache[fid] = g
        return g

    def pose(self, frame: str | int) -> F64:
        """``g_{root,frame}`` (4×4). ``frame`` is a link name or :meth:`RobotModel.frame_id`."""
        fid = frame if isinstance(frame, int) else self.model.frame_id(frame)
        return self._pose_id(fid).copy()

    def relative_pose(self, frame: str | int, ref: str | int) -> F64:
        """``g_{ref,frame} = g_{root,ref}⁻¹ g_{root,frame}``."""
        m = self.model
        fid = frame if isinstance(frame, int) else m.frame_id(frame)
        rid = ref if isinstance(ref, int) else m.frame_id(ref)
        return _inv_times(self._pose_id(rid), self._pose_id(fid))

    def link_poses(self) -> F64:
        """Pose in the root frame of every link, stacked ``(len(model.links), 4, 4)`` in
        ``model.links`` order (for logging)."""
        m = self.model
        ext = np.concatenate([np.eye(4)[None], self.body_poses], axis=0)
        return np.asarray(ext[m._link_body + 1] @ m._link_offset)

    def all_poses(self) -> dict[str, F64]:
        """Pose in the root frame of every link, by name (for logging)."""
        allp = self.link_poses()
        return {name: allp[i] for i, name in enumerate(self.model.links)}

    # -- Jacobians -----------------------------------------------------------------------
    def _adinv(self, rid: int) -> F64 | None:
        if rid == self.model._root_id:
            return None
        a = self._adinv_cache.get(rid)
        if a is None:
            g = self._pose_id(rid)
            rt = g[:3, :3].T
            a = np.zeros((6, 6))
            a[:3, :3] = rt
            a[3:, 3:] = rt
            a[:3, 3:] = -rt @ skew(g[:3, 3])
            self._adinv_cache[rid] = a
        return a

    def _inst_screws(self, h: JacobianHandle) -> F64:
        """Screws of the handle's bodies expressed in ``ref`` (6, p)."""
        eta = self.screws[:, h.inst]
        a = self._adinv(h.ref_id)
        return eta if a is None else a @ eta

    def jacobian(
        self,
        frame: str | JacobianHandle,
        kind: JacobianKind = "spatial",
        joints: Sequence[str] | None = None,
        ref: str | None = None,
    ) -> F64:
        """Jacobian of ``g_{ref,frame}`` over ``joints`` (default: all of ``q``; ``ref``: root).

        ``kind``:

        * ``"spatial"`` (6×n): MLS spatial Jacobian, ``V^ref_{ref,frame} = J q̇`` with
          ``V = ((d/dt g_{ref,frame}) g_{ref,frame}⁻¹)^∨`` — valid also when ``ref`` is not an
          ancestor of ``frame`` (``J = Ad_{g_ref}⁻¹ (J_frame − J_ref)``, Eq. (1));
        * ``"body"`` (6×n): ``V^frame_{ref,frame} = (g⁻¹ ġ)^∨ = Ad_g⁻¹ J_spatial``;
        * ``"point"`` (3×n): ``d t_{ref,frame}/dq`` in ``ref`` (velocity of the frame's origin),
          ``J_v − S(t) J_ω``.

        Columns of joints not on the path between ``ref`` and ``frame`` are zero. A mimic
        joint adds ``multiplier ×`` its screw to its master's column.
        """
        h = (
            frame
            if isinstance(frame, JacobianHandle)
            else self.model.jacobian_handle(frame, joints, ref)
        )
        if kind == "spatial" and h.direct:
            return self._inst_screws(h)
        if kind not in _KINDS:
            raise ModelError(f"unknown Jacobian kind {kind!r}; expected one of {_KINDS}")
        if h.inst.size == 0:
            jac = np.zeros((6, h.n))
        else:
            eta = self._inst_screws(h)
            jac = eta if h.direct else eta @ h.mix_c
        if kind == "spatial":
            return jac
        g = _inv_times(self._pose_id(h.ref_id), self._pose_id(h.frame_id))
        if kind == "point":
            return np.asarray(jac[:3] - skew(g[:3, 3]) @ jac[3:])
        rt = g[:3, :3].T
        out = np.empty_like(jac)
        out[3:] = rt @ jac[3:]
        out[:3] = rt @ (jac[:3] - skew(g[:3, 3]) @ jac[3:])
        return out

    def jacobian_derivative(
        self,
        frame: str | JacobianHandle,
        joints: Sequence[str] | None = None,
        ref: str | None = None,
    ) -> F64:
        """``∂J/∂q`` of the spatial Jacobian of ``g_{ref,frame}`` over ``joints``: (n, 6, n),
        ``[j] = ∂J/∂q_j``, by Lie brackets (Appendix II, Lemma 1), not finite differences.

        Tree form of the lemma: with ``η_k`` the screws in ``ref``,
        ``∂η_k/∂q_l = ([l before k] − [l above ref]) [η_l, η_k]``; for a serial chain with
        ``ref`` an ancestor this is ``[ξ'_l, ξ'_k]`` for ``l < k`` and 0 otherwise.
        """
        h = (
            frame
            if isinstance(frame, JacobianHandle)
            else self.model.jacobian_handle(frame, joints, ref)
        )
        n = h.n
        if h.inst.size == 0:
            return np.zeros((n, 6, n))
        eta = self._inst_screws(h)
        br = bracket_table(eta)  # [l, :, k] = [η_l, η_k]
        br *= h.coef3
        if h.direct:
            return np.asarray(br)
        return np.asarray(np.einsum("ld,lak,kc->dac", h.mix_d, br, h.mix_c))

    def manipulability(
        self,
        frame: str | JacobianHandle,
        joints: Sequence[str] | None = None,
        ref: str | None = None,
    ) -> tuple[float, F64]:
        """``(γ, ∂γ/∂q)`` of the spatial Jacobian of ``g_{ref,frame}`` over ``joints`` (Eq. (9);
        see :func:`vkctask.model.chain.manipulability_and_gradient`). γ does not depend on the
        frame the Jacobian is expressed in (``det Ad = 1``)."""
        h = (
            frame
            if isinstance(frame, JacobianHandle)
            else self.model.jacobian_handle(frame, joints, ref)
        )
        return manipulability_and_gradient(self.jacobian(h), self.jacobian_derivative(h))

    def manipulabilities(self, handles: Sequence[JacobianHandle]) -> list[tuple[float, F64]]:
        """:meth:`manipulability` for several chains at once (e.g. both arms in one tick);
        chains with the same number of joints share one batched LAPACK call."""
        out: list[tuple[float, F64]] = [(0.0, np.zeros(0))] * len(handles)
        groups: dict[int, list[int]] = {}
        for i, h in enumerate(handles):
            groups.setdefault(h.n, []).append(i)
        for n, idx in groups.items():
            if len(idx) == 1:
                h = handles[idx[0]]
                out[idx[0]] = manipulability_and_gradient(
                    self.jacobian(h), self.jacobian_derivative(h)
                )
                continue
            jac = np.empty((len(idx), 6, n))
            djac = np.empty((len(idx), n, 6, n))
            for r, i in enumerate(idx):
                jac[r] = self.jacobian(handles[i])
                djac[r] = self.jacobian_derivative(handles[i])
            gam, grad = manipulability_and_gradient(jac, djac)
            for r, i in enumerate(idx):
                out[i] = (float(gam[r]), grad[r])
        return out


def _inv_times(a: F64, b: F64) -> F64:
    """``a⁻¹ b`` for poses."""
    rt = a[:3, :3].T
    out = np.empty((4, 4))
    out[:3, :3] = rt @ b[:3, :3]
    out[:3, 3] = rt @ (b[:3, 3] - a[:3, 3])
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


class RobotModel:
    """Kinematic model of a robot (tree of revolute, continuous, prismatic, fixed, mimic joints).

    Attributes
    ----------
    joint_names: movable joints in ``q`` order: the planar base first (``base_x``, ``base_y``,
        ``base_theta``), then the URDF's movable joints that are neither locked nor mimic, in
        depth-first tree order (children in URDF declaration order).
    links: every frame (link) name; ``root``: ``"world"`` with a planar base, else the URDF root.
    lower, upper, velocity_limit: per ``q`` coordinate (±inf where unbounded).
    is_continuous: continuous joints (and ``base_theta``) — unbounded, wrapped to (−π, π].
    """

    # -- construction --------------------------------------------------------------------
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        planar_base: bool = False,
        locked: Mapping[str, float] | None = None,
        velocity_limits: Mapping[str, float] | None = None,
    ) -> RobotModel:
        """Load a URDF (through :func:`vkctask.urdf.load_urdf`) and build the model.

        ``locked`` holds joints fixed at the given value (they leave ``q``; e.g. the PR2 torso
        lift in the paper's 17-DOF setup). ``velocity_limits`` overrides limits by joint name
        (e.g. the planar base's, which the URDF does not have: default unbounded).
        """
        return cls.from_tree(
            load_urdf(path), planar_base=planar_base, locked=locked, velocity_limits=velocity_limits
        )

    @classmethod
    def from_tree(
        cls,
        tree: UrdfTree,
        planar_base: bool = False,
        locked: Mapping[str, float] | None = None,
        velocity_limits: Mapping[str, float] | None = None,
    ) -> RobotModel:
        """Build the model from a parsed :class:`~vkctask.urdf.UrdfTree` (see :meth:`from_urdf`)."""
        return cls(tree, planar_base=planar_base, locked=locked, velocity_limits=velocity_limits)

    def __init__(
        self,
        tree: UrdfTree,
        planar_base: bool = False,
        locked: Mapping[str, float] | None = None,
        velocity_limits: Mapping[str, float] | None = None,
    ) -> None:
        """Build the model (prefer :meth:`from_urdf` / :meth:`from_tree`)."""
        self.name = tree.name
        self.planar_base = planar_base
        locked = dict(locked or {})
        for jn in locked:
            j = tree.joints.get(jn)
            if j is None:
                raise _unknown("locked joint", jn, tree.joints)
            if not j.movable:
                raise ModelError(f"cannot lock joint {jn!r}: it is {j.type}, not movable")
            if j.mimic_joint is not None:
                raise ModelError(f"cannot lock mimic joint {jn!r}; lock its master instead")
        self.locked = {k: float(v) for k, v in locked.items()}
        if planar_base:
            clash = [n for n in PLANAR_BASE_JOINTS if n in tree.joints]
            clash += [n for n in PLANAR_BASE_LINKS if n in tree.links]
            if clash:
                raise ModelError(
                    f"URDF {tree.source or tree.name!r} already has {clash}; planar_base adds them"
                )

        # Resolve mimic chains to (ultimate master, multiplier, offset).
        def resolve(j: UrdfJoint) -> tuple[str, float, float]:
            mult, off, seen = 1.0, 0.0, {j.name}
            cur = j
            while cur.mimic_joint is not None:
                # q_j = mult q_cur + off and q_cur = m q_master + o
                off += mult * cur.mimic_offset
                mult *= cur.mimic_multiplier
                master = tree.joints[cur.mimic_joint]
                if master.name in seen:
                    raise ModelError(f"mimic cycle through joint {j.name!r}")
                seen.add(master.name)
                if not master.movable:
                    raise ModelError(f"joint {j.name!r} mimics non-movable joint {master.name!r}")
                cur = master
            return cur.name, mult, off

        children: dict[str, list[UrdfJoint]] = {}
        for j in tree.joints.values():
            children.setdefault(j.parent, []).append(j)

        # Moving bodies (joint instances). Body = (name, urdf type, parent body, origin, axis).
        b_name: list[str] = []
        b_prism: list[bool] = []
        b_parent: list[int] = []
        b_origin: list[F64] = []
        b_axis: list[F64] = []
        b_master: list[str] = []
        b_mult: list[float] = []
        b_off: list[float] = []
        link_body: dict[str, int] = {}
        link_offset: dict[str, F64] = {}
        link_parent: dict[str, str | None] = {}
        link_order: list[str] = []

        def add_body(name: str, prism: bool, parent: int, origin: F64, axis: F64) -> int:
            b_name.append(name)
            b_prism.append(prism)
            b_parent.append(parent)
            b_origin.append(origin)
            b_axis.append(axis)
            b_master.append(name)
            b_mult.append(1.0)
            b_off.append(0.0)
            return len(b_name) - 1

        root_body = -1
        if planar_base:
            ex, ey, ez = np.eye(3)
            link_order += list(PLANAR_BASE_LINKS)
            link_body["world"], link_offset["world"], link_parent["world"] = -1, np.eye(4), None
            bx = add_body("base_x", True, -1, np.eye(4), ex)
            link_body["base_x_link"], link_offset["base_x_link"] = bx, np.eye(4)
            link_parent["base_x_link"] = "world"
            by = add_body("base_y", True, bx, np.eye(4), ey)
            link_body["base_y_link"], link_offset["base_y_link"] = by, np.eye(4)
            link_parent["base_y_link"] = "base_x_link"
            root_body = add_body("base_theta", False, by, np.eye(4), ez)
            link_parent[tree.root] = "base_y_link"
        else:
            link_parent[tree.root] = None

        # Depth-first (preorder) over the URDF tree, children in declaration order; a joint's
        # body is created when its child link is visited, so q follows each branch in turn.
        link_order.append(tree.root)
        link_body[tree.root], link_offset[tree.root] = root_body, np.eye(4)
        stack: list[UrdfJoint] = list(reversed(children.get(tree.root, [])))
        while stack:
            j = stack.pop()
            body, offset = link_body[j.parent], link_offset[j.parent]
            link_parent[j.child] = j.parent
            master, mult, off = resolve(j) if j.movable else (j.name, 1.0, 0.0)
            if not j.movable or master in self.locked:
                value = mult * self.locked[master] + off if j.movable else 0.0
                fixed = offset @ j.origin
                if j.movable and value != 0.0:
                    fixed = fixed @ _local_motion(j.type, j.axis, value)
                child_body, child_offset = body, fixed
            else:
                child_body = add_body(
                    j.name, j.type == "prismatic", body, offset @ j.origin, j.axis
                )
                b_master[child_body], b_mult[child_body], b_off[child_body] = master, mult, off
                child_offset = np.eye(4)
            link_order.append(j.child)
            link_body[j.child], link_offset[j.child] = child_body, child_offset
            stack.extend(reversed(children.get(j.child, [])))

        # q coordinates: non-mimic bodies in body order.
        self.joint_names = [n for n, m in zip(b_name, b_master, strict=True) if n == m]
        self._index = {n: i for i, n in enumerate(self.joint_names)}
        self.links = link_order
        self._frame_index = {n: i for i, n in enumerate(link_order)}
        self.root = "world" if planar_base else tree.root
        self._root_id = self._frame_index[self.root]
        self._link_parent = link_parent
        self._body_names = b_name

        nq = len(self.joint_names)
        lower = np.full(nq, -np.inf)
        upper = np.full(nq, np.inf)
        vel = np.full(nq, np.inf)
        cont = np.zeros(nq, dtype=bool)
        for i, n in enumerate(self.joint_names):
            if n in PLANAR_BASE_JOINTS and planar_base:
                cont[i] = n == "base_theta"
                continue
            j = tree.joints[n]
            cont[i] = j.type == "continuous"
            if not cont[i]:
                lower[i], upper[i] = j.lower, j.upper
            vel[i] = j.velocity
        for n, v in (velocity_limits or {}).items():
            if n not in self._index:
                raise _unknown("joint (velocity limit)", n, self.joint_names)
            if not v > 0:
                raise ModelError(f"velocity limit of {n!r} must be positive, got {v}")
            vel[self._index[n]] = float(v)
        self.lower, self.upper, self.velocity_limit, self.is_continuous = lower, upper, vel, cont

        # Build-time constants of the forward pass.
        nb = len(b_name)
        self._nb = nb
        self._b_parent = np.array(b_parent, dtype=np.int64)
        self._b_q = np.array([self._index[m] for m in b_master], dtype=np.int64)
        self._b_mult = np.array(b_mult)
        self._b_off = np.array(b_off)
        prism = np.array(b_prism, dtype=bool)
        self._b_prism = prism
        self._rev_col = (~prism).astype(float)[:, None]
        origin = np.array(b_origin).reshape(nb, 4, 4)
        axis = np.array(b_axis).reshape(nb, 3)
        self._b_axis = axis
        k = np.array([skew(a) for a in axis]).reshape(nb, 3, 3)
        o_r = origin[:, :3, :3]
        # M_b = O_b exp(ξ̂_b q_b) = O + sin θ · O_R K + (1 − cos θ) · O_R K² + d · (O_R a)
        #     = [1, sin θ, cos θ, d] · [O + O_R K², O_R K, −O_R K², O_R a]   (per joint)
        # with θ = d = q_b; the rows that do not apply to a joint's type are zero, so the
        # coefficients need no masks: one batched product per tick.
        rev = ~prism
        ok2 = o_r @ (k @ k)
        basis = np.zeros((nb, 4, 4, 4))
        basis[:, 0] = origin
        basis[rev, 0, :3, :3] += ok2[rev]
        basis[rev, 1, :3, :3] = (o_r @ k)[rev]
        basis[rev, 2, :3, :3] = -ok2[rev]
        basis[prism, 3, :3, 3] = np.einsum("nij,nj->ni", o_r, axis)[prism]
        self._basis = basis.reshape(nb, 4, 16)
        self._coef_scale = np.array([0.0, 1.0, 1.0, 0.0])
        self._coef_phase = np.array([np.pi / 2, 0.0, np.pi / 2, 0.0])  # sin(x + π/2) = cos x
        self._coef_lin = np.array([0.0, 0.0, 0.0, 1.0])
        self._plan = [(b, int(p)) for b, p in enumerate(b_parent)]
        self._skew_map18 = np.zeros((3, 18))
        self._skew_map18[:, :9] = _SKEW_MAP  # top 3×3 block of a (6, 3) matrix
        self._screw_const = np.zeros((nb, 6, 3))
        self._screw_const[rev, 3:, :] = np.eye(3)
        self._screw_const[prism, :3, :] = np.eye(3)
        # ancestor matrix over bodies: anc[l, k] = body l strictly above body k
        anc = np.zeros((nb, nb), dtype=bool)
        for b, p in enumerate(b_parent):
            if p >= 0:
                anc[:, b] = anc[:, p]
                anc[p, b] = True
        self._anc = anc
        self._link_body = np.array([link_body[n] for n in link_order], dtype=np.int64)
        self._link_offset = np.array([link_offset[n] for n in link_order]).reshape(-1, 4, 4)
        self._link_identity = [bool(np.array_equal(f, np.eye(4))) for f in self._link_offset]
        self._handles: dict[tuple[str, str, tuple[str, ...] | None], JacobianHandle] = {}

    # -- names and indices ---------------------------------------------------------------
    @property
    def nq(self) -> int:
        return len(self.joint_names)

    def index(self, name: str) -> int:
        """Position of joint ``name`` in ``q``."""
        try:
            return self._index[name]
        except KeyError:
            raise self._unknown_joint(name) from None

    def indices(self, names: Iterable[str]) -> I64:
        return np.array([self.index(n) for n in names], dtype=np.int64)

    def _unknown_joint(self, name: str) -> ModelError:
        if name in self._body_names:
            return ModelError(f"joint {name!r} is a mimic joint and not part of q")
        if name in self.locked:
            return ModelError(f"joint {name!r} is locked and not part of q")
        return _unknown("joint", name, self.joint_names)

    def frame_id(self, name: str) -> int:
        """Index of link ``name`` (resolve once, then pass the int to :class:`Kinematics`)."""
        try:
            return self._frame_index[name]
        except KeyError:
            raise _unknown("frame", name, self.links) from None

    def q_from(self, q: ArrayLike | Mapping[str, float], default: ArrayLike | None = None) -> F64:
        """A ``q`` vector from an array (length ``nq``) or a dict by joint name (missing → the
        ``default`` vector's entry, or 0)."""
        if isinstance(q, Mapping):
            out = np.zeros(self.nq) if default is None else self.q_from(default).copy()
            for name, val in q.items():
                out[self.index(name)] = float(val)
            return out
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.nq,):
            raise ModelError(f"q must have shape ({self.nq},) for {self.name!r}, got {arr.shape}")
        return arr

    def _ancestry(self, link: str) -> list[str]:
        out = [link]
        while (p := self._link_parent.get(out[-1])) is not None:
            out.append(p)
        return out

    def is_ancestor(self, ancestor: str, descendant: str) -> bool:
        self.frame_id(ancestor)
        return ancestor in self._ancestry(self.links[self.frame_id(descendant)])

    def _body_chain(self, fid: int) -> list[int]:
        """Bodies from the root down to (and including) the body frame ``fid`` is attached to."""
        b = int(self._link_body[fid])
        out: list[int] = []
        while b >= 0:
            out.append(b)
            b = int(self._b_parent[b])
        return out[::-1]

    def path_joints(self, ancestor_link: str, descendant_link: str) -> list[str]:
        """``q`` joints on the path ``ancestor_link → descendant_link`` (root-first); a mimic joint
        on the path contributes its master. Raises :class:`ModelError` if not an ancestor."""
        aid, did = self.frame_id(ancestor_link), self.frame_id(descendant_link)
        if not self.is_ancestor(ancestor_link, descendant_link):
            raise ModelError(f"link {descendant_link!r} does not descend from {ancestor_link!r}")
        above = set(self._body_chain(aid))
        out: list[str] = []
        for b in self._body_chain(did):
            if b not in above:
                name = self.joint_names[int(self._b_q[b])]
                if name not in out:
                    out.append(name)
        return out

    # -- handles -------------------------------------------------------------------------
    def jacobian_handle(
        self, frame: str, joints: Sequence[str] | None = None, ref: str | None = None
    ) -> JacobianHandle:
        """Resolve a Jacobian request (frame, joints, ref) to indices; cached."""
        key = (frame, ref or self.root, None if joints is None else tuple(joints))
        h = self._handles.get(key)
        if h is not None:
            return h
        fid = self.frame_id(frame)
        rid = self.frame_id(key[1])
        jn = tuple(self.joint_names) if joints is None else tuple(joints)
        cols = [self.index(n) for n in jn]
        if len(set(cols)) != len(cols):
            raise ModelError(f"duplicate joints in {list(jn)}")
        colpos = {c: i for i, c in enumerate(cols)}
        fchain, rchain = self._body_chain(fid), self._body_chain(rid)
        rset, fset = set(rchain), set(fchain)
        signed = [(b, 1.0) for b in fchain if b not in rset]
        signed += [(b, -1.0) for b in rchain if b not in fset]
        signed = [(b, s) for b, s in signed if int(self._b_q[b]) in colpos]
        inst = np.array([b for b, _ in signed], dtype=np.int64)
        p, n = len(signed), len(jn)
        mix_c = np.zeros((p, n))
        mix_d = np.zeros((p, n))
        for r, (b, s) in enumerate(signed):
            c = colpos[int(self._b_q[b])]
            mix_c[r, c] = s * self._b_mult[b]
            mix_d[r, c] = self._b_mult[b]
        above_ref = np.zeros(self._nb, dtype=bool)
        above_ref[rchain] = True
        coef = self._anc[np.ix_(inst, inst)].astype(float) - above_ref[inst].astype(float)[:, None]
        direct = (
            p == n
            and bool(np.array_equal(mix_c, np.eye(n)))
            and bool(np.array_equal(mix_d, np.eye(n)))
        )
        h = JacobianHandle(
            frame=frame,
            ref=key[1],
            joints=jn,
            frame_id=fid,
            ref_id=rid,
            inst=inst,
            mix_c=mix_c,
            mix_d=mix_d,
            coef=coef,
            direct=direct,
            coef3=coef[:, None, :].copy(),
        )
        self._handles[key] = h
        return h

    # -- kinematics ----------------------------------------------------------------------
    def forward(self, q: ArrayLike | Mapping[str, float]) -> Kinematics:
        """All moving-body poses and joint screws for ``q``, in one pass (see the module doc).

        Per joint: ``M_b = O_b exp(ξ̂_b,local q_b)`` with Rodrigues batched over all joints
        (``O_R R = O_R + sin θ O_R K + (1 − cos θ) O_R K²``, the products precomputed), then
        ``g_b = g_parent(b) M_b`` down the tree and ``ξ'_b = (t_b × R_b a_b, R_b a_b)``
        (revolute) or ``(R_b a_b, 0)`` (prismatic).
        """
        qv = self.q_from(q)
        val = (qv[self._b_q] * self._b_mult + self._b_off)[:, None]
        coef = np.sin(val * self._coef_scale + self._coef_phase) + val * self._coef_lin
        m = list((coef[:, None, :] @ self._basis).reshape(self._nb, 4, 4))
        t = np.empty((self._nb, 4, 4))
        tv = list(t)
        matmul = np.matmul
        for b, p in self._plan:
            if p < 0:
                tv[b][...] = m[b]
            else:
                matmul(tv[p], m[b], tv[b])
        w = t[:, :3, :3] @ self._b_axis[:, :, None]  # (nb, 3, 1): R_b a_b
        # ξ'_b = X_b w_b with X_b = [[S(t_b)], [I]] (revolute) or [[I], [0]] (prismatic)
        x = (t[:, :3, 3] @ self._skew_map18 * self._rev_col).reshape(self._nb, 6, 3)
        xi = ((x + self._screw_const) @ w)[:, :, 0].T
        return Kinematics(self, qv, t, xi)

    def fk(self, q: ArrayLike | Mapping[str, float], frame: str) -> F64:
        """Pose of ``frame`` in the root frame, ``g_{root,frame}`` (4×4)."""
        return self.forward(q).pose(frame)

    def relative_pose(self, q: ArrayLike | Mapping[str, float], frame: str, ref: str) -> F64:
        """``g_{ref,frame}`` (4×4)."""
        return self.forward(q).relative_pose(frame, ref)

    def jacobian(
        self,
        q: ArrayLike | Mapping[str, float],
        frame: str,
        kind: JacobianKind = "spatial",
        joints: Sequence[str] | None = None,
        ref: str | None = None,
    ) -> F64:
        """See :meth:`Kinematics.jacobian`."""
        return self.forward(q).jacobian(frame, kind, joints, ref)

    def integrate(self, q: ArrayLike | Mapping[str, float], qdot: ArrayLike, dt: float) -> F64:
        """``q + q̇ dt`` with continuous joints (and ``base_theta``) wrapped to (−π, π].

        The planar base coordinates are world-frame: ``base_x``/``base_y`` are prismatic joints
        along the world x/y axes and ``base_theta`` a revolute joint about z, so ``(ẋ, ẏ)`` are
        world-frame rates and Euler on these coordinates is exact for a q̇ held over dt. (A
        base-frame twist held over dt would trace an arc instead; the controller commands q̇.)
        """
        qv = self.q_from(q)
        qd = np.asarray(qdot, dtype=float)
        if qd.shape != (self.nq,):
            raise ModelError(f"qdot must have shape ({self.nq},), got {qd.shape}")
        out = qv + qd * dt
        out[self.is_continuous] = wrap_angle(out[self.is_continuous])
        return out
