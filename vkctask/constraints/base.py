"""What every task and limit shares: the per-tick context, the row form, and the report.

Every constraint is written over the **full velocity vector** ``u = [q̇; χ̇]`` (the robot's
movable joints in :attr:`RobotModel.joint_names` order, then the VKC's velocity coordinates).
A stage of the controller takes the columns of its own variables and moves the columns of
variables already decided by an earlier stage, times their values, to the right side. So a
constraint never needs to know which stage it is in, and "stage 2 never changes what stage 1
decided" holds by construction.

The row form is that of Sec. IV-D of the paper. For a task ``γ(q, t)`` with target ``γ_d``::

    ∂γ/∂q u + ν ≤ −k((γ − γ_d) + m) − ∂γ/∂t       (inequality, margin m)
    ∂γ/∂q u + ν = −k (γ − γ_d) − ∂γ/∂t            (equality)

Velocity-level tasks ((7), (8)) have no ``γ``: their right side is the commanded velocity.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal, NamedTuple

import numpy as np

from vkctask import native
from vkctask.constraints import rows_native
from vkctask.model import JacobianHandle
from vkctask.model.chain import block_later, serial_fold
from vkctask.model.lie import skew3
from vkctask.model.native_kin import KinBuffers, NativeKin
from vkctask.types import FloatArray, IntArray

if TYPE_CHECKING:
    from vkctask.model import Kinematics, RobotModel, VirtualChain, VkcState

Sense = Literal["eq", "le"]

_NONE = np.zeros(0)


@dataclass(frozen=True)
class Arm:
    """One arm: its name, tool frame and joints (the path torso → tip), as model indices.

    ``handle`` is the model's resolved request for ``J^t_te`` (the tool frame in the torso
    frame over the arm's joints), so a tick never looks names up.
    """

    name: str
    tip: str
    joints: tuple[str, ...]
    index: IntArray  # columns of u
    handle: JacobianHandle


#: A chain of Eq. (9): an arm's index (0, 1), ``"vkc"`` (``J^t_tv``) or ``"extended"`` (``C``).
ManipKey = int | str


@dataclass(frozen=True)
class ManipPlan:
    """One fold of Eq. (9) over several chains side by side, laid out at build time:
    ``parts`` the matrices in order (``"arms"``: both arms' ``J^t_te``, ``"vkc"``, ``"extended"``),
    ``sizes`` and ``later`` what :func:`~vkctask.model.chain.serial_fold` takes, ``entries``
    ``(chain, index of its γ, its gradient's slice)``; ``mimic``: both arms by
    :meth:`Kinematics.manipulabilities` instead (arms with mimic joints).
    """

    parts: tuple[str, ...]
    sizes: tuple[int, ...]
    later: FloatArray
    entries: tuple[tuple[ManipKey, int, slice], ...]
    mimic: bool


@dataclass
class DualArm:
    """The branching robot as the controller sees it (Sec. II-C): fixed for a run.

    ``base`` is the common serial chain ``q_s`` (root → torso), ``arms`` the two branches, and
    ``chain`` the VKC (``None`` for the master-slave and naive methods, which have no χ).
    Without a VKC, F_v rides on tool frame 1: ``g_e1v`` is where (``g_{e1,v}``, fixed at the
    start). The grasp's task targets are not here: they live on the tasks that hold them
    (:class:`Grasp`, :class:`~vkctask.constraints.closed_loop.ClosedLoop`,
    :class:`~vkctask.constraints.coordination.Coordination`).

    At construction it resolves, once, what :class:`TickContext` reads every tick: the frame
    indices of the torso and the tool frames, the Jacobian handle of the torso over the base
    joints, and (when both arms' handles are direct, i.e. no mimic joint on an arm) the
    model's screw columns of both arms side by side, so both arm Jacobians are one product.
    """

    model: RobotModel
    torso: str
    base_joints: tuple[str, ...]
    base_index: IntArray
    arms: tuple[Arm, Arm]
    chain: VirtualChain | None
    vkc_index: IntArray
    g_e1v: FloatArray  # (4, 4): F_v in tool frame 1 (read only when there is no VKC)
    nu: int  # len(u)
    torso_id: int = field(init=False)
    tip_ids: tuple[int, int] = field(init=False)
    base_handle: JacobianHandle = field(init=False)
    #: Body columns of both arms (arm 1's, then arm 2's; a slice when they are contiguous),
    #: or ``None`` if an arm is not direct.
    arm_inst: IntArray | slice | None = field(init=False)
    arm_sizes: tuple[int, int] = field(init=False)
    #: The memo keys of the generic :meth:`TickContext.jacobian` / :meth:`relative_pose` that
    #: the per-tick arm and base quantities answer (so a kind asking by name gets them too).
    fast_keys: dict[tuple[object, ...], tuple[str, int]] = field(init=False)
    #: The chains whose Eq. (9) the built objectives read (:meth:`request_manipulability`):
    #: a tick folds them all at once (:meth:`TickContext.manipulability`).
    manip_plan: ManipPlan = field(init=False)
    #: ``(manip_plan, kernel)``: the native tick (:meth:`native_kin`) bound for that plan
    _native: tuple[ManipPlan, NativeKin | None] | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        m = self.model
        self.torso_id = m.frame_id(self.torso)
        self.tip_ids = (m.frame_id(self.arms[0].tip), m.frame_id(self.arms[1].tip))
        self.base_handle = m.jacobian_handle(self.torso, self.base_joints, m.root)
        h1, h2 = self.arms[0].handle, self.arms[1].handle
        inst = np.concatenate([h1.inst, h2.inst]) if h1.direct and h2.direct else None
        if inst is not None and np.array_equal(inst, np.arange(inst[0], inst[0] + inst.size)):
            self.arm_inst = slice(int(inst[0]), int(inst[0]) + inst.size)  # a view, no gather
        else:
            self.arm_inst = inst
        self.arm_sizes = (h1.n, h2.n)
        keys: dict[tuple[object, ...], tuple[str, int]] = {
            ("pose", self.torso, None): ("torso", 0),
            (self.torso, "spatial", self.base_joints, m.root): ("base", 0),
            (self.torso, "spatial", self.base_joints, None): ("base", 0),
        }
        keys[("pose", self.arms[1].tip, self.arms[0].tip)] = ("tools", 0)
        for k, a in enumerate(self.arms):
            keys[("pose", a.tip, self.torso)] = ("pose", k)
            keys[(a.tip, "spatial", a.joints, self.torso)] = ("spatial", k)
            keys[(a.tip, "point", a.joints, self.torso)] = ("point", k)
        self.fast_keys = keys
        #: a robot built under ``VKCTASK_NATIVE=0`` keeps the numpy path (as the kinds' fills)
        self._native_off = native.mode() == "off"
        self._manip_keys: list[ManipKey] = []
        self._single: dict[ManipKey, ManipPlan] = {}
        self.manip_plan = self._plan_of([])

    def request_manipulability(self, chain: ManipKey) -> None:
        """Register, at build time, that an objective reads Eq. (9) of ``chain`` (an arm's
        index 0 or 1, ``"vkc"`` or ``"extended"``): every registered chain is then folded in
        one pass per tick (:meth:`TickContext.manipulability`).
        """
        if chain in ("vkc", "extended") and self.chain is None:
            raise ValueError(f"manipulability of chain {chain!r} needs a VKC")
        if chain not in (0, 1, "vkc", "extended"):
            raise ValueError(f"unknown manipulability chain {chain!r}")
        if chain not in self._manip_keys:
            self._manip_keys.append(chain)
            self.manip_plan = self._plan_of(self._manip_keys)

    def native_kin(self) -> NativeKin | None:
        """The tick's kinematic quantities as one native call (:mod:`vkctask.model.native_kin`)
        bound to this robot and :attr:`manip_plan` (rebound if an objective registered a
        chain since), or ``None`` when the numpy path runs: no compiled kernel, no pinocchio
        engine, a robot built under ``VKCTASK_NATIVE=0``, an arm with mimic joints, a base
        Jacobian that is not its joints' screws, or within
        :func:`vkctask.native.numpy_path` of ``kin`` (asked every tick).
        """
        if self._native_off or native.held("kin"):
            return None
        cached = self._native
        plan = self.manip_plan
        if cached is not None and cached[0] is plan:
            return cached[1]
        nk: NativeKin | None = None
        inst, h = self.arm_inst, self.base_handle
        if inst is not None and h.direct and not plan.mimic:
            cols = np.arange(inst.start, inst.stop) if isinstance(inst, slice) else np.asarray(inst)
            nk = NativeKin.bind(
                self.model._pin,
                torso=self.torso_id,
                tips=self.tip_ids,
                arm_cols=cols,
                n1=self.arm_sizes[0],
                base_cols=np.asarray(h.inst),
                chain=self.chain,
                parts=plan.parts,
                sizes=plan.sizes,
                later=plan.later,
            )
        self._native = (plan, nk)
        return nk

    def plan_for(self, chain: ManipKey) -> ManipPlan:
        """The fold of ``chain`` alone (one no objective registered), built once."""
        plan = self._single.get(chain)
        if plan is None:
            plan = self._single[chain] = self._plan_of([chain])
        return plan

    def _plan_of(self, chains: Sequence[ManipKey]) -> ManipPlan:
        """Lay out one fold of Eq. (9) over ``chains``: both arms (together, when either is
        asked for), then the VKC, then the extended chain, side by side.
        """
        parts: list[str] = []
        sizes: list[int] = []
        groups: list[IntArray | None] = []
        entries: list[tuple[ManipKey, int, slice]] = []
        mimic = False
        o = 0
        if 0 in chains or 1 in chains:
            if self.arm_inst is None:
                mimic = True  # arms with mimic joints: Kinematics.manipulabilities
            else:
                parts.append("arms")
                for k, n in enumerate(self.arm_sizes):
                    entries.append((k, len(sizes), slice(o, o + n)))
                    sizes.append(n)
                    groups.append(None)
                    o += n
        for name in ("vkc", "extended"):
            if name not in chains:
                continue
            assert self.chain is not None
            g = np.asarray(self.chain.groups, dtype=np.int64)
            if name == "extended":
                nb = self.base_index.size
                g = np.concatenate([np.arange(nb), nb + g])
            parts.append(name)
            entries.append((name, len(sizes), slice(o, o + g.size)))
            sizes.append(int(g.size))
            groups.append(g)
            o += int(g.size)
        later = block_later(tuple(sizes), groups) if sizes else np.zeros((0, 0))
        return ManipPlan(tuple(parts), tuple(sizes), later, tuple(entries), mimic)

    @property
    def nq(self) -> int:
        """Number of robot joints in ``q``."""
        return self.model.nq

    def arm(self, name: str) -> Arm:
        """The arm named ``name`` (``KeyError`` if none)."""
        for a in self.arms:
            if a.name == name:
                return a
        raise KeyError(name)


@dataclass(frozen=True)
class Grasp:
    """The held object's grasp, fixed at the start of a run (Sec. II-C: fixed grasps).

    ``offsets[i]`` is ``g_{v,e_i}(0)``: where tool frame ``i`` sits on the object frame F_v
    (the targets of Coordination's gain term). ``relative`` is ``g_{e1,e2}(0)``, the relative
    pose Eqs. (2)–(3) hold (ClosedLoop's target). The kinds take their targets from it when
    they are built; the run's closed-loop metric, the logged scene and the physics engine's
    welds read it from :attr:`vkctask.controller.Controller.grasp`.
    """

    offsets: tuple[FloatArray, FloatArray]  # (4, 4) each
    relative: FloatArray  # (4, 4)


class ArmKinematics:
    """Both arms at one tick, computed together once (Sec. II-C's branches in the torso frame).

    ``g_bt`` is the torso in the root frame; for arm k, ``pose[k] = g_{t,e_k}`` (4×4) and
    ``jacobian[k] = J^t_te_k`` (6 × n_k, spatial, in F_t: ``Ad_{g_bt}⁻¹`` of the world screws
    of the arm's joints, one product for both arms, whose columns side by side are
    ``both``, or ``None`` for arms with mimic joints). :meth:`point` is ``∂t_{t,e_k}/∂q_k =
    J_v − S(t) J_ω`` (3 × n_k), computed on first use.
    """

    __slots__ = ("_point", "both", "g_bt", "jacobian", "pose")

    def __init__(
        self,
        g_bt: FloatArray,
        pose: tuple[FloatArray, FloatArray],
        jacobian: tuple[FloatArray, FloatArray],
        both: FloatArray | None,
    ) -> None:
        self.g_bt = g_bt
        self.pose = pose
        self.jacobian = jacobian
        self.both = both
        self._point: list[FloatArray | None] = [None, None]

    def point(self, k: int) -> FloatArray:
        """``∂t_{t,e_k}/∂q_k = J_v − S(t_{t,e_k}) J_ω`` (3 × n_k)."""
        p = self._point[k]
        if p is None:
            j = self.jacobian[k]
            p = self._point[k] = j[:3] - skew3(*self.pose[k][:3, 3].tolist()).dot(j[3:])
        return p


@dataclass(slots=True)
class TickContext:
    """Everything a constraint may read during one tick, computed once by the controller.

    The quantities the built kinds read are plain attributes, each computed at most once per
    tick on first use (so a spec that never reads one never pays for it):

    * :attr:`arms` (:class:`ArmKinematics`: torso pose, both arms' poses, spatial and point
      Jacobians in the torso frame, all from one product with the model's screws);
    * :attr:`base_jacobian` (``J_bt`` over the base joints, root frame);
    * :attr:`extended` (``C = [J_bt, Ad_{g_bt} J^t_tv]``, Eq. (7)'s matrix and the extended
      chain of Sec. II-C(d)) and :meth:`vkc_in_base` (its VKC columns);
    * :meth:`manipulability` (``(γ, ∇γ)`` of Eq. (9) of every chain the objectives read,
      in one fold).

    Other requests (:meth:`relative_pose`, :meth:`jacobian` by name) are memoised per tick;
    those that name one of the quantities above return it.
    """

    robot: DualArm
    t: float
    q: FloatArray
    kin: Kinematics
    chi: VkcState | None
    wrench: FloatArray
    g_tv: FloatArray | None = None  # VKC end-effector in the torso frame
    j_tv: FloatArray | None = None  # J^t_tv, 6 × nv
    _memo: dict[tuple[object, ...], Any] = field(default_factory=dict)
    _arms: ArmKinematics | None = None
    _base: FloatArray | None = None
    _extended: FloatArray | None = None
    _manip: dict[ManipKey, tuple[float, FloatArray]] | None = None
    _tools: FloatArray | None = None
    #: the native tick's output (:meth:`DualArm.native_kin`), or ``None``: the numpy path
    _nat: KinBuffers | None = None

    # -- the per-tick quantities ---------------------------------------------------------
    @property
    def arms(self) -> ArmKinematics:
        """Both arms' poses and Jacobians in the torso frame (computed once per tick)."""
        a = self._arms
        if a is None:
            a = self._arms = self._arm_kinematics()
        return a

    def _arm_kinematics(self) -> ArmKinematics:
        n = self._nat
        if n is not None:
            # fresh views of the native buffer (kin.c): held views keep it from reuse
            both = n.both[...]
            n1 = self.robot.arm_sizes[0]
            return ArmKinematics(
                n.gbt[...], (n.pose1[...], n.pose2[...]), (both[:, :n1], both[:, n1:]), both
            )
        r, kin = self.robot, self.kin
        g_bt, adinv, (g1, g2) = kin.frames_in(r.torso_id, r.tip_ids)
        inst = r.arm_inst
        if inst is not None:
            # J^t_te = Ad_{g_bt}⁻¹ [ξ'_j] over the arm's joints: both arms in one product.
            jac = adinv.dot(kin.screws[:, inst])
            n1 = r.arms[0].index.size
            j1, j2 = jac[:, :n1], jac[:, n1:]
        else:
            jac = None
            j1, j2 = (kin.jacobian(a.handle) for a in r.arms)
        return ArmKinematics(g_bt, (g1, g2), (j1, j2), jac)

    @property
    def base_jacobian(self) -> FloatArray:
        """``J_bt``: the torso's spatial Jacobian over the base joints, root frame (6 × n_s)."""
        b = self._base
        if b is None:
            n = self._nat
            b = self._base = self.kin.jacobian(self.robot.base_handle) if n is None else n.base[...]
        return b

    @property
    def extended(self) -> FloatArray:
        """``C = [J_bt, Ad_{g_bt} J^t_tv]`` (6 × (n_s + nv)): the columns of Eq. (7) over
        (q̇_s, χ̇), i.e. the spatial Jacobian of the extended chain root → F_v.
        """
        c = self._extended
        if c is None and self._nat is not None and self._nat.ext is not None:
            c = self._extended = self._nat.ext[...]
        if c is None:
            assert self.j_tv is not None
            jb = self.base_jacobian
            nb = jb.shape[1]
            c = np.empty((6, nb + self.j_tv.shape[1]))
            c[:, :nb] = jb
            c[:, nb:] = self.kin.adjoint(self.robot.torso_id).dot(self.j_tv)
            self._extended = c
        return c

    def tools_relative(self) -> FloatArray:
        """``g_{e1,e2}``: tool frame 2 in tool frame 1 (what Eqs. (2)–(3) hold), once per tick."""
        g = self._tools
        if g is None:
            n = self._nat
            if n is not None:
                g = self._tools = n.tools[...]
            else:
                ids = self.robot.tip_ids
                g = self._tools = self.kin.relative_pose(ids[1], ids[0])
        return g

    # -- by name (memoised) ---------------------------------------------------------------
    def _fast(self, what: str, k: int) -> FloatArray:
        if what == "torso":
            return self.torso_pose()
        if what == "tools":
            return self.tools_relative()
        if what == "base":
            return self.base_jacobian
        a = self.arms
        return a.pose[k] if what == "pose" else a.jacobian[k] if what == "spatial" else a.point(k)

    def relative_pose(self, frame: str, ref: str | None = None) -> FloatArray:
        """``g_{ref,frame}`` (``ref`` default: the root), memoised."""
        key = ("pose", frame, ref)
        out = self._memo.get(key)
        if out is None:
            fast = self.robot.fast_keys.get(key)
            if fast is not None:
                return self._fast(*fast)
            kin = self.kin
            fid = kin.model.frame_id(frame)
            out = self._memo[key] = (
                kin.pose_view(fid) if ref is None else kin.relative_pose(fid, ref)
            )
        return out

    def jacobian(
        self, frame: str, kind: str, joints: tuple[str, ...], ref: str | None = None
    ) -> FloatArray:
        """Jacobian of ``g_{ref,frame}`` over ``joints``, memoised per tick.

        A point Jacobian is derived from the memoised spatial one and pose,
        ``∂t/∂q = J_v − S(t) J_ω``, so a frame asked for both kinds costs one model query.
        """
        key = (frame, kind, joints, ref)
        out = self._memo.get(key)
        if out is None:
            fast = self.robot.fast_keys.get(key)
            if fast is not None:
                return self._fast(*fast)
            if kind == "point":
                kin = self.kin
                h = kin.model.jacobian_handle(frame, joints, ref)
                skey = (frame, "spatial", joints, ref)
                jac = self._memo.get(skey)
                if jac is None:
                    jac = self._memo[skey] = kin.jacobian(h)
                g = kin.pose_view(h.frame_id) if ref is None else self.relative_pose(frame, ref)
                out = jac[:3] - skew3(*g[:3, 3].tolist()).dot(jac[3:])
            else:
                out = self.kin.jacobian(frame, kind=kind, joints=list(joints), ref=ref)
            self._memo[key] = out
        return out

    def torso_pose(self) -> FloatArray:
        """``g_bt``: the torso in the root frame."""
        a = self._arms
        return a.g_bt if a is not None else self.kin.pose_view(self.robot.torso_id)

    def arm_pose(self, k: int) -> FloatArray:
        """``g_{t,e_k}``: arm k's tool frame in the torso frame."""
        return self.arms.pose[k]

    def arm_jacobian(self, k: int) -> FloatArray:
        """``J_k = J^t_te_k``, spatial, 6 × n_k (see :attr:`arms`)."""
        return self.arms.jacobian[k]

    def arm_point_jacobian(self, k: int) -> FloatArray:
        """``∂t_{t,e_k}/∂q_k``, 3 × n_k."""
        return self.arms.point(k)

    def manipulability(self, chain: ManipKey) -> tuple[float, FloatArray]:
        """``(γ_m, ∇γ_m)`` of Eq. (9) for ``chain`` (an arm's index: ``J^t_te_k`` over q_k;
        ``"vkc"``: ``J^t_tv`` over χ; ``"extended"``: ``C`` over (q_s, χ)).

        Every chain the built objectives registered (:meth:`DualArm.request_manipulability`)
        is computed in one fold, once per tick, on the first request: the chains side by side,
        Lemma 1's serial form folded into the gradient (:func:`vkctask.model.chain.serial_fold`;
        for the arms the torso is an ancestor of the tip, so it applies to ``J^t_te`` itself).
        A chain nobody registered is folded alone on its first request.
        """
        m = self._manip
        if m is None:
            n = self._nat
            if n is None:
                m = self._manip = self._fold(self.robot.manip_plan)
            else:
                # the registered chains' fold, computed by kin.c in the same call
                gam, grad = n.gam.tolist(), n.grad
                m = self._manip = {
                    key: (gam[g], grad[cols]) for key, g, cols in self.robot.manip_plan.entries
                }
        out = m.get(chain)
        if out is None:
            m.update(self._fold(self.robot.plan_for(chain)))
            out = m[chain]
        return out

    def _fold(self, plan: ManipPlan) -> dict[ManipKey, tuple[float, FloatArray]]:
        out: dict[ManipKey, tuple[float, FloatArray]] = {}
        if plan.mimic:
            arms = self.robot.arms
            out[0], out[1] = self.kin.manipulabilities([a.handle for a in arms])
        if not plan.parts:
            return out
        mats = []
        for part in plan.parts:
            if part == "arms":
                both = self.arms.both
                assert both is not None
                mats.append(both)
            elif part == "vkc":
                assert self.j_tv is not None
                mats.append(self.j_tv)
            else:
                mats.append(self.extended)
        jcat = mats[0] if len(mats) == 1 else np.concatenate(mats, axis=1)
        gammas, grad = serial_fold(jcat, plan.sizes, plan.later)
        for key, g, cols in plan.entries:
            out[key] = (gammas[g], grad[cols])
        return out

    def arm_manipulability(self, k: int) -> tuple[float, FloatArray]:
        """``(γ_m, ∇γ_m)`` of arm k (Eq. (9)): :meth:`manipulability` of chain ``k``."""
        return self.manipulability(k)

    def vkc_in_base(self) -> FloatArray:
        """``Ad_{g_bt} J^t_tv``: the VKC's columns of ``C`` (Eq. (7)), 6 × nv."""
        return self.extended[:, self.robot.base_index.size :]

    def vkc_world_pose(self) -> FloatArray:
        """``g_bv``: the virtual end-effector in the base (world) frame."""
        if self.g_tv is not None:
            g: FloatArray = self.torso_pose().dot(self.g_tv)
            return g
        # No VKC: F_v rides on the first arm's tool frame, at its starting offset.
        arm = self.robot.arms[0]
        return self.relative_pose(arm.tip) @ self.robot.g_e1v


@dataclass
class ConstraintReport:
    """What one constraint did in one tick, in its own units (see :class:`Constraint`)."""

    name: str
    stage: str
    kind: str
    sense: Literal["eq", "le", "ge"]
    value: list[float]
    bound: list[float]
    margin: float
    slack: list[float]
    slack_cost: float
    active: bool
    violation: float


@dataclass(frozen=True)
class TickBlock:
    """A block of logged ticks, for reports computed for all of them at once
    (:meth:`Constraint.task_value_block`): times ``t`` (B,), positions ``q`` (B, nq), the
    solved ``u`` (B, nu), and each tick's :meth:`Constraint.report_inputs` (B, n).
    """

    t: FloatArray
    q: FloatArray
    u: FloatArray
    inputs: FloatArray


class PoseRead(NamedTuple):
    """Numbers of one pose of a tick: ``ctx.relative_pose(frame, ref)[index]``, flattened
    (:meth:`Constraint.report_pose`, :meth:`Constraint.value_pose`).
    """

    frame: str
    ref: str | None
    index: Any  # a numpy index into the (4, 4) pose


@dataclass
class RowBlock:
    """A constraint's block of rows, filled in place every tick (no allocation).

    ``A`` is ``(rows, len(support))``: the rows restricted to the constraint's support columns
    (in :attr:`Constraint.support` order); ``b`` is ``(rows,)``. Entries a constraint never
    writes stay as they were at bind time (zero), so a sparse pattern is filled once.
    """

    A: FloatArray  # (k, s)
    b: FloatArray  # (k,)

    @classmethod
    def zeros(cls, rows: int, width: int) -> RowBlock:
        """A zero block of ``rows`` rows over ``width`` support columns."""
        return cls(np.zeros((rows, width)), np.zeros(rows))


class Constraint(ABC):
    """A group of rows ``A u (+ ν) {=, ≤} b`` over the columns :attr:`support` of ``u``.

    The contract (docs/architecture.md, "The kind interface"):

    * :attr:`support` — the columns of ``u`` the rows can touch, declared once at build;
    * :meth:`fill` — fill ``out.A`` (``rows × len(support)``) and ``out.b`` in place for this
      tick, reading only the tick context (no state kept between ticks);
    * :meth:`task_value` — the task's value and bound in natural units (:attr:`unit`) for logs
      and dashboards, recomputed from the tick context.

    :attr:`block` is the block the stage binds (:meth:`bind`) and fills through :meth:`fill`.
    """

    kind: ClassVar[str]
    #: Unit of :meth:`task_value` (what the reports and plots show).
    unit: ClassVar[str] = ""
    sense: Sense = "eq"
    report_sense: Literal["eq", "le", "ge"] = "eq"

    def __init__(
        self,
        name: str,
        rows: int,
        nu: int,
        support: IntArray,
        *,
        gain: float = 1.0,
        margin: float = 0.0,
        slack_weight: float | None = None,
    ) -> None:
        self.name = name
        self.rows = rows
        self.nu = nu
        self.gain = float(gain)
        self.margin = float(margin)
        self.slack_weight = slack_weight
        #: Columns of ``u`` the rows can touch, fixed at build time (no duplicates), so a stage
        #: knows which of its own and which earlier-decided columns the block maps to.
        self.support: IntArray = np.asarray(support, dtype=np.int64)
        if len(set(self.support.tolist())) != self.support.size:
            raise ValueError(f"constraint {name!r}: duplicate support columns")
        self.block = RowBlock.zeros(rows, self.support.size)

    def bind(self, block: RowBlock) -> None:
        """Use ``block`` (e.g. views of a stage's arrays) as the block :meth:`fill` writes."""
        assert block.A.shape == (self.rows, self.support.size), (self.name, block.A.shape)
        block.A[:] = 0.0
        block.b[:] = 0.0
        self.block = block

    @abstractmethod
    def fill(self, ctx: TickContext, out: RowBlock) -> None:
        """Write this tick's rows into ``out.A`` (k, s) and ``out.b`` (k,) in place."""

    def update(self, ctx: TickContext) -> RowBlock:
        """Fill the bound block for this tick and return it."""
        self.fill(ctx, self.block)
        return self.block

    def evaluate(self, ctx: TickContext) -> tuple[FloatArray, FloatArray]:
        """This tick's rows over the full ``u``: ``(A (k, nu), b (k,))`` (new arrays; for tests
        and tools, not the hot path).
        """
        block = RowBlock.zeros(self.rows, self.support.size)
        self.fill(ctx, block)
        full = np.zeros((self.rows, self.nu))
        full[:, self.support] = block.A
        return full, block.b.copy()

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The task's value and bound for reports; default: achieved ``A u`` against ``b``
        of the last filled block.
        """
        return self.block.A @ u[self.support], self.block.b.copy()

    def report_slack(self, nu: FloatArray) -> FloatArray:
        """The rows' slack ``ν`` in the shape of :meth:`task_value` (default: one entry per
        row, for kinds whose value is one entry per row).
        """
        return nu

    #: Whether :meth:`task_value_block` gives the reports of a block of ticks at once; the
    #: block logger (``vkctask/sim/blocks.py``) then keeps only :meth:`report_inputs` per tick.
    block_report: ClassVar[bool] = False

    def report_inputs(self, ctx: TickContext, u: FloatArray) -> FloatArray:
        """The numbers of one tick that :meth:`task_value_block` needs beside ``t``, ``q`` and
        ``u`` (a fixed length per run; default none).
        """
        return _NONE

    def task_value_block(self, ticks: TickBlock) -> tuple[FloatArray, FloatArray]:
        """:meth:`task_value` of every tick of ``ticks``: value and bound, (B, m) each (kinds
        with :attr:`block_report`; the same numbers as tick by tick, to rounding).
        """
        raise NotImplementedError(f"{type(self).__name__} has no block report")

    # -- where the reports' per-tick numbers are read (a log recorder copies them) ---------
    def report_pose(self) -> PoseRead | None:
        """When :meth:`report_inputs` is the numbers of one pose of the tick,
        ``ctx.relative_pose(frame, ref)[index]`` flattened: that pose. A log recorder then
        copies them from where the tick wrote the pose (:mod:`vkctask.sim.row_plan`) instead
        of calling :meth:`report_inputs`. Default ``None``: no such pose.
        """
        return None

    def value_pose(self) -> PoseRead | None:
        """When :meth:`task_value`'s value is ``ctx.relative_pose(frame, ref)[index]``
        flattened and its bound :meth:`task_bound` of the tick's time: that pose (as
        :meth:`report_pose`). Default ``None``.
        """
        return None

    def task_bound(self, t: float) -> FloatArray:
        """:meth:`task_value`'s bound at time ``t`` (kinds with a :meth:`value_pose`)."""
        raise NotImplementedError(f"{type(self).__name__} has no value pose")

    def task_bound_static(self) -> FloatArray | None:
        """:meth:`task_bound` when it is the same at every ``t`` (a constant target), else
        ``None`` (the default): a log recorder then copies it with the tick's other numbers
        instead of calling :meth:`task_bound` each tick (:mod:`vkctask.sim.row_plan`).
        """
        return None

    def violation(self, value: FloatArray, bound: FloatArray) -> float:
        """How far the task is from satisfied, ≥ 0, in the units of :meth:`task_value`."""
        diff = value - bound
        if self.report_sense == "le":
            return float(max(0.0, diff.max(initial=0.0)))
        if self.report_sense == "ge":
            return float(max(0.0, (-diff).max(initial=0.0)))
        return float(np.abs(diff).max(initial=0.0))


class NativeRows(Constraint):
    """A kind whose rows also exist in native code (``vkctask/native/rows.c``, bound through
    :mod:`vkctask.constraints.rows_native`): :attr:`kernel` names its binding, and the kind
    writes :meth:`fill_numpy`, the reference and the fallback.

    :meth:`bind` binds the kernel to the block once; :meth:`fill` runs it (one C call) and
    falls back to :meth:`fill_numpy` when there is no kernel (``VKCTASK_NATIVE=0``, no
    compiler, :func:`vkctask.native.numpy_path`), the case or the block's layout is one it
    does not cover, or the kernel returns non-zero for this tick. A block other than the
    bound one (``evaluate``'s, a test's) gets a kernel bound on the spot.
    """

    #: the binding of this kind's C fill (a :class:`~vkctask.constraints.rows_native.
    #: RowsKernel` subclass)
    kernel: ClassVar[type[rows_native.RowsKernel]]
    #: the native fill bound to :attr:`block` (:meth:`bind`), or ``None``: numpy's
    _kernel: rows_native.RowsKernel | None = None

    def kernel_type(self) -> type[rows_native.RowsKernel]:
        """The binding of this constraint's rows (default :attr:`kernel`; a kind with several
        forms picks one).
        """
        return self.kernel

    def bind(self, block: RowBlock) -> None:
        """Use ``block`` and bind the native fill to it (``None`` when numpy's must run)."""
        super().bind(block)
        self._kernel = rows_native.bind(self.kernel_type(), self, block)

    def fill(self, ctx: TickContext, out: RowBlock) -> None:
        """This tick's rows: the native kernel's when it is bound, else :meth:`fill_numpy`."""
        k = self._kernel if out is self.block else rows_native.bind(self.kernel_type(), self, out)
        if k is None or k(ctx, self):
            self.fill_numpy(ctx, out)

    @abstractmethod
    def fill_numpy(self, ctx: TickContext, out: RowBlock) -> None:
        """:meth:`fill` in numpy (the reference and the fallback of the native fill)."""


class BoundConstraint(ABC):
    """A limit that acts as per-variable bounds ``lo ≤ u ≤ hi`` (hard)."""

    kind: ClassVar[str]
    #: Unit of :meth:`task_value`.
    unit: ClassVar[str] = ""
    #: Whether :attr:`lo` and :attr:`hi` never change after ``__init__`` (or after
    #: :meth:`restrict`; :meth:`update` does nothing): a stage then combines them once when it
    #: is built, not every tick.
    static: bool = False

    def __init__(self, name: str, nu: int) -> None:
        self.name = name
        self.lo = np.full(nu, -np.inf)
        self.hi = np.full(nu, np.inf)

    @abstractmethod
    def update(self, ctx: TickContext) -> None:
        """Fill :attr:`lo` and :attr:`hi` for this tick."""

    def restrict(self, columns: IntArray) -> None:  # noqa: B027 (an optional hook)
        """From now on only ``columns`` of :attr:`lo` and :attr:`hi` are read (a stage's own,
        its reports' too): :meth:`update` may leave the others as they are. Default: nothing.
        """

    @abstractmethod
    def task_value(
        self, ctx: TickContext, u: FloatArray, columns: IntArray
    ) -> tuple[list[float], list[float], Literal["le", "ge"]]:
        """The limit's value and bound over ``columns`` for reports, and their sense."""

    #: Whether :meth:`task_value_block` gives the reports of a block of ticks at once.
    block_report: ClassVar[bool] = False

    def task_value_block(
        self, ticks: TickBlock, columns: IntArray
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`task_value` of every tick of ``ticks`` over ``columns``: value and bound,
        (B, m) each, in the sense :meth:`task_value` gives (kinds with :attr:`block_report`).
        """
        raise NotImplementedError(f"{type(self).__name__} has no block report")

    def report(
        self, ctx: TickContext, u: FloatArray, stage: str, columns: IntArray
    ) -> ConstraintReport:
        """What the bounds did this tick over the stage's ``columns``, in the kind's units."""
        value, bound, sense = self.task_value(ctx, u, columns)
        lo, hi, x = self.lo[columns], self.hi[columns], u[columns]
        active = bool(np.any((x <= lo + 1e-9) | (x >= hi - 1e-9)))
        diff = np.asarray(value) - np.asarray(bound)
        violation = float(max(0.0, (diff if sense == "le" else -diff).max(initial=0.0)))
        return ConstraintReport(
            name=self.name,
            stage=stage,
            kind=self.kind,
            sense=sense,
            value=value,
            bound=bound,
            margin=getattr(self, "margin", 0.0),
            slack=[],
            slack_cost=0.0,
            active=active,
            violation=violation,
        )


class Objective(ABC):
    """A cost term over ``u``: a diagonal quadratic part (fixed) and/or a linear part.

    The linear part ``cᵀu`` touches the columns :attr:`index` of ``u`` only (declared once at
    build; empty: no linear part): :meth:`linear` gives ``c[index]`` for this tick, which a
    stage writes straight into its solver's linear cost; :meth:`update` gives all of ``c``.
    """

    kind: ClassVar[str]
    #: Columns of ``u`` the linear cost touches (no duplicates); empty when there is none.
    index: IntArray = np.zeros(0, dtype=np.int64)

    def quadratic_weights(self, nu: int) -> FloatArray:
        """Diagonal weights ``d`` of ``Σ d_k u_k²`` (fixed at build time)."""
        return np.zeros(nu)

    def linear(self, ctx: TickContext) -> FloatArray:
        """The linear cost over :attr:`index` for this tick, ``c[index]`` (len(index),)."""
        return np.zeros(0)

    def update(self, ctx: TickContext) -> FloatArray | None:
        """The linear cost ``c`` of ``cᵀu`` over all of ``u`` for this tick, or ``None`` if there
        is none (for tests and tools; a stage reads :meth:`linear`).
        """
        return None
