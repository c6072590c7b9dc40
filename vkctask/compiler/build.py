"""Spec → the parts of a controller: the robot model, the VKC, one object per constraint, the
compiled stages.

This is the only place that reads spec objects on the way to a controller: the constraint
classes take plain parameters, so they can be built and tested without a spec. It returns a
:class:`Built` (plain parts); :meth:`vkctask.controller.Controller.from_spec` assembles the
controller from it, so this module never imports the controller (data flows one way).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vkctask.compiler.stage import Stage
from vkctask.constraints.base import (
    Arm,
    BoundConstraint,
    Constraint,
    DualArm,
    Grasp,
    Objective,
)
from vkctask.constraints.kind import BuildEnv
from vkctask.constraints.objectives import Manipulability, VelocityNorm
from vkctask.constraints.registry import kind
from vkctask.errors import CompileError, ModelError
from vkctask.layout import Layout, layout
from vkctask.model import RobotModel, VirtualChain, VirtualJoint, VkcState, midpoint_frame
from vkctask.model import prismatic as v_prismatic
from vkctask.model import revolute as v_revolute
from vkctask.model import spherical as v_spherical
from vkctask.model.lie import inv_se3, make_pose, rpy_to_matrix
from vkctask.spec.models import ObjectiveSpec, Spec, VelocityNormObjective
from vkctask.types import FloatArray, IntArray
from vkctask.urdf import UrdfTree


def uncontrolled_joints(spec: Spec, tree: UrdfTree) -> dict[str, float]:
    """The URDF's movable joints that nothing controls, each with the position it is held at.

    Controlled are the joints on the paths root → torso → each arm's tip (the common chain and
    the arms) and the masters of mimic joints among them. Every other movable joint (a head,
    grippers and their fingers, wheels, casters) is held at its ``robot.initial`` value (or 0,
    moved into its URDF limits), out of ``q`` and out of every command, unless
    ``robot.locked`` already holds it. A mimic joint follows its master either way.
    """
    controlled: set[str] = set()
    for a in spec.robot.arms:
        for name in tree.path_joints(tree.root, a.tip):
            j = tree.joints[name]
            while j.mimic_joint is not None and j.mimic_joint in tree.joints:
                j = tree.joints[j.mimic_joint]
            controlled.add(j.name)
    held: dict[str, float] = {}
    for name, j in tree.joints.items():
        if not j.movable or j.mimic_joint is not None or name in controlled:
            continue
        if name in spec.robot.locked:
            continue
        value = float(spec.robot.initial.get(name, 0.0))
        held[name] = min(max(value, j.lower), j.upper) if j.type != "continuous" else value
    return held


#: The two tool frames' poses in the torso frame at the start, ``(g_t1, g_t2)``: the only
#: kinematics a build evaluates (the VKC's anchor, ``g_e1v``, the grasp).
ToolPoses = tuple[FloatArray, FloatArray]


def build_model(spec: Spec, tree: UrdfTree | None = None, engine: str = "pinocchio") -> RobotModel:
    """The robot model a spec describes: its URDF, the planar base, locked joints, limits.

    ``q`` holds the controlled joints only: the planar base's, the common chain's and the
    arms'; the others are held (:func:`uncontrolled_joints`, :attr:`RobotModel.held`).
    ``tree`` is the spec's parsed URDF (default: :meth:`Spec.urdf_tree`, parsed once per spec).
    ``engine``: :class:`RobotModel`'s kinematics engine (``"numpy"`` imports no pinocchio).
    """
    tree = spec.urdf_tree() if tree is None else tree
    held = uncontrolled_joints(spec, tree)
    limits: dict[str, float] = {}
    if spec.robot.planar_base is not None:
        limits["base_theta"] = spec.robot.planar_base.angular_velocity
    limits.update((k, v) for k, v in spec.robot.velocity_limits.items() if k not in held)
    return RobotModel.from_tree(
        tree,
        planar_base=spec.robot.planar_base is not None,
        locked=dict(spec.robot.locked),
        velocity_limits=limits,
        held=held,
        engine=engine,
    )


def initial_q(spec: Spec, model: RobotModel) -> FloatArray:
    """``robot.initial`` as a ``q`` of ``model`` (entries of held joints are in the model)."""
    return model.q_from({k: v for k, v in spec.robot.initial.items() if k not in model.held})


def _virtual_joints(spec: Spec) -> list[VirtualJoint]:
    assert spec.vkc is not None
    out: list[VirtualJoint] = []
    for j in spec.vkc.joints:
        if j.type == "prismatic":
            out.append(v_prismatic(j.name, j.axis))
        elif j.type == "revolute":
            out.append(v_revolute(j.name, j.axis, j.point))
        else:
            out.append(v_spherical(j.name))
    return out


def start_tool_poses(
    model: RobotModel, q0: FloatArray, tips: Sequence[str], torso: str
) -> ToolPoses:
    """:data:`ToolPoses` of ``model`` at ``q0``: each tip's pose in the ``torso`` frame."""
    kin0 = model.forward(q0)
    return kin0.relative_pose(tips[0], torso), kin0.relative_pose(tips[1], torso)


