"""The MuJoCo model of a spec, built with ``MjSpec`` from the parsed URDF tree (no URDF import).

One body per URDF link, named after it, so the tool frames survive as bodies (the URDF
importer's ``fusestatic`` would merge them away) and ``<transmission>`` or mesh elements never
reach MuJoCo. On top of the URDF:

* with ``robot.planar_base``, the root link's body carries three joints ``base_x`` (slide along
  world x), ``base_y`` (slide along world y) and ``base_theta`` (hinge about z), in that order,
  as the kinematic model's planar base;
* a locked joint is folded into its child body's pose at its locked value (no joint); a mimic
  joint is a joint with a joint equality ``q = offset + multiplier · q_master``;
* every controlled joint (``RobotModel.joint_names``) has a velocity servo
  ``τ = k (q̇_cmd − q̇)`` (``simulation.mujoco.gains``), built as its two terms: a motor of
  gain ``k`` driven by ``q̇_cmd`` and the joint's damping ``k`` (so that the Euler integrator
  integrates the damping implicitly, below);
* the robot is gravity-compensated exactly, the object is not: MuJoCo's gravity is off and the
  world's gravity (``MujocoModel.gravity``, MuJoCo's default) acts on the object only, as its
  weight, which the engine applies at its centre of mass (the same dynamics as gravity plus
  MuJoCo's per-body ``gravcomp``, without the per-body Jacobian products of the latter in
  every step: ``docs/physics.md``, "Speed");
* the object is a free body at F_v of the initial configuration (a box of the spec's mass and
  size, inertia of a solid box, no collisions), welded to both tool frames at their initial
  relative poses (set explicitly, not from ``qpos0``);
* a force and a torque sensor on a site at each tool frame: the wrist force-torque sensors.

Integrator Euler with MuJoCo's implicit joint damping (``eulerdamp``, on by default): each step
solves ``(M + h D) q̈ = f``, the same update ``implicitfast`` makes for velocity actuators
(``M − h ∂f/∂q̇`` with ``∂f/∂q̇ = −D``) without forming the actuators' velocity derivatives, so
the servos' damping is integrated implicitly at the cost of the explicit integrator; time step
``h = 1 / physics_rate_hz``. Every link moved by a joint needs mass: a URDF without ``<inertial>``
where physics needs one is refused naming the link (:class:`EngineError`).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vkctask.conventions import PLANAR_BASE_JOINTS
from vkctask.errors import EngineError
from vkctask.model.lie import inv_se3, matrix_to_quat
from vkctask.model.tree import local_motion
from vkctask.urdf import UrdfJoint, UrdfTree

if TYPE_CHECKING:
    from vkctask.constraints.base import DualArm, Grasp
    from vkctask.spec.models import MujocoSpec

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

OBJECT_BODY = "vkc_object"


def import_mujoco() -> Any:
    """The ``mujoco`` module, or :class:`EngineError` saying how to install it.

    The engine never renders, so unless ``MUJOCO_GL`` is set (or mujoco is already imported)
    it is imported with ``MUJOCO_GL=disable``, which skips MuJoCo's OpenGL set-up at import
    (the GLFW library search, a measured part of every mujoco run's start-up:
    ``benchmarks/bench_mujoco.py --imports``); the variable is removed again after the import.
    A process that also renders with MuJoCo sets ``MUJOCO_GL`` (``glfw``, ``egl``, ``osmesa``)
    before its first run, as MuJoCo's docs say.
    """
    try:
        if "mujoco" in sys.modules or "MUJOCO_GL" in os.environ:
            import mujoco
        else:
            os.environ["MUJOCO_GL"] = "disable"
            try:
                import mujoco
            finally:
                os.environ.pop("MUJOCO_GL", None)
    except ImportError as err:
        raise EngineError(
            "simulation.engine mujoco needs the MuJoCo extra: pip install 'vkctask[mujoco]'"
        ) from err
    return mujoco


@dataclass
class MujocoModel:
    """A compiled model and the indices a tick needs (resolved once)."""

    model: Any  # mujoco.MjModel
    qpos0: F64  # initial qpos (robot at the spec's q0, object at F_v)
    joint_names: list[str]  # the controller's q order
    qpos_index: I64  # qpos address of each controlled joint
    dof_index: I64  # dof address of each controlled joint
    continuous: NDArray[np.bool_]  # wrapped to (−π, π] when read back
    object_body: int
    object_qpos: int  # free joint: position (3) then quaternion w, x, y, z (4)
    object_dof: int  # free joint: linear (world) then angular (body) velocity
    object_mass: float
    object_inertia: F64  # principal moments in the object frame (kg·m²)
    tool_bodies: tuple[int, int]
    welds: tuple[int, int]  # equality ids, one per arm
    sensor_adr: tuple[tuple[int, int], tuple[int, int]]  # (force, torque) address per arm
    substeps: int  # physics steps per control tick
    integral: bool  # PI servos: actuators n..2n-1 integrate q̇_cmd in their activations
    g_object_tool: tuple[F64, F64]  # g_{v,e_i}: each tool frame in the object frame
    gravity: F64  # the world's gravity (m/s², world frame): the object's weight is m · gravity


def _quat_wxyz(r: F64) -> F64:
    x, y, z, w = matrix_to_quat(r)
    return np.array([w, x, y, z])


def _resolve_mimic(tree: UrdfTree, j: UrdfJoint) -> tuple[str, float, float]:
    """``(ultimate master, multiplier, offset)`` of a (possibly chained) mimic joint."""
    mult, off, cur = 1.0, 0.0, j
    while cur.mimic_joint is not None:
        off += mult * cur.mimic_offset
        mult *= cur.mimic_multiplier
        cur = tree.joints[cur.mimic_joint]
    return cur.name, mult, off


def _rigid_mass(
    tree: UrdfTree, link: str, children: dict[str, list[UrdfJoint]], moving: dict[str, str]
) -> float:
    """Mass of ``link`` and the links rigidly attached below it (up to the next moving joint):
    what MuJoCo needs positive for every body with a joint.
    """
    total, stack = 0.0, [link]
    while stack:
        name = stack.pop()
        i = tree.inertials.get(name)
        total += 0.0 if i is None else i.mass
        stack.extend(j.child for j in children.get(name, []) if j.child not in moving)
    return total


def _check_inertials(
    tree: UrdfTree, moving: dict[str, str], children: dict[str, list[UrdfJoint]]
) -> None:
    """Every link moved by a joint carries mass (itself or a link fixed to it); inertials are
    valid (mass ≥ 0, a positive definite tensor where the mass is positive).
    """
    where = tree.source or tree.name
    problems: list[str] = []
    for link, i in tree.inertials.items():
        eig = np.linalg.eigvalsh(0.5 * (i.inertia + i.inertia.T))
        if not (np.isfinite(i.mass) and i.mass >= 0.0):
            problems.append(f"link {link!r}: <mass> must be ≥ 0, got {i.mass}")
        elif i.mass > 0.0 and not (np.all(np.isfinite(eig)) and eig.min() > 0.0):
            problems.append(
                f"link {link!r}: <inertia> must be positive definite, eigenvalues {eig.round(6)}"
            )
    for link, joint in moving.items():
        if _rigid_mass(tree, link, children, moving) <= 0.0:
            problems.append(
                f"link {link!r} is moved by joint {joint!r} but neither it nor a link fixed "
                "to it has an <inertial> with a positive <mass>"
            )
    if problems:
        raise EngineError(
            f"URDF {where}: the mujoco engine cannot build this robot:\n  "
            + "\n  ".join(problems)
            + "\nadd <inertial> elements (mass, origin, inertia) to these links"
        )


def build_mujoco_model(
    tree: UrdfTree,
    robot: DualArm,
    q0: F64,
    options: MujocoSpec,
    *,
    grasp: Grasp,
    planar_base: bool,
    locked: dict[str, float],
    rate_hz: float,
) -> MujocoModel:
    """Build and compile the MuJoCo model of a spec's robot holding the object (module doc)."""
    mujoco = import_mujoco()
    model_q = robot.model
    joint_names = list(model_q.joint_names)
    controlled = set(joint_names)

    ratio = options.physics_rate_hz / rate_hz
    substeps = round(ratio)
    if substeps < 1 or abs(ratio - substeps) > 1e-9 * ratio:
        raise EngineError(
            f"simulation.mujoco.physics_rate_hz {options.physics_rate_hz:g} must be a whole "
            f"multiple of controller.rate_hz {rate_hz:g}"
        )
    if options.grasp_time_constant < 2.0 / options.physics_rate_hz:
        raise EngineError(
            f"simulation.mujoco.grasp_time_constant {options.grasp_time_constant:g} s must be at "
            f"least two physics steps ({2.0 / options.physics_rate_hz:g} s) to integrate stably"
        )
    unknown = sorted(set(options.gains) - controlled)
    if unknown:
        raise EngineError(
            f"simulation.mujoco.gains: {unknown} are not controlled joints; "
            f"expected some of {joint_names}"
        )

    children: dict[str, list[UrdfJoint]] = {}
    for j in tree.joints.values():
        children.setdefault(j.parent, []).append(j)

    # Which joints move in the engine: controlled ones and mimics of a controlled master.
    mimic: dict[str, tuple[str, float, float]] = {}
    moving: dict[str, str] = {}  # child link -> joint that moves it
    if planar_base:
        moving[tree.root] = PLANAR_BASE_JOINTS[0]
    for j in tree.joints.values():
        if not j.movable:
            continue
        if j.mimic_joint is not None:
            master, mult, off = _resolve_mimic(tree, j)
            if master in controlled:
                mimic[j.name] = (master, mult, off)
                moving[j.child] = j.name
        elif j.name in controlled:
            moving[j.child] = j.name
    _check_inertials(tree, moving, children)

    spec = mujoco.MjSpec()
    spec.modelname = f"vkctask_{tree.name}"
    spec.compiler.degree = False  # URDF angles and limits are radians
    spec.compiler.fusestatic = False
    spec.compiler.balanceinertia = True
    spec.compiler.discardvisual = True
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.timestep = 1.0 / options.physics_rate_hz
    gravity = np.array(spec.option.gravity, dtype=float)  # acts on the object only (module doc)
    spec.option.gravity = np.zeros(3)
    # Euler with implicit joint damping: the servos' damping is the joints' (module doc)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    # The welds join the robot and the object into one constraint island: discovering islands
    # every step finds that one again (docs/physics.md, "Speed")
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ISLAND)
    spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE  # the weld forces read efc_J rows

    hinge, slide = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE

    def set_inertial(body: Any, link: str) -> None:
        i = tree.inertials.get(link)
        if i is None or i.mass <= 0.0:
            return
        body.explicitinertial = True
        body.mass = i.mass
        body.ipos = i.origin[:3, 3]
        body.iquat = _quat_wxyz(i.origin[:3, :3])
        m = i.inertia
        body.fullinertia = [m[0, 0], m[1, 1], m[2, 2], m[0, 1], m[0, 2], m[1, 2]]

    root = spec.worldbody.add_body(name=tree.root)
    set_inertial(root, tree.root)
    if planar_base:
        for name, jtype, axis in zip(
            PLANAR_BASE_JOINTS, (slide, slide, hinge), np.eye(3), strict=True
        ):
            root.add_joint(name=name, type=jtype, axis=axis)
    # Depth-first over the tree: a body per link, placed by its joint's origin (and a locked
    # joint's motion at its locked value).
    stack: list[tuple[Any, UrdfJoint]] = [(root, j) for j in reversed(children.get(tree.root, []))]
    while stack:
        parent_body, j = stack.pop()
        pose = j.origin
        joint_here = j.movable and (j.name in controlled or j.name in mimic)
        if j.movable and not joint_here:
            if j.mimic_joint is not None:
                master, mult, off = _resolve_mimic(tree, j)
                value = mult * locked.get(master, 0.0) + off
            else:
                value = locked.get(j.name, 0.0)
            pose = pose @ local_motion(j.type, j.axis, value)
        body = parent_body.add_body(name=j.child, pos=pose[:3, 3], quat=_quat_wxyz(pose[:3, :3]))
        set_inertial(body, j.child)
        if joint_here:
            jt = body.add_joint(
                name=j.name, type=slide if j.type == "prismatic" else hinge, axis=j.axis
            )
            if j.type != "continuous" and np.isfinite(j.lower) and np.isfinite(j.upper):
                jt.limited = mujoco.mjtLimited.mjLIMITED_TRUE
                jt.range = [j.lower, j.upper]
        stack.extend((body, c) for c in reversed(children.get(j.child, [])))

    for name, (master, mult, off) in mimic.items():
        eq = spec.add_equality(
            name=f"mimic_{name}", type=mujoco.mjtEq.mjEQ_JOINT, name1=name, name2=master
        )
        data = np.zeros(len(eq.data))
        data[:2] = (off, mult)
        eq.data = data

    gains = [
        options.gains.get(
            name, options.base_gain if name in PLANAR_BASE_JOINTS and planar_base else options.gain
        )
        for name in joint_names
    ]
    for name, gain in zip(joint_names, gains, strict=True):
        # τ = k q̇_cmd (the motor) − k q̇ (the joint's damping, integrated implicitly)
        spec.joint(name).damping = [gain, 0.0, 0.0]
        act = spec.add_actuator(name=f"servo_{name}", target=name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_motor()
        act.gainprm[0] = gain
    if options.integral_time is not None:
        # The integral part: MuJoCo's integrated-velocity actuator, activation ∫ q̇_cmd dt,
        # force (k / T_i)(act − q) = (k / T_i) ∫ (q̇_cmd − q̇) dt from a common start.
        for name, gain in zip(joint_names, gains, strict=True):
            act = spec.add_actuator(name=f"integral_{name}", target=name)
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.set_to_intvelocity(kp=gain / options.integral_time, kv=0.0)
            act.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE

    # The object: at F_v of the initial configuration, welded to both tool frames.
    kin0 = model_q.forward(q0)
    g_ve = [np.asarray(o, dtype=float) for o in grasp.offsets]
    g_wv = kin0.pose(robot.arms[0].tip) @ inv_se3(g_ve[0])  # F_v in the world
    obj = spec.worldbody.add_body(name=OBJECT_BODY, pos=g_wv[:3, 3], quat=_quat_wxyz(g_wv[:3, :3]))
    obj.add_freejoint(name=f"{OBJECT_BODY}_free")
    size = np.asarray(options.object.size, dtype=float)
    mass = float(options.object.mass)
    obj.explicitinertial = True
    obj.mass = mass
    obj.ipos = np.zeros(3)  # centre of mass at F_v
    obj.iquat = np.array([1.0, 0.0, 0.0, 0.0])
    inertia = (
        mass
        / 12.0
        * np.array(
            [size[1] ** 2 + size[2] ** 2, size[0] ** 2 + size[2] ** 2, size[0] ** 2 + size[1] ** 2]
        )
    )
    obj.inertia = inertia
    obj.add_geom(
        name=f"{OBJECT_BODY}_box",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=size / 2.0,
        contype=0,
        conaffinity=0,
        mass=0.0,
    )
    for k, arm in enumerate(robot.arms):
        g_ev = inv_se3(g_ve[k])  # the object in tool frame k
        eq = spec.add_equality(
            name=f"grasp_{arm.name}",
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1=arm.tip,
            name2=OBJECT_BODY,
        )
        data = np.zeros(len(eq.data))
        data[3:6] = g_ev[:3, 3]
        data[6:10] = _quat_wxyz(g_ev[:3, :3])
        data[10] = 1.0  # torquescale
        eq.data = data
        # The grasp's compliance: a critically damped spring-damper of this time constant.
        eq.solref = [options.grasp_time_constant, 1.0]
        tool = spec.body(arm.tip)
        tool.add_site(name=f"ft_{arm.name}")
        spec.add_sensor(
            name=f"ft_{arm.name}_force",
            type=mujoco.mjtSensor.mjSENS_FORCE,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"ft_{arm.name}",
        )
        spec.add_sensor(
            name=f"ft_{arm.name}_torque",
            type=mujoco.mjtSensor.mjSENS_TORQUE,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"ft_{arm.name}",
        )

    try:
        m = spec.compile()
    except ValueError as err:
        raise EngineError(
            f"URDF {tree.source or tree.name}: MuJoCo cannot compile the robot: {err}"
        ) from err

    def jid(name: str) -> int:
        return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name))

    qpos_index = np.array([m.jnt_qposadr[jid(n)] for n in joint_names], dtype=np.int64)
    dof_index = np.array([m.jnt_dofadr[jid(n)] for n in joint_names], dtype=np.int64)
    qpos0 = m.qpos0.copy()
    qpos0[qpos_index] = q0
    for name, (master, mult, off) in mimic.items():
        qpos0[m.jnt_qposadr[jid(name)]] = mult * q0[joint_names.index(master)] + off
    free = jid(f"{OBJECT_BODY}_free")
    oq = int(m.jnt_qposadr[free])
    qpos0[oq : oq + 3] = g_wv[:3, 3]
    qpos0[oq + 3 : oq + 7] = _quat_wxyz(g_wv[:3, :3])

    def sid(name: str) -> int:
        return int(m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)])

    def body_id(name: str) -> int:
        return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name))

    def eq_id(name: str) -> int:
        return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, name))

    a1, a2 = robot.arms
    return MujocoModel(
        model=m,
        qpos0=qpos0,
        joint_names=joint_names,
        qpos_index=qpos_index,
        dof_index=dof_index,
        continuous=np.asarray(model_q.is_continuous, dtype=bool).copy(),
        object_body=body_id(OBJECT_BODY),
        object_qpos=oq,
        object_dof=int(m.jnt_dofadr[free]),
        object_mass=mass,
        object_inertia=inertia,
        tool_bodies=(body_id(a1.tip), body_id(a2.tip)),
        welds=(eq_id(f"grasp_{a1.name}"), eq_id(f"grasp_{a2.name}")),
        sensor_adr=(
            (sid(f"ft_{a1.name}_force"), sid(f"ft_{a1.name}_torque")),
            (sid(f"ft_{a2.name}_force"), sid(f"ft_{a2.name}_torque")),
        ),
        substeps=substeps,
        integral=options.integral_time is not None,
        g_object_tool=(g_ve[0], g_ve[1]),
        gravity=gravity,
    )
