"""One control tick in one native call (``vkctask/native/tick.c``): the fused tick.

On the native path a tick of :meth:`Controller.step <vkctask.controller.Controller.step>` is
pinocchio's forward pass, then about a dozen ctypes calls: the tick's kinematic quantities
(``kin_tick``), per stage one row kernel per constraint (``vkctask/native/rows.c``), the load
glue (``qp_load_run``), the joint-limit bounds, the linear costs of Eq. (9)'s objectives, and
DAQP's solve (``qp_tick``). Each call comes with Python-level work: reading the tick context's
arrays and their addresses, the kernels' scalars, the results. :class:`FusedTick` lays the
same calls out once, when the controller is built, as a plan of operations over the very
records and handles those kernels were bound to, and a tick runs the plan in one call,
``tick_run``: C calling C through function pointers, in the same order with the same
arguments, so the command is the unfused tick's bit for bit
(``tests/compiler/test_fused.py``).

What a tick still does in Python: the forward pass, copies of ``q`` and the wrench into bound
arrays, the scalars a user or a test may change between ticks (gains, the saturation switch,
objective weights; read every tick), identity checks that the stages still use what the plan
was bound to, and the stages' results.

:meth:`FusedTick.bind` returns ``None`` (the unfused path runs) when any piece is not native:
no ``tick`` kernel, the numpy kinematics, a constraint or bound on the numpy fill, a stage
with frozen rows or a reference solve, an objective whose linear cost is not Eq. (9)'s, a
pose or Jacobian the plan cannot address. A kernel that declines a tick (the closed loop's
singular Gram matrix) or a failed solve returns to the Python path at
that stage (:meth:`Controller.step` finishes the tick there).
"""

from __future__ import annotations

import ctypes
from ctypes import c_double, c_int64, c_void_p
from typing import TYPE_CHECKING, Any

import numpy as np

from vkctask import native
from vkctask.compiler.direct import DirectQP
from vkctask.compiler.qp import QPResult
from vkctask.constraints.rows_native import KernelInputs

if TYPE_CHECKING:
    from vkctask.compiler.stage import Stage
    from vkctask.constraints.base import DualArm
    from vkctask.model.native_kin import KinBuffers, NativeKin

OP_KIN, OP_FRAME, OP_SCREWS = 1, 2, 3
OP_CLOSED_LOOP, OP_OBSTACLE, OP_HEIGHT, OP_COORDINATION = 4, 5, 6, 7
OP_ADMITTANCE, OP_BASE_TWIST, OP_JOINT_LIMITS, OP_LINK_DISTANCE = 8, 9, 10, 11
OP_GLUE, OP_LINEAR, OP_STAGE, OP_SOLVE = 12, 13, 14, 15
#: ``tick_run``'s return values (see tick.c): the first stage the Python path must finish
OK, BAD_WRENCH, BAD_Q = 0, 1, 2
#: tick.c's function: the plan, the tick's kinematics buffer, t
_PROTOTYPES = {"tick_run": (ctypes.c_int, (c_void_p, c_void_p, c_double))}


class _Op(ctypes.Structure):
    """``tick_op`` of tick.c (field for field)."""

    _fields_ = [
        ("kind", c_int64),
        ("stage", c_int64),
        ("fn", c_void_p),
        ("rec", c_void_p),
        ("fn2", c_void_p),
        ("aux", c_void_p),
        ("off", c_int64 * 8),
        ("fix", c_void_p * 8),
        ("sc", c_int64),
        ("n", c_int64),
        ("dst", c_void_p),
        ("idx", c_void_p),
    ]


class _Plan(ctypes.Structure):
    """``tick_plan`` of tick.c (field for field)."""

    _fields_ = [
        ("nops", c_int64),
        ("ops", c_void_p),
        ("q", c_void_p),
        ("nq", c_int64),
        ("w", c_void_p),
        ("scalars", c_void_p),
        ("times", c_void_p),
        ("flags", c_void_p),
    ]


