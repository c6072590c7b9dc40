"""The mujoco engine: the controller's commands drive a physics model of the robot holding the
object (built by :mod:`vkctask.sim.engines.mujoco_model`).

Per control tick (period ``dt``, ``substeps`` physics steps):

* **actuation**: every controlled joint follows its command through a velocity servo
  ``τ = k (q̇_cmd − q̇)`` (the robot gravity-compensated exactly: gravity acts on the object
  only, as its weight ``m g`` applied at its centre each period), plus the known payload's
  gravity feed-forward (each hand carries half the object's weight, ``J_iᵀ (−m g / 2)``), or,
  with ``integral_time``, a PI servo ``+ (k / T_i) ∫ (q̇_cmd − q̇) dt`` whose integral is
  clamped to ``±windup_limit`` at each tick (in a closed chain every inconsistency between
  the arms' commands integrates into internal force, up to that clamp);
* **the human's push**: the scenario's wrench ``h_v(t_k)`` (force and torque at the object's
  frame, in its coordinates) is applied to the object body for the whole period;
* **sensing**: the wrist force-torque sensors (MuJoCo ``force`` and ``torque`` sensors at the
  tool frames) give the wrench ``s_i`` the object exerts on hand i (what a real pipeline
  gives once it removed the weight of the gripper's links below the sensor, which the
  gravity-compensated robot does not load the sensor with); both are moved to the object
  frame F_v and added, which gives ``h + m g − m a`` (the push, the weight, the object's
  inertia); the object's known weight is subtracted (a real force-torque pipeline's payload
  compensation, with the orientation of F_v from the measured tool frame), then a
  first-order low-pass filter (``sensor_cutoff_hz``):
  ``ĥ_v = LPF(Σ_i Ad_{g_{e_i v}}ᵀ s_i − (R_vᵀ m g, 0))``. At rest this is zero; under a
  steady push it is the push. The object's inertia ``−m a`` stays in the signal and the
  admittance law feeds it back: measured here, the loop is stable while
  ``m / (D τ) ≲ 0.2`` (``D`` the admittance damping, ``τ = 1 / (2π f_c)``), which the default
  0.5 Hz filter gives a 1 kg object at ``D = 20 N·s/m``. (Compensating the inertia from the
  wrist's measured acceleration does not help: through the grasp's compliance the wrist
  vibrates more than the object.) ``ĥ_v`` is the controller's input (``/wrench``);
* **measurement**: ``q`` is read from the simulation (continuous joints wrapped); ``χ`` is the
  controller's virtual state, integrated from ``χ̇`` as in the kinematic engine;
* **internal wrench**: from the weld constraint forces, each hand's wrench on the object
  ``w_i = J_iᵀ f_i`` restricted to the object's free joint (force and torque at the object's
  origin, in its frame); the grasp map is ``G = [I I]``, so ``w_i = ½ G (w_1 + w_2) ± w_int``
  with the internal wrench ``w_int = (w_1 − w_2) / 2``, the part no motion of the object
  explains (the squeeze). Its force and torque are logged with their norms.

Sensor readings and constraint forces are those of the last physics step of the period (one
physics step before the tick, like a sensor's latency). The physics is deterministic: the same
spec gives the same trajectory. A diverging simulation (MuJoCo's bad position, velocity or
acceleration warning, after which MuJoCo resets its state, or a non-finite state), during the
settling or any tick, raises :class:`EngineError` naming the time, never a NaN state.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from vkctask.controller import Command, Controller, State
from vkctask.errors import EngineError
from vkctask.model.lie import adjoint, inv_se3
from vkctask.model.robot import wrap_angle
from vkctask.sim.engines.base import Engine, PhysicsSample
from vkctask.sim.engines.mujoco_model import build_mujoco_model, import_mujoco
from vkctask.types import FloatArray

if TYPE_CHECKING:
    from vkctask.spec.models import Spec


class MujocoEngine(Engine):
    """Physics in the loop (see the module docstring)."""

    name = "mujoco"
    physical = True

    def __init__(self, controller: Controller, spec: Spec) -> None:
        mujoco = import_mujoco()
        self._mj: Any = mujoco
        self.controller = controller
        opts = spec.simulation.mujoco
        self.options = opts
        self._initial = controller.initial_state()
        mm = build_mujoco_model(
            spec.urdf_tree(),
            controller.robot,
            self._initial.q,
            opts,
            grasp=controller.grasp,
            planar_base=spec.robot.planar_base is not None,
            locked={**spec.robot.locked, **controller.model.held},
            rate_hz=controller.rate_hz,
        )
        self.mm = mm
        self.model: Any = mm.model
        self.data: Any = mujoco.MjData(self.model)
        m, d = self.model, self.data
        n = len(mm.joint_names)
        self._n = n
        self._act_adr = (
            np.asarray(m.actuator_actadr[n : 2 * n], dtype=np.int64)
            if mm.integral
            else np.zeros(0, dtype=np.int64)
        )
        d.qpos[:] = mm.qpos0
        if mm.integral:
            d.act[self._act_adr] = d.qpos[mm.qpos_index]
        mujoco.mj_forward(m, d)
        self._t = 0.0
        self._g = np.asarray(mm.gravity, dtype=float)  # on the object only (MuJoCo's is off)
        self._gravity = mm.object_mass * self._g
        # Per tick: the two wrists' sensor readings in one gather, both moved to F_v in one
        # product with the stacked [Ad_{g_{e_1 v}}ᵀ  Ad_{g_{e_2 v}}ᵀ] (6 × 12).
        self._ad_t_both = np.hstack([adjoint(inv_se3(g)).T for g in mm.g_object_tool])
        self._r_ve0 = np.asarray(mm.g_object_tool[0][:3, :3])
        self._sensor_idx = np.concatenate(
            [np.r_[fa : fa + 3, ta : ta + 3] for fa, ta in mm.sensor_adr]
        ).astype(np.int64)
        # The four sensors are added one after the other, so their readings are one run of
        # sensordata: a view, read with no gather (the gather stays for any other layout).
        first = int(self._sensor_idx[0])
        contiguous = np.array_equal(self._sensor_idx, np.arange(first, first + 12))
        self._sensor_run: FloatArray | None = (
            d.sensordata[first : first + 12] if contiguous else None
        )
        # −[Ad_{g_{e_1 v}}ᵀ  Ad_{g_{e_2 v}}ᵀ]: the hands' wrenches are the readings' opposites
        self._neg_ad_t_both = -self._ad_t_both
        o = mm.object_dof
        self._obj_dofs = slice(o, o + 6)
        oq = mm.object_qpos
        self._pose_idx = np.array([oq, oq + 1, oq + 2, oq + 4, oq + 5, oq + 6, oq + 3])
        # MuJoCo's "the simulation is unstable" warnings (each resets the simulation)
        bad = mujoco.mjtWarning
        self._unstable = [
            d.warning[int(w)] for w in (bad.mjWARN_BADQPOS, bad.mjWARN_BADQVEL, bad.mjWARN_BADQACC)
        ]
        self._eq_type = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        self._no_sensor = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        self._sample: PhysicsSample | None = None
        self._weld_rows: slice | None = None
        self._ne = -1  # equality rows when the weld rows were found
        self._weld_j = np.zeros((12, 6), dtype=np.int64)  # their object columns in efc_J
        self._rot6 = np.eye(6)  # diag(R_ow, I), the rotation written in each tick
        self._row_width = 3 + 3 + 6 + 6 + n + 7  # PhysicsSample.from_row's layout
        self._vel = slice(18, 18 + n)
        self._pose = slice(18 + n, 25 + n)
        self._opt: Any = m.opt  # a view of the model's options (read each period)
        # Views of MjData's fixed-size arrays (their memory never moves; the efc_* arrays
        # do, with the number of active constraints, and are read afresh each tick).
        self._qpos: FloatArray = d.qpos
        self._qvel: FloatArray = d.qvel
        self._sensordata: FloatArray = d.sensordata
        self._ctrl: FloatArray = d.ctrl
        self._qfrc_applied: FloatArray = d.qfrc_applied
        self._xfrc_pair: FloatArray = d.xfrc_applied[mm.object_body].reshape(2, 3)
        self._r_object: FloatArray = d.xmat[mm.object_body].reshape(3, 3)
        self._r_object_t: FloatArray = self._r_object.T
        self._r_tool0: FloatArray = d.xmat[mm.tool_bodies[0]].reshape(3, 3)
        self._object_pos: FloatArray = d.xpos[mm.object_body]
        self._half_weight = -0.5 * self._gravity  # each hand's share of the payload (N)
        self._zero3 = np.zeros(3)
        self._continuous = np.flatnonzero(mm.continuous)
        # First-order low-pass filter of the sensed wrench, y += α (x − y) once per tick.
        dt = controller.dt
        tau = 1.0 / (2.0 * np.pi * opts.sensor_cutoff_hz)
        self._alpha = dt / (tau + dt)
        self._filtered: FloatArray | None = None
        # Let the object come to rest in the hands before t = 0, the servos holding still
        # (the welds are soft constraints: they carry the weight only once slightly loaded).
        # MuJoCo resets a diverging simulation to the model's qpos0 and warns: the settling is
        # checked like every tick, so a run never starts from that reset state.
        self._warnings = self._unstable_count()
        for _ in range(round(opts.settle_time * controller.rate_hz)):
            self._period(np.zeros(self._n), np.zeros(6))
        self._check_diverged("while settling, before t = 0")

    # -- Engine ------------------------------------------------------------------------
    def initial_state(self) -> State:
        """The measured joint positions after settling, with the initial ``χ``."""
        return State(self._measured_q(), self._initial.chi)

    def sense(self, applied: FloatArray) -> FloatArray:
        """The sensed wrench ``ĥ_v`` (module docstring), and the tick's :class:`PhysicsSample`."""
        # MuJoCo's force/torque sensors give the wrench the hand transmits to what hangs below
        # the sensor (the gripper's links and, through the weld, the object), in the sensor
        # (tool) frame. The object's action on the hand is its opposite: the gripper's links
        # are gravity-compensated, so they add no weight to subtract (module docstring).
        run = self._sensor_run
        if run is not None:
            total = self._neg_ad_t_both @ run  # −Adᵀ s = Adᵀ (−s), exactly
        else:
            total = self._ad_t_both @ -self._sensordata[self._sensor_idx]
        if self.options.compensate_weight:
            r_wv = self._r_tool0 @ self._r_ve0.T  # R_{w,v}, from the measured tool frame
            total[:3] -= r_wv.T @ self._gravity
        if self._filtered is None:
            self._filtered = total
        else:
            self._filtered += self._alpha * (total - self._filtered)
        # The tick's numbers measured straight into one row in the log's layout
        # (PhysicsSample.from_row), which the log keeps as it is.
        row = np.empty(self._row_width)
        hands = self._hand_wrenches()
        w_int = row[0:6]
        np.subtract(hands[:6], hands[6:], out=w_int)
        w_int *= 0.5
        row[6:12] = applied
        sensed = row[12:18]
        sensed[:] = self._filtered
        np.take(self._qvel, self.mm.dof_index, out=row[self._vel])
        np.take(self._qpos, self._pose_idx, out=row[self._pose])  # x y z, qx qy qz qw
        self._sample = PhysicsSample.from_row(row, hands)
        return sensed

    def advance(self, state: State, command: Command, applied: FloatArray) -> State:
        """One control period of physics; returns the measured ``q`` and the integrated ``χ``."""
        self._period(command.qdot, applied)
        self._t += self.controller.dt
        self._check_diverged("before t = {:.3f} s", self._t)
        chi = state.chi
        chain = self.controller.chain
        if chain is not None and chi is not None and command.chi_dot.size:
            chi = chain.integrate(chi, command.chi_dot, self.controller.dt)
        return State(self._measured_q(), chi)

    def _unstable_count(self) -> int:
        a, b, c = self._unstable
        return int(a.number + b.number + c.number)

    def _check_diverged(self, when: str, t: float | None = None) -> None:
        """:class:`EngineError` if MuJoCo warned of a bad position, velocity or acceleration
        since the last check (it then resets the simulation) or the state is not finite;
        ``when`` says when (formatted with ``t`` if given, only on the error path).
        """
        count = self._unstable_count()
        if count != self._warnings or not math.isfinite(self._qpos.sum()):
            self._warnings = count
            where = when if t is None else when.format(t)
            raise EngineError(
                f"mujoco: the physics diverged {where} (unstable accelerations); lower "
                "simulation.mujoco gains or raise physics_rate_hz"
            )

    def sample(self) -> PhysicsSample | None:
        """The :class:`PhysicsSample` taken at the last :meth:`sense`."""
        return self._sample

    def _period(self, qdot: FloatArray, applied: FloatArray) -> None:
        """One control period: servo set-points, payload feed-forward, the push, physics.

        The wrist sensors are read once per tick, after the period's last physics step: the
        steps before it run with MuJoCo's sensor stage disabled (the force-torque sensors
        need a pass of constraint-force propagation each), which changes no trajectory.
        """
        mj, m, d, mm = self._mj, self.model, self.data, self.mm
        n = self._n
        self._ctrl[:n] = qdot
        if mm.integral:
            self._ctrl[n:] = qdot
            q = self._qpos[mm.qpos_index]
            lim = self.options.windup_limit
            d.act[self._act_adr] = q + np.clip(d.act[self._act_adr] - q, -lim, lim)
        if self.options.payload_feedforward:
            self._payload_torques()
        # the push, force and torque from the object's frame to the world's: (R f, R τ), and
        # the object's weight at its centre (MuJoCo's gravity is off: module docstring)
        np.matmul(applied.reshape(2, 3), self._r_object_t, out=self._xfrc_pair)
        self._xfrc_pair[0] += self._gravity
        opt = self._opt
        flags = opt.disableflags
        if mm.substeps > 1:
            opt.disableflags = flags | self._no_sensor
            mj.mj_step(m, d, mm.substeps - 1)
            opt.disableflags = flags
        mj.mj_step(m, d)

    # -- measurements --------------------------------------------------------------------
    def _measured_q(self) -> FloatArray:
        q = self._qpos[self.mm.qpos_index]  # fancy indexing: a copy
        c = self._continuous
        if c.size:
            q[c] = wrap_angle(q[c])
        return q

    def _payload_torques(self) -> None:
        """Payload gravity feed-forward into ``qfrc_applied``: the joint torques with which the
        hands carry half the object's weight each at its centre, ``Σ_i J_i(c)ᵀ (−m g / 2)``
        (``J_i(c)``: the Jacobian of the object's centre moving with tool frame i), from the
        measured configuration, once per control tick (MuJoCo's ``mj_applyFT``). Robot bodies
        are gravity-compensated; this is the known payload's share, so the servos need not
        fight the load.
        """
        mj, m, d = self._mj, self.model, self.data
        tau = self._qfrc_applied
        tau[:] = 0.0
        f, c, b1, b2 = self._half_weight, self._object_pos, *self.mm.tool_bodies
        mj.mj_applyFT(m, d, f, self._zero3, c, b1, tau)
        mj.mj_applyFT(m, d, f, self._zero3, c, b2, tau)
        tau[self._obj_dofs] = 0.0

    def _find_weld_rows(self) -> None:
        """The welds' twelve constraint rows (and where their object columns are in the flat
        ``efc_J``), checked to be the welds' and contiguous.
        """
        d, mm = self.data, self.mm
        nefc = int(d.nefc)
        eq = d.efc_type[:nefc] == self._eq_type
        ids = d.efc_id[:nefc]
        found = np.concatenate([np.flatnonzero(eq & (ids == w)) for w in mm.welds])
        if found.size != 12 or not np.array_equal(found, np.arange(found[0], found[0] + 12)):
            raise EngineError("mujoco: the welds' constraint rows are not contiguous")
        start = int(found[0])
        self._weld_rows = slice(start, start + 12)
        nv, o = int(self.model.nv), mm.object_dof
        self._weld_j = (found[:, None] * nv + np.arange(o, o + 6)).astype(np.int64)
        self._ne = int(d.ne)

    def _hand_wrenches(self) -> FloatArray:
        """Each hand's wrench on the object from its weld's constraint force: ``J_iᵀ f_i`` on
        the object's free joint, force and torque at the object's origin in its frame (12).

        Equality rows come first in MuJoCo's constraint list, in equality order, and every
        equality here is always active: the two welds' twelve rows are found (and their ids
        checked) again only when the number of equality rows ``ne`` changes, which it never
        does here.
        """
        d = self.data
        if self._weld_rows is None or d.ne != self._ne:
            self._find_weld_rows()
        rows = self._weld_rows
        assert rows is not None
        jac = d.efc_J
        # the object's six columns of the welds' twelve rows, (2, 6, 6), in one gather
        j = jac.take(self._weld_j) if jac.ndim == 1 else jac[rows, self._obj_dofs]
        # g[k] = J_kᵀ f_k on the object's six dofs, both welds in one (batched) product
        g = d.efc_force[rows].reshape(2, 1, 6) @ j.reshape(2, 6, 6)
        # free joint: world force, R_owᵀ (the rotation in the block diagonal's corner), and
        # body-frame torque
        self._rot6[:3, :3] = self._r_object
        out: FloatArray = g.reshape(2, 6) @ self._rot6
        return out.ravel()