def build_robot(
    spec: Spec, model: RobotModel | None = None, tools: ToolPoses | None = None
) -> tuple[DualArm, FloatArray, VkcState | None]:
    """The :class:`DualArm` of a spec, its initial ``q`` and the VKC's initial state.

    ``tools``: the tool frames' poses at the start, as another build of the same spec
    computed them (:func:`start_tool_poses`; default: computed here, by ``model``'s engine).
    """
    model = build_model(spec) if model is None else model
    torso = spec.robot.torso
    q0 = initial_q(spec, model)
    kin0 = model.forward(q0) if tools is None else None
    base_joints = tuple(model.path_joints(model.root, torso))
    arms = []
    for a in spec.robot.arms:
        joints = tuple(model.path_joints(torso, a.tip))
        handle = model.jacobian_handle(a.tip, list(joints), torso)
        arms.append(Arm(a.name, a.tip, joints, model.indices(list(joints)), handle))
    if kin0 is not None:
        g_t1 = kin0.relative_pose(arms[0].tip, torso)
        g_t2 = kin0.relative_pose(arms[1].tip, torso)
    else:
        assert tools is not None
        g_t1, g_t2 = tools
    chain: VirtualChain | None = None
    chi0: VkcState | None = None
    nv = 0
    if layout(spec.controller.method).uses_vkc:
        if spec.vkc is None:
            raise CompileError("method vkc needs a `vkc` section")
        parent = spec.vkc.parent or torso
        if parent != torso:
            raise CompileError(
                f"vkc.parent {parent!r}: the VKC must start at the torso {torso!r} "
                "(the branching link F_t of Sec. II-C)"
            )
        vjoints = _virtual_joints(spec)
        if spec.vkc.anchor == "midpoint":
            chain = VirtualChain.from_midpoint(vjoints, g_t1, g_t2)
        else:
            pose = spec.vkc.anchor
            chain = VirtualChain(vjoints, make_pose(rpy_to_matrix(pose.rpy), pose.xyz))
        chi0 = chain.zero_state()
        nv = chain.nv
        g_tv0 = chain.pose(chi0)
    else:
        g_tv0 = midpoint_frame(g_t1, g_t2)
    nq = model.nq
    robot = DualArm(
        model=model,
        torso=torso,
        base_joints=base_joints,
        base_index=model.indices(list(base_joints)),
        arms=(arms[0], arms[1]),
        chain=chain,
        vkc_index=np.arange(nq, nq + nv, dtype=np.int64),
        g_e1v=np.asarray(np.linalg.inv(inv_se3(g_tv0) @ g_t1), dtype=np.float64),
        nu=nq + nv,
    )
    return robot, q0, chi0


def initial_grasp(
    robot: DualArm, q0: FloatArray, chi0: VkcState | None, tools: ToolPoses | None = None
) -> Grasp:
    """The grasp at the start (``q0``, ``χ0``): each tool frame on F_v and tool 2 in tool 1.

    F_v is the VKC's end-effector at ``χ0``, or the tools' midpoint frame without a VKC (as
    :func:`build_robot` places it). ``tools``: as :func:`build_robot`'s.
    """
    g_t1, g_t2 = (
        start_tool_poses(robot.model, q0, [a.tip for a in robot.arms], robot.torso)
        if tools is None
        else tools
    )
    if robot.chain is not None and chi0 is not None:
        g_tv0 = robot.chain.pose(chi0)
    else:
        g_tv0 = midpoint_frame(g_t1, g_t2)
    return Grasp(
        offsets=(inv_se3(g_tv0) @ g_t1, inv_se3(g_tv0) @ g_t2),
        relative=inv_se3(g_t1) @ g_t2,
    )


def _objective(o: ObjectiveSpec, robot: DualArm) -> Objective:
    if isinstance(o, VelocityNormObjective):
        per = np.ones(robot.nu)
        model = robot.model
        names = [] if robot.chain is None else robot.chain.names
        for joint, w in o.joint_weights.items():
            if joint in model.joint_names:
                per[model.index(joint)] = w
                continue
            hit = [k for k, n in enumerate(names) if n == joint or n.startswith(joint + "_")]
            if not hit:
                raise CompileError(f"velocity_norm: unknown joint {joint!r}")
            per[robot.vkc_index[hit]] = w
        return VelocityNorm(o.weight, per)
    valid = [*(a.name for a in robot.arms), "vkc", "extended"]
    if o.chain not in valid:
        raise CompileError(f"manipulability chain {o.chain!r}: expected one of {valid}")
    if o.chain in ("vkc", "extended") and robot.chain is None:
        raise CompileError(f"manipulability chain {o.chain!r} needs method vkc")
    return Manipulability(robot, o.chain, o.weight)