class _Unfusable(Exception):
    """A piece of the tick the plan cannot run (the unfused path runs)."""


def _fn(f: Any) -> int:
    """The address of a ctypes function of a loaded kernel."""
    addr = ctypes.cast(f, c_void_p).value
    if not addr:
        raise _Unfusable("no function")
    return int(addr)


def _addr(a: np.ndarray, dtype: type = np.float64) -> int:
    return native.address(a, dtype)


class FusedTick:
    """The plan of one controller's tick (see the module doc); :meth:`bind` builds it."""

    def __init__(self, lib: ctypes.CDLL, robot: DualArm, nk: NativeKin, stages: list[Stage],
                 u: np.ndarray) -> None:  # fmt: skip
        self._lib = lib
        self.robot = robot
        self.kin = nk
        self.stages = stages
        self.u = u
        model = robot.model
        engine = model._pin
        self.q = np.zeros(model.nq)
        self.w = np.zeros(6)
        self._keep: list[object] = [nk, engine, u]
        self._ops: list[_Op] = []
        #: each stage's fast-path QP (the guards hold that the stage still uses it)
        self.qps: list[DirectQP] = []
        #: (object, attribute) of every scalar, in the plan's order (read every tick)
        self._scalar_src: list[tuple[object, str]] = []
        #: (object, attribute, value): what must still hold for the plan to run a tick
        self.guards: list[tuple[object, str, object]] = []
        #: per tick after a solved tick: (objective, index of its γ in the kin buffer)
        self._gammas: list[tuple[Any, int]] = []
        #: (closed loop, its kernel): the constraint's report reads the kernel's scale
        self._scales: list[tuple[Any, Any]] = []
        self._layout = nk._layout
        self._oMf = ctypes.cast(nk._plan.oMf, c_void_p).value
        self._J = ctypes.cast(nk._plan.J, c_void_p).value
        self._frames: dict[int, np.ndarray] = {}
        self._screws: np.ndarray | None = None
        self._nb = int(model._nb)
        self._op(OP_KIN, -1, _fn(nk._fn), ctypes.addressof(nk._plan))
        for si, stage in enumerate(stages):
            self._stage(si, stage)
        n = len(self._ops)
        self._op_arr = (_Op * n)(*self._ops)
        self.scalars = np.zeros(max(len(self._scalar_src), 1))
        self.times = np.zeros(2 * len(stages))
        self.flags = np.zeros(len(stages), dtype=np.int64)
        plan = _Plan()
        plan.nops = n
        plan.ops = ctypes.addressof(self._op_arr)
        plan.q, plan.nq = _addr(self.q), self.q.size
        plan.w = _addr(self.w)
        plan.scalars = _addr(self.scalars)
        plan.times = _addr(self.times)
        plan.flags = _addr(self.flags, np.int64)
        self._plan = plan
        self._pref = ctypes.byref(plan)
        self._run = lib.tick_run
        self._gather = self._scalar_src

    # -- layout ------------------------------------------------------------------------------
    @classmethod
    def bind(cls, robot: DualArm, stages: list[Stage], u: np.ndarray) -> FusedTick | None:
        """The fused plan of ``stages`` on ``robot`` writing ``u``, or ``None`` when some piece
        of the tick is not native (see the module doc) or the ``tick`` kernel is unavailable.
        """
        if not native.enabled("tick"):
            return None
        nk = robot.native_kin()
        if nk is None or (nk.chain is not None and not nk.closed_form):
            return None
        lib = native.bind("tick", _PROTOTYPES)
        if lib is None:
            return None
        try:
            return cls(lib, robot, nk, stages, u)
        except _Unfusable:
            return None

    def _op(self, kind: int, stage: int, fn: int = 0, rec: int = 0, *,
            inputs: tuple[tuple[int, int], ...] = (),
            scalars: tuple[tuple[object, str], ...] = (), n: int = 0, dst: int = 0,
            idx: int = 0, fn2: int = 0, aux: int = 0) -> None:  # fmt: skip
        op = _Op()
        op.kind, op.stage, op.fn, op.rec = kind, stage, fn, rec
        op.fn2, op.aux = fn2, aux
        for k, (off, fix) in enumerate(inputs):
            op.off[k], op.fix[k] = off, fix
        op.sc = len(self._scalar_src)
        self._scalar_src.extend(scalars)
        op.n, op.dst, op.idx = n, dst, idx
        self._ops.append(op)

    def _field(self, name: str) -> tuple[int, int]:
        """Input: the kin buffer's field ``name``."""
        if name not in self._layout:
            raise _Unfusable(name)
        return self._layout[name][0], 0

    def _fixed(self, a: np.ndarray) -> tuple[int, int]:
        """Input: a bound array."""
        self._keep.append(a)
        return 0, _addr(a)

    def _pose(self, frame: str, ref: str | None) -> tuple[int, int]:
        """Input: ``TickContext.relative_pose(frame, ref)``'s numbers."""
        fast = self.robot.fast_keys.get(("pose", frame, ref))
        if fast is not None:
            what, k = fast
            name = {"torso": "gbt", "tools": "tools"}.get(what)
            if what == "pose":
                name = "pose1" if k == 0 else "pose2"
            if name is None:
                raise _Unfusable(what)
            return self._field(name)
        if ref is not None:
            raise _Unfusable("a relative pose")
        model = self.robot.model
        engine = model._pin
        if engine is None:
            raise _Unfusable("no pinocchio")
        pin_id = int(engine.frame_ids[model.frame_id(frame)])
        g = self._frames.get(pin_id)
        if g is None:
            g = self._frames[pin_id] = np.zeros((4, 4))
            # before the stages' ops: every frame copy follows the kin op
            op = _Op()
            op.kind, op.stage, op.n = OP_FRAME, -1, pin_id
            op.fix[0], op.dst = self._oMf, _addr(g)
            self._ops.insert(1, op)
        return self._fixed(g)

    def _jacobian(self, js: Any) -> tuple[int, int]:
        """Input: a :class:`~vkctask.constraints.rows_native.JacobianSource`'s matrix (its
        ``way``: the model's screws, both arms' side by side; by name is not laid out here).
        """
        if js.way == "arms":
            return self._field("both")
        if js.way != "screws" or js.shape != (6, self._nb):
            raise _Unfusable(js.way)
        if self._screws is None:
            self._screws = np.zeros((6, self._nb))
            op = _Op()
            op.kind, op.stage, op.n = OP_SCREWS, -1, self._nb
            op.fix[0], op.dst = self._J, _addr(self._screws)
            self._ops.insert(1, op)
        return self._fixed(self._screws)

    def _stage(self, si: int, stage: Stage) -> None:
        qp = stage.qp
        solver = getattr(qp, "_native", None)
        glue = stage._glue
        if stage.path != "fast" or stage.solver != "daqp" or solver is None or glue is None:
            raise _Unfusable("stage")
        if not isinstance(qp, DirectQP):
            raise _Unfusable("not the fast path's QP")
        self.qps.append(qp)
        if stage.frozen or (stage._dynamic and stage._bounds_kernel is None):
            raise _Unfusable("stage bounds")
        if glue.u is not self.u and not glue.bind_u(self.u):
            raise _Unfusable("u")
        for name in ("qp", "_glue", "_bounds_kernel", "_plan", "_lin", "path", "solver"):
            self.guards.append((stage, name, getattr(stage, name)))
        # the glue reads u through the address it was last bound to (a load with another u
        # rebinds it: Stage.load)
        self.guards.append((glue, "u", self.u))
        self.guards.append((qp, "_native", solver))
        self._op(OP_STAGE, si)
        for step in stage._plan:
            c: Any = getattr(step.fill, "__self__", None)
            k = getattr(c, "_kernel", None)
            if c is None or k is None or step.blk is not c.block:
                raise _Unfusable("a numpy fill")
            self.guards.append((c, "_kernel", k))
            self._fill(si, c, k)
        self._op(OP_GLUE, si, _fn(self._lib_glue()), int(glue._handle.value or 0))
        bk: Any = stage._bounds_kernel
        if bk is not None:
            bki = KernelInputs(bk)
            if bki.symbol != "rows_joint_limits" or not bki.fn:
                raise _Unfusable("bounds")
            bc = stage._dynamic[0]
            self._op(OP_JOINT_LIMITS, si, bki.fn, bki.rec, inputs=(self._fixed(self.q),),
                     scalars=((bc, "gain"), (bc, "margin")))  # fmt: skip
        if stage._lin:
            if not stage._lin_assign:
                raise _Unfusable("summed linear costs")
            entries = {key: (g, cols) for key, g, cols in self.robot.manip_plan.entries}
            f = stage._linear
            for obj, dest, pick in stage._lin:
                key = getattr(obj, "_key", None)
                if type(obj).__name__ != "Manipulability" or key not in entries or pick is not None:
                    raise _Unfusable("objective")
                g, cols = entries[key]
                if not isinstance(dest, slice) or not isinstance(cols, slice):
                    raise _Unfusable("linear cost layout")
                n = dest.stop - dest.start
                if cols.stop - cols.start != n:
                    raise _Unfusable("linear cost size")
                off, _ = self._field("grad")
                self._op(OP_LINEAR, si, inputs=((off + cols.start, 0),),
                         scalars=((obj, "weight"),), n=n,
                         dst=_addr(f) + 8 * dest.start)  # fmt: skip
                self._gammas.append((obj, g))
        ucols = np.ascontiguousarray(stage.columns, dtype=np.int64)
        self._op(OP_SOLVE, si, _fn(solver._lib.qp_tick), int(solver._handle.value or 0),
                 inputs=(self._fixed(solver.x),), n=qp.n, dst=_addr(self.u),
                 idx=_addr(ucols, np.int64))  # fmt: skip
        self._keep.append(ucols)

    def _lib_glue(self) -> Any:
        from vkctask.compiler import native_load

        lib = native_load.kernel()
        if lib is None:
            raise _Unfusable("glue")
        return lib.qp_load_run

    def _fill(self, si: int, c: Any, k: Any) -> None:
        """The op of constraint ``c``'s bound kernel ``k`` (what it reads per tick:
        :class:`~vkctask.constraints.rows_native.KernelInputs`).
        """
        ki = KernelInputs(k)
        kind, fn, rec = ki.symbol, ki.fn, ki.rec
        if not fn:
            raise _Unfusable("no function")
        if kind == "rows_closed_loop":
            self._op(OP_CLOSED_LOOP, si, fn, rec,
                     inputs=(self._field("pose1"), self._field("pose2"), self._field("both")),
                     scalars=((c, "gain"), (c, "saturate")))  # fmt: skip
            self._scales.append((c, k))
        elif kind == "rows_obstacle":
            ((frame, ref, js),) = ki.frames
            self._op(OP_OBSTACLE, si, fn, rec,
                     inputs=(self._pose(frame, ref), self._jacobian(js)),
                     scalars=((c, "gain"),))  # fmt: skip
        elif kind == "rows_height":
            self.guards.append((c, "target", ki.target))
            ((frame, ref, js),) = ki.frames
            self._op(OP_HEIGHT, si, fn, rec,
                     inputs=(self._pose(frame, ref), self._jacobian(js)),
                     scalars=((c, "gain"),))  # fmt: skip
        elif kind == "rows_coordination" and ki.errors is not None:
            # with a gain the pose errors too (rows_coordination_errors): the offsets are the
            # constraint's own arrays, read in place (and the tuple guarded)
            offsets = c.offsets
            if len(offsets) != 2 or any(
                o.shape != (4, 4) or o.dtype != np.float64 or not o.flags.c_contiguous
                for o in offsets
            ):
                raise _Unfusable("coordination offsets")
            self.guards.append((c, "offsets", offsets))
            fn2, aux = ki.errors
            self._op(OP_COORDINATION, si, fn, rec,
                     inputs=(self._field("both"), self._field("jtv"), self._field("pose1"),
                             self._field("pose2"), self._field("gtv"), self._fixed(offsets[0]),
                             self._fixed(offsets[1])),
                     scalars=((c, "gain"),), fn2=fn2, aux=aux)  # fmt: skip
        elif kind == "rows_admittance":  # through the VKC, Eq. (7) (not through the arms)
            self._op(OP_ADMITTANCE, si, fn, rec,
                     inputs=(self._field("ext"), self._field("gbt"), self._field("gtv"),
                             self._fixed(self.w)))  # fmt: skip
        elif kind == "rows_base_twist":
            self._op(OP_BASE_TWIST, si, fn, rec, inputs=(self._fixed(self.q),),
                     scalars=((c, "linear"),), n=int(c._theta))  # fmt: skip
        elif kind == "rows_link_distance":
            (fa, ra, ja), (fb, rb, jb) = ki.frames
            self._op(OP_LINK_DISTANCE, si, fn, rec,
                     inputs=(self._pose(fa, ra), self._pose(fb, rb), self._jacobian(ja),
                             self._jacobian(jb)),
                     scalars=((c, "gain"),))  # fmt: skip
        else:
            raise _Unfusable(kind)

    def frame_pose(self, frame: str) -> np.ndarray | None:
        """The (4, 4) array each tick of the plan copies ``frame``'s pose in the root frame
        into (from pinocchio's ``oMf``, right after the kinematics: the numbers of
        ``TickContext.relative_pose(frame)``), or ``None`` when no op of the plan reads it.
        """
        model = self.robot.model
        engine = model._pin
        if engine is None or frame not in model._frame_index:
            return None
        return self._frames.get(int(engine.frame_ids[model.frame_id(frame)]))

    # -- per tick ----------------------------------------------------------------------------
    def ready(self) -> bool:
        """Whether the stages still use what the plan was bound to (a test or a tool may
        rebind a stage, switch a solver to ``daqp.Model`` or take the numpy path) and every
        stage's options are the ones its solver was configured with.
        """
        if native.held("tick") or self.robot.native_kin() is not self.kin:
            return False  # a numpy_path() (of the tick, or of the kinematics), a new fold plan
        for obj, name, value in self.guards:
            if getattr(obj, name, None) is not value:
                return False
        return all(
            stage.options is qp._configured for stage, qp in zip(self.stages, self.qps, strict=True)
        )

    def run(self, q: np.ndarray, w: np.ndarray, t: float, buf: KinBuffers) -> int:
        """One tick into ``buf`` (the kin buffer the tick context reads) and the controller's
        ``u``: ``tick_run``'s return value (see tick.c).
        """
        self.q[:] = q
        self.w[:] = w
        self.scalars[: len(self._gather)] = [getattr(o, a) for o, a in self._gather]
        return int(self._run(self._pref, buf.addr, t))

    def result(self, k: int) -> tuple[QPResult, float]:
        """Stage ``k``'s solve of the last :meth:`run` (the result :meth:`DirectQP.solve_fast`
        would have returned) and the stage's total time (s).
        """
        t = self.times
        return self.qps[k].native_result(int(self.flags[k]), float(t[2 * k])), float(t[2 * k + 1])

    def after(self, buf: KinBuffers) -> None:
        """What the unfused tick leaves behind besides the solver's arrays: each Eq. (9)
        objective's γ and the closed loop's saturation factor (their reports read them).
        """
        if self._gammas:
            gam = buf.gam.tolist()
            for obj, g in self._gammas:
                obj.gamma = gam[g]
        for c, k in self._scales:
            c._scale_box = k.scale