def _master_slave(robot: DualArm, master: str | None) -> tuple[Arm, Arm]:
    """The master arm (``controller.master``; default the first) and the other, the slave."""
    a1, a2 = robot.arms
    return (a2, a1) if master is not None and master == a2.name else (a1, a2)


def robot_block(robot: DualArm, block: str, master: str | None = None) -> IntArray:
    """The columns of ``u`` of a layout block (``base``, ``vkc``, ``arms``, ``master`` or
    ``slave``; ``master`` names the master arm).
    """
    if block == "base":
        return robot.base_index
    if block == "vkc":
        return robot.vkc_index
    if block in ("master", "slave"):
        m, s = _master_slave(robot, master)
        return (m if block == "master" else s).index
    return np.concatenate([a.index for a in robot.arms]).astype(np.int64)


def stage_blocks(
    lay: Layout, robot: DualArm, master: str | None = None
) -> list[tuple[list[tuple[str, IntArray]], IntArray]]:
    """Each stage's variable blocks (named) and the columns decided by earlier stages, from
    the layout's declaration of which blocks each stage solves.
    """
    a1, a2 = robot.arms
    m, s = _master_slave(robot, master)
    named: dict[str, list[tuple[str, IntArray]]] = {
        "base": [("qdot_base", robot.base_index)] if robot.base_index.size else [],
        "vkc": [("chidot", robot.vkc_index)],
        "arms": [(f"qdot_{a1.name}", a1.index), (f"qdot_{a2.name}", a2.index)],
        "master": [(f"qdot_{m.name}", m.index)],
        "slave": [(f"qdot_{s.name}", s.index)],
    }
    out = []
    for i, stage in enumerate(lay.stages):
        blocks = [b for block in stage.variables for b in named[block]]
        decided = [idx for block in lay.decided_before(i) for _, idx in named[block]]
        known = np.concatenate(decided).astype(np.int64) if decided else np.zeros(0, np.int64)
        out.append((blocks, known))
    return out


@dataclass(frozen=True)
class Built:
    """The parts of a controller built from a spec (see :meth:`Controller.from_spec`)."""

    robot: DualArm
    stages: list[Stage]
    q0: FloatArray
    chi0: VkcState | None
    method: str
    rate_hz: float
    grasp: Grasp


def build(spec: Spec, *, engine: str = "pinocchio", tools: ToolPoses | None = None) -> Built:
    """Everything for one run of a spec, built once (see :class:`vkctask.controller.Controller`).

    ``engine``: the robot model's kinematics engine. ``tools``: the tool frames' poses at the
    start as another build of the spec computed them (:func:`start_tool_poses`), the only
    kinematics a build evaluates: given them, a build with ``engine="numpy"`` has every
    number of the one with pinocchio, without importing pinocchio (a run's log writer,
    :mod:`vkctask.sim.block_process`, which never evaluates kinematics per tick).
    """
    tree = spec.urdf_tree()
    try:
        robot, q0, chi0 = build_robot(spec, build_model(spec, tree, engine), tools)
    except ModelError as err:
        raise CompileError(str(err)) from err
    urdf_root = tree.root  # the base link, below a planar base
    grasp = initial_grasp(robot, q0, chi0, tools)
    lay = layout(spec.controller.method)
    master = spec.controller.master
    plan = stage_blocks(lay, robot, master)
    if len(plan) != len(spec.controller.stages):
        raise CompileError(
            f"method {spec.controller.method} needs {len(plan)} stage(s), "
            f"got {len(spec.controller.stages)}"
        )
    stages: list[Stage] = []
    solver = spec.controller.solver
    earlier: list[Constraint] = []  # rows of the stages solved so far
    for i, (sspec, (blocks, known)) in enumerate(zip(spec.controller.stages, plan, strict=True)):
        columns = np.concatenate([idx for _, idx in blocks]).astype(np.int64)
        refined = (
            set(np.concatenate([robot_block(robot, b, master) for b in lay.refined(i)]).tolist())
            if lay.refined(i)
            else set()
        )
        frozen = [c for c in earlier if refined & set(c.support.tolist())]
        env = BuildEnv(spec, robot, lay, i, columns, urdf_root, grasp)
        rows: list[Constraint] = []
        bounds: list[BoundConstraint] = []
        for entry in sspec.constraints:
            for obj in kind(entry.type).build(entry, env):
                if isinstance(obj, BoundConstraint):
                    bounds.append(obj)
                else:
                    rows.append(obj)
        objectives = [_objective(o, robot) for o in sspec.objectives]
        stages.append(
            Stage(
                sspec.name,
                blocks,
                known,
                rows,
                bounds,
                objectives,
                robot.nu,
                path=solver.path,
                solver=solver.name,
                options=dict(solver.options),
                frozen=frozen,
            )
        )
        earlier += rows
    return Built(robot, stages, q0, chi0, spec.controller.method, spec.controller.rate_hz, grasp)
